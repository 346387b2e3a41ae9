#!/usr/bin/env python
"""Benchmark: the cost of running a law of your own in hauv's Monte Carlo, against the
built-in law it re-implements, timed in the same process on the same scenario, seeds and
allocation (exact), so both sides do the same plant, allocation and thruster work.

1. The Python law (`hauv.testing.reference.PythonPD`, numpy over rows) against `hauv.PD()`:
   `monte_carlo(Scenario(duration=10.0), runs=1000, threads=1)` with each, and the
   overhead (law minus built-in) per vehicle-step; also at runs = n = 1, 64 and 4096 (on one
   thread a sweep of n runs is one batch of n, so n is the batch the law is called with).
2. The compiled laws (numba ``@cfunc``: `native_pd`, `native_sliding_mode`) against
   `hauv.PD()` and `hauv.SlidingMode()` on 2 threads: vehicle-steps per second, and their
   ratio.

Contenders are interleaved (round r of every contender before round r + 1 of any) so a slow
spell of the shared machine hits them all; the best round counts.

    python benches/own_law.py [--repeat 5] [--quick] [--json OUT] [--markdown OUT]
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

import hauv

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # this folder: its shared helper
from _machine import parser, write_markdown  # noqa: E402
from hauv.testing import reference


def sweep_time(scenario, law, runs, threads) -> float:
    t0 = time.perf_counter()
    res = hauv.monte_carlo(scenario, runs=runs, controller=law, threads=threads, progress=False)
    elapsed = time.perf_counter() - t0
    if res.metrics["failed"].any() or res.metrics["diverged"].any():
        raise SystemExit(f"{law!r}: runs failed or diverged; the timing would not be of full runs")
    return elapsed


def main() -> int:
    ap = parser(__doc__, quick="small sweeps, one round: a smoke test", json=True)
    args = ap.parse_args()
    duration, runs, sizes = (1.0, 50, (1, 8, 64)) if args.quick else (10.0, 1000, (1, 64, 4096))
    if args.quick:
        args.repeat = 1
    sc = hauv.Scenario(duration=duration)
    steps = sc.steps
    py = reference.PythonPD()
    contenders = {("python", runs, 1): py, ("builtin-pd", runs, 1): hauv.PD()}
    for n in sizes:
        contenders[("python", n, 1)] = py
        contenders[("builtin-pd", n, 1)] = hauv.PD()
    native = {"PD": (reference.native_pd(), hauv.PD()), "SMC": (reference.native_sliding_mode(), hauv.SlidingMode())}
    for name, (law, builtin) in native.items():
        contenders[(f"native-{name}", runs, 2)] = law
        contenders[(f"builtin-{name}", runs, 2)] = builtin
    for (_, n, threads), law in contenders.items():  # warm up: numba and first-call costs
        sweep_time(hauv.Scenario(duration=0.1), law, min(n, 8), threads)
    best = {key: float("inf") for key in contenders}
    for _ in range(args.repeat):
        for key, law in contenders.items():
            best[key] = min(best[key], sweep_time(sc, law, key[1], key[2]))

    print(f"hauv {hauv.__version__}, numpy {np.__version__}, Python {sys.version.split()[0]}; "
          f"Scenario(duration={duration:g}) ({steps} steps), exact allocation, best of {args.repeat}")
    lines = ["| runs (batch) | threads | PythonPD s | hauv.PD() s | overhead per vehicle-step |",
             "|---:|---:|---:|---:|---:|"]
    rows = []
    for n in dict.fromkeys((runs, *sizes)):
        a, b = best[("python", n, 1)], best[("builtin-pd", n, 1)]
        per = (a - b) / (n * steps)
        rows.append({"runs": n, "python_s": a, "builtin_s": b, "overhead_us_per_vehicle_step": per * 1e6})
        lines.append(f"| {n} | 1 | {a:.3f} | {b:.3f} | {per * 1e6:.3f} us |")
    lines += ["", "| law | threads | native Mvs/s | built-in Mvs/s | native / built-in |", "|---|---:|---:|---:|---:|"]
    for name in native:
        a, b = best[(f"native-{name}", runs, 2)], best[(f"builtin-{name}", runs, 2)]
        va, vb = runs * steps / a / 1e6, runs * steps / b / 1e6
        rows.append({"law": name, "native_mvs": va, "builtin_mvs": vb, "ratio": va / vb})
        lines.append(f"| {name} | 2 | {va:.2f} | {vb:.2f} | {va / vb:.2f} |")
    print("\n".join(lines))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"duration": duration, "runs": runs, "repeat": args.repeat, "rows": rows}, f, indent=2)
    if args.markdown:
        write_markdown(args.markdown, f"Scenario(duration={duration:g}), exact allocation, best of {args.repeat} "
                       "interleaved rounds. Mvs/s: million vehicle-steps per second", lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
