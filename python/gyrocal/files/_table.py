"""A block of log rows in any format, and the column mapping from other loggers' names.

Readers hand out :class:`TableChunk` objects: the columns as stored (numpy arrays, pyarrow
arrays for CSV, Parquet and Arrow IPC, or lists of str from the pure-Python CSV fallback),
with the standard names (``t``, ``dither``, ``dither_cmd``, ``gx``, ``gy``, ``gz``) resolved
through a :class:`ColumnMap`.  ``numeric(name)`` gives float64 or a located FileFormatError.
"""
from __future__ import annotations

from typing import Callable, Iterable, Mapping, Sequence

import numpy as np

from .errors import FileFormatError

__all__ = ["STANDARD_COLUMNS", "REQUIRED_COLUMNS", "GYRO_COLUMNS", "ColumnMap", "TableChunk",
           "parse_columns_option", "check_names"]

STANDARD_COLUMNS = ("t", "dither", "dither_cmd", "gx", "gy", "gz")
REQUIRED_COLUMNS = ("t", "dither", "gx", "gy", "gz")
GYRO_COLUMNS = ("gx", "gy", "gz")
#: ``gyro`` maps one (n, 3) dataset/array (HDF5, NPZ) onto gx, gy, gz.
_MAP_KEYS = STANDARD_COLUMNS + ("gyro",)


def parse_columns_option(text: str) -> dict:
    """``"t=timestamp,gx=w_RS_S_x"`` -> ``{"t": "timestamp", "gx": "w_RS_S_x"}``;
    ``ValueError`` naming the bad item."""
    out: dict = {}
    for item in text.split(","):
        if not item.strip():
            continue
        key, sep, value = item.partition("=")
        key, value = key.strip(), value.strip()
        if not sep or not value:
            raise ValueError(f"--columns item {item.strip()!r} is not NAME=COLUMN")
        out[key] = value
    return ColumnMap(out).as_dict()


class ColumnMap:
    """Standard column name -> the name (or HDF5 dataset path) in the file.

    Unmapped standard names are looked up under their own name.  ``gyro`` maps one (n, 3)
    array onto gx, gy, gz (then gx, gy, gz may not be mapped too).
    """

    def __init__(self, mapping: Mapping[str, str] | None = None) -> None:
        mapping = dict(mapping or {})
        for k, v in mapping.items():
            if k not in _MAP_KEYS:
                raise ValueError(f"unknown column {k!r} in the column mapping "
                                 f"(use {', '.join(_MAP_KEYS)})")
            if not isinstance(v, str) or not v:
                raise ValueError(f"column mapping {k!r}: the file's column name must be a "
                                 f"non-empty string, got {v!r}")
        if "gyro" in mapping and set(GYRO_COLUMNS) & set(mapping):
            raise ValueError("column mapping: map either 'gyro' (one (n, 3) array) or "
                             "gx, gy, gz, not both")
        targets = [v for k, v in mapping.items()]
        dup = {v for v in targets if targets.count(v) > 1}
        if dup:
            raise ValueError(f"column mapping: {sorted(dup)[0]!r} is mapped twice")
        self._map = mapping

    def as_dict(self) -> dict:
        return dict(self._map)

    def __bool__(self) -> bool:
        return bool(self._map)

    def source(self, name: str) -> tuple:
        """``(file column, component or None)`` holding standard column ``name``."""
        if name in self._map:
            return self._map[name], None
        if name in GYRO_COLUMNS and "gyro" in self._map:
            return self._map["gyro"], GYRO_COLUMNS.index(name)
        return name, None

    def file_names(self, names: Iterable[str]) -> list:
        """The file columns (deduplicated, in order) that hold the standard ``names``."""
        out: list = []
        for n in names:
            src = self.source(n)[0]
            if src not in out:
                out.append(src)
        return out

    def describe(self, name: str) -> str:
        src, comp = self.source(name)
        if src == name:
            return repr(name)
        return f"{src!r}{'' if comp is None else f'[:, {comp}]'} (mapped to {name!r})"


def check_names(path, names: Sequence[str], required: Iterable[str], line,
                cmap: ColumnMap | None = None) -> None:
    """Empty or duplicate column names, then the required standard columns (through the map)."""
    cmap = cmap or ColumnMap()
    seen = set()
    for j, n in enumerate(names):
        if not n:
            raise FileFormatError(path, line, f"empty column name (column {j + 1}) in the header")
        if n in seen:
            raise FileFormatError(path, line, f"duplicate column {n[:80]!r} in the header")
        seen.add(n)
    missing = []
    for c in required:
        src = cmap.source(c)[0]
        if src not in seen:
            missing.append(c if src == c else f"{src} (mapped to {c})")
    if missing:
        what = "header" if line is not None else "file"
        have = ", ".join(names) if names else "none"
        if len(have) > 200:
            have = have[:200] + f"... ({len(names)} columns)"
        problem = (f"missing column{'s' if len(missing) > 1 else ''} "
                   f"{', '.join(repr(c) for c in missing)} in the {what} (have: {have})")
        if line is not None and names and all(_is_number(n) for n in names):
            problem += "; the first line must be a header row"
        elif line is not None and len(names) == 1 and (";" in names[0] or "\t" in names[0]):
            problem += "; columns must be separated by commas"
        raise FileFormatError(path, line, problem)


def _is_number(s: str) -> bool:
    from ._csvscan import NUMBER
    return NUMBER.fullmatch(s) is not None


def arrow_to_f64(a) -> np.ndarray:
    """A float64 copy of a pyarrow float64 array or chunked array without nulls, read from
    its buffers: ``to_numpy`` would import pandas (half a second of start-up) when it is
    installed."""
    import pyarrow as pa

    chunks = a.chunks if isinstance(a, pa.ChunkedArray) else [a]
    parts = []
    for c in chunks:
        if c.type == pa.float64() and c.null_count == 0:
            buf = c.buffers()[1]
            parts.append(np.frombuffer(buf, dtype=np.float64, count=len(c) + c.offset)[c.offset:])
        else:
            parts.append(np.asarray(c.to_numpy(zero_copy_only=False), dtype=np.float64))
    if not parts:
        return np.empty(0)
    return np.concatenate(parts) if len(parts) > 1 else parts[0].copy()


def f64_to_arrow(a: np.ndarray):
    """A pyarrow array over a 1-D numpy array (zero-copy for float64; ``pa.array`` would
    import pandas)."""
    import pyarrow as pa

    if a.dtype == np.float64 and a.ndim == 1:
        a = np.ascontiguousarray(a)
        return pa.Array.from_buffers(pa.float64(), len(a), [None, pa.py_buffer(a)])
    return pa.array(a)


class TableChunk:
    """A block of consecutive rows of a log, columns by file name, values as stored.

    Attributes
    ----------
    path : str
        The file (for messages).
    names : list of str
        The file's column names, in file order.
    start : int
        0-based index of the block's first row.
    first_line : int or None
        Its line in a CSV file (None for binary formats).
    """

    def __init__(self, path, names, start, first_line, columns: Mapping, n: int,
                 cmap: ColumnMap | None = None,
                 on_bad_cell: Callable[[str, int], None] | None = None) -> None:
        self.path = path
        self.names = list(names)
        self.start = int(start)
        self.first_line = first_line
        self.columns = dict(columns)
        self._n = int(n)
        self.cmap = cmap or ColumnMap()
        self._on_bad_cell = on_bad_cell

    @property
    def n(self) -> int:
        return self._n

    def has(self, name: str) -> bool:
        """True if the standard (or file) column ``name`` is in this log."""
        return self.cmap.source(name)[0] in self.columns

    def raw(self, name: str):
        """A column as stored, by file name or standard name."""
        if name in self.columns:
            return self.columns[name]
        src, comp = self.cmap.source(name)
        a = self.columns[src]
        return a if comp is None else a[:, comp]

    def numeric(self, name: str) -> np.ndarray:
        """The column as float64 (1-D; a mapped (n, 3) array gives its component); a value
        that is not a number is a FileFormatError at its line (CSV) or naming the column."""
        src, comp = self.cmap.source(name) if name not in self.columns else (name, None)
        a = self.columns[src]
        label = name if src == name else f"{src}"
        if isinstance(a, np.ndarray):
            if a.dtype.kind not in "fiu":
                raise FileFormatError(self.path, None, f"column {label!r} is not numeric "
                                                       f"(dtype {a.dtype})")
            v = a if comp is None else a[:, comp]
            return np.ascontiguousarray(v, dtype=np.float64)
        if isinstance(a, list):                     # pure-Python CSV fallback: text cells
            from ._csvscan import parse_numbers
            return parse_numbers(self.path, label, a, self.first_line)
        return self._arrow_numeric(label, a)

    def _arrow_numeric(self, label: str, a) -> np.ndarray:
        import pyarrow as pa
        import pyarrow.compute as pc

        if isinstance(a, pa.ChunkedArray):
            a = a.combine_chunks() if a.num_chunks != 1 else a.chunk(0)
        t = a.type
        if pa.types.is_floating(t) or pa.types.is_integer(t):
            if a.null_count:
                i = int(pc.index(pc.is_null(a), True).as_py())
                raise FileFormatError(self.path, None if self.first_line is None
                                      else self.first_line + i,
                                      f"column {label!r}: missing (null) value at row "
                                      f"{self.start + i}")
            return arrow_to_f64(a)
        if pa.types.is_string(t) or pa.types.is_large_string(t):
            try:
                return arrow_to_f64(pc.cast(pc.ascii_trim(a, " \t"), pa.float64()))
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
                pass
            from ._csvscan import NUMBER, cell_problem
            cells = a.to_pylist()
            i = next((k for k, s in enumerate(cells) if s is None or NUMBER.fullmatch(s) is None),
                     0)
            if self._on_bad_cell is not None:
                self._on_bad_cell(label, self.start + i)      # raises the first problem
            raise FileFormatError(self.path, None if self.first_line is None
                                  else self.first_line + i, cell_problem(label, cells[i] or ""))
        raise FileFormatError(self.path, None, f"column {label!r} is not numeric (type {t})")

    def text_or_numbers(self, name: str):
        """An extra (non-standard) column for a binary output: float64 when every value is a
        number, else as stored (str)."""
        a = self.columns[name]
        if isinstance(a, np.ndarray):
            return a
        if isinstance(a, list):
            from ._csvscan import NUMBER
            if all(NUMBER.fullmatch(s) for s in a):
                return np.array(a, dtype=np.float64)
            return np.array(a)
        import pyarrow as pa
        import pyarrow.compute as pc
        if pa.types.is_string(a.type):
            try:
                return arrow_to_f64(pc.cast(pc.ascii_trim(a, " \t"), pa.float64()))
            except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
                return np.array(a.to_pylist())
        return a.to_numpy(zero_copy_only=False)


class CommitOnExit:
    """Context-manager protocol of the log writers: ``commit()`` when the block ends normally,
    ``abort()`` when it raises (the writer class defines both)."""

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()
