"""What a benchmark ran on, for its report: the figures depend on the CPU and its widest
lane type (shared by the scripts in this folder)."""

from __future__ import annotations

import os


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
