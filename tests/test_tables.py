"""The tables the command line writes without pandas (hauv.io.tables) are the files pandas
wrote: run.csv and runs.csv byte for byte DataFrame.to_csv's, runs.parquet read back by
pandas to an equal frame; the Arrow arrays built from buffers (hauv.io._arrow) are those
pyarrow.array makes; and the commands that write them import no pandas."""

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

pd = pytest.importorskip("pandas")
pa = pytest.importorskip("pyarrow")

import hauv  # noqa: E402
from hauv.io._arrow import arrow_array  # noqa: E402
from hauv.io.tables import write_csv, write_parquet  # noqa: E402


@pytest.fixture(scope="module")
def runs():
    """A plain run, one with a failure that diverges (NaN and inf where it blew up) and one
    with sensors and the EKF (more columns, nees)."""
    short = hauv.Scenario(duration=2.0)
    return {
        "plain": hauv.simulate(short, seed=1),
        "estimated": hauv.simulate(short.replace(sensors=hauv.Sensors(), estimator=hauv.Estimator.ekf()), seed=2),
        "diverged": _diverged(),
    }


def _diverged():
    with pytest.warns(RuntimeWarning, match="diverged"):
        run = hauv.simulate(hauv.Scenario(duration=20.0, dt=2.0), hauv.SlidingMode(lam=(50, 50, 50)), "pinv")
    assert run.diverged
    return run


@pytest.mark.parametrize("name", ["plain", "estimated", "diverged"])
def test_run_csv_is_what_pandas_writes(runs, tmp_path, name):
    run = runs[name]
    write_csv(tmp_path / "ours.csv", run._columns())
    run.to_pandas().to_csv(tmp_path / "pandas.csv")
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()
    back = pd.read_csv(tmp_path / "ours.csv", index_col="t_s")
    pd.testing.assert_frame_equal(back, run.to_pandas(), check_exact=True)


@pytest.fixture(scope="module")
def comparison():
    """Two controllers with a random failure per run: strings, integers, uint64 seeds,
    booleans and NaN-free floats in one table."""
    return hauv.compare(hauv.Scenario(duration=2.0), {"smc": hauv.SlidingMode(), "pd": hauv.PD()}, runs=30,
                        seed=5, random_fault=hauv.RandomFault(at=(0.5, 1.5)), progress=False)


def test_runs_csv_and_parquet_are_what_pandas_writes(comparison, tmp_path):
    table = comparison._long_columns(run=True)
    frame = comparison.to_pandas().reset_index()
    assert list(table) == list(frame.columns)
    write_csv(tmp_path / "ours.csv", table)
    frame.to_csv(tmp_path / "pandas.csv", index=False)
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()
    write_parquet(tmp_path / "ours.parquet", table)
    frame.to_parquet(tmp_path / "pandas.parquet", index=False)
    ours = pd.read_parquet(tmp_path / "ours.parquet")
    pd.testing.assert_frame_equal(ours, pd.read_parquet(tmp_path / "pandas.parquet"), check_exact=True)
    pd.testing.assert_frame_equal(ours, frame, check_exact=True)


def test_a_name_that_needs_quoting_is_quoted_as_pandas_does(tmp_path):
    table = {"controller": np.array(['my, "own" law', "smc"], dtype=object), "x": np.array([np.nan, -0.0])}
    write_csv(tmp_path / "ours.csv", table)
    pd.DataFrame(table).to_csv(tmp_path / "pandas.csv", index=False)
    assert (tmp_path / "ours.csv").read_bytes() == (tmp_path / "pandas.csv").read_bytes()


# The spellings that differ between float printers (exponents, the trailing ".0"), and NaN.
EDGES = [np.nan, np.inf, -np.inf, -0.0, 0.0, 100.0, 1e16, 1e15, 123456789012345680.0, 1e-4, 1e-5, 5e-324, 1.7e308]


@given(st.lists(st.one_of(st.sampled_from(EDGES), st.floats(allow_nan=True, allow_infinity=True)), max_size=40))
def test_any_floats_are_spelt_as_pandas_spells_them(tmp_path_factory, values):
    values = np.array(values, dtype=float)
    path = tmp_path_factory.mktemp("floats")
    write_csv(path / "ours.csv", {"v": values, "w": values[::-1].copy()})
    pd.DataFrame({"v": values, "w": values[::-1]}).to_csv(path / "pandas.csv", index=False)
    assert (path / "ours.csv").read_bytes() == (path / "pandas.csv").read_bytes()


def _same_array(ours, theirs) -> None:
    assert ours.type == theirs.type and ours.null_count == theirs.null_count
    # Array.equals takes NaN for unequal to itself; the values' bytes are compared instead.
    assert np.array_equal(ours.to_numpy(zero_copy_only=False), theirs.to_numpy(zero_copy_only=False),
                          equal_nan=ours.type == pa.float64())


_grid = np.arange(12.0).reshape(3, 4)


@pytest.mark.parametrize("values", [
    np.array([1.5, np.nan, -0.0, np.inf, 5e-324]),
    _grid[:, 1],  # a strided column, as a run's state columns are
    np.arange(5), np.arange(4, dtype=np.int32), np.arange(5, dtype=np.uint64) * 2**62,
    np.array([True, False, True, True, False, False, True, False, True]),
    np.array(["smc", "pd", "é ünïcode"], dtype=object), np.array(["a", "bb"]),
    np.array([], dtype=float), np.array([], dtype=object), np.array(["a", None], dtype=object),
], ids=lambda v: f"{v.dtype}[{len(v)}]")
def test_arrow_arrays_from_buffers_are_pyarrows(values):
    _same_array(arrow_array(pa, values), pa.array(values))


def test_the_commands_import_no_pandas(tmp_path):
    """pandas takes longer to import than `hauv simulate --out` takes to run and write its table."""
    code = ("import sys; from hauv.cli import main; "
            f"assert main(['simulate', '--duration', '1', '--out', {str(tmp_path / 's')!r}]) == 0; "
            f"assert main(['montecarlo', '--runs', '8', '--duration', '1', '--no-progress', '--out', "
            f"{str(tmp_path / 'm')!r}]) == 0; "
            "assert 'pandas' not in sys.modules, 'pandas imported'")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
