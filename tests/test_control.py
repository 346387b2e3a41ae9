"""The control laws: the Lyapunov decrease of the paper's proof, and a closed form of PD."""

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import hauv

pos = st.floats(-3, 3)
vel = st.floats(-1, 1)
ang = st.floats(-math.pi, math.pi)


def _sliding_terms(state, psi_d, lam, phi, beta, nu_c, p: hauv.VehicleParams, z=None):
    """docs/model.md's closed form of the proof, in numpy: s = e_dot + Lambda e (offset-free,
    with the integral z: s = e_dot + 2 Lambda e + Lambda^2 z), sigma = R^T s and
    -sigma^T D(nu_r) sigma - s^T beta sat(s / phi)."""
    x, y, psi, u, v, r = state
    c, sn = math.cos(psi), math.sin(psi)
    R = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1.0]])
    e = np.array([-x, -y, (psi_d - psi + math.pi) % (2 * math.pi) - math.pi])
    nu = np.array([u, v, r])
    lam = np.asarray(lam)
    s = -R @ nu + (lam * e if z is None else 2 * lam * e + lam**2 * np.asarray(z))
    sigma = R.T @ s
    ur, vr, _ = nu - nu_c
    D = np.diag([-p.x_u - p.x_uu * abs(ur), -p.y_v - p.y_vv * abs(vr), -p.n_r - p.n_rr * abs(r)])
    robust = s @ (np.asarray(beta) * np.clip(s / np.asarray(phi), -1, 1))
    return -sigma @ D @ sigma, -robust


@given(pos, pos, ang, vel, vel, vel, ang, st.floats(0, 1), ang,
       st.lists(st.floats(0.5, 20), min_size=3, max_size=3), st.lists(st.floats(0.5, 50), min_size=3, max_size=3),
       st.lists(st.floats(0.01, 1.0), min_size=3, max_size=3),
       st.none() | st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3))
def test_lyapunov_derivative_is_the_proofs_closed_form(x, y, psi, u, v, r, psi_d, speed, direction, lam, beta, phi,
                                                      integral):
    """With the exact model and current, along the closed loop
    V_dot = -sigma^T D(nu_r) sigma - s^T beta sat(s / phi) (docs/model.md), to rounding. dV/dt by
    a central difference of V along the plant's own derivative; the right-hand side in numpy.
    Both terms are checked: a flipped sign of either changes V_dot by twice that term."""
    e_psi = (psi_d - psi + math.pi) % (2 * math.pi) - math.pi
    assume(abs(e_psi) < 3.0)  # away from the heading wrap, where e jumps by 2 pi
    p = hauv.VehicleParams(y_rdot=1.5, n_vdot=1.5, x_g=0.03)  # symmetric M, so V is a true energy
    # The offset-free law (an integral z given) moves z with the state: z_dot = e.
    smc = hauv.SlidingMode(lam=lam, beta=beta, phi=phi, offset_free=integral is not None)
    plant = hauv.Vehicle(p)
    state = np.array([x, y, psi, u, v, r])
    target = (0.0, 0.0, math.degrees(psi_d))
    current = (speed * math.cos(direction), speed * math.sin(direction))
    z = np.zeros(3) if integral is None else np.asarray(integral)
    e = np.array([-x, -y, e_psi])
    z_dot = np.zeros(3) if integral is None else e
    tau = smc.force(state, target, current, vehicle=p, integral=z)
    xdot = plant.derivative(state, tau, current)
    h = 1e-6

    def V(sign):
        return smc.lyapunov(state + sign * h * xdot, target, vehicle=p, integral=z + sign * h * z_dot)

    v_dot = (V(1) - V(-1)) / (2 * h)
    c, sn = math.cos(psi), math.sin(psi)
    nu_c = np.array([c * current[0] + sn * current[1], -sn * current[0] + c * current[1], 0.0])
    damping, robust = _sliding_terms(state, psi_d, lam, phi, beta, nu_c, p, integral)
    scale = 1.0 + abs(damping) + abs(robust)
    assert abs(v_dot - (damping + robust)) <= 1e-5 * scale, (v_dot, damping, robust)
    assert damping + robust <= 0.0
    assert smc.lyapunov(state, target, vehicle=p, integral=z) >= 0  # V is positive definite (M symmetric part > 0)


def test_pd_is_a_body_frame_spring_damper():
    pd = hauv.PD()
    # Heading 90 deg, 1 m south of the target, at rest: the earth-frame pull (+100 N north)
    # is -100 N along body y.
    tau = pd.force([-1.0, 0.0, math.pi / 2, 0, 0, 0], (0.0, 0.0, 90.0))
    np.testing.assert_allclose(tau, [0.0, -100.0, 0.0], atol=1e-12)


def test_smc_at_rest_on_station_commands_the_current_drag_only_with_feedforward():
    vc = (0.3, 0.0)
    drag = (72 + 227.18 * 0.3) * 0.3
    np.testing.assert_allclose(hauv.SlidingMode().force(np.zeros(6), (0, 0, 0), vc), [-drag, 0, 0], atol=1e-9)
    np.testing.assert_allclose(
        hauv.SlidingMode(current_feedforward=False).force(np.zeros(6), (0, 0, 0), vc), 0.0, atol=1e-12
    )


@given(pos, pos, ang, ang, st.lists(st.floats(-1, 1), min_size=3, max_size=3), st.floats(0.001, 0.1))
def test_integral_steps_by_the_tracking_error_and_holds_when_saturated(x, y, psi, psi_d, z, dt):
    smc = hauv.SlidingMode(offset_free=True)
    state, target = [x, y, psi, 0.1, -0.2, 0.05], (0.5, -0.5, math.degrees(psi_d))
    e = np.array([0.5 - x, -0.5 - y, (psi_d - psi + math.pi) % (2 * math.pi) - math.pi])
    np.testing.assert_allclose(smc.integrate(z, state, target, dt), np.asarray(z) + dt * e, atol=1e-12)
    np.testing.assert_array_equal(smc.integrate(z, state, target, dt, saturated=True), z)
    np.testing.assert_array_equal(hauv.SlidingMode().integrate(z, state, target, dt), z)  # the paper's law has none


def test_offset_free_run_is_the_documented_own_loop():
    """The kernel steps the integral as SlidingMode.integrate says: rebuilding z along a run
    (held on steps whose allocated force missed the command) gives back every commanded tau."""
    smc = hauv.SlidingMode(current_feedforward=False, offset_free=True)
    sc = hauv.Scenario.paper_experiment().replace(duration=8.0, uncertainty=0.0)
    run = hauv.simulate(sc, smc, seed=1)
    T = sc.thrusters.matrix()
    z, held = np.zeros(3), 0
    for k in range(len(run.tau)):
        np.testing.assert_allclose(smc.force(run.state[k], sc.target, integral=z), run.tau[k], rtol=1e-9, atol=1e-9)
        miss = np.abs(T @ run.thrust[k] - run.tau[k]) > 1e-6 * (1 + np.abs(run.tau[k]))
        held += bool(miss.any())
        z = smc.integrate(z, run.state[k], sc.target, sc.dt, saturated=bool(miss.any()))
    assert 0 < held < len(run.tau)  # both branches of the anti-windup were taken


def test_offset_free_sliding_mode_removes_the_offset_of_an_unmeasured_current():
    """The paper's experiment (+-35 %, unmeasured current), 200 runs: the plain SMC keeps a
    steady offset in its boundary layer; the offset-free law meets the issue's targets."""
    sc = hauv.Scenario.paper_experiment()
    plain, of = (hauv.monte_carlo(sc, runs=200, controller=hauv.SlidingMode(current_feedforward=False, offset_free=o),
                                  seed=0, progress=False).summary() for o in (False, True))
    assert plain["final_position_error_m"]["p95"] > 0.15  # the offset this law removes
    assert of["final_position_error_m"]["p95"] < 0.03 and of["rms_position_error_m"]["p95"] < 0.05
    assert of["max_heading_error_deg"]["p95"] < 1.0 and of["failure_rate"] == 0.0
    assert of["max_thrust_n"]["max"] <= 100.0


@pytest.mark.parametrize("offset_free", [False, True])
@pytest.mark.parametrize("start", [(0.5, -0.3, 0.0), (-1.0, 2.0, 170.0), (0.0, 0.0, -60.0)])
def test_lyapunov_never_rises_along_unsaturated_runs(offset_free, start):
    """The nominal plant (no uncertainty), a constant current fed forward, thrusters too strong
    to saturate, pinv allocation: V falls from every sample to the next, up to rounding.
    (The force is held over each step, so a fast law can see V rise within a step: the
    offset-free law from 80 deg off its heading rises by 6e-5 V(0) at t = 0.13 s with
    dt = 0.01 s, and not at all with dt = 0.005 s, the step used here.)"""
    sc = hauv.Scenario(duration=20.0, dt=0.005, uncertainty=0.0, current=hauv.Current.constant(0.5, 60.0), start=start,
                       target=(0.0, 0.0, 90.0), thrusters=hauv.ThrusterLayout(limit=1e6))
    law = hauv.SlidingMode(offset_free=offset_free)
    run = hauv.simulate(sc, law, allocation="pinv")
    assert run.metrics["saturated_fraction"] == 0.0
    V = law.lyapunov_along(run)
    assert V[-1] < 1e-9 * V[0]
    assert np.diff(V).max() <= 1e-12 * V[0]


def test_lyapunov_rises_only_where_the_thrusters_saturate():
    """With the paper's 100 N thrusters and a 1.2 m/s current from astern, beyond what they
    can hold (1.09 m/s, see hauv.capability), V rises: and every rise falls on a step where
    some thruster delivered its limit."""
    sc = hauv.Scenario(duration=20.0, uncertainty=0.0, current=hauv.Current.constant(1.2, 0.0),
                       start=(0.5, -0.3, 0.0), target=(0.0, 0.0, 90.0))
    law = hauv.SlidingMode(offset_free=True)
    run = hauv.simulate(sc, law, allocation="exact")
    V = law.lyapunov_along(run)
    rises = np.flatnonzero(np.diff(V) > 1e-12 * V[0])
    at_limit = np.any(np.abs(run.thrust_actual) >= 100.0 * (1 - 1e-9), axis=1)
    assert rises.size > 0 and np.all(at_limit[rises]), run.t[rises[~at_limit[rises]]]
