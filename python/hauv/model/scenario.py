"""Station-keeping scenarios (docs/model.md §9). Every default is the paper simulation's."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Optional, Union

import numpy as np

from .. import _hauv
from .._validate import HauvTypeError, ParameterError, angle_deg, instance, real, vector, keywords_checked
from .current import Current
from .measured_current import MeasuredCurrent
from .faults import ThrusterFault
from .sensors import Estimator, Sensors
from .thrusters import ThrusterLayout
from .vehicle import FACTOR_NAMES, VehicleParams


class FactorValues(dict):
    """A number per uncertain factor (a half-range, or a multiplier), in FACTOR_NAMES order:
    a dict that cannot be changed, so that a Scenario holding one stays what it was checked
    to be (and hashable). Change it by making another: ``scenario.replace(uncertainty={...})``."""

    def _read_only(self, *args, **kwargs):
        raise HauvTypeError("a Scenario's per-factor values cannot be changed in place: make another scenario "
                            "with scenario.replace(uncertainty={...}) or replace(factors={...})")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _read_only

    def __hash__(self) -> int:  # type: ignore[override]
        return hash(tuple(self.items()))

    def __reduce__(self):
        # Pickle and copy rebuild it whole (their default sets items one by one).
        return (FactorValues, (dict(self),))


def _per_factor(name: str, value: Mapping, rest: float) -> FactorValues:
    """`value` (factor name -> number) with all 13 factors in FACTOR_NAMES order, those it
    does not name at `rest`; unknown names and non-numbers refused, naming them."""
    unknown = [k for k in value if k not in FACTOR_NAMES]
    if unknown:
        raise ParameterError(f"{name} names {unknown[0]!r}, which is no uncertain factor; allowed: "
                             f"{', '.join(FACTOR_NAMES)}")
    return FactorValues((k, real(f"{name}[{k!r}]", value[k]) if k in value else rest) for k in FACTOR_NAMES)


@keywords_checked
@dataclass(frozen=True)
class Scenario:
    """What a run is: duration and step (s), start and target as (x m, y m, heading deg),
    the current (a Gauss-Markov `hauv.Current`, or a measured `hauv.MeasuredCurrent`
    that lasts the run), the model uncertainty u (plant parameters scaled by factors uniform on
    [1 - u, 1 + u]: one u for all 13 uncertain parameters, or a mapping from factor name to
    its own half-range, e.g. ``{"x_uu": 0.5, "m": 0.05}``, the factors it leaves out exact),
    the nominal vehicle, the thrusters and their failures (a tuple of
    hauv.ThrusterFault). The vehicle starts at rest. `factors` (a mapping from factor name to
    multiplier, the rest 1) fixes the true plant for every run instead of drawing it, as
    `hauv.study.worst_case` returns the worst plant it found. `sensors` (a `hauv.Sensors`)
    is what the vehicle measures and `estimator` (a `hauv.Estimator` or None) what turns
    that into the state its law uses; the default, perfect sensors and no estimator, is the
    paper's loop (docs/guides/sensors.md).

    Examples
    --------
    >>> import hauv
    >>> sc = hauv.Scenario(duration=10.0, target=(1.0, 0.0, 45.0))
    >>> sc.steps
    1000
    >>> sc.replace(dt=0.02).steps
    500
    >>> hauv.Scenario(uncertainty={"x_uu": 0.5, "m": 0.05}).uncertainty_ranges[:2]
    (0.05, 0.0)
    """

    duration: float = 60.0
    dt: float = 0.01
    start: tuple = (0.0, 0.0, 0.0)
    target: tuple = (0.0, 0.0, 90.0)
    current: Current = field(default_factory=Current.gauss_markov)
    uncertainty: Union[float, Mapping] = 0.35
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    thrusters: ThrusterLayout = field(default_factory=ThrusterLayout)
    faults: tuple = ()
    factors: Optional[Mapping] = None
    sensors: Sensors = field(default_factory=Sensors.perfect)
    estimator: Optional[Estimator] = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "start", tuple(vector("start", self.start, 3).tolist()))
        object.__setattr__(self, "target", tuple(vector("target", self.target, 3).tolist()))
        angle_deg("start heading", self.start[2])
        angle_deg("target heading", self.target[2])
        instance("current", self.current, (Current, MeasuredCurrent), "a hauv.Current or a hauv.MeasuredCurrent")
        for name, kind in (("vehicle", VehicleParams), ("thrusters", ThrusterLayout)):
            instance(name, getattr(self, name), kind, f"a hauv.{kind.__name__}")
        if isinstance(self.faults, (str, bytes, ThrusterFault, dict)) or not hasattr(self.faults, "__iter__"):
            raise HauvTypeError(f"faults must be a sequence of hauv.ThrusterFault, got {type(self.faults).__name__}")
        try:
            faults = tuple(self.faults)
        except TypeError as exc:  # e.g. a 0-d array
            raise HauvTypeError(f"faults must be a sequence of hauv.ThrusterFault, got {self.faults!r}") from exc
        for i, f in enumerate(faults):
            if not isinstance(f, ThrusterFault):
                raise HauvTypeError(f"faults[{i}] must be a hauv.ThrusterFault, got {type(f).__name__}")
        object.__setattr__(self, "faults", faults)
        for name in ("duration", "dt"):
            object.__setattr__(self, name, real(name, getattr(self, name)))
        if isinstance(self.uncertainty, Mapping):
            object.__setattr__(self, "uncertainty", _per_factor("uncertainty", self.uncertainty, 0.0))
        elif isinstance(self.uncertainty, (tuple, list, np.ndarray)):
            raise HauvTypeError(f"uncertainty must be a number (one half-range for all 13 factors) or a mapping "
                                f"from factor name to half-range, e.g. {{'x_uu': 0.5, 'm': 0.05}}; got a "
                                f"{type(self.uncertainty).__name__}, whose order would be a guess")
        else:
            object.__setattr__(self, "uncertainty", real("uncertainty", self.uncertainty))
        instance("sensors", self.sensors, Sensors, "a hauv.Sensors (hauv.Sensors.perfect() for the truth)")
        if self.estimator is not None:
            instance("estimator", self.estimator, Estimator, "a hauv.Estimator (hauv.Estimator.passive() or "
                     ".ekf()) or None")
        elif not self.sensors.measures_the_state:
            raise ParameterError("estimator = None is invalid with these sensors: without an estimator the law reads "
                                 "the measurements themselves, so position, heading, velocity and yaw rate must all be "
                                 "measured; give an estimator (hauv.Estimator.passive() or .ekf())")
        # (A rate beyond the control rate is refused by the core's check below, naming its channel.)
        if self.factors is not None:
            instance("factors", self.factors, Mapping, "a mapping from factor name to multiplier "
                     "(e.g. {'x_uu': 1.3}), or None to draw them per run")
            object.__setattr__(self, "factors", _per_factor("factors", self.factors, 1.0))
        if 0.0 < self.duration < self.dt:
            # Named for both: which one was mistyped only the caller knows (1e-300 s is not a run).
            raise ParameterError(f"duration = {self.duration!r} s is shorter than dt = {self.dt!r} s: a run needs at "
                                 "least one step (duration >= dt)")
        n = len(self.thrusters)
        for i, f in enumerate(self.faults):
            if f.thruster >= n:
                raise ParameterError(f"faults[{i}].thruster = {f.thruster} is invalid: this layout has {n} thrusters, "
                                     f"numbered 0 to {n - 1}")
        _hauv.check_scenario(self._spec())

    def __hash__(self) -> int:
        # As the dataclass would; the per-factor values hash as FactorValues do.
        return hash(tuple(getattr(self, f) for f in self.__dataclass_fields__))

    @property
    def estimates(self) -> bool:
        """Whether the law sees something other than the truth (sensors other than perfect,
        or an estimator): its runs then report estimation metrics."""
        return not self.sensors.is_perfect or self.estimator is not None

    @property
    def uncertainty_ranges(self) -> tuple:
        """Each uncertain factor's half-range u_j, in FACTOR_NAMES order."""
        u = self.uncertainty
        return tuple(u.values()) if isinstance(u, dict) else (u,) * len(FACTOR_NAMES)

    @classmethod
    def paper_simulation(cls) -> "Scenario":
        """Figs. 5-8: hold (0, 0), heading 0 -> 90 deg, 0.5 m/s at 60 deg, +-35 %."""
        return cls()

    @classmethod
    def paper_experiment(cls) -> "Scenario":
        """Fig. 10: heading 0 -> 120 deg for 90 s, 1 knot (0.514 m/s) at 90 deg, +-35 %.
        The paper's SMC ran here without current feed-forward (the current was not measured)."""
        return cls(duration=90.0, target=(0.0, 0.0, 120.0), current=Current.gauss_markov(0.514, 90.0))

    def describe(self) -> str:
        """The scenario in one line, in the units it was given in (headings in degrees), so
        that a heading typed in radians shows: what the command line echoes before a run."""
        c = self.current
        if isinstance(c, MeasuredCurrent):
            vx, vy = c.mean_velocity(over=self.duration)
            current = (f"current measured ({c.times.size} samples over {c.duration:g} s; over the run, mean "
                       f"{math.hypot(vx, vy):.3g} m/s toward {math.degrees(math.atan2(vy, vx)):.3g} deg)")
        else:
            varies = "constant" if c.is_constant else "Gauss-Markov"
            current = f"current {c.speed:g} m/s toward {c.direction_deg:g} deg ({varies})"

        def pose(p) -> str:
            return f"({p[0]:g} m, {p[1]:g} m, {p[2]:g} deg)"

        faults = ", ".join(f"thruster {f.thruster} at {f.at:g} s" for f in self.faults) or "no failures"
        sensing = ""
        if self.estimates:
            kit = "perfect sensors" if self.sensors.is_perfect else "sensors " + ", ".join(
                f"{n} {'every step' if c.rate_hz is None else f'{c.rate_hz:g} Hz'}" for n in
                ("position", "heading", "velocity", "yaw_rate", "current") for c in [getattr(self.sensors, n)] if c)
            estimator = "no estimator" if self.estimator is None else f"{self.estimator.kind} estimator"
            sensing = f", {kit}, {estimator}"
        return (f"{self.duration:g} s at dt = {self.dt:g} s, start {pose(self.start)}, target {pose(self.target)}, "
                f"{current}, {self.uncertainty_text()}, "
                f"vehicle m = {self.vehicle.m:g} kg, {len(self.thrusters)} thrusters, {faults}{sensing}")

    def uncertainty_text(self) -> str:
        """The model uncertainty in words: '+-35 %', each factor's own range, or the fixed factors."""
        if self.factors is not None:
            changed = ", ".join(f"{k} x{v:g}" for k, v in self.factors.items() if v != 1.0)
            return f"plant factors fixed ({changed or 'all 1'})"
        if not isinstance(self.uncertainty, dict):
            return f"uncertainty ±{100 * self.uncertainty:g} %"
        given = [f"{k} ±{100 * v:g} %" for k, v in self.uncertainty.items() if v]
        return "uncertainty " + (", ".join(given) + ", the rest exact" if given else "none")

    @property
    def steps(self) -> int:
        """duration / dt rounded to the nearest integer (halves away from zero), at least 1:
        the core's rule."""
        return _hauv.steps(self.duration, self.dt)

    def replace(self, **changes) -> "Scenario":
        """A copy with some fields changed (and validated again)."""
        import dataclasses

        return dataclasses.replace(self, **changes)

    def _spec(self) -> dict:
        deg = math.radians
        return {
            "duration": self.duration,
            "dt": self.dt,
            "start": [self.start[0], self.start[1], deg(self.start[2])],
            "target": [self.target[0], self.target[1], deg(self.target[2])],
            "current": self.current._spec(),
            "uncertainty": list(self.uncertainty_ranges),
            "factors": None if self.factors is None else list(self.factors.values()),
            "vehicle": self.vehicle.to_list(),
            "thrusters": self.thrusters._spec(),
            "faults": [f._spec() for f in self.faults],
            "current_series": self.current._series() if isinstance(self.current, MeasuredCurrent) else None,
            "curves": self.thrusters._curves_spec(),
            "sensors": None if self.sensors.is_perfect else self.sensors._spec(),
            "estimator": None if self.estimator is None else self.estimator._spec(),
        }
