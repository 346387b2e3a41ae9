"""A measured ocean current: earth-frame velocity samples (an ADCP record, say), linearly
interpolated in time, in place of the Gauss-Markov model (docs/model.md §4). The core
interpolates it (`crates/hauv_core/src/measured.rs`); this module reads and checks it."""

from __future__ import annotations

import math
import os
from typing import Any, Optional

import numpy as np

from .. import _hauv
from .._optional import require
from .._validate import HauvTypeError, ParameterError, ShapeError, _real_array, real, rows


class MeasuredCurrent:
    """A measured current: ``velocities[i]`` = (V_x, V_y) m/s, earth frame (x north, y
    east), at ``times[i]`` s, linearly interpolated in between. The first sample is the
    run's time 0 (so a record on an absolute clock needs no shifting), and a record must
    last the run: from its first sample to the start of the run's last control step. Every
    run of a sweep, and every vehicle of a plant, meets the same current (it is not drawn);
    a plant stepped beyond the record's end holds its last sample.

    Made by ``hauv.Current.series(times, velocities)`` or ``hauv.Current.from_file(path)``,
    and given as a scenario's ``current``.

    Parameters
    ----------
    times : array_like, shape (k,)
        Sample times, s: finite and strictly increasing, at least 2.
    velocities : array_like, shape (k, 2)
        Earth-frame (V_x, V_y) at each time, m/s, finite.

    Raises
    ------
    hauv.ShapeError
        If the shapes do not match.
    hauv.ParameterError
        If a time is not finite or not after the one before it, or a velocity not finite.
    hauv.HauvTypeError
        If an entry is not a real number (a bool, a string, a complex).

    Examples
    --------
    >>> import hauv
    >>> c = hauv.Current.series([0.0, 30.0, 60.0], [[0.2, 0.0], [0.4, 0.1], [0.3, 0.3]])
    >>> c.at(15.0).tolist()
    [0.30000000000000004, 0.05]
    >>> run = hauv.simulate(hauv.Scenario(current=c), seed=0)
    >>> run.current[1500].round(6).tolist()
    [0.3, 0.05]
    """

    __slots__ = ("_times", "_velocities", "_columns")

    def __init__(self, times: Any, velocities: Any) -> None:
        t = np.array(_real_array("times", times), dtype=np.float64)
        if t.ndim != 1:
            raise ShapeError(f"times must have shape (k,), got {t.shape}")
        v = np.array(rows("velocities", velocities, 2, finite=False), dtype=np.float64)
        if v.shape[0] != t.shape[0]:
            raise ShapeError(f"velocities must have shape ({t.shape[0]}, 2), one (vx, vy) per time, got {v.shape}")
        # The core reads the columns in place (a long record is not made into Python floats),
        # and checks the values (finite, increasing, at least 2), naming what is wrong.
        columns = (t, np.ascontiguousarray(v[:, 0]), np.ascontiguousarray(v[:, 1]))
        _hauv.check_measured_current(*columns)
        for a in (t, v, *columns):
            a.flags.writeable = False
        object.__setattr__(self, "_times", t)
        object.__setattr__(self, "_velocities", v)
        object.__setattr__(self, "_columns", columns)

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("a MeasuredCurrent is immutable")

    @classmethod
    def from_file(cls, path: "str | os.PathLike[str]") -> "MeasuredCurrent":
        """A record read from a CSV or Parquet file with columns ``t`` (s), ``vx`` and ``vy``
        (m/s), other columns ignored; the kind from the suffix (``.csv``, ``.parquet``).

        Parameters
        ----------
        path : str or os.PathLike
            The file.

        Returns
        -------
        MeasuredCurrent

        Raises
        ------
        hauv.ParameterError
            If the suffix is neither, a column is missing, or the samples are invalid.
        FileNotFoundError
            If there is no such file.
        """
        if not isinstance(path, (str, bytes, os.PathLike)):
            raise HauvTypeError(f"path must be a str or an os.PathLike, got {type(path).__name__}")
        p = os.fsdecode(os.fspath(path))
        suffix = os.path.splitext(p)[1].lower()
        if suffix not in (".csv", ".parquet"):
            raise ParameterError(f"path = {p!r} is invalid: a measured current is read from a .csv or a .parquet file")
        if not os.path.exists(p):
            raise FileNotFoundError(p)
        if not os.path.isfile(p):
            raise ParameterError(f"path = {p!r} is invalid: not a file")
        try:
            if suffix == ".parquet":
                table = require("pyarrow.parquet", "reading a Parquet current").read_table(p)
            else:
                table = require("pyarrow.csv", "reading a CSV current").read_csv(p)
        except (ValueError, OSError) as exc:  # pyarrow's ArrowInvalid and ArrowIOError are these
            raise ParameterError(f"{p} cannot be read as a {suffix[1:]} table of t, vx, vy: {exc}") from exc
        if table.num_rows < 2:
            raise ParameterError(f"{p} has {table.num_rows} samples: a measured current needs at least 2")
        missing = [c for c in ("t", "vx", "vy") if c not in table.column_names]
        if missing:
            raise ParameterError(f"{p} has no column {missing[0]!r}: a measured current needs columns t, vx and vy "
                                 f"(it has {table.column_names})")

        def column(name: str) -> np.ndarray:
            col = table.column(name)
            if col.null_count:
                raise ParameterError(f"{p}: column {name!r} has {col.null_count} empty entries")
            values = col.to_numpy()
            if values.dtype.kind not in "fiu":
                raise ParameterError(f"{p}: column {name!r} must hold numbers, got {col.type}")
            return values

        return cls(column("t"), np.column_stack([column("vx"), column("vy")]))

    @property
    def times(self) -> np.ndarray:
        """The sample times, s (read-only, (k,))."""
        return self._times

    @property
    def velocities(self) -> np.ndarray:
        """The earth-frame (V_x, V_y) samples, m/s (read-only, (k, 2))."""
        return self._velocities

    @property
    def duration(self) -> float:
        """How long the record lasts, s (last time less first)."""
        return float(self._times[-1] - self._times[0])

    def at(self, t: Any) -> np.ndarray:
        """The velocity at run time `t` s (``times[0] + t`` on the record's clock), linearly
        interpolated, held at the ends: (2,) for a scalar, (..., 2) for an array."""
        tt = np.asarray(_real_array("t", t), dtype=np.float64)
        if not np.isfinite(tt).all():
            raise ParameterError(f"t = {t!r} is invalid: every time must be finite")
        tt = self._times[0] + tt
        return np.stack([np.interp(tt, self._times, self._velocities[:, i]) for i in (0, 1)], axis=-1)

    def mean_velocity(self, over: Optional[float] = None) -> np.ndarray:
        """The time-averaged velocity (trapezoidal, of the interpolated record), earth frame,
        m/s: over the whole record, or over its first `over` s (what a run that long meets)."""
        t, v = self._times - self._times[0], self._velocities
        if over is not None:
            over = real("over", over)
            if not (over > 0 and math.isfinite(over)):
                raise ParameterError(f"over = {over!r} is invalid: must be finite and > 0 s")
            if over < t[-1]:
                keep = int(np.searchsorted(t, over, side="left"))
                t = np.append(t[:keep], over)
                v = np.vstack([v[:keep], self.at(over)])
        dt = np.diff(t)
        mid = 0.5 * (v[1:] + v[:-1])
        return (mid * dt[:, None]).sum(axis=0) / dt.sum()

    @property
    def speed(self) -> float:
        """The speed of the mean velocity, m/s (what a Gauss-Markov current calls its mean)."""
        return float(np.hypot(*self.mean_velocity()))

    @property
    def direction_deg(self) -> float:
        """The direction the mean velocity flows towards, deg from north (x)."""
        vx, vy = self.mean_velocity()
        return math.degrees(math.atan2(vy, vx))

    @property
    def is_constant(self) -> bool:
        """Whether every sample is the same velocity."""
        return bool((self._velocities == self._velocities[0]).all())

    def scaled(self, speed: float, direction_deg: float, over: Optional[float] = None) -> "MeasuredCurrent":
        """The record rotated and scaled so that its mean velocity (over the whole record, or
        its first `over` s) has `speed` (m/s) and `direction_deg` (deg): its fluctuations
        kept in shape around another mean (what `capability(method="simulate")` probes with).

        Raises
        ------
        hauv.ParameterError
            If `speed` is negative or not finite, `direction_deg` not finite, or the mean is
            too small beside the record's own speeds to be scaled (below 1e-3 of its largest).
        """
        speed, direction_deg = real("speed", speed), real("direction_deg", direction_deg)
        if not (speed >= 0 and math.isfinite(speed)):
            raise ParameterError(f"speed = {speed!r} is invalid: must be finite and >= 0 m/s")
        if not math.isfinite(direction_deg):
            raise ParameterError(f"direction_deg = {direction_deg!r} is invalid: must be finite")
        mean = self.mean_velocity(over)
        here = float(np.hypot(*mean))
        largest = float(np.hypot(self._velocities[:, 0], self._velocities[:, 1]).max())
        if not here > 1e-3 * largest:
            raise ParameterError(f"current = {self!r} is invalid here: its mean velocity "
                                 f"({here:.3g} m/s{'' if over is None else f' over its first {over:g} s'}) is too "
                                 f"small beside its speeds (up to {largest:.3g} m/s) to scale it to a mean speed")
        k = speed / here
        a = math.radians(direction_deg) - math.atan2(mean[1], mean[0])
        c, s = math.cos(a), math.sin(a)
        v = self._velocities
        return MeasuredCurrent(self._times, k * np.column_stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1]]))

    def _series(self) -> tuple:
        """The core's form: times, V_x and V_y as contiguous float64 arrays."""
        return self._columns

    def _spec(self) -> dict:
        """A constant current at the record's mean, for the core's checks of a scenario (the
        record itself replaces it in a run: `Scenario._spec`'s ``current_series``)."""
        from .current import Current

        return Current.constant(self.speed, self.direction_deg)._spec()

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, MeasuredCurrent):
            return NotImplemented
        return bool(np.array_equal(self._times, other._times) and np.array_equal(self._velocities, other._velocities))

    def __hash__(self) -> int:
        # + 0.0 makes -0.0 into 0.0: equal records (== compares values) hash alike.
        return hash(((self._times + 0.0).tobytes(), (self._velocities + 0.0).tobytes()))

    def __reduce__(self):
        return (MeasuredCurrent, (self._times, self._velocities))

    def __repr__(self) -> str:
        return (f"MeasuredCurrent({self._times.size} samples over {self.duration:g} s, mean {self.speed:.3g} m/s "
                f"toward {self.direction_deg:.3g} deg)")


__all__ = ["MeasuredCurrent"]
