"""Robustness studies on top of the Monte Carlo: which uncertain factor drives a metric
(`sobol`), the worst case inside the uncertainty box (`worst_case`), and the footprint and
recovery after each thruster failure (`recovery`), and what the delay before the allocator
learns of a failure costs (`detection_delay`). Each but `detection_delay` returns a result
that saves and loads with its scenario and seed (`hauv.load`); a `DetectionDelay` holds one
`hauv.MonteCarloResult` per delay, each of which does."""

from ..results.recovery import Recovery
from ..results.delay import DetectionDelay
from ..results.studies import SobolIndices, WorstCase
from .delay import DEFAULT_DELAYS, detection_delay
from .recovery import recovery
from .sensitivity import saltelli_indices, sobol
from .worst_case import worst_case

__all__ = ["DEFAULT_DELAYS", "DetectionDelay", "Recovery", "SobolIndices", "WorstCase", "detection_delay", "recovery",
           "saltelli_indices", "sobol", "worst_case"]
