"""The kernel's SIMD width, forced with HAUV_SIMD (read once per process, so each width runs
in a process of its own), changes the speed only: a Monte Carlo's every output bit is the
same at every width and thread count. A width the CPU lacks falls back to the widest it
has, so the comparison holds (if weaker) on any machine."""

import hashlib
import os
import shutil
import subprocess
import sys

import pytest

SCRIPT = """
import hashlib, hauv, numpy as np
sc = hauv.Scenario(duration=3.0)
r = hauv.monte_carlo(sc, runs=13, seed=4, threads={threads}, progress=False)
h = hashlib.sha256()
for k in sorted(r.metrics):
    h.update(np.ascontiguousarray(r.metrics[k]).tobytes())
h.update(np.ascontiguousarray(r.factors).tobytes())
print(h.hexdigest())
"""


def digest(simd: str, threads: int) -> str:
    env = dict(os.environ, HAUV_SIMD=simd)
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT.format(threads=threads)],
        env=env, capture_output=True, text=True, check=True, timeout=600,
    )
    return out.stdout.strip()


@pytest.mark.parametrize("threads", [1, 2])
def test_every_width_gives_the_same_bits(threads):
    got = {simd: digest(simd, threads) for simd in ("sse2", "avx2", "avx512")}
    assert len(set(got.values())) == 1, got
    # And the digest is of real output, not of an empty sweep.
    assert got["sse2"] != hashlib.sha256().hexdigest()


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.skipif(
    os.uname().machine not in ("x86_64", "AMD64") or shutil.which("objdump") is None or shutil.which("cargo") is None,
    reason="the kernel copies and their check are x86-64's; needs objdump and cargo",
)
def test_the_kernel_copies_run_at_full_width_without_fma_or_out_of_line_intrinsics():
    """scripts/disasm_hot_loop.sh on the release profile_run example (built by `cargo test
    --release`, else by the script): packed ymm in the AVX2 copy, zmm in the AVX-512 copy,
    no FMA anywhere, no intrinsic called out of line."""
    out = subprocess.run(
        ["bash", os.path.join(ROOT, "scripts", "disasm_hot_loop.sh")],
        cwd=ROOT, capture_output=True, text=True, timeout=1800,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    rows = {line.split()[0]: line.split()[1:] for line in out.stdout.splitlines()[1:]}
    assert int(rows["hauv_core::lanes::dispatch::on_avx512"][3]) > 1000
    assert int(rows["hauv_core::lanes::dispatch::on_avx2"][2]) > 1000
