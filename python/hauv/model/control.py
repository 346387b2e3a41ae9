"""Station-keeping control laws: the paper's sliding-mode controller, its PD baseline and
the super-twisting algorithm.

Each built-in law is defined once, in the Rust core (`crates/hauv_core/src/control/`): its
parameters, defaults, bounds, units and documentation. The classes here are built from that
definition (`_hauv.LAWS`): a frozen dataclass per law whose fields, defaults and docstring
come from the core, so the Python API, scenario files (`[controller]`) and the command line
cannot drift from it. Each can run in the package's simulator (`hauv.simulate`) or in a
caller's own loop via `force(...)`, which evaluates the law on the controller's nominal model.
"""

from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, Optional, Tuple, Union

import numpy as np

from .. import _hauv
from .._validate import HauvTypeError, ParameterError, angle_rad, finite_result, flag, instance, real, rows, vector
from ._described import Described, dataclass_transform, described
from .own_law import Controller, NativeController
from .vehicle import VehicleParams

#: Every built-in law's description from the core, by kind ("sliding_mode", "pd", ...).
LAWS: dict[str, dict] = {info["kind"]: info for info in _hauv.LAWS}


@functools.lru_cache(maxsize=64)
def _bound(law: "_Law", vehicle: VehicleParams) -> "_hauv.ControlLaw":
    # Laws and parameters are frozen dataclasses, so they are hashable and a cache key.
    return _hauv.ControlLaw(law._spec(), vehicle.to_list())


def _state_and_target(state, target) -> tuple[list, list]:
    """The state and the target (heading deg -> rad) as the core takes them, both headings
    within the angles double-precision trigonometry resolves."""
    x, t = vector("state", state, 6).tolist(), vector("target", target, 3).tolist()
    return [*x[:2], angle_rad("state heading psi", x[2]), *x[3:]], [t[0], t[1], angle_rad("target heading", math.radians(t[2]))]


def _is_batch(state) -> bool:
    """Whether `force` was given a batch of states: a 2-D array, or a list or tuple of rows
    (told apart without converting it, since a ragged list does not convert)."""
    if isinstance(state, np.ndarray):
        return state.ndim == 2
    return isinstance(state, (list, tuple)) and len(state) > 0 and isinstance(state[0], (list, tuple, np.ndarray))


# force()'s defaults, as objects its fast path recognises by identity (no check needed).
_ORIGIN = (0.0, 0.0, 0.0)
_STILL_WATER = (0.0, 0.0)


class _Law(Described):
    """What every built-in law shares: its fields from the core's definition (see
    `_builtin`), validation on construction, and evaluation in a caller's loop."""

    def _validate(self) -> None:
        # Kept: the law bound to the paper's vehicle, which force() uses every step of a
        # caller's loop. Not a dataclass field, so equality, hashing and repr ignore it.
        object.__setattr__(self, "_nominal", _hauv.ControlLaw(self._spec(), VehicleParams().to_list()))

    def __getstate__(self) -> dict:
        # The bound law is a Rust object that does not pickle; __setstate__ binds it again.
        return {k: v for k, v in self.__dict__.items() if k != "_nominal"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._validate()

    def bind(self, vehicle: Optional[VehicleParams] = None) -> "_hauv.ControlLaw":
        """The law bound to a nominal model (default: the paper's vehicle). Cached: a
        caller's loop calls `force` every step, and binding validates the model each time."""
        vehicle = VehicleParams() if vehicle is None else instance("vehicle", vehicle, VehicleParams,
                                                                    "a hauv.VehicleParams or None")
        return _bound(self, vehicle)

    def force(self, state, target=_ORIGIN, current=_STILL_WATER, vehicle: Optional[VehicleParams] = None,
              integral=None) -> np.ndarray:
        """Commanded body force tau = [X, Y, N] for state [x, y, psi, u, v, r] (psi in rad),
        target (x m, y m, heading deg) and the measured earth-frame current (vx, vy) m/s.
        integral: the law's integral state (the offset-free sliding mode's z, the
        super-twisting law's w; see `integrate`; default zeros, the state it starts from).
        Fastest with float64 numpy arrays on the nominal vehicle: those are read in place
        and checked in Rust; anything else goes through the checks below.

        A batch: `state` (n, 6), `target` (3,) or (n, 3), `current` (2,) or (n, 2) give the
        (n, 3) forces, each row the single-vehicle force to the bit (what a `hauv.Plant`
        loop calls every step); a batch's law memory starts at zero (no `integral`)."""
        if vehicle is None:
            tau = self._nominal.force_fast(state, None if target is _ORIGIN else target,
                                           None if current is _STILL_WATER else current, integral)
            if tau is not None:
                return tau
        if _is_batch(state):
            return self._force_rows(state, target, current, vehicle, integral)
        law = self.bind(vehicle)
        x, t = _state_and_target(state, target)
        z = None if integral is None else vector("integral", integral, 3).tolist()
        return finite_result("force", law.force(x, t, vector("current", current, 2).tolist(), z),
                             "state, target, current and integral")

    def _force_rows(self, state, target, current, vehicle, integral) -> np.ndarray:
        """`force` for a batch: state (n, 6); target (3,) or (n, 3) with headings in degrees;
        current (2,) or (n, 2). Each row is the single-vehicle force to the bit."""
        if integral is not None:
            raise ParameterError("integral is for one vehicle's force; a batch's laws start from zero memory "
                                 "(hauv.Plant.rollout steps a law with memory)")
        x = rows("state", state, 6, finite=False)
        n = x.shape[0]
        return self.bind(vehicle).force_rows(x, rows("target", target, 3, n, repeat=True, finite=False),
                                              rows("current", current, 2, n, repeat=True, finite=False))

    def integrate(self, integral, state, target=(0.0, 0.0, 0.0), dt: float = 0.01, saturated: bool = False) -> np.ndarray:
        """The law's integral state after one control step of dt s at `state`, as the kernel
        steps it: the offset-free sliding mode's z + e dt, the super-twisting law's
        w + k2 sign(s) dt; held if `saturated` (the thrusters could not deliver the step's
        force). For laws without one (the paper's sliding mode, PD) it stays as it is."""
        d = real("dt", dt)
        if not (d > 0.0 and math.isfinite(d)):
            raise ParameterError(f"dt = {dt!r} is invalid: must be finite and > 0")
        x, t = _state_and_target(state, target)
        z = vector("integral", integral, 3).tolist()
        return np.array(self._nominal.integrate(z, x, t, d, flag("saturated", saturated)))


@dataclass_transform(frozen_default=True)
def _builtin(kind: str):
    """Class decorator: the built-in law `kind` as a frozen dataclass whose fields,
    defaults and docstring come from the core's definition (`described`)."""
    return described(LAWS[kind])


def law_class(kind: str) -> type:
    """The built-in law class of a kind or short name ("sliding_mode" or "smc", ...)."""
    for info in LAWS.values():
        if kind in (info["kind"], info["short"]):
            return _CLASSES[info["kind"]]
    raise ParameterError(f"unknown controller {kind!r}; allowed: "
                         + ", ".join(f"{i['kind']!r} ({i['short']!r})" for i in LAWS.values()))


@_builtin("sliding_mode")
class SlidingMode(_Law):
    """`offset_free=True` uses the integral sliding surface s = e_dot + 2 Lambda e + Lambda^2 z
    with z = int e dt, which removes the steady offset an unmeasured, slowly varying current
    leaves inside the boundary layer. Why it is stable: V = 1/2 s^T M_E s obeys the same
    V_dot = -sigma^T D sigma - s^T beta sat(s/phi) as the paper's law (only eta_r_dot and
    its derivative change, consistently), so s reaches and stays in the boundary layer; on
    s = 0 each axis obeys z'' + 2 Lambda z' + Lambda^2 z = 0 (both poles at -Lambda), and at
    rest inside the layer e = z' = 0 whatever constant force z then balances. Anti-windup:
    z holds on steps whose force the allocator could not deliver (conditional integration).
    In a run z lives per run in the kernel and starts at zero; in your own loop keep it
    yourself: z = law.integrate(z, state, target, dt, saturated) after each step, z = zeros
    to reset, and pass it as force(..., integral=z).

    Examples
    --------
    >>> import hauv
    >>> law = hauv.SlidingMode(lam=(5.0, 5.0, 8.0))
    >>> law.force([0.1, 0.0, 0.0, 0.0, 0.0, 0.0]).shape
    (3,)
    """
    if TYPE_CHECKING:  # the core's fields, for type checkers: written by scripts/gen_fields.py
        lam: Tuple[float, float, float] = (7.0, 7.0, 10.0)
        beta: Tuple[float, float, float] = (0.5, 0.5, 0.5)
        phi: Tuple[float, float, float] = (0.1, 0.1, 0.1)
        current_feedforward: bool = True
        offset_free: bool = False
    # (end of the core's fields)

    def lyapunov(self, state, target=(0.0, 0.0, 0.0), vehicle: Optional[VehicleParams] = None,
                 integral=None) -> float:
        """V = 1/2 s^T M_E s of the stability proof (paper Eq. 48) on `vehicle`'s model
        (default the nominal one); integral: the offset-free law's z."""
        law = self.bind(vehicle)
        z = None if integral is None else vector("integral", integral, 3).tolist()
        return finite_result("lyapunov", law.lyapunov(*_state_and_target(state, target), z),
                             "state, target and integral")

    def lyapunov_along(self, run, vehicle: Optional[VehicleParams] = None) -> np.ndarray:
        """V = 1/2 s^T M_E s at every sample of a hauv.Run of this law (n + 1,), on
        `vehicle`'s M (default the run's nominal vehicle; give the true plant's to follow
        the proof's V). The offset-free law's integral is replayed from the run as the
        kernel stepped it (held on steps whose allocated force missed the command)."""
        # A Run is recognised by what it holds: the model layer imports no results.
        if not all(hasattr(run, a) for a in ("state", "tau", "thrust", "scenario", "controller")):
            raise HauvTypeError(f"run must be a hauv.Run, got {type(run).__name__}")
        if run.controller != self:
            raise ParameterError(f"run was made by {run.controller!r}, not by this law")
        vehicle = run.scenario.vehicle if vehicle is None else vehicle
        sc, T = run.scenario, run.scenario.thrusters.matrix()
        z, out = np.zeros(3), np.empty(len(run.state))
        for k, x in enumerate(run.state):
            out[k] = self.lyapunov(x, sc.target, vehicle=vehicle, integral=z)
            if self.offset_free and k < len(run.tau):
                tau = run.tau[k]
                # The kernel's test of a step it could not deliver (the core's SATURATED_RTOL).
                missed = bool(np.any(np.abs(T @ run.thrust[k] - tau) > _hauv.SATURATED_RTOL * (1 + np.abs(tau))))
                z = self.integrate(z, x, sc.target, sc.dt, saturated=missed)
        return out


@_builtin("pd")
class PD(_Law):
    """Examples
    --------
    >>> import hauv
    >>> hauv.PD(kp=50.0).kp
    (50.0, 50.0, 50.0)
    """
    if TYPE_CHECKING:  # the core's fields, for type checkers: written by scripts/gen_fields.py
        kp: Tuple[float, float, float] = (100.0, 100.0, 50.0)
        kd: Tuple[float, float, float] = (200.0, 200.0, 50.0)
    # (end of the core's fields)


@_builtin("super_twisting")
class SuperTwisting(_Law):
    """Examples
    --------
    >>> import hauv
    >>> run = hauv.simulate(hauv.Scenario(duration=2.0), hauv.SuperTwisting(), seed=0)
    >>> run.diverged
    False
    """
    if TYPE_CHECKING:  # the core's fields, for type checkers: written by scripts/gen_fields.py
        lam: Tuple[float, float, float] = (7.0, 7.0, 10.0)
        k1: Tuple[float, float, float] = (30.0, 30.0, 8.0)
        k2: Tuple[float, float, float] = (50.0, 50.0, 10.0)
        current_feedforward: bool = True
    # (end of the core's fields)


_CLASSES = {cls._info["kind"]: cls for cls in (SlidingMode, PD, SuperTwisting)}
if set(_CLASSES) != set(LAWS):  # a law registered in the core but given no class here
    raise RuntimeError(f"hauv.model.control has no class for the core's laws {sorted(set(LAWS) - set(_CLASSES))}")

#: The base class of the built-in laws.
BuiltinLaw = _Law
#: What every study accepts as its law: a built-in one, or a user's own (Python or native).
LAW_TYPES = (_Law, Controller, NativeController)
#: The type of a study's law, for annotations.
Law = Union[_Law, Controller, NativeController]
#: How error messages name the laws a function accepts.
LAW_NAMES = (", ".join(f"hauv.{cls.__name__}" for cls in _CLASSES.values())
             + ", a hauv.Controller subclass or a hauv.NativeController")
