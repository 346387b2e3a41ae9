"""hauv: station keeping of a hovering over-actuated AUV in the horizontal plane.

Sliding-mode and PD control, weighted pseudo-inverse and exact constrained thrust
allocation for any layout of 3 to 8 thrusters (with their own limits, lag, rate limits and
failures), a bounded Gauss-Markov ocean current and +-35 % model uncertainty, on a Rust
core. The model is written out in the repository's docs/model.md.
"""

from .errors import ChoiceError, HauvError, HauvTypeError, ModelError, ParameterError, ShapeError
from .control import PD, SlidingMode
from .current import Current
from .faults import RandomFault, ThrusterFault
from .envelopes import Capability, capability
from .montecarlo import Comparison, MonteCarloResult, compare, monte_carlo, run_seed
from .scenario import Scenario
from .simulation import METRIC_NAMES, Run, simulate
from .thrusters import ALLOCATION_METHODS, Thruster, ThrusterLayout, allocate
from .vehicle import FACTOR_NAMES, PARAM_NAMES, Vehicle, VehicleParams

from . import config  # noqa: E402  (scenario files; imports the classes above)
from . import design  # noqa: E402  (switching-gain design: hauv.design.switching_gain)

__version__ = "0.1.0"

__all__ = [
    "ALLOCATION_METHODS",
    "Capability",
    "ChoiceError",
    "Comparison",
    "Current",
    "FACTOR_NAMES",
    "HauvError",
    "HauvTypeError",
    "METRIC_NAMES",
    "ModelError",
    "MonteCarloResult",
    "PARAM_NAMES",
    "PD",
    "ParameterError",
    "RandomFault",
    "Run",
    "Scenario",
    "ShapeError",
    "SlidingMode",
    "Thruster",
    "ThrusterFault",
    "ThrusterLayout",
    "Vehicle",
    "VehicleParams",
    "allocate",
    "capability",
    "compare",
    "monte_carlo",
    "run_seed",
    "simulate",
]
