"""The package's shape: `import hauv` loads numpy and the core only, the optional
dependencies load when first used and their absence is named, and no module imports the
package root (the layers themselves are import-linter's contracts in pyproject.toml)."""

import subprocess
import sys
import textwrap

import grimp
import pytest

EXTRAS = ("matplotlib", "pandas", "pyarrow", "tqdm", "dask", "scipy", "hypothesis", "numba", "gymnasium")


def _run(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=300)


def test_import_hauv_loads_no_optional_dependency():
    out = _run(f"""
        import sys
        import hauv
        print(sorted(m for m in {EXTRAS!r} if m in sys.modules))
    """)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


# Makes every optional dependency unimportable, as on a machine without the extras.
_BLOCK = f"""
import sys
class _Absent:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {EXTRAS!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}")
sys.meta_path.insert(0, _Absent())
"""


def test_simulate_and_monte_carlo_run_without_the_extras():
    out = _run(_BLOCK + """
        import hauv
        sc = hauv.Scenario.paper_simulation().replace(duration=2.0)
        run = hauv.simulate(sc, hauv.SlidingMode(), seed=1)
        mc = hauv.monte_carlo(sc, runs=8, seed=0, progress=False)
        cap = hauv.capability(directions_deg=[0.0, 90.0])
        print(run.metrics["max_position_error_m"] > 0, mc.runs, cap.speed.shape)
    """.replace("\n        ", "\n"))
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["True", "8", "(2,)"]


@pytest.mark.parametrize("call, extra", [
    ("hauv.simulate(sc).plot()", "plot"),
    ("hauv.simulate(sc).to_pandas()", "tables"),
    ("hauv.monte_carlo(sc, runs=2, progress=True)", "progress"),
])
def test_a_missing_extra_names_the_pip_install(call, extra):
    out = _run(_BLOCK + f"""
import hauv
sc = hauv.Scenario.paper_simulation().replace(duration=1.0)
try:
    {call}
except ImportError as exc:
    print(exc)
""")
    assert out.returncode == 0, out.stderr
    assert f"pip install 'hauv[{extra}]'" in out.stdout


def test_the_library_chooses_no_matplotlib_backend():
    out = _run("""
        import matplotlib
        matplotlib.use("svg")
        import hauv, hauv.plotting
        hauv.simulate(hauv.Scenario(duration=1.0)).plot()
        print(matplotlib.get_backend())
    """)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "svg"


def test_no_module_imports_the_package_root_but_for_the_core():
    """`from .. import _hauv` is the one import of `hauv` itself inside the package (the
    linter reads it as one, and ignores it); any other would run back up through the root
    and around the layers."""
    graph = grimp.build_graph("hauv", cache_dir=None)
    bad = []
    for module in graph.modules:
        if module == "hauv" or not graph.direct_import_exists(importer=module, imported="hauv"):
            continue
        for d in graph.get_import_details(importer=module, imported="hauv"):
            if d["line_contents"] not in ("from .. import _hauv", "from . import _hauv"):
                bad.append((module, d["line_number"], d["line_contents"]))
    assert not bad, bad


def test_the_layers_contract_holds():
    """pyproject.toml's contracts, checked by import-linter's command (`lint-imports`)."""
    import pathlib
    import shutil

    exe = pathlib.Path(sys.executable).parent / "lint-imports"
    cmd = str(exe) if exe.exists() else shutil.which("lint-imports")
    assert cmd, "import-linter is not installed (pip install '.[test]')"
    root = pathlib.Path(__file__).resolve().parents[1]
    out = subprocess.run([cmd, "--no-cache"], capture_output=True, text=True, timeout=300, cwd=root)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "0 broken" in out.stdout


def test_one_version_everywhere():
    """hauv.__version__ (python/hauv/_version.py) is pyproject's and the Rust workspace's."""
    import pathlib

    import hauv

    tomllib = pytest.importorskip("tomllib" if sys.version_info >= (3, 11) else "tomli")

    root = pathlib.Path(__file__).resolve().parents[1]
    assert tomllib.loads((root / "pyproject.toml").read_text())["project"]["version"] == hauv.__version__
    assert tomllib.loads((root / "Cargo.toml").read_text())["workspace"]["package"]["version"] == hauv.__version__
