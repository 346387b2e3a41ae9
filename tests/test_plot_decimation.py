"""Long series are decimated for drawing (hauv.plotting.figures.decimate) without changing
what a reader sees: every run of samples keeps its first, last, lowest and highest sample,
the result is never longer than asked and short series pass through; and the figures' lines,
read back from matplotlib, span what the full series spans."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

import hauv  # noqa: E402
from hauv import plotting  # noqa: E402
from hauv.plotting.figures import decimate  # noqa: E402


@pytest.fixture(autouse=True)
def close_figures():
    yield
    plt.close("all")


def _series(kind: str, n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "random walk":
        return np.cumsum(rng.normal(size=n))
    if kind == "noise":
        return rng.normal(size=n)
    if kind == "spikes":  # flat but for single-sample spikes either way: the extremes to lose
        y = np.zeros(n)
        y[rng.choice(n, size=max(1, n // 97), replace=False)] = rng.choice([-5.0, 7.0], size=max(1, n // 97))
        return y
    if kind == "steps":  # long plateaus: many equal minima and maxima in a run
        return np.repeat(rng.integers(0, 3, size=-(-n // 50)), 50)[:n].astype(float)
    raise ValueError(kind)


KINDS = ("random walk", "noise", "spikes", "steps")


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("n, buckets", [(6001, 100), (10_007, 333), (401, 100), (1000, 1), (9001, 1680)])
def test_every_run_of_samples_keeps_its_extremes_and_ends(kind, n, buckets):
    y = _series(kind, n)
    x = np.arange(n) * 0.01
    xd, yd = decimate(x, y, buckets)
    kept = np.rint(xd / 0.01).astype(int)  # which samples were kept
    # Samples of the series, in their order, each once; the series' first and last among them.
    assert np.all(np.diff(kept) > 0)
    np.testing.assert_array_equal(yd, y[kept])
    assert kept[0] == 0 and kept[-1] == n - 1
    # Runs of ceil(n / buckets) samples: each keeps its first, last, min and max.
    size = -(-n // buckets)
    for start in range(0, n, size):
        stop = min(start + size, n)
        inside = yd[(kept >= start) & (kept < stop)]
        assert inside.max() == y[start:stop].max() and inside.min() == y[start:stop].min(), start
        assert start in kept and stop - 1 in kept
    assert yd.max() == y.max() and yd.min() == y.min()


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("buckets", [1, 2, 3, 7, 100, 1499])
@pytest.mark.parametrize("n", [4 * 1499 + 1, 6001, 9001, 60_001])
def test_never_longer_than_asked(kind, n, buckets):
    xd, yd = decimate(np.arange(n), _series(kind, n), buckets)
    assert len(xd) == len(yd) <= 4 * buckets
    assert len(yd) < n


@pytest.mark.parametrize("n, buckets", [(0, 10), (1, 1), (4, 1), (400, 100), (2000, 500)])
def test_a_short_series_is_drawn_as_it_is(n, buckets):
    x, y = np.arange(n) * 0.5, _series("noise", n)
    xd, yd = decimate(x, y, buckets)
    np.testing.assert_array_equal(xd, x)
    np.testing.assert_array_equal(yd, y)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_a_series_with_a_gap_or_an_overflow_is_drawn_as_it_is(bad):
    """A diverged run's NaN breaks its line where it diverged; decimation must not hide it."""
    y = _series("random walk", 6001)
    y[4000:] = bad
    xd, yd = decimate(np.arange(6001), y, 100)
    assert len(yd) == 6001
    np.testing.assert_array_equal(yd, y)


def _lines(fig, title: str):
    """The lines of the panel titled `title` (after its letter), by label."""
    (ax,) = [ax for ax in fig.axes if ax.get_title().split(") ", 1)[-1] == title]
    return {line.get_label(): line for line in ax.get_lines()}


def test_the_run_figures_lines_span_the_full_series():
    """The default run (6001 samples) in plot_run: its lines are decimated (shorter than the
    series) yet start, end, peak and dip where the series does."""
    run = hauv.simulate(hauv.Scenario.paper_simulation(), seed=0)
    fig = plotting.plot_run(run)
    vx, vy = run.current[:, 0], run.current[:, 1]
    full = {("current speed", "speed"): np.hypot(vx, vy),
            ("current velocity, earth frame", "$v_x$ (north)"): vx,
            ("current velocity, earth frame", "$v_y$ (east)"): vy,
            ("position", "x (north)"): run.state[:, 0],
            ("commanded force", "X (surge)"): run.tau[:, 0],
            ("thruster forces (index from 0)", "$U_2$"): run.thrust_actual[:, 2]}
    for (panel, label), y in full.items():
        line = _lines(fig, panel)[label]
        xd, yd = line.get_xdata(), line.get_ydata()
        t = run.t[: len(y)]
        assert len(yd) < len(y), (panel, label)
        assert yd.max() == y.max() and yd.min() == y.min(), (panel, label)
        assert (xd[0], yd[0], xd[-1], yd[-1]) == (t[0], y[0], t[-1], y[-1]), (panel, label)


def test_the_comparison_figures_lines_span_the_full_series():
    """plot_comparison on the 90 s experiment (9001 samples): every overlaid line keeps the
    extremes of its run; in the half-width panels it is decimated, in the full-width one
    (twice the columns) it is not."""
    sc = hauv.Scenario.paper_experiment()
    runs = {"SMC": hauv.simulate(sc, seed=0), "PD": hauv.simulate(sc, hauv.PD(), seed=0)}
    fig = plotting.plot_comparison(runs)
    for panel, series, decimated in (
            ("position error", lambda r: r.position_error(), True),
            ("heading error $ψ_d - ψ$", lambda r: r.heading_error_deg(), True),
            ("largest thruster force max$_i$ |$U_i$|", lambda r: np.max(np.abs(r.thrust_actual), axis=1), False)):
        lines = _lines(fig, panel)
        for name, run in runs.items():
            y, yd = series(run), lines[name].get_ydata()
            assert (len(yd) < len(y)) == decimated, (panel, name)
            assert yd.max() == y.max() and yd.min() == y.min(), (panel, name)
            assert yd[0] == y[0] and yd[-1] == y[-1], (panel, name)
