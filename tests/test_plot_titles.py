"""Figures are drawn without matplotlib's search for a place for each title where it can
only leave the title where it is (hauv.plotting.figures._draw): the same pixels as
matplotlib's own draw for every kind of figure hauv draws, and for figures where the search
does move a title (an offset text under it, a second x axis on top) or cannot run; and the
search is skipped where it can be (it was a fifth of a figure's time)."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.axes  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import hauv  # noqa: E402
from hauv import plotting  # noqa: E402
from hauv.plotting import figures  # noqa: E402


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


@pytest.fixture(scope="module")
def results():
    sc = hauv.Scenario.paper_simulation().replace(duration=4.0)
    run = hauv.simulate(sc, seed=2)
    sweep = hauv.compare(sc, {"smc": hauv.SlidingMode(), "pd": hauv.PD()}, runs=40, seed=1, keep_every=20,
                         progress=False)
    faults = hauv.monte_carlo(sc, runs=40, seed=1, random_fault=hauv.RandomFault(at=(1.0, 3.0)), progress=False)
    return run, sweep, faults


def _pixels(fig, draw) -> np.ndarray:
    fig.set_dpi(figures.SAVE_DPI)
    draw(fig)
    return np.asarray(fig.canvas.buffer_rgba()).copy()


def _same_as_matplotlib(make) -> None:
    ours = _pixels(make(), figures._draw)
    theirs = _pixels(make(), lambda fig: fig.canvas.draw())
    assert ours.shape == theirs.shape and np.array_equal(ours, theirs)


KINDS = {
    "run": lambda r: plotting.plot_run(r[0]),
    "run without hull": lambda r: plotting.plot_run(r[0], hull=False, panels=("trajectory", "forces")),
    "comparison": lambda r: plotting.plot_comparison({"smc": r[0], "again": r[0]}),
    "montecarlo": lambda r: plotting.plot_montecarlo(r[1]),
    "watch circle": lambda r: plotting.plot_watch_circle(r[1]),
    "error vs factors": lambda r: plotting.plot_error_vs_factors(r[1]["smc"]),
    "error vs fault": lambda r: plotting.plot_error_vs_fault(r[2]),
    "capability (polar: searched)": lambda r: plotting.plot_capability(
        {"exact": hauv.capability(directions_deg=range(0, 360, 30))}),
}


@pytest.mark.parametrize("kind", KINDS)
def test_every_kind_of_figure_is_drawn_to_matplotlibs_pixels(results, kind):
    _same_as_matplotlib(lambda: KINDS[kind](results))


def _offset_under_the_title():
    """A y axis whose ticks need an offset text ("+1e6") and a title wide enough to meet it:
    matplotlib lifts the title above it."""
    fig, ax = plt.subplots(figsize=(3, 2), layout="constrained")
    ax.plot([0, 1], [1e6, 1e6 + 1e-3])
    ax.set_title("a title as wide as the whole of its panel, and wider")
    return fig


def _second_x_axis_on_top():
    fig, ax = plt.subplots(figsize=(4, 3), layout="constrained")
    ax.plot([0, 1], [0, 1])
    ax.twiny().set_xlabel("on top")
    ax.set_title("above the top axis")
    return fig


def _title_padded_into_the_axes():
    fig, ax = plt.subplots(figsize=(4, 3))
    ax.plot([0, 1], [0, 1])
    ax.set_title("padded down", pad=-20)
    return fig


@pytest.mark.parametrize("make", [_offset_under_the_title, _second_x_axis_on_top, _title_padded_into_the_axes],
                         ids=["offset text", "twiny", "negative pad"])
def test_where_the_search_moves_a_title_it_still_runs(make):
    fig = make()
    fig.canvas.draw()
    assert fig.axes[0].title.get_position()[1] > 1.0  # matplotlib moved it: the case is real
    _same_as_matplotlib(make)


def test_a_run_figure_with_an_offset_text_is_drawn_as_matplotlib_draws_it(results):
    def make():
        fig = plotting.plot_run(results[0])
        ax = fig.axes[0]
        ax.plot(ax.get_lines()[0].get_xdata(), 1e6 + 1e-3 * ax.get_lines()[0].get_ydata())
        ax.set_title("(a) a title as wide as the whole of its panel, and wider, and wider still")
        return fig

    fig = make()
    fig.canvas.draw()
    assert fig.axes[0].yaxis.offsetText.get_text()
    _same_as_matplotlib(make)


def test_an_offset_text_the_ticks_before_the_layout_did_not_foresee_has_the_title_searched(monkeypatch):
    """The second draw keeps the title clear of the offset text, as matplotlib places it."""
    monkeypatch.setattr(figures, "_y_offset", lambda ax: "")
    fig = _offset_under_the_title()
    figures._draw(fig)
    title, offset = fig.axes[0].title, fig.axes[0].yaxis.offsetText
    renderer = fig.canvas.get_renderer()
    assert offset.get_text() and title.get_position()[1] > 1.0
    assert title.get_window_extent(renderer).y0 >= offset.get_window_extent(renderer).y1 - 1


def test_the_search_is_skipped_for_hauvs_figures(results, monkeypatch):
    searched = []
    search = matplotlib.axes.Axes._update_title_position

    def spy(ax, renderer):
        if ax._autotitlepos is None or ax._autotitlepos:
            searched.append(ax)
        return search(ax, renderer)

    monkeypatch.setattr(matplotlib.axes.Axes, "_update_title_position", spy)
    fig = plotting.plot_run(results[0])
    figures._draw(fig)
    assert searched == []
    assert all(ax._autotitlepos is not False for ax in fig.axes)  # as it was, after the draw
