"""What a benchmark ran on, for its report: the figures depend on the CPU and its widest
lane type (shared by the scripts in this folder)."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time

# Runs the code given as its argument in a child interpreter (its stderr, a progress bar,
# dropped), then prints that child's peak resident memory: why a launcher, see `in_child`.
_LAUNCHER = ("import resource, subprocess, sys; subprocess.run([sys.executable, '-c', sys.argv[1]], check=True, "
             "stderr=subprocess.DEVNULL); print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")


def in_child(code: str) -> tuple[float, float, list[str]]:
    """Runs `code` in a fresh interpreter: wall seconds (start-up included), its peak resident
    memory in MB (resource.getrusage(RUSAGE_CHILDREN).ru_maxrss, KiB on Linux) and what it
    printed, a word per item. The peak is read in a small launcher process, not here: on
    Linux a (v)forked child's high-water mark starts at its parent's RSS, which survives exec,
    so read from a benchmark holding hundreds of MB every child would report the benchmark's."""
    t0 = time.perf_counter()
    res = subprocess.run([sys.executable, "-c", _LAUNCHER, code], check=True, capture_output=True, text=True)
    out = res.stdout.split()
    return time.perf_counter() - t0, int(out[-1]) / 1024, out[:-1]


def parser(doc: str, quick: str, json: bool = False) -> argparse.ArgumentParser:
    """The options every timing script shares: --repeat (interleaved rounds, the best counts),
    --quick (a smoke test, described by `quick`), --markdown (the performance page's table)
    and, with `json`, --json."""
    ap = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=5, help="interleaved rounds (best counts)")
    ap.add_argument("--quick", action="store_true", help=quick)
    if json:
        ap.add_argument("--json", metavar="OUT", help="also write the figures to OUT as JSON")
    ap.add_argument("--markdown", metavar="OUT", help="also write the table to OUT as Markdown")
    return ap


def write_markdown(path: str, what: str, lines, version: bool = True) -> None:
    """The performance page's table in `path`: a sentence naming the command that wrote it
    (this script and its arguments), the date, the machine (and hauv's version, unless
    `version` is False: a build has none yet) and `what` it measured, then `lines`."""
    import time

    machine = describe()
    if version:
        import hauv

        machine += f"; hauv {hauv.__version__}"
    command = " ".join([f"benches/{os.path.basename(sys.argv[0])}", *sys.argv[1:]])
    with open(path, "w") as f:
        f.write(f"Written by `python {command}` on {time.strftime('%Y-%m-%d')} ({machine}): {what}.\n\n"
                + "\n".join(lines) + "\n")


def describe() -> str:
    """The CPU model, its CPU count and the widest lane type it has (and a forced HAUV_SIMD)."""
    try:
        with open("/proc/cpuinfo") as f:
            info = f.read()
        model = next((line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name")),
                     "unknown CPU")
        flags = next((line for line in info.splitlines() if line.startswith("flags")), "")
        width = "AVX-512" if " avx512f" in flags else "AVX2" if " avx2" in flags else "SSE2"
    except OSError:
        model, width = "unknown CPU", "unknown lane width"
    forced = os.environ.get("HAUV_SIMD")
    return f"{model}, {os.cpu_count()} CPUs, {width}" + (f" (HAUV_SIMD={forced} forced)" if forced else "")
