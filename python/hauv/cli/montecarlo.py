"""`hauv montecarlo`: many runs under random model uncertainty and currents, per controller."""

from __future__ import annotations

import argparse
import dataclasses
import functools
import time

import numpy as np

from .._version import __version__
from ..io import write_json
from ..io.tables import write_csv, write_parquet
from ..model.faults import RandomFault
from ..model.metrics import metric_names
from ._common import (SCHEDULER_TIMEOUT_S, UsageError, _kind, _known_after, connect, _remaining, add_scenario_options, add_seed_option, is_builtin,
                      check_controller_options, controller_from_args, controller_names, controller_spec, output_dir,
                      preload, scenario_from_args)

WATCH_CIRCLE_SAMPLES = 200
WATCH_CIRCLE_BUDGET = 2_000_000


def format_sweep_summary(results) -> str:
    """The table `hauv montecarlo` prints: percentiles and max of every metric per
    controller (over the runs that did not diverge), then failure rate and speed."""
    summaries = {name: res.summary() for name, res in results.items()}
    names = metric_names(next(iter(results.values())).metrics)
    mw, cw = max(map(len, names)), max(len("controller"), *map(len, results))
    cols = ("p5", "p50", "p95", "max")
    lines = [f"  {'metric'.ljust(mw)}  {'controller'.ljust(cw)}" + "".join(f"{c:>11}" for c in cols)]
    for metric in names:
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


# The paired bootstrap the summary prints: its resamples, and the runs beyond which it is
# left to the library (resamples x runs values per statistic).
PAIRED_RESAMPLES = 1999
PAIRED_MAX_RUNS = 100_000


def format_paired(results, metric: str = "max_position_error_m") -> str:
    """Each controller after the first against the first, run by run on the same draws: the
    paired differences of `metric` with their 95 % intervals and a paired test
    (Comparison.paired), or a line saying what they need; '' for one controller."""
    names = list(results)
    if len(names) < 2:
        return ""
    try:
        import scipy.stats  # noqa: F401  (the study extra)
    except ImportError:
        return "\n(paired differences with confidence intervals need scipy: pip install 'hauv[study]')"
    from ..results.confidence import min_runs

    need = min_runs(95)
    lines = []
    for other in names[1:]:
        both = int(np.sum(results[names[0]].completed & results[other].completed))
        if both < need:
            lines.append(f"\n{other} - {names[0]}: {both} runs completed by both, {need} needed for intervals of p95")
        elif both > PAIRED_MAX_RUNS:
            lines.append(f"\n{other} - {names[0]}: paired intervals are left to Comparison.paired beyond "
                         f"{PAIRED_MAX_RUNS:,} runs (the bootstrap would take minutes here)")
        else:
            lines.append("\n" + repr(results.paired(names[0], other, metric, resamples=PAIRED_RESAMPLES)))
    return "\n".join(lines)


# --- subcommands ------------------------------------------------------------------------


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
                                   known_after=_known_after(args), **_kind(args))
    out = output_dir(args.out)
    preload("hauv.plotting")

    start = time.perf_counter()
    client = connect(args.scheduler) if args.scheduler else None
    try:
        results = compare(scenario, controllers, runs=runs, seed=args.seed, allocation=args.allocation,
                          threads=threads, client=client, progress=not args.no_progress, keep_every=keep_every,
                          random_fault=random_fault)
    finally:
        if client is not None:
            client.close()
    swept = time.perf_counter()
    print(f"Monte Carlo: {runs} runs per controller of {scenario.steps} steps of {scenario.dt:g} s, seed {args.seed}, "
          f"allocation {args.allocation!r}, {scenario.uncertainty_text()}"
          + (f", on {args.scheduler}" if args.scheduler else ""))
    print(f"scenario: {scenario.describe()}\n")
    print(format_sweep_summary(results), flush=True)
    paired = format_paired(results)
    if paired:
        print(paired, flush=True)

    from ..plotting import plot_error_vs_factors, plot_error_vs_fault, plot_montecarlo, plot_watch_circle, save_all

    saved = all(is_builtin(res.controller) for res in results.values())  # files record built-in laws only

    def write_files() -> None:
        """The tables, the result file and summary.json, written while the figures are drawn."""
        # Columns controller and run, then run_seed, metrics, factors: to_pandas().reset_index()'s,
        # written without importing pandas (hauv.io.tables says why).
        table = results._long_columns(run=True)
        write_parquet(out / "runs.parquet", table)
        write_csv(out / "runs.csv", table)
        if saved:
            results.save(out / "result.parquet")  # hauv.load reads it back; --config runs its scenario again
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
    # Drawn the costliest first (13 panels each), so that the workers finish together.
    order = sorted(figures, key=lambda file: not file.startswith("error_vs_"))
    save_all({out / file: figures[file] for file in order}, alongside=write_files)
    print(f"\nwrote to {out.resolve()}/ (sweeps {swept - start:.1f} s, then files and figures "
          f"{time.perf_counter() - swept:.1f} s):")
    for file in ("runs.parquet", "runs.csv", *(["result.parquet"] if saved else []), "summary.json", *figures):
        print(f"  {file}")
    return 0


def add(sub) -> None:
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
                        "[FROM_S, TO_S]) drawn from its run seed; --fault-remaining, --fault-kind, --fault-value and "
                        "--fault-known-after "
                        "apply; writes error_vs_fault_<controller>.png")
    g.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    g.add_argument("--out", required=True, metavar="DIR",
                   help="directory (created if missing) for runs.parquet and runs.csv (one row per controller "
                        "and run: run seed, metrics, diverged, the 13 uncertainty factors), result.parquet (the "
                        "sweeps with what made them: hauv.load reads it, --config takes it), summary.json, "
                        "ecdf.png, watch_circle.png and error_vs_factors_<controller>.png")
    p.set_defaults(func=cmd_montecarlo)
