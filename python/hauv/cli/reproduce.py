"""`hauv reproduce`: the paper's Section IV again, beside what the paper reports."""

from __future__ import annotations

import argparse
import time

from ._common import add_seed_option, output_dir, preload


def cmd_reproduce(args: argparse.Namespace) -> int:
    start = time.perf_counter()
    preload("hauv.plotting")  # while the runs and the failure study run: reproduce imports it after them
    from ..paper.claims import format_table
    from ..paper.reproduce import FIGURES, reproduce

    out = output_dir(args.out)
    metrics = reproduce(out, seed=args.seed, progress=not args.no_progress)
    print(f"Paper (Section IV) vs hauv, seed {args.seed}:\n")
    print(format_table(metrics["paper_comparison"]))
    print(f"\nwrote to {out.resolve()}/ in {time.perf_counter() - start:.1f} s:")
    for name in FIGURES + ("metrics.json",):
        print(f"  {name}")
    return 0


def add(sub) -> None:
    p = sub.add_parser(
        "reproduce", help="rerun the paper's Section IV and compare with what it reports",
        description="Run the paper's four cases (simulation with SMC; experiment with SMC, with PD, and with "
                    "SMC and clip allocation), write figures like the paper's Figs. 5-8, 10 and 11 and "
                    "metrics.json, and print a table of what the paper reports next to hauv's numbers.")
    p.add_argument("--out", required=True, metavar="DIR", help="directory for the figures and metrics.json")
    add_seed_option(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar or timing on stderr")
    p.set_defaults(func=cmd_reproduce)
