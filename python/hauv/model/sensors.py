"""What the vehicle measures and how it turns measurements into the state its law uses
(docs/guides/sensors.md; docs/model.md §13): `Sensor` (one channel), `Sensors` (the kit)
and `Estimator` (Fossen's passive observer or an extended Kalman filter)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .._validate import HauvTypeError, ParameterError, choice, flag, instance, optional_real, real, keywords_checked

_CHANNELS = ("position", "heading", "velocity", "yaw_rate", "current")
# Channels whose numbers users give in degrees (and the core takes in radians).
_IN_DEGREES = ("heading", "yaw_rate")
_UNITS = {"position": "m", "heading": "deg", "velocity": "m/s", "yaw_rate": "deg/s", "current": "m/s"}


def _gaps(value) -> tuple:
    # A sequence only: a set's or a dict's order would be a guess.
    if isinstance(value, (str, bytes, set, frozenset, dict)) or not hasattr(value, "__iter__"):
        raise HauvTypeError(f"gaps must be a sequence of (start, end) pairs in s, got {type(value).__name__}")
    out = []
    for i, g in enumerate(value):
        if isinstance(g, (str, bytes)) or not hasattr(g, "__len__") or len(g) != 2:
            raise HauvTypeError(f"gaps[{i}] must be a (start, end) pair in s, got {g!r}")
        start, end = real(f"gaps[{i}] start", g[0]), real(f"gaps[{i}] end", g[1])
        if not (math.isfinite(start) and math.isfinite(end) and end > start):
            raise ParameterError(f"gaps[{i}] = {g!r} is invalid: a gap is (start, end) in s, both finite, end > start")
        out.append((start, end))
    return tuple(out)


@keywords_checked
@dataclass(frozen=True)
class Sensor:
    """One measurement channel: `rate_hz` samples per second (None: every control step;
    sampled every round(1 / (rate_hz dt)) steps), white noise of standard deviation `sigma`
    per component, a bias of standard deviation `bias_sigma` drawn once per run, each sample
    lost with probability `dropout`, and no samples at all within `gaps` ((start, end) in s).
    Units are the channel's (`Sensors` names them): m, deg, m/s or deg/s.

    Examples
    --------
    >>> import hauv
    >>> usbl = hauv.Sensor(rate_hz=1.0, sigma=0.25, dropout=0.05)
    >>> usbl.is_exact, hauv.Sensor().is_exact
    (False, True)
    """

    rate_hz: Optional[float] = None
    sigma: float = 0.0
    bias_sigma: float = 0.0
    dropout: float = 0.0
    gaps: tuple = ()

    def __post_init__(self) -> None:
        rate = optional_real("rate_hz", self.rate_hz)
        if rate is not None and not (math.isfinite(rate) and rate > 0):
            raise ParameterError(f"rate_hz = {rate!r} is invalid: must be finite and > 0 (samples per second), "
                                 "or None: every control step")
        object.__setattr__(self, "rate_hz", rate)
        for name in ("sigma", "bias_sigma"):
            v = real(name, getattr(self, name))
            if not (math.isfinite(v) and v >= 0):
                raise ParameterError(f"{name} = {v!r} is invalid: must be finite and >= 0")
            object.__setattr__(self, name, v)
        p = real("dropout", self.dropout)
        if not 0.0 <= p <= 1.0:
            raise ParameterError(f"dropout = {p!r} is invalid: must be a probability in [0, 1]")
        object.__setattr__(self, "dropout", p)
        object.__setattr__(self, "gaps", _gaps(self.gaps))

    @property
    def is_exact(self) -> bool:
        """Whether it gives the truth at every step."""
        return self.rate_hz is None and self.sigma == 0 and self.bias_sigma == 0 and self.dropout == 0 and not self.gaps

    def _spec(self, scale: float) -> dict:
        return {"rate_hz": self.rate_hz, "sigma": self.sigma * scale, "bias_sigma": self.bias_sigma * scale,
                "dropout": self.dropout, "gaps": [list(g) for g in self.gaps]}


def _dvl_position() -> Sensor:
    return Sensor(rate_hz=5.0, sigma=0.02, bias_sigma=0.02, dropout=0.02)


def _compass() -> Sensor:
    return Sensor(rate_hz=10.0, sigma=0.5, bias_sigma=1.0)


def _dvl() -> Sensor:
    return Sensor(rate_hz=5.0, sigma=0.005, bias_sigma=0.001, dropout=0.02)


def _gyro() -> Sensor:
    return Sensor(rate_hz=50.0, sigma=0.2, bias_sigma=0.05)


@keywords_checked
@dataclass(frozen=True)
class Sensors:
    """What the vehicle measures, one `hauv.Sensor` per channel (None: not measured):
    `position` (earth-fixed x, y in m: a USBL), `heading` (deg: a compass or INS), `velocity`
    (body u, v in m/s: a DVL's bottom track), `yaw_rate` (deg/s: a gyro) and `current`
    (earth-fixed V_x, V_y in m/s: an ADCP). The law is handed the measured current where
    `current` is measured, the true one where `current_known` (the paper's feed-forward),
    zeros otherwise.

    `hauv.Sensors()` is a BlueROV2-class kit with a DVL, each default sourced in
    docs/guides/sensors.md: the DVL's dead-reckoned position at 5 Hz (0.02 m, bias 0.02 m,
    2 % lost), a compass at 10 Hz (0.5 deg, bias 1 deg), the DVL's velocity at 5 Hz
    (0.005 m/s, bias 0.001 m/s, 2 % lost), a gyro at 50 Hz (0.2 deg/s, bias 0.05 deg/s),
    no current meter and the current known (the paper's simulation assumes it; give
    ``current_known=False`` for a vehicle that does not know it). A USBL instead of the DVL's position is
    ``Sensor(rate_hz=1.0, sigma=0.25, bias_sigma=0.1, dropout=0.05)``. `hauv.Sensors.perfect()`, a
    scenario's default, is the truth at every step with the current known: today's loop,
    bit for bit.

    Examples
    --------
    >>> import hauv
    >>> hauv.Sensors.perfect().is_perfect, hauv.Sensors().is_perfect
    (True, False)
    >>> hauv.Sensors().position.rate_hz
    5.0
    """

    position: Optional[Sensor] = field(default_factory=_dvl_position)
    heading: Optional[Sensor] = field(default_factory=_compass)
    velocity: Optional[Sensor] = field(default_factory=_dvl)
    yaw_rate: Optional[Sensor] = field(default_factory=_gyro)
    current: Optional[Sensor] = None
    current_known: bool = True

    def __post_init__(self) -> None:
        for name in _CHANNELS:
            value = getattr(self, name)
            if value is not None:
                instance(name, value, Sensor, f"a hauv.Sensor (in {_UNITS[name]}) or None (not measured)")
        object.__setattr__(self, "current_known", flag("current_known", self.current_known))

    @classmethod
    def perfect(cls) -> "Sensors":
        """The truth at every step and the true current: the paper's loop."""
        return cls(position=Sensor(), heading=Sensor(), velocity=Sensor(), yaw_rate=Sensor(), current=None,
                   current_known=True)

    @property
    def is_perfect(self) -> bool:
        """Whether the law sees the truth (every state channel exact, the current known)."""
        state = (self.position, self.heading, self.velocity, self.yaw_rate)
        return all(c is not None and c.is_exact for c in state) and self.current is None and self.current_known

    @property
    def measures_the_state(self) -> bool:
        """Whether position, heading, velocity and yaw rate are all measured (a law without
        an estimator reads them)."""
        return all(getattr(self, n) is not None for n in _CHANNELS[:4])

    def _spec(self) -> dict:
        def one(name):
            c = getattr(self, name)
            return None if c is None else c._spec(math.radians(1.0) if name in _IN_DEGREES else 1.0)

        return {"channels": [one(n) for n in _CHANNELS], "current_known": self.current_known}


def _nonnegative(name: str, value, n: int) -> tuple:
    """n finite numbers in [0, 1e100] from a number (the same for each) or a sequence of n."""
    if isinstance(value, (str, bytes)):
        raise HauvTypeError(f"{name} must be a number or a sequence of {n} numbers, got {type(value).__name__}")
    if isinstance(value, np.ndarray):
        value = value.tolist() if value.ndim == 1 else value
    if isinstance(value, (tuple, list)):
        if len(value) != n:
            raise ParameterError(f"{name} must have {n} entries, got {len(value)}")
        values = tuple(real(f"{name}[{i}]", v) for i, v in enumerate(value))
    else:
        values = (real(name, value),) * n
    for v in values:
        if not (math.isfinite(v) and 0 <= v <= 1e100):
            raise ParameterError(f"{name} = {value!r} is invalid: every entry must be finite, >= 0 and <= 1e100")
    return values


@keywords_checked
@dataclass(frozen=True)
class Estimator:
    """How measurements become the state the law uses; make one with `Estimator.passive()`
    or `Estimator.ekf()` (their arguments are documented there; the fields of the other
    kind stay at their defaults). Both estimate pose, body velocity and an earth-fixed bias
    force (the current's drag and the model's error) on the nominal vehicle, driven by the
    thrusters' commanded force and the current the law is handed (docs/model.md §13).

    Examples
    --------
    >>> import hauv
    >>> hauv.Estimator.ekf().kind, hauv.Estimator.passive(bandwidth=0.5).bandwidth
    ('ekf', 0.5)
    """

    kind: str
    bandwidth: float = 0.5
    velocity_gain: float = 2.0
    initial_sigma: tuple = (0.05, 1.0, 0.01, 0.1)
    force_noise: tuple = (5.0, 5.0, 2.0)
    bias_noise: tuple = (1.0, 1.0, 0.5)
    bias_sigma: tuple = (20.0, 20.0, 5.0)

    def __post_init__(self) -> None:
        kind = choice("kind", self.kind, ("passive", "ekf"))
        w, kv = real("bandwidth", self.bandwidth), real("velocity_gain", self.velocity_gain)
        if not (math.isfinite(w) and w > 0):
            raise ParameterError(f"bandwidth = {w!r} is invalid: must be finite and > 0 (rad/s)")
        if not (math.isfinite(kv) and kv >= 0):
            raise ParameterError(f"velocity_gain = {kv!r} is invalid: must be finite and >= 0 (1/s)")
        fields = {"kind": kind, "bandwidth": w, "velocity_gain": kv,
                  "initial_sigma": _nonnegative("initial_sigma", self.initial_sigma, 4)}
        for name in ("force_noise", "bias_noise", "bias_sigma"):
            fields[name] = _nonnegative(name, getattr(self, name), 3)
        for name, value in fields.items():
            object.__setattr__(self, name, value)

    @classmethod
    def passive(cls, bandwidth: float = 0.5, velocity_gain: float = 2.0,
                initial_sigma=(0.05, 1.0, 0.01, 0.1)) -> "Estimator":
        """Fossen and Strand's nonlinear passive observer (1999) without wave filtering.

        Parameters
        ----------
        bandwidth : float
            w in rad/s. Per axis the injection gains are K2 = 3 w on the pose, K3 = 3 m w^2
            on the velocity and K4 = m w^3 on the bias (m the axis' nominal mass or inertia;
            Fossen and Strand name the last two K4 and K3): a triple pole at -w of the
            axis' error without damping and velocity injection, which move the poles (with
            the defaults the bias mode settles in tens of seconds, the velocity fixes
            carrying the rest). Each sample's innovation is injected over its channel's
            period T, so keep 3 w T below 1; and 3 w dt <= 2.5 for the step.
        velocity_gain : float
            1/s: where velocity or yaw rate is measured, `velocity_gain (measured - estimate)`
            is injected (0: Fossen's observer on pose alone); velocity_gain dt <= 2.5.
        initial_sigma : float or sequence of 4 floats
            Standard deviations of the initial estimate's error: position m, heading deg,
            velocity m/s, yaw rate deg/s (the start estimate is the truth plus a draw).

        Returns
        -------
        Estimator
        """
        return cls("passive", bandwidth=bandwidth, velocity_gain=velocity_gain, initial_sigma=initial_sigma)

    @classmethod
    def ekf(cls, force_noise=(5.0, 5.0, 2.0), bias_noise=(1.0, 1.0, 0.5), initial_sigma=(0.05, 1.0, 0.01, 0.1),
            bias_sigma=(20.0, 20.0, 5.0)) -> "Estimator":
        """An extended Kalman filter on the nominal 3-DOF model with a bias force.

        Parameters
        ----------
        force_noise : float or sequence of 3
            White force noise on surge, sway (N) and yaw (N m), per sqrt(Hz): how far the
            model's force may be off from step to step (the +-35 % plant error).
        bias_noise : float or sequence of 3
            Random walk of the bias force (N, N, N m per sqrt(s)): how fast the current's
            drag may change.
        initial_sigma : float or sequence of 4
            As for `passive`; also the filter's initial covariance.
        bias_sigma : float or sequence of 3
            Initial standard deviation of the bias force (N, N, N m).

        Returns
        -------
        Estimator

        Notes
        -----
        A sensor's bias is not a state of the filter: its variance is added to the
        channel's noise variance, so the filter is not surer than a biased sensor allows,
        though its NEES is exactly chi-square only for unbiased sensors.
        """
        return cls("ekf", force_noise=force_noise, bias_noise=bias_noise, initial_sigma=initial_sigma,
                   bias_sigma=bias_sigma)

    def _spec(self) -> dict:
        p, h, v, r = self.initial_sigma
        return {"kind": self.kind, "bandwidth": self.bandwidth, "velocity_gain": self.velocity_gain,
                "initial_sigma": [p, math.radians(h), v, math.radians(r)], "force_noise": list(self.force_noise),
                "bias_noise": list(self.bias_noise), "bias_sigma": list(self.bias_sigma)}
