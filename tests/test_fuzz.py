"""Fuzz suite for the one rule every public entry of hauv follows.

An entry (a function, a constructor or method of a class in hauv.__all__, hauv.config's
load/apply, Scenario.from_toml) either returns a correct answer, or raises a hauv.HauvError
that is a TypeError (a value of the wrong kind: a bool, string, complex number, None,
datetime, container or object where a number, flag, choice or hauv object belongs) or a
ValueError (a value of the right kind that is not allowed), and the message names the
parameter. Never an abort, a hang, another exception (AttributeError, OverflowError,
KeyError, IndexError, ZeroDivisionError, pyo3's PanicException, a plain TypeError that is no
HauvError), a silent coercion (a value of the wrong kind accepted) or a quietly wrong answer
(NaN from finite input, a heading that does not behave as an angle, an option ignored).
The command line: exit 0 on good input; exit 2 with one error line (argparse's, or
"error: ...") naming the option on bad input; never a traceback.

Layout of this file:
  1. value pools ("anything a user might pass") and `kind_of`, which says whether a value
     is of the right kind for a parameter, of the wrong kind, or invalid;
  2. `check_rule`, the rule as one assertion, and the checks that an answer is correct
     (`check_run`, `check_allocation`, `check_mc`, ...);
  3. strategies for valid arguments and ENTRIES, one per public callable: its parameters'
     kinds, valid arguments and answer check. `test_entry` calls each with valid arguments,
     or with exactly one argument replaced by anything;
  4. properties across arguments: headings and directions are angles;
  5. scenario files: generated TOML, one value or key changed;
  6. the command line, in process (hauv.cli.main) and in a subprocess;
  7. regressions for known problem classes (plain pytest).

Judgement calls (where the rule needed reading):
  - "wrong kind" (a TypeError is required): bool/str/bytes/None/complex/datetime/timedelta,
    containers or objects where a number belongs; a non-bool where a flag belongs; a non-str
    where a choice belongs; a scalar, dict or set where a pair or sequence belongs; anything
    not an instance where a hauv object belongs. Fractions, Decimals and 0-d numeric arrays
    may be accepted (as float(value)) or refused. A wrong shape or a non-finite number is a
    wrong value (any HauvError). Values inside a scenario file are judged as file content:
    any HauvError naming the key (or the file) will do.
  - An accepted value must be used: stored as float(value), headings and directions act
    as angles modulo 360, metrics are those of the returned trajectory, an option that has
    no effect (e.g. --format without --out) is refused.
  - hauv.config.load on a path it cannot read raises OSError today; the rule's letter asks
    for a HauvError (test_config_load_unreadable_path; the CLI already exits 2).
  - hauv.capability (in __all__ since this file was begun) is fuzzed with method="static"
    only; "simulate" runs a Monte Carlo per probe.

The `ci` profile (default, tests/conftest.py) runs in under a minute;
HYPOTHESIS_PROFILE=deep runs 3000 examples per test.
"""

from __future__ import annotations

import atexit
import contextlib
import dataclasses
import datetime
import decimal
import fractions
import io
import json
import math
import os
import pickle
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, Optional

import numpy as np
import pytest
from hypothesis import assume, given, note
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

import hauv
from hauv import cli
from hauv import io as hconfig
from hauv.model.control import Controller

NAN, INF = math.nan, math.inf
ROOT = Path(tempfile.mkdtemp(prefix="hauv-fuzz-"))
atexit.register(shutil.rmtree, ROOT, ignore_errors=True)
CALL_TIMEOUT_S = 30.0
# Above this many steps an accepted scenario is not simulated here (it would be slow, not wrong).
MAX_CHECKED_STEPS = 20_000

# ------------------------------------------------------------------------------------------
# 1. Value pools and their classification
# ------------------------------------------------------------------------------------------


class StrLike:
    """str() of it is a valid choice: accepting it is a silent coercion."""

    def __init__(self, s: str = "exact") -> None:
        self.s = s

    def __str__(self) -> str:
        return self.s

    def __repr__(self) -> str:
        return f"StrLike({self.s!r})"


class FloatLike:
    """float(), int() and operator.index() work on it, but it is no number."""

    def __float__(self) -> float:
        return 1.0

    def __int__(self) -> int:
        return 1

    def __index__(self) -> int:
        return 1

    def __repr__(self) -> str:
        return "FloatLike()"


class Opaque:
    def __repr__(self) -> str:
        return "Opaque()"


FLOAT_EDGES = [NAN, INF, -INF, 0.0, -0.0, 5e-324, 2.2e-308, 1e-300, 1e-12, 1e-6, -1e-12, -1.0, 0.5, 1.0, 2.0,
               1e6, 1e16, 1e20, 1e300, -1e300, 1.7976931348623157e308, -1.7976931348623157e308]
INT_EDGES = [0, 1, 2, 3, -1, -2**31, 2**31, 2**32, 2**53 + 1, 2**63, 2**64 - 1, 2**64, -2**64, 10**30, 2**1100,
             -2**1100]
WRONG_SCALARS = [True, False, np.bool_(True), np.bool_(False), "", "10", "1e3", "nan", "inf", " 5 ", "abc",
                 "exact", "paper", "0x10", b"10", 1j, 1 + 0j, complex(NAN, 0), np.complex128(1), None, {},
                 {"a": 1.0}, set(), frozenset({1.0}), Opaque(), Ellipsis, datetime.date(2020, 1, 1),
                 datetime.timedelta(seconds=1), np.datetime64("2020-01-01"), np.timedelta64(1, "s"),
                 np.str_("10"), Path("x"), FloatLike(), StrLike(), len, hauv.Scenario]
# Real numbers of other types: accepting them as float(value) and refusing them are both fine.
GREY_SCALARS = [fractions.Fraction(1, 3), decimal.Decimal("0.1"), decimal.Decimal("NaN"), np.array(0.5),
                np.array(7), np.array(NAN)]
NUMPY_REALS = [np.float32(0.1), np.float32(NAN), np.float16(65504), np.float16(INF), np.int8(-1), np.int64(3),
               np.uint64(2**64 - 1), np.longdouble(10) ** 400, np.float64(1e300)]

floats_any = st.one_of(st.sampled_from(FLOAT_EDGES), st.floats())
ints_any = st.one_of(st.sampled_from(INT_EDGES), st.integers())
wrong_scalars = st.sampled_from(WRONG_SCALARS)
grey_scalars = st.sampled_from(GREY_SCALARS)
numpy_reals = st.sampled_from(NUMPY_REALS)
any_scalar = st.one_of(floats_any, ints_any, wrong_scalars, grey_scalars, numpy_reals)

ODD_ARRAYS = [np.zeros(3, complex), np.ones(3, bool), np.array(["1", "2", "3"]), np.array([1.0, 2.0, 3.0], dtype=object),
              np.array([None] * 3, dtype=object), np.array(["2020-01-01"] * 3, dtype="datetime64[D]"),
              np.array([1, 2, 3], dtype="timedelta64[s]"), np.zeros((3, 1)), np.zeros((1, 3)), np.zeros(0),
              np.zeros((2, 3)), np.zeros((3, 3)), np.full(3, NAN), np.full(3, INF), np.array(1.0),
              np.full(3, 1e300), np.arange(3, dtype=np.int8), np.full(3, 2**64 - 1, dtype=np.uint64), np.zeros(2),
              np.zeros(4), np.zeros(6), np.zeros(8), np.zeros(13)]
odd_arrays = st.one_of(
    st.sampled_from(ODD_ARRAYS),
    hnp.arrays(dtype=st.sampled_from([np.dtype(t) for t in ("f8", "f4", "i8", "u1", "?", "c16", "<U3", "M8[s]", "m8[s]")]),
               shape=hnp.array_shapes(min_dims=0, max_dims=2, min_side=0, max_side=7)),
)
lists_any = st.one_of(
    st.lists(st.one_of(floats_any, ints_any), max_size=9),
    st.lists(any_scalar, min_size=1, max_size=4),
    st.lists(st.lists(st.floats(-1, 1), max_size=3), max_size=3),
    st.sampled_from([[[1.0, 2.0], [3.0]], [1.0, [2.0], 3.0], [[0.0, 0.0, 0.0]], [], [[]], (0.0,), (1.0, 2.0, 3.0, 4.0)]),
    st.lists(st.floats(-1, 1), max_size=9).map(tuple),
)
containers_any = st.one_of(
    st.dictionaries(st.text(max_size=3), st.floats(), max_size=3),
    st.sets(st.floats(-1, 1), max_size=3),
    st.builds(lambda: (x for x in (0.0, 0.0, 0.0))),
    st.builds(range, st.integers(0, 8)),
)
ANY = st.one_of(any_scalar, odd_arrays, lists_any, containers_any)


@dataclass(frozen=True)
class K:
    """The kind of a parameter. base: real, int, bool, choice, vec, triple, pair, bounds,
    inst, seq, ctrl_map, mapping, any."""

    base: str
    optional: bool = False
    n: int = 0
    lo: Optional[int] = None
    hi: Optional[int] = None
    choices: tuple = ()
    cls: Any = None
    count: tuple = (0, 10**9)  # seq: allowed number of items


REAL, OPT_REAL, BOOL = K("real"), K("real", optional=True), K("bool")
TRIPLE = K("triple", n=3)
# RandomFault's known_after: a delay, a (lo, hi) range of them, or None.
OPT_DRAWN = K("real_or_pair", optional=True)


def VEC(n, optional=False):
    return K("vec", optional=optional, n=n)


def INT(lo=None, hi=None, optional=False):
    return K("int", optional=optional, lo=lo, hi=hi)


def INST(cls, optional=False):
    return K("inst", optional=optional, cls=cls)


def is_bool(v) -> bool:
    return isinstance(v, (bool, np.bool_))


def is_real(v) -> bool:
    # np.timedelta64 is an np.signedinteger, but a duration is no plain number.
    return isinstance(v, (int, float, np.integer, np.floating)) and not is_bool(v) and not isinstance(v, np.timedelta64)


def is_int(v) -> bool:
    return isinstance(v, (int, np.integer)) and not is_bool(v) and not isinstance(v, np.timedelta64)


def is_grey(v) -> bool:
    return isinstance(v, (fractions.Fraction, decimal.Decimal)) or (
        isinstance(v, np.ndarray) and v.ndim == 0 and v.dtype.kind in "iuf")


def as_float(v) -> Optional[float]:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return float(v)
    except (OverflowError, ValueError, TypeError):
        return None


_ORDER = {"ok": 0, "grey": 1, "value": 2, "type": 3}


def _worst(verdicts, default="ok"):
    return max(verdicts, key=_ORDER.get, default=default)


def leaves_kind(value) -> str:
    """'ok' when value is made of real numbers only (any nesting, any shape), 'type' when some
    part is of the wrong kind, 'grey' for Fractions/Decimals."""
    if isinstance(value, (str, bytes)):
        return "type"
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "iuf":
            return "ok"
        if value.dtype.kind == "O":
            return _worst(leaves_kind(x) for x in value.ravel())
        return "type"
    if isinstance(value, (list, tuple)):
        return _worst(leaves_kind(x) for x in value)
    if isinstance(value, range):
        return "ok"
    if is_real(value):
        return "ok"
    if is_grey(value):
        return "grey"
    return "type"


def array_kind(value, shapes) -> str:
    v = leaves_kind(value)
    if v != "ok":
        return v
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            arr = np.asarray(value, dtype=float)
    except (ValueError, TypeError, OverflowError):
        return "value"
    if arr.shape not in shapes or not np.all(np.isfinite(arr)):
        return "value"
    return "ok"


def kind_of(value, k: K) -> str:
    """'ok' (right kind and, as far as the kind says, valid), 'grey' (either answer is fine),
    'value' (right kind, invalid: must be refused) or 'type' (wrong kind: must be refused
    with a TypeError)."""
    if k.optional and value is None:
        return "ok"
    b = k.base
    if b == "any":
        return "grey"
    if b == "real_or_pair":  # a number, or a (lo, hi) range to draw from
        return kind_of(value, K("pair") if isinstance(value, (list, tuple, np.ndarray)) else REAL)
    if b == "real":
        if is_real(value):
            f = as_float(value)
            return "ok" if f is not None and math.isfinite(f) else "value"
        return "grey" if is_grey(value) else "type"
    if b == "int":
        if is_int(value):
            v = int(value)
            return "value" if (k.lo is not None and v < k.lo) or (k.hi is not None and v > k.hi) else "ok"
        return "grey" if is_grey(value) else "type"
    if b == "bool":
        return "ok" if is_bool(value) else "type"
    if b == "choice":
        if not isinstance(value, str):
            return "type"
        return "ok" if value in k.choices else "value"
    if b == "vec":
        return array_kind(value, [(k.n,)])
    if b == "triple":
        return array_kind(value, [(), (3,)])
    if b == "pair":
        if isinstance(value, (dict, set, frozenset, str, bytes)):
            return "type"
        if not isinstance(value, (list, tuple, np.ndarray)):
            return "grey" if hasattr(value, "__iter__") else "type"
        return array_kind(value, [(2,)])
    if b == "bounds":
        if isinstance(value, (dict, set, frozenset, str, bytes)):
            return "type"
        if not isinstance(value, (list, tuple, np.ndarray)):
            return "grey" if hasattr(value, "__iter__") else "type"
        if isinstance(value, np.ndarray) and value.dtype.kind not in "iufO":
            return "type"
        if isinstance(value, np.ndarray) and value.ndim == 0:
            return "value"
        if len(value) != 2:
            return _worst([leaves_kind(value), "value"])
        return _worst(kind_of(x, VEC(k.n)) for x in value)
    if b == "inst":
        return "ok" if isinstance(value, k.cls) else "type"
    if b == "seq":
        if isinstance(value, (str, bytes, dict, k.cls)) or not hasattr(value, "__iter__"):
            return "type"
        if isinstance(value, (list, tuple)):
            if not all(isinstance(x, k.cls) for x in value):
                return "type"
            return "ok" if k.count[0] <= len(value) <= k.count[1] else "value"
        return "grey"  # sets, generators, arrays: not inspected (a generator would be used up)
    if b == "ctrl_map":
        if not isinstance(value, Mapping):
            return "type"
        if not all(isinstance(c, Controller) for c in value.values()):
            return "type"
        if not value:
            return "value"
        return "ok" if all(isinstance(name, str) for name in value) else "grey"
    if b == "dirs":
        if isinstance(value, (dict, str, bytes)):
            return "type"
        if isinstance(value, (set, frozenset)) or (hasattr(value, "__next__")):
            return "grey"
        v = leaves_kind(value)
        if v != "ok":
            return v
        try:
            arr = np.asarray(value, dtype=float)
        except (ValueError, TypeError, OverflowError):
            return "value"
        ok = arr.ndim == 1 and arr.size >= 1 and np.all(np.isfinite(arr)) and np.all(np.abs(arr) <= 36000.0)
        return "ok" if ok else "value"
    if b == "failed":
        if value is None or (isinstance(value, str) and value == "all"):
            return "ok"
        if isinstance(value, str):
            return "value"
        if is_int(value):
            return "ok" if 0 <= int(value) < k.n else "value"
        if isinstance(value, (list, tuple)) and value and all(is_int(v) for v in value):  # single failures to compute
            return "ok" if all(0 <= int(v) < k.n for v in value) else "value"
        return "grey" if is_grey(value) else "type"
    if b == "only":  # a parameter that does not apply: only its default is accepted
        d = k.choices[0]
        if d is None:
            return "ok" if value is None else "value"
        return "ok" if is_real(value) and as_float(value) == float(d) else "value"
    if b == "mapping":
        # () is apply's default for `current`: an empty sequence is "nothing" too.
        empty = isinstance(value, (list, tuple)) and len(value) == 0
        return "ok" if isinstance(value, Mapping) or empty else "type"
    raise AssertionError(f"unknown kind {k}")


# ------------------------------------------------------------------------------------------
# 2. The rule, and the checks that an answer is correct
# ------------------------------------------------------------------------------------------


class Hang(Exception):
    pass


@contextlib.contextmanager
def time_limit(seconds: float = CALL_TIMEOUT_S):
    """SIGALRM after `seconds` (main thread only): a call that does not return is a hang."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def on_alarm(signum, frame):
        raise Hang(f"no answer within {seconds:g} s")

    import time

    previous = signal.signal(signal.SIGALRM, on_alarm)
    outer, _ = signal.setitimer(signal.ITIMER_REAL, seconds)
    start = time.monotonic()
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        if outer > 0:  # an enclosing time_limit keeps its own deadline
            signal.setitimer(signal.ITIMER_REAL, max(1e-3, outer - (time.monotonic() - start)))


@dataclass
class Refused:
    exc: BaseException


def _exc_name(exc: BaseException) -> str:
    return f"{type(exc).__module__}.{type(exc).__qualname__}"


def check_rule(call: Callable[[], Any], param, *, aliases=(), wrong_kind: bool = False, must_refuse: bool = False,
               sanity: Optional[Callable[[Any, list], None]] = None, label: str = ""):
    """Call `call()`. If it raises: a hauv.HauvError that is a TypeError or ValueError (a
    TypeError when `wrong_kind`), whose message names `param` (or one of `aliases`); a
    Refused is returned. `param=None`: the arguments are valid and the call must succeed.
    If it returns: not when `wrong_kind` (silent coercion) or `must_refuse` (an invalid value
    accepted), and `sanity(result, warnings)` must pass; the result is returned."""
    names = ((param,) if isinstance(param, str) else tuple(param or ())) + tuple(aliases)
    what = f"{label}: " if label else ""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with time_limit():
                result = call()
        except Hang as exc:
            raise AssertionError(f"{what}hang: {exc}") from exc
        except KeyboardInterrupt:
            raise
        except BaseException as exc:  # noqa: BLE001 - PanicException is a BaseException
            if param is None:
                raise AssertionError(f"{what}valid arguments refused: {_exc_name(exc)}: {exc}") from exc
            if not isinstance(exc, hauv.HauvError):
                raise AssertionError(
                    f"{what}bad {names[0]!r} raised {_exc_name(exc)}, which is not a hauv.HauvError: {exc}") from exc
            if not isinstance(exc, (TypeError, ValueError)):  # pragma: no cover - HauvError is a ValueError
                raise AssertionError(f"{what}{_exc_name(exc)} is neither TypeError nor ValueError") from exc
            if wrong_kind and not isinstance(exc, TypeError):
                raise AssertionError(f"{what}a value of the wrong kind for {names[0]!r} raised {_exc_name(exc)}, "
                                     f"which is not a TypeError: {exc}") from exc
            msg = str(exc)
            if not any(n in msg for n in names):
                raise AssertionError(f"{what}the message does not name {' or '.join(map(repr, names))}: {msg!r}") from exc
            return Refused(exc)
    if wrong_kind:
        raise AssertionError(f"{what}a value of the wrong kind for {names[0]!r} was accepted (silent coercion); "
                             f"answer {result!r:.300}")
    if must_refuse:
        raise AssertionError(f"{what}an invalid {names[0]!r} was accepted; answer {result!r:.300}")
    if sanity is not None:
        sanity(result, caught)
    return result


def finite(a) -> bool:
    return bool(np.all(np.isfinite(np.asarray(a, dtype=float))))


def wrap180(d):
    return (np.asarray(d, dtype=float) + 180.0) % 360.0 - 180.0


def angle_close(a_deg, b_deg, tol_deg=1e-4) -> bool:
    """a and b (deg) are the same angle to within tol (both may be arrays)."""
    return bool(np.all(np.abs(wrap180(np.asarray(a_deg, float) - np.asarray(b_deg, float))) <= tol_deg))


def reduced(deg: float) -> float:
    """deg modulo 360, exactly (math.fmod of doubles is exact)."""
    return math.fmod(deg, 360.0)


def check_run(run, scenario, controller, allocation, seed, caught, weights=None, priority=None) -> None:
    """A simulated run is what the docs say: arrays of the scenario's length, finite, the
    thrusters within their limits, metrics that are the trajectory's; a diverged run warns."""
    scenario = hauv.Scenario() if scenario is None else scenario
    assert isinstance(run, hauv.Run), type(run)
    n, N = scenario.steps, len(scenario.thrusters)
    assert type(run.seed) is int and run.seed == int(seed)
    assert run.allocation == allocation
    warned = any(issubclass(w.category, RuntimeWarning) and "diverged" in str(w.message) for w in caught)
    assert warned == run.diverged, f"diverged={run.diverged} but warned={warned}"
    k = len(run.t)
    assert 1 <= k <= n + 1
    assert run.state.shape == (k, 6)
    for name, cols in (("tau", 3), ("thrust", N), ("thrust_actual", N), ("current", 2)):
        assert getattr(run, name).shape == (k - 1, cols), (name, getattr(run, name).shape)
    assert run.factors.shape == (len(hauv.FACTOR_NAMES),) and finite(run.factors)
    # With failures, also the wrench the thrusters did not give.
    assert set(run.metrics) == set(hauv.METRIC_NAMES) | (set(hauv.WRENCH_METRIC_NAMES) if scenario.faults else set())
    u = scenario.uncertainty
    assert np.all(np.abs(run.factors - 1.0) <= u + 1e-12), "factors outside [1-u, 1+u]"
    # Methods work on every run, diverged or not.
    pe, he, df = run.position_error(), run.heading_error_deg(), run.to_pandas()
    assert np.array_equal(run.heading_deg, np.degrees(run.state[:, 2]), equal_nan=True)
    assert pe.shape == (k,) and he.shape == (k,) and len(df) == k
    assert df.shape[1] == 6 + 3 + 2 * N + 2
    if run.diverged:
        assert all(math.isnan(v) for v in run.metrics.values()), "a diverged run's metrics are NaN"
        return
    assert k == n + 1
    for name in ("t", "state", "tau", "thrust", "thrust_actual", "current"):
        assert finite(getattr(run, name)), f"non-finite {name} in a run that did not diverge"
    assert all(math.isfinite(v) for v in run.metrics.values()), f"non-finite metrics: {run.metrics}"
    assert run.t[0] == 0.0 and math.isclose(run.t[-1], n * scenario.dt, rel_tol=1e-9)
    x0, y0, h0 = scenario.start
    assert np.allclose(run.state[0], [x0, y0, run.state[0, 2], 0, 0, 0], atol=0)
    assert angle_close(math.degrees(run.state[0, 2]), reduced(h0), 1e-4), \
        f"start heading {h0} deg became {math.degrees(run.state[0, 2])} deg"
    fwd, rev = scenario.thrusters.forward_max, scenario.thrusters.reverse_max
    tol = 1e-9 * np.maximum(fwd, rev) + 1e-12
    assert np.all(run.thrust_actual <= fwd + tol) and np.all(run.thrust_actual >= -rev - tol), "thrust beyond limits"
    if allocation != "pinv":
        assert np.all(run.thrust <= fwd + tol) and np.all(run.thrust >= -rev - tol), "commanded thrust beyond limits"
    tx, ty, th = scenario.target
    assert np.allclose(pe, np.hypot(run.state[:, 0] - tx, run.state[:, 1] - ty), rtol=1e-12, atol=1e-12)
    assert np.all((he >= -180.0) & (he <= 180.0))
    assert angle_close(he, reduced(th) - np.degrees(run.state[:, 2]), 1e-4), \
        f"heading_error_deg is not target - heading for target heading {th}"
    m = run.metrics
    rel = dict(rel_tol=1e-9, abs_tol=1e-9)
    for name, want in (("max_position_error_m", pe.max()), ("final_position_error_m", pe[-1]),
                       ("rms_position_error_m", math.sqrt(np.mean(pe**2)))):
        assert math.isclose(m[name], want, **rel), \
            f"metric {name} = {m[name]}, the trajectory's is {want} (final state {run.state[-1].tolist()})"
    assert 0.0 <= m["max_heading_error_deg"] <= np.abs(he).max() + 1e-6
    assert 0.0 <= m["saturated_fraction"] <= 1.0
    assert m["max_thrust_n"] <= np.abs(run.thrust_actual).max() + 1e-9
    assert m["control_effort_n2s"] >= 0 and m["chattering"] >= 0
    per_step = [c for c in df.columns if c.startswith(("tau_", "thrust_", "current_"))]
    assert df[per_step].iloc[-1].isna().all() and finite(df[per_step].iloc[:-1].to_numpy())


def check_simulate_call(result, caught, kw) -> None:
    check_run(result, kw.get("scenario"), kw.get("controller"), kw.get("allocation", "exact"), kw.get("seed", 0), caught,
              kw.get("weights"), kw.get("priority"))


def simulate_ok(scenario, controller=None, names=(), allocation="exact", label="simulate") -> None:
    """Simulate an accepted scenario (if short): a HauvError naming one of `names` is fine, the
    run must be correct otherwise."""
    if scenario.steps > MAX_CHECKED_STEPS:
        return
    kw = dict(scenario=scenario, controller=controller, allocation=allocation, seed=1)
    check_rule(lambda: hauv.simulate(scenario, controller, allocation=allocation, seed=1), tuple(names) or "scenario",
               sanity=lambda r, c: check_simulate_call(r, c, kw), label=label)


def weighted_error(T, U, tau, q) -> float:
    e = T @ U - tau
    return float(np.sum(q * e * e))


def check_allocation(U, kw) -> None:
    """allocate: (N,) finite; pinv gives tau exactly; clip and exact stay in their box, and
    exact's force error is no larger than that of any other point of the box we can name."""
    layout = kw.get("layout") or hauv.ThrusterLayout()
    T = layout.matrix()
    N = len(layout)
    tau = np.asarray(kw["tau"], dtype=float)
    method = kw.get("method", "exact")
    assert isinstance(U, np.ndarray) and U.shape == (N,), getattr(U, "shape", U)
    assert finite(U), f"non-finite allocation {U} of finite tau {tau}"
    scale = 1e-7 * (1.0 + np.abs(tau).max() + np.abs(U).max())
    if method == "pinv":
        assert np.allclose(T @ U, tau, atol=scale), f"pinv: T U = {T @ U} != tau = {tau}"
        return
    if kw.get("bounds") is not None:
        lo, hi = (np.asarray(b, dtype=float) for b in kw["bounds"])
    else:
        lo, hi = -layout.reverse_max, layout.forward_max
    tol = 1e-9 * (1.0 + np.maximum(np.abs(lo), np.abs(hi)))
    assert np.all(U >= lo - tol) and np.all(U <= hi + tol), f"{method}: {U} outside [{lo}, {hi}]"
    if method == "exact":
        q = np.ones(3) if kw.get("priority") is None else np.asarray(kw["priority"], dtype=float)
        e_exact = weighted_error(T, U, tau, q)
        candidates = [np.clip(np.linalg.pinv(T) @ tau, lo, hi), np.clip(np.zeros(N), lo, hi)]
        best = min(weighted_error(T, c, tau, q) for c in candidates)
        assert e_exact <= best * (1 + 1e-6) + 1e-6 * (1 + float(q @ tau**2)), \
            f"exact allocation {U} misses tau by more ({e_exact}) than a clipped pseudo-inverse ({best})"


def check_mc(res, kw, caught) -> None:
    """A Monte Carlo result: one entry per run, run seeds from hauv.run_seed, run i is
    hauv.simulate with run i's seed, summary and table consistent."""
    assert isinstance(res, hauv.MonteCarloResult)
    runs, seed = int(kw.get("runs", 1000)), int(kw.get("seed", 0))
    assert res.runs == runs and res.seed == seed
    assert res.run_seeds.shape == (runs,)
    assert [int(s) for s in res.run_seeds] == [hauv.run_seed(seed, i) for i in range(runs)]
    assert res.factors.shape == (runs, len(hauv.FACTOR_NAMES)) and finite(res.factors)
    div = res.metrics["diverged"]
    assert div.dtype == bool and div.shape == (runs,)
    assert 0.0 <= res.failure_rate <= 1.0 and math.isclose(res.failure_rate, div.mean())
    for name in hauv.METRIC_NAMES:
        v = res.metrics[name]
        assert v.shape == (runs,)
        assert finite(v[~div]), f"non-finite {name} in runs that did not diverge"
    summary = res.summary()
    assert summary["runs"] == runs
    for name in hauv.METRIC_NAMES:
        row = summary[name]
        if (~div).any():
            assert row["p5"] <= row["p50"] <= row["p95"] <= row["max"], row
    df = res.to_pandas()
    assert len(df) == runs
    every = kw.get("keep_every")
    if every is not None:
        assert res.states is not None and res.states.ndim == 3 and res.states.shape[0] == runs
        assert res.states.shape[2] == 6
    random_fault = kw.get("random_fault")
    if random_fault is not None:
        n = len((kw.get("scenario") or hauv.Scenario()).thrusters)
        assert res.fault_thruster.shape == (runs,) and np.all((res.fault_thruster >= 0) & (res.fault_thruster < n))
        lo, hi = random_fault.at
        assert np.all((res.fault_at >= lo) & (res.fault_at <= hi))
        return
    # Run i is hauv.simulate with run i's seed (documented), for small sweeps.
    scenario = kw.get("scenario") or hauv.Scenario()
    if runs <= 3 and scenario.steps <= MAX_CHECKED_STEPS:
        for i in range(runs):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                run = hauv.simulate(scenario, kw.get("controller"), allocation=kw.get("allocation", "exact"),
                                    seed=int(res.run_seeds[i]), weights=kw.get("weights"),
                                    priority=kw.get("priority"))
            assert run.diverged == bool(div[i])
            assert np.allclose(run.factors, res.factors[i], rtol=0, atol=0)
            for name in hauv.METRIC_NAMES:
                a, b = run.metrics[name], res.metrics[name][i]
                assert (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12), \
                    f"run {i}: {name} {b} in the sweep, {a} from simulate"


# ------------------------------------------------------------------------------------------
# 3. Valid arguments and the table of entries
# ------------------------------------------------------------------------------------------


def fl(lo, hi):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


heading = fl(-720, 720)
xy = fl(-3, 3)
pose = st.tuples(xy, xy, heading)
VEHICLES = [hauv.VehicleParams.paper(), hauv.VehicleParams.bluerov2_heavy()]


def ring(n: int) -> hauv.ThrusterLayout:
    ts = []
    for i in range(n):
        a = 2 * math.pi * i / n
        ts.append(hauv.Thruster(0.3 * math.cos(a), 0.3 * math.sin(a), math.degrees(a) + 120.0, forward_max=80.0,
                                reverse_max=60.0, time_constant=0.05 * (i % 2),
                                rate_limit=None if i % 3 else 2000.0))
    return hauv.ThrusterLayout.from_thrusters(ts)


LAYOUTS = [hauv.ThrusterLayout.paper(), hauv.ThrusterLayout.bluerov2_heavy(), hauv.ThrusterLayout(45.0, 0.3, 0.2, 150.0),
           *(ring(n) for n in range(3, 9))]
layouts = st.sampled_from(LAYOUTS)


def triple_of(s):
    return st.one_of(s, st.tuples(s, s, s), st.lists(s, min_size=3, max_size=3), st.tuples(s, s, s).map(np.array))


def vec_of(s, n):
    return st.one_of(st.lists(s, min_size=n, max_size=n), st.lists(s, min_size=n, max_size=n).map(np.array),
                     st.lists(s, min_size=n, max_size=n).map(tuple))


smc_kwargs = st.fixed_dictionaries({"lam": triple_of(fl(1, 10)), "beta": triple_of(fl(0, 2)),
                                    "phi": triple_of(fl(0.05, 0.5)), "current_feedforward": st.booleans()})
pd_kwargs = st.fixed_dictionaries({"kp": triple_of(fl(10, 300)), "kd": triple_of(fl(0, 300))})
sta_kwargs = st.fixed_dictionaries({"lam": triple_of(fl(1, 10)), "k1": triple_of(fl(0, 60)), "k2": triple_of(fl(0, 100)),
                                    "current_feedforward": st.booleans()})
controllers = st.one_of(smc_kwargs.map(lambda kw: hauv.SlidingMode(**kw)), pd_kwargs.map(lambda kw: hauv.PD(**kw)),
                        sta_kwargs.map(lambda kw: hauv.SuperTwisting(**kw)))


@st.composite
def current_kwargs(draw):
    speed, direction = draw(fl(0, 1)), draw(heading)
    kw = {"speed": speed, "direction_deg": direction, "speed_mu": draw(fl(0.01, 1)), "speed_sigma": draw(fl(0, 0.1)),
          "direction_mu": draw(fl(0.01, 1)), "direction_sigma_deg": draw(fl(0, 5)),
          "speed_bounds": None, "direction_bounds_deg": None}
    if draw(st.booleans()):
        kw["speed_bounds"] = (draw(fl(0, speed)), speed + draw(fl(0, 1)))
    if draw(st.booleans()):
        kw["direction_bounds_deg"] = (direction - draw(fl(0, 30)), direction + draw(fl(0, 30)))
    return kw


currents = current_kwargs().map(lambda kw: hauv.Current(**kw))


def fault_kwargs(n, before=0.2):
    """A failure before `before` s (a failure at or after the end of a run is refused)."""
    return st.fixed_dictionaries({"thruster": st.integers(0, n - 1), "at": fl(0, 0.9 * before),
                                  "remaining": fl(0, 0.99), "known_after": st.none() | fl(0, 1)})


def faults_for(n, before=0.2):
    return fault_kwargs(n, before).map(lambda kw: hauv.ThrusterFault(**kw))


@st.composite
def scenario_kwargs(draw):
    layout = draw(layouts)
    # Large steps make light vehicles (the BlueROV2) diverge: the runs must say so.
    dt = draw(st.sampled_from([0.02, 0.05, 0.1, 0.2, 0.3]))
    duration = draw(fl(max(0.2, dt), 0.6))
    return {"duration": duration, "dt": dt, "start": draw(pose), "target": draw(pose),
            "current": draw(currents), "uncertainty": draw(fl(0, 0.6)), "vehicle": draw(st.sampled_from(VEHICLES)),
            "thrusters": layout, "faults": tuple(draw(st.lists(faults_for(len(layout), duration), max_size=2)))}


scenarios = scenario_kwargs().map(lambda kw: hauv.Scenario(**kw))
TINY = hauv.Scenario(duration=0.5, dt=0.05)

HAUV_OBJECTS = [hauv.Current(), hauv.VehicleParams(), hauv.Vehicle(), hauv.ThrusterLayout(), hauv.Thruster(0.2, 0.3, 30.0),
                hauv.ThrusterFault(0, 0.1), hauv.RandomFault((0.0, 0.1)), hauv.SlidingMode(), hauv.PD(), TINY,
                hauv.Scenario, hauv.ThrusterLayout, hauv.VehicleParams, hauv.VehicleParams.paper, hauv.SlidingMode,
                "paper", "bluerov2_heavy", "smc", {"m": 80.0}, hauv.ThrusterLayout().thrusters, 0, "", [], None]


@st.composite
def near_vectors(draw, n):
    base = draw(st.lists(fl(-1, 1), min_size=n, max_size=n))
    how = draw(st.sampled_from(["element", "length", "container", "dtype"]))
    if how == "element":
        base[draw(st.integers(0, n - 1))] = draw(any_scalar)
        return draw(st.sampled_from([list, tuple, lambda b: np.array(b, dtype=object)]))(base)
    if how == "length":
        m = draw(st.integers(0, n + 2).filter(lambda m: m != n))
        return (base * 3)[:m] if base else [0.0] * m
    if how == "container":
        makers = [dict.fromkeys, set, lambda b: iter(b), lambda b: np.array(b).reshape(1, n),
                  lambda b: np.array(b)[:, None], lambda b: [b], lambda b: " ".join(map(str, b)),
                  lambda b: np.array(b, dtype=np.float32), lambda b: np.ma.masked_array(b)]
        return draw(st.sampled_from(makers))(base)
    dtype = draw(st.sampled_from([complex, bool, str, object, "M8[s]", "m8[s]"]))
    return np.array([int(x * 100) for x in base]).astype(dtype)


@st.composite
def near_pairs(draw):
    lo, hi = sorted(draw(st.lists(fl(0, 2), min_size=2, max_size=2)))
    how = draw(st.integers(0, 3))
    if how == 0:
        pair = [lo, hi]
        pair[draw(st.integers(0, 1))] = draw(any_scalar)
        return draw(st.sampled_from([list, tuple]))(pair)
    if how == 1:
        return draw(st.sampled_from([(lo,), (lo, hi, hi), {lo: 0, hi: 1}, {lo, hi}, np.array([lo, hi]), "ab", (hi, lo),
                                     iter((lo, hi)), [[lo, hi]], np.array([[lo], [hi]]), (lo, None)]))
    return draw(st.one_of(any_scalar, odd_arrays))


@st.composite
def near_bounds(draw, n):
    lo = draw(st.lists(fl(-100, 0), min_size=n, max_size=n))
    hi = [x + draw(fl(0, 100)) for x in lo]
    how = draw(st.integers(0, 2))
    if how == 0:
        pair = [lo, hi]
        pair[draw(st.integers(0, 1))] = draw(near_vectors(n))
        return tuple(pair)
    if how == 1:
        return draw(st.sampled_from([(lo,), (lo, hi, hi), {"lo": lo, "hi": hi}, (hi, lo), lo, np.array([lo, hi]),
                                     np.array([lo, hi]).T, [np.array(lo), "hi"]]))
    return draw(ANY)


@st.composite
def near_seqs(draw, cls, valid_items):
    items = list(draw(valid_items))
    how = draw(st.integers(0, 2))
    if how == 0 and items:
        items[draw(st.integers(0, len(items) - 1))] = draw(st.one_of(st.sampled_from(HAUV_OBJECTS), any_scalar))
        return items
    if how == 1:
        return draw(st.sampled_from([items[:1], items * 3, [], (items[0],) if items else (), iter(items),
                                     {i: t for i, t in enumerate(items)}, items[0] if items else None,
                                     np.array(items, dtype=object)]))
    return draw(ANY)


def odd(k: K):
    """Values to try for a parameter of kind k: near-valid ones of its kind, and anything."""
    b = k.base
    if b == "real":
        near = st.one_of(floats_any, floats_any, ints_any, numpy_reals, grey_scalars)
    elif b == "int":
        near = st.one_of(ints_any, ints_any, grey_scalars,
                         st.sampled_from([0.0, 1.0, 2.5, -1.0, NAN, INF, np.float64(2.0), np.int64(-1),
                                          np.uint64(2**64 - 1), np.int32(2), "2", FloatLike()]))
    elif b == "bool":
        near = st.sampled_from([0, 1, 0.0, 1.0, "no", "yes", "False", "True", "", None, np.bool_(False),
                                np.bool_(True), [True], np.array(True), np.array([True]), True, False])
    elif b == "choice":
        c = list(k.choices)
        near = st.one_of(st.text(max_size=8), st.sampled_from(
            [x.upper() for x in c] + [" " + x for x in c] + [x + "\n" for x in c] + [StrLike(x) for x in c]
            + [x.encode() for x in c] + [np.array([x]) for x in c] + [[x] for x in c] + [np.str_(x) for x in c]
            + ["", "lsq", "best", None, 0, 1.0, True]))
    elif b in ("vec", "triple"):
        near = st.one_of(near_vectors(k.n), odd_arrays, lists_any)
    elif b == "dirs":
        near = st.one_of(near_vectors(3), odd_arrays, lists_any, st.sampled_from(
            [[], [36001.0], [-36000.0, 36000.0], range(0, 360, 90), np.arange(0.0, 360.0, 120.0), [1e20]]))
    elif b == "failed":
        near = st.one_of(ints_any, st.sampled_from(["all", "none", "ALL", "", "0", None, 0.0, 1.5, True,
                                                    np.int64(1), [0], (0, 1)]))
    elif b == "pair":
        near = near_pairs()
    elif b == "real_or_pair":
        near = st.one_of(near_pairs(), floats_any)
    elif b == "bounds":
        near = near_bounds(k.n)
    elif b == "seq" and k.cls is hauv.Thruster:
        near = near_seqs(hauv.Thruster, layouts.map(lambda lay: lay.thrusters))
    elif b == "seq":
        near = near_seqs(hauv.ThrusterFault, st.lists(faults_for(3), min_size=1, max_size=3))
    elif b == "ctrl_map":
        near = st.one_of(st.sampled_from(HAUV_OBJECTS), st.sampled_from(
            [[hauv.PD()], {"a": 5}, {"a": "smc"}, {}, {1: hauv.PD()}, {"a": hauv.PD, "b": hauv.SlidingMode()},
             "smc", ("pd",), {"a": hauv.SlidingMode(), "b": None}]))
    elif b in ("inst", "mapping"):
        near = st.sampled_from(HAUV_OBJECTS)
    elif b == "only":
        near = st.one_of(st.just(k.choices[0]), floats_any, ints_any, st.sampled_from(HAUV_OBJECTS))
    else:
        near = ANY
    return st.one_of(near, ANY)


@dataclass
class Entry:
    call: Callable[[dict], Any]
    valid: Any  # strategy of kwargs dicts
    kinds: Callable[[dict], dict]
    check: Optional[Callable[[Any, dict, list], None]] = None
    aliases: dict = field(default_factory=dict)
    skip: Callable[[str, Any], bool] = lambda name, value: False


def fields_match(obj, kw, kinds) -> None:
    """An accepted constructor stored float(value) for real fields and a tuple for vectors."""
    for name, k in kinds.items():
        if name not in kw or not hasattr(obj, name):
            continue
        v, got = kw[name], getattr(obj, name)
        if k.base == "real":
            if v is None:
                assert got is None
            else:
                assert type(got) is float and (got == float(v)), f"{name}: {v!r} stored as {got!r}"
        elif k.base == "real_or_pair":
            fields_match(obj, kw, {name: K("pair") if isinstance(v, (list, tuple, np.ndarray)) else OPT_REAL})
        elif k.base in ("triple", "vec", "pair") and v is not None and not hasattr(v, "__next__"):
            arr = np.asarray(v, dtype=float)
            want = np.repeat(arr, 3) if (k.base == "triple" and arr.ndim == 0) else arr
            assert isinstance(got, tuple) and all(type(x) is float for x in got), f"{name} stored as {got!r}"
            assert np.array_equal(np.asarray(got), want), f"{name}: {v!r} stored as {got!r}"


# --- checks of accepted objects ---------------------------------------------------------


def check_vehicle_params(vp, kw, caught) -> None:
    assert isinstance(vp, hauv.VehicleParams)
    fields_match(vp, kw, {n: REAL for n in hauv.PARAM_NAMES})
    assert finite(vp.to_list()) and len(vp.to_list()) == len(hauv.PARAM_NAMES)
    M = hauv.Vehicle(vp).mass_matrix()
    assert M.shape == (3, 3) and finite(M)
    changed = [n for n in hauv.PARAM_NAMES if n in kw]
    simulate_ok(TINY.replace(vehicle=vp), names=changed + ["vehicle", "mass matrix"], label="simulate(vehicle)")


def check_scaled(vp, kw, caught) -> None:
    base = kw["base"]
    f = np.asarray(kw["factors"], dtype=float)
    assert isinstance(vp, hauv.VehicleParams)
    for name, k in zip(hauv.FACTOR_NAMES, f):
        assert getattr(vp, name) == getattr(base, name) * k
    for name in set(hauv.PARAM_NAMES) - set(hauv.FACTOR_NAMES):
        assert getattr(vp, name) == getattr(base, name)


def check_vehicle(v, kw, caught) -> None:
    assert isinstance(v, hauv.Vehicle)
    assert v.params == (kw.get("params") or hauv.VehicleParams())
    assert finite(v.mass_matrix())
    assert pickle.loads(pickle.dumps(v)).params == v.params
    repr(v)


def check_derivative(d, kw, caught) -> None:
    state = np.asarray(kw["state"], dtype=float)
    assert isinstance(d, np.ndarray) and d.shape == (6,)
    assert finite(d), f"non-finite derivative {d} of finite state {state}, tau {kw['tau']}, current {kw.get('current')}"
    psi, u, v, r = state[2], state[3], state[4], state[5]
    assert np.allclose(d[:3], [u * math.cos(psi) - v * math.sin(psi), u * math.sin(psi) + v * math.cos(psi), r],
                       rtol=1e-9, atol=1e-9 * (1 + abs(u) + abs(v)))


THRUSTER_KINDS = {"x": REAL, "y": REAL, "angle_deg": REAL, "forward_max": REAL, "reverse_max": REAL,
                  "time_constant": REAL, "rate_limit": OPT_REAL}


def check_thruster(t, kw, caught) -> None:
    assert isinstance(t, hauv.Thruster)
    fields_match(t, kw, THRUSTER_KINDS)
    a = math.radians(reduced(t.angle_deg))
    want = [math.cos(a), math.sin(a), t.x * math.sin(a) - t.y * math.cos(a)]
    assert np.allclose(t.column(), want, rtol=1e-9, atol=1e-9 * (1 + abs(t.x) + abs(t.y))), \
        f"column {t.column()} of angle {t.angle_deg} deg is not that of {reduced(t.angle_deg)} deg"
    # It works in a layout and a run.
    layout = check_rule(lambda: hauv.ThrusterLayout.from_thrusters((t, *ring(3).thrusters)), list(kw) + ["thruster"],
                        label="layout with the thruster")
    if not isinstance(layout, Refused):
        simulate_ok(TINY.replace(thrusters=layout), names=list(kw), label="simulate(thruster)")


def check_layout(layout, thrusters) -> None:
    assert isinstance(layout, hauv.ThrusterLayout)
    assert layout.thrusters == tuple(thrusters) and len(layout) == len(thrusters)
    T = layout.matrix()
    assert T.shape == (3, len(layout)) and finite(T)
    assert np.allclose(T, np.column_stack([t.column() for t in thrusters]), atol=1e-12)
    assert np.linalg.matrix_rank(T) == 3
    assert pickle.loads(pickle.dumps(layout)).thrusters == layout.thrusters


def check_symmetric_layout(layout, kw, caught) -> None:
    d = dict(zip(("theta_deg", "d_f", "d_s", "limit"), (30.0, 0.2, 0.3, 100.0)))
    d.update({k: float(v) for k, v in kw.items() if v is not None})
    th, df_, ds, lim = d["theta_deg"], d["d_f"], d["d_s"], d["limit"]
    want = [hauv.Thruster(x, y, a, lim, lim) for x, y, a in
            ((df_, -ds, th), (df_, ds, -th), (-df_, -ds, 180.0 - th), (-df_, ds, 180.0 + th))]
    check_layout(layout, want)


def check_current(c, kw, caught) -> None:
    assert isinstance(c, hauv.Current)
    fields_match(c, kw, CURRENT_KINDS)
    a = math.radians(reduced(c.direction_deg))
    assert np.allclose(c.mean_velocity(), [c.speed * math.cos(a), c.speed * math.sin(a)], rtol=1e-9,
                       atol=1e-12 + 1e-9 * c.speed), \
        f"mean_velocity {c.mean_velocity()} of {c.speed} m/s at {c.direction_deg} deg"
    lo, hi = c.speed_range
    assert 0.0 <= lo <= c.speed <= hi
    dlo, dhi = c.direction_range_deg
    assert dlo <= c.direction_deg <= dhi
    if c.direction_bounds_deg is None:
        assert dhi - dlo > 19.999, f"direction bounds collapsed to [{dlo}, {dhi}] around {c.direction_deg} deg"
    s = TINY.replace(current=c)
    if s.steps <= MAX_CHECKED_STEPS:
        run = check_rule(lambda: hauv.simulate(s, seed=2), list(kw) + ["current"],
                         sanity=lambda r, cw: check_run(r, s, None, "exact", 2, cw), label="simulate(current)")
        if not isinstance(run, Refused) and len(run.current):
            assert np.allclose(run.current[0], c.mean_velocity(), rtol=1e-9, atol=1e-12), \
                f"the run's current starts at {run.current[0]}, not at the mean {c.mean_velocity()}"
            speeds = np.hypot(run.current[:, 0], run.current[:, 1])
            assert np.all(speeds <= hi * (1 + 1e-9) + 1e-12) and np.all(speeds >= lo * (1 - 1e-9) - 1e-12)


def check_constant_current(c, kw, caught) -> None:
    assert isinstance(c, hauv.Current) and c.is_constant
    check_current(c, {k: v for k, v in kw.items()}, caught)


def check_fault(f, kw, caught) -> None:
    assert isinstance(f, hauv.ThrusterFault)
    assert type(f.thruster) is int and f.thruster == int(kw["thruster"])
    fields_match(f, kw, {"at": REAL, "remaining": REAL, "known_after": OPT_REAL})
    if f.thruster < 4:
        s = check_rule(lambda: TINY.replace(faults=(f,)), list(kw) + ["fault"], label="Scenario(faults=(fault,))")
        if not isinstance(s, Refused):
            simulate_ok(s, names=list(kw) + ["fault"], label="simulate(fault)")


def check_random_fault(rf, kw, caught) -> None:
    assert isinstance(rf, hauv.RandomFault)
    fields_match(rf, kw, {"at": K("pair"), "remaining": REAL, "known_after": OPT_DRAWN})
    mkw = dict(scenario=TINY, runs=2, random_fault=rf, progress=False)
    check_rule(lambda: hauv.monte_carlo(**mkw), ("at", "random_fault", "remaining", "known_after"),
               sanity=lambda r, c: check_mc(r, mkw, c), label="monte_carlo(random_fault)")


def check_controller(ctrl, kw, caught) -> None:
    kinds = {n: TRIPLE for n in ("lam", "beta", "phi", "kp", "kd")}
    fields_match(ctrl, kw, kinds)
    if "current_feedforward" in kw:
        assert ctrl.current_feedforward is bool(kw["current_feedforward"])
    def finite_force(f, caught):
        assert f.shape == (3,) and finite(f), f"{ctrl!r}.force(zeros(6), (0.1, -0.2, 10), (0.1, 0.2)) = {f}: not finite"

    # An accepted gain so large that every force overflows: the refusal must name the gain.
    check_rule(lambda: ctrl.force(np.zeros(6), (0.1, -0.2, 10.0), (0.1, 0.2)), list(kw), sanity=finite_force,
               label=f"{type(ctrl).__name__}.force")
    hash(ctrl)
    simulate_ok(TINY, ctrl, names=list(kw), label="simulate(controller)")


def check_force(f, kw, caught) -> None:
    assert isinstance(f, np.ndarray) and f.shape == (3,)
    assert finite(f), f"non-finite force {f} from finite input"
    t = np.asarray(kw["target"], dtype=float)
    ref = kw["law"].force(kw["state"], (t[0], t[1], reduced(t[2])), kw.get("current", (0.0, 0.0)), kw.get("vehicle"))
    assert np.allclose(f, ref, rtol=1e-6, atol=1e-6), \
        f"force for target heading {t[2]} deg is {f}, for the same heading {reduced(t[2])} deg {ref}"


def check_bound_law(law, kw) -> None:
    """SlidingMode.bind(vehicle): the core's law (state, target with heading in rad, current),
    the same forces as SlidingMode.force on that vehicle."""
    state, target = [0.1, -0.2, 0.3, 0.0, 0.1, 0.0], (0.5, 0.0, 30.0)
    got = law.force(state, [target[0], target[1], math.radians(target[2])], [0.1, 0.0])
    want = hauv.SlidingMode().force(state, target, (0.1, 0.0), kw.get("vehicle"))
    assert np.allclose(got, want), (got, want)


def check_lyapunov(v, kw, caught) -> None:
    assert isinstance(v, float) and math.isfinite(v) and v >= 0.0, \
        f"lyapunov = {v!r} for state {kw['state']!r}, target {kw['target']!r}: not a finite V >= 0"


def check_scenario(s, kw, caught) -> None:
    assert isinstance(s, hauv.Scenario)
    fields_match(s, kw, SCENARIO_KINDS)
    x = s.duration / s.dt
    assert s.steps >= 1 and s.steps == max(1, math.floor(x) + (1 if x - math.floor(x) >= 0.5 else 0))
    if "faults" in kw and isinstance(kw["faults"], (list, tuple)):
        assert s.faults == tuple(kw["faults"])
    for name in ("current", "vehicle", "thrusters"):
        if name in kw:
            assert getattr(s, name) is kw[name]
    assert s.replace() == s
    simulate_ok(s, names=list(kw), label="simulate(scenario)")


def check_compare(res, kw, caught) -> None:
    assert isinstance(res, hauv.Comparison)
    assert list(res) == list(kw["controllers"])
    seeds = [tuple(r.run_seeds) for r in res.values()]
    assert all(s == seeds[0] for s in seeds)
    for name, r in res.items():
        assert r.controller is kw["controllers"][name]
        check_mc(r, {**kw, "controller": r.controller}, caught)
    assert len(res.to_pandas()) == sum(r.runs for r in res.values())
    assert set(res.summary()) == set(res)


def check_run_seed(v, kw, caught) -> None:
    assert type(v) is int and 0 <= v < 2**64
    assert v == hauv.run_seed(int(kw["seed"]), int(kw["index"]))


# --- kinds ------------------------------------------------------------------------------

CURRENT_KINDS = {"speed": REAL, "direction_deg": REAL, "speed_mu": REAL, "speed_sigma": REAL,
                 "speed_bounds": K("pair", optional=True), "direction_mu": REAL, "direction_sigma_deg": REAL,
                 "direction_bounds_deg": K("pair", optional=True)}
SCENARIO_KINDS = {"duration": REAL, "dt": REAL, "start": VEC(3), "target": VEC(3), "current": INST(hauv.Current),
                  "uncertainty": REAL, "vehicle": INST(hauv.VehicleParams), "thrusters": INST(hauv.ThrusterLayout),
                  "faults": K("seq", cls=hauv.ThrusterFault)}
SCENARIO_ALIASES = {"duration": ("dt",), "dt": ("duration",), "thrusters": ("fault", "thruster"),
                    "faults": ("fault", "thruster")}
ALLOC = K("choice", choices=hauv.ALLOCATION_METHODS)
SEED = INT(0, 2**64 - 1)


def n_of(kw) -> int:
    s = kw.get("scenario")
    return len(s.thrusters) if isinstance(s, hauv.Scenario) else 4


def simulate_kinds(kw):
    n = n_of(kw)
    return {"scenario": INST(hauv.Scenario, optional=True), "controller": INST(Controller, optional=True),
            "allocation": ALLOC, "seed": SEED, "weights": VEC(n, optional=True), "priority": VEC(3, optional=True)}


def monte_carlo_kinds(kw):
    return {**simulate_kinds(kw), "runs": INT(1, 50_000_000), "threads": INT(1, 1024, optional=True),
            "client": K("inst", optional=True, cls=type(None)), "progress": BOOL,
            "keep_every": INT(1, None, optional=True), "chunk_size": INT(1, None, optional=True),
            "random_fault": INST(hauv.RandomFault, optional=True)}


@st.composite
def simulate_args(draw, mc=False):
    scenario = draw(st.one_of(scenarios, st.just(None))) if not mc else draw(scenarios)
    n = len(scenario.thrusters) if scenario is not None else 4
    kw = {"scenario": scenario, "controller": draw(st.none() | controllers),
          "allocation": draw(st.sampled_from(hauv.ALLOCATION_METHODS)), "seed": draw(st.integers(0, 2**64 - 1)),
          "weights": draw(st.none() | vec_of(fl(0.1, 10), n)), "priority": draw(st.none() | vec_of(fl(0.1, 10), 3))}
    if mc:
        kw.update(runs=draw(st.integers(1, 3)), threads=draw(st.none() | st.integers(1, 2)), client=None,
                  progress=False, keep_every=draw(st.none() | st.integers(1, 5)), chunk_size=None,
                  random_fault=draw(st.none() | st.builds(
                      lambda lo, w: hauv.RandomFault((lo, lo + w)), fl(0, 0.1), fl(0, 0.1))))
    return kw


def too_costly_runs(name, value):
    """Valid but minutes of work: not a bug to find here."""
    return name == "runs" and is_int(value) and 10_000 < int(value) <= 50_000_000


@st.composite
def allocate_args(draw):
    layout = draw(st.none() | layouts)
    n = len(layout) if layout is not None else 4
    kw = {"tau": draw(vec_of(fl(-400, 400), 3)), "layout": layout,
          "method": draw(st.sampled_from(hauv.ALLOCATION_METHODS)),
          "weights": draw(st.none() | vec_of(fl(0.1, 10), n)), "priority": draw(st.none() | vec_of(fl(0.1, 10), 3)),
          "bounds": None}
    if draw(st.booleans()):
        lo = draw(st.lists(fl(-150, 150), min_size=n, max_size=n))
        kw["bounds"] = (lo, [x + draw(fl(0, 100)) for x in lo])
    return kw


def allocate_kinds(kw):
    n = len(kw["layout"]) if isinstance(kw.get("layout"), hauv.ThrusterLayout) else 4
    return {"tau": VEC(3), "layout": INST(hauv.ThrusterLayout, optional=True), "method": ALLOC,
            "weights": VEC(n, optional=True), "priority": VEC(3, optional=True), "bounds": K("bounds", optional=True, n=n)}


@st.composite
def state_args(draw):
    return [draw(xy), draw(xy), draw(fl(-10, 10)), draw(fl(-2, 2)), draw(fl(-2, 2)), draw(fl(-1, 1))]


def vehicle_param_args():
    return st.sampled_from(VEHICLES).flatmap(lambda v: st.fixed_dictionaries(
        {n: st.just(getattr(v, n)) if getattr(v, n) == 0 else fl(0.95, 1.05).map(lambda f, x=getattr(v, n): x * f)
         for n in hauv.PARAM_NAMES}))


def _force_call(kw):
    return kw["law"].force(**{k: v for k, v in kw.items() if k != "law"})


def _lyapunov_call(kw):
    return kw["law"].lyapunov(**{k: v for k, v in kw.items() if k != "law"})


FORCE_KINDS = {"state": VEC(6), "target": VEC(3), "current": VEC(2), "vehicle": INST(hauv.VehicleParams, optional=True)}
force_args = st.fixed_dictionaries({"state": state_args(), "target": pose.map(list), "current": vec_of(fl(-1, 1), 2),
                                    "vehicle": st.none() | st.sampled_from(VEHICLES)})


def _lift(kinds):
    return lambda kw: kinds


def check_capability(cap, kw, caught) -> None:
    """An envelope: speeds within [0, max_speed], a failure never holds more than the intact
    vehicle, directions are angles (d and d mod 360 give the same speed)."""
    assert isinstance(cap, hauv.Capability)
    layout = kw.get("thrusters") or hauv.ThrusterLayout()
    d = np.asarray(list(kw["directions_deg"]) if not hasattr(kw["directions_deg"], "__next__") else cap.directions_deg,
                   dtype=float)
    K_, N = len(cap.directions_deg), len(layout)
    assert np.array_equal(cap.directions_deg, d)
    assert cap.speed.shape == (K_,) and cap.speed_failed.shape == (N, K_)
    top = cap.max_speed
    assert finite(cap.speed) and np.all((cap.speed >= 0) & (cap.speed <= top)), cap.speed
    failed = kw.get("failed", "all")
    rows = (range(N) if isinstance(failed, str) else [] if failed is None
            else [int(f) for f in failed] if isinstance(failed, (list, tuple)) else [int(failed)])
    for i in range(N):
        if i in rows:
            # Only exact allocation is monotone: clipping's intact pseudo-inverse can saturate a
            # thruster that the one solution left after a failure spares.
            assert finite(cap.speed_failed[i]) and (
                cap.allocation != "exact" or np.all(cap.speed_failed[i] <= cap.speed + 2 * cap.tolerance)), \
                f"thruster {i} failed holds more ({cap.speed_failed[i]}) than intact ({cap.speed})"
        else:
            assert np.all(np.isnan(cap.speed_failed[i]))
    n = cap.numbers
    assert set(n) == set("ABCD")
    assert isinstance(cap.format_numbers(), str)
    assert len(cap.to_pandas()) == K_
    json.dumps(cap.to_dict(), allow_nan=True)
    if np.any(np.abs(d) >= 360.0) and K_ <= 4:
        ref = hauv.capability(**{**kw, "directions_deg": [reduced(x) for x in d]})
        assert np.allclose(cap.speed, ref.speed, atol=2 * cap.tolerance), \
            f"directions {d.tolist()} give {cap.speed}, the same angles mod 360 {ref.speed}"


# Their defaults are None (the method picks the values): with "static" any other is refused.
CAPABILITY_SIMULATE_ONLY = dict.fromkeys(("controller", "runs", "radius", "duration", "dt", "uncertainty", "current",
                                          "seed", "threads"))


def capability_kinds(kw):
    n = len(kw["thrusters"]) if isinstance(kw.get("thrusters"), hauv.ThrusterLayout) else 4
    return {"vehicle": INST(hauv.VehicleParams, optional=True), "thrusters": INST(hauv.ThrusterLayout, optional=True),
            "directions_deg": K("dirs"), "method": K("choice", choices=("static", "simulate")),
            "allocation": K("choice", choices=("exact", "clip")), "margin": REAL, "max_speed": REAL,
            "tolerance": OPT_REAL, "failed": K("failed", n=n), "weights": VEC(n, optional=True), "progress": BOOL,
            # method="simulate" only: with "static" anything but the default would be ignored
            **{name: K("only", choices=(default,)) for name, default in CAPABILITY_SIMULATE_ONLY.items()}}


@st.composite
def capability_args(draw):
    layout = draw(st.none() | layouts)
    n = len(layout) if layout is not None else 4
    return {"vehicle": draw(st.none() | st.sampled_from(VEHICLES)), "thrusters": layout,
            "directions_deg": draw(st.lists(fl(-720, 720), min_size=1, max_size=3)), "method": "static",
            "allocation": draw(st.sampled_from(["exact", "clip"])), "margin": draw(fl(0, 0.5)),
            "max_speed": draw(fl(0.5, 3)), "tolerance": draw(st.none() | fl(1e-3, 0.1)),
            "failed": draw(st.sampled_from([None, "all", 0])), "weights": draw(st.none() | vec_of(fl(0.1, 10), n)),
            "progress": False}


def check_holding_power(hold, kw, caught) -> None:
    """What holding station costs: thrusts within the box that give the holding force, the
    power of the thrusters with curves (NaN without any), and the direction an angle."""
    assert isinstance(hold, hauv.HoldingPower)
    lay, n = kw["thrusters"], len(kw["thrusters"])
    assert hold.thrust.shape == hold.command.shape == hold.thruster_power_w.shape == (n,)
    assert finite(hold.force) and finite(hold.thrust)
    assert np.allclose(lay.matrix() @ hold.thrust, hold.force, rtol=1e-6, atol=1e-6), "thrusts miss the force"
    keep = 1.0 - float(kw["margin"])
    slack = 1e-6 * max(1.0, float(np.max(np.abs(hold.thrust))))
    assert np.all(hold.thrust <= keep * lay.forward_max + slack) and np.all(hold.thrust >= -keep * lay.reverse_max - slack)
    if kw["failed"] is not None:
        assert hold.thrust[int(kw["failed"])] == 0.0
    curved = np.array([t.curve is not None for t in lay.thrusters])
    assert np.all(np.isnan(hold.thruster_power_w[~curved])) and np.all(hold.thruster_power_w[curved] >= 0.0)
    assert (math.isnan(hold.power_w) and not curved.any()) or hold.power_w >= 0.0
    assert hold.energy_wh_per_hour == hold.power_w or math.isnan(hold.power_w)
    d = float(kw["direction_deg"])
    if abs(d) >= 360.0:
        ref = hauv.holding_power(**{**kw, "direction_deg": reduced(d)})
        assert np.allclose(hold.force, ref.force, rtol=1e-6, atol=1e-6), f"{d} deg and {reduced(d)} deg differ"


T200_LAYOUTS = [hauv.ThrusterLayout.bluerov2_heavy(curve=hauv.ThrusterCurve.t200(14.8)),
                hauv.ThrusterLayout.from_thrusters(
                    [hauv.Thruster(0.3, 0.0, 90.0), hauv.Thruster(-0.3, 0.0, 90.0, curve=hauv.ThrusterCurve.t200(12.0)),
                     hauv.Thruster(0.0, 0.1, 0.0, curve=hauv.ThrusterCurve.t200(20.0).mirrored())])]


@st.composite
def holding_power_args(draw):
    layout = draw(st.sampled_from(LAYOUTS + T200_LAYOUTS))
    n = len(layout)
    # Slow currents, every thruster: what every layout here holds.
    return {"vehicle": draw(st.sampled_from(VEHICLES)), "thrusters": layout, "speed": draw(fl(0, 0.05)),
            "direction_deg": draw(fl(-720, 720)), "allocation": draw(st.sampled_from(["exact", "clip"])),
            "margin": draw(fl(0, 0.3)), "failed": None, "weights": draw(st.none() | vec_of(fl(0.5, 2), n))}


def holding_power_kinds(kw):
    n = len(kw["thrusters"]) if isinstance(kw.get("thrusters"), hauv.ThrusterLayout) else 4
    return {"vehicle": INST(hauv.VehicleParams), "thrusters": INST(hauv.ThrusterLayout), "speed": REAL,
            "direction_deg": REAL, "allocation": K("choice", choices=("exact", "clip")), "margin": REAL,
            "failed": INT(0, n - 1, optional=True), "weights": VEC(n, optional=True)}


def _replace_args(t):
    """A valid Scenario.replace call: one field (thrusters and faults together) from another
    scenario. A failure must come before the run ends, so faults that a shorter duration
    would leave after the end are dropped (from the new faults, or the base's)."""
    base, other, field = t
    if field in ("thrusters", "faults"):
        end = base.duration
        return {"base": base, "thrusters": other["thrusters"],
                "faults": tuple(f for f in other["faults"] if f.at < end)}
    if field == "duration":  # at least one step, and the base's failures within the run
        duration = max(other["duration"], base.dt)
        return {"base": base.replace(faults=tuple(f for f in base.faults if f.at < duration)), "duration": duration}
    if field == "dt" and other["dt"] > base.duration:  # a step no longer than the run
        base = base.replace(duration=other["dt"])
    return {"base": base, field: other[field]}


def expensive_capability(name, value):
    """method="simulate" runs a Monte Carlo per probe: minutes, not a bug to find here."""
    return name == "method" and isinstance(value, str) and value == "simulate"


ENTRIES: dict[str, Entry] = {
    "capability": Entry(lambda kw: hauv.capability(**kw), capability_args(), capability_kinds, check_capability,
                        aliases={"thrusters": ("weights", "failed"), "max_speed": ("tolerance",),
                                 "tolerance": ("max_speed",)},
                        skip=expensive_capability),
    # A current the thrusters cannot hold is refused naming the speed (and what else it was asked with).
    "holding_power": Entry(lambda kw: hauv.holding_power(**kw), holding_power_args(), holding_power_kinds,
                           check_holding_power,
                           aliases={name: ("speed",) for name in ("vehicle", "margin", "failed", "weights", "allocation",
                                                                  "direction_deg", "thrusters")}
                           | {"thrusters": ("speed", "weights")}),
    "VehicleParams": Entry(lambda kw: hauv.VehicleParams(**kw), vehicle_param_args(),
                           _lift({n: REAL for n in hauv.PARAM_NAMES}), check_vehicle_params,
                           aliases={n: ("mass matrix",) for n in hauv.PARAM_NAMES}),
    "VehicleParams.scaled": Entry(lambda kw: kw["base"].scaled(kw["factors"]),
                                  st.fixed_dictionaries({"base": st.sampled_from(VEHICLES),
                                                         "factors": vec_of(fl(0.65, 1.35), len(hauv.FACTOR_NAMES))}),
                                  lambda kw: {"factors": VEC(len(hauv.FACTOR_NAMES))}, check_scaled,
                                  aliases={"factors": (*hauv.FACTOR_NAMES, "mass matrix")}),
    "Vehicle": Entry(lambda kw: hauv.Vehicle(**kw), st.fixed_dictionaries({"params": st.none() | st.sampled_from(VEHICLES)}),
                     _lift({"params": INST(hauv.VehicleParams, optional=True)}), check_vehicle),
    "Vehicle.derivative": Entry(lambda kw: hauv.Vehicle(hauv.VehicleParams()).derivative(**kw),
                                st.fixed_dictionaries({"state": state_args(), "tau": vec_of(fl(-300, 300), 3),
                                                       "current": vec_of(fl(-1, 1), 2)}),
                                _lift({"state": VEC(6), "tau": VEC(3), "current": VEC(2)}), check_derivative),
    "Thruster": Entry(lambda kw: hauv.Thruster(**kw),
                      st.fixed_dictionaries({"x": fl(-1, 1), "y": fl(-1, 1), "angle_deg": fl(-360, 360),
                                             "forward_max": fl(1, 300), "reverse_max": fl(1, 300),
                                             "time_constant": fl(0, 0.5), "rate_limit": st.none() | fl(1, 1e4)}),
                      _lift(THRUSTER_KINDS), check_thruster),
    "ThrusterLayout": Entry(lambda kw: hauv.ThrusterLayout(**kw),
                            # (theta in (90, 180) can cancel the yaw lever d_f sin + d_s cos: rank 2)
                            st.fixed_dictionaries({"theta_deg": st.none() | fl(10, 80),
                                                   "d_f": st.none() | fl(0.05, 1), "d_s": st.none() | fl(0.05, 1),
                                                   "limit": st.none() | fl(1, 500)}),
                            _lift({n: OPT_REAL for n in ("theta_deg", "d_f", "d_s", "limit")}), check_symmetric_layout,
                            aliases={n: ("rank",) for n in ("theta_deg", "d_f", "d_s")}),
    "ThrusterLayout.from_thrusters": Entry(
        lambda kw: hauv.ThrusterLayout.from_thrusters(**kw),
        layouts.map(lambda lay: {"thrusters": list(lay.thrusters)}),
        _lift({"thrusters": K("seq", cls=hauv.Thruster, count=(3, 8))}),
        lambda lay, kw, c: check_layout(lay, tuple(kw["thrusters"])) if isinstance(kw["thrusters"], (list, tuple))
        else None, aliases={"thrusters": ("rank", "thruster")}),
    "allocate": Entry(lambda kw: hauv.allocate(**kw), allocate_args(), allocate_kinds,
                      lambda U, kw, c: check_allocation(U, kw), aliases={"layout": ("weights", "bounds")}),
    "Current": Entry(lambda kw: hauv.Current(**kw), current_kwargs(), _lift(CURRENT_KINDS), check_current,
                     aliases={"speed": ("speed_bounds",), "direction_deg": ("direction_bounds_deg",)}),
    "Current.constant": Entry(lambda kw: hauv.Current.constant(**kw),
                              st.fixed_dictionaries({"speed": fl(0, 1), "direction_deg": heading}),
                              _lift({"speed": REAL, "direction_deg": REAL}), check_constant_current),
    "Current.gauss_markov": Entry(lambda kw: hauv.Current.gauss_markov(**kw),
                                  st.fixed_dictionaries({"speed": fl(0, 1), "direction_deg": heading,
                                                         "speed_sigma": fl(0, 0.1)}),
                                  _lift({"speed": REAL, "direction_deg": REAL, "speed_sigma": REAL}), check_current),
    "ThrusterFault": Entry(lambda kw: hauv.ThrusterFault(**kw), fault_kwargs(4, TINY.duration),
                           _lift({"thruster": INT(0), "at": REAL, "remaining": REAL, "known_after": OPT_REAL}),
                           check_fault),
    "RandomFault": Entry(lambda kw: hauv.RandomFault(**kw),
                         st.fixed_dictionaries({"at": st.tuples(fl(0, 0.2), fl(0.2, 0.4)), "remaining": fl(0, 0.99),
                                                "known_after": st.none() | fl(0, 1) | st.tuples(fl(0, 0.5), fl(0.5, 1))}),
                         _lift({"at": K("pair"), "remaining": REAL, "known_after": OPT_DRAWN}), check_random_fault),
    "SlidingMode": Entry(lambda kw: hauv.SlidingMode(**kw), smc_kwargs,
                         _lift({"lam": TRIPLE, "beta": TRIPLE, "phi": TRIPLE, "current_feedforward": BOOL}),
                         check_controller),
    "PD": Entry(lambda kw: hauv.PD(**kw), pd_kwargs, _lift({"kp": TRIPLE, "kd": TRIPLE}), check_controller),
    "SlidingMode.force": Entry(_force_call, force_args.map(lambda kw: {**kw, "law": hauv.SlidingMode()}),
                               _lift(FORCE_KINDS), check_force),
    "PD.force": Entry(_force_call, force_args.map(lambda kw: {**kw, "law": hauv.PD()}), _lift(FORCE_KINDS), check_force),
    "SlidingMode.lyapunov": Entry(_lyapunov_call,
                                  force_args.map(lambda kw: {"law": hauv.SlidingMode(), "state": kw["state"],
                                                             "target": kw["target"], "vehicle": kw["vehicle"]}),
                                  _lift({k: v for k, v in FORCE_KINDS.items() if k != "current"}), check_lyapunov),
    "SlidingMode.bind": Entry(lambda kw: hauv.SlidingMode().bind(**kw),
                              st.fixed_dictionaries({"vehicle": st.none() | st.sampled_from(VEHICLES)}),
                              _lift({"vehicle": INST(hauv.VehicleParams, optional=True)}),
                              lambda law, kw, c: check_bound_law(law, kw)),
    "Scenario": Entry(lambda kw: hauv.Scenario(**kw), scenario_kwargs(), _lift(SCENARIO_KINDS), check_scenario,
                      aliases=SCENARIO_ALIASES),
    "Scenario.replace": Entry(lambda kw: kw["base"].replace(**{k: v for k, v in kw.items() if k != "base"}),
                              st.tuples(scenarios, scenario_kwargs(), st.sampled_from(sorted(SCENARIO_KINDS))).map(
                                  _replace_args),
                              lambda kw: {k: v for k, v in SCENARIO_KINDS.items() if k in kw or k in ("dt", "target")},
                              lambda s, kw, c: check_scenario(s, {k: v for k, v in kw.items() if k != "base"}, c),
                              aliases=SCENARIO_ALIASES),
    "simulate": Entry(lambda kw: hauv.simulate(**kw), simulate_args(), simulate_kinds,
                      lambda r, kw, c: check_simulate_call(r, c, kw),
                      aliases={"scenario": ("weights",)}),
    "monte_carlo": Entry(lambda kw: hauv.monte_carlo(**kw), simulate_args(mc=True), monte_carlo_kinds,
                         lambda r, kw, c: check_mc(r, kw, c),
                         aliases={"scenario": ("weights", "at", "random_fault"), "random_fault": ("at",)},
                         skip=too_costly_runs),
    "compare": Entry(lambda kw: hauv.compare(**kw),
                     st.fixed_dictionaries({"scenario": scenarios, "runs": st.integers(1, 2),
                                            "seed": st.integers(0, 2**64 - 1), "progress": st.just(False),
                                            "controllers": st.dictionaries(st.sampled_from(["smc", "pd", "x"]),
                                                                           controllers, min_size=1, max_size=2)}),
                     _lift({"scenario": INST(hauv.Scenario, optional=True), "controllers": K("ctrl_map"),
                            "runs": INT(1, 50_000_000), "seed": SEED}),
                     check_compare, aliases={"controllers": ("controller",)}, skip=too_costly_runs),
    "run_seed": Entry(lambda kw: hauv.run_seed(**kw),
                      st.fixed_dictionaries({"seed": st.integers(0, 2**64 - 1), "index": st.integers(0, 2**64 - 1)}),
                      _lift({"seed": SEED, "index": INT(0, 2**64 - 1)}), check_run_seed),
}


@pytest.mark.parametrize("name", sorted(ENTRIES))
@given(data=st.data())
def test_entry(name, data):
    """Every public callable: valid arguments give a correct answer; one argument replaced by
    anything gives a correct answer or a HauvError naming it (a TypeError for a wrong kind)."""
    entry = ENTRIES[name]
    kw = data.draw(entry.valid, label="valid arguments")
    kinds = entry.kinds(kw)
    if data.draw(st.integers(0, 9), label="mutate") == 0:
        check_rule(lambda: entry.call(kw), None, sanity=lambda r, c: entry.check(r, kw, c) if entry.check else None,
                   label=f"{name}(valid)")
        return
    param = data.draw(st.sampled_from(sorted(kinds)), label="parameter")
    value = data.draw(odd(kinds[param]), label=f"{param} =")
    assume(not entry.skip(param, value))
    kw2 = {**kw, param: value}
    verdict = kind_of(value, kinds[param])
    note(f"verdict for {param}: {verdict}")
    check_rule(lambda: entry.call(kw2), param, aliases=entry.aliases.get(param, ()), wrong_kind=verdict == "type",
               must_refuse=verdict in ("type", "value"),
               sanity=(lambda r, c: entry.check(r, kw2, c)) if entry.check else None, label=name)


# ------------------------------------------------------------------------------------------
# 4. Properties across arguments: headings and directions are angles
# ------------------------------------------------------------------------------------------

angles_any = st.one_of(fl(-1e6, 1e6), st.floats(allow_nan=False, allow_infinity=False),
                       st.sampled_from([1e20, -1e20, 360.0 * 2**40 + 90.0, 1e11, 3.6e12 + 90.0, 1.7976931348623157e308,
                                        450.0, -270.0, 360090.0, 1e9 + 0.5]))


def _close_runs(r1, r2) -> None:
    assert r1.diverged == r2.diverged, f"diverged {r1.diverged} vs {r2.diverged} for the same angle"
    assert r1.state.shape == r2.state.shape
    cols = [0, 1, 3, 4, 5]
    assert np.allclose(r1.state[:, cols], r2.state[:, cols], rtol=1e-6, atol=1e-6), "trajectories differ"
    assert angle_close(np.degrees(r1.state[:, 2]), np.degrees(r2.state[:, 2]), 1e-4), "headings differ"
    assert np.allclose(r1.current, r2.current, rtol=1e-6, atol=1e-9), "currents differ"
    assert angle_close(r1.heading_error_deg(), r2.heading_error_deg(), 1e-4), "heading errors differ"
    for name in hauv.METRIC_NAMES:
        a, b = r1.metrics[name], r2.metrics[name]
        assert (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-6), (name, a, b)


@given(h=angles_any, which=st.sampled_from(["target", "start", "current"]))
def test_headings_and_directions_are_angles(h, which):
    """A heading or current direction h deg is refused, or gives the run of h mod 360 (the
    package treats 450 deg as 90 deg; beyond some size a double cannot say which angle)."""
    base = hauv.Scenario(duration=0.5, dt=0.05, uncertainty=0.2)

    def build(v):
        if which == "target":
            return base.replace(target=(0.5, -0.3, v))
        if which == "start":
            return base.replace(start=(0.1, 0.2, v))
        return base.replace(current=hauv.Current(speed=0.4, direction_deg=v))

    param = {"target": "target", "start": "start", "current": "direction_deg"}[which]
    s = check_rule(lambda: build(h), param, label=f"{which} heading {h}")
    if isinstance(s, Refused):
        return
    ref = build(reduced(h))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r1, r2 = hauv.simulate(s, seed=3), hauv.simulate(ref, seed=3)
    note(f"h={h}, reduced={reduced(h)}")
    _close_runs(r1, r2)


@given(h=angles_any)
def test_controller_target_heading_is_an_angle(h):
    for law in (hauv.SlidingMode(), hauv.PD()):
        state = [0.1, -0.1, 0.3, 0.0, 0.1, 0.0]
        f = check_rule(lambda: law.force(state, (0.0, 0.0, h)), "target", label=f"{type(law).__name__}.force")
        if isinstance(f, Refused):
            continue
        ref = law.force(state, (0.0, 0.0, reduced(h)))
        assert np.allclose(f, ref, rtol=1e-6, atol=1e-6), f"force {f} for {h} deg, {ref} for {reduced(h)} deg"


@given(h=angles_any)
def test_thruster_angle_is_an_angle(h):
    t = check_rule(lambda: hauv.Thruster(0.2, -0.3, h), "angle_deg", label="Thruster")
    if isinstance(t, Refused):
        return
    ref = hauv.Thruster(0.2, -0.3, reduced(h))
    assert np.allclose(t.column(), ref.column(), atol=1e-9), (t.column(), ref.column())


# ------------------------------------------------------------------------------------------
# 5. Scenario files
# ------------------------------------------------------------------------------------------


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, (datetime.datetime, datetime.date, datetime.time)):
        return v.isoformat()
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k), ensure_ascii=False)} = {toml_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"no TOML for {v!r}")


def toml_text(doc: dict) -> str:
    return "".join(f"{json.dumps(str(k), ensure_ascii=False)} = {toml_value(v)}\n" for k, v in doc.items())


@st.composite
def toml_docs(draw):
    doc: dict = {"duration": 0.5, "dt": 0.05}
    for key, s in (("start", pose.map(list)), ("target", pose.map(list)), ("uncertainty", fl(0, 0.6))):
        if draw(st.booleans()):
            doc[key] = draw(s)
    if draw(st.booleans()):
        preset = draw(st.sampled_from([None, "paper", "bluerov2_heavy"]))
        base = VEHICLES[1] if preset == "bluerov2_heavy" else VEHICLES[0]
        names = draw(st.lists(st.sampled_from(["m", "izz", "x_u", "n_r", "x_uu"]), unique=True, max_size=2))
        table = {n: getattr(base, n) * draw(fl(0.9, 1.1)) for n in names}
        if preset:
            table["preset"] = preset
        doc["vehicle"] = table
    n = 4
    layout = draw(st.sampled_from(["none", "symmetric", "preset", "tables"]))
    if layout == "symmetric":
        full = {"theta_deg": draw(fl(20, 70)), "d_f": draw(fl(0.1, 0.5)), "d_s": draw(fl(0.1, 0.5)),
                "limit": draw(fl(50, 200))}
        doc["thrusters"] = {k: v for k, v in full.items() if draw(st.booleans())}
    elif layout == "preset":
        doc["thrusters"] = {"preset": draw(st.sampled_from(["paper", "bluerov2_heavy"]))}
    elif layout == "tables":
        lay = draw(layouts)
        n = len(lay)
        doc["thruster"] = [{k: v for k, v in dataclasses.asdict(t).items() if v is not None} for t in lay.thrusters]
    if draw(st.booleans()):
        faults = []
        for _ in range(draw(st.integers(1, 2))):
            # before 0.3 s: the CLI run below is 0.3 s long
            f = {"thruster": draw(st.integers(0, n - 1)), "at": draw(fl(0, 0.25))}
            if draw(st.booleans()):
                f["remaining"] = draw(fl(0, 0.99))
            if draw(st.booleans()):
                f["known_after"] = draw(st.one_of(fl(0, 1), st.just("never")))
            faults.append(f)
        doc["fault"] = faults
    if draw(st.booleans()):
        c = draw(current_kwargs())
        keys = draw(st.lists(st.sampled_from(sorted(c)), unique=True, max_size=4))
        table = {k: (list(c[k]) if isinstance(c[k], tuple) else c[k]) for k in keys if c[k] is not None}
        if "speed_bounds" in table:
            table["speed"] = c["speed"]
        if "direction_bounds_deg" in table:
            table["direction_deg"] = c["direction_deg"]
        doc["current"] = table
    return doc


TOML_ODD = st.one_of(
    st.booleans(), st.text(max_size=6), st.integers(-2**63, 2**63 - 1), st.sampled_from(INT_EDGES[:12]),
    st.sampled_from(["10", "1e3", "nan", "never", "paper", "bluerov2_heavy", "", "inf", "0.5"]),
    st.sampled_from(FLOAT_EDGES), st.floats(), st.lists(st.one_of(st.floats(), st.integers(-9, 9)), max_size=4),
    st.sampled_from([[], [[1.0]], ["a"], [True], [1.0, "a"], [{"a": 1}], {}, {"a": 1.0}, {"preset": "paper"}]),
    st.dictionaries(st.sampled_from(["m", "x", "speed", "preset", "a"]), st.floats(-1, 1), max_size=2),
    st.datetimes(), st.dates(), st.times(),
)


@st.composite
def mutated_docs(draw):
    """A valid document with one value (or whole table) replaced, a key removed, or an unknown
    key added; returns (doc, the key the error must name or None when unchanged)."""
    doc = draw(toml_docs())
    slots = [(doc, k) for k in doc]
    for k, v in list(doc.items()):
        if isinstance(v, dict):
            slots += [(v, kk) for kk in v]
        elif isinstance(v, list) and v and isinstance(v[0], dict):
            slots += [(t, kk) for t in v for kk in t]
    how = draw(st.sampled_from(["none", "value", "value", "value", "delete", "unknown"]))
    if how == "none":
        return doc, None
    if how == "unknown":
        tables = [doc] + [v for v in doc.values() if isinstance(v, dict)] + \
                 [t for v in doc.values() if isinstance(v, list) for t in v if isinstance(t, dict)]
        target = draw(st.sampled_from(tables))
        key = draw(st.sampled_from(["mass", "Duration", "speed_bound", "angle", "theta", "presets", "x_udot_", "é"]))
        target[key] = draw(TOML_ODD | fl(0, 1))
        return doc, key
    table, key = draw(st.sampled_from(slots))
    if how == "delete":
        del table[key]
        return doc, key
    table[key] = draw(TOML_ODD)
    return doc, key


def key_aliases(key) -> tuple:
    """Names an error about `key` may use instead: a thruster's field can make the layout
    rank-deficient, a vehicle's the mass matrix indefinite."""
    if key in THRUSTER_KINDS:
        return ("thruster", "rank")
    if key in ("theta_deg", "d_f", "d_s"):
        return ("rank",)
    if key in hauv.PARAM_NAMES:
        return ("mass matrix",)
    if key == "thruster":
        return ("fault", "thrusters")
    # A mean outside its bounds: the error may name either.
    return {"speed": ("speed_bounds",), "direction_deg": ("direction_bounds_deg",)}.get(key, ())


def _toml_path(text: str) -> Path:
    path = Path(tempfile.mkstemp(suffix=".toml", dir=ROOT)[1])
    path.write_text(text, encoding="utf-8")
    return path


NUMBER_EXCEPTIONS = {("vehicle", "preset"), ("thrusters", "preset")}


def _wrong_kind_leaves(doc):
    """(where, value) of every value in a document that is no number where a number belongs."""
    out = []

    def walk(where, v, key):
        if isinstance(v, list):
            for x in v:
                walk(where, x, key)
        elif isinstance(v, dict):
            out.append((where, v))
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            if (where[:1] + (key,)) in NUMBER_EXCEPTIONS and v in ("paper", "bluerov2_heavy"):
                return
            if where[:1] == ("fault",) and key == "known_after" and v == "never":
                return
            out.append((where, v))

    for k, v in doc.items():
        if isinstance(v, list) and v and all(isinstance(t, dict) for t in v):
            for t in v:
                for kk, x in t.items():
                    walk((k, kk), x, kk)
        elif isinstance(v, dict):
            for kk, x in v.items():
                walk((k, kk), x, kk)
        else:
            walk((k,), v, k)
    return out


def check_scenario_matches_doc(s, doc) -> None:
    """An accepted file: every value in it is a number where a number belongs, and is used."""
    assert isinstance(s, hauv.Scenario)
    bad = _wrong_kind_leaves(doc)
    assert not bad, f"values of the wrong kind accepted: {bad}"
    for k in hconfig.TOP_KEYS:
        if k in doc:
            v = doc[k]
            assert getattr(s, k) == (tuple(map(float, v)) if isinstance(v, list) else float(v)), k
    if "vehicle" in doc:
        preset = hconfig.VEHICLE_PRESETS[doc["vehicle"].get("preset", "paper")]()
        for name in hauv.PARAM_NAMES:
            assert getattr(s.vehicle, name) == float(doc["vehicle"].get(name, getattr(preset, name))), name
    if "thrusters" in doc:
        t = dict(doc["thrusters"])
        want = hconfig.LAYOUT_PRESETS[t["preset"]]() if "preset" in t else hauv.ThrusterLayout(**t)
        assert s.thrusters.thrusters == want.thrusters
    if "thruster" in doc:
        assert len(s.thrusters) == len(doc["thruster"])
        for got, t in zip(s.thrusters.thrusters, doc["thruster"]):
            assert got == hauv.Thruster(**t)
    if "fault" in doc:
        assert len(s.faults) == len(doc["fault"])
        for got, f in zip(s.faults, doc["fault"]):
            f = dict(f)
            if f.get("known_after") == "never":
                f["known_after"] = None
            assert got == hauv.ThrusterFault(**f)
    if "current" in doc:
        for k, v in doc["current"].items():
            assert getattr(s.current, k) == (tuple(map(float, v)) if isinstance(v, list) else float(v)), k


@given(case=mutated_docs())
def test_scenario_files(case):
    """hauv.config.load, Scenario.from_toml and `hauv simulate --config` on a generated file
    with one value changed: the file is refused naming the key, or every value is used."""
    doc, key = case
    text = toml_text(doc)
    note(text)
    path = _toml_path(text)
    try:
        parsed = tomllib.loads(text)
        loaded = check_rule(lambda: hconfig.load(path), key, aliases=(str(path), *key_aliases(key)), label="config.load")
        if not isinstance(loaded, Refused):
            assert repr(loaded) == repr(parsed), f"config.load changed the file's values: {loaded!r}"  # NaN != NaN
        s = check_rule(lambda: hauv.read_scenario(path), key, aliases=(str(path), *key_aliases(key)),
                       sanity=lambda r, c: check_scenario_matches_doc(r, parsed), label="Scenario.from_toml")
        if key is None:
            assert not isinstance(s, Refused)
        code, out, err = run_cli(["simulate", "--config", str(path), "--dt", "0.05", "--duration", "0.3"])
        if isinstance(s, Refused) and key not in ("duration", "dt"):
            check_cli_error(code, err, (key, str(path), *key_aliases(key)), "simulate --config")
        elif code == 0:
            check_cli_simulate_output(out)
        else:
            assert key is not None, f"hauv simulate --config: a valid file refused: {err!r}"
            check_cli_error(code, err, (key, str(path), *key_aliases(key)), "simulate --config")
    finally:
        path.unlink(missing_ok=True)


APPLY_KINDS = {"base": INST(hauv.Scenario), "config": K("mapping"), "current": K("mapping")}


@given(data=st.data())
def test_config_apply(data):
    """hauv.io.apply(base, config, source, current, **overrides), a public function that
    takes unchecked mappings: one argument, or one value inside `config`, replaced."""
    doc = data.draw(toml_docs(), label="config")
    kw = {"base": TINY, "config": doc, "source": "test.toml", "current": {}}
    which = data.draw(st.sampled_from(["none", "base", "config", "current", "inside", "override", "current_value"]))
    param, verdict = None, "ok"
    if which in ("base", "config", "current"):
        value = data.draw(odd(APPLY_KINDS[which]), label=which)
        kw[which], param, verdict = value, which, kind_of(value, APPLY_KINDS[which])
    elif which == "inside":
        doc2, key = data.draw(mutated_docs(), label="config with a change")
        kw["config"] = doc2
        for where in (doc2, *[v for v in doc2.values() if isinstance(v, dict)]):
            if key in where and where[key] is not None:
                where[key] = data.draw(st.one_of(st.just(where[key]), ANY, TOML_ODD), label="python value")
                break
        param, verdict = key, "grey"
    elif which == "override":
        name = data.draw(st.sampled_from(sorted(set(SCENARIO_KINDS) - {"current"}) + ["extra_faults"]))
        value = data.draw(odd(SCENARIO_KINDS.get(name, K("seq", cls=hauv.ThrusterFault))), label=name)
        kw[name], param = value, name
        verdict = kind_of(value, SCENARIO_KINDS.get(name, K("seq", cls=hauv.ThrusterFault)))
    elif which == "current_value":
        name = data.draw(st.sampled_from(sorted(CURRENT_KINDS)))
        value = data.draw(odd(CURRENT_KINDS[name]), label=name)
        kw["current"], param, verdict = {name: value}, name, kind_of(value, CURRENT_KINDS[name])
    aliases = {"extra_faults": ("fault",), "faults": ("fault",), "thrusters": ("fault", "thruster")}.get(param, ()) \
        + (key_aliases(param) if which in ("inside", "current_value") else ())
    base, config, source, current = kw.pop("base"), kw.pop("config"), kw.pop("source"), kw.pop("current")
    check_rule(lambda: hconfig.apply(base, config, source, current, **kw), param, aliases=aliases,
               wrong_kind=verdict == "type", must_refuse=verdict in ("type", "value"),
               sanity=_is_scenario, label="config.apply")


def _is_scenario(result, caught) -> None:
    assert isinstance(result, hauv.Scenario), result


# ------------------------------------------------------------------------------------------
# 6. The command line
# ------------------------------------------------------------------------------------------


@contextlib.contextmanager
def fast_figures():
    """The figures take seconds and are no input check: replaced by empty files."""
    import hauv.plotting as plotting

    names = tuple(n for n in ("plot_run", "plot_montecarlo", "plot_watch_circle", "plot_error_vs_factors",
                              "plot_error_vs_fault", "plot_capability") if hasattr(plotting, n))
    saved = {n: getattr(plotting, n) for n in names + ("save", "save_all")}
    for n in names:
        setattr(plotting, n, lambda *a, **k: None)
    plotting.save = lambda fig, path, *a, **k: Path(path).write_bytes(b"")

    def save_all(figures, alongside=None, done=None, processes=2):
        for path, make in figures.items():
            plotting.save(make(), path)
        return alongside() if alongside is not None else None

    plotting.save_all = save_all
    try:
        yield
    finally:
        for n, f in saved.items():
            setattr(plotting, n, f)


def run_cli(argv, figures: bool = False):
    """hauv.cli.main(argv) in process: (exit code, stdout, stderr). An exception escaping
    main is what a user sees as a traceback."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.ExitStack() as stack:
        if not figures:
            stack.enter_context(fast_figures())
        stack.enter_context(contextlib.redirect_stdout(out))
        stack.enter_context(contextlib.redirect_stderr(err))
        caught = stack.enter_context(warnings.catch_warnings(record=True))
        warnings.simplefilter("always")
        try:
            with time_limit(60.0):
                code = cli.main(list(argv))
        except SystemExit as exc:
            code = exc.code
        except Hang as exc:
            raise AssertionError(f"hauv {' '.join(argv)}: hang") from exc
        except BaseException as exc:  # noqa: BLE001
            if isinstance(exc, KeyboardInterrupt):
                raise
            raise AssertionError(f"hauv {' '.join(map(str, argv))}: traceback: {_exc_name(exc)}: {exc}") from exc
    del caught
    return code, out.getvalue(), err.getvalue()


def _argv_id(value):
    """Test ids: the command line itself."""
    if isinstance(value, (list, tuple)) and all(isinstance(v, str) for v in value) and value and value[0] in (
            "simulate", "montecarlo", "reproduce", "capability", "fly"):
        return " ".join(value)
    if isinstance(value, list) and not value:
        return "(no arguments)"
    return "names"


ARGPARSE_ERROR = re.compile(r"^hauv( \w+)?: error: ")


def _error_lines(err: str) -> list[str]:
    return [ln for ln in err.splitlines() if ln.strip() and "\r" not in ln and not ln.startswith(("monte carlo", "reproduce"))]


def check_cli_error(code, err, names, what) -> None:
    """Bad input: exit 2, no traceback, one error line naming the option."""
    assert "Traceback" not in err, f"hauv {what}: traceback:\n{err}"
    assert code == 2, f"hauv {what}: exit {code!r} on bad input; stderr: {err!r}"
    lines = _error_lines(err)
    assert lines, f"hauv {what}: exit 2 without a message"
    if lines[0].startswith("usage:"):
        assert ARGPARSE_ERROR.match(lines[-1]), f"hauv {what}: {lines[-1]!r}"
        assert sum(1 for ln in lines if "error:" in ln) == 1
    else:
        assert len(lines) == 1 and lines[0].startswith("error: "), f"hauv {what}: not one error line: {lines!r}"
    line = lines[-1]
    assert any(n in line for n in names), f"hauv {what}: error does not name {' or '.join(map(repr, names))}: {line!r}"


def check_cli_simulate_output(out: str) -> dict:
    """Good input: the metrics are printed, finite unless the run is marked DIVERGED."""
    lines = out.splitlines()
    assert lines and "steps of" in lines[0], out
    metrics = {}
    for ln in lines[1:]:
        parts = ln.split()
        if len(parts) == 2 and parts[0] in hauv.METRIC_NAMES:
            metrics[parts[0]] = float(parts[1])
    assert set(metrics) == set(hauv.METRIC_NAMES), out
    if "DIVERGED" not in lines[0]:
        assert all(math.isfinite(v) for v in metrics.values()), f"NaN metrics of a run not marked DIVERGED:\n{out}"
    return metrics


def fmt(x) -> str:
    """A number for the command line. Negative numbers in exponent form are written
    positionally: argparse takes "-1e-05" for an option (test_cli_negative_exponent)."""
    if isinstance(x, str):
        return x
    r = repr(float(x))
    return np.format_float_positional(float(x), trim="-") if r.startswith("-") and "e" in r else r


ODD_FLOAT_STRINGS = ["nan", "NaN", "inf", "-inf", "Infinity", "1e400", "-1e400", "1e300", "-1e300", "1e-300", "5e-324",
                     "-0", "0", "-1", "abc", "", "1,5", "0x10", "1_0", "\uff15", "1e", "1 2", "--", "1e20", "-1e20"]
ODD_INT_STRINGS = ["-1", "0", "18446744073709551616", "18446744073709551615", "99999999999999999999999", "1.5", "1e3",
                   "abc", "", "0x10", "-0", "\u0663", "2.0", "nan"]
FLOAT_OPTIONS = {
    # option: (number of values, valid strategy of one value, names an error may use)
    "--duration": (1, fl(0.2, 0.6), ("duration", "dt")),
    "--dt": (1, st.sampled_from([0.02, 0.05, 0.1]), ("dt", "duration")),
    "--uncertainty": (1, fl(0, 0.6), ("uncertainty",)),
    "--start": (3, st.one_of(xy, heading), ("start",)),
    "--target": (3, st.one_of(xy, heading), ("target",)),
    "--current-speed": (1, fl(0, 1), ("current-speed", "speed")),
    "--current-direction-deg": (1, heading, ("current-direction-deg", "direction")),
    "--lam": (3, fl(1, 10), ("lam",)),
    "--beta": (3, fl(0, 2), ("beta",)),
    "--phi": (3, fl(0.05, 0.5), ("phi",)),
    "--kp": (3, fl(10, 300), ("kp",)),
    "--kd": (3, fl(0, 300), ("kd",)),
    "--fault-remaining": (1, fl(0, 0.99), ("fault-remaining", "remaining")),
    "--fault-known-after": (1, fl(0, 1), ("fault-known-after", "known_after")),
}
SMC_ONLY, PD_ONLY = ("--lam", "--beta", "--phi", "--no-feedforward"), ("--kp", "--kd")
FAULT_DETAIL = ("--fault-remaining", "--fault-known-after", "--fault-never-known")


@st.composite
def cli_scenario_args(draw, montecarlo=False):
    """Valid scenario/controller options, as {option: [values]} (flags map to []). The
    montecarlo variant may repeat --controller."""
    opts: dict = {"--duration": [fmt(draw(fl(0.2, 0.6)))], "--dt": [fmt(draw(st.sampled_from([0.02, 0.05, 0.1])))]}
    if montecarlo:
        kinds = draw(st.lists(st.sampled_from(["smc", "pd"]), max_size=2))
    else:
        kinds = draw(st.lists(st.sampled_from(["smc", "pd"]), max_size=1))
    if kinds:
        opts["--controller"] = kinds
    run = set(kinds or ["smc"])
    for opt, (nargs, s, _) in FLOAT_OPTIONS.items():
        if opt in ("--duration", "--dt") or opt in FAULT_DETAIL:
            continue
        if (opt in SMC_ONLY and "smc" not in run) or (opt in PD_ONLY and "pd" not in run):
            continue
        if draw(st.integers(0, 4)) == 0:
            opts[opt] = [fmt(draw(s)) for _ in range(nargs)]
    for flag in ("--constant-current", "--no-feedforward"):
        if (flag not in SMC_ONLY or "smc" in run) and draw(st.integers(0, 3)) == 0:
            opts[flag] = []
    if draw(st.booleans()):
        opts["--scenario"] = [draw(st.sampled_from(["simulation", "experiment"]))]
    if draw(st.booleans()):
        opts["--allocation"] = [draw(st.sampled_from(hauv.ALLOCATION_METHODS))]
    if draw(st.integers(0, 2)) == 0:
        opts["--fault"] = [[str(draw(st.integers(0, 3))), fmt(draw(fl(0, 0.15)))]
                           for _ in range(draw(st.integers(1, 2)))]
    if "--fault" in opts or (montecarlo and draw(st.booleans())):
        if montecarlo and "--fault" not in opts:
            lo = draw(fl(0, 0.1))
            opts["--random-fault"] = [fmt(lo), fmt(lo + draw(fl(0, 0.1)))]
        if draw(st.booleans()):
            opts["--fault-remaining"] = [fmt(draw(fl(0, 0.99)))]
        if draw(st.booleans()):
            opts["--fault-known-after"] = [fmt(draw(fl(0, 1)))]
        elif draw(st.booleans()):
            opts["--fault-never-known"] = []
    opts["--seed"] = [str(draw(st.integers(0, 2**64 - 1)))]
    return opts


def flatten(opts: dict) -> list[str]:
    argv = []
    for opt, vals in opts.items():
        if opt in ("--fault", "--controller") and vals and isinstance(vals, list):
            for v in vals:
                argv += [opt, *(v if isinstance(v, list) else [v])]
        else:
            argv += [opt, *vals]
    return argv


CONFLICTS = [
    # (change to valid options, names the error must use)
    (lambda o: {**o, "--controller": ["smc"], "--kp": ["1", "1", "1"]}, ("kp",)),
    (lambda o: {**{k: v for k, v in o.items() if k not in SMC_ONLY}, "--controller": ["pd"], "--lam": ["1", "1", "1"]},
     ("lam",)),
    (lambda o: {**{k: v for k, v in o.items() if k not in SMC_ONLY}, "--controller": ["pd"], "--no-feedforward": []},
     ("no-feedforward",)),
    (lambda o: {**{k: v for k, v in o.items() if k not in ("--fault", "--random-fault", *FAULT_DETAIL)},
                "--fault-remaining": ["0.5"]}, ("fault-remaining",)),
    (lambda o: {**{k: v for k, v in o.items() if k not in ("--fault", "--random-fault", *FAULT_DETAIL)},
                "--fault-never-known": []}, ("fault-never-known",)),
    (lambda o: {**o, "--fault": [["0", "0.1"]], "--fault-never-known": [], "--fault-known-after": ["1"]},
     ("fault-never-known", "fault-known-after")),
    (lambda o: {**o, "--fault": [["4", "0.1"]], "--scenario": ["simulation"]}, ("fault", "thruster")),
    (lambda o: {**o, "--fault": [["1.5", "0.1"]]}, ("fault", "thruster")),
    (lambda o: {**o, "--fault": [["0", "-1"]]}, ("fault", "at")),
    (lambda o: {**o, "--start": ["1", "2"]}, ("start",)),
    (lambda o: {**o, "--controller": ["mpc"]}, ("controller",)),
    (lambda o: {**o, "--allocation": ["lsq"]}, ("allocation",)),
    (lambda o: {**o, "--scenario": ["paper"]}, ("scenario",)),
    (lambda o: {**o, "--config": [str(ROOT / "missing.toml")]}, ("config", "missing.toml")),
    (lambda o: {**o, "--bogus": []}, ("bogus",)),
]


@st.composite
def cli_cases(draw, montecarlo=False):
    """(argv options, names, must_fail): valid options, or one option given an odd value,
    or a combination that cannot be carried out."""
    opts = draw(cli_scenario_args(montecarlo))
    how = draw(st.sampled_from(["none", "value", "value", "conflict"]))
    if how == "none":
        return opts, None, False, None
    if how == "conflict":
        change, names = draw(st.sampled_from(CONFLICTS))
        return change(opts), names, True, None
    opt = draw(st.sampled_from(sorted(FLOAT_OPTIONS) + ["--seed", "--fault"]))
    if opt == "--seed":
        opts["--seed"] = [draw(st.sampled_from(ODD_INT_STRINGS) | st.integers(-2**70, 2**70).map(str))]
        return opts, ("seed",), None, None
    if opt == "--fault":
        i = draw(st.integers(0, 1))
        pair = ["0", "0.1"]
        pair[i] = draw(st.sampled_from(ODD_FLOAT_STRINGS))
        opts["--fault"] = [pair]
        return opts, ("fault", "thruster", "at"), None, None
    nargs, s, names = FLOAT_OPTIONS[opt]
    vals = [fmt(draw(s)) for _ in range(nargs)]
    i = draw(st.integers(0, nargs - 1))
    vals[i] = draw(st.sampled_from(ODD_FLOAT_STRINGS))
    if opt in SMC_ONLY:
        opts = {k: v for k, v in opts.items() if k not in PD_ONLY}
        opts["--controller"] = ["smc"]
    if opt in PD_ONLY:
        opts = {k: v for k, v in opts.items() if k not in SMC_ONLY}
        opts["--controller"] = ["pd"]
    if opt in FAULT_DETAIL and "--fault" not in opts and "--random-fault" not in opts:
        opts["--fault"] = [["0", "0.1"]]
    if opt == "--fault-known-after":
        opts.pop("--fault-never-known", None)
    opts[opt] = vals
    # An angle accepted must act as itself modulo 360: compared with the reduced value below.
    angle = (opt in ("--start", "--target") and i == 2) or opt == "--current-direction-deg"
    return opts, names, None, (opt, i) if angle else None


def _parse_float(s: str) -> Optional[float]:
    try:
        return float(s)
    except ValueError:
        return None


def _must_fail(opts, names, must_fail) -> bool:
    if must_fail:
        return True
    if names is None:
        return False
    # A value that Python does not read as a number, or that is not finite, is never valid.
    for opt, vals in opts.items():
        for v in (x for vv in vals for x in (vv if isinstance(vv, list) else [vv])):
            f = _parse_float(v)
            if opt in FLOAT_OPTIONS or opt in ("--fault", "--random-fault"):
                if f is None or not math.isfinite(f):
                    return True
    return False


@given(case=cli_cases())
def test_cli_simulate(case):
    opts, names, must_fail, angle = case
    argv = ["simulate", *flatten(opts)]
    note(" ".join(argv))
    code, out, err = run_cli(argv)
    if names is None:
        assert code == 0 and "Traceback" not in err, f"hauv {' '.join(argv)}: exit {code} on good input: {err!r}"
        check_cli_simulate_output(out)
        return
    if _must_fail(opts, names, must_fail) or code != 0:
        check_cli_error(code, err, names, " ".join(argv))
        return
    metrics = check_cli_simulate_output(out)
    if angle is not None:
        opt, i = angle
        vals = list(opts[opt])
        vals[i] = repr(reduced(float(vals[i])))
        code2, out2, _ = run_cli(["simulate", *flatten({**opts, opt: vals})])
        assert code2 == 0
        ref = check_cli_simulate_output(out2)
        for k in hauv.METRIC_NAMES:
            a, b = metrics[k], ref[k]
            assert (math.isnan(a) and math.isnan(b)) or math.isclose(a, b, rel_tol=1e-4, abs_tol=1e-5), \
                f"{opt} {opts[opt][i]} is not the angle {vals[i]}: {k} {a} vs {b}"


@given(opts=cli_scenario_args(), fmt_=st.sampled_from(["csv", "parquet"]))
def test_cli_simulate_out(opts, fmt_):
    """--out and --format: the files are written where asked, in the format asked."""
    d = Path(tempfile.mkdtemp(dir=ROOT)) / "sub" / "dir"
    argv = ["simulate", *flatten(opts), "--format", fmt_, "--out", str(d)]
    try:
        code, stdout, err = run_cli(argv)
        assert code == 0, err
        check_cli_simulate_output(stdout)
        assert (d / f"run.{fmt_}").is_file() and (d / "metrics.json").is_file() and (d / "run.png").exists()
        json.loads((d / "metrics.json").read_text())
    finally:
        shutil.rmtree(d.parent.parent, ignore_errors=True)


@st.composite
def cli_mc_cases(draw):
    opts, names, must_fail, angle = draw(cli_cases(montecarlo=True))
    opts["--runs"] = [str(draw(st.integers(1, 3)))]
    if draw(st.booleans()):
        opts["--threads"] = [str(draw(st.integers(1, 2)))]
    if draw(st.booleans()):
        opts["--keep-every"] = [str(draw(st.integers(0, 5)))]
    if draw(st.integers(0, 4)):
        opts["--no-progress"] = []
    if names is None and draw(st.booleans()):
        which = draw(st.sampled_from(["--runs", "--threads", "--keep-every", "--random-fault"]))
        if which == "--random-fault":
            opts.pop("--fault", None)
            lo, hi = ["0.0", "0.1"]
            pair = [lo, hi]
            pair[draw(st.integers(0, 1))] = draw(st.sampled_from(ODD_FLOAT_STRINGS + ["0.2", "5", "-0.1"]))
            opts["--random-fault"] = pair
            names = ("random-fault", "at")
            must_fail = None
        else:
            vals = {"--runs": ["0", "-1", "50000001", "abc", "1.5", "", "18446744073709551616", "nan"],
                    "--threads": ["0", "-1", "1025", "99999999999", "abc", "1.5", "", "nan"],
                    "--keep-every": ["-1", "abc", "1.5", "", "nan", "99999999999999999999999"]}[which]
            value = draw(st.sampled_from(vals))
            opts[which] = [value]
            names = (which.lstrip("-"), which.lstrip("-").replace("-", "_"))
            # A huge --keep-every is a legitimate request (keep the first state only).
            must_fail = value != "99999999999999999999999"
    return opts, names, must_fail, angle


@given(case=cli_mc_cases())
def test_cli_montecarlo(case):
    opts, names, must_fail, _ = case
    d = Path(tempfile.mkdtemp(dir=ROOT))
    argv = ["montecarlo", *flatten(opts), "--out", str(d)]
    note(" ".join(argv))
    try:
        code, out, err = run_cli(argv)
        if names is None:
            assert code == 0 and "Traceback" not in err, f"hauv {' '.join(argv)}: exit {code}: {err!r}"
        elif _must_fail(opts, names, must_fail) or code != 0:
            check_cli_error(code, err, names, " ".join(argv))
            return
        runs = int(opts["--runs"][0])
        n_controllers = len(dict.fromkeys(opts.get("--controller") or ["smc"]))
        assert f"{runs} runs per controller" in out
        summary = json.loads((d / "summary.json").read_text())
        assert len(summary["controllers"]) == n_controllers
        import pandas as pd

        df = pd.read_csv(d / "runs.csv")
        assert len(df) == runs * n_controllers
        ok = ~df["diverged"].astype(bool)
        assert finite(df.loc[ok, list(hauv.METRIC_NAMES)].to_numpy()), "NaN metrics of runs that did not diverge"
    finally:
        shutil.rmtree(d, ignore_errors=True)


# Ranges the static envelope's numeric options allow (an odd string that reads as a number in
# range, such as "1_0", is a good value).
CAPABILITY_RANGES = {"--direction-step": lambda v: 0 < v <= 180, "--margin": lambda v: 0 <= v < 1,
                     "--max-speed": lambda v: 0 < v <= 100, "--tolerance": lambda v: 0 < v <= 1.5}
CAPABILITY_BAD = {
    "--direction-step": (ODD_FLOAT_STRINGS + ["181", "360", "0.001"], ("direction-step",)),
    "--margin": (ODD_FLOAT_STRINGS + ["1", "1.5"], ("margin",)),
    "--max-speed": (ODD_FLOAT_STRINGS + ["101"], ("max-speed", "max_speed")),
    "--tolerance": (ODD_FLOAT_STRINGS + ["10"], ("tolerance",)),
    "--failed": (["-1", "4", "1.5", "ALL", "", "nan", "18446744073709551616", "one"], ("failed",)),
    "--preset": (["bluerov", "", "PAPER"], ("preset",)),
    "--vehicle": (["@missing", "@latin1"], ("missing.toml", "latin1.toml")),
    # simulate-only options with --method static (the default)
    "--runs": (["5"], ("runs",)),
    "--radius": (["2"], ("radius",)),
    "--duration": (["10"], ("duration",)),
    "--seed": (["1"], ("seed",)),
    "--threads": (["1"], ("threads",)),
    "--controller": (["pd"], ("controller",)),
    "--allocation": (["clip"], ("allocation",)),
}


@given(data=st.data())
def test_cli_capability(data):
    """`hauv capability` (static): good options give the envelopes; one bad option exit 2."""
    d = Path(tempfile.mkdtemp(dir=ROOT))
    opts = {"--direction-step": [data.draw(st.sampled_from(["90", "120", "180"]))],
            "--failed": [data.draw(st.sampled_from(["none", "0", "all"]))], "--no-progress": []}
    if data.draw(st.booleans()):
        opts["--preset"] = [data.draw(st.sampled_from(["paper", "bluerov2_heavy"]))]
    if data.draw(st.booleans()):
        opts["--margin"] = [fmt(data.draw(fl(0, 0.5)))]
    if data.draw(st.booleans()):
        opts["--max-speed"] = [fmt(data.draw(fl(0.5, 3)))]
    names, must_fail = None, False
    if data.draw(st.integers(0, 3)):
        opt = data.draw(st.sampled_from(sorted(CAPABILITY_BAD)))
        values, names = CAPABILITY_BAD[opt]
        value = data.draw(st.sampled_from(values), label=opt)
        value = {"@missing": str(ROOT / "missing.toml"), "@latin1": str(_non_utf8_toml())}.get(value, value)
        opts[opt] = [value]
        f = _parse_float(value)
        must_fail = opt not in CAPABILITY_RANGES or f is None or not math.isfinite(f) or not CAPABILITY_RANGES[opt](f)
        if opt == "--direction-step" and not must_fail and 360.0 / f > 10_000:
            must_fail = None  # thousands of directions: slow, not wrong
            assume(False)
    argv = ["capability", *flatten(opts), "--out", str(d)]
    note(" ".join(argv))
    try:
        code, out, err = run_cli(argv)
        if names is not None and (must_fail or code != 0):
            check_cli_error(code, err, names, " ".join(argv))
        else:
            assert code == 0, f"hauv {' '.join(argv)}: exit {code}: {err!r}"
            lines = [ln for ln in out.splitlines() if ln.startswith("capability-L")]
            assert len(lines) == 2, out
            for ln in lines:  # A and B always; C and D (worst failure) unless --failed none
                numbers = ln.split("(")[2].split(")")[0].split(", ")
                shown = numbers[:2] if opts["--failed"] == ["none"] else numbers
                assert "nan" not in shown, f"hauv {' '.join(argv)}: {ln}"
            assert (d / "capability.csv").is_file() and (d / "capability.json").is_file()
    finally:
        shutil.rmtree(d, ignore_errors=True)


BAD_SEEDS = st.one_of(st.integers(max_value=-1).map(str), st.integers(min_value=2**64).map(str),
                      st.sampled_from(["1.5", "abc", "", "1e3", "0x10", "nan", "inf", "2.0", "--", "1 2"]))


@given(seed=BAD_SEEDS, progress=st.booleans())
def test_cli_reproduce_argument_errors(seed, progress):
    """`hauv reproduce` with a bad seed: exit 2 naming it (before minutes of work)."""
    d = Path(tempfile.mkdtemp(dir=ROOT))
    argv = ["reproduce", "--out", str(d / "out"), "--seed", seed] + ([] if progress else ["--no-progress"])
    try:
        code, out, err = run_cli(argv, figures=True)
        check_cli_error(code, err, ("seed",), " ".join(argv))
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.mark.parametrize("argv, names", [
    (["reproduce"], ("--out",)),
    (["reproduce", "--out"], ("--out",)),
    (["reproduce", "--out", "x", "--bogus"], ("bogus",)),
    ([], ("command", "COMMAND")),
    (["fly"], ("fly",)),
    (["montecarlo", "--runs", "2"], ("--out",)),
    (["simulate", "--format", "xml"], ("format",)),
], ids=_argv_id)
def test_cli_usage_errors(argv, names):
    code, out, err = run_cli(argv)
    check_cli_error(code, err, names, " ".join(argv))


def test_cli_version_and_help():
    code, out, err = run_cli(["--version"])
    assert code == 0 and hauv.__version__ in out
    for sub in ("simulate", "montecarlo", "reproduce"):
        code, out, err = run_cli([sub, "--help"])
        assert code == 0 and "usage:" in out


def run_hauv(*args, timeout=120.0, stdin=subprocess.DEVNULL):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    try:
        return subprocess.run([sys.executable, "-m", "hauv", *args], capture_output=True, text=True, errors="replace",
                              timeout=timeout, cwd=ROOT, env=env, stdin=stdin)
    except subprocess.TimeoutExpired as exc:
        raise AssertionError(f"hauv {' '.join(args)}: hang ({timeout:g} s)") from exc


def check_process_error(p, names, what) -> None:
    assert p.returncode >= 0, f"hauv {what}: killed by signal {-p.returncode} (abort/crash)"
    check_cli_error(p.returncode, p.stderr, names, what)


def _non_utf8_toml() -> Path:
    path = ROOT / "latin1.toml"
    path.write_bytes("# Szenario f\u00fcr das Becken\nduration = 1.0\n".encode("latin-1"))
    return path


def _unwritable_dir() -> str:
    blocker = ROOT / "a-file"
    blocker.write_text("")
    return str(blocker / "x")


@pytest.mark.parametrize("args, names", [
    (("simulate", "--dt", "1e-300"), ("dt",)),
    (("simulate", "--duration", "1e300"), ("duration",)),
    (("simulate", "--duration", "nan"), ("duration",)),
    (("simulate", "--config", "@latin1"), ("latin1.toml",)),
    (("simulate", "--duration", "0.5", "--dt", "0.05", "--out", "@unwritable"), ("a-file",)),
    (("simulate", "--duration", "0.5", "--dt", "0.05", "--out", "/proc/hauv-nonexistent/dir/x"), ("hauv-nonexistent",)),
    (("montecarlo", "--runs", "0", "--out", "@tmp"), ("runs",)),
    (("montecarlo", "--duration", "0.5", "--dt", "0.05", "--runs", "2", "--scheduler", "not an address", "--out", "@tmp"),
     ("scheduler",)),
    (("reproduce", "--seed", "-1", "--out", "@tmp"), ("seed",)),
    (("reproduce", "--seed", "18446744073709551616", "--out", "@tmp"), ("seed",)),
    (("reproduce", "--seed", "1.5", "--out", "@tmp"), ("seed",)),
], ids=_argv_id)
def test_cli_subprocess_errors(args, names):
    """A handful in a real process: exit 2, one error line, no traceback, no crash."""
    subst = {"@latin1": lambda: str(_non_utf8_toml()), "@unwritable": _unwritable_dir,
             "@tmp": lambda: tempfile.mkdtemp(dir=ROOT)}
    args = tuple(subst[a]() if a in subst else a for a in args)
    p = run_hauv(*args)
    check_process_error(p, names, " ".join(args))


def test_cli_subprocess_good_input():
    p = run_hauv("simulate", "--duration", "0.5", "--dt", "0.05")
    assert p.returncode == 0 and "Traceback" not in p.stderr, p.stderr
    check_cli_simulate_output(p.stdout)


# ------------------------------------------------------------------------------------------
# 7. Regressions for known problem classes
# ------------------------------------------------------------------------------------------


def _scenario(**kw):
    return hauv.Scenario(duration=0.5, dt=0.05, **kw)


KNOWN = [
    # (label, call, parameter named, wrong kind?)
    ("Scenario(target=(0,0,1e20))", lambda: _scenario(target=(0, 0, 1e20)), "target", False),
    ("Current(direction_deg=1e20)", lambda: hauv.Current(direction_deg=1e20), "direction_deg", False),
    ("run_seed(0, 2**64)", lambda: hauv.run_seed(0, 2**64), "index", False),
    ("run_seed(0, -1)", lambda: hauv.run_seed(0, -1), "index", False),
    ("run_seed(2**64, 0)", lambda: hauv.run_seed(2**64, 0), "seed", False),
    ("Scenario(thrusters='paper')", lambda: _scenario(thrusters="paper"), "thrusters", True),
    ("Scenario(vehicle='paper')", lambda: _scenario(vehicle="paper"), "vehicle", True),
    ("Scenario(current='x')", lambda: _scenario(current="x"), "current", True),
    ("Vehicle('paper')", lambda: hauv.Vehicle("paper"), "params", True),
    ("allocate([0,0,0], 'paper')", lambda: hauv.allocate([0, 0, 0], "paper"), "layout", True),
    ("monte_carlo(client='tcp://x')", lambda: hauv.monte_carlo(TINY, runs=2, client="tcp://x", progress=False), "client",
     True),
    ("simulate('x')", lambda: hauv.simulate("x"), "scenario", True),
    ("simulate(controller='smc')", lambda: hauv.simulate(TINY, "smc"), "controller", True),
    ("SlidingMode().force(zeros(6), vehicle='paper')", lambda: hauv.SlidingMode().force(np.zeros(6), vehicle="paper"),
     "vehicle", True),
    ("SlidingMode().force(zeros(6), vehicle=0)", lambda: hauv.SlidingMode().force(np.zeros(6), vehicle=0), "vehicle",
     True),
    ("Scenario.from_toml(path, base='x')", lambda: hauv.read_scenario(_toml_path("duration = 1.0\n"), base="x"),
     "base", True),
    ("Scenario.from_toml(path, base=0)", lambda: hauv.read_scenario(_toml_path("duration = 1.0\n"), base=0),
     "base", True),
    ("config.apply('x', {}, 'src')", lambda: hconfig.apply("x", {}, "src"), "base", True),
    # (the contents of a scenario mapping are judged as file content: any HauvError naming the key)
    ("config.apply(TINY, {'vehicle': 5}, 'src')", lambda: hconfig.apply(TINY, {"vehicle": 5}, "src"), "vehicle", False),
    ("config.apply(TINY, {'current': 5}, 'src')", lambda: hconfig.apply(TINY, {"current": 5}, "src"), "current", False),
    ("config.apply(TINY, {}, 'src', extra_faults=5)", lambda: hconfig.apply(TINY, {}, "src", extra_faults=5), "fault",
     True),
    ("simulate(allocation=np.array(['exact']))", lambda: hauv.simulate(TINY, allocation=np.array(["exact"])),
     "allocation", True),
    ("allocate([0,0,0], method=StrLike('exact'))", lambda: hauv.allocate([0, 0, 0], method=StrLike("exact")), "method",
     True),
    ("allocate([0,0,0], method=5)", lambda: hauv.allocate([0, 0, 0], method=5), "method", True),
    ("Current(speed=None)", lambda: hauv.Current(speed=None), "speed", True),
    ("SlidingMode(lam='abc')", lambda: hauv.SlidingMode(lam="abc"), "lam", True),
    ("VehicleParams(m=2**1100)", lambda: hauv.VehicleParams(m=2**1100), "m", False),
    ("VehicleParams(m=True)", lambda: hauv.VehicleParams(m=True), "m", True),
    ("VehicleParams(m='80')", lambda: hauv.VehicleParams(m="80"), "m", True),
    ("Current(speed_bounds=5)", lambda: hauv.Current(speed_bounds=5), "speed_bounds", True),
    ("Current(speed_bounds={0.4: 0, 0.6: 0})", lambda: hauv.Current(speed_bounds={0.4: 0, 0.6: 0}), "speed_bounds", True),
    ("Current(speed_mu=0)", lambda: hauv.Current(speed_mu=0.0), "speed_mu", False),
    ("Current(direction_sigma_deg=-1)", lambda: hauv.Current(direction_sigma_deg=-1.0), "direction_sigma_deg", False),
    ("Current(speed_bounds=(0.6, 0.7))", lambda: hauv.Current(speed_bounds=(0.6, 0.7)), "speed_bounds", False),
    ("RandomFault(at={0.1: 0, 0.2: 0})", lambda: hauv.RandomFault(at={0.1: 0, 0.2: 0}), "at", True),
    ("RandomFault(at=5)", lambda: hauv.RandomFault(at=5), "at", True),
    ("monte_carlo(progress='no')", lambda: hauv.monte_carlo(TINY, runs=2, progress="no"), "progress", True),
    ("monte_carlo(chunk_size=-5)", lambda: hauv.monte_carlo(TINY, runs=2, progress=False, chunk_size=-5), "chunk_size",
     False),
    ("monte_carlo(runs='2')", lambda: hauv.monte_carlo(TINY, runs="2", progress=False), "runs", True),
    ("simulate(seed=1.5)", lambda: hauv.simulate(TINY, seed=1.5), "seed", True),
    ("compare(TINY, [PD()])", lambda: hauv.compare(TINY, [hauv.PD()], runs=2, progress=False), "controllers", True),
    ("compare(TINY, {'a': 5})", lambda: hauv.compare(TINY, {"a": 5}, runs=2, progress=False), "controller", True),
    ("monte_carlo(random_fault='x')",
     lambda: hauv.monte_carlo(TINY, runs=2, random_fault="x", progress=False), "random_fault", True),
    ("Vehicle().derivative([1e200]*6, zeros(3))", lambda: hauv.Vehicle().derivative([1e200] * 6, np.zeros(3)), "state",
     False),
    ("PD().force([1e300]*6)", lambda: hauv.PD().force([1e300] * 6), "state", False),
    ("ThrusterLayout(theta_deg=30, thrusters=[...])",
     lambda: hauv.ThrusterLayout(theta_deg=30.0, thrusters=ring(3).thrusters), "thrusters", True),
    ("ThrusterLayout.from_thrusters(ThrusterLayout())",
     lambda: hauv.ThrusterLayout.from_thrusters(hauv.ThrusterLayout()), "thrusters", True),
    ("ThrusterLayout.from_thrusters(None)", lambda: hauv.ThrusterLayout.from_thrusters(None), "thrusters", True),
    ("compare(TINY, {'a': None})", lambda: hauv.compare(TINY, {"a": None}, runs=1, progress=False), "controller", True),
    ("monte_carlo(keep_every=2**64)", lambda: hauv.monte_carlo(TINY, runs=1, keep_every=2**64, progress=False),
     "keep_every", False),
    ("VehicleParams(m=np.timedelta64(1, 's'))", lambda: hauv.VehicleParams(m=np.timedelta64(1, "s")), "m", True),
    ("Scenario(faults=np.array(0.0))", lambda: _scenario(faults=np.array(0.0)), "faults", True),
    ("Current.constant(speed=1.7976931348623157e308)", lambda: hauv.Current.constant(speed=1.7976931348623157e308),
     "speed", False),
    # Options of method="simulate" given to "static": refused (any HauvError), not ignored.
    ("capability(runs='many')", lambda: hauv.capability(directions_deg=[0.0], failed=None, runs="many"), "runs", False),
    ("capability(controller='pd')", lambda: hauv.capability(directions_deg=[0.0], failed=None, controller="pd"),
     "controller", False),
    ("capability(dt=nan)", lambda: hauv.capability(directions_deg=[0.0], failed=None, dt=NAN), "dt", False),
    ("SlidingMode().force(zeros(6), target=(0, 0, 1e20))",
     lambda: hauv.SlidingMode().force(np.zeros(6), target=(0.0, 0.0, 1e20)), "target", False),
    ("SlidingMode().force(zeros(6), current=(1e300, 0))",
     lambda: hauv.SlidingMode().force(np.zeros(6), current=(1e300, 0.0)), "current", False),
    ("SlidingMode().lyapunov([1e200]*6)", lambda: hauv.SlidingMode().lyapunov([1e200] * 6), "state", False),
    ("Scenario(faults={})", lambda: _scenario(faults={}), "faults", True),
    ("allocate([1,0,0], bounds=(np.full(4, -50+3j), [50.0]*4))",
     lambda: hauv.allocate([1.0, 0.0, 0.0], bounds=(np.full(4, -50 + 3j), [50.0] * 4)), "bounds", True),
    ("allocate([0,0,0], bounds=3)", lambda: hauv.allocate([0.0, 0.0, 0.0], bounds=3), "bounds", True),
    ("run_seed(0, np.timedelta64(1, 's'))", lambda: hauv.run_seed(0, np.timedelta64(1, "s")), "index", True),
    ("simulate(TINY, PD(kd=1.7976931348623157e308))",
     lambda: hauv.simulate(TINY, hauv.PD(kd=1.7976931348623157e308)), ("kd", "controller"), False),
    ("simulate(Scenario(target=(1e300, 0, 0)))", lambda: hauv.simulate(_scenario(target=(1e300, 0.0, 0.0))), "target",
     False),
    ("simulate(TINY, PD(kp=1.7976931348623157e308))",
     lambda: hauv.simulate(TINY, hauv.PD(kp=1.7976931348623157e308)), ("kp", "controller"), False),
]
NAN_FROM_FINITE = {"Vehicle().derivative([1e200]*6, zeros(3))", "PD().force([1e300]*6)",
                   "SlidingMode().force(zeros(6), current=(1e300, 0))", "SlidingMode().lyapunov([1e200]*6)"}


REFUSED_OR_CORRECT = {"Scenario(target=(0,0,1e20))", "Current(direction_deg=1e20)", *NAN_FROM_FINITE,
                      "SlidingMode().force(zeros(6), target=(0, 0, 1e20))", "simulate(TINY, PD(kp=1.7976931348623157e308))",
                      "simulate(TINY, PD(kd=1.7976931348623157e308))",
                      "simulate(Scenario(target=(1e300, 0, 0)))"}


@pytest.mark.parametrize("label, call, param, kind", KNOWN, ids=[k[0] for k in KNOWN])
def test_known_problem_cases(label, call, param, kind):
    def sanity(result, caught):
        if label in NAN_FROM_FINITE:
            assert finite(result), f"{label} = {result}: NaN/inf from finite input"
        if label.startswith("Scenario(target"):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _close_runs(hauv.simulate(result), hauv.simulate(_scenario(target=(0, 0, reduced(1e20)))))
        if label.startswith("Current(direction"):
            check_current(result, {"direction_deg": 1e20}, caught)
        if label.startswith("SlidingMode().force(zeros(6), target"):
            ref = hauv.SlidingMode().force(np.zeros(6), target=(0.0, 0.0, reduced(1e20)))
            assert np.allclose(result, ref), f"force {result} for 1e20 deg, {ref} for the same angle {reduced(1e20)} deg"
        if label.startswith("simulate(TINY"):
            check_run(result, TINY, None, "exact", 0, caught)
        if label.startswith("simulate(Scenario(target"):
            check_run(result, result.scenario, None, "exact", 0, caught)

    check_rule(call, param, wrong_kind=kind, must_refuse=label not in REFUSED_OR_CORRECT, sanity=sanity, label=label)


def test_config_non_utf8_file():
    path = _non_utf8_toml()
    for call in (lambda: hconfig.load(path), lambda: hauv.read_scenario(path)):
        r = check_rule(call, str(path), label="non-UTF-8 TOML")
        assert isinstance(r, Refused)
    code, out, err = run_cli(["simulate", "--config", str(path)])
    check_cli_error(code, err, (str(path),), "simulate --config latin1.toml")


@pytest.mark.parametrize("label, path", [
    ("missing file", lambda: ROOT / "missing.toml"),
    ("a directory", lambda: ROOT),
    ("empty string", lambda: ""),
    ("None", lambda: None),
    ("a list", lambda: ["a.toml"]),
    ("a float", lambda: 1.5),
])
def test_config_load_unreadable_path(label, path):
    """A path that cannot be read is a HauvError naming it, by the rule's letter (the CLI
    turns an OSError into exit 2 already)."""
    p = path()
    names = (str(p), "path") if str(p) else ("path", "empty")
    kind = not isinstance(p, (str, os.PathLike))
    check_rule(lambda: hconfig.load(p), names, wrong_kind=kind, label=f"config.load({label})")
    check_rule(lambda: hauv.read_scenario(p), names, wrong_kind=kind, label=f"Scenario.from_toml({label})")


@pytest.mark.parametrize("value", ["0", "False", "True"])
def test_config_load_int_is_not_a_path(value):
    """open() takes an int as a file descriptor: config.load(0) reads stdin (and closes it)."""
    code = ("import hauv.io, sys\n"
            f"try:\n    r = hauv.io.load({value})\n"
            "except hauv.HauvError as e:\n    print('refused', type(e).__mro__[1:4], e); sys.exit(0)\n"
            "print('accepted', r); sys.exit(3)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert p.returncode == 0, f"hauv.io.load({value}) with stdin empty: {p.stdout.strip()} {p.stderr.strip()[-300:]}"
    assert "TypeError" in p.stdout, f"hauv.io.load({value}): refused, but not with a TypeError: {p.stdout}"


@pytest.mark.parametrize("text, key", [
    ('[vehicle]\npreset = [1]\n', "preset"),
    ('[thrusters]\npreset = {a = 1}\n', "preset"),
    ('[vehicle]\npreset = 5\n', "preset"),
    ('fault = 5\n', "fault"),
    ('[[fault]]\nthruster = 0\n', "at"),
    ('[[fault]]\nthruster = 0\nat = 1.0\nknown_after = "sometime"\n', "known_after"),
    ('[[thruster]]\nx = 0.0\n', "thruster"),
    ('[current]\nspeed_bounds = [0.1]\n', "speed_bounds"),
    ('[current]\nspeed_bounds = 0.5\n', "speed_bounds"),
    ('duration = 1979-05-27\n', "duration"),
    ('target = [0.0, 0.0, 1e20]\n', "target"),
    ('[current]\ndirection_deg = 1e20\n', "direction_deg"),
    ('duration = 1e300\n', "duration"),
    ('[vehicle]\nm = 1' + '0' * 340 + '\n', "m"),
])
def test_config_known_cases(text, key):
    path = _toml_path(text)
    try:
        parsed = tomllib.loads(text)
        check_rule(lambda: hauv.read_scenario(path), key, aliases=(str(path),),
                   sanity=lambda r, c: (check_scenario_matches_doc(r, parsed), simulate_ok(r.replace(duration=0.5, dt=0.05))
                                        if key in ("target", "direction_deg") else None),
                   label=f"from_toml({text!r})")
        if key in ("target", "direction_deg"):
            s = hauv.read_scenario(path).replace(duration=0.5, dt=0.05)
            fixed = {"target": lambda: s.replace(target=(0.0, 0.0, reduced(1e20))),
                     "direction_deg": lambda: s.replace(current=dataclasses.replace(s.current, direction_deg=reduced(1e20),
                                                                                     direction_bounds_deg=None))}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _close_runs(hauv.simulate(s), hauv.simulate(fixed[key]()))
    except hauv.HauvError:
        pass  # refused while building the comparison: the file was refused, which check_rule judged
    finally:
        path.unlink(missing_ok=True)


@pytest.mark.parametrize("args, names", [
    (["simulate", "--duration", "1e300"], ("duration",)),
    (["simulate", "--dt", "1e-300"], ("dt",)),
    (["simulate", "--duration", "0.5", "--dt", "0.05", "--target", "0", "0", "1e20"], ("target",)),
    (["simulate", "--duration", "0.5", "--dt", "0.05", "--current-direction-deg", "1e20"], ("direction",)),
    (["simulate", "--duration", "0.5", "--dt", "0.05", "--format", "parquet"], ("format",)),
    (["simulate", "--duration", "0.5", "--dt", "0.05", "--fault", "0", "5"], ("fault", "at")),
    (["montecarlo", "--duration", "0.5", "--dt", "0.05", "--runs", "2", "--random-fault", "0", "5", "--out", "@tmp"],
     ("random-fault", "at")),
    (["montecarlo", "--duration", "0.5", "--dt", "0.05", "--runs", "1", "--keep-every", "99999999999999999999999",
      "--out", "@tmp"], ("keep-every", "keep_every")),
    (["capability", "--direction-step", "nan", "--out", "@tmp"], ("direction-step",)),
    (["capability", "--direction-step", "90", "--failed", "none", "--allocation", "clip", "--out", "@tmp"],
     ("allocation",)),
], ids=_argv_id)
def test_cli_known_cases(args, names):  # noqa: D103
    """Refused (exit 2) — or, for the angles, the run of the angle modulo 360."""
    args = [tempfile.mkdtemp(dir=ROOT) if a == "@tmp" else a for a in args]
    code, out, err = run_cli(args)
    if code == 0 and ("--target" in args or "--current-direction-deg" in args):
        ref_args = [repr(reduced(1e20)) if a == "1e20" else a for a in args]
        m1, m2 = check_cli_simulate_output(out), check_cli_simulate_output(run_cli(ref_args)[1])
        assert all(math.isclose(m1[k], m2[k], rel_tol=1e-4, abs_tol=1e-5) for k in m1), \
            f"{' '.join(args)} is not the run of {reduced(1e20)} deg:\n{m1}\n{m2}"
        return
    check_cli_error(code, err, names, " ".join(args))


@pytest.mark.parametrize("value", ["-1e-05", "-1E-3", "-2.5e+1"])
def test_cli_negative_exponent(value):
    """A negative number in exponent form is a number (argparse's own matcher takes it for
    an option: "expected 3 arguments")."""
    code, out, err = run_cli(["simulate", "--duration", "0.5", "--dt", "0.05", "--target", "0", "0", value])
    assert code == 0, f"hauv simulate --target 0 0 {value}: exit {code}: {err!r}"
    check_cli_simulate_output(out)


@pytest.mark.parametrize("steps", [1, 2, 3])
def test_divergence_in_the_last_step_is_reported(steps):
    """A run that blows up (here: the light BlueROV2 at dt = 0.3 s, which the explicit
    integrator cannot follow) is marked diverged with NaN metrics whichever step it happens
    in, and otherwise its metrics are those of its trajectory."""
    s = hauv.Scenario(duration=0.3 * steps, dt=0.3, vehicle=hauv.VehicleParams.bluerov2_heavy(), start=(1.0, 0.0, 0.0),
                      target=(0.0, 0.0, 0.0), uncertainty=0.0)
    check_rule(lambda: hauv.simulate(s, seed=0), None, sanity=lambda r, c: check_run(r, s, None, "exact", 0, c),
               label=f"simulate(BlueROV2, dt=0.3, {steps} steps)")
    kw = dict(scenario=s, runs=2, progress=False)
    check_rule(lambda: hauv.monte_carlo(**kw), None, sanity=lambda r, c: check_mc(r, kw, c),
               label=f"monte_carlo(BlueROV2, dt=0.3, {steps} steps)")


def test_large_runs_are_refused_not_crashed():
    """A run too long to keep is refused at once (not an allocation abort or an hour's work)."""
    code = ("import hauv\n"
            "try:\n    hauv.simulate(hauv.Scenario(duration=1e7, dt=0.01))\n"
            "except hauv.HauvError as e:\n    print('refused:', e)\n")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert p.returncode == 0 and "refused" in p.stdout and "duration" in p.stdout, (p.returncode, p.stdout, p.stderr[-500:])


def test_plots_of_odd_runs():
    """Run.plot, MonteCarloResult.plot and Comparison.plot on a diverged run and a sweep with
    a random failure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    diverging = hauv.Scenario(duration=1.0, dt=0.1, vehicle=hauv.VehicleParams.bluerov2_heavy(),
                              thrusters=hauv.ThrusterLayout(limit=1e5))
    wild = hauv.SlidingMode(lam=1e3, beta=1e3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = hauv.simulate(diverging, wild, allocation="pinv")
        assert run.diverged
        for obj in (run, hauv.simulate(TINY),
                    hauv.monte_carlo(TINY, runs=2, progress=False, random_fault=hauv.RandomFault((0.1, 0.3))),
                    hauv.monte_carlo(diverging, runs=2, controller=wild, allocation="pinv", progress=False),
                    hauv.compare(TINY, {"smc": hauv.SlidingMode(), "pd": hauv.PD()}, runs=2, progress=False)):
            fig = check_rule(obj.plot, None, label=f"{type(obj).__name__}.plot")
            plt.close(fig)


def test_presets_and_methods_without_arguments():
    for make in (hauv.ThrusterLayout.paper, hauv.ThrusterLayout.bluerov2_heavy, hauv.VehicleParams.paper,
                 hauv.VehicleParams.bluerov2_heavy, hauv.Scenario.paper_simulation, hauv.Scenario.paper_experiment):
        obj = check_rule(make, None, label=make.__qualname__)
        if isinstance(obj, hauv.ThrusterLayout):
            check_layout(obj, obj.thrusters)
        if isinstance(obj, hauv.Scenario):
            assert obj.steps in (6000, 9000)
