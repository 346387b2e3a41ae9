"""The shipped type stub `_hauv.pyi` matches the compiled extension (mypy's stubtest)."""

import subprocess
import sys


def test_stub_matches_the_extension():
    out = subprocess.run(
        [sys.executable, "-m", "mypy.stubtest", "hauv._hauv"], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stdout + out.stderr
