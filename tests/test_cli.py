"""The `hauv` command line, run in-process: reproduce, simulate, scenario files and errors."""

import contextlib
import dataclasses
import io
import json

import matplotlib.image as mpimg
import numpy as np
import pandas as pd
import pytest

import hauv
from hauv.cli import main
from hauv.paper.reproduce import FIGURES

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def reproduction(tmp_path_factory):
    """One `hauv reproduce` for the whole module (it takes seconds): (out dir, stdout)."""
    out, printed = tmp_path_factory.mktemp("repro"), io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["reproduce", "--out", str(out), "--no-progress"]) == 0
    return out, printed.getvalue()


@pytest.fixture(scope="module")
def reproduced(reproduction):
    return reproduction[0]


def _strict_json(path):
    """Load JSON, failing on NaN/Infinity (not standard JSON)."""
    def reject(token):
        raise ValueError(f"non-standard JSON constant {token} in {path}")

    return json.loads(path.read_text(), parse_constant=reject)


def test_reproduce_writes_every_file(reproduced):
    for name in FIGURES + ("metrics.json", "comparison.md"):
        assert (reproduced / name).is_file(), name


def test_the_comparison_page_is_metrics_jsons_comparison(reproduced):
    """comparison.md (the documentation's paper page) has one row per claim, each with the
    value and verdict metrics.json records."""
    rows = _strict_json(reproduced / "metrics.json")["paper_comparison"]
    table = [line for line in (reproduced / "comparison.md").read_text().splitlines() if line.startswith("| ")][1:]
    assert len(table) == len(rows)
    for line, row in zip(table, rows):
        cells = [c.strip() for c in line.strip("|").split(" | ")]
        assert cells[4] == row["hauv"] and cells[6] == ("yes" if row["agrees"] else "**no**"), line


@pytest.mark.parametrize("name", FIGURES)
def test_reproduce_figures_are_real_images(reproduced, name):
    path = reproduced / name
    assert path.read_bytes()[:8] == PNG_SIGNATURE
    assert path.stat().st_size > 10_000
    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[2] in (3, 4) and min(img.shape[:2]) > 300
    rgb = img[..., :3]
    assert np.ptp(rgb, axis=(0, 1)).max() > 0.5, "the image is one flat colour"
    ink = np.mean(rgb.min(axis=2) < 0.9)  # fraction of pixels that are not (near) white
    assert 0.01 < ink < 0.9


def test_reproduce_metrics(reproduced):
    m = _strict_json(reproduced / "metrics.json")
    assert m["seed"] == 0
    for group, name in (("simulation", "smc"), ("experiment", "smc"), ("experiment", "pd"), ("experiment", "smc_clip")):
        assert set(hauv.METRIC_NAMES) <= set(m[group][name]), (group, name)
    assert m["simulation"]["smc"]["max_position_error_m"] < 0.1
    rows = m["paper_comparison"]
    assert rows and all({"quantity", "paper", "hauv", "agrees", "note"} <= set(r) for r in rows)
    assert all(isinstance(r["agrees"], bool) for r in rows)


def test_reproduce_failure_study_is_the_median_of_its_runs(reproduced):
    """The failure rows compare statistics over a Monte Carlo with the same draws for both
    allocations; recomputed here from hauv.monte_carlo, and the figure's run is the one at
    exact's median heading error, reproducible on its own with hauv.simulate."""
    from hauv.paper.reproduce import FAILURE_RUNS, LOST_HEADING_DEG, failure_scenario

    m = _strict_json(reproduced / "metrics.json")
    about = m["failure_study"]
    assert about["runs"] == FAILURE_RUNS and about["sweep_seed"] == m["seed"]
    sweeps = {a: hauv.monte_carlo(failure_scenario(), runs=FAILURE_RUNS, controller=hauv.SlidingMode(), allocation=a,
                                  seed=m["seed"], progress=False) for a in ("exact", "clip")}
    for a, res in sweeps.items():
        for name in hauv.METRIC_NAMES:
            assert m["failure"][a][name] == pytest.approx(float(np.median(res.metrics[name])), rel=1e-12), (a, name)
    heading = sweeps["exact"].metrics["max_heading_error_deg"]
    i = about["figure_run"]
    assert np.sum(heading < heading[i]) <= (FAILURE_RUNS - 1) // 2 <= np.sum(heading <= heading[i]) - 1
    assert about["figure_run_seed"] == int(sweeps["exact"].run_seeds[i])
    run = hauv.simulate(failure_scenario(), hauv.SlidingMode(), allocation="exact", seed=about["figure_run_seed"])
    assert run.metrics["max_heading_error_deg"] == heading[i]
    # What the claim says, in numbers: clipping loses the heading in runs where exact keeps it.
    # NaN (a diverged run) counts as lost, as in the study.
    lost = {a: int(np.sum(~(res.metrics["max_heading_error_deg"] <= LOST_HEADING_DEG))) for a, res in sweeps.items()}
    assert about["runs_losing_heading"] == lost
    assert all(m["failure"][a]["heading_lost_share"] == lost[a] / FAILURE_RUNS for a in lost)
    assert lost["clip"] > 2 * lost["exact"]
    row = next(r for r in m["paper_comparison"] if r["metric"] == "failure.clip.heading_lost_share")
    assert row["agrees"] and row["value"] == lost["clip"] / FAILURE_RUNS


def test_reproduce_prints_the_comparison(reproduction):
    out_dir, printed = reproduction
    assert "agrees" in printed and "hauv differs from the paper on" in printed
    assert str(out_dir.resolve()) in printed


@pytest.mark.parametrize("fmt, read", [("csv", pd.read_csv), ("parquet", pd.read_parquet)])
def test_simulate_writes_the_run(tmp_path, capsys, fmt, read):
    code = main(["simulate", "--duration", "2", "--format", fmt, "--out", str(tmp_path), "--seed", "3"])
    assert code == 0
    steps = hauv.Scenario(duration=2.0).steps
    df = read(tmp_path / f"run.{fmt}")
    assert len(df) == steps + 1
    assert "x_m" in df.columns and "thrust_3_n" in df.columns and "thrust_4_n" not in df.columns
    meta = _strict_json(tmp_path / "metrics.json")
    assert set(hauv.METRIC_NAMES) <= set(meta["metrics"]) and meta["seed"] == 3
    assert (tmp_path / "run.png").read_bytes()[:8] == PNG_SIGNATURE
    assert "max_position_error_m" in capsys.readouterr().out


def test_simulate_options_change_the_run(capsys):
    """Gains, controller and current options reach the simulation (different metrics)."""
    def metrics(*extra):
        assert main(["simulate", "--duration", "5", *extra]) == 0
        return capsys.readouterr().out

    base = metrics()
    assert metrics("--controller", "pd", "--kp", "50", "50", "20") != base
    assert metrics("--lam", "3", "3", "5", "--no-feedforward") != base
    assert metrics("--constant-current", "--current-speed", "0.3", "--current-direction-deg", "120") != base


def test_toml_config_is_honoured(tmp_path):
    cfg = tmp_path / "scenario.toml"
    cfg.write_text(
        "duration = 5\ntarget = [0.5, 0.0, 45.0]\n"
        "[current]\nspeed = 0.3\ndirection_deg = 10.0\n"
        "[thrusters]\nlimit = 80.0\n"
    )
    out = tmp_path / "out"
    assert main(["simulate", "--config", str(cfg), "--out", str(out)]) == 0
    assert len(pd.read_csv(out / "run.csv")) == 501
    scenario = _strict_json(out / "metrics.json")["scenario"]
    assert scenario["target"] == [0.5, 0.0, 45.0]
    assert scenario["current"]["speed"] == 0.3
    assert hauv.Current(**scenario["current"]).speed_range == pytest.approx((0.24, 0.36))  # follow the new mean
    assert {t["forward_max"] for t in scenario["thrusters"]["thrusters"]} == {80.0}


BLUEROV2_TOML = """
duration = 3.0
[vehicle]
preset = "bluerov2_heavy"
m = 14.0
[[thruster]]
x = 0.156
y = 0.111
angle_deg = -45.0
forward_max = 39.9
reverse_max = 51.5
time_constant = 0.03
[[thruster]]
x = 0.156
y = -0.111
angle_deg = 45.0
forward_max = 39.9
reverse_max = 51.5
[[thruster]]
x = -0.156
y = 0.111
angle_deg = -135.0
forward_max = 39.9
reverse_max = 51.5
[[thruster]]
x = -0.156
y = -0.111
angle_deg = 135.0
forward_max = 39.9
reverse_max = 51.5
rate_limit = 200.0
[[fault]]
thruster = 1
at = 1.5
remaining = 0.1
known_after = "never"
"""


def test_a_vehicle_file_with_its_own_thrusters_and_faults(tmp_path):
    cfg = tmp_path / "rov.toml"
    cfg.write_text(BLUEROV2_TOML)
    scn = hauv.read_scenario(cfg)
    assert scn.vehicle == dataclasses.replace(hauv.VehicleParams.bluerov2_heavy(), m=14.0)
    assert [t.time_constant for t in scn.thrusters.thrusters] == [0.03, 0.0, 0.0, 0.0]
    assert scn.thrusters.thrusters[3].rate_limit == 200.0
    np.testing.assert_allclose(scn.thrusters.matrix(), hauv.ThrusterLayout.bluerov2_heavy().matrix(), atol=1e-15)
    assert scn.faults == (hauv.ThrusterFault(thruster=1, at=1.5, remaining=0.1, known_after=None),)
    out = tmp_path / "out"
    assert main(["simulate", "--config", str(cfg), "--out", str(out)]) == 0
    df = pd.read_csv(out / "run.csv")
    assert [c for c in df.columns if c.startswith("thrust_actual")] == [f"thrust_actual_{i}_n" for i in range(4)]
    # Thruster 0 lags its command; the others deliver this step's command at once.
    np.testing.assert_array_equal(df["thrust_actual_2_n"].iloc[:-1], df["thrust_2_n"].iloc[:-1])
    assert (df["thrust_actual_0_n"].iloc[:-1] != df["thrust_0_n"].iloc[:-1]).any()
    # The failure (from step 150) caps thruster 1 at a tenth of its limits; without it, it
    # would have pushed harder.
    capped = df["thrust_actual_1_n"].iloc[150:-1].abs().max()
    free = hauv.simulate(scn.replace(faults=())).thrust_actual[150:, 1]
    assert capped <= 0.1 * 51.5 + 1e-12 < np.abs(free).max()


@pytest.mark.parametrize("text, word", [
    ('duration = "10"\n', "duration"),
    ("duration = true\n", "duration"),
    ('[[thruster]]\nx = "0.1"\n', "x"),
    ("[vehicle]\npreset = \"titanic\"\n", "titanic"),
    ("[thrusters]\nlimit = 50.0\n[[thruster]]\nx = 0.1\ny = 0\nangle_deg = 0\n", "not both"),
    ("[[fault]]\nthruster = 9\nat = 1.0\n", "thruster"),
])
def test_bad_vehicle_files_are_refused_by_name(tmp_path, capsys, text, word):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    assert main(["simulate", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and word in err and "Traceback" not in err


def test_a_file_that_is_not_text_is_an_error(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_bytes(b"duration = 1\n\xff\xfe\n")
    assert main(["simulate", "--config", str(cfg)]) == 2
    assert "UTF-8" in capsys.readouterr().err


def test_fault_option_kills_a_thruster(tmp_path):
    out = tmp_path / "out"
    assert main(["simulate", "--duration", "2", "--fault", "2", "1.0", "--fault-never-known", "--out", str(out)]) == 0
    df = pd.read_csv(out / "run.csv")
    assert (df["thrust_actual_2_n"].iloc[100:-1] == 0.0).all()
    assert (df["thrust_2_n"].iloc[100:-1] != 0.0).any()  # never known: still commanded


@pytest.mark.parametrize("args, word", [
    (["--kp", "1", "1", "1"], "--kp"),
    (["--controller", "pd", "--lam", "1", "1", "1"], "--lam"),
    (["--controller", "pd", "--no-feedforward"], "--no-feedforward"),
])
def test_gains_of_a_controller_that_is_not_run_are_errors(capsys, args, word):
    assert main(["simulate", "--duration", "1", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and word in err and "Traceback" not in err


@pytest.mark.parametrize("args, word", [
    (["--fault-remaining", "0.5"], "--fault-remaining"),
    (["--fault-never-known"], "--fault-never-known"),
    (["--fault", "nan", "1.0"], "--fault"),
    (["--fault", "1.5", "1.0"], "--fault"),
    (["--fault", "9", "1.0"], "thruster"),
    (["--fault", "1", "1.0", "--fault-never-known", "--fault-known-after", "1"], "contradict"),
])
def test_fault_options_that_cannot_be_honoured_are_errors(capsys, args, word):
    assert main(["simulate", "--duration", "1", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and word in err and "Traceback" not in err


def test_options_override_the_config(tmp_path):
    cfg = tmp_path / "scenario.toml"
    cfg.write_text("duration = 5\n")
    out = tmp_path / "out"
    assert main(["simulate", "--config", str(cfg), "--duration", "1", "--out", str(out)]) == 0
    assert len(pd.read_csv(out / "run.csv")) == 101


@pytest.mark.parametrize("text, key", [
    ("duration = 5\nwobble = 1\n", "wobble"),
    ("[current]\nspeeed = 0.4\n", "speeed"),
    ("[vehicle]\nmass = 80\n", "mass"),
])
def test_unknown_toml_key_is_an_error(tmp_path, capsys, text, key):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(text)
    assert main(["simulate", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and key in err and "Traceback" not in err


def test_bad_toml_value_is_an_error(tmp_path, capsys):
    cfg = tmp_path / "bad.toml"
    cfg.write_text('[current]\nspeed = "fast"\n')
    assert main(["simulate", "--config", str(cfg)]) == 2
    assert "current" in capsys.readouterr().err


@pytest.mark.parametrize("args, word", [
    (["--dt", "-1"], "dt"),
    (["--duration", "0"], "duration"),
    (["--uncertainty", "2"], "uncertainty"),
    (["--seed", "-1"], "seed"),
    (["--lam", "-1", "1", "1"], "lam"),
    # Too many steps names both factors; tiny and huge values print as 1e-300, not 300 digits.
    (["--duration", "1e300"], "duration / dt = 1e300 / 0.01"),
    (["--dt", "1e-300"], "60 / 1e-300 ="),
    # Angles beyond where trigonometry resolves them are refused, not silently wrapped.
    (["--target", "0", "0", "1e20"], "target heading"),
    (["--current-direction-deg", "1e20"], "direction"),
])
def test_bad_value_is_an_error(capsys, args, word):
    assert main(["simulate", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and word in err and "Traceback" not in err
    assert len(err) < 400, err


@pytest.mark.parametrize("command", [["simulate", "--duration", "1"], ["montecarlo", "--runs", "2"],
                                     ["reproduce", "--no-progress"]])
def test_an_unwritable_out_is_refused_before_any_run(tmp_path, capsys, command):
    blocker = tmp_path / "file"
    blocker.write_text("")
    for bad in (blocker, blocker / "below"):
        assert main([*command, "--out", str(bad)]) == 2
        out, err = capsys.readouterr()
        # Nothing printed on stdout: the check came before the runs and their report.
        assert err.startswith(f"error: --out {str(bad)!r} is not a directory") and out == "", (out, err)


def test_a_closed_pipe_ends_quietly():
    """`hauv simulate | head`: the reader leaving is no error, and no traceback at exit."""
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-m", "hauv", "simulate", "--duration", "1"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read()
    assert p.wait() == 141 and err == b"", err


@pytest.mark.parametrize("argv", [["--help"], ["simulate", "--help"], ["reproduce", "--help"]])
def test_help_exits_zero(capsys, argv):
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 0
    assert "usage: hauv" in capsys.readouterr().out


def test_paper_comparison_without_values():
    """A missing or diverged run (null metrics) never counts as agreeing with the paper."""
    from hauv.paper.claims import CLAIMS, compare, format_table

    diverged = dict.fromkeys(hauv.METRIC_NAMES)
    rows = compare({"simulation": {"smc": diverged}, "experiment": {}})
    assert len(rows) == len(CLAIMS) and not any(r["agrees"] for r in rows)
    assert all("missing or diverged" in r["note"] for r in rows)
    assert f"on {len(CLAIMS)} of {len(CLAIMS)} claims" in format_table(rows)
