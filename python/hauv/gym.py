"""Gymnasium environments for station keeping, on `hauv.Plant` (the `gym` extra:
``pip install 'hauv[gym]'``).

`StationKeeping` is one vehicle as a `gymnasium.Env`; `StationKeepingVector` is
`num_envs` of them as a `gymnasium.vector.VectorEnv` stepped together in the Rust core,
with next-step autoreset. Both share one definition of what an agent sees, does and is
rewarded for (`_Task`), evaluated by the plant's own threads right after each step (a
user's `reward=` is called in Python on numpy arrays):

- actions: the body force `[X, Y, N]` (``action="force"``, allocated as in `simulate`) or
  each thruster's command (``action="thrust"``), bounded by the layout's limits;
- observations: a flat float64 `Box` of the parts chosen in `observation` (in this order):
  ``"position_error"`` (the target's position minus the vehicle's, earth frame, m),
  ``"heading_error"`` (the target's heading minus the vehicle's, wrapped to (-pi, pi], rad),
  ``"velocity"`` (body `[u, v, r]`) and ``"current"`` (the earth-frame current, m/s; the true
  one, since hauv's vehicles do not yet measure it);
- reward (default, replaceable by `reward=`): ``-(|e_p|^2 + e_psi^2 + effort * sum((u_i /
  u_max_i)^2))`` with `e_p` in m, `e_psi` in rad and `u_i` each thruster's command over its
  limit, so holding station at no thrust scores 0;
- an episode ends when the vehicle leaves the watch circle (`watch_radius` m around the
  target) or diverges (terminated), or at `max_time` s (truncated; default the scenario's
  duration).

Episode e of environment i (counting from a reset with seed s) is the vehicle of
``simulate(scenario, seed=run_seed(s, i + e * num_envs))``.
"""

from __future__ import annotations

import math
from typing import Callable, Optional, Sequence

import numpy as np

from ._optional import require
from ._validate import HauvTypeError, ParameterError, ShapeError, choice, count, instance, real
from ._validate import seed as check_seed
from .engines.plant import Plant
from .model.scenario import Scenario

gym = require("gymnasium", "hauv.gym")
from gymnasium import spaces  # noqa: E402  (after the check that gymnasium is installed)
from gymnasium.vector import AutoresetMode, VectorEnv  # noqa: E402

#: The parts an observation may hold, and their widths.
OBSERVATION_PARTS = {"position_error": 2, "heading_error": 1, "velocity": 3, "current": 2}

#: What an action may be.
ACTIONS = ("force", "thrust")

#: A reward: (position_error (n, 2) m, heading_error (n,) rad, velocity (n, 3), thrust
#: fraction (n, N), each command over its limit) -> rewards (n,).
Reward = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


#: The default reward's weight of thrust effort.
EFFORT = 0.1


def station_keeping_reward(position_error, heading_error, velocity, thrust_fraction, effort: float = EFFORT):
    """The default reward: ``-(|e_p|^2 + e_psi^2 + effort * sum(thrust_fraction^2))``, per
    environment.

    Parameters
    ----------
    position_error : ndarray, shape (n, 2)
        Target position minus the vehicle's, m.
    heading_error : ndarray, shape (n,)
        Wrapped heading error, rad.
    velocity : ndarray, shape (n, 3)
        Body velocity `[u, v, r]` (unused by the default).
    thrust_fraction : ndarray, shape (n, N)
        Each thruster's command over its limit in that direction.
    effort : float
        The weight of thrust effort (`EFFORT`).

    Returns
    -------
    ndarray, shape (n,)

    Examples
    --------
    >>> import numpy as np
    >>> float(station_keeping_reward(np.array([[3.0, 4.0]]), np.array([0.0]), np.zeros((1, 3)),
    ...                              np.zeros((1, 4)))[0])
    -25.0
    """
    ex, ey = position_error[:, 0], position_error[:, 1]
    # Summed over the thrusters in order, as the core sums it for the environments.
    effort_sq = np.zeros(len(thrust_fraction))
    for j in range(thrust_fraction.shape[1]):
        effort_sq = effort_sq + thrust_fraction[:, j] * thrust_fraction[:, j]
    return -(ex * ex + ey * ey + heading_error * heading_error + effort * effort_sq)


class _Task:
    """What both environments share: the spaces, the observation, reward and episode end
    of n vehicles of one plant."""

    def __init__(self, scenario, n: int, seed: int, threads, action: str, observation: Sequence[str],
                 reward: Optional[Reward], watch_radius: float, max_time: Optional[float], allocation: str):
        self.scenario = Scenario() if scenario is None else instance("scenario", scenario, Scenario,
                                                                      "a hauv.Scenario or None")
        self.action = choice("action", action, ACTIONS)
        if isinstance(observation, str) or not all(isinstance(p, str) for p in observation):
            raise HauvTypeError(f"observation must be a sequence of part names from {list(OBSERVATION_PARTS)}")
        self.parts = tuple(choice("observation part", p, tuple(OBSERVATION_PARTS)) for p in observation)
        if not self.parts or len(set(self.parts)) != len(self.parts):
            raise ParameterError(f"observation = {list(observation)} is invalid: name each part once, at least one")
        if reward is not None and not callable(reward):
            raise HauvTypeError(f"reward must be a callable or None, got {type(reward).__name__}")
        self.reward = station_keeping_reward if reward is None else reward
        self.watch_radius = real("watch_radius", watch_radius)
        if not (self.watch_radius > 0 and math.isfinite(self.watch_radius)):
            raise ParameterError(f"watch_radius = {watch_radius!r} is invalid: must be finite and > 0")
        self.max_time = self.scenario.duration if max_time is None else real("max_time", max_time)
        if not (self.max_time > 0 and math.isfinite(self.max_time)):
            raise ParameterError(f"max_time = {max_time!r} is invalid: must be finite and > 0")
        # Half a step early, so the step that reaches max_time ends it whatever the rounding.
        self.end_time = max(1, int(round(self.max_time / self.scenario.dt))) * self.scenario.dt - 0.5 * self.scenario.dt
        layout = self.scenario.thrusters
        self.u_hi = np.asarray(layout.forward_max, dtype=np.float64)
        self.u_lo = -np.asarray(layout.reverse_max, dtype=np.float64)
        target = self.scenario.target
        self.target = np.array([target[0], target[1], math.radians(target[2])])
        # The observation, the default reward and the episode's end are evaluated by the
        # plant's threads after each step (hauv_core::task), each number as the numpy of
        # `station_keeping_reward` and of the tests' reference computes it.
        task = {"target": self.target.tolist(), "parts": list(self.parts), "watch_radius_sq": self.watch_radius ** 2,
                "end_time": self.end_time, "effort": EFFORT if self.reward is station_keeping_reward else None,
                "inv_hi": (1.0 / self.u_hi).tolist(), "inv_lo": (-1.0 / self.u_lo).tolist()}
        self.plant = Plant(self.scenario, vehicles=n, seed=seed, allocation=allocation, threads=threads, _task=task)
        self.views = self.plant._task_views
        # Whole (n, N) arrays, so a user's reward's thrust fraction is one flat loop.
        self.inv_hi = np.tile(1.0 / self.u_hi, (n, 1))
        self.inv_lo = np.tile(-1.0 / self.u_lo, (n, 1))
        if self.action == "thrust":
            self.single_action = spaces.Box(self.u_lo, self.u_hi, dtype=np.float64)
        else:
            # The largest force each axis can get with every thruster at its limit.
            T = layout.matrix()
            reach = np.maximum(np.abs(T) * self.u_hi, np.abs(T) * -self.u_lo).sum(axis=1)
            self.single_action = spaces.Box(-reach, reach, dtype=np.float64)
        width = sum(OBSERVATION_PARTS[p] for p in self.parts)
        self.single_observation = spaces.Box(-np.inf, np.inf, shape=(width,), dtype=np.float64)

    def act(self, actions) -> None:
        """Steps the plant under one action per vehicle. Not clipped to the action space: a
        force beyond the thrusters' reach is saturated by the allocation and a command by
        the plant's clamp to the limits, as in `simulate`."""
        a = np.asarray(actions)
        if a.dtype.kind not in "fiu":
            raise HauvTypeError(f"actions must be real numbers, got dtype {a.dtype}")
        if a.size != self.plant.vehicles * self.single_action.shape[0]:
            raise ShapeError(f"actions must have shape {(self.plant.vehicles, *self.single_action.shape)} "
                             f"(or {self.single_action.shape} for one environment), got {a.shape}")
        a = a.reshape(self.plant.vehicles, -1)
        if self.action == "force":
            self.plant.step(a)
        else:
            self.plant.step(thrust=a)

    def observe(self, rows=None) -> np.ndarray:
        """The observations of every vehicle (or of `rows` only), a copy."""
        obs = self.views["observation"]
        return obs.copy() if rows is None else obs[rows]

    def outcome(self):
        """(observations, rewards, terminated, truncated) after a step, copies."""
        v = self.views
        if self.reward is station_keeping_reward:
            rewards = v["reward"].copy()
        else:
            rewards = np.asarray(self.reward(*self._reward_inputs()), dtype=np.float64)
            if rewards.shape != (self.plant.vehicles,):
                raise ParameterError(f"reward must return shape ({self.plant.vehicles},), got {rewards.shape}")
        return v["observation"].copy(), rewards, v["terminated"].copy(), v["truncated"].copy()

    # numpy loops over the last axis of an array: an (n, 2) or (n, N) operation that cannot
    # be coalesced into one flat loop runs n loops of 2 or N. So what follows works on
    # columns (one loop of n each) and on whole (n, N) arrays of one shape.

    def _reward_inputs(self):
        """A user's reward's arguments: position error, heading error (as the observation
        has them), velocity and thrust fraction."""
        x = self.plant.state
        e_p = np.empty((x.shape[0], 2))
        np.subtract(self.target[0], x[:, 0], out=e_p[:, 0])
        np.subtract(self.target[1], x[:, 1], out=e_p[:, 1])
        d = self.target[2] - x[:, 2]
        # Wrapped to [-pi, pi]: d - 2 pi round(d / 2 pi) (cheaper than np.remainder).
        e_psi = d - (2 * np.pi) * np.rint(d * (0.5 / np.pi))
        u = self.plant.thrust
        # Within [-1, 1]: a pseudo-inverse command beyond its limit is clamped by the thruster.
        fraction = np.clip(u * np.where(u >= 0, self.inv_hi, self.inv_lo), -1.0, 1.0)
        return e_p, e_psi, x[:, 3:], fraction


_DOC_PARAMETERS = """
    scenario : hauv.Scenario, optional
        The vehicle, thrusters, current, start, target and uncertainty (default
        `hauv.Scenario()`).
    action : {"force", "thrust"}
        Body force `[X, Y, N]` (allocated by `allocation`) or per-thruster commands.
    observation : sequence of str
        The parts of an observation, in order (see `OBSERVATION_PARTS`).
    reward : callable, optional
        ``reward(position_error, heading_error, velocity, thrust_fraction) -> (n,)``
        (default `station_keeping_reward`).
    watch_radius : float
        The watch circle's radius around the target, m: leaving it terminates an episode.
    max_time : float, optional
        Episode length, s (default the scenario's duration): truncates an episode.
    allocation : str
        The allocation of a force action (`hauv.ALLOCATION_METHODS`).
"""


class StationKeeping(gym.Env):
    __doc__ = f"""One vehicle holding station, as a `gymnasium.Env` (see the module's
    documentation for the spaces, reward and episode end).

    Parameters
    ----------{_DOC_PARAMETERS}
    Examples
    --------
    >>> from hauv.gym import StationKeeping
    >>> env = StationKeeping()
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (6,)
    >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    """

    metadata = {"render_modes": []}

    def __init__(self, scenario: Optional[Scenario] = None, *, action: str = "force",
                 observation: Sequence[str] = ("position_error", "heading_error", "velocity"),
                 reward: Optional[Reward] = None, watch_radius: float = 5.0, max_time: Optional[float] = None,
                 allocation: str = "exact"):
        self._task = _Task(scenario, 1, 0, 1, action, observation, reward, watch_radius, max_time, allocation)
        self.action_space = self._task.single_action
        self.observation_space = self._task.single_observation
        self._base: Optional[int] = None
        self._episode = 0

    @property
    def plant(self) -> Plant:
        """The one-vehicle `hauv.Plant` the environment steps."""
        return self._task.plant

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """A new episode: episode e after `reset(seed=s)` is the vehicle of
        `simulate(scenario, seed=run_seed(s, e))`. Returns (observation, info)."""
        super().reset(seed=seed)
        if seed is not None:
            self._base, self._episode = check_seed(seed), 0
        elif self._base is None:
            self._base, self._episode = int(self.np_random.integers(2**63)), 0
        from .engines.montecarlo import run_seed

        run = run_seed(self._base, self._episode)
        self._episode += 1
        self._task.plant.restart([0], [run])
        return self._task.observe()[0], {"run_seed": run}

    def step(self, action):
        """One control step under `action` (a body force or thruster commands, see the
        module's documentation). Returns (observation, reward, terminated, truncated,
        info)."""
        self._task.act(action)
        obs, rewards, terminated, truncated = self._task.outcome()
        return obs[0].copy(), float(rewards[0]), bool(terminated[0]), bool(truncated[0]), {}


class StationKeepingVector(VectorEnv):
    __doc__ = f"""`num_envs` vehicles holding station, as a `gymnasium.vector.VectorEnv`
    over one `hauv.Plant` stepped in the Rust core on `threads` threads (default: every
    core), with next-step autoreset: the step after an environment's episode ends starts its
    next episode (its action ignored, reward 0, both flags False).

    Parameters
    ----------
    num_envs : int
        How many environments.
    threads : int, optional
        The plant's threads, the caller's included.{_DOC_PARAMETERS}
    Examples
    --------
    >>> from hauv.gym import StationKeepingVector
    >>> envs = StationKeepingVector(num_envs=8)
    >>> obs, info = envs.reset(seed=0)
    >>> obs.shape
    (8, 6)
    >>> obs, rewards, terminations, truncations, infos = envs.step(envs.action_space.sample())
    >>> rewards.shape
    (8,)
    """

    metadata = {"render_modes": [], "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, scenario: Optional[Scenario] = None, num_envs: int = 1, threads: Optional[int] = None, *,
                 action: str = "force", observation: Sequence[str] = ("position_error", "heading_error", "velocity"),
                 reward: Optional[Reward] = None, watch_radius: float = 5.0, max_time: Optional[float] = None,
                 allocation: str = "exact"):
        self.num_envs = count("num_envs", num_envs, 1)
        self._task = _Task(scenario, self.num_envs, 0, threads, action, observation, reward, watch_radius, max_time,
                           allocation)
        self.single_action_space = self._task.single_action
        self.single_observation_space = self._task.single_observation
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self._base = 0
        self._episodes = np.zeros(self.num_envs, dtype=np.int64)
        self._ended = np.zeros(self.num_envs, dtype=bool)

    @property
    def plant(self) -> Plant:
        """The `hauv.Plant` of all the environments."""
        return self._task.plant

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Every environment at a new episode; with `seed`, environment i's episode e is
        the vehicle of `simulate(scenario, seed=run_seed(seed, i + e * num_envs))`."""
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise HauvTypeError(f"seed must be an integer or None (one seed for all environments), got "
                                f"{type(seed).__name__}")
        super().reset(seed=seed)
        self._base = check_seed(seed) if seed is not None else int(self.np_random.integers(2**63))
        self._episodes[:] = 0
        self._ended[:] = False
        self._task.plant.reset(self._base)
        self._episodes += 1
        return self._task.observe(), {}

    def step(self, actions):
        """One control step of every environment under `actions` (num_envs, ...), with
        next-step autoreset. Returns (observations, rewards, terminations, truncations,
        infos)."""
        self._task.act(actions)
        obs, rewards, terminated, truncated = self._task.outcome()
        ended = self._ended
        if ended.any():
            # Next-step autoreset: these environments' episodes ended last step; they start
            # their next one now (the step above moved their old vehicles, which are discarded).
            from .engines.montecarlo import run_seed

            rows = np.flatnonzero(ended)
            seeds = [run_seed(self._base, int(i) + int(self._episodes[i]) * self.num_envs) for i in rows]
            self._episodes[rows] += 1
            self._task.plant.restart(rows, np.array(seeds, dtype=np.uint64))
            obs[rows] = self._task.observe(rows=rows)
            rewards[rows] = 0.0
            terminated[rows] = False
            truncated[rows] = False
        self._ended = terminated | truncated
        return obs, rewards, terminated, truncated, {}


__all__ = ["ACTIONS", "EFFORT", "OBSERVATION_PARTS", "StationKeeping", "StationKeepingVector", "station_keeping_reward"]
