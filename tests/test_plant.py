"""hauv.Plant: vehicles stepped from the caller's loop are, to the bit, the runs simulate
and monte_carlo make from the same seeds, on any number of threads; its arrays are views
of the core's buffers; bad input and diverging vehicles are reported, never a crash."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import hauv
from hauv.testing import reference

SC = hauv.Scenario(duration=2.0)
FAULT = hauv.RandomFault(at=(0.2, 1.5), remaining=0.0)


def ring(n: int, rate_limit: bool = True) -> hauv.Scenario:
    """SC with n weak thrusters on a ring, one lagging and one rate-limited: 3 and 5 run in 4
    and 8 thruster slots in the core, so the plant's per-thruster buffers are narrower than
    its kernel (the paper's 4 fill their slots)."""
    ts = [hauv.Thruster(x=0.35 * np.cos(2 * np.pi * i / n), y=0.35 * np.sin(2 * np.pi * i / n),
                        angle_deg=360.0 * i / n + 60.0, forward_max=40.0, reverse_max=30.0,
                        time_constant=0.1 if i == 1 else 0.0, rate_limit=500.0 if i == 2 and rate_limit else None)
          for i in range(n)]
    return SC.replace(thrusters=hauv.ThrusterLayout.from_thrusters(ts))


LAYOUTS = pytest.mark.parametrize("sc", [SC, ring(3), ring(5)], ids=["paper", "ring3", "ring5"])


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


@LAYOUTS
@pytest.mark.parametrize("threads", [1, 2])
def test_stepping_with_the_sliding_modes_force_is_simulate(threads, sc):
    law, n, seed = hauv.SlidingMode(), 11, 5
    plant = hauv.Plant(sc, vehicles=n, seed=seed, threads=threads)
    states, thrust = [plant.state.copy()], []
    for _ in range(sc.steps):
        tau = law.force(plant.state, target=sc.target, current=plant.current)
        states.append(plant.step(tau).copy())
        thrust.append(plant.thrust.copy())
    states, thrust = np.stack(states), np.stack(thrust)
    assert thrust.shape == (sc.steps, n, len(sc.thrusters))
    for i in range(n):
        run = hauv.simulate(sc, law, seed=hauv.run_seed(seed, i))
        assert np.array_equal(bits(states[:, i]), bits(run.state)), f"vehicle {i}"
        assert np.array_equal(bits(thrust[:, i]), bits(run.thrust)), f"vehicle {i}"
    assert np.allclose(plant.time, 2.0)


@LAYOUTS
def test_a_rollout_is_monte_carlos_runs_on_any_threads_with_drawn_failures(sc):
    n, seed = 9, 3
    mc = hauv.monte_carlo(sc, runs=n, seed=seed, keep_every=1, random_fault=FAULT, progress=False)
    outs = []
    for threads in (1, 2):
        plant = hauv.Plant(sc, vehicles=n, seed=seed, threads=threads, random_fault=FAULT)
        outs.append(plant.rollout(200, hauv.SlidingMode()))
    assert np.array_equal(bits(outs[0].state), bits(outs[1].state))
    assert np.array_equal(bits(outs[0].state.transpose(1, 0, 2)), bits(mc.states))
    assert outs[0].t[-1] == 2.0 and not outs[0].failures


@LAYOUTS
def test_a_rollout_of_a_law_with_memory_is_simulate(sc):
    law = hauv.SlidingMode(offset_free=True)
    plant = hauv.Plant(sc, vehicles=3, seed=1)
    out = plant.rollout(200, law)
    for i in range(3):
        run = hauv.simulate(sc, law, seed=hauv.run_seed(1, i))
        assert np.array_equal(bits(out.state[:, i]), bits(run.state))
        assert np.array_equal(bits(out.tau[:, i]), bits(run.tau))
        assert np.array_equal(bits(out.thrust[:, i]), bits(run.thrust))


@LAYOUTS
def test_a_rollout_of_a_python_law_is_its_monte_carlo(sc):
    law = reference.PythonPD()
    mc = hauv.monte_carlo(sc, runs=6, seed=2, controller=law, keep_every=1, progress=False)
    out = hauv.Plant(sc, vehicles=6, seed=2, threads=2).rollout(200, law)
    assert np.array_equal(bits(out.state.transpose(1, 0, 2)), bits(mc.states))


def test_params_are_the_drawn_vehicles():
    # PD does not use the model, so the drawn vehicle i, given as the nominal one with no
    # uncertainty, runs exactly as the draw of its seed.
    plant = hauv.Plant(SC, vehicles=3, seed=4)
    assert plant.params.shape == (3, len(hauv.PARAM_NAMES))
    for i in range(3):
        s = hauv.run_seed(4, i)
        fixed = hauv.Scenario(duration=2.0, uncertainty=0.0, vehicle=hauv.VehicleParams(*plant.params[i]))
        assert np.array_equal(bits(hauv.simulate(fixed, hauv.PD(), seed=s).state),
                              bits(hauv.simulate(SC, hauv.PD(), seed=s).state))
    assert not np.array_equal(plant.params[0], plant.params[1])


def test_params_after_restarts_are_the_restarted_vehicles_draws():
    # A restarted vehicle's row is that of its new run seed (as a plant made from those
    # seeds has it), the others' unchanged, the array read before unchanged too; and the
    # rows are taken when restarted, not when params is next read.
    plant = hauv.Plant(SC, vehicles=6, seed=1)
    before = plant.params
    rows, seeds = np.array([1, 4]), np.array([hauv.run_seed(9, 0), hauv.run_seed(9, 1)], dtype=np.uint64)
    plant.restart(rows, seeds)
    rows[:] = [2, 3]  # the caller's array, changed after the call
    plant.restart(np.array([0]), np.array([hauv.run_seed(9, 2)], dtype=np.uint64))
    other = hauv.Plant(SC, vehicles=3, seed=9).params
    after = plant.params
    assert np.array_equal(after[[1, 4, 0]], other)
    keep = [2, 3, 5]
    assert np.array_equal(after[keep], before[keep])
    assert not np.array_equal(after[[1, 4, 0]], before[[1, 4, 0]])
    assert before is not after and not after.flags.writeable


def test_the_arrays_are_read_only_views_updated_in_place():
    plant = hauv.Plant(SC, vehicles=4)
    state, address = plant.state, plant.state.__array_interface__["data"][0]
    plant.step(np.zeros((4, 3)))
    assert plant.state is state and plant.state.__array_interface__["data"][0] == address
    assert state[0, 2] != 0.0 or state[0, 0] != 0.0 or plant.time[0] == 0.01
    for name in ("state", "time", "current", "thrust", "diverged", "diverged_at", "params"):
        with pytest.raises(ValueError):
            getattr(plant, name)[0] = 1


@pytest.mark.parametrize("sc", [SC, ring(3, rate_limit=False), ring(5, rate_limit=False)],
                         ids=["paper", "ring3", "ring5"])
def test_thrust_commands_are_clamped_to_the_limits(sc):
    m = len(sc.thrusters)
    plant = hauv.Plant(sc, vehicles=2)
    plant.step(thrust=np.full((2, m), 1e6))
    assert np.array_equal(plant.thrust, np.broadcast_to(sc.thrusters.forward_max, (2, m)))
    plant.step(thrust=np.full((2, m), -1e6))
    assert np.array_equal(plant.thrust, np.broadcast_to(-sc.thrusters.reverse_max, (2, m)))
    # Inside the limits a command is what the thrusters get.
    u = np.array([[10.0, -5.0, 3.0, 0.0, 7.0][:m], [1.0, 2.0, 3.0, 4.0, -6.0][:m]])
    plant.step(thrust=u)
    assert np.array_equal(plant.thrust, u)


def test_a_restarted_vehicle_is_its_new_runs_start():
    plant = hauv.Plant(SC, vehicles=3, seed=0)
    for _ in range(10):
        plant.step(np.zeros((3, 3)))
    fresh = hauv.run_seed(77, 0)
    plant.restart([1], [fresh])
    run = hauv.simulate(SC, hauv.PD(), seed=fresh)
    assert plant.time.tolist() == [0.1, 0.0, 0.1]
    assert np.array_equal(plant.current[1], run.current[0]) and plant.run_seeds[1] == fresh
    with pytest.raises(hauv.ParameterError, match="reset first"):
        plant.rollout(1)
    plant.reset()
    assert plant.time.tolist() == [0.0] * 3


@pytest.mark.parametrize("kw, err", [
    ({"tau": np.zeros((3, 3), dtype=bool)}, hauv.HauvTypeError),
    ({"tau": np.zeros((3, 3), dtype=complex)}, hauv.HauvTypeError),
    ({"tau": np.zeros((2, 3))}, hauv.ShapeError),
    ({"tau": np.array([[0, 0, 0], [np.nan, 0, 0], [0, 0, 0]])}, hauv.ParameterError),
    ({"thrust": np.zeros((3, 3))}, hauv.ShapeError),
    ({}, hauv.HauvTypeError),
    ({"tau": np.zeros((3, 3)), "thrust": np.zeros((3, 4))}, hauv.HauvTypeError),
])
def test_bad_steps_are_refused(kw, err):
    plant = hauv.Plant(SC, vehicles=3)
    with pytest.raises(err):
        plant.step(**kw)
    assert isinstance(err("x"), (TypeError, ValueError))


@pytest.mark.parametrize("kw, err", [
    ({"vehicles": 0}, hauv.ParameterError), ({"vehicles": 1_000_001}, hauv.ParameterError),
    ({"vehicles": True}, hauv.HauvTypeError),
    ({"vehicles": 2.0}, hauv.HauvTypeError), ({"seed": -1}, hauv.ParameterError),
    ({"threads": 0}, hauv.ParameterError), ({"allocation": "magic"}, hauv.ChoiceError),
    ({"scenario": "paper"}, hauv.HauvTypeError),
])
def test_bad_plants_are_refused(kw, err):
    with pytest.raises(err):
        hauv.Plant(**kw)


def test_a_vehicle_that_diverges_is_reported_and_frozen():
    # The light BlueROV2 at dt = 0.3 s: explicit RK4 cannot follow it.
    sc = hauv.Scenario(duration=3.0, dt=0.3, vehicle=hauv.VehicleParams.bluerov2_heavy(), start=(1.0, 0.0, 0.0),
                       target=(0.0, 0.0, 0.0), uncertainty=0.0)
    plant = hauv.Plant(sc, vehicles=2)
    with pytest.warns(hauv.DivergedWarning, match="vehicles \\[0, 1\\] at control steps \\[1, 1\\]"):
        plant.step(np.array([[1e4, 0, 300.0], [-1e4, 0, -300.0]]))
    assert plant.diverged.tolist() == [True, True] and plant.diverged_at.tolist() == [1, 1]
    frozen = plant.state.copy()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # reported once, not at every step
        plant.step(np.zeros((2, 3)))
    assert np.array_equal(plant.state, frozen) and np.isfinite(frozen).all()


def test_the_built_in_laws_force_takes_a_batch():
    rng = np.random.default_rng(0)
    states = rng.normal(size=(7, 6))
    current = rng.normal(size=(7, 2))
    for law in (hauv.SlidingMode(), hauv.PD(), hauv.SuperTwisting()):
        batch = law.force(states, target=(1.0, -2.0, 30.0), current=current)
        rows = np.stack([law.force(states[i], target=(1.0, -2.0, 30.0), current=current[i]) for i in range(7)])
        assert np.array_equal(bits(batch), bits(rows))
    with pytest.raises(hauv.ShapeError):
        hauv.SlidingMode().force(states, target=np.zeros((6, 3)))
    with pytest.raises(hauv.HauvTypeError):
        hauv.SlidingMode().force(states.astype(bool))
    with pytest.raises(hauv.ParameterError):
        hauv.SlidingMode().force(np.full((2, 6), np.nan))


class NanForFirst(hauv.Controller):
    """PD, but vehicle 0 gets NaN from t = 0.05 s on."""

    def __init__(self):
        self.pd = reference.PythonPD()

    def force(self, t, state, target, current):
        tau = self.pd.force(t, state, target, current)
        if t >= 0.05:
            tau[0] = np.nan
        return tau


def test_a_vehicle_its_law_fails_in_a_rollout_is_reported_frozen_and_flagged():
    plant = hauv.Plant(SC, vehicles=3, seed=0)
    with pytest.warns(hauv.DivergedWarning, match="vehicles \\[0\\] at control steps \\[5\\]"):
        out = plant.rollout(10, NanForFirst())
    assert list(out.failures) == [0] and out.failures[0][0] == 5
    assert plant.diverged.tolist() == [True, False, False] and plant.diverged_at[0] == 5
    assert plant.time.tolist() == [0.05, 0.1, 0.1]
    # The rollout's clock is the vehicles' common one, whatever vehicle 0's.
    out = plant.rollout(2, hauv.PD())
    assert np.array_equal(out.t, np.arange(10, 13) * SC.dt)
