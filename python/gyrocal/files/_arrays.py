"""Checks shared by the array formats (NPZ, HDF5, Parquet, Arrow IPC): shapes, lengths, dtypes.

A reader describes each column by ``(shape, dtype)`` before reading any data, so a bad file is
refused before the work, and the rows are then read in blocks.
"""
from __future__ import annotations

from typing import Iterable, Mapping

import numpy as np

from ._table import ColumnMap, check_names
from .errors import FileFormatError

__all__ = ["check_arrays"]


def check_arrays(path, shapes: Mapping[str, tuple], required: Iterable[str],
                 cmap: ColumnMap) -> int:
    """Validate ``{name: (shape, dtype)}``; return the number of rows.  Every column is 1-D,
    except the one ``gyro`` is mapped to, which is (n, 3)."""
    required = tuple(required)
    names = list(shapes)
    check_names(path, names, required, None, cmap)
    gyro_src = cmap.as_dict().get("gyro")
    n = None
    first = None
    for name in names:
        shape, _ = shapes[name]
        if name == gyro_src:
            if len(shape) != 2 or shape[1] != 3:
                raise FileFormatError(path, None, f"{name!r} (mapped to 'gyro') must have shape "
                                                  f"(n, 3), has {tuple(shape)}")
        elif len(shape) != 1:
            raise FileFormatError(path, None, f"column {name!r} must be 1-D, has shape "
                                              f"{tuple(shape)}")
        if n is None:
            n, first = shape[0], name
        elif shape[0] != n:
            raise FileFormatError(path, None, f"column {name!r} has {shape[0]} rows but "
                                              f"{first!r} has {n}")
    if not n:
        raise FileFormatError(path, None, "no data rows")
    for std in required:
        src = cmap.source(std)[0]
        dtype = shapes[src][1]
        if np.dtype(dtype).kind not in "fiu":
            raise FileFormatError(path, None, f"column {src!r} is not numeric (dtype {dtype})")
    return int(n)
