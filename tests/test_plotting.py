"""The figures, checked through their matplotlib artists (not pixels): the current arrow's
direction, text inside the figure, panel letters, the zoom on the heading error, integer
histogram counts, the seed in the titles and hull outlines that do not coincide."""

import re
import string
from itertools import combinations
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402
from matplotlib.path import Path as MplPath  # noqa: E402
from matplotlib.text import Annotation  # noqa: E402

import hauv  # noqa: E402
from hauv import plotting  # noqa: E402
from hauv.paper import reproduce  # noqa: E402
from hauv.plotting import PANEL_GROUPS  # noqa: E402

SEED = 3  # not the default 0, so a title cannot name the seed by accident


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def paper_figures(tmp_path_factory):
    """The figures `reproduce` makes, drawn: file name -> Figure (caught at plotting.save and
    plotting.save_all, which then draws them here, in order)."""
    figures = {}

    def save_all(makers, alongside=None, done=None, processes=2):
        for path, make in makers.items():
            figures[Path(path).name] = make()
        return alongside() if alongside is not None else None

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(plotting, "save", lambda fig, path: figures.__setitem__(Path(path).name, fig))
        mp.setattr(plotting, "save_all", save_all)
        reproduce.reproduce(tmp_path_factory.mktemp("reproduce"), seed=SEED, progress=False)
    assert sorted(figures) == sorted(reproduce.FIGURES)  # each once (drawn costliest first)
    for fig in figures.values():
        fig.canvas.draw()
    yield figures
    for fig in figures.values():
        plt.close(fig)


def _inside(inner, outer) -> bool:
    return outer.x0 <= inner.x0 and inner.x1 <= outer.x1 and outer.y0 <= inner.y0 and inner.y1 <= outer.y1


# --- 1. the current arrow -----------------------------------------------------------------


def _short(direction_deg: float) -> hauv.Scenario:
    return hauv.Scenario(duration=1.0, current=hauv.Current.constant(0.5, direction_deg))


def _run_figure(direction_deg):
    return plotting.plot_run(hauv.simulate(_short(direction_deg), seed=0), panels=("trajectory",))


def _comparison_figure(direction_deg):
    scenario = _short(direction_deg)
    return plotting.plot_comparison({"SMC": hauv.simulate(scenario, seed=0),
                                     "PD": hauv.simulate(scenario, hauv.PD(), seed=0)})


def _watch_circle_figure(direction_deg):
    return plotting.plot_watch_circle(hauv.monte_carlo(_short(direction_deg), runs=2, keep_every=10, progress=False))


def _arrow_ends(annotation: Annotation) -> tuple[np.ndarray, np.ndarray]:
    """Start and tip of an annotation's arrow in display coordinates, as drawn: the shaft is
    the first subpath of the arrow's path (the head's strokes follow)."""
    patch = annotation.arrow_patch
    path = patch.get_transform().transform_path(patch.get_path())
    moves = np.flatnonzero(path.codes == MplPath.MOVETO)
    shaft = path.vertices[: moves[1]] if moves.size > 1 else path.vertices
    return shaft[0], shaft[-1]


def _current_arrows(fig):
    """(axes, arrow, label) for every current arrow of the figure."""
    for ax in fig.axes:
        arrows = [t for t in ax.texts if isinstance(t, Annotation) and t.arrow_patch is not None]
        labels = [t for t in ax.texts if t.get_text().startswith("current")]
        if arrows:
            assert len(arrows) == 1 and len(labels) == 1
            yield ax, arrows[0], labels[0]


@pytest.mark.parametrize("make", [_run_figure, _comparison_figure, _watch_circle_figure],
                         ids=["plot_run", "plot_comparison", "plot_watch_circle"])
@pytest.mark.parametrize("direction", [0, 45, 60, 90, 135, 200, 300])
def test_current_arrow_points_where_the_current_flows(make, direction):
    """Marine convention: north up, east right; the direction is toward, clockwise from north.
    So 0 deg points up, 90 deg right, 60 deg right and 30 deg above the horizontal."""
    fig = make(direction)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    found = list(_current_arrows(fig))
    assert found
    for ax, arrow, label in found:
        start, tip = _arrow_ends(arrow)
        east, north = tip - start
        drawn = np.degrees(np.arctan2(east, north))
        assert abs((drawn - direction + 180) % 360 - 180) < 1.0, (drawn, direction)
        assert np.hypot(east, north) > 20  # display pixels: an arrow, not a dot
        # The whole arrow is inside the panel, and clear of its label for every direction.
        box = arrow.arrow_patch.get_window_extent(renderer)
        assert _inside(box, ax.bbox)
        assert not box.overlaps(label.get_window_extent(renderer))
        assert f"toward {direction:g}°" in label.get_text()


# --- 2. the one-controller watch circle keeps its text inside the figure ------------------


@pytest.mark.parametrize("title", [None, "Sweep"], ids=["default title", "short title"])
@pytest.mark.parametrize("controllers", [1, 2])
def test_watch_circle_text_lies_inside_the_figure(controllers, title):
    """The default title is wider than a one-panel figure; with a short one, the panel
    itself was as wide as the figure and pushed its y label out."""
    result = hauv.monte_carlo(hauv.Scenario(duration=2.0), runs=4, keep_every=10, progress=False)
    fig = plotting.plot_watch_circle(result if controllers == 1 else {"SMC": result, "again": result}, title=title)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    panels = [ax for ax in fig.axes if ax.axison]
    assert len(panels) == controllers
    texts = [fig._suptitle] + [t for ax in panels for t in (ax.title, ax.yaxis.label, ax.xaxis.label)]
    for text in texts:
        assert text.get_text()
        assert _inside(text.get_window_extent(renderer), fig.bbox), text.get_text()
    for ax in panels:
        assert _inside(ax.get_tightbbox(renderer), fig.bbox)


# --- 3. panel letters -----------------------------------------------------------------------


def _panel_letters(fig) -> list[str]:
    """The letter of every panel (an axes with a title; a colour bar has none), in order;
    each title has one letter, at its start."""
    titles = [ax.get_title() for ax in fig.axes if ax.get_title()]
    letters = [m.group(1) for t in titles if (m := re.match(r"\(([a-z])\) ", t))]
    assert len(letters) == len(titles), titles
    assert all(len(re.findall(r"\([a-z]\)", t)) == 1 for t in titles), titles
    return letters


@pytest.mark.parametrize("name", reproduce.FIGURES)
def test_paper_figures_letter_their_panels_once_each(paper_figures, name):
    letters = _panel_letters(paper_figures[name])
    assert letters == list(string.ascii_lowercase[: len(letters)])  # unique, in reading order
    # Every paper figure has several panels; the capability envelope is one polar panel.
    assert len(letters) >= 2 or (name.startswith("capability") and len(paper_figures[name].axes) == 1)


def test_a_run_with_every_panel_group_letters_each_panel_once():
    fig = plotting.plot_run(hauv.simulate(hauv.Scenario(duration=2.0), seed=0))
    letters = _panel_letters(fig)
    assert letters == list(string.ascii_lowercase[: len(letters)])
    assert len(letters) == 12  # 3 current + 2 trajectory + 4 states + 3 forces


# --- 4. Fig. 7 zooms on the heading error after the turn ----------------------------------


def test_fig7_heading_error_is_zoomed_on_the_residual(paper_figures):
    fig = paper_figures["fig07_states.png"]
    (ax,) = [ax for ax in fig.axes if "heading error" in ax.get_title()]
    (line,) = ax.get_lines()
    t, error = line.get_xdata(), line.get_ydata()
    late = error[t >= t[-1] / 2]  # after the turn, as the metrics take it
    lo, hi = ax.get_ylim()
    assert lo <= late.min() and late.max() <= hi
    assert hi - lo < 5.0  # deg: the turn starts at 90 deg, the residual is tenths of a degree
    assert np.ptp(error) > 50  # the turn is drawn too, running off the panel


# --- 5. histogram counts are whole runs ---------------------------------------------------


@pytest.mark.parametrize("runs", [3, 6, 40])
def test_histogram_ticks_are_whole_runs(runs):
    result = hauv.monte_carlo(hauv.Scenario(duration=2.0), runs=runs, progress=False)
    fig = plotting.plot_montecarlo(result)
    fig.canvas.draw()
    histograms = [ax for ax in fig.axes if ax.get_ylabel() == "runs per bin"]
    assert len(histograms) == 2
    for ax in histograms:
        ticks = ax.get_yticks()
        assert len(ticks) >= 2
        np.testing.assert_array_equal(ticks, np.round(ticks))


# --- 6. the seed is in every paper figure's title -----------------------------------------


# The static capability envelope draws nothing at random: it has no seed to name.
@pytest.mark.parametrize("name", [f for f in reproduce.FIGURES if not f.startswith("capability")])
def test_paper_figure_titles_name_the_seed(paper_figures, name):
    assert re.search(rf"\bseed {SEED}\b", paper_figures[name]._suptitle.get_text())


# --- 7. hull outlines do not coincide -----------------------------------------------------


def _hull_poses(fig) -> np.ndarray:
    """(north, east, heading rad) of every hull outline drawn, in drawing order, read from
    the polygons: the centre is the corners' mean, the bow the middle of the first edge."""
    (ax,) = [ax for ax in fig.axes if "hull" in ax.get_title()]
    poses = []
    for polygon in (p for p in ax.patches if isinstance(p, Polygon)):
        corners = polygon.get_xy()[:4]  # (east, north); the fifth closes the outline
        centre, bow = corners.mean(axis=0), corners[:2].mean(axis=0)
        east, north = bow - centre
        poses.append((centre[1], centre[0], np.arctan2(east, north)))
    assert f"at {len(poses)} times" in ax.get_title()
    return np.array(poses)


def _check_hulls_apart(poses: np.ndarray, run) -> None:
    assert 2 <= len(poses) <= plotting.HULL_SNAPSHOTS
    np.testing.assert_allclose(poses[0], run.state[0, :3], atol=1e-9)
    np.testing.assert_allclose(poses[-1, :2], run.state[-1, :2], atol=1e-9)
    # The rule: a full step apart from the earlier ones, the last at least half a step.
    for a, b in combinations(poses, 2):
        moved = np.hypot(*(a[:2] - b[:2]))
        turned = np.degrees(abs(np.angle(np.exp(1j * (a[2] - b[2])))))
        assert moved >= plotting.HULL_MIN_MOVE / 2 or turned >= plotting.HULL_MIN_TURN_DEG / 2, (a, b)


def test_fig6_hulls_show_the_turn_without_coinciding(paper_figures):
    sim = hauv.simulate(hauv.Scenario.paper_simulation(), seed=SEED)
    poses = _hull_poses(paper_figures["fig06_trajectory.png"])
    _check_hulls_apart(poses, sim)
    # The vehicle turns 90 deg in place (it moves centimetres): start, two steps, end.
    np.testing.assert_allclose(np.degrees(poses[:, 2]), [0, 30, 60, 90], atol=5)


@pytest.mark.parametrize("case", ["short SMC run", "drifting PD run", "wandering run"])
def test_hulls_are_drawn_only_where_the_vehicle_moved_or_turned(case):
    if case == "short SMC run":  # evenly timed snapshots would pile up after the turn
        run = hauv.simulate(hauv.Scenario.paper_simulation().replace(duration=10.0), seed=0)
    elif case == "drifting PD run":  # over a metre downstream
        run = hauv.simulate(hauv.Scenario.paper_experiment(), hauv.PD(), seed=0)
    else:  # a thruster dead, clipped allocation: metres and spins, more distinct poses than snapshots
        run = hauv.simulate(reproduce.failure_scenario(), allocation="clip", seed=0)
    poses = _hull_poses(plotting.plot_run(run, panels=("trajectory",)))
    _check_hulls_apart(poses, run)
    if case == "wandering run":
        assert len(poses) == plotting.HULL_SNAPSHOTS


def test_capability_plot_has_the_bow_up_starboard_right_and_the_envelopes_data():
    """Read back from the artists: zero at the top, angles clockwise, the intact line is the
    envelope (closed), the legend names every curve."""
    from hauv.plotting import plot_capability

    cap = hauv.capability(directions_deg=np.arange(0, 360, 30.0))
    clip = hauv.capability(directions_deg=np.arange(0, 360, 30.0), allocation="clip")
    fig = plot_capability({"exact": cap}, marks=[(60.0, 0.5, "paper")])
    ax = fig.axes[0]
    assert ax.get_theta_offset() == pytest.approx(np.pi / 2) and ax.get_theta_direction() == -1
    lines = {line.get_label(): line for line in ax.get_lines()}
    theta, r = lines["intact"].get_data()
    np.testing.assert_allclose(theta[:-1], np.radians(cap.directions_deg))
    np.testing.assert_array_equal(r[:-1], cap.speed)
    assert theta[-1] == pytest.approx(2 * np.pi) and r[-1] == r[0]
    np.testing.assert_array_equal(lines["worst single failure"].get_data()[1][:-1], cap.worst_failure)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == [*(f"thruster {i} failed" for i in range(4)), "intact", "worst single failure"]
    plt.close(fig)
    fig = plot_capability({"exact": cap, "clip": clip}, failures=False)
    legend = [t.get_text() for t in fig.legends[0].get_texts()]
    assert legend == ["exact: intact", "exact: worst single failure", "clip: intact", "clip: worst single failure"]
    plt.close(fig)


def test_forces_mark_each_failure_and_each_thrusters_own_limits():
    """Read back from the artists: a vertical line at the failure time in every panel of
    the forces group, and a dotted line at thruster 0's own 60 N limit in its colour."""
    import dataclasses

    t = hauv.ThrusterLayout.paper().thrusters
    lay = hauv.ThrusterLayout.from_thrusters([dataclasses.replace(t[0], forward_max=60.0), *t[1:]])
    sc = hauv.Scenario.paper_simulation().replace(duration=4.0, thrusters=lay,
                                                  faults=(hauv.ThrusterFault(thruster=2, at=1.5),))
    fig = hauv.simulate(sc).plot(panels=("forces",))
    axes = [ax for ax in fig.axes if ax.get_lines()]
    assert len(axes) == 3
    def at(line, values) -> bool:
        return len(line.get_xdata()) == 2 and np.allclose(values(line), [1.5, 1.5])

    for ax in axes:
        assert any(at(line, lambda ln: ln.get_xdata()) for line in ax.get_lines())
    thrust_ax = axes[2]
    u0 = next(line for line in thrust_ax.get_lines() if line.get_label() == "$U_0$")
    own = [line for line in thrust_ax.get_lines() if line.get_linestyle() == ":"
           and len(line.get_ydata()) == 2 and np.allclose(line.get_ydata(), [60.0, 60.0])]
    assert own and own[0].get_color() == u0.get_color()
    assert any("thruster 2 fails" in text.get_text() for text in axes[0].texts)
    assert any("largest limit" in text.get_text() for text in thrust_ax.get_legend().get_texts())
    plt.close(fig)


def test_the_hull_drawn_is_the_vehicle_in_use():
    """The paper's layout gives the paper's 0.56 x 0.75 m hull; a BlueROV2's is the box
    around its own thrusters (read back from the drawn polygons' side lengths)."""
    from hauv.plotting.figures import HULL_MARGIN, hull_size

    assert hull_size(hauv.ThrusterLayout.paper()) == pytest.approx((plotting.HULL_LENGTH, plotting.HULL_WIDTH))
    lay = hauv.ThrusterLayout.bluerov2_heavy()
    xs, ys = np.array([t.x for t in lay.thrusters]), np.array([t.y for t in lay.thrusters])
    want = (2 * np.abs(xs).max() + 2 * HULL_MARGIN[0], 2 * np.abs(ys).max() + 2 * HULL_MARGIN[1])
    sc = hauv.Scenario(duration=3.0, vehicle=hauv.VehicleParams.bluerov2_heavy(), thrusters=lay,
                       current=hauv.Current.constant(0.1, 60.0))
    fig = hauv.simulate(sc).plot(panels=("trajectory",))
    hulls = [p for ax in fig.axes for p in ax.patches if isinstance(p, Polygon)]
    assert hulls
    v = hulls[0].get_xy()[:4]
    sides = sorted(np.hypot(*(v[(i + 1) % 4] - v[i])) for i in range(4))
    np.testing.assert_allclose(sides, sorted([want[0], want[0], want[1], want[1]]), rtol=1e-9)
    plt.close(fig)


# --- figures in the caller's axes -----------------------------------------------------------


@pytest.fixture(scope="module")
def small_results():
    scenario = hauv.Scenario(duration=2.0)
    run = hauv.simulate(scenario, seed=SEED)
    sweep = hauv.monte_carlo(scenario, runs=3, keep_every=20, seed=SEED, progress=False)
    faulty = hauv.monte_carlo(scenario, runs=4, seed=SEED, progress=False,
                              random_fault=hauv.RandomFault(at=(0.5, 1.5)))
    cap = hauv.capability(directions_deg=np.arange(0, 360, 45.0))
    return run, sweep, faulty, cap


def _drawers(run, sweep, faulty, cap):
    """Each public multi-panel function (and result .plot) with its arguments."""
    return {
        "plot_run": lambda **kw: plotting.plot_run(run, **kw),
        "Run.plot": lambda **kw: run.plot(**kw),
        "plot_comparison": lambda **kw: plotting.plot_comparison({"a": run, "b": run}, **kw),
        "plot_montecarlo": lambda **kw: plotting.plot_montecarlo(sweep, **kw),
        "MonteCarloResult.plot": lambda **kw: sweep.plot(**kw),
        "Comparison.plot": lambda **kw: hauv.compare(hauv.Scenario(duration=1.0), {"smc": hauv.SlidingMode(), "pd": hauv.PD()},
                                                     runs=2, progress=False).plot(**kw),
        "plot_watch_circle": lambda **kw: plotting.plot_watch_circle(sweep, **kw),
        "plot_error_vs_factors": lambda **kw: plotting.plot_error_vs_factors(sweep, **kw),
        "plot_error_vs_fault": lambda **kw: plotting.plot_error_vs_fault(faulty, **kw),
        "plot_capability": lambda **kw: plotting.plot_capability({"exact": cap}, **kw),
        "Capability.plot": lambda **kw: cap.plot(**kw),
    }


def test_every_figure_draws_into_the_callers_subfigure_and_makes_none(small_results):
    """Given a subfigure, each function draws its panels there, returns it, and opens no
    figure of its own; the other subfigure stays empty."""
    for name, draw in _drawers(*small_results).items():
        fig = plt.figure(figsize=(20, 12))
        left, right = fig.subfigures(1, 2)
        before = plt.get_fignums()
        out = draw(fig=right)
        assert out is right, name
        assert plt.get_fignums() == before, f"{name} opened a figure of its own"
        drawn = _all_axes(right)
        assert drawn and not _all_axes(left), name
        assert set(fig.axes) == set(drawn), name
        plt.close(fig)


def _all_axes(sf) -> list:
    """The axes of a (sub)figure and of the subfigures inside it."""
    return [*sf.axes, *(ax for child in sf.subfigs for ax in _all_axes(child))]


def test_one_panel_figures_draw_into_the_callers_axes(small_results):
    run, _, _, cap = small_results
    fig = plt.figure()
    ax_xy, ax_other = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2, projection="polar")
    assert run.plot(ax=ax_xy) is fig
    # The path itself, in marine axes: east on the horizontal axis, north on the vertical.
    path = next(line for line in ax_xy.get_lines() if line.get_label() == "path")
    np.testing.assert_array_equal(path.get_xdata(), run.state[:, 1])
    np.testing.assert_array_equal(path.get_ydata(), run.state[:, 0])
    assert cap.plot(ax=ax_other) is fig and len(fig.axes) == 2
    intact = next(line for line in ax_other.get_lines() if line.get_label() == "intact")
    np.testing.assert_array_equal(intact.get_ydata()[:-1], cap.speed)
    assert ax_other.get_legend() is not None and not fig.legends  # on the caller's axes, not its figure


def test_a_figure_that_is_no_canvas_or_already_drawn_on_is_refused(small_results):
    run, _, _, cap = small_results
    with pytest.raises(hauv.HauvTypeError, match="fig must be a matplotlib Figure"):
        run.plot(fig="figure")
    busy = plt.figure()
    busy.add_subplot()
    with pytest.raises(hauv.ParameterError, match="already holds 1 axes"):
        run.plot(fig=busy)
    with pytest.raises(hauv.ParameterError, match="polar"):
        cap.plot(ax=busy.axes[0])
    with pytest.raises(hauv.HauvTypeError, match="either ax= or fig="):
        cap.plot(ax=busy.axes[0], fig=plt.figure())


# --- saving ---------------------------------------------------------------------------------


def _drawn_by_save(tmp_path, name, make) -> bytes:
    path = tmp_path / f"one_{name}"
    plotting.save(make(), path)
    return path.read_bytes()


@pytest.mark.parametrize("processes", [1, 2])
def test_save_all_writes_what_save_writes(tmp_path, small_results, processes):
    """Drawn in forked workers (or here, with one process), each file holds the bytes
    `save` writes, `done` hears of each, and what `alongside` returns comes back."""
    run, sweep, _, _ = small_results
    makers = {"run.png": lambda: plotting.plot_run(run), "ecdf.png": lambda: plotting.plot_montecarlo(sweep),
              "watch.png": lambda: plotting.plot_watch_circle(sweep)}
    done = []
    out = plotting.save_all({tmp_path / name: make for name, make in makers.items()},
                            alongside=lambda: "tables written", done=done.append, processes=processes)
    assert out == "tables written"
    assert sorted(map(str, done)) == sorted(str(tmp_path / name) for name in makers)
    for name, make in makers.items():
        assert (tmp_path / name).read_bytes() == _drawn_by_save(tmp_path, name, make), name


@pytest.mark.parametrize("panels", [PANEL_GROUPS, ("current", "forces"), ("states",)],
                         ids=["four subfigures", "two", "one"])
def test_one_figure_drawn_in_parts_is_the_figure_drawn_whole(tmp_path, panels):
    """One figure of several subfigures is drawn by two workers, each showing half of them
    on the whole figure's layout: the PNG put together from their pixels is, byte for byte,
    the one `save` writes (hiding subfigures moves none of the others). A figure of one
    subfigure is drawn whole."""
    run = hauv.simulate(hauv.Scenario.paper_simulation().replace(duration=5.0), seed=SEED)
    make = lambda: plotting.plot_run(run, panels=panels)  # noqa: E731
    plotting.save_all({tmp_path / "run.png": make}, alongside=lambda: None, processes=2)
    assert (tmp_path / "run.png").read_bytes() == _drawn_by_save(tmp_path, "run.png", make)
