"""Results that last: each result saves to one Parquet file and loads back equal bit for bit;
re-running what the file records gives the same numbers; the command line writes the same
files and takes them as --config; a file that is damaged, of another kind or version, or
edited by hand is refused with a message naming it, never a crash."""

import json
import math

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")

import hauv  # noqa: E402
from hauv.cli import main  # noqa: E402
from hauv.io import apply, check, scenario_table  # noqa: E402

SHORT = hauv.Scenario(duration=1.5)


def _same(a, b) -> None:
    """Equal to the last bit (NaN where NaN)."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    assert a.dtype == b.dtype and a.shape == b.shape
    assert np.array_equal(a.view(np.uint8) if a.dtype.kind == "f" else a, b.view(np.uint8) if b.dtype.kind == "f" else b)


RUN_ARRAYS = ("t", "state", "tau", "thrust", "thrust_actual", "current", "factors")


def _same_run(a, b) -> None:
    for k in RUN_ARRAYS:
        _same(getattr(a, k), getattr(b, k))
    assert a.scenario == b.scenario and a.controller == b.controller
    assert (a.allocation, a.seed, a.diverged) == (b.allocation, b.seed, b.diverged)
    _same(np.array([a.metrics[n] for n in hauv.METRIC_NAMES]), np.array([b.metrics[n] for n in hauv.METRIC_NAMES]))


def _same_sweep(a, b) -> None:
    for k in a.metrics:
        _same(a.metrics[k], b.metrics[k])
    for k in ("run_seeds", "factors", "states", "fault_thruster", "fault_at"):
        if getattr(a, k) is None:
            assert getattr(b, k) is None, k
        else:
            _same(getattr(a, k), getattr(b, k))
    assert (a.scenario, a.controller, a.allocation, a.seed, a.keep_every, a.random_fault) == \
           (b.scenario, b.controller, b.allocation, b.seed, b.keep_every, b.random_fault)


SCENARIOS = [
    SHORT,
    # Every part a scenario file has, away from its default.
    hauv.Scenario(
        duration=1.0, dt=0.02, start=(0.5, -0.3, 10.0), target=(1.0, 2.0, -45.0), uncertainty=0.1,
        vehicle=hauv.VehicleParams.bluerov2_heavy(),
        thrusters=hauv.ThrusterLayout.from_thrusters([
            hauv.Thruster(0.3, 0.0, 90.0, forward_max=60.0, reverse_max=45.0, rate_limit=400.0),
            hauv.Thruster(-0.3, 0.0, 90.0, forward_max=60.0, reverse_max=45.0),
            hauv.Thruster(-0.2, -0.25, 0.0, forward_max=120.0, reverse_max=80.0, time_constant=0.1),
            hauv.Thruster(-0.2, 0.25, 0.0, forward_max=120.0, reverse_max=80.0, time_constant=0.1)]),
        current=hauv.Current(speed=0.3, direction_deg=200.0, speed_bounds=(0.1, 0.6), direction_sigma_deg=5.0),
        faults=(hauv.ThrusterFault(2, at=0.4, remaining=0.5, known_after=None),
                hauv.ThrusterFault(0, at=0.6, known_after=0.1))),
]


@pytest.mark.parametrize("scenario", SCENARIOS, ids=["paper", "every-part"])
def test_a_scenario_reads_back_from_its_tables_as_itself(scenario):
    tables = scenario_table(scenario)
    json.dumps(tables)  # plain data
    assert apply(hauv.Scenario(), check(tables, "t"), "t") == scenario


@pytest.mark.parametrize("law", [hauv.SlidingMode(offset_free=True, lam=(1.0, 2.0, 3.0)), hauv.PD(),
                                 hauv.SuperTwisting(k1=4.0)])
@pytest.mark.parametrize("scenario", SCENARIOS, ids=["paper", "every-part"])
def test_a_run_loads_back_bit_for_bit_and_reruns_to_the_same_run(tmp_path, law, scenario):
    run = hauv.simulate(scenario, law, allocation="clip", seed=11, weights=[1.0, 2.0, 1.0, 3.0])
    path = run.save(tmp_path / "run.parquet")
    back = hauv.load(path)
    assert isinstance(back, hauv.Run) and back.weights.tolist() == [1.0, 2.0, 1.0, 3.0]
    _same_run(back, run)
    _same_run(hauv.simulate(back.scenario, back.controller, back.allocation, back.seed, back.weights), run)
    # The table is the run's own (to_pandas), for anyone who reads Parquet.
    df = pq.read_table(path).to_pandas().set_index("t_s")
    assert df.equals(run.to_pandas())


def test_a_diverged_run_keeps_its_nan_metrics(tmp_path):
    with pytest.warns(RuntimeWarning, match="diverged"):
        run = hauv.simulate(hauv.Scenario(duration=20.0, dt=2.0), hauv.SlidingMode(lam=(50, 50, 50)), "pinv")
    assert run.diverged
    back = hauv.load(run.save(tmp_path / "d.parquet"))
    _same_run(back, run)
    assert math.isnan(back.metrics["max_position_error_m"])


def test_a_sweep_and_a_comparison_load_back_and_rerun(tmp_path):
    rf = hauv.RandomFault(at=(0.2, 1.0), remaining=0.3, known_after=None)
    kw = dict(runs=6, seed=5, keep_every=15, random_fault=rf, progress=False, allocation="clip")
    sweep = hauv.monte_carlo(SHORT, controller=hauv.SuperTwisting(), **kw)
    back = hauv.load(sweep.save(tmp_path / "s.parquet"))
    _same_sweep(back, sweep)
    again = hauv.monte_carlo(back.scenario, controller=back.controller, runs=back.runs, seed=back.seed,
                             keep_every=back.keep_every, random_fault=back.random_fault, progress=False,
                             allocation=back.allocation)
    _same_sweep(again, sweep)
    laws = {"smc": hauv.SlidingMode(), "pd": hauv.PD(kp=50.0)}
    comparison = hauv.compare(SHORT, laws, **kw)
    loaded = hauv.load(comparison.save(tmp_path / "c.parquet"))
    assert isinstance(loaded, hauv.Comparison) and list(loaded) == ["smc", "pd"]
    for name in laws:
        _same_sweep(loaded[name], comparison[name])


def test_an_envelope_loads_back_with_what_made_it(tmp_path):
    for method, kw in (("static", {}), ("simulate", dict(runs=2, duration=3.0, controller=hauv.PD(),
                                                          current=hauv.Current(speed_sigma=0.0), seed=4))):
        cap = hauv.capability(directions_deg=np.arange(0.0, 360.0, 120.0), method=method, failed=[1],
                              max_speed=0.8, tolerance=0.05, **kw)
        back = hauv.load(cap.save(tmp_path / f"{method}.parquet"))
        for k in ("directions_deg", "speed", "speed_failed"):
            _same(getattr(back, k), getattr(cap, k))
        for k in ("method", "allocation", "margin", "max_speed", "tolerance", "vehicle", "thrusters", "options",
                  "controller", "current"):
            assert getattr(back, k) == getattr(cap, k), k
    again = hauv.capability(back.vehicle, back.thrusters, back.directions_deg, back.method, failed=[1],
                            max_speed=back.max_speed, tolerance=back.tolerance, controller=back.controller,
                            current=back.current, runs=back.options["runs"], duration=back.options["duration_s"],
                            seed=back.options["seed"])
    _same(again.speed, cap.speed)


def test_the_command_line_writes_result_files_its_config_takes(tmp_path, capsys):
    """hauv simulate --out writes result.parquet; --config result.parquet runs the same run."""
    first, second = tmp_path / "a", tmp_path / "b"
    f = tmp_path / "s.toml"
    f.write_text('duration = 1.0\n[current]\nspeed = 0.3\n[controller]\nkind = "pd"\nkp = [80.0, 80.0, 40.0]\n')
    assert main(["simulate", "--config", str(f), "--seed", "4", "--out", str(first)]) == 0
    run = hauv.load(first / "result.parquet")
    assert run.controller == hauv.PD(kp=(80.0, 80.0, 40.0)) and run.scenario.current.speed == 0.3
    assert main(["simulate", "--config", str(first / "result.parquet"), "--seed", "4", "--out", str(second)]) == 0
    _same_run(hauv.load(second / "result.parquet"), run)
    assert main(["montecarlo", "--config", str(first / "result.parquet"), "--runs", "3", "--no-progress",
                 "--out", str(tmp_path / "mc")]) == 0
    swept = hauv.load(tmp_path / "mc" / "result.parquet")
    assert list(swept) == ["pd"] and swept["pd"].scenario == run.scenario
    capsys.readouterr()


def _rewrite(src, dst, doc=None, table=None, raw=None):
    """The file src with its document and/or table replaced (a hand edit); `raw`: the
    document's text itself."""
    t = pq.read_table(src)
    meta = json.loads(t.schema.metadata[b"hauv"])
    if doc is not None:
        meta = doc(meta)
    t = table(t) if table is not None else t
    pq.write_table(t.replace_schema_metadata({b"hauv": raw if raw is not None else json.dumps(meta)}), dst)
    return dst


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    path = tmp_path_factory.mktemp("saved") / "run.parquet"
    hauv.simulate(SHORT, seed=2).save(path)
    return path


def _edits():
    def doc(**changes):
        return lambda m: {**m, **changes}

    def config(m):
        m["config"]["duration"] = 9.0
        return m

    def bad_scenario(m, key="dt", value="fast"):
        m["config"][key] = value
        return m

    drop = lambda name: lambda t: t.drop_columns([name])  # noqa: E731
    cast = lambda name: lambda t: t.set_column(t.column_names.index(name), name, t.column(name).cast(pa.float32()))  # noqa: E731
    return {
        "newer format": (dict(doc=doc(format_version=2)), "format 2"),
        "another kind": (dict(doc=doc(format="hauv.Capability")), "does not match its config_hash"),
        "no kind": (dict(doc=doc(format=None)), "holds None"),
        "edited configuration": (dict(doc=config), "does not match its config_hash"),
        "format version a string": (dict(doc=doc(format_version="1")), "format_version"),
        "a column missing": (dict(table=drop("y_m")), "column 'y_m' is missing"),
        "a column of float32": (dict(table=cast("x_m")), "column 'x_m' must be float64"),
        "metrics not a table": (dict(doc=doc(metrics=[1, 2])), "'metrics' must be a table"),
        "a metric a string": (dict(doc=lambda m: {**m, "metrics": {**m["metrics"], "rms_position_error_m": "x"}}),
                              "'rms_position_error_m' must be a number"),
        "diverged a number": (dict(doc=doc(diverged=0)), "'diverged' must be true or false"),
        "factors short": (dict(doc=doc(factors=[1.0, 1.0])), "factors must have shape"),
        "factors strings": (dict(doc=doc(factors=["a"] * 13)), "factors"),
        "factors None": (dict(doc=doc(factors=[None] * 13)), "factors"),
        "factors ragged": (dict(doc=doc(factors=[[1.0], [1.0, 2.0]] + [1.0] * 11)), "factors"),
        "samples dropped": (dict(table=lambda t: t.slice(0, t.num_rows - 1)), "samples"),
        "samples doubled": (dict(table=lambda t: pa.concat_tables([t, t])), "samples"),
        "deep JSON": (dict(doc=lambda m: {**m, "extra": "x"}, raw="[" * 100000 + "]" * 100000), "not valid JSON"),
    }


@pytest.mark.parametrize("edit", list(_edits()))
def test_an_edited_or_foreign_file_is_refused_naming_it(saved, tmp_path, edit):
    kw, message = _edits()[edit]
    path = _rewrite(saved, tmp_path / "edited.parquet", **kw)
    with pytest.raises(hauv.ConfigError, match=message) as info:
        hauv.load(path)
    assert "edited.parquet" in str(info.value)


def test_a_configuration_whose_hash_is_redone_is_checked_as_a_scenario_file(saved, tmp_path):
    """Even a hand edit that recomputes the hash goes through a scenario file's checks."""
    from hauv.io import config_hash

    def rehashed(part, key, value):
        def edit(m):
            m[part][key] = value
            m["config_hash"] = config_hash({k: m[k] for k in ("format", "config", "controller", "settings")})
            return m
        return edit

    for (part, key, value), message in ((("config", "dt", "fast"), "dt"), (("controller", "kind", "lqr"), "lqr"),
                                        (("settings", "allocation", "best"), "allocation")):
        with pytest.raises(hauv.ConfigError, match=message):
            hauv.load(_rewrite(saved, tmp_path / "e.parquet", doc=rehashed(part, key, value)))


def test_a_sweeps_states_with_empty_entries_are_refused(tmp_path):
    sweep = hauv.monte_carlo(SHORT, runs=3, keep_every=50, progress=False)
    path = sweep.save(tmp_path / "s.parquet")

    def null_row(t):
        i = t.column_names.index("states")
        col = t.column("states").combine_chunks()
        mask = pa.array([True, False, False])
        return t.set_column(i, "states", pa.FixedSizeListArray.from_arrays(col.flatten(), col.type.list_size,
                                                                           mask=mask))

    with pytest.raises(hauv.ConfigError, match="'states' has empty entries"):
        hauv.load(_rewrite(path, tmp_path / "n.parquet", table=null_row))


def test_a_comparison_as_config_gives_its_one_law_and_refuses_several(tmp_path):
    one = hauv.compare(SHORT, {"pd": hauv.PD(kp=50.0)}, runs=2, progress=False).save(tmp_path / "one.parquet")
    assert hauv.read_controller(one) == hauv.PD(kp=50.0) and hauv.read_scenario(one) == SHORT
    two = hauv.compare(SHORT, {"smc": hauv.SlidingMode(), "pd": hauv.PD()}, runs=2,
                       progress=False).save(tmp_path / "two.parquet")
    with pytest.raises(hauv.ConfigError, match="comparison of 2 controllers"):
        hauv.read_scenario(two)


def test_what_is_no_result_file_is_refused(tmp_path, saved):
    (tmp_path / "dir").mkdir()
    (tmp_path / "dir" / "a.parquet").write_bytes(saved.read_bytes())
    with pytest.raises(hauv.ConfigError, match="no file"):
        hauv.load(tmp_path / "dir")
    with pytest.raises(hauv.ConfigError, match="cannot be read"):
        hauv.load(tmp_path / "missing.parquet")
    text = tmp_path / "x.parquet"
    text.write_text("not parquet")
    with pytest.raises(hauv.ConfigError, match="cannot be read"):
        hauv.load(text)
    plain = tmp_path / "plain.parquet"
    pq.write_table(pa.table({"x": [1.0]}), plain)
    with pytest.raises(hauv.ConfigError, match="no hauv result"):
        hauv.load(plain)
    broken = tmp_path / "broken.parquet"
    pq.write_table(pa.table({"x": [1.0]}).replace_schema_metadata({b"hauv": b"{not json"}), broken)
    with pytest.raises(hauv.ConfigError, match="not valid JSON"):
        hauv.load(broken)
    truncated = tmp_path / "truncated.parquet"
    truncated.write_bytes(saved.read_bytes()[:200])
    with pytest.raises(hauv.ConfigError):
        hauv.load(truncated)
    with pytest.raises(hauv.HauvTypeError, match="path"):
        hauv.load(3)
    with pytest.raises(hauv.ConfigError, match="holds 'hauv.Run', not 'hauv.Capability'"):
        hauv.Capability.load(saved)
