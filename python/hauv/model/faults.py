"""Thruster failures (docs/model.md §6): a fixed failure of a scenario, or one drawn
per Monte Carlo run."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from .. import _hauv
from .._validate import HauvTypeError, index, optional_real, real, keywords_checked


@keywords_checked
@dataclass(frozen=True)
class ThrusterFault:
    """Thruster `thruster` (index from 0) can deliver only `remaining` times its limits
    (0: dead) from the first step k with k dt >= `at` (s). From the first step with
    k dt >= at + `known_after` the allocator knows and allocates within the reduced limits;
    `known_after=None`: it never learns (exact allocation then keeps asking for thrust the
    thruster cannot give).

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

    def __post_init__(self) -> None:
        object.__setattr__(self, "thruster", index("thruster", self.thruster))
        object.__setattr__(self, "at", real("at", self.at))
        object.__setattr__(self, "remaining", real("remaining", self.remaining))
        object.__setattr__(self, "known_after", optional_real("known_after", self.known_after))
        _hauv.check_fault(self._spec())

    def _spec(self) -> dict:
        return {"thruster": self.thruster, "at": self.at, "remaining": self.remaining, "known_after": self.known_after}


@keywords_checked
@dataclass(frozen=True)
class RandomFault:
    """One failure per Monte Carlo run: the thruster uniform over the layout and the time
    uniform over `at` = (lo, hi) s, both drawn from the run's seed (an independent stream, so
    the run's plant and current are those it has without a failure).

    Examples
    --------
    >>> import hauv
    >>> res = hauv.monte_carlo(hauv.Scenario(duration=2.0), runs=4, progress=False,
    ...                        random_fault=hauv.RandomFault(at=(0.5, 1.5)))
    >>> bool(((res.fault_at >= 0.5) & (res.fault_at <= 1.5)).all())
    True
    """

    at: Tuple[float, float]
    remaining: float = 0.0
    known_after: Optional[float] = 0.5

    def __post_init__(self) -> None:
        try:
            if not isinstance(self.at, (tuple, list, np.ndarray)):
                raise TypeError
            lo, hi = self.at
        except (TypeError, ValueError) as exc:
            raise HauvTypeError(f"at = {self.at!r} is invalid: must be a pair (lo, hi) of times in s") from exc
        object.__setattr__(self, "at", (real("at", lo), real("at", hi)))
        object.__setattr__(self, "remaining", real("remaining", self.remaining))
        object.__setattr__(self, "known_after", optional_real("known_after", self.known_after))
        _hauv.check_random_fault(self._spec())

    def _spec(self) -> dict:
        return {"at": self.at, "remaining": self.remaining, "known_after": self.known_after}
