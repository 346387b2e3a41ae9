"""Sphinx configuration of hauv's documentation (the `docs` extra):
`sphinx-build -W --keep-going -n docs OUT`."""

from pathlib import Path

import hauv

project = "hauv"
author = "the hauv developers"
release = version = hauv.__version__

extensions = ["sphinx.ext.autodoc", "sphinx.ext.autosummary", "numpydoc", "myst_parser"]
source_suffix = {".md": "markdown", ".rst": "restructuredtext"}
exclude_patterns = ["_build", "_generated", "conftest.py", "figures/*.md"]
myst_enable_extensions = ["dollarmath"]
myst_heading_anchors = 3

# No intersphinx: CI reaches PyPI only. Signatures carry no type hints, so nitpicky mode
# (-n) checks hauv's own references and not numpy's or matplotlib's.
autodoc_typehints = "none"
autosummary_generate = True
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False

html_theme = "pydata_sphinx_theme"
html_title = f"hauv {release}"
templates_path = ["_templates"]


def _literal_bars(app, what, name, obj, options, lines):
    """The core's law docs write |s| and |rho_dot| as in the paper; in reST a bar starts a
    substitution, so they are escaped here (the docstrings themselves stay plain text)."""
    lines[:] = [line.replace("|", r"\|") for line in lines]


GENERATED = Path(__file__).parent / "_generated"


def _reproduce(app):
    """The paper page's table and figures, made by `hauv reproduce` (seed 0) at each build
    unless present: nothing on that page is copied by hand. Delete docs/_generated to redo."""
    out = GENERATED / "paper"
    if not (out / "comparison.md").exists():
        import matplotlib

        matplotlib.use("Agg")
        from hauv.paper.reproduce import reproduce

        reproduce(out, seed=0, progress=False)


# The guides' figures: each made by the CLI command that the guide quotes, into
# docs/_generated/<name>, unless present.
GUIDE_FIGURES = {
    "montecarlo": ["montecarlo", "--runs", "2000", "--controller", "smc", "--controller", "pd", "--no-progress"],
    "failures": ["montecarlo", "--runs", "1000", "--random-fault", "5", "50", "--allocation", "exact", "--no-progress"],
    "capability": ["capability"],
    "sobol": ["sobol", "--samples", "256", "--duration", "30", "--no-progress"],
    "worst_case": ["worst-case", "--budget", "3000", "--duration", "30", "--compare-random"],
}


def _guide_figures(app):
    """Run each of GUIDE_FIGURES' commands (quietly) unless its folder is there."""
    import contextlib
    import io

    from hauv.cli import main

    for name, argv in GUIDE_FIGURES.items():
        out = GENERATED / name
        if not out.exists():
            with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
                code = main([*argv, "--out", str(out)])
            if code != 0:
                raise RuntimeError(f"hauv {' '.join(argv)} failed with exit code {code}")


# docs/guides/recovery.md's figures: one per vehicle, made by hauv.study.recovery.
RECOVERY_FIGURES = {
    "paper": lambda hauv: hauv.Scenario.paper_simulation().replace(current=hauv.Current.gauss_markov(0.3, 60.0)),
    "bluerov2_heavy": lambda hauv: hauv.Scenario(vehicle=hauv.VehicleParams.bluerov2_heavy(),
                                                 thrusters=hauv.ThrusterLayout.bluerov2_heavy(), target=(0.0, 0.0, 90.0),
                                                 current=hauv.Current.gauss_markov(0.3, 60.0)),
}
RECOVERY_FAILURES = {"paper": None, "bluerov2_heavy": [0, 1, 2, 3, (0, 1), (0, 2)]}


def _recovery_figures(app):
    """docs/guides/recovery.md's figures, made by hauv.study.recovery at each build unless present."""
    out = GENERATED / "recovery"
    if all((out / f"{name}.png").exists() for name in RECOVERY_FIGURES):
        return
    import matplotlib

    matplotlib.use("Agg")
    import hauv
    from hauv.plotting import save
    from hauv.study import recovery

    out.mkdir(parents=True, exist_ok=True)
    for name, make in RECOVERY_FIGURES.items():
        save(recovery(make(hauv), failures=RECOVERY_FAILURES[name]).plot(), out / f"{name}.png")


def _sensor_figures(app):
    """docs/guides/sensors.md's figure: the boundary layer's trade under the default kit and
    EKF, made by hauv.study.boundary_layer at each build unless present."""
    out = GENERATED / "sensors" / "boundary_layer.png"
    if out.exists():
        return
    import matplotlib

    matplotlib.use("Agg")
    import hauv
    from hauv.plotting import save

    out.parent.mkdir(parents=True, exist_ok=True)
    sc = hauv.Scenario.paper_simulation().replace(duration=30.0, sensors=hauv.Sensors(), estimator=hauv.Estimator.ekf())
    # A switching gain that matters (the paper's 0.5 N is below the noise's own force).
    law = hauv.SlidingMode(beta=(20.0, 20.0, 5.0))
    save(hauv.study.boundary_layer(sc, runs=30, law=law).plot().figure, out)


# docs/guides/failures.md's figure of excursion against detection delay: thruster 3 of the
# paper simulation dead from 20 s, 1000 runs per delay (hauv.study.detection_delay's defaults).
DELAY_FIGURE = GENERATED / "delay" / "excursion_vs_delay.png"


def _delay_figure(app):
    """The excursion against detection delay, made by hauv.study.detection_delay at each
    build unless present."""
    if DELAY_FIGURE.exists():
        return
    import matplotlib

    matplotlib.use("Agg")
    import hauv
    from hauv.plotting import save

    DELAY_FIGURE.parent.mkdir(parents=True, exist_ok=True)
    save(hauv.study.detection_delay(runs=1000, seed=0).plot(), DELAY_FIGURE)


def setup(app):
    app.connect("autodoc-process-docstring", _literal_bars)
    app.connect("builder-inited", _reproduce)
    app.connect("builder-inited", _guide_figures)
    app.connect("builder-inited", _recovery_figures)
    app.connect("builder-inited", _sensor_figures)
    app.connect("builder-inited", _delay_figure)
