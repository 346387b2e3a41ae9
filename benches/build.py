#!/usr/bin/env python
"""Benchmark: building hauv from source, as `pip install .` from a clean clone does it: the
release build of the extension (crates/hauv_py and everything it depends on) into an empty
target directory, wall time, against the goal of the issue "Fast where users wait":

    the whole build                            at most 120 s

`cargo build --timings` says where the time goes: each crate's compile time, and when the
project's own two crates start and end (their dependencies build in parallel before them).
`--quick` builds hauv_core in the dev profile only (a smoke test of this script).

    python benches/build.py [--markdown OUT] [--quick]
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # this folder: its shared helper
from _machine import parser, write_markdown  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
GOAL_S = 120.0
OWN = ("hauv_core", "hauv_py")


def build(target: str, quick: bool) -> tuple[float, list[dict]]:
    """Wall time of one clean build into `target`, and cargo's per-crate timings."""
    cmd = ["cargo", "build", "--timings", "--locked"]
    cmd += ["-p", "hauv_core"] if quick else ["--release", "-p", "hauv_py"]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, cwd=ROOT, env={**os.environ, "CARGO_TARGET_DIR": target}, capture_output=True,
                          text=True)
    elapsed = time.perf_counter() - t0
    if done.returncode != 0:
        sys.exit(f"{' '.join(cmd)} failed ({done.returncode}):\n{done.stderr[-4000:]}")
    with open(os.path.join(target, "cargo-timings", "cargo-timing.html")) as f:
        units = json.loads(re.search(r"const UNIT_DATA = (\[.*?\]);\n", f.read(), re.S).group(1))
    return elapsed, units


def main() -> int:
    ap = parser(__doc__, quick="the dev build of hauv_core alone: a smoke test")
    ap.set_defaults(repeat=1)
    args = ap.parse_args()
    best, units = float("inf"), []
    for _ in range(args.repeat):
        with tempfile.TemporaryDirectory() as target:
            elapsed, u = build(target, args.quick)
        if elapsed < best:
            best, units = elapsed, u
    own = {u["name"]: u for u in units if u["name"] in OWN}
    deps = [u for u in units if u["name"] not in OWN]
    first_own = min(u["start"] for u in own.values())
    slowest = sorted(deps, key=lambda u: -u["duration"])[:3]
    verdict = "(quick)" if args.quick else ("met" if best <= GOAL_S else "NOT met")
    rows = [("the whole build, wall", f"{best:.0f} s", f"<= {GOAL_S:g} s", verdict),
            ("dependencies, until the first own crate starts", f"{first_own:.0f} s", "", "")]
    rows += [(f"`{name}`", f"{u['duration']:.0f} s", "", "") for name, u in own.items()]
    rows += [(f"slowest dependency `{u['name']}`", f"{u['duration']:.0f} s", "", "") for u in slowest]
    width = max(len(r[0]) for r in rows)
    print(f"build of hauv from a clean target, best of {args.repeat}")
    for r in rows:
        print(f"{r[0].ljust(width)}  {r[1]:>6}  {r[2]:>9}  {r[3]}")
    if args.markdown:
        table = ["| | wall | goal | |", "|---|---:|---:|---|"] + [f"| {' | '.join(r)} |" for r in rows]
        write_markdown(args.markdown, "`cargo build --release -p hauv_py` into an empty target directory, what "
                       f"`pip install .` compiles, best of {args.repeat}"
                       + (", the dev build of hauv_core (--quick)" if args.quick else ""), table, version=False)
    return 0


if __name__ == "__main__":
    sys.exit(main())
