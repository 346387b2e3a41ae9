"""Your own control law in every study: `Controller`, a Python base class whose `force` hauv
calls once per control step for a whole batch of vehicles, and `NativeController`, a compiled
function (a numba ``@cfunc``, a ctypes or cffi function pointer) the Rust kernel calls from its
worker threads without the GIL.

Both run wherever a built-in law runs (`hauv.simulate`, `hauv.monte_carlo`, `hauv.compare`,
`hauv.capability(method="simulate")`, the CLI): the same seeds give the same plants and
currents, so a comparison with the paper's law is run by run. Arrays are row-major, one row
per vehicle, SI units, angles in radians:

- ``state`` (n, 6): ``[x, y, psi, u, v, r]`` (earth-frame position and heading, body-frame
  velocities),
- ``target`` (n, 3): ``[x_d, y_d, psi_d]``,
- ``current`` (n, 2): the earth-frame current ``[V_x, V_y]`` the law is given (the true one),
- the answer ``tau`` (n, 3): the body-frame force ``[X, Y, N]`` the law commands.

Rows are independent runs: a law must compute row i from row i (and its own memory for
vehicle i) only, so that a run's numbers do not depend on which batch it was in, and results
stay bit-identical for any number of threads or chunking. A non-finite row fails its run
alone. A raise fails the call's whole batch; hauv then runs that batch again in halves, down
to single runs, so that only the runs whose law raises on their own are reported failed, as
for any thread count (a batch retried costs at most log2 of its size times its runs). Answering
NaN for the rows a law gives up on is cheaper: nothing is run twice. A ``KeyboardInterrupt``
(Ctrl-C) or ``SystemExit`` inside the law is not a failure of it: it stops the run and is raised
again once the run is over.
"""

from __future__ import annotations

import copy
import ctypes
import math
from typing import Any, Optional

import numpy as np

from .. import _hauv
from .._validate import HauvTypeError, ParameterError, count, flag, real, rows
from ..errors import ControllerError

#: The C signature of a `NativeController`'s function.
NATIVE_CONTROLLER_SIGNATURE = (
    "int32_t law(int64_t n, double t, const double *state, const double *target, "
    "const double *current, double *memory, double *tau, void *user)"
)

# The same signature as ctypes types (numba's cfunc.ctypes and ctypes pointers are checked
# against it), and as the cffi type string.
_ARGTYPES = ("int64", "double", "double*", "double*", "double*", "double*", "double*", "void*")
_RESTYPE = "int32"
_CFFI_TYPE = "int32_t(*)(int64_t, double, double *, double *, double *, double *, double *, void *)"
# More memory per vehicle than any observer or integral needs; it bounds the memory of a
# batch (64 vehicles x 8 bytes x this, per thread) far below what could fail to allocate.
MAX_MEMORY = 4096


class Controller:
    """Base class of your own station-keeping law, evaluated for a batch of vehicles at once.

    Subclass it and implement `force`; hauv calls it once per control step for every
    vehicle of a batch (never per vehicle), so write it with numpy operations over rows.
    A law with memory (an integral, an observer) keeps it per vehicle, (n, ...) arrays set
    up in `reset`, which hauv calls before each batch. Each batch evaluated concurrently
    gets its own deep copy of the law, so the memory of one batch never leaks into another.

    The law is given the true plant's state and the true current; its force goes through
    the thrust allocation and the thrusters like a built-in law's.

    Examples
    --------
    The PD law written over rows (it reproduces `hauv.PD()`):

    >>> import numpy as np, hauv
    >>> class MyPD(hauv.Controller):
    ...     def __init__(self, kp=(100.0, 100.0, 50.0), kd=(200.0, 200.0, 50.0)):
    ...         self.kp, self.kd = np.asarray(kp), np.asarray(kd)
    ...     def force(self, t, state, target, current):
    ...         psi = state[:, 2]
    ...         c, s = np.cos(psi), np.sin(psi)
    ...         e = target - state[:, :3]
    ...         e[:, 2] = np.arctan2(np.sin(e[:, 2]), np.cos(e[:, 2]))
    ...         u, v, r = state[:, 3], state[:, 4], state[:, 5]
    ...         de = -np.stack([c * u - s * v, s * u + c * v, r], axis=1)
    ...         w = self.kp * e + self.kd * de
    ...         return np.stack([c * w[:, 0] + s * w[:, 1], -s * w[:, 0] + c * w[:, 1], w[:, 2]], axis=1)
    >>> run = hauv.simulate(hauv.Scenario(duration=5.0), controller=MyPD())
    >>> ref = hauv.simulate(hauv.Scenario(duration=5.0), controller=hauv.PD())
    >>> bool(np.abs(run.state - ref.state).max() < 1e-9)
    True
    """

    def force(self, t: float, state: np.ndarray, target: np.ndarray, current: np.ndarray) -> np.ndarray:
        """The commanded body-frame force of every vehicle of the batch.

        Parameters
        ----------
        t : float
            Time of this control step, s.
        state : numpy.ndarray, shape (n, 6)
            ``[x, y, psi, u, v, r]`` of each vehicle (m, rad, m/s, rad/s).
        target : numpy.ndarray, shape (n, 3)
            ``[x_d, y_d, psi_d]`` (m, rad).
        current : numpy.ndarray, shape (n, 2)
            The earth-frame current (m/s) the law is given.

        Returns
        -------
        numpy.ndarray, shape (n, 3), float64
            ``[X, Y, N]`` (N, N, N m) in the body frame, finite.
        """
        raise NotImplementedError(f"{type(self).__name__} must implement force(t, state, target, current)")

    def reset(self, n: int, dt: float) -> None:
        """Set up the memory of a batch of `n` vehicles stepped every `dt` s, at its start.

        Called on the batch's own copy of the law before its first step. The default does
        nothing (a memoryless law).
        """

    def _spec(self) -> Any:
        """The core's handle on this law: it makes a fresh copy per batch."""
        return _hauv.BatchedLaw.python(_BatchMaker(self))


class _BatchMaker:
    """Called by the kernel for each batch: a deep copy of the law, reset for n vehicles;
    a picklable class (not a closure), so that a law can be sent to Dask workers."""

    def __init__(self, law: Controller):
        self.law = law

    def __call__(self, n: int, dt: float):
        law = copy.deepcopy(self.law)
        law.reset(n, dt)
        return law.force


def _ctype_name(t) -> str:
    """A ctypes type as a token of `_ARGTYPES`, or its repr if it is none of them."""
    if t is None:
        return "void"
    if isinstance(t, type) and issubclass(t, ctypes._Pointer):
        inner = _ctype_name(t._type_)
        return inner + "*"
    if t is ctypes.c_void_p:
        return "void*"
    if t is ctypes.c_double:
        return "double"
    for bits, signed in ((64, ctypes.c_int64), (32, ctypes.c_int32)):
        if isinstance(t, type) and issubclass(t, ctypes._SimpleCData) and t._type_ == signed._type_:
            return f"int{bits}"
        if t is signed:
            return f"int{bits}"
    return getattr(t, "__name__", repr(t))


def _ctypes_address(fn, what: str) -> int:
    """The address of a ctypes function pointer whose types are the signature's."""
    got = tuple(_ctype_name(a) for a in (fn.argtypes or ()))
    res = _ctype_name(fn.restype)
    if got != _ARGTYPES or res != _RESTYPE:
        raise HauvTypeError(f"function must have the signature {NATIVE_CONTROLLER_SIGNATURE}; {what} is "
                            f"{res}({', '.join(got)})")
    return ctypes.cast(fn, ctypes.c_void_p).value or 0


def _address(function, unsafe_address: bool) -> int:
    """The entry point of `function`, its signature checked where the object carries one."""
    if isinstance(function, bool):
        raise HauvTypeError("function must be a numba cfunc, a ctypes or cffi function pointer, got bool")
    if isinstance(function, (int, np.integer)):
        if not unsafe_address:
            raise HauvTypeError("function is a bare integer address, whose signature hauv cannot check; pass "
                                "a numba cfunc or a ctypes/cffi function pointer, or unsafe_address=True to "
                                f"assert that it is a {NATIVE_CONTROLLER_SIGNATURE}")
        address = int(function)
        if not 0 < address < 2**64:
            raise ParameterError(f"function = {address} is invalid: an address must be in (0, 2**64)")
        return address
    if type(function).__module__ == "numba.core.ccallback":  # a numba @cfunc
        return _ctypes_address(function.ctypes, "the cfunc's")
    if isinstance(function, ctypes._CFuncPtr):
        return _ctypes_address(function, "the function pointer's")
    if type(function).__module__ == "_cffi_backend":
        import cffi  # present: the object is one of its cdata

        ffi = cffi.FFI()
        got = ffi.getctype(ffi.typeof(function)).replace(" const", "").replace("const ", "")
        if got != _CFFI_TYPE:
            raise HauvTypeError(f"function must have the signature {NATIVE_CONTROLLER_SIGNATURE}; "
                                f"the cffi pointer is {got}")
        return int(ffi.cast("uintptr_t", function))
    raise HauvTypeError("function must be a numba cfunc, a ctypes or cffi function pointer (or an int with "
                        f"unsafe_address=True), got {type(function).__name__}")


class NativeController:
    """A compiled control law, called from the Rust kernel's worker threads without the GIL.

    Parameters
    ----------
    function : numba cfunc, ctypes or cffi function pointer
        The law, of the C signature `NATIVE_CONTROLLER_SIGNATURE`::

            int32_t law(int64_t n, double t, const double *state, const double *target,
                        const double *current, double *memory, double *tau, void *user)

        for ``n`` vehicles, row-major: state n x 6, target n x 3, current n x 2, memory
        n x `memory` doubles, tau n x 3 written by the law; units as for `hauv.Controller`.
        It returns 0, or anything else to fail the batch's runs at this step. It must be
        safe to call from several threads at once on different batches.
    memory : int, default 0
        Doubles of memory per vehicle, zeroed at the start of each run; the law's own.
    user_data : numpy.ndarray, optional
        A C-contiguous array whose data pointer is passed as ``user`` (NULL without); kept
        alive with this object.
    unsafe_address : bool, default False
        Accept `function` as a bare integer address, which hauv cannot check: you assert it
        has the signature.

    Examples
    --------
    >>> import numba, hauv
    >>> from numba import types
    >>> sig = types.int32(types.int64, types.float64, *[types.CPointer(types.float64)] * 5, types.voidptr)
    >>> @numba.cfunc(sig)
    ... def hold_still(n, t, state, target, current, memory, tau, user):
    ...     for i in range(3 * n):
    ...         tau[i] = 0.0
    ...     return 0
    >>> law = hauv.NativeController(hold_still)
    >>> float(abs(hauv.simulate(hauv.Scenario(duration=1.0), controller=law).tau).max())
    0.0
    """

    def __init__(self, function, memory: int = 0, user_data: Optional[np.ndarray] = None, *,
                 unsafe_address: bool = False):
        unsafe_address = flag("unsafe_address", unsafe_address)
        address = _address(function, unsafe_address)
        words = count("memory", memory, 0, MAX_MEMORY)
        if user_data is not None:
            if not isinstance(user_data, np.ndarray):
                raise HauvTypeError(f"user_data must be a numpy array or None, got {type(user_data).__name__}")
            if not user_data.flags.c_contiguous:
                raise ParameterError("user_data is invalid: must be C-contiguous (np.ascontiguousarray)")
        # Read-only attributes: the kernel holds the function's address and the data's pointer,
        # so neither may be replaced (and freed) while this object lives.
        object.__setattr__(self, "_state", (address, function, words, user_data))
        object.__setattr__(self, "_law", _hauv.BatchedLaw.native(address, words,
                                                                 0 if user_data is None else user_data.ctypes.data))

    def __setattr__(self, name, value):
        raise AttributeError(f"a hauv.NativeController is read-only: make a new one instead of setting {name!r}")

    @property
    def address(self) -> int:
        """The function's entry point."""
        return self._state[0]

    @property
    def function(self):
        """The function, kept alive for as long as the kernel may call it."""
        return self._state[1]

    @property
    def memory(self) -> int:
        """Doubles of memory per vehicle."""
        return self._state[2]

    @property
    def user_data(self) -> Optional[np.ndarray]:
        """The array whose data pointer the function receives (its values may be changed in
        place; it cannot be replaced)."""
        return self._state[3]

    def __repr__(self) -> str:
        name = getattr(self.function, "__name__", None) or getattr(getattr(self.function, "_pyfunc", None),
                                                                   "__name__", "function")
        return f"NativeController({name}, memory={self.memory})"

    def __reduce__(self):
        raise HauvTypeError("a hauv.NativeController is a function pointer in this process and cannot be pickled "
                            "(to run on Dask, build it on each worker)")

    def _spec(self) -> Any:
        return self._law


def evaluate(law, t: float, state, target, current, dt: float = 0.01) -> np.ndarray:
    """One call of a user law (`Controller` or `NativeController`) on a fresh batch of the
    rows given (arrays (n, 6), (n, 3), (n, 2) of finite numbers), as the kernel makes it, its
    memory at its start: the (n, 3) forces, or a ControllerError if the law fails or answers
    a force that is not finite (which fails a run in the kernel)."""
    if not isinstance(law, (Controller, NativeController)):
        raise HauvTypeError(f"law must be a hauv.Controller or a hauv.NativeController, got {type(law).__name__}")
    batch = [rows(name, v, cols) for name, v, cols in (("state", state, 6), ("target", target, 3),
                                                      ("current", current, 2))]
    t, dt = real("t", t), real("dt", dt)
    if not (math.isfinite(t) and math.isfinite(dt) and dt > 0):
        raise ParameterError(f"t = {t!r}, dt = {dt!r} is invalid: t must be finite and dt finite and > 0")
    tau = law._spec().evaluate(t, *batch, dt)
    bad = np.flatnonzero(~np.isfinite(tau).all(axis=1))
    if bad.size:
        raise ControllerError(f"the law's force is not finite for row {int(bad[0])}: {tau[bad[0]].tolist()}")
    return tau


def is_own_law(law) -> bool:
    """Whether `law` is a user's own (Python or native), not a built-in."""
    return isinstance(law, (Controller, NativeController))


__all__ = ["Controller", "NativeController", "NATIVE_CONTROLLER_SIGNATURE", "evaluate", "is_own_law"]
