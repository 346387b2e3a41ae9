"""The results of Monte Carlo studies: `MonteCarloResult` (one controller) and `Comparison`
(several, on the same draws)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from .._optional import require
from .._validate import HauvError, ParameterError, choice, count, instance
from ..errors import ConfigError
from ..io import Stored, controller_table, read_result, scenario_table, write_result
from ..model.control import Law
from ..model.faults import FAULT_KINDS, RandomFault, ResidualDetector, known_steps
from ..model.metrics import METRIC_NAMES, headline, metric_label, metric_names, optional_names, summary_html
from ..model.scenario import Scenario
from ..model.vehicle import FACTOR_NAMES
from ._files import documented, read_settings, settings
from .confidence import Interval, PairedDifference, check_level, _check_percentiles, paired_difference, \
    percentile_interval

PERCENTILES = (5, 50, 95)
KIND, COMPARISON = "hauv.MonteCarloResult", "hauv.Comparison"

# What both .plot methods take and give (in their docstrings where they say {parameters}).
_PLOT_PARAMETERS = """

        Parameters
        ----------
        fig : matplotlib Figure or SubFigure, optional
            An empty figure to draw into (default: a new one).
        **kwargs
            As hauv.plotting.plot_montecarlo (title).

        Returns
        -------
        matplotlib.figure.Figure or SubFigure"""


def _plot_doc(f):
    if f.__doc__:  # None under python -OO
        f.__doc__ = f.__doc__.replace("\n        {parameters}", _PLOT_PARAMETERS)
    return f


@dataclass
class MonteCarloResult:
    """Per-run metrics (dict of (runs,) arrays, plus "diverged"), the run seeds (uint64), the
    plant's uncertainty factors (runs, 13) in FACTOR_NAMES order, kept states
    (runs, samples, 6) when `keep_every` was given, and with a `random_fault` each run's
    failed thruster (`fault_thruster`, -1 without), failure time (`fault_at`, NaN without),
    kind (`fault_kind`, names of FAULT_KINDS), value (`fault_value`, NaN for a loss), delay
    (`fault_known_after`, NaN where none) and the time from which the allocator knew of it
    (`fault_known_at`, NaN: never).
    A sweep of a design records that its factors or run seeds were given (`designed`: they
    are not those `seed` derives) and each run's mean
    current speed (m/s) and direction (deg) when those were (`current_factors`, (runs, 2)).

    Examples
    --------
    >>> import hauv
    >>> res = hauv.monte_carlo(hauv.Scenario(duration=1.0), runs=5, progress=False)
    >>> s = res.summary()
    >>> s["runs"], sorted(s["max_position_error_m"])
    (5, ['max', 'p5', 'p50', 'p95'])
    """

    metrics: dict
    run_seeds: np.ndarray
    factors: np.ndarray
    scenario: Scenario
    controller: Law
    allocation: str
    seed: int
    states: Optional[np.ndarray] = None
    keep_every: Optional[int] = None
    fault_thruster: Optional[np.ndarray] = None
    fault_at: Optional[np.ndarray] = None
    random_fault: Optional[RandomFault] = None
    #: With a random_fault: "kind", "value", "known_after", "known_at" per run (see the properties).
    fault_draws: Optional[dict] = None
    elapsed_s: float = math.nan
    weights: Optional[np.ndarray] = None
    priority: Optional[np.ndarray] = None
    extra: dict = field(default_factory=dict)
    failures: dict = field(default_factory=dict)
    designed: bool = False
    current_factors: Optional[np.ndarray] = None

    def __post_init__(self) -> None:
        # Only a user's own law can fail; results made before that existed have no column.
        self.metrics.setdefault("failed", np.zeros(len(self.run_seeds), dtype=bool))

    @property
    def runs(self) -> int:
        return len(self.run_seeds)

    def _draw(self, key: str) -> Optional[np.ndarray]:
        return None if self.fault_draws is None else self.fault_draws[key]

    @property
    def fault_kind(self) -> Optional[np.ndarray]:
        """Each run's drawn failure kind (a name of FAULT_KINDS), with a random_fault."""
        return self._draw("kind")

    @property
    def fault_value(self) -> Optional[np.ndarray]:
        """Each run's drawn failure value (NaN for a loss), with a random_fault."""
        return self._draw("value")

    @property
    def fault_known_after(self) -> Optional[np.ndarray]:
        """Each run's drawn delay before the allocator knew (NaN: never, or a detector),
        with a random_fault."""
        return self._draw("known_after")

    @property
    def fault_known_at(self) -> Optional[np.ndarray]:
        """The time (s) from which the allocator knew of each run's drawn failure (NaN: it
        never did within the run), with a random_fault."""
        return self._draw("known_at")

    @property
    def completed(self) -> np.ndarray:
        """Which runs went to their end (neither diverged nor failed by their law): the runs
        whose metrics are numbers."""
        return ~(self.metrics["diverged"] | self.metrics["failed"])

    def _title(self) -> str:
        diverged = int(np.sum(self.metrics["diverged"]))
        failed = int(np.sum(self.metrics["failed"]))
        return (f"{type(self.controller).__name__}, allocation {self.allocation!r}, seed {self.seed}: "
                f"{self.runs} runs of {self.scenario.steps} steps, {diverged} diverged"
                + (f", {failed} failed by their law" if failed else "")
                + (f", random failure at {self.random_fault.at[0]:g}-{self.random_fault.at[1]:g} s"
                   if self.random_fault is not None else ""))

    def __repr__(self) -> str:
        s = self.summary()

        def p50_p95(name: str) -> str:
            return f"p50 {s[name]['p50']:.4g} / p95 {s[name]['p95']:.4g}"

        return f"MonteCarloResult({self._title()}; {headline(p50_p95)})"

    def _repr_html_(self) -> str:
        s = self.summary()
        header = ("metric", *(f"p{p}" for p in PERCENTILES), "max", "unit")
        rows = [(label, *(f"{s[n][f'p{p}']:.4g}" for p in PERCENTILES), f"{s[n]['max']:.4g}", unit)
                for n in metric_names(self.metrics) for label, unit in [metric_label(n)]]
        return summary_html(f"hauv.MonteCarloResult: {self._title()}", header, rows)

    @property
    def failure_rate(self) -> float:
        """The fraction of runs that did not complete: diverged, or failed by their law."""
        return float(np.mean(~self.completed)) if self.runs else math.nan

    def summary(self) -> dict:
        """Percentiles (5, 50, 95) and max of each metric over the runs that did not diverge,
        and the failure (divergence) rate; with thruster curves, the energy metrics too, and
        with failures the unallocated wrench's (hauv.WRENCH_METRIC_NAMES)."""
        ok = self.completed
        out: dict = {"runs": self.runs, "failure_rate": self.failure_rate}
        for name in metric_names(self.metrics):
            v = self.metrics[name][ok]
            row = {f"p{p}": (float(np.percentile(v, p)) if v.size else math.nan) for p in PERCENTILES}
            row["max"] = float(v.max()) if v.size else math.nan
            out[name] = row
        return out

    def confidence(self, metric: str = "max_position_error_m", percentiles=PERCENTILES,
                   level: float = 0.95) -> dict[str, Interval]:
        """Each percentile of `metric` over the completed runs with a distribution-free
        confidence interval (`hauv.results.confidence.percentile_interval`): the true
        percentile, over all plants and currents the scenario draws, lies within the bounds
        with probability at least `level`.

        Parameters
        ----------
        metric : str, default "max_position_error_m"
            One of hauv.METRIC_NAMES (or, with thruster curves, an energy metric; with
            failures, one of hauv.WRENCH_METRIC_NAMES).
        percentiles : sequence of float, default (5, 50, 95)
            Each in (0, 100).
        level : float, default 0.95
            The confidence level, in (0, 1).

        Returns
        -------
        dict of str to Interval
            Keyed as `summary` is ("p5", "p50", "p95"); each estimate is summary's value.

        Raises
        ------
        hauv.ParameterError
            Fewer completed runs than a percentile needs at this level
            (`hauv.results.confidence.min_runs`: 72 for the 95th at 0.95).

        Examples
        --------
        >>> import hauv
        >>> res = hauv.monte_carlo(hauv.Scenario(duration=2.0), runs=100, progress=False)
        >>> ci = res.confidence("max_position_error_m")
        >>> p50 = ci["p50"]
        >>> p50.low <= p50.estimate <= p50.high, p50.estimate == res.summary()["max_position_error_m"]["p50"]
        (True, True)
        """
        choice("metric", metric, metric_names(self.metrics))
        percentiles, level = _check_percentiles(percentiles), check_level(level)
        values = self.metrics[metric][self.completed]
        return {f"p{p:g}": percentile_interval(values, p, level) for p in percentiles}

    def _columns(self) -> dict:
        """The sweep's table, one row per run: its seed, metrics, divergence flag,
        uncertainty factors, failure (with a random_fault) and kept states (with keep_every,
        a list of samples x 6 numbers per run)."""
        cols = {"run_seed": self.run_seeds}
        cols.update({name: self.metrics[name] for name in (*metric_names(self.metrics), "diverged")})
        if self.metrics["failed"].any():
            cols["failed"] = self.metrics["failed"]
        cols.update({f"factor_{n}": self.factors[:, i] for i, n in enumerate(FACTOR_NAMES)})
        if self.random_fault is not None:
            cols["fault_thruster"] = self.fault_thruster
            cols["fault_at_s"] = self.fault_at
            if self.fault_draws is not None:
                cols["fault_kind"] = self.fault_kind
                cols["fault_value"] = self.fault_value
                cols["fault_known_after_s"] = self.fault_known_after
                cols["fault_known_at_s"] = self.fault_known_at
        if self.current_factors is not None:
            cols["current_speed"] = self.current_factors[:, 0]
            cols["current_direction_deg"] = self.current_factors[:, 1]
        return cols

    def to_pandas(self):
        """One row per run: its seed, metrics, divergence flag and uncertainty factors.

        Returns
        -------
        pandas.DataFrame
            Indexed by run.
        """
        pd = require("pandas", "to_pandas")

        return pd.DataFrame(self._columns(), index=pd.RangeIndex(self.runs, name="run"))

    def _settings(self) -> dict:
        rf = self.random_fault
        # Only a design's sweep records it, so that earlier files read and hash as they did.
        design = {"designed": True} if self.designed else {}
        return settings(self.allocation, self.seed, self.weights, self.priority, runs=self.runs,
                        keep_every=self.keep_every,
                        random_fault=None if rf is None else _random_fault_settings(rf), **design)

    def _stored_columns(self) -> dict:
        cols = self._columns()
        if self.states is not None:
            cols["states"] = self.states.reshape(self.runs, -1)
        return cols

    @documented("MonteCarloResult")
    def save(self, path) -> Path:
        """Write the sweep to a result file: its table (`to_pandas`'s columns, and the kept
        states) and what made it (scenario, controller, allocation, seed, runs, keep_every,
        random_fault, weights, priority, the hauv version and a hash of them), in Parquet
        (the `tables` extra). `hauv.load` reads it back to an equal result; re-running what
        it records gives the same numbers bit for bit.

        {save}
        """
        made_by = {"config": scenario_table(self.scenario), "controller": controller_table(self.controller),
                   "settings": self._settings()}
        return write_result(path, KIND, self._stored_columns(), made_by, elapsed_s=self.elapsed_s)

    @classmethod
    @documented("MonteCarloResult")
    def load(cls, path) -> "MonteCarloResult":
        """A sweep from the file `MonteCarloResult.save` wrote (see `hauv.load`).

        {load}
        """
        return cls._from(read_result(path, (KIND,)))

    @classmethod
    def _from(cls, stored: Stored, controller=None, rows=None) -> "MonteCarloResult":
        """The sweep in `stored` (with `controller` and the row slice `rows` of a comparison)."""
        scenario = stored.scenario()
        controller = stored.controller() if controller is None else controller
        given = read_settings(stored, len(scenario.thrusters))
        s = stored.settings()
        try:
            runs = count("runs", s.get("runs"), 1, 2**63 - 1)
            keep_every = None if s.get("keep_every") is None else count("keep_every", s.get("keep_every"), 1,
                                                                        2**63 - 1)
            rf = s.get("random_fault")
            random_fault = None if rf is None else RandomFault(**_random_fault_fields(
                instance("random_fault", rf, dict, "a table")))
            designed = instance("designed", s.get("designed", False), bool, "true or false")
        except HauvError as exc:
            raise ConfigError(f"{stored.source}: its settings: {exc}") from exc
        rows = slice(0, stored.rows) if rows is None else rows
        if rows.stop - rows.start != runs:
            raise ConfigError(f"{stored.source}: it records {runs} runs and holds {rows.stop - rows.start}")
        col = lambda name, dtype=np.float64: stored.column(name, dtype=dtype)[rows]  # noqa: E731
        metrics = {name: col(name) for name in METRIC_NAMES}
        metrics.update((name, col(name)) for name in optional_names(scenario, random_fault))
        metrics["diverged"] = col("diverged", np.bool_)
        states = None
        if keep_every is not None:
            samples = scenario.steps // keep_every + 1
            states = stored.column("states", width=samples * 6)[rows].reshape(runs, samples, 6)
        return cls(metrics=metrics, run_seeds=col("run_seed", np.uint64),
                   factors=np.column_stack([col(f"factor_{n}") for n in FACTOR_NAMES]), scenario=scenario,
                   controller=controller, allocation=given["allocation"], seed=given["seed"], states=states,
                   keep_every=keep_every,
                   fault_thruster=None if random_fault is None else col("fault_thruster", np.int64),
                   fault_at=None if random_fault is None else col("fault_at_s"), random_fault=random_fault,
                   fault_draws=None if random_fault is None else _stored_draws(stored, col, random_fault),
                   elapsed_s=float(stored.value("elapsed_s", (int, float), "a number")),
                   weights=given["weights"], priority=given["priority"], designed=designed,
                   current_factors=(np.column_stack([col("current_speed"), col("current_direction_deg")])
                                    if "current_speed" in stored.names else None))

    @_plot_doc
    def plot(self, *, fig=None, **kwargs):
        """Histograms and ECDFs of position and heading error (see also
        hauv.plotting.plot_watch_circle and plot_error_vs_factors).
        {parameters}
        """
        from ..plotting import plot_montecarlo

        return plot_montecarlo({type(self.controller).__name__: self}, fig=fig, **kwargs)


class Comparison(dict):
    """Controller name -> MonteCarloResult, every controller on the same draws run by run."""

    def summary(self) -> dict:
        return {name: res.summary() for name, res in self.items()}

    def to_pandas(self):
        """Long format: one row per (controller, run)."""
        pd = require("pandas", "to_pandas")

        return pd.concat({name: res.to_pandas() for name, res in self.items()}, names=["controller"])

    def _long_columns(self, columns=MonteCarloResult._columns, run: bool = False) -> dict:
        """Every controller's table (`columns` of its result) one after the other, after a
        `controller` column and, with `run`, the run's index in its sweep: the columns of
        `to_pandas().reset_index()` (hauv montecarlo's runs.csv), without pandas."""
        parts = [columns(res) for res in self.values()]
        cols = {"controller": np.concatenate([np.full(r.runs, str(name), dtype=object) for name, r in self.items()])}
        if run:
            cols["run"] = np.concatenate([np.arange(r.runs) for r in self.values()])
        cols.update({k: np.concatenate([p[k] for p in parts]) for k in parts[0]})
        return cols

    def paired(self, a: str, b: str, metric: str = "max_position_error_m", tolerance: Optional[float] = None,
               level: float = 0.95, resamples: int = 9999, seed: int = 0, test: str = "wilcoxon") -> PairedDifference:
        """How controller `b` differs from controller `a` on the same runs: the differences
        ``b - a`` of the median, the 95th percentile and (with `tolerance`) the share of runs
        with `metric` <= tolerance, each with a paired bootstrap interval, and a paired test
        (`hauv.results.confidence.paired_difference`). Runs that diverged or failed under
        either controller are left out and counted (`excluded`).

        Parameters
        ----------
        a, b : str
            Two names in the comparison.
        metric : str, default "max_position_error_m"
            One of hauv.METRIC_NAMES.
        tolerance : float, optional
            Also compare the shares of runs that meet it (metric <= tolerance).
        level : float, default 0.95
            The confidence level of every interval, in (0, 1).
        resamples : int, default 9999
            Bootstrap resamples, at least 2 / (1 - level).
        seed : int, default 0
            Seeds the resampling: the same seed gives the same intervals.
        test : {"wilcoxon", "sign"}, default "wilcoxon"
            Wilcoxon's signed-rank test or the exact sign test.

        Returns
        -------
        PairedDifference

        Raises
        ------
        hauv.ParameterError
            a and b the same, run on different draws (their run seeds differ), or fewer runs
            completed by both than the interval of a 95th percentile needs
            (`hauv.results.confidence.min_runs`: 72 at level 0.95).

        Examples
        --------
        >>> import hauv
        >>> cmp = hauv.compare(hauv.Scenario(duration=2.0), {"smc": hauv.SlidingMode(), "pd": hauv.PD()},
        ...                    runs=100, progress=False)
        >>> d = cmp.paired("smc", "pd", tolerance=0.05, resamples=999)
        >>> d.median.low > 0, d.runs + d.excluded, d.p_value < 0.001
        (True, 100, True)
        """
        names = tuple(self)
        choice("a", a, names), choice("b", b, names), choice("metric", metric, METRIC_NAMES)
        if a == b:
            raise ParameterError(f"a and b are both {a!r}: name two different controllers of {names}")
        ra, rb = self[a], self[b]
        same_current = (ra.current_factors is None and rb.current_factors is None) or (
            ra.current_factors is not None and rb.current_factors is not None
            and np.array_equal(ra.current_factors, rb.current_factors))
        if not (np.array_equal(ra.run_seeds, rb.run_seeds) and np.array_equal(ra.factors, rb.factors)
                and same_current and ra.scenario == rb.scenario):
            raise ParameterError(f"Comparison[{a!r}] and Comparison[{b!r}] were not run on the same draws (their "
                                 "scenario, run seeds, factors or currents differ): paired differences need runs "
                                 "paired as hauv.compare makes them")
        both = ra.completed & rb.completed
        d = paired_difference(ra.metrics[metric][both], rb.metrics[metric][both], tolerance=tolerance, level=level,
                              resamples=resamples, seed=seed, test=test)
        return dataclasses.replace(d, a=a, b=b, metric=metric, excluded=int(np.sum(~both)))

    @documented("Comparison")
    def save(self, path) -> Path:
        """Write the comparison to one result file: every controller's table, one after
        the other with a `controller` column, and what made them (the scenario and settings
        they share, each controller's law). See `MonteCarloResult.save`.

        {save}
        """
        if not self:
            raise ParameterError("an empty Comparison has nothing to save")
        first = next(iter(self.values()))
        for name, res in self.items():
            if res.scenario != first.scenario or res._settings() != first._settings():
                raise ParameterError(f"Comparison[{name!r}] was run on another scenario or with other settings "
                                     "than the first: a saved comparison shares them (as hauv.compare runs them)")
        cols = self._long_columns(MonteCarloResult._stored_columns)
        made_by = {"config": scenario_table(first.scenario), "settings": first._settings(),
                   "controllers": {str(name): controller_table(r.controller) for name, r in self.items()}}
        return write_result(path, COMPARISON, cols, made_by,
                            elapsed_s={str(name): r.elapsed_s for name, r in self.items()})

    @classmethod
    @documented("Comparison")
    def load(cls, path) -> "Comparison":
        """A comparison from the file `Comparison.save` wrote (see `hauv.load`).

        {load}
        """
        return cls._from(read_result(path, (COMPARISON,)))

    @classmethod
    def _from(cls, stored: Stored) -> "Comparison":
        laws = stored.value("controllers", dict, "a table of [controller] tables")
        elapsed = stored.value("elapsed_s", dict, "a table of numbers")
        labels = stored.column("controller", dtype=object)
        out, start = cls(), 0
        for name, table in laws.items():
            runs = int(np.sum(labels == name))
            if not np.all(labels[start:start + runs] == name):
                raise ConfigError(f"{stored.source}: the rows of controller {name!r} must follow each other")
            # Each part with its own elapsed time, read through the same checks.
            part = Stored(stored.source, {**stored.doc, "elapsed_s": elapsed.get(name)}, stored._table)
            out[name] = MonteCarloResult._from(part, part.controller(table), slice(start, start + runs))
            start += runs
        if start != stored.rows:
            raise ConfigError(f"{stored.source}: {stored.rows - start} rows belong to no controller it names")
        return out

    @_plot_doc
    def plot(self, *, fig=None, **kwargs):
        """Every controller's error distributions overlaid (hauv.plotting.plot_montecarlo).
        {parameters}
        """
        from ..plotting import plot_montecarlo

        return plot_montecarlo(dict(self), fig=fig, **kwargs)


def _random_fault_settings(rf: RandomFault) -> dict:
    """A random fault as a result file records it; a loss's known after a fixed delay
    without kind, value and detection, so that earlier files read and hash as they did."""
    plain = lambda v: list(v) if isinstance(v, tuple) else v  # noqa: E731
    out = {"at": list(rf.at), "remaining": rf.remaining, "known_after": plain(rf.known_after)}
    if rf.kind != "loss":
        value = {k: plain(v) for k, v in rf.value.items()} if isinstance(rf.value, dict) else plain(rf.value)
        out.update(kind=plain(rf.kind), value=value)
    if rf.detection != "delay":
        out["detection"] = rf.detection._spec()
    return out


def _random_fault_fields(table: dict) -> dict:
    """A result file's random fault as RandomFault takes it (its lists as the tuples they were)."""
    tuples = lambda v: tuple(v) if isinstance(v, list) else v  # noqa: E731
    out = {k: tuples(v) for k, v in table.items()}
    if isinstance(out.get("value"), dict):
        out["value"] = {k: tuples(v) for k, v in out["value"].items()}
    if isinstance(out.get("detection"), dict):
        out["detection"] = ResidualDetector(**out["detection"])
    return out


def fault_draws(out: dict) -> dict:
    """A sweep's drawn failures as the kernel reports them (kinds as indices in FAULT_KINDS'
    order), as MonteCarloResult.fault_draws holds them."""
    kind = np.asarray(FAULT_KINDS)[out["fault_kind"]]
    return {"kind": kind, "value": np.where(kind == "loss", math.nan, out["fault_value"]),
            "known_after": out["fault_known_after"], "known_at": out["fault_known_at"]}


def _stored_draws(stored: Stored, col, rf: RandomFault) -> dict:
    """The drawn failures of a result file; a file from before they were kept has what its
    random fault fixes (one kind, one value, one delay) and no time of knowledge (NaN)."""
    if "fault_kind" in stored.names:
        kinds = col("fault_kind", object)
        if not all(k in rf.kinds for k in kinds):
            raise ConfigError(f"{stored.source}: column 'fault_kind' must hold kinds of {rf.kinds!r}")
        return {"kind": kinds.astype(str), "value": col("fault_value"), "known_after": col("fault_known_after_s"),
                "known_at": col("fault_known_at_s")}
    at = col("fault_at_s")
    n = len(at)
    value = rf.value_of(rf.kinds[0])
    if len(rf.kinds) > 1 or isinstance(value, tuple) or isinstance(rf.known_after, tuple):
        raise ConfigError(f"{stored.source}: its random fault draws kinds, values or delays, but it holds no "
                          "column 'fault_kind' of what was drawn")
    # When the allocator knew, as the kernel's rule has it (NaN: never within the run, or
    # a diverged run, whose last step the file does not keep).
    dt, steps = stored.scenario().dt, stored.scenario().steps
    if rf.known_after is None:
        known_at = np.full(n, math.nan)
    else:
        k = known_steps(at, rf.known_after, dt)
        known_at = np.where((k < steps) & ~col("diverged", np.bool_), k * dt, math.nan)
    return {"kind": np.full(n, rf.kinds[0]), "value": np.full(n, math.nan if value is None else float(value)),
            "known_after": np.full(n, math.nan if rf.known_after is None else float(rf.known_after)),
            "known_at": known_at}
