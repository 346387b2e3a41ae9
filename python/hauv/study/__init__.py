"""Robustness studies on top of the Monte Carlo: which uncertain factor drives a metric
(`sobol`), the worst case inside the uncertainty box (`worst_case`), the footprint and
recovery after each thruster failure (`recovery`), what the delay before the allocator
learns of a failure costs (`detection_delay`) and what a sliding-mode law's boundary layer
trades under sensor noise (`boundary_layer`). `sobol`, `worst_case` and `recovery` return
results that save and load with their scenario and seed (`hauv.load`); a `DetectionDelay`
holds one `hauv.MonteCarloResult` per delay, each of which does; a `BoundaryLayer` holds
only its medians (re-run it from its scenario and seed)."""

from ..results.recovery import Recovery
from ..results.delay import DetectionDelay
from .boundary_layer import BoundaryLayer, boundary_layer
from ..results.studies import SobolIndices, WorstCase
from .delay import DEFAULT_DELAYS, detection_delay
from .recovery import recovery
from .sensitivity import saltelli_indices, sobol
from .worst_case import worst_case

__all__ = ["BoundaryLayer", "DEFAULT_DELAYS", "DetectionDelay", "Recovery", "SobolIndices", "WorstCase", "boundary_layer",
           "detection_delay", "recovery", "saltelli_indices", "sobol", "worst_case"]
