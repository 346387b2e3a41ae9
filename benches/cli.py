#!/usr/bin/env python
"""Benchmark: the commands users wait for, each run as a user runs it, in a fresh interpreter
(`python -m hauv ...` as a subprocess, writing to an empty directory), wall time from start to
exit, against the goals of the issue "Fast where users wait":

    hauv reproduce --out DIR                   at most 4 s
    hauv simulate --out DIR                    at most 1.5 s (the default scenario)
    hauv montecarlo --runs 1000 --out DIR      at most 2 s

Commands are interleaved (round r of each before round r + 1 of any) so a slow spell of the
shared machine hits them all; the best round counts. `--quick` runs each once, simulate and
montecarlo on a 2 s scenario (a smoke test: its times are not the goals').

    python benches/cli.py [--repeat 5] [--quick] [--markdown OUT]
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
import time

import hauv

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # this folder: its shared helper
from _machine import parser, write_markdown  # noqa: E402

# (the command as the goal states it, its arguments but --out, the goal in s)
COMMANDS = (
    ("hauv reproduce --out d", ["reproduce"], 4.0),
    ("hauv simulate --out d", ["simulate"], 1.5),
    ("hauv montecarlo --runs 1000 --out d", ["montecarlo", "--runs", "1000"], 2.0),
)
QUICK = {"simulate": ["--duration", "2"], "montecarlo": ["--duration", "2", "--runs", "20"]}


def run(args: list[str], out: str) -> float:
    """Wall time of `python -m hauv ARGS --out OUT`, s; OUT is emptied first."""
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "hauv", *args, "--out", out], stdout=subprocess.DEVNULL,
                          stderr=subprocess.PIPE, text=True)
    elapsed = time.perf_counter() - t0
    if done.returncode != 0:
        sys.exit(f"hauv {' '.join(args)} failed ({done.returncode}):\n{done.stderr}")
    return elapsed


def main() -> int:
    ap = parser(__doc__, quick="one round, short runs: a smoke test")
    args = ap.parse_args()
    if args.quick:
        args.repeat = 1
    commands = [(shown, argv + (QUICK.get(argv[0], []) if args.quick else []), goal) for shown, argv, goal in COMMANDS]
    best = {shown: float("inf") for shown, _, _ in commands}
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "d")
        for _ in range(args.repeat):
            for shown, argv, _ in commands:
                best[shown] = min(best[shown], run(argv, out))
    width = max(map(len, best))
    lines = ["| command | wall, best of {} | goal | |".format(args.repeat), "|---|---:|---:|---|"]
    print(f"hauv {hauv.__version__}, best of {args.repeat}" + (" (--quick: short runs, not the goals' sizes)"
                                                             if args.quick else ""))
    for shown, argv, goal in commands:
        verdict = "(quick)" if args.quick else ("met" if best[shown] <= goal else "NOT met")
        print(f"{shown.ljust(width)}  {best[shown]:5.2f} s   goal <= {goal:g} s   {verdict}")
        lines.append(f"| `{shown}` | {best[shown]:.2f} s | <= {goal:g} s | {verdict} |")
    if args.markdown:
        write_markdown(args.markdown, "each command in a fresh interpreter (`python -m hauv ...`), wall time to "
                       f"exit, best of {args.repeat} interleaved rounds" + (", short runs (--quick)" if args.quick else ""),
                       lines)
    return 0


if __name__ == "__main__":
    sys.exit(main())
