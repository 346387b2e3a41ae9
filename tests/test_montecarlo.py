"""Monte Carlo sweeps: determinism whatever the path, statistics of the draws, divergence
handling, Ctrl-C and the Dask backend."""

import _thread
import threading
import time

import numpy as np
import pytest

import hauv

SHORT = hauv.Scenario(duration=5.0)


def same(a: hauv.MonteCarloResult, b: hauv.MonteCarloResult) -> bool:
    return (
        all(np.array_equal(a.metrics[k], b.metrics[k], equal_nan=k != "diverged") for k in a.metrics)
        and np.array_equal(a.factors, b.factors)
        and np.array_equal(a.run_seeds, b.run_seeds)
    )


@pytest.fixture(scope="module")
def sweep():
    return hauv.monte_carlo(SHORT, runs=64, seed=11, threads=2, progress=False)


def test_thread_count_does_not_change_results(sweep):
    one = hauv.monte_carlo(SHORT, runs=64, seed=11, threads=1, progress=False)
    assert same(one, sweep)


def test_run_i_is_simulate_with_its_seed(sweep):
    assert sweep.run_seeds.dtype == np.uint64
    for i in (0, 17, 63):
        run = hauv.simulate(SHORT, seed=int(sweep.run_seeds[i]))
        np.testing.assert_array_equal(run.factors, sweep.factors[i])
        for name in hauv.METRIC_NAMES:
            assert run.metrics[name] == sweep.metrics[name][i], name
        assert int(sweep.run_seeds[i]) == hauv.run_seed(11, i)


def test_seeds_give_different_independent_runs(sweep):
    other = hauv.monte_carlo(SHORT, runs=64, seed=12, progress=False)
    assert not np.array_equal(other.factors, sweep.factors)
    assert len(set(sweep.run_seeds.tolist())) == 64
    # Runs within a sweep differ from each other too.
    assert len(set(sweep.metrics["max_position_error_m"].tolist())) == 64


def test_no_uncertainty_and_constant_current_makes_every_run_identical():
    sc = SHORT.replace(uncertainty=0.0, current=hauv.Current.constant())
    res = hauv.monte_carlo(sc, runs=16, progress=False)
    for name in hauv.METRIC_NAMES:
        assert np.all(res.metrics[name] == res.metrics[name][0])
    np.testing.assert_array_equal(res.factors, 1.0)


def test_factors_are_uniform_on_the_uncertainty_band():
    """Kolmogorov-Smirnov against U[1 - u, 1 + u] for each factor (fixed seed), and no
    correlation between factors."""
    u = 0.35
    res = hauv.monte_carlo(hauv.Scenario(duration=0.05, uncertainty=u), runs=4000, seed=3, progress=False)
    f = res.factors
    assert f.min() >= 1 - u and f.max() <= 1 + u
    n = len(f)
    critical = 1.628 / np.sqrt(n)  # KS at the 1 % level
    for j in range(f.shape[1]):
        x = np.sort((f[:, j] - (1 - u)) / (2 * u))
        ecdf_hi = np.arange(1, n + 1) / n
        d = max(np.max(ecdf_hi - x), np.max(x - (ecdf_hi - 1 / n)))
        assert d < critical, (hauv.FACTOR_NAMES[j], d)
    corr = np.corrcoef(f.T)
    off = corr[~np.eye(13, dtype=bool)]
    # Each sample correlation is ~N(0, 1/n); 5 sigma keeps the 78 pairs' family-wise
    # false-alarm rate below 1e-4.
    assert np.max(np.abs(off)) < 5 / np.sqrt(n)


def test_diverging_runs_are_marked_and_the_sweep_goes_on():
    # dt = 0.5 s is at the edge of RK4's stability for this plant: light, weakly damped
    # draws blow up, the others survive.
    sc = hauv.Scenario(duration=60.0, dt=0.5, uncertainty=0.6)
    res = hauv.monte_carlo(sc, runs=200, progress=False)
    div = res.metrics["diverged"]
    assert div.dtype == bool and 0 < div.sum() < len(div)
    assert np.all(np.isnan(res.metrics["max_position_error_m"][div]))
    assert np.all(np.isfinite(res.metrics["max_position_error_m"][~div]))
    assert res.summary()["failure_rate"] == pytest.approx(div.mean())
    i = int(np.flatnonzero(div)[0])
    with pytest.warns(RuntimeWarning):
        assert hauv.simulate(sc, seed=int(res.run_seeds[i])).diverged


def test_keep_every_keeps_the_trajectory_samples():
    res = hauv.monte_carlo(SHORT, runs=3, seed=1, keep_every=50, progress=False)
    assert res.states.shape == (3, SHORT.steps // 50 + 1, 6)
    run = hauv.simulate(SHORT, seed=int(res.run_seeds[2]))
    np.testing.assert_array_equal(res.states[2], run.state[::50])


def test_compare_uses_the_same_draws_for_every_controller():
    cmp = hauv.compare(SHORT, {"SMC": hauv.SlidingMode(), "PD": hauv.PD()}, runs=8, seed=5, progress=False)
    np.testing.assert_array_equal(cmp["SMC"].factors, cmp["PD"].factors)
    np.testing.assert_array_equal(cmp["SMC"].run_seeds, cmp["PD"].run_seeds)
    assert not np.array_equal(cmp["SMC"].metrics["max_position_error_m"], cmp["PD"].metrics["max_position_error_m"])
    df = cmp.to_pandas()
    assert len(df) == 16 and set(df.index.get_level_values("controller")) == {"SMC", "PD"}


def test_summary_and_pandas(sweep):
    s = sweep.summary()
    v = sweep.metrics["max_position_error_m"]
    assert s["max_position_error_m"]["p50"] == pytest.approx(np.median(v))
    assert s["max_position_error_m"]["max"] == v.max()
    df = sweep.to_pandas()
    assert len(df) == 64 and "factor_izz" in df.columns and df["run_seed"].dtype == np.uint64


def test_progress_bar_runs(capsys):
    hauv.monte_carlo(SHORT, runs=8, progress=True)
    assert "run" in capsys.readouterr().err


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"runs": 0}, "runs"),
        ({"runs": 10**12}, "runs"),
        ({"threads": 0}, "threads"),
        ({"threads": 10**6}, "threads"),
        ({"keep_every": 0}, "keep_every"),
        ({"runs": 10**7, "keep_every": 1}, "GiB"),
        ({"seed": -3}, "seed"),
    ],
)
def test_bad_arguments_are_named(kwargs, name):
    with pytest.raises(ValueError, match=name):
        hauv.monte_carlo(SHORT, progress=False, **kwargs)


def test_ctrl_c_stops_a_sweep_promptly():
    long = hauv.Scenario(duration=60.0)
    timer = threading.Timer(0.5, _thread.interrupt_main)
    t0 = time.perf_counter()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        hauv.monte_carlo(long, runs=1_000_000, progress=False)  # minutes of work
    timer.cancel()
    assert time.perf_counter() - t0 < 10.0


@pytest.fixture(scope="module")
def dask_client():
    # dask is in the test extra: a missing install must fail here, not skip.
    from dask import distributed

    cluster = distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
    )
    client = distributed.Client(cluster)
    yield client
    client.close()
    cluster.close()


def test_dask_gives_the_local_result(dask_client, sweep):
    remote = hauv.monte_carlo(SHORT, runs=64, seed=11, client=dask_client, chunk_size=10, progress=False)
    assert same(remote, sweep)
    again = hauv.monte_carlo(SHORT, runs=64, seed=11, client=dask_client, progress=True)
    assert same(again, sweep)


def test_result_repr_is_a_short_summary_of_its_percentiles():
    res = hauv.monte_carlo(hauv.Scenario(duration=1.0), runs=6, seed=2, progress=False)
    text, s = repr(res), res.summary()
    assert len(text) < 600 and "array" not in text, text
    assert text.startswith("MonteCarloResult(SlidingMode, allocation 'exact', seed 2: 6 runs of 100 steps, 0 diverged")
    p = s["max_position_error_m"]
    assert f"max position error p50 {p['p50']:.4g} / p95 {p['p95']:.4g} m" in text
    html = res._repr_html_()
    assert html.count("<tr>") == 1 + len(hauv.METRIC_NAMES)
    assert f"<td>{s['max_thrust_n']['max']:.4g}</td><td>N</td>" in html
