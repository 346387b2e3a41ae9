"""The benchmarks still run against today's API (they are no test, so nothing else would
notice them breaking): the per-call, per-feature, command-line and reference-kernel scripts
end to end in their quick modes, and the Monte Carlo script's problem set-up, whose current
must be the core's to the bit (its correctness check against hauv.simulate needs numba and
runs with the benchmark itself)."""

import importlib.util
import math
import pathlib
import shutil
import subprocess
import sys

import pytest

import hauv

BENCHES = pathlib.Path(__file__).resolve().parents[1] / "benches"


def test_the_per_call_benchmark_runs():
    out = subprocess.run([sys.executable, str(BENCHES / "calls.py"), "--quick"], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr
    assert "allocate exact" in out.stdout


def test_the_monte_carlo_benchmark_sets_up_the_cores_current():
    spec = importlib.util.spec_from_file_location("bench_montecarlo", BENCHES / "montecarlo.py")
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    scenario = hauv.Scenario.paper_simulation()
    problem = bench.Problem(scenario, hauv.SlidingMode(), "clip")
    c, dt = scenario.current, scenario.dt
    # Speed then direction: (mean, exp(-mu dt), sigma sqrt((1 - decay^2) / 2 mu), lo, hi), in
    # radians, bounds mean +-20 % and mean +-10 deg (docs/model.md §4).
    want = []
    for mean, mu, sigma, lo, hi in ((0.5, 0.05, 0.02, 0.4, 0.6),
                                    (math.radians(60.0), 0.05, math.radians(2.0), math.radians(50.0),
                                     math.radians(70.0))):
        decay = math.exp(-mu * dt)
        want += [mean, decay, sigma * math.sqrt((1 - decay * decay) / (2 * mu)), lo, hi]
    assert c.speed == 0.5 and c.direction_deg == 60.0
    assert problem.current == tuple(want)


@pytest.mark.parametrize("script, marks", [
    ("own_law.py", ("overhead per vehicle-step", "| SMC | 2 |")),
    ("plant.py", ("| Plant.step |", "| StationKeepingVector |")),
    # The Dask comparison's child starts a LocalCluster and alternates both sides in it.
    ("scale.py", ("| monte_carlo, 10,000 runs, threads=2 |", "Dask, the fresh cluster's first sweep",
                  "| Dask (2 workers) / threads=2, the sweep's time |")),
    ("cli.py", ("| `hauv reproduce --out d` |", "| `hauv simulate --out d` |",
                "| `hauv montecarlo --runs 1000 --out d` |")),
    # Builds the std-only Rust peer (benches/reference/) with cargo, checks it against hauv,
    # then times it beside hauv.monte_carlo.
    pytest.param("reference.py", ("| hauv clip / reference, 1 thread |", "| BlueROV2 / paper vehicle, clip, 1 thread |",
                                  "| reference t1 |"),
                 marks=pytest.mark.skipif(shutil.which("cargo") is None, reason="the reference is a Rust crate")),
])
def test_the_per_feature_benchmarks_run(tmp_path, script, marks):
    md = tmp_path / "out.md"
    out = subprocess.run([sys.executable, str(BENCHES / script), "--quick", "--markdown", str(md)],
                         capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    text = md.read_text()
    assert all(m in text for m in marks) and "CPUs" in text
