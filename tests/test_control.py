"""The control laws: the Lyapunov decrease of the paper's proof, and a closed form of PD."""

import math

import numpy as np
from hypothesis import assume, given
from hypothesis import strategies as st

import hauv

pos = st.floats(-3, 3)
vel = st.floats(-1, 1)
ang = st.floats(-math.pi, math.pi)


@given(pos, pos, ang, vel, vel, vel, ang, st.floats(0, 1), ang,
       st.lists(st.floats(0.5, 20), min_size=3, max_size=3), st.lists(st.floats(0, 5), min_size=3, max_size=3))
def test_lyapunov_function_decreases_with_exact_model(x, y, psi, u, v, r, psi_d, speed, direction, lam, beta):
    """V = 1/2 s^T M_E s decreases along the closed loop when the model and current are
    exact (MODEL.md). dV/dt by a central difference along the plant's own derivative."""
    e_psi = (psi_d - psi + math.pi) % (2 * math.pi) - math.pi
    assume(abs(e_psi) < 3.0)  # away from the heading wrap, where e jumps by 2 pi
    smc = hauv.SlidingMode(lam=lam, beta=beta)
    plant = hauv.Vehicle()
    state = np.array([x, y, psi, u, v, r])
    target = (0.0, 0.0, math.degrees(psi_d))
    current = (speed * math.cos(direction), speed * math.sin(direction))
    tau = smc.force(state, target, current)
    xdot = plant.derivative(state, tau, current)
    h = 1e-6
    v_dot = (smc.lyapunov(state + h * xdot, target) - smc.lyapunov(state - h * xdot, target)) / (2 * h)
    assert v_dot <= 1e-6 * (1 + abs(v_dot))
    assert smc.lyapunov(state, target) >= 0  # V is positive definite (M symmetric part > 0)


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
