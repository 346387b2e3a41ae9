#!/usr/bin/env python
"""Benchmark: a sweep of a million runs, against the goals of the issue "Fast where users
wait":

    monte_carlo of 1,000,000 runs of 30 s (paper scenario, clip, threads=2)
        wall at most 80 s, peak resident memory at most 300 MB
    the same sweep's runs on a Dask LocalCluster of 2 one-thread workers
        within 10 % of threads=2 (a tenth of the runs, each sweep's own time, `elapsed_s`)

The Dask comparison runs in one child interpreter of its own: it starts the cluster, sweeps
on it once (the cluster's first sweep, reported: each worker imports hauv then, once per
session, as the cluster's start is paid once), then alternates threads=2 and Dask sweeps,
`--repeat` rounds of each (at least 2), so that both sides run in the same process and in the
same spells of the shared machine; the best of each counts. Sweeps in separate processes
minutes apart differed by a third on this machine, more than the 10 % to be measured.

Each sweep runs in a child interpreter, wall time from its start to its exit (start-up
included), its peak resident memory read as resource.getrusage(RUSAGE_CHILDREN).ru_maxrss in
a small launcher (a forked child's high-water mark starts at its parent's, so it is not read
from this process). A child that only imports numpy and hauv gives the floor. The progress bar
is on, as a user has it. `--quick` runs a hundredth of the runs (a smoke test: its figures are
not the goals').

    python benches/scale.py [--quick] [--markdown OUT]
"""

from __future__ import annotations

import os
import sys

import hauv

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # this folder: its shared helper
from _machine import in_child, parser, write_markdown  # noqa: E402

RUNS = 1_000_000
WALL_GOAL_S, MEMORY_GOAL_MB, DASK_GOAL = 80.0, 300.0, 1.10

SWEEP = ("import numpy, hauv{pre}; sc = hauv.Scenario.paper_simulation().replace(duration=30.0); "
         "res = hauv.monte_carlo(sc, runs={runs}, allocation='clip', {where}); "
         "assert res.runs == {runs} and not res.metrics['diverged'].any(); print(res.elapsed_s)")
# The work under the main guard, as dask.distributed asks of a script: LocalCluster's workers
# are spawned processes.
DASK = '''
import hauv
from dask.distributed import Client, LocalCluster

def sweep(runs, **where):
    sc = hauv.Scenario.paper_simulation().replace(duration=30.0)
    res = hauv.monte_carlo(sc, runs=runs, allocation="clip", progress=False, **where)
    assert res.runs == runs and not res.metrics["diverged"].any()
    return res.elapsed_s

if __name__ == "__main__":
    runs, rounds = {runs}, {rounds}
    with Client(LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None)) as client:
        first = sweep(runs, client=client, threads=1)
        threads, dask = [], []
        for _ in range(rounds):
            threads.append(sweep(runs, threads=2))
            dask.append(sweep(runs, client=client, threads=1))
    print(first, min(threads), min(dask))
'''


def child(code: str) -> tuple[float, float, float]:
    """Wall seconds, peak resident MB and the sweep's own seconds (`elapsed_s`, which the
    sweep prints; NaN without a sweep) of `code` in a fresh interpreter."""
    wall, mb, printed = in_child(code)
    return wall, mb, float(printed[-1]) if printed else float("nan")


def main() -> int:
    ap = parser(__doc__, quick="a hundredth of the runs: a smoke test")
    ap.set_defaults(repeat=1)
    args = ap.parse_args()
    runs = RUNS // 100 if args.quick else RUNS
    best: dict[str, tuple[float, float, float]] = {}
    contenders = {
        "import numpy, hauv only": "import numpy, hauv",
        f"monte_carlo, {runs:,} runs, threads=2": SWEEP.format(pre="", runs=runs, where="threads=2"),
    }
    for _ in range(args.repeat):
        for label, code in contenders.items():
            got = child(code)
            if label not in best or got[0] < best[label][0]:
                best[label] = got
    (wall, mb, _) = best[list(contenders)[1]]
    # The Dask ratio compares the sweeps themselves (monte_carlo's elapsed_s), in one process.
    dask_label = f"{runs // 10:,} runs: threads=2 and Dask, {max(2, args.repeat)} rounds each, alternating"
    d_wall, d_mb, printed = in_child(DASK.format(runs=runs // 10, rounds=max(2, args.repeat)))
    first, t_threads, t_dask = (float(x) for x in printed[-3:])
    best[dask_label] = (d_wall, d_mb, float("nan"))
    verdict = (lambda ok: "(quick)" if args.quick else ("met" if ok else "NOT met"))
    rows = [(label, f"{w:.1f} s", "" if e != e else f"{e:.1f} s", f"{m:.0f} MB") for label, (w, m, e) in best.items()]
    goals = [(f"{runs:,} runs: wall", f"{wall:.1f} s", f"<= {WALL_GOAL_S:g} s", verdict(wall <= WALL_GOAL_S)),
             (f"{runs:,} runs: peak memory", f"{mb:.0f} MB", f"<= {MEMORY_GOAL_MB:g} MB",
              verdict(mb <= MEMORY_GOAL_MB)),
             ("Dask (2 workers) / threads=2, the sweep's time", f"{t_dask / t_threads:.2f}x", f"<= {DASK_GOAL:.2f}x",
              verdict(t_dask <= DASK_GOAL * t_threads))]
    sweeps = [(f"{runs // 10:,} runs, threads=2, best round", f"{t_threads:.2f} s"),
              (f"{runs // 10:,} runs, Dask, 2 workers, best round", f"{t_dask:.2f} s"),
              (f"{runs // 10:,} runs, Dask, the fresh cluster's first sweep", f"{first:.2f} s ({first / t_threads:.2f}x)")]
    print(f"hauv {hauv.__version__}, best of {args.repeat}" + (" (--quick)" if args.quick else ""))
    for r in rows:
        print(f"  {r[0]:<60} {r[1]:>9} {r[2]:>9} {r[3]:>8}")
    for label, t in sweeps:
        print(f"  {label:<60} {t}")
    for g in goals:
        print(f"  {g[0]:<60} {g[1]:>9}   goal {g[2]}   {g[3]}")
    if args.markdown:
        table = ["| child process | wall | of which the sweep | peak memory |", "|---|---:|---:|---:|"]
        table += [f"| {' | '.join(r)} |" for r in rows]
        table += ["", "| sweep (its own time, `elapsed_s`) | |", "|---|---:|"] + [f"| {a} | {b} |" for a, b in sweeps]
        table += ["", "| goal | measured | goal | |", "|---|---:|---:|---|"] + [f"| {' | '.join(g)} |" for g in goals]
        write_markdown(args.markdown, "paper scenario of 30 s, clip allocation, SMC, each sweep in a child "
                       "interpreter (start-up included), peak resident memory from getrusage, "
                       f"best of {args.repeat}", table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
