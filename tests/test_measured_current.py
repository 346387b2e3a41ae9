"""A measured current (hauv.Current.series / from_file): interpolated as numpy.interp does,
the same for every run and vehicle, in simulate, monte_carlo, capability, the plant, TOML
and result files, and bad records refused with what is wrong."""

import math

import numpy as np
import pytest

import hauv

TIMES = np.array([0.0, 1.3, 2.0, 4.1, 6.0, 9.5, 12.0])
VELOCITIES = np.column_stack([0.3 + 0.2 * np.sin(TIMES), 0.1 * np.cos(0.7 * TIMES)])
SHORT = hauv.Scenario(duration=10.0)


def record(offset=0.0):
    return hauv.Current.series(TIMES + offset, VELOCITIES)


def test_a_run_meets_the_record_linearly_interpolated():
    run = hauv.simulate(SHORT.replace(current=record()), seed=0)
    t = run.t[:-1]  # each control step's start: the current it is given and held over the step
    expect = np.column_stack([np.interp(t, TIMES, VELOCITIES[:, i]) for i in (0, 1)])
    np.testing.assert_allclose(run.current, expect, rtol=0, atol=1e-15)
    # An absolute clock: the first sample is the run's time 0.
    shifted = hauv.simulate(SHORT.replace(current=record(offset=3600.0)), seed=0)
    np.testing.assert_allclose(shifted.current, run.current, rtol=0, atol=1e-12)
    np.testing.assert_allclose(record().at(t), expect, rtol=0, atol=1e-15)


def test_the_record_of_a_constant_current_is_that_run_to_the_bit():
    const = SHORT.replace(current=hauv.Current.constant(0.4, 30.0))
    ref = hauv.simulate(const, seed=3)
    k = ref.current.shape[0]
    measured = hauv.Current.series(ref.t[:k], ref.current)
    again = hauv.simulate(const.replace(current=measured), seed=3)
    np.testing.assert_array_equal(again.state, ref.state)
    assert again.metrics == ref.metrics


def test_every_run_of_a_sweep_and_every_vehicle_of_a_plant_meets_the_same_current():
    sc = SHORT.replace(current=record(), uncertainty=0.0)
    res = hauv.monte_carlo(sc, runs=12, progress=False)
    # No uncertainty and the same current: every run is the same run.
    assert np.unique(res.metrics["max_position_error_m"]).size == 1
    run = hauv.simulate(sc, seed=int(res.run_seeds[5]))
    assert run.metrics["max_position_error_m"] == res.metrics["max_position_error_m"][5]
    plant = hauv.Plant(sc.replace(uncertainty=0.35), vehicles=5, seed=1, threads=2)
    for k in range(250):
        np.testing.assert_allclose(plant.current, np.broadcast_to(record().at(k * sc.dt), (5, 2)), rtol=0, atol=1e-15)
        plant.step(np.zeros((5, 3)))
    # Beyond the run's duration it follows the record, and beyond the record it holds the
    # last sample.
    plant.reset()
    for _ in range(sc.steps + 50):
        plant.step(np.zeros((5, 3)))
    np.testing.assert_allclose(plant.current, np.broadcast_to(record().at(plant.time[0]), (5, 2)), rtol=0, atol=1e-15)
    for _ in range(int(round(TIMES[-1] / sc.dt)) - sc.steps):
        plant.step(np.zeros((5, 3)))
    assert plant.time[0] > TIMES[-1]
    np.testing.assert_array_equal(plant.current, np.broadcast_to(VELOCITIES[-1], (5, 2)))


def test_a_stronger_record_is_harder_to_hold():
    weak = hauv.monte_carlo(SHORT.replace(current=record()), runs=20, controller=hauv.PD(), progress=False)
    strong_v = VELOCITIES * 2.0
    strong = hauv.monte_carlo(SHORT.replace(current=hauv.Current.series(TIMES, strong_v)), runs=20,
                              controller=hauv.PD(), progress=False)
    assert np.all(strong.metrics["max_position_error_m"] > weak.metrics["max_position_error_m"])


@pytest.mark.parametrize("times, velocities, error, says", [
    ([0.0, 2.0, 1.0], [[0, 0]] * 3, hauv.ParameterError, "strictly increasing"),
    ([0.0, 1.0, 1.0], [[0, 0]] * 3, hauv.ParameterError, "strictly increasing"),
    ([0.0, math.nan], [[0, 0]] * 2, hauv.ParameterError, "finite"),
    ([0.0, 1.0], [[0, math.inf], [0, 0]], hauv.ParameterError, "finite"),
    ([0.0], [[0, 0]], hauv.ParameterError, "2 to 100 million"),
    ([0.0, 1.0], [[0, 0]], hauv.ShapeError, "one (vx, vy) per time"),
    ([0.0, 1.0], [0.0, 0.0], hauv.ShapeError, "(n, 2)"),
    ([[0.0, 1.0]], [[0, 0]] * 2, hauv.ShapeError, "(k,)"),
    ([0.0, True], [[0, 0]] * 2, hauv.HauvTypeError, "real number"),
    (["0", "1"], [[0, 0]] * 2, hauv.HauvTypeError, ""),
    ([0.0, 1.0], [[0, 0j], [0, 0]], hauv.HauvTypeError, ""),
])
def test_bad_records_are_refused_saying_what_is_wrong(times, velocities, error, says):
    with pytest.raises(error, match=None) as info:
        hauv.Current.series(times, velocities)
    assert says in str(info.value)
    assert isinstance(info.value, hauv.HauvError)


def test_a_record_shorter_than_the_run_is_refused():
    with pytest.raises(hauv.ParameterError, match="must last the run"):
        hauv.Scenario(duration=12.5, current=record())
    hauv.Scenario(duration=12.01, current=record())  # its last step starts at 12.0 s: within it


def test_files_csv_and_parquet_with_t_vx_vy(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    csv = tmp_path / "adcp.csv"
    rows = "\n".join(f"{t!r},{vx!r},{vy!r},7" for t, (vx, vy) in zip(TIMES.tolist(), VELOCITIES.tolist()))
    csv.write_text("t,vx,vy,depth\n" + rows + "\n")
    assert hauv.Current.from_file(csv) == record()
    parquet = tmp_path / "adcp.parquet"
    pq.write_table(pa.table({"t": TIMES, "vx": VELOCITIES[:, 0], "vy": VELOCITIES[:, 1]}), parquet)
    assert hauv.Current.from_file(parquet) == record()
    (tmp_path / "bad.csv").write_text("t,vx\n0,1\n1,2\n")
    with pytest.raises(hauv.ParameterError, match="no column 'vy'"):
        hauv.Current.from_file(tmp_path / "bad.csv")
    (tmp_path / "unsorted.csv").write_text("t,vx,vy\n0,1,0\n2,1,0\n1,1,0\n")
    with pytest.raises(hauv.ParameterError, match="strictly increasing"):
        hauv.Current.from_file(tmp_path / "unsorted.csv")
    (tmp_path / "holes.csv").write_text("t,vx,vy\n0,1,0\n1,,0\n")
    with pytest.raises(hauv.ParameterError, match="empty"):
        hauv.Current.from_file(tmp_path / "holes.csv")
    with pytest.raises(hauv.ParameterError, match=".csv or a .parquet"):
        hauv.Current.from_file(tmp_path / "adcp.txt")
    with pytest.raises(FileNotFoundError):
        hauv.Current.from_file(tmp_path / "none.csv")


def test_toml_inline_and_by_file_and_result_files_round_trip(tmp_path):
    (tmp_path / "adcp.csv").write_text("t,vx,vy\n" + "\n".join(f"{t!r},{a!r},{b!r}"
                                                              for t, (a, b) in zip(TIMES.tolist(), VELOCITIES.tolist())) + "\n")
    (tmp_path / "by_file.toml").write_text('duration = 10.0\n[current]\nkind = "measured"\nfile = "adcp.csv"\n')
    sc = hauv.read_scenario(tmp_path / "by_file.toml")
    assert sc.current == record()
    inline = ("duration = 10.0\n[current]\nkind = \"measured\"\n"
              f"t = {TIMES.tolist()}\nvx = {VELOCITIES[:, 0].tolist()}\nvy = {VELOCITIES[:, 1].tolist()}\n")
    (tmp_path / "inline.toml").write_text(inline)
    assert hauv.read_scenario(tmp_path / "inline.toml") == sc
    (tmp_path / "both.toml").write_text(inline + 'file = "adcp.csv"\n')
    with pytest.raises(hauv.ConfigError, match="not both"):
        hauv.read_scenario(tmp_path / "both.toml")
    (tmp_path / "ragged.toml").write_text('[current]\nkind = "measured"\nt = [0.0, 20.0]\nvx = [0.1]\nvy = [0.1, 0.2]\n')
    with pytest.raises(hauv.ConfigError, match="as many vx and vy as t"):
        hauv.read_scenario(tmp_path / "ragged.toml")
    (tmp_path / "unknown.toml").write_text('[current]\nkind = "tidal"\n')
    with pytest.raises(hauv.ConfigError, match="unknown"):
        hauv.read_scenario(tmp_path / "unknown.toml")
    # A result file keeps the record and re-runs to the same numbers.
    run = hauv.simulate(sc, seed=2)
    path = run.save(tmp_path / "run.parquet")
    back = hauv.load(path)
    assert back.scenario == sc
    assert hauv.simulate(back.scenario, seed=2).metrics == run.metrics


def test_the_cli_takes_a_current_file(tmp_path, capsys):
    from hauv.cli import main

    (tmp_path / "adcp.csv").write_text("t,vx,vy\n" + "\n".join(f"{t!r},{a!r},{b!r}"
                                                              for t, (a, b) in zip(TIMES.tolist(), VELOCITIES.tolist())) + "\n")
    assert main(["simulate", "--duration", "10", "--current-file", str(tmp_path / "adcp.csv")]) == 0
    assert "measured" in capsys.readouterr().out
    assert main(["simulate", "--duration", "10", "--current-file", str(tmp_path / "adcp.csv"),
                 "--current-speed", "0.2"]) != 0
    assert "--current-file takes no" in capsys.readouterr().err


def test_capability_simulates_the_record_scaled_to_each_probe():
    c = record()
    probe = c.scaled(0.25, 90.0)
    assert probe.speed == pytest.approx(0.25) and probe.direction_deg == pytest.approx(90.0)
    # The shape is kept: the fluctuations scale with the mean.
    np.testing.assert_allclose(np.hypot(*probe.velocities.T), np.hypot(*c.velocities.T) * 0.25 / c.speed)
    cap = hauv.capability(directions_deg=[0.0, 90.0], method="simulate", controller=hauv.PD(), runs=8,
                          duration=10.0, current=c, failed=None, tolerance=0.05, progress=False)
    static = hauv.capability(directions_deg=[0.0, 90.0], method="static", failed=None)
    assert np.all(cap.speed > 0.1) and np.all(cap.speed <= static.speed + 0.05)
    assert cap.current == c


def test_scaling_checks_its_inputs_and_uses_the_runs_window():
    c = record()
    with pytest.raises(hauv.HauvTypeError):
        c.scaled(True, 0.0)
    for speed, direction in ((-1.0, 0.0), (math.inf, 0.0), (1.0, math.nan)):
        with pytest.raises(hauv.ParameterError):
            c.scaled(speed, direction)
    # A long calm tail must not dilute the probe: the mean over the run's window is scaled.
    tail = hauv.Current.series([0.0, 100.0, 101.0, 1e4], [[0.1, 0.0], [0.1, 0.0], [1.0, 0.0], [1.0, 0.0]])
    probe = tail.scaled(0.5, 0.0, over=60.0)
    np.testing.assert_allclose(probe.mean_velocity(over=60.0), [0.5, 0.0], atol=1e-12)
    np.testing.assert_allclose(probe.at(30.0), [0.5, 0.0], atol=1e-12)
    # A record whose mean is nothing beside its speeds cannot be scaled, and says so.
    still = hauv.Current.series([0.0, 1.0, 2.0], [[0.5, 0.0], [-0.5, 0.0], [0.5, 0.0]])
    np.testing.assert_allclose(still.mean_velocity(), [0.0, 0.0], atol=1e-15)
    with pytest.raises(hauv.ParameterError, match="too small"):
        still.scaled(0.3, 0.0)
    with pytest.raises(hauv.ParameterError, match="too small"):
        hauv.capability(directions_deg=[0.0], method="simulate", runs=2, duration=2.0, failed=None,
                        current=still, progress=False)
    with pytest.raises(hauv.ParameterError):
        c.at(math.nan)


def test_files_that_are_not_tables_are_refused_with_the_file_named(tmp_path):
    (tmp_path / "short_row.csv").write_text("t,vx,vy\n0,1,0\n1,1\n")
    with pytest.raises(hauv.ParameterError, match="short_row.csv"):
        hauv.Current.from_file(tmp_path / "short_row.csv")
    (tmp_path / "header.csv").write_text("t,vx,vy\n")
    with pytest.raises(hauv.ParameterError, match="at least 2"):
        hauv.Current.from_file(tmp_path / "header.csv")
    (tmp_path / "dir.csv").mkdir()
    with pytest.raises(hauv.ParameterError, match="not a file"):
        hauv.Current.from_file(tmp_path / "dir.csv")
    for bad in (3, None, 1.5):
        with pytest.raises(hauv.HauvTypeError):
            hauv.Current.from_file(bad)
    (tmp_path / "ok.csv").write_text("t,vx,vy\n0,0.1,0\n70,0.2,0\n")
    assert hauv.Current.from_file(bytes(tmp_path / "ok.csv")) == hauv.Current.from_file(str(tmp_path / "ok.csv"))


def test_equal_records_hash_alike():
    a = hauv.Current.series([0.0, 70.0], [[0.0, 0.1], [0.0, 0.1]])
    b = hauv.Current.series([0.0, 70.0], [[-0.0, 0.1], [0.0, 0.1]])
    assert a == b and hash(a) == hash(b)
    assert len({hauv.Scenario(current=a), hauv.Scenario(current=b)}) == 1
