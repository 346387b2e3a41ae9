"""`hauv simulate`: one run, its metrics, and with --out its table, metrics.json and figure."""

from __future__ import annotations

import argparse
import dataclasses
import functools

from ..engines.simulation import simulate
from ..io import write_json
from ..io.tables import write_csv
from . import _aside
from ._common import (UsageError, add_scenario_options, add_seed_option, check_controller_options, controller_from_args,
                      controller_names, controller_spec, format_metrics, is_builtin, output_dir,
                      scenario_from_args)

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
    fmt = args.format or "csv"
    table = out / f"run.{fmt}"

    def write_files() -> str:
        """The table, the result file and metrics.json, written while matplotlib is
        imported and the figure drawn."""
        if fmt == "csv":
            # Without pandas, which would take longer to import than the run and the table
            # (hauv.io.tables); to_pandas's columns, its index t_s first.
            write_csv(table, run._columns())
        else:
            # Through pandas: the Parquet file records t_s as the frame's index, in
            # metadata only pandas writes.
            run.to_pandas().to_parquet(table)
        # The result file: hauv.load reads it back, --config runs what made it again. It
        # records built-in laws only.
        result = (run.save(out / "result.parquet") if is_builtin(controller)
                  else "(no result.parquet: a law of your own)")
        write_json(out / "metrics.json", {
            "metrics": run.metrics, "diverged": run.diverged, "seed": run.seed, "allocation": run.allocation,
            "controller": controller_spec(controller), "scenario": dataclasses.asdict(scenario),
        })
        return result

    written = _aside.start(write_files)  # before matplotlib's import, which leaves a core idle
    try:
        from ..plotting import plot_run, save_all

        save_all({out / "run.png": functools.partial(plot_run, run)})
    except BaseException:
        # The files are waited for (they are being written), but what stopped the figure
        # (Ctrl-C, say) is what the command reports, not what the files then hit.
        try:
            written()
        except Exception:  # noqa: BLE001 - the first failure is the one to report
            pass
        raise
    result = written()
    print(f"wrote {table}, {result}, {out / 'metrics.json'}, {out / 'run.png'}")
    return 0


def add(sub) -> None:
    p = sub.add_parser(
        "simulate", help="simulate one station-keeping run and print its metrics",
        description="Simulate one closed-loop run and print its metrics (position errors in m, heading error "
                    "in deg over the second half of the run, thrust in N). With --out, also write the time "
                    "series, metrics.json and a figure.")
    add_scenario_options(p)
    g = p.add_argument_group("run and output")
    add_seed_option(g)
    g.add_argument("--out", metavar="DIR", help="directory for run.csv/run.parquet, result.parquet (the run with what "
                                                "made it: hauv.load reads it, --config takes it), metrics.json and run.png")
    g.add_argument("--format", choices=("csv", "parquet"),
                   help="format of the time series (one row per sample; default csv)")
    p.set_defaults(func=cmd_simulate)
