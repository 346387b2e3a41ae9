"""hauv.design: the switching gain of Eq. 47 and its counterexample search.

The designed beta is checked against V_dot computed independently of the design code: a
central finite difference of the public `SlidingMode.lyapunov` on the true plant along the
true plant's `Vehicle.derivative` under the law's `force` (the design itself uses the core's
exact `lyapunov_rate`). `HYPOTHESIS_PROFILE=deep` runs the search long.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import hauv
from hauv import design
from hauv.model.vehicle import FACTOR_NAMES


def vdot_fd(law: hauv.SlidingMode, plant: hauv.VehicleParams, state, target_rad, current, nominal=None) -> float:
    """V_dot by a central difference of V = 1/2 sigma^T M sigma (true M) along the true motion."""
    target = (target_rad[0], target_rad[1], math.degrees(target_rad[2]))
    tau = law.force(state, target, current, vehicle=nominal)
    xdot = hauv.Vehicle(plant).derivative(state, tau, current)
    h = 1e-6
    v = [law.lyapunov(np.asarray(state) + sgn * h * xdot, target, vehicle=plant) for sgn in (1, -1)]
    return (v[0] - v[1]) / (2 * h)


def state_near_layer(g: design.SwitchingGain, psi, nu, s_sign, s_scale):
    """The state at the origin with heading psi and body velocity nu whose s = Lambda e - R nu
    is s_sign * phi * s_scale, or None if the error e this needs leaves the envelope."""
    lam, phi = np.array(g.lam), np.array(g.phi)
    c, sn = math.cos(psi), math.sin(psi)
    r_nu = np.array([c * nu[0] - sn * nu[1], sn * nu[0] + c * nu[1], nu[2]])
    e = (np.asarray(s_sign) * phi * np.asarray(s_scale) + r_nu) / lam
    env = g.envelope
    if math.hypot(e[0], e[1]) > env.max_position_error or abs(e[2]) > math.radians(env.max_heading_error_deg):
        return None
    return np.r_[0.0, 0.0, psi, nu], np.array([e[0], e[1], psi + e[2]])


CONFIGS = {
    "paper, feed-forward": dict(),
    "paper, unmeasured current": dict(current_feedforward=False),
    "paper, 10 %, slow envelope": dict(uncertainty=0.1, current_speed_max=0.3,
                                       envelope=design.Envelope(0.2, 10.0, 0.2, 0.2)),
    "paper, unequal Lambda": dict(lam=(4.0, 9.0, 6.0), phi=(0.05, 0.2, 0.1), current_feedforward=False),
    "BlueROV2": dict(vehicle=hauv.VehicleParams.bluerov2_heavy(), current_speed_max=0.4),
}


@pytest.mark.parametrize("name", CONFIGS)
@given(psi=st.floats(-math.pi, math.pi), rho=st.floats(0, 1), ang=st.floats(-math.pi, math.pi),
       yaw=st.floats(-1, 1), signs=st.tuples(*[st.sampled_from([-1.0, 1.0])] * 3),
       scale=st.tuples(*[st.floats(1.0, 1.3)] * 3), speed=st.floats(0, 1), cdir=st.floats(-math.pi, math.pi),
       corner=st.lists(st.sampled_from([-1.0, 1.0]), min_size=13, max_size=13), data=st.data())
def test_designed_beta_makes_v_decrease_near_the_boundary_layer(name, psi, rho, ang, yaw, signs, scale, speed,
                                                                cdir, corner, data):
    """The guarantee, where it is tightest: just outside the boundary layer (|s_i| within 30 %
    of phi_i), at corners of the parameter box (or inside it), any heading, velocity and current."""
    g = design.switching_gain(**CONFIGS[name])
    env = g.envelope
    nu = (env.max_speed * rho * math.cos(ang), env.max_speed * rho * math.sin(ang), env.max_yaw_rate * yaw)
    st_tg = state_near_layer(g, psi, nu, signs, scale)
    assume(st_tg is not None)
    state, target = st_tg
    inside = data.draw(st.booleans())
    f = np.array(corner) * (data.draw(st.floats(0, 1)) if inside else 1.0)
    plant = g.vehicle.scaled(1.0 + g.uncertainty * f)
    w = g.current_speed_max * speed
    current = (w * math.cos(cdir), w * math.sin(cdir))
    law = g.law()
    vd = vdot_fd(law, plant, state, target, current, nominal=g.vehicle)
    assert vd < 0.0, (vd, state, target, current, f)


def test_paper_beta_violates_eq47_and_the_counterexample_is_real():
    """The paper's beta = 0.5 does not dominate +-35 % model error in the default envelope:
    the search finds a state where V rises, and the finite difference of the public API
    agrees that it does there."""
    g = design.switching_gain()
    res = g.check((0.5, 0.5, 0.5), samples=2000)
    assert not res.satisfies and res.counterexample
    w = res.worst
    plant = g.vehicle.scaled(w.factors)
    vd = vdot_fd(g.law((0.5, 0.5, 0.5)), plant, w.state, w.target, w.current)
    assert vd > 0.0
    assert vd == pytest.approx(w.lyapunov_rate, rel=1e-4, abs=1e-6)
    assert np.all(np.abs(w.s) >= np.array(g.phi))


@pytest.mark.parametrize("name", CONFIGS)
def test_designed_beta_passes_its_own_search(name):
    g = design.switching_gain(**CONFIGS[name])
    res = g.check(samples=3000, seed=3)
    assert res.satisfies and not res.counterexample and res.worst.lyapunov_rate < 0.0


@pytest.mark.parametrize("ff, scale", [(True, 0.25), (False, 0.35)])
def test_search_has_teeth(ff, scale):
    """Below the bound by a factor the search does find states where V rises, and the finite
    difference of the public API agrees: the search is not vacuous (and the factor says how
    conservative the bound is, about 2.5-3x)."""
    g = design.switching_gain(current_feedforward=ff)
    beta = tuple(scale * g.beta)
    res = g.check(beta, samples=5000)
    assert res.counterexample and not res.satisfies
    w = res.worst
    assert vdot_fd(g.law(beta), g.vehicle.scaled(w.factors), w.state, w.target, w.current) > 0.0


def test_raising_one_axis_alone_is_checked_not_assumed():
    """Where M is not symmetric the asymmetry share grows with |beta|: a huge beta_psi with the
    designed beta_x, beta_y does not satisfy the bound, and the search finds V rising there."""
    g = design.switching_gain()
    beta = (g.beta[0], g.beta[1], 2e5)
    assert np.all(g.required(beta) > g.required())
    res = g.check(beta, samples=20000)
    assert not res.satisfies
    # The designed beta and a uniform increase satisfy it.
    assert g.check(samples=10).satisfies and g.check(tuple(g.beta + 10.0), samples=10).satisfies


@pytest.mark.parametrize("vehicle", [hauv.VehicleParams(), hauv.VehicleParams(y_rdot=3.0, n_vdot=0.0, n_r=-2.0, n_rr=-1.0)],
                         ids=["paper", "asymmetric, weak yaw damping"])
def test_asymmetry_share_bounds_the_skew_term(vehicle):
    """The share a pays for -sigma^T K sigma_dot - sigma^T D^(x) sigma (the bracket of the
    derivation, with the nominal damping it may use): sampled on the true plant's motion it
    stays below a sum |s_i| (x = nu_r: feed-forward). On the paper's vehicle the damping
    covers the skew term by itself; on the weakly damped asymmetric one it does not (the
    bracket reaches +40 against a = 898 there), so a = 0 would fail."""
    g = design.switching_gain(vehicle=vehicle)
    a = g.terms["asymmetry"][0]
    p = g.vehicle
    rng = np.random.default_rng(2)
    x, t, c = design._sample(g, 300, rng)
    law = g.law()
    worst, skew = -math.inf, 0.0
    for i in range(len(x)):
        f = 1.0 + g.uncertainty * rng.choice([-1.0, 1.0], len(FACTOR_NAMES))
        true = p.scaled(f)
        veh = hauv.Vehicle(true)
        M = veh.mass_matrix()
        K = (M - M.T) / 2
        tgt = (t[i, 0], t[i, 1], math.degrees(t[i, 2]))
        xdot = veh.derivative(x[i], law.force(x[i], tgt, c[i]), c[i])
        psi = x[i, 2]
        e = np.r_[t[i, :2] - x[i, :2], t[i, 2] - psi]
        cs, sn = math.cos(psi), math.sin(psi)

        def nu_ref_at(state):
            ee = np.r_[t[i, :2] - state[:2], t[i, 2] - state[2]]
            er = np.array(g.lam) * ee
            cc, ss = math.cos(state[2]), math.sin(state[2])
            return np.array([cc * er[0] + ss * er[1], -ss * er[0] + cc * er[1], er[2]])

        sigma = nu_ref_at(x[i]) - x[i, 3:]
        h = 1e-6
        sigma_dot = (nu_ref_at(x[i] + h * xdot) - nu_ref_at(x[i] - h * xdot)) / (2 * h) - xdot[3:]
        nu_r = x[i, 3:] - np.array([cs * c[i, 0] + sn * c[i, 1], -sn * c[i, 0] + cs * c[i, 1], 0.0])
        d_hat = np.array([-p.x_u - p.x_uu * abs(nu_r[0]), -p.y_v - p.y_vv * abs(nu_r[1]), -p.n_r - p.n_rr * abs(nu_r[2])])
        s_abs = np.abs(np.array(g.lam) * e - np.array([cs * x[i, 3] - sn * x[i, 4], sn * x[i, 3] + cs * x[i, 4], x[i, 5]]))
        worst = max(worst, (-sigma @ K @ sigma_dot - sigma @ (d_hat * sigma)) / s_abs.sum())
        skew = max(skew, abs(sigma @ K @ sigma_dot) / s_abs.sum())
    assert worst <= a, (worst, a)
    assert skew > 0.01 * a  # the skew term is not zero on this vehicle: the test looks at something


def test_lyapunov_rate_is_the_derivative_of_the_public_lyapunov():
    rng = np.random.default_rng(5)
    law = hauv.SlidingMode(current_feedforward=False)
    nominal = hauv.VehicleParams()
    n = 20
    factors = rng.uniform(0.65, 1.35, (n, len(FACTOR_NAMES)))
    plants = design._plants(nominal, factors)
    states = np.c_[rng.uniform(-1, 1, (n, 2)), rng.uniform(-3, 3, n), rng.uniform(-0.5, 0.5, (n, 3))]
    targets = np.c_[rng.uniform(-1, 1, (n, 2)), rng.uniform(-3, 3, n)]
    currents = rng.uniform(-0.5, 0.5, (n, 2))
    exact = design.lyapunov_rate(law, plants, states, targets, currents)
    for i in range(n):
        fd = vdot_fd(law, nominal.scaled(factors[i]), states[i], targets[i], currents[i])
        assert exact[i] == pytest.approx(fd, rel=1e-5, abs=1e-6)


def test_terms_add_up_and_an_exact_model_needs_no_switching():
    g = design.switching_gain()
    assert np.allclose(sum(g.terms[t] for t in design.TERM_NAMES), g.beta, rtol=1e-15)
    assert g.terms["current"].tolist() == [0.0, 0.0, 0.0]  # the current is measured
    assert g.beta[0] == g.beta[1]  # any heading: x and y see the same body-frame bound
    # No model error and a measured current: the equivalent control is exact.
    exact = design.switching_gain(uncertainty=0.0)
    assert exact.beta.tolist() == [0.0, 0.0, 0.0]
    # Still water, unmeasured current: nothing to reject either.
    assert design.switching_gain(uncertainty=0.0, current_speed_max=0.0, current_feedforward=False).beta.tolist() == [0, 0, 0]
    # An unmeasured current costs; more uncertainty costs more.
    assert np.all(design.switching_gain(current_feedforward=False).beta > g.beta)
    assert np.all(design.switching_gain(uncertainty=0.2).beta < g.beta)


def test_asymmetry_term_is_zero_exactly_when_m_stays_symmetric():
    """The BlueROV2 has y_rdot = n_vdot = 0, so M stays symmetric over the whole box; the paper's
    y_rdot = n_vdot = 1.93 scale apart."""
    assert design.switching_gain(vehicle=hauv.VehicleParams.bluerov2_heavy()).terms["asymmetry"].tolist() == [0, 0, 0]
    assert np.all(design.switching_gain().terms["asymmetry"] > 0)


def test_delta_d_term_closed_form_in_yaw():
    """Yaw's damping term by hand: 0.35 (|n_r| + |n_rr| R_r) R_r."""
    g = design.switching_gain()
    assert g.terms["delta D"][2] == pytest.approx(0.35 * (30.0 + 12.937 * 0.5) * 0.5, rel=1e-14)


@pytest.mark.parametrize("kwargs, exc", [
    (dict(uncertainty=1.0), ValueError), (dict(uncertainty=-0.1), ValueError), (dict(uncertainty="0.3"), TypeError),
    (dict(uncertainty=True), TypeError), (dict(current_speed_max=-1.0), ValueError),
    (dict(current_speed_max=math.nan), ValueError), (dict(current_feedforward=1), TypeError),
    (dict(envelope=3), TypeError), (dict(vehicle="paper"), TypeError), (dict(lam=(0, 7, 10)), ValueError),
    (dict(phi=(0.1, 0.1)), ValueError), (dict(lam="7"), TypeError),
])
def test_switching_gain_rejects_bad_input(kwargs, exc):
    with pytest.raises(exc) as info:
        design.switching_gain(**kwargs)
    assert isinstance(info.value, hauv.HauvError)
    assert next(iter(kwargs)) in str(info.value)


@pytest.mark.parametrize("kwargs, exc", [
    (dict(max_position_error=0.0), ValueError), (dict(max_heading_error_deg=200.0), ValueError),
    (dict(max_speed=math.inf), ValueError), (dict(max_yaw_rate="1"), TypeError), (dict(max_speed=1j), TypeError),
])
def test_envelope_rejects_bad_input(kwargs, exc):
    with pytest.raises(exc) as info:
        design.Envelope(**kwargs)
    assert isinstance(info.value, hauv.HauvError) and next(iter(kwargs)) in str(info.value)


@pytest.mark.parametrize("kwargs, exc", [
    (dict(beta="big"), TypeError), (dict(beta=(1, 2)), ValueError), (dict(beta=(-1, 1, 1)), ValueError),
    (dict(samples=0), ValueError), (dict(samples=1.5), TypeError), (dict(seed=-1), ValueError),
])
def test_check_rejects_bad_input(kwargs, exc):
    with pytest.raises(exc) as info:
        design.switching_gain().check(**kwargs)
    assert isinstance(info.value, hauv.HauvError)


def test_cli_prints_gain_terms_and_check(capsys):
    from hauv.cli import main

    assert main(["design", "--check", "0.5", "0.5", "0.5", "--samples", "500"]) == 0
    out = capsys.readouterr().out
    g = design.switching_gain()
    for name in design.TERM_NAMES:
        assert name in out
    assert f"{g.beta[0]:.4g}" in out and f"{g.beta[2]:.4g}" in out
    assert "beta = (0.5, 0.5, 0.5) does not satisfy the bound" in out and "found a state where V rises" in out
    assert main(["design", "--uncertainty", "2"]) == 2
    assert "uncertainty" in capsys.readouterr().err


# --- each term's bound against the term itself, computed from the core's plant -------------

TERM_FACTORS = {  # the parameters each term's error comes from (FACTOR_NAMES)
    "delta C": ("m", "x_udot", "y_vdot"),
    "delta D": ("x_u", "y_v", "n_r", "x_uu", "y_vv", "n_rr"),
}


def resisting(p: hauv.VehicleParams, nu, current, psi) -> np.ndarray:
    """C_RB(nu) nu + C_A(nu_r) nu_r + D(nu_r) nu_r, read off the core's plant: -M nu_dot at tau = 0."""
    veh = hauv.Vehicle(p)
    xdot = veh.derivative(np.r_[0.0, 0.0, psi, nu], (0.0, 0.0, 0.0), current)
    return -veh.mass_matrix() @ xdot[3:]


def term_samples(g: design.SwitchingGain, term: str, n: int, rng) -> np.ndarray:
    """(|(Delta_u, Delta_v)|, |Delta_r|) of one term at n states on the envelope's edge (full
    speed, yaw rate and current, random directions) and random corners of the box."""
    env, d = g.envelope, g.uncertainty
    U, Rr, W = env.max_speed, env.max_yaw_rate, g.current_speed_max
    lam = np.array(g.lam)
    out = np.empty((n, 2))
    for i in range(n):
        a, b, psi = rng.uniform(-math.pi, math.pi, 3)
        nu = np.array([U * math.cos(a), U * math.sin(a), Rr * rng.choice([-1.0, 1.0])])
        current = W * np.array([math.cos(b), math.sin(b)])
        corner = rng.choice([-1.0, 1.0], len(FACTOR_NAMES))
        if term == "delta M":
            # dM nu_ref_dot with nu_ref_dot = R^T Lambda e_dot - S(r) nu_ref, e_dot_xy = -R nu_uv.
            true = g.vehicle.scaled(1.0 + d * corner)
            dM = hauv.Vehicle(true).mass_matrix() - hauv.Vehicle(g.vehicle).mass_matrix()
            ang = rng.uniform(-math.pi, math.pi)
            e = np.array([env.max_position_error * math.cos(ang), env.max_position_error * math.sin(ang),
                          math.radians(env.max_heading_error_deg) * rng.choice([-1.0, 1.0])])
            c, s = math.cos(psi), math.sin(psi)
            to_body = lambda v: np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])  # noqa: E731
            e_dot = -np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]])
            nu_ref = to_body(lam * e)
            delta = dM @ (to_body(lam * e_dot) - nu[2] * np.array([-nu_ref[1], nu_ref[0], 0.0]))
        elif term == "current":
            delta = resisting(g.vehicle, nu, current, psi) - resisting(g.vehicle, nu, (0.0, 0.0), psi)
        else:
            f = np.ones(len(FACTOR_NAMES))
            for k, name in enumerate(FACTOR_NAMES):
                if name in TERM_FACTORS[term]:
                    f[k] += d * corner[k]
            delta = resisting(g.vehicle.scaled(f), nu, current, psi) - resisting(g.vehicle, nu, current, psi)
        out[i] = math.hypot(delta[0], delta[1]), abs(delta[2])
    return out


@pytest.mark.parametrize("name", ["paper, unmeasured current", "paper, unequal Lambda", "BlueROV2"])
@pytest.mark.parametrize("term", ["delta M", "delta C", "delta D", "current"])
def test_each_term_bounds_its_error_and_is_nearly_reached(name, term):
    """Sound: no sampled state exceeds a term's bound. Tight: the largest sampled value is
    within a factor of two of it where the term is not zero (a bound that overstates one
    term by more, or a coefficient dropped from it, fails)."""
    # The current term is what an unmeasured current leaves: zero by design with feed-forward.
    g = design.switching_gain(**{**CONFIGS[name], **({"current_feedforward": False} if term == "current" else {})})
    bound = g.terms[term][[0, 2]]
    got = term_samples(g, term, 400, np.random.default_rng(11)).max(axis=0)
    assert np.all(got <= bound * (1 + 1e-9) + 1e-12), (got, bound)
    for k in range(2):
        if bound[k] > 1e-9 * g.beta.max():
            assert got[k] >= 0.5 * bound[k], (term, k, got, bound)


def _rate_args(n=2):
    rng = np.random.default_rng(0)
    return dict(law=hauv.SlidingMode(), plants=design._plants(hauv.VehicleParams(), np.ones((n, 13))),
                states=rng.uniform(-0.5, 0.5, (n, 6)), targets=np.zeros((n, 3)), currents=np.zeros((n, 2)))


@pytest.mark.parametrize("change, exc", [
    (dict(law=hauv.PD()), TypeError), (dict(states="x"), TypeError),
    (dict(states=np.ones((2, 6), dtype=bool)), TypeError), (dict(currents=np.ones((2, 2), dtype=complex)), TypeError),
    (dict(states=np.ones((2, 5))), ValueError), (dict(targets=np.zeros((3, 3))), ValueError),
    (dict(states=np.full((2, 6), np.nan)), ValueError), (dict(targets=np.full((2, 3), 1e7)), ValueError),
    (dict(states=np.r_[np.zeros(5), 1e200][None].repeat(2, 0)), ValueError),
    (dict(plants=np.zeros((2, 15))), ValueError),
])
def test_lyapunov_rate_rejects_bad_input(change, exc):
    with pytest.raises(exc) as info:
        design.lyapunov_rate(**{**_rate_args(), **change})
    assert isinstance(info.value, hauv.HauvError)
    assert design.lyapunov_rate(**_rate_args()).shape == (2,)


def test_a_boundary_layer_wider_than_the_envelope_is_refused_not_searched_forever():
    """phi beyond the largest |s| the envelope allows leaves nothing outside the layer."""
    g = design.switching_gain(phi=(10.0, 10.0, 10.0))
    with pytest.raises(ValueError, match="phi"):
        g.check(samples=10)


def test_cli_checks_every_input_before_printing(capsys):
    from hauv.cli import main

    assert main(["design", "--check", "0.5", "0.5", "nan", "--samples", "10"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "check" in captured.err
    assert main(["design", "--seed", "-1", "--samples", "10"]) == 2
    assert capsys.readouterr().out == ""
