"""A plant you step from your own loop: `hauv.Plant`, n vehicles of a scenario with the
draws `monte_carlo` makes, advanced one control step at a time by your force or thruster
commands (a hardware-in-the-loop rig, a planner, a learning agent), or by a law for many
steps at once (`rollout`)."""

from __future__ import annotations

import os
import threading
import warnings
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .. import _hauv
from .._validate import HauvTypeError, ShapeError, ParameterError, count, instance, rows
from .._validate import seed as check_seed
from ..model.control import LAW_NAMES, LAW_TYPES, PD, Law
from ..model.faults import RandomFault
from ..model.own_law import NativeController
from ..model.scenario import Scenario
from ..model.vehicle import PARAM_NAMES
from .montecarlo import MAX_THREADS
from .simulation import run_spec

#: The most vehicles one plant holds: a vehicle costs about 3.5 kB (its lane of a pack,
#: mostly its current's buffered normals, and its rows of the shared arrays; measured: 730 MB
#: for 200 000), so a million take about 3.5 GB.
MAX_VEHICLES = 1_000_000

#: The most numbers a rollout returns (4 GiB of float64; twice that at its peak, while the
#: workers' parts are assembled); refused beyond.
MAX_ROLLOUT_VALUES = 1 << 29


class DivergedWarning(RuntimeWarning):
    """Some of a plant's vehicles left the state bounds in a step (or a rollout's law failed
    them): they are frozen where they last were within them (see `Plant.diverged`)."""


@dataclass(frozen=True)
class PlantRollout:
    """What `Plant.rollout` returns: time step major, then vehicle.

    Attributes
    ----------
    t : ndarray, shape (steps + 1,)
        Time from the rollout's start, s.
    state : ndarray, shape (steps + 1, n, 6)
        `[x, y, psi, u, v, r]`, the first row the state the rollout started from.
    tau : ndarray, shape (steps, n, 3)
        The law's body force `[X, Y, N]`.
    thrust : ndarray, shape (steps, n, N)
        The command each thruster got.
    current : ndarray, shape (steps, n, 2)
        The true earth-frame current each step was held at, m/s.
    failures : dict
        Vehicle index -> (control step, message) for each vehicle the law failed (its
        vehicle is frozen from that step on).
    """

    t: np.ndarray
    state: np.ndarray
    tau: np.ndarray
    thrust: np.ndarray
    current: np.ndarray
    failures: dict = field(default_factory=dict)


class Plant:
    """`vehicles` vehicles of `scenario`, stepped from your own loop.

    Vehicle i has its own uncertainty draw, current and drawn failure, exactly those of the
    run `simulate(scenario, seed=run_seed(seed, i))` and of run i of `monte_carlo(scenario,
    runs=vehicles, seed=seed)`: stepped with the force a memoryless law gives (the paper's
    sliding mode, PD, your own law's batch), it follows that run to the bit, whatever
    `threads`; a law with memory (an integral) does so through `rollout`. Each `step` advances every vehicle by one control step
    (`scenario.dt`) in the Rust core, the vehicles split over `threads` threads: the calling
    thread steps the first share itself, a worker thread each other one.

    With sensors or an estimator in the scenario, each vehicle's sensors and estimator run
    in the core as in `simulate` (each on its run's own streams): `estimate`, `measurement`
    and `current_given` say what a law is given at this step; a law stepped on them (and
    `rollout`, whose law sees them) follows the run of `simulate` to the bit.

    `state`, `time`, `current`, `thrust`, `diverged` and `diverged_at` (and with sensors
    `estimate`, `measurement` and `current_given`, and with thruster curves `energy_wh` and
    `power_w`) are read-only numpy
    views of the core's own buffers, updated in place by every step (no copy per step):
    keep a reference, or copy them to keep a value. One plant may be stepped from several
    threads (the calls take turns); do not read its views while another thread steps it.

    Parameters
    ----------
    scenario : Scenario, optional
        The vehicle, thrusters, current, start, target and uncertainty (default
        `hauv.Scenario()`). Its duration is not a limit: a plant steps as long as you do.
    vehicles : int
        How many vehicles, 1 to 1 000 000 (about 3.5 kB each).
    seed : int
        The sweep seed; vehicle i is the run of `run_seed(seed, i)`.
    allocation : str
        How `step(tau)` distributes the body force over the thrusters
        (`hauv.ALLOCATION_METHODS`), as in `simulate`.
    threads : int, optional
        Threads that step the vehicles, the caller's included (default: every core).
    weights, priority, random_fault
        As in `monte_carlo`.

    Raises
    ------
    HauvTypeError, ParameterError
        For an argument of the wrong kind or value.

    Examples
    --------
    >>> import hauv
    >>> plant = hauv.Plant(hauv.Scenario(), vehicles=4, seed=0)
    >>> law = hauv.SlidingMode()
    >>> for _ in range(100):
    ...     tau = law.force(plant.state, target=(0, 0, 90), current=plant.current)
    ...     _ = plant.step(tau)
    >>> float(plant.time[0])
    1.0
    >>> run = hauv.simulate(hauv.Scenario(duration=1.0), law, seed=hauv.run_seed(0, 2))
    >>> bool((run.state[-1] == plant.state[2]).all())
    True
    """

    def __init__(self, scenario: Optional[Scenario] = None, vehicles: int = 1, seed: int = 0,
                 allocation: str = "exact", threads: Optional[int] = None, *, weights=None, priority=None,
                 random_fault: Optional[RandomFault] = None, _task: Optional[dict] = None):
        self._scenario = Scenario() if scenario is None else instance("scenario", scenario, Scenario,
                                                                       "a hauv.Scenario or None")
        # The law in the run description is not used: the caller gives the force.
        self._spec = run_spec(self._scenario, PD(), allocation, weights, priority, random_fault)
        self._allocation = allocation
        self._n = count("vehicles", vehicles, 1, MAX_VEHICLES)
        self._threads = (os.cpu_count() or 1) if threads is None else count("threads", threads, 1, MAX_THREADS)
        self._seed = check_seed(seed)
        # Held over filling the force buffer and the step it is read by, so that two threads
        # stepping one plant take turns (the core's own lock covers only the step).
        self._lock = threading.Lock()
        # `_task`: an environment's observation, reward and episode end, evaluated in the
        # core after every step (hauv.gym's; its views are `_task_views`).
        self._core = _hauv.PlantCore(self._spec, self._run_seeds(self._seed), self._threads, _task)
        views = self._core.views()
        self._task_views = {name: views[name] for name in ("observation", "reward", "terminated", "truncated")
                            if name in views}
        for a in self._task_views.values():
            a.flags.writeable = False
        self._tau_in, self._thrust_in = views["tau"], views["thrust_command"]
        for name in ("state", "current", "time", "thrust", "diverged", "diverged_at", "estimate", "measurement",
                     "current_given", "energy_wh", "power_w"):
            a = views.get(name)  # estimate to current_given only with sensors, the last two with curves
            if a is not None:
                a.flags.writeable = False
            setattr(self, "_" + name, a)
        self._reset_bookkeeping()

    def _run_seeds(self, seed: int) -> list:
        return [_hauv.run_seed(seed, i) for i in range(self._n)]

    def _reset_bookkeeping(self) -> None:
        seeds = self._run_seeds(self._seed)
        self._params = self._core.params(seeds)
        self._params.flags.writeable = False
        # Vehicles restarted since `_params` was drawn: their rows are drawn again when
        # `params` is next read (an environment restarting a few vehicles a step never
        # reads them, and a copy of the whole table per restart was a step's worth of time).
        self._params_stale = np.zeros(self._n, dtype=bool)
        self._seen_diverged = 0
        self._check_diverged()  # a drawn model that cannot be simulated is diverged from the start
        self._vehicle_seeds = np.array(seeds, dtype=np.uint64)

    # -- what the plant holds --------------------------------------------------------------

    @property
    def scenario(self) -> Scenario:
        """The scenario every vehicle is drawn from."""
        return self._scenario

    @property
    def vehicles(self) -> int:
        """How many vehicles the plant holds (n)."""
        return self._n

    @property
    def seed(self) -> int:
        """The sweep seed of the last reset (vehicle i is the run of `run_seed(seed, i)`)."""
        return self._seed

    @property
    def run_seeds(self) -> np.ndarray:
        """Each vehicle's run seed, (n,) uint64 (a restarted vehicle has its new one)."""
        out = self._vehicle_seeds.copy()
        out.flags.writeable = False
        return out

    @property
    def state(self) -> np.ndarray:
        """(n, 6) `[x, y, psi, u, v, r]` (m, m, rad, m/s, m/s, rad/s), a read-only view."""
        return self._state

    @property
    def time(self) -> np.ndarray:
        """(n,) each vehicle's time since its start, s, a read-only view."""
        return self._time

    @property
    def current(self) -> np.ndarray:
        """(n, 2) the true earth-frame current (vx, vy) m/s the next step is held at, a
        read-only view."""
        return self._current

    @property
    def estimate(self) -> Optional[np.ndarray]:
        """(n, 6) what the scenario's estimator makes of its sensors at this step: the state a
        law is given, as `Run.estimate` (a read-only view; None without sensors or an
        estimator, where a law is given `state`)."""
        return self._estimate

    @property
    def measurement(self) -> Optional[np.ndarray]:
        """(n, 8) what the sensors gave at this step, `[x, y, psi, u, v, r, V_x, V_y]`, NaN
        where a channel gave nothing, as `Run.measurement` (a read-only view; None without
        sensors or an estimator)."""
        return self._measurement

    @property
    def current_given(self) -> Optional[np.ndarray]:
        """(n, 2) the current a law is given at this step: the measured one where the sensors
        measure it, the true one where the scenario says it is known, zeros otherwise (a
        read-only view; None without sensors or an estimator, where it is `current`)."""
        return self._current_given

    @property
    def energy_wh(self) -> Optional[np.ndarray]:
        """(n,) each vehicle's electrical energy since its start (or reset), Wh, summed as
        the ``energy_wh`` metric of `simulate` is: after k steps, the metric of a run of k
        steps (a read-only view; None for a layout without thruster curves)."""
        return self._energy_wh

    @property
    def power_w(self) -> Optional[np.ndarray]:
        """(n,) each vehicle's electrical power in the last step, W, at the forces its
        thrusters gave at the step's start (a read-only view; None without curves)."""
        return self._power_w

    @property
    def thrust(self) -> np.ndarray:
        """(n, N) each thruster's command in the last step, N, a read-only view: the
        allocator's (as `Run.thrust`; with ``"pinv"`` it may exceed the limits, which the
        thrusters then clamp) or, after `step(thrust=...)`, yours clamped to the limits."""
        return self._thrust

    @property
    def diverged(self) -> np.ndarray:
        """(n,) bool: the vehicle's state left the bounds (or its drawn model could not be
        simulated, or a rollout's law failed it); it is frozen where it last was within
        them, its time stopped. A read-only view."""
        return self._diverged

    @property
    def diverged_at(self) -> np.ndarray:
        """(n,) int64: the control step at which each vehicle diverged, -1 for those that
        have not. A read-only view."""
        return self._diverged_at

    @property
    def params(self) -> np.ndarray:
        """(n, 15) each vehicle's drawn model parameters, columns as `hauv.PARAM_NAMES`
        (read-only; a new array after a `restart`, the old one unchanged)."""
        with self._lock:  # a restart on another thread waits: its rows are not lost
            if self._params_stale.any():
                rows = np.flatnonzero(self._params_stale)
                params = self._params.copy()
                params[rows] = self._core.params(self._vehicle_seeds[rows].tolist())
                params.flags.writeable = False
                self._params = params
                self._params_stale[:] = False
            return self._params

    param_names = PARAM_NAMES

    # -- stepping ---------------------------------------------------------------------------

    def reset(self, seed: Optional[int] = None) -> np.ndarray:
        """Every vehicle at the scenario's start again, with the draws of `seed` (default:
        the plant's seed, so the same vehicles again). Returns the (n, 6) state view."""
        if seed is not None:
            self._seed = check_seed(seed)
        with self._lock:
            self._core.reset(self._run_seeds(self._seed))
            self._reset_bookkeeping()
        return self._state

    def restart(self, vehicles, run_seeds) -> np.ndarray:
        """Only `vehicles` (indices) at the start again, as the runs of `run_seeds` (one run
        seed each, e.g. `hauv.run_seed(seed, index)`), the others going on: what an
        environment that resets its episodes one by one needs. Returns the state view.

        A restarted vehicle's `time` is 0 again, and it steps in the SIMD lane it had, so
        restarts at scattered times cost no speed; in a loop with thruster failures, a
        measured current, sensors or thruster curves (whose course counts from the pack's
        start), and for a vehicle whose law failed in a rollout, it steps in a new pack
        instead, and its old pack goes on with a lane fewer."""
        picked = np.asarray(vehicles)
        seeds = np.asarray(run_seeds)
        if picked.dtype.kind not in "iu" or seeds.dtype.kind not in "iu":
            raise HauvTypeError("vehicles and run_seeds must be integer arrays")
        if picked.ndim != 1 or seeds.shape != picked.shape:
            raise ShapeError(f"vehicles and run_seeds must be 1-D of one length, got {picked.shape} and {seeds.shape}")
        if picked.size and (picked.min() < 0 or picked.max() >= self._n or np.unique(picked).size != picked.size):
            raise ParameterError(f"vehicles must be distinct indices in [0, {self._n}), got {picked.tolist()[:10]}")
        if seeds.size and (seeds.min() < 0):
            raise ParameterError("run_seeds must be in [0, 2**64)")
        if picked.size:
            with self._lock:
                self._core.restart(picked.tolist(), [int(s) for s in seeds])
                self._vehicle_seeds[picked] = seeds.astype(np.uint64)
                self._params_stale[picked] = True
            self._seen_diverged = int(np.count_nonzero(self._diverged))
        return self._state

    def step(self, tau=None, *, thrust=None) -> np.ndarray:
        """Advance every vehicle by one control step and return the (n, 6) state view.

        Parameters
        ----------
        tau : array_like, shape (n, 3)
            The body force `[X, Y, N]` (N, N, N m) each vehicle's thrusters are to give,
            distributed by the plant's allocation as in `simulate`.
        thrust : array_like, shape (n, N), keyword-only
            Instead of `tau`: each thruster's command, N. Clamped to what the thruster may
            be commanded this step (its limits as a failure leaves them, its rate limit),
            then through its lag and failures as an allocated command is.

        Raises
        ------
        HauvTypeError, ShapeError, ParameterError
            For neither or both of `tau` and `thrust`, a wrong shape or a non-finite row.

        Warns
        -----
        DivergedWarning
            When vehicles leave the state bounds in this step (they are frozen).
        """
        if (tau is None) == (thrust is None):
            raise HauvTypeError("step takes a force tau (n, 3) or thrust=(n, N) commands: exactly one of them")
        if tau is not None:
            given, buffer = rows("tau", tau, 3, self._n), self._tau_in
        else:
            given, buffer = rows("thrust", thrust, self._thrust_in.shape[1], self._n), self._thrust_in
        with self._lock:
            np.copyto(buffer, given)
            self._core.step(thrust is not None)
            self._check_diverged()
        return self._state

    def _check_diverged(self) -> None:
        now = int(np.count_nonzero(self._diverged))
        if now != self._seen_diverged:
            self._seen_diverged = now
            which = np.flatnonzero(self._diverged)
            warnings.warn(DivergedWarning(
                f"{now} of {self._n} vehicles have diverged (left the state bounds, or their law failed in a "
                f"rollout: see PlantRollout.failures) and are frozen: "
                f"vehicles {which[:10].tolist()}{' ...' if which.size > 10 else ''} at control steps "
                f"{self._diverged_at[which[:10]].tolist()}"), stacklevel=3)

    def rollout(self, steps: int, controller: Optional[Law] = None) -> PlantRollout:
        """Run `controller` (default `hauv.SlidingMode()`; a built-in law, a
        `hauv.Controller` or a `hauv.NativeController`) for `steps` control steps in the
        Rust core and return the trajectories. Right after a reset this is `monte_carlo`'s
        runs (and `simulate`'s), to the bit, as long as the law does not fail. A law's memory
        (an integral) starts afresh at each rollout. The plant is left where the rollout ends.

        A vehicle whose force is not finite is frozen and listed in `PlantRollout.failures`.
        A law that raises fails every vehicle of the call (one call per thread's share and
        step, so which vehicles depends on `threads`): a rollout steps the vehicles in place
        and cannot run them again in halves as `monte_carlo` does. Ctrl-C (or `SystemExit`)
        inside the law stops calling it, leaves the vehicles frozen and is raised again.

        Raises
        ------
        ParameterError
            For vehicles not all at the same time (after `restart`), or a rollout too large
            to return.
        """
        from ..model.control import SlidingMode

        controller = SlidingMode() if controller is None else instance("controller", controller, LAW_TYPES, LAW_NAMES)
        steps = count("steps", steps, 1)
        width = 6 + 3 + 2 + self._thrust.shape[1]
        if (steps + 1) * self._n * width > MAX_ROLLOUT_VALUES:
            raise ParameterError(f"steps = {steps} is invalid: a rollout of {self._n} vehicles keeps at most "
                                 f"{MAX_ROLLOUT_VALUES // (self._n * width) - 1} steps (4 GiB)")
        if not self._core.in_step():
            raise ParameterError("rollout needs every vehicle at the same time; some were restarted: reset first")
        memory = getattr(controller, "memory", 0) if isinstance(controller, NativeController) else 0
        if memory * self._n > MAX_ROLLOUT_VALUES:
            raise ParameterError(f"a rollout of {self._n} vehicles cannot keep a NativeController's memory of "
                                 f"{memory} doubles each (at most {MAX_ROLLOUT_VALUES} doubles in all)")
        with self._lock:
            out = self._core.rollout(steps, controller._spec())
            self._check_diverged()
        k0 = int(out["start_step"])
        failures = {int(row): (int(step), msg) for row, step, msg in out["failures"]}
        return PlantRollout(t=np.arange(k0, k0 + steps + 1) * self._scenario.dt, state=out["state"], tau=out["tau"],
                            thrust=out["thrust"], current=out["current"], failures=failures)

    def __repr__(self) -> str:
        return (f"hauv.Plant(vehicles={self._n}, seed={self._seed}, allocation={self._allocation!r}, "
                f"threads={self._threads})")
