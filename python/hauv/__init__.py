"""hauv: station keeping of a hovering over-actuated AUV in the horizontal plane.

Sliding-mode and PD control, weighted pseudo-inverse and exact constrained thrust
allocation for any layout of 3 to 8 thrusters (with their own limits, lag, rate limits and
failures), a bounded Gauss-Markov ocean current and +-35 % model uncertainty, on a Rust
core. The model is written out in the repository's docs/model.md.
"""

# The layers, bottom up (pyproject.toml's import-linter contract keeps them so): errors,
# model types, plotting, results, engines, io (scenario files), paper, cli.
from .errors import (ChoiceError, ConfigError, ControllerError, HauvError, HauvTypeError, ModelError, ParameterError,
                     ShapeError)
from .model.control import PD, SlidingMode, SuperTwisting
from .model.own_law import NATIVE_CONTROLLER_SIGNATURE, Controller, NativeController
from .model.current import Current
from .model.measured_current import MeasuredCurrent
from .model.faults import RandomFault, ResidualDetector, ThrusterFault
from .model.sensors import Estimator, Sensor, Sensors
from .model.metrics import ENERGY_METRIC_NAMES, ESTIMATION_METRIC_NAMES, METRIC_NAMES, WRENCH_METRIC_NAMES
from .model.curves import ThrusterCurve
from .model.scenario import Scenario
from .model.thrusters import ALLOCATION_METHODS, Thruster, ThrusterLayout, allocate
from .model.vehicle import FACTOR_NAMES, PARAM_NAMES, Vehicle, VehicleParams
from .results import Capability, Comparison, HoldingPower, MonteCarloResult, Run, load
from .engines.simulation import simulate
from .engines.montecarlo import compare, monte_carlo, run_seed
from .engines.capability import capability, holding_power
from .engines.plant import DivergedWarning, Plant, PlantRollout
from .engines import design
from . import study
from . import io
from .io import read_controller, read_scenario
from ._version import __version__

__all__ = [
    "ALLOCATION_METHODS",
    "Capability",
    "ChoiceError",
    "Comparison",
    "ConfigError",
    "Controller",
    "ControllerError",
    "Current",
    "DivergedWarning",
    "ENERGY_METRIC_NAMES",
    "ESTIMATION_METRIC_NAMES",
    "Estimator",
    "FACTOR_NAMES",
    "HauvError",
    "HauvTypeError",
    "HoldingPower",
    "METRIC_NAMES",
    "MeasuredCurrent",
    "ModelError",
    "NATIVE_CONTROLLER_SIGNATURE",
    "NativeController",
    "MonteCarloResult",
    "PARAM_NAMES",
    "PD",
    "Plant",
    "PlantRollout",
    "ParameterError",
    "RandomFault",
    "ResidualDetector",
    "Run",
    "Scenario",
    "Sensor",
    "Sensors",
    "ShapeError",
    "SlidingMode",
    "SuperTwisting",
    "Thruster",
    "ThrusterCurve",
    "ThrusterFault",
    "ThrusterLayout",
    "Vehicle",
    "VehicleParams",
    "WRENCH_METRIC_NAMES",
    "allocate",
    "capability",
    "compare",
    "holding_power",
    "load",
    "monte_carlo",
    "read_controller",
    "read_scenario",
    "run_seed",
    "simulate",
]
