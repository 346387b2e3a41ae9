"""Capability envelopes: closed forms, an independent LP, monotonicity, the time-domain
answer's self-consistency, and bad input."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.optimize import linprog

import hauv
from hauv.engines.capability import capability, holding_force

P = hauv.VehicleParams()


def drag_balance_speed(force: float, linear: float, quadratic: float) -> float:
    """The V > 0 with |linear| V + |quadratic| V^2 = force (a current along one body axis)."""
    a, b = abs(quadratic), abs(linear)
    return (-b + math.sqrt(b * b + 4 * a * force)) / (2 * a)


def lp_feasible(layout: hauv.ThrusterLayout, tau: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """scipy's HiGHS: is there U in [lo, hi] with T U = tau?"""
    res = linprog(np.zeros(len(lo)), A_eq=layout.matrix(), b_eq=tau, bounds=list(zip(lo, hi)), method="highs")
    return res.status == 0


def test_holding_force_along_the_axes_is_the_drag_closed_form():
    v = hauv.Vehicle()
    for speed in (0.1, 0.5, 1.3):
        surge = holding_force(v, speed, 0.0)
        np.testing.assert_allclose(surge, [P.x_u * speed + P.x_uu * speed**2, 0, 0], atol=1e-9)
        sway = holding_force(v, speed, 90.0)
        np.testing.assert_allclose(sway, [0, P.y_v * speed + P.y_vv * speed**2, 0], atol=1e-9)


def test_paper_layout_surge_and_sway_limits_are_the_closed_forms():
    """Four thrusters at +-30 deg: against a current from astern every thruster pushes at its
    limit L, |X| = 4 L cos 30 deg; abeam, |Y| = 4 L sin 30 deg (sway and yaw cancel)."""
    cap = capability(directions_deg=[0, 90, 180, 270], failed=None)
    L = 100.0
    surge = drag_balance_speed(4 * L * math.cos(math.radians(30)), P.x_u, P.x_uu)
    sway = drag_balance_speed(4 * L * math.sin(math.radians(30)), P.y_v, P.y_vv)
    np.testing.assert_allclose(cap.speed, [surge, sway, surge, sway], atol=2e-4)
    assert math.isnan(cap.numbers["C"]) and cap.numbers["B"] == pytest.approx(sway, abs=2e-4)


def test_asymmetric_limits_use_forward_and_reverse_where_they_push():
    """Four thrusters that all point forward (+-30 deg), 60 N forward and 30 N reverse.
    A current toward the bow pushes the vehicle ahead: holding it takes force aft, all four
    in reverse, |X| = 4 cos 30 * 30 N; a current toward the stern takes them all forward,
    4 cos 30 * 60 N (sway and yaw cancel in both)."""
    thr = [hauv.Thruster(x, y, a, forward_max=60.0, reverse_max=30.0)
           for x, y, a in ((0.2, -0.3, 30.0), (0.2, 0.3, -30.0), (-0.2, -0.3, -30.0), (-0.2, 0.3, 30.0))]
    cap = capability(thrusters=hauv.ThrusterLayout.from_thrusters(thr), directions_deg=[0, 180], failed=None)
    c = 4 * math.cos(math.radians(30))
    expected = [drag_balance_speed(c * 30.0, P.x_u, P.x_uu), drag_balance_speed(c * 60.0, P.x_u, P.x_uu)]
    np.testing.assert_allclose(cap.speed, expected, atol=2e-4)


@given(st.floats(0, 360), st.sampled_from([None, 0, 1, 2, 3]), st.floats(0, 0.5))
def test_static_envelope_agrees_with_an_lp(direction, failed, margin):
    """Just inside the reported speed an LP finds thrusts that deliver the holding force;
    just outside it finds none."""
    lay, v = hauv.ThrusterLayout.paper(), hauv.Vehicle()
    cap = capability(directions_deg=[direction], failed=None if failed is None else failed, margin=margin)
    speed = cap.speed[0] if failed is None else cap.speed_failed[failed, 0]
    lo, hi = -(1 - margin) * lay.reverse_max, (1 - margin) * lay.forward_max
    if failed is not None:
        lo[failed] = hi[failed] = 0.0
    assert 0 < speed < cap.max_speed
    assert lp_feasible(lay, holding_force(v, speed * (1 - 1e-3), direction), lo, hi)
    assert not lp_feasible(lay, holding_force(v, speed + 5e-4, direction), lo, hi)


@pytest.mark.parametrize("thrusters", [hauv.ThrusterLayout.paper(), hauv.ThrusterLayout.bluerov2_heavy()],
                         ids=["paper", "bluerov2"])
def test_envelopes_are_monotone(thrusters):
    """Losing a thruster never widens the exact envelope, a larger margin never widens it,
    and exact allocation never holds less than clipping."""
    vehicle = hauv.VehicleParams() if len(thrusters) == 4 else hauv.VehicleParams.bluerov2_heavy()
    dirs = np.arange(0, 360, 15.0)
    exact = capability(vehicle, thrusters, dirs)
    clip = capability(vehicle, thrusters, dirs, allocation="clip")
    derated = capability(vehicle, thrusters, dirs, margin=0.2)
    tol = exact.tolerance
    assert np.all(exact.speed_failed <= exact.speed + tol)
    assert np.all(exact.worst_failure == exact.speed_failed.min(axis=0))
    assert np.all(derated.speed <= exact.speed + tol) and np.all(derated.speed_failed <= exact.speed_failed + tol)
    assert np.all(clip.speed <= exact.speed + tol) and np.all(clip.speed_failed <= exact.speed_failed + tol)
    n = exact.numbers
    assert n["A"] >= n["B"] and n["C"] >= n["D"] and n["B"] >= n["D"]


def test_numbers_follow_their_definitions():
    cap = capability(directions_deg=np.arange(-180, 180, 5.0))
    rel = cap.directions_deg
    bow = np.abs(rel) <= 30
    assert cap.numbers == {"A": cap.speed[bow].min(), "B": cap.speed.min(),
                           "C": cap.worst_failure[bow].min(), "D": cap.worst_failure.min()}
    df = cap.to_pandas()
    assert list(df.columns) == ["speed_mps", *(f"speed_failed_{i}_mps" for i in range(4)), "worst_failure_mps"]
    assert "capability-L(A, B, C, D) = (" in cap.format_numbers()
    # The bow sector wraps round 0: 330-350 deg count in A as -30..-10 do.
    wrapped = capability(directions_deg=np.arange(0, 360, 5.0))
    bow = (wrapped.directions_deg <= 30) | (wrapped.directions_deg >= 330)
    assert wrapped.numbers["A"] == wrapped.speed[bow].min() and wrapped.numbers["C"] == wrapped.worst_failure[bow].min()
    # A number at max_speed is marked as a lower bound.
    assert capability(directions_deg=[0.0], max_speed=0.5).format_numbers().startswith("capability-L(A, B, C, D) = (>=0.500")


def test_time_domain_envelope_is_self_consistent():
    """A Monte Carlo (another seed) at 0.85x the reported speed holds the radius; at 1.15x
    it does not."""
    kw = dict(method="simulate", failed=None, runs=40, radius=0.5, duration=20.0, dt=0.02, controller=hauv.PD(),
              allocation="exact")
    cap = capability(directions_deg=[60.0], seed=1, **kw)
    speed = cap.speed[0]
    assert 0.1 < speed < cap.max_speed
    again = capability(directions_deg=[60.0], seed=1, **kw)
    assert again.speed[0] == speed  # same seed, same answer

    def p95(v):
        sc = hauv.Scenario(duration=20.0, dt=0.02, target=(0, 0, 0), current=hauv.Current.gauss_markov(v, 60.0))
        res = hauv.monte_carlo(sc, runs=40, controller=hauv.PD(), seed=99, progress=False)
        err = np.where(res.metrics["diverged"], np.inf, res.metrics["max_position_error_m"])
        return np.percentile(err, 95)

    assert p95(0.85 * speed) <= 0.5 < p95(1.15 * speed)


@pytest.mark.parametrize("kwargs, word", [
    (dict(directions_deg=[]), "directions_deg"),
    (dict(directions_deg=[0, math.nan]), "directions_deg"),
    (dict(directions_deg=[math.inf]), "directions_deg"),
    (dict(method="simulate", radius=0.0), "radius"),
    (dict(method="simulate", radius=-1.0), "radius"),
    (dict(method="simulate", runs=0), "runs"),
    (dict(margin=1.0), "margin"),
    (dict(margin=-0.1), "margin"),
    (dict(failed=4), "failed"),
    (dict(failed=-1), "failed"),
    (dict(failed="none"), "failed"),
    (dict(max_speed=0.0), "max_speed"),
    (dict(max_speed=-1.0), "max_speed"),
    (dict(method="level3"), "method"),
    (dict(allocation="pinv"), "allocation"),
    (dict(tolerance=0.0), "tolerance"),
])
def test_bad_values_are_value_errors_naming_the_field(kwargs, word):
    with pytest.raises(ValueError, match=word) as info:
        capability(**kwargs)
    assert isinstance(info.value, hauv.HauvError)


@pytest.mark.parametrize("kwargs, word", [
    (dict(directions_deg="0 90"), "directions_deg"),
    (dict(directions_deg=[True]), "directions_deg"),
    (dict(directions_deg=5.0), "directions_deg"),
    (dict(vehicle="paper"), "vehicle"),
    (dict(thrusters="paper"), "thrusters"),
    (dict(margin="0.1"), "margin"),
    (dict(failed=1.0), "failed"),
    (dict(method=1), "method"),
])
def test_wrong_kinds_are_type_errors_naming_the_field(kwargs, word):
    with pytest.raises(TypeError, match=word) as info:
        capability(**kwargs)
    assert isinstance(info.value, hauv.HauvError)


@given(st.floats(0, 360), st.sampled_from([None, 0, 1, 2, 3]))
def test_clip_envelope_is_where_the_clipped_pseudo_inverse_holds(direction, failed):
    """numpy's pseudo-inverse of T: intact, T^+ tau within the limits just below the reported
    clip speed and beyond them just above. With a thruster dead, the loop settles on the
    command whose clipped T^+ delivers tau: U = P T^+ (T P T^+)^-1 tau (P zeroes the dead
    thruster), which with three thrusters left is the only U giving tau, so clip holds what
    exact holds."""
    lay, v = hauv.ThrusterLayout.paper(), hauv.Vehicle()
    cap = capability(directions_deg=[direction], allocation="clip", failed=failed)
    speed = cap.speed[0] if failed is None else cap.speed_failed[failed, 0]
    T, pinv, P = lay.matrix(), np.linalg.pinv(lay.matrix()), np.eye(4)
    if failed is not None:
        P[failed, failed] = 0.0

    def thrusts(s):
        return P @ pinv @ np.linalg.solve(T @ P @ pinv, holding_force(v, s, direction))

    assert np.all(np.abs(thrusts(speed * (1 - 1e-3))) <= 100.0)
    assert np.any(np.abs(thrusts(speed + 5e-4)) > 100.0)
    if failed is not None:
        exact = capability(directions_deg=[direction], failed=failed).speed_failed[failed, 0]
        assert speed == pytest.approx(exact, abs=2 * cap.tolerance)


def test_cli_writes_the_envelopes_and_prints_the_numbers(tmp_path, capsys):
    import json

    import pandas as pd

    from hauv.cli import main

    vehicle = tmp_path / "rov.toml"
    vehicle.write_text('[vehicle]\npreset = "bluerov2_heavy"\n[thrusters]\npreset = "bluerov2_heavy"\n')
    assert main(["capability", "--vehicle", str(vehicle), "--out", str(tmp_path / "o"), "--direction-step", "30",
                 "--no-progress"]) == 0
    out = capsys.readouterr().out
    saved = json.loads((tmp_path / "o" / "capability.json").read_text())
    exact = hauv.capability(hauv.VehicleParams.bluerov2_heavy(), hauv.ThrusterLayout.bluerov2_heavy(),
                            np.arange(0, 360, 30.0))
    assert saved["envelopes"]["exact"]["numbers_mps"] == exact.numbers
    assert exact.format_numbers() in out and "clip" in out
    table = pd.read_csv(tmp_path / "o" / "capability.csv", index_col=[0, 1])
    np.testing.assert_array_equal(table.loc["exact", "speed_mps"].to_numpy(), exact.speed)
    for name in ("capability.png", "capability_exact_vs_clip.png"):
        assert (tmp_path / "o" / name).read_bytes().startswith(b"\x89PNG")


@pytest.mark.parametrize("args, word", [
    (["--runs", "5"], "--runs applies to --method simulate only"),
    (["--direction-step", "0"], "--direction-step"),
    (["--failed", "x"], "--failed"),
    (["--margin", "1.5"], "margin"),
    (["--method", "simulate", "--radius", "0"], "radius"),
])
def test_cli_bad_options_are_errors(tmp_path, capsys, args, word):
    from hauv.cli import main

    assert main(["capability", "--out", str(tmp_path), "--no-progress", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and word in err


def test_reproduce_puts_the_paper_currents_on_the_envelope():
    """The least speed held over the relative directions each paper current sweeps through
    in its turn (60 to -30 deg; 90 to -30 deg), from an envelope computed on just that arc."""
    from hauv.paper.reproduce import capability_on_paper_currents

    _, out = capability_on_paper_currents()
    for label, arc in (("simulation", np.arange(-30, 61, 5.0)), ("experiment", np.arange(-30, 91, 5.0))):
        cap = capability(directions_deg=arc)
        got = out[label]
        assert got["least_held_intact_mps"] == cap.speed.min()
        assert got["least_held_worst_failure_mps"] == cap.worst_failure.min()
        assert got["share_of_intact"] == got["speed_mps"] / cap.speed.min()
    # The paper's currents sit inside the intact envelope but beyond the worst failure's.
    assert out["simulation"]["share_of_intact"] < 1 < out["simulation"]["share_of_worst_failure"]


def test_clip_after_a_failure_that_leaves_a_singular_loop_holds_what_the_live_thrusters_can():
    """Three thrusters, two pushing sideways and one fore-and-aft; with the bow one dead,
    T P T+ is singular, yet a current from ahead needs surge only, which the stern-facing
    one gives. Both allocations hold the speed at which the surge drag (docs/model.md,
    holding force) equals its 100 N: x_uu V^2 + x_u V + 100 = 0."""
    t = lambda x, a: hauv.Thruster(x=x, y=0.0, angle_deg=a, forward_max=100.0, reverse_max=100.0)  # noqa: E731
    lay = hauv.ThrusterLayout.from_thrusters([t(0.3, 90.0), t(-0.3, 90.0), t(0.0, 0.0)])
    p = hauv.VehicleParams()
    closed_form = (p.x_u + np.sqrt(p.x_u**2 - 400.0 * p.x_uu)) / (-2.0 * p.x_uu)
    for allocation in ("clip", "exact"):
        cap = capability(thrusters=lay, directions_deg=[180.0], allocation=allocation, failed=[0])
        np.testing.assert_allclose(cap.speed_failed[0], [closed_form], atol=2e-4)
