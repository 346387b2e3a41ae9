"""Ocean current: speed and direction as bounded first-order Gauss-Markov processes
(paper Eqs. 21-25). Its parameters, defaults and bounds are the core's
(`crates/hauv_core/src/current.rs`, `_hauv.CURRENT`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Optional, Tuple

import numpy as np

from .. import _hauv
from ._described import Described, described
from .measured_current import MeasuredCurrent


@described(_hauv.CURRENT)
class Current(Described):
    """Both processes start at their means; the speed bounds follow the mean speed and the
    direction bounds the mean direction unless given. `Current.constant(...)` holds the
    current at its mean.

    Examples
    --------
    >>> import hauv
    >>> c = hauv.Current(speed=0.4, direction_deg=90.0)
    >>> c.speed_range, c.direction_range_deg
    ((0.32000000000000006, 0.48), (80.0, 100.0))
    >>> hauv.Current.constant(0.3).is_constant
    True
    """
    if TYPE_CHECKING:  # the core's fields, for type checkers: written by scripts/gen_fields.py
        speed: float = 0.5
        direction_deg: float = 60.0
        speed_mu: float = 0.05
        speed_sigma: float = 0.02
        speed_bounds: Optional[Tuple[float, float]] = None
        direction_mu: float = 0.05
        direction_sigma_deg: float = 2.0
        direction_bounds_deg: Optional[Tuple[float, float]] = None
    # (end of the core's fields)

    def _validate(self) -> None:
        # The core checks every field and fills in the bounds that follow the mean; kept
        # for speed_range and direction_range_deg (not fields: equality ignores them).
        object.__setattr__(self, "_ranges", _hauv.check_current(self._spec()))

    @classmethod
    def constant(cls, speed: float = 0.5, direction_deg: float = 60.0) -> "Current":
        """A current held at its mean: both sigmas 0.

        Parameters
        ----------
        speed : float, default 0.5
            Its speed, m/s.
        direction_deg : float, default 60.0
            The direction it flows towards, deg from north (x).

        Returns
        -------
        Current
        """
        return cls(speed=speed, direction_deg=direction_deg, speed_sigma=0.0, direction_sigma_deg=0.0)

    @classmethod
    def gauss_markov(cls, speed: float = 0.5, direction_deg: float = 60.0, **kwargs) -> "Current":
        """A Gauss-Markov current; keyword arguments are the other fields of Current.

        Returns
        -------
        Current
        """
        return cls(speed=speed, direction_deg=direction_deg, **kwargs)

    @staticmethod
    def series(times, velocities) -> "MeasuredCurrent":
        """A measured current: earth-frame (V_x, V_y) samples in m/s at increasing times in
        s, linearly interpolated; the first sample is the run's time 0.

        Parameters
        ----------
        times : array_like, shape (k,)
            Sample times, s, strictly increasing.
        velocities : array_like, shape (k, 2)
            (V_x, V_y) at each time, m/s.

        Returns
        -------
        hauv.MeasuredCurrent
        """
        return MeasuredCurrent(times, velocities)

    @staticmethod
    def from_file(path) -> "MeasuredCurrent":
        """A measured current from a CSV or Parquet file with columns t (s), vx and vy (m/s),
        for example an ADCP record (see `hauv.MeasuredCurrent.from_file`).

        Parameters
        ----------
        path : str or os.PathLike
            A ``.csv`` or ``.parquet`` file.

        Returns
        -------
        hauv.MeasuredCurrent
        """
        return MeasuredCurrent.from_file(path)

    @property
    def speed_range(self) -> Tuple[float, float]:
        """The bounds the speed is clamped to, m/s."""
        return tuple(self._ranges[0])

    @property
    def direction_range_deg(self) -> Tuple[float, float]:
        """The bounds the direction is clamped to, deg."""
        return tuple(self._ranges[1])

    @property
    def is_constant(self) -> bool:
        """Whether both sigmas are 0 (the current never leaves its mean)."""
        return self.speed_sigma == 0.0 and self.direction_sigma_deg == 0.0

    def mean_velocity(self) -> np.ndarray:
        """Earth-frame (vx, vy) of the mean current, m/s."""
        a = math.radians(self.direction_deg)
        return np.array([self.speed * math.cos(a), self.speed * math.sin(a)])
