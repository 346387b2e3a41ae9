#!/usr/bin/env python
"""Benchmark: vehicle-steps per second (runs x steps / wall time) of `hauv.monte_carlo`
against transcriptions of the same closed loop compiled by numba, like for like:

  hauv threads=1, threads=2      hauv.monte_carlo on the same runs x steps;
  numba serial                   one run after another, each run's random numbers drawn
                                 inside the compiled kernel (np.random seeded per run);
  numba lockstep 4               four runs stepped side by side (state in arrays of 4), as
                                 hauv's kernel does with its SIMD lanes;
  numba prange                   numba serial with prange over runs, on 2 threads;
  numpy vectorised               all runs at once as arrays of shape (runs,) (not compiled;
                                 --no-numpy skips it);

each numba contender twice: with libm's sin and cos, and with hauv's polynomial sin_cos
(crates/hauv_core/src/lanes/mod.rs, transcribed here). numba compiles with
error_model="numpy" (no Python-style checks on division) and fastmath=False (hauv uses no
fused or reassociated arithmetic either).

The closed loop is paper_simulation() shortened to --steps steps (default 3000 = 30 s at
dt = 0.01 s): +-35 % uncertainty, Gauss-Markov current, SlidingMode(), and --allocation
"clip" or "exact" (default: both, one table each), the same allocation on both sides. The
model's equations are written once (section "Model") and bound to two backends, numba
scalars and numpy arrays. The reference contenders draw from numpy's Mersenne Twister
(per run: np.random.seed(SEED + run), the 13 uncertainty factors, then two normals per
step), not from hauv's streams (ChaCha8 for the factors, counter-based Box-Muller normals for
the current), so they share draws with each other but not with hauv; hauv's median error
is printed next to theirs as a sanity check.

Before timing, each transcribed allocator must give hauv.allocate's thrusts on random forces
(half of them saturating) to 1e-9 of the limit, and every contender must reproduce
hauv.simulate (uncertainty 0, constant current: no random number matters) to 1e-9
relative; otherwise the script exits with status 1.

What is not transcribed: "exact"'s last resort, for a step whose force neither T^+ tau nor
a shift along the null line serves, is in hauv the zonotope projection and QP of
allocation/exact.rs; here it is the enumeration of the box's 80 faces (box-constrained least
squares, then the least-norm point along the null line): the same answer (checked), another
algorithm. The share of steps that reach it is printed.

    python benches/montecarlo.py [--allocation clip|exact|both] [--runs 1000] [--steps 3000]
        [--repeat 3] [--sincos libm|poly|both] [--no-numpy] [--quick] [--skip-memory] [--json OUT]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import types

import numpy as np

import hauv

try:  # optional: the `bench` extra
    import numba
except ImportError:  # pragma: no cover - depends on the environment
    numba = None

PI = math.pi
TWO_PI = 2.0 * math.pi
INF = math.inf
MAX_POSITION_M = 1e4  # simulation.rs: a state beyond these bounds counts as diverged
MAX_SPEED = 100.0
CHECK_RTOL = 1e-9
SEED = 12345
LANES = 4  # the lockstep contender's width (hauv's kernel: 4 lanes with AVX2/SSE2, 8 with AVX-512)

# ---------------------------------------------------------------------------------------------
# Constants of one closed loop, as flat tuples of floats. Tuples because numba passes them by
# value and unrolls constant indices, and the numpy backend uses the same tuples (they are the
# same for every run). Layouts:
#   nominal N (15): the vehicle's parameters in hauv.PARAM_NAMES order
#   fidx (13):      the index in N of each of hauv.FACTOR_NAMES (the uncertain parameters)
#   vehicle V (20): a 3x3 matrix row-major (M^-1 for a plant, M for the controller's model), then
#                   m, x_g, y_g, x_udot, y_vdot, x_u, y_v, n_r, x_uu, y_vv, n_rr
#   gains G (10):   lam (3), beta (3), phi (3), current feed-forward (1.0 / 0.0)
#   alloc A (35):   T (3x4 row-major), T^+ (4x3 row-major), null vector (4), its inverse (4),
#                   limit, saturation thresholds (lo, hi) of metrics.rs
#   current C (10): speed mean, decay, gain, lo, hi; then the same for direction (rad)
#   sim S (8):      start x, y, psi; target x, y, psi; dt; settle time (heading metric from)
# ---------------------------------------------------------------------------------------------
COEFS = ("m", "x_g", "y_g", "x_udot", "y_vdot", "x_u", "y_v", "n_r", "x_uu", "y_vv", "n_rr")
P_IDX = {n: i for i, n in enumerate(hauv.PARAM_NAMES)}


def mass_matrices(p: dict) -> np.ndarray:
    """M = M_RB + M_A (docs/model.md) for parameter arrays of shape (runs,): shape (runs, 3, 3)."""
    m, x_g, y_g = p["m"], p["x_g"], p["y_g"]
    z = np.zeros_like(m)
    return np.stack(
        [
            np.stack([m - p["x_udot"], z, -m * y_g], -1),
            np.stack([z, m - p["y_vdot"], m * x_g - p["y_rdot"]], -1),
            np.stack([-m * y_g, m * x_g - p["n_vdot"], p["izz"] - p["n_rdot"]], -1),
        ],
        -2,
    )


class Problem:
    """Everything about the closed loop that no random draw changes."""

    def __init__(self, scenario: hauv.Scenario, controller: hauv.SlidingMode, allocation: str):
        self.scenario = scenario
        self.allocation = allocation
        self.steps = scenario.steps
        self.uncertainty = scenario.uncertainty
        self.nominal = tuple(scenario.vehicle.to_list())  # PARAM_NAMES order
        self.fidx = tuple(P_IDX[n] for n in hauv.FACTOR_NAMES)
        nom = {n: np.array([v]) for n, v in zip(hauv.PARAM_NAMES, self.nominal)}
        self.hat = tuple(mass_matrices(nom)[0].ravel().tolist()) + tuple(float(nom[n][0]) for n in COEFS)
        self.gains = (*controller.lam, *controller.beta, *controller.phi, float(controller.current_feedforward))

        # Allocation with W = I (monte_carlo's default weights).
        lay = scenario.thrusters
        limit = float(lay.forward_max[0])
        assert len(lay) == 4 and set(lay.forward_max) == set(lay.reverse_max) == {limit}, \
            "this transcription handles the paper's symmetric four-thruster layout only"
        t = np.array(lay.matrix())  # hauv's own T, so both sides start from the same numbers
        # hauv's own T^+ (Eq. 69 with W = I, from its QR): its columns are the pinv thrusts for
        # unit forces, exactly, so both sides multiply the same numbers.
        pinv = np.stack([hauv.allocate(e, lay, "pinv") for e in np.eye(3)], 1)
        assert np.allclose(pinv, t.T @ np.linalg.inv(t @ t.T), rtol=1e-12, atol=1e-15)
        minors = [np.linalg.det(np.delete(t, j, axis=1)) for j in range(4)]  # allocation/mod.rs null_vector
        null = np.array([minors[0], -minors[1], minors[2], -minors[3]])
        null /= np.linalg.norm(null)
        assert np.all(null != 0.0), "on_null_line assumes every thruster moves along the null space"
        # metrics.rs counts a command within 1e-9 of its limit as saturated.
        sat = (-limit * (1.0 - 1e-9), limit * (1.0 - 1e-9))
        self.alloc = (tuple(t.ravel().tolist()) + tuple(pinv.ravel().tolist()) + tuple(null.tolist())
                      + tuple((1.0 / null).tolist()) + (limit,) + sat)
        self.patterns = saturation_patterns(t, limit)

        # Current, start and target as the core uses them: radians, and the bounds the core
        # fills in (Current.speed_range and direction_range_deg are the core's), converted as
        # the core converts them (x * pi / 180, as math.radians).
        spec = scenario._spec()
        dt = spec["dt"]
        c, rad = scenario.current, math.radians
        self.current = (gauss_markov(c.speed, c.speed_mu, c.speed_sigma, *c.speed_range, dt)
                        + gauss_markov(rad(c.direction_deg), c.direction_mu, rad(c.direction_sigma_deg),
                                       *map(rad, c.direction_range_deg), dt))
        self.sim = tuple(spec["start"]) + tuple(spec["target"]) + (dt, 0.5 * self.steps * dt)  # heading from T / 2

    def args(self):
        """The constant arguments of the drivers, in their order."""
        return (self.nominal, self.fidx, self.uncertainty, self.hat, self.gains, self.alloc, self.patterns,
                self.current, self.sim, self.steps)


def gauss_markov(mean, mu, sigma, lo, hi, dt):
    """Exact discretisation of x_dot = -mu (x - mean) + w (current.rs): (mean, decay, gain, lo, hi)."""
    decay = math.exp(-mu * dt)
    return (mean, decay, sigma * math.sqrt((1.0 - decay * decay) / (2.0 * mu)), lo, hi)


def saturation_patterns(t: np.ndarray, limit: float):
    """The 80 faces of the box (each thruster free, at +L or at -L; base-3 digits of code
    1..80) for the box-constrained least squares of the exact allocator's last resort. On a
    face the free thrusters solve the normal equations restricted to the free set, so its
    candidate is an affine map of tau, u = gain @ tau + offset, factorised once here.
    Returns (gain (P, 4, 3), offset (P, 4), free (P, 4) bool, the same flat (P, 32)) as arrays."""
    gram = t.T @ t
    gains, offsets, frees = [], [], []
    for code in range(1, 81):
        digits = [(code // 3**i) % 3 for i in range(4)]
        free = np.array([d == 0 for d in digits])
        fixed = np.array([0.0 if d == 0 else (limit if d == 1 else -limit) for d in digits])
        d = np.diag(free.astype(float))
        a = d @ gram @ d + np.diag(1.0 - free)  # identity on fixed coordinates keeps it definite
        if np.linalg.matrix_rank(a) < 4:
            continue  # a free set whose columns are dependent: its face is reached from another
        gain = np.linalg.solve(a, d @ t.T)  # x = A^-1 D T^T (tau - T fixed), zero where fixed
        gains.append(gain)
        offsets.append(fixed - gain @ t @ fixed)
        frees.append(free)
    gain, offset, free = np.array(gains), np.array(offsets), np.array(frees)
    # The scalar search's table, one row a face: gain (12, row-major), offset (4), free (4, as
    # 1/0), then its residual T u - tau = (T gain - I) tau + T offset as a 3x3 (9) and 3 (3),
    # so that a face that cannot beat the best so far costs 12 flops and no feasibility test.
    resid = np.einsum("ij,pjk->pik", t, gain) - np.eye(3)
    flat = np.concatenate([gain.reshape(-1, 12), offset, free.astype(float), resid.reshape(-1, 9),
                           offset @ t.T], 1)
    return gain, offset, free, np.ascontiguousarray(flat)


# ---------------------------------------------------------------------------------------------
# Model: the closed loop's equations, written once. They use only arithmetic, abs and the
# primitives sincos, minimum, maximum, select, sqrt, isfinite, allocate, which each backend
# binds (see `bind`): to math/builtins for numba scalars, to numpy for arrays of shape (runs,).
# Python-level `if`s only test constants shared by every run.
# ---------------------------------------------------------------------------------------------
MODEL = []


def model(f):
    MODEL.append(f)
    return f


# lanes/mod.rs: 1.5 * 2^52 rounds a double below 2^51 to the nearest integer in two additions.
ROUNDER = 6_755_399_441_055_744.0
# lanes/mod.rs sin_cos: Cody-Waite reduction by pi/2 and Cephes' minimax polynomials.
DP1 = 2.0 * 7.853981554508209228515625e-1
DP2 = 2.0 * 7.94662735614792836714e-9
DP3 = 2.0 * 3.06161699786838294307e-17
S0, S1, S2, S3, S4, S5 = (1.58962301576546568060e-10, -2.50507477628578072866e-8, 2.75573136213857245213e-6,
                          -1.98412698295895385996e-4, 8.33333333332211858878e-3, -1.66666666666666307295e-1)
C0, C1, C2, C3, C4, C5 = (-1.13585365213876817300e-11, 2.08757008419747316778e-9, -2.75573141792967388112e-7,
                          2.48015872888517045348e-5, -1.38888888888730564116e-3, 4.16666666666665929218e-2)


@model
def round_nearest(x):
    return (x + ROUNDER) - ROUNDER


@model
def sin_cos_poly(x):
    """hauv's sin_cos (lanes/mod.rs), operation for operation: the same bits as the kernel's."""
    q = round_nearest(x * (2.0 / PI))  # FRAC_2_PI
    r = ((x - q * DP1) - q * DP2) - q * DP3
    r2 = r * r
    hs = ((((S0 * r2 + S1) * r2 + S2) * r2 + S3) * r2 + S4) * r2 + S5
    hc = ((((C0 * r2 + C1) * r2 + C2) * r2 + C3) * r2 + C4) * r2 + C5
    s = r + r * r2 * hs
    c = 1.0 - 0.5 * r2 + r2 * r2 * hc
    j = q - 4.0 * round_nearest(q * 0.25 - 0.375)
    odd = (j == 1.0) | (j == 3.0)
    sn = select(odd, c, s)  # noqa: F821 (bound per backend)
    cs = select(odd, s, c)  # noqa: F821
    sn = select(j >= 2.0, -sn, sn)  # noqa: F821
    cs = select((j == 1.0) | (j == 2.0), -cs, cs)  # noqa: F821
    return sn, cs


@model
def clamp(x, lo, hi):
    return minimum(maximum(x, lo), hi)  # noqa: F821


@model
def wrap_angle(a):
    """To [-pi, pi) as kinematics.rs."""
    w = a - TWO_PI * round_nearest(a / TWO_PI)
    w = select(w < PI, w, w - TWO_PI)  # noqa: F821
    return select(w >= -PI, w, w + TWO_PI)  # noqa: F821


@model
def mat_vec(V, x, y, z):
    """The 3x3 matrix in V[0:9] (row-major) times (x, y, z)."""
    return (
        V[0] * x + V[1] * y + V[2] * z,
        V[3] * x + V[4] * y + V[5] * z,
        V[6] * x + V[7] * y + V[8] * z,
    )


@model
def hydro_force(V, u, v, r, ur, vr, wu, wv, wr, qu, qv, qr):
    """C_RB(nu) w + (C_A(nu_r) + D(nu_r)) q with nu = (u, v, r), nu_r = (ur, vr, r)
    (dynamics.rs). The plant takes w = nu, q = nu_r; the SMC w = nu_ref, q = nu_ref_r."""
    m, x_g, y_g, x_udot, y_vdot = V[9], V[10], V[11], V[12], V[13]
    a = m * (x_g * r + v)  # C_RB = [[0, 0, -a], [0, 0, -b], [a, b, 0]]
    b = m * (y_g * r - u)
    ca = y_vdot * vr  # C_A = [[0, 0, ca], [0, 0, cb], [-ca, -cb, 0]]
    cb = -x_udot * ur
    d1 = -V[14] - V[17] * abs(ur)  # D = diag(-x_u - x_uu |u_r|, ...)
    d2 = -V[15] - V[18] * abs(vr)
    d3 = -V[16] - V[19] * abs(r)
    return (
        -a * wr + (d1 * qu + ca * qr),
        -b * wr + (d2 * qv + cb * qr),
        (a * wu + b * wv) + (-ca * qu - cb * qv + d3 * qr),
    )


@model
def plant_derivative(V, x, tau, vcx, vcy):
    """d/dt [x, y, psi, u, v, r]: eta_dot = R nu, M nu_dot = tau - C_RB nu - (C_A + D) nu_r."""
    psi, u, v, r = x[2], x[3], x[4], x[5]
    s, c = sincos(psi)  # noqa: F821
    ur = u - (c * vcx + s * vcy)  # nu_r = nu - R^T [vc, 0]
    vr = v - (-s * vcx + c * vcy)
    fx, fy, fn = hydro_force(V, u, v, r, ur, vr, u, v, r, ur, vr, r)
    ax, ay, an = mat_vec(V, tau[0] - fx, tau[1] - fy, tau[2] - fn)  # V[0:9] = M^-1
    return (c * u - s * v, s * u + c * v, r, ax, ay, an)


@model
def axpy(x, k, h):
    return (x[0] + k[0] * h, x[1] + k[1] * h, x[2] + k[2] * h, x[3] + k[3] * h, x[4] + k[4] * h, x[5] + k[5] * h)


@model
def rk4_step(V, x, tau, vcx, vcy, dt):
    """Fixed-step RK4 with tau and the current held over the step (integrator.rs)."""
    h = 0.5 * dt
    k1 = plant_derivative(V, x, tau, vcx, vcy)
    k2 = plant_derivative(V, axpy(x, k1, h), tau, vcx, vcy)
    k3 = plant_derivative(V, axpy(x, k2, h), tau, vcx, vcy)
    k4 = plant_derivative(V, axpy(x, k3, dt), tau, vcx, vcy)
    w = dt / 6.0
    return (
        x[0] + (k1[0] + (k2[0] + k3[0]) * 2.0 + k4[0]) * w,
        x[1] + (k1[1] + (k2[1] + k3[1]) * 2.0 + k4[1]) * w,
        x[2] + (k1[2] + (k2[2] + k3[2]) * 2.0 + k4[2]) * w,
        x[3] + (k1[3] + (k2[3] + k3[3]) * 2.0 + k4[3]) * w,
        x[4] + (k1[4] + (k2[4] + k3[4]) * 2.0 + k4[4]) * w,
        x[5] + (k1[5] + (k2[5] + k3[5]) * 2.0 + k4[5]) * w,
    )


@model
def smc_force(H, G, target, x, vcx, vcy):
    """control/smc.rs: tau = M^ nu_ref_dot + C_RB^(nu) nu_ref + (C_A^ + D^)(nu_r^) nu_ref_r
    + R^T beta sat(s / phi), with e = eta_d - eta (heading wrapped), e_dot = -R nu,
    nu_ref = R^T Lambda e, nu_ref_dot = R^T Lambda e_dot - S(r) nu_ref, s = e_dot + Lambda e."""
    psi, u, v, r = x[2], x[3], x[4], x[5]
    s, c = sincos(psi)  # noqa: F821
    ex = target[0] - x[0]
    ey = target[1] - x[1]
    en = wrap_angle(target[2] - psi)
    edx = -(c * u - s * v)
    edy = -(s * u + c * v)
    edn = -r
    erx, ery, ern = G[0] * ex, G[1] * ey, G[2] * en  # eta_r_dot = Lambda e
    nrx = c * erx + s * ery  # nu_ref = R^T eta_r_dot
    nry = -s * erx + c * ery
    nrn = ern
    lx, ly, ln = G[0] * edx, G[1] * edy, G[2] * edn  # eta_r_ddot = Lambda e_dot
    ndx = (c * lx + s * ly) + r * nry  # - S(r) nu_ref = (r nu_ref_y, -r nu_ref_x, 0)
    ndy = (-s * lx + c * ly) - r * nrx
    ndn = ln
    ncx = 0.0
    ncy = 0.0
    if G[9] != 0.0:  # current feed-forward: the measured current in the body frame
        ncx = c * vcx + s * vcy
        ncy = -s * vcx + c * vcy
    bx = G[3] * clamp((edx + erx) / G[6], -1.0, 1.0)  # beta sat(s / phi)
    by = G[4] * clamp((edy + ery) / G[7], -1.0, 1.0)
    bn = G[5] * clamp((edn + ern) / G[8], -1.0, 1.0)
    mx, my, mn = mat_vec(H, ndx, ndy, ndn)  # H[0:9] = M^
    fx, fy, fn = hydro_force(H, u, v, r, u - ncx, v - ncy, nrx, nry, nrn, nrx - ncx, nry - ncy, nrn)
    return (mx + fx + (c * bx + s * by), my + fy + (-s * bx + c * by), mn + fn + bn)


@model
def pinv_apply(A, tau):
    """U = T^+ tau (A[12:24])."""
    return (
        A[12] * tau[0] + A[13] * tau[1] + A[14] * tau[2],
        A[15] * tau[0] + A[16] * tau[1] + A[17] * tau[2],
        A[18] * tau[0] + A[19] * tau[1] + A[20] * tau[2],
        A[21] * tau[0] + A[22] * tau[1] + A[23] * tau[2],
    )


@model
def thrust_force(A, u):
    """tau = T U (A[0:12])."""
    return (
        A[0] * u[0] + A[1] * u[1] + A[2] * u[2] + A[3] * u[3],
        A[4] * u[0] + A[5] * u[1] + A[6] * u[2] + A[7] * u[3],
        A[8] * u[0] + A[9] * u[1] + A[10] * u[2] + A[11] * u[3],
    )


@model
def within_box(A, u):
    """allocation/mod.rs within: every thruster in [-L, L] (NaN is outside)."""
    lim = A[32]
    ok = (u[0] >= -lim) & (u[0] <= lim)
    for i in range(1, 4):
        ok = ok & (u[i] >= -lim) & (u[i] <= lim)
    return ok


@model
def on_null_line(A, u):
    """allocation/mod.rs on_null_line: U = u + t n with n the null vector and t the point of
    the feasible interval [t_lo, t_hi] closest to 0, clamped into the box; `ok` says whether
    the interval is non-empty."""
    lim = A[32]
    lo = -INF
    hi = INF
    for i in range(4):
        inv = A[28 + i]  # 1 / n_i, finite for the paper's layout (checked in Problem)
        a = (-lim - u[i]) * inv
        b = (lim - u[i]) * inv
        lo = maximum(lo, minimum(a, b))  # noqa: F821
        hi = minimum(hi, maximum(a, b))  # noqa: F821
    ok = lo <= hi
    t = minimum(maximum(0.0, lo), hi)  # noqa: F821
    v = (
        clamp(u[0] + A[24] * t, -lim, lim),
        clamp(u[1] + A[25] * t, -lim, lim),
        clamp(u[2] + A[26] * t, -lim, lim),
        clamp(u[3] + A[27] * t, -lim, lim),
    )
    return v, ok


@model
def allocate_clip(A, P, tau):
    """allocation/mod.rs Clip: T^+ tau, each thruster clamped to its box."""
    lim = A[32]
    u = pinv_apply(A, tau)
    return (clamp(u[0], -lim, lim), clamp(u[1], -lim, lim), clamp(u[2], -lim, lim), clamp(u[3], -lim, lim))


@model
def closed_loop_step(V, H, G, A, P, target, x, vcx, vcy, dt):
    """One step (simulation.rs): SMC force, allocation, delivered force, RK4."""
    tau = smc_force(H, G, target, x, vcx, vcy)
    thrust = allocate(A, P, tau)  # noqa: F821 (clip or exact, scalar or vectorised, per backend)
    return tau, thrust, rk4_step(V, x, thrust_force(A, thrust), vcx, vcy, dt)


@model
def current_velocity(speed, direction):
    s, c = sincos(direction)  # noqa: F821
    return speed * c, speed * s


@model
def gm_next(x, C, o, n):
    """One exact Gauss-Markov step of the process at C[o:o + 5], clamped (current.rs); a
    constant process (gain 0) is not clamped and uses no draw, as in hauv."""
    mean, decay, gain = C[o], C[o + 1], C[o + 2]
    if gain == 0.0:
        return mean + decay * (x - mean)
    return clamp(mean + decay * (x - mean) + gain * n, C[o + 3], C[o + 4])


@model
def is_bounded(x):
    """simulation.rs bounded (`&`, not `and`, so that it also works on arrays)."""
    finite = isfinite(x[0]) & isfinite(x[1]) & isfinite(x[2]) & isfinite(x[3]) & isfinite(x[4]) & isfinite(x[5])  # noqa: F821
    pos = (abs(x[0]) <= MAX_POSITION_M) & (abs(x[1]) <= MAX_POSITION_M)
    return finite & pos & (abs(x[3]) <= MAX_SPEED) & (abs(x[4]) <= MAX_SPEED) & (abs(x[5]) <= MAX_SPEED)


# Streaming metrics (metrics.rs), as a tuple carried through the loop:
# (max_pos, sum_pos2, last_pos, max_heading, max_thrust, effort, saturated_steps, chattering).


@model
def metrics_sample(acc, t, x, target, S):
    """A state sample at time t (the initial state and the state after every step)."""
    dx = x[0] - target[0]
    dy = x[1] - target[1]
    d = sqrt(dx * dx + dy * dy)  # noqa: F821 (metrics.rs: not hypot)
    heading = acc[3]
    if t >= S[7] - 1e-9 * S[6]:  # from T / 2 on, with metrics.rs's rounding tolerance
        heading = maximum(heading, abs(wrap_angle(target[2] - x[2])))  # noqa: F821
    return (maximum(acc[0], d), acc[1] + d * d, d, heading, acc[4], acc[5], acc[6], acc[7])  # noqa: F821


@model
def metrics_step(acc, first, tau, prev_tau, u, A, dt):
    """One step's commanded force and thrust (delivered = commanded: no lag, no failure)."""
    peak = maximum(maximum(abs(u[0]), abs(u[1])), maximum(abs(u[2]), abs(u[3])))  # noqa: F821
    lo, hi = A[33], A[34]
    at_limit = (u[0] >= hi) | (u[0] <= lo)
    for i in range(1, 4):
        at_limit = at_limit | (u[i] >= hi) | (u[i] <= lo)
    saturated = acc[6] + select(at_limit, 1.0, 0.0)  # noqa: F821
    effort = acc[5] + (u[0] * u[0] + u[1] * u[1] + u[2] * u[2] + u[3] * u[3]) * dt
    chattering = acc[7]
    if not first:
        chattering = chattering + (abs(tau[0] - prev_tau[0]) + abs(tau[1] - prev_tau[1]) + abs(tau[2] - prev_tau[2]))
    return (acc[0], acc[1], acc[2], acc[3], maximum(acc[4], peak), effort, saturated, chattering)  # noqa: F821


@model
def metrics_finish(acc, samples, steps):
    """In hauv.METRIC_NAMES order."""
    return (
        acc[0],
        sqrt(acc[1] / samples),  # noqa: F821
        acc[2],
        acc[3] * (180.0 / PI),
        acc[4],
        acc[5],
        acc[6] / steps,
        acc[7],
    )


# --- numba backend only (scalars) ------------------------------------------------------------


def select_scalar(cond, a, b):
    return a if cond else b


def sincos_libm(x):
    return math.sin(x), math.cos(x)


def allocate_exact_scalar(A, P, tau):
    """allocation/mod.rs Exact: T^+ tau when it is within the box; else the shift along the
    null line when that is feasible; else the last resort (see the module doc)."""
    u = pinv_apply(A, tau)
    if within_box(A, u):
        return u
    v, ok = on_null_line(A, u)
    if ok:
        return v
    v, _ = on_null_line(A, pinv_apply(A, thrust_force(A, closest_scalar(A, P, tau))))
    return v


def closest_scalar(A, P, tau):
    """The least |T U - tau| over the box: the in-box face candidate of least residual
    (strictly less, so the first of equals wins)."""
    F = P[3]
    lim = A[32]
    tol = lim * (1.0 + 1e-12)
    best = -1
    best_r = INF
    for p in range(F.shape[0]):
        rx = F[p, 20] * tau[0] + F[p, 21] * tau[1] + F[p, 22] * tau[2] + F[p, 29]
        ry = F[p, 23] * tau[0] + F[p, 24] * tau[1] + F[p, 25] * tau[2] + F[p, 30]
        rn = F[p, 26] * tau[0] + F[p, 27] * tau[1] + F[p, 28] * tau[2] + F[p, 31]
        r = rx * rx + ry * ry + rn * rn
        if not r < best_r:
            continue
        inside = True
        for i in range(4):
            u = F[p, 3 * i] * tau[0] + F[p, 3 * i + 1] * tau[1] + F[p, 3 * i + 2] * tau[2] + F[p, 12 + i]
            if F[p, 16 + i] != 0.0 and abs(u) > tol:
                inside = False
        if inside:
            best_r = r
            best = p
    if best < 0:
        return (0.0, 0.0, 0.0, 0.0)
    u0 = F[best, 0] * tau[0] + F[best, 1] * tau[1] + F[best, 2] * tau[2] + F[best, 12]
    u1 = F[best, 3] * tau[0] + F[best, 4] * tau[1] + F[best, 5] * tau[2] + F[best, 13]
    u2 = F[best, 6] * tau[0] + F[best, 7] * tau[1] + F[best, 8] * tau[2] + F[best, 14]
    u3 = F[best, 9] * tau[0] + F[best, 10] * tau[1] + F[best, 11] * tau[2] + F[best, 15]
    return (clamp(u0, -lim, lim), clamp(u1, -lim, lim), clamp(u2, -lim, lim), clamp(u3, -lim, lim))


def plant_of(N, fidx, u):
    """The run's true plant V (20) from 13 uniform draws (simulation.rs draw_factors: the
    factors are 1 + u (2 r - 1), r uniform on [0, 1)), and whether its M is positive definite
    (dynamics.rs Vehicle::new: the least eigenvalue of (M + M^T) / 2 > 0; for a symmetric
    3x3 matrix, its leading minors > 0)."""
    p = [N[i] for i in range(15)]
    for j in range(13):
        p[fidx[j]] = p[fidx[j]] * (1.0 + u * (2.0 * np.random.random() - 1.0))
    m, izz, x_g, y_g, x_udot, y_vdot, y_rdot, n_vdot, n_rdot = p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], p[8]
    a00, a01, a02 = m - x_udot, 0.0, -m * y_g
    a10, a11, a12 = 0.0, m - y_vdot, m * x_g - y_rdot
    a20, a21, a22 = -m * y_g, m * x_g - n_vdot, izz - n_rdot
    s12 = 0.5 * (a12 + a21)
    ok = (a00 > 0.0) & (a00 * a11 > 0.0) & (a00 * (a11 * a22 - s12 * s12) - a02 * a02 * a11 > 0.0)
    c00, c01, c02 = a11 * a22 - a12 * a21, a02 * a21 - a01 * a22, a01 * a12 - a02 * a11
    c10, c11, c12 = a12 * a20 - a10 * a22, a00 * a22 - a02 * a20, a02 * a10 - a00 * a12
    c20, c21, c22 = a10 * a21 - a11 * a20, a01 * a20 - a00 * a21, a00 * a11 - a01 * a10
    inv = 1.0 / (a00 * c00 + a01 * c10 + a02 * c20)
    V = (c00 * inv, c01 * inv, c02 * inv, c10 * inv, c11 * inv, c12 * inv, c20 * inv, c21 * inv, c22 * inv,
         m, x_g, y_g, x_udot, y_vdot, p[9], p[10], p[11], p[12], p[13], p[14])
    return V, ok


def run_one(seed, N, fidx, u, H, G, A, P, C, S, steps):
    """One run (simulation.rs run_with), its random numbers drawn here: returns (metrics (8),
    final state (6), diverged)."""
    np.random.seed(seed)
    V, ok = plant_of(N, fidx, u)
    nan = math.nan
    target = (S[3], S[4], S[5])
    if not ok:
        return (nan, nan, nan, nan, nan, nan, nan, nan), (S[3], S[4], S[5], 0.0, 0.0, 0.0), True
    dt = S[6]
    x = (S[0], S[1], S[2], 0.0, 0.0, 0.0)
    speed, direction = C[0], C[5]  # each process starts at its mean
    acc = metrics_sample((0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0, x, target, S)
    prev_tau = (0.0, 0.0, 0.0)
    for k in range(steps):
        vcx, vcy = current_velocity(speed, direction)
        tau, thrust, nxt = closed_loop_step(V, H, G, A, P, target, x, vcx, vcy, dt)
        acc = metrics_step(acc, k == 0, tau, prev_tau, thrust, A, dt)
        if not is_bounded(nxt):
            return (nan, nan, nan, nan, nan, nan, nan, nan), nxt, True
        acc = metrics_sample(acc, (k + 1) * dt, nxt, target, S)
        x = nxt
        prev_tau = tau
        # current.rs advance: speed, then direction, each drawing only if it is random.
        speed = gm_next(speed, C, 0, np.random.standard_normal() if C[2] != 0.0 else 0.0)
        direction = gm_next(direction, C, 5, np.random.standard_normal() if C[7] != 0.0 else 0.0)
    return metrics_finish(acc, steps + 1, steps), x, False


def run_all(N, fidx, u, H, G, A, P, C, S, steps, out_metrics, out_state, out_diverged):
    """Every run into the output arrays (run i seeded SEED + i). `prange` is range in the
    serial build and numba.prange in the parallel one (runs are independent)."""
    for i in prange(out_metrics.shape[0]):  # noqa: F821
        m, x, div = run_one(SEED + i, N, fidx, u, H, G, A, P, C, S, steps)
        for j in range(8):
            out_metrics[i, j] = m[j]
        for j in range(6):
            out_state[i, j] = x[j]
        out_diverged[i] = div


def run_lockstep(N, fidx, u, H, G, A, P, C, S, steps, out_metrics, out_state, out_diverged):
    """run_all, four runs at a time stepped side by side: each step advances all four lanes
    (state, metrics and current in arrays of 4) before the next step starts, as hauv's kernel
    steps its SIMD lanes. numpy's generator is one stream per thread, so each lane's numbers
    (the same as run_one draws for that run) are drawn at the start of its group."""
    runs = out_metrics.shape[0]
    nan = math.nan
    dt = S[6]
    target = (S[3], S[4], S[5])
    for g in range((runs + LANES - 1) // LANES):
        lanes = min(LANES, runs - g * LANES)
        noise = np.zeros((LANES, steps, 2))
        plants = np.empty((LANES, 20))
        xs = np.empty((LANES, 6))
        accs = np.empty((LANES, 8))
        prevs = np.zeros((LANES, 3))
        cur = np.empty((LANES, 2))
        alive = np.zeros(LANES, dtype=np.bool_)
        for lane in range(lanes):
            np.random.seed(SEED + g * LANES + lane)
            V, ok = plant_of(N, fidx, u)
            for j in range(20):
                plants[lane, j] = V[j]
            for k in range(steps):
                noise[lane, k, 0] = np.random.standard_normal() if C[2] != 0.0 else 0.0
                noise[lane, k, 1] = np.random.standard_normal() if C[7] != 0.0 else 0.0
            alive[lane] = ok
            x0 = (S[0], S[1], S[2], 0.0, 0.0, 0.0)
            for j in range(6):
                xs[lane, j] = x0[j]
            acc = metrics_sample((0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0, x0, target, S)
            for j in range(8):
                accs[lane, j] = acc[j]
            cur[lane, 0], cur[lane, 1] = C[0], C[5]
            if not ok:  # diverged at step 0, frozen at the target (simulation.rs)
                accs[lane, :] = nan
                for j in range(3):
                    xs[lane, j] = target[j]
                    xs[lane, 3 + j] = 0.0
        for k in range(steps):
            for lane in range(lanes):
                if not alive[lane]:
                    continue
                V = (plants[lane, 0], plants[lane, 1], plants[lane, 2], plants[lane, 3], plants[lane, 4],
                     plants[lane, 5], plants[lane, 6], plants[lane, 7], plants[lane, 8], plants[lane, 9],
                     plants[lane, 10], plants[lane, 11], plants[lane, 12], plants[lane, 13], plants[lane, 14],
                     plants[lane, 15], plants[lane, 16], plants[lane, 17], plants[lane, 18], plants[lane, 19])
                x = (xs[lane, 0], xs[lane, 1], xs[lane, 2], xs[lane, 3], xs[lane, 4], xs[lane, 5])
                acc = (accs[lane, 0], accs[lane, 1], accs[lane, 2], accs[lane, 3], accs[lane, 4], accs[lane, 5],
                       accs[lane, 6], accs[lane, 7])
                vcx, vcy = current_velocity(cur[lane, 0], cur[lane, 1])
                tau, thrust, nxt = closed_loop_step(V, H, G, A, P, target, x, vcx, vcy, dt)
                acc = metrics_step(acc, k == 0, tau, (prevs[lane, 0], prevs[lane, 1], prevs[lane, 2]), thrust, A, dt)
                for j in range(6):
                    xs[lane, j] = nxt[j]
                if not is_bounded(nxt):
                    alive[lane] = False
                    accs[lane, :] = nan
                    continue
                acc = metrics_sample(acc, (k + 1) * dt, nxt, target, S)
                for j in range(8):
                    accs[lane, j] = acc[j]
                for j in range(3):
                    prevs[lane, j] = tau[j]
                cur[lane, 0] = gm_next(cur[lane, 0], C, 0, noise[lane, k, 0])
                cur[lane, 1] = gm_next(cur[lane, 1], C, 5, noise[lane, k, 1])
        for lane in range(lanes):
            i = g * LANES + lane
            acc = (accs[lane, 0], accs[lane, 1], accs[lane, 2], accs[lane, 3], accs[lane, 4], accs[lane, 5],
                   accs[lane, 6], accs[lane, 7])
            m = metrics_finish(acc, steps + 1, steps)
            for j in range(8):
                out_metrics[i, j] = m[j]
            for j in range(6):
                out_state[i, j] = xs[lane, j]
            out_diverged[i] = not alive[lane]


# --- numpy backend only (arrays of shape (runs,)) --------------------------------------------


def allocate_exact_vector(A, P, tau):
    """allocate_exact_scalar for all runs: the runs that neither T^+ tau nor the null line
    serve (few) go through the face enumeration together, (runs, faces, 4) at once."""
    u = pinv_apply(A, tau)
    v, ok = on_null_line(A, u)  # = u where u is within the box (t = 0, clamp idle)
    if ok.all():
        return v
    bad = np.flatnonzero(~ok)
    best = closest_vector(A, P, np.stack([tau[0][bad], tau[1][bad], tau[2][bad]], 1))
    w, _ = on_null_line(A, pinv_apply(A, thrust_force(A, tuple(best.T))))
    out = tuple(vi.copy() for vi in v)
    for i in range(4):
        out[i][bad] = w[i]
    return out


def closest_vector(A, P, tau):
    """closest_scalar for tau of shape (n, 3); np.argmin keeps the first of equal minima."""
    gain, offset, free, _ = P
    lim = A[32]
    t = np.array(A[0:12]).reshape(3, 4)
    u = np.einsum("pij,nj->npi", gain, tau) + offset  # (n, faces, 4)
    inside = np.all((np.abs(u) <= lim * (1.0 + 1e-12)) | ~free, axis=2)
    r = np.where(inside, ((u @ t.T - tau[:, None, :]) ** 2).sum(-1), INF)
    best = u[np.arange(len(tau)), np.argmin(r, axis=1)]
    best[~inside.any(axis=1)] = 0.0
    return np.clip(best, -lim, lim)


def run_vectorised(V, noise, H, G, A, P, C, S, steps):
    """All runs at once. V: (20, runs) plant table; noise: (steps, 2, runs). Returns
    (metrics (runs, 8), final state (runs, 6), diverged (runs,))."""
    runs = V.shape[1]
    dt = S[6]
    z = np.zeros(runs)
    target = (S[3], S[4], S[5])
    x = (z + S[0], z + S[1], z + S[2], z, z, z)
    speed, direction = z + C[0], z + C[5]
    acc = metrics_sample((z, z, z, z, z, z, z, z), 0.0, x, target, S)
    prev_tau = (z, z, z)
    diverged = np.zeros(runs, dtype=bool)
    with np.errstate(invalid="ignore", over="ignore"):  # a diverged run may go on as NaN
        for k in range(steps):
            vcx, vcy = current_velocity(speed, direction)
            tau, thrust, nxt = closed_loop_step(V, H, G, A, P, target, x, vcx, vcy, dt)
            acc = metrics_step(acc, k == 0, tau, prev_tau, thrust, A, dt)
            diverged |= ~is_bounded(nxt)
            acc = metrics_sample(acc, (k + 1) * dt, nxt, target, S)
            x = nxt
            prev_tau = tau
            speed = gm_next(speed, C, 0, noise[k, 0])
            direction = gm_next(direction, C, 5, noise[k, 1])
    metrics = np.stack(metrics_finish(acc, steps + 1, steps), 1)
    metrics[diverged] = np.nan
    return metrics, np.stack(x, 1), diverged


# --- backends --------------------------------------------------------------------------------

SCALAR_PRIMITIVES = dict(minimum=min, maximum=max, sqrt=math.sqrt, isfinite=math.isfinite, select=select_scalar)
VECTOR_PRIMITIVES = dict(minimum=np.minimum, maximum=np.maximum, sqrt=np.sqrt, isfinite=np.isfinite, select=np.where)
SCALAR_ONLY = [closest_scalar, allocate_exact_scalar, plant_of, run_one, run_all, run_lockstep]
VECTOR_ONLY = [closest_vector, allocate_exact_vector, run_vectorised]


def sincos_vector_libm(x):
    return np.sin(x), np.cos(x)


DRIVERS = ("run_one", "run_all", "run_lockstep")


def bind(primitives: dict, extra: list, jit=None, jit_driver=None) -> types.SimpleNamespace:
    """Copies of the model functions (and `extra`) whose global names resolve to `primitives`
    and to each other's copies, optionally compiled: the drivers by `jit_driver`, the rest by
    `jit`. This is how one source serves several backends: a function looks its callees up
    in its __globals__ at call (or, for numba, compile) time, so giving the copies their own
    namespace rebinds sincos, allocate..."""
    ns = dict(globals())
    funcs = {f.__name__: f for f in MODEL + extra}
    funcs.update({k: v for k, v in primitives.items() if isinstance(v, types.FunctionType)})
    ns.update({k: v for k, v in primitives.items() if k not in funcs})
    out = {}
    for name, f in funcs.items():
        g = types.FunctionType(f.__code__, ns, name, f.__defaults__)
        j = jit_driver if name in DRIVERS else jit
        out[name] = ns[name] = j(g) if j else g
    return types.SimpleNamespace(**out)


def numba_backend(allocation: str, sincos: str) -> types.SimpleNamespace:
    """The jitted namespace for one allocation and one sin/cos, with its three drivers."""
    prims = {**SCALAR_PRIMITIVES, "prange": range,
             "allocate": allocate_clip if allocation == "clip" else allocate_exact_scalar,
             "sincos": sincos_libm if sincos == "libm" else sin_cos_poly}
    # inline="always": numba inlines every model function into the drivers in its own IR. Left
    # to LLVM, calls that pass the 35-float allocation tuple and friends by value stay calls,
    # and the loop runs about 1.4x slower (tried: 276 -> 196 ns per step with libm, exact).
    ns = bind(prims, SCALAR_ONLY, jit=numba.njit(inline="always", error_model="numpy", fastmath=False),
              jit_driver=numba.njit(error_model="numpy", fastmath=False))
    # The parallel driver: the same run_all source, in the jitted namespace, with prange.
    g = {**ns.run_one.py_func.__globals__, "prange": numba.prange}
    ns.run_prange = numba.njit(error_model="numpy", fastmath=False, parallel=True)(
        types.FunctionType(run_all.__code__, g, "run_prange"))
    return ns


def vector_backend(allocation: str) -> types.SimpleNamespace:
    return bind({**VECTOR_PRIMITIVES, "sincos": sincos_vector_libm,
                 "allocate": allocate_clip if allocation == "clip" else allocate_exact_vector}, VECTOR_ONLY)


# ---------------------------------------------------------------------------------------------
# Contenders. Each takes (problem, runs) and returns (metrics (runs, 8), final state or None).
# ---------------------------------------------------------------------------------------------


def hauv_contender(threads: int):
    def run(problem: Problem, runs: int):
        res = hauv.monte_carlo(problem.scenario, runs=runs, controller=hauv.SlidingMode(),
                               allocation=problem.allocation, threads=threads, progress=False)
        return np.stack([res.metrics[n] for n in hauv.METRIC_NAMES], 1), None

    return run


def numba_contender(driver):
    def run(problem: Problem, runs: int):
        metrics, states, div = np.empty((runs, 8)), np.empty((runs, 6)), np.empty(runs, dtype=np.bool_)
        driver(*problem.args(), metrics, states, div)
        return metrics, states

    return run


def vector_draws(problem: Problem, runs: int):
    """The numba contenders' numbers, drawn by numpy's legacy generator in the same order:
    uncertainty factors (runs, 13) and the current's standard normals (steps, 2, runs)."""
    factors = np.empty((runs, 13))
    noise = np.zeros((runs, problem.steps, 2))
    random = [problem.current[2] != 0.0, problem.current[7] != 0.0]
    assert all(random) or not any(random), "the vectorised draws assume both processes random or neither"
    for i in range(runs):
        rs = np.random.RandomState(SEED + i)
        factors[i] = 1.0 + problem.uncertainty * (2.0 * rs.random_sample(13) - 1.0)
        if all(random):
            noise[i] = rs.standard_normal((problem.steps, 2))
    return factors, np.ascontiguousarray(noise.transpose(1, 2, 0))


def plant_table(problem: Problem, factors: np.ndarray) -> np.ndarray:
    """(20, runs) plant vehicles V: nominal parameters scaled by each run's 13 factors, M^-1
    first; NaN for a draw whose M is not positive definite (it diverges at once)."""
    p = {n: np.full(len(factors), v) for n, v in zip(hauv.PARAM_NAMES, problem.nominal)}
    for j, name in enumerate(hauv.FACTOR_NAMES):
        p[name] = p[name] * factors[:, j]
    mass = mass_matrices(p)
    ok = np.linalg.eigvalsh(0.5 * (mass + mass.transpose(0, 2, 1)))[:, 0] > 0.0
    table = np.concatenate([np.linalg.inv(mass).reshape(-1, 9), np.stack([p[n] for n in COEFS], 1)], 1)
    table[~ok] = np.nan
    return np.ascontiguousarray(table.T)


def vector_contender(ns):
    def run(problem: Problem, runs: int):
        factors, noise = vector_draws(problem, runs)
        metrics, states, _ = ns.run_vectorised(plant_table(problem, factors), noise, *problem.args()[3:])
        return metrics, states

    return run


def contenders(allocation: str, sincos: list[str], with_numpy: bool):
    """(name, function) in table order, and the numba namespaces by sin/cos."""
    out = [("hauv threads=1", hauv_contender(1)), ("hauv threads=2", hauv_contender(2))]
    spaces = {}
    if numba is not None:
        for sc in sincos:
            ns = spaces[sc] = numba_backend(allocation, sc)
            out += [(f"numba serial {sc}", numba_contender(ns.run_all)),
                    (f"numba lockstep4 {sc}", numba_contender(ns.run_lockstep)),
                    (f"numba prange {sc}", numba_contender(ns.run_prange))]
    if with_numpy:
        out.append(("numpy vectorised", vector_contender(vector_backend(allocation))))
    return out, spaces


# ---------------------------------------------------------------------------------------------
# Checks, then timing, then memory.
# ---------------------------------------------------------------------------------------------


def rel_err(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-300)))


def check_allocators(problem: Problem, spaces: dict, n: int = 4000) -> bool:
    """Each transcribed allocator against hauv.allocate on random forces: a third within
    T^+'s reach, the rest scaled up to saturate (the null-line shift and the last resort)."""
    rng = np.random.default_rng(7)
    tau = rng.standard_normal((n, 3)) * np.array([60.0, 60.0, 25.0]) * rng.choice([0.5, 2.0, 6.0], (n, 1))
    want = np.array([hauv.allocate(t, problem.scenario.thrusters, problem.allocation) for t in tau])
    lim = problem.alloc[32]
    ok = True
    for ns in list(spaces.values())[:1]:  # the allocator does not depend on sin/cos
        fn = ns.allocate_clip if problem.allocation == "clip" else ns.allocate_exact_scalar
        got = np.array([fn(problem.alloc, problem.patterns, tuple(t)) for t in tau])
        err = float(np.max(np.abs(got - want))) / lim
        ok &= err <= CHECK_RTOL
        print(f"  numba {problem.allocation:<5} allocator vs hauv.allocate on {n} forces: max |dU| / limit "
              f"{err:.1e}   {'ok' if err <= CHECK_RTOL else 'FAILED'}")
    vec = vector_backend(problem.allocation)
    fn = vec.allocate_clip if problem.allocation == "clip" else vec.allocate_exact_vector
    got = np.stack(fn(problem.alloc, problem.patterns, tuple(tau.T)), 1)
    err = float(np.max(np.abs(got - want))) / lim
    ok &= err <= CHECK_RTOL
    print(f"  numpy {problem.allocation:<5} allocator vs hauv.allocate on {n} forces: max |dU| / limit "
          f"{err:.1e}   {'ok' if err <= CHECK_RTOL else 'FAILED'}")
    u = np.stack(pinv_apply(problem.alloc, tuple(tau.T)), 1)
    inside = np.all(np.abs(u) <= lim, 1)
    print(f"  (of those forces, T^+ tau within the box: {inside.mean():.0%})")
    return ok


def check_loop(allocation: str, steps: int, contenders_list) -> bool:
    """Uncertainty 0 and a constant current leave nothing random: every contender must give
    hauv.simulate's metrics and final state (5 identical runs each: a lockstep group of 4 and
    a group of 1)."""
    sc = hauv.Scenario.paper_simulation().replace(uncertainty=0.0, current=hauv.Current.constant(),
                                                  duration=steps * 0.01, dt=0.01)
    problem = Problem(sc, hauv.SlidingMode(), allocation)
    ref = hauv.simulate(sc, hauv.SlidingMode(), allocation, seed=0)
    ref_m = np.array([ref.metrics[n] for n in hauv.METRIC_NAMES])
    print(f"  closed loop: uncertainty 0, constant current, {steps} steps, against hauv.simulate "
          f"(max_position_error_m = {ref_m[0]:.12g}, saturated_fraction = {ref_m[6]:.4g})")
    ok = True
    for name, fn in contenders_list:
        metrics, states = fn(problem, 5)
        errs = [rel_err(metrics[:, 0], ref_m[0]), rel_err(metrics, np.broadcast_to(ref_m, metrics.shape))]
        if states is not None:
            errs.append(rel_err(states, np.broadcast_to(ref.state[-1], states.shape)))
        good = all(e <= CHECK_RTOL for e in errs) and np.isfinite(metrics).all()
        ok &= good
        state_txt = f"{errs[2]:.1e}" if states is not None else "  (n/a)"
        print(f"    {name:<22} max_position_error rel err {errs[0]:.1e}, all 8 metrics {errs[1]:.1e}, "
              f"final state {state_txt}   {'ok' if good else 'FAILED'}")
    return ok


def last_resort_share(problem: Problem, seeds: int = 8) -> tuple[float, float]:
    """Of the steps of a few hauv runs of this problem: the share whose T^+ tau leaves the box,
    and the share that neither T^+ tau nor the null line serves (exact's last resort)."""
    sc = problem.scenario
    vec = vector_backend("exact")
    out, last = 0, 0
    total = 0
    for s in range(seeds):
        run = hauv.simulate(sc, hauv.SlidingMode(), problem.allocation, seed=s)
        tau = tuple(run.tau.T)
        u = pinv_apply(problem.alloc, tau)
        _, ok = vec.on_null_line(problem.alloc, u)
        inside = within_box_np(problem.alloc, u)
        out += int((~inside).sum())
        last += int((~ok).sum())
        total += len(run.tau)
    return out / total, last / total


def within_box_np(A, u):
    lim = A[32]
    return np.all(np.abs(np.stack(u, 1)) <= lim, 1)


def timed(fn, problem, runs):
    t0 = time.perf_counter()
    metrics, _ = fn(problem, runs)
    return time.perf_counter() - t0, metrics


def benchmark(allocation: str, runs: int, steps: int, repeat: int, entries) -> dict:
    sc = hauv.Scenario.paper_simulation().replace(duration=steps * 0.01, dt=0.01)
    assert sc.steps == steps
    problem = Problem(sc, hauv.SlidingMode(), allocation)
    warm = Problem(sc.replace(duration=0.05), hauv.SlidingMode(), allocation)
    for _, fn in entries:  # compiled by the check already; also the first call's page faults
        fn(warm, 8)
    best = {name: math.inf for name, _ in entries}
    results = {}
    # Interleaved: repetition r times every contender before repetition r + 1 starts, so a
    # slow spell of the shared machine hits all of them; the best of the repetitions counts.
    for rep in range(repeat):
        for name, fn in entries:
            wall, metrics = timed(fn, problem, runs)
            best[name] = min(best[name], wall)
            results[name] = metrics
        print(f"  repetition {rep + 1}/{repeat}: " + ", ".join(f"{k} {v:.2f} s" for k, v in best.items()), flush=True)

    rate = {name: runs * steps / best[name] for name in best}
    print()
    print(f"vehicle-steps per second, best of {repeat}: paper_simulation, {runs} runs x {steps} steps, dt 0.01 s, "
          f"u = {sc.uncertainty}, Gauss-Markov current, SlidingMode, {allocation} allocation")
    print(f"  {'contender':<22} {'best wall s':>12} {'vehicle-steps/s':>16} {'median max pos err mm':>22} {'failures':>9}")
    rows = []
    for name, _ in entries:
        metrics = results[name]
        med = float(np.nanmedian(metrics[:, 0]) * 1e3)
        fails = int(np.isnan(metrics[:, 0]).sum())
        rows.append({"contender": name, "best_wall_s": best[name], "vehicle_steps_per_s": rate[name],
                     "median_max_position_error_mm": med, "failures": fails})
        print(f"  {name:<22} {best[name]:>12.3f} {rate[name]:>16,.0f} {med:>22.3f} {fails:>9}")
    print("  (the reference contenders share numpy's Mersenne Twister draws, made inside each timed call; hauv")
    print("   draws from its own streams, so its median differs by sampling only)")
    refs = [n for n in results if not n.startswith("hauv")]
    agree = max((rel_err(results[n], results[refs[0]]) for n in refs), default=0.0)
    if refs:
        print(f"  reference contenders on identical draws agree to {agree:.1e} (max relative difference of metrics)")
    if allocation == "exact":
        out, last = last_resort_share(problem)
        print(f"  steps whose T^+ tau leaves the box: {out:.2%}; served by neither T^+ tau nor the null line "
              f"(exact's last resort, not transcribed: see the module doc): {last:.3%} (8 hauv runs)")

    print()
    print("ratios (> 1: hauv is faster):")
    ratios = {}

    def ratio(a, b, label):
        if a in rate and b in rate:
            ratios[label] = rate[a] / rate[b]
            print(f"  {label:<52} {rate[a] / rate[b]:8.2f}")

    for name in rate:
        if name.startswith("numba serial") or name.startswith("numba lockstep"):
            ratio("hauv threads=1", name, f"hauv (1 thread) / {name} (per thread)")
    for name in rate:
        if name.startswith("numba prange"):
            ratio("hauv threads=2", name, f"hauv (2 threads) / {name} (2 threads)")
    ratio("hauv threads=1", "numpy vectorised", "hauv (1 thread) / numpy vectorised")
    ratio("hauv threads=2", "hauv threads=1", "hauv scaling, 2 threads / 1 thread")
    for sc_name in ("libm", "poly"):
        ratio(f"numba prange {sc_name}", f"numba serial {sc_name}", f"(numba scaling {sc_name}, prange / serial)")
    return {"allocation": allocation, "runs": runs, "steps": steps, "repeat": repeat, "rows": rows,
            "ratios": ratios, "reference_agreement": agree}


def peak_memory(runs: int, steps: int) -> list:
    """Peak RSS of a child python running the Monte Carlo (`_machine.in_child`: this process
    holds hundreds of MB after numba and the benchmark arrays, which a child's own reading
    would report). A child that only imports hauv runs first, as the floor."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # this folder: its shared helper
    from _machine import in_child

    base = "import numpy, hauv"
    mc = (base + f"; sc = hauv.Scenario.paper_simulation().replace(duration={steps} * 0.01)"
          f"; assert sc.steps == {steps}"
          f"; hauv.monte_carlo(sc, runs={runs}, controller=hauv.SlidingMode(), allocation='exact', progress=False)")
    print()
    print("peak memory (child process's resource.getrusage(RUSAGE_CHILDREN).ru_maxrss, via a small launcher):")
    out = []
    for label, code in (("import numpy, hauv only", base), (f"monte_carlo {runs} runs x {steps} steps, all threads", mc)):
        seconds, peak_mb, _ = in_child(code)
        out.append({"what": label, "peak_mb": peak_mb, "seconds": seconds})
        print(f"  {label:<50} {peak_mb:8.1f} MB   ({seconds:.1f} s)")
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--allocation", choices=("clip", "exact", "both"), default="both")
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--sincos", choices=("libm", "poly", "both"), default="both",
                    help="numba's sin and cos: libm's, hauv's polynomial (lanes/mod.rs), or each in turn")
    ap.add_argument("--no-numpy", action="store_true", help="skip the (slow) numpy-vectorised contender")
    ap.add_argument("--quick", action="store_true", help="small sizes for a smoke test")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--json", metavar="OUT", help="also write every figure to OUT as JSON")
    ap.add_argument("--markdown", metavar="OUT",
                    help="also write the tables to OUT as Markdown (the documentation's performance page "
                         "includes docs/performance/montecarlo.md, written so)")
    a = ap.parse_args()
    mem_runs, mem_steps = 10_000, 6_000
    if a.quick:
        a.runs, a.steps, a.repeat = 40, 300, 1
        mem_runs, mem_steps = 200, 600
    allocations = ["clip", "exact"] if a.allocation == "both" else [a.allocation]
    sincos = ["libm", "poly"] if a.sincos == "both" else [a.sincos]

    so = hauv._hauv.__file__
    st = os.stat(so)
    header = (f"hauv {hauv.__version__} ({so}, built {time.strftime('%Y-%m-%d %H:%M:%S', time.localtime(st.st_mtime))}, "
              f"{st.st_size} bytes); numpy {np.__version__}; "
              + (f"numba {numba.__version__} (2 of {numba.config.NUMBA_NUM_THREADS} threads)" if numba
                 else "numba not importable: numba contenders skipped")
              + f"; {os.cpu_count()} CPUs")
    print(header)
    if numba is not None:
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))  # prange against hauv threads=2

    report = {"header": header, "command": " ".join(sys.argv), "tables": []}
    for allocation in allocations:
        print()
        print(f"=== allocation {allocation} ===")
        t0 = time.perf_counter()
        entries, spaces = contenders(allocation, sincos, not a.no_numpy)
        probe = Problem(hauv.Scenario.paper_simulation(), hauv.SlidingMode(), allocation)
        ok = check_allocators(probe, spaces)
        ok &= check_loop(allocation, 300, entries)
        print(f"  (checks, numba compilation included: {time.perf_counter() - t0:.0f} s)")
        if not ok:
            print("correctness check FAILED: not timing implementations that disagree with hauv")
            return 1
        print()
        report["tables"].append(benchmark(allocation, a.runs, a.steps, a.repeat, entries))
    if not a.skip_memory:
        report["memory"] = peak_memory(mem_runs, mem_steps)
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=2)
    if a.markdown:
        with open(a.markdown, "w") as f:
            f.write(markdown(report, _machine()))
    return 0


def _machine() -> str:
    """The CPU this ran on and the widest lane type it has (the figures depend on both)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # this folder: its shared helper
    from _machine import describe

    return describe()


def markdown(report: dict, machine: str) -> str:
    """The report's tables as Markdown: vehicle-steps per second per contender and the
    ratios, one column per allocation."""
    tables = report["tables"]
    allocations = [t["allocation"] for t in tables]
    out = [f"Written by `{report['command']}` on {machine}, {time.strftime('%Y-%m-%d')}.", "",
           f"{report['header']}", "", "| contender, M vehicle-steps/s | " + " | ".join(allocations) + " |",
           "|---|" + "---:|" * len(tables)]
    names = list(dict.fromkeys(r["contender"] for t in tables for r in t["rows"]))
    for name in names:
        cells = [next((f"{r['vehicle_steps_per_s'] / 1e6:.2f}" for r in t["rows"] if r["contender"] == name), "")
                 for t in tables]
        out.append(f"| {name} | " + " | ".join(cells) + " |")
    out += ["", "| ratio (> 1: hauv is faster) | " + " | ".join(allocations) + " |", "|---|" + "---:|" * len(tables)]
    for label in dict.fromkeys(k for t in tables for k in t["ratios"]):
        out.append(f"| {label} | " + " | ".join(f"{t['ratios'][label]:.2f}x" if label in t["ratios"] else ""
                                               for t in tables) + " |")
    if report.get("memory"):
        out += ["", "| peak resident memory of a child process (exact allocation) | MB | wall s, start included |",
                "|---|---:|---:|"]
        out += [f"| {m['what']} | {m['peak_mb']:.0f} | {m['seconds']:.1f} |" for m in report["memory"]]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    sys.exit(main())
