"""The result of `hauv.study.detection_delay` (`DetectionDelay`): a metric's percentiles
over the same Monte Carlo draws at each delay before the allocator learns of a failure."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .._validate import choice
from ..model.control import Law
from ..model.faults import ThrusterFault
from ..model.metrics import metric_names
from ..model.scenario import Scenario
from .confidence import _check_percentiles


@dataclass(eq=False)
class DetectionDelay:
    """One failure (`fault`, its `known_after` left out) swept over detection delays: at each
    of `delays` (s after the failure; None: the allocator never learns) a Monte Carlo of
    `runs` runs on the same seed, so on the same plants and currents (`results`, one
    `hauv.MonteCarloResult` per delay, in the order of `delays`).

    Examples
    --------
    >>> import hauv
    >>> sc = hauv.Scenario(duration=6.0)
    >>> d = hauv.study.detection_delay(sc, at=2.0, delays=(0.0, 1.0, None), runs=8)
    >>> d.percentiles("max_position_error_m", (50,)).shape
    (3, 1)
    >>> d.labels()
    ['0', '1', 'never']
    """

    scenario: Scenario
    controller: Law
    allocation: str
    fault: ThrusterFault
    delays: tuple
    runs: int
    seed: int
    results: tuple

    def labels(self) -> list[str]:
        """Each delay as text: its seconds ("0.25"), or "never"."""
        return ["never" if d is None else f"{d:g}" for d in self.delays]

    def values(self, metric: str = "max_position_error_m") -> np.ndarray:
        """The metric of every run at every delay, (len(delays), runs), NaN where a run did
        not complete.

        Parameters
        ----------
        metric : str, default "max_position_error_m"
            One of the metrics the runs report (hauv.METRIC_NAMES, and with the failure
            hauv.WRENCH_METRIC_NAMES).

        Returns
        -------
        numpy.ndarray
        """
        choice("metric", metric, metric_names(self.results[0].metrics))
        return np.stack([np.where(r.completed, r.metrics[metric], np.nan) for r in self.results])

    def percentiles(self, metric: str = "max_position_error_m", percentiles=(50, 95)) -> np.ndarray:
        """Percentiles of `metric` over the completed runs at each delay.

        Parameters
        ----------
        metric : str, default "max_position_error_m"
            As `values` takes it.
        percentiles : sequence of float, default (50, 95)
            Each in (0, 100).

        Returns
        -------
        numpy.ndarray
            (len(delays), len(percentiles)); NaN at a delay where no run completed.
        """
        ps = _check_percentiles(percentiles)
        v = self.values(metric)
        return np.array([[float(np.percentile(row[np.isfinite(row)], p)) if np.isfinite(row).any() else math.nan
                          for p in ps] for row in v])

    def plot(self, metric: str = "max_position_error_m", percentiles=(50, 95), title: Optional[str] = None, *,
             fig=None):
        """The figure of `metric`'s percentiles against the delay
        (`hauv.plotting.plot_excursion_vs_delay`).

        Parameters
        ----------
        metric : str, default "max_position_error_m"
        percentiles : sequence of float, default (50, 95)
        title : str, optional
        fig : matplotlib Figure or SubFigure, optional
            An empty figure to draw into (default: a new one).

        Returns
        -------
        matplotlib.figure.Figure or SubFigure
        """
        from ..plotting import plot_excursion_vs_delay

        return plot_excursion_vs_delay(self, metric, percentiles, title, fig=fig)
