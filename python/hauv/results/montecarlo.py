"""The results of Monte Carlo studies: `MonteCarloResult` (one controller) and `Comparison`
(several, on the same draws)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .._optional import require
from ..model.control import Controller
from ..model.faults import RandomFault
from ..model.metrics import METRIC_NAMES, headline, metric_label, summary_html
from ..model.scenario import Scenario
from ..model.vehicle import FACTOR_NAMES

PERCENTILES = (5, 50, 95)

# What both .plot methods take and give (in their docstrings where they say {parameters}).
_PLOT_PARAMETERS = """

        Parameters
        ----------
        fig : matplotlib Figure or SubFigure, optional
            An empty figure to draw into (default: a new one).
        **kwargs
            As hauv.plotting.plot_montecarlo (title).

        Returns
        -------
        matplotlib.figure.Figure or SubFigure"""


def _plot_doc(f):
    if f.__doc__:  # None under python -OO
        f.__doc__ = f.__doc__.replace("\n        {parameters}", _PLOT_PARAMETERS)
    return f


@dataclass
class MonteCarloResult:
    """Per-run metrics (dict of (runs,) arrays, plus "diverged"), the run seeds (uint64), the
    plant's uncertainty factors (runs, 13) in FACTOR_NAMES order, kept states
    (runs, samples, 6) when `keep_every` was given, and with a `random_fault` each run's
    failed thruster (`fault_thruster`, -1 without) and failure time (`fault_at`, NaN without)."""

    metrics: dict
    run_seeds: np.ndarray
    factors: np.ndarray
    scenario: Scenario
    controller: Controller
    allocation: str
    seed: int
    states: Optional[np.ndarray] = None
    keep_every: Optional[int] = None
    fault_thruster: Optional[np.ndarray] = None
    fault_at: Optional[np.ndarray] = None
    random_fault: Optional[RandomFault] = None
    elapsed_s: float = math.nan
    extra: dict = field(default_factory=dict)

    @property
    def runs(self) -> int:
        return len(self.run_seeds)

    def _title(self) -> str:
        diverged = int(np.sum(self.metrics["diverged"]))
        return (f"{type(self.controller).__name__}, allocation {self.allocation!r}, seed {self.seed}: "
                f"{self.runs} runs of {self.scenario.steps} steps, {diverged} diverged"
                + (f", random failure at {self.random_fault.at[0]:g}-{self.random_fault.at[1]:g} s"
                   if self.random_fault is not None else ""))

    def __repr__(self) -> str:
        s = self.summary()

        def p50_p95(name: str) -> str:
            return f"p50 {s[name]['p50']:.4g} / p95 {s[name]['p95']:.4g}"

        return f"MonteCarloResult({self._title()}; {headline(p50_p95)})"

    def _repr_html_(self) -> str:
        s = self.summary()
        header = ("metric", *(f"p{p}" for p in PERCENTILES), "max", "unit")
        rows = [(label, *(f"{s[n][f'p{p}']:.4g}" for p in PERCENTILES), f"{s[n]['max']:.4g}", unit)
                for n in METRIC_NAMES for label, unit in [metric_label(n)]]
        return summary_html(f"hauv.MonteCarloResult: {self._title()}", header, rows)

    @property
    def failure_rate(self) -> float:
        return float(np.mean(self.metrics["diverged"])) if self.runs else math.nan

    def summary(self) -> dict:
        """Percentiles (5, 50, 95) and max of each metric over the runs that did not diverge,
        and the failure (divergence) rate."""
        ok = ~self.metrics["diverged"]
        out: dict = {"runs": self.runs, "failure_rate": self.failure_rate}
        for name in METRIC_NAMES:
            v = self.metrics[name][ok]
            row = {f"p{p}": (float(np.percentile(v, p)) if v.size else math.nan) for p in PERCENTILES}
            row["max"] = float(v.max()) if v.size else math.nan
            out[name] = row
        return out

    def to_pandas(self):
        """One row per run: its seed, metrics, divergence flag and uncertainty factors."""
        pd = require("pandas", "to_pandas")

        cols = {"run_seed": self.run_seeds}
        cols.update({name: self.metrics[name] for name in (*METRIC_NAMES, "diverged")})
        cols.update({f"factor_{n}": self.factors[:, i] for i, n in enumerate(FACTOR_NAMES)})
        if self.random_fault is not None:
            cols["fault_thruster"] = self.fault_thruster
            cols["fault_at_s"] = self.fault_at
        return pd.DataFrame(cols, index=pd.RangeIndex(self.runs, name="run"))

    @_plot_doc
    def plot(self, *, fig=None, **kwargs):
        """Histograms and ECDFs of position and heading error (see also
        hauv.plotting.plot_watch_circle and plot_error_vs_factors).
        {parameters}
        """
        from ..plotting import plot_montecarlo

        return plot_montecarlo({type(self.controller).__name__: self}, fig=fig, **kwargs)


class Comparison(dict):
    """Controller name -> MonteCarloResult, every controller on the same draws run by run."""

    def summary(self) -> dict:
        return {name: res.summary() for name, res in self.items()}

    def to_pandas(self):
        """Long format: one row per (controller, run)."""
        pd = require("pandas", "to_pandas")

        return pd.concat({name: res.to_pandas() for name, res in self.items()}, names=["controller"])

    @_plot_doc
    def plot(self, *, fig=None, **kwargs):
        """Every controller's error distributions overlaid (hauv.plotting.plot_montecarlo).
        {parameters}
        """
        from ..plotting import plot_montecarlo

        return plot_montecarlo(dict(self), fig=fig, **kwargs)
