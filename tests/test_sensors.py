"""Sensors and estimators in the loop (issue 22 part 1; docs/guides/sensors.md): each check
against an independent source (the truth the run also records, the chi-square law of a
consistent filter's NEES, the perfect-sensor loop's own bits)."""

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pytest

import hauv
from hauv import Estimator, Sensor, Sensors

scipy_stats = pytest.importorskip("scipy.stats")

EXACT = dict(position=Sensor(), heading=Sensor(), velocity=Sensor(), yaw_rate=Sensor())


def test_the_default_scenario_has_perfect_sensors_and_reports_no_estimation():
    sc = hauv.Scenario(duration=1.0)
    assert sc.sensors == Sensors.perfect() and sc.estimator is None and not sc.estimates
    run = hauv.simulate(sc, seed=0)
    assert run.estimate is None and not set(hauv.ESTIMATION_METRIC_NAMES) & set(run.metrics)


def test_exact_channels_through_the_sensor_path_give_the_perfect_loop_bit_for_bit():
    # The law is handed the measurements themselves; exact ones are the truth, so a law that
    # does not use the current runs the perfect loop's run to the bit through the other path.
    law = hauv.SlidingMode(current_feedforward=False)
    base = hauv.Scenario(duration=5.0)
    through = base.replace(sensors=Sensors(**EXACT, current_known=False))
    a, b = hauv.simulate(base, law, seed=3), hauv.simulate(through, law, seed=3)
    assert through.estimates and b.estimate is not None
    assert a.state.tobytes() == b.state.tobytes() and a.tau.tobytes() == b.tau.tobytes()
    assert np.array_equal(b.estimate, b.state[:-1])
    assert all(b.metrics[n] == 0.0 for n in hauv.ESTIMATION_METRIC_NAMES)
    # The law was handed zeros for the current it does not know.
    assert np.isfinite(b.measurement[:, :6]).all() and np.isnan(b.measurement[:, 6:]).all()


@pytest.mark.parametrize("law, allocation, faults", [
    (hauv.SlidingMode(offset_free=True), "exact", ()),
    (hauv.SuperTwisting(), "clip", ()),
    (hauv.PD(), "pinv", (hauv.ThrusterFault(1, at=2.0, known_after=0.5),)),
    (hauv.SlidingMode(offset_free=True), "exact", (hauv.ThrusterFault(2, at=1.0, known_after=None),)),
], ids=["offset-free", "super-twisting", "pd-pinv-failure", "offset-free-unknown-failure"])
def test_a_built_in_law_run_row_by_row_with_exact_sensors_is_the_lane_kernels_run(law, allocation, faults):
    # Exact channels and an exact current meter hand the law the truth and the true current,
    # through the batched loop where a built-in law runs row by row with its memory stepped
    # there (saturation hold included): the lanes' run, to the bit.
    base = hauv.Scenario(duration=6.0, faults=faults, current=hauv.Current.gauss_markov(0.8, 30.0))
    through = base.replace(sensors=Sensors(**EXACT, current=Sensor()))
    a, b = hauv.simulate(base, law, allocation, seed=2), hauv.simulate(through, law, allocation, seed=2)
    assert a.state.tobytes() == b.state.tobytes() and a.thrust.tobytes() == b.thrust.tobytes()
    assert a.metrics["saturated_fraction"] > 0 or not faults


def test_an_estimator_that_blows_up_makes_its_run_diverged_not_its_controller_failed():
    sc = hauv.Scenario(duration=3.0, sensors=Sensors(), estimator=Estimator.ekf(initial_sigma=1e100))
    with pytest.warns(RuntimeWarning, match="diverged"):
        run = hauv.simulate(sc, seed=0)
    assert run.diverged and np.isnan(run.metrics["max_position_error_m"])
    mc = hauv.monte_carlo(sc, runs=3, seed=0, progress=False)
    assert mc.metrics["diverged"].all() and not mc.metrics["failed"].any()
    with pytest.raises(ValueError, match="bandwidth"):
        hauv.Scenario(sensors=Sensors(), estimator=Estimator.passive(bandwidth=1e3))


def test_samples_come_at_their_rate_with_their_noise_bias_and_losses():
    sc = hauv.Scenario(duration=200.0, sensors=Sensors(
        position=Sensor(rate_hz=4.0, sigma=0.3, dropout=0.25), heading=Sensor(rate_hz=10.0, sigma=2.0, bias_sigma=5.0),
        velocity=Sensor(), yaw_rate=Sensor()), estimator=None)
    run = hauv.simulate(sc, seed=5)
    truth = run.state[:-1]
    pos = run.measurement[:, 0]
    due = np.arange(len(pos)) % 25 == 0
    assert np.isnan(pos[~due]).all()
    kept = np.isfinite(pos[due]).mean()
    assert abs(kept - 0.75) < 0.04, kept
    err = (pos - truth[:, 0])[np.isfinite(pos)]
    assert abs(err.std() - 0.3) < 0.02 and abs(err.mean()) < 4 * 0.3 / np.sqrt(err.size)
    # Heading: a bias drawn once (the same offset all run) plus 2 deg of noise.
    h = np.degrees(run.measurement[:, 2] - truth[:, 2])[np.isfinite(run.measurement[:, 2])]
    assert abs(h.std() - 2.0) < 0.15 and abs(h.mean()) > 0.1
    # The law saw the latest sample of each channel (held between samples).
    held = run.measurement[:, 0].copy()
    for k in range(1, len(held)):
        if np.isnan(held[k]):
            held[k] = held[k - 1]
    assert np.array_equal(run.estimate[:, 0], held)


def test_estimation_metrics_are_those_of_the_recorded_estimate():
    sc = hauv.Scenario(duration=20.0, sensors=Sensors(), estimator=Estimator.ekf())
    run = hauv.simulate(sc, seed=2)
    d = np.hypot(*(run.estimate[:, :2] - run.state[:-1, :2]).T)
    h = np.degrees(np.abs(np.angle(np.exp(1j * (run.estimate[:, 2] - run.state[:-1, 2])))))
    assert run.metrics["max_estimation_error_m"] == pytest.approx(d.max(), rel=1e-12)
    assert run.metrics["rms_estimation_error_m"] == pytest.approx(np.sqrt(np.mean(d * d)), rel=1e-12)
    assert run.metrics["max_heading_estimation_error_deg"] == pytest.approx(h.max(), rel=1e-9)


def consistent_scenario(duration=30.0):
    """A plant that is the EKF's model exactly (no uncertainty, no lag, still water, linear
    damping, so that linearising loses nothing while the filter, with no process noise,
    grows ever surer), noisy unbiased sensors, the initial error drawn from the filter's
    initial covariance: a consistent filter's NEES is chi-square with 6 degrees of freedom.
    (With the quadratic drag in a current and no process noise the filter's velocity
    variance falls to 1e-15 m^2/s^2, below what linearising leaves: a real filter is given
    force_noise for that.)"""
    sensors = Sensors(position=Sensor(rate_hz=2.0, sigma=0.2), heading=Sensor(rate_hz=10.0, sigma=1.0),
                      velocity=Sensor(rate_hz=5.0, sigma=0.01), yaw_rate=Sensor(rate_hz=20.0, sigma=0.3),
                      current=None, current_known=True)
    ekf = Estimator.ekf(force_noise=0.0, bias_noise=0.0, initial_sigma=(0.3, 3.0, 0.05, 0.5), bias_sigma=0.0)
    linear = dataclasses.replace(hauv.VehicleParams(), x_uu=0.0, y_vv=0.0, n_rr=0.0)
    still = hauv.Current(speed=0.0, speed_sigma=0.0, direction_sigma_deg=0.0)
    return hauv.Scenario(duration=duration, uncertainty=0.0, vehicle=linear, current=still, sensors=sensors,
                         estimator=ekf)


def test_the_ekf_is_consistent_its_nees_within_the_chi_square_band():
    sc, runs = consistent_scenario(), 50
    nees = np.array([hauv.simulate(sc, seed=s).nees for s in range(runs)])
    mean = nees.mean(axis=0)[::10]  # every 0.1 s
    lo, hi = (scipy_stats.chi2.ppf(q, 6 * runs) / runs for q in (0.025, 0.975))
    inside = np.mean((mean >= lo) & (mean <= hi))
    assert inside >= 0.85, (inside, lo, hi, mean.min(), mean.max())
    assert 0.85 * 6 <= nees.mean() <= 1.15 * 6, nees.mean()


@pytest.mark.parametrize("estimator", [Estimator.passive(), Estimator.ekf()], ids=["passive", "ekf"])
def test_with_the_default_kit_the_p95_excursion_is_above_the_perfect_one_and_at_most_five_times_it(estimator):
    base = hauv.Scenario.paper_simulation()
    perfect = hauv.monte_carlo(base, runs=100, seed=0, progress=False).summary()["max_position_error_m"]["p95"]
    sc = base.replace(sensors=Sensors(), estimator=estimator)
    r1 = hauv.monte_carlo(sc, runs=100, seed=0, threads=1, progress=False)
    r2 = hauv.monte_carlo(sc, runs=100, seed=0, threads=2, progress=False)
    for name in (*hauv.METRIC_NAMES, *hauv.ESTIMATION_METRIC_NAMES):
        assert r1.metrics[name].tobytes() == r2.metrics[name].tobytes(), name
    p95 = r1.summary()["max_position_error_m"]["p95"]
    assert perfect < p95 <= 5 * perfect, (perfect, p95)
    assert not r1.metrics["diverged"].any()


@pytest.mark.parametrize("estimator", [Estimator.passive(), Estimator.ekf()], ids=["passive", "ekf"])
def test_an_estimator_left_without_position_fixes_drifts_away(estimator):
    # From 10 s on, no position fix: the estimate dead-reckons on the velocity and drifts,
    # and the error grows well beyond what it was with fixes.
    kit = Sensors()
    sc = hauv.Scenario(duration=120.0, sensors=kit, estimator=estimator)
    lost = sc.replace(sensors=dataclasses.replace(kit, position=dataclasses.replace(kit.position, gaps=((10.0, 1e9),))))
    err = lambda run: np.hypot(*(run.estimate[:, :2] - run.state[:-1, :2]).T)  # noqa: E731
    with_fixes = err(hauv.simulate(sc, seed=1))[-3000:].mean()
    without = err(hauv.simulate(lost, seed=1))[-3000:].mean()
    assert without > 3 * with_fixes, (with_fixes, without)


@pytest.mark.parametrize("current, known", [(Sensor(rate_hz=1.0, sigma=0.05), True), (None, True), (None, False)],
                         ids=["measured", "known", "unknown"])
def test_the_law_is_handed_the_measured_the_true_or_no_current(current, known):
    handed = []

    class Recording(hauv.Controller):
        def force(self, t, state, target, current):
            handed.append(np.array(current, dtype=float).reshape(-1, 2)[0].copy())
            return np.zeros((1, 3))

    sc = hauv.Scenario(duration=5.0, sensors=Sensors(**EXACT, current=current, current_known=known), estimator=None)
    run = hauv.simulate(sc, Recording(), seed=4)
    handed = np.array(handed)
    if current is not None:
        got = run.measurement[:, 6:]
        rows = np.isfinite(got[:, 0])
        assert rows.sum() == 5 and np.abs(got[rows] - run.current[rows]).max() < 0.3
        # Held between the 1 Hz samples.
        held = np.repeat(got[rows], 100, axis=0)[:len(handed)]
        assert np.array_equal(handed, held)
    elif known:
        assert np.array_equal(handed, run.current)
    else:
        assert not handed.any()


def test_a_law_of_ones_own_is_given_the_estimate():
    seen = []

    class Recording(hauv.Controller):
        def force(self, t, state, target, current):
            seen.append(np.array(state, dtype=float).reshape(-1, 6)[0].copy())
            return np.zeros((1, 3))

    sc = hauv.Scenario(duration=1.0, sensors=Sensors(), estimator=Estimator.passive())
    run = hauv.simulate(sc, Recording(), seed=0)
    assert np.array_equal(np.array(seen), run.estimate)


def test_every_width_gives_the_same_bits_with_an_estimator():
    script = ("import hashlib, hauv, numpy as np\n"
              "sc = hauv.Scenario(duration=3.0, sensors=hauv.Sensors(), estimator=hauv.Estimator.{e}())\n"
              "r = hauv.monte_carlo(sc, runs=11, seed=4, threads=2, progress=False)\n"
              "print(hashlib.sha256(b''.join(np.ascontiguousarray(r.metrics[k]).tobytes() "
              "for k in sorted(r.metrics))).hexdigest())\n")
    for e in ("passive", "ekf"):
        got = {simd: subprocess.run([sys.executable, "-c", script.format(e=e)], env=dict(os.environ, HAUV_SIMD=simd),
                                    capture_output=True, text=True, check=True, timeout=600).stdout
               for simd in ("sse2", "avx2", "avx512")}
        assert len(set(got.values())) == 1, got


def test_sensors_leave_the_runs_other_draws_alone_and_channels_leave_each_other_alone():
    base = hauv.Scenario(duration=2.0)
    a = hauv.simulate(base, seed=1)
    b = hauv.simulate(base.replace(sensors=Sensors(), estimator=Estimator.ekf()), seed=1)
    assert np.array_equal(a.factors, b.factors) and a.current.tobytes() == b.current.tobytes()
    rf = hauv.RandomFault(at=(0.5, 1.5))
    fa = hauv.monte_carlo(base, runs=6, seed=1, random_fault=rf, progress=False)
    fb = hauv.monte_carlo(base.replace(sensors=Sensors(), estimator=Estimator.ekf()), runs=6, seed=1, random_fault=rf,
                          progress=False)
    assert np.array_equal(fa.fault_thruster, fb.fault_thruster) and np.array_equal(fa.fault_at, fb.fault_at)
    # One channel's settings do not move another's noise; the estimator does not move any.
    kit = Sensors()
    noisier = dataclasses.replace(kit, position=dataclasses.replace(kit.position, sigma=0.5, dropout=0.3))
    c = hauv.simulate(base.replace(sensors=kit, estimator=None), seed=1)
    d = hauv.simulate(base.replace(sensors=noisier, estimator=None), seed=1)
    e = hauv.simulate(base.replace(sensors=kit, estimator=Estimator.passive()), seed=1)
    # The heading's error (bias and noise), to rounding: the trajectories differ.
    heading = lambda r: r.measurement[:, 2] - r.state[:-1, 2]  # noqa: E731
    assert np.allclose(heading(c), heading(d), rtol=0, atol=1e-12, equal_nan=True)
    assert np.allclose(heading(c), heading(e), rtol=0, atol=1e-12, equal_nan=True)
    assert np.isfinite(heading(c)).sum() == 20 and np.nanstd(heading(c)) > 1e-3


def test_files_keep_the_sensors_and_the_estimation_metrics(tmp_path):
    sc = hauv.Scenario(duration=3.0, sensors=Sensors(position=Sensor(rate_hz=2.0, sigma=0.1, gaps=((1.0, 1.5),)),
                                                     current=Sensor(rate_hz=1.0, sigma=0.02)),
                       estimator=Estimator.passive(bandwidth=0.7))
    table = hauv.io.scenario_table(sc)
    assert hauv.io.apply(hauv.Scenario(), table, "table") == sc
    run = hauv.simulate(sc, seed=1)
    back = hauv.load(run.save(tmp_path / "run.parquet"))
    assert back.scenario == sc and np.array_equal(back.estimate, run.estimate)
    assert np.array_equal(back.measurement, run.measurement, equal_nan=True)
    assert back.metrics == run.metrics
    mc = hauv.monte_carlo(sc, runs=5, seed=0, progress=False)
    mback = hauv.load(mc.save(tmp_path / "mc.parquet"))
    for name in hauv.ESTIMATION_METRIC_NAMES:
        assert np.array_equal(mback.metrics[name], mc.metrics[name])


def test_a_scenario_file_reads_sensors_and_an_estimator(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text('duration = 2.0\n[sensors]\npreset = "perfect"\nposition = { rate_hz = 2.0, sigma = 0.1 }\n'
                    'current_known = false\n[estimator]\nkind = "ekf"\nforce_noise = [1.0, 2.0, 3.0]\n')
    sc = hauv.read_scenario(path)
    assert sc.sensors.position == Sensor(rate_hz=2.0, sigma=0.1) and sc.sensors.heading == Sensor()
    assert not sc.sensors.current_known and sc.estimator == Estimator.ekf(force_noise=(1.0, 2.0, 3.0))
    path.write_text('[sensors]\nposition = "usbl"\n')
    with pytest.raises(hauv.ConfigError, match="position"):
        hauv.read_scenario(path)


@pytest.mark.parametrize("make, error, words", [
    (lambda: Sensor(sigma=-1.0), ValueError, "sigma"),
    (lambda: Sensor(sigma=True), TypeError, "sigma"),
    (lambda: Sensor(rate_hz=0.0), ValueError, "rate_hz"),
    (lambda: Sensor(dropout=1.5), ValueError, "dropout"),
    (lambda: Sensor(gaps=((2.0, 1.0),)), ValueError, "gaps"),
    (lambda: Sensor(gaps="soon"), TypeError, "gaps"),
    (lambda: Sensor(gaps={(1.0, 2.0)}), TypeError, "gaps"),
    (lambda: hauv.study.boundary_layer(hauv.Scenario(sensors=Sensors(), estimator=Estimator.ekf()), phi={0.1, 0.2}),
     TypeError, "phi"),
    (lambda: Sensors(position="usbl"), TypeError, "position"),
    (lambda: Sensors(current_known="yes"), TypeError, "current_known"),
    (lambda: Estimator.ekf(force_noise=(1.0, 2.0)), ValueError, "force_noise"),
    (lambda: Estimator.ekf(bias_noise=-1.0), ValueError, "bias_noise"),
    (lambda: Estimator.passive(bandwidth=0.0), ValueError, "bandwidth"),
    (lambda: Estimator.passive(bandwidth="fast"), TypeError, "bandwidth"),
    (lambda: Estimator("kalman"), ValueError, "kind"),
    (lambda: hauv.Scenario(sensors=Sensors(position=None)), ValueError, "estimator"),
    (lambda: hauv.Scenario(sensors=Sensors(position=Sensor(rate_hz=500.0)), estimator=Estimator.ekf()),
     ValueError, "rate_hz"),
    (lambda: hauv.Scenario(estimator="ekf"), TypeError, "estimator"),
])
def test_bad_input_is_refused_by_name(make, error, words):
    with pytest.raises(error, match=words) as info:
        make()
    assert isinstance(info.value, hauv.HauvError)


def test_the_boundary_layer_trades_chatter_for_accuracy_under_noise_and_the_figure_says_so():
    import matplotlib

    matplotlib.use("Agg")
    sc = hauv.Scenario(duration=10.0, sensors=Sensors(), estimator=Estimator.ekf())
    bl = hauv.study.boundary_layer(sc, phi=(0.005, 0.05, 1.0), runs=6, law=hauv.SlidingMode(beta=(20.0, 20.0, 5.0)))
    # With noise a thin layer chatters: several times the thick one's; with perfect sensors
    # the thick layer gives up accuracy instead.
    assert np.all(np.diff(bl.noisy_chattering) < 0) and bl.noisy_chattering[0] > 2 * bl.noisy_chattering[-1]
    assert bl.perfect_rms_error_m[-1] > bl.perfect_rms_error_m[0]
    assert bl.perfect_chattering.max() < 1.5 * bl.perfect_chattering.min()
    ax = bl.plot()
    lines = {line.get_label(): line for line in ax.get_lines()}
    assert set(lines) == {"with the scenario's sensors and estimator", "perfect sensors"}
    assert np.array_equal(lines["perfect sensors"].get_xdata(), bl.perfect_rms_error_m)
    assert np.array_equal(lines["with the scenario's sensors and estimator"].get_ydata(), bl.noisy_chattering)
    assert "RMS position error" in ax.get_xlabel() and "chattering" in ax.get_ylabel()
    assert [t.get_text() for t in ax.texts][:3] == ["φ = 0.005", "φ = 0.05", "φ = 1"]
    with pytest.raises(ValueError, match="perfect sensors"):
        hauv.study.boundary_layer(hauv.Scenario(duration=1.0))
    with pytest.raises(ValueError, match="phi"):
        hauv.study.boundary_layer(sc, phi=(0.1, -1.0))


def test_the_run_figure_draws_the_estimate_beside_the_path():
    import matplotlib

    matplotlib.use("Agg")
    run = hauv.simulate(hauv.Scenario(duration=3.0, sensors=Sensors(), estimator=Estimator.ekf()), seed=0)
    fig = run.plot()
    lines = {line.get_label(): line for ax in fig.get_axes() for line in ax.get_lines()}
    est = lines["estimate"]
    # Drawn as the other paths are, east on x and north on y.
    assert np.array_equal(est.get_xdata(), run.estimate[:, 1]) and np.array_equal(est.get_ydata(), run.estimate[:, 0])
    plain = hauv.simulate(hauv.Scenario(duration=3.0), seed=0).plot()
    assert "estimate" not in {line.get_label() for ax in plain.get_axes() for line in ax.get_lines()}


def test_the_cli_runs_with_sensors_and_an_estimator(capsys, tmp_path):
    import argparse

    from hauv.cli import main
    from hauv.cli._common import add_scenario_options, scenario_from_args

    assert main(["simulate", "--duration", "3", "--sensors", "bluerov2", "--estimator", "passive"]) == 0
    out = capsys.readouterr().out
    assert "estimation" in out
    # --sensors bluerov2 means the EKF only where neither an option nor the file names one.
    p = argparse.ArgumentParser()
    add_scenario_options(p)
    path = tmp_path / "s.toml"
    path.write_text('[estimator]\nkind = "passive"\n')
    assert scenario_from_args(p.parse_args(["--config", str(path), "--sensors", "bluerov2"])).estimator.kind == "passive"
    assert scenario_from_args(p.parse_args(["--sensors", "bluerov2"])).estimator.kind == "ekf"
    assert scenario_from_args(p.parse_args(["--sensors", "bluerov2", "--estimator", "none"])).estimator is None


def test_a_failure_with_sensors_reports_both_the_wrench_and_the_estimation_and_keeps_them(tmp_path):
    sc = hauv.Scenario(duration=3.0, faults=(hauv.ThrusterFault(1, at=1.0),), sensors=Sensors(),
                       estimator=Estimator.passive())
    run = hauv.simulate(sc, seed=0)
    names = hauv.model.metrics.metric_names(run.metrics)
    assert names[-6:] == (*hauv.WRENCH_METRIC_NAMES, *hauv.ESTIMATION_METRIC_NAMES)
    mc = hauv.monte_carlo(sc, runs=4, seed=0, progress=False)
    back = hauv.load(mc.save(tmp_path / "both.parquet"))
    for name in (*hauv.WRENCH_METRIC_NAMES, *hauv.ESTIMATION_METRIC_NAMES):
        assert np.array_equal(back.metrics[name], mc.metrics[name]) and np.isfinite(mc.metrics[name]).all()


@pytest.mark.parametrize("estimator", [Estimator.ekf(), Estimator.passive()], ids=["ekf", "passive"])
def test_a_plant_with_sensors_stepped_on_its_estimate_is_simulates_run(estimator):
    # The kit with a current meter (so the law is given a measured current), and a failure
    # the residual detector learns of: each vehicle stepped with the SMC's force on what the
    # plant says a law is given follows simulate's run to the bit, as does a rollout.
    kit = Sensors(current=Sensor(rate_hz=2.0, sigma=0.02), current_known=False)
    sc = hauv.Scenario(duration=3.0, sensors=kit, estimator=estimator,
                       faults=(hauv.ThrusterFault(1, at=1.0, kind="drive_off", value=0.8, detection="residual"),))
    law = hauv.SlidingMode()
    plant = hauv.Plant(sc, vehicles=3, seed=4, threads=2)
    runs = [hauv.simulate(sc, law, seed=hauv.run_seed(4, i)) for i in range(3)]
    for k in range(sc.steps):
        for i, run in enumerate(runs):
            np.testing.assert_array_equal(plant.estimate[i], run.estimate[k])
            np.testing.assert_array_equal(plant.measurement[i], run.measurement[k])
        plant.step(law.force(plant.estimate, target=sc.target, current=plant.current_given))
        for i, run in enumerate(runs):
            np.testing.assert_array_equal(plant.state[i], run.state[k + 1])
    # The current given is the measured one: not the truth.
    assert not np.array_equal(plant.current_given, plant.current)
    plant.reset()
    out = plant.rollout(sc.steps, law)
    for i, run in enumerate(runs):
        np.testing.assert_array_equal(out.state[:, i], run.state)
    plain = hauv.Plant(hauv.Scenario(duration=1.0), vehicles=2)
    assert plain.estimate is None and plain.measurement is None and plain.current_given is None
