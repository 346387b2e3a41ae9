"""Scenario files: a vehicle, its thrusters, failures, current and run settings in TOML.

```toml
duration = 60.0            # top level: duration, dt, start, target, uncertainty
target = [0.0, 0.0, 90.0]
uncertainty = 0.35         # one half-range for all 13 factors, or a table of them:
# [uncertainty]            # factor name -> its own half-range, the rest exact
# x_uu = 0.5
# m = 0.05
# [factors]                # the true plant's factors, fixed for every run (hauv.study.worst_case)
# x_uu = 1.3

[vehicle]                  # hauv.VehicleParams fields (docs/model.md names), or a preset
preset = "bluerov2_heavy"  # "paper" (default) or "bluerov2_heavy"; fields below override it
m = 14.0

[[thruster]]               # one table per thruster: hauv.Thruster fields
x = 0.2
y = -0.3
angle_deg = 30.0
forward_max = 100.0
reverse_max = 80.0
time_constant = 0.1
# curve = { preset = "t200", volts = 16.0, mirrored = false }   # a hauv.ThrusterCurve: it
# sets forward_max and reverse_max; or a table: { command = [...], thrust = [...],
# current = [...], volts = 16.0 } (docs/guides/thrusters.md)

[[fault]]                  # hauv.ThrusterFault fields (thruster index from 0)
thruster = 2
at = 10.0
known_after = 0.5          # or "never"
# kind = "stuck"           # "loss" (default: remaining), "stuck", "drive_off", "intermittent"
# value = 0.5              # stuck/drive_off: signed fraction of full thrust; intermittent: period, s
# detection = "residual"   # "delay" (default: known_after) or "residual" or {threshold = 0.1, hold = 0.1}

[current]                  # hauv.Current fields
speed = 0.4
# or a measured current (hauv.MeasuredCurrent): kind = "measured" with a file of columns
# t, vx, vy (CSV or Parquet, relative to this file's folder), or the samples inline:
# [current]
# kind = "measured"
# file = "adcp.csv"        # or: t = [0.0, 30.0, 60.0], vx = [...], vy = [...]

[sensors]                  # hauv.Sensors (default: perfect): a preset, then channels that
preset = "bluerov2"        # change it: "bluerov2" (hauv.Sensors()) or "perfect"; each channel
position = { rate_hz = 2.0, sigma = 0.1, dropout = 0.05, gaps = [[20.0, 25.0]] }  # a table of
current = "none"           # hauv.Sensor fields or "none"; channels: position, heading,
current_known = false      # velocity, yaw_rate, current (docs/guides/sensors.md)

[estimator]                # hauv.Estimator.passive(...) or .ekf(...) and its arguments
kind = "ekf"               # "ekf" | "passive" | "none"
force_noise = [5.0, 5.0, 2.0]

[controller]               # a built-in law and its parameters (default: the paper's SMC)
kind = "super_twisting"    # "sliding_mode" | "pd" | "super_twisting" (or "smc", "pd", "sta")
k1 = [30.0, 30.0, 8.0]
```
A law of your own (a `hauv.Controller` or `hauv.NativeController`) is named by import path
instead, its keyword arguments in a table; reading it imports and runs that module, so it is
done only when allowed (``allow_import=True``, the CLI's ``--allow-import``):

```toml
controller = "mypkg.laws:PID"
[controller_args]
kp = [100.0, 100.0, 50.0]
```
Instead of `[[thruster]]` tables, `[thrusters]` takes the paper family's `theta_deg, d_f, d_s,
limit` or `preset = "paper" | "bluerov2_heavy"`. Unknown keys, and values of the wrong kind
(a string or a boolean where a number belongs), are refused with the file and key named.
"""

from __future__ import annotations

import dataclasses
import importlib
import json
import math
import os
import sys
from pathlib import Path
from typing import Any, Mapping

from .._validate import HauvError, HauvTypeError, flag, instance
from ..errors import ConfigError
from ..model.control import LAW_NAMES, LAW_TYPES, LAWS, law_class
from ..model.current import Current
from ..model.measured_current import MeasuredCurrent
from ..model.faults import ResidualDetector, ThrusterFault
from ..model.scenario import Scenario
from ..model.sensors import Estimator, Sensor, Sensors
from ..model.curves import ThrusterCurve
from ..model.thrusters import SYMMETRIC, Thruster, ThrusterLayout
from ..model.vehicle import FACTOR_NAMES, VehicleParams

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised on Python < 3.11 only
    import tomli as tomllib


TOP_KEYS = ("duration", "dt", "start", "target", "uncertainty")
VEHICLE_PRESETS = {"paper": VehicleParams, "bluerov2_heavy": VehicleParams.bluerov2_heavy}
LAYOUT_PRESETS = {"paper": ThrusterLayout.paper, "bluerov2_heavy": ThrusterLayout.bluerov2_heavy}
_SYMMETRIC = tuple(p["name"] for p in SYMMETRIC["params"])
# The current's bounds follow its mean unless given, so a new mean must not inherit old bounds.
_DERIVED_CURRENT_FIELDS = ("speed_bounds", "direction_bounds_deg")


def _fields(kind) -> tuple:
    return tuple(f.name for f in dataclasses.fields(kind))


def _check_keys(table: Mapping, allowed, where: str, source: str) -> None:
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise ConfigError(f"{source}: unknown key {unknown[0]!r} in {where}; allowed: {', '.join(allowed)}")


def _check_numbers(value: Any, where: str, source: str) -> None:
    """Numbers only (or lists of them): TOML's strings and booleans are not silently
    turned into floats."""
    if isinstance(value, list):
        for v in value:
            _check_numbers(v, where, source)
    elif isinstance(value, (bool, str)) or not isinstance(value, (int, float)):
        raise ConfigError(f"{source}: {where} = {value!r} must be a number")


def _with_curve(table: Mapping, where: str) -> dict:
    """A [[thruster]] table with its `curve` (an inline table) read as a hauv.ThrusterCurve."""
    table = dict(table)
    if "curve" in table:
        table["curve"] = _build(ThrusterCurve._from_file_table, {"table": table["curve"]}, f"{where}: curve")
    return table


def _build(kind, kwargs: dict, where: str):
    """kind(**kwargs), with an error saying where: hauv's own errors keep their class (and
    name the field), a plain TypeError/ValueError becomes a ConfigError."""
    try:
        return kind(**kwargs)
    except HauvError as exc:
        if where in str(exc):
            raise
        raise type(exc)(f"{where}: {exc}") from exc
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"invalid value in {where}: {exc}") from exc


def load_toml(path) -> dict:
    """A scenario file as a dict whose keys are all known and whose values are numbers
    where numbers belong (ConfigError naming the file and key otherwise)."""
    if isinstance(path, (bool, int, float)) or not isinstance(path, (str, bytes, os.PathLike)):
        raise HauvTypeError(f"path must be a file name (str or os.PathLike), got {type(path).__name__}")
    source = str(path)
    try:
        with open(path, "rb") as f:
            data = tomllib.load(f)
    except OSError as exc:  # missing, a directory, unreadable
        raise ConfigError(f"path {source!r} cannot be read as a scenario file: {exc.strerror or exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{source}: not valid TOML: {exc}") from exc
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{source}: not a UTF-8 text file: {exc}") from exc
    return check(data, source)


def check(data: Any, source: str) -> dict:
    """`data` (a scenario file's tables, from TOML or from a result file) if its keys are
    all known and its values are numbers where numbers belong; a ConfigError naming
    `source` and the key otherwise."""
    if not isinstance(data, Mapping):
        raise ConfigError(f"{source}: a scenario must be a table of keys and tables, got {type(data).__name__}")
    data = dict(data)
    measured = isinstance(data.get("current"), Mapping) and data["current"].get("kind") == "measured"
    tables = {"current": _MEASURED_KEYS if measured else ("kind",) + _fields(Current), "vehicle": ("preset",) + _fields(VehicleParams),
              "thrusters": ("preset",) + _SYMMETRIC, "controller": _CONTROLLER_KEYS, "factors": FACTOR_NAMES}
    if isinstance(data.get("uncertainty"), dict):  # per-factor half-ranges
        tables["uncertainty"] = FACTOR_NAMES
    arrays = {"thruster": _fields(Thruster), "fault": _fields(ThrusterFault)}
    _check_keys(data, TOP_KEYS + tuple(tables) + tuple(arrays) + ("controller_args", "sensors", "estimator"),
                "the top level", source)
    for name in ("sensors", "estimator"):  # read whole when the scenario is built
        if name in data and not isinstance(data[name], dict):
            raise ConfigError(f"{source}: {name!r} must be a table ([{name}]), got {data[name]!r}")
    if isinstance(data.get("controller"), str):  # a law of your own, named by import path
        tables = {k: v for k, v in tables.items() if k != "controller"}
    elif "controller_args" in data:
        raise ConfigError(f"{source}: [controller_args] belongs to controller = \"module:Class\" (a law of your "
                          "own); a built-in law takes its parameters in [controller]")
    if "controller_args" in data and not isinstance(data["controller_args"], dict):
        raise ConfigError(f"{source}: 'controller_args' must be a table ([controller_args]), "
                          f"got {data['controller_args']!r}")
    for key in TOP_KEYS:
        if key in data and key not in tables:
            _check_numbers(data[key], key, source)
    for name, allowed in tables.items():
        if name in data:
            if not isinstance(data[name], dict):
                raise ConfigError(f"{source}: {name!r} must be a table ([{name}]), got {data[name]!r}")
            _check_keys(data[name], allowed, f"[{name}]", source)
            for k, v in data[name].items():
                if name == "controller" and (k == "kind" or k in _FLAGS):
                    continue  # a string and booleans: checked when the law is built
                if name == "current" and k in ("kind", "file"):
                    if not isinstance(v, str):
                        raise ConfigError(f"{source}: [current] {k} must be a string, got {v!r}")
                    continue
                if k != "preset" and v is not None:
                    _check_numbers(v, f"[{name}] {k}", source)
    for name, allowed in arrays.items():
        if name in data:
            if not isinstance(data[name], list) or not all(isinstance(t, dict) for t in data[name]):
                raise ConfigError(f"{source}: {name!r} must be an array of tables ([[{name}]])")
            for i, t in enumerate(data[name]):
                _check_keys(t, allowed, f"[[{name}]] number {i + 1}", source)
                for k, v in t.items():
                    if name == "thruster" and k == "curve":
                        continue  # a table: read when the thruster is built
                    if name == "fault" and k == "detection":
                        if not isinstance(v, (str, dict)):
                            raise ConfigError(f"{source}: [[fault]] number {i + 1}: detection must be 'delay', "
                                              "'residual' or a table {threshold = ..., hold = ...}")
                        if isinstance(v, dict):
                            _check_keys(v, ("threshold", "hold"), f"[[fault]] number {i + 1}: detection", source)
                            for dk, dv in v.items():
                                _check_numbers(dv, f"[[fault]] number {i + 1}: detection.{dk}", source)
                        continue
                    if name == "fault" and k == "kind":
                        if not isinstance(v, str):
                            raise ConfigError(f"{source}: [[fault]] number {i + 1}: kind must be a string, one of "
                                              "'loss', 'stuck', 'drive_off', 'intermittent'")
                        continue
                    if not (name == "fault" and k == "known_after" and v == "never"):
                        _check_numbers(v, f"[[{name}]] number {i + 1}: {k}", source)
    if "thruster" in data and "thrusters" in data:
        raise ConfigError(f"{source}: give either [[thruster]] tables or a [thrusters] table, not both")
    return data


# A measured current's [current] table: its kind, and a file or the samples inline.
_MEASURED_KEYS = ("kind", "file", "t", "vx", "vy")


def _measured(table: Mapping, source: str) -> MeasuredCurrent:
    """The measured current a [current] table with kind = "measured" describes: `file`
    (relative to the scenario file's folder) or inline t, vx, vy; never both."""
    inline = [k for k in ("t", "vx", "vy") if k in table]
    if "file" in table:
        if inline:
            raise ConfigError(f"{source}: [current] takes a file or t, vx, vy, not both")
        path = Path(table["file"])
        if not path.is_absolute() and os.path.exists(source):
            path = Path(source).parent / path
        try:
            return MeasuredCurrent.from_file(path)
        except (OSError, HauvError) as exc:
            raise ConfigError(f"{source}: [current] file = {table['file']!r}: {exc}") from exc
    if len(inline) != 3:
        raise ConfigError(f"{source}: a measured [current] needs file = \"...\" or all of t, vx and vy")
    t, vx, vy = (table[k] if isinstance(table[k], list) else [table[k]] for k in ("t", "vx", "vy"))
    if not len(t) == len(vx) == len(vy):
        raise ConfigError(f"{source}: a measured [current] needs as many vx and vy as t, got {len(t)}, {len(vx)} "
                          f"and {len(vy)}")
    return _build(MeasuredCurrent, {"times": t, "velocities": [[a, b] for a, b in zip(vx, vy)]},
                  f"the measured current ({source})")


# Every key a [controller] table may hold: its kind and the parameters of any built-in law
# (which of them the chosen law has is checked when it is built).
_CONTROLLER_KEYS = ("kind",) + tuple(dict.fromkeys(p["name"] for info in LAWS.values() for p in info["params"]))
_FLAGS = tuple(p["name"] for info in LAWS.values() for p in info["params"] if p["kind"] == "flag")


_SENSOR_PRESETS = {"bluerov2": Sensors, "perfect": Sensors.perfect}
_CHANNELS = ("position", "heading", "velocity", "yaw_rate", "current")
_ESTIMATORS = {"passive": Estimator.passive, "ekf": Estimator.ekf}


def _sensors(table: Mapping, source: str) -> Sensors:
    """A [sensors] table: its preset (hauv.Sensors() unless "perfect"), then its channels
    (tables of hauv.Sensor fields, or "none") and current_known."""
    _check_keys(table, ("preset",) + _CHANNELS + ("current_known",), "[sensors]", source)
    base = _preset(dict(table), _SENSOR_PRESETS, "[sensors]", source) if "preset" in table else Sensors()
    changes: dict = {}
    for name in _CHANNELS:
        if name not in table:
            continue
        value = table[name]
        if value == "none":
            changes[name] = None
        elif isinstance(value, Mapping):
            _check_keys(value, _fields(Sensor), f"[sensors] {name}", source)
            changes[name] = _build(Sensor, dict(value), f"[sensors] {name} of {source}")
        else:
            raise ConfigError(f"{source}: [sensors] {name} must be a table of hauv.Sensor fields "
                              f"({', '.join(_fields(Sensor))}) or \"none\", got {value!r}")
    if "current_known" in table:
        changes["current_known"] = table["current_known"]
    return _build(lambda **kw: dataclasses.replace(base, **kw), changes, f"[sensors] of {source}")


def _estimator(table: Mapping, source: str):
    """An [estimator] table: kind ("passive", "ekf" or "none") and its arguments."""
    table = dict(table)
    kind = table.pop("kind", None)
    if kind == "none" and not table:
        return None
    if kind not in _ESTIMATORS:
        raise ConfigError(f"{source}: [estimator] kind must be one of 'passive', 'ekf', 'none'; got {kind!r}")
    _check_keys(table, tuple(f for f in _fields(Estimator) if f != "kind"), "[estimator]", source)
    return _build(Estimator, {"kind": kind, **table}, f"[estimator] of {source}")


def _sensors_table(sensors: Sensors) -> dict:
    """hauv.Sensors as a [sensors] table, every channel written out."""
    def channel(c):
        if c is None:
            return "none"
        fields = {f.name: getattr(c, f.name) for f in dataclasses.fields(c)}
        fields["gaps"] = [list(g) for g in c.gaps]
        return {k: v for k, v in fields.items() if v is not None}

    return {**{n: channel(getattr(sensors, n)) for n in _CHANNELS}, "current_known": sensors.current_known}


def _estimator_table(e: Estimator) -> dict:
    """hauv.Estimator as an [estimator] table, every field written out."""
    return {n: list(v) if isinstance(v, tuple) else v for n in _fields(Estimator) for v in [getattr(e, n)]}


def controller(config: Mapping, source: str, default=None, allow_import: bool = False):
    """The law a loaded scenario file describes, or `default` if the file has none: a
    built-in law from its [controller] table (its `kind` and that law's parameters), or a law
    of your own from a top-level ``controller = "module:Class"`` called with the keyword
    arguments of [controller_args], which imports and runs that module: only if
    `allow_import` (the CLI's --allow-import), a ConfigError naming it otherwise."""
    instance("config", config, Mapping, "a loaded scenario file (a mapping)")
    allow_import = flag("allow_import", allow_import)
    if "controller" not in config:
        return default
    table = config["controller"]
    if isinstance(table, str):
        return _imported_law(table, config.get("controller_args", {}), source, allow_import)
    if not isinstance(table, Mapping):
        raise ConfigError(f"{source}: 'controller' must be a table ([controller]), got {table!r}")
    table = dict(table)
    kind = table.pop("kind", None)
    kinds = ", ".join(repr(i["kind"]) for i in LAWS.values())
    if not isinstance(kind, str):
        raise ConfigError(f"{source}: [controller] needs kind = one of {kinds}, got {kind!r}")
    try:
        cls = law_class(kind)
    except HauvError:
        raise ConfigError(f"{source}: [controller] kind = {kind!r} is unknown; allowed: {kinds}") from None
    return _build(cls, table, f"[controller] of {source}")


def _imported_law(path: str, args, source: str, allow_import: bool):
    """The law `module:attribute(**args)` names, checked to be a law."""
    if not allow_import:
        raise ConfigError(f"{source}: controller = {path!r} names a law of your own to import, which runs that "
                          "module's code; allow it with allow_import=True (on the command line: --allow-import)")
    module, sep, name = path.partition(":")
    if not sep or not module or not name:
        raise ConfigError(f"{source}: controller = {path!r} is invalid: a law of your own is named "
                          "\"package.module:Class\"; a built-in one is a [controller] table")
    try:
        target = importlib.import_module(module)
        for part in name.split("."):
            target = getattr(target, part)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"{source}: controller = {path!r} cannot be imported: {exc}") from exc
    if not callable(target):
        raise ConfigError(f"{source}: controller = {path!r} is not a class or a function that makes a law")
    law = _build(target, dict(args), f"controller = {path!r} with [controller_args] of {source}")
    if not isinstance(law, LAW_TYPES):
        raise ConfigError(f"{source}: controller = {path!r} made a {type(law).__name__}, not a law "
                          f"({LAW_NAMES})")
    return law


def scenario_table(scenario: Scenario) -> dict:
    """The scenario as a scenario file's tables (what `apply` reads back to an equal
    Scenario): the top-level keys, [vehicle], [[thruster]], [[fault]] and [current], every
    field written out (none left to a default a later hauv might change)."""
    instance("scenario", scenario, Scenario, "a hauv.Scenario")
    table: dict = {k: list(v) if isinstance(v, tuple) else v for k in TOP_KEYS for v in [getattr(scenario, k)]}
    if scenario.factors is not None:
        table["factors"] = dict(scenario.factors)
    table["vehicle"] = dataclasses.asdict(scenario.vehicle)
    # TOML has no null: a field left at None (no rate limit, bounds that follow the mean) is
    # left out, which reads back as None.
    drop_none = lambda d: {k: list(v) if isinstance(v, tuple) else v for k, v in d.items() if v is not None}  # noqa: E731
    table["thruster"] = [{**drop_none({f.name: getattr(t, f.name) for f in dataclasses.fields(t) if f.name != "curve"}),
                          **({} if t.curve is None else {"curve": t.curve._file_table()})}
                         for t in scenario.thrusters.thrusters]
    if scenario.faults:
        # A loss known after a delay writes no kind and no detection (the defaults), so its
        # table is what it always was.
        table["fault"] = [{**{k: v for k, v in drop_none(dataclasses.asdict(f)).items()
                              if (k, v) not in (("kind", "loss"), ("detection", "delay"))},
                           **({"known_after": "never"} if f.known_after is None and f.detection == "delay" else {})}
                          for f in scenario.faults]
    if not scenario.sensors.is_perfect:
        table["sensors"] = _sensors_table(scenario.sensors)
    if scenario.estimator is not None:
        table["estimator"] = _estimator_table(scenario.estimator)
    if isinstance(scenario.current, MeasuredCurrent):
        t, vx, vy = (a.tolist() for a in scenario.current._series())
        table["current"] = {"kind": "measured", "t": t, "vx": vx, "vy": vy}
    else:
        table["current"] = drop_none(dataclasses.asdict(scenario.current))
    return table


def controller_table(law) -> dict:
    """A built-in law as a scenario file's [controller] table: its kind and every parameter."""
    if not isinstance(getattr(law, "_info", None), dict) or law._info.get("kind") not in LAWS:
        raise HauvTypeError(f"law must be a built-in law (hauv.SlidingMode, hauv.PD, ...), got {type(law).__name__}: "
                            "files record built-in laws only (save a law of your own's numbers with to_pandas())")
    return {"kind": law._info["kind"],
            **{k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(law).items()}}


def json_safe(obj: Any) -> Any:
    """obj with NaN and infinities as None and numpy scalars/arrays as Python values, so
    that the JSON is standard (a diverged run's metrics are NaN)."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy scalar or array
        return json_safe(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_json(path, obj: Any) -> None:
    """obj as standard JSON (see json_safe) in the file `path`."""
    Path(path).write_text(json.dumps(json_safe(obj), indent=2, allow_nan=False) + "\n")


def _preset(table: dict, presets: dict, where: str, source: str):
    name = table.get("preset", "paper")
    if not isinstance(name, str) or name not in presets:
        raise ConfigError(f"{source}: {where} preset = {name!r} is unknown; allowed: {', '.join(map(repr, presets))}")
    return presets[name]()


def apply(base: Scenario, config: Mapping, source: str, current: Mapping = (), **overrides) -> Scenario:
    """`base` changed by a loaded scenario file, then by `current` (fields of hauv.Current)
    and `overrides` (top-level scenario fields), in that order; `extra_faults` in overrides
    are added to the file's (or base's) faults."""
    instance("base", base, Scenario, "a hauv.Scenario")
    instance("config", config, Mapping, "a loaded scenario file (a mapping)")
    instance("current", current, (Mapping, tuple), "a mapping of hauv.Current fields")
    current = dict(current)
    for name in ("vehicle", "thrusters", "current"):
        if name in config and not isinstance(config[name], Mapping):
            raise ConfigError(f"{source}: {name!r} must be a table ([{name}]), got {config[name]!r}")
    for name in ("thruster", "fault"):
        if name in config and (not isinstance(config[name], (list, tuple))
                               or not all(isinstance(t, Mapping) for t in config[name])):
            raise ConfigError(f"{source}: {name!r} must be an array of tables ([[{name}]])")
    changes = {k: config[k] for k in (*TOP_KEYS, "factors") if k in config}
    if "vehicle" in config:
        table = dict(config["vehicle"])
        preset = _preset(table, VEHICLE_PRESETS, "[vehicle]", source)
        table.pop("preset", None)
        changes["vehicle"] = _build(VehicleParams, {**dataclasses.asdict(preset), **table}, f"[vehicle] of {source}")
        # A preset is the whole vehicle: its thrusters come with it unless the file gives
        # its own (a BlueROV2's hull with the paper's 100 N thrusters overstated what it holds).
        if "preset" in config["vehicle"] and "thrusters" not in config and "thruster" not in config:
            changes["thrusters"] = _preset(dict(config["vehicle"]), LAYOUT_PRESETS, "[vehicle]", source)
    if "thrusters" in config:
        table = dict(config["thrusters"])
        if "preset" in table:
            if len(table) > 1:
                raise ConfigError(f"{source}: [thrusters] takes either a preset or {', '.join(_SYMMETRIC)}")
            changes["thrusters"] = _preset(table, LAYOUT_PRESETS, "[thrusters]", source)
        else:
            changes["thrusters"] = _build(ThrusterLayout, table, f"[thrusters] of {source}")
    if "thruster" in config:
        ts = [_build(Thruster, _with_curve(t, f"[[thruster]] number {i + 1} of {source}"),
                     f"[[thruster]] number {i + 1} of {source}") for i, t in enumerate(config["thruster"])]
        changes["thrusters"] = _build(ThrusterLayout.from_thrusters, {"thrusters": ts}, f"the [[thruster]] tables of {source}")
    if "fault" in config:
        never = {"known_after": None}

        def detector(f: dict, where: str) -> dict:
            # A table {threshold, hold} is a hauv.ResidualDetector.
            d = f.get("detection")
            return {"detection": _build(ResidualDetector, d, f"{where}: detection")} if isinstance(d, dict) else {}

        changes["faults"] = tuple(
            _build(ThrusterFault, {**f, **(never if f.get("known_after") == "never" else {}),
                                   **detector(f, f"[[fault]] number {i + 1} of {source}")},
                   f"[[fault]] number {i + 1} of {source}")
            for i, f in enumerate(config["fault"]))
    if "sensors" in config:
        changes["sensors"] = _sensors(instance("[sensors]", config["sensors"], Mapping, "a table"), source)
    if "estimator" in config:
        changes["estimator"] = _estimator(instance("[estimator]", config["estimator"], Mapping, "a table"), source)
    table = dict(config.get("current", {}))
    if table.get("kind") == "measured":
        if current:
            raise ConfigError(f"{source}: a measured [current] takes no current options ({', '.join(current)})")
        changes["current"] = _measured(table, source)
    elif table.pop("kind", "gauss_markov") != "gauss_markov":
        raise ConfigError(f"{source}: [current] kind = {config['current']['kind']!r} is unknown; allowed: "
                          "'gauss_markov' (the default) or 'measured'")
    elif isinstance(base.current, MeasuredCurrent) and not table and not current:
        changes["current"] = base.current
    else:
        start = {} if isinstance(base.current, MeasuredCurrent) else dataclasses.asdict(base.current)
        fields = {k: v for k, v in start.items() if k not in _DERIVED_CURRENT_FIELDS}
        fields.update(table)
        fields.update(current)
        changes["current"] = _build(Current, fields, f"the current ({source})")
    extra_faults = overrides.pop("extra_faults", ())
    if not isinstance(extra_faults, (list, tuple)):
        raise HauvTypeError(f"extra_faults must be a tuple of hauv.ThrusterFault, got {type(extra_faults).__name__}")
    extra_faults = tuple(extra_faults)
    changes.update(overrides)
    if extra_faults:
        changes["faults"] = tuple(changes.get("faults", base.faults)) + extra_faults
    return _build(base.replace, changes, f"the scenario ({source})")


__all__ = ["ConfigError", "load", "check", "apply", "controller", "scenario_table", "controller_table", "json_safe",
           "write_json", "TOP_KEYS"]
