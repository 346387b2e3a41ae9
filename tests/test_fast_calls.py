"""The per-step calls' fast path (float64 numpy arrays read in place by the Rust bindings)
must answer exactly as the checked path (lists through hauv._validate) does, and hand every
other kind of argument to the checked path, so that its errors stay what they were."""

import copy
import math
import pickle

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import hauv

LAWS = [hauv.SlidingMode(), hauv.PD(), hauv.SlidingMode(offset_free=True, lam=3.0)]
LAYOUTS = [None, hauv.ThrusterLayout.bluerov2_heavy(), hauv.ThrusterLayout(theta_deg=20.0, limit=60.0)]

small = st.floats(-2.0, 2.0)
arrays = lambda n, lo=-2.0, hi=2.0: st.lists(st.floats(lo, hi), min_size=n, max_size=n)  # noqa: E731


def _matrix(layout):
    return (hauv.ThrusterLayout() if layout is None else layout).matrix()


@pytest.mark.parametrize("law", LAWS, ids=repr)
@given(state=arrays(6), target=arrays(3, -400.0, 400.0), current=arrays(2, -1.0, 1.0),
       integral=st.none() | arrays(3, -0.5, 0.5))
def test_force_on_arrays_tuples_and_lists_is_the_checked_paths_force(law, state, target, current, integral):
    # A vehicle given (the same nominal one) takes the checked path for the whole call.
    want = law.force(state, target, current, vehicle=hauv.VehicleParams(), integral=integral)
    for kind in (np.array, tuple, list):
        got = law.force(kind(state), kind(target), kind(current), integral=None if integral is None else kind(integral))
        assert type(got) is np.ndarray and got.dtype == np.float64 and got.shape == (3,)
        assert got.tolist() == want.tolist(), kind  # the same core evaluation, to the bit
    # Ints are numbers too (not bools: see the refusals below).
    assert law.force([int(v) for v in state]).tolist() == law.force(
        [float(int(v)) for v in state], vehicle=hauv.VehicleParams()).tolist()
    # The defaults: still water and the origin, heading 0.
    assert law.force(np.array(state)).tolist() == law.force(state, [0.0, 0.0, 0.0], [0.0, 0.0]).tolist()


@pytest.mark.parametrize("layout", LAYOUTS, ids=lambda lay: "paper" if lay is None else f"{len(lay)} thrusters")
@given(tau=arrays(3, -300.0, 300.0), frac=st.floats(0.1, 1.0))
def test_allocate_on_arrays_is_pinv_clip_and_the_checked_exact(layout, tau, frac):
    t = _matrix(layout)
    pinv = t.T @ np.linalg.solve(t @ t.T, np.array(tau))  # Eq. 69 with W = I, by numpy
    lay = hauv.ThrusterLayout() if layout is None else layout
    lo, hi = -frac * lay.reverse_max, frac * lay.forward_max
    assert np.allclose(hauv.allocate(np.array(tau), layout, "pinv"), pinv, rtol=1e-12, atol=1e-9)
    assert np.allclose(hauv.allocate(np.array(tau), layout, "clip"), np.clip(pinv, -lay.reverse_max, lay.forward_max),
                       rtol=1e-12, atol=1e-9)
    assert np.allclose(hauv.allocate(np.array(tau), layout, "clip", bounds=(lo, hi)), np.clip(pinv, lo, hi),
                       rtol=1e-12, atol=1e-9)
    for bounds in (None, (lo, hi)):
        want = hauv.allocate(list(tau), layout, "exact", bounds=None if bounds is None else [lo.tolist(), hi.tolist()])
        got = hauv.allocate(np.array(tau), layout, "exact", bounds=bounds)
        assert got.tolist() == want.tolist()


def _outcome(call):
    try:
        return "ok", np.asarray(call()).tolist()
    except Exception as exc:  # noqa: BLE001 - the point is to compare whatever is raised
        return type(exc), str(exc)


STATE = [0.3, -0.2, 0.1, 0.05, -0.02, 0.01]
# Arrays that are not float64, contiguous, 1-d, finite and of the right length, each with
# the list (or array) the checked path saw before the fast path existed.
ODD = {
    "nan": lambda v: np.array([math.nan, *v[1:]]),
    "inf": lambda v: np.array([*v[:-1], math.inf]),
    "short": lambda v: np.array(v[:-1]),
    "long": lambda v: np.array([*v, 0.0]),
    "2-d": lambda v: np.array([v]),
    "float32": lambda v: np.array(v, dtype=np.float32),
    "int": lambda v: np.array([int(x * 10) for x in v]),
    "bool": lambda v: np.array([x > 0 for x in v]),
    "complex": lambda v: np.array(v, dtype=complex),
    "big-endian": lambda v: np.array(v, dtype=">f8"),
    "strided": lambda v: np.repeat(np.array(v), 2)[::2],
    "object": lambda v: np.array(v, dtype=object),
    # Tuples and lists the fast path does not take (it takes floats and int64 ints only).
    "tuple with a bool": lambda v: (True, *v[1:]),
    "list with a complex": lambda v: [complex(v[0]), *v[1:]],
    "tuple with a string": lambda v: ("0.3", *v[1:]),
    "list with a NaN": lambda v: [math.nan, *v[1:]],
    "tuple with a huge int": lambda v: (2**70, *v[1:]),
    "short list": lambda v: list(v[:-1]),
    "nested list": lambda v: [list(v)],
    "tuple with a float32": lambda v: (np.float32(v[0]), *v[1:]),
    "list with None": lambda v: [None, *v[1:]],
    "tuple with a float subclass": lambda v: (_OddFloat(v[0]), *v[1:]),
}


class _OddFloat(float):
    """A float whose __float__ (what numpy asks) is not its value."""

    def __float__(self):
        return 2.0


@pytest.mark.parametrize("kind", sorted(ODD))
def test_other_arrays_get_the_checked_paths_answer(kind, monkeypatch):
    law, odd = hauv.SlidingMode(), ODD[kind]
    target, current, tau = [1.0, -1.0, 30.0], [0.1, 0.2], [30.0, -20.0, 5.0]
    cases = [
        (lambda: law.force(odd(STATE), target, current), "force state"),
        (lambda: law.force(np.array(STATE), odd(target), np.array(current)), "force target"),
        (lambda: law.force(np.array(STATE), np.array(target), odd(current)), "force current"),
        (lambda: law.force(np.array(STATE), integral=odd([0.1, 0.0, -0.1])), "force integral"),
        (lambda: hauv.allocate(odd(tau), method="exact"), "allocate tau"),
        (lambda: hauv.allocate(np.array(tau), method="clip", bounds=(odd([-50.0] * 4), np.full(4, 50.0))), "bounds"),
    ]
    fast = [_outcome(c) for c, _ in cases]
    # The same calls with the fast path refusing everything: the checked path alone.
    monkeypatch.setattr(hauv.model.thrusters, "_prebuilt", lambda layout, method: None)
    monkeypatch.setattr(type(law), "__getattribute__", _without_fast_path)
    for (c, label), got in zip(cases, fast):
        assert got == _outcome(c), f"{kind} {label}"


def _without_fast_path(self, name):
    value = object.__getattribute__(self, name)
    if name == "_nominal":
        return _NoFastPath(value)
    return value


class _NoFastPath:
    def __init__(self, law):
        self.law = law

    def force_fast(self, *args):
        return None


@pytest.mark.parametrize("call, match", [
    (lambda: hauv.SlidingMode().force(np.array([0.0, 0.0, 2e6, 0.0, 0.0, 0.0])), "state heading psi"),
    (lambda: hauv.SlidingMode().force(np.zeros(6), np.array([0.0, 0.0, 1e9])), "target heading"),
    (lambda: hauv.PD().force(np.array([0.0, 0.0, 0.0, 1e307, 0.0, 0.0])), "overflowed"),
    (lambda: hauv.allocate(np.zeros(3), bounds=(np.full(4, 10.0), np.full(4, -10.0))), "lo = 10 > hi = -10"),
], ids=["psi", "target heading", "overflow", "lo > hi"])
def test_what_the_core_refuses_is_refused_on_arrays(call, match):
    with pytest.raises(hauv.ParameterError, match=match):
        call()


def test_read_only_arrays_are_read_and_a_copied_or_unpickled_law_still_has_its_fast_path():
    state = np.array(STATE)
    state.flags.writeable = False
    law = hauv.SlidingMode(beta=0.7)
    want = law.force(STATE)
    assert law.force(state).tolist() == want.tolist()
    for other in (pickle.loads(pickle.dumps(law)), copy.deepcopy(law), copy.copy(law)):
        assert other == law and hash(other) == hash(law)
        assert other.force(state).tolist() == want.tolist()
    lay = hauv.ThrusterLayout(limit=70.0)
    again = pickle.loads(pickle.dumps(lay))
    tau = np.array([200.0, 0.0, 0.0])
    assert hauv.allocate(tau, again, "exact").tolist() == hauv.allocate(tau, lay, "exact").tolist()
