"""One closed-loop run: `simulate` and its result `Run`."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from ._optional import require
from . import _hauv
from ._validate import choice, instance, vector
from ._validate import seed as check_seed
from .control import LAW_NAMES, Controller, SlidingMode
from .scenario import Scenario
from .thrusters import ALLOCATION_METHODS
from .vehicle import FACTOR_NAMES

METRIC_NAMES: tuple[str, ...] = tuple(_hauv.METRIC_NAMES)
# The metrics a one-line summary shows, with their units split off the name.
HEADLINE_METRICS = ("max_position_error_m", "final_position_error_m", "max_heading_error_deg", "max_thrust_n")


def metric_label(name: str) -> tuple[str, str]:
    """("max position error", "m") from "max_position_error_m"; unitless metrics get ""."""
    words = name.split("_")
    units = {"m": "m", "deg": "deg", "n": "N", "n2s": "N²s"}
    if words[-1] in units:
        return " ".join(words[:-1]), units[words[-1]]
    return " ".join(words), ""


def headline(value) -> str:
    """The HEADLINE_METRICS as "label value unit, ...", `value(name)` giving each value's text."""
    parts = []
    for name in HEADLINE_METRICS:
        label, unit = metric_label(name)
        parts.append(f"{label} {value(name)}{' ' + unit if unit else ''}")
    return ", ".join(parts)


def summary_html(title: str, header: tuple[str, ...], rows) -> str:
    """A small HTML table for notebooks (the `_repr_html_` of Run and MonteCarloResult);
    rows are (metric name, values...) with the values already formatted."""
    import html

    head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>" for row in rows
    )
    return f"<div><b>{html.escape(title)}</b><table><tr>{head}</tr>{body}</table></div>"


def run_spec(scenario: Scenario, controller: Controller, allocation: str, weights=None, priority=None,
             random_fault=None) -> dict:
    """The run description the Rust core reads (shared by `simulate` and the Monte Carlo)."""
    from .faults import RandomFault

    instance("scenario", scenario, Scenario, "a hauv.Scenario")
    instance("controller", controller, Controller, LAW_NAMES)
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


@dataclass
class Run:
    """A simulated run. Arrays: t (n+1,), state (n+1, 6) [x, y, psi, u, v, r] in m, rad,
    m/s, rad/s; per step: tau (n, 3) commanded [X, Y, N], thrust (n, N) the allocator's
    command to each of the N thrusters, thrust_actual (n, N) each thruster's force at the
    start of the step (after its lag and failures), current (n, 2) earth-frame (vx, vy).
    factors (13,) the plant's uncertainty multipliers (FACTOR_NAMES order). A diverged run
    stops where it left its bounds."""

    t: np.ndarray
    state: np.ndarray
    tau: np.ndarray
    thrust: np.ndarray
    thrust_actual: np.ndarray
    current: np.ndarray
    factors: np.ndarray
    metrics: dict
    diverged: bool
    scenario: Scenario
    controller: Controller
    allocation: str
    seed: int
    extra: dict = field(default_factory=dict)

    def _title(self) -> str:
        sc = self.scenario
        return (f"{type(self.controller).__name__}, allocation {self.allocation!r}, seed {self.seed}: "
                f"{len(self.t) - 1} steps of {sc.dt:g} s, {len(sc.thrusters)} thrusters"
                + (", DIVERGED" if self.diverged else ""))

    def __repr__(self) -> str:
        return f"Run({self._title()}; {headline(lambda n: f'{self.metrics[n]:.4g}')})"

    def _repr_html_(self) -> str:
        rows = [(label, f"{self.metrics[n]:.4g}", unit) for n in METRIC_NAMES for label, unit in [metric_label(n)]]
        return summary_html(f"hauv.Run: {self._title()}", ("metric", "value", "unit"), rows)

    @property
    def heading_deg(self) -> np.ndarray:
        return np.degrees(self.state[:, 2])

    def position_error(self) -> np.ndarray:
        """Horizontal distance from the target at every sample, m."""
        x_d, y_d, _ = self.scenario.target
        return np.hypot(self.state[:, 0] - x_d, self.state[:, 1] - y_d)

    def heading_error_deg(self) -> np.ndarray:
        """Target minus heading, wrapped to [-180, 180), deg."""
        e = np.radians(self.scenario.target[2]) - self.state[:, 2]
        return np.degrees((e + np.pi) % (2 * np.pi) - np.pi)

    def to_pandas(self):
        """One row per sample time; per-step columns (forces, current) are NaN at the last sample."""
        pd = require("pandas", "to_pandas")

        n = len(self.t)
        cols = {}
        for i, name in enumerate(("x_m", "y_m", "psi_rad", "u_mps", "v_mps", "r_radps")):
            cols[name] = self.state[:, i]

        def padded(a: np.ndarray) -> np.ndarray:
            out = np.full((n, a.shape[1]), np.nan)
            out[: len(a)] = a
            return out

        # Thruster columns by index from 0, as ThrusterFault and the layout number them.
        thrusters = tuple(f"{i}_n" for i in range(self.thrust.shape[1]))
        for prefix, arr, names in (
            ("tau", self.tau, ("x_n", "y_n", "n_nm")),
            ("thrust", self.thrust, thrusters),
            ("thrust_actual", self.thrust_actual, thrusters),
            ("current", self.current, ("x_mps", "y_mps")),
        ):
            p = padded(arr)
            for i, name in enumerate(names):
                cols[f"{prefix}_{name}"] = p[:, i]
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t_s"))

    def plot(self, **kwargs):
        """A figure of the run (trajectory, states, forces, thrusters); see hauv.plotting."""
        from .plotting import plot_run

        return plot_run(self, **kwargs)


def simulate(
    scenario: Optional[Scenario] = None,
    controller: Optional[Controller] = None,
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
    seed gives bit-identical results.
    """
    scenario = Scenario() if scenario is None else scenario
    controller = SlidingMode() if controller is None else controller
    s = check_seed(seed)
    out = _hauv.simulate(run_spec(scenario, controller, allocation, weights, priority), s)
    run = Run(
        t=out["t"],
        state=out["state"],
        tau=out["tau"],
        thrust=out["thrust"],
        thrust_actual=out["thrust_actual"],
        current=out["current"],
        factors=out["factors"],
        metrics=dict(out["metrics"]),
        diverged=bool(out["diverged"]),
        scenario=scenario,
        controller=controller,
        allocation=allocation,
        seed=s,
    )
    if run.diverged:
        warnings.warn(
            f"run with seed {s} diverged at t = {run.t[-1]:.3f} s (state non-finite or out of bounds); "
            "its metrics are NaN. A smaller dt or gentler gains usually help.",
            RuntimeWarning,
            stacklevel=2,
        )
    return run


__all__ = ["Run", "simulate", "METRIC_NAMES", "FACTOR_NAMES"]
