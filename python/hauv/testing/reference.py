"""The built-in PD and sliding-mode laws written again through the own-law protocols: a
Python `hauv.Controller` and numba ``@cfunc`` `hauv.NativeController` s. They reproduce
`hauv.PD()` and `hauv.SlidingMode()` to rounding (the tests check 1e-9 m over sweeps), so
they are both a check of the protocols and a template for a law of your own. The numba ones
need numba (``pip install 'hauv[native]'``).

Each formula is the core's (`docs/model.md`): the tracking error e = eta_d - eta with the
heading wrapped, e_dot = -R(psi) nu; PD tau = R^T (Kp e + Kd e_dot); the paper's sliding mode
tau = M nu_ref_dot + C_RB(nu) nu_ref + (C_A + D)(nu_r) nu_ref_r + R^T beta sat(s / phi).
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from .._optional import require
from .._validate import ParameterError
from ..model.control import PD, SlidingMode
from ..model.own_law import Controller, NativeController
from ..model.vehicle import Vehicle, VehicleParams


def _wrap(a):
    """Angles to [-pi, pi), as the core wraps the heading error."""
    return a - 2 * np.pi * np.round(a / (2 * np.pi))


class PythonPD(Controller):
    """`hauv.PD` as a batched Python law: tau = R^T (Kp e + Kd e_dot), row by row in numpy.

    Parameters
    ----------
    law : hauv.PD, optional
        Whose gains to use (default `hauv.PD()`).
    """

    def __init__(self, law: Optional[PD] = None):
        law = PD() if law is None else law
        self.kp, self.kd = np.asarray(law.kp), np.asarray(law.kd)

    def __repr__(self) -> str:
        return f"PythonPD(kp={tuple(self.kp)}, kd={tuple(self.kd)})"

    def force(self, t, state, target, current):
        psi = state[:, 2]
        c, s = np.cos(psi), np.sin(psi)
        e = target - state[:, :3]
        e[:, 2] = _wrap(e[:, 2])
        u, v, r = state[:, 3], state[:, 4], state[:, 5]
        e_dot = -np.stack([c * u - s * v, s * u + c * v, r], axis=1)
        w = self.kp * e + self.kd * e_dot
        return np.stack([c * w[:, 0] + s * w[:, 1], -s * w[:, 0] + c * w[:, 1], w[:, 2]], axis=1)


def native_signature():
    """`hauv.NATIVE_CONTROLLER_SIGNATURE` as a numba signature."""
    types = require("numba", "a numba law").types
    ptr = types.CPointer(types.float64)
    return types.int32(types.int64, types.float64, ptr, ptr, ptr, ptr, ptr, types.voidptr)


def _compiled():
    """The numba cfuncs, compiled once on first use."""
    global _CFUNCS
    if _CFUNCS is None:
        numba = require("numba", "a numba law")
        sig = native_signature()

        @numba.njit(inline="always")
        def wrap(a):
            return a - 2.0 * math.pi * np.round(a / (2.0 * math.pi))

        @numba.cfunc(sig, nopython=True)
        def pd(n, t, state, target, current, memory, tau, user):
            X, G, F = numba.carray(state, (n, 6)), numba.carray(target, (n, 3)), numba.carray(tau, (n, 3))
            g = numba.carray(user, 6, np.float64)  # kp, kd
            for i in range(n):
                x = X[i]
                psi = x[2]
                c, s = math.cos(psi), math.sin(psi)
                ex, ey, ep = G[i, 0] - x[0], G[i, 1] - x[1], wrap(G[i, 2] - psi)
                dx, dy, dp = -(c * x[3] - s * x[4]), -(s * x[3] + c * x[4]), -x[5]
                wx, wy, wp = g[0] * ex + g[3] * dx, g[1] * ey + g[4] * dy, g[2] * ep + g[5] * dp
                F[i, 0] = c * wx + s * wy
                F[i, 1] = -s * wx + c * wy
                F[i, 2] = wp
            return 0

        @numba.cfunc(sig, nopython=True)
        def smc(n, t, state, target, current, memory, tau, user):
            X, G, F = numba.carray(state, (n, 6)), numba.carray(target, (n, 3)), numba.carray(tau, (n, 3))
            C = numba.carray(current, (n, 2))
            p = numba.carray(user, 30, np.float64)
            mm, m, x_g, y_g = p[0:9], p[9], p[10], p[11]
            x_udot, y_vdot, x_u, y_v, n_r, x_uu, y_vv, n_rr = p[12], p[13], p[14], p[15], p[16], p[17], p[18], p[19]
            lam, beta, phi, ff = p[20:23], p[23:26], p[26:29], p[29]
            for i in range(n):
                x = X[i]
                psi, u, v, r = x[2], x[3], x[4], x[5]
                c, s = math.cos(psi), math.sin(psi)
                e0, e1, e2 = G[i, 0] - x[0], G[i, 1] - x[1], wrap(G[i, 2] - psi)
                d0, d1, d2 = -(c * u - s * v), -(s * u + c * v), -r
                a0, a1, a2 = lam[0] * e0, lam[1] * e1, lam[2] * e2        # eta_r_dot
                b0, b1, b2 = lam[0] * d0, lam[1] * d1, lam[2] * d2        # eta_r_ddot
                q0, q1, q2 = c * a0 + s * a1, -s * a0 + c * a1, a2         # nu_ref
                w0 = c * b0 + s * b1 + r * q1                              # nu_ref_dot = R^T b - S(r) q
                w1 = -s * b0 + c * b1 - r * q0
                w2 = b2
                s0, s1, s2 = d0 + a0, d1 + a1, d2 + a2                     # s
                vx, vy = C[i, 0] * ff, C[i, 1] * ff
                c0, c1 = c * vx + s * vy, -s * vx + c * vy                 # nu_c
                ur, vr, rr = u - c0, v - c1, r
                k0, k1, k2 = q0 - c0, q1 - c1, q2                          # nu_ref_r
                f0 = mm[0] * w0 + mm[1] * w1 + mm[2] * w2
                f1 = mm[3] * w0 + mm[4] * w1 + mm[5] * w2
                f2 = mm[6] * w0 + mm[7] * w1 + mm[8] * w2
                ca, cb = m * (x_g * r + v), m * (y_g * r - u)               # C_RB(nu) nu_ref
                f0 += -ca * q2
                f1 += -cb * q2
                f2 += ca * q0 + cb * q1
                aa, ab = y_vdot * vr, -x_udot * ur                         # (C_A + D)(nu_r) nu_ref_r
                du, dv, dr = -x_u - x_uu * abs(ur), -y_v - y_vv * abs(vr), -n_r - n_rr * abs(rr)
                f0 += aa * k2 + du * k0
                f1 += ab * k2 + dv * k1
                f2 += -aa * k0 - ab * k1 + dr * k2
                g0 = beta[0] * min(1.0, max(-1.0, s0 / phi[0]))            # R^T beta sat(s / phi)
                g1 = beta[1] * min(1.0, max(-1.0, s1 / phi[1]))
                g2 = beta[2] * min(1.0, max(-1.0, s2 / phi[2]))
                F[i, 0] = f0 + c * g0 + s * g1
                F[i, 1] = f1 - s * g0 + c * g1
                F[i, 2] = f2 + g2
            return 0

        _CFUNCS = {"pd": pd, "smc": smc}
    return _CFUNCS


_CFUNCS: Optional[dict] = None


def native_pd(law: Optional[PD] = None) -> NativeController:
    """`hauv.PD` (default gains, or `law`'s) as a numba cfunc `hauv.NativeController`; its
    gains reach the function as `user_data`."""
    law = PD() if law is None else law
    return NativeController(_compiled()["pd"], user_data=np.array([*law.kp, *law.kd], dtype=np.float64))


def native_sliding_mode(law: Optional[SlidingMode] = None,
                        vehicle: Optional[VehicleParams] = None) -> NativeController:
    """The paper's sliding-mode law (default gains, or `law`'s; not the offset-free variant)
    on the nominal `vehicle` (default the paper's) as a numba cfunc `hauv.NativeController`;
    the model and gains reach it as `user_data`."""
    law = SlidingMode() if law is None else law
    if law.offset_free:
        raise ParameterError("law is invalid: native_sliding_mode writes the paper's law, not offset_free=True")
    p = VehicleParams() if vehicle is None else vehicle
    mass = Vehicle(p).mass_matrix()
    data = np.array([*mass.ravel(), p.m, p.x_g, p.y_g, p.x_udot, p.y_vdot, p.x_u, p.y_v, p.n_r, p.x_uu, p.y_vv,
                     p.n_rr, *law.lam, *law.beta, *law.phi, 1.0 if law.current_feedforward else 0.0])
    return NativeController(_compiled()["smc"], user_data=data)


__all__ = ["PythonPD", "native_pd", "native_sliding_mode", "native_signature"]
