"""The `hauv` command line: reproduce the paper's results, simulate one run, or run a
Monte Carlo robustness study.

Subcommands are registered in `add_subcommands`; the scenario and controller options are
shared through `add_scenario_options`, `scenario_from_args` and `controller_from_args`.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import os
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Optional, Sequence

import numpy as np

from .. import _validate as validate
from .. import io as config
from ..io import json_safe, write_json
from .._optional import require
from .._version import __version__
from ..engines.simulation import simulate
from ..errors import ConfigError, HauvError
from ..model.control import LAWS
from ..model.control import law_class as control_law_class
from ..model.faults import RandomFault, ThrusterFault
from ..model.metrics import METRIC_NAMES
from ..model.scenario import Scenario
from ..model.thrusters import ALLOCATION_METHODS


class UsageError(Exception):
    """Options that cannot be carried out: a missing optional dependency, an unreachable
    Dask scheduler."""


BASE_SCENARIOS = {"simulation": Scenario.paper_simulation, "experiment": Scenario.paper_experiment}
# --controller takes a law's short name or its kind.
CONTROLLERS = tuple(dict.fromkeys([i["short"] for i in LAWS.values()] + [i["kind"] for i in LAWS.values()]))


def _law_options() -> dict:
    """Each command-line option of the built-in laws' parameters (from the core's
    definitions, `hauv.control.LAWS`): dest -> (the parameter, the laws that take it)."""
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
            g.add_argument(f"--{p['option']}", dest=dest, action="store_true", help=f"{laws}: {p['doc']}")
# hauv montecarlo keeps about this many states per run for the watch circle.
WATCH_CIRCLE_SAMPLES = 200
WATCH_CIRCLE_BUDGET = 2_000_000
SCHEDULER_TIMEOUT_S = 5.0

# --- shared options ---------------------------------------------------------------------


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
    g.add_argument("--config", metavar="FILE.toml", type=Path,
                   help="TOML file overriding the base scenario: top-level keys duration, dt, start, target, "
                        "uncertainty; [vehicle] with hauv.VehicleParams fields or preset = 'bluerov2_heavy'; "
                        "[[thruster]] tables with hauv.Thruster fields (x, y, angle_deg, forward_max, reverse_max, "
                        "time_constant, rate_limit), or [thrusters] with theta_deg, d_f, d_s, limit or a preset; "
                        "[[fault]] tables with hauv.ThrusterFault fields; [current] with hauv.Current fields "
                        "(see hauv.config)")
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
    add_law_options(g)
    g = parser.add_argument_group("thruster failures")
    g.add_argument("--fault", nargs=2, action="append", metavar=("THRUSTER", "AT_S"),
                   help="thruster THRUSTER (index from 0, as in hauv.ThrusterFault) fails at AT_S s; may be repeated")
    g.add_argument("--fault-remaining", type=float, metavar="FRACTION",
                   help="fraction of its limits a failed thruster keeps (default 0: dead)")
    g.add_argument("--fault-known-after", type=float, metavar="S",
                   help="seconds after the failure from which the allocator knows of it (default 0.5)")
    g.add_argument("--fault-never-known", action="store_true",
                   help="the allocator never learns of failures")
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
                          known_after=_known_after(args))
            for i, at in args.fault)
    return config.apply(base, cfg, source, current, **top)


def _check_fault_options(args: argparse.Namespace, given: bool) -> None:
    """The failure's options describe a --fault or --random-fault; alone they would be ignored."""
    if not given:
        for option in ("fault_remaining", "fault_known_after", "fault_never_known"):
            if getattr(args, option) not in (None, False):
                raise UsageError(f"--{option.replace('_', '-')} describes a failure: give --fault "
                                 "(or, for hauv montecarlo, --random-fault) with it")
    if args.fault_never_known and args.fault_known_after is not None:
        raise UsageError("--fault-never-known and --fault-known-after contradict each other")


def _remaining(args: argparse.Namespace) -> float:
    return 0.0 if args.fault_remaining is None else args.fault_remaining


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
    """The law of the --config file's [controller] table, or None."""
    return config.controller(_file(args), str(args.config)) if args.config else None


def controller_names(args: argparse.Namespace) -> list:
    """The controllers to run, in the order given, each once: --controller's, else the
    file's [controller], else the paper's SMC."""
    given = args.controller if isinstance(args.controller, list) else [args.controller] if args.controller else []
    if given:
        return list(dict.fromkeys(given))
    law = file_controller(args)
    return [law._info["short"] if law is not None else "smc"]


def controller_from_args(args: argparse.Namespace, kind: Optional[str] = None):
    """The law `kind` (default: the only one `controller_names` gives) with the gains
    the options give; the --config file's [controller] is the base when it is that law."""
    kind = kind or controller_names(args)[0]
    cls = control_law_class(kind)
    base = file_controller(args)
    changes = {}
    for dest, (p, infos) in LAW_OPTIONS.items():
        value = getattr(args, dest)
        if any(i["name"] == cls.__name__ for i in infos) and value not in (None, False):
            changes[p["name"]] = tuple(value) if p["kind"] == "axes" else not p["default"]
    law = base if isinstance(base, cls) else cls()
    return dataclasses.replace(law, **changes)


def check_controller_options(args: argparse.Namespace, kinds) -> None:
    """Refuse gains for controllers that are not run (--kp with only the SMC, say)."""
    run = {control_law_class(k).__name__ for k in kinds}
    for dest, (p, infos) in LAW_OPTIONS.items():
        if getattr(args, dest) not in (None, False) and not any(i["name"] in run for i in infos):
            owners = ", ".join(f"--controller {i['short']}" for i in infos)
            raise UsageError(f"--{p['option'].replace('_', '-')} is an option of {owners}, "
                             f"which is not run here (controllers: {', '.join(kinds)})")


def controller_spec(controller) -> dict:
    """A controller as plain data for JSON: its kind and gains."""
    return {"kind": type(controller).__name__, **dataclasses.asdict(controller)}


def format_metrics(metrics: dict) -> str:
    width = max(map(len, METRIC_NAMES))
    return "\n".join(f"  {name.ljust(width)}  {metrics[name]:.6g}" for name in METRIC_NAMES)


def format_sweep_summary(results) -> str:
    """The table `hauv montecarlo` prints: percentiles and max of every metric per
    controller (over the runs that did not diverge), then failure rate and speed."""
    summaries = {name: res.summary() for name, res in results.items()}
    mw, cw = max(map(len, METRIC_NAMES)), max(len("controller"), *map(len, results))
    cols = ("p5", "p50", "p95", "max")
    lines = [f"  {'metric'.ljust(mw)}  {'controller'.ljust(cw)}" + "".join(f"{c:>11}" for c in cols)]
    for metric in METRIC_NAMES:
        for i, (name, summary) in enumerate(summaries.items()):
            row = summary[metric]
            lines.append(f"  {(metric if i == 0 else '').ljust(mw)}  {name.ljust(cw)}"
                         + "".join(f"{row[c]:>11.4g}" for c in cols))
    lines.append("")
    lines.append(f"  {'controller'.ljust(cw)}  {'failure rate':>12}  {'diverged':>12}  {'elapsed':>9}  {'runs/s':>9}")
    for name, res in results.items():
        diverged = int(res.metrics["diverged"].sum())
        lines.append(f"  {name.ljust(cw)}  {100 * res.failure_rate:>11.2f}%  {f'{diverged}/{res.runs}':>12}  "
                     f"{res.elapsed_s:>8.2f}s  {res.runs / res.elapsed_s:>9.0f}")
    return "\n".join(lines)


# --- subcommands ------------------------------------------------------------------------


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


def cmd_reproduce(args: argparse.Namespace) -> int:
    from ..paper.claims import format_table
    from ..paper.reproduce import FIGURES, reproduce

    start = time.perf_counter()
    out = output_dir(args.out)
    metrics = reproduce(out, seed=args.seed, progress=not args.no_progress)
    print(f"Paper (Section IV) vs hauv, seed {args.seed}:\n")
    print(format_table(metrics["paper_comparison"]))
    print(f"\nwrote to {out.resolve()}/ in {time.perf_counter() - start:.1f} s:")
    for name in FIGURES + ("metrics.json",):
        print(f"  {name}")
    return 0


def cmd_simulate(args: argparse.Namespace) -> int:
    check_controller_options(args, controller_names(args))
    if args.out is None and args.format is not None:
        raise UsageError("--format applies to the files --out writes: give --out DIR too")
    scenario, controller = scenario_from_args(args), controller_from_args(args)
    out = None if args.out is None else output_dir(args.out)
    run = simulate(scenario, controller, allocation=args.allocation, seed=args.seed)
    print(f"{type(controller).__name__}, allocation {args.allocation!r}, seed {args.seed}, "
          f"{scenario.steps} steps of {scenario.dt:g} s{' (DIVERGED)' if run.diverged else ''}:")
    print(f"  scenario: {scenario.describe()}")
    print(format_metrics(run.metrics))
    if out is None:
        return 0
    from ..plotting import plot_run, save

    fmt = args.format or "csv"
    table = out / f"run.{fmt}"
    df = run.to_pandas()
    if fmt == "csv":
        df.to_csv(table)
    else:
        df.to_parquet(table)
    write_json(out / "metrics.json", {
        "metrics": run.metrics, "diverged": run.diverged, "seed": run.seed, "allocation": run.allocation,
        "controller": controller_spec(controller), "scenario": dataclasses.asdict(scenario),
    })
    save(plot_run(run), out / "run.png")
    print(f"wrote {table}, {out / 'metrics.json'}, {out / 'run.png'}")
    return 0


def _connect(address: str):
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


def cmd_montecarlo(args: argparse.Namespace) -> int:
    from .._validate import count
    from .._validate import seed as check_seed
    from ..engines.montecarlo import compare

    names = controller_names(args)
    check_controller_options(args, names)
    scenario = scenario_from_args(args)
    controllers = {name: controller_from_args(args, name) for name in names}
    # Check every number before connecting to a cluster or starting minutes of work.
    runs = count("runs", args.runs, 1)
    check_seed(args.seed)
    threads = None if args.threads is None else count("threads", args.threads, 1)
    if args.keep_every is None:
        # About WATCH_CIRCLE_SAMPLES states per run, fewer for huge sweeps so that the kept
        # paths stay near WATCH_CIRCLE_BUDGET states (~100 MB) in all.
        per_run = max(2, min(WATCH_CIRCLE_SAMPLES, WATCH_CIRCLE_BUDGET // runs))
        keep_every = max(1, scenario.steps // per_run)
    else:
        keep_every = count("keep_every", args.keep_every, 0) or None
    random_fault = None
    if args.random_fault:
        random_fault = RandomFault(at=tuple(args.random_fault), remaining=_remaining(args),
                                   known_after=_known_after(args))
    out = output_dir(args.out)

    start = time.perf_counter()
    client = _connect(args.scheduler) if args.scheduler else None
    try:
        results = compare(scenario, controllers, runs=runs, seed=args.seed, allocation=args.allocation,
                          threads=threads, client=client, progress=not args.no_progress, keep_every=keep_every,
                          random_fault=random_fault)
    finally:
        if client is not None:
            client.close()
    swept = time.perf_counter()
    print(f"Monte Carlo: {runs} runs per controller of {scenario.steps} steps of {scenario.dt:g} s, seed {args.seed}, "
          f"allocation {args.allocation!r}, uncertainty ±{100 * scenario.uncertainty:g} %"
          + (f", on {args.scheduler}" if args.scheduler else ""))
    print(f"scenario: {scenario.describe()}\n")
    print(format_sweep_summary(results), flush=True)

    from ..plotting import plot_error_vs_factors, plot_error_vs_fault, plot_montecarlo, plot_watch_circle, save

    df = results.to_pandas().reset_index()  # columns controller and run, then run_seed, metrics, factors
    df.to_parquet(out / "runs.parquet", index=False)
    df.to_csv(out / "runs.csv", index=False)
    options = {
        "runs": runs, "seed": args.seed, "allocation": args.allocation, "keep_every": keep_every,
        "threads": threads, "scheduler": args.scheduler, "base_scenario": args.scenario,
        "random_fault": None if random_fault is None else dataclasses.asdict(random_fault),
        "config": None if args.config is None else str(args.config),
    }
    write_json(out / "summary.json", {
        "controllers": {
            name: {"controller": controller_spec(res.controller), **res.summary(),
                   "elapsed_s": res.elapsed_s, "runs_per_s": res.runs / res.elapsed_s}
            for name, res in results.items()
        },
        "scenario": dataclasses.asdict(scenario),
        "options": options,
        "hauv_version": __version__,
    })
    figures = {"ecdf.png": functools.partial(plot_montecarlo, results),
               "watch_circle.png": functools.partial(plot_watch_circle, results)}
    figures.update({f"error_vs_factors_{name}.png": functools.partial(plot_error_vs_factors, res)
                    for name, res in results.items()})
    if random_fault is not None:
        figures.update({f"error_vs_fault_{name}.png": functools.partial(plot_error_vs_fault, res)
                        for name, res in results.items()})
    for file, make in figures.items():
        save(make(), out / file)
    print(f"\nwrote to {out.resolve()}/ (sweeps {swept - start:.1f} s, then files and figures "
          f"{time.perf_counter() - swept:.1f} s):")
    for file in ("runs.parquet", "runs.csv", "summary.json", *figures):
        print(f"  {file}")
    return 0


def _capability_vehicle(args: argparse.Namespace) -> Scenario:
    """The vehicle, thrusters, current statistics and uncertainty a capability study uses:
    --preset's, then --vehicle's file."""
    base = Scenario(vehicle=config.VEHICLE_PRESETS[args.preset](), thrusters=config.LAYOUT_PRESETS[args.preset]())
    if args.vehicle is None:
        return base
    return config.apply(base, config.load(args.vehicle), str(args.vehicle))


def _failed_option(value: str):
    """--failed: "all", "none" or a thruster index."""
    if value in ("all", "none"):
        return "all" if value == "all" else None
    try:
        return int(value)
    except ValueError:
        raise UsageError(f"--failed {value!r} is invalid: must be 'all', 'none' or a thruster index") from None


def cmd_capability(args: argparse.Namespace) -> int:
    from ..engines.capability import capability
    from ..plotting import plot_capability, save

    sc = _capability_vehicle(args)
    given = config.load(args.vehicle) if args.vehicle else {}
    if given.get("fault"):
        # A file's failures would otherwise be dropped without a word.
        raise UsageError(f"{args.vehicle}: [[fault]] tables do not apply to hauv capability, which fails each "
                         "thruster in turn itself (see --failed); remove them from the file")
    if args.method == "static":
        for name in ("controller", "allocation", "runs", "radius", "duration", "seed", "threads"):
            if getattr(args, name) is not None:
                raise UsageError(f"--{name} applies to --method simulate only")
    if not 0.1 <= args.direction_step <= 180:  # also refuses NaN
        raise UsageError(f"--direction-step {args.direction_step:g} is invalid: must be in [0.1, 180] deg")
    out = output_dir(args.out)
    common = dict(vehicle=sc.vehicle, thrusters=sc.thrusters, directions_deg=np.arange(0.0, 360.0, args.direction_step),
                  method=args.method, margin=args.margin, failed=_failed_option(args.failed), progress=not args.no_progress)
    if args.max_speed is not None:
        common["max_speed"] = args.max_speed
    if args.tolerance is not None:
        common["tolerance"] = args.tolerance
    start = time.perf_counter()
    if args.method == "static":
        # Both allocations: the gap between them is what saturation-aware allocation buys.
        caps = {alloc: capability(allocation=alloc, **common) for alloc in ("exact", "clip")}
    else:
        controller = control_law_class(args.controller or "smc")()
        runs = 100 if args.runs is None else args.runs
        allocation = args.allocation or "exact"
        caps = {allocation: capability(
            allocation=allocation, controller=controller, runs=runs,
            radius=1.0 if args.radius is None else args.radius,
            duration=(sc.duration if "duration" in given else 60.0) if args.duration is None else args.duration, dt=sc.dt, uncertainty=sc.uncertainty,
            current=sc.current, seed=0 if args.seed is None else args.seed, threads=args.threads, **common)}
    elapsed = time.perf_counter() - start
    for cap in caps.values():
        print(cap.format_numbers())
    pd = require("pandas", "to_pandas")

    table = pd.concat({alloc: cap.to_pandas() for alloc, cap in caps.items()}, names=["allocation"])
    table.to_csv(out / "capability.csv")
    write_json(out / "capability.json", json_safe({
        "envelopes": {alloc: cap.to_dict() for alloc, cap in caps.items()},
        "vehicle": dataclasses.asdict(sc.vehicle),
        "thrusters": [dataclasses.asdict(t) for t in sc.thrusters.thrusters],
        "source": args.vehicle or f"preset {args.preset}", "elapsed_s": elapsed, "hauv_version": __version__,
    }))
    figures = {"capability.png": plot_capability({next(iter(caps)): next(iter(caps.values()))})}
    if len(caps) > 1:
        figures["capability_exact_vs_clip.png"] = plot_capability(caps, failures=False)
    for name, fig in figures.items():
        save(fig, out / name)
    print(f"wrote to {out.resolve()}/ in {elapsed:.1f} s (envelopes): capability.csv, capability.json, "
          + ", ".join(figures))
    return 0


def _add_vehicle_options(p, file_help: str, what: str) -> None:
    """--vehicle FILE and --preset, which `_capability_vehicle` reads."""
    g = p.add_argument_group("vehicle")
    g.add_argument("--vehicle", metavar="FILE.toml", help=file_help)
    g.add_argument("--preset", choices=tuple(config.VEHICLE_PRESETS), default="paper",
                   help=what + " the file starts from (default %(default)s)")


def _add_capability(sub) -> None:
    p = sub.add_parser(
        "capability", help="capability envelope: the strongest current held, per direction, intact and failed",
        description="The strongest current the vehicle can hold its station in, per direction relative to the bow "
                    "(toward starboard), intact and with each single thruster failed (DNV-ST-0111 style, current "
                    "in place of wind). Static: the thrusters' limits against the holding force (exact and clip "
                    "allocation). Simulate: a Monte Carlo of the closed loop at each probed speed.")
    _add_vehicle_options(p, "a vehicle file ([vehicle], [[thruster]], [current], ...)", "the vehicle and thrusters")
    g = p.add_argument_group("envelope")
    g.add_argument("--method", choices=("static", "simulate"), default="static", help="default %(default)s")
    g.add_argument("--direction-step", type=float, default=10.0, metavar="DEG",
                   help="directions 0, step, ... below 360 deg (default %(default)g)")
    g.add_argument("--margin", type=float, default=0.0, help="fraction of every thruster limit held in reserve")
    g.add_argument("--max-speed", type=float, metavar="M/S", help="largest speed probed (default 3)")
    g.add_argument("--tolerance", type=float, metavar="M/S",
                   help="bisection tolerance (default 1e-4 static, 0.01 simulate)")
    g.add_argument("--failed", default="all", metavar="all|none|I",
                   help="single failures to compute: all (default), none, or one thruster index")
    g = p.add_argument_group("simulate only")
    g.add_argument("--controller", choices=CONTROLLERS, help="default smc")
    g.add_argument("--allocation", choices=("exact", "clip"),
                   help="default exact (static computes both)")
    g.add_argument("--runs", type=int, help="Monte Carlo runs per probe (default 100)")
    g.add_argument("--radius", type=float, metavar="M", help="p95 of the max position error allowed (default 1)")
    g.add_argument("--duration", type=float, metavar="S", help="run length (default: the --vehicle file's duration, else 60)")
    g.add_argument("--seed", type=int, help="default 0")
    g.add_argument("--threads", type=int)
    g = p.add_argument_group("output")
    g.add_argument("--out", required=True, metavar="DIR",
                   help="directory for capability.png, capability.json and capability.csv")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_capability)


def cmd_design(args: argparse.Namespace) -> int:
    from ..engines import design

    base = _capability_vehicle(args)
    # The file's uncertainty is the design's unless --uncertainty says otherwise.
    uncertainty = base.uncertainty if args.uncertainty is None else args.uncertainty
    env = design.Envelope(max_position_error=args.max_position_error, max_heading_error_deg=args.max_heading_error,
                          max_speed=args.max_speed, max_yaw_rate=args.max_yaw_rate)
    g = design.switching_gain(uncertainty=uncertainty, current_speed_max=args.current_speed_max,
                              current_feedforward=not args.no_feedforward, envelope=env, lam=tuple(args.lam),
                              phi=tuple(args.phi), vehicle=base.vehicle)
    # Every input is checked before anything is printed.
    checks = [None] + ([validate.triple("check", tuple(args.check))] if args.check else [])
    for beta in checks[1:]:
        g.law(beta)  # its range, before anything is printed
    seed = validate.seed(args.seed)
    validate.count("samples", args.samples, 1, 1_000_000)
    ff = "measured (feed-forward)" if g.current_feedforward else "unmeasured"
    print(f"switching gain (Eq. 47) for +-{g.uncertainty:.0%} uncertainty, current <= {g.current_speed_max:g} m/s "
          f"{ff}, |e_xy| <= {env.max_position_error:g} m, |e_psi| <= {env.max_heading_error_deg:g} deg, "
          f"|(u, v)| <= {env.max_speed:g} m/s, |r| <= {env.max_yaw_rate:g} rad/s, Lambda = {_fmt_triple(g.lam)}, "
          f"phi = {_fmt_triple(g.phi)}")
    print(g.table())
    # The most force each axis can get from the thrusters, the others left free: a separable
    # linear programme, each thruster at whichever of its limits pushes that axis more.
    t, hi, lo = base.thrusters.matrix(), base.thrusters.forward_max, -base.thrusters.reverse_max
    most = np.maximum(t * hi, t * lo).sum(axis=1)
    # beta's x and y act in the earth frame, so at some heading along either body axis.
    most[:2] = most[:2].min()
    for axis, b, m, unit in zip(("x", "y", "psi"), g.beta, most, ("N", "N", "N m")):
        if b > m:
            print(f"note: beta_{axis} = {b:.4g} {unit} exceeds the {m:.4g} {unit} the thrusters can give on that "
                  "axis at most: the law would saturate them, and the bound's premise fails")
    for beta in checks:
        print(g.check(beta, samples=args.samples, seed=seed))
    return 0


def _fmt_triple(v) -> str:
    return "(" + ", ".join(f"{x:g}" for x in v) + ")"


def _add_design(sub) -> None:
    p = sub.add_parser(
        "design", help="switching gain of the sliding-mode law (Eq. 47) with its terms and a counterexample search",
        description="The smallest per-axis switching gain beta for which the proof's Lyapunov function "
                    "V = 1/2 s^T M_E s decreases outside the boundary layer, for every plant within "
                    "+-uncertainty, every current up to --current-speed-max and every state of the envelope; "
                    "prints the terms it is made of (N for x and y, N m for psi) and searches the envelope for "
                    "a state where V rises, with the designed beta and with --check's.")
    _add_vehicle_options(p, "a vehicle file (its [vehicle] table is the nominal model)", "the vehicle")
    g = p.add_argument_group("what the gain must cover")
    g.add_argument("--uncertainty", type=float,
                   help="+- fraction per parameter (default: the --vehicle file's uncertainty, else 0.35)")
    g.add_argument("--current-speed-max", type=float, default=0.6, metavar="M/S", help="default %(default)g")
    g.add_argument("--no-feedforward", action="store_true", help="the current is not measured")
    g.add_argument("--max-position-error", type=float, default=0.5, metavar="M", help="default %(default)g")
    g.add_argument("--max-heading-error", type=float, default=30.0, metavar="DEG", help="default %(default)g")
    g.add_argument("--max-speed", type=float, default=0.5, metavar="M/S", help="|(u, v)| (default %(default)g)")
    g.add_argument("--max-yaw-rate", type=float, default=0.5, metavar="RAD/S", help="default %(default)g")
    g = p.add_argument_group("law and check")
    g.add_argument("--lam", type=float, nargs=3, default=(7.0, 7.0, 10.0), metavar=("X", "Y", "PSI"),
                   help="Lambda (default 7 7 10)")
    g.add_argument("--phi", type=float, nargs=3, default=(0.1, 0.1, 0.1), metavar=("X", "Y", "PSI"),
                   help="boundary-layer widths (default 0.1 0.1 0.1)")
    g.add_argument("--check", type=float, nargs=3, metavar=("X", "Y", "PSI"),
                   help="also check this beta, e.g. the paper's 0.5 0.5 0.5")
    g.add_argument("--samples", type=int, default=20000, help="states searched per check (default %(default)s)")
    add_seed_option(g, help="seed of the counterexample search (default 0)")
    p.set_defaults(func=cmd_design)


def _add_montecarlo(sub) -> None:
    p = sub.add_parser(
        "montecarlo", help="run many simulations under random model uncertainty and currents (robustness study)",
        description="Run the scenario many times: each run draws its own plant (every uncertain vehicle "
                    "parameter scaled by a random factor in [1-U, 1+U], see --uncertainty) and its own current, "
                    "and is reduced to its metrics. Several --controller options see the same draws run by run. "
                    "Prints percentiles of each metric and the failure (divergence) rate per controller, and "
                    "writes per-run tables, summary.json and figures to --out. Run i is reproducible on its own: "
                    "'hauv simulate --seed RUN_SEED' with the same scenario options, RUN_SEED from the run_seed "
                    "column of runs.csv.")
    add_scenario_options(p, several_controllers=True)
    g = p.add_argument_group("sweep and output")
    g.add_argument("--runs", type=int, default=1000, metavar="N",
                   help="number of runs (random draws) per controller (default %(default)s)")
    add_seed_option(g, help="seed of the sweep: run i draws from a run seed derived from (seed, i) alone, so "
                            "results do not depend on --threads or --scheduler (default 0)")
    g.add_argument("--threads", type=int, metavar="N",
                   help="threads on this machine (default: every core); with --scheduler, threads per Dask task")
    g.add_argument("--keep-every", type=int, metavar="N",
                   help="keep every N-th step of each run's trajectory for watch_circle.png (default: about "
                        f"{WATCH_CIRCLE_SAMPLES} samples per run, fewer beyond {WATCH_CIRCLE_BUDGET // WATCH_CIRCLE_SAMPLES:,} runs "
                        f"to keep {WATCH_CIRCLE_BUDGET:,} states in all; "
                        "0 = keep none, to save memory on very large sweeps)")
    g.add_argument("--scheduler", metavar="ADDRESS",
                   help="run on a Dask cluster, e.g. tcp://10.0.0.5:8786 (needs pip install 'hauv[distributed]' "
                        f"here and hauv on the workers; gives up after {SCHEDULER_TIMEOUT_S:g} s if unreachable)")
    g.add_argument("--random-fault", type=float, nargs=2, metavar=("FROM_S", "TO_S"),
                   help="give every run one thruster failure, the thruster and the time (uniform in "
                        "[FROM_S, TO_S]) drawn from its run seed; --fault-remaining and --fault-known-after "
                        "apply; writes error_vs_fault_<controller>.png")
    g.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    g.add_argument("--out", required=True, metavar="DIR",
                   help="directory (created if missing) for runs.parquet and runs.csv (one row per controller "
                        "and run: run seed, metrics, diverged, the 13 uncertainty factors), summary.json, "
                        "ecdf.png, watch_circle.png and error_vs_factors_<controller>.png")
    p.set_defaults(func=cmd_montecarlo)


def _add_reproduce(sub) -> None:
    p = sub.add_parser(
        "reproduce", help="rerun the paper's Section IV and compare with what it reports",
        description="Run the paper's four cases (simulation with SMC; experiment with SMC, with PD, and with "
                    "SMC and clip allocation), write figures like the paper's Figs. 5-8, 10 and 11 and "
                    "metrics.json, and print a table of what the paper reports next to hauv's numbers.")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for the figures and metrics.json")
    add_seed_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar or timing on stderr")
    p.set_defaults(func=cmd_reproduce)


def _add_simulate(sub) -> None:
    p = sub.add_parser(
        "simulate", help="simulate one station-keeping run and print its metrics",
        description="Simulate one closed-loop run and print its metrics (position errors in m, heading error "
                    "in deg over the second half of the run, thrust in N). With --out, also write the time "
                    "series, metrics.json and a figure.")
    add_scenario_options(p)
    g = p.add_argument_group("run and output")
    add_seed_option(g)
    g.add_argument("--out", metavar="DIR", help="directory for run.csv/run.parquet, metrics.json and run.png")
    g.add_argument("--format", choices=("csv", "parquet"),
                   help="format of the time series (one row per sample; default csv)")
    p.set_defaults(func=cmd_simulate)


def add_subcommands(sub) -> None:
    """Register every subcommand; a new one (e.g. montecarlo) adds its `_add_...` here."""
    _add_reproduce(sub)
    _add_simulate(sub)
    _add_montecarlo(sub)
    _add_capability(sub)
    _add_design(sub)


class _Parser(argparse.ArgumentParser):
    """argparse's parser, taking "-1e-05" for a number as it takes "-1.5": its own matcher of
    negative numbers knows no exponents and reads "--target 0 0 -1e-05" as a missing value
    followed by an option. (A private attribute; subparsers are made of this class too.)"""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="hauv",
        description="Station keeping of a hovering AUV under ocean current and model uncertainty "
                    "(sliding-mode vs PD control, saturation-aware thrust allocation). "
                    "Run 'hauv COMMAND --help' for a command's options.",
    )
    parser.add_argument("--version", action="version", version=f"hauv {__version__}")
    add_subcommands(parser.add_subparsers(dest="command", metavar="COMMAND", required=True))
    return parser


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the `hauv` script; returns the exit code (2 on bad input)."""
    args = build_parser().parse_args(argv)
    # The command line writes figures to files: Agg, whatever display there is, unless
    # the user chose a backend. (The library itself never chooses one.)
    chose = "matplotlib" not in sys.modules and not os.environ.get("MPLBACKEND")
    if chose:
        os.environ["MPLBACKEND"] = "Agg"
    try:
        return _run(args)
    finally:
        if chose:
            os.environ.pop("MPLBACKEND", None)


def _run(args: argparse.Namespace) -> int:
    """Runs the subcommand `args` chose; its exit code."""
    try:
        code = args.func(args)
        sys.stdout.flush()  # here, so that a closed pipe is answered below, not at exit
        return code
    except BrokenPipeError:
        # The reader left (`hauv simulate | head`): not an error of ours. Point stdout at
        # /dev/null so the interpreter's own flush at exit stays quiet.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141  # 128 + SIGPIPE: what a shell reports for a writer whose pipe closed
    # Bad input, not bugs: hauv's errors name the bad value; anything else keeps its traceback.
    except (HauvError, ConfigError, UsageError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Ctrl-C is the user's choice, not a crash: no traceback, the shell's usual code.
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
