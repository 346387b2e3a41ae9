"""How much the delay before the allocator learns of a failure costs: one failure, the same
Monte Carlo draws at each delay (docs/guides/failures.md, "Excursion against detection
delay")."""

from __future__ import annotations

import dataclasses
import math
from typing import Optional

from .._validate import HauvTypeError, ParameterError, count, real
from .._validate import seed as check_seed
from ..engines.montecarlo import MAX_RUNS, monte_carlo
from ..model.control import Law, SlidingMode
from ..model.faults import ThrusterFault
from ..model.scenario import Scenario
from ..results.delay import DetectionDelay

#: The delays (s) `detection_delay` sweeps unless told otherwise; None: never learnt.
DEFAULT_DELAYS = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0, None)


def _delays(delays) -> tuple:
    """Each delay a finite number >= 0 or None, at least one, none twice."""
    if isinstance(delays, (str, bytes, dict, set, frozenset)) or not hasattr(delays, "__iter__"):
        raise HauvTypeError(f"delays must be a sequence of delays in s (None: never known), "
                            f"got {type(delays).__name__}")
    out = tuple(None if d is None else real(f"delays[{i}]", d) for i, d in enumerate(delays))
    for i, d in enumerate(out):
        if d is not None and not (math.isfinite(d) and d >= 0.0):
            raise ParameterError(f"delays[{i}] = {d!r} is invalid: a delay must be finite and >= 0 s, "
                                 "or None (never known)")
    if not out:
        raise ParameterError("delays is empty: give at least one delay (s) or None")
    if len(set(out)) != len(out):
        raise ParameterError(f"delays = {out!r} is invalid: a delay is given twice")
    return out


def detection_delay(scenario: Optional[Scenario] = None, controller: Optional[Law] = None, *, thruster: int = 3,
                    at: float = 20.0, remaining: float = 0.0, kind: str = "loss", value: Optional[float] = None,
                    delays=DEFAULT_DELAYS, runs: int = 200, seed: int = 0, allocation: str = "exact",
                    threads: Optional[int] = None, progress: bool = False) -> DetectionDelay:
    """A Monte Carlo per detection delay of one thruster failure: the same `runs` draws of
    plant and current (one seed) with the allocator told of the failure `known_after` each
    of `delays` s after it (None: never), so that what differs between delays is the delay
    alone.

    Parameters
    ----------
    scenario : hauv.Scenario, optional
        Without faults of its own (default: `hauv.Scenario.paper_simulation()`, holding
        against 0.5 m/s of current).
    controller : law, optional
        Default `hauv.SlidingMode()`.
    thruster, at, remaining, kind, value
        The failure, as `hauv.ThrusterFault` takes them (default: thruster 3 dead from
        20 s, after the paper simulation's turn: a loss the three thrusters left can
        mostly hold against the paper's current, once the allocator knows). `at` must lie
        within the run.
    delays : sequence of float or None, default (0, 0.25, 0.5, 1, 2, 4, None)
        Seconds from the failure until the allocator knows; None: it never does.
    runs : int, default 200
        Runs per delay.
    seed : int, default 0
        The sweeps' seed (the same for every delay).
    allocation : str, default "exact"
    threads : int, optional
        As `hauv.monte_carlo` (None: every core); the numbers do not depend on it.
    progress : bool, default False
        A progress bar per delay.

    Returns
    -------
    hauv.study.DetectionDelay

    Raises
    ------
    hauv.ParameterError
        A delay that is negative, not finite or given twice; no delays; `at` outside the
        run; a scenario that lists faults of its own; and whatever `hauv.ThrusterFault` and
        `hauv.monte_carlo` refuse.

    Examples
    --------
    >>> import hauv
    >>> # Holding heading 0 (no turn, whose excursion would hide the failure's) for 8 s:
    >>> sc = hauv.Scenario(duration=8.0, target=(0.0, 0.0, 0.0))
    >>> d = hauv.study.detection_delay(sc, at=2.0, delays=(0.0, None), runs=16)
    >>> p50 = d.percentiles("max_position_error_m", (50,))[:, 0]
    >>> bool(p50[1] > p50[0])
    True
    """
    scenario = Scenario.paper_simulation() if scenario is None else scenario
    if not isinstance(scenario, Scenario):
        raise HauvTypeError(f"scenario must be a hauv.Scenario, got {type(scenario).__name__}")
    if scenario.faults:
        raise ParameterError(f"scenario lists {len(scenario.faults)} faults of its own: give a scenario "
                             "without faults (the study adds its one failure)")
    controller = SlidingMode() if controller is None else controller
    at = real("at", at)
    if not 0.0 <= at < scenario.duration:
        raise ParameterError(f"at = {at!r} s is invalid: the failure must happen within the run, "
                             f"in [0, {scenario.duration:g}) s")
    delays = _delays(delays)
    runs = count("runs", runs, 1, MAX_RUNS)
    seed = check_seed(seed)
    base = ThrusterFault(thruster, at=at, remaining=remaining, kind=kind, value=value, known_after=None)
    results = tuple(
        monte_carlo(scenario.replace(faults=(dataclasses.replace(base, known_after=d),)), runs=runs,
                    controller=controller, seed=seed, allocation=allocation, threads=threads, progress=progress)
        for d in delays)
    return DetectionDelay(scenario=scenario, controller=controller, allocation=allocation, fault=base,
                          delays=delays, runs=runs, seed=seed, results=results)
