"""Excursion grows with detection delay (issue 22 part 3): hauv.study.detection_delay runs
one failure at several delays on the same draws, and its figure."""

import matplotlib
import numpy as np
import pytest

import hauv
from hauv.errors import HauvTypeError, ParameterError

matplotlib.use("Agg")

DELAYS = (0.0, 0.5, 2.0, None)


@pytest.fixture(scope="module")
def study():
    sc = hauv.Scenario.paper_simulation().replace(duration=35.0)
    return hauv.study.detection_delay(sc, thruster=3, at=20.0, delays=DELAYS, runs=100, seed=0)


def test_the_excursion_does_not_shrink_with_the_delay(study):
    p = study.percentiles("max_position_error_m", (50, 95))
    assert p.shape == (len(DELAYS), 2)
    assert (np.diff(p, axis=0) >= 0.0).all(), p
    # Never learnt costs clearly more than learnt at once, in the median and in the tail.
    assert p[-1, 0] > 1.1 * p[0, 0] and p[-1, 1] > 2.0 * p[0, 1]


def test_each_delay_is_a_sweep_on_the_same_draws(study):
    assert [r.scenario.faults[0].known_after for r in study.results] == list(DELAYS)
    for r in study.results[1:]:
        np.testing.assert_array_equal(r.factors, study.results[0].factors)
    # A delay's sweep is hauv.monte_carlo of that failure.
    again = hauv.monte_carlo(study.results[2].scenario, runs=100, seed=0, progress=False)
    np.testing.assert_array_equal(again.metrics["max_position_error_m"], study.values()[2])
    assert study.labels() == ["0", "0.5", "2", "never"]


def test_the_figure_has_one_line_per_statistic_and_says_what_it_shows(study):
    fig = study.plot(percentiles=(50, 95))
    ax = fig.axes[0]
    lines = [line for line in ax.get_lines() if not line.get_label().startswith("_")]
    assert [line.get_label() for line in lines] == ["p50 over 100 runs", "p95 over 100 runs"]
    for line, j in zip(lines, (0, 1)):
        np.testing.assert_array_equal(line.get_ydata(), study.percentiles()[:, j])
    x = lines[0].get_xdata()
    assert list(x[:-1]) == [0.0, 0.5, 2.0] and x[-1] > 2.0  # "never" past the longest delay
    assert [t.get_text() for t in ax.get_xticklabels()] == ["0", "0.5", "2", "never"]
    assert ax.get_xlabel() == "delay before the allocator knows of the failure (s)"
    assert ax.get_ylabel() == "max position error (m)"
    assert ax.get_yscale() == "log"
    assert "thruster 3 dead at 20 s" in fig.get_suptitle()
    three = hauv.plotting.plot_excursion_vs_delay(study, "unallocated_impulse_ns", (5, 50, 95))
    assert len([ln for ln in three.axes[0].get_lines() if not ln.get_label().startswith("_")]) == 3
    assert three.axes[0].get_ylabel() == "unallocated impulse (N s)"
    matplotlib.pyplot.close("all")


def test_wrong_input_names_the_parameter(study):
    sc = hauv.Scenario(duration=2.0)
    for kwargs, error, word in [
        (dict(delays=(0.0, -1.0), at=1.0), ParameterError, "delays[1]"),
        (dict(delays=(0.5, 0.5), at=1.0), ParameterError, "delays"),
        (dict(delays=(), at=1.0), ParameterError, "delays"),
        (dict(delays="never", at=1.0), HauvTypeError, "delays"),
        (dict(delays=(float("inf"),), at=1.0), ParameterError, "delays[0]"),
        (dict(at=2.0), ParameterError, "at"),
        (dict(at=1.0, runs=0), ParameterError, "runs"),
        (dict(at=1.0, thruster=9), ParameterError, "thruster"),
    ]:
        with pytest.raises(error, match=word.replace("[", r"\[")):
            hauv.study.detection_delay(sc, **kwargs)
    with pytest.raises(ParameterError, match="scenario"):
        hauv.study.detection_delay(sc.replace(faults=(hauv.ThrusterFault(0, at=1.0),)), at=1.0)
    with pytest.raises(HauvTypeError, match="scenario"):
        hauv.study.detection_delay("paper", at=1.0)
    with pytest.raises(ParameterError, match="percentiles"):
        study.percentiles(percentiles=(150,))
    with pytest.raises(hauv.errors.ChoiceError, match="metric"):
        study.values("energy_wh")
