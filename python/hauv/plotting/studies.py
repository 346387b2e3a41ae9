"""Figures of robustness studies: Sobol' indices per factor (`plot_sobol`) and a worst-case
search's progress (`plot_worst_case`). Results are taken by what they hold (this layer
sits below hauv.results)."""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from ..model.metrics import metric_label
from .figures import _canvas, _figure_doc, _suptitle

SobolIndices = WorstCase = Any


@_figure_doc
def plot_sobol(indices: SobolIndices, title: Optional[str] = None, *, fig=None):
    """First-order (S1) and total (ST) Sobol' indices of each uncertain factor, side by side
    with their confidence intervals, factors sorted by ST (largest on top). A factor of zero
    range is drawn at 0 and named "(fixed)".

    Parameters
    ----------
    indices : hauv.study.SobolIndices
        The indices to draw (what `hauv.study.sobol` returns).
    {figure}
    """
    fig = _canvas(fig, (8, 6))
    ax = fig.subplots()
    order = np.argsort(np.nan_to_num(indices.ST))  # barh draws bottom up: largest last, on top
    y = np.arange(len(order))
    fixed = indices.ST_conf == 0.0
    kw = dict(height=0.38, capsize=3, error_kw={"elinewidth": 1})
    ax.barh(y + 0.2, indices.ST[order], xerr=indices.ST_conf[order], label="total (ST)", color="C0", **kw)
    ax.barh(y - 0.2, indices.S1[order], xerr=indices.S1_conf[order], label="first order (S1)", color="C1", **kw)
    ax.set_yticks(y, [indices.names[i] + (" (fixed)" if fixed[i] and indices.ST[i] == 0 else "") for i in order])
    ax.axvline(0.0, color="0.3", linewidth=0.8)
    ax.set_xlabel("Sobol' index (share of the metric's variance)")
    ax.set_ylabel("uncertain factor")
    ax.legend(loc="lower right")
    ax.grid(axis="x", alpha=0.3)
    label, unit = metric_label(indices.metric)
    _suptitle(fig, title or f"Sobol' indices of {label}" + (f" ({unit})" if unit else "")
              + f", {indices.runs} runs, {indices.level:.0%} intervals")
    return fig


@_figure_doc
def plot_worst_case(worst: WorstCase, title: Optional[str] = None, *, fig=None):
    """The worst value found after each generation of the search, against the runs simulated
    so far, with the worst of as many random draws when the search compared them.

    Parameters
    ----------
    worst : hauv.study.WorstCase
        The search to draw (what `hauv.study.worst_case` returns).
    {figure}
    """
    fig = _canvas(fig, (8, 5))
    ax = fig.subplots()
    history = np.asarray(worst.history)
    runs = np.linspace(worst.runs / max(len(history), 1), worst.runs, len(history))
    ax.plot(runs, history, marker="o", markersize=3, label="worst found by the search")
    if np.isfinite(worst.random_worst):
        ax.axhline(worst.random_worst, color="C3", linestyle="--", label=f"worst of {worst.runs} random draws")
    label, unit = metric_label(worst.metric)
    ax.set_xlabel("runs simulated")
    ax.set_ylabel(label + (f" ({unit})" if unit else ""))
    ax.set_xlim(0.0, 1.02 * worst.runs)
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    _suptitle(fig, title or f"Worst case of {label}: {worst.value:.4g}" + (f" {unit}" if unit else "")
              + f" after {worst.runs} runs")
    return fig


def plot_boundary_layer(bl, *, ax=None, fig=None):
    """The boundary layer's trade (`hauv.study.BoundaryLayer.plot`): median chattering of the
    commanded force against median RMS position error, one point per phi, labelled, with the
    scenario's sensors and with perfect ones."""
    from .figures import _one_axes

    ax = _one_axes(ax, fig, (7, 5))
    for name, label, style in (("noisy", "with the scenario's sensors and estimator", "o-"),
                               ("perfect", "perfect sensors", "s--")):
        x, y = getattr(bl, f"{name}_rms_error_m"), getattr(bl, f"{name}_chattering")
        ax.plot(x, y, style, label=label)
        # The perfect-sensor points lie close together: only its ends are named.
        named = range(len(x)) if name == "noisy" else (0, len(x) - 1)
        for i in dict.fromkeys(named):
            ax.annotate(f"φ = {bl.phi[i]:g}", (x[i], y[i]), textcoords="offset points",
                        xytext=(6, 4 if name == "noisy" else -12), fontsize=8)
    ax.set_yscale("log")
    ax.set_xlabel("median RMS position error (m)")
    ax.set_ylabel("median chattering of the commanded force (N, total variation)")
    ax.set_title(f"Sliding-mode boundary layer φ: chatter against accuracy ({bl.runs} runs per point)")
    ax.legend()
    ax.grid(True, alpha=0.3)
    return ax


@_figure_doc
def plot_excursion_vs_delay(study: Any, metric: str = "max_position_error_m", percentiles=(50, 95),
                            title: Optional[str] = None, *, fig=None):
    """A metric's percentiles over the runs (by default the p50 and p95 of the largest
    position error) against the delay before the allocator learns of the failure, one line
    per percentile, on a log scale; "never" (the allocator never learns) is the last point,
    past the longest delay.

    Parameters
    ----------
    study : hauv.study.DetectionDelay
        The sweep to draw (what `hauv.study.detection_delay` returns).
    metric : str, default "max_position_error_m"
        One of the metrics its runs report.
    percentiles : sequence of float, default (50, 95)
        Each in (0, 100): one line each.
    {figure}
    """
    values = study.percentiles(metric, percentiles)
    ps = [float(p) for p in percentiles]
    finite = [d for d in study.delays if d is not None]
    span = max(finite) - min(finite) if finite else 0.0
    never = (max(finite) if finite else 0.0) + max(0.25 * span, 0.5)
    x = np.array([never if d is None else d for d in study.delays])
    fig = _canvas(fig, (8, 5))
    ax = fig.subplots()
    for j, p in enumerate(ps):
        ax.plot(x, values[:, j], marker="o", label=f"p{p:g} over {study.runs} runs")
    ax.set_xticks(x, study.labels())
    label, unit = metric_label(metric)
    ax.set_xlabel("delay before the allocator knows of the failure (s)")
    ax.set_ylabel(label + (f" ({unit})" if unit else ""))
    # Log scale: a failure never learnt can cost a hundred times what a prompt one does.
    ax.set_yscale("log")
    ax.legend(loc="upper left")
    ax.grid(alpha=0.3)
    f = study.fault
    lost = "dead" if f.kind == "loss" and f.remaining == 0.0 else f"failed ({f.kind})"
    _suptitle(fig, title or f"{label.capitalize()} against detection delay: thruster {f.thruster} {lost} "
              f"at {f.at:g} s, {type(study.controller).__name__}, {study.allocation} allocation")
    return fig
