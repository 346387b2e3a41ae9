"""Reproduce the paper's Section IV: the four runs behind Figs. 5-8, 10 and 11, their
figures, their metrics and the comparison with what the paper reports."""

from __future__ import annotations

import functools
import sys
import time
from pathlib import Path
from typing import Any, Callable, NamedTuple

import numpy as np

from .._optional import require
from ..io import json_safe, write_json
from . import claims as paper
from ..model.control import PD, Law, SlidingMode
from ..model.faults import ThrusterFault
from ..engines.montecarlo import monte_carlo
from ..model.scenario import Scenario
from ..engines.simulation import simulate
from ..results.run import Run


class PaperRun(NamedTuple):
    group: str
    name: str
    label: str
    scenario: Callable[[], Scenario]
    controller: Callable[[], Law]
    allocation: str


# The third thruster (index 2) dies 10 s into the paper simulation and the allocator knows
# half a second later: what Fig. 11 claims for saturation-aware allocation, with a cause the
# model can show (docs/model.md's plant saturates too little for the paper's own Fig. 11 case).
FAILURE = ThrusterFault(thruster=2, at=10.0, remaining=0.0, known_after=0.5)


def failure_scenario() -> Scenario:
    return Scenario.paper_simulation().replace(faults=(FAILURE,))


# Whether the failed vehicle keeps its heading depends on the draw: three thrusters hold at
# most 0.49-0.61 m/s of current over the directions it wanders through, and the current
# reaches 0.6 m/s, with drag up to 35 % above nominal. One draw can be either side of that
# line, so the study runs both allocations on the same FAILURE_RUNS draws. Its heading claim
# is the share of runs that lose the heading (more than LOST_HEADING_DEG): clip's heading
# error is bimodal (runs hold near 10 deg or lose 120 deg and more), so its median would
# hang on how the runs split. Its position claim is the median. Its figure shows the run at
# exact's (lower) median heading error.
FAILURE_RUNS = 200
FAILURE_ALLOCATIONS = ("exact", "clip")
LOST_HEADING_DEG = 30.0


def failure_study(seed: int) -> tuple[dict, dict[str, Run], dict]:
    """The failure study over FAILURE_RUNS runs of hauv.monte_carlo(seed=seed) per allocation:
    {allocation: each metric's median, and heading_lost_share: the share of runs whose largest
    heading error exceeds LOST_HEADING_DEG}, the run at exact's lower median heading error
    under each allocation (the same run seed), and what was done (for metrics.json)."""

    scn = failure_scenario()
    sweeps = {a: monte_carlo(scn, runs=FAILURE_RUNS, controller=SlidingMode(), allocation=a, seed=seed, progress=False)
              for a in FAILURE_ALLOCATIONS}
    # np.median, not nanmedian: a diverged run (NaN metrics) must show in the median; NaN
    # also counts as a lost heading.
    stats = {a: {name: float(np.median(v)) for name, v in res.metrics.items()} for a, res in sweeps.items()}
    lost = {a: int(np.sum(~(res.metrics["max_heading_error_deg"] <= LOST_HEADING_DEG))) for a, res in sweeps.items()}
    for a in FAILURE_ALLOCATIONS:
        stats[a]["heading_lost_share"] = lost[a] / FAILURE_RUNS
    heading = sweeps["exact"].metrics["max_heading_error_deg"]
    median_run = int(np.argsort(heading, kind="stable")[(FAILURE_RUNS - 1) // 2])
    run_seed = int(sweeps["exact"].run_seeds[median_run])
    runs = {a: simulate(scn, SlidingMode(), allocation=a, seed=run_seed) for a in FAILURE_ALLOCATIONS}
    about = {"runs": FAILURE_RUNS, "sweep_seed": seed, "statistic": "median over the runs, and heading_lost_share",
             "lost_heading_deg": LOST_HEADING_DEG, "figure_run": median_run, "figure_run_seed": run_seed,
             "runs_losing_heading": lost}
    return stats, runs, about


@functools.lru_cache(maxsize=2)
def designed_gain(current_feedforward: bool):
    """The switching gain hauv.design derives for the paper's +-35 % and a current up to
    0.6 m/s (measured or not) in the default envelope: what Eq. 47 asks of beta."""
    from ..engines.design import switching_gain

    return switching_gain(uncertainty=0.35, current_speed_max=0.6, current_feedforward=current_feedforward)


# The paper's SMC ran its experiment without measuring the current, hence no feed-forward;
# Fig. 11 repeats that experiment with per-thruster clipping instead of saturation-aware allocation.
PAPER_RUNS: tuple[PaperRun, ...] = (
    PaperRun("simulation", "smc", "simulation, SMC", Scenario.paper_simulation, SlidingMode, "exact"),
    PaperRun("experiment", "smc", "experiment, SMC", Scenario.paper_experiment,
             lambda: SlidingMode(current_feedforward=False), "exact"),
    PaperRun("experiment", "pd", "experiment, PD", Scenario.paper_experiment, PD, "exact"),
    PaperRun("experiment", "smc_clip", "experiment, SMC, clip allocation", Scenario.paper_experiment,
             lambda: SlidingMode(current_feedforward=False), "clip"),
    # Beyond the paper: the same experiment with the offset-free (integral) sliding surface.
    PaperRun("experiment", "smc_offset_free", "experiment, offset-free SMC", Scenario.paper_experiment,
             lambda: SlidingMode(current_feedforward=False, offset_free=True), "exact"),
    # Beyond the paper: its SMC with the switching gain Eq. 47 asks for (hauv.design) in place of 0.5.
    PaperRun("simulation", "smc_designed", "simulation, SMC, designed beta", Scenario.paper_simulation,
             lambda: designed_gain(True).law(), "exact"),
    PaperRun("experiment", "smc_designed", "experiment, SMC, designed beta", Scenario.paper_experiment,
             lambda: designed_gain(False).law(), "exact"),
)

FIGURES = ("fig05_current.png", "fig06_trajectory.png", "fig07_states.png", "fig08_forces.png",
           "fig10_experiment_smc_vs_pd.png", "fig11_clip_vs_exact.png", "fig11b_failure_exact_vs_clip.png",
           "design_gain_experiment.png", "capability_paper_currents.png")

# The paper's currents relative to the bow while the vehicle turns: (label, speed, relative
# direction at the start and at the end of the turn), from Scenario.paper_simulation and
# paper_experiment (current direction minus heading).
PAPER_CURRENTS = (("simulation", 0.5, 60.0, 60.0 - 90.0), ("experiment", 0.514, 90.0, 90.0 - 120.0))


@functools.lru_cache(maxsize=1)  # the figure and metrics.json share one computation
def capability_on_paper_currents() -> tuple[Any, dict]:
    """The paper vehicle's static envelope (exact allocation, every single failure) and, for
    each of the paper's currents, the least speed the envelope holds over the relative
    directions the current sweeps through during the turn, intact and with the worst
    failure, and the current's share of it (above 1: not held there)."""
    from ..engines.capability import capability

    cap = capability(directions_deg=range(0, 360, 5))
    rel = (cap.directions_deg + 180.0) % 360.0 - 180.0
    out = {"numbers_mps": cap.numbers}
    for label, speed, first, last in PAPER_CURRENTS:
        lo, hi = sorted((first, last))
        arc = (rel >= lo - 1e-9) & (rel <= hi + 1e-9)
        intact, worst = float(cap.speed[arc].min()), float(cap.worst_failure[arc].min())
        out[label] = {"speed_mps": speed, "relative_directions_deg": [first, last],
                      "least_held_intact_mps": intact, "least_held_worst_failure_mps": worst,
                      "share_of_intact": speed / intact, "share_of_worst_failure": speed / worst}
    return cap, out


def design_metrics() -> dict:
    """The designed gains with their terms, and whether the paper's beta = 0.5 satisfies Eq. 47
    (the bound, and the worst state the counterexample search finds)."""
    out = {}
    for key, ff in (("current_measured", True), ("current_unmeasured", False)):
        g = designed_gain(ff)
        paper_check = g.check((0.5, 0.5, 0.5))
        out[key] = {"beta": g.beta, "terms": g.terms, "paper_beta_satisfies": paper_check.satisfies,
                    "paper_beta_counterexample": paper_check.counterexample,
                    "paper_beta_worst_lyapunov_rate": paper_check.worst.lyapunov_rate,
                    "designed_beta_counterexample": g.check().counterexample}
    return out


def _figure_makers(runs: dict[tuple[str, str], Run], failure_run: int) -> list[tuple[str, Callable]]:
    """(file name, function drawing it) for every figure, in FIGURES order."""
    from .. import plotting

    sim, smc = runs["simulation", "smc"], runs["experiment", "smc"]
    title = f"Simulation, SMC (seed {sim.seed})"
    makers = [(name, functools.partial(plotting.plot_run, sim, panels=(group,), title=title))
              for name, group in zip(FIGURES[:4], plotting.PANEL_GROUPS)]
    # (runs, scenario, what is compared); every title names the seed, as the ones above do.
    comparisons = (
        ({"SMC": smc, "PD": runs["experiment", "pd"], "offset-free SMC (hauv)": runs["experiment", "smc_offset_free"]},
         "Experiment scenario (cf. Fig. 10)", "SMC without current feed-forward vs PD, and hauv's offset-free SMC"),
        ({"saturation-aware allocation (exact)": smc, "per-thruster clipping (clip)": runs["experiment", "smc_clip"]},
         "Experiment scenario (cf. Fig. 11)", "SMC with exact vs clip allocation"),
        ({"exact allocation": runs["failure", "exact"], "per-thruster clipping (clip)": runs["failure", "clip"]},
         f"Thruster {FAILURE.thruster} dead from {FAILURE.at:g} s (known {FAILURE.known_after:g} s later)",
         f"exact vs clip, run {failure_run} of 0-{FAILURE_RUNS - 1} (exact's median heading error)"),
        ({"SMC, paper's beta 0.5": smc,
          "SMC, designed beta " + "/".join(f"{b:.0f}" for b in designed_gain(False).beta): runs["experiment", "smc_designed"]},
         "Experiment scenario", "the switching gain Eq. 47 asks for (hauv.design) vs the paper's"),
    )
    makers += [(name, functools.partial(plotting.plot_comparison, group_runs,
                                        title=f"{where}, seed {sim.seed}: {what}"))
               for name, (group_runs, where, what) in zip(FIGURES[4:], comparisons)]
    # One mark per point: both turns end with the current at -30 deg, 0.5 and 0.514 m/s.
    points: dict = {}
    for label, speed, first, last in PAPER_CURRENTS:
        points.setdefault(first, []).append((label, speed, "start"))
        points.setdefault(last, []).append((label, speed, "end of turn"))
    marks = [(d, max(s for _, s, _ in at), " / ".join(f"{label} {s:g} m/s" for label, s, _ in at) + f" ({at[0][2]})")
             for d, at in points.items()]
    makers.append((FIGURES[-1], lambda: plotting.plot_capability({"exact": capability_on_paper_currents()[0]},
                                                                 marks=marks)))
    return makers


def reproduce(out_dir, seed: int = 0, progress: bool = True) -> dict:
    """Run the paper's four cases with one seed (the uncertainty draw and current), write
    the figures and metrics.json to out_dir, and return the nested metrics:
    {"simulation": {"smc": {...}}, "experiment": {"smc", "pd", "smc_clip"}, "seed",
    "paper_comparison": rows of hauv.paper.claims.compare}. NaN metrics become None."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    # The runs take milliseconds and the figures seconds, so the bar counts both.
    tqdm = require("tqdm", "hauv reproduce's progress bar").tqdm
    with tqdm(total=len(PAPER_RUNS) + 1 + len(FIGURES), desc="reproduce", unit="step",
              disable=not progress, file=sys.stderr) as bar:
        runs: dict[tuple[str, str], Run] = {}
        for case in PAPER_RUNS:
            bar.set_postfix_str(case.label)
            runs[case.group, case.name] = simulate(case.scenario(), case.controller(), allocation=case.allocation,
                                                   seed=seed)
            bar.update()
        bar.set_postfix_str(f"failure study, {FAILURE_RUNS} runs per allocation")
        failure_stats, failure_runs, failure_about = failure_study(seed)
        runs.update({("failure", a): run for a, run in failure_runs.items()})
        bar.update()
        simulated = time.perf_counter()
        # Imported here, after the runs, so that the command line can load it (matplotlib,
        # a second) while they run.
        from .. import plotting

        def drawn(path) -> None:  # as each figure is written (from the thread that hears of it)
            bar.set_postfix_str(Path(path).name)
            bar.update()

        def alongside() -> dict:
            """While the other figures are drawn: the envelope (computed for its figure, cached
            for metrics.json) and the gain checks."""
            plotting.save(envelope(), out / FIGURES[-1])
            drawn(FIGURES[-1])
            return design_metrics()

        *makers, (_, envelope) = _figure_makers(runs, failure_about["figure_run"])
        # The comparisons (five panels of up to three 90 s runs) first, the one-group figures
        # after: the costliest first, so that the two workers finish together.
        makers = makers[4:] + makers[:4]
        design = plotting.save_all({out / name: make for name, make in makers}, alongside=alongside, done=drawn)

    metrics: dict = {}
    for (group, name), run in runs.items():
        metrics.setdefault(group, {})[name] = run.metrics
    # The failure study's claims are about its statistics; its figure's run is recorded beside them.
    metrics["failure"] = failure_stats
    metrics["failure_study"] = failure_about
    metrics["seed"] = seed
    metrics["capability"] = capability_on_paper_currents()[1]
    metrics["design"] = design
    metrics = json_safe(metrics)
    metrics["paper_comparison"] = json_safe(paper.compare(metrics))
    write_json(out / "metrics.json", metrics)
    (out / "comparison.md").write_text(paper.format_markdown(metrics["paper_comparison"]))
    if progress:
        done = time.perf_counter()
        print(f"{len(PAPER_RUNS)} runs and the failure study in {simulated - start:.2f} s, "
              f"{len(FIGURES)} figures, the capability envelope and the gain checks in {done - simulated:.1f} s",
              file=sys.stderr)
    return metrics


__all__ = ["reproduce", "PAPER_RUNS", "FIGURES", "json_safe", "write_json"]
