"""Closed-loop runs: the paper's reported behaviour, determinism and the Run object."""

import math

import numpy as np
import pytest

import hauv


@pytest.fixture(scope="module")
def paper_runs():
    return [hauv.simulate(hauv.Scenario.paper_simulation(), hauv.SlidingMode(), "exact", seed=s) for s in range(5)]


def test_paper_simulation_claims(paper_runs):
    """Figs. 6-8: pushed about 4 cm along the current, back to (0, 0); thrusters within
    +-100 N; heading settles at 90 deg. Checked over five uncertainty draws."""
    for run in paper_runs:
        m = run.metrics
        assert not run.diverged
        assert m["max_position_error_m"] < 0.1
        assert m["max_thrust_n"] <= 100.0
        assert np.max(np.abs(run.thrust)) <= 100.0
        assert m["max_heading_error_deg"] < 1.0
        assert abs(run.heading_deg[-1] - 90.0) < 1.0
        # The push is along the current (60 deg): the largest excursion points downstream.
        k = np.argmax(run.position_error())
        bearing = math.degrees(math.atan2(run.state[k, 1], run.state[k, 0]))
        assert abs(bearing - 60.0) < 45.0


def test_paper_experiment_smc_beats_pd():
    """Fig. 10: without current feed-forward the SMC holds heading within about 1 deg and
    position within about 0.2 m; PD is off by about 1 m along the current."""
    sc = hauv.Scenario.paper_experiment()
    for seed in range(3):
        smc = hauv.simulate(sc, hauv.SlidingMode(current_feedforward=False), seed=seed).metrics
        pd = hauv.simulate(sc, hauv.PD(), seed=seed).metrics
        assert smc["max_position_error_m"] < pd["max_position_error_m"]
        assert smc["max_heading_error_deg"] < pd["max_heading_error_deg"]
        assert smc["max_heading_error_deg"] < 1.0
        # "About 1 m" by hauv.paper's rule for "about" (0.5x-2x): the offset depends on the
        # draw (0.70-1.21 m over seeds 0-7).
        assert 0.5 < pd["final_position_error_m"] < 2.0


def test_run_shapes_and_time(paper_runs):
    run = paper_runs[0]
    n = run.scenario.steps
    assert run.t.shape == (n + 1,) and run.state.shape == (n + 1, 6)
    assert run.tau.shape == (n, 3) and run.thrust.shape == (n, 4) and run.current.shape == (n, 2)
    assert run.factors.shape == (13,)
    np.testing.assert_allclose(run.t, np.arange(n + 1) * run.scenario.dt, rtol=1e-12)
    assert set(run.metrics) == set(hauv.METRIC_NAMES)
    df = run.to_pandas()
    assert len(df) == n + 1 and "thrust_0_n" in df.columns


def test_metrics_agree_with_the_arrays(paper_runs):
    run = paper_runs[1]
    m = run.metrics
    err = run.position_error()
    assert m["max_position_error_m"] == pytest.approx(err.max(), rel=1e-12)
    assert m["rms_position_error_m"] == pytest.approx(np.sqrt(np.mean(err**2)), rel=1e-12)
    assert m["final_position_error_m"] == pytest.approx(err[-1], rel=1e-12)
    second_half = run.t >= run.scenario.duration / 2 - 1e-9
    assert m["max_heading_error_deg"] == pytest.approx(np.abs(run.heading_error_deg()[second_half]).max(), rel=1e-9)
    assert m["max_thrust_n"] == pytest.approx(np.abs(run.thrust).max(), rel=1e-12)
    assert m["control_effort_n2s"] == pytest.approx(np.sum(run.thrust**2) * run.scenario.dt, rel=1e-9)
    assert m["chattering"] == pytest.approx(np.abs(np.diff(run.tau, axis=0)).sum(), rel=1e-9)
    saturated = np.max(np.abs(run.thrust), axis=1) >= 100.0 * (1 - 1e-9)
    assert m["saturated_fraction"] == pytest.approx(saturated.mean(), rel=1e-12)


def test_delivered_force_follows_the_plant():
    """The stored state advances by RK4 of Vehicle.derivative under T U and the held current."""
    sc = hauv.Scenario(duration=1.0, uncertainty=0.0)
    run = hauv.simulate(sc, seed=3)
    plant = hauv.Vehicle(sc.vehicle)
    T = sc.thrusters.matrix()
    for k in (0, 37, 99):
        tau, vc, x, dt = T @ run.thrust[k], run.current[k], run.state[k], sc.dt
        f = lambda s: plant.derivative(s, tau, vc)  # noqa: E731
        k1 = f(x); k2 = f(x + dt / 2 * k1); k3 = f(x + dt / 2 * k2); k4 = f(x + dt * k3)  # noqa: E702
        np.testing.assert_allclose(run.state[k + 1], x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), rtol=1e-12, atol=1e-14)


def test_same_seed_is_bit_identical_and_seeds_differ():
    a = hauv.simulate(seed=7)
    b = hauv.simulate(seed=7)
    c = hauv.simulate(seed=8)
    assert np.array_equal(a.state, b.state) and np.array_equal(a.factors, b.factors)
    assert not np.array_equal(a.factors, c.factors)
    assert not np.array_equal(a.current, c.current)


def test_no_uncertainty_and_constant_current_is_deterministic():
    sc = hauv.Scenario(duration=5.0, uncertainty=0.0, current=hauv.Current.constant(0.5, 60.0))
    a, b = hauv.simulate(sc, seed=1), hauv.simulate(sc, seed=2)
    assert np.array_equal(a.state, b.state)
    np.testing.assert_array_equal(a.factors, np.ones(13))
    np.testing.assert_allclose(a.current, [[0.25, 0.5 * math.sin(math.radians(60))]] * len(a.current), rtol=1e-15)


def test_gauss_markov_current_stays_in_bounds():
    cur = hauv.Current.gauss_markov(0.5, 60.0, speed_sigma=0.2, direction_sigma_deg=20.0)
    run = hauv.simulate(hauv.Scenario(duration=30.0, current=cur), seed=0)
    speed = np.hypot(run.current[:, 0], run.current[:, 1])
    direction = np.degrees(np.arctan2(run.current[:, 1], run.current[:, 0]))
    assert speed.min() >= 0.4 - 1e-12 and speed.max() <= 0.6 + 1e-12
    assert direction.min() >= 50.0 - 1e-9 and direction.max() <= 70.0 + 1e-9
    assert speed.std() > 0.01  # it does move


def test_scaled_plant_uses_the_reported_factors():
    """Rerunning with the reported factors as the nominal model and no uncertainty, with a
    controller that does not depend on the model (PD), gives the same trajectory."""
    sc = hauv.Scenario(duration=3.0, current=hauv.Current.constant())
    run = hauv.simulate(sc, hauv.PD(), seed=5)
    true = sc.replace(vehicle=sc.vehicle.scaled(run.factors), uncertainty=0.0)
    again = hauv.simulate(true, hauv.PD(), seed=5)
    np.testing.assert_allclose(again.state, run.state, rtol=1e-12, atol=1e-15)
    assert np.all(np.abs(run.factors - 1) <= 0.35)


def test_divergent_run_warns_and_reports():
    sc = hauv.Scenario(duration=20.0, dt=2.0)
    with pytest.warns(RuntimeWarning, match="diverged"):
        run = hauv.simulate(sc, hauv.SlidingMode(lam=(50, 50, 50)), allocation="pinv")
    assert run.diverged
    assert all(math.isnan(v) for v in run.metrics.values())


def test_current_bounds_follow_a_changed_mean():
    import dataclasses

    cur = dataclasses.replace(hauv.Current.gauss_markov(0.5, 60.0), speed=0.3, direction_deg=10.0)
    assert cur.speed_range == pytest.approx((0.24, 0.36))
    assert cur.direction_range_deg == pytest.approx((0.0, 20.0))
    fixed = hauv.Current(speed=0.5, speed_bounds=(0.45, 0.7))
    assert fixed.speed_range == (0.45, 0.7)


def test_steps_follow_the_cores_one_rounding_rule():
    # 0.5 / 0.2 = 2.5: halves round away from zero (Python's round() would say 2).
    scn = hauv.Scenario(duration=0.5, dt=0.2)
    assert scn.steps == 3
    assert len(hauv.simulate(scn).thrust) == 3


@pytest.mark.skipif(not hasattr(__import__("signal"), "SIGINT") or __import__("sys").platform == "win32",
                    reason="POSIX signals")
def test_ctrl_c_stops_a_long_simulation():
    """The core polls Python's signal handlers while it runs: SIGINT one second into a run
    raises KeyboardInterrupt out of simulate at once, not at its end. The run's length is
    set from this machine's speed (a 1e6-step run timed first) to last about 20 s, so the
    test does not depend on how fast the machine is."""
    import signal
    import subprocess
    import sys
    import time

    code = ("import sys, time, hauv\n"
            "t = time.monotonic()\n"
            "hauv.simulate(hauv.Scenario(duration=1000.0, dt=0.001), hauv.PD())\n"
            "per_step = (time.monotonic() - t) / 1e6\n"
            "steps = min(int(20.0 / per_step), 25_000_000)\n"
            "sc = hauv.Scenario(duration=steps * 0.001, dt=0.001)\n"
            "print('ready', steps * per_step, flush=True)\n"
            "t = time.monotonic()\n"
            "try:\n"
            "    hauv.simulate(sc, hauv.PD())\n"
            "except KeyboardInterrupt:\n"
            "    print('interrupted after', time.monotonic() - t, flush=True)\n")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    ready = p.stdout.readline().split()
    assert ready[0] == "ready"
    expected = float(ready[1])
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=300)
    assert p.returncode == 0 and out.startswith("interrupted after"), out
    # A run that ignored the signal would have gone on to its end (about `expected` s).
    assert float(out.split()[-1]) < 0.5 * expected, (out, expected)


def test_run_repr_is_a_short_summary_of_its_own_numbers():
    run = hauv.simulate(hauv.Scenario(duration=2.0), hauv.PD(), allocation="clip", seed=3)
    text = repr(run)
    assert len(text) < 400 and "array" not in text, text
    assert text.startswith("Run(PD, allocation 'clip', seed 3: 200 steps of 0.01 s, 4 thrusters")
    assert f"max position error {run.metrics['max_position_error_m']:.4g} m" in text
    html = run._repr_html_()
    assert html.count("<tr>") == 1 + len(hauv.METRIC_NAMES)
    assert f"<td>{run.metrics['max_thrust_n']:.4g}</td><td>N</td>" in html
