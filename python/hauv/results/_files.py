"""What the results' save and load share: the run settings they record and read back,
each checked as the engines check it (hauv.io.result_files holds the file format)."""

from __future__ import annotations

import numpy as np

from .._validate import HauvError, choice, seed, vector
from ..errors import ConfigError
from ..io import Stored
from ..model.thrusters import ALLOCATION_METHODS


def settings(allocation: str, seed_: int, weights=None, priority=None, **more) -> dict:
    """A result's run settings as its file records them (weights and priority as lists or None)."""
    listed = lambda v: None if v is None else np.asarray(v, dtype=float).tolist()  # noqa: E731
    return {"allocation": allocation, "seed": int(seed_), "weights": listed(weights), "priority": listed(priority),
            **more}


def read_settings(stored: Stored, thrusters: int) -> dict:
    """The file's allocation, seed, weights and priority, each checked (a ConfigError
    naming the file otherwise)."""
    s = stored.settings()
    try:
        out = {"allocation": choice("allocation", s.get("allocation"), ALLOCATION_METHODS),
               "seed": seed(s.get("seed"))}
        for name, n in (("weights", thrusters), ("priority", 3)):
            out[name] = None if s.get(name) is None else vector(name, s.get(name), n)
    except HauvError as exc:
        raise ConfigError(f"{stored.source}: its settings: {exc}") from exc
    return out


def metrics_of(stored: Stored, names) -> dict:
    """The document's `metrics`: a number (or NaN) per name."""
    m = stored.value("metrics", dict, "a table of metrics")
    out = {}
    for name in names:
        out[name] = float(stored.value(name, (int, float), "a number", where=m))
    return out


# What every result's save and load take, give and raise (in their docstrings where they
# say {save} and {load}; `documented` writes them in).
_SAVE = """Parameters
        ----------
        path : str or os.PathLike
            The file to write (by convention ``.parquet``).

        Returns
        -------
        pathlib.Path
            The path written."""
_LOAD = """Parameters
        ----------
        path : str or os.PathLike
            A file its ``save`` wrote.

        Returns
        -------
        {name}

        Raises
        ------
        hauv.ConfigError
            The file holds no {name} saved by hauv, is damaged, or was edited by hand.
        ImportError
            pyarrow is not installed (``pip install 'hauv[tables]'``)."""


def documented(name: str):
    """Writes the shared Parameters/Returns/Raises of save and load into a method's docstring."""
    def write(f):
        if f.__doc__:  # None under python -OO
            f.__doc__ = f.__doc__.replace("{save}", _SAVE).replace("{load}", _LOAD.format(name=name))
        return f
    return write
