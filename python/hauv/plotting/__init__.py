"""Figures of runs, Monte Carlo sweeps and capability envelopes (matplotlib, the `plot`
extra). The functions take results by what they hold, not by their class (this layer sits
below `hauv.results`), and never show a figure; `save` writes a PNG and closes it,
`save_all` draws and writes several in parallel."""

from .figures import (
    HULL_LENGTH,
    HULL_MIN_MOVE,
    HULL_MIN_TURN_DEG,
    HULL_SNAPSHOTS,
    HULL_WIDTH,
    PANEL_GROUPS,
    plot_capability,
    plot_comparison,
    plot_error_vs_factors,
    plot_error_vs_fault,
    plot_montecarlo,
    plot_run,
    plot_watch_circle,
    save,
    save_all,
)
from .recovery import plot_recovery
from .studies import plot_excursion_vs_delay, plot_sobol, plot_worst_case

__all__ = [
    "HULL_LENGTH",
    "HULL_MIN_MOVE",
    "HULL_MIN_TURN_DEG",
    "HULL_SNAPSHOTS",
    "HULL_WIDTH",
    "PANEL_GROUPS",
    "plot_capability",
    "plot_comparison",
    "plot_error_vs_factors",
    "plot_error_vs_fault",
    "plot_excursion_vs_delay",
    "plot_montecarlo",
    "plot_recovery",
    "plot_run",
    "plot_sobol",
    "plot_watch_circle",
    "plot_worst_case",
    "save",
    "save_all",
]
