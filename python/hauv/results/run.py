"""The result of one run: `Run`, its arrays, metrics, table and figure."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._optional import require
from ..model.control import Controller
from ..model.metrics import METRIC_NAMES, headline, metric_label, summary_html
from ..model.scenario import Scenario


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

    def plot(self, *, fig=None, ax=None, **kwargs):
        """A figure of the run (current, trajectory, states, forces).

        Parameters
        ----------
        fig : matplotlib Figure or SubFigure, optional
            An empty figure to draw into (default: a new one).
        ax : matplotlib Axes, optional
            Draw only the path in the horizontal plane, into this axes.
        **kwargs
            As hauv.plotting.plot_run (hull, title, panels).

        Returns
        -------
        matplotlib.figure.Figure or SubFigure
        """
        from ..plotting import plot_run

        return plot_run(self, fig=fig, ax=ax, **kwargs)
