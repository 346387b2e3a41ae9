"""Figures of runs in the spirit of the paper's Figs. 5-8, 10 and 11.

Every function returns a matplotlib Figure and never shows it; `save` writes a PNG and
closes it. Plots use marine convention: x north on the vertical axis, y east on the
horizontal one.
"""

from __future__ import annotations

import os
import sys
from typing import Mapping, Optional, Sequence

import matplotlib

# Without a display an interactive backend would fail at the first figure; Agg renders
# to files. An explicit MPLBACKEND is left alone.
if sys.platform.startswith("linux") and not (
    os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY") or os.environ.get("MPLBACKEND")
):
    matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.cm import ScalarMappable  # noqa: E402
from matplotlib.colors import Normalize  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from .simulation import Run  # noqa: E402

HULL_LENGTH = 0.56  # m, along body x (paper: 560 x 750 mm hull)
HULL_WIDTH = 0.75  # m, along body y
HULL_SNAPSHOTS = 8
PANEL_GROUPS = ("current", "trajectory", "states", "forces")
_LINESTYLES = ("-", "--", ":", "-.")


# --- small drawing helpers, each used by several panels -------------------------------


def _series(ax, t, lines: Mapping[str, np.ndarray], ylabel: str, title: str, refs=(), distinct=False) -> None:
    """Time series on one axis. t is one time axis for all lines or one per line (runs of
    different length); per-step arrays, one shorter than t, use its first n samples. refs
    are (value, label) reference lines (targets, limits); `distinct` varies the line style
    so that overlaid runs stay visible where they coincide."""
    times = t if isinstance(t, Mapping) else dict.fromkeys(lines, t)
    for i, (label, y) in enumerate(lines.items()):
        ls = _LINESTYLES[i % len(_LINESTYLES)] if distinct else "-"
        ax.plot(times[label][: len(y)], y, label=label, lw=1.2, ls=ls)
    for value, label in refs:
        ax.axhline(value, color="0.35", ls="--", lw=0.9, label=label)
    ax.set(xlabel="time [s]", ylabel=ylabel, title=title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small", loc="best")


def _thrust_panel(ax, t, lines: Mapping[str, np.ndarray], limit: float, title: str, symmetric: bool = True,
                  distinct: bool = False) -> None:
    """Thruster forces with the limit; `symmetric` draws +-limit, else only +limit (for |U|)."""
    refs = [(limit, f"limit ±{limit:g} N"), (-limit, None)] if symmetric else [(limit, f"limit {limit:g} N")]
    _series(ax, t, lines, "thrust [N]", title, refs=refs, distinct=distinct)
    # Thrusters often sit at the limit: keep a band above it free for a one-row legend.
    ax.set_ylim(-1.15 * limit if symmetric else 0.0, 1.5 * limit)
    ax.legend(fontsize="small", loc="upper center", ncol=len(lines) + 1, columnspacing=1.0, handlelength=1.5)


def _heading_deg(run: Run) -> np.ndarray:
    # Unwrapped, so a turn through +-180 deg draws as one line.
    return np.degrees(np.unwrap(run.state[:, 2]))


def _target_heading_deg(run: Run) -> float:
    """The target heading on the same branch (multiple of 360 deg) as the final heading."""
    target, final = run.scenario.target[2], _heading_deg(run)[-1]
    return target + 360.0 * round((final - target) / 360.0)


def _marine_axes(ax, title: str, adjustable: str = "datalim") -> None:
    """Marine-convention axes at equal scale; by default the data limits widen to fill the
    panel rather than the panel shrinking to a sliver ("box" keeps limits set by the caller)."""
    ax.set(xlabel="y east [m]", ylabel="x north [m]", title=title)
    ax.set_aspect("equal", adjustable=adjustable)
    ax.grid(alpha=0.3)


def _current_arrow(ax, run: Run) -> None:
    """The mean current's direction, drawn in screen units so the aspect ratio cannot bend it."""
    a = np.radians(run.scenario.current.direction_deg)
    ax.annotate(
        f"current {run.scenario.current.speed:g} m/s",
        xy=(0.93, 0.1), xycoords="axes fraction",
        xytext=(-40 * np.sin(a), -40 * np.cos(a)), textcoords="offset points",
        ha="right", va="center", fontsize="small", color="tab:blue", zorder=5,
        bbox=dict(boxstyle="round,pad=0.2", fc="white", ec="none", alpha=0.8),
        arrowprops=dict(arrowstyle="->", color="tab:blue", lw=1.5),
    )


def _trajectory(ax, runs: Mapping[str, Run], title: str) -> None:
    """Paths in the horizontal plane with start, target and current arrow (of the first run)."""
    for i, (label, run) in enumerate(runs.items()):
        ax.plot(run.state[:, 1], run.state[:, 0], label=label, lw=1.2, ls=_LINESTYLES[i % len(_LINESTYLES)])
    for kind, style in (("start", dict(marker="o", mfc="none", mec="k")), ("target", dict(marker="+", ms=14, mew=2))):
        points = np.array(sorted({getattr(r.scenario, kind)[:2] for r in runs.values()}))
        ax.plot(points[:, 1], points[:, 0], ls="none", color="k", label=kind, **style)
    _current_arrow(ax, next(iter(runs.values())))
    _marine_axes(ax, title)
    ax.legend(fontsize="small", loc="upper left")


def _draw_hull(ax, x: float, y: float, psi: float, color) -> None:
    """The hull rectangle at (x, y) with heading psi, and a line from its centre to the bow."""
    c, s = np.cos(psi), np.sin(psi)
    bx = np.array([1, 1, -1, -1]) * HULL_LENGTH / 2
    by = np.array([1, -1, -1, 1]) * HULL_WIDTH / 2
    north, east = x + c * bx - s * by, y + s * bx + c * by
    ax.add_patch(Polygon(np.column_stack([east, north]), closed=True, fill=False, ec=color, lw=1.3))
    ax.plot([y, y + s * HULL_LENGTH / 2], [x, x + c * HULL_LENGTH / 2], color=color, lw=1.3)


# --- panel groups: one per paper figure; each fills one subfigure (same signature, so
# plot_run can dispatch on the name; only the trajectory uses `hull`) -------------------


def _group_current(sf, run: Run, hull: bool) -> None:
    ax_speed, ax_dir, ax_vec = sf.subplots(1, 3)
    vx, vy = run.current[:, 0], run.current[:, 1]
    speed_mean, dir_mean = run.scenario.current.speed, run.scenario.current.direction_deg
    _series(ax_speed, run.t, {"speed": np.hypot(vx, vy)}, "speed [m/s]", "(a) current speed",
            refs=[(speed_mean, f"mean {speed_mean:g} m/s")])
    _series(ax_dir, run.t, {"direction": np.degrees(np.unwrap(np.arctan2(vy, vx)))}, "direction [deg from north]",
            "(a) current direction", refs=[(dir_mean, f"mean {dir_mean:g} deg")])
    _series(ax_vec, run.t, {"$v_x$ (north)": vx, "$v_y$ (east)": vy}, "velocity [m/s]",
            "(b) current velocity, earth frame")


def _group_trajectory(sf, run: Run, hull: bool) -> None:
    axes = np.atleast_1d(sf.subplots(1, 2 if hull else 1))
    _trajectory(axes[0], {"path": run}, "(a) 2-D trajectory")
    if not hull:
        return
    ax = axes[1]
    idx = np.linspace(0, len(run.t) - 1, HULL_SNAPSHOTS).round().astype(int)
    norm, cmap = Normalize(run.t[0], run.t[-1]), plt.get_cmap("viridis")
    for k in idx:
        _draw_hull(ax, run.state[k, 0], run.state[k, 1], run.state[k, 2], cmap(norm(run.t[k])))
    ax.plot(run.state[:, 1], run.state[:, 0], "k-", lw=0.8)
    ax.plot(run.scenario.target[1], run.scenario.target[0], "k+", ms=14, mew=2)
    x_d, y_d, _ = run.scenario.target
    reach = 0.6 + np.nanmax(run.position_error())
    ax.set(xlim=(y_d - reach, y_d + reach), ylim=(x_d - reach, x_d + reach))
    _marine_axes(ax, f"(b) hull {HULL_LENGTH:g} x {HULL_WIDTH:g} m at {HULL_SNAPSHOTS} times (line: bow)", "box")
    sf.colorbar(ScalarMappable(norm, cmap), ax=ax, label="time [s]")


def _group_states(sf, run: Run, hull: bool) -> None:
    ax_pos, ax_psi, ax_epos, ax_epsi = sf.subplots(1, 4)
    x_d, y_d, _ = run.scenario.target
    x, y = run.state[:, 0], run.state[:, 1]
    _series(ax_pos, run.t, {"x (north)": x, "y (east)": y}, "position [m]", "(a) position",
            refs=[(x_d, "target")] + ([(y_d, None)] if y_d != x_d else []))
    psi_d = _target_heading_deg(run)
    _series(ax_psi, run.t, {"heading ψ": _heading_deg(run)}, "heading [deg]", "(a) heading",
            refs=[(psi_d, f"target {psi_d:g} deg")])
    _series(ax_epos, run.t, {"$x_d - x$": x_d - x, "$y_d - y$": y_d - y, "distance": run.position_error()},
            "error [m]", "(b) position error")
    _series(ax_epsi, run.t, {"$ψ_d - ψ$": run.heading_error_deg()}, "error [deg]", "(b) heading error")


def _group_forces(sf, run: Run, hull: bool) -> None:
    ax_f, ax_n, ax_u = sf.subplots(1, 3)
    _series(ax_f, run.t, {"X (surge)": run.tau[:, 0], "Y (sway)": run.tau[:, 1]}, "force [N]",
            "(a) commanded force")
    _series(ax_n, run.t, {"N (yaw)": run.tau[:, 2]}, "moment [N m]", "(a) commanded moment")
    _thrust_panel(ax_u, run.t, {f"$U_{i + 1}$": run.thrust[:, i] for i in range(4)},
                  run.scenario.thrusters.limit, "(b) thruster forces")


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
             panels: Sequence[str] = PANEL_GROUPS) -> plt.Figure:
    """A figure of one run: any of the panel groups "current" (Fig. 5), "trajectory"
    (Fig. 6; with `hull`, the hull drawn at several times), "states" (Fig. 7) and
    "forces" (Fig. 8), stacked in the order given."""
    unknown = [p for p in panels if p not in _GROUPS]
    if unknown or not panels:
        raise ValueError(f"unknown panel group(s) {unknown}; allowed: {', '.join(PANEL_GROUPS)}")
    heights = [_GROUPS[p][1] for p in panels]
    fig = plt.figure(figsize=(17, 3.9 * sum(heights) + 0.5), layout="constrained")
    subfigs = np.atleast_1d(fig.subfigures(len(panels), 1, height_ratios=heights))
    for sf, name in zip(subfigs, panels):
        heading, _, draw = _GROUPS[name]
        draw(sf, run, hull)
        sf.suptitle(heading, fontweight="bold")
    fig.suptitle(title or f"Station keeping: {_describe(run)}", fontsize="x-large")
    return fig


def plot_comparison(runs: Mapping[str, Run], title: Optional[str] = None) -> plt.Figure:
    """Several runs overlaid (e.g. SMC vs PD, clip vs exact allocation): heading with its
    target, 2-D trajectory, position error and the largest thruster force |U| with the limit."""
    if not runs:
        raise ValueError("plot_comparison needs at least one run")
    fig, ax = plt.subplot_mosaic([["psi", "epsi"], ["xy", "err"], ["u", "u"]], figsize=(14, 13),
                                 layout="constrained", height_ratios=[1, 1.2, 0.8])
    times = {k: r.t for k, r in runs.items()}
    targets = sorted({_target_heading_deg(r) for r in runs.values()})
    _series(ax["psi"], times, {k: _heading_deg(r) for k, r in runs.items()}, "heading [deg]", "(a) heading",
            refs=[(v, f"target {v:g} deg") for v in targets], distinct=True)
    # At the scale of the turn, errors of a few degrees are invisible: show them on their own.
    _series(ax["epsi"], times, {k: r.heading_error_deg() for k, r in runs.items()}, "error [deg]",
            "(a) heading error $ψ_d - ψ$", distinct=True)
    ax["epsi"].set_ylim(*_zoom_after_turn(runs))
    _trajectory(ax["xy"], runs, "(b) 2-D trajectory")
    _series(ax["err"], times, {k: r.position_error() for k, r in runs.items()}, "distance from target [m]",
            "(b) position error", distinct=True)
    limit = max(r.scenario.thrusters.limit for r in runs.values())
    _thrust_panel(ax["u"], times, {k: np.max(np.abs(r.thrust), axis=1) for k, r in runs.items()},
                  limit, "(c) largest thruster force max$_i$ |$U_i$|", symmetric=False, distinct=True)
    fig.suptitle(title or "Comparison: " + " vs ".join(runs), fontsize="x-large")
    return fig


def _zoom_after_turn(runs: Mapping[str, Run]) -> tuple[float, float]:
    """y-limits showing the heading error once the turn is over (the second half of each run,
    as in the metrics), with some room; the turn itself runs off the top of the panel."""
    late = np.concatenate([r.heading_error_deg()[len(r.t) // 2:] for r in runs.values()])
    late = late[np.isfinite(late)]
    reach = 1.5 * max(np.max(np.abs(late)) if late.size else 1.0, 1.0)
    return -reach, reach


def save(fig: plt.Figure, path) -> None:
    """Write the figure as a PNG (120 dpi) and close it."""
    try:
        fig.savefig(path, dpi=120)
    finally:
        plt.close(fig)


__all__ = ["plot_run", "plot_comparison", "save", "PANEL_GROUPS", "HULL_LENGTH", "HULL_WIDTH"]
