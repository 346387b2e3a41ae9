"""Thruster failures (docs/model.md §6): a fixed failure of a scenario, or one drawn
per Monte Carlo run. A failure is of a kind: "loss" (dead or weakened, the default),
"stuck", "drive_off" or "intermittent" (docs/guides/failures.md). The allocator learns of
it after a fixed delay, or when a residual detector sees it (`ResidualDetector`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple, Union

import numpy as np

from .. import _hauv
from .._validate import HauvTypeError, ParameterError, choice, index, optional_real, real, keywords_checked

#: The kinds of failure, as `ThrusterFault(kind=...)` and `RandomFault(kind=...)` take them.
FAULT_KINDS = ("loss", "stuck", "drive_off", "intermittent")

#: How the allocator learns of a failure: after its `known_after` delay, or from a residual.
DETECTIONS = ("delay", "residual")


@keywords_checked
@dataclass(frozen=True)
class ResidualDetector:
    """A fault detector on each thruster's residual: the force it was commanded (clamped to
    the limits the allocator believes, through the thruster's lag) less the force it gives,
    as its telemetry reports it (taken as exact: an ESC's current or RPM through the
    thruster's curve). Where the residual's magnitude has exceeded `threshold` times the
    thruster's larger limit at every step for `hold` s (at least one step), the allocator
    knows the thruster's state from the next step on. docs/model.md §6 bounds the time this
    takes; a failure that never makes the thruster give other than it is asked (stuck at
    what it is asked, a loss never asked beyond what it has left) is never seen.

    Parameters
    ----------
    threshold : float, default 0.1
        A fraction of the thruster's larger limit, in (0, 1].
    hold : float, default 0.1
        For how long the residual must stay above it, in s, in [0, 1e6].

    Examples
    --------
    >>> import hauv
    >>> fault = hauv.ThrusterFault(0, at=1.0, detection="residual")
    >>> fault.detection
    ResidualDetector(threshold=0.1, hold=0.1)
    """

    threshold: float = 0.1
    hold: float = 0.1

    def __post_init__(self) -> None:
        threshold, hold = real("threshold", self.threshold), real("hold", self.hold)
        if not 0.0 < threshold <= 1.0:
            raise ParameterError(f"threshold = {threshold!r} is invalid: a fraction of the thruster's larger "
                                 "limit, in (0, 1]")
        if not 0.0 <= hold <= 1e6:
            raise ParameterError(f"hold = {hold!r} is invalid: a time in [0, 1e6] s")
        object.__setattr__(self, "threshold", threshold)
        object.__setattr__(self, "hold", hold)

    def _spec(self) -> dict:
        return {"threshold": self.threshold, "hold": self.hold}


#: `known_after`'s default; the only delay a fault with a residual detector may be given
#: (it is then not used), so that `detection="residual"` alone needs no `known_after=None`.
_DEFAULT_DELAY = 0.5


def _detection(detection, known_after, check_delay=lambda v: optional_real("known_after", v)):
    """`detection` ("delay", "residual" or a ResidualDetector) as stored, "residual" as
    ResidualDetector(), and the `known_after` that goes with it (`check_delay`'s; None
    under a detector, which refuses a delay other than the default)."""
    delay = None if known_after is None else check_delay(known_after)
    if not isinstance(detection, ResidualDetector):
        detection = choice("detection", detection, DETECTIONS)
        if detection == "delay":
            return detection, delay
        detection = ResidualDetector()
    if delay is not None and delay != _DEFAULT_DELAY:
        raise ParameterError(f"known_after = {known_after!r} is invalid with a residual detector: the detector says "
                             "when the allocator learns; a delay is for detection='delay'")
    return detection, None


def _detector_spec(detection) -> Optional[dict]:
    return detection._spec() if isinstance(detection, ResidualDetector) else None


def _kind_and_value(kind, value) -> tuple:
    """The kind, checked (HauvTypeError for no string, ChoiceError for an unknown one), and
    its value: None for a loss (which has `remaining`), a real number for the others."""
    kind = choice("kind", kind, FAULT_KINDS)
    value = optional_real("value", value)
    if kind == "loss" and value is not None:
        raise ParameterError(f"value = {value!r} is invalid: a loss takes no value (its fraction left is "
                             "`remaining`); value is for kind 'stuck', 'drive_off' or 'intermittent'")
    if kind != "loss" and value is None:
        meaning = "its period in s" if kind == "intermittent" else "the signed fraction of full thrust it gives, in [-1, 1]"
        raise ParameterError(f"value = None is invalid: a {kind!r} failure needs a value ({meaning})")
    return kind, value


@keywords_checked
@dataclass(frozen=True)
class ThrusterFault:
    """Thruster `thruster` (index from 0) fails from the first step k with k dt >= `at` (s).
    What it does then is its `kind`:

    * ``"loss"`` (the default): it can deliver only `remaining` times its limits (0: dead);
    * ``"stuck"`` and ``"drive_off"``: it gives `value` (a signed fraction of full thrust,
      in [-1, 1]: of its forward limit if >= 0, of its reverse limit if < 0) whatever it is
      asked, through its lag; the two differ in name only (a thruster stuck at a command,
      a runaway one);
    * ``"intermittent"``: dead for `value` / 2 s, then working (at its full limits) for
      `value` / 2 s, and so on (period `value` s, duty 50 %).

    `remaining` counts for a loss only, `value` for the other kinds only. With
    `detection="delay"` (the default), from the first step with k dt >= at + `known_after`
    the allocator knows: it allocates within a loss's reduced limits, plans with a stuck or
    drive-off thruster's force as a known constant (its box is that force) and treats an
    intermittent one as dead; `known_after=None`: it never learns (exact allocation then
    keeps asking for thrust the thruster cannot give). With `detection="residual"` (or a
    `ResidualDetector` of one's own thresholds) it learns when the detector sees the
    failure, and `known_after` is None. `Run.fault_known_at` says when it learnt.

    Examples
    --------
    >>> import hauv
    >>> sc = hauv.Scenario(duration=2.0, faults=(hauv.ThrusterFault(2, at=1.0, known_after=0.2),))
    >>> run = hauv.simulate(sc, seed=0)
    >>> float(abs(run.thrust_actual[150, 2]))
    0.0
    """

    thruster: int
    at: float
    remaining: float = 0.0
    known_after: Optional[float] = 0.5
    kind: str = "loss"
    value: Optional[float] = None
    detection: Union[str, ResidualDetector] = "delay"

    def __post_init__(self) -> None:
        object.__setattr__(self, "thruster", index("thruster", self.thruster))
        object.__setattr__(self, "at", real("at", self.at))
        object.__setattr__(self, "remaining", real("remaining", self.remaining))
        detection, known_after = _detection(self.detection, self.known_after)
        object.__setattr__(self, "known_after", known_after)
        object.__setattr__(self, "detection", detection)
        kind, value = _kind_and_value(self.kind, self.value)
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "value", value)
        _hauv.check_fault(self._spec())

    def _spec(self) -> dict:
        return {"thruster": self.thruster, "at": self.at, "remaining": self.remaining, "known_after": self.known_after,
                "kind": self.kind, "value": self.value, "detector": _detector_spec(self.detection)}


def _pair(name: str, value, what: str) -> Tuple[float, float]:
    """A (lo, hi) pair of real numbers (a list or array of two as well)."""
    try:
        if not isinstance(value, (tuple, list, np.ndarray)):
            raise TypeError
        lo, hi = value
    except (TypeError, ValueError) as exc:
        raise HauvTypeError(f"{name} = {value!r} is invalid: must be {what}") from exc
    lo, hi = real(name, lo), real(name, hi)
    if not lo <= hi:
        raise ParameterError(f"{name} = ({lo!r}, {hi!r}) is invalid: must be {what} with lo <= hi")
    return lo, hi


def _number_or_range(name: str, value):
    """A real number, or a (lo, hi) range of them drawn uniformly."""
    if isinstance(value, (tuple, list, np.ndarray)):
        lo, hi = _pair(name, value, "a number or a range (lo, hi) to draw from")
        return lo if lo == hi else (lo, hi)  # a range of one number draws that number
    return real(name, value)


def known_steps(at, known_after, dt: float) -> np.ndarray:
    """The first steps k with k dt >= at + known_after (arrays alike), in the arithmetic the
    kernel states the rule in (ceil(t / dt) can be off by one where t / dt rounds across an
    integer)."""
    t = np.asarray(at, dtype=float) + np.asarray(known_after, dtype=float)
    k = np.maximum(np.ceil(t / dt), 0.0)
    k = np.where((k > 0) & ((k - 1) * dt >= t), k - 1, k)
    return np.where(k * dt < t, k + 1, k)


def _kinds(kind) -> Tuple[str, ...]:
    """One kind, or several (a tuple or list of distinct kinds) drawn among."""
    kinds = tuple(kind) if isinstance(kind, (tuple, list)) else (kind,)
    if not kinds:
        raise ParameterError("kind = () is invalid: name at least one of " + ", ".join(map(repr, FAULT_KINDS)))
    kinds = tuple(choice("kind", k, FAULT_KINDS) for k in kinds)
    if len(set(kinds)) != len(kinds):
        raise ParameterError(f"kind = {kind!r} is invalid: each kind at most once")
    return kinds


def _random_values(kinds: Tuple[str, ...], value) -> dict:
    """Each kind's value: None for a loss, else a number or a (lo, hi) range. One value (or
    range) serves every kind that takes one, unless they take different things (a fraction
    of thrust and a period): then `value` maps each such kind to its own."""
    valued = [k for k in kinds if k != "loss"]
    if isinstance(value, dict):
        if set(value) != set(valued):
            raise ParameterError(f"value = {value!r} is invalid: as a table it maps each kind that takes a "
                                 f"value to its own, here {valued!r}")
        return {k: (None if k == "loss" else _number_or_range("value", value[k])) for k in kinds}
    if value is None:
        if valued:
            _kind_and_value(valued[0], None)  # raises: that kind needs a value
        return {k: None for k in kinds}
    if not valued:
        raise ParameterError(f"value = {value!r} is invalid: a loss takes no value (its fraction left is "
                             "`remaining`); value is for kind 'stuck', 'drive_off' or 'intermittent'")
    if "intermittent" in valued and len(valued) > 1:
        raise ParameterError(f"value = {value!r} is invalid: an intermittent failure's value is a period in s and "
                             f"the others' a fraction of thrust; give value as a table, one per kind of {valued!r}")
    v = _number_or_range("value", value)
    return {k: (None if k == "loss" else v) for k in kinds}


@keywords_checked
@dataclass(frozen=True)
class RandomFault:
    """One failure per Monte Carlo run, drawn from the run's seed (an independent stream,
    so the run's plant and current are those it has without a failure): the thruster
    uniform over the layout, the time uniform over `at` = (lo, hi) s, and, where given as
    several or as ranges, the kind uniform over `kind`, the value uniform over its range and
    the delay uniform over `known_after` = (lo, hi). A run's thruster and time do not depend
    on what else is drawn. Each field means what it means in `ThrusterFault`.

    Parameters
    ----------
    at : (float, float)
        The interval the failure's time is drawn from, s.
    remaining : float, default 0.0
        A loss's fraction of its limits left.
    known_after : float, (float, float) or None, default 0.5
        The delay before the allocator knows, or a range to draw it from; None: never.
    kind : str or tuple of str, default "loss"
        A kind of `FAULT_KINDS`, or several to draw among.
    value : float, (float, float), dict or None
        The value of the kinds that take one (stuck, drive-off: a signed fraction of full
        thrust; intermittent: a period in s), or a range to draw it from; a dict
        ``{kind: value or range}`` when the kinds drawn among take different things.
    detection : str or ResidualDetector, default "delay"
        As in `ThrusterFault`.

    Each run's draw is in the result: `fault_thruster`, `fault_at`, `fault_kind`,
    `fault_value`, `fault_known_after`, and when the allocator learnt, `fault_known_at`.

    Examples
    --------
    >>> import hauv
    >>> res = hauv.monte_carlo(hauv.Scenario(duration=2.0), runs=4, progress=False,
    ...                        random_fault=hauv.RandomFault(at=(0.5, 1.5)))
    >>> bool(((res.fault_at >= 0.5) & (res.fault_at <= 1.5)).all())
    True
    >>> mixed = hauv.RandomFault(at=(0.5, 1.5), kind=("loss", "stuck", "drive_off"), value=(-1.0, 1.0),
    ...                          known_after=(0.1, 0.5))
    >>> res = hauv.monte_carlo(hauv.Scenario(duration=2.0), runs=8, progress=False, random_fault=mixed)
    >>> set(res.fault_kind) <= {"loss", "stuck", "drive_off"}
    True
    """

    at: Tuple[float, float]
    remaining: float = 0.0
    known_after: Union[None, float, Tuple[float, float]] = 0.5
    kind: Union[str, Tuple[str, ...]] = "loss"
    value: Union[None, float, Tuple[float, float], dict] = None
    detection: Union[str, ResidualDetector] = "delay"

    def __post_init__(self) -> None:
        object.__setattr__(self, "at", _pair("at", self.at, "a pair (lo, hi) of times in s"))
        object.__setattr__(self, "remaining", real("remaining", self.remaining))
        detection, known_after = _detection(self.detection, self.known_after,
                                            lambda v: _number_or_range("known_after", v))
        object.__setattr__(self, "detection", detection)
        object.__setattr__(self, "known_after", known_after)
        kinds = _kinds(self.kind)
        values = _random_values(kinds, self.value)
        object.__setattr__(self, "kind", kinds[0] if len(kinds) == 1 else kinds)
        valued = {k: v for k, v in values.items() if v is not None}
        # As given: a table stays a table (of the kinds that take a value; none: None), else one value.
        object.__setattr__(self, "value", (valued or None) if isinstance(self.value, dict)
                           else next(iter(valued.values()), None))
        _hauv.check_random_fault(self._spec())

    @property
    def kinds(self) -> Tuple[str, ...]:
        """The kinds drawn among."""
        return (self.kind,) if isinstance(self.kind, str) else self.kind

    def label(self) -> str:
        """What fails and how it is learnt of, in words (a figure's title says it), e.g.
        "stuck at -1 to 1 of full thrust, known 0.1-0.6 s later".

        Returns
        -------
        str
        """
        def span(v, unit=""):
            return f"{v[0]:g} to {v[1]:g}{unit}" if isinstance(v, tuple) else f"{v:g}{unit}"

        def one(kind):
            if kind == "loss":
                return f"loss, remaining {self.remaining:g}"
            v = self.value_of(kind)
            if kind == "intermittent":
                return f"intermittent, period {span(v, ' s')}"
            return f"{kind.replace('_', '-')} at {span(v)} of full thrust"

        if isinstance(self.detection, ResidualDetector):
            known = "known by residual detection"
        elif self.known_after is None:
            known = "never known"
        else:
            known = f"known {span(self.known_after, ' s')} later"
        return "; ".join(map(one, self.kinds)) + f", {known}"

    def value_of(self, kind: str):
        """The value `kind`'s failures are given or drawn from.

        Parameters
        ----------
        kind : str
            One of `kinds`.

        Returns
        -------
        float, (float, float) or None
            A number, a (lo, hi) range, or None for a loss.
        """
        choice("kind", kind, self.kinds)
        if kind == "loss":
            return None
        return self.value[kind] if isinstance(self.value, dict) else self.value

    def _spec(self) -> dict:
        def span(v):
            return (0.0, 0.0) if v is None else (v if isinstance(v, tuple) else (v, v))

        k = self.known_after
        return {"at": self.at, "remaining": self.remaining,
                "known_after": None if k is None else span(k),
                "kinds": [(kind, *span(self.value_of(kind))) for kind in self.kinds],
                "detector": _detector_spec(self.detection)}

    def __hash__(self) -> int:
        value = tuple(sorted(self.value.items())) if isinstance(self.value, dict) else self.value
        return hash((self.at, self.remaining, self.known_after, self.kind, value, self.detection))
