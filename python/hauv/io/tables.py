"""The plain tables the command line writes (`hauv simulate`'s run.csv, `hauv montecarlo`'s
runs.csv and runs.parquet), from columns of arrays, without pandas.

Why not pandas: importing it takes most of a second, and DataFrame.to_csv another quarter,
in commands that end in one or two (`hauv simulate --out`), on a core the figures' workers
need. The files are the ones pandas wrote: the CSV byte for byte what DataFrame.to_csv
writes (numbers as NumPy prints them, the shortest text that reads back to the same float;
NaN as an empty field; True/False), the Parquet the same columns and types, read back by
pandas to an equal frame (tests hold both to it)."""

from __future__ import annotations

import csv
import os
from typing import Mapping

import numpy as np

from .._optional import require
from ._arrow import arrow_array


def _as_text(values) -> list:
    """A column as the fields DataFrame.to_csv writes for it."""
    a = np.asarray(values)
    if a.dtype.kind == "f":
        text = a.astype(str)  # pandas' own conversion of a float column
        text[np.isnan(a)] = ""
        return text.tolist()
    return [str(v) for v in a.tolist()]  # bools as True/False, integers, strings as they are


def write_csv(path, columns: Mapping[str, np.ndarray]) -> None:
    """The columns (1-D, of one length), in their order, as DataFrame(columns).to_csv(path,
    index=False) writes them."""
    fields = [_as_text(v) for v in columns.values()]
    # pandas writes through the csv module too: the same quoting, the same line ends.
    with open(path, "w", newline="", encoding="utf-8") as f:
        writer = csv.writer(f, lineterminator=os.linesep)
        writer.writerow(list(columns))
        writer.writerows(zip(*fields))


def write_parquet(path, columns: Mapping[str, np.ndarray]) -> None:
    """The columns as a Parquet table (pandas' to_parquet(index=False) without its own
    metadata, which pandas needs only to rebuild an index)."""
    pa = require("pyarrow", "writing Parquet tables")
    import pyarrow.parquet as pq

    pq.write_table(pa.table({name: arrow_array(pa, v) for name, v in columns.items()}), path)


__all__ = ["write_csv", "write_parquet"]
