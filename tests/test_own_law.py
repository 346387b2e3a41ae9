"""A user's own control law (hauv.Controller in Python, hauv.NativeController compiled) in
every study: it reproduces the built-ins it re-implements, keeps results bit-identical for
any threads and batching, and a law that fails fails its runs, not the sweep."""

from __future__ import annotations

import ctypes
import pickle

import numpy as np
import pytest

import hauv
from hauv.testing import reference

SHORT = hauv.Scenario(duration=10.0)


class Broken(hauv.Controller):
    """PD that goes wrong in a chosen way from time `at` on."""

    def __init__(self, how: str, at: float = 1.0):
        self.how, self.at, self.pd = how, at, reference.PythonPD()

    def force(self, t, state, target, current):
        tau = self.pd.force(t, state, target, current)
        if t < self.at:
            return tau
        if self.how == "raise":
            raise RuntimeError("sensor lost")
        if self.how == "shape":
            return tau[:, :2]
        if self.how == "list":
            return tau.tolist()
        if self.how == "float32":
            return tau.astype(np.float32)
        if self.how == "nan-far":  # only the runs that drifted east of x = 0.05 m
            tau[state[:, 0] > 0.05, 0] = np.nan
            return tau
        raise AssertionError(self.how)


class IntegralPD(hauv.Controller):
    """PD plus an integral of the position error per vehicle: memory set up by reset."""

    def __init__(self, ki=20.0):
        self.ki, self.pd = ki, reference.PythonPD()
        self.z = None

    def reset(self, n, dt):
        self.z, self.dt = np.zeros((n, 3)), dt

    def force(self, t, state, target, current):
        e = target - state[:, :3]
        self.z += e * self.dt
        tau = self.pd.force(t, state, target, current)
        c, s = np.cos(state[:, 2]), np.sin(state[:, 2])
        ix, iy = self.ki * self.z[:, 0], self.ki * self.z[:, 1]
        tau[:, 0] += c * ix + s * iy
        tau[:, 1] += -s * ix + c * iy
        return tau


def test_python_pd_reproduces_the_builtin_over_a_200_run_sweep():
    """The issue's check: trajectories (every 10th state) to 1e-9 m, and the metrics."""
    sc = hauv.Scenario(duration=10.0, start=(1.0, -0.5, 20.0))
    mine = hauv.monte_carlo(sc, runs=200, controller=reference.PythonPD(), keep_every=10, progress=False)
    ref = hauv.monte_carlo(sc, runs=200, controller=hauv.PD(), keep_every=10, progress=False)
    assert mine.states.shape == ref.states.shape == (200, 101, 6)
    assert np.abs(mine.states[..., :2] - ref.states[..., :2]).max() < 1e-9
    assert np.abs(mine.states[..., 2] - ref.states[..., 2]).max() < 1e-9
    np.testing.assert_array_equal(mine.factors, ref.factors)  # the same draws
    np.testing.assert_allclose(mine.metrics["max_position_error_m"], ref.metrics["max_position_error_m"], atol=1e-9)
    assert not mine.metrics["failed"].any() and not mine.failures


def test_a_law_with_a_sign_flipped_does_not_reproduce_it():
    """The check above can fail: PD with Kd's sign flipped is far from hauv.PD."""
    flipped = reference.PythonPD(hauv.PD())
    flipped.kd = -flipped.kd
    a = hauv.simulate(SHORT, controller=flipped)
    b = hauv.simulate(SHORT, controller=hauv.PD())
    assert np.abs(a.state[:, :2] - b.state[:, :2]).max() > 1e-3


def test_results_do_not_depend_on_threads_batches_or_sweep_size():
    """A law with memory: one thread or two, 40 runs or the first 13, and a single simulate
    of a run's seed give the same bits (rows are independent runs)."""
    law = IntegralPD()
    one = hauv.monte_carlo(SHORT, runs=40, controller=law, threads=1, progress=False)
    two = hauv.monte_carlo(SHORT, runs=40, controller=law, threads=2, progress=False)
    part = hauv.monte_carlo(SHORT, runs=13, controller=law, threads=2, progress=False)
    for name in hauv.METRIC_NAMES:
        np.testing.assert_array_equal(one.metrics[name], two.metrics[name])
        np.testing.assert_array_equal(one.metrics[name][:13], part.metrics[name])
    run = hauv.simulate(SHORT, controller=law, seed=int(one.run_seeds[7]))
    assert run.metrics["max_position_error_m"] == one.metrics["max_position_error_m"][7]
    # The integral acts: the law is not plain PD.
    pd = hauv.monte_carlo(SHORT, runs=40, controller=reference.PythonPD(), progress=False)
    assert not np.array_equal(pd.metrics["final_position_error_m"], one.metrics["final_position_error_m"])
    assert law.z is None  # each batch got its own copy; the caller's law is untouched


@pytest.mark.parametrize("how, says", [
    ("raise", "RuntimeError: sensor lost"),
    ("shape", "shape (1, 3), got shape [1, 2]"),
    ("list", "float64 numpy array of shape (1, 3), got list"),
    ("float32", "dtype float32"),
])
def test_a_failing_law_is_a_controller_error_naming_the_run_and_step(how, says):
    with pytest.raises(hauv.ControllerError, match="seed 5 at control step 100 ") as info:
        hauv.simulate(SHORT, controller=Broken(how), seed=5)
    assert says in str(info.value)
    assert isinstance(info.value, ValueError) and isinstance(info.value, hauv.HauvError)


def test_inside_a_sweep_a_failing_law_fails_its_runs_and_the_sweep_goes_on():
    sc = hauv.Scenario(duration=10.0, start=(0.1, 0.0, 0.0), target=(0.0, 0.0, 0.0))
    res = hauv.monte_carlo(sc, runs=30, controller=Broken("nan-far", at=0.0), progress=False)
    failed = res.metrics["failed"]
    # Every run starts at x = 0.1 m, east of 0.05: all fail at their first step.
    assert failed.all() and set(res.failures) == set(range(30))
    assert all(m.startswith("control step 0 (t = 0 s): the law's force for this run is not finite")
               for m in res.failures.values())
    assert np.isnan(res.metrics["max_position_error_m"]).all() and not res.metrics["diverged"].any()
    assert res.failure_rate == 1.0 and res.completed.sum() == 0
    # A law that raises part-way fails every run of the sweep at that step, reported.
    late = hauv.monte_carlo(SHORT, runs=20, controller=Broken("raise", at=2.0), progress=False)
    assert late.metrics["failed"].all()
    assert {m for m in late.failures.values()} == {"control step 200 (t = 2 s): RuntimeError: sensor lost"}


class NanBeyond(hauv.Controller):
    """PD, but NaN for every vehicle east of x = `edge` m."""

    def __init__(self, edge):
        self.edge, self.pd = edge, reference.PythonPD()

    def force(self, t, state, target, current):
        tau = self.pd.force(t, state, target, current)
        tau[state[:, 0] > self.edge] = np.nan
        return tau


def test_only_the_runs_whose_force_is_not_finite_fail_and_where():
    """Half the runs drift east of the edge under PD: exactly those fail, at the first
    control step they are beyond it; the others are PD's runs, in the same batch."""
    sc = hauv.Scenario(duration=8.0)
    ref = hauv.monte_carlo(sc, runs=16, controller=hauv.PD(), keep_every=1, progress=False, threads=1)
    x = ref.states[:, :-1, 0]  # x at each control step
    edge = float(np.median(x.max(axis=1)))
    res = hauv.monte_carlo(sc, runs=16, controller=NanBeyond(edge), progress=False, threads=1)
    beyond = x.max(axis=1) > edge
    assert 0 < beyond.sum() < 16
    np.testing.assert_array_equal(res.metrics["failed"], beyond)
    for i in np.flatnonzero(beyond):
        assert res.failures[int(i)].startswith(f"control step {int(np.argmax(x[i] > edge))} ")
    ok = ~beyond
    np.testing.assert_allclose(res.metrics["max_position_error_m"][ok], ref.metrics["max_position_error_m"][ok],
                               atol=1e-9)


def test_a_chunk_of_a_sweep_names_its_failed_runs_by_their_index_in_the_sweep():
    """What a Dask worker runs (runs start .. start + count of the sweep) names a failed run
    by its index in the whole sweep, so the chunks' failures join into the sweep's."""
    from hauv.engines.montecarlo import _sweep_chunk
    from hauv.engines.simulation import run_spec

    sc = hauv.Scenario(duration=8.0)
    ref = hauv.monte_carlo(sc, runs=16, controller=hauv.PD(), keep_every=1, progress=False, threads=1)
    law = NanBeyond(float(np.median(ref.states[:, :-1, 0].max(axis=1))))
    whole = hauv.monte_carlo(sc, runs=16, controller=law, progress=False, threads=1)
    spec = run_spec(sc, law, "exact", None, None, None)
    chunk = _sweep_chunk(spec, 0, 5, 9, 1, 0)
    assert [i for i, _, _ in chunk["failures"]] == [i for i in sorted(whole.failures) if 5 <= i < 14]
    np.testing.assert_array_equal(chunk["failed"], whole.metrics["failed"][5:14])
    assert len(chunk["failures"]) > 0


class RaiseBeyond(NanBeyond):
    """NanBeyond, but raising for its whole batch as soon as one vehicle is beyond the edge."""

    def force(self, t, state, target, current):
        tau = super().force(t, state, target, current)
        if np.isnan(tau).any():
            raise RuntimeError("beyond the edge")
        return tau


@pytest.mark.parametrize("threads", [1, 2])
def test_a_raise_fails_only_the_runs_that_raise_alone(threads):
    """A raise fails its whole batch; the batch is run again in halves until only the runs
    that raise on their own fail: the same runs, at the same steps, as NaN for their rows,
    and every other run is PD's, to the bit, on any thread count."""
    sc = hauv.Scenario(duration=8.0)
    ref = hauv.monte_carlo(sc, runs=16, controller=hauv.PD(), keep_every=1, progress=False, threads=1)
    edge = float(np.median(ref.states[:, :-1, 0].max(axis=1)))
    nan = hauv.monte_carlo(sc, runs=16, controller=NanBeyond(edge), progress=False, threads=1)
    res = hauv.monte_carlo(sc, runs=16, controller=RaiseBeyond(edge), progress=False, threads=threads)
    np.testing.assert_array_equal(res.metrics["failed"], nan.metrics["failed"])
    assert 0 < res.metrics["failed"].sum() < 16
    for i, message in res.failures.items():
        step = nan.failures[i].split(" (")[0]
        assert message.startswith(step) and message.endswith("RuntimeError: beyond the edge")
    ok = ~res.metrics["failed"]
    py_pd = hauv.monte_carlo(sc, runs=16, controller=reference.PythonPD(), progress=False, threads=1)
    for name in hauv.METRIC_NAMES:
        np.testing.assert_array_equal(res.metrics[name][ok], py_pd.metrics[name][ok], err_msg=name)


class Interrupting(hauv.Controller):
    """PD that raises `kind` (KeyboardInterrupt, SystemExit) at t = 0.5 s."""

    def __init__(self, kind):
        self.kind, self.pd = kind, reference.PythonPD()

    def force(self, t, state, target, current):
        if self.kind is not None and t >= 0.5:
            raise self.kind()
        return self.pd.force(t, state, target, current)


@pytest.mark.parametrize("kind", [KeyboardInterrupt, SystemExit])
def test_ctrl_c_inside_a_law_stops_the_run_and_is_raised_again(kind):
    law = Interrupting(kind)
    with pytest.raises(kind):
        hauv.simulate(SHORT, controller=law, seed=1)
    with pytest.raises(kind):
        hauv.monte_carlo(SHORT, runs=20, controller=law, progress=False, threads=2)
    law.kind = None  # the same law, no longer interrupting, runs as PD
    assert hauv.simulate(SHORT, controller=law, seed=1).metrics["max_position_error_m"] >= 0



def test_compare_runs_an_own_law_on_the_builtins_draws():
    cmp = hauv.compare(SHORT, {"mine": reference.PythonPD(), "pd": hauv.PD(), "smc": hauv.SlidingMode()},
                       runs=16, progress=False)
    np.testing.assert_array_equal(cmp["mine"].factors, cmp["smc"].factors)
    np.testing.assert_allclose(cmp["mine"].metrics["rms_position_error_m"], cmp["pd"].metrics["rms_position_error_m"],
                               atol=1e-9)


def test_capability_simulates_an_own_law_like_the_builtin():
    kw = dict(method="simulate", directions_deg=[0.0, 90.0], runs=2, duration=10.0, tolerance=0.05, failed=None,
              max_speed=1.0)
    mine = hauv.capability(controller=reference.PythonPD(), **kw)
    ref = hauv.capability(controller=hauv.PD(), **kw)
    np.testing.assert_array_equal(mine.speed, ref.speed)  # the same bisection, run by run
    assert np.all(ref.speed > 0)


def test_a_controller_without_force_says_so():
    with pytest.raises(hauv.ControllerError, match="NotImplementedError: Controller must implement force"):
        hauv.simulate(SHORT, controller=hauv.Controller())


def test_own_laws_are_refused_where_a_builtin_is_needed_and_other_kinds_everywhere():
    run = hauv.simulate(hauv.Scenario(duration=1.0), controller=reference.PythonPD())
    with pytest.raises(hauv.HauvTypeError, match="files record built-in laws only"):
        run.save("never.parquet")
    with pytest.raises(hauv.HauvTypeError, match="a hauv.Controller subclass or a hauv.NativeController"):
        hauv.simulate(SHORT, controller=lambda t, x, g, c: x[:, :3])


def test_a_python_law_pickles_for_dask_and_a_native_one_says_it_cannot():
    law = reference.PythonPD()
    spec = pickle.loads(pickle.dumps(law._spec()))
    x = np.array([[0.3, -0.2, 0.1, 0.0, 0.1, 0.0]])
    got = spec.evaluate(0.0, x, np.zeros((1, 3)), np.zeros((1, 2)), 0.01)
    np.testing.assert_allclose(got[0], hauv.PD().force(x[0]), atol=1e-12)


# --- native laws -----------------------------------------------------------------------

numba = pytest.importorskip("numba")


def test_numba_pd_and_smc_reproduce_the_builtins_over_sweeps():
    sc = hauv.Scenario(duration=10.0, start=(1.0, -0.5, 20.0))
    for native, builtin in ((reference.native_pd(), hauv.PD()), (reference.native_sliding_mode(), hauv.SlidingMode())):
        mine = hauv.monte_carlo(sc, runs=100, controller=native, keep_every=10, progress=False)
        ref = hauv.monte_carlo(sc, runs=100, controller=builtin, keep_every=10, progress=False)
        assert np.abs(mine.states[..., :3] - ref.states[..., :3]).max() < 1e-9, builtin
        np.testing.assert_allclose(mine.metrics["max_thrust_n"], ref.metrics["max_thrust_n"], rtol=1e-9)


def test_native_smc_follows_the_builtin_with_feedforward_off_and_other_gains():
    law = hauv.SlidingMode(lam=(3.0, 4.0, 5.0), beta=(2.0, 1.0, 3.0), phi=(0.2, 0.05, 0.1), current_feedforward=False)
    a = hauv.simulate(SHORT, controller=reference.native_sliding_mode(law), seed=3)
    b = hauv.simulate(SHORT, controller=law, seed=3)
    assert np.abs(a.state - b.state).max() < 1e-9
    # And differs from the paper's gains (the gains reach the function).
    c = hauv.simulate(SHORT, controller=reference.native_sliding_mode(), seed=3)
    assert np.abs(a.state - c.state).max() > 1e-3


def _memory_law():
    """Counts its calls in memory[0] per vehicle and fails (returns 7) on the 50th."""
    sig = reference.native_signature()

    @numba.cfunc(sig, nopython=True)
    def law(n, t, state, target, current, memory, tau, user):
        for i in range(n):
            memory[i] += 1.0
            if memory[i] >= 50.0:
                return 7
            for j in range(3):
                tau[3 * i + j] = -100.0 * state[6 * i + j]
        return 0

    return law


def test_native_memory_is_per_run_zeroed_and_a_nonzero_code_fails_the_runs():
    law = hauv.NativeController(_memory_law(), memory=1)
    res = hauv.monte_carlo(SHORT, runs=12, controller=law, progress=False)
    assert res.metrics["failed"].all()
    assert set(res.failures.values()) == {"control step 49 (t = 0.49 s): the native law returned 7 (nonzero: failed)"}
    with pytest.raises(hauv.ControllerError, match="seed 0 at control step 49 "):
        hauv.simulate(SHORT, controller=law)
    # Memory starts at zero for each run: a 0.4 s run never reaches the 50th call.
    ok = hauv.monte_carlo(hauv.Scenario(duration=0.4), runs=12, controller=law, progress=False)
    assert not ok.metrics["failed"].any()


def test_ctypes_pointers_are_checked_and_bare_addresses_need_unsafe():
    cf = reference.native_pd()
    proto = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_int64, ctypes.c_double, *[ctypes.POINTER(ctypes.c_double)] * 5,
                             ctypes.c_void_p)
    ptr = proto(cf.address)
    law = hauv.NativeController(ptr, user_data=cf.user_data)
    a = hauv.simulate(SHORT, controller=law)
    b = hauv.simulate(SHORT, controller=hauv.PD())
    assert np.abs(a.state - b.state).max() < 1e-9
    wrong = ctypes.CFUNCTYPE(ctypes.c_int32, ctypes.c_int64, ctypes.c_double)(cf.address)
    with pytest.raises(hauv.HauvTypeError, match=r"signature .* is int32\(int64, double\)"):
        hauv.NativeController(wrong)
    with pytest.raises(hauv.HauvTypeError, match="unsafe_address=True"):
        hauv.NativeController(cf.address)
    raw = hauv.NativeController(cf.address, user_data=cf.user_data, unsafe_address=True)
    assert np.abs(hauv.simulate(SHORT, controller=raw).state - b.state).max() < 1e-9
    for bad, err in ((True, hauv.HauvTypeError), (0, hauv.ParameterError), ("f", hauv.HauvTypeError)):
        with pytest.raises(err):
            hauv.NativeController(bad, unsafe_address=True)
    with pytest.raises(hauv.HauvTypeError, match="memory"):
        hauv.NativeController(ptr, memory=1.5)
    with pytest.raises(hauv.HauvTypeError, match="cannot be pickled"):
        pickle.dumps(law)
    # Read-only: the kernel holds the function's address and the data's pointer.
    with pytest.raises(AttributeError, match="read-only"):
        law.user_data = None
    assert law.user_data is cf.user_data and law.memory == 0


def test_evaluate_checks_its_rows_and_the_answer():
    from hauv.model.own_law import evaluate

    x = np.array([[0.3, -0.2, 0.1, 0.0, 0.1, 0.0]])
    got = evaluate(reference.native_pd(), 0.0, x, np.zeros((1, 3)), np.zeros((1, 2)))
    np.testing.assert_allclose(got[0], hauv.PD().force(x[0]), atol=1e-12)
    with pytest.raises(hauv.ControllerError, match="not finite for row 0"):
        evaluate(NanBeyond(-1.0), 0.0, x, np.zeros((1, 3)), np.zeros((1, 2)))
    with pytest.raises(hauv.HauvTypeError):
        evaluate(reference.PythonPD(), 0.0, x.astype(bool), np.zeros((1, 3)), np.zeros((1, 2)))
    with pytest.raises(hauv.ShapeError):
        evaluate(reference.PythonPD(), 0.0, x[:, :5], np.zeros((1, 3)), np.zeros((1, 2)))
    with pytest.raises(hauv.ParameterError, match="dt"):
        evaluate(reference.PythonPD(), 0.0, x, np.zeros((1, 3)), np.zeros((1, 2)), dt=0.0)


# --- scenario files and the command line ---------------------------------------------------

LAW_MODULE = '''
import numpy as np
import hauv
from hauv.testing.reference import PythonPD

def damped(kp=(100.0, 100.0, 50.0), kd=(200.0, 200.0, 50.0)):
    return PythonPD(hauv.PD(kp=tuple(kp), kd=tuple(kd)))

not_a_law = 3
'''


@pytest.fixture
def law_file(tmp_path, monkeypatch):
    """A module of laws on sys.path and a scenario file naming one by import path."""
    pkg = tmp_path / "userlaws_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "laws.py").write_text(LAW_MODULE)
    monkeypatch.syspath_prepend(str(tmp_path))
    cfg = tmp_path / "own.toml"
    cfg.write_text('duration = 3.0\ncontroller = "userlaws_pkg.laws:damped"\n'
                   '[controller_args]\nkp = [150.0, 150.0, 60.0]\n')
    return cfg


def test_a_scenario_file_names_a_law_by_import_path_only_when_allowed(law_file):
    with pytest.raises(hauv.ConfigError, match="allow_import=True .*--allow-import"):
        hauv.read_controller(law_file)
    law = hauv.read_controller(law_file, allow_import=True)
    assert isinstance(law, reference.PythonPD) and tuple(law.kp) == (150.0, 150.0, 60.0)
    bad = law_file.with_name("bad.toml")
    for text, says in (('controller = "userlaws_pkg.laws:not_a_law"', "not a class or a function"),
                       ('controller = "userlaws_pkg.laws:nothing"', "cannot be imported"),
                       ('controller = "userlaws_pkg.laws"', "is invalid"),
                       ('controller = "userlaws_pkg.laws:damped"\n[controller_args]\nki = 1.0', "ki")):
        bad.write_text(text)
        with pytest.raises(hauv.HauvError, match=says):
            hauv.read_controller(bad, allow_import=True)
    bad.write_text('[controller]\nkind = "pd"\n[controller_args]\nkp = 1.0\n')
    with pytest.raises(hauv.ConfigError, match="controller_args"):
        hauv.read_controller(bad)


def test_the_cli_runs_a_files_own_law_only_with_allow_import(law_file, tmp_path, capsys):
    from hauv.cli import main

    out = tmp_path / "out"
    assert main(["simulate", "--config", str(law_file), "--out", str(out)]) == 2
    assert "--allow-import" in capsys.readouterr().err
    assert main(["simulate", "--config", str(law_file), "--out", str(out), "--allow-import"]) == 0
    assert "PythonPD" in capsys.readouterr().out
    assert (out / "run.csv").exists() and (out / "run.png").exists() and not (out / "result.parquet").exists()
    mc = tmp_path / "mc"
    assert main(["montecarlo", "--config", str(law_file), "--allow-import", "--runs", "4", "--controller", "pd",
                 "--out", str(mc), "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["montecarlo", "--config", str(law_file), "--allow-import", "--runs", "4",
                 "--out", str(mc), "--no-progress"]) == 0
    assert "PythonPD" in capsys.readouterr().out


class Counting(hauv.Controller):
    """PD that counts its calls, raising `kind` from time `at` on (for every vehicle)."""

    calls = 0

    def __init__(self, at, kind=RuntimeError):
        self.at, self.kind, self.pd = at, kind, reference.PythonPD()

    def force(self, t, state, target, current):
        Counting.calls += 1
        if t >= self.at:
            raise self.kind("no")
        return self.pd.force(t, state, target, current)


def test_a_raise_at_the_first_step_is_not_retried_and_a_late_one_at_most_once_per_run():
    """At the first step every row is the same, so a raise there fails every run at once; a
    raise for every run at step k costs at most 2 runs - 1 batches of k + 1 calls."""
    Counting.calls = 0
    res = hauv.monte_carlo(SHORT, runs=16, controller=Counting(0.0), progress=False, threads=1)
    assert res.metrics["failed"].all() and Counting.calls == 1
    Counting.calls = 0
    res = hauv.monte_carlo(SHORT, runs=16, controller=Counting(0.05), progress=False, threads=1)
    assert res.metrics["failed"].all() and set(res.failures.values()) == {"control step 5 (t = 0.05 s): RuntimeError: no"}
    assert 16 * 6 <= Counting.calls <= (2 * 16 - 1) * 6


def test_ctrl_c_inside_a_rollouts_law_stops_calling_it():
    plant = hauv.Plant(SHORT, vehicles=6, seed=0, threads=1)
    Counting.calls = 0
    with pytest.raises(KeyboardInterrupt):
        plant.rollout(300, Counting(1.0, KeyboardInterrupt))
    assert Counting.calls == 101  # steps 0 to 100, then no more
