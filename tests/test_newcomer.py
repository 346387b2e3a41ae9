"""What a new user tripped on: each fixed where it belongs, each checked here."""

import numpy as np
import pytest

import hauv
from hauv.cli import main


def test_a_vehicle_preset_brings_its_thrusters(tmp_path):
    """`[vehicle] preset = "bluerov2_heavy"` alone is the whole BlueROV2, thrusters too: its
    capability is the preset's own, not that of its hull on the paper's 100 N thrusters."""
    f = tmp_path / "rov.toml"
    f.write_text('[vehicle]\npreset = "bluerov2_heavy"\n')
    sc = hauv.read_scenario(f)
    assert sc.vehicle == hauv.VehicleParams.bluerov2_heavy()
    assert sc.thrusters == hauv.ThrusterLayout.bluerov2_heavy()
    own = hauv.capability(vehicle=hauv.VehicleParams.bluerov2_heavy(), thrusters=hauv.ThrusterLayout.bluerov2_heavy(),
                          directions_deg=[0.0], failed=None)
    assert hauv.capability(vehicle=sc.vehicle, thrusters=sc.thrusters, directions_deg=[0.0], failed=None).speed == own.speed
    # A file's own thrusters still win over the preset's.
    f.write_text('[vehicle]\npreset = "bluerov2_heavy"\n[thrusters]\npreset = "paper"\n')
    assert hauv.read_scenario(f).thrusters == hauv.ThrusterLayout.paper()


@pytest.mark.parametrize("name", ["x_udot", "y_vdot", "n_rdot", "x_u", "y_v", "n_r", "x_uu", "y_vv", "n_rr"])
def test_a_positive_diagonal_derivative_is_refused_naming_the_sign_convention(name):
    magnitude = abs(getattr(hauv.VehicleParams(), name)) or 1.0
    with pytest.raises(hauv.ParameterError, match=f"^{name} .*SNAME"):
        hauv.VehicleParams(**{name: magnitude})
    hauv.VehicleParams(**{name: -magnitude})


def test_cross_terms_stay_free_and_a_non_positive_definite_mass_says_so():
    hauv.VehicleParams(y_rdot=-1.93, n_vdot=-1.93)
    with pytest.raises(hauv.ModelError, match="positive definite"):
        hauv.VehicleParams(x_udot=500.0)


@pytest.mark.parametrize("make, typo, right", [
    (hauv.Scenario, "durtion", "duration"), (hauv.PD, "kpp", "kp"), (hauv.SlidingMode, "lamda", "lam"),
    (hauv.VehicleParams, "x_uuu", "x_uu"), (hauv.Current, "sped", "speed"), (hauv.Thruster, "angle", "angle_deg"),
    (hauv.ThrusterFault, "thrster", "thruster"),
])
def test_a_keyword_typo_suggests_the_right_name(make, typo, right):
    with pytest.raises(hauv.HauvTypeError, match=f"did you mean {right!r}"):
        make(**{typo: 1.0})


def test_a_fault_beyond_the_layout_names_its_thruster_count():
    with pytest.raises(hauv.ParameterError, match="4 thrusters, numbered 0 to 3"):
        hauv.Scenario(faults=(hauv.ThrusterFault(thruster=4, at=1.0),))


def test_the_cli_echoes_the_scenario_it_ran(capsys):
    """A heading typed in radians shows as what it is: degrees."""
    assert main(["simulate", "--duration", "1", "--target", "0", "0", "1.57"]) == 0
    assert "target (0 m, 0 m, 1.57 deg)" in capsys.readouterr().out


def test_capability_takes_a_list_of_failures():
    cap = hauv.capability(directions_deg=[0.0, 90.0], failed=[2, 0, 2])
    every = hauv.capability(directions_deg=[0.0, 90.0], failed="all")
    np.testing.assert_array_equal(cap.speed_failed[[0, 2]], every.speed_failed[[0, 2]])
    assert np.all(np.isnan(cap.speed_failed[[1, 3]]))
    with pytest.raises(hauv.ParameterError, match=r"failed\[0\]"):
        hauv.capability(directions_deg=[0.0], failed=[7])


def test_the_gain_search_reaches_a_fast_envelope():
    """With speeds up to 50 m/s almost every state lies outside the boundary layer; the
    search once ran out of them because it drew velocities first. Its worst state lies in
    the envelope and just outside the layer on some axis (within 5 % of phi)."""
    from hauv import design

    env = design.Envelope(max_speed=50.0, max_position_error=0.1)
    g = design.switching_gain(current_feedforward=False, envelope=env)
    worst = g.check(samples=2000, seed=1).worst
    nu, e = worst.state[3:], worst.target - worst.state[:3]
    assert np.hypot(*nu[:2]) <= 50.0 + 1e-9 and abs(nu[2]) <= env.max_yaw_rate + 1e-12
    assert np.hypot(*e[:2]) <= env.max_position_error + 1e-12
    assert np.all(np.abs(worst.s) >= np.asarray(g.phi) * (1 - 1e-12))


def test_command_line_edges_found_by_adversarial_testing(tmp_path, capsys):
    # An empty --out is no directory (it wrote into the current one).
    assert main(["reproduce", "--out", ""]) == 2
    assert "--out ''" in capsys.readouterr().err
    # A thruster index is typed as an integer, as hauv.ThrusterFault takes one.
    assert main(["simulate", "--duration", "1", "--fault", "1.0", "0.5"]) == 2
    assert "thruster '1.0'" in capsys.readouterr().err
    # hauv design checks --check before it prints anything.
    assert main(["design", "--check", "0.5", "0.5", "-1"]) == 2
    captured = capsys.readouterr()
    assert captured.out == "" and "beta" in captured.err
    # hauv capability refuses a file's failures rather than dropping them, and runs for the
    # file's duration.
    f = tmp_path / "v.toml"
    f.write_text("duration = 7.0\n[[fault]]\nthruster = 1\nat = 1.0\n")
    assert main(["capability", "--vehicle", str(f), "--method", "simulate", "--out", str(tmp_path / "o")]) == 2
    assert "[[fault]]" in capsys.readouterr().err


def test_a_layout_is_ordered():
    t = hauv.ThrusterLayout.paper().thrusters
    with pytest.raises(hauv.HauvTypeError, match="not a set"):
        hauv.ThrusterLayout.from_thrusters(set(t))


def test_a_files_field_error_names_the_file_and_the_table(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[[fault]]\nthruster = 1\nat = 1.0\n[[fault]]\nthruster = 2\nat = -1.0\n")
    with pytest.raises(hauv.ParameterError, match=r"\[\[fault\]\] number 2 of .*bad\.toml.*at"):
        hauv.read_scenario(f)


def test_messages_name_the_value_typed():
    # A duration shorter than one step is named as the duration (it blamed dt).
    with pytest.raises(hauv.ParameterError, match=r"^duration = 1e-300 s is shorter than dt = 0.01 s"):
        hauv.Scenario(duration=1e-300)
    # A huge integer is shown in exponent form, not as its 301 digits.
    with pytest.raises(hauv.ParameterError, match=r"seed = 1\.000e300 is invalid") as err:
        hauv.simulate(seed=10**300)
    assert len(str(err.value)) < 100
