"""What the engines return: `Run`, `MonteCarloResult`, `Comparison` and `Capability`, with
their tables and a `.plot(...)` that calls into hauv.plotting."""

from .capability import Capability
from .montecarlo import Comparison, MonteCarloResult
from .run import Run

__all__ = ["Capability", "Comparison", "MonteCarloResult", "Run"]
