"""Type stubs of the Rust extension `hauv._hauv` (the public API is the `hauv` package)."""

from typing import Any, Callable, Optional, Sequence, final

import numpy as np
import numpy.typing as npt
from typing_extensions import Self

__all__ = [
    "Allocator",
    "BatchedLaw",
    "CURRENT",
    "ChoiceError",
    "ControlLaw",
    "ControllerError",
    "ENERGY_METRIC_NAMES",
    "ESTIMATION_METRIC_NAMES",
    "FACTOR_NAMES",
    "HauvError",
    "LAWS",
    "METRIC_NAMES",
    "ModelError",
    "PARAM_NAMES",
    "SATURATED_RTOL",
    "SYMMETRIC_LAYOUT",
    "ParameterError",
    "Plant",
    "PlantCore",
    "ShapeError",
    "allocate",
    "check_current",
    "check_measured_current",
    "check_fault",
    "check_random_fault",
    "check_scenario",
    "check_thruster",
    "monte_carlo",
    "run_seed",
    "simulate",
    "steps",
    "symmetric_layout",
    "THRUSTER",
    "thruster_matrix",
    "VEHICLE",
    "WRENCH_METRIC_NAMES",
]

# A model's spec: its kind and (name, value) per parameter (hauv_core::describe).
_ModelSpec = tuple[str, Sequence[tuple[str, Any]]]

CURRENT: dict[str, Any]
FACTOR_NAMES: list[str]
LAWS: list[dict[str, Any]]
METRIC_NAMES: list[str]
ENERGY_METRIC_NAMES: list[str]
ESTIMATION_METRIC_NAMES: list[str]
WRENCH_METRIC_NAMES: list[str]
PARAM_NAMES: list[str]
SATURATED_RTOL: float
SYMMETRIC_LAYOUT: dict[str, Any]
THRUSTER: dict[str, Any]
VEHICLE: dict[str, Any]

from .errors import ChoiceError as ChoiceError
from .errors import ControllerError as ControllerError
from .errors import HauvError as HauvError
from .errors import ModelError as ModelError
from .errors import ParameterError as ParameterError
from .errors import ShapeError as ShapeError

@final
class Plant:
    def __new__(cls, params: Sequence[float]) -> Self: ...
    def mass_matrix(self) -> npt.NDArray[np.float64]: ...
    def derivative(
        self, state: Sequence[float], tau: Sequence[float], current: Sequence[float]
    ) -> npt.NDArray[np.float64]: ...

@final
class ControlLaw:
    def __new__(
        cls, controller: _ModelSpec, params: Sequence[float]
    ) -> Self: ...
    def force(
        self,
        state: Sequence[float],
        target: Sequence[float],
        current: Sequence[float],
        integral: Optional[Sequence[float]] = None,
    ) -> npt.NDArray[np.float64]: ...
    def force_fast(
        self, state: object, target: object = None, current: object = None, integral: object = None
    ) -> Optional[npt.NDArray[np.float64]]: ...
    def force_rows(
        self,
        states: npt.NDArray[np.float64],
        targets: npt.NDArray[np.float64],
        currents: npt.NDArray[np.float64],
    ) -> npt.NDArray[np.float64]: ...
    def lyapunov(
        self, state: Sequence[float], target: Sequence[float], integral: Optional[Sequence[float]] = None
    ) -> Optional[float]: ...
    def integrate(
        self, integral: Sequence[float], state: Sequence[float], target: Sequence[float], dt: float, saturated: bool
    ) -> list[float]: ...
    def lyapunov_rate(
        self,
        plants: npt.NDArray[np.float64],
        states: npt.NDArray[np.float64],
        targets: npt.NDArray[np.float64],
        currents: npt.NDArray[np.float64],
        integrals: npt.NDArray[np.float64],
    ) -> Optional[npt.NDArray[np.float64]]: ...

@final
class PlantCore:
    def __new__(
        cls, spec: dict[str, Any], seeds: Sequence[int], threads: int, task: Optional[dict[str, Any]] = None
    ) -> Self: ...
    def views(self) -> dict[str, npt.NDArray[Any]]: ...
    def reset(self, seeds: Sequence[int]) -> None: ...
    def restart(self, rows: Sequence[int], seeds: Sequence[int]) -> None: ...
    def step(self, thrust: bool) -> None: ...
    def in_step(self) -> bool: ...
    def rollout(self, steps: int, controller: Any) -> dict[str, Any]: ...
    def params(self, seeds: Sequence[int]) -> npt.NDArray[np.float64]: ...

@final
class Allocator:
    def __new__(cls, thrusters: Sequence[_ModelSpec], method: str) -> Self: ...
    def allocate_fast(
        self, tau: object, lo: object = None, hi: object = None
    ) -> Optional[npt.NDArray[np.float64]]: ...

@final
class BatchedLaw:
    @staticmethod
    def python(make: Callable[[int, float], Callable[..., Any]]) -> BatchedLaw: ...
    @staticmethod
    def native(address: int, memory: int, user: int) -> BatchedLaw: ...
    def evaluate(
        self,
        t: float,
        state: npt.NDArray[np.float64],
        target: npt.NDArray[np.float64],
        current: npt.NDArray[np.float64],
        dt: float,
    ) -> npt.NDArray[np.float64]: ...
    def __reduce__(self) -> tuple[Any, ...]: ...

def thruster_matrix(thrusters: Sequence[_ModelSpec]) -> npt.NDArray[np.float64]: ...
def symmetric_layout(spec: _ModelSpec) -> list[tuple[float, float, float, float]]: ...
def check_thruster(spec: _ModelSpec) -> None: ...
def check_fault(spec: dict[str, Any]) -> None: ...
def check_random_fault(spec: dict[str, Any]) -> None: ...
def steps(duration: float, dt: float) -> int: ...
def allocate(
    tau: Sequence[float],
    thrusters: Sequence[_ModelSpec],
    method: str,
    weights: Optional[Sequence[float]] = None,
    priority: Optional[Sequence[float]] = None,
    lo: Optional[Sequence[float]] = None,
    hi: Optional[Sequence[float]] = None,
) -> npt.NDArray[np.float64]: ...
def simulate(spec: dict[str, Any], seed: int) -> dict[str, Any]: ...
def check_scenario(spec: dict[str, Any]) -> None: ...
def check_current(spec: _ModelSpec) -> tuple[tuple[float, float], tuple[float, float]]: ...
def check_measured_current(times: list[float], vx: list[float], vy: list[float]) -> None: ...
def monte_carlo(
    spec: dict[str, Any],
    seed: int,
    start: int,
    count: int,
    threads: int = 0,
    keep_every: int = 0,
    progress: Optional[Callable[[int], Any]] = None,
    factors: Optional[npt.NDArray[np.float64]] = None,
    current: Optional[npt.NDArray[np.float64]] = None,
    run_seeds: Optional[npt.NDArray[np.uint64]] = None,
) -> dict[str, Any]: ...
def run_seed(seed: int, index: int) -> int: ...
