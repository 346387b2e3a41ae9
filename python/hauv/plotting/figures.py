"""Figures of runs in the spirit of the paper's Figs. 5-8, 10 and 11, and of Monte Carlo
sweeps (error distributions, watch circle, error against the uncertainty factors).

Every function draws into a new figure, or into the caller's: `fig=` (a Figure or
SubFigure, empty) for the figures of several panels, `ax=` for the one-panel ones. It
returns the figure (or subfigure) it drew into and never shows it; `save` writes a PNG
and closes it. Plots use marine convention: x north on the vertical axis, y east on the
horizontal one.
"""

from __future__ import annotations

import gc
import math
import os
import signal
import string
import sys
import textwrap
from typing import Any, Iterable, Mapping, Optional, Sequence

from .._optional import require

# The library chooses no backend: the user's (or matplotlib's own fallback to Agg without
# a display) stands. The command line chooses Agg.
require("matplotlib", "hauv's figures")
import matplotlib  # noqa: E402
import matplotlib.image  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.cm import ScalarMappable  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.figure import FigureBase  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402
from matplotlib.text import OffsetFrom  # noqa: E402
from matplotlib.ticker import FuncFormatter, LogLocator, MaxNLocator, NullFormatter  # noqa: E402

from .._validate import HauvTypeError, ParameterError, flag, real  # noqa: E402
from ..model.metrics import METRIC_NAMES  # noqa: E402
from ..model.vehicle import FACTOR_NAMES  # noqa: E402

# The results these functions draw, by what they hold (duck-typed): this layer sits below
# hauv.results and imports none of it; the names are for the reader of a signature.
Run = MonteCarloResult = Capability = Any

HULL_LENGTH = 0.56  # m, along body x (paper: 560 x 750 mm hull)
HULL_WIDTH = 0.75  # m, along body y
# The hull drawn for any vehicle: the box around its thrusters, this far beyond them
# (the paper's hull around its thrusters at (+-0.2, +-0.3) m; hull_size checks it).
HULL_MARGIN = (0.08, 0.075)  # m, ahead/astern and abeam
HULL_SNAPSHOTS = 8  # at most; fewer when the vehicle barely moves (see _hull_poses)
# A hull is drawn only where it has moved or turned this much from the ones drawn before
# (the last one, half as much): closer outlines would print on top of each other.
HULL_MIN_MOVE = HULL_LENGTH / 2  # m
HULL_MIN_TURN_DEG = 30.0
CURRENT_ARROW_POINTS = 40.0  # length of the current arrow, points
PANEL_GROUPS = ("current", "trajectory", "states", "forces")
SAVE_DPI = 120  # of the PNGs `save` writes
_LINESTYLES = ("-", "--", ":", "-.")


# --- small drawing helpers, each used by several panels -------------------------------


def _canvas(fig, figsize: tuple[float, float]):
    """The figure to draw into: the caller's (a Figure or SubFigure without axes of its
    own), or a new one of `figsize` inches."""
    if fig is None:
        return plt.figure(figsize=figsize, layout="constrained")
    if not isinstance(fig, FigureBase):
        raise HauvTypeError(f"fig must be a matplotlib Figure or SubFigure, got {type(fig).__name__}")
    if fig.axes:
        raise ParameterError(f"fig already holds {len(fig.axes)} axes: give an empty figure, or a subfigure "
                             "of one (fig.subfigures(...)), so that the panels are not drawn over them")
    return fig


_FIGURE_DOC = """title : str, optional
        The figure's title (default: what was drawn, and how).
    fig : matplotlib Figure or SubFigure, optional
        An empty figure to draw into (default: a new one).

    Returns
    -------
    matplotlib.figure.Figure or SubFigure
        The figure drawn into."""


def _figure_doc(f):
    """The parameters and return value every multi-panel figure shares, in f's docstring
    where it says {figure} (as matplotlib's own docstrings share theirs)."""
    if f.__doc__:  # None under python -OO
        f.__doc__ = f.__doc__.replace("{figure}", _FIGURE_DOC)
    return f


def _one_axes(ax, fig, figsize: tuple[float, float], projection: Optional[str] = None):
    """The axes to draw a one-panel figure into: the caller's `ax` (of `projection`), or
    one added to `fig` (see `_canvas`)."""
    if ax is None:
        return _canvas(fig, figsize).add_subplot(projection=projection)
    if fig is not None:
        raise HauvTypeError("give either ax= or fig=, not both")
    if not hasattr(ax, "figure") or not hasattr(ax, "plot"):
        raise HauvTypeError(f"ax must be a matplotlib Axes, got {type(ax).__name__}")
    if projection is not None and ax.name != projection:
        raise ParameterError(f"ax must be a {projection} Axes (fig.add_subplot(projection={projection!r})), "
                             f"got a {ax.name!r} one")
    return ax


def decimate(x: np.ndarray, y: np.ndarray, buckets: int) -> tuple[np.ndarray, np.ndarray]:
    """The samples of the series (x, y) worth drawing when `buckets` columns of pixels show
    it: split into runs of ceil(n / buckets) consecutive samples (the last one shorter),
    each run's first, lowest, highest and last sample, in their order (min/max, or "M4",
    decimation). The line through them covers in every run the same vertical extent as the
    line through all samples, and starts and ends where that one does, so with a run per
    pixel column it draws the same picture. At most 4 * buckets points; a series that short
    is returned as it is, and so is one holding a NaN or an infinity (a diverged run), whose
    gap must show.

    Why: a 60 s run has 6001 samples per line for a panel a few hundred pixels wide, a long
    run hundreds of thousands, and matplotlib transforms, clips and searches (for the
    legend's place) every point of every line it draws."""
    x, y = np.asarray(x), np.asarray(y)
    n = len(y)
    if n <= 4 * buckets or not np.isfinite(y).all():
        return x, y
    size = -(-n // max(buckets, 1))  # samples per run: ceil, so that there are at most `buckets` runs
    runs = -(-n // size)
    # The last run is padded with its last value, which moves neither its min nor its max.
    grid = np.pad(y, (0, runs * size - n), mode="edge").reshape(runs, size)
    start = np.arange(runs) * size
    keep = np.concatenate([start, start + grid.argmin(axis=1), start + grid.argmax(axis=1),
                           np.minimum(start + size - 1, n - 1)])
    keep = np.unique(np.minimum(keep, n - 1))  # sorted: the samples stay in their order
    return x[keep], y[keep]


def _pixel_columns(ax) -> int:
    """At least as many pixel columns as the axes will span in a PNG that `save` writes: its
    share of its (sub)figure's width by its grid cell (the layout only takes margins off
    that), at SAVE_DPI, twice over, so that a figure saved at up to twice that resolution
    still gets one run of samples per column (see `decimate`)."""
    fig = ax.figure  # the axes' own (sub)figure
    width = fig.bbox.width / fig.dpi  # inches
    spec = ax.get_subplotspec()
    if spec is not None:
        ratios = spec.get_gridspec().get_width_ratios() or [1.0] * spec.get_gridspec().ncols
        width *= sum(ratios[i] for i in spec.colspan) / sum(ratios)
    return math.ceil(2 * width * SAVE_DPI)


def _series(ax, t, lines: Mapping[str, np.ndarray], ylabel: str, title: str, refs=(), distinct=False) -> None:
    """Time series on one axis. t is one time axis for all lines or one per line (runs of
    different length); per-step arrays, one shorter than t, use its first n samples. refs
    are (value, label) reference lines (targets, limits); `distinct` varies the line style
    so that overlaid runs stay visible where they coincide. Long series are decimated to the
    panel's width (`decimate`)."""
    times = t if isinstance(t, Mapping) else dict.fromkeys(lines, t)
    columns = _pixel_columns(ax)
    for i, (label, y) in enumerate(lines.items()):
        ls = _LINESTYLES[i % len(_LINESTYLES)] if distinct else "-"
        ax.plot(*decimate(times[label][: len(y)], y, columns), label=label, lw=1.2, ls=ls)
    for value, label in refs:
        ax.axhline(value, color="0.35", ls="--", lw=0.9, label=label)
    ax.set(xlabel="time [s]", ylabel=ylabel, title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="best")


def _thrust_panel(ax, t, lines: Mapping[str, np.ndarray], hi: float, lo: Optional[float], title: str,
                  distinct: bool = False, largest: bool = False) -> None:
    """Thruster forces with the limits: the largest forward limit `hi` and, unless `lo` is
    None (for |U|), the largest reverse limit `lo` (negative); `largest` says so in the
    legend when the thrusters' limits differ."""
    word = "largest limit" if largest else "limit"
    if lo is None:
        refs = [(hi, f"{word} {hi:g} N")]
    elif lo == -hi:
        refs = [(hi, f"{word} ±{hi:g} N"), (lo, None)]
    else:
        refs = [(hi, f"{word}s {hi:g} N, {lo:g} N"), (lo, None)]
    _series(ax, t, lines, "thrust [N]", title, refs=refs, distinct=distinct)
    # Thrusters often sit at the limit: keep a band above it free for a one-row legend.
    ax.set_ylim(1.15 * lo if lo is not None else 0.0, 1.5 * hi)
    ncol = min(len(lines) + 1, 5)
    ax.legend(fontsize="small", loc="upper center", ncol=ncol, columnspacing=1.0, handlelength=1.5)


def _limits(layout) -> tuple[float, float]:
    """The largest forward limit and the most negative reverse limit of a layout, N."""
    return float(np.max(layout.forward_max)), -float(np.max(layout.reverse_max))


# Results are recognised by what they hold, not by their class: plotting sits below the
# results layer and imports none of it.
def _is_sweep(x) -> bool:
    """A hauv.MonteCarloResult (or anything shaped like one)."""
    return all(hasattr(x, a) for a in ("run_seeds", "metrics", "factors", "scenario", "controller"))


def _is_capability(x) -> bool:
    """A hauv.Capability (or anything shaped like one)."""
    return all(hasattr(x, a) for a in ("directions_deg", "speed", "speed_failed", "thrusters", "numbers"))


def _heading_deg(run: Run) -> np.ndarray:
    # Unwrapped, so a turn through +-180 deg draws as one line.
    return np.degrees(np.unwrap(run.state[:, 2]))


def _target_heading_deg(run: Run) -> float:
    """The target heading on the same branch (multiple of 360 deg) as the final heading."""
    target, final = run.scenario.target[2], _heading_deg(run)[-1]
    return target + 360.0 * round((final - target) / 360.0)


def _letter_panels(axes) -> None:
    """Prefix the panels' titles with (a), (b), ... in the order given (reading order): one
    letter per panel of the whole figure, so a caption or a reader can name any panel."""
    for letter, ax in zip(string.ascii_lowercase, axes):
        ax.set_title(f"({letter}) {ax.get_title()}")


def _marine_axes(ax, title: str, adjustable: str = "datalim") -> None:
    """Marine-convention axes at equal scale; by default the data limits widen to fill the
    panel rather than the panel shrinking to a sliver ("box" keeps limits set by the caller)."""
    ax.set(xlabel="y east [m]", ylabel="x north [m]", title=title)
    ax.set_aspect("equal", adjustable=adjustable)
    ax.grid(alpha=0.3)


def _current_arrow(ax, run) -> None:
    """The mean current (of `run.scenario`: a Run or a MonteCarloResult) in the lower right
    corner: an arrow toward where it flows, its speed and direction beside it. Both are
    placed in points from the corner, so neither the aspect ratio nor the data limits can
    bend or move them. The arrow is an annotation without text: one with text starts its
    arrow at the text's centre, not at the point given, and so points elsewhere. It turns
    about its middle, so whatever the direction it stays in a circle clear of the label."""
    current = run.scenario.current
    a = np.radians(current.direction_deg)
    # direction_deg is toward, from north (up) to east (right).
    half = 0.5 * CURRENT_ARROW_POINTS * np.array([np.sin(a), np.cos(a)])
    radius = 0.5 * CURRENT_ARROW_POINTS + 6
    corner = OffsetFrom(ax, (1.0, 0.0), unit="points")
    middle = np.array([-radius, radius])
    ax.annotate("", xy=tuple(middle + half), xycoords=corner, xytext=tuple(middle - half), textcoords=corner,
                arrowprops=dict(arrowstyle="->", color="tab:blue", lw=1.5), zorder=5)
    ax.annotate(f"current {current.speed:g} m/s\ntoward {current.direction_deg:g}°",
                xy=(middle[0] - radius, middle[1]), xycoords=corner, ha="right", va="center",
                fontsize="small", color="tab:blue", zorder=5,
                bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8))


def _trajectory(ax, runs: Mapping[str, Run], title: str) -> None:
    """Paths in the horizontal plane with start, target and current arrow (of the first run)."""
    for i, (label, run) in enumerate(runs.items()):
        ax.plot(run.state[:, 1], run.state[:, 0], label=label, lw=1.2, ls=_LINESTYLES[i % len(_LINESTYLES)])
    _start_and_target(ax, [r.scenario for r in runs.values()])
    _current_arrow(ax, next(iter(runs.values())))
    _marine_axes(ax, title)
    ax.legend(fontsize="small", loc="upper left")


def _start_and_target(ax, scenarios) -> None:
    """Start (circle) and target (cross) positions of the scenarios, each distinct point once."""
    for kind, style in (("start", dict(marker="o", mfc="none", mec="k")), ("target", dict(marker="+", ms=14, mew=2))):
        points = np.array(sorted({getattr(s, kind)[:2] for s in scenarios}))
        ax.plot(points[:, 1], points[:, 0], ls="none", color="k", label=kind, **style)


def _hull_poses(run: Run) -> np.ndarray:
    """Indices of the samples at which to draw the hull: the first, then in time order each
    one that has moved HULL_MIN_MOVE or turned HULL_MIN_TURN_DEG from every one chosen
    before, and the last (evenly timed snapshots of a vehicle holding station, which moves
    centimetres, coincide); at most HULL_SNAPSHOTS, evenly thinned."""
    pose = run.state[:, :3]
    finite = np.flatnonzero(np.isfinite(pose).all(axis=1))  # a diverged run may end non-finite
    if finite.size == 0:
        return finite

    def apart(chosen, k, scale: float = 1.0) -> np.ndarray:
        """Whether pose k is far enough from the chosen pose (either may be several)."""
        moved = np.hypot(*(pose[chosen, :2] - pose[k, :2]).T)
        turned = np.abs(np.angle(np.exp(1j * (pose[chosen, 2] - pose[k, 2]))))
        return (moved >= scale * HULL_MIN_MOVE) | (turned >= scale * np.radians(HULL_MIN_TURN_DEG))

    first, last = finite[0], finite[-1]
    chosen = [first]
    # A sample once too close to a chosen one stays rejected (later choices only add
    # conditions), so each choice can strike off, in one array operation, the samples after
    # it that it is too close to; the next one left is the next choice. (A loop over the
    # samples took a quarter of a second for a 60 s run.)
    candidates = finite[1:-1]
    left = apart(first, candidates)
    i = 0
    while (ahead := np.flatnonzero(left[i:])).size:
        i += ahead[0]
        chosen.append(candidates[i])
        i += 1
        left[i:] &= apart(candidates[i - 1], candidates[i:])
    # The final pose replaces only those it nearly covers (within half a step): a turn of
    # three steps would otherwise lose its third hull to the end of the turn.
    if last != first:
        chosen = [first] + [k for k, ok in zip(chosen[1:], apart(chosen[1:], last, 0.5)) if ok] + [last]
    chosen = np.array(chosen)
    return chosen[np.linspace(0, chosen.size - 1, min(chosen.size, HULL_SNAPSHOTS)).round().astype(int)]


def hull_size(layout) -> tuple[float, float]:
    """The (length, width) of the hull drawn for a vehicle with these thrusters, m: the box
    around them, HULL_MARGIN beyond (0.56 x 0.75 m, the paper's hull, for its layout)."""
    xs = np.array([t.x for t in layout.thrusters])
    ys = np.array([t.y for t in layout.thrusters])
    return (float(2 * np.max(np.abs(xs)) + 2 * HULL_MARGIN[0]), float(2 * np.max(np.abs(ys)) + 2 * HULL_MARGIN[1]))


def _draw_hull(ax, x: float, y: float, psi: float, color, size=(HULL_LENGTH, HULL_WIDTH)) -> None:
    """The hull rectangle (length, width = `size`) at (x, y) with heading psi, and a line from
    its centre to the bow."""
    length, width = size
    c, s = np.cos(psi), np.sin(psi)
    bx = np.array([1, 1, -1, -1]) * length / 2
    by = np.array([1, -1, -1, 1]) * width / 2
    north, east = x + c * bx - s * by, y + s * bx + c * by
    ax.add_patch(Polygon(np.column_stack([east, north]), closed=True, fill=False, ec=color, lw=1.3))
    ax.plot([y, y + s * length / 2], [x, x + c * length / 2], color=color, lw=1.3)


# --- panel groups: one per paper figure; each fills one subfigure and returns its panels
# in reading order, for plot_run to letter (same signature, so plot_run can dispatch on the
# name; only the trajectory uses `hull`) ----------------------------------------------------


def _group_current(sf, run: Run, hull: bool) -> list:
    ax_speed, ax_dir, ax_vec = axes = sf.subplots(1, 3)
    vx, vy = run.current[:, 0], run.current[:, 1]
    speed_mean, dir_mean = run.scenario.current.speed, run.scenario.current.direction_deg
    _series(ax_speed, run.t, {"speed": np.hypot(vx, vy)}, "speed [m/s]", "current speed",
            refs=[(speed_mean, f"mean {speed_mean:g} m/s")])
    _series(ax_dir, run.t, {"direction": np.degrees(np.unwrap(np.arctan2(vy, vx)))}, "direction [deg from north]",
            "current direction", refs=[(dir_mean, f"mean {dir_mean:g} deg")])
    _series(ax_vec, run.t, {"$v_x$ (north)": vx, "$v_y$ (east)": vy}, "velocity [m/s]",
            "current velocity, earth frame")
    return list(axes)


def _group_trajectory(sf, run: Run, hull: bool) -> list:
    axes = list(np.atleast_1d(sf.subplots(1, 2 if hull else 1)))
    _trajectory(axes[0], {"path": run}, "2-D trajectory")
    if run.estimate is not None:
        # What the law was given, beside where the vehicle was (sensors and an estimator).
        axes[0].plot(run.estimate[:, 1], run.estimate[:, 0], lw=0.8, ls=":", color="C3", label="estimate")
        axes[0].legend(fontsize="small", loc="upper left")
    if not hull:
        return axes
    ax = axes[1]
    idx = _hull_poses(run)
    norm, cmap = Normalize(run.t[0], run.t[-1]), plt.get_cmap("viridis")
    size = hull_size(run.scenario.thrusters)
    for k in idx:
        _draw_hull(ax, run.state[k, 0], run.state[k, 1], run.state[k, 2], cmap(norm(run.t[k])), size)
    ax.plot(run.state[:, 1], run.state[:, 0], "k-", lw=0.8)
    ax.plot(run.scenario.target[1], run.scenario.target[0], "k+", ms=14, mew=2)
    x_d, y_d, _ = run.scenario.target
    reach = 0.8 * max(size) + np.nanmax(run.position_error())
    ax.set(xlim=(y_d - reach, y_d + reach), ylim=(x_d - reach, x_d + reach))
    _marine_axes(ax, f"hull {size[0]:.2g} x {size[1]:.2g} m at {len(idx)} times (line: bow)", "box")
    sf.colorbar(ScalarMappable(norm, cmap), ax=ax, label="time [s]")
    return axes


def _group_states(sf, run: Run, hull: bool) -> list:
    ax_pos, ax_psi, ax_epos, ax_epsi = axes = sf.subplots(1, 4)
    x_d, y_d, _ = run.scenario.target
    x, y = run.state[:, 0], run.state[:, 1]
    _series(ax_pos, run.t, {"x (north)": x, "y (east)": y}, "position [m]", "position",
            refs=[(x_d, "target")] + ([(y_d, None)] if y_d != x_d else []))
    psi_d = _target_heading_deg(run)
    _series(ax_psi, run.t, {"heading ψ": _heading_deg(run)}, "heading [deg]", "heading",
            refs=[(psi_d, f"target {psi_d:g} deg")])
    _series(ax_epos, run.t, {"$x_d - x$": x_d - x, "$y_d - y$": y_d - y, "distance": run.position_error()},
            "error [m]", "position error")
    # The heading panel shows the turn; at its scale the residual error (tenths of a degree)
    # is a flat line, so this one zooms in as plot_comparison does.
    _series(ax_epsi, run.t, {"$ψ_d - ψ$": run.heading_error_deg()}, "error [deg]",
            "heading error, zoomed after the turn")
    ax_epsi.set_ylim(*_zoom_after_turn([run]))
    return list(axes)


def _mark_failures(axes, scenario) -> None:
    """A vertical line at each of the scenario's failures, labelled with its thruster."""
    for f in scenario.faults:
        for ax in axes:
            ax.axvline(f.at, color="firebrick", ls="-.", lw=0.9, alpha=0.8)
        axes[0].annotate(f"thruster {f.thruster} fails", (f.at, 0.0), xycoords=("data", "axes fraction"),
                         xytext=(3, 4), textcoords="offset points", fontsize="small", color="firebrick")


def _own_limits(ax, layout, lines) -> None:
    """Each thruster's own limits, dotted in its line's colour, where they differ."""
    fwd, rev = layout.forward_max, layout.reverse_max
    if np.all(fwd == fwd[0]) and np.all(rev == rev[0]):
        return  # the panel's one limit line says it all
    for line, f, r in zip(lines, fwd, rev):
        for value in (f, -r):
            ax.axhline(value, color=line.get_color(), ls=":", lw=1.0)


def _group_forces(sf, run: Run, hull: bool) -> list:
    ax_f, ax_n, ax_u = axes = sf.subplots(1, 3)
    _series(ax_f, run.t, {"X (surge)": run.tau[:, 0], "Y (sway)": run.tau[:, 1]}, "force [N]",
            "commanded force")
    _series(ax_n, run.t, {"N (yaw)": run.tau[:, 2]}, "moment [N m]", "commanded moment")
    hi, lo = _limits(run.scenario.thrusters)
    n, lay = run.thrust.shape[1], run.scenario.thrusters
    differ = not (np.all(lay.forward_max == lay.forward_max[0]) and np.all(lay.reverse_max == lay.reverse_max[0]))
    _thrust_panel(ax_u, run.t, {f"$U_{i}$": run.thrust_actual[:, i] for i in range(n)},
                  hi, lo, "thruster forces (index from 0)", largest=differ)
    _own_limits(ax_u, run.scenario.thrusters, ax_u.get_lines()[:n])
    _mark_failures(list(axes), run.scenario)
    return list(axes)


_GROUPS = {
    "current": ("Ocean current (cf. paper Fig. 5)", 1.0, _group_current),
    "trajectory": ("Trajectory in the horizontal plane (cf. paper Fig. 6)", 1.5, _group_trajectory),
    "states": ("States and errors (cf. paper Fig. 7)", 1.0, _group_states),
    "forces": ("Control inputs and thruster forces (cf. paper Fig. 8)", 1.0, _group_forces),
}


def _describe(run: Run) -> str:
    kind = type(run.controller).__name__
    return f"{kind}, allocation {run.allocation!r}, seed {run.seed}" + (" (DIVERGED)" if run.diverged else "")


def plot_run(run: Run, hull: bool = True, title: Optional[str] = None,
             panels: Sequence[str] = PANEL_GROUPS, *, fig=None, ax=None):
    """A figure of one run: any of the panel groups "current" (Fig. 5), "trajectory"
    (Fig. 6; with `hull`, the hull drawn at several times), "states" (Fig. 7) and
    "forces" (Fig. 8), stacked in the order given.

    Parameters
    ----------
    run : hauv.Run
    hull : bool, default True
        Draw the vehicle's hull at several times beside its path.
    title : str, optional
        The figure's title (default: the controller, allocation and seed).
    panels : sequence of str, default PANEL_GROUPS
        The panel groups, in order.
    fig : matplotlib Figure or SubFigure, optional
        An empty figure to draw into (default: a new one).
    ax : matplotlib Axes, optional
        Draw only the path in the horizontal plane, into this axes.

    Returns
    -------
    matplotlib.figure.Figure or SubFigure
        The figure drawn into (with `ax`, the axes' figure).
    """
    if ax is not None:
        if fig is not None:
            raise HauvTypeError("give either ax= or fig=, not both")
        ax = _one_axes(ax, None, (0, 0))
        _trajectory(ax, {"path": run}, title or f"2-D trajectory: {_describe(run)}")
        return ax.figure
    if isinstance(panels, (str, bytes)):
        raise HauvTypeError(f"panels must be a sequence of group names, e.g. ({panels!r},), got a string")
    unknown = [p for p in panels if p not in _GROUPS]
    if unknown or not panels:
        raise ParameterError(f"unknown panel group(s) {unknown}; allowed: {', '.join(PANEL_GROUPS)}")
    heights = [_GROUPS[p][1] for p in panels]
    fig = _canvas(fig, (17, 3.9 * sum(heights) + 0.5))
    subfigs = np.atleast_1d(fig.subfigures(len(panels), 1, height_ratios=heights))
    lettered = []
    for sf, name in zip(subfigs, panels):
        heading, _, draw = _GROUPS[name]
        lettered += draw(sf, run, hull)
        sf.suptitle(heading, fontweight="bold")
    _letter_panels(lettered)
    fig.suptitle(title or f"Station keeping: {_describe(run)}", fontsize="x-large")
    return fig


@_figure_doc
def plot_comparison(runs: Mapping[str, Run], title: Optional[str] = None, *, fig=None):
    """Several runs overlaid (e.g. SMC vs PD, clip vs exact allocation): heading with its
    target, 2-D trajectory, position error and the largest thruster force |U| with the limit.

    Parameters
    ----------
    runs : mapping of str to hauv.Run
        Label -> run.
    {figure}
    """
    if not runs:
        raise ParameterError("plot_comparison needs at least one run")
    fig = _canvas(fig, (14, 13))
    ax = fig.subplot_mosaic([["psi", "epsi"], ["xy", "err"], ["u", "u"]], height_ratios=[1, 1.2, 0.8])
    times = {k: r.t for k, r in runs.items()}
    targets = sorted({_target_heading_deg(r) for r in runs.values()})
    _series(ax["psi"], times, {k: _heading_deg(r) for k, r in runs.items()}, "heading [deg]", "heading",
            refs=[(v, f"target {v:g} deg") for v in targets], distinct=True)
    # At the scale of the turn, errors of a few degrees are invisible: show them on their own.
    _series(ax["epsi"], times, {k: r.heading_error_deg() for k, r in runs.items()}, "error [deg]",
            "heading error $ψ_d - ψ$", distinct=True)
    ax["epsi"].set_ylim(*_zoom_after_turn(runs.values()))
    _trajectory(ax["xy"], runs, "2-D trajectory")
    _series(ax["err"], times, {k: r.position_error() for k, r in runs.items()}, "distance from target [m]",
            "position error", distinct=True)
    limit = max(max(-lo, hi) for hi, lo in (_limits(r.scenario.thrusters) for r in runs.values()))
    _thrust_panel(ax["u"], times, {k: np.max(np.abs(r.thrust_actual), axis=1) for k, r in runs.items()},
                  limit, None, "largest thruster force max$_i$ |$U_i$|", distinct=True)
    _letter_panels(ax[k] for k in ("psi", "epsi", "xy", "err", "u"))
    fig.suptitle(title or "Comparison: " + " vs ".join(runs), fontsize="x-large")
    return fig


def _zoom_after_turn(runs: Iterable[Run]) -> tuple[float, float]:
    """y-limits showing the heading error of the runs once the turn is over (the second half
    of each run, as in the metrics), with some room; the turn itself runs off the panel."""
    late = np.concatenate([r.heading_error_deg()[len(r.t) // 2:] for r in runs])
    late = late[np.isfinite(late)]
    reach = 1.5 * max(np.max(np.abs(late)) if late.size else 1.0, 1.0)
    return -reach, reach


# --- Monte Carlo sweeps ------------------------------------------------------------------

_UNITS = {"m": "m", "deg": "deg", "n": "N", "n2s": "N² s"}
_METRIC_WORDS = {"max_heading_error_deg": "max heading error, 2nd half of run"}


def _metric_label(metric: str) -> str:
    """An axis label for a metric name, e.g. "max position error [m]"."""
    stem, _, unit = metric.rpartition("_")
    if unit not in _UNITS:
        stem, unit = metric, None
    words = _METRIC_WORDS.get(metric, stem.replace("_", " "))
    return f"{words} [{_UNITS[unit]}]" if unit else words


def _check_metric(metric: str) -> None:
    if metric not in METRIC_NAMES:
        raise ParameterError(f"unknown metric {metric!r}; allowed: {', '.join(METRIC_NAMES)}")


def _sweep_results(results, what: str) -> dict:
    """Name -> MonteCarloResult; a single result is named after its controller."""
    if _is_sweep(results):
        return {type(results.controller).__name__: results}
    if not results:
        raise ParameterError(f"{what} needs at least one Monte Carlo result")
    return dict(results)


def _completed(result: MonteCarloResult) -> np.ndarray:
    """The runs that went to their end (a diverged or failed run's metrics are NaN)."""
    return result.completed


def _kept(result: MonteCarloResult, metric: str) -> np.ndarray:
    """The metric over the runs that went to their end."""
    return result.metrics[metric][_completed(result)]


def _runs_note(result: MonteCarloResult) -> str:
    diverged = int(np.count_nonzero(result.metrics["diverged"]))
    failed = int(np.count_nonzero(result.metrics["failed"]))
    if not diverged and not failed:
        return f"{result.runs} runs, none diverged"
    lost = ", ".join(f"{k} {what}" for k, what in ((diverged, "diverged"), (failed, "failed by their law")) if k)
    return f"{result.runs - diverged - failed} of {result.runs} runs ({lost}, not shown)"


def _describe_sweep(results: Mapping[str, MonteCarloResult]) -> str:
    first = next(iter(results.values()))
    counts = sorted({r.runs for r in results.values()})
    runs = f"{counts[0]} runs each" if len(counts) == 1 else "runs " + "/".join(map(str, counts))
    return (f"{' vs '.join(results)}, {runs} of {first.scenario.duration:g} s, seed {first.seed}, "
            f"allocation {first.allocation!r}, {first.scenario.uncertainty_text()}")


def _suptitle(fig, text: str, **kwargs) -> None:
    """The figure's title, broken after commas into lines as wide as the figure: a sweep's
    description is longer than a one-panel figure is wide."""
    title = fig.suptitle(text, **kwargs)
    width = 0.97 * fig.bbox.width
    lines = []
    for piece in text.split(", "):
        if lines:
            title.set_text(f"{lines[-1]}, {piece}")
            if title.get_window_extent().width <= width:
                lines[-1] += f", {piece}"
                continue
            lines[-1] += ","
        lines.append(piece)
    title.set_text("\n".join(lines))


def _shared_bins(samples: Sequence[np.ndarray]) -> tuple[np.ndarray, bool]:
    """Histogram bin edges common to the samples, and whether they are log-spaced. Log when
    positive data span more than a decade (e.g. SMC next to PD: linear bins would put the
    better controller in one bar); the bins are narrow enough to give each sample about
    sqrt(n) bins over its own range, however far apart the samples lie."""
    samples = [v[np.isfinite(v)] for v in map(np.asarray, samples)]
    values = np.concatenate(samples)
    if values.size == 0:
        return np.linspace(0.0, 1.0, 11), False
    lo, hi = values.min(), values.max()
    if lo == hi:  # every run alike (no uncertainty, constant current): one bar, at a readable scale
        pad = 0.05 * abs(lo) or 0.5
        return np.linspace(lo - pad, hi + pad, 12), False  # 11 bins: the value in the middle one
    log = bool(lo > 0 and hi > 10 * lo)
    f = np.log10 if log else (lambda a: a)
    widths = [np.ptp(f(v)) / np.sqrt(v.size) for v in samples if v.size > 1 and np.ptp(v) > 0]
    total = float(f(hi) - f(lo))
    n = int(np.clip(total / min(widths), 10, 150)) if widths and total > 0 else 10
    if log:
        return np.geomspace(lo, hi, n + 1), True
    return np.histogram_bin_edges(values, bins=n), False


def _distribution_panels(ax_hist, ax_ecdf, results: Mapping[str, MonteCarloResult], metric: str) -> None:
    """Histogram and empirical CDF of one metric, overlaid per controller (diverged runs excluded)."""
    samples = {name: _kept(r, metric) for name, r in results.items()}
    bins, log = _shared_bins(list(samples.values()))
    label = _metric_label(metric)
    for i, (name, v) in enumerate(samples.items()):
        color, ls = f"C{i % 10}", _LINESTYLES[i % len(_LINESTYLES)]
        ax_hist.hist(v, bins=bins, histtype="stepfilled", color=color, alpha=0.25)
        ax_hist.hist(v, bins=bins, histtype="step", color=color, ls=ls, lw=1.5,
                     label=f"{name}: {_runs_note(results[name])}")
        if v.size:
            x = np.sort(v)
            y = np.arange(1, x.size + 1) / x.size
            p50, p95 = np.percentile(v, [50, 95])
            ax_ecdf.step(np.r_[x[0], x], np.r_[0.0, y], where="post", color=color, ls=ls, lw=1.5,
                         label=f"{name}: median {p50:.3g}, p95 {p95:.3g}")
            ax_ecdf.plot([p95], [0.95], "o", color=color, ms=5)
    ax_ecdf.axhline(0.95, color="0.35", ls="--", lw=0.9, label="95 % of runs")
    ax_hist.set(xlabel=label, ylabel="runs per bin", title="histogram")
    ax_hist.yaxis.set_major_locator(MaxNLocator(integer=True))  # a count: no half runs
    ax_ecdf.set(xlabel=label, ylabel="fraction of non-diverged runs ≤ x", title="empirical CDF",
                ylim=(0, 1.02))
    for ax in (ax_hist, ax_ecdf):
        if log:
            ax.set_xscale("log")
            # Decades alone leave most of a narrow sample unlabelled: label 1, 2, 5 x 10^k.
            ax.xaxis.set_major_locator(LogLocator(base=10, subs=(1.0, 2.0, 5.0)))
            ax.xaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.xaxis.set_minor_formatter(NullFormatter())
            ax.set_xlabel(f"{label}, log scale")
        ax.grid(alpha=0.3, which="both" if log else "major")
    ax_hist.legend(fontsize="small", loc="best")
    ax_ecdf.legend(fontsize="small", loc="best")


@_figure_doc
def plot_montecarlo(results: Mapping[str, MonteCarloResult], title: Optional[str] = None, *, fig=None):
    """Distributions over a sweep: histogram and empirical CDF of the max position error
    (a) and of the max heading error after the turn (b), overlaid per controller.
    Diverged runs are left out and counted in the legend.

    Parameters
    ----------
    results : mapping of str to hauv.MonteCarloResult, or one MonteCarloResult
        Label -> result (e.g. a hauv.Comparison).
    {figure}
    """
    results = _sweep_results(results, "plot_montecarlo")
    fig = _canvas(fig, (14, 10))
    axes = fig.subplots(2, 2)
    _distribution_panels(*axes[0], results, "max_position_error_m")
    _distribution_panels(*axes[1], results, "max_heading_error_deg")
    _letter_panels(axes.ravel())
    _suptitle(fig, title or f"Monte Carlo: {_describe_sweep(results)}", fontsize="x-large")
    return fig


MAX_DRAWN_PATHS = 5000


def _watch_circle_panel(ax, legend_ax, name: str, result: MonteCarloResult, color) -> None:
    """One controller's trajectories (kept samples) and its 95th-percentile watch circle;
    the legend goes to `legend_ax` (an empty axes below, so it never hides a path)."""
    ok = _completed(result)
    x_d, y_d, _ = result.scenario.target
    errors = result.metrics["max_position_error_m"][ok]
    reach = float(np.hypot(result.scenario.start[0] - x_d, result.scenario.start[1] - y_d))
    handles = []
    if result.states is None:
        ax.text(0.5, 0.6, "no trajectories kept:\nrun the sweep with keep_every\n(hauv montecarlo --keep-every N)",
                transform=ax.transAxes, ha="center", va="center", color="0.3")
    elif ok.any():
        # Beyond a few thousand paths a figure shows nothing more, only takes minutes to draw:
        # draw an evenly spaced subset (the circles below still use every run).
        drawn = np.flatnonzero(ok)
        drawn = drawn[:: max(1, len(drawn) // MAX_DRAWN_PATHS)]
        paths = result.states[drawn][:, :, [1, 0]]  # (east, north) per sample
        alpha = float(np.clip(30.0 / len(drawn), 0.04, 0.8))
        ax.add_collection(LineCollection(paths, colors=color, linewidths=0.5, alpha=alpha))
        shown = f"{len(drawn)} of {ok.sum()}" if len(drawn) < ok.sum() else f"{ok.sum()}"
        handles.append(Line2D([], [], color=color, lw=1.2,
                              label=f"{shown} paths (a sample every {result.keep_every} steps)"))
        d = np.hypot(paths[..., 1] - x_d, paths[..., 0] - y_d)
        reach = max(reach, float(np.nanmax(d)) if np.isfinite(d).any() else 0.0)
    if errors.size:
        p95, worst = np.percentile(errors, 95), errors.max()
        handles.append(ax.add_patch(Circle((y_d, x_d), p95, fill=False, ec="k", lw=1.8,
                                           label=f"watch circle: 95 % of runs within {p95:.3g} m")))
        handles.append(ax.add_patch(Circle((y_d, x_d), worst, fill=False, ec="0.4", lw=1.0, ls="--",
                                           label=f"worst run: {worst:.3g} m")))
        reach = max(reach, worst)
    _start_and_target(ax, [result.scenario])
    _current_arrow(ax, result)
    reach = 1.25 * reach if reach > 0 else 1.0
    ax.set(xlim=(y_d - reach, y_d + reach), ylim=(x_d - reach, x_d + reach))
    _marine_axes(ax, f"{name}: {_runs_note(result)}", "box")
    markers = [h for h in ax.get_lines() if h.get_label() in ("start", "target")]
    legend_ax.set_axis_off()
    legend_ax.legend(handles=handles + markers, loc="upper center", fontsize="small", ncol=2)


@_figure_doc
def plot_watch_circle(results: Mapping[str, MonteCarloResult], title: Optional[str] = None, *, fig=None):
    """Every run's path in the horizontal plane (from the states kept with `keep_every`;
    without them a note says so), with the watch circle around the target whose radius is
    the 95th percentile of the max position error, and the worst run's. One panel per
    controller, each at its own scale; diverged runs are left out.

    Parameters
    ----------
    results : mapping of str to hauv.MonteCarloResult, or one MonteCarloResult
    {figure}
    """
    results = _sweep_results(results, "plot_watch_circle")
    n = len(results)
    # Constrained layout keeps an equal-aspect panel's labels inside the figure only when the
    # panel's height limits its size: a panel as wide as its column pushed the y label out.
    fig = _canvas(fig, (6.5 * n + 1.0, 8.0))
    axes = fig.subplots(2, n, squeeze=False, height_ratios=[1.0, 0.12])
    for i, (name, res) in enumerate(results.items()):
        _watch_circle_panel(axes[0, i], axes[1, i], name, res, f"C{i % 10}")
    _suptitle(fig, title or f"Watch circle: {_describe_sweep(results)}", fontsize="x-large")
    return fig


def _binned_median(x: np.ndarray, y: np.ndarray, bins: int = 10) -> tuple[np.ndarray, np.ndarray]:
    """Medians of y in equal-width bins of x (bins with fewer than 5 points left out)."""
    edges = np.linspace(x.min(), x.max(), bins + 1)
    which = np.clip(np.digitize(x, edges) - 1, 0, bins - 1)
    centres, medians = [], []
    for b in range(bins):
        sel = y[which == b]
        if sel.size >= 5:
            centres.append(0.5 * (edges[b] + edges[b + 1]))
            medians.append(np.median(sel))
    return np.array(centres), np.array(medians)


def _factor_note(result) -> str:
    """How the sweep's factors were chosen, in words for the figure."""
    sc = result.scenario
    if getattr(result, "designed", False) or sc.factors is not None:
        return "factors given (a design, or fixed)"
    u = set(sc.uncertainty_ranges)
    if len(u) == 1:
        (u,) = u
        return f"factor uniform on [{1 - u:g}, {1 + u:g}]"
    return "factor j uniform on [1 - u_j, 1 + u_j]"


@_figure_doc
def plot_error_vs_factors(result: MonteCarloResult, metric: str = "max_position_error_m",
                          title: Optional[str] = None, *, fig=None):
    """The metric of every run against each of the plant's 13 uncertainty factors (the
    multiplier of that parameter, FACTOR_NAMES order), one small panel per factor, with
    the binned median and the correlation coefficient r. Diverged runs are left out of the
    scatter and marked as red ticks at the factor values they had.

    Parameters
    ----------
    result : hauv.MonteCarloResult
    metric : str, default "max_position_error_m"
        One of hauv.METRIC_NAMES.
    {figure}
    """
    _check_metric(metric)
    ok, div = _completed(result), result.metrics["diverged"]
    y = result.metrics[metric][ok]
    rows, cols = 3, 5
    fig = _canvas(fig, (17, 10))
    axes = fig.subplots(rows, cols, sharey=True)
    flat = axes.ravel()
    alpha = float(np.clip(150.0 / max(y.size, 1), 0.25, 0.8))
    for j, (ax, name) in enumerate(zip(flat, FACTOR_NAMES)):
        x = result.factors[ok, j]
        ax.scatter(x, y, s=3, alpha=alpha, color="C0", linewidths=0, label="one run")
        # A factor that does not vary (zero range, or fixed) says so rather than show no r.
        r_text = "   (the same in every run)" if x.size and np.ptp(x) == 0 else ""
        if y.size > 2 and np.ptp(x) > 0 and np.ptp(y) > 0:
            r_text = f"   r = {np.corrcoef(x, y)[0, 1]:+.2f}"
            ax.plot(*_binned_median(x, y), "k-", lw=1.3, label="median in 10 bins")
        if div.any():
            ax.plot(result.factors[div, j], np.full(div.sum(), 0.97), "|", color="red", ms=8,
                    transform=ax.get_xaxis_transform(), label="diverged run")
        ax.set_title(name + r_text, fontsize="medium")
        ax.set_xlabel("factor (× nominal)", fontsize="small")
        ax.grid(alpha=0.3)
    for ax in axes[:, 0]:
        ax.set_ylabel(_metric_label(metric))
    legend_ax = flat[len(FACTOR_NAMES)]
    handles, labels = flat[0].get_legend_handles_labels()
    for ax in flat[len(FACTOR_NAMES):]:
        ax.set_axis_off()
    legend_ax.legend(handles, labels, loc="upper left", markerscale=3)
    legend_ax.text(0, 0.45, f"{_runs_note(result)}\nplant parameter = nominal × factor,\n{_factor_note(result)};\n"
                            "r: correlation coefficient of metric and factor",
                   transform=legend_ax.transAxes, va="top", fontsize="medium")
    kind = type(result.controller).__name__
    fig.suptitle(title or f"{_metric_label(metric)} against the uncertainty factors: {kind}, "
                          f"{result.runs} runs of {result.scenario.duration:g} s, seed {result.seed}",
                 fontsize="x-large")
    return fig


@_figure_doc
def plot_error_vs_fault(result: MonteCarloResult, metric: str = "max_position_error_m",
                        title: Optional[str] = None, *, fig=None):
    """For a sweep with a random failure per run: the metric against which thruster failed
    (every run as a dot, jittered sideways, with each thruster's median) and against when it
    failed (coloured by the thruster). Diverged runs are marked as red ticks.

    Parameters
    ----------
    result : hauv.MonteCarloResult
        A sweep run with `random_fault=hauv.RandomFault(...)`.
    metric : str, default "max_position_error_m"
    {figure}
    """
    _check_metric(metric)
    if result.fault_thruster is None:
        raise ParameterError("plot_error_vs_fault needs a Monte Carlo run with random_fault=hauv.RandomFault(...)")
    ok, div = _completed(result), result.metrics["diverged"]
    y, which, when = result.metrics[metric], result.fault_thruster, result.fault_at
    n = len(result.scenario.thrusters)
    fig = _canvas(fig, (15, 5.5))
    ax_i, ax_t = fig.subplots(1, 2, sharey=True, width_ratios=[1, 1.6])
    jitter = np.random.default_rng(0).uniform(-0.18, 0.18, size=y.size)  # display only
    for i in range(n):
        sel = ok & (which == i)
        ax_i.scatter(i + jitter[sel], y[sel], s=6, alpha=0.5, color=f"C{i}", linewidths=0)
        ax_t.scatter(when[sel], y[sel], s=6, alpha=0.6, color=f"C{i}", linewidths=0, label=f"thruster {i}")
        if sel.any():
            # Labelled once, on the first thruster any run lost (thruster 0 may have none).
            ax_i.plot([i - 0.3, i + 0.3], [np.median(y[sel])] * 2, "k-", lw=2,
                      label=None if any(line.get_label() == "median" for line in ax_i.get_lines()) else "median")
    if div.any():
        for ax, x in ((ax_i, which[div]), (ax_t, when[div])):
            ax.plot(x, np.full(div.sum(), 0.97), "|", color="red", ms=8, transform=ax.get_xaxis_transform(),
                    label="diverged run")
    ax_i.set(xlabel="failed thruster (index from 0)", ylabel=_metric_label(metric), title="by failed thruster",
             xticks=range(n))
    ax_t.set(xlabel="failure time [s]", title="by failure time")
    _letter_panels((ax_i, ax_t))
    for ax in (ax_i, ax_t):
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", loc="upper right", markerscale=2)
    kind = type(result.controller).__name__
    # What failed on a line (or more) of its own: a mixture of kinds and ranges is long.
    what = textwrap.fill(result.random_fault.label(), 150)
    fig.suptitle(title or f"{_metric_label(metric)} after one thruster failure per run: {kind}, allocation "
                          f"{result.allocation!r}, {result.runs} runs, seed {result.seed}\n{what}", fontsize="large")
    return fig


def _closed(directions_deg: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angles (rad) and values with the first point repeated at the end when the directions
    go round the whole circle at even steps, so that the envelope's outline closes."""
    d = np.asarray(directions_deg, dtype=float)
    theta = np.radians(d)
    if len(d) > 2:
        gaps = np.diff(np.append(np.sort(d % 360.0), d.min() % 360.0 + 360.0))
        if gaps.max() <= 1.5 * np.median(gaps):
            return np.append(theta, theta[0] + 2 * np.pi), np.append(values, values[0])
    return theta, values


def plot_capability(caps: Mapping[str, "Capability"], failures: bool = True, title: Optional[str] = None,
                    marks: Sequence[tuple[float, float, str]] = (), *, ax=None, fig=None):
    """Capability envelopes on a polar plot with the bow up and starboard to the right
    (directions the current flows toward, relative to the bow; radius the current speed
    held, m/s). Each envelope draws its intact envelope (solid) and worst single failure
    (dashed, shaded); with `failures` and one envelope, each thruster's failure too (thin).

    Parameters
    ----------
    caps : mapping of str to hauv.Capability
        Label -> envelope.
    failures : bool, default True
        With one envelope, draw each thruster's failure.
    title : str, optional
    marks : sequence of (direction_deg, speed, label)
        Points to mark, e.g. a scenario's current.
    ax : matplotlib polar Axes, optional
        The axes to draw into (its title and legend then go on the axes).
    fig : matplotlib Figure or SubFigure, optional
        An empty figure to draw into (default: a new one).

    Returns
    -------
    matplotlib.figure.Figure or SubFigure
        The figure drawn into (with `ax`, the axes' figure).
    """
    if not isinstance(caps, Mapping) or not all(_is_capability(c) for c in caps.values()):
        raise HauvTypeError(f"caps must map labels to hauv.Capability, got {type(caps).__name__}")
    if not caps:
        raise ParameterError("caps is empty: plot_capability needs at least one envelope")
    failures = flag("failures", failures)
    if isinstance(marks, (str, bytes)) or not all(isinstance(m, (tuple, list)) and len(m) == 3 for m in marks):
        raise HauvTypeError("marks must be a sequence of (direction_deg, speed, label) triples")
    marks = [(real("marks direction", d), real("marks speed", v), str(t)) for d, v, t in marks]
    own = ax is not None
    ax = _one_axes(ax, fig, (7.5, 7.0), "polar")
    fig = ax.figure
    ax.set_theta_zero_location("N")  # the bow
    ax.set_theta_direction(-1)  # toward starboard, clockwise seen from above
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, (label, cap) in enumerate(caps.items()):
        color = colors[i % len(colors)]
        name = f"{label}: " if len(caps) > 1 else ""
        if failures and len(caps) == 1:
            for k, row in enumerate(cap.speed_failed):
                if not np.all(np.isnan(row)):
                    ax.plot(*_closed(cap.directions_deg, row), lw=1.2, ls=(0, (1, 1.5)),
                            color=colors[(k + 1) % len(colors)], label=f"thruster {k} failed")
        theta, r = _closed(cap.directions_deg, cap.speed)
        ax.plot(theta, r, lw=2.0, color=color, label=f"{name}intact")
        worst = cap.worst_failure
        if not np.all(np.isnan(worst)):
            theta, r = _closed(cap.directions_deg, worst)
            nothing = np.nanmax(worst) <= cap.tolerance
            ax.plot(theta, r, lw=1.6, ls="--", color=color,
                    label=f"{name}worst single failure" + (" (holds none)" if nothing else ""))
            ax.fill(theta, r, color=color, alpha=0.12, lw=0)
    for direction, speed, text in marks:
        ax.plot([np.radians(direction)], [speed], marker="o", ls="none", color="k", ms=5)
        ax.annotate(text, (np.radians(direction), speed), textcoords="offset points", xytext=(6, 4),
                    fontsize="small")
    ax.set_rlabel_position(180 + 22.5)
    ax.set_xticks(np.radians(np.arange(0, 360, 45)))
    ax.set_xticklabels(["bow 0°", "45°", "starboard 90°", "135°", "stern 180°", "225°", "port 270°", "315°"])
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g} m/s"))
    ax.grid(alpha=0.4)
    first = next(iter(caps.values()))
    n = first.numbers
    kind = "static (thrust limits)" if first.method == "static" else "time domain (Monte Carlo)"
    default = (f"Capability envelope, {kind}: current speed held per direction it flows toward\n"
               f"A, B, C, D = {n['A']:.2f}, {n['B']:.2f}, {n['C']:.2f}, {n['D']:.2f} m/s"
               + (f" ({next(iter(caps))})" if len(caps) > 1 else "")
               + (f", margin {first.margin:g}" if first.margin else ""))
    if own:  # the caller's figure may hold other panels: title and legend stay on this one
        ax.set_title(title or default, fontsize="medium", pad=18)
        ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize="small")
        return fig
    # The figure's title, not the panel's: one panel needs no letter.
    fig.suptitle(title or default, fontsize="medium")
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=3, fontsize="small")
    return fig


# zlib's fastest level, not PIL's default 6: PNGs a tenth larger, packed in two thirds of
# the time (0.1 s of the largest figure's).
PNG_OPTIONS = {"compress_level": 1}


def _png(path) -> bool:
    """Whether `path` names a .png file (not a file object, nor another format)."""
    name = os.fspath(path) if isinstance(path, (str, os.PathLike)) else None
    return isinstance(name, str) and name.lower().endswith(".png")


def _write_png(pixels: np.ndarray, path) -> None:
    """An RGBA image as a PNG, as the Agg canvas writes one (the same bytes)."""
    matplotlib.image.imsave(path, pixels, format="png", origin="upper", dpi=SAVE_DPI, pil_kwargs=PNG_OPTIONS)


def _title_stays(ax) -> bool:
    """Whether matplotlib's search for a place for the axes' title, above whatever sits on
    top of the axes, can move it only for a y offset text ("1e6" above the y axis): a plain
    axes with its x ticks and label below, no inset axes, only a centre title, at y = 1 and
    padded upward (a title padded down, into the axes, is one the search lifts above them).
    The pad is read from matplotlib's offset transform; where that is not there, the search
    runs."""
    return (ax.name == "rectilinear" and ax.xaxis.get_ticks_position() not in ("top", "unknown")
            and ax.xaxis.get_label_position() != "top" and not ax.child_axes
            and not ax.get_title("left") and not ax.get_title("right") and ax.title.get_position()[1] == 1.0
            and getattr(getattr(ax, "titleOffsetTrans", None), "_t", (0.0, -1.0))[1] >= 0)


def _y_offset(ax) -> str:
    """The offset text the axes' y ticks call for, at the axes' size before the layout."""
    formatter = ax.yaxis.get_major_formatter()
    formatter.set_locs(ax.yaxis.get_majorticklocs())  # the draw sets them again, as it finds them
    return formatter.get_offset()


def _offset_shown(axes) -> bool:
    return any(ax.yaxis.offsetText.get_visible() and ax.yaxis.offsetText.get_text() for ax in axes)


def _draw(fig) -> None:
    """fig.canvas.draw(), to the same pixels, without matplotlib's search for a place for each
    title where the search can only leave it where it is.

    Why: the search runs at every layout pass and every draw of every axes, and measures the
    axes' ticks and tick labels each time to place the y axis' offset text; it was a fifth of
    a figure's draw (0.36 s of the 2.15 s of `hauv simulate`'s figure, 0.4 s of the 3.3 s of
    `hauv reproduce`'s eight figures made and drawn).
    Where every axes of the figure is plain (`_title_stays`) and no y axis calls for an
    offset text, its titles are held at y = 1 (matplotlib's own switch for a title placed
    by hand) while it is drawn. Should an offset text show all the same (the ticks of the
    laid-out axes asking for one where those before the layout did not), the figure is
    drawn again with the search, which keeps the title clear of it."""
    axes = fig.get_axes()
    hold = (bool(axes) and all(hasattr(ax, "_autotitlepos") and _title_stays(ax) for ax in axes)
            and not any(map(_y_offset, axes)))
    if not hold:
        fig.canvas.draw()
        return
    before = [ax._autotitlepos for ax in axes]
    for ax in axes:
        ax._autotitlepos = False
    try:
        fig.canvas.draw()
    finally:
        for ax, auto in zip(axes, before):
            ax._autotitlepos = auto
    if _offset_shown(axes):
        fig.canvas.draw()


def save(fig: plt.Figure, path) -> None:
    """Write the figure as a PNG (120 dpi) and close it."""
    png = _png(path)
    try:
        if png and type(fig.canvas) is FigureCanvasAgg:
            # savefig lays a constrained figure out in a draw of its own (every artist drawn
            # with the renderer turned off) before the draw that renders; the Agg canvas's
            # draw lays out and renders in one, to the same pixels. Only on the plain Agg
            # canvas (the command line's): a window's canvas keeps savefig, which minds its
            # screen's pixel ratio.
            fig.set_dpi(SAVE_DPI)
            _draw(fig)
            _write_png(np.asarray(fig.canvas.buffer_rgba()), path)
        else:
            fig.savefig(path, dpi=SAVE_DPI, **({"pil_kwargs": PNG_OPTIONS} if png else {}))
    finally:
        plt.close(fig)


# The figures save_all's workers draw: set before they are forked, so each inherits the
# functions and the results they draw from, and none is pickled.
_JOBS: list = []


def _save_job(i: int):
    path, make = _JOBS[i]
    save(make(), path)
    return path


def _hide(sf) -> None:
    """Leave a subfigure out of the drawing: hidden, and its axes too, which the layout then
    passes over (it lays the other subfigures out as before: their margins are their own)."""
    sf.set_visible(False)
    for ax in sf.axes:
        ax.set_visible(False)
    for child in sf.subfigs:
        _hide(child)


def _draw_part(part: int, parts: int):
    """One of `parts` workers' share of the one figure in _JOBS: the figure made whole, then
    drawn with only its share of the top-level subfigures shown. Part 0 returns the whole
    image (with the figure's own title), the others [(rows, columns, pixels)] of each of
    their subfigures. A figure of fewer subfigures than parts is saved whole by part 0
    ("saved"), the others return None."""
    path, make = _JOBS[0]
    fig = make()
    try:
        subfigs = list(fig.subfigs)
        if len(subfigs) < parts or type(fig.canvas) is not FigureCanvasAgg or not _png(path):
            if part == 0:
                save(fig, path)
                return "saved"
            return None
        share = subfigs[part * len(subfigs) // parts:(part + 1) * len(subfigs) // parts]
        for sf in subfigs:
            if sf not in share:
                _hide(sf)
        fig.set_dpi(SAVE_DPI)
        _draw(fig)
        pixels = np.asarray(fig.canvas.buffer_rgba())
        if part == 0:
            return pixels.copy()
        height, boxes = pixels.shape[0], []
        for sf in share:
            b = sf.bbox  # pixels from the lower left corner; image rows run from the top
            rows, cols = slice(height - round(b.y1), height - round(b.y0)), slice(round(b.x0), round(b.x1))
            boxes.append((rows, cols, pixels[rows, cols].copy()))
        return boxes
    finally:
        plt.close(fig)


def _start_worker() -> None:
    """A forked worker's set-up: Ctrl-C is for the command's process, which then ends the
    workers (leaving the pool); and what the worker inherits (the results drawn, the
    modules) is moved out of the garbage collector's sight. Drawing makes objects by the
    thousand, and each full collection would otherwise walk the inherited ones too (and
    copy their pages, which it writes to): 3-4 % of a figure's time."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    gc.freeze()


def _fork_context():
    """The multiprocessing context to draw figures in parallel in, or None to draw them here:
    forked workers only, so that they inherit what they draw (results of any size, lambdas);
    not on macOS, whose system libraries are not safe to fork, nor with a backend other than
    Agg, whose windows a forked process must not touch; not on one core."""
    import multiprocessing

    if ((os.cpu_count() or 1) < 2 or sys.platform == "darwin" or "fork" not in multiprocessing.get_all_start_methods()
            or matplotlib.get_backend().lower() != "agg"):
        return None
    return multiprocessing.get_context("fork")


def save_all(figures: Mapping[Any, Any], alongside=None, done=None, processes: int = 2):
    """Draw and `save` figures, path -> function returning the figure, in up to `processes`
    worker processes forked from this one, while this process runs `alongside()`, work of
    its own that draws nothing (writing tables, say); returns what `alongside` returns.
    `done(path)` is called as each file is written. Where forking is unsafe or useless (see
    `_fork_context`), the figures are drawn here, in order, and `alongside` runs after them.

    Two cores draw two figures in the time of one. One figure of several subfigures (as
    plot_run draws) is drawn in parts: each worker makes it whole, lays it out whole (the
    same layout), and renders its share of the subfigures; the PNG takes each subfigure's
    pixels from the worker that drew it, the same pixels as one worker's."""
    jobs = list(figures.items())
    context = _fork_context() if jobs and processes > 1 else None
    if context is None:
        for path, make in jobs:
            save(make(), path)
            if done is not None:
                done(path)
        return alongside() if alongside is not None else None
    parts = processes if len(jobs) == 1 else 1
    _JOBS[:] = jobs
    try:
        with context.Pool(min(processes, len(jobs) * parts), initializer=_start_worker) as pool:
            if parts == 1:
                pending = [pool.apply_async(_save_job, (i,), callback=done) for i in range(len(jobs))]
            else:
                pending = [pool.apply_async(_draw_part, (part, parts)) for part in range(parts)]
            result = alongside() if alongside is not None else None
            drawn = [job.get() for job in pending]  # raises here what a worker raised
    finally:
        _JOBS.clear()
    if parts > 1:
        (path, _), (image, *others) = jobs[0], drawn
        if not isinstance(image, str):  # else saved whole
            for boxes in others:
                for rows, cols, pixels in boxes:
                    image[rows, cols] = pixels
            _write_png(image, path)
        if done is not None:
            done(path)
    return result


__all__ = ["plot_run", "plot_comparison", "plot_montecarlo", "plot_watch_circle", "plot_error_vs_factors", "save",
           "save_all", "decimate",
           "plot_capability",
           "PANEL_GROUPS", "HULL_LENGTH", "HULL_WIDTH"]
