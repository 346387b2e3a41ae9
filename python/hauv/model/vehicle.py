"""The vehicle: parameters (paper Tables 1-2, docs/model.md names) and its plant."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING

import numpy as np

from .. import _hauv
from .._validate import angle_rad, finite_result, instance, vector
from ._described import Described, described

PARAM_NAMES: tuple[str, ...] = tuple(_hauv.PARAM_NAMES)
if PARAM_NAMES != tuple(p["name"] for p in _hauv.VEHICLE["params"]):  # the core's own test guards this
    raise RuntimeError("the core's VehicleParams fields and PARAM_NAMES differ")
FACTOR_NAMES: tuple[str, ...] = tuple(_hauv.FACTOR_NAMES)


@described(_hauv.VEHICLE)
class VehicleParams(Described):
    """A positive diagonal derivative is a magnitude typed without its SNAME sign
    (`x_u = 13.7` for a linear surge damping of 13.7 kg/s): it is refused with that fix.

    Examples
    --------
    >>> import hauv
    >>> hauv.VehicleParams().m, hauv.VehicleParams.bluerov2_heavy().m
    (80.0, 13.5)
    """
    if TYPE_CHECKING:  # the core's fields, for type checkers: written by scripts/gen_fields.py
        m: float = 80.0
        izz: float = 23.2
        x_g: float = 0.0
        y_g: float = 0.0
        x_udot: float = -29.0
        y_vdot: float = -30.0
        y_rdot: float = 1.93
        n_vdot: float = 1.93
        n_rdot: float = -3.3
        x_u: float = -72.0
        y_v: float = -77.0
        n_r: float = -30.0
        x_uu: float = -227.18
        y_vv: float = -405.41
        n_rr: float = -12.937
    # (end of the core's fields)

    def _validate(self) -> None:
        _hauv.Plant(self.to_list())  # every check, M's and the signs too; raises naming the parameter

    @classmethod
    def paper(cls) -> "VehicleParams":
        """The paper's vehicle (Tables 1 and 2; docs/model.md readings 1 and 2)."""
        return cls()

    @classmethod
    def bluerov2_heavy(cls) -> "VehicleParams":
        """A BlueROV2 in its Heavy configuration, horizontal plane.

        von Benzon, Sorensen, Uth, Jouffroy, Liniger and Pedersen 2022, "An open-source
        benchmark simulator: control of a BlueROV2 underwater robot", J. Mar. Sci. Eng.
        10(12):1898, Table A1 (Heavy): m = 13.5 kg, I_z = 0.37 kg m^2 (from CAD), centre of
        gravity at the body origin; added mass 6.3567 kg (surge), 7.1206 kg (sway),
        0.2215 kg m^2 (yaw), no sway-yaw coupling; linear damping 13.7 kg/s in surge and none
        in sway and yaw; quadratic damping 141.0 kg/m, 217.0 kg/m, 1.5 kg m^2. The table lists
        magnitudes; here they carry the SNAME sign (negative), as the paper's vehicle does.
        With y_v = n_r = 0 sway and yaw are damped only quadratically, so they have no
        damping at rest. Values transcribed from Table A1 identically by several independent
        open implementations (e.g. ViktorNfa/bluerov2_dynamics); not re-read from the paper.
        """
        return cls(m=13.5, izz=0.37, x_g=0.0, y_g=0.0, x_udot=-6.3567, y_vdot=-7.1206, y_rdot=0.0, n_vdot=0.0,
                   n_rdot=-0.2215, x_u=-13.7, y_v=0.0, n_r=0.0, x_uu=-141.0, y_vv=-217.0, n_rr=-1.5)

    def to_list(self) -> list[float]:
        return [getattr(self, n) for n in PARAM_NAMES]

    def scaled(self, factors) -> "VehicleParams":
        """The parameters with each uncertain one multiplied by its factor (FACTOR_NAMES order)."""
        f = vector("factors", factors, len(FACTOR_NAMES))
        return dataclasses.replace(self, **{n: getattr(self, n) * k for n, k in zip(FACTOR_NAMES, f)})


class Vehicle:
    """The 3-DOF plant: `M nu_dot = tau - C_RB(nu) nu - C_A(nu_r) nu_r - D(nu_r) nu_r`.

    Examples
    --------
    >>> import hauv
    >>> xdot = hauv.Vehicle().derivative([0, 0, 0, 0.1, 0, 0], tau=[10.0, 0, 0], current=(0.2, 0.0))
    >>> xdot.shape
    (6,)
    """

    def __init__(self, params: VehicleParams | None = None) -> None:
        self.params = VehicleParams() if params is None else params
        instance("params", self.params, VehicleParams, "a hauv.VehicleParams")
        self._plant = _hauv.Plant(self.params.to_list())

    def __repr__(self) -> str:
        return f"Vehicle({self.params!r})"

    def __reduce__(self):
        return (Vehicle, (self.params,))

    def mass_matrix(self) -> np.ndarray:
        """M = M_RB + M_A, shape (3, 3)."""
        return self._plant.mass_matrix()

    def derivative(self, state, tau, current=(0.0, 0.0)) -> np.ndarray:
        """d/dt of the state [x, y, psi, u, v, r] (m, rad, m/s, rad/s) under the body-frame
        force tau = [X, Y, N] (N, N, N m) and the earth-frame current (vx, vy) in m/s."""
        x = vector("state", state, 6).tolist()
        angle_rad("state heading psi", x[2])
        return finite_result("derivative", self._plant.derivative(
            x,
            vector("tau", tau, 3).tolist(),
            vector("current", current, 2).tolist(),
        ), "state, tau and current")
