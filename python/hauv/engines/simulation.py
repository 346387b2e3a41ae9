"""One closed-loop run: `simulate`, and the run description every engine hands the core."""

from __future__ import annotations

import warnings
from typing import Optional

import numpy as np

from .. import _hauv
from .._validate import choice, instance, vector
from ..errors import ControllerError
from .._validate import seed as check_seed
from ..model.control import LAW_NAMES, LAW_TYPES, Law, SlidingMode
from ..model.faults import RandomFault
from ..model.metrics import ESTIMATION_METRIC_NAMES, WRENCH_METRIC_NAMES, energy_names
from ..model.scenario import Scenario
from ..model.thrusters import ALLOCATION_METHODS
from ..results.run import Run


def run_spec(scenario: Scenario, controller: Law, allocation: str, weights=None, priority=None,
             random_fault=None) -> dict:
    """The run description the Rust core reads (shared by `simulate` and the Monte Carlo)."""
    instance("scenario", scenario, Scenario, "a hauv.Scenario")
    instance("controller", controller, LAW_TYPES, LAW_NAMES)
    choice("allocation", allocation, ALLOCATION_METHODS)
    if random_fault is not None:
        instance("random_fault", random_fault, RandomFault, "a hauv.RandomFault or None")
    n = len(scenario.thrusters)
    return {
        "scenario": scenario._spec(),
        "controller": controller._spec(),
        "allocation": allocation,
        "weights": None if weights is None else vector("weights", weights, n).tolist(),
        "priority": None if priority is None else vector("priority", priority, 3).tolist(),
        "random_fault": None if random_fault is None else random_fault._spec(),
    }


def simulate(
    scenario: Optional[Scenario] = None,
    controller: Optional[Law] = None,
    allocation: str = "exact",
    seed: int = 0,
    weights=None,
    priority=None,
) -> Run:
    """Simulate one closed-loop run.

    The plant uses the nominal parameters scaled by this seed's uncertainty draw; the
    controller uses the nominal ones. Current, control and allocation are held over each
    RK4 step; the thrusters follow their commands within their limits, rate limits, lag and
    the scenario's failures. weights (N,) and priority (3,) are hauv.allocate's. The same
    seed gives bit-identical results. Where the thrusters have curves (`hauv.ThrusterCurve`),
    the metrics also hold the run's energy (`hauv.ENERGY_METRIC_NAMES`, and each
    thruster's); where the scenario has failures, the wrench the thrusters did not give
    (`hauv.WRENCH_METRIC_NAMES`). With sensors or an estimator in the scenario, the law is
    given the state they make of the truth, and the run keeps it (`Run.estimate`,
    `Run.measurement`, `Run.nees`) with its estimation errors (`hauv.ESTIMATION_METRIC_NAMES`).

    Examples
    --------
    >>> import hauv
    >>> run = hauv.simulate(hauv.Scenario(duration=2.0), hauv.SlidingMode(), seed=1)
    >>> run.state.shape
    (201, 6)
    >>> run.diverged
    False
    """
    scenario = Scenario() if scenario is None else scenario
    controller = SlidingMode() if controller is None else controller
    s = check_seed(seed)
    out = _hauv.simulate(run_spec(scenario, controller, allocation, weights, priority), s)
    metrics = dict(out["metrics"])
    if "energy" in out:  # the layout has curves
        metrics.update(zip(energy_names(len(scenario.thrusters)), out["energy"].tolist()))
    if "estimation" in out:  # the law does not see the truth
        metrics.update(zip(ESTIMATION_METRIC_NAMES, out["estimation"].tolist()))
    if "unallocated" in out:  # the scenario has failures
        metrics.update(zip(WRENCH_METRIC_NAMES, out["unallocated"].tolist()))
    if out["law_failure"] is not None:
        step, message = out["law_failure"]
        raise ControllerError(f"controller {controller!r} failed in the run with seed {s} at control step {step} "
                              f"(t = {step * scenario.dt:g} s): {message}")
    run = Run(
        t=out["t"],
        state=out["state"],
        tau=out["tau"],
        thrust=out["thrust"],
        thrust_actual=out["thrust_actual"],
        current=out["current"],
        factors=out["factors"],
        metrics=metrics,
        diverged=bool(out["diverged"]),
        scenario=scenario,
        controller=controller,
        allocation=allocation,
        seed=s,
        weights=None if weights is None else np.asarray(weights, dtype=float),
        priority=None if priority is None else np.asarray(priority, dtype=float),
        estimate=out.get("estimate"),
        measurement=out.get("measurement"),
        nees=out.get("nees"),
        fault_known_at=out.get("known_at"),
    )
    if run.diverged:
        warnings.warn(
            f"run with seed {s} diverged at t = {run.t[-1]:.3f} s (state non-finite or out of bounds); "
            "its metrics are NaN. A smaller dt or gentler gains usually help.",
            RuntimeWarning,
            stacklevel=2,
        )
    return run
