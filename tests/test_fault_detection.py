"""Failures as they happen, the rest of issue 22 part 3: the residual detector
(`detection="residual"`) and its stated bound, and Monte Carlo over failure kind, value and
delay as well as thruster and time."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

import hauv
from hauv.cli import main
from hauv.errors import ChoiceError, HauvTypeError, ParameterError
from hauv.io.scenario_files import scenario_table


def first_step_at(t: float, dt: float) -> int:
    """The least k with k dt >= t, in the arithmetic the rule is stated in."""
    k = max(math.ceil(t / dt), 0)
    while k > 0 and (k - 1) * dt >= t:
        k -= 1
    while k * dt < t:
        k += 1
    return k


def bound(at, dt, lag, delta, threshold_n, hold):
    """docs/model.md §6's bound on when a residual detector knows a failure that acts from
    `at` with a mismatch of at least `delta` N (one sign) between what the thruster is asked
    and what it gives: at + T ln(delta / (delta - threshold)) + (H + 1) dt."""
    hold_steps = max(first_step_at(hold, dt), 1)
    rise = 0.0 if lag == 0.0 else lag * math.log(delta / (delta - threshold_n))
    return at + rise + (hold_steps + 1) * dt


def _bluerov2(duration=12.0):
    return hauv.Scenario(duration=duration, vehicle=hauv.VehicleParams.bluerov2_heavy(),
                         thrusters=hauv.ThrusterLayout.bluerov2_heavy())


def _check_bound(sc, thruster, at, detector, run):
    """The run's known time lies after the failure and, where the least mismatch the run
    shows between the failure and the detection (delta) exceeds the threshold, within the
    bound. Whether the bound applied."""
    t_known = run.fault_known_at[0]
    assert at <= t_known, "known before it failed"
    dt = sc.dt
    k0, k1 = first_step_at(at, dt), int(round(t_known / dt))
    th = sc.thrusters.thrusters[thruster]
    pinned = th.forward_max  # a drive-off at full forward thrust
    mismatch = pinned - run.thrust[k0:k1, thruster]
    assert (mismatch > 0).all()
    threshold_n = detector.threshold * max(th.forward_max, th.reverse_max)
    if mismatch.min() <= threshold_n:
        return False
    assert t_known <= bound(at, dt, th.time_constant, float(mismatch.min()), threshold_n, detector.hold) + 1e-9
    return True


@pytest.mark.parametrize("scenario", [hauv.Scenario(duration=12.0), _bluerov2()], ids=["paper", "bluerov2"])
def test_a_residual_detector_learns_within_the_stated_bound(scenario):
    det = hauv.ResidualDetector()
    fault = hauv.ThrusterFault(1, at=6.0, kind="drive_off", value=1.0, detection=det)
    run = hauv.simulate(scenario.replace(faults=(fault,)), seed=3)
    assert _check_bound(scenario, 1, 6.0, det, run)
    # Learning sooner than a fixed half second and better than never.
    assert run.fault_known_at[0] < 6.0 + 0.5
    never = hauv.simulate(scenario.replace(faults=(dataclasses.replace(fault, detection="delay", known_after=None),)),
                          seed=3)
    assert np.isnan(never.fault_known_at[0])
    assert run.metrics["max_position_error_m"] < never.metrics["max_position_error_m"]


@settings(max_examples=12, deadline=None)
@given(threshold=st.floats(0.02, 0.3), hold=st.floats(0.0, 0.3), at=st.floats(1.0, 4.0),
       thruster=st.integers(0, 3), lagged=st.booleans())
def test_the_bound_holds_over_generated_detectors(threshold, hold, at, thruster, lagged):
    sc = _bluerov2(duration=6.0) if lagged else hauv.Scenario(duration=6.0)
    det = hauv.ResidualDetector(threshold=threshold, hold=hold)
    run = hauv.simulate(sc.replace(faults=(hauv.ThrusterFault(thruster, at=at, kind="drive_off", value=1.0,
                                                              detection=det),)), seed=5)
    assert np.isfinite(run.fault_known_at[0])
    assume(_check_bound(sc, thruster, at, det, run))


def test_the_detector_learns_each_kind_and_what_it_learns_is_the_truth():
    sc = hauv.Scenario(duration=8.0, current=hauv.Current(speed=0.5, direction_deg=90.0))
    for kind, value in [("loss", None), ("stuck", -0.5), ("intermittent", 1.0)]:
        f = hauv.ThrusterFault(2, at=3.0, kind=kind, value=value, detection="residual")
        run = hauv.simulate(sc.replace(faults=(f,)), seed=1)
        t = run.fault_known_at[0]
        assert 3.0 < t < 4.0, kind
        k = int(round(t / sc.dt))
        # From then on the allocator commands within what the thruster can give.
        after = run.thrust[k + 1:, 2]
        expect = {"loss": 0.0, "stuck": -0.5 * sc.thrusters.thrusters[2].reverse_max, "intermittent": 0.0}[kind]
        np.testing.assert_array_equal(after, expect)
    # A delay as before: known from the first step at at + known_after.
    run = hauv.simulate(sc.replace(faults=(hauv.ThrusterFault(2, at=3.0, known_after=0.25),)), seed=1)
    assert run.fault_known_at[0] == first_step_at(3.25, sc.dt) * sc.dt


def test_a_failure_the_allocator_is_not_asked_to_see_stays_unseen():
    # A thruster stuck at 0 N that the allocator never asks for force: no residual.
    sc = hauv.Scenario(duration=4.0, start=(0.0, 0.0, 0.0), target=(0.0, 0.0, 0.0),
                       current=hauv.Current(speed=0.0, speed_sigma=0.0, direction_sigma_deg=0.0))
    run = hauv.simulate(sc.replace(faults=(hauv.ThrusterFault(0, at=1.0, kind="stuck", value=0.0,
                                                              detection="residual"),)), seed=0)
    assert np.abs(run.thrust[:, 0]).max() < 0.1 * 100.0
    assert np.isnan(run.fault_known_at[0])


def _mixture(known_after=(0.1, 0.6), **kw):
    return hauv.RandomFault(at=(1.0, 5.0), kind=("loss", "stuck", "drive_off", "intermittent"),
                            value={"stuck": (-1.0, 1.0), "drive_off": (0.5, 1.0), "intermittent": (0.5, 2.0)},
                            known_after=known_after, **kw)


def test_monte_carlo_draws_kind_value_and_delay_and_each_run_is_its_simulate():
    sc = hauv.Scenario(duration=6.0)
    rf = _mixture()
    res = hauv.monte_carlo(sc, runs=64, seed=7, random_fault=rf, progress=False)
    assert set(res.fault_kind) == {"loss", "stuck", "drive_off", "intermittent"}
    for kind in rf.kinds:
        v = res.fault_value[res.fault_kind == kind]
        if kind == "loss":
            assert np.isnan(v).all()
        else:
            lo, hi = rf.value_of(kind)
            assert ((lo <= v) & (v <= hi)).all() and np.unique(v).size == v.size, kind
    assert ((0.1 <= res.fault_known_after) & (res.fault_known_after <= 0.6)).all()
    expect = [first_step_at(a + k, sc.dt) * sc.dt for a, k in zip(res.fault_at, res.fault_known_after)]
    np.testing.assert_array_equal(res.fault_known_at, expect)
    # The thruster and time are those a one-kind sweep draws on the same seeds.
    plain = hauv.monte_carlo(sc, runs=64, seed=7, random_fault=hauv.RandomFault(at=(1.0, 5.0)), progress=False)
    np.testing.assert_array_equal(res.fault_thruster, plain.fault_thruster)
    np.testing.assert_array_equal(res.fault_at, plain.fault_at)
    # Each run is simulate with its drawn failure as a scenario's.
    for i in range(0, 64, 9):
        kind = str(res.fault_kind[i])
        f = hauv.ThrusterFault(int(res.fault_thruster[i]), at=float(res.fault_at[i]), kind=kind,
                               value=None if kind == "loss" else float(res.fault_value[i]),
                               known_after=float(res.fault_known_after[i]))
        run = hauv.simulate(sc.replace(faults=(f,)), seed=int(res.run_seeds[i]))
        for name in hauv.METRIC_NAMES:
            assert run.metrics[name] == res.metrics[name][i], (i, name)
        assert run.fault_known_at[0] == res.fault_known_at[i]


def test_a_drawn_failure_with_a_detector_is_bit_identical_on_any_thread_count():
    sc = hauv.Scenario(duration=6.0)
    rf = _mixture(known_after=None, detection=hauv.ResidualDetector(threshold=0.05, hold=0.05))
    one = hauv.monte_carlo(sc, runs=24, seed=2, random_fault=rf, threads=1, progress=False)
    two = hauv.monte_carlo(sc, runs=24, seed=2, random_fault=rf, threads=2, progress=False)
    for name in (*hauv.METRIC_NAMES, *hauv.WRENCH_METRIC_NAMES):
        np.testing.assert_array_equal(one.metrics[name], two.metrics[name])
    np.testing.assert_array_equal(one.fault_known_at, two.fault_known_at)
    assert rf.known_after is None and np.isnan(one.fault_known_after).all()
    known = np.isfinite(one.fault_known_at)
    assert known.sum() >= 12 and (one.fault_known_at[known] >= one.fault_at[known]).all()


def test_files_keep_the_detector_and_the_draws(tmp_path):
    det = hauv.ResidualDetector(threshold=0.2, hold=0.05)
    sc = hauv.Scenario(duration=3.0, faults=(hauv.ThrusterFault(1, at=1.0, kind="drive_off", value=0.8, detection=det),
                                             hauv.ThrusterFault(2, at=1.5)))
    table = scenario_table(sc)["fault"]
    assert table[0]["detection"] == {"threshold": 0.2, "hold": 0.05} and "known_after" not in table[0]
    assert "detection" not in table[1]  # a delayed loss's table as it always was
    run = hauv.simulate(sc, seed=2)
    back = hauv.load(run.save(tmp_path / "run.parquet"))
    assert back.scenario.faults == sc.faults
    np.testing.assert_array_equal(back.fault_known_at, run.fault_known_at)
    toml = tmp_path / "sc.toml"
    toml.write_text('duration = 3.0\n[[fault]]\nthruster = 1\nat = 1.0\ndetection = "residual"\n'
                    '[[fault]]\nthruster = 2\nat = 1.0\ndetection = {threshold = 0.3, hold = 0.2}\n')
    faults = hauv.read_scenario(toml).faults
    assert faults[0].detection == hauv.ResidualDetector() and faults[0].known_after is None
    assert faults[1].detection == hauv.ResidualDetector(threshold=0.3, hold=0.2)
    toml.write_text('duration = 3.0\n[[fault]]\nthruster = 1\nat = 1.0\ndetection = {threshold = 0.3, when = 1}\n')
    with pytest.raises(hauv.errors.ConfigError, match="when"):
        hauv.read_scenario(toml)
    rf = _mixture()
    res = hauv.monte_carlo(hauv.Scenario(duration=6.0), runs=8, seed=1, random_fault=rf, progress=False)
    loaded = hauv.load(res.save(tmp_path / "mc.parquet"))
    assert loaded.random_fault == rf
    for key in ("kind", "value", "known_after", "known_at"):
        np.testing.assert_array_equal(loaded.fault_draws[key], res.fault_draws[key])
    assert list(res.to_pandas()["fault_kind"]) == list(res.fault_kind)


def test_the_cli_takes_residual_detection(tmp_path, capsys):
    assert main(["simulate", "--duration", "3", "--fault", "1", "1.0", "--fault-kind", "drive_off",
                 "--fault-value", "1", "--fault-detection", "residual"]) == 0
    capsys.readouterr()
    for args in (["--fault-detection", "residual", "--fault-known-after", "0.2"],
                 ["--fault-detection", "residual", "--fault-never-known"]):
        assert main(["simulate", "--duration", "1", "--fault", "1", "0.5", *args]) == 2
        err = capsys.readouterr().err
        assert "--fault-detection" in err and "Traceback" not in err
    assert main(["simulate", "--duration", "1", "--fault-detection", "residual"]) == 2
    assert "--fault-detection" in capsys.readouterr().err


def test_detection_and_draws_are_checked_and_named():
    with pytest.raises(ChoiceError, match="detection 'oracle'"):
        hauv.ThrusterFault(0, at=1.0, detection="oracle")
    with pytest.raises(HauvTypeError, match="^detection"):
        hauv.ThrusterFault(0, at=1.0, detection=1)
    for kw, word in [({"threshold": 0.0}, "threshold"), ({"threshold": 1.5}, "threshold"),
                     ({"hold": -0.1}, "hold"), ({"hold": float("nan")}, "hold")]:
        with pytest.raises(ParameterError, match=f"^{word}"):
            hauv.ResidualDetector(**kw)
    with pytest.raises(HauvTypeError, match="^threshold"):
        hauv.ResidualDetector(threshold=True)
    with pytest.raises(HauvTypeError, match="^hold"):
        hauv.ResidualDetector(hold="0.1")
    bad = [({"kind": ()}, ParameterError, "kind"), ({"kind": ("stuck", "stuck"), "value": 0.5}, ParameterError, "kind"),
           ({"kind": ("stuck", "jammed"), "value": 0.5}, ChoiceError, "unknown kind"),
           ({"kind": ("stuck", "intermittent"), "value": 0.5}, ParameterError, "value"),
           ({"kind": ("stuck", "intermittent"), "value": {"stuck": 0.5}}, ParameterError, "value"),
           ({"kind": ("loss", "stuck")}, ParameterError, "value"),
           ({"kind": "stuck", "value": (0.9, 0.1)}, ParameterError, "value"),
           ({"kind": "stuck", "value": (0.5, 1.5)}, ParameterError, "value"),
           ({"kind": "stuck", "value": ("a", 1.0)}, HauvTypeError, "value"),
           ({"kind": "intermittent", "value": (0.0, 1.0)}, ParameterError, "value"),
           ({"known_after": (0.5, 0.1)}, ParameterError, "known_after"),
           ({"known_after": (-0.5, 0.1)}, ParameterError, "known_after"),
           ({"known_after": (0.1, 0.2, 0.3)}, HauvTypeError, "known_after")]
    for kw, error, word in bad:
        with pytest.raises(error, match=f"^{word}"):
            hauv.RandomFault(at=(0.0, 1.0), **kw)
    # An intermittent range's short end must span two steps, in a sweep's loop.
    with pytest.raises(ParameterError, match="^value"):
        hauv.monte_carlo(hauv.Scenario(duration=2.0), runs=2, progress=False,
                         random_fault=hauv.RandomFault(at=(0.0, 1.0), kind="intermittent", value=(0.015, 1.0)))
    rf = _mixture()
    assert hash(rf) == hash(_mixture()) and rf == _mixture()
    assert rf.value_of("loss") is None and rf.value_of("intermittent") == (0.5, 2.0)


def test_two_failures_of_one_thruster_are_each_learnt_of_when_they_act():
    # Dead at 1 s (known 0.5 s later), stuck at 50 N from 3 s (residual): the first
    # failure's residual is not taken for the second, learnt of after it acts, as the
    # thruster then is.
    sc = hauv.Scenario(duration=4.0)
    faults = (hauv.ThrusterFault(1, at=1.0), hauv.ThrusterFault(1, at=3.0, kind="stuck", value=0.5,
                                                                  detection="residual"))
    run = hauv.simulate(sc.replace(faults=faults), seed=0)
    assert run.fault_known_at[0] == 1.5 and 3.0 < run.fault_known_at[1] < 3.2
    k = int(round(run.fault_known_at[1] / sc.dt))
    np.testing.assert_array_equal(run.thrust[k:, 1], 50.0)
    np.testing.assert_array_equal(run.thrust[151:300, 1], 0.0)


def test_a_delay_beside_a_detector_is_refused_and_old_files_know_when():
    with pytest.raises(ParameterError, match="^known_after"):
        hauv.ThrusterFault(0, at=1.0, detection="residual", known_after=2.0)
    with pytest.raises(HauvTypeError, match="^known_after"):
        hauv.ThrusterFault(0, at=1.0, detection="residual", known_after="x")
    with pytest.raises(ParameterError, match="^known_after"):
        hauv.RandomFault(at=(0.0, 1.0), detection="residual", known_after=(0.1, 0.2))
    with pytest.raises(HauvTypeError, match="detection"):
        hauv.ThrusterFault(0, at=1.0, detection={"threshold": 0.2})
    # A range of one number is that number; a loss's empty table is no value.
    assert hauv.RandomFault(at=(0.0, 1.0), known_after=(0.5, 0.5)) == hauv.RandomFault(at=(0.0, 1.0))
    assert hauv.RandomFault(at=(0.0, 1.0), value={}).value is None


def test_the_failure_figure_says_what_was_drawn():
    import matplotlib
    matplotlib.use("Agg")
    from hauv import plotting

    res = hauv.monte_carlo(hauv.Scenario(duration=6.0), runs=8, seed=1, progress=False, random_fault=_mixture())
    title = plotting.plot_error_vs_fault(res)._suptitle.get_text()
    assert "stuck at -1 to 1 of full thrust" in title and "intermittent, period 0.5 to 2 s" in title
    assert "known 0.1 to 0.6 s later" in title
    res = hauv.monte_carlo(hauv.Scenario(duration=3.0), runs=4, seed=1, progress=False,
                           random_fault=hauv.RandomFault(at=(0.5, 1.5), detection="residual"))
    assert "known by residual detection" in plotting.plot_error_vs_fault(res)._suptitle.get_text()


def test_files_from_before_the_draws_were_kept_know_when_the_allocator_learnt(tmp_path):
    import json

    import pyarrow.parquet as pq
    from hauv.io.result_files import KEY

    rf = hauv.RandomFault(at=(1.0, 3.0), known_after=0.3)
    res = hauv.monte_carlo(hauv.Scenario(duration=4.0), runs=6, seed=2, random_fault=rf, progress=False)
    path = res.save(tmp_path / "mc.parquet")
    table = pq.read_table(path)
    pq.write_table(table.drop_columns(["fault_kind", "fault_value", "fault_known_after_s", "fault_known_at_s"])
                   .replace_schema_metadata(table.schema.metadata), path)
    back = hauv.load(path)
    np.testing.assert_array_equal(back.fault_known_at, res.fault_known_at)
    assert set(back.fault_kind) == {"loss"} and np.isnan(back.fault_value).all()
    # A run's file without fault_known_at: the kernel's rule, NaN for a fault never known.
    sc = hauv.Scenario(duration=3.0, faults=(hauv.ThrusterFault(1, at=0.7, known_after=0.3),
                                             hauv.ThrusterFault(2, at=1.0, known_after=None)))
    run = hauv.simulate(sc, seed=1)
    path = run.save(tmp_path / "run.parquet")
    table = pq.read_table(path)
    doc = json.loads(table.schema.metadata[KEY])
    del doc["fault_known_at"]
    pq.write_table(table.replace_schema_metadata({KEY: json.dumps(doc)}), path)
    np.testing.assert_array_equal(hauv.load(path).fault_known_at, run.fault_known_at)
