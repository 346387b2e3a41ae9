"""Ocean current: speed and direction as bounded first-order Gauss-Markov processes
(paper Eqs. 21-25; defaults from docs/model.md)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .. import _hauv
from .._validate import HauvTypeError, ParameterError, _real_array, angle_deg, real, keywords_checked


@keywords_checked
@dataclass(frozen=True)
class Current:
    """`x_dot = -mu (x - mean) + w`, clamped to its bounds, for speed (m/s) and direction (deg).

    Bounds left as None follow the mean: mean +-20 % (speed) and mean +-10 deg (direction),
    so `dataclasses.replace(current, speed=...)` moves them too. Both processes start at
    their means. A sigma of 0 gives a constant current.
    """

    speed: float = 0.5
    direction_deg: float = 60.0
    speed_mu: float = 0.05
    speed_sigma: float = 0.02
    speed_bounds: Optional[Tuple[float, float]] = None
    direction_mu: float = 0.05
    direction_sigma_deg: float = 2.0
    direction_bounds_deg: Optional[Tuple[float, float]] = None

    def __post_init__(self) -> None:
        for name in ("speed", "direction_deg", "speed_mu", "speed_sigma", "direction_mu", "direction_sigma_deg"):
            object.__setattr__(self, name, real(name, getattr(self, name)))
        for name in ("speed_bounds", "direction_bounds_deg"):
            if getattr(self, name) is None:
                continue
            value = getattr(self, name)
            if not isinstance(value, (tuple, list, np.ndarray)):
                raise HauvTypeError(f"{name} must be a pair (lo, hi) or None, got {type(value).__name__}")
            pair = _real_array(name, value)  # the kinds first: complex or boolean entries are a TypeError
            if pair.shape != (2,):
                raise _hauv.ShapeError(f"{name} must be a pair (lo, hi), got {value!r}")
            object.__setattr__(self, name, (float(pair[0]), float(pair[1])))
        # The angles here, in the degrees given (the core would name them in radians).
        for name, value in (("direction_deg", self.direction_deg), *(
                ("direction_bounds_deg", b) for b in (self.direction_bounds_deg or ()))):
            angle_deg(name, value)
        if not (self.direction_sigma_deg >= 0.0 and math.isfinite(self.direction_sigma_deg)):
            raise ParameterError(f"direction_sigma_deg = {self.direction_sigma_deg!r} is invalid: must be finite and >= 0")
        lo, hi = self.direction_range_deg
        if not lo <= self.direction_deg <= hi:
            raise ParameterError(f"direction_bounds_deg = ({lo!r}, {hi!r}) is invalid: must hold the mean "
                                 f"direction_deg = {self.direction_deg!r} (lo <= mean <= hi)")
        _hauv.check_current(self._spec())

    @classmethod
    def constant(cls, speed: float = 0.5, direction_deg: float = 60.0) -> "Current":
        return cls(speed=speed, direction_deg=direction_deg, speed_sigma=0.0, direction_sigma_deg=0.0)

    @classmethod
    def gauss_markov(cls, speed: float = 0.5, direction_deg: float = 60.0, **kwargs) -> "Current":
        """A Gauss-Markov current; keyword arguments are the other fields of Current."""
        return cls(speed=speed, direction_deg=direction_deg, **kwargs)

    @property
    def speed_range(self) -> Tuple[float, float]:
        """The bounds the speed is clamped to, m/s."""
        return self.speed_bounds if self.speed_bounds is not None else (0.8 * self.speed, 1.2 * self.speed)

    @property
    def direction_range_deg(self) -> Tuple[float, float]:
        """The bounds the direction is clamped to, deg."""
        if self.direction_bounds_deg is not None:
            return self.direction_bounds_deg
        return (self.direction_deg - 10.0, self.direction_deg + 10.0)

    @property
    def is_constant(self) -> bool:
        return self.speed_sigma == 0.0 and self.direction_sigma_deg == 0.0

    def mean_velocity(self) -> np.ndarray:
        """Earth-frame (vx, vy) of the mean current, m/s."""
        a = math.radians(self.direction_deg)
        return np.array([self.speed * math.cos(a), self.speed * math.sin(a)])

    def _spec(self) -> dict:
        r = math.radians
        lo, hi = self.direction_range_deg
        return {
            "speed": (self.speed, self.speed_mu, self.speed_sigma, *self.speed_range),
            "direction": (r(self.direction_deg), self.direction_mu, r(self.direction_sigma_deg), r(lo), r(hi)),
        }
