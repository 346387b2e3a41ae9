"""`hauv capability`: the strongest current held per direction, intact and failed."""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from .. import io as config
from .._optional import require
from .._version import __version__
from ..io import json_safe, write_json
from ._common import (CONTROLLERS, UsageError, _add_vehicle_options, _capability_vehicle, add_allow_import_option,
                      control_law_class, is_builtin, output_dir)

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
        # The file's [controller] unless --controller names another law.
        law = config.controller(given, str(args.vehicle), None, args.allow_import) if args.vehicle else None
        if args.controller is not None or law is None:
            law = control_law_class(args.controller or "smc")()
        controller = law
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
    saved = all(cap.controller is None or is_builtin(cap.controller) for cap in caps.values())
    for alloc, cap in caps.items():  # hauv.load reads each back (files record built-in laws only)
        if saved:
            cap.save(out / f"result_{alloc}.parquet")
    write_json(out / "capability.json", json_safe({
        "envelopes": {alloc: cap.to_dict() for alloc, cap in caps.items()},
        "vehicle": dataclasses.asdict(sc.vehicle),
        # A curve as a scenario file writes it (a preset by name, or its table).
        "thrusters": [{**dataclasses.asdict(t), "curve": None if t.curve is None else t.curve._file_table()}
                      for t in sc.thrusters.thrusters],
        "source": args.vehicle or f"preset {args.preset}", "elapsed_s": elapsed, "hauv_version": __version__,
    }))
    figures = {"capability.png": plot_capability({next(iter(caps)): next(iter(caps.values()))})}
    if len(caps) > 1:
        figures["capability_exact_vs_clip.png"] = plot_capability(caps, failures=False)
    for name, fig in figures.items():
        save(fig, out / name)
    print(f"wrote to {out.resolve()}/ in {elapsed:.1f} s (envelopes): capability.csv, capability.json, "
          + ", ".join([*(f"result_{a}.parquet" for a in caps if saved), *figures]))
    return 0


def add(sub) -> None:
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
    g.add_argument("--controller", choices=CONTROLLERS, help="default smc, or the --vehicle file's law")
    add_allow_import_option(g)
    g.add_argument("--allocation", choices=("exact", "clip"),
                   help="default exact (static computes both)")
    g.add_argument("--runs", type=int, help="Monte Carlo runs per probe (default 100)")
    g.add_argument("--radius", type=float, metavar="M", help="p95 of the max position error allowed (default 1)")
    g.add_argument("--duration", type=float, metavar="S", help="run length (default: the --vehicle file's duration, else 60)")
    g.add_argument("--seed", type=int, help="default 0")
    g.add_argument("--threads", type=int)
    g = p.add_argument_group("output")
    g.add_argument("--out", required=True, metavar="DIR",
                   help="directory for capability.png, capability.json, capability.csv and result_<allocation>.parquet "
                        "(each envelope with what made it: hauv.load reads it)")
    g.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_capability)
