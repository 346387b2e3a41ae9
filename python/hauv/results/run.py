"""The result of one run: `Run`, its arrays, metrics, table and figure."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from .._optional import require
from .._validate import HauvError, vector
from ..errors import ConfigError
from ..io import Stored, controller_table, read_result, scenario_table, write_result
from ..model.control import Law
from ..model.metrics import METRIC_NAMES, headline, metric_label, metric_names, optional_names, summary_html
from ..model.faults import known_steps
from ..model.scenario import Scenario
from ..model.vehicle import FACTOR_NAMES
from ._files import documented, metrics_of, read_settings, settings

KIND = "hauv.Run"
_STATE_COLUMNS = ("x_m", "y_m", "psi_rad", "u_mps", "v_mps", "r_radps")


@dataclass
class Run:
    """A simulated run. Arrays: t (n+1,), state (n+1, 6) [x, y, psi, u, v, r] in m, rad,
    m/s, rad/s; per step: tau (n, 3) commanded [X, Y, N], thrust (n, N) the allocator's
    command to each of the N thrusters, thrust_actual (n, N) each thruster's force at the
    start of the step (after its lag and failures), current (n, 2) earth-frame (vx, vy).
    factors (13,) the plant's uncertainty multipliers (FACTOR_NAMES order). A diverged run
    stops where it left its bounds. weights and priority: the allocation's, if given.
    metrics: hauv.METRIC_NAMES, and where the thrusters have curves the energy metrics
    (hauv.ENERGY_METRIC_NAMES, then each thruster's, "thruster_0_energy_wh" and so on), and
    where the scenario has failures the wrench the thrusters did not give
    (hauv.WRENCH_METRIC_NAMES). Where the scenario has sensors or an estimator
    (`Scenario.estimates`), per step: estimate (n, 6) the state the law was given,
    measurement (n, 8) what the sensors gave ([x, y, psi, u, v, r, V_x, V_y], NaN where a
    channel gave nothing that step) and nees (n,) the EKF's normalised estimation error
    squared over the 6 states (NaN for other estimators); the metrics then add
    hauv.ESTIMATION_METRIC_NAMES. fault_known_at (one per scenario fault, in its order): the
    time in s from which the allocator knew of the failure, NaN where it never did (None
    for a scenario with no faults).

    Examples
    --------
    >>> import hauv
    >>> run = hauv.simulate(hauv.Scenario(duration=1.0), seed=0)
    >>> sorted(run.metrics) == sorted(hauv.METRIC_NAMES)
    True
    >>> run.to_pandas().index.name
    't_s'
    """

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
    controller: Law
    allocation: str
    seed: int
    weights: Optional[np.ndarray] = None
    priority: Optional[np.ndarray] = None
    extra: dict = field(default_factory=dict)
    estimate: Optional[np.ndarray] = None
    measurement: Optional[np.ndarray] = None
    nees: Optional[np.ndarray] = None
    fault_known_at: Optional[np.ndarray] = None

    def _title(self) -> str:
        sc = self.scenario
        return (f"{type(self.controller).__name__}, allocation {self.allocation!r}, seed {self.seed}: "
                f"{len(self.t) - 1} steps of {sc.dt:g} s, {len(sc.thrusters)} thrusters"
                + (", DIVERGED" if self.diverged else ""))

    def __repr__(self) -> str:
        return f"Run({self._title()}; {headline(lambda n: f'{self.metrics[n]:.4g}')})"

    def _repr_html_(self) -> str:
        rows = [(label, f"{self.metrics[n]:.4g}", unit)
                for n in metric_names(self.metrics) for label, unit in [metric_label(n)]]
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

    def _columns(self) -> dict:
        """The run's table, one row per sample time: the state, then the per-step columns
        (forces, current), NaN at the last sample."""
        n = len(self.t)
        cols = {"t_s": self.t}
        cols.update(zip(_STATE_COLUMNS, self.state.T))

        def padded(a: np.ndarray) -> np.ndarray:
            out = np.full((n, a.shape[1]), np.nan)
            out[: len(a)] = a
            return out

        for prefix, arr, names in self._step_columns():
            cols.update((f"{prefix}_{name}", col) for name, col in zip(names, padded(arr).T))
        return cols

    def _step_columns(self):
        # Thruster columns by index from 0, as ThrusterFault and the layout number them.
        thrusters = tuple(f"{i}_n" for i in range(len(self.scenario.thrusters)))
        steps = (("tau", self.tau, ("x_n", "y_n", "n_nm")), ("thrust", self.thrust, thrusters),
                 ("thrust_actual", self.thrust_actual, thrusters), ("current", self.current, ("x_mps", "y_mps")))
        if not self.scenario.estimates:
            return steps
        nees = None if self.nees is None else np.asarray(self.nees).reshape(-1, 1)
        return steps + (("estimate", self.estimate, _STATE_COLUMNS),
                        ("measurement", self.measurement, _STATE_COLUMNS + ("current_x_mps", "current_y_mps")),
                        ("nees", nees, ("ekf",)))

    def to_pandas(self):
        """One row per sample time; per-step columns (forces, current) are NaN at the last sample.

        Returns
        -------
        pandas.DataFrame
            Indexed by t_s.
        """
        pd = require("pandas", "to_pandas")

        cols = self._columns()
        t = cols.pop("t_s")
        return pd.DataFrame(cols, index=pd.Index(t, name="t_s"))

    @documented("Run")
    def save(self, path) -> Path:
        """Write the run to a result file: its table (`to_pandas`'s columns, plus t_s) and
        what made it (scenario, controller, allocation, seed, weights, priority, the hauv
        version and a hash of them), in Parquet (the `tables` extra). `hauv.load` reads it
        back to an equal Run; re-running what it records gives the same run bit for bit.

        {save}
        """
        made_by = {"config": scenario_table(self.scenario), "controller": controller_table(self.controller),
                   "settings": settings(self.allocation, self.seed, self.weights, self.priority)}
        known = {} if self.fault_known_at is None else {
            "fault_known_at": [None if math.isnan(t) else float(t) for t in self.fault_known_at]}
        return write_result(path, KIND, self._columns(), made_by, metrics=self.metrics, diverged=self.diverged,
                            factors=self.factors, **known)

    @classmethod
    @documented("Run")
    def load(cls, path) -> "Run":
        """A run from the file `Run.save` wrote (see `hauv.load`).

        {load}
        """
        return cls._from(read_result(path, (KIND,)))

    @classmethod
    def _from(cls, stored: Stored) -> "Run":
        scenario, controller = stored.scenario(), stored.controller()
        given = read_settings(stored, len(scenario.thrusters))
        rows = stored.rows
        diverged = stored.value("diverged", bool, "true or false")
        # A run has steps + 1 samples; one that diverged stops early.
        if not (1 <= rows <= scenario.steps + 1) or (rows != scenario.steps + 1 and not diverged):
            raise ConfigError(f"{stored.source}: it holds {rows} samples; a run of its scenario has "
                              f"{scenario.steps + 1}" + ("" if diverged else " (it did not diverge)"))
        t = stored.column("t_s", rows)
        state = np.column_stack([stored.column(c, rows) for c in _STATE_COLUMNS])
        try:
            factors = vector("factors", stored.value("factors", list, "a list of 13 numbers"), len(FACTOR_NAMES))
        except HauvError as exc:
            raise ConfigError(f"{stored.source}: {exc}") from exc
        names = METRIC_NAMES + optional_names(scenario)
        run = cls(t=t, state=state, tau=np.empty((0, 3)), thrust=np.empty((0, 0)), thrust_actual=np.empty((0, 0)),
                  current=np.empty((0, 2)), factors=factors, metrics=metrics_of(stored, names),
                  diverged=diverged, scenario=scenario,
                  controller=controller, allocation=given["allocation"], seed=given["seed"],
                  weights=given["weights"], priority=given["priority"])
        for prefix, _, names in run._step_columns():
            # Per step: every row but the last sample's.
            setattr(run, prefix, np.column_stack([stored.column(f"{prefix}_{n}", rows)[:-1] for n in names]))
        if run.nees is not None:
            run.nees = run.nees[:, 0]
        if scenario.faults and "fault_known_at" in stored.doc:
            known = stored.value("fault_known_at", list, "a list of times (null: never)")
            if len(known) != len(scenario.faults) or not all(
                    t is None or (isinstance(t, (int, float)) and not isinstance(t, bool)) for t in known):
                raise ConfigError(f"{stored.source}: fault_known_at must hold a time or null per fault")
            run.fault_known_at = np.array([math.nan if t is None else float(t) for t in known])
        elif scenario.faults:
            # A file from before it was kept (its faults all known after a delay, or never):
            # the kernel's rule, within the steps the run took.
            delays = [math.nan if f.known_after is None else f.known_after for f in scenario.faults]
            k = known_steps([f.at for f in scenario.faults], delays, scenario.dt)
            run.fault_known_at = np.where(k < rows - 1, k * scenario.dt, math.nan)
        return run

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
