"""The super-twisting law (hauv.SuperTwisting): against an independent numpy transcription
of its definition, its closed loop against an independent RK4 loop, the properties the
theory gives it, and its default gains on the paper's scenario."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import hauv
from reference import reference_super_twisting_force, reference_super_twisting_loop

P = hauv.VehicleParams()
finite = st.floats(-1.0, 1.0, allow_nan=False)


@settings(max_examples=200, deadline=None)
@given(state=st.tuples(finite, finite, st.floats(-3.0, 3.0), finite, finite, finite),
       target=st.tuples(finite, finite, st.floats(-170.0, 170.0)),
       current=st.tuples(st.floats(-0.6, 0.6), st.floats(-0.6, 0.6)),
       w=st.tuples(st.floats(-50, 50), st.floats(-50, 50), st.floats(-10, 10)),
       ff=st.booleans(), k1=st.floats(0.0, 200.0))
def test_force_matches_an_independent_transcription(state, target, current, w, ff, k1):
    law = hauv.SuperTwisting(k1=(k1, 0.5 * k1, 0.2 * k1), current_feedforward=ff)
    got = law.force(list(state), target=target, current=current, integral=list(w))
    target_rad = (target[0], target[1], math.radians(target[2]))
    want = reference_super_twisting_force(P, law, state, target_rad, current, w)
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9)


def _exact_scenario(duration, start, current):
    """No uncertainty, a constant current, thrusters that deliver any force at once."""
    big = hauv.ThrusterLayout.from_thrusters(
        [hauv.Thruster(x=t.x, y=t.y, angle_deg=t.angle_deg, forward_max=1e6, reverse_max=1e6)
         for t in hauv.ThrusterLayout.paper().thrusters])
    return hauv.Scenario(duration=duration, start=start, target=(0.0, 0.0, 30.0), uncertainty=0.0,
                         current=hauv.Current.constant(*current), thrusters=big)


def test_closed_loop_matches_an_independent_rk4_loop():
    """The kernel's run (law, w's step, zero-order hold, RK4) against the transcription."""
    sc = _exact_scenario(1.0, (0.3, -0.2, 0.0), (0.4, 45.0))
    law = hauv.SuperTwisting()
    run = hauv.simulate(sc, law, allocation="pinv", seed=0)
    vc = 0.4 * np.array([math.cos(math.radians(45.0)), math.sin(math.radians(45.0))])
    ref = reference_super_twisting_loop(P, law, run.state[0], (0.0, 0.0, math.radians(30.0)), vc, sc.dt, sc.steps)
    np.testing.assert_allclose(run.state, ref, rtol=1e-7, atol=1e-9)


def test_integral_term_learns_an_unmeasured_constant_force():
    """Without feed-forward a constant current is a force the model misses. The first-order
    sliding mode leaves a steady offset inside its boundary layer; the super-twisting law's w
    converges to that force, so the offset vanishes (the theory's exact rejection of a
    Lipschitz perturbation), and w equals the drag the current exerts at rest."""
    sc = _exact_scenario(60.0, (0.0, 0.0, 30.0), (0.4, 90.0))
    sta = hauv.simulate(sc, hauv.SuperTwisting(current_feedforward=False), allocation="exact", seed=0)
    smc = hauv.simulate(sc, hauv.SlidingMode(current_feedforward=False), allocation="exact", seed=0)
    assert sta.metrics["final_position_error_m"] < 1e-3
    assert smc.metrics["final_position_error_m"] > 10 * sta.metrics["final_position_error_m"]
    # At rest on target the law commands, on average over its chatter, the current's drag at
    # rest (docs/model.md, holding force), which it was never told.
    from hauv.engines.capability import holding_force

    drag = holding_force(hauv.Vehicle(P), 0.4, 90.0 - 30.0)
    np.testing.assert_allclose(sta.tau[-1000:].mean(axis=0), drag, rtol=1e-3, atol=0.01)


def test_w_integrates_sign_s_and_holds_when_saturated():
    law = hauv.SuperTwisting()
    state, target = [-0.1, 0.2, 0.0, 0.0, 0.0, 0.0], (0.0, 0.0, 0.0)  # e = (0.1, -0.2, 0)
    w = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(law.integrate(w, state, target, dt=0.01),
                               w + 0.01 * np.array([law.k2[0], -law.k2[1], 0.0]), atol=1e-12)
    np.testing.assert_array_equal(law.integrate(w, state, target, dt=0.01, saturated=True), w)


@pytest.mark.parametrize("bad, word", [(dict(k1=-1.0), "k1"), (dict(k2=(1, 2, float("nan"))), "k2"),
                                       (dict(lam=0.0), "lam"), (dict(k1="big"), "k1"),
                                       (dict(current_feedforward=1), "current_feedforward")])
def test_bad_gains_are_refused_naming_them(bad, word):
    with pytest.raises(hauv.HauvError, match=word):
        hauv.SuperTwisting(**bad)


def test_default_gains_on_the_paper_scenario():
    """The issue's bar: over 200 runs of Scenario.paper_simulation(), none diverges, the p95
    max position error is at most twice SlidingMode()'s, the p95 final error below 5 cm."""
    sc = hauv.Scenario.paper_simulation()
    res = hauv.compare(sc, {"sta": hauv.SuperTwisting(), "smc": hauv.SlidingMode()}, runs=200, seed=0,
                       progress=False)
    sta, smc = res["sta"], res["smc"]
    assert not sta.metrics["diverged"].any()
    p95 = lambda r, m: np.percentile(r.metrics[m], 95)  # noqa: E731
    assert p95(sta, "max_position_error_m") <= 2 * p95(smc, "max_position_error_m")
    assert p95(sta, "final_position_error_m") < 0.05


def test_runs_everywhere_the_sliding_mode_does(tmp_path, capsys):
    """simulate, monte_carlo, compare (above), capability(method="simulate"), TOML, CLI."""
    from hauv.cli import main

    sc = hauv.Scenario.paper_simulation().replace(duration=5.0)
    law = hauv.SuperTwisting()
    run = hauv.simulate(sc, law, seed=3)
    mc = hauv.monte_carlo(sc, controller=law, runs=4, seed=0, progress=False)
    one = hauv.simulate(sc, law, seed=int(mc.run_seeds[2]))
    assert one.metrics["max_position_error_m"] == mc.metrics["max_position_error_m"][2]
    assert run.controller == law
    cap = hauv.capability(method="simulate", controller=law, directions_deg=[0.0], runs=4, duration=5.0,
                          failed=None, max_speed=0.6, tolerance=0.1, progress=False)
    assert cap.speed[0] > 0.0
    f = tmp_path / "sta.toml"
    f.write_text('duration = 3.0\n[controller]\nkind = "super_twisting"\nk2 = [50.0, 50.0, 10.0]\n')
    assert main(["simulate", "--config", str(f)]) == 0
    from_file = capsys.readouterr().out
    assert from_file.startswith("SuperTwisting")
    assert main(["simulate", "--duration", "3", "--controller", "sta", "--k2", "50", "50", "10"]) == 0
    assert capsys.readouterr().out == from_file
    out = tmp_path / "mc"
    assert main(["montecarlo", "--runs", "4", "--duration", "3", "--controller", "sta", "--controller", "smc",
                 "--no-progress", "--out", str(out)]) == 0
    assert (out / "error_vs_factors_sta.png").exists()
