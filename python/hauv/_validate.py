"""Argument checks shared by the public classes: shapes and finiteness at the boundary,
with messages that name the argument. Range checks live in the Rust core."""

from __future__ import annotations

import difflib
import functools
import inspect
import math
from typing import Any, Optional

import numpy as np

from .errors import ChoiceError, HauvError, HauvTypeError, ParameterError, ShapeError  # noqa: F401  (re-exported)


# numpy counts booleans and time spans among its integers; neither is a number of ours.
_NOT_NUMBERS = (bool, np.bool_, np.timedelta64, np.datetime64)


def shown(value: Any) -> str:
    """A value as an error message shows it: a whole number beyond 1e16 in exponent form
    (10**300 would print as 301 digits), anything else as its repr."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool) and abs(int(value)) >= 10**16:
        digits = len(str(abs(int(value))))
        return f"{int(value) / 10 ** (digits - 1):.3f}e{digits - 1}" if digits < 400 else f"a {digits}-digit integer"
    return repr(value)


def real(name: str, value: Any) -> float:
    """A real number as a float. Booleans, strings, complex numbers, times and other objects
    are refused rather than converted (True is not 1.0 N, "100" is not 100 N)."""
    if isinstance(value, _NOT_NUMBERS) or not isinstance(
            value, (int, float, np.integer, np.floating)):
        raise HauvTypeError(f"{name} = {value!r} is invalid: must be a real number, got {type(value).__name__}")
    try:
        return float(value)
    except OverflowError as exc:  # an int beyond 1.8e308
        raise ParameterError(f"{name} = {shown(value)} is invalid: beyond the range of a double") from exc


def flag(name: str, value: Any) -> bool:
    """A boolean, and only a boolean: bool("no") is True, so strings are refused."""
    if not isinstance(value, (bool, np.bool_)):
        raise HauvTypeError(f"{name} = {value!r} is invalid: must be True or False, got {type(value).__name__}")
    return bool(value)


def instance(name: str, value: Any, kind, what: str):
    """`value` itself if it is a `kind` (a class or a tuple of classes), else a HauvTypeError
    naming `name` and what belongs there (`what`, e.g. "a hauv.Scenario")."""
    if not isinstance(value, kind):
        raise HauvTypeError(f"{name} must be {what}, got {type(value).__name__}")
    return value


def choice(name: str, value: Any, allowed) -> str:
    """`value` if it is one of the names `allowed`: a HauvTypeError for a value that is no
    string, a ChoiceError for a string that is not one of them."""
    shown = ", ".join(map(repr, allowed))
    if not isinstance(value, str):
        raise HauvTypeError(f"{name} must be one of {shown}, got {type(value).__name__}")
    if value not in allowed:
        raise ChoiceError(f"unknown {name} {value!r}; allowed: {shown}")
    return value


def optional_real(name: str, value: Any) -> Optional[float]:
    return None if value is None else real(name, value)


def index(name: str, value: Any) -> int:
    """A whole number (not a bool, not a float that happens to be whole)."""
    if isinstance(value, _NOT_NUMBERS) or not isinstance(value, (int, np.integer)):
        raise HauvTypeError(f"{name} = {value!r} is invalid: must be an integer, got {type(value).__name__}")
    if not 0 <= int(value) < 2**32:
        raise ParameterError(f"{name} = {shown(value)} is invalid: must be an index in [0, 2**32)")
    return int(value)


def _leaves(value: Any):
    """The scalars of a nested list/tuple (or of an object array)."""
    if isinstance(value, (list, tuple)):
        for v in value:
            yield from _leaves(v)
    elif isinstance(value, np.ndarray) and value.dtype.kind == "O":
        yield from (x for x in value.ravel())
    elif isinstance(value, np.ndarray):
        return
    else:
        yield value


def _real_array(name: str, value: Any) -> np.ndarray:
    """`value` as a float array, refusing what is not made of real numbers: booleans,
    strings, complex numbers, datetimes and other objects (numpy would turn True into 1.0,
    "100" into 100.0, drop an imaginary part, or count nanoseconds)."""
    if isinstance(value, (str, bytes)):
        raise HauvTypeError(f"{name} = {value!r} is invalid: must be real numbers, got a string")
    # Each leaf of a list, before numpy reads it: numpy absorbs a boolean among integers
    # ([1, True, 3] is an int array) and calls a dict among numbers a ragged shape.
    nested = isinstance(value, (list, tuple))
    if nested:
        for x in _leaves(value):
            real(name, x)
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:  # ragged nesting
        raise ShapeError(f"{name} = {value!r} is invalid: must be an array of real numbers") from exc
    if raw.dtype.kind == "O" and not nested:  # an object array, or an object that is no number
        for x in _leaves(value):
            real(name, x)
    # Arrays nested in a list are not leaves: their dtype speaks for them (a complex one too).
    if raw.dtype.kind not in "iufO":
        raise HauvTypeError(f"{name} = {value!r} is invalid: must be real numbers, got {raw.dtype} values")
    try:
        return raw.astype(float)
    except OverflowError as exc:
        raise ParameterError(f"{name} = {shown(value)} is invalid: beyond the range of a double") from exc


def vector(name: str, value: Any, n: int) -> np.ndarray:
    """`value` as a float array of shape (n,), or a ShapeError/ParameterError/HauvTypeError
    naming `name`."""
    arr = _real_array(name, value)
    if arr.shape != (n,):
        raise ShapeError(f"{name} must have shape ({n},), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} = {arr.tolist()} is invalid: every component must be finite")
    return arr


def rows(name: str, value: Any, width: int, n: Optional[int] = None, *, repeat: bool = False,
         finite: bool = True) -> np.ndarray:
    """`value` as a C-contiguous float64 (n, width) array, one row per vehicle: the batched
    entry points' one check.

    A bool, complex or string array is refused, not converted; so are an empty batch and a
    ragged list. `n` None takes any number of rows; with `repeat`, a (width,) row stands for
    each of n. With `finite`, a row that is not finite is refused and named. A float64 array
    that is already C-contiguous and aligned is returned as it is (no copy: a plant's step
    reads it)."""
    if isinstance(value, np.ndarray) and value.dtype.kind in "fiu":
        a = value
    else:
        a = _real_array(name, value)
    if repeat and n is not None and a.shape == (width,):
        a = np.broadcast_to(a, (n, width))
    if a.ndim != 2 or a.shape[1] != width or (n is not None and a.shape[0] != n):
        rows_wanted = "n" if n is None else str(n)
        want = f"({rows_wanted}, {width})" + (f" or ({width},)" if repeat else "")
        raise ShapeError(f"{name} must have shape {want}, got {a.shape}")
    if a.shape[0] == 0:
        raise ShapeError(f"{name} must have at least one row, got shape {a.shape}")
    # Aligned too: the core reads it as a slice of f64 (an array unpickled from a Dask frame
    # may sit at any byte offset).
    a = np.require(a, dtype=np.float64, requirements=["C", "A"])
    # The sum first: it is finite whenever every entry is (unless it overflows, which the
    # entrywise check then clears), and it reads the rows without a temporary per entry.
    if finite and not math.isfinite(a.sum()) and not np.isfinite(a).all():
        bad = np.flatnonzero(~np.isfinite(a).all(axis=1))
        raise ParameterError(f"{name} is invalid: rows {bad[:10].tolist()}{' ...' if bad.size > 10 else ''} "
                             "are not finite")
    return a


def triple(name: str, value: Any) -> tuple[float, float, float]:
    """A per-axis gain: a scalar applies to every axis."""
    arr = _real_array(name, value)
    if arr.ndim == 0:
        arr = np.repeat(arr, 3)
    a = vector(name, arr, 3)
    return (float(a[0]), float(a[1]), float(a[2]))


# The core's bound on angles (crates/hauv_core/src/error.rs, MAX_ANGLE): beyond it an angle's
# floating-point spacing exceeds 1e-10 rad and its sine and cosine mean less and less.
MAX_ANGLE_RAD = 1e6


def angle_rad(name: str, value: float) -> float:
    """A finite angle in radians within MAX_ANGLE_RAD."""
    if not (math.isfinite(value) and abs(value) <= MAX_ANGLE_RAD):
        raise ParameterError(f"{name} = {value!r} rad is invalid: angles must be finite with |angle| <= 1e6 rad "
                             "(5.7e7 deg), where double-precision trigonometry still resolves 1e-10 rad")
    return value


def angle_deg(name: str, value: float) -> float:
    """A finite angle in degrees within the core's bound (MAX_ANGLE_RAD), named in degrees."""
    if not (math.isfinite(value) and abs(math.radians(value)) <= MAX_ANGLE_RAD):
        raise ParameterError(f"{name} = {value!r} deg is invalid: angles must be finite with |angle| <= 5.7e7 deg "
                             "(1e6 rad), where double-precision trigonometry still resolves 1e-10 rad")
    return value


def finite_result(name: str, value, inputs: str):
    """value (a float or an array) if every entry is finite; an input so large that the
    answer overflows is refused rather than answered with inf or NaN."""
    if not np.all(np.isfinite(value)):
        raise ParameterError(f"{name} overflowed for these {inputs}: they are too large for double precision")
    return value


def count(name: str, value: Any, minimum: int, maximum: Optional[int] = None) -> int:
    """A whole number in [minimum, maximum]: a HauvTypeError for another kind of value
    (a bool, a float, a string), a ParameterError for one out of range."""
    allowed = f"an integer >= {minimum}" if maximum is None else f"an integer in [{minimum}, {maximum}]"
    if isinstance(value, _NOT_NUMBERS) or not isinstance(value, (int, np.integer)):
        raise HauvTypeError(f"{name} = {value!r} is invalid: must be {allowed}, got {type(value).__name__}")
    if int(value) < minimum or (maximum is not None and int(value) > maximum):
        raise ParameterError(f"{name} = {shown(value)} is invalid: must be {allowed}")
    return int(value)


def seed(value: Any) -> int:
    if isinstance(value, _NOT_NUMBERS) or not isinstance(value, (int, np.integer)):
        raise HauvTypeError(f"seed = {value!r} is invalid: must be an integer in [0, 2**64), got {type(value).__name__}")
    v = int(value)
    if not 0 <= v < 2**64:
        raise ParameterError(f"seed = {shown(v)} is invalid: must be an integer in [0, 2**64)")
    return v


def keywords_checked(cls):
    """Class decorator for a dataclass: a misspelt keyword (`Scenario(durtion=60)`,
    `PD(kpp=1)`) raises a HauvTypeError that suggests the field meant (the dataclass's own
    TypeError suggests nothing). Apply it outside `@dataclass`."""
    init = cls.__init__
    params = inspect.signature(init).parameters
    names = [n for n, p in params.items() if n != "self" and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    required = [n for n in names if params[n].default is inspect.Parameter.empty]

    @functools.wraps(init)
    def __init__(self, *args, **kwargs):
        if len(args) > len(names):
            raise HauvTypeError(f"{cls.__name__} takes at most {len(names)} arguments ({', '.join(names)}), "
                                f"got {len(args)}")
        for key in names[:len(args)]:
            if key in kwargs:
                raise HauvTypeError(f"{cls.__name__} got {key!r} twice: by position and by keyword")
        for key in kwargs:
            if key not in names:
                close = difflib.get_close_matches(key, names, n=1)
                hint = f"; did you mean {close[0]!r}?" if close else ""
                raise HauvTypeError(f"{cls.__name__} has no parameter {key!r}{hint} (parameters: {', '.join(names)})")
        missing = [n for n in required[len(args):] if n not in kwargs]
        if missing:
            raise HauvTypeError(f"{cls.__name__} needs {', '.join(required)}; missing: {', '.join(missing)}")
        init(self, *args, **kwargs)

    cls.__init__ = __init__
    return cls
