"""NumPy columns as Arrow arrays without pyarrow importing pandas.

pyarrow.array asks, of anything it is given, whether it is a pandas object, and to answer
imports pandas when pandas is installed: most of a second, in commands that end in one or
two (`hauv simulate --out` writes result.parquet). Numbers, booleans and strings are built
here from their buffers instead, which asks nothing; they are the arrays pyarrow.array
makes of the same columns (a test compares them). Anything else goes to pyarrow.array."""

from __future__ import annotations

import numpy as np


def arrow_array(pa, values):
    """The Arrow array of a 1-D column, as `pa.array(values)` makes it (`pa`: pyarrow)."""
    col = np.asarray(values)
    if col.ndim == 1 and col.dtype.isnative:
        if col.dtype.kind in "fiu":
            data = np.ascontiguousarray(col)
            return pa.Array.from_buffers(pa.from_numpy_dtype(col.dtype), len(col), [None, pa.py_buffer(data)])
        if col.dtype.kind == "b":
            bits = np.packbits(col, bitorder="little")  # Arrow's booleans: a bit each, the first the lowest
            return pa.Array.from_buffers(pa.bool_(), len(col), [None, pa.py_buffer(bits)])
        strings = col.tolist() if col.dtype.kind in "OU" else None
        if strings and all(type(v) is str for v in strings):  # (an empty one pyarrow types as null)
            encoded = [v.encode("utf-8") for v in strings]
            ends = np.cumsum([len(b) for b in encoded], dtype=np.int64)
            if ends[-1] <= np.iinfo(np.int32).max:  # else a large_string, pyarrow's to choose
                offsets = np.concatenate([[0], ends]).astype(np.int32)
                return pa.Array.from_buffers(pa.string(), len(encoded),
                                             [None, pa.py_buffer(offsets), pa.py_buffer(b"".join(encoded))])
    return pa.array(values)


__all__ = ["arrow_array"]
