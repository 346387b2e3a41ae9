"""What holding station costs (issue 22, part 2): hauv.holding_power and the capability
envelope's power and energy per hour, each checked against a source of its own: the
holding force's closed form (docs/model.md §11), numpy's least squares for the thrusts,
Blue Robotics' published T200 table (python/hauv/model/data/t200.csv) read here by
np.interp for the power, the kernel's energy metric of a closed-loop run in steady state,
and a Monte Carlo rerun for method "simulate"."""

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

import hauv

T200_CSV = Path(hauv.__file__).parent / "model" / "data" / "t200.csv"
ROV = hauv.VehicleParams.bluerov2_heavy()
T200_16 = hauv.ThrusterLayout.bluerov2_heavy(curve=hauv.ThrusterCurve.t200(16.0))
BLUEROV2_GEOMETRY = ((0.156, 0.111, -45.0), (0.156, -0.111, 45.0), (-0.156, 0.111, -135.0), (-0.156, -0.111, 135.0))
# Each thruster a curve of its own: 16 V and 20 V (sheets the file tabulates, monotone
# outward from neutral as published), mounted either way round.
MIXED = ((16.0, True), (20.0, False), (20.0, True), (16.0, False))


def _mixed_layout() -> hauv.ThrusterLayout:
    def curve(volts, mirrored):
        c = hauv.ThrusterCurve.t200(volts)
        return c.mirrored() if mirrored else c

    return hauv.ThrusterLayout.from_thrusters(
        hauv.Thruster(x, y, a, curve=curve(*m)) for (x, y, a), m in zip(BLUEROV2_GEOMETRY, MIXED))


def _sheet(volts: float):
    """The published sheet at `volts`: command (PWM - 1500) / 400, thrust N (kgf x 9.80665), A."""
    with open(T200_CSV, newline="") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    command = np.array([(float(r["pwm_us"]) - 1500.0) / 400.0 for r in rows])
    thrust = np.array([float(r[f"thrust_kgf_{volts:g}v"]) * 9.80665 for r in rows])
    amps = np.array([float(r[f"current_a_{volts:g}v"]) for r in rows])
    return command, thrust, amps


def published_power(volts: float, mirrored: bool, f: float) -> float:
    """W drawn delivering f N along a thruster's direction, from the published table: the
    propeller's thrust is f (or -f, mounted the other way round); on that side, outward
    from the last point of 0 N, the command whose thrust is |f| by np.interp, and
    volts x the current there by np.interp."""
    command, thrust, amps = _sheet(volts)
    p = -f if mirrored else f
    if p == 0.0:
        return volts * float(np.interp(0.0, command, amps))
    side = command > 0 if p > 0 else command < 0
    c, t = np.abs(command[side]), np.abs(thrust[side])
    order = np.argsort(c)
    c, t = c[order], t[order]
    start = np.flatnonzero(t == 0.0)[-1]
    assert np.all(np.diff(t[start:]) > 0)  # the sheets used here rise strictly from there
    at = float(np.interp(abs(p), t[start:], c[start:])) * np.sign(p)
    return volts * float(np.interp(at, command, amps))


def closed_form_force(p: hauv.VehicleParams, speed: float, direction_deg: float) -> np.ndarray:
    """docs/model.md §11: tau_hold written out."""
    c, s = math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg))
    return np.array([(p.x_u + p.x_uu * speed * abs(c)) * speed * c, (p.y_v + p.y_vv * speed * abs(s)) * speed * s,
                     (p.x_udot - p.y_vdot) * speed**2 * c * s])


def column_matrix(layout: hauv.ThrusterLayout) -> np.ndarray:
    """T from the thrusters' geometry, docs/model.md §5."""
    cols = []
    for t in layout.thrusters:
        a = math.radians(t.angle_deg)
        cols.append([math.cos(a), math.sin(a), t.x * math.sin(a) - t.y * math.cos(a)])
    return np.array(cols).T


@pytest.mark.parametrize("direction", [180.0, 90.0, 35.0, 300.0])
def test_holding_power_is_the_least_squares_thrusts_through_the_published_table(direction):
    """Intact and within the limits, the exact allocator's thrusts are the least-norm
    solution of T U = tau (numpy's lstsq); each through its own thruster's published sheet."""
    lay = _mixed_layout()
    hold = hauv.holding_power(ROV, lay, 0.3, direction)
    tau = closed_form_force(ROV, 0.3, direction)
    np.testing.assert_allclose(hold.force, tau, atol=1e-9)
    u, *_ = np.linalg.lstsq(column_matrix(lay), tau, rcond=None)
    assert np.all(u <= lay.forward_max) and np.all(u >= -lay.reverse_max)
    np.testing.assert_allclose(hold.thrust, u, atol=1e-9)
    watts = [published_power(v, m, f) for (v, m), f in zip(MIXED, u)]
    np.testing.assert_allclose(hold.thruster_power_w, watts, rtol=1e-9)
    assert hold.power_w == pytest.approx(sum(watts), rel=1e-9)
    for (v, _), c, a, w in zip(MIXED, hold.command, hold.current_a, hold.thruster_power_w):
        assert -1.0 <= c <= 1.0 and w == pytest.approx(v * a, rel=1e-12)
    # Energy per hour: the mean power for 3600 s, in Wh.
    assert hold.energy_wh_per_hour == pytest.approx(hold.power_w * 3600.0 / 3600.0, rel=1e-15)


def test_holding_power_is_what_a_run_draws_once_it_holds_station():
    """The kernel's energy metric of a sliding-mode run in a steady current, no uncertainty:
    the energy of its second minute (a 120 s run less the 60 s one, the same seed) over
    60 s is the holding power, and its last thrusts are the allocated ones."""
    for direction in (180.0, 60.0):
        hold = hauv.holding_power(ROV, T200_16, 0.3, direction)
        energy, last = {}, None
        for duration in (60.0, 120.0):
            sc = hauv.Scenario(vehicle=ROV, thrusters=T200_16, current=hauv.Current.constant(0.3, direction),
                               uncertainty=0.0, duration=duration, start=(0.0, 0.0, 0.0), target=(0.0, 0.0, 0.0))
            run = hauv.simulate(sc, hauv.SlidingMode(), allocation="exact", seed=0)
            energy[duration], last = run.metrics["energy_wh"], run.thrust_actual[-1]
        np.testing.assert_allclose(last, hold.thrust, atol=1e-6)
        assert (energy[120.0] - energy[60.0]) * 3600.0 / 60.0 == pytest.approx(hold.power_w, rel=1e-8)


def test_a_failed_thruster_draws_nothing_and_the_three_left_give_the_force_alone():
    lay = _mixed_layout()
    hold = hauv.holding_power(ROV, lay, 0.25, 200.0, failed=2)
    live = [0, 1, 3]
    tau = closed_form_force(ROV, 0.25, 200.0)
    u = np.linalg.solve(column_matrix(lay)[:, live], tau)
    np.testing.assert_allclose(hold.thrust[live], u, atol=1e-9)
    assert hold.thrust[2] == 0.0 and hold.command[2] == 0.0 and hold.thruster_power_w[2] == 0.0
    watts = [published_power(*MIXED[i], f) for i, f in zip(live, u)]
    assert hold.power_w == pytest.approx(sum(watts), rel=1e-9) and hold.failed == 2


def test_clip_holds_with_the_pseudo_inverse():
    hold = hauv.holding_power(ROV, T200_16, 0.4, 120.0, allocation="clip")
    tau = closed_form_force(ROV, 0.4, 120.0)
    np.testing.assert_allclose(hold.thrust, np.linalg.pinv(column_matrix(T200_16)) @ tau, atol=1e-9)
    assert hold.power_w == pytest.approx(sum(published_power(16.0, True, f) for f in hold.thrust), rel=1e-9)


def test_head_current_at_the_envelope_runs_every_thruster_at_full_command():
    """Against a current from ahead the BlueROV2's envelope is where all four thrusters push
    their limit: two at full forward and two at full reverse command, so its power is the
    published currents at 1100 and 1900 us (16 V)."""
    cap = hauv.capability(ROV, T200_16, [180.0], failed=None)
    command, _, amps = _sheet(16.0)
    full = 2 * 16.0 * (amps[command == -1.0][0] + amps[command == 1.0][0])
    assert cap.power_w[0] == pytest.approx(full, rel=1e-3)
    assert cap.energy_wh_per_hour[0] == pytest.approx(cap.power_w[0], rel=1e-15)


def test_the_envelope_reports_holding_power_at_each_held_speed():
    lay = _mixed_layout()
    dirs = [0.0, 75.0, 180.0, 250.0]
    cap = hauv.capability(ROV, lay, dirs, failed=[1, 3], margin=0.1)
    for k, d in enumerate(dirs):
        assert cap.power_w[k] == hauv.holding_power(ROV, lay, cap.speed[k], d, margin=0.1).power_w
        for i in (1, 3):
            hold = hauv.holding_power(ROV, lay, cap.speed_failed[i, k], d, margin=0.1, failed=i)
            assert cap.power_failed_w[i, k] == hold.power_w
    assert np.all(np.isnan(cap.power_failed_w[[0, 2]]))
    assert np.all(cap.power_w > 0) and np.all(cap.power_failed_w[[1, 3]] > 0)
    df = cap.to_pandas()
    np.testing.assert_array_equal(df["power_w"].to_numpy(), cap.power_w)
    np.testing.assert_array_equal(df["energy_wh_per_hour"].to_numpy(), cap.energy_wh_per_hour)
    np.testing.assert_array_equal(df["power_failed_3_w"].to_numpy(), cap.power_failed_w[3])
    assert cap.to_dict()["power_w"] == cap.power_w.tolist()


def test_linear_thrusters_give_nan_and_their_table_is_unchanged():
    hold = hauv.holding_power(hauv.VehicleParams(), hauv.ThrusterLayout.paper(), 0.5, 30.0)
    assert np.all(np.isfinite(hold.thrust))
    for name in ("command", "current_a", "thruster_power_w"):
        assert np.all(np.isnan(getattr(hold, name))), name
    assert math.isnan(hold.power_w) and math.isnan(hold.energy_wh_per_hour)
    cap = hauv.capability(directions_deg=[0.0, 90.0])
    assert np.all(np.isnan(cap.power_w)) and np.all(np.isnan(cap.power_failed_w))
    assert np.all(np.isnan(cap.energy_wh_per_hour)) and "power_w" not in cap.to_pandas() and "power_w" not in cap.to_dict()


def test_a_thruster_without_a_curve_counts_nothing():
    ts = list(T200_16.thrusters)
    ts[0] = hauv.Thruster(ts[0].x, ts[0].y, ts[0].angle_deg, forward_max=ts[0].forward_max,
                          reverse_max=ts[0].reverse_max)
    lay = hauv.ThrusterLayout.from_thrusters(ts)
    hold = hauv.holding_power(ROV, lay, 0.3, 90.0)
    assert math.isnan(hold.thruster_power_w[0])
    assert hold.power_w == pytest.approx(np.sum(hold.thruster_power_w[1:]), rel=1e-12)


def test_a_direction_that_holds_nothing_reports_nan():
    """Three thrusters pushing sideways and one fore-and-aft: with the fore-and-aft one dead
    no current along the bow axis is held."""
    t = lambda x, y, a: hauv.Thruster(x, y, a, curve=hauv.ThrusterCurve.t200(16.0))  # noqa: E731
    lay = hauv.ThrusterLayout.from_thrusters([t(0.3, 0.0, 90.0), t(-0.3, 0.0, 90.0), t(0.0, 0.1, 0.0)])
    cap = hauv.capability(ROV, lay, [0.0, 90.0], failed=[2])
    assert cap.speed_failed[2, 0] == 0.0 and math.isnan(cap.power_failed_w[2, 0])
    assert cap.speed_failed[2, 1] > 0.0 and cap.power_failed_w[2, 1] > 0.0


def test_simulate_reports_the_median_power_of_the_runs_at_the_held_speed():
    """A Monte Carlo rerun at the held speed, with what the envelope ran: the median over
    its runs of energy_wh x 3600 / duration."""
    kw = dict(runs=6, duration=4.0, dt=0.02, radius=0.5, seed=3, controller=hauv.SlidingMode())
    cap = hauv.capability(ROV, T200_16, [150.0], method="simulate", failed=None, tolerance=0.05, **kw)
    speed = cap.speed[0]
    assert 0.0 < speed < cap.max_speed
    # The paper's statistics around the held mean, as the envelope's probes have them.
    current = dataclasses.replace(hauv.Current.gauss_markov(), speed=speed, direction_deg=150.0, speed_bounds=None,
                                  direction_bounds_deg=None)
    sc = hauv.Scenario(duration=4.0, dt=0.02, start=(0.0, 0.0, 0.0), target=(0.0, 0.0, 0.0), current=current,
                       uncertainty=0.35, vehicle=ROV, thrusters=T200_16)
    mc = hauv.monte_carlo(sc, runs=6, controller=hauv.SlidingMode(), allocation="exact", seed=3, progress=False)
    per_run = mc.metrics["energy_wh"] * 3600.0 / 4.0
    assert cap.power_w[0] == pytest.approx(float(np.median(per_run)), rel=1e-12)
    np.testing.assert_allclose(per_run, mc.metrics["mean_power_w"], rtol=1e-9)


def test_the_power_survives_a_result_file(tmp_path):
    pytest.importorskip("pyarrow")
    cap = hauv.capability(ROV, _mixed_layout(), [0.0, 120.0, 240.0], failed=[0])
    back = hauv.load(cap.save(tmp_path / "cap.parquet"))
    np.testing.assert_array_equal(back.power_w, cap.power_w)
    np.testing.assert_array_equal(back.power_failed_w, cap.power_failed_w)
    plain = hauv.load(hauv.capability(directions_deg=[0.0], failed=None).save(tmp_path / "plain.parquet"))
    assert np.all(np.isnan(plain.power_w)) and plain.power_failed_w.shape == (4, 1)


@pytest.mark.parametrize("kwargs, word", [
    (dict(speed=-0.1), "speed"),
    (dict(speed=math.nan), "speed"),
    (dict(speed=5.0), "speed"),  # beyond the envelope
    (dict(direction_deg=math.inf), "direction_deg"),
    (dict(allocation="pinv"), "allocation"),
    (dict(margin=1.0), "margin"),
    (dict(margin=-0.5), "margin"),
    (dict(failed=4), "failed"),
    (dict(failed=-1), "failed"),
    (dict(weights=[1.0, 1.0]), "weights"),
])
def test_bad_values_are_value_errors_naming_the_parameter(kwargs, word):
    args = {"vehicle": ROV, "thrusters": T200_16, "speed": 0.3, "direction_deg": 0.0, **kwargs}
    with pytest.raises(ValueError, match=word) as info:
        hauv.holding_power(**args)
    assert isinstance(info.value, hauv.HauvError)


@pytest.mark.parametrize("kwargs, word", [
    (dict(vehicle=None), "vehicle"),
    (dict(vehicle=hauv.Vehicle()), "vehicle"),
    (dict(thrusters="bluerov2"), "thrusters"),
    (dict(speed="0.3"), "speed"),
    (dict(speed=True), "speed"),
    (dict(direction_deg=[0.0]), "direction_deg"),
    (dict(allocation=None), "allocation"),
    (dict(margin="0.1"), "margin"),
    (dict(failed=1.0), "failed"),
    (dict(failed=True), "failed"),
    (dict(failed="all"), "failed"),
])
def test_wrong_kinds_are_type_errors_naming_the_parameter(kwargs, word):
    args = {"vehicle": ROV, "thrusters": T200_16, "speed": 0.3, "direction_deg": 0.0, **kwargs}
    with pytest.raises(TypeError, match=word) as info:
        hauv.holding_power(**args)
    assert isinstance(info.value, hauv.HauvError)


def test_simulate_refuses_a_margin_it_cannot_apply_to_curves():
    with pytest.raises(ValueError, match="margin") as info:
        hauv.capability(ROV, T200_16, [0.0], method="simulate", margin=0.1, runs=2, duration=1.0, failed=None)
    assert isinstance(info.value, hauv.HauvError)


def test_the_command_line_writes_the_power_of_a_vehicle_with_curves(tmp_path, capsys):
    """`hauv capability` on a file whose thrusters have curves: the power in its table and
    its JSON (which records each curve as the file names it)."""
    import json

    import pandas as pd

    from hauv.cli import main

    rows = "".join(f"[[thruster]]\nx = {x}\ny = {y}\nangle_deg = {a}\n"
                   'curve = { preset = "t200", volts = 16.0, mirrored = true }\n' for x, y, a in BLUEROV2_GEOMETRY)
    vehicle = tmp_path / "rov.toml"
    vehicle.write_text('[vehicle]\npreset = "bluerov2_heavy"\n' + rows)
    assert main(["capability", "--vehicle", str(vehicle), "--out", str(tmp_path / "o"), "--direction-step", "90",
                 "--no-progress"]) == 0
    lay = hauv.ThrusterLayout.from_thrusters(
        hauv.Thruster(x, y, a, curve=hauv.ThrusterCurve.t200(16.0).mirrored()) for x, y, a in BLUEROV2_GEOMETRY)
    exact = hauv.capability(ROV, lay, np.arange(0, 360, 90.0))
    saved = json.loads((tmp_path / "o" / "capability.json").read_text())
    assert saved["envelopes"]["exact"]["power_w"] == exact.power_w.tolist()
    assert saved["thrusters"][0]["curve"] == {"preset": "t200", "volts": 16.0, "mirrored": True}
    table = pd.read_csv(tmp_path / "o" / "capability.csv", index_col=[0, 1])
    np.testing.assert_allclose(table.loc["exact", "energy_wh_per_hour"].to_numpy(), exact.energy_wh_per_hour,
                               rtol=1e-15)
