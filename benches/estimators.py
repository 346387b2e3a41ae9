#!/usr/bin/env python
"""Benchmark: what sensors and an estimator cost a Monte Carlo. The paper's simulation (exact
allocation, 1 thread) with perfect sensors (the built-ins' lane kernel), with the default kit
and no estimator (the latest samples, through the batched loop where a built-in law runs
row by row), with Fossen's passive observer and with the EKF, in interleaved rounds (best
counts); each figure beside the perfect loop's, and as microseconds per vehicle-step added.

    python benches/estimators.py [--repeat N] [--quick] [--markdown OUT]
"""

from __future__ import annotations

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # this folder: its shared helper
from _machine import parser, write_markdown  # noqa: E402

import hauv  # noqa: E402


def main() -> int:
    args = parser(__doc__, "short runs, to check that the script works").parse_args()
    duration, runs = (5.0, 16) if args.quick else (60.0, 256)
    base = hauv.Scenario.paper_simulation().replace(duration=duration)
    kit = hauv.Sensors()
    cases = {
        "perfect sensors": base,
        "hauv.Sensors(), no estimator": base.replace(sensors=kit),
        "hauv.Sensors(), Estimator.passive()": base.replace(sensors=kit, estimator=hauv.Estimator.passive()),
        "hauv.Sensors(), Estimator.ekf()": base.replace(sensors=kit, estimator=hauv.Estimator.ekf()),
    }
    best = {name: float("inf") for name in cases}
    for _ in range(args.repeat):
        for name, sc in cases.items():
            t0 = time.perf_counter()
            hauv.monte_carlo(sc, runs=runs, threads=1, progress=False)
            best[name] = min(best[name], time.perf_counter() - t0)
    steps = runs * base.steps
    ref = best["perfect sensors"]
    lines = ["| loop | s | M vehicle-steps/s | x perfect | added per vehicle-step |", "|---|---:|---:|---:|---:|"]
    for name, s in best.items():
        lines.append(f"| {name} | {s:.3f} | {steps / s / 1e6:.2f} | {s / ref:.1f} | {(s - ref) / steps * 1e6:.2f} us |")
    print("\n".join(lines))
    if args.markdown:
        write_markdown(args.markdown, f"{runs} runs of {duration:g} s, exact allocation, 1 thread, best of "
                       f"{args.repeat} interleaved rounds", lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
