"""Property-based tests of a station-keeping law, for your own laws as for hauv's.

Hypothesis strategies for what such tests draw, each usable without arguments:
`states` within a region around a target, `targets`, `vehicles` in the +-35 % box around
the nominal vehicle, `currents` up to a speed, `layouts` of 3 to 8 thrusters and `faults`;
and `assert_lyapunov_decrease`, which checks with hypothesis that a Lyapunov function
decreases along the closed loop of a law (built-in, `hauv.Controller` or
`hauv.NativeController`) over the true, uncertain plant, and reports the shrunk
counterexample when it does not.

The defaults are those of `hauv.design.switching_gain`: the envelope |e_xy| <= 0.5 m,
|e_psi| <= 30 deg, |(u, v)| <= 0.5 m/s, |r| <= 0.5 rad/s, +-35 % on every parameter and
currents up to 0.6 m/s. Needs hypothesis (``pip install 'hauv[testing]'``).

Examples
--------
>>> import hauv
>>> from hauv import design, testing
>>> gain = design.switching_gain()
>>> testing.assert_lyapunov_decrease(gain.law(), max_examples=50)
"""

from __future__ import annotations

import math
from typing import Callable, Optional

import numpy as np

from .._optional import require
from .._validate import HauvTypeError, ParameterError, count, instance, real, vector
from .._validate import seed as check_seed
from ..errors import HauvError
from ..engines.design import Envelope
from ..model.control import LAW_NAMES, LAW_TYPES
from ..model.faults import ThrusterFault
from ..model.own_law import evaluate, is_own_law
from ..model.thrusters import Thruster, ThrusterLayout
from ..model.vehicle import FACTOR_NAMES, Vehicle, VehicleParams

st = require("hypothesis.strategies", "hauv.testing")
hypothesis = require("hypothesis", "hauv.testing")

#: The paper's surface gain and boundary layer, for laws that have none of their own.
PAPER_LAMBDA = (7.0, 7.0, 10.0)
PAPER_PHI = (0.1, 0.1, 0.1)


def _envelope(envelope: Optional[Envelope]) -> Envelope:
    return Envelope() if envelope is None else instance("envelope", envelope, Envelope,
                                                        "a hauv.design.Envelope or None")


def _unit(name: str, value, lo: float, hi: float) -> float:
    v = real(name, value)
    if not (lo <= v <= hi):
        raise ParameterError(f"{name} = {value!r} is invalid: must be in [{lo}, {hi}]")
    return v


def states(envelope: Optional[Envelope] = None):
    """States ``[x, y, psi, u, v, r]`` (psi in rad) within `envelope` of a target at the
    origin with heading 0: |(x, y)| <= max_position_error, |psi| <= max_heading_error_deg,
    |(u, v)| <= max_speed, |r| <= max_yaw_rate; float64 arrays of shape (6,).

    Parameters
    ----------
    envelope : hauv.design.Envelope, optional
        The region (default `design.switching_gain()`'s: 0.5 m, 30 deg, 0.5 m/s, 0.5 rad/s).
    """
    env = _envelope(envelope)
    disk = st.tuples(st.floats(0.0, 1.0), st.floats(-math.pi, math.pi))
    heading = math.radians(env.max_heading_error_deg)

    def build(p, psi, v, r):
        (rho, a), (q, b) = p, v
        return np.array([env.max_position_error * rho * math.cos(a), env.max_position_error * rho * math.sin(a), psi,
                         env.max_speed * q * math.cos(b), env.max_speed * q * math.sin(b), r])

    return st.builds(build, disk, st.floats(-heading, heading), disk, st.floats(-env.max_yaw_rate, env.max_yaw_rate))


def targets(max_distance: float = 10.0):
    """Targets ``[x_d, y_d, psi_d]`` (psi_d in rad, any heading) within `max_distance` m of
    the origin on each axis; float64 arrays of shape (3,)."""
    d = _unit("max_distance", max_distance, 0.0, 1e4)
    return st.builds(lambda x, y, p: np.array([x, y, p]), st.floats(-d, d), st.floats(-d, d),
                     st.floats(-math.pi, math.pi))


def vehicles(uncertainty: float = 0.35, nominal: Optional[VehicleParams] = None):
    """True plants: `nominal` (default the paper's vehicle) with each of its 13 uncertain
    parameters scaled by a factor in [1 - uncertainty, 1 + uncertainty], corners of the box
    among them (where a bound is tightest); `hauv.VehicleParams`."""
    u = _unit("uncertainty", uncertainty, 0.0, 0.9)
    base = VehicleParams() if nominal is None else instance("nominal", nominal, VehicleParams,
                                                            "a hauv.VehicleParams or None")
    factor = st.floats(1.0 - u, 1.0 + u) | st.sampled_from([1.0 - u, 1.0 + u])
    return st.lists(factor, min_size=len(FACTOR_NAMES), max_size=len(FACTOR_NAMES)).map(
        lambda f: base.scaled(np.array(f)))


def currents(max_speed: float = 0.6):
    """Earth-frame currents ``[V_x, V_y]`` (m/s) of any direction and speed up to
    `max_speed`; float64 arrays of shape (2,)."""
    w = _unit("max_speed", max_speed, 0.0, 10.0)
    return st.builds(lambda q, a: np.array([w * q * math.cos(a), w * q * math.sin(a)]),
                     st.floats(0.0, 1.0), st.floats(-math.pi, math.pi))


def layouts(min_thrusters: int = 3, max_thrusters: int = 8):
    """Thruster layouts of `min_thrusters` to `max_thrusters` thrusters at random positions
    (within 1 m of the centre) and angles, limits between 20 and 200 N, that can produce every
    body force (rank 3); `hauv.ThrusterLayout`."""
    lo = count("min_thrusters", min_thrusters, 3, 8)
    hi = count("max_thrusters", max_thrusters, lo, 8)
    thruster = st.builds(Thruster, x=st.floats(-1.0, 1.0), y=st.floats(-1.0, 1.0), angle_deg=st.floats(-180.0, 180.0),
                         forward_max=st.floats(20.0, 200.0), reverse_max=st.floats(20.0, 200.0))

    def layout(ts):
        try:
            return ThrusterLayout(thrusters=ts)
        except HauvError:  # rank < 3: it cannot produce every body force
            return None

    return st.lists(thruster, min_size=lo, max_size=hi).map(layout).filter(lambda x: x is not None)


def faults(thrusters: int = 4, duration: float = 60.0, max_faults: int = 2):
    """Lists of up to `max_faults` failures of distinct thrusters among `thrusters`, each at a
    time in [0, `duration`) s (so that it acts in a run of that duration) with a remaining fraction of its thrust in [0, 1) and known to the
    allocator after 0 to 2 s (or never); lists of `hauv.ThrusterFault`."""
    n = count("thrusters", thrusters, 1, 8)
    t_end = _unit("duration", duration, 1e-6, 1e7)
    k = count("max_faults", max_faults, 0, n)
    fault = st.builds(lambda i, at, rem, known: ThrusterFault(i, at, rem, known), st.integers(0, n - 1),
                      st.floats(0.0, t_end, exclude_max=t_end > 0), st.floats(0.0, 0.99),
                      st.none() | st.floats(0.0, 2.0))
    return st.lists(fault, max_size=k, unique_by=lambda f: f.thruster)


def sliding_surface(state, target, lam=PAPER_LAMBDA) -> np.ndarray:
    """The sliding surface s = e_dot + Lambda e (earth frame, paper Eq. 29) of the law.

    Parameters
    ----------
    state : array_like, shape (6,)
        ``[x, y, psi, u, v, r]``, psi in rad.
    target : array_like, shape (3,)
        ``[x_d, y_d, psi_d]``, psi_d in rad.
    lam : array_like, shape (3,), default PAPER_LAMBDA
        Lambda's diagonal.

    Returns
    -------
    numpy.ndarray, shape (3,)
        s, with e = target - pose (the heading error wrapped to [-pi, pi]) and e_dot = -R(psi) nu.

    Examples
    --------
    >>> from hauv import testing
    >>> testing.sliding_surface([1.0, 0, 0, 0, 0, 0], [0.0, 0, 0], lam=[0.5, 0.5, 0.5]).tolist()
    [-0.5, 0.0, 0.0]
    """
    x, g, lam = vector("state", state, 6), vector("target", target, 3), vector("lam", lam, 3)
    c, s_ = math.cos(x[2]), math.sin(x[2])
    e = np.array([g[0] - x[0], g[1] - x[1], math.remainder(g[2] - x[2], 2 * math.pi)])
    nu = x[3:]
    e_dot = -np.array([c * nu[0] - s_ * nu[1], s_ * nu[0] + c * nu[1], nu[2]])
    return e_dot + lam * e


def sliding_lyapunov(state, target, vehicle: Optional[VehicleParams] = None, lam=PAPER_LAMBDA) -> float:
    """V = 1/2 s^T M_E s = 1/2 sigma^T M sigma of the sliding surface s (`sliding_surface`;
    sigma = R^T s), on `vehicle`'s M (default the paper's vehicle); target in rad."""
    s = sliding_surface(state, target, lam)
    psi = float(np.asarray(state, dtype=float)[2])
    c, s_ = math.cos(psi), math.sin(psi)
    sigma = np.array([c * s[0] + s_ * s[1], -s_ * s[0] + c * s[1], s[2]])
    m = Vehicle(VehicleParams() if vehicle is None else vehicle).mass_matrix()
    return 0.5 * float(sigma @ m @ sigma)


def _force(controller, state, target, current) -> np.ndarray:
    """The law's force, memoryless, target in rad."""
    if is_own_law(controller):
        return evaluate(controller, 0.0, state[None, :], target[None, :], current[None, :])[0]
    return controller.force(state, (target[0], target[1], math.degrees(target[2])), current)


def assert_lyapunov_decrease(controller, V: Optional[Callable] = None, *, envelope: Optional[Envelope] = None,
                             uncertainty: float = 0.35, max_current: float = 0.6,
                             vehicle: Optional[VehicleParams] = None, exclude: Optional[Callable] = None,
                             max_examples: int = 200, seed: Optional[int] = 0) -> None:
    """Check with hypothesis that `V` decreases along the closed loop of `controller`.

    Draws a target, a state within `envelope` of it, a true plant within +-`uncertainty` of
    `vehicle` and a current up to `max_current`, applies the law's force unsaturated (the
    property is the law's, not the thrusters') to the true plant and requires
    dV/dt = grad V . x_dot < 0 (a central difference along x_dot), wherever the state is
    outside the boundary layer (every |s_i| >= phi_i, with the law's Lambda and phi where it
    has them and the paper's otherwise) and not in the set `exclude` gives.

    Parameters
    ----------
    controller : hauv.SlidingMode, hauv.PD, hauv.SuperTwisting, hauv.Controller or hauv.NativeController
        The law, evaluated memoryless (its integral, if any, at zero).
    V : callable, optional
        ``V(state, target) -> float`` (target ``[x_d, y_d, psi_d]`` in rad). Default: the
        sliding-surface V = 1/2 s^T M s on the true plant's M (`sliding_lyapunov`).
    envelope : hauv.design.Envelope, optional
        Where states are drawn (default `design.switching_gain()`'s).
    uncertainty : float, default 0.35
    max_current : float, default 0.6
        m/s.
    vehicle : hauv.VehicleParams, optional
        The nominal vehicle (default the paper's); built-in laws use it as their model.
    exclude : callable, optional
        ``exclude(state, target) -> bool``: states where no decrease is required, instead of
        the boundary layer. Give ``lambda x, g: False`` to require it everywhere.
    max_examples : int, default 200
    seed : int or None, default 0
        Hypothesis' seed (None: random each call).

    Raises
    ------
    AssertionError
        With the shrunk counterexample: state, target, plant factors, current and dV/dt.
    """
    instance("controller", controller, LAW_TYPES, LAW_NAMES)
    nominal = VehicleParams() if vehicle is None else instance("vehicle", vehicle, VehicleParams,
                                                               "a hauv.VehicleParams or None")
    if V is not None and not callable(V):
        raise HauvTypeError(f"V must be a callable V(state, target) -> float or None, got {type(V).__name__}")
    if exclude is not None and not callable(exclude):
        raise HauvTypeError(f"exclude must be a callable exclude(state, target) -> bool or None, "
                            f"got {type(exclude).__name__}")
    examples = count("max_examples", max_examples, 1, 10**7)
    seed = None if seed is None else check_seed(seed)
    lam = np.asarray(getattr(controller, "lam", PAPER_LAMBDA), dtype=float)
    phi = np.asarray(getattr(controller, "phi", PAPER_PHI), dtype=float)

    def in_layer(state, target) -> bool:
        return bool(np.any(np.abs(sliding_surface(state, target, lam)) < phi))

    skip = in_layer if exclude is None else exclude
    base = vehicles(uncertainty, nominal)

    @hypothesis.settings(max_examples=examples, deadline=None, database=None, derandomize=seed is not None,
                         suppress_health_check=list(hypothesis.HealthCheck))
    @hypothesis.given(states(envelope), targets(), base, currents(max_current))
    def check(offset, target, plant, current):
        state = offset + np.r_[target, 0.0, 0.0, 0.0]
        if skip(state, target):
            return
        if vehicle is not None and not is_own_law(controller):
            tau = controller.force(state, (target[0], target[1], math.degrees(target[2])), current, vehicle=nominal)
        else:
            tau = _force(controller, state, target, current)
        x_dot = Vehicle(plant).derivative(state, tau, current)
        lyap = (lambda x, g: sliding_lyapunov(x, g, plant, lam)) if V is None else V
        h = 1e-6
        v_dot = (float(lyap(state + h * x_dot, target)) - float(lyap(state - h * x_dot, target))) / (2 * h)
        if not v_dot < 0.0:
            raise AssertionError(
                f"V does not decrease under {controller!r}: dV/dt = {v_dot:.6g} at state {state.tolist()} "
                f"(x, y, psi rad, u, v, r), target {target.tolist()} (rad), current {current.tolist()} m/s, "
                f"true plant {plant!r}, "
                f"force {np.asarray(tau).tolist()}")

    if seed is not None:
        check = hypothesis.seed(seed)(check)
    check()


__all__ = ["states", "targets", "vehicles", "currents", "layouts", "faults", "sliding_surface", "sliding_lyapunov",
           "assert_lyapunov_decrease", "PAPER_LAMBDA", "PAPER_PHI"]
