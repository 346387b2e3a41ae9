"""What thrusters do with their commands in a run: first-order lag (against an independent
ODE solver), rate limits, failures that act and then become known, and random failures in a
Monte Carlo that single runs reproduce bit for bit."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hauv
from reference import reference_derivative


def paper_with(**thruster_changes) -> hauv.ThrusterLayout:
    import dataclasses

    return hauv.ThrusterLayout.from_thrusters(
        dataclasses.replace(t, **thruster_changes) for t in hauv.ThrusterLayout.paper().thrusters
    )


def calm(duration=3.0, **changes) -> hauv.Scenario:
    """The paper simulation with the exact model and a constant current: deterministic."""
    return hauv.Scenario(duration=duration, uncertainty=0.0, current=hauv.Current.constant(0.4, 60.0), **changes)


def test_lagging_thrusters_match_an_independent_integration_of_the_exact_force():
    """Over each step a lagging thruster's force is g + (f_k - g) exp(-(t - t_k) / T), g the
    command clamped to the limits; an instantaneous one gives g from t_k on. Integrating the
    plant with those forces by scipy's DOP853 from each recorded state lands on the next
    recorded state to RK4's local error; a kernel that held the step's first force over the
    step, or gave an instantaneous thruster last step's force, would be off by far more."""
    import dataclasses

    dt = 0.01
    tcs = np.array([0.2, 0.0, 0.35, 0.0])
    lay = hauv.ThrusterLayout.from_thrusters(
        dataclasses.replace(t, time_constant=float(tc), reverse_max=70.0)
        for t, tc in zip(hauv.ThrusterLayout.paper().thrusters, tcs))
    scn = calm(thrusters=lay)
    run = hauv.simulate(scn)
    T, p = lay.matrix(), scn.vehicle
    vc = scn.current.mean_velocity()
    g = np.clip(run.thrust, -lay.reverse_max, lay.forward_max)
    lag = tcs > 0
    f0 = np.where(lag, run.thrust_actual, g)  # each thruster's force at the step's start
    np.testing.assert_array_equal(run.thrust_actual[:, ~lag], g[:, ~lag])  # this step's, not the last's
    np.testing.assert_array_equal(run.thrust_actual[0, lag], 0.0)  # f_0 = 0
    worst = 0.0
    for k in range(0, len(run.thrust), 7):
        def rhs(t, x, k=k):
            decay = np.exp(-(t - run.t[k]) / np.where(lag, tcs, 1.0))
            force = np.where(lag, g[k] + (f0[k] - g[k]) * decay, g[k])
            return reference_derivative(p, x, T @ force, vc)

        sol = solve_ivp(rhs, (run.t[k], run.t[k + 1]), run.state[k], method="DOP853", rtol=1e-12, atol=1e-14)
        worst = max(worst, float(np.max(np.abs(sol.y[:, -1] - run.state[k + 1]))))
    assert worst < 1e-9, worst
    assert np.max(np.abs(run.thrust[:, lag] - run.thrust_actual[:, lag])) > 1.0, "the lag must show"


def test_instantaneous_thrusters_deliver_the_clamped_command():
    lay = paper_with(forward_max=90.0, reverse_max=60.0)
    run = hauv.simulate(calm(thrusters=lay), allocation="pinv")
    np.testing.assert_array_equal(run.thrust_actual, np.clip(run.thrust, -60.0, 90.0))
    assert np.max(run.thrust) > 90.0, "pinv must ask for more than the thrusters give"


@pytest.mark.parametrize("allocation", ["clip", "exact"])
def test_rate_limit_bounds_each_step_of_the_command(allocation):
    rate, dt = 400.0, 0.01
    run = hauv.simulate(calm(thrusters=paper_with(rate_limit=rate)), allocation=allocation)
    steps = np.abs(np.diff(np.vstack([np.zeros(4), run.thrust]), axis=0))
    assert steps.max() <= rate * dt * (1 + 1e-12)
    assert steps.max() >= rate * dt * (1 - 1e-9), "the limit must bind during the turn"


def test_a_failure_acts_from_its_step_and_exact_allocation_learns_of_it():
    at, known = 1.0, 0.5
    fault = hauv.ThrusterFault(thruster=2, at=at, remaining=0.0, known_after=known)
    scn = calm(duration=3.0, faults=(fault,))
    k_fail, k_known = 100, 150  # first steps with k dt >= 1.0 and >= 1.5
    exact = hauv.simulate(scn, allocation="exact")
    assert np.all(exact.thrust_actual[k_fail:, 2] == 0.0)
    assert np.any(exact.thrust_actual[:k_fail, 2] != 0.0)
    assert np.all(exact.thrust[k_known:, 2] == 0.0), "exact allocates around a known dead thruster"
    assert np.any(exact.thrust[k_fail:k_known, 2] != 0.0), "before it knows, it still commands it"
    never = hauv.simulate(scn.replace(faults=(hauv.ThrusterFault(2, at, 0.0, known_after=None),)))
    assert np.any(never.thrust[k_known:, 2] != 0.0)
    clip = hauv.simulate(scn, allocation="clip")
    # Clipping only clamps to the known box: the dead thruster gets 0, the others keep their
    # pseudo-inverse share instead of taking over its part.
    lo, hi = -scn.thrusters.reverse_max, scn.thrusters.forward_max.copy()
    lo[2] = hi[2] = 0.0
    for k in range(k_known, len(clip.thrust), 37):
        pinv = hauv.allocate(clip.tau[k], scn.thrusters, method="pinv")
        np.testing.assert_array_equal(clip.thrust[k], np.clip(pinv, lo, hi))
    # Three thrusters left can still give any force: exact keeps station once it knows.
    assert exact.position_error()[k_known + 50:].max() < clip.position_error()[k_known + 50:].max()


def test_half_power_failure_caps_the_force_at_half_its_limits():
    fault = hauv.ThrusterFault(thruster=0, at=0.5, remaining=0.5, known_after=None)
    run = hauv.simulate(calm(duration=2.0, faults=(fault,)), allocation="clip")
    assert np.max(np.abs(run.thrust_actual[50:, 0])) <= 50.0
    assert np.max(np.abs(run.thrust_actual[:50, 0])) > 50.0


def test_random_failures_are_drawn_per_run_and_reproduced_by_single_runs():
    scn = hauv.Scenario(duration=4.0)
    rf = hauv.RandomFault(at=(0.5, 3.0), remaining=0.0, known_after=0.25)
    res = hauv.monte_carlo(scn, runs=40, seed=3, random_fault=rf, progress=False)
    assert set(res.fault_thruster) == {0, 1, 2, 3}
    assert np.all((res.fault_at >= 0.5) & (res.fault_at <= 3.0))
    plain = hauv.monte_carlo(scn, runs=40, seed=3, progress=False)
    np.testing.assert_array_equal(res.factors, plain.factors)  # the failure has its own stream
    assert plain.fault_thruster is None
    for i in (0, 7, 31):
        f = hauv.ThrusterFault(thruster=int(res.fault_thruster[i]), at=float(res.fault_at[i]),
                               remaining=0.0, known_after=0.25)
        run = hauv.simulate(scn.replace(faults=(f,)), seed=int(res.run_seeds[i]))
        for name in hauv.METRIC_NAMES:
            assert run.metrics[name] == res.metrics[name][i], name
    df = res.to_pandas()
    assert list(df["fault_thruster"]) == list(res.fault_thruster)


def test_the_lag_tends_continuously_to_the_instantaneous_thruster():
    """As T -> 0 a lagging thruster's run tends to the instantaneous thruster's, with no
    jump where exp(-dt / T) underflows (T = dt / 745). It jumped there: for every T > 0 the
    first RK4 stage saw last step's force, a sixth of the step's impulse from a force long
    gone, and below that T the step was the instantaneous one."""
    dt = 0.01
    run = {tc: hauv.simulate(calm(duration=2.0, thrusters=paper_with(time_constant=tc)))
           for tc in (0.0, 1e-12, dt / 750, dt / 740, 1e-4, 1e-3)}
    gap = {tc: float(np.max(np.abs(r.state - run[0.0].state))) for tc, r in run.items()}
    # Either side of the underflow: as close as their lags are.
    across = float(np.max(np.abs(run[dt / 740].state - run[dt / 750].state)))
    assert across < 0.05 * gap[dt / 740], (across, gap)
    # Closer to the instantaneous run the shorter the lag, about in proportion to it.
    assert gap[1e-12] < 1e-8 * gap[1e-3] and gap[dt / 740] < gap[1e-4] < gap[1e-3], gap
    assert 0.05 < gap[1e-4] / gap[1e-3] < 0.2, gap
