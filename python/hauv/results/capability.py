"""The result of a capability study: `Capability`, its DNV-ST-0111 numbers, table and figure;
`HoldingPower`, what holding station in one current costs."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

import numpy as np

from .._optional import require
from .._validate import HauvError, choice, real
from ..errors import ConfigError
from ..io import Stored, controller_table, read_result, scenario_table, write_result
from ..model.control import Law
from ..model.current import Current
from ..model.measured_current import MeasuredCurrent
from ..model.scenario import Scenario
from ..model.thrusters import ThrusterLayout
from ..model.vehicle import VehicleParams
from ._files import documented, read_settings, settings

KIND = "hauv.Capability"

# DNV-ST-0111's capability numbers: A and C look within this of the bow.
BOW_SECTOR_DEG = 30.0
#: Hours in the energy per hour: a mean power of P W for this long draws P Wh.
_HOURS = 1.0


def _per_hour(power_w):
    """The energy, Wh, that a mean power of `power_w` W draws in one hour."""
    return power_w * _HOURS


@dataclass(frozen=True)
class HoldingPower:
    """What holding station in a steady current costs (`hauv.holding_power`): the holding
    force, how the thrusters share it in steady state, and the electrical power they draw.
    Per-thruster values are NaN for a thruster without a `hauv.ThrusterCurve` (its thrust
    is still given).

    Attributes
    ----------
    speed, direction_deg : float
        The current's speed (m/s) and the direction it flows toward (deg, from the bow to
        starboard).
    force : ndarray, shape (3,)
        The holding force [X N, Y N, N N m].
    thrust : ndarray, shape (N,)
        Each thruster's steady thrust, N along its direction.
    command : ndarray, shape (N,)
        Each thruster's ESC command, in [-1, 1].
    current_a, thruster_power_w : ndarray, shape (N,)
        Each thruster's current draw (A) and electrical power (W).
    power_w : float
        The power of the thrusters with curves together, W (NaN where none has one).
    allocation, margin, failed
        As asked of `hauv.holding_power`.

    Examples
    --------
    >>> import hauv
    >>> rov = hauv.ThrusterLayout.bluerov2_heavy(curve=hauv.ThrusterCurve.t200(16.0))
    >>> hold = hauv.holding_power(hauv.VehicleParams.bluerov2_heavy(), rov, 0.3, 90.0)
    >>> hold.thrust.shape, bool(hold.power_w > 0)
    ((4,), True)
    """

    speed: float
    direction_deg: float
    force: np.ndarray
    thrust: np.ndarray
    command: np.ndarray
    current_a: np.ndarray
    thruster_power_w: np.ndarray
    power_w: float
    allocation: str = "exact"
    margin: float = 0.0
    failed: Optional[int] = None

    @property
    def energy_wh_per_hour(self) -> float:
        """The energy holding station for one hour draws, Wh: `power_w` x 1 h."""
        return _per_hour(self.power_w)


@dataclass(frozen=True)
class Capability:
    """A capability envelope: `speed` (K,) the strongest current held intact, per direction
    (`directions_deg`, relative to the bow, toward starboard); `speed_failed` (N, K) the same
    with thruster i dead (a row of NaN where that failure was not computed); `worst_failure`
    (K,) the least over the computed failures. Speeds in m/s; a value equal to `max_speed`
    means "at least this". With method "simulate", `controller` and `current` are the law and
    the current statistics it ran (and `options` its other settings).

    Where the thrusters have curves (`hauv.ThrusterCurve`), `power_w` (K,) is the electrical
    power it costs to hold each direction's envelope speed, W, and `power_failed_w` (N, K)
    the same with thruster i dead; `energy_wh_per_hour` (K,) is `power_w` x 1 h, Wh.
    Static: the thrusters' steady thrusts through their curves (`hauv.holding_power`);
    simulate: the median over the completed runs at the held speed of each run's
    energy_wh x 3600 / duration. NaN without curves, where no current is held (speed 0) or
    where the failure was not computed.

    Examples
    --------
    >>> import hauv
    >>> cap = hauv.capability(directions_deg=range(0, 360, 30))
    >>> sorted(cap.numbers)
    ['A', 'B', 'C', 'D']
    """

    directions_deg: np.ndarray
    speed: np.ndarray
    speed_failed: np.ndarray
    method: str
    allocation: str
    margin: float
    max_speed: float
    tolerance: float
    vehicle: VehicleParams
    thrusters: ThrusterLayout
    options: dict = field(default_factory=dict)
    weights: Optional[np.ndarray] = None
    controller: Optional[Law] = None
    current: Optional[Union[Current, MeasuredCurrent]] = None
    power_w: np.ndarray = field(default_factory=lambda: np.empty(0))
    power_failed_w: np.ndarray = field(default_factory=lambda: np.empty(0))

    def __post_init__(self):
        # Not given (empty): not computed, as in a file written before the power was: NaN.
        if np.size(self.power_w) == 0:
            object.__setattr__(self, "power_w", np.full(np.shape(self.speed), np.nan))
        if np.size(self.power_failed_w) == 0:
            object.__setattr__(self, "power_failed_w", np.full(np.shape(self.speed_failed), np.nan))

    @property
    def energy_wh_per_hour(self) -> np.ndarray:
        """The energy holding each direction's envelope speed for one hour draws, Wh:
        `power_w` x 1 h (NaN where `power_w` is)."""
        return _per_hour(self.power_w)

    @property
    def worst_failure(self) -> np.ndarray:
        rows = self.speed_failed[~np.all(np.isnan(self.speed_failed), axis=1)]
        return rows.min(axis=0) if len(rows) else np.full(self.speed.shape, np.nan)

    @property
    def numbers(self) -> dict:
        """DNV-ST-0111's capability numbers with current in place of wind, m/s: A the least
        within +-30 deg of the bow intact, B the least over all directions intact, C and D
        the same with the worst single failure. NaN where no direction (or no failure)
        was computed for it."""
        rel = (self.directions_deg + 180.0) % 360.0 - 180.0
        bow = np.abs(rel) <= BOW_SECTOR_DEG + 1e-9

        def least(v: np.ndarray, where: np.ndarray) -> float:
            v = v[where]
            return float(np.min(v)) if v.size and not np.all(np.isnan(v)) else math.nan

        worst = self.worst_failure
        everywhere = np.ones_like(bow)
        return {"A": least(self.speed, bow), "B": least(self.speed, everywhere),
                "C": least(worst, bow), "D": least(worst, everywhere)}

    def format_numbers(self) -> str:
        """One line: capability-L(A, B, C, D) = (..) m/s."""
        n = self.numbers
        # ">=" marks a number at max_speed: every speed probed held, so the limit is higher.
        shown = [(">=" if n[k] >= self.max_speed else "") + f"{n[k]:.3f}" for k in "ABCD"]
        computed = int(np.sum(~np.all(np.isnan(self.speed_failed), axis=1)))
        failures = "" if computed in (0, len(self.speed_failed)) else f", C and D over {computed} failure(s) only"
        return (f"capability-L(A, B, C, D) = ({', '.join(shown)}) m/s  "
                f"[{self.method}, {self.allocation}, margin {self.margin:g}{failures}]")

    def to_pandas(self):
        """One row per direction: intact, each thruster failed, worst failure (m/s); where
        the thrusters have curves, also the holding power intact (W), its energy per hour
        (Wh) and the holding power with each thruster failed (W)."""
        pd = require("pandas", "to_pandas")

        return pd.DataFrame(self._columns(), index=pd.Index(self.directions_deg, name="direction_deg"))

    def to_dict(self) -> dict:
        """Plain numbers for JSON (NaN as None is the caller's business: see reproduce.json_safe)."""
        return {
            "method": self.method, "allocation": self.allocation, "margin": self.margin,
            "max_speed_mps": self.max_speed, "tolerance_mps": self.tolerance, "options": self.options,
            "numbers_mps": self.numbers, "directions_deg": self.directions_deg.tolist(),
            "speed_mps": self.speed.tolist(), "speed_failed_mps": self.speed_failed.tolist(),
            "worst_failure_mps": self.worst_failure.tolist(),
            **({"power_w": self.power_w.tolist(), "energy_wh_per_hour": self.energy_wh_per_hour.tolist(),
                "power_failed_w": self.power_failed_w.tolist()} if self.thrusters.has_curves else {}),
        }

    @documented("Capability")
    def save(self, path) -> Path:
        """Write the envelope to a result file: one row per direction (`to_pandas`'s
        columns) and what made it (vehicle, thrusters, method, allocation, margin, limits,
        and for method "simulate" the law, the current and the run settings), in Parquet (the
        `tables` extra). `hauv.load` reads it back to an equal envelope.

        {save}
        """
        o = self.options
        scenario = Scenario(vehicle=self.vehicle, thrusters=self.thrusters)
        if self.method == "simulate":
            scenario = scenario.replace(duration=o["duration_s"], dt=o["dt_s"], uncertainty=o["uncertainty"],
                                        current=self.current)
        made_by = {"config": scenario_table(scenario),
                   "settings": settings(self.allocation, o.get("seed", 0), self.weights, None, method=self.method,
                                        margin=self.margin, max_speed=self.max_speed, tolerance=self.tolerance,
                                        options=o)}
        if self.controller is not None:
            made_by["controller"] = controller_table(self.controller)
        cols = {"direction_deg": self.directions_deg, **self._columns()}
        return write_result(path, KIND, cols, made_by)

    def _columns(self) -> dict:
        """The envelope's table as arrays: intact, each thruster failed (NaN where not
        computed), worst failure, m/s, one entry per direction; with curves, the holding
        power intact (W), its energy per hour (Wh) and with each thruster failed (W)."""
        cols = {"speed_mps": self.speed}
        cols.update({f"speed_failed_{i}_mps": row for i, row in enumerate(self.speed_failed)})
        cols["worst_failure_mps"] = self.worst_failure
        if self.thrusters.has_curves:
            cols["power_w"] = self.power_w
            cols["energy_wh_per_hour"] = self.energy_wh_per_hour
            cols.update({f"power_failed_{i}_w": row for i, row in enumerate(self.power_failed_w)})
        return cols

    @classmethod
    @documented("Capability")
    def load(cls, path) -> "Capability":
        """An envelope from the file `Capability.save` wrote (see `hauv.load`).

        {load}
        """
        return cls._from(read_result(path, (KIND,)))

    @classmethod
    def _from(cls, stored: Stored) -> "Capability":
        scenario = stored.scenario()
        given = read_settings(stored, len(scenario.thrusters))
        s = stored.settings()
        try:
            method = choice("method", s.get("method"), ("static", "simulate"))
            numbers = {k: real(k, s.get(k)) for k in ("margin", "max_speed", "tolerance")}
        except HauvError as exc:
            raise ConfigError(f"{stored.source}: its settings: {exc}") from exc
        options = stored.value("options", dict, "a table", where=s)
        n = stored.rows
        simulated = method == "simulate"
        k = len(scenario.thrusters)
        # A file without the power columns (no curves, or written before they were) reads as NaN.
        powered = "power_w" in stored.names
        return cls(directions_deg=stored.column("direction_deg", n), speed=stored.column("speed_mps", n),
                   speed_failed=np.array([stored.column(f"speed_failed_{i}_mps", n) for i in range(k)]).reshape(-1, n),
                   power_w=stored.column("power_w", n) if powered else np.empty(0),
                   power_failed_w=np.array([stored.column(f"power_failed_{i}_w", n)
                                            for i in range(k)]).reshape(-1, n) if powered else np.empty(0),
                   method=method, allocation=given["allocation"], vehicle=scenario.vehicle,
                   thrusters=scenario.thrusters, options=options, weights=given["weights"],
                   controller=stored.controller() if simulated else None,
                   current=scenario.current if simulated else None, **numbers)

    def plot(self, *, ax=None, fig=None, **kwargs):
        """Polar plot: intact, each failure and the worst-failure envelope.

        Parameters
        ----------
        ax : matplotlib polar Axes, optional
            The axes to draw into.
        fig : matplotlib Figure or SubFigure, optional
            An empty figure to draw into (default: a new one).
        **kwargs
            As hauv.plotting.plot_capability (failures, title, marks).

        Returns
        -------
        matplotlib.figure.Figure or SubFigure
        """
        from ..plotting import plot_capability

        return plot_capability({self.allocation: self}, ax=ax, fig=fig, **kwargs)
