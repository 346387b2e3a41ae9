"""Robustness studies on top of the Monte Carlo: which uncertain factor drives a metric
(`sobol`), the worst case inside the uncertainty box (`worst_case`), and the footprint and
recovery after each thruster failure (`recovery`), and what a sliding-mode law's boundary
layer trades under sensor noise (`boundary_layer`). Each returns a result that saves and
loads with its scenario and seed (`hauv.load`)."""

from ..results.recovery import Recovery
from .boundary_layer import BoundaryLayer, boundary_layer
from ..results.studies import SobolIndices, WorstCase
from .recovery import recovery
from .sensitivity import saltelli_indices, sobol
from .worst_case import worst_case

__all__ = ["BoundaryLayer", "Recovery", "boundary_layer", "SobolIndices", "WorstCase", "recovery", "saltelli_indices", "sobol", "worst_case"]
