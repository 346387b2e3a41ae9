"""Thrusters as they are (issue 22 part 2): hauv.ThrusterCurve and its T200 preset, thrusters
and layouts with curves, scenario and result files, and the energy metrics."""

import dataclasses
import hashlib
import math
import pickle

import numpy as np
import pytest
from hypothesis import example, given, strategies as st

import hauv
from hauv.model.curves import DEAD_BAND, T200_VOLTS

KGF = 9.80665

# Blue Robotics, "T200 Public Performance Data 10-20V (September 2019)": a few points
# transcribed by hand from the workbook's sheets (PWM us: Force kgf, Current A), rounded
# as hauv's data file keeps them: (volts, pwm) -> (kgf, amps).
PUBLISHED = {
    (10, 1900): (2.9257, 13.600), (10, 1100): (-2.3095, 13.617),
    (12, 1900): (3.7142, 16.912), (12, 1100): (-2.9037, 17.032),
    (14, 1100): (-3.5168, 20.707),
    (16, 1900): (5.2450, 23.830), (16, 1100): (-4.0695, 24.298), (16, 1896): (5.2208, 23.900),
    (18, 1900): (6.0161, 27.570), (18, 1100): (-4.5904, 28.215),
    (20, 1900): (6.7222, 31.208), (20, 1100): (-5.0356, 32.173), (20, 1472): (-0.0363, 0.050),
    (16, 1500): (0.0, 0.0), (16, 1528): (0.0, 0.0),
}


def _data_file():
    """hauv's T200 data file read here with numpy, apart from the loader."""
    lines = [line for line in hauv.model.curves._T200_FILE.read_text().splitlines() if not line.startswith("#")]
    names = lines[0].split(",")
    values = np.array([[float(x) for x in line.split(",")] for line in lines[1:]])
    return {name: values[:, j] for j, name in enumerate(names)}


def _envelope_points(v):
    """(command, thrust N, current A) of the file's sheet at `v` V where the published
    thrust is already never decreasing outward from neutral (the loader raises the few
    points that are not)."""
    d = _data_file()
    c = (d["pwm_us"] - 1500.0) / 400.0
    f = d[f"thrust_kgf_{v}v"] * KGF
    i = d[f"current_a_{v}v"]
    keep = np.ones(c.size, bool)
    for side in (c >= 0, c <= 0):
        idx = np.flatnonzero(side)
        idx = idx if side[-1] else idx[::-1]
        run = 0.0
        for k in idx:
            if abs(f[k]) < run:
                keep[k] = False
            run = max(run, abs(f[k]))
    return c[keep], f[keep], i[keep]


# ---- the T200 table -------------------------------------------------------------------


@pytest.mark.parametrize("volts", [10, 12, 14, 16, 18, 20])
def test_t200_reproduces_the_published_table_at_every_voltage(volts):
    curve = hauv.ThrusterCurve.t200(float(volts))
    c, f, i = _envelope_points(volts)
    # Every tabulated point whose thrust the data gives as never decreasing, exactly
    # (the file's own precision, 0.0001 kgf and 0.001 A).
    assert np.array_equal(curve.thrust(c), f)
    assert np.array_equal(curve.current(c), i)
    assert np.allclose(curve.power(c), volts * i, rtol=0, atol=1e-12)
    # And the points transcribed by hand from the workbook, to its rounding; one of them
    # (12 V, 1100 us: 2.9037 kgf, below 1104 us's 2.9166) is raised to never decrease.
    for (v, pwm), (kgf, amps) in PUBLISHED.items():
        if v == volts:
            cmd = (pwm - 1500) / 400
            if (v, pwm) == (12, 1100):
                assert curve.thrust(cmd) == -2.9166 * KGF == -curve.reverse_max
            else:
                assert curve.thrust(cmd) == pytest.approx(kgf * KGF, abs=0.5e-4 * KGF)
            assert curve.current(cmd) == pytest.approx(amps, abs=0.5e-3)


def test_t200_at_16_volts_is_the_issue_s_figures():
    t = hauv.ThrusterCurve.t200()
    assert t.volts == 16.0
    assert t.forward_max == pytest.approx(51.5, abs=0.1) and t.reverse_max == pytest.approx(39.9, abs=0.05)
    assert t.forward_max == 5.2450 * KGF and t.reverse_max == 4.0695 * KGF
    # Partial command: 1700 us is command 0.5.
    d = _data_file()
    row = np.flatnonzero(d["pwm_us"] == 1700)[0]
    assert t.thrust(0.5) == d["thrust_kgf_16v"][row] * KGF
    assert t.current(0.5) == d["current_a_16v"][row]


def test_t200_between_voltages_is_monotone_and_between_its_sheets():
    cmds = np.linspace(-1.0, 1.0, 81)
    for lo, hi in zip(T200_VOLTS, T200_VOLTS[1:]):
        a, b = hauv.ThrusterCurve.t200(lo), hauv.ThrusterCurve.t200(hi)
        prev = a.thrust(cmds)
        for v in np.linspace(lo, hi, 9)[1:]:
            f = hauv.ThrusterCurve.t200(float(v)).thrust(cmds)
            # Each command's thrust moves from one sheet's toward the other's, never back.
            step = f - prev
            assert np.all(step * np.sign(b.thrust(cmds) - a.thrust(cmds)) >= -1e-12)
            assert np.all(f >= np.minimum(a.thrust(cmds), b.thrust(cmds)) - 1e-12)
            assert np.all(f <= np.maximum(a.thrust(cmds), b.thrust(cmds)) + 1e-12)
            prev = f
    # Full-command thrust grows with the voltage.
    fwd = [hauv.ThrusterCurve.t200(v).forward_max for v in np.linspace(10, 20, 41)]
    assert np.all(np.diff(fwd) > 0)


@given(st.floats(10.0, 20.0), st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=20))
def test_thrust_never_decreases_and_is_zero_in_the_dead_band(volts, commands):
    for curve in (hauv.ThrusterCurve.t200(volts), hauv.ThrusterCurve.t200(volts).mirrored()):
        c = np.sort(np.array(commands))
        f = curve.thrust(c)
        assert np.all(np.diff(f) >= 0)
        assert np.all(f[np.abs(c) <= DEAD_BAND] == 0.0)
        assert np.all(f[c < 0] <= 0) and np.all(f[c > 0] >= 0)
        assert np.all(curve.current(c) >= 0)
        for x in c:
            assert curve.thrust(float(x)) == (0.0 if abs(x) <= DEAD_BAND else curve.thrust(float(x)))


@given(st.floats(-DEAD_BAND, DEAD_BAND), st.floats(10.0, 20.0))
@example(-DEAD_BAND, 20.0)  # at 20 V the data's own zero band ends at -0.06 on the reverse side
def test_every_command_in_the_dead_band_gives_exactly_zero(command, volts):
    assert hauv.ThrusterCurve.t200(volts).thrust(command) == 0.0


def test_t200_is_zero_throughout_the_dead_band_at_every_voltage():
    c = np.linspace(-DEAD_BAND, DEAD_BAND, 2001)
    for v in np.linspace(10.0, 20.0, 41):
        t = hauv.ThrusterCurve.t200(float(v))
        assert np.all(t.thrust(c) == 0.0) and np.all(t.mirrored().thrust(c) == 0.0), v
        # And it pushes just outside it (the band is no wider than the data's own).
        assert t.thrust(0.15) > 0 and t.thrust(-0.15) < 0


def test_mirrored_curve_swaps_the_limits_and_the_command():
    t = hauv.ThrusterCurve.t200(14.0)
    m = t.mirrored()
    assert (m.forward_max, m.reverse_max) == (t.reverse_max, t.forward_max)
    c = np.linspace(-1, 1, 33)
    assert np.array_equal(m.thrust(c), -t.thrust(-c))
    assert np.allclose(m.current(c), t.current(-c), rtol=0, atol=1e-12)
    assert m.mirrored() == t and m != t


def test_inverse_curve_takes_the_smallest_command():
    t = hauv.ThrusterCurve.t200(16.0)
    f = np.linspace(-t.reverse_max, t.forward_max, 101)
    c = t.command_for(f)
    assert np.allclose(t.thrust(c), f, atol=1e-9)
    assert t.command_for(0.0) == 0.0
    # No smaller |command| gives that thrust.
    for x, cx in zip(f, c):
        if x != 0:
            assert abs(t.thrust(0.999999 * cx)) < abs(x) or abs(cx) < 1e-9
    with pytest.raises(hauv.ParameterError, match="thrust"):
        t.command_for(t.forward_max + 1.0)


def test_curve_value_and_pickle():
    t = hauv.ThrusterCurve.t200(16.0)
    assert t == hauv.ThrusterCurve.t200(16.0) and hash(t) == hash(hauv.ThrusterCurve.t200(16.0))
    assert pickle.loads(pickle.dumps(t)) == t
    assert pickle.loads(pickle.dumps(t))._file_table() == t._file_table()
    with pytest.raises(AttributeError):
        t.volts = 12.0
    with pytest.raises(ValueError):
        t.command[0] = 0.0
    assert "51.44 N forward" in repr(t)


# ---- the input rule -------------------------------------------------------------------

GOOD = dict(command=[-1.0, -0.0625, 0.0625, 1.0], thrust=[-30.0, 0.0, 0.0, 40.0], current=[10.0, 0.0, 0.0, 12.0],
            volts=16.0)


@pytest.mark.parametrize("name, value", [
    ("command", "abc"), ("command", 1.0), ("thrust", [True, 0.0, 0.0, 1.0]), ("current", None),
    ("volts", "16"), ("volts", True), ("thrust", [-1.0, 0.0, 0.0, 1j]),
])
def test_curve_refuses_the_wrong_kind_naming_it(name, value):
    with pytest.raises(hauv.HauvTypeError, match=name):
        hauv.ThrusterCurve(**{**GOOD, name: value})


@pytest.mark.parametrize("name, value", [
    ("command", [-1.0, 0.0625, -0.0625, 1.0]),  # not increasing
    ("command", [-0.9, -0.0625, 0.0625, 1.0]),  # not from -1
    ("command", [-1.0, -0.0625, 0.0625, 1.0, 2.0]),  # lengths differ
    ("thrust", [-30.0, 0.0, 0.0, -1.0]),  # decreasing
    ("thrust", [-30.0, 0.0, 0.5, 40.0]),  # not 0 in the dead band
    ("thrust", [1.0, 1.0, 1.0, 40.0]),  # not < 0 at -1
    ("thrust", [-30.0, 0.0, 0.0, math.inf]),
    ("current", [10.0, -0.1, 0.0, 12.0]),
    ("volts", 0.0), ("volts", math.nan), ("volts", -16.0),
])
def test_curve_refuses_a_wrong_value_naming_it(name, value):
    with pytest.raises(hauv.ParameterError, match=name):
        hauv.ThrusterCurve(**{**GOOD, name: value})


def test_dead_band_edge_is_checked_where_the_table_interpolates_it():
    # Points at 0 and 0.1: the interpolated thrust at 0.0625 would be 0.625 N.
    with pytest.raises(hauv.ParameterError, match="dead band"):
        hauv.ThrusterCurve(command=[-1.0, 0.0, 0.1, 1.0], thrust=[-1.0, 0.0, 1.0, 2.0], current=[0.0] * 4, volts=1.0)


@pytest.mark.parametrize("call, kind, name", [
    (lambda: hauv.ThrusterCurve.t200(9.9), hauv.ParameterError, "volts"),
    (lambda: hauv.ThrusterCurve.t200(20.5), hauv.ParameterError, "volts"),
    (lambda: hauv.ThrusterCurve.t200("16"), hauv.HauvTypeError, "volts"),
    (lambda: hauv.ThrusterCurve.t200(16.0).thrust(1.5), hauv.ParameterError, "command"),
    (lambda: hauv.ThrusterCurve.t200(16.0).current([0.0, -2.0]), hauv.ParameterError, "command"),
    (lambda: hauv.ThrusterCurve.t200(16.0).power("1"), hauv.HauvTypeError, "command"),
    (lambda: hauv.ThrusterCurve.t200(16.0).thrust(math.nan), hauv.ParameterError, "command"),
    (lambda: hauv.ThrusterCurve.t200(16.0).command_for(True), hauv.HauvTypeError, "thrust"),
    (lambda: hauv.Thruster(0.1, 0.2, 30.0, curve="t200"), hauv.HauvTypeError, "curve"),
    (lambda: hauv.Thruster(0.1, 0.2, 30.0, forward_max=60.0, curve=hauv.ThrusterCurve.t200()), hauv.ParameterError,
     "forward_max"),
    (lambda: hauv.ThrusterLayout.bluerov2_heavy(curve=16.0), hauv.HauvTypeError, "curve"),
])
def test_every_new_argument_follows_the_input_rule(call, kind, name):
    with pytest.raises(kind, match=name):
        call()


# ---- thrusters and layouts with curves --------------------------------------------------


def test_a_curve_sets_the_thruster_s_limits():
    t200 = hauv.ThrusterCurve.t200(16.0)
    t = hauv.Thruster(0.1, 0.2, 30.0, curve=t200)
    assert (t.forward_max, t.reverse_max) == (t200.forward_max, t200.reverse_max)
    # The curve's own values may be given (a copy with other fields changed keeps them).
    assert dataclasses.replace(t, x=0.3).forward_max == t200.forward_max
    assert hauv.Thruster(0.1, 0.2, 30.0, curve=t200) == t
    assert hauv.Thruster(0.1, 0.2, 30.0) != t
    assert pickle.loads(pickle.dumps(t)) == t


def test_bluerov2_preset_with_t200_takes_the_curve_mirrored():
    plain = hauv.ThrusterLayout.bluerov2_heavy()
    t200 = hauv.ThrusterCurve.t200(16.0)
    lay = hauv.ThrusterLayout.bluerov2_heavy(curve=t200)
    assert not plain.has_curves and lay.has_curves
    assert np.array_equal(lay.matrix(), plain.matrix())
    assert all(t.curve == t200.mirrored() for t in lay.thrusters)
    # Its directions are the propellers' reverse: 39.9 N along them, 51.4 N against.
    assert np.all(lay.forward_max == t200.reverse_max) and np.all(lay.reverse_max == t200.forward_max)
    assert [t.time_constant for t in lay.thrusters] == [t.time_constant for t in plain.thrusters]


def test_a_layout_with_curves_allocates_within_the_curves_limits():
    lay = hauv.ThrusterLayout.bluerov2_heavy(curve=hauv.ThrusterCurve.t200(12.0))
    for method in ("clip", "exact"):
        for tau in ([200.0, 0.0, 0.0], [0.0, -150.0, 5.0], [60.0, 60.0, -20.0]):
            u = hauv.allocate(tau, lay, method=method)
            assert np.all(u <= lay.forward_max + 1e-9) and np.all(u >= -lay.reverse_max - 1e-9)
            assert np.any(np.isclose(np.abs(u), np.maximum(lay.forward_max, lay.reverse_max)) |
                          np.isclose(u, lay.forward_max) | np.isclose(u, -lay.reverse_max))
    # In a run the thrusters deliver within them too.
    sc = _t200_scenario(duration=3.0, speed=0.6)
    run = hauv.simulate(sc, allocation="exact", seed=1)
    lo, hi = -sc.thrusters.reverse_max, sc.thrusters.forward_max
    assert np.all(run.thrust_actual <= hi + 1e-9) and np.all(run.thrust_actual >= lo - 1e-9)
    assert run.metrics["saturated_fraction"] > 0


# ---- files ----------------------------------------------------------------------------


def _t200_scenario(duration=5.0, speed=0.3, volts=16.0):
    return hauv.Scenario(duration=duration, vehicle=hauv.VehicleParams.bluerov2_heavy(),
                         thrusters=hauv.ThrusterLayout.bluerov2_heavy(curve=hauv.ThrusterCurve.t200(volts)),
                         current=hauv.Current.gauss_markov(speed, 30.0))


def test_scenario_files_round_trip_a_thruster_with_a_curve(tmp_path):
    from hauv.io.scenario_files import scenario_table

    own = hauv.ThrusterCurve(**GOOD)
    thrusters = (*_t200_scenario().thrusters.thrusters[:3], hauv.Thruster(-0.156, -0.111, 135.0, curve=own))
    sc = _t200_scenario().replace(thrusters=hauv.ThrusterLayout.from_thrusters(thrusters))
    table = scenario_table(sc)
    assert table["thruster"][0]["curve"] == {"preset": "t200", "volts": 16.0, "mirrored": True}
    assert table["thruster"][3]["curve"]["thrust"] == GOOD["thrust"]
    toml = tmp_path / "t200.toml"
    toml.write_text(_toml(table))
    again = hauv.read_scenario(toml)
    assert again == sc
    assert again.thrusters.thrusters[0].curve == hauv.ThrusterCurve.t200(16.0).mirrored()


def test_a_scenario_file_s_curve_is_checked_naming_the_thruster(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[thruster]]\nx = 0.2\ny = 0.1\nangle_deg = 0.0\ncurve = { preset = "t200", volts = 30.0 }\n'
                   '[[thruster]]\nx = 0.2\ny = -0.1\nangle_deg = 90.0\n[[thruster]]\nx = -0.2\ny = 0.1\nangle_deg = 45.0\n')
    with pytest.raises(hauv.ParameterError, match=r"\[\[thruster\]\] number 1.*volts"):
        hauv.read_scenario(bad)
    bad.write_text('[[thruster]]\nx = 0.2\ny = 0.1\nangle_deg = 0.0\ncurve = { preset = "t300" }\n')
    with pytest.raises(hauv.HauvError, match="t300"):
        hauv.read_scenario(bad)
    bad.write_text('[[thruster]]\nx = 0.2\ny = 0.1\nangle_deg = 0.0\ncurve = "t200"\n')
    with pytest.raises(hauv.HauvTypeError, match="curve"):
        hauv.read_scenario(bad)


def _toml(table: dict) -> str:
    """A scenario table as TOML (enough of it for these tests)."""
    def value(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(value(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {value(x)}" for k, x in v.items()) + " }"
        if isinstance(v, str):
            return f'"{v}"'
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = [f"{k} = {value(v)}" for k, v in table.items() if not isinstance(v, (dict, list)) or
             (isinstance(v, list) and not (v and isinstance(v[0], dict)))]
    for k, v in table.items():
        if isinstance(v, dict):
            lines += [f"[{k}]"] + [f"{a} = {value(b)}" for a, b in v.items()]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            for row in v:
                lines += [f"[[{k}]]"] + [f"{a} = {value(b)}" for a, b in row.items()]
    return "\n".join(lines) + "\n"


def test_result_files_round_trip_runs_and_sweeps_with_energy(tmp_path):
    pytest.importorskip("pyarrow")
    sc = _t200_scenario(duration=1.0)
    run = hauv.simulate(sc, seed=2)
    again = hauv.load(run.save(tmp_path / "run.parquet"))
    assert again.scenario == sc and again.metrics == run.metrics
    mc = hauv.monte_carlo(sc, runs=5, seed=3, progress=False)
    back = hauv.load(mc.save(tmp_path / "mc.parquet"))
    assert back.scenario == sc
    for name in mc.metrics:
        assert np.array_equal(back.metrics[name], mc.metrics[name], equal_nan=True), name


# ---- energy ---------------------------------------------------------------------------


def _power_by_bisection(curve, f):
    """P(f): volts x current at the smallest |command| whose thrust is f, by bisection on
    curve.thrust (not the library's inverse)."""
    if f == 0.0:
        return curve.power(0.0)
    sign = 1.0 if f > 0 else -1.0
    lo, hi = 0.0, 1.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if sign * curve.thrust(sign * mid) >= abs(f):
            hi = mid
        else:
            lo = mid
    return curve.power(sign * hi)


def test_energy_equals_an_independent_integration_of_the_recorded_thrust():
    sc = _t200_scenario(duration=4.0, speed=0.5, volts=14.8)
    run = hauv.simulate(sc, allocation="exact", seed=4)
    curves = [t.curve for t in sc.thrusters.thrusters]
    # Rectangle rule over each step's start (the forces Run.thrust_actual records), as the
    # kernel integrates control_effort_n2s.
    power = np.array([[_power_by_bisection(c, f) for c, f in zip(curves, row)] for row in run.thrust_actual])
    total = power.sum(axis=1)
    dt = sc.dt
    m = run.metrics
    assert m["energy_wh"] == pytest.approx(total.sum() * dt / 3600.0, rel=1e-9)
    assert m["mean_power_w"] == pytest.approx(total.mean(), rel=1e-9)
    assert m["peak_power_w"] == pytest.approx(total.max(), rel=1e-9)
    for i in range(4):
        assert m[f"thruster_{i}_energy_wh"] == pytest.approx(power[:, i].sum() * dt / 3600.0, rel=1e-9)
        assert m[f"thruster_{i}_peak_power_w"] == pytest.approx(power[:, i].max(), rel=1e-9)
        assert m[f"thruster_{i}_mean_power_w"] == pytest.approx(power[:, i].mean(), rel=1e-9)
    assert m["energy_wh"] > 0 and m["energy_wh"] == pytest.approx(m["mean_power_w"] * sc.duration / 3600, rel=1e-12)
    # Not the trapezoid rule: a rule that differs shows.
    trapezoid = np.trapezoid(total, dx=dt) / 3600.0 if hasattr(np, "trapezoid") else np.trapz(total, dx=dt) / 3600
    assert abs(trapezoid - m["energy_wh"]) > 1e-9 * m["energy_wh"]


def test_monte_carlo_reports_the_energy_of_each_run_as_simulate_does():
    sc = _t200_scenario(duration=2.0)
    mc = hauv.monte_carlo(sc, runs=6, seed=5, progress=False, threads=2)
    for name in hauv.model.metrics.energy_names(4):
        assert mc.metrics[name].shape == (6,)
    for k in (0, 5):
        run = hauv.simulate(sc, seed=int(mc.run_seeds[k]))
        for name in hauv.model.metrics.energy_names(4):
            assert mc.metrics[name][k] == run.metrics[name], name
    s = mc.summary()
    assert s["energy_wh"]["p50"] > 0 and "thruster_3_mean_power_w" in s
    assert "energy_wh" in mc.to_pandas().columns if _has_pandas() else True
    assert mc.confidence("energy_wh", percentiles=(50,), level=0.5)["p50"].estimate == s["energy_wh"]["p50"]


def _has_pandas():
    try:
        import pandas  # noqa: F401
        return True
    except ImportError:
        return False


def test_runs_without_curves_report_no_energy():
    run = hauv.simulate(hauv.Scenario(duration=1.0), seed=0)
    assert sorted(run.metrics) == sorted(hauv.METRIC_NAMES)
    mc = hauv.monte_carlo(hauv.Scenario(duration=1.0), runs=4, progress=False)
    assert sorted(mc.metrics) == sorted((*hauv.METRIC_NAMES, "diverged", "failed"))
    assert list(mc.summary()) == ["runs", "failure_rate", *hauv.METRIC_NAMES]


def test_energy_is_the_same_at_every_lane_width_and_thread_count():
    sc = _t200_scenario(duration=1.0)
    a = hauv.monte_carlo(sc, runs=11, seed=8, progress=False, threads=1)
    b = hauv.monte_carlo(sc, runs=11, seed=8, progress=False, threads=2)
    for name in a.metrics:
        assert np.array_equal(a.metrics[name], b.metrics[name]), name


def test_a_thruster_without_a_curve_counts_nothing():
    sc = _t200_scenario(duration=1.0)
    ts = list(sc.thrusters.thrusters)
    ts[2] = dataclasses.replace(ts[2], curve=None)
    run = hauv.simulate(sc.replace(thrusters=hauv.ThrusterLayout.from_thrusters(ts)), seed=1)
    assert math.isnan(run.metrics["thruster_2_energy_wh"])
    parts = sum(run.metrics[f"thruster_{i}_energy_wh"] for i in (0, 1, 3))
    assert run.metrics["energy_wh"] == pytest.approx(parts, rel=1e-12)


# ---- today's numbers ------------------------------------------------------------------

# Computed before curves existed (hauv at 7642ddd, the same seeds): sha256 of the states,
# delivered thrusts and metrics. The two exact-allocation digests were taken again when
# forces beyond reach got their closed form (allocation/facets.rs), which rounds otherwise
# than the scalar QP: against the build before it, a 60 s paper run's states differ by at
# most 1.1e-16 m and its thrusts by 6.4e-14 N, 200 runs' metrics by 2.4e-16 relative.
BEFORE = {"paper_simulate": "9f4010df0b50e8f0", "bluerov2_simulate": "06a3912ff69aab6d",
          "bluerov2_mc": "f0b2cbb9523fdea4"}


def _digest(arrays):
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()[:16]


def test_the_default_presets_numbers_are_unchanged_bit_for_bit():
    r = hauv.simulate(hauv.Scenario(duration=5.0), hauv.SlidingMode(), allocation="exact", seed=3)
    got = {"paper_simulate": _digest([r.state, r.thrust_actual] + [np.array([r.metrics[n]]) for n in hauv.METRIC_NAMES])}
    sc = hauv.Scenario(duration=5.0, thrusters=hauv.ThrusterLayout.bluerov2_heavy(),
                       vehicle=hauv.VehicleParams.bluerov2_heavy(), current=hauv.Current.gauss_markov(0.2, 30.0))
    r = hauv.simulate(sc, hauv.SlidingMode(), allocation="clip", seed=5)
    got["bluerov2_simulate"] = _digest([r.state, r.thrust_actual] + [np.array([r.metrics[n]]) for n in hauv.METRIC_NAMES])
    m = hauv.monte_carlo(sc, runs=16, seed=9, progress=False, threads=2)
    got["bluerov2_mc"] = _digest([m.metrics[n] for n in hauv.METRIC_NAMES])
    assert got == BEFORE


def test_a_plant_with_curves_counts_the_energy_as_simulate_does():
    # After k steps, each vehicle's energy is the energy_wh metric of its k-step run, to the
    # bit, and its power the last step's, by an independent inverse of the curve.
    sc = _t200_scenario(duration=2.0, speed=0.5, volts=16.0)
    law = hauv.SlidingMode()
    plant = hauv.Plant(sc, vehicles=3, seed=6, threads=2)
    assert plant.energy_wh.shape == (3,) and (plant.energy_wh == 0.0).all()
    for _ in range(sc.steps):
        # The law on the scenario's vehicle, as simulate binds it.
        plant.step(law.force(plant.state, target=sc.target, current=plant.current, vehicle=sc.vehicle))
    curves = [t.curve for t in sc.thrusters.thrusters]
    for i in range(3):
        run = hauv.simulate(sc, law, seed=hauv.run_seed(6, i))
        assert plant.energy_wh[i] == run.metrics["energy_wh"]
        last = sum(_power_by_bisection(c, f) for c, f in zip(curves, run.thrust_actual[-1]))
        assert plant.power_w[i] == pytest.approx(last, rel=1e-9)
    plant.reset()
    assert (plant.energy_wh == 0.0).all()
    assert hauv.Plant(hauv.Scenario(duration=1.0)).energy_wh is None
