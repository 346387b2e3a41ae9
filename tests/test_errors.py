"""Every invalid value raises a ValueError naming the parameter and what is allowed."""

import math

import numpy as np
import pytest

import hauv

nan, inf = math.nan, math.inf


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: hauv.VehicleParams(m=0.0), "m"),
        (lambda: hauv.VehicleParams(m=nan), "m"),
        (lambda: hauv.VehicleParams(izz=-1.0), "izz"),
        (lambda: hauv.VehicleParams(x_uu=inf), "x_uu"),
        (lambda: hauv.VehicleParams(x_udot=500.0), "positive definite"),
        (lambda: hauv.Scenario(dt=0.0), "dt"),
        (lambda: hauv.Scenario(dt=-0.01), "dt"),
        (lambda: hauv.Scenario(dt=100.0), "dt"),
        (lambda: hauv.Scenario(duration=0.0), "duration"),
        (lambda: hauv.Scenario(uncertainty=1.0), "uncertainty"),
        (lambda: hauv.Scenario(uncertainty=-0.1), "uncertainty"),
        (lambda: hauv.Scenario(start=(0, 0)), "start"),
        (lambda: hauv.Scenario(target=(0, nan, 0)), "target"),
        (lambda: hauv.Current.constant(speed=-0.5), "speed"),
        (lambda: hauv.Current.gauss_markov(speed_mu=0.0), "mu"),
        (lambda: hauv.Current.gauss_markov(speed_sigma=-1.0), "sigma"),
        (lambda: hauv.ThrusterLayout(limit=0.0), "limit"),
        (lambda: hauv.ThrusterLayout(limit=-5.0), "limit"),
        (lambda: hauv.ThrusterLayout(theta_deg=0.0), "rank"),
        (lambda: hauv.ThrusterLayout(theta_deg=90.0), "rank"),
        (lambda: hauv.ThrusterLayout(d_f=0.0, d_s=0.0), "rank"),
        (lambda: hauv.allocate([1.0, 2.0]), "tau"),
        (lambda: hauv.allocate([1.0, nan, 0.0]), "tau"),
        (lambda: hauv.allocate([1.0, 2.0, 3.0], weights=[1, 1, 0, 1]), "weights"),
        (lambda: hauv.allocate([1.0, 2.0, 3.0], weights=[1, 1, 1]), "weights"),
        (lambda: hauv.allocate([1.0, 2.0, 3.0], method="lsq"), "method"),
        (lambda: hauv.SlidingMode(lam=(7, 0, 10)), "lam"),
        (lambda: hauv.SlidingMode(lam=(7, -1, 10)), "lam"),
        (lambda: hauv.SlidingMode(phi=0.0), "phi"),
        (lambda: hauv.SlidingMode(beta=(-1, 0, 0)), "beta"),
        (lambda: hauv.PD(kp=(0, 1, 1)), "kp"),
        (lambda: hauv.Vehicle().derivative(np.zeros(5), np.zeros(3)), "state"),
        (lambda: hauv.Vehicle().derivative(np.full(6, nan), np.zeros(3)), "state"),
        (lambda: hauv.Vehicle().derivative(np.zeros(6), [inf, 0, 0]), "tau"),
        (lambda: hauv.Vehicle().derivative(np.zeros((2, 3)), np.zeros(3)), "state"),
        (lambda: hauv.simulate(allocation="best"), "allocation"),
        (lambda: hauv.simulate(seed=-1), "seed"),
        (lambda: hauv.run_seed(0, 2**64), "index"),
        # Bounds that keep every answer finite and every option acting.
        (lambda: hauv.PD(kp=(1e10, 1, 1)), "kp"),
        (lambda: hauv.SlidingMode(lam=(1e7, 7, 10)), "lam"),
        (lambda: hauv.SlidingMode(phi=1e-12), "phi"),
        (lambda: hauv.Scenario(target=(2e3, 0, 0)), "target"),
        (lambda: hauv.Scenario(duration=5.0, faults=(hauv.ThrusterFault(0, at=5.0),)), "fault at"),
        (lambda: hauv.allocate([1, 0, 0], bounds=([0] * 4,)), "bounds"),
        (lambda: hauv.Scenario(target=(0, 0, 1e20)), "target heading"),
        (lambda: hauv.Current.constant(direction_deg=-1e20), "direction"),
    ],
)
def test_bad_input_raises_value_error_naming_it(make, name):
    with pytest.raises(ValueError, match=name) as info:
        make()
    assert isinstance(info.value, hauv.HauvError) and not isinstance(info.value, TypeError)


SHORT = hauv.Scenario(duration=0.1)


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: hauv.simulate(seed=1.5), "seed"),
        (lambda: hauv.simulate("paper"), "scenario"),
        (lambda: hauv.simulate(SHORT, "smc"), "controller"),
        (lambda: hauv.simulate(SHORT, allocation=np.array(["exact"])), "allocation"),
        (lambda: hauv.Scenario(thrusters="paper"), "thrusters"),
        (lambda: hauv.Scenario(vehicle="bluerov2"), "vehicle"),
        (lambda: hauv.Scenario(duration=True), "duration"),
        (lambda: hauv.Vehicle("paper"), "params"),
        (lambda: hauv.VehicleParams(m="11.5"), "m"),
        (lambda: hauv.Current(speed=None), "speed"),
        (lambda: hauv.SlidingMode(lam="abc"), "lam"),
        (lambda: hauv.monte_carlo(SHORT, runs=2, client="tcp://127.0.0.1:8786"), "client"),
        (lambda: hauv.monte_carlo(SHORT, runs=2.0), "runs"),
        (lambda: hauv.monte_carlo(SHORT, runs=2, progress="no"), "progress"),
        (lambda: hauv.compare(SHORT, [hauv.PD()], runs=2), "controllers"),
        (lambda: hauv.run_seed(0, 1.0), "index"),
        (lambda: hauv.allocate([1, 0, 0], bounds=np.zeros(3, complex)), "bounds"),
        (lambda: hauv.allocate([1, 0, 0], method=5), "method"),
        (lambda: hauv.ThrusterLayout.from_thrusters(None), "thrusters"),
        (lambda: hauv.RandomFault(at={0.1: 0, 0.2: 0}), "at"),
        (lambda: hauv.compare(SHORT, {"a": None}, runs=2), "controllers"),
        (lambda: hauv.SlidingMode().force(np.zeros(6), vehicle=0), "vehicle"),
        (lambda: hauv.read_scenario("x.toml", base=0), "base"),
    ],
)
def test_wrong_kind_raises_type_error_naming_it(make, name):
    with pytest.raises(TypeError, match=name) as info:
        make()
    assert isinstance(info.value, hauv.HauvError) and not isinstance(info.value, ValueError)


def test_misspelled_keywords_raise():
    with pytest.raises(TypeError):
        hauv.VehicleParams(mass=80.0)
    with pytest.raises(TypeError):
        hauv.Scenario(durration=10.0)
    with pytest.raises(TypeError):
        hauv.SlidingMode(lambda_=(1, 1, 1))


def test_messages_say_what_is_allowed():
    with pytest.raises(hauv.ParameterError, match=r"\[0, 1\)"):
        hauv.Scenario(uncertainty=2.0)
    with pytest.raises(hauv.ParameterError, match="> 0"):
        hauv.Scenario(dt=0.0)
