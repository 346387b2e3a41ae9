"""Four inclined horizontal thrusters and their allocation (paper Eqs. 11-20, 61-70)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _hauv
from ._validate import vector

ALLOCATION_METHODS = ("pinv", "clip", "exact")


@dataclass(frozen=True)
class ThrusterLayout:
    """Thrusters at (+-d_f, +-d_s) inclined by theta_deg, each limited to +-limit newtons."""

    theta_deg: float = 30.0
    d_f: float = 0.2  # m (MODEL.md reading 4)
    d_s: float = 0.3  # m
    limit: float = 100.0  # N

    def __post_init__(self) -> None:
        for name in ("theta_deg", "d_f", "d_s", "limit"):
            object.__setattr__(self, name, float(getattr(self, name)))
        _hauv.thruster_matrix(self._core())  # validates: rank 3, limit > 0

    @classmethod
    def paper(cls) -> "ThrusterLayout":
        return cls()

    def _core(self) -> tuple[float, float, float, float]:
        return (math.radians(self.theta_deg), self.d_f, self.d_s, self.limit)

    def matrix(self) -> np.ndarray:
        """The configuration matrix T (3, 4) with tau = T U."""
        return _hauv.thruster_matrix(self._core())


def allocate(tau, layout: ThrusterLayout | None = None, method: str = "exact", weights=None) -> np.ndarray:
    """Thruster forces U (4,) for the body force tau = [X, Y, N].

    method "pinv": W-weighted pseudo-inverse (paper Eq. 70), limits ignored;
    "clip": pinv, then each thruster clipped to +-limit;
    "exact": within the limits, T U == tau whenever some U within the limits achieves it
    (least U^T W U among those), otherwise the least |T U - tau| within the limits.
    weights: the diagonal of W (4 positive numbers), default identity.
    """
    layout = ThrusterLayout() if layout is None else layout
    w = None if weights is None else vector("weights", weights, 4).tolist()
    return _hauv.allocate(vector("tau", tau, 3).tolist(), layout._core(), str(method), w)
