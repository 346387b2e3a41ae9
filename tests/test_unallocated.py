"""The wrench the allocator could not give (issue 22 part 3): per run with a failure, the
largest horizontal norm of the commanded body force less the force the thrusters delivered,
the largest |yaw moment| of it, and the integral of that norm; nowhere else."""

import hashlib
import math
import os
import subprocess
import sys

import numpy as np
import pytest

import hauv

NAMES = ("max_unallocated_force_n", "max_unallocated_moment_nm", "unallocated_impulse_ns")


def _by_hand(run):
    """The three metrics from the recorded run, in numpy: tau - T f at each step's start."""
    short = run.tau - run.thrust_actual @ run.scenario.thrusters.matrix().T
    force = np.hypot(short[:, 0], short[:, 1])
    return force.max(), np.abs(short[:, 2]).max(), force.sum() * run.scenario.dt


def test_the_names_are_exported():
    assert hauv.WRENCH_METRIC_NAMES == NAMES
    assert "WRENCH_METRIC_NAMES" in hauv.__all__
    assert not set(NAMES) & set(hauv.METRIC_NAMES)


@pytest.mark.parametrize("allocation", ["exact", "clip", "pinv"])
@pytest.mark.parametrize("fault", [
    hauv.ThrusterFault(2, at=5.0, known_after=None),
    hauv.ThrusterFault(1, at=4.0, kind="stuck", value=0.8, known_after=0.5),
    hauv.ThrusterFault(3, at=3.0, kind="intermittent", value=0.6, known_after=None),
])
def test_the_metrics_are_the_recorded_runs_shortfall(fault, allocation):
    sc = hauv.Scenario.paper_simulation().replace(duration=12.0, faults=(fault,))
    run = hauv.simulate(sc, seed=3, allocation=allocation)
    force, moment, impulse = _by_hand(run)
    m = run.metrics
    assert force > 1.0 and impulse > 0.01  # a real shortfall, not zeros compared
    assert m["max_unallocated_force_n"] == pytest.approx(force, rel=1e-9, abs=1e-9)
    assert m["max_unallocated_moment_nm"] == pytest.approx(moment, rel=1e-9, abs=1e-9)
    assert m["unallocated_impulse_ns"] == pytest.approx(impulse, rel=1e-9, abs=1e-9)


def test_a_lagging_thrusters_shortfall_counts_its_force_at_the_steps_start():
    layout = hauv.ThrusterLayout.from_thrusters(
        [dataclasses_replace(t, time_constant=0.1) for t in hauv.Scenario().thrusters.thrusters])
    sc = hauv.Scenario(duration=6.0, thrusters=layout, faults=(hauv.ThrusterFault(0, at=2.0, known_after=0.2),))
    run = hauv.simulate(sc, seed=1)
    force, moment, impulse = _by_hand(run)
    assert run.metrics["max_unallocated_force_n"] == pytest.approx(force, rel=1e-9)
    assert run.metrics["max_unallocated_moment_nm"] == pytest.approx(moment, rel=1e-9)
    assert run.metrics["unallocated_impulse_ns"] == pytest.approx(impulse, rel=1e-9)


def dataclasses_replace(obj, **changes):
    import dataclasses

    return dataclasses.replace(obj, **changes)


def test_a_failure_known_at_once_within_reach_leaves_nothing_unallocated():
    # A weak steady current, the vehicle at its target: the three thrusters left can give
    # every force asked, and exact allocation, told at once, gives it exactly.
    sc = hauv.Scenario(duration=10.0, current=hauv.Current.constant(0.1, 30.0), target=(0.0, 0.0, 0.0),
                       faults=(hauv.ThrusterFault(1, at=3.0, known_after=0.0),))
    run = hauv.simulate(sc, seed=0, allocation="exact")
    assert run.metrics["saturated_fraction"] == 0.0
    assert run.metrics["max_unallocated_force_n"] < 1e-6
    assert run.metrics["max_unallocated_moment_nm"] < 1e-6
    assert run.metrics["unallocated_impulse_ns"] < 1e-6
    # The same failure never learnt: the allocator keeps asking the dead thruster.
    never = hauv.simulate(sc.replace(faults=(hauv.ThrusterFault(1, at=3.0, known_after=None),)), seed=0)
    assert never.metrics["max_unallocated_force_n"] > 1e-3


@pytest.mark.parametrize("kind, value", [("loss", None), ("stuck", 0.7)])
def test_more_is_left_unallocated_when_the_allocator_never_learns(kind, value):
    # Holding heading 0 from the start (no turn) in a current the three thrusters left can
    # hold, so that what is left unallocated is the failure's, and knowing can help.
    sc = hauv.Scenario.paper_simulation().replace(duration=20.0, target=(0.0, 0.0, 0.0),
                                                  current=hauv.Current.gauss_markov(0.2, 60.0))

    def sweep(known_after):
        f = hauv.ThrusterFault(2, at=8.0, kind=kind, value=value, known_after=known_after)
        return hauv.monte_carlo(sc.replace(faults=(f,)), runs=32, seed=5, allocation="exact",
                                progress=False).metrics

    known, never = sweep(0.5), sweep(None)
    # Over the same draws: more impulse in every run, twice as much on average.
    assert (never["unallocated_impulse_ns"] > known["unallocated_impulse_ns"]).all()
    assert never["unallocated_impulse_ns"].mean() > 2.0 * known["unallocated_impulse_ns"].mean()
    assert (never["max_unallocated_force_n"] >= known["max_unallocated_force_n"]).mean() > 0.8
    if kind == "loss":  # a dead thruster asked for thrust: a larger peak too, in every run
        assert (never["max_unallocated_force_n"] > known["max_unallocated_force_n"]).all()


def test_a_plain_sweep_has_no_such_metric(tmp_path):
    sc = hauv.Scenario(duration=2.0)
    run = hauv.simulate(sc, seed=0)
    res = hauv.monte_carlo(sc, runs=4, seed=0, progress=False)
    for names in (run.metrics, res.metrics, res.summary(), res.to_pandas().columns):
        assert not set(NAMES) & set(names)
    assert not set(NAMES) & set(hauv.load(res.save(tmp_path / "mc.parquet")).metrics)
    assert not set(NAMES) & set(hauv.load(run.save(tmp_path / "run.parquet")).metrics)


def test_sweeps_with_failures_show_save_and_load_them(tmp_path):
    sc = hauv.Scenario(duration=4.0)
    rf = hauv.RandomFault(at=(1.0, 3.0), known_after=0.3)
    res = hauv.monte_carlo(sc, runs=6, seed=2, random_fault=rf, progress=False)
    s, df = res.summary(), res.to_pandas()
    for name in NAMES:
        assert res.metrics[name].shape == (6,) and np.isfinite(res.metrics[name]).all()
        assert s[name]["p50"] == np.percentile(res.metrics[name], 50)
        np.testing.assert_array_equal(df[name].to_numpy(), res.metrics[name])
    assert "max unallocated force" in res._repr_html_()
    back = hauv.load(res.save(tmp_path / "mc.parquet"))
    for name in NAMES:
        np.testing.assert_array_equal(back.metrics[name], res.metrics[name])
    # Run i of the sweep is the single run with its drawn failure, these metrics too.
    i = 4
    f = hauv.ThrusterFault(int(res.fault_thruster[i]), at=float(res.fault_at[i]), known_after=0.3)
    run = hauv.simulate(sc.replace(faults=(f,)), seed=int(res.run_seeds[i]))
    for name in NAMES:
        assert run.metrics[name] == res.metrics[name][i], name
    again = hauv.load(run.save(tmp_path / "run.parquet"))
    assert {n: again.metrics[n] for n in NAMES} == {n: run.metrics[n] for n in NAMES}
    # A listed failure without a random one reports them too.
    listed = hauv.monte_carlo(sc.replace(faults=(f,)), runs=3, seed=2, progress=False)
    assert set(NAMES) <= set(listed.summary())


def test_a_run_whose_law_fails_has_nan_for_them():
    # A controller that returns NaN fails its run: every metric NaN, these too.
    sc = hauv.Scenario(duration=1.0, faults=(hauv.ThrusterFault(0, at=0.2),))

    class Bad(hauv.Controller):
        def force(self, t, state, target, current):
            return np.full((len(state), 3), np.nan if t > 0.5 else 0.0)

    res = hauv.monte_carlo(sc, controller=Bad(), runs=2, seed=0, progress=False)
    assert res.metrics["failed"].all()
    for name in NAMES:
        assert np.isnan(res.metrics[name]).all()


SCRIPT = """
import hashlib, hauv, numpy as np
sc = hauv.Scenario(duration=3.0, faults=(hauv.ThrusterFault(3, at=0.5, remaining=0.4, known_after=None),))
rf = hauv.RandomFault(at=(0.5, 2.5), kind="stuck", value=0.6, known_after=0.2)
r = hauv.monte_carlo(sc, runs=13, seed=4, threads={threads}, random_fault=rf, progress=False)
h = hashlib.sha256()
for k in {names!r}:
    h.update(np.ascontiguousarray(r.metrics[k]).tobytes())
print(h.hexdigest(), float(r.metrics["max_unallocated_force_n"].min()))
"""


def test_every_width_and_thread_count_gives_the_same_bits():
    def digest(simd, threads):
        out = subprocess.run([sys.executable, "-c", SCRIPT.format(threads=threads, names=NAMES)],
                             env=dict(os.environ, HAUV_SIMD=simd), capture_output=True, text=True, check=True,
                             timeout=600)
        return out.stdout.split()

    got = {(simd, threads): digest(simd, threads) for simd in ("sse2", "avx2", "avx512") for threads in (1, 2)}
    assert len({h for h, _ in got.values()}) == 1, got
    # Of real numbers: every run fell short somewhere.
    assert all(float(least) > 0.0 for _, least in got.values())
    assert got["sse2", 1][0] != hashlib.sha256().hexdigest()
