"""Independent transcriptions of docs/model.md in numpy, for the tests to check the core against."""

import math

import numpy as np

import hauv


def reference_derivative(p: hauv.VehicleParams, state, tau, current):
    """docs/model.md §3, written out term by term in numpy."""
    x, y, psi, u, v, r = state
    c, s = math.cos(psi), math.sin(psi)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    nu = np.array([u, v, r])
    nu_c = R.T @ np.array([current[0], current[1], 0.0])
    ur, vr, _ = nu - nu_c
    M = np.array(
        [
            [p.m - p.x_udot, 0, -p.m * p.y_g],
            [0, p.m - p.y_vdot, p.m * p.x_g - p.y_rdot],
            [-p.m * p.y_g, p.m * p.x_g - p.n_vdot, p.izz - p.n_rdot],
        ]
    )
    a, b = p.m * (p.x_g * r + v), p.m * (p.y_g * r - u)
    C_rb = np.array([[0, 0, -a], [0, 0, -b], [a, b, 0]])
    C_a = np.array([[0, 0, p.y_vdot * vr], [0, 0, -p.x_udot * ur], [-p.y_vdot * vr, p.x_udot * ur, 0]])
    D = np.diag([-p.x_u - p.x_uu * abs(ur), -p.y_v - p.y_vv * abs(vr), -p.n_r - p.n_rr * abs(r)])
    nu_r = np.array([ur, vr, r])
    nu_dot = np.linalg.solve(M, np.asarray(tau) - C_rb @ nu - C_a @ nu_r - D @ nu_r)
    return np.concatenate([R @ nu, nu_dot])


def _rotation(psi):
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _wrap(a):
    return (a + math.pi) % (2 * math.pi) - math.pi


def reference_sliding_variable(lam, state, target_rad):
    """s = e_dot + Lambda e (docs/model.md §7) for a constant target (x, y, psi rad)."""
    R = _rotation(state[2])
    e = np.array([target_rad[0] - state[0], target_rad[1] - state[1], _wrap(target_rad[2] - state[2])])
    e_dot = -R @ np.asarray(state[3:6])
    return e_dot + np.asarray(lam) * e, e, e_dot


def reference_super_twisting_force(p: hauv.VehicleParams, law, state, target_rad, current, w):
    """The super-twisting law written out from its definition in numpy: the sliding mode's
    model-based force along the reference motion (docs/model.md §7) plus
    R^T (k1 |s|^(1/2) sign(s) + w)."""
    lam, k1 = np.asarray(law.lam), np.asarray(law.k1)
    R = _rotation(state[2])
    s, e, e_dot = reference_sliding_variable(lam, state, target_rad)
    nu = np.asarray(state[3:6], dtype=float)
    r = nu[2]
    nu_ref = R.T @ (lam * e)
    S = np.array([[0, -r, 0], [r, 0, 0], [0, 0, 0.0]])
    nu_ref_dot = R.T @ (lam * e_dot) - S @ nu_ref
    vc = np.asarray(current, dtype=float) if law.current_feedforward else np.zeros(2)
    nu_c = R.T @ np.array([vc[0], vc[1], 0.0])
    nu_r, nu_ref_r = nu - nu_c, nu_ref - nu_c
    M = np.array([[p.m - p.x_udot, 0, -p.m * p.y_g], [0, p.m - p.y_vdot, p.m * p.x_g - p.y_rdot],
                  [-p.m * p.y_g, p.m * p.x_g - p.n_vdot, p.izz - p.n_rdot]])
    a, b = p.m * (p.x_g * r + nu[1]), p.m * (p.y_g * r - nu[0])
    C_rb = np.array([[0, 0, -a], [0, 0, -b], [a, b, 0]])
    ur, vr = nu_r[0], nu_r[1]
    C_a = np.array([[0, 0, p.y_vdot * vr], [0, 0, -p.x_udot * ur], [-p.y_vdot * vr, p.x_udot * ur, 0]])
    D = np.diag([-p.x_u - p.x_uu * abs(ur), -p.y_v - p.y_vv * abs(vr), -p.n_r - p.n_rr * abs(r)])
    v = k1 * np.sqrt(np.abs(s)) * np.sign(s) + np.asarray(w)
    return M @ nu_ref_dot + C_rb @ nu_ref + (C_a + D) @ nu_ref_r + R.T @ v


def reference_super_twisting_loop(p: hauv.VehicleParams, law, start, target_rad, current, dt, steps):
    """The closed loop of the super-twisting law on the exact plant, thrust delivered as
    commanded, control held over each step, RK4 on reference_derivative, w stepped by
    forward Euler after each step (w + k2 sign(s) dt). Returns the states (steps + 1, 6)."""
    x, w = np.array(start, dtype=float), np.zeros(3)
    out = [x.copy()]
    for _ in range(steps):
        tau = reference_super_twisting_force(p, law, x, target_rad, current, w)
        s, _, _ = reference_sliding_variable(law.lam, x, target_rad)
        w = w + np.asarray(law.k2) * np.sign(s) * dt
        f = lambda y: reference_derivative(p, y, tau, current)  # noqa: E731
        k1 = f(x)
        k2 = f(x + dt / 2 * k1)
        k3 = f(x + dt / 2 * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x.copy())
    return np.array(out)
