#!/usr/bin/env python
"""Benchmark: the cost of one call of hauv's per-step functions from Python, in a caller's
own vehicle loop, against a 3x3 numpy mat-vec (`A @ x`, A (3, 3) and x (3,) float64) timed
in the same process: SlidingMode().force and PD().force with numpy float64 arrays, tuples and
lists (the kinds the docs use), and
hauv.allocate with each allocation method (default layout; also with a bounds box).

Every contender is timed with timeit's loop in blocks of --number calls; the blocks of all
contenders are interleaved (block r of every contender before block r + 1 of any), so a slow
spell of the shared machine hits them all, and the best block counts. Reported: ns per call
and the ratio to the mat-vec.

    python benches/calls.py [--repeat 15] [--number 20000] [--quick] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import timeit

import numpy as np

import hauv


def contenders() -> list[tuple[str, callable]]:
    rng = np.random.default_rng(1)
    a, x = rng.standard_normal((3, 3)), rng.standard_normal(3)
    smc, pd = hauv.SlidingMode(), hauv.PD()
    state = np.array([0.3, -0.2, 0.1, 0.05, -0.02, 0.01])
    target = np.array([0.0, 0.0, 10.0])
    current = np.array([0.1, 0.2])
    inside = np.array([30.0, -20.0, 5.0])  # within the paper layout's box: T^+ tau serves it
    beyond = np.array([150.0, 90.0, 20.0])  # beyond it: exact solves its QP
    lo, hi = np.full(4, -80.0), np.full(4, 80.0)
    # The argument kinds the docs use: tuples (as in the guides), lists and numpy arrays.
    st, tt, ct = tuple(state.tolist()), (0.0, 0.0, 10.0), (0.1, 0.2)
    sl, tl, cl = list(st), list(tt), list(ct)
    out = [
        ("numpy A @ x (3x3 mat-vec)", lambda: a @ x),
        ("SlidingMode().force", lambda: smc.force(state, target, current)),
        ("SlidingMode().force, tuples", lambda: smc.force(st, tt, ct)),
        ("SlidingMode().force, lists", lambda: smc.force(sl, tl, cl)),
        ("PD().force", lambda: pd.force(state, target, current)),
        ("PD().force, tuples", lambda: pd.force(st, tt, ct)),
    ]
    for m in hauv.ALLOCATION_METHODS:
        out.append((f"allocate {m}", lambda m=m: hauv.allocate(inside, method=m)))
    out += [
        ("allocate exact, saturated", lambda: hauv.allocate(beyond, method="exact")),
        ("allocate clip, bounds=(lo, hi)", lambda: hauv.allocate(inside, method="clip", bounds=(lo, hi))),
    ]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=15, help="interleaved blocks per contender (best counts)")
    ap.add_argument("--number", type=int, default=20000, help="calls per block")
    ap.add_argument("--quick", action="store_true", help="a few small blocks, for a smoke test")
    ap.add_argument("--json", metavar="OUT", help="also write the figures to OUT as JSON")
    ap.add_argument("--markdown", metavar="OUT", help="also write the table to OUT as Markdown (the performance "
                                                      "page includes docs/performance/calls.md, written so)")
    args = ap.parse_args()
    if args.quick:
        args.repeat, args.number = 2, 200

    entries = contenders()
    timers = [(name, timeit.Timer(fn)) for name, fn in entries]
    for _, t in timers:  # warm up (first calls build caches, fault pages in)
        t.timeit(100)
    best = {name: float("inf") for name, _ in timers}
    for _ in range(args.repeat):
        for name, t in timers:
            best[name] = min(best[name], t.timeit(args.number) / args.number)

    base = best[entries[0][0]]
    print(f"hauv {hauv.__version__}, numpy {np.__version__}, Python {sys.version.split()[0]}; "
          f"best of {args.repeat} interleaved blocks of {args.number} calls")
    print(f"  {'call':<34} {'ns/call':>9} {'/ mat-vec':>10}")
    rows = []
    for name, _ in entries:
        ns = best[name] * 1e9
        rows.append({"call": name, "ns_per_call": ns, "ratio_to_matvec": best[name] / base})
        print(f"  {name:<34} {ns:>9.0f} {best[name] / base:>10.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"repeat": args.repeat, "number": args.number, "rows": rows}, f, indent=2)
    if args.markdown:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # this folder: its shared helper
        from _machine import describe

        lines = [f"Written by `python benches/calls.py {' '.join(sys.argv[1:])}` on {time.strftime('%Y-%m-%d')} "
                 f"({describe()}): best "
                 f"of {args.repeat} interleaved blocks of {args.number} calls, against a 3x3 numpy mat-vec in the "
                 "same process.", "", "| call | ns per call | x mat-vec |", "|---|---:|---:|"]
        lines += [f"| `{r['call']}` | {r['ns_per_call']:.0f} | {r['ratio_to_matvec']:.2f} |" for r in rows]
        with open(args.markdown, "w") as f:
            f.write("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
