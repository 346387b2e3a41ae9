"""hauv.gym: the environments pass gymnasium's own checker, keep gymnasium 1.x's vector
contract (next-step autoreset, per-environment seeding) and step the draws of monte_carlo."""

from __future__ import annotations

import numpy as np
import pytest

import hauv

gymnasium = pytest.importorskip("gymnasium")
from gymnasium.utils.env_checker import check_env  # noqa: E402

from hauv.gym import StationKeeping, StationKeepingVector, station_keeping_reward  # noqa: E402


@pytest.mark.parametrize("action", ["force", "thrust"])
def test_the_env_passes_gymnasiums_checker(action):
    check_env(StationKeeping(hauv.Scenario(duration=1.0), action=action), skip_render_check=True)


def test_an_episode_is_its_seeds_run_and_ends_on_time():
    sc = hauv.Scenario(duration=0.5)
    env = StationKeeping(sc, observation=("position_error", "heading_error", "velocity", "current"))
    law = hauv.SlidingMode()
    for episode in range(2):
        obs, info = env.reset(seed=9) if episode == 0 else env.reset()
        run = hauv.simulate(sc, law, seed=hauv.run_seed(9, episode))
        assert info["run_seed"] == hauv.run_seed(9, episode)
        assert np.array_equal(obs[6:], run.current[0])
        for k in range(sc.steps):
            tau = law.force(env.plant.state[0], target=sc.target, current=env.plant.current[0])
            obs, reward, terminated, truncated, _ = env.step(tau)
            assert not terminated and truncated == (k == sc.steps - 1)
        assert np.array_equal(env.plant.state[0], run.state[-1])
        e = np.array(sc.target[:2]) - run.state[-1, :2]
        assert np.array_equal(obs[:2], e)


def test_the_vector_env_resets_each_env_on_the_step_after_its_end():
    envs = StationKeepingVector(hauv.Scenario(duration=1.0), num_envs=5, watch_radius=0.05,
                                observation=("position_error", "current"))
    assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    obs, _ = envs.reset(seed=3)
    assert obs.shape == (5, 4) and envs.single_observation_space.shape == (4,)
    push = np.zeros((5, 3))
    push[2, 0] = push[4, 1] = envs.single_action_space.high[0]  # envs 2 and 4 are driven out
    ended_at = None
    for k in range(60):
        obs, rewards, term, trunc, _ = envs.step(push)
        if term[2] and ended_at is None:
            ended_at = k
            assert not term[[0, 1, 3]].any()
        elif ended_at is not None and k == ended_at + 1:
            # Env 2 starts episode 1: its vehicle is the run of run_seed(3, 2 + 1 * 5).
            run = hauv.simulate(hauv.Scenario(duration=1.0), hauv.PD(), seed=hauv.run_seed(3, 7))
            assert rewards[2] == 0.0 and not term[2] and not trunc[2]
            assert np.array_equal(obs[2, 2:], run.current[0])
            assert np.array_equal(obs[2, :2], np.zeros(2) - np.array([0.0, 0.0]))
            break
    assert ended_at is not None


@pytest.mark.parametrize("threads", [1, 2])
def test_a_restarted_env_runs_its_next_episodes_vehicle_beside_the_others(threads):
    # Envs 2 and 9 (on 2 threads, one in each thread's share), pushed out of their watch
    # circles, restart while the others go on (in the lanes they had: the loop has no
    # failures; the Rust tests count the packs); then every env runs the SMC. Each env's
    # vehicle is its episode's run of simulate to the bit, and its time its own.
    sc, n = hauv.Scenario(duration=1.0), 11
    envs = StationKeepingVector(sc, num_envs=n, threads=threads, watch_radius=0.05)
    envs.reset(seed=3)
    law, plant = hauv.SlidingMode(), envs.plant
    smc = lambda: np.array([law.force(plant.state[i], target=sc.target, current=plant.current[i])  # noqa: E731
                            for i in range(n)])
    pushed = [2, 9]
    runs = {i: hauv.simulate(sc, law, seed=hauv.run_seed(3, i)) for i in range(n)}
    runs.update({i: hauv.simulate(sc, law, seed=hauv.run_seed(3, i + 1 * n)) for i in pushed})
    start = dict.fromkeys(range(n), 0)  # the step after which each env's vehicle is at its step 0
    for k in range(90):
        actions = smc()
        for i in pushed:
            if start[i] == 0:  # driven out in its first episode only
                actions[i] = (envs.single_action_space.high[0], 0.0, 0.0)
        ending = envs._ended.copy()  # these restart in this step
        envs.step(actions)
        for i in np.flatnonzero(ending):
            start[int(i)] = k + 1
        for i in range(n):
            if i in pushed and start[i] == 0:
                continue  # pushed: not the SMC's run
            own = k + 1 - start[i]
            assert np.array_equal(plant.state[i], runs[i].state[own]), (i, k)
            assert plant.time[i] == own * sc.dt
    assert all(start[i] > 0 for i in pushed) and all(start[i] == 0 for i in range(n) if i not in pushed)


def test_vector_envs_with_one_seed_agree_and_do_not_depend_on_threads():
    def trace(threads):
        envs = StationKeepingVector(num_envs=9, threads=threads)
        envs.reset(seed=1)
        envs.action_space.seed(0)
        return np.stack([envs.step(envs.action_space.sample())[0] for _ in range(30)])
    assert np.array_equal(trace(1), trace(2))


def test_a_users_reward_replaces_the_default_and_is_checked():
    env = StationKeepingVector(num_envs=3, reward=lambda e, h, v, u: np.ones(len(e)))
    env.reset(seed=0)
    assert env.step(np.zeros((3, 3)))[1].tolist() == [1.0, 1.0, 1.0]
    bad = StationKeepingVector(num_envs=3, reward=lambda e, h, v, u: 1.0)
    bad.reset(seed=0)
    with pytest.raises(hauv.ParameterError, match="shape"):
        bad.step(np.zeros((3, 3)))
    # The default is minus the squared errors plus effort: 0 on station at no thrust.
    assert station_keeping_reward(np.zeros((1, 2)), np.zeros(1), np.zeros((1, 3)), np.zeros((1, 4)))[0] == 0.0


@pytest.mark.parametrize("kw, err", [
    ({"action": "torque"}, hauv.ChoiceError), ({"observation": "velocity"}, hauv.HauvTypeError),
    ({"observation": ("velocity", "velocity")}, hauv.ParameterError), ({"watch_radius": 0.0}, hauv.ParameterError),
    ({"max_time": float("inf")}, hauv.ParameterError), ({"reward": 3}, hauv.HauvTypeError),
])
def test_bad_envs_are_refused(kw, err):
    with pytest.raises(err):
        StationKeeping(**kw)


def _reference_outcome(envs, parts, effort=0.1):
    """The observations, default rewards and flags of every environment, from the plant's
    state, current, thrust and time, in numpy: what the core's task evaluation must give."""
    plant, sc = envs.plant, envs.plant.scenario
    x, c, u, t = plant.state, plant.current, plant.thrust, plant.time
    target = np.array([sc.target[0], sc.target[1], np.radians(sc.target[2])])
    e_p = np.stack([target[0] - x[:, 0], target[1] - x[:, 1]], axis=1)
    d = target[2] - x[:, 2]
    e_psi = d - (2 * np.pi) * np.rint(d * (0.5 / np.pi))
    columns = {"position_error": e_p, "heading_error": e_psi[:, None], "velocity": x[:, 3:], "current": c}
    obs = np.concatenate([columns[p] for p in parts], axis=1)
    hi = np.asarray(sc.thrusters.forward_max, dtype=float)
    lo = -np.asarray(sc.thrusters.reverse_max, dtype=float)
    fraction = np.clip(u * np.where(u >= 0, 1.0 / hi, -1.0 / lo), -1.0, 1.0)
    rewards = station_keeping_reward(e_p, e_psi, x[:, 3:], fraction, effort)
    terminated = (e_p ** 2).sum(axis=1) > envs._task.watch_radius ** 2
    terminated |= plant.diverged
    truncated = (t >= envs._task.end_time) & ~terminated
    return obs, rewards, terminated, truncated


@pytest.mark.parametrize("action, threads", [("force", 1), ("thrust", 3)])
@pytest.mark.parametrize("parts", [("position_error", "heading_error", "velocity"),
                                   ("current", "velocity", "heading_error", "position_error")])
def test_the_cores_observations_rewards_and_ends_are_numpys_to_the_bit(action, threads, parts):
    # Full actions held drive vehicles out of a small watch circle and gentle random ones
    # keep others in it to the end, so episodes end (terminated and truncated) and restart within the
    # run; every step is compared with numpy's.
    sc = hauv.Scenario(duration=0.4, current=hauv.Current.gauss_markov(speed=0.5, direction_deg=60.0))
    envs = StationKeepingVector(sc, num_envs=19, threads=threads, action=action, observation=parts, watch_radius=0.05)
    obs, _ = envs.reset(seed=4)
    assert np.array_equal(obs, _reference_outcome(envs, parts)[0])
    envs.action_space.seed(1)
    push = envs.action_space.high * np.sign(envs.action_space.sample())
    ends = {"terminated": 0, "truncated": 0}
    for _ in range(90):
        ended = envs._ended.copy()
        actions = envs.action_space.sample()
        actions[::2] *= 0.01  # these stay within the circle until their episode is truncated
        actions[1::4] = push[1::4]  # these are driven out of it
        obs, rewards, term, trunc, _ = envs.step(actions)
        want = _reference_outcome(envs, parts)
        going = ~ended  # the restarted environments: their next episode's start, reward 0
        assert np.array_equal(obs, want[0])
        assert np.array_equal(rewards[going], want[1][going]) and (rewards[ended] == 0).all()
        assert np.array_equal(term[going], want[2][going]) and not term[ended].any()
        assert np.array_equal(trunc[going], want[3][going]) and not trunc[ended].any()
        ends["terminated"] += int(term.sum())
        ends["truncated"] += int(trunc.sum())
        # Copies, not the core's buffers, which the next step overwrites.
        for a in (obs, rewards, term, trunc):
            assert a.flags.writeable and a.base is None
    assert ends["terminated"] > 0 and ends["truncated"] > 0, ends


def test_a_users_reward_gets_numpys_inputs_and_restarted_envs_get_zero():
    seen = []

    def reward(e_p, e_psi, velocity, fraction):
        seen.append((e_p.copy(), e_psi.copy(), fraction.copy()))
        return station_keeping_reward(e_p, e_psi, velocity, fraction)

    sc = hauv.Scenario(duration=0.2)
    envs = StationKeepingVector(sc, num_envs=5, reward=reward, watch_radius=0.05)
    plain = StationKeepingVector(sc, num_envs=5, watch_radius=0.05)
    envs.reset(seed=2)
    plain.reset(seed=2)
    push = np.zeros((5, 3))
    push[1, 0] = envs.single_action_space.high[0]
    for k in range(30):
        ended = envs._ended.copy()
        got, want = envs.step(push), plain.step(push)
        for a, b in zip(got[:4], want[:4]):
            assert np.array_equal(a, b)
        assert (got[1][ended] == 0).all()
        if k == 0:
            # The user's reward saw the position and heading errors the observation has.
            e_p, e_psi, _ = seen[-1]
            assert np.array_equal(np.column_stack([e_p, e_psi]), got[0][:, :3])
    assert envs._episodes[1] > 1  # env 1 was driven out and restarted


def test_the_single_env_is_numpys_too():
    env = StationKeeping(hauv.Scenario(duration=0.3), observation=("velocity", "position_error", "current"))
    obs, _ = env.reset(seed=5)
    env.action_space.seed(0)
    parts = ("velocity", "position_error", "current")
    for _ in range(20):
        obs, reward, term, trunc, _ = env.step(env.action_space.sample())
        want = _reference_outcome(env, parts)
        assert np.array_equal(obs, want[0][0]) and reward == want[1][0]
        assert (term, trunc) == (want[2][0], want[3][0])
        if term or trunc:
            break
