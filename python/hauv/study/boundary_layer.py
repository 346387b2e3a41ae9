"""What noise costs a sliding-mode law, and what its boundary layer buys back
(docs/guides/sensors.md): `boundary_layer` runs the law at each layer thickness phi, with
the scenario's sensors and with perfect ones, under the same draws."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .._validate import HauvTypeError, ParameterError, count, instance, real
from ..engines.montecarlo import monte_carlo
from ..model.control import SlidingMode
from ..model.scenario import Scenario
from ..model.sensors import Sensors


@dataclass(frozen=True)
class BoundaryLayer:
    """The median chattering (total variation of the commanded force, N) and median RMS
    position error (m) at each boundary layer thickness `phi` (one value for all three
    axes), with the scenario's sensors (`noisy_*`) and with perfect ones (`perfect_*`), over
    `runs` runs seeded `seed`.

    Examples
    --------
    >>> import hauv
    >>> sc = hauv.Scenario(duration=5.0, sensors=hauv.Sensors(), estimator=hauv.Estimator.ekf())
    >>> bl = hauv.study.boundary_layer(sc, phi=(0.02, 0.5), runs=4)
    >>> bool(bl.noisy_chattering[0] > bl.noisy_chattering[1])
    True
    """

    phi: np.ndarray
    noisy_chattering: np.ndarray
    noisy_rms_error_m: np.ndarray
    perfect_chattering: np.ndarray
    perfect_rms_error_m: np.ndarray
    runs: int
    seed: int
    scenario: Scenario

    def plot(self, *, ax=None, fig=None):
        """Chattering against RMS position error, one point per phi (labelled), a line for
        the scenario's sensors and one for perfect sensors.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw into (default: a new figure's).
        fig : matplotlib Figure or SubFigure, optional
            An empty figure to draw into instead.

        Returns
        -------
        matplotlib.axes.Axes
        """
        from ..plotting.studies import plot_boundary_layer

        return plot_boundary_layer(self, ax=ax, fig=fig)


def boundary_layer(scenario: Scenario, phi=(0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0), runs: int = 30, seed: int = 0,
                   law: Optional[SlidingMode] = None, threads: Optional[int] = None) -> BoundaryLayer:
    """Run the sliding-mode law at each boundary layer thickness, with the scenario's
    sensors and estimator and with perfect sensors, on the same draws.

    Parameters
    ----------
    scenario : hauv.Scenario
        Its sensors and estimator are the noisy case (give some: `hauv.Sensors()`).
    phi : sequence of float
        Thicknesses, each > 0, used on all three axes.
    runs, seed : int
        Monte Carlo runs per point and their seed (the same draws at every point).
    law : hauv.SlidingMode, optional
        The law whose phi is varied (default: the paper's).
    threads : int, optional
        As `hauv.monte_carlo`'s.

    Returns
    -------
    BoundaryLayer
    """
    instance("scenario", scenario, Scenario, "a hauv.Scenario")
    if not scenario.estimates:
        raise ParameterError("scenario has perfect sensors and no estimator: give it sensors (e.g. "
                             "scenario.replace(sensors=hauv.Sensors(), estimator=hauv.Estimator.ekf())) to compare "
                             "against perfect ones")
    law = SlidingMode() if law is None else instance("law", law, SlidingMode, "a hauv.SlidingMode")
    if isinstance(phi, (str, bytes, set, frozenset, dict)) or not hasattr(phi, "__iter__"):
        raise HauvTypeError(f"phi must be a sequence of thicknesses, got {type(phi).__name__}")
    phis = np.array([real(f"phi[{i}]", p) for i, p in enumerate(phi)], dtype=float)
    if phis.size == 0 or not np.all(np.isfinite(phis) & (phis > 0)):
        raise ParameterError(f"phi = {phi!r} is invalid: give one or more thicknesses, each finite and > 0")
    runs = count("runs", runs, 1)
    # Perfect sensors, told the current as the scenario's law is (or not): one change at a time.
    perfect = scenario.replace(sensors=dataclasses.replace(Sensors.perfect(), current_known=scenario.sensors.current_known),
                               estimator=None)
    out = {}
    for name, sc in (("noisy", scenario), ("perfect", perfect)):
        results = [monte_carlo(sc, runs=runs, controller=dataclasses.replace(law, phi=(p, p, p)), seed=seed,
                               threads=threads, progress=False) for p in phis]
        out[f"{name}_chattering"] = np.array([np.nanmedian(r.metrics["chattering"]) for r in results])
        out[f"{name}_rms_error_m"] = np.array([np.nanmedian(r.metrics["rms_position_error_m"]) for r in results])
    return BoundaryLayer(phi=phis, runs=runs, seed=seed, scenario=scenario, **out)
