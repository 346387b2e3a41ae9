"""Result files: one Parquet file per result, its table as columns and, in the file's
metadata under "hauv", a JSON document with what made it: the scenario as a scenario file's
tables (`config`), the law as its [controller] table (`controller`, or `controllers` for a
comparison), the run settings (`settings`), the hauv version and a hash of all that, so that
a loaded result can be re-run and compared bit for bit.

Loading runs no code from the file (no pickle): the document is JSON, its configuration
goes through the same checks as a scenario file, and each column is checked for its name,
kind and length. Parquet keeps every float64 as it was and JSON writes each float in its
shortest round-trip form, so a loaded result holds the very numbers that were saved.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any, Mapping, Optional

import numpy as np

from .._optional import require
from .._validate import HauvTypeError, instance
from .._version import __version__
from ..errors import ConfigError
from ..model.scenario import Scenario
from ._arrow import arrow_array
from .scenario_files import apply, check, controller, load_toml

#: The metadata key of the document, and the format version this hauv writes and reads.
KEY = b"hauv"
FORMAT_VERSION = 1
#: What a result file may hold.
RESULT_KINDS = ("hauv.Run", "hauv.MonteCarloResult", "hauv.Comparison", "hauv.Capability", "hauv.Sobol", "hauv.WorstCase",
                "hauv.Recovery")
# The parts of the document that make the result: its hash covers exactly these.
_MADE_BY = ("config", "controller", "controllers", "settings")


def _plain(obj: Any) -> Any:
    """obj with numpy values as Python ones and non-finite floats as the strings "nan",
    "inf", "-inf" (standard JSON has no such numbers; `_numbers` reads them back)."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if hasattr(obj, "tolist"):
        return _plain(obj.tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return repr(obj)
    return obj


def _numbers(obj: Any) -> Any:
    """The inverse of `_plain` for the strings it writes."""
    if isinstance(obj, dict):
        return {k: _numbers(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_numbers(v) for v in obj]
    if isinstance(obj, str) and obj in ("nan", "inf", "-inf"):
        return float(obj)
    return obj


def config_hash(made_by: Mapping) -> str:
    """"sha256:" and the hash of the canonical JSON (sorted keys, shortest floats) of what
    made a result: its kind, configuration, law(s) and settings."""
    text = json.dumps(_plain(made_by), sort_keys=True, separators=(",", ":"), allow_nan=False)
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


def _path(path) -> Path:
    if isinstance(path, (bool, int, float)) or not isinstance(path, (str, os.PathLike)):
        raise HauvTypeError(f"path must be a file name (str or os.PathLike), got {type(path).__name__}")
    return Path(path)


def write_result(path, kind: str, columns: Mapping[str, np.ndarray], made_by: Mapping, **extra) -> Path:
    """Writes a result file: the columns (1-D arrays of one length; a 2-D one as a list of
    fixed length per row) and the document (format, versions, `made_by` and its hash, and
    `extra`: what the result holds beside its table). Returns the path written."""
    pa = require("pyarrow", "saving results")
    import pyarrow.parquet as pq

    path = _path(path)
    if kind not in RESULT_KINDS or set(made_by) - set(_MADE_BY):
        raise ValueError(f"internal: kind {kind!r} or parts {sorted(made_by)} of no result file")
    arrays = {}
    for name, col in columns.items():
        col = np.asarray(col)
        arrays[name] = (pa.FixedSizeListArray.from_arrays(arrow_array(pa, col.ravel()), col.shape[1]) if col.ndim == 2
                        else arrow_array(pa, col))
    doc = {"format": kind, "format_version": FORMAT_VERSION, "hauv_version": __version__, **made_by,
           "config_hash": config_hash({"format": kind, **made_by}), **extra}
    table = pa.table(arrays).replace_schema_metadata({KEY: json.dumps(_plain(doc), allow_nan=False)})
    try:
        pq.write_table(table, path)
    except OSError as exc:
        raise ConfigError(f"{path} cannot be written: {exc}") from exc
    return path


class Stored:
    """A result file as read: its document and its columns, each taken with its checks
    (a ConfigError naming the file and what is wrong)."""

    def __init__(self, source: str, doc: dict, table) -> None:
        self.source, self.doc, self._table = source, doc, table

    @property
    def kind(self) -> str:
        return self.doc["format"]

    @property
    def rows(self) -> int:
        return self._table.num_rows

    @property
    def names(self) -> list:
        return list(self._table.column_names)

    def value(self, key: str, kind, what: str, where: Optional[Mapping] = None):
        """`key` of the document (or of `where`, one of its tables), which must be a `kind`
        (a class or a tuple of them; a bool is no number); `what` names it in the message."""
        table = self.doc if where is None else where
        v = table.get(key) if isinstance(table, Mapping) else None
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if not isinstance(v, kinds) or (isinstance(v, bool) and bool not in kinds):
            raise ConfigError(f"{self.source}: {key!r} must be {what}, got {v!r}")
        return v

    def column(self, name: str, length: Optional[int] = None, dtype=np.float64, width: Optional[int] = None):
        """Column `name` as an array of `dtype`: (length,), or (length, width) for a column
        of lists."""
        if name not in self._table.column_names:
            raise ConfigError(f"{self.source}: column {name!r} is missing")
        col = self._table.column(name).combine_chunks()
        if width is not None:
            if getattr(col.type, "list_size", None) != width:
                raise ConfigError(f"{self.source}: column {name!r} must hold {width} numbers per row, "
                                  f"got {col.type}")
            if col.null_count or col.flatten().null_count:
                raise ConfigError(f"{self.source}: column {name!r} has empty entries")
            arr = col.flatten().to_numpy(zero_copy_only=False).reshape(len(col), width)
        else:
            if hasattr(col.type, "list_size") or hasattr(col.type, "value_type"):
                raise ConfigError(f"{self.source}: column {name!r} must hold one number per row, got {col.type}")
            if col.null_count:
                raise ConfigError(f"{self.source}: column {name!r} has {col.null_count} empty entries")
            arr = col.to_numpy(zero_copy_only=False)
        if arr.dtype != np.dtype(dtype):
            raise ConfigError(f"{self.source}: column {name!r} must be {np.dtype(dtype)}, got {arr.dtype}")
        if length is not None and len(arr) != length:
            raise ConfigError(f"{self.source}: column {name!r} has {len(arr)} rows, not {length}")
        return arr

    def _tables(self, key: str) -> dict:
        v = self.doc.get(key)
        if not isinstance(v, dict):
            raise ConfigError(f"{self.source}: its document has no {key!r} table")
        return v

    def scenario(self) -> Scenario:
        """The scenario of the document, read as a scenario file is."""
        return apply(Scenario(), check(self._tables("config"), self.source), self.source)

    def controller(self, table: Optional[Mapping] = None):
        """The law of the document (or the [controller] `table` given), read as a scenario
        file's [controller] is."""
        table = self._tables("controller") if table is None else table
        return controller({"controller": table}, self.source)

    def settings(self) -> dict:
        return self._tables("settings")


def read_result(path, kinds=RESULT_KINDS) -> Stored:
    """The result file `path` if it holds one of `kinds`: a ConfigError naming the file
    otherwise (missing, not Parquet, no hauv document, another kind, a newer format, or a
    configuration that no longer matches its hash)."""
    require("pyarrow", "loading results")
    import pyarrow.parquet as pq

    source = str(_path(path))
    # One file: pyarrow would read a directory as a dataset, joining its files' rows.
    if not Path(path).is_file():
        raise ConfigError(f"{source} cannot be read as a hauv result file: it is no file (missing, or a directory)")
    try:
        table = pq.read_table(path)
    except Exception as exc:  # noqa: BLE001 - pyarrow reports a missing or damaged file in many classes
        raise ConfigError(f"{source} cannot be read as a hauv result file: {exc}") from exc
    meta = table.schema.metadata or {}
    if KEY not in meta:
        raise ConfigError(f"{source} is a Parquet file but no hauv result (it has no {KEY.decode()!r} metadata)")
    try:
        doc = _numbers(json.loads(meta[KEY]))
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:  # RecursionError: absurdly deep nesting
        raise ConfigError(f"{source}: its hauv document is not valid JSON: {exc}") from exc
    if not isinstance(doc, dict):
        raise ConfigError(f"{source}: its hauv document must be a JSON object, got {type(doc).__name__}")
    version = doc.get("format_version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise ConfigError(f"{source}: format_version must be a whole number >= 1, got {version!r}")
    if version > FORMAT_VERSION:
        raise ConfigError(f"{source} is in result format {version} (written by hauv {doc.get('hauv_version')}); "
                          f"this hauv ({__version__}) reads format {FORMAT_VERSION}: upgrade hauv to load it")
    if doc.get("format") not in kinds:
        raise ConfigError(f"{source} holds {doc.get('format')!r}, not {' or '.join(map(repr, kinds))}")
    made_by = {k: doc[k] for k in _MADE_BY if k in doc}
    if doc.get("config_hash") != config_hash({"format": doc["format"], **made_by}):
        raise ConfigError(f"{source}: its configuration does not match its config_hash (edited by hand or damaged): "
                          "its tables may not be what that configuration gives")
    return Stored(source, doc, table)


def _is_parquet(path) -> bool:
    try:
        with open(path, "rb") as f:
            return f.read(4) == b"PAR1"
    except OSError:
        return False  # load_toml names what is wrong with it


def load(path) -> dict:
    """A scenario file's tables (TOML), or a result file's: its scenario and its
    [controller] as a scenario file has them, so that a result file is a scenario file too
    (`--config run.parquet` runs what made it). Checked as a scenario file is."""
    if isinstance(path, (bool, int, float)) or not isinstance(path, (str, bytes, os.PathLike)):
        raise HauvTypeError(f"path must be a file name (str or os.PathLike), got {type(path).__name__}")
    if not _is_parquet(path):
        return load_toml(path)
    stored = read_result(path)
    tables = dict(stored._tables("config"))
    if "controller" in stored.doc:
        tables["controller"] = stored.doc["controller"]
    elif "controllers" in stored.doc:  # a comparison's: one law is a scenario file's [controller]
        laws = stored.value("controllers", dict, "a table of [controller] tables")
        if len(laws) != 1:
            raise ConfigError(f"{stored.source} holds a comparison of {len(laws)} controllers ({', '.join(laws)}); "
                              "a scenario has one [controller]: load it with hauv.load and choose one")
        tables["controller"] = next(iter(laws.values()))
    return check(tables, stored.source)


def read_scenario(path, base: Optional[Scenario] = None) -> Scenario:
    """A scenario file (or a result file's scenario): `base` (default the paper simulation)
    with the file's keys, tables [current], [vehicle], [thrusters] and arrays [[thruster]],
    [[fault]].

    Parameters
    ----------
    path : str or os.PathLike
        A TOML scenario file, or a result file (.parquet) hauv wrote.
    base : hauv.Scenario, optional
        What the file changes (default ``hauv.Scenario()``).

    Returns
    -------
    hauv.Scenario

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import hauv
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "s.toml"
    >>> _ = f.write_text("duration = 5.0\\n[current]\\nspeed = 0.3\\n")
    >>> sc = hauv.read_scenario(f)
    >>> sc.duration, sc.current.speed
    (5.0, 0.3)
    """
    base = Scenario() if base is None else instance("base", base, Scenario, "a hauv.Scenario or None")
    return apply(base, load(path), str(path))


def read_controller(path, default=None, allow_import: bool = False):
    """The law of a scenario file (or a result file's law), or `default` without one: a
    built-in law from its [controller] table, or a law of your own from a top-level
    ``controller = "module:Class"`` and [controller_args].

    Parameters
    ----------
    path : str or os.PathLike
    default : optional
        What to return when the file names no law.
    allow_import : bool, default False
        Import and run the module a ``controller = "module:Class"`` names (a ConfigError
        otherwise: reading a file should not run code unless asked to).

    Returns
    -------
    hauv.SlidingMode, hauv.PD, hauv.SuperTwisting, a hauv.Controller, a hauv.NativeController or `default`

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import hauv
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "s.toml"
    >>> _ = f.write_text('[controller]\\nkind = "pd"\\nkp = [50.0, 50.0, 20.0]\\n')
    >>> hauv.read_controller(f) == hauv.PD(kp=(50.0, 50.0, 20.0))
    True
    """
    return controller(load(path), str(path), default, allow_import)
