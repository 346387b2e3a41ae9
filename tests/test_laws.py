"""Every built-in law is defined once, in the core: its Python class, its scenario-file table
and its command-line options are derived from that definition, for every law registered."""

import dataclasses

import numpy as np
import pytest

import hauv
from hauv import _hauv
from hauv.cli import build_parser, main
from hauv.model.control import LAWS, law_class

KINDS = sorted(LAWS)


def _cls(kind):
    return law_class(kind)


def _axes(info):
    return [p for p in info["params"] if p["kind"] == "axes"]


@pytest.mark.parametrize("kind", KINDS)
def test_class_fields_and_defaults_are_the_cores(kind):
    info, cls = LAWS[kind], _cls(kind)
    assert getattr(hauv, info["name"]) is cls
    fields = dataclasses.fields(cls)
    assert [f.name for f in fields] == [p["name"] for p in info["params"]]
    law = cls()
    for p in info["params"]:
        want = tuple(p["default"]) if p["kind"] == "axes" else p["default"]
        assert getattr(law, p["name"]) == want
        assert p["name"] in cls.__doc__ and p["doc"] in cls.__doc__
    for section in ("Parameters\n----------", "Raises\n------"):
        assert section in cls.__doc__


@pytest.mark.parametrize("kind", KINDS)
def test_bounds_are_enforced_as_declared(kind):
    cls = _cls(kind)
    for p in _axes(LAWS[kind]):
        lo, lo_open, hi = p["bounds"]
        edge = list(p["default"])
        edge[0] = lo
        if lo_open:
            with pytest.raises(hauv.ParameterError, match=p["name"]):
                cls(**{p["name"]: tuple(edge)})
        else:
            cls(**{p["name"]: tuple(edge)})  # the closed end is allowed
            edge[0] = np.nextafter(lo, -np.inf)
            with pytest.raises(hauv.ParameterError, match=p["name"]):
                cls(**{p["name"]: tuple(edge)})
        if hi < 1e300:
            edge = list(p["default"])
            edge[2] = np.nextafter(hi, np.inf)
            with pytest.raises(hauv.ParameterError, match=p["name"]):
                cls(**{p["name"]: tuple(edge)})


@pytest.mark.parametrize("kind", KINDS)
def test_a_misspelt_keyword_is_refused_with_the_right_name(kind):
    cls, name = _cls(kind), LAWS[kind]["params"][0]["name"]
    typo = name + name[-1]
    with pytest.raises(hauv.HauvTypeError, match=f"did you mean {name!r}"):
        cls(**{typo: 1.0})


@pytest.mark.parametrize("kind", KINDS)
def test_value_equality_replace_and_pickle(kind):
    import pickle

    cls = _cls(kind)
    p = _axes(LAWS[kind])[0]
    changed = dataclasses.replace(cls(), **{p["name"]: 2.0})
    assert changed == cls(**{p["name"]: (2.0, 2.0, 2.0)}) != cls()
    assert hash(changed) == hash(cls(**{p["name"]: 2.0}))
    assert pickle.loads(pickle.dumps(changed)) == changed


@pytest.mark.parametrize("kind", KINDS)
def test_every_parameter_has_a_command_line_option(kind):
    """--help lists each parameter's option; given, it reaches the law that is run."""
    info = LAWS[kind]
    text = build_parser()._subparsers._group_actions[0].choices["simulate"].format_help()
    for p in info["params"]:
        assert f"--{p['option']}" in text
    from hauv.cli import controller_from_args

    argv = ["simulate", "--controller", info["short"]]
    expected = {}
    for p in info["params"]:
        if p["kind"] == "axes":
            argv += [f"--{p['option']}", "1", "2", "3"]
            expected[p["name"]] = (1.0, 2.0, 3.0)
        else:
            argv += [f"--{p['option']}"]
            expected[p["name"]] = not p["default"]
    law = controller_from_args(build_parser().parse_args(argv))
    assert law == _cls(kind)(**expected)


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


@pytest.mark.parametrize("kind", KINDS)
def test_a_controller_table_builds_the_law(tmp_path, kind):
    info = LAWS[kind]
    values = {p["name"]: (not p["default"]) if p["kind"] == "flag" else tuple(2.0 * x for x in p["default"])
              for p in info["params"]}
    body = f'[controller]\nkind = "{kind}"\n' + "".join(f"{k} = {_toml_value(v)}\n" for k, v in values.items())
    f = tmp_path / "law.toml"
    f.write_text(body)
    law = hauv.io.controller(hauv.io.load(f), str(f))
    assert law == _cls(kind)(**values)


def test_a_controller_table_with_a_wrong_key_names_file_and_key(tmp_path):
    f = tmp_path / "law.toml"
    f.write_text('[controller]\nkind = "pd"\nlam = [1.0, 1.0, 1.0]\n')
    with pytest.raises(hauv.HauvTypeError, match=r"law\.toml.*'lam'"):
        hauv.io.controller(hauv.io.load(f), str(f))
    f.write_text('[controller]\nkind = "lqr"\n')
    with pytest.raises(hauv.HauvError, match="lqr"):
        hauv.io.controller(hauv.io.load(f), str(f))
    f.write_text('[controller]\nkind = "pd"\nkp = [1.0, "2", 3.0]\n')
    with pytest.raises(hauv.HauvError, match="kp"):
        hauv.io.load(f)


def test_the_cli_runs_the_files_controller(tmp_path, capsys):
    f = tmp_path / "law.toml"
    f.write_text('duration = 2.0\n[controller]\nkind = "pd"\nkp = [50.0, 50.0, 20.0]\n')
    assert main(["simulate", "--config", str(f)]) == 0
    from_file = capsys.readouterr().out
    assert from_file.startswith("PD")
    assert main(["simulate", "--duration", "2", "--controller", "pd", "--kp", "50", "50", "20"]) == 0
    assert capsys.readouterr().out == from_file


def test_the_core_refuses_a_parameter_the_law_does_not_have():
    with pytest.raises(hauv.ParameterError, match="lam"):
        _hauv.ControlLaw(("pd", [("lam", [1.0, 1.0, 1.0])]), hauv.VehicleParams().to_list())


@pytest.mark.parametrize("kind", KINDS)
def test_integrate_steps_only_a_laws_own_memory(kind):
    """A law without memory (PD, the paper's sliding mode) leaves the caller's integral as
    it is; one with memory steps it (and holds it when saturated)."""
    law = _cls(kind)()
    z, state = np.array([1.0, 2.0, 3.0]), [-0.1, 0.2, 0.0, 0.0, 0.0, 0.0]
    stepped = law.integrate(z, state, dt=0.01)
    np.testing.assert_array_equal(law.integrate(z, state, dt=0.01, saturated=True), z)
    has_memory = kind == "super_twisting"
    assert (not np.array_equal(stepped, z)) == has_memory


def test_positional_arguments_are_checked_too():
    with pytest.raises(hauv.HauvTypeError, match="at most 2"):
        hauv.PD(1.0, 2.0, 3.0)
    with pytest.raises(hauv.HauvTypeError, match="twice"):
        hauv.PD(1.0, kp=2.0)


FLAGS = [(kind, p) for kind in KINDS for p in LAWS[kind]["params"] if p["kind"] == "flag"]


@pytest.mark.parametrize("kind, p", FLAGS, ids=[f"{k}-{p['name']}" for k, p in FLAGS])
def test_a_flag_option_turns_back_what_the_file_set(tmp_path, kind, p):
    """--x and --no-x both exist: a file's [controller] that turned a flag away from its
    default can be turned back from the command line, and no option leaves the file's."""
    from hauv.cli import controller_from_args

    f = tmp_path / "law.toml"
    f.write_text(f'[controller]\nkind = "{kind}"\n{p["name"]} = {_toml_value(not p["default"])}\n')
    positive = p["option"].removeprefix("no-")
    back = f"--{positive}" if p["default"] else f"--no-{positive}"
    parse = lambda *extra: build_parser().parse_args(["simulate", "--config", str(f), *extra])  # noqa: E731
    assert getattr(controller_from_args(parse()), p["name"]) is (not p["default"])
    assert getattr(controller_from_args(parse(back)), p["name"]) is p["default"]


def test_capability_simulate_runs_the_files_controller(tmp_path, monkeypatch):
    """hauv capability --method simulate runs the law of the file's [controller] (it ran
    the paper's SMC whatever the file said), and --controller still chooses another."""
    import hauv.engines.capability as engine
    from hauv.cli import main

    seen = []

    class Stop(Exception):
        pass

    def capture(**kwargs):
        seen.append(kwargs["controller"])
        raise Stop  # before any run

    monkeypatch.setattr(engine, "capability", capture)
    f = tmp_path / "v.toml"
    f.write_text('[controller]\nkind = "pd"\nkp = [10.0, 10.0, 5.0]\n')
    for extra in ([], ["--controller", "sta"]):
        with pytest.raises(Stop):
            main(["capability", "--vehicle", str(f), "--method", "simulate", "--out", str(tmp_path / "o"), *extra])
    assert seen == [hauv.PD(kp=(10.0, 10.0, 5.0)), hauv.SuperTwisting()]
