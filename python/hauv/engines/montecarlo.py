"""Monte Carlo robustness studies: thousands of runs of one scenario under independent
uncertainty and current draws, in Rust on every core or on a Dask cluster.

Run i of a sweep seeded with `seed` has run seed `run_seeds[i]`, derived from (seed, i)
alone: `hauv.simulate(scenario, seed=run_seeds[i])` reproduces it exactly, and results are
bit-identical for any thread count, chunking, scheduler or machine.
"""

from __future__ import annotations

import math
import time
from typing import Mapping, Optional

import numpy as np

from .. import _hauv
from .._optional import require
from .._validate import MAX_ANGLE_RAD, HauvTypeError, ParameterError, ShapeError, angle_deg, count, flag, instance, rows
from .._validate import seed as check_seed
from ..model.control import LAW_NAMES, LAW_TYPES, Law, NativeController, SlidingMode
from ..model.faults import RandomFault
from ..model.metrics import ESTIMATION_METRIC_NAMES, METRIC_NAMES, WRENCH_METRIC_NAMES, energy_names
from ..model.measured_current import MeasuredCurrent
from ..model.scenario import Scenario
from ..model.vehicle import FACTOR_NAMES
from ..results.montecarlo import Comparison, MonteCarloResult, fault_draws
from .simulation import run_spec
# Per-run results take about 200 bytes; beyond this a single call would need tens of GB.
MAX_RUNS = 50_000_000
# Kept trajectories beyond this many bytes would exhaust a workstation's memory.
MAX_KEPT_BYTES = 8 * 2**30
MAX_THREADS = 1024


def _sweep_chunk(spec: dict, seed: int, start: int, count: int, threads: int, keep_every: int,
                 factors=None, current=None, run_seeds=None) -> dict:
    """One chunk of a sweep (with its rows of a design); runs wherever it is called
    (locally or on a Dask worker, where an array arrives unpickled at any byte offset: the
    core reads C-contiguous, aligned memory)."""
    aligned = lambda a, t: None if a is None else np.require(a, dtype=t, requirements=["C", "A"])  # noqa: E731
    return _hauv.monte_carlo(spec, seed, start, count, threads, keep_every, None, aligned(factors, np.float64),
                             aligned(current, np.float64), aligned(run_seeds, np.uint64))


def _run_seeds(value, runs: int) -> Optional[np.ndarray]:
    """`run_seeds` as a C-contiguous uint64 array of one seed per run (or None): integers in
    [0, 2**64) only, no bools or floats."""
    if value is None:
        return None
    a = np.asarray(value)
    if a.dtype.kind not in "iu" or a.dtype == np.bool_:
        raise HauvTypeError(f"run_seeds must be an array of integer seeds, got {a.dtype} values")
    if a.shape != (runs,):
        raise ShapeError(f"run_seeds must have shape ({runs},), one seed per run, got {a.shape}")
    if a.dtype.kind == "i" and (a < 0).any():
        raise ParameterError("run_seeds is invalid: seeds are integers in [0, 2**64), got a negative one")
    return np.ascontiguousarray(a, dtype=np.uint64)


def _design(scenario: Scenario, runs: Optional[int], factors, current_factors):
    """The number of runs and the design's columns (C-contiguous float64, or None), checked:
    factors (n, 13) finite and > 0, current_factors (n, 2) finite, the same n, and `runs`
    (if given) equal to it."""
    given = {name: a for name, a in (("factors", factors), ("current_factors", current_factors)) if a is not None}
    if not given:
        return (1000 if runs is None else count("runs", runs, 1, MAX_RUNS)), None, None
    width = {"factors": len(FACTOR_NAMES), "current_factors": 2}
    arrays = {name: rows(name, a, width[name]) for name, a in given.items()}
    n = {a.shape[0] for a in arrays.values()}
    if len(n) > 1:
        raise ShapeError(f"factors and current_factors must have one row per run each, got {arrays['factors'].shape[0]} "
                         f"and {arrays['current_factors'].shape[0]} rows")
    (n,) = n
    if n > MAX_RUNS:
        raise ShapeError(f"a design has at most {MAX_RUNS} rows, got {n}")
    if runs is not None and count("runs", runs, 1, MAX_RUNS) != n:
        raise ParameterError(f"runs = {runs} is invalid: the design gives {n} runs (one per row); leave runs out")
    f = arrays.get("factors")
    if f is not None and not (f > 0).all():
        bad = np.flatnonzero(~(f > 0).all(axis=1))
        raise ParameterError(f"factors is invalid: rows {bad[:10].tolist()} have a factor <= 0 (each is a multiplier "
                             "of the nominal parameter, > 0)")
    c = arrays.get("current_factors")
    if c is not None and isinstance(scenario.current, MeasuredCurrent):
        raise ParameterError("current_factors is invalid with a measured current: a mean speed and direction per run "
                             "need the scenario's current to be a hauv.Current (Gauss-Markov)")
    if c is not None and not (c[:, 0] >= 0).all():
        bad = np.flatnonzero(c[:, 0] < 0)
        raise ParameterError(f"current_factors is invalid: rows {bad[:10].tolist()} have a mean speed < 0 m/s")
    if c is not None:
        far = np.flatnonzero(np.abs(np.radians(c[:, 1])) > MAX_ANGLE_RAD)
        if far.size:
            angle_deg(f"current_factors row {far[0]}: direction", float(c[far[0], 1]))
    return n, f, c


def monte_carlo(
    scenario: Optional[Scenario] = None,
    runs: Optional[int] = None,
    controller: Optional[Law] = None,
    allocation: str = "exact",
    seed: int = 0,
    threads: Optional[int] = None,
    client=None,
    progress: bool = True,
    keep_every: Optional[int] = None,
    weights=None,
    chunk_size: Optional[int] = None,
    priority=None,
    random_fault: Optional[RandomFault] = None,
    factors=None,
    current_factors=None,
    run_seeds=None,
) -> MonteCarloResult:
    """Run `runs` closed-loop simulations of `scenario` (default 1000), each with its own
    uncertainty draw and current realisation, and reduce each to its metrics while it runs.

    A design gives the runs' draws instead (any design: a grid, a Latin hypercube, Saltelli's
    for Sobol indices), one run per row, at full speed: `factors`, an (n, 13) array of the
    plant's uncertainty factors (columns as FACTOR_NAMES, multipliers of the nominal
    parameters, as `MonteCarloResult.factors` holds them: a result's own factors given back
    reproduce its metrics bit for bit), and `current_factors`, an (n, 2) array of each run's
    mean current speed (m/s) and direction (deg), its current the scenario's with those two
    replaced (as `dataclasses.replace(current, speed=..., direction_deg=...)`: bounds left None
    follow the mean). What a design leaves out (the current's noise, a random failure, the
    factors without `factors`) is drawn from each run's seed as usual. `run_seeds`, an (n,)
    array of integer seeds, gives each run its own seed instead of the one derived from (seed,
    index): the same seed for every row runs every point of a design on the same current
    noise (common random numbers), as `hauv.study.sobol` does.

    threads: rayon threads (None: every core). client: a dask.distributed.Client; the runs
    are split into chunks of `chunk_size` that run on the workers, with identical results.
    keep_every: also keep every N-th state of each run. weights (N,) and priority (3,) are
    hauv.allocate's. random_fault: a hauv.RandomFault giving every run one failure, its
    thruster and time (and kind, value and delay where it gives several or ranges) drawn
    from the run's seed (recorded in `fault_thruster`, `fault_at`, `fault_kind`,
    `fault_value`, `fault_known_after`, and when the allocator learnt, `fault_known_at`).
    A run that diverges is marked `diverged` with NaN metrics; the sweep goes on. Ctrl-C
    stops it within a second. Where the thrusters have curves (`hauv.ThrusterCurve`), the
    metrics also hold each run's energy (`hauv.ENERGY_METRIC_NAMES`, and each thruster's);
    where the runs have failures (the scenario's faults or random_fault), the wrench the
    thrusters did not give (`hauv.WRENCH_METRIC_NAMES`).

    Examples
    --------
    >>> import hauv
    >>> res = hauv.monte_carlo(hauv.Scenario(duration=1.0), runs=8, seed=2, progress=False)
    >>> res.runs, bool(res.metrics["diverged"].any())
    (8, False)
    >>> again = hauv.monte_carlo(hauv.Scenario(duration=1.0), seed=2, progress=False, factors=res.factors)
    >>> bool((again.metrics["max_position_error_m"] == res.metrics["max_position_error_m"]).all())
    True
    """
    scenario = Scenario() if scenario is None else scenario
    controller = SlidingMode() if controller is None else controller
    spec = run_spec(scenario, controller, allocation, weights, priority, random_fault)
    if runs is None and factors is None and current_factors is None and np.ndim(run_seeds) == 1:
        runs = count("runs", len(run_seeds), 1, MAX_RUNS)  # one run per seed given
    runs, design_factors, design_current = _design(scenario, runs, factors, current_factors)
    given_seeds = _run_seeds(run_seeds, runs)
    progress = flag("progress", progress)
    check_workers(client, controller)
    seed = check_seed(seed)
    n_threads = 0 if threads is None else count("threads", threads, 1, MAX_THREADS)
    every = 0 if keep_every is None else count("keep_every", keep_every, 1, 2**63 - 1)
    if chunk_size is not None:
        chunk_size = count("chunk_size", chunk_size, 1, MAX_RUNS)
    kept_bytes = runs * (scenario.steps // every + 1) * 6 * 8 if every else 0
    if kept_bytes > MAX_KEPT_BYTES:
        raise ParameterError(
            f"keep_every = {every} is invalid: keeping every {every}-th state of {runs} runs needs "
            f"{kept_bytes / 2**30:.1f} GiB (at most {MAX_KEPT_BYTES / 2**30:.0f} GiB); keep fewer states or runs"
        )
    t0 = time.perf_counter()
    bar = _progress_bar(runs, progress, type(controller).__name__)
    try:
        if client is None:
            out = _hauv.monte_carlo(spec, seed, 0, runs, n_threads, every, bar.update_to if bar else None,
                                    design_factors, design_current, given_seeds)
        else:
            out = _on_dask(client, spec, seed, runs, n_threads, every, chunk_size, bar, design_factors, design_current,
                           given_seeds)
    finally:
        if bar:
            bar.close()
    metrics = {name: out["metrics"][:, i] for i, name in enumerate(METRIC_NAMES)}
    if "energy" in out:  # the layout has curves: energy per run, and per thruster
        metrics.update((name, out["energy"][:, i]) for i, name in enumerate(energy_names(len(scenario.thrusters))))
    if "estimation" in out:  # sensors or an estimator: each run's estimation errors
        metrics.update((name, out["estimation"][:, i]) for i, name in enumerate(ESTIMATION_METRIC_NAMES))
    if "unallocated" in out:  # failures (listed or random): the wrench the thrusters did not give
        metrics.update((name, out["unallocated"][:, i]) for i, name in enumerate(WRENCH_METRIC_NAMES))
    metrics["diverged"] = out["diverged"]
    metrics["failed"] = out["failed"]
    failures = {int(i): f"control step {step} (t = {step * scenario.dt:g} s): {message}"
                for i, step, message in out["failures"]}
    return MonteCarloResult(
        metrics=metrics,
        run_seeds=out["run_seeds"],
        factors=out["factors"],
        scenario=scenario,
        controller=controller,
        allocation=allocation,
        seed=seed,
        states=out.get("states"),
        keep_every=keep_every,
        fault_thruster=out["fault_thruster"] if random_fault is not None else None,
        fault_at=out["fault_at"] if random_fault is not None else None,
        random_fault=random_fault,
        fault_draws=None if random_fault is None else fault_draws(out),
        elapsed_s=time.perf_counter() - t0,
        failures=failures,
        designed=design_factors is not None or given_seeds is not None,
        current_factors=design_current,
    )


def check_workers(client, controller) -> None:
    """A `client` (if any) that is a dask.distributed.Client, and a controller that can be
    sent to its workers: a HauvTypeError before any work is sent otherwise."""
    if client is None:
        return
    _check_client(client)
    if isinstance(controller, NativeController):
        raise HauvTypeError("controller is a hauv.NativeController, a function pointer in this process, which "
                            "cannot be sent to Dask workers: run it with threads, or give client=None")


def _check_client(client) -> None:
    """A dask.distributed.Client, or a HauvTypeError before any work is sent."""
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise ParameterError("client needs dask.distributed, which is not installed; "
                             "install it with: pip install 'hauv[distributed]'") from exc
    instance("client", client, Client, "a dask.distributed.Client or None")


def _on_dask(client, spec, seed, runs, threads, every, chunk_size, bar, factors=None, current=None,
             run_seeds=None) -> dict:
    from dask.distributed import as_completed

    if chunk_size is None:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        chunk_size = math.ceil(runs / (4 * workers))
    chunk_size = count("chunk_size", chunk_size, 1)
    starts = list(range(0, runs, chunk_size))
    counts = [min(chunk_size, runs - s) for s in starts]
    part = lambda a: [None if a is None else a[s:s + c] for s, c in zip(starts, counts)]  # noqa: E731
    futures = client.map(_sweep_chunk, [spec] * len(starts), [seed] * len(starts), starts, counts,
                         [threads] * len(starts), [every] * len(starts), part(factors), part(current), part(run_seeds),
                         pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    parts: list = [None] * len(futures)
    done = 0
    for fut in as_completed(futures):
        parts[index[fut.key]] = fut.result()
        done += counts[index[fut.key]]
        if bar:
            bar.update_to(done)
    return {key: ([f for p in parts for f in p[key]] if key == "failures" else np.concatenate([p[key] for p in parts]))
            for key in parts[0]}


def _progress_bar(total: int, enabled: bool, label: str):
    if not enabled:
        return None
    tqdm = require("tqdm.auto", "a progress bar (progress=True)").tqdm

    class _Bar(tqdm):
        def update_to(self, done: int) -> None:
            self.update(done - self.n)

    return _Bar(total=total, unit="run", desc=f"monte carlo {label}", smoothing=0.1)


def compare(
    scenario: Optional[Scenario],
    controllers: Mapping[str, Law],
    runs: Optional[int] = None,
    seed: int = 0,
    **kwargs,
) -> Comparison:
    """Monte Carlo of several controllers on the same plants and currents: run i of every
    controller has the same run seed, hence the same uncertainty factors and current
    (`runs` default 1000; a design's `factors=` and `current_factors=` go to every one).

    Examples
    --------
    >>> import hauv
    >>> c = hauv.compare(hauv.Scenario(duration=1.0), {"smc": hauv.SlidingMode(), "pd": hauv.PD()}, runs=4,
    ...                  progress=False)
    >>> list(c), bool((c["smc"].run_seeds == c["pd"].run_seeds).all())
    (['smc', 'pd'], True)
    """
    instance("controllers", controllers, Mapping, "a mapping of names to controllers, e.g. {'smc': hauv.SlidingMode()}")
    if not controllers:
        raise ParameterError("controllers must name at least one controller")
    for name, c in controllers.items():
        instance(f"controllers[{name!r}]", c, LAW_TYPES, LAW_NAMES)
    return Comparison(
        (name, monte_carlo(scenario, runs=runs, controller=c, seed=seed, **kwargs)) for name, c in controllers.items()
    )


def run_seed(seed: int, index: int) -> int:
    """The run seed of run `index` of a sweep seeded with `seed`.

    Examples
    --------
    >>> import hauv
    >>> res = hauv.monte_carlo(hauv.Scenario(duration=1.0), runs=3, seed=7, progress=False)
    >>> int(res.run_seeds[2]) == hauv.run_seed(7, 2)
    True
    """
    return _hauv.run_seed(check_seed(seed), count("index", index, 0, 2**64 - 1))
