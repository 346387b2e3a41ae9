"""What the subcommands share: the options that describe a run (scenario, law, failures,
allocation) and how they become a Scenario and a law, the vehicle options, --out."""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import re
import tempfile
import threading
from pathlib import Path
from typing import Optional

from .. import io as config
from ..errors import ConfigError
from ..model.control import LAWS
from ..model.control import law_class as control_law_class
from ..model.faults import ThrusterFault
from ..model.metrics import metric_names
from ..model.scenario import Scenario
from ..model.thrusters import ALLOCATION_METHODS


def preload(module: str) -> None:
    """Import `module` in a thread of its own, to have it loaded by the time it is needed:
    for the figures' modules (matplotlib takes a second), started before a sweep, which lets
    go of the GIL while it runs. A failure is left to the import that needs the module, which
    tries again and says what is missing."""

    def load() -> None:
        try:
            importlib.import_module(module)
        except Exception:  # noqa: BLE001
            pass

    threading.Thread(target=load, name=f"preload {module}", daemon=True).start()


class UsageError(Exception):
    """Options that cannot be carried out: a missing optional dependency, an unreachable
    Dask scheduler."""


BASE_SCENARIOS = {"simulation": Scenario.paper_simulation, "experiment": Scenario.paper_experiment}
# --controller takes a law's short name or its kind.
CONTROLLERS = tuple(dict.fromkeys([i["short"] for i in LAWS.values()] + [i["kind"] for i in LAWS.values()]))


def _law_options() -> dict:
    """Each command-line option of the built-in laws' parameters (from the core's
    definitions, `hauv.model.control.LAWS`): dest -> (the parameter, the laws that take it)."""
    options: dict = {}
    for info in LAWS.values():
        for p in info["params"]:
            options.setdefault(p["option"].replace("-", "_"), (p, []))[1].append(info)
    return options


LAW_OPTIONS = _law_options()


def add_law_options(g) -> None:
    """One option per parameter of the built-in laws, derived from their definitions."""
    for dest, (p, infos) in LAW_OPTIONS.items():
        laws = "/".join(i["short"].upper() for i in infos)
        if p["kind"] == "axes":
            defaults = {" ".join(f"{x:g}" for x in q["default"]) for i in infos for q in i["params"]
                        if q["name"] == p["name"]}
            g.add_argument(f"--{p['option'].replace('_', '-')}", dest=dest, type=float, nargs=3, metavar=("X", "Y", "PSI"),
                           help=f"{laws}: {p['doc']}, {p['unit']} (default {' / '.join(sorted(defaults))})")
        else:
            # Both ways (--offset-free / --no-offset-free), so that an option can also turn
            # back what a --config file's [controller] set; left out, the file or default holds.
            positive = p["option"][3:] if p["option"].startswith("no-") else p["option"]
            g.add_argument(f"--{positive}", dest=dest, action=argparse.BooleanOptionalAction, default=None,
                           help=f"{laws}: {p['doc']} (default {'on' if p['default'] else 'off'})")


def add_scenario_options(parser: argparse.ArgumentParser, several_controllers: bool = False) -> None:
    """Options that describe a run: the scenario, the controller and the allocation.
    Applied in this order: --scenario, then --config, then the individual options.
    With `several_controllers`, --controller may be repeated (args.controller is then a
    list, or None when not given)."""
    g = parser.add_argument_group("scenario", "What to simulate. Positions in m, headings in deg (0 = north, 90 = east).")
    g.add_argument("--scenario", choices=sorted(BASE_SCENARIOS), default="simulation",
                   help="base scenario: 'simulation' = paper Figs. 5-8 (60 s, heading 0 -> 90 deg, 0.5 m/s "
                        "current at 60 deg); 'experiment' = paper Fig. 10 (90 s, 0 -> 120 deg, 0.514 m/s at 90 deg). "
                        "Default: %(default)s")
    g.add_argument("--config", metavar="FILE", type=Path,
                   help="TOML file overriding the base scenario: top-level keys duration, dt, start, target, "
                        "uncertainty; [vehicle] with hauv.VehicleParams fields or preset = 'bluerov2_heavy'; "
                        "[[thruster]] tables with hauv.Thruster fields (x, y, angle_deg, forward_max, reverse_max, "
                        "time_constant, rate_limit), or [thrusters] with theta_deg, d_f, d_s, limit or a preset; "
                        "[[fault]] tables with hauv.ThrusterFault fields; [current] with hauv.Current fields; "
                        "[controller] with a law's kind and parameters (see hauv.io). Or a result.parquet hauv "
                        "wrote: its scenario and controller")
    g.add_argument("--duration", type=float, metavar="S", help="length of the run, s")
    g.add_argument("--dt", type=float, metavar="S", help="integration and control step, s (paper: 0.01)")
    g.add_argument("--uncertainty", type=float, metavar="U",
                   help="model uncertainty: each plant parameter scaled by a random factor in [1-U, 1+U] "
                        "(paper: 0.35; 0 = exact model)")
    g.add_argument("--start", type=float, nargs=3, metavar=("X", "Y", "HEADING_DEG"),
                   help="initial position (m north, m east) and heading (deg); the vehicle starts at rest")
    g.add_argument("--target", type=float, nargs=3, metavar=("X", "Y", "HEADING_DEG"),
                   help="position (m, m) and heading (deg) to hold")
    g.add_argument("--current-speed", type=float, metavar="M_PER_S", help="mean current speed, m/s")
    g.add_argument("--current-direction-deg", type=float, metavar="DEG",
                   help="mean direction the current flows towards, deg from north")
    g.add_argument("--constant-current", action="store_true",
                   help="hold the current at its mean (no Gauss-Markov variation)")
    g.add_argument("--current-file", metavar="PATH",
                   help="a measured current (CSV or Parquet with columns t, vx, vy: s and m/s, earth frame), "
                        "linearly interpolated, in place of the Gauss-Markov model (hauv.Current.from_file)")

    g = parser.add_argument_group("sensors", "What the law sees (docs/guides/sensors.md; a --config file's [sensors] "
                                             "and [estimator] tables tune them).")
    g.add_argument("--sensors", choices=("perfect", "bluerov2"),
                   help="'perfect' = the truth at every step (the paper's loop, the default); 'bluerov2' = "
                        "hauv.Sensors(), a BlueROV2-class kit with a DVL")
    g.add_argument("--estimator", choices=("none", "passive", "ekf"),
                   help="what turns the measurements into the state the law uses: 'none' = the latest samples, "
                        "'passive' = hauv.Estimator.passive(), 'ekf' = hauv.Estimator.ekf() (default: none, or "
                        "the --config file's [estimator]; with --sensors bluerov2 and no estimator given, ekf)")

    g = parser.add_argument_group("controller", "How the vehicle is controlled. Gains are per axis (surge, sway, yaw).")
    controller_help = ("the control law: " + ", ".join(f"'{i['short']}' = hauv.{i['name']}" for i in LAWS.values())
                       + " (or its kind, as in a scenario file's [controller] table). Default: smc, or the "
                         "--config file's [controller]")
    if several_controllers:
        g.add_argument("--controller", choices=CONTROLLERS, action="append",
                       help=controller_help + ". Repeat it to compare controllers on the same draws "
                                              "(--controller smc --controller pd)")
    else:
        g.add_argument("--controller", choices=CONTROLLERS, help=controller_help)
    add_allow_import_option(g)
    add_law_options(g)
    g = parser.add_argument_group("thruster failures")
    g.add_argument("--fault", nargs=2, action="append", metavar=("THRUSTER", "AT_S"),
                   help="thruster THRUSTER (index from 0, as in hauv.ThrusterFault) fails at AT_S s; may be repeated")
    g.add_argument("--fault-remaining", type=float, metavar="FRACTION",
                   help="fraction of its limits a failed thruster keeps (default 0: dead)")
    g.add_argument("--fault-kind", choices=("loss", "stuck", "drive_off", "intermittent"),
                   help="what a failed thruster does (hauv.ThrusterFault kind): 'loss' = it keeps "
                        "--fault-remaining of its limits (default), 'stuck' or 'drive_off' = it gives "
                        "--fault-value of full thrust whatever it is asked, 'intermittent' = dead and working "
                        "by turns, period --fault-value s")
    g.add_argument("--fault-value", type=float, metavar="VALUE",
                   help="for --fault-kind stuck or drive_off: the signed fraction of full thrust in [-1, 1]; "
                        "for intermittent: the period in s")
    g.add_argument("--fault-known-after", type=float, metavar="S",
                   help="seconds after the failure from which the allocator knows of it (default 0.5)")
    g.add_argument("--fault-never-known", action="store_true",
                   help="the allocator never learns of failures")
    g.add_argument("--fault-detection", choices=("delay", "residual"),
                   help="how the allocator learns of a failure: 'delay' = --fault-known-after s after it "
                        "(default), 'residual' = when a residual detector sees the thruster give other than "
                        "it is asked (hauv.ResidualDetector: 10 %% of its larger limit for 0.1 s)")
    g = parser.add_argument_group("allocation")
    g.add_argument("--allocation", choices=ALLOCATION_METHODS, default="exact",
                   help="thrust allocation: 'pinv' = pseudo-inverse ignoring limits, 'clip' = pseudo-inverse "
                        "then each thruster clipped to its limit, 'exact' = saturation-aware (delivers the "
                        "commanded force whenever the thrusters can). Default: %(default)s")


def add_seed_option(parser, help: Optional[str] = None) -> None:
    parser.add_argument("--seed", type=int, default=0,
                        help=help or "seed of the random model-uncertainty draw and current; the same seed gives "
                                     "the same run (default 0)")


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The Scenario the options describe: base, then --config, then individual options."""
    base = BASE_SCENARIOS[args.scenario]()
    cfg = _file(args)
    source = f"{args.config} or the options" if args.config else "the options"
    current = {field: getattr(args, option)
               for option, field in (("current_speed", "speed"), ("current_direction_deg", "direction_deg"))
               if getattr(args, option) is not None}
    if args.constant_current:
        current.update(speed_sigma=0.0, direction_sigma_deg=0.0)
    top = {name: getattr(args, name) for name in config.TOP_KEYS if getattr(args, name) is not None}
    _check_fault_options(args, given=bool(args.fault) or bool(getattr(args, "random_fault", None)))
    if args.fault:
        top["extra_faults"] = tuple(
            ThrusterFault(thruster=_thruster_index(i, "--fault"), at=_seconds(at, "--fault"), remaining=_remaining(args),
                          known_after=_known_after(args), **_kind(args))
            for i, at in args.fault)
    top.update(_sensing(args, named_estimator="estimator" in cfg))
    if getattr(args, "current_file", None) is None:
        return config.apply(base, cfg, source, current, **top)
    if current:
        raise UsageError("--current-file takes no --current-speed, --current-direction-deg or --constant-current")
    measured = _build_measured(args.current_file)
    return config.apply(base, cfg, source, **top).replace(current=measured)


def _sensing(args: argparse.Namespace, named_estimator: bool = False) -> dict:
    """--sensors and --estimator as Scenario fields (none given: the file's or the base's;
    --sensors bluerov2 with no estimator named by option or file: the EKF)."""
    from ..model.sensors import Estimator, Sensors

    out: dict = {}
    sensors = getattr(args, "sensors", None)
    estimator = getattr(args, "estimator", None)
    if sensors is not None:
        out["sensors"] = Sensors.perfect() if sensors == "perfect" else Sensors()
        if estimator is None and sensors == "bluerov2" and not named_estimator:
            estimator = "ekf"
    if estimator is not None:
        out["estimator"] = {"none": None, "passive": Estimator.passive(), "ekf": Estimator.ekf()}[estimator]
    return out


def _build_measured(path: str):
    """--current-file's record, or a UsageError saying what is wrong with it."""
    from ..model.measured_current import MeasuredCurrent

    try:
        return MeasuredCurrent.from_file(path)
    except FileNotFoundError as exc:
        raise UsageError(f"--current-file {path!r}: no such file") from exc


def _check_fault_options(args: argparse.Namespace, given: bool) -> None:
    """The failure's options describe a --fault or --random-fault; alone they would be ignored."""
    if not given:
        for option in ("fault_remaining", "fault_known_after", "fault_never_known", "fault_kind", "fault_value",
                       "fault_detection"):
            if getattr(args, option) not in (None, False):
                raise UsageError(f"--{option.replace('_', '-')} describes a failure: give --fault "
                                 "(or, for hauv montecarlo, --random-fault) with it")
    if args.fault_never_known and args.fault_known_after is not None:
        raise UsageError("--fault-never-known and --fault-known-after contradict each other")
    if args.fault_detection == "residual" and (args.fault_never_known or args.fault_known_after is not None):
        raise UsageError("--fault-detection residual learns when its detector says: it takes no "
                         "--fault-known-after or --fault-never-known")


def _remaining(args: argparse.Namespace) -> float:
    return 0.0 if args.fault_remaining is None else args.fault_remaining


def _kind(args: argparse.Namespace) -> dict:
    """--fault-kind and --fault-value as ThrusterFault's and RandomFault's kind and value."""
    kind = args.fault_kind or "loss"
    if kind == "loss" and args.fault_value is not None:
        raise UsageError("--fault-value is for --fault-kind stuck, drive_off or intermittent (a loss has --fault-remaining)")
    if kind != "loss" and args.fault_value is None:
        raise UsageError(f"--fault-kind {kind} needs --fault-value")
    if kind != "loss" and args.fault_remaining is not None:
        raise UsageError(f"--fault-remaining is for a loss, not --fault-kind {kind}")
    detection = {} if args.fault_detection in (None, "delay") else {"detection": args.fault_detection}
    return detection if kind == "loss" else {"kind": kind, "value": args.fault_value, **detection}


def _known_after(args: argparse.Namespace) -> Optional[float]:
    if args.fault_never_known:
        return None
    return 0.5 if args.fault_known_after is None else args.fault_known_after


def _thruster_index(value: str, option: str) -> int:
    """A thruster index (from 0) as typed: digits only, as hauv.ThrusterFault takes an int
    and refuses 1.0."""
    if not re.fullmatch(r"[0-9]+", value.strip()):
        raise ConfigError(f"{option}: thruster {value!r} is invalid: thruster indices are whole numbers from 0")
    return int(value)


def _seconds(value: str, option: str) -> float:
    """A time in s as typed."""
    try:
        return float(value)
    except ValueError:
        raise ConfigError(f"{option}: time {value!r} is invalid: must be a number of seconds") from None


def _file(args: argparse.Namespace) -> dict:
    """The --config file, loaded once."""
    if not hasattr(args, "_loaded_config"):
        args._loaded_config = config.load(args.config) if args.config else {}
    return args._loaded_config


def file_controller(args: argparse.Namespace):
    """The law of the --config file (its [controller] table, or a law of your own it names
    by import path, imported only with --allow-import), or None."""
    if not args.config:
        return None
    return config.controller(_file(args), str(args.config), None, getattr(args, "allow_import", False))


def is_builtin(law) -> bool:
    """Whether `law` is one of hauv's laws (not a law of your own)."""
    return isinstance(getattr(law, "_info", None), dict)


def add_allow_import_option(g) -> None:
    g.add_argument("--allow-import", action="store_true",
                   help="let a --config file name a law of your own by import path (controller = "
                        "\"package.module:Class\", with [controller_args]): importing it runs that module's code")


def controller_names(args: argparse.Namespace) -> list:
    """The controllers to run, in the order given, each once: --controller's, else the
    file's [controller], else the paper's SMC."""
    given = args.controller if isinstance(args.controller, list) else [args.controller] if args.controller else []
    if given:
        return list(dict.fromkeys(given))
    law = file_controller(args)
    if law is not None and not is_builtin(law):
        return [type(law).__name__]  # the --config file's own law, under its class name
    return [law._info["short"] if law is not None else "smc"]


def controller_from_args(args: argparse.Namespace, kind: Optional[str] = None):
    """The law `kind` (default: the only one `controller_names` gives) with the gains
    the options give; the --config file's [controller] is the base when it is that law."""
    kind = kind or controller_names(args)[0]
    base = file_controller(args)
    if kind not in CONTROLLERS:  # the file's own law (controller_names named it)
        return base
    cls = control_law_class(kind)
    changes = {}
    for dest, (p, infos) in LAW_OPTIONS.items():
        value = getattr(args, dest)
        if any(i["name"] == cls.__name__ for i in infos) and value is not None:
            changes[p["name"]] = tuple(value) if p["kind"] == "axes" else value
    law = base if isinstance(base, cls) else cls()
    return dataclasses.replace(law, **changes)


def check_controller_options(args: argparse.Namespace, kinds) -> None:
    """Refuse gains for controllers that are not run (--kp with only the SMC, say)."""
    run = {control_law_class(k).__name__ for k in kinds if k in CONTROLLERS}
    for dest, (p, infos) in LAW_OPTIONS.items():
        value = getattr(args, dest)
        if value is not None and not any(i["name"] in run for i in infos):
            owners = ", ".join(f"--controller {i['short']}" for i in infos)
            typed = p["option"] if p["kind"] == "axes" else ("" if value else "no-") + p["option"].removeprefix("no-")
            raise UsageError(f"--{typed.replace('_', '-')} is an option of {owners}, "
                             f"which is not run here (controllers: {', '.join(kinds)})")


def controller_spec(controller) -> dict:
    """A controller as plain data for JSON: its kind and gains (a law of your own: its
    class, and its fields if it is a dataclass)."""
    if not is_builtin(controller):
        cls = type(controller)
        return {"kind": f"{cls.__module__}:{cls.__qualname__}",
                **(dataclasses.asdict(controller) if dataclasses.is_dataclass(controller) else {})}
    return {"kind": type(controller).__name__, **dataclasses.asdict(controller)}


def format_metrics(metrics: dict) -> str:
    """Every metric the run has (energy and estimation ones too, where it has them)."""
    names = metric_names(metrics)
    width = max(map(len, names))
    return "\n".join(f"  {name.ljust(width)}  {metrics[name]:.6g}" for name in names)


def output_dir(path: str) -> Path:
    """The --out directory, created if missing and checked to be writable before any work
    starts, so that a bad path fails in a second rather than after the runs."""
    if not path.strip():
        raise UsageError("--out '' is invalid: give a directory (use --out . for the current one)")
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as exc:
        raise UsageError(f"--out {path!r} is not a directory hauv can write to: "
                         f"{exc.strerror or exc}") from exc
    return out


def _capability_vehicle(args: argparse.Namespace) -> Scenario:
    """The vehicle, thrusters, current statistics and uncertainty a capability study uses:
    --preset's, then --vehicle's file."""
    base = Scenario(vehicle=config.VEHICLE_PRESETS[args.preset](), thrusters=config.LAYOUT_PRESETS[args.preset]())
    if args.vehicle is None:
        return base
    return config.apply(base, config.load(args.vehicle), str(args.vehicle))


def _add_vehicle_options(p, file_help: str, what: str) -> None:
    """--vehicle FILE and --preset, which `_capability_vehicle` reads."""
    g = p.add_argument_group("vehicle")
    g.add_argument("--vehicle", metavar="FILE.toml", help=file_help)
    g.add_argument("--preset", choices=tuple(config.VEHICLE_PRESETS), default="paper",
                   help=what + " the file starts from (default %(default)s)")


# How long --scheduler waits for a Dask scheduler before it gives up.
SCHEDULER_TIMEOUT_S = 5.0


def connect(address: str):
    """A dask.distributed Client of the scheduler at `address`, or a UsageError saying why not."""
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise UsageError("--scheduler needs dask.distributed, which is not installed; "
                         "install it with: pip install 'hauv[distributed]'") from exc
    try:
        return Client(address, timeout=SCHEDULER_TIMEOUT_S)
    except (OSError, ValueError, TypeError) as exc:  # unreachable (OSError, incl. timeouts) or malformed
        raise UsageError(f"cannot connect to the Dask scheduler at {address!r} "
                         f"(waited up to {SCHEDULER_TIMEOUT_S:g} s): {exc}") from exc
