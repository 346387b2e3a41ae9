"""Switching-gain design for the sliding-mode law (paper Eq. 47), with a checkable proof.

The paper's theorem asks for a switching gain beta that dominates the model error over the
states the vehicle visits (its Eq. 47) but never computes one; its beta = 0.5 is not derived.
`switching_gain` computes the smallest per-axis beta that a conservative version of that
bound allows, names the terms it is built from, and `SwitchingGain.check` searches the
envelope for a state where the Lyapunov function still rises.

The claim (docs/model.md §12 writes it out). Let the true plant's parameters each lie within
+-uncertainty of the nominal ones (independently: M need not be symmetric), the current be
any earth-fixed velocity of speed <= W (measured exactly with feed-forward, unknown without),
and the state lie in the `Envelope`: |e_xy| <= P, |e_psi| <= H, |(u, v)| <= U, |r| <= R_r, any
heading. Write sigma = nu_ref - nu = R^T s, N = C_A + D, d* = true - nominal, and x = nu_r with
feed-forward, x = nu without (the velocity the law's drag model sees). Substituting
nu_ref = sigma + nu into the law and the plant gives

    M sigma_dot = -G^ sigma - R^T beta sat(s/phi) + Delta,    G^ = C_RB^(nu) + N^(x),
    Delta = dM nu_ref_dot + dC_RB(nu) nu + dC_A(nu_r) nu_r + dD(nu_r) nu_r + c,
    c = N^(nu_r) nu_r - N^(nu) nu  (the unmeasured current; c = 0 with feed-forward).

The model error's share of the true damping cancels against the law's (what it leaves is
the nominal D^(x) >= 0), so Delta depends on the velocities, not on how far the target is.
With V = 1/2 s^T M_E s = 1/2 sigma^T M sigma (the true M), V_dot = sigma^T M_sym sigma_dot and
sigma^T M_sym M^-1 = sigma^T - sigma^T K M^-1 with K = (M - M^T)/2 (C's are skew), so

    V_dot = -sigma^T D^(x) sigma - s^T beta sat(s/phi) + s^T (R Delta)
            + sigma^T K M^-1 (G^ sigma + R^T beta sat(s/phi) - Delta).

Where every |s_i| >= phi_i, s^T beta sat(s/phi) = sum beta_i |s_i| and s^T R Delta <= sum |s_i|
|(R Delta)_i|, so V_dot < 0 if beta_i >= sup |(R Delta)_i| + the last line's share. At any
heading |(R Delta)_x|, |(R Delta)_y| <= |(Delta_u, Delta_v)| and |(R Delta)_psi| = |Delta_r|;
each term of Delta is bounded in closed form by the triangle inequality over the envelope
(`_delta_bounds`), the last line ("asymmetry", zero when M is symmetric) with interval
arithmetic over the parameter box (`_asymmetry`). Nothing is sampled: sampling is only the
counterexample search of `check`.

The design is for the paper's surface s = e_dot + Lambda e (offset_free=False).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ..errors import ParameterError, ShapeError
from .._validate import MAX_ANGLE_RAD, _real_array, count, finite_result, flag, instance, real, seed as _seed, triple, keywords_checked
from ..model.control import LAWS, SlidingMode
from ..model.vehicle import FACTOR_NAMES, PARAM_NAMES, VehicleParams

# The core's bound on beta, as its sliding-mode law declares it.
MAX_GAIN = next(p["bounds"][2] for p in LAWS["sliding_mode"]["params"] if p["name"] == "beta")

AXES: tuple[str, ...] = ("x", "y", "psi")
TERM_NAMES: tuple[str, ...] = ("delta M", "delta C", "delta D", "current", "asymmetry")


def _positive(name: str, value, upper: float = math.inf, unit: str = "") -> float:
    v = real(name, value)
    if not (0.0 < v <= upper and math.isfinite(v)):
        bound = "" if upper == math.inf else f" and <= {upper:g}"
        raise ParameterError(f"{name} = {value!r} is invalid: must be finite, > 0{bound}{unit}")
    return v


@keywords_checked
@dataclass(frozen=True)
class Envelope:
    """The states the guarantee covers: position error |(e_x, e_y)| <= max_position_error (m),
    |heading error| <= max_heading_error_deg, horizontal speed |(u, v)| <= max_speed (m/s) and
    |r| <= max_yaw_rate (rad/s), at any heading."""

    max_position_error: float = 0.5
    max_heading_error_deg: float = 30.0
    max_speed: float = 0.5
    max_yaw_rate: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_position_error", _positive("max_position_error", self.max_position_error, 1e3, " m"))
        object.__setattr__(self, "max_heading_error_deg",
                           _positive("max_heading_error_deg", self.max_heading_error_deg, 180.0, " deg"))
        object.__setattr__(self, "max_speed", _positive("max_speed", self.max_speed, 100.0, " m/s"))
        object.__setattr__(self, "max_yaw_rate", _positive("max_yaw_rate", self.max_yaw_rate, 100.0, " rad/s"))


# --- closed-form bounds of Delta -------------------------------------------------------------

def _delta_bounds(p: VehicleParams, d: float, w: float, feedforward: bool, env: Envelope,
                  lam: tuple) -> dict[str, tuple[float, float]]:
    """Per term of Delta: (bound of |(Delta_u, Delta_v)|, bound of |Delta_r|) over the envelope,
    the parameter box and every current of speed <= w. Signal bounds: |nu_uv| <= U, |r| <= R_r,
    |nu_r_uv| <= q = U + w, |nu_ref_uv| <= v_t = max(lam_x, lam_y) P, and for
    nu_ref_dot = R^T Lambda e_dot - S(r) nu_ref (e_dot_xy = -R nu_uv):
    |nu_ref_dot_uv| <= a_t = max(lam_x, lam_y) U + R_r v_t, |nu_ref_dot_r| <= a_r = lam_psi R_r.
    Each parameter's error is at most d |nominal|; x_g and y_g are exact."""
    P, H = env.max_position_error, math.radians(env.max_heading_error_deg)
    U, Rr = env.max_speed, env.max_yaw_rate
    lt, lr = max(lam[0], lam[1]), lam[2]
    v_t = lt * P
    a_t, a_r = lt * U + Rr * v_t, lr * Rr
    q = U + w
    a = {n: abs(getattr(p, n)) for n in PARAM_NAMES}
    m, r_g = a["m"], math.hypot(p.x_g, p.y_g)
    mu = max(a["x_udot"], a["y_vdot"])  # |(a, b)| <= mu |x_uv| for C_A(x) = [[0, 0, a], [0, 0, b], [-a, -b, 0]]
    # dM nu_ref_dot, dM = [[dm - dx_udot, 0, -dm y_g], [0, dm - dy_vdot, dm x_g - dy_rdot],
    #                      [-dm y_g, dm x_g - dn_vdot, dizz - dn_rdot]].
    dm = (d * (max(m + a["x_udot"], m + a["y_vdot"]) * a_t + math.hypot(m * abs(p.y_g), m * abs(p.x_g) + a["y_rdot"]) * a_r),
          d * (math.hypot(m * abs(p.y_g), m * abs(p.x_g) + a["n_vdot"]) * a_t + (a["izz"] + a["n_rdot"]) * a_r))
    # dC_RB(nu) nu = dm (-(x_g r + v) r, -(y_g r - u) r, r (x_g u + y_g v)) and
    # dC_A(nu_r) nu_r = (da r, db r, (dx_udot - dy_vdot) u_r v_r), |(da, db)| <= d mu q.
    dc = (d * (m * (U + Rr * r_g) + mu * q) * Rr, d * (m * Rr * r_g * U + (a["x_udot"] + a["y_vdot"]) * q * q / 2.0))
    # dD(nu_r) nu_r, D diagonal: |dD_u| <= d (|x_u| + |x_uu| q), ...
    dd = (d * max(a["x_u"] + a["x_uu"] * q, a["y_v"] + a["y_vv"] * q) * q, d * (a["n_r"] + a["n_rr"] * Rr) * Rr)
    if feedforward:
        cur = (0.0, 0.0)
    else:
        # c = N^(nu_r) nu_r - N^(nu) nu with nu_r = nu - nu_c. C_A's part: (-y_vdot c_v r,
        # x_udot c_u r) in surge and sway and the Munk moment (x_udot - y_vdot)(u_r v_r - u v),
        # |u_r v_r - u v| <= w U + w^2 / 2. D's part per axis: |x|x has slope 2|x|, so
        # |d_lin c_j + d_quad (|n - c_j|(n - c_j) - |n| n)| <= |c_j| (d_lin + d_quad (2 U + w)).
        k = max(a["x_u"] + a["x_uu"] * (2.0 * U + w), a["y_v"] + a["y_vv"] * (2.0 * U + w))
        cur = (mu * w * Rr + w * k, abs(p.x_udot - p.y_vdot) * (w * U + w * w / 2.0))
    return {"delta M": dm, "delta C": dc, "delta D": dd, "current": cur}


# --- interval arithmetic for the asymmetry term ---------------------------------------------

@dataclass(frozen=True)
class _I:
    """A closed interval [lo, hi] with outward-rounded arithmetic: every real value the
    expression can take over the box lies inside. Written here (a few lines) rather than
    taken from a package because only +, -, * and 1/x on 3x3 matrices are needed."""

    lo: float
    hi: float

    @staticmethod
    def of(x: float) -> "_I":
        return _I(x, x)

    @staticmethod
    def scaled(x: float, d: float) -> "_I":
        """x times a factor in [1 - d, 1 + d]."""
        a, b = x * (1.0 - d), x * (1.0 + d)
        return _I(math.nextafter(min(a, b), -math.inf), math.nextafter(max(a, b), math.inf))

    def __add__(self, o: "_I") -> "_I":
        return _I(math.nextafter(self.lo + o.lo, -math.inf), math.nextafter(self.hi + o.hi, math.inf))

    def __neg__(self) -> "_I":
        return _I(-self.hi, -self.lo)

    def __sub__(self, o: "_I") -> "_I":
        return self + (-o)

    def __mul__(self, o: "_I") -> "_I":
        ps = (self.lo * o.lo, self.lo * o.hi, self.hi * o.lo, self.hi * o.hi)
        return _I(math.nextafter(min(ps), -math.inf), math.nextafter(max(ps), math.inf))

    def inverse(self) -> "_I":
        if self.lo <= 0.0 <= self.hi:
            raise ParameterError("uncertainty is too large: the true mass matrix can be singular over the box")
        return _I(math.nextafter(1.0 / self.hi, -math.inf), math.nextafter(1.0 / self.lo, math.inf))

    @property
    def mag(self) -> float:
        return max(abs(self.lo), abs(self.hi))


def _matmul(a, b):
    zero = _I.of(0.0)
    return [[sum((a[i][k] * b[k][j] for k in range(3)), zero) for j in range(3)] for i in range(3)]


def _asymmetry(p: VehicleParams, d: float, w: float, feedforward: bool, env: Envelope, lam: tuple,
               delta: tuple[float, float]) -> "_Asymmetry":
    """The share a of each axis' beta that pays for sigma^T K M^-1 (G^ sigma + R^T beta sat -
    Delta) when M is not symmetric: beta = (D_t + a, D_t + a, D_r + a).

    K = k [[0, 0, 0], [0, 0, 1], [0, -1, 0]] with k = (n_vdot - y_rdot) / 2, so
    |sigma^T K y| <= |k| sqrt(2) max(|y_v|, |y_r|) |sigma| and |sigma| <= sum |s_i|.
    - Quadratic part: sigma^T (-D^ + K M^-1 G^) sigma <= lambda_max(B) |sigma|^2, B the symmetric
      matrix of the upper bounds of the diagonal and the magnitudes of the off-diagonal of
      the symmetric part (entries enclosed by intervals over the box and the envelope); if
      lambda_max(B) > 0 it costs lambda_max(B) sigma_max per axis.
    - Linear part: y = M^-1 (R^T beta sat - Delta), |y_j| <= sum_l |M^-1|_jl b_l with
      b = (|beta_xy| + D_t, |beta_xy| + D_t, beta_psi + D_r). It grows with beta, so a larger beta
      is not automatically covered: `_Asymmetry.share(beta)` is the condition at a given beta,
      and the design solves the fixed point a = share(D + a) exactly.
    """
    box = {n: (_I.scaled(getattr(p, n), d) if n in FACTOR_NAMES else _I.of(getattr(p, n))) for n in PARAM_NAMES}
    # k = (n_vdot - y_rdot) / 2 over the box; exactly zero when both are (M stays symmetric).
    k_max = (abs(p.n_vdot - p.y_rdot) + d * (abs(p.n_vdot) + abs(p.y_rdot))) / 2.0
    if k_max == 0.0:
        return _Asymmetry(quad=0.0, kk=0.0, rows=((0.0,) * 3,) * 2, delta=delta)
    k = (box["n_vdot"] - box["y_rdot"]) * _I.of(0.5)
    m, xg, yg = box["m"], box["x_g"], box["y_g"]
    M = [[m - box["x_udot"], _I.of(0.0), -(m * yg)],
         [_I.of(0.0), m - box["y_vdot"], m * xg - box["y_rdot"]],
         [-(m * yg), m * xg - box["n_vdot"], box["izz"] - box["n_rdot"]]]
    # M^-1 = adj(M) / det(M), every entry an interval over the box.
    cof = [[(M[(i + 1) % 3][(j + 1) % 3] * M[(i + 2) % 3][(j + 2) % 3]
             - M[(i + 1) % 3][(j + 2) % 3] * M[(i + 2) % 3][(j + 1) % 3]) for j in range(3)] for i in range(3)]
    det = M[0][0] * cof[0][0] + M[0][1] * cof[0][1] + M[0][2] * cof[0][2]
    inv_det = det.inverse()
    minv = [[cof[j][i] * inv_det for j in range(3)] for i in range(3)]
    # G^ = C_RB^(nu) + C_A^(x) + D^(x), the nominal model at x = nu_r (feed-forward) or nu:
    # |u|, |v| <= U, |r| <= R_r, |x_uv| <= U + w or U. Its damping D^ is also what is left of
    # -sigma^T D sigma once the model error's part of it is paid (docs/model.md §12).
    nom = {n: _I.of(getattr(p, n)) for n in PARAM_NAMES}
    U, Rr = env.max_speed, env.max_yaw_rate
    q = U + w if feedforward else U
    uv, r, qr = _I(-U, U), _I(-Rr, Rr), _I(-q, q)
    mn = nom["m"]
    A = mn * (nom["x_g"] * r + uv)  # m (x_g r + v)
    B = mn * (nom["y_g"] * r + uv)  # m (y_g r - u): u's interval is symmetric
    a_, b_ = nom["y_vdot"] * qr, -(nom["x_udot"] * qr)
    du = -(nom["x_u"] + nom["x_uu"] * _I(0.0, q))
    dv = -(nom["y_v"] + nom["y_vv"] * _I(0.0, q))
    dr = -(nom["n_r"] + nom["n_rr"] * _I(0.0, Rr))
    zero = _I.of(0.0)
    G = [[du, zero, -A + a_], [zero, dv, -B + b_], [A - a_, B - b_, dr]]
    Kmat = [[zero, zero, zero], [zero, zero, k], [zero, -k, zero]]
    KMG = _matmul(Kmat, _matmul(minv, G))
    Q = [[(KMG[i][j] - ([du, dv, dr][i] if i == j else zero)) for j in range(3)] for i in range(3)]
    bound = np.array([[(Q[i][j].hi if i == j else ((Q[i][j] + Q[j][i]) * _I.of(0.5)).mag) for j in range(3)]
                      for i in range(3)])
    lam_max = float(np.linalg.eigvalsh(bound).max())
    lt, lr = max(lam[0], lam[1]), lam[2]
    sigma_max = math.hypot(lt * env.max_position_error + U, lr * math.radians(env.max_heading_error_deg) + Rr)
    quad = max(lam_max, 0.0) * sigma_max
    # Linear part, for j in (v, r): |y_j| <= sum_l |M^-1|_jl b_l.
    return _Asymmetry(quad=quad, kk=math.sqrt(2.0) * k.mag,
                      rows=tuple(tuple(minv[j][col].mag for col in range(3)) for j in (1, 2)), delta=delta)


@dataclass(frozen=True)
class _Asymmetry:
    """The asymmetry share as a function of beta: share(beta) = quad + kk max_j sum_l
    |M^-1|_jl b_l(beta), with b = (|beta_xy| + D_t, |beta_xy| + D_t, beta_psi + D_r)."""

    quad: float
    kk: float
    rows: tuple  # |M^-1| bounds of the v and r rows
    delta: tuple  # (D_t, D_r)

    def share(self, beta) -> float:
        d_t, d_r = self.delta
        b_uv = math.hypot(beta[0], beta[1]) + d_t
        b = (b_uv, b_uv, beta[2] + d_r)
        return self.quad + self.kk * max(sum(m * x for m, x in zip(row, b)) for row in self.rows)

    def fixed_point(self) -> float:
        """The a with a = share((D_t + a, D_t + a, D_r + a)): share is the largest of two
        affine functions c_j + s_j a, so a = max_j c_j / (1 - s_j), if every s_j < 1."""
        d_t, d_r = self.delta
        cs, ss = [], []
        for m in self.rows:
            # b_uv = sqrt(2) (D_t + a) + D_t, b_r = (D_r + a) + D_r.
            cs.append(self.quad + self.kk * ((m[0] + m[1]) * (math.sqrt(2.0) + 1.0) * d_t + m[2] * 2.0 * d_r))
            ss.append(self.kk * ((m[0] + m[1]) * math.sqrt(2.0) + m[2]))
        if max(ss) >= 1.0:
            raise ParameterError("uncertainty is too large for this bound: the mass matrix's asymmetry (y_rdot and "
                                 "n_vdot scaled apart) grows with beta faster than beta itself in it")
        return max(c / (1.0 - s) for c, s in zip(cs, ss))


# --- the design ------------------------------------------------------------------------------

@dataclass(frozen=True)
class WorstCase:
    """The state the counterexample search found with the largest V_dot: the vehicle at the
    origin with heading psi (rad) and body velocity, the target, the earth-frame current,
    the true plant's factors (FACTOR_NAMES order) and the sliding variable s there."""

    lyapunov_rate: float
    state: np.ndarray
    target: np.ndarray
    current: np.ndarray
    factors: np.ndarray
    s: np.ndarray


@dataclass(frozen=True)
class GainCheck:
    """The outcome of `SwitchingGain.check(beta)`.

    satisfies: beta >= `SwitchingGain.required(beta)` on every axis, so V decreases wherever
        every |s_i| >= phi_i over the whole envelope (the proof; sufficient, not necessary).
    counterexample: the search found a state outside the boundary layer where V does not
        decrease (`worst.lyapunov_rate >= 0`); never True when `satisfies` is.
    """

    beta: np.ndarray
    satisfies: bool
    counterexample: bool
    worst: WorstCase
    samples: int

    def __str__(self) -> str:
        w = self.worst
        verdict = "satisfies the bound" if self.satisfies else "does not satisfy the bound"
        found = "found a state where V rises" if self.counterexample else "found no state where V rises"
        return (f"beta = {_fmt(self.beta)} {verdict}; the search over {self.samples} states {found} "
                f"(worst V_dot = {w.lyapunov_rate:.4g} at heading {math.degrees(w.state[2]):.1f} deg, "
                f"nu = {_fmt(w.state[3:])}, e = {_fmt(w.target - np.r_[w.state[:2], w.state[2]])}, "
                f"current = {_fmt(w.current)} m/s, s = {_fmt(w.s)})")


def _fmt(v) -> str:
    return "(" + ", ".join(f"{x:.4g}" for x in np.asarray(v)) + ")"


@dataclass(frozen=True)
class SwitchingGain:
    """The designed switching gain and what it is made of; see `switching_gain`."""

    beta: np.ndarray
    terms: dict = field(repr=False)
    uncertainty: float
    current_speed_max: float
    current_feedforward: bool
    envelope: Envelope
    lam: tuple
    phi: tuple
    vehicle: VehicleParams = field(repr=False)
    _asym: "_Asymmetry" = field(repr=False, compare=False, default=None)

    def required(self, beta=None) -> np.ndarray:
        """What the bound asks of each axis at `beta` (default the designed one): the four
        terms of Delta plus the asymmetry share at that beta. A beta satisfies the bound when
        beta >= required(beta) on every axis; the designed beta is the least with equality.
        Raising one axis alone can break it where M is not symmetric, since the asymmetry
        share grows with |beta|."""
        b = self.beta if beta is None else np.array(triple("beta", beta))
        delta = sum(self.terms[name] for name in TERM_NAMES if name != "asymmetry")
        return delta + self._asym.share(b)

    def law(self, beta=None) -> SlidingMode:
        """The sliding-mode law with this gain (or `beta`) and the design's Lambda and phi."""
        return SlidingMode(lam=self.lam, beta=tuple(self.beta) if beta is None else beta, phi=self.phi,
                           current_feedforward=self.current_feedforward)

    def table(self) -> str:
        """The terms per axis (N for x and y, N m for psi) and their sum, beta."""
        rows = [f"{'term':<10}" + "".join(f"{a:>12}" for a in AXES)]
        for name in TERM_NAMES:
            rows.append(f"{name:<10}" + "".join(f"{v:>12.4g}" for v in self.terms[name]))
        rows.append(f"{'beta':<10}" + "".join(f"{v:>12.4g}" for v in self.beta))
        return "\n".join(rows)

    def check(self, beta=None, samples: int = 20000, seed: int = 0) -> GainCheck:
        """Whether `beta` (default the designed one) satisfies the bound, and the worst state a
        counterexample search finds: `samples` states of the envelope outside the boundary
        layer (half of them with |s_i| within 5 % of phi_i, where the margin is smallest, and
        half of those at full speed and yaw rate), headings, targets and currents (half at
        full speed), each on the plant at the
        corner of the parameter box that V_dot's slopes point to (V_dot is affine in the
        parameters when M is symmetric, so that corner is the worst one then). V_dot is the
        core's exact rate (`lyapunov_rate`), not a finite difference."""
        b = self.beta if beta is None else np.array(triple("beta", beta))
        n = count("samples", samples, 1, 1_000_000)
        law = self.law(tuple(float(x) for x in b))
        worst = _search(law, self, n, _seed(seed))
        # To rounding: the designed beta is the fixed point b = required(b) in exact arithmetic.
        satisfies = bool(np.all(b >= self.required(b) * (1.0 - 1e-12)))
        return GainCheck(beta=b, satisfies=satisfies, counterexample=bool(worst.lyapunov_rate >= 0.0),
                         worst=worst, samples=n)


def switching_gain(uncertainty: float = 0.35, current_speed_max: float = 0.6, current_feedforward: bool = True,
                   envelope: Optional[Envelope] = None, lam=(7.0, 7.0, 10.0), phi=(0.1, 0.1, 0.1),
                   vehicle: Optional[VehicleParams] = None) -> SwitchingGain:
    """The smallest per-axis beta the bound of Eq. 47 allows (docs/model.md §12):
    beta_x = beta_y = sum of the terms' bounds of |(Delta_u, Delta_v)|, beta_psi = sum of those
    of |Delta_r|, plus the asymmetry share. `terms[name]` is each term per axis (x, y, psi);
    they add up to `beta`. Guarantee: with this beta (or any beta with beta >=
    `required(beta)` on every axis; raising one axis alone need not be), on every plant whose
    parameters lie within +-uncertainty of `vehicle`'s (default the paper's), every current
    of speed <= current_speed_max (measured when current_feedforward, else unknown) and every
    state in `envelope` with every |s_i| >= phi_i, V = 1/2 s^T M_E s decreases."""
    d = real("uncertainty", uncertainty)
    if not (0.0 <= d < 1.0):
        raise ParameterError(f"uncertainty = {uncertainty!r} is invalid: must be in [0, 1)")
    w = real("current_speed_max", current_speed_max)
    if not (0.0 <= w <= 100.0):
        raise ParameterError(f"current_speed_max = {current_speed_max!r} is invalid: must be in [0, 100] m/s")
    ff = flag("current_feedforward", current_feedforward)
    env = Envelope() if envelope is None else instance("envelope", envelope, Envelope, "a hauv.design.Envelope or None")
    veh = VehicleParams() if vehicle is None else instance("vehicle", vehicle, VehicleParams, "a hauv.VehicleParams or None")
    law = SlidingMode(lam=lam, phi=phi, current_feedforward=ff)  # validates lam and phi
    lam_t, phi_t = law.lam, law.phi
    bounds = _delta_bounds(veh, d, w, ff, env, lam_t)
    d_t, d_r = (sum(b[i] for b in bounds.values()) for i in (0, 1))
    asym = _asymmetry(veh, d, w, ff, env, lam_t, (d_t, d_r))
    a = asym.fixed_point()
    terms = {name: np.array([t, t, r]) for name, (t, r) in bounds.items()}
    terms["asymmetry"] = np.array([a, a, a])
    beta = sum(terms[name] for name in TERM_NAMES)
    if not np.all(beta <= MAX_GAIN):
        raise ParameterError(f"the envelope asks for beta = {_fmt(beta)}, beyond the law's limit of {MAX_GAIN:g}: "
                             "shrink the envelope, the uncertainty or Lambda")
    return SwitchingGain(beta=beta, terms=terms, uncertainty=d, current_speed_max=w, current_feedforward=ff,
                         envelope=env, lam=lam_t, phi=phi_t, vehicle=veh, _asym=asym)


# --- the counterexample search ---------------------------------------------------------------

def _rotate(psi: np.ndarray, v: np.ndarray, sign: float = 1.0) -> np.ndarray:
    """R(psi) v (sign 1) or R(psi)^T v (sign -1) for rows v = (x, y, z)."""
    c, sn = np.cos(psi), sign * np.sin(psi)
    return np.stack([c * v[:, 0] - sn * v[:, 1], sn * v[:, 0] + c * v[:, 1], v[:, 2]], -1)


def _sample(g: SwitchingGain, n: int, rng: np.random.Generator):
    """n states of the envelope with every |s_i| >= phi_i: (state, target, current). Half are
    just outside the layer (|s_i| within 5 % of phi_i), made from a velocity (half of them
    on the envelope's edge: full speed and yaw rate) and s, with e = Lambda^-1 (s + R nu);
    half are anywhere, kept if outside the layer. Half the currents are at full speed."""
    env, lam, phi = g.envelope, np.array(g.lam), np.array(g.phi)
    P, H = env.max_position_error, math.radians(env.max_heading_error_deg)
    U, Rr = env.max_speed, env.max_yaw_rate
    reach = np.array([lam[0] * P + U, lam[1] * P + U, lam[2] * H + Rr])  # the largest |s_i| in the envelope
    if np.any(phi * 1.05 >= reach):
        raise ParameterError(f"phi = {g.phi} leaves no state of the envelope outside the boundary layer on some axis "
                             f"(|s| reaches at most {_fmt(reach)} there): choose phi below that, or a larger envelope")

    def velocities(m: int) -> np.ndarray:
        edge = rng.uniform(0, 1, m) < 0.5
        sp = U * np.where(edge, 1.0, np.sqrt(rng.uniform(0, 1, m)))
        sa = rng.uniform(-math.pi, math.pi, m)
        r = Rr * np.where(edge, rng.choice([-1.0, 1.0], m), rng.uniform(-1, 1, m))
        return np.stack([sp * np.cos(sa), sp * np.sin(sa), r], -1)

    def inside(e: np.ndarray) -> np.ndarray:
        return (np.hypot(e[:, 0], e[:, 1]) <= P) & (np.abs(e[:, 2]) <= H)

    def near(m: int):
        psi, nu = rng.uniform(-math.pi, math.pi, m), velocities(m)
        s = rng.choice([-1.0, 1.0], (m, 3)) * phi * (1.0 + 0.05 * rng.uniform(0, 1, (m, 3)))
        e = (s + _rotate(psi, nu)) / lam
        return psi, nu, e, inside(e)

    def near_from_position(m: int):
        # The same layer, reached from the position error: where the envelope's speeds are
        # so large that a velocity drawn first almost never leaves e inside it (max_speed
        # 50 m/s gives |e| ~ 7 m against 0.5 m), e is drawn inside and nu follows from s.
        psi = rng.uniform(-math.pi, math.pi, m)
        rho, ang = P * np.sqrt(rng.uniform(0, 1, m)), rng.uniform(-math.pi, math.pi, m)
        e = np.stack([rho * np.cos(ang), rho * np.sin(ang), rng.uniform(-H, H, m)], -1)
        s = rng.choice([-1.0, 1.0], (m, 3)) * phi * (1.0 + 0.05 * rng.uniform(0, 1, (m, 3)))
        nu = _rotate(psi, lam * e - s, sign=-1.0)
        ok = (np.hypot(nu[:, 0], nu[:, 1]) <= U) & (np.abs(nu[:, 2]) <= Rr)
        return psi, nu, e, ok

    def anywhere(m: int):
        psi, nu = rng.uniform(-math.pi, math.pi, m), velocities(m)
        rho, ang = P * np.sqrt(rng.uniform(0, 1, m)), rng.uniform(-math.pi, math.pi, m)
        e = np.stack([rho * np.cos(ang), rho * np.sin(ang), rng.uniform(-H, H, m)], -1)
        return psi, nu, e, np.all(np.abs(lam * e - _rotate(psi, nu)) >= phi, axis=1)

    xs, ts = [], []
    for draw, quota in ((near, n // 2), (anywhere, n - n // 2)):
        have, tries = 0, 0
        while have < quota:
            tries += 1
            if tries > 1000:  # the envelope outside the layer is a sliver: say so rather than spin
                raise ParameterError(f"phi = {g.phi}: too few states of the envelope lie outside the boundary layer "
                                     "to search; choose a smaller phi or a larger envelope")
            psi, nu, e, ok = draw(4 * (quota - have) + 64)
            if draw is near and tries > 1 and not ok.any():
                draw = near_from_position  # the velocity-first draw cannot reach this envelope
            psi, nu, e = psi[ok][:quota - have], nu[ok][:quota - have], e[ok][:quota - have]
            xs.append(np.c_[np.zeros((len(psi), 2)), psi, nu])
            ts.append(np.c_[e[:, :2], psi + e[:, 2]])
            have += len(psi)
    x, t = np.concatenate(xs), np.concatenate(ts)
    w = g.current_speed_max
    speed = np.where(rng.uniform(0, 1, n) < 0.5, w, w * np.sqrt(rng.uniform(0, 1, n)))
    cdir = rng.uniform(-math.pi, math.pi, n)
    return x, t, np.stack([speed * np.cos(cdir), speed * np.sin(cdir)], -1)


def _plants(nominal: VehicleParams, factors: np.ndarray) -> np.ndarray:
    """Parameter rows (n, 15) of the plants with the given factors (n, 13)."""
    base = np.array(nominal.to_list())
    out = np.tile(base, (len(factors), 1))
    for k, name in enumerate(FACTOR_NAMES):
        out[:, PARAM_NAMES.index(name)] *= factors[:, k]
    return out


def lyapunov_rate(law: SlidingMode, plants: np.ndarray, states: np.ndarray, targets: np.ndarray,
                  currents: np.ndarray, vehicle: Optional[VehicleParams] = None) -> np.ndarray:
    """V_dot of the proof for each row: the law on `vehicle`'s model (default the paper's),
    the true plant's parameters `plants` (n, 15) in PARAM_NAMES order, states (n, 6) with
    psi in rad, targets (n, 3) with heading in rad, earth-frame currents (n, 2)."""
    instance("law", law, SlidingMode, "a hauv.SlidingMode")
    arrays = []
    for name, value, width in (("plants", plants, len(PARAM_NAMES)), ("states", states, 6), ("targets", targets, 3),
                               ("currents", currents, 2)):
        a = _real_array(name, value)
        if a.ndim != 2 or a.shape[1] != width or (arrays and len(a) != len(arrays[0])):
            raise ShapeError(f"{name} must have shape (n, {width}) with n rows like plants, got {a.shape}")
        arrays.append(np.ascontiguousarray(a))
    for name, a in (("states", arrays[1]), ("targets", arrays[2])):  # headings in rad, column 2
        if np.any(np.abs(a[:, 2]) > MAX_ANGLE_RAD):
            raise ParameterError(f"{name}: every heading must lie within +-{MAX_ANGLE_RAD:g} rad")
    z = np.zeros((len(arrays[0]), 3))
    try:
        rates = law.bind(vehicle).lyapunov_rate(*arrays, z)
    except ValueError as exc:  # a row of plants that is no vehicle: say where it came from
        raise type(exc)(f"plants (or another row-wise input): {exc}") from exc
    return finite_result("lyapunov_rate", rates, "states and currents")


def _search(law: SlidingMode, g: SwitchingGain, n: int, seed: int) -> WorstCase:
    rng = np.random.default_rng(seed)
    x, t, c = _sample(g, n, rng)
    d, nf = g.uncertainty, len(FACTOR_NAMES)
    bound = law.bind(g.vehicle)
    zeros = np.zeros((n, 3))

    def rate(f: np.ndarray) -> np.ndarray:
        return bound.lyapunov_rate(_plants(g.vehicle, f), x, t, c, zeros)

    ones = np.ones((n, nf))
    base = rate(ones)
    slopes = np.empty((n, nf))
    for k in range(nf):
        f = ones.copy()
        f[:, k] = 1.0 + d
        slopes[:, k] = rate(f) - base
    corner = 1.0 + d * np.where(slopes >= 0.0, 1.0, -1.0)
    vd = rate(corner)
    i = int(np.argmax(vd))
    e = np.r_[t[i, :2] - x[i, :2], t[i, 2] - x[i, 2]]
    s_val = np.array(g.lam) * e - _rotate(x[i, 2:3], x[i:i + 1, 3:])[0]
    return WorstCase(lyapunov_rate=float(vd[i]), state=x[i], target=t[i], current=c[i], factors=corner[i], s=s_val)
