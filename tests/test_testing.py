"""hauv.testing: the strategies draw what they say, and assert_lyapunov_decrease passes the
designed sliding mode and catches a law with one sign flipped, built-in, Python or native."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings

import hauv
from hauv import design, testing
from hauv.testing import reference


@settings(max_examples=60, deadline=None)
@given(x=testing.states(), g=testing.targets(), p=testing.vehicles(), c=testing.currents(), lay=testing.layouts(),
       f=testing.faults())
def test_the_strategies_draw_within_their_defaults(x, g, p, c, lay, f):
    env = design.Envelope()
    assert x.shape == (6,) and math.hypot(x[0], x[1]) <= env.max_position_error + 1e-12
    assert abs(x[2]) <= math.radians(env.max_heading_error_deg) + 1e-12
    assert math.hypot(x[3], x[4]) <= env.max_speed + 1e-12 and abs(x[5]) <= env.max_yaw_rate
    assert g.shape == (3,) and np.all(np.abs(g[:2]) <= 10.0) and abs(g[2]) <= math.pi
    nominal = np.array(hauv.VehicleParams().to_list())
    ratio = np.divide(np.array(p.to_list()), nominal, out=np.ones(15), where=nominal != 0)
    assert np.all((ratio >= 0.65 - 1e-12) & (ratio <= 1.35 + 1e-12))
    assert np.hypot(*c) <= 0.6 + 1e-12
    assert 3 <= len(lay) <= 8 and np.linalg.matrix_rank(lay.matrix()) == 3
    assert len(f) <= 2 and len({q.thruster for q in f}) == len(f) and all(0 <= q.thruster < 4 for q in f)
    hauv.Scenario(faults=tuple(f))  # every drawn failure list is a valid scenario's


def test_the_designed_sliding_mode_passes():
    testing.assert_lyapunov_decrease(design.switching_gain().law(), max_examples=300)


class SignFlipped(hauv.Controller):
    """The designed sliding mode with the sign of its switching term's surge flipped."""

    def __init__(self):
        self.law = design.switching_gain().law()
        self.bare = hauv.SlidingMode(lam=self.law.lam, beta=(1e-9, 1e-9, 1e-9), phi=self.law.phi)

    def force(self, t, state, target, current):
        out = np.empty((len(state), 3))
        for i, (x, g, c) in enumerate(zip(state, target, current)):
            g_deg = (g[0], g[1], math.degrees(g[2]))
            full, bare = self.law.force(x, g_deg, c), self.bare.force(x, g_deg, c)
            # tau = model part + switching part; flip the switching part's body-x component.
            out[i] = full
            out[i, 0] = bare[0] - (full[0] - bare[0])
        return out


def test_a_law_with_one_sign_flipped_is_caught_with_its_counterexample():
    with pytest.raises(AssertionError, match=r"V does not decrease under .*dV/dt = .* at state \["):
        testing.assert_lyapunov_decrease(SignFlipped(), max_examples=300)


numba = pytest.importorskip("numba")


def test_a_native_law_is_checked_too():
    g = design.switching_gain()
    law = reference.native_sliding_mode(g.law())
    testing.assert_lyapunov_decrease(law, max_examples=200, exclude=_outside_layer(g))
    law.user_data[23:26] *= -1.0  # the function reads its beta from here: flip its sign
    with pytest.raises(AssertionError, match="V does not decrease"):
        testing.assert_lyapunov_decrease(law, max_examples=300, exclude=_outside_layer(g))


def _outside_layer(g):
    """The boundary layer of `g`'s law (a native law carries no phi hauv can read)."""
    lam, phi = np.array(g.lam), np.array(g.phi)

    def inside(x, target):
        return bool(np.any(np.abs(testing.sliding_surface(x, target, lam)) < phi))

    return inside


def test_bad_arguments_are_refused_by_kind_and_value():
    with pytest.raises(hauv.HauvTypeError, match="controller"):
        testing.assert_lyapunov_decrease("smc")
    with pytest.raises(hauv.HauvTypeError, match="V must be a callable"):
        testing.assert_lyapunov_decrease(hauv.PD(), V=3.0)
    with pytest.raises(hauv.ParameterError, match="uncertainty"):
        testing.vehicles(uncertainty=2.0)
    with pytest.raises(hauv.HauvTypeError, match="max_speed"):
        testing.currents(max_speed="fast")
    with pytest.raises(hauv.HauvTypeError, match="seed"):
        testing.assert_lyapunov_decrease(hauv.PD(), seed=[1])


def test_the_sliding_lyapunov_function_is_the_cores():
    """testing.sliding_lyapunov (numpy, through testing.sliding_surface) against the core's
    V = 1/2 s^T M_E s of SlidingMode.lyapunov, on random states, targets and vehicles."""
    rng = np.random.default_rng(7)
    law = hauv.SlidingMode(lam=[0.3, 0.4, 0.7])
    for _ in range(50):
        state = rng.uniform(-1, 1, 6) * [2, 2, 3, 0.5, 0.5, 0.3]
        target = rng.uniform(-1, 1, 3) * [2, 2, 3]
        vehicle = hauv.VehicleParams().scaled(rng.uniform(0.7, 1.3, 13))
        core = law.lyapunov(state, (target[0], target[1], math.degrees(target[2])), vehicle=vehicle)
        assert testing.sliding_lyapunov(state, target, vehicle, lam=law.lam) == pytest.approx(core, rel=1e-12)
