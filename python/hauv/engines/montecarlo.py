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
from .._validate import HauvTypeError, ParameterError, count, flag, instance
from .._validate import seed as check_seed
from ..model.control import LAW_NAMES, LAW_TYPES, Law, NativeController, SlidingMode
from ..model.faults import RandomFault
from ..model.metrics import METRIC_NAMES
from ..model.scenario import Scenario
from ..results.montecarlo import Comparison, MonteCarloResult
from .simulation import run_spec
# Per-run results take about 200 bytes; beyond this a single call would need tens of GB.
MAX_RUNS = 50_000_000
# Kept trajectories beyond this many bytes would exhaust a workstation's memory.
MAX_KEPT_BYTES = 8 * 2**30
MAX_THREADS = 1024


def _sweep_chunk(spec: dict, seed: int, start: int, count: int, threads: int, keep_every: int) -> dict:
    """One chunk of a sweep; runs wherever it is called (locally or on a Dask worker)."""
    return _hauv.monte_carlo(spec, seed, start, count, threads, keep_every)


def monte_carlo(
    scenario: Optional[Scenario] = None,
    runs: int = 1000,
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
) -> MonteCarloResult:
    """Run `runs` closed-loop simulations of `scenario`, each with its own uncertainty draw
    and current realisation, and reduce each to its metrics while it runs.

    threads: rayon threads (None: every core). client: a dask.distributed.Client; the runs
    are split into chunks of `chunk_size` that run on the workers, with identical results.
    keep_every: also keep every N-th state of each run. weights (N,) and priority (3,) are
    hauv.allocate's. random_fault: a hauv.RandomFault giving every run one failure, its
    thruster and time drawn from the run's seed (recorded in `fault_thruster`, `fault_at`).
    A run that diverges is marked `diverged` with NaN metrics; the sweep goes on. Ctrl-C
    stops it within a second.

    Examples
    --------
    >>> import hauv
    >>> res = hauv.monte_carlo(hauv.Scenario(duration=1.0), runs=8, seed=2, progress=False)
    >>> res.runs, bool(res.metrics["diverged"].any())
    (8, False)
    """
    scenario = Scenario() if scenario is None else scenario
    controller = SlidingMode() if controller is None else controller
    spec = run_spec(scenario, controller, allocation, weights, priority, random_fault)
    runs = count("runs", runs, 1, MAX_RUNS)
    progress = flag("progress", progress)
    if client is not None:
        _check_client(client)
        if isinstance(controller, NativeController):
            raise HauvTypeError("controller is a hauv.NativeController, a function pointer in this process, which "
                                "cannot be sent to Dask workers: run it with threads, or give client=None")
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
            out = _hauv.monte_carlo(spec, seed, 0, runs, n_threads, every, bar.update_to if bar else None)
        else:
            out = _on_dask(client, spec, seed, runs, n_threads, every, chunk_size, bar)
    finally:
        if bar:
            bar.close()
    metrics = {name: out["metrics"][:, i] for i, name in enumerate(METRIC_NAMES)}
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
        elapsed_s=time.perf_counter() - t0,
        failures=failures,
    )


def _check_client(client) -> None:
    """A dask.distributed.Client, or a HauvTypeError before any work is sent."""
    try:
        from dask.distributed import Client
    except ImportError as exc:
        raise ParameterError("client needs dask.distributed, which is not installed; "
                             "install it with: pip install 'hauv[distributed]'") from exc
    instance("client", client, Client, "a dask.distributed.Client or None")


def _on_dask(client, spec, seed, runs, threads, every, chunk_size, bar) -> dict:
    from dask.distributed import as_completed

    if chunk_size is None:
        workers = max(1, len(client.scheduler_info().get("workers", {})))
        chunk_size = math.ceil(runs / (4 * workers))
    chunk_size = count("chunk_size", chunk_size, 1)
    starts = list(range(0, runs, chunk_size))
    counts = [min(chunk_size, runs - s) for s in starts]
    futures = client.map(_sweep_chunk, [spec] * len(starts), [seed] * len(starts), starts, counts,
                         [threads] * len(starts), [every] * len(starts), pure=False)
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
    runs: int = 1000,
    seed: int = 0,
    **kwargs,
) -> Comparison:
    """Monte Carlo of several controllers on the same plants and currents: run i of every
    controller has the same run seed, hence the same uncertainty factors and current.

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
