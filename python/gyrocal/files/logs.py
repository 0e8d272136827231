"""Experiment logs (SPEC §6): CSV with a header row, NPZ, HDF5, Parquet, Arrow IPC.

Columns (any order, more allowed): ``t`` (time), ``dither`` (measured gimbal angle),
optional ``dither_cmd`` (commanded angle), ``gx``, ``gy``, ``gz`` (gyro rates, or angle
increments for ``gyrocal apply --kind increment``).  Other loggers' names are mapped with
``columns={"t": "timestamp", "gx": "w_RS_S_x", ...}``; HDF5 datasets may sit at any path, and
``columns={"gyro": "/imu/gyro"}`` reads one (n, 3) dataset (NPZ: member) as gx, gy, gz.

Readers convert to SI with the given :class:`~gyrocal.files.Units` and raise
:class:`~gyrocal.files.FileFormatError` with the exact line (CSV) for: missing column, duplicate
column, non-numeric or empty cell (Python-only syntax such as ``1_000`` included), wrong field
count, blank line inside the data, empty file, header without data, truncated last line,
non-UTF-8 text, a line over 1 MiB, CR-only line ends.  Every format is read in blocks of
``chunk_rows`` rows (:func:`iter_log_chunks`, :func:`iter_table`), so memory does not grow with
the file; writers (:func:`open_log_writer`, :func:`write_log`) stream too and are atomic.
``"-"`` reads standard input / writes standard output (with an explicit ``fmt``).

Engines: CSV, Parquet and Arrow IPC go through pyarrow (``_csv``, ``_columnar``); without
pyarrow CSV falls back to the exact pure-Python scanner (``_csvscan``), with the same numbers.
"""
from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass, field
from typing import Iterable, Iterator, Mapping, Sequence

import numpy as np

from ._stdio import is_stdio, spooled_stdin, stdout_writer
from ._table import (GYRO_COLUMNS, REQUIRED_COLUMNS, STANDARD_COLUMNS, ColumnMap, TableChunk,
                     parse_columns_option)
from .atomic import AtomicFile, check_writable
from .errors import FileFormatError
from .manifest import log_format
from .units import SI_UNITS, Units

__all__ = [
    "STANDARD_COLUMNS", "REQUIRED_COLUMNS", "GYRO_COLUMNS", "DEFAULT_CHUNK_ROWS",
    "Log", "LogChunk", "TableChunk", "ColumnMap", "read_log", "iter_log_chunks", "iter_table",
    "open_log_writer", "write_log", "data_line", "parse_columns_option",
]

DEFAULT_CHUNK_ROWS = 65536

#: The first data row of a CSV log is on this line (line 1 is the header).
_FIRST_DATA_LINE = 2


def data_line(row_index: int) -> int:
    """Line number of 0-based data row ``row_index`` of a CSV log (rows are contiguous)."""
    return _FIRST_DATA_LINE + int(row_index)


# ------------------------------------------------------------------------------ containers

@dataclass
class Log:
    """A whole log in SI units (``t`` s, ``dither`` rad, ``gyro`` (n, 3) rad/s)."""

    t: np.ndarray
    dither: np.ndarray
    gyro: np.ndarray
    dither_cmd: np.ndarray | None = None
    extra: dict = field(default_factory=dict)   # other columns, as read
    path: pathlib.Path | None = None
    format: str | None = None

    @property
    def n(self) -> int:
        return int(self.gyro.shape[0])


@dataclass
class LogChunk:
    """A block of consecutive rows in SI.  ``start``: 0-based index of its first row;
    ``first_line``: its line in a CSV file (None for NPZ/HDF5).  Columns the reader was not
    asked to require may be None."""

    start: int
    first_line: int | None
    t: np.ndarray | None
    dither: np.ndarray | None
    gyro: np.ndarray
    dither_cmd: np.ndarray | None = None

    @property
    def n(self) -> int:
        return int(self.gyro.shape[0])


# ------------------------------------------------------------------------------ readers

def _cmap(columns) -> ColumnMap:
    if isinstance(columns, ColumnMap):
        return columns
    try:
        return ColumnMap(columns)
    except ValueError as err:
        raise ValueError(str(err)) from None


def _iter_file(path, chunk_rows, required, fmt, cmap, numeric) -> Iterator[TableChunk]:
    if fmt == "csv":
        from ._csv import iter_csv
        return iter_csv(path, chunk_rows, required, cmap, numeric)
    if fmt == "npz":
        from ._npz import iter_npz
        return iter_npz(path, chunk_rows, required, cmap)
    if fmt == "hdf5":
        from ._hdf5 import iter_hdf5
        return iter_hdf5(path, chunk_rows, required, cmap)
    if fmt == "parquet":
        from ._columnar import iter_parquet
        return iter_parquet(path, chunk_rows, required, cmap)
    if fmt == "arrow":
        from ._columnar import iter_arrow_ipc
        return iter_arrow_ipc(path, chunk_rows, required, cmap)
    raise ValueError(f"unknown log format {fmt!r}")


def iter_table(path: str | os.PathLike, chunk_rows: int = DEFAULT_CHUNK_ROWS,
               required: Iterable[str] = REQUIRED_COLUMNS,
               fmt: str | None = None, *, columns: Mapping[str, str] | ColumnMap | None = None,
               numeric: Iterable[str] | None = None) -> Iterator[TableChunk]:
    """Blocks of at most ``chunk_rows`` rows of any log format, values as stored.

    Parameters
    ----------
    path : path or "-"
        The log; ``"-"`` reads standard input (spooled to a temporary file, so memory stays
        bounded) and needs ``fmt``.
    required : iterable of str
        Standard columns that must be present.
    fmt : {"csv", "npz", "hdf5", "parquet", "arrow"}, optional
        Default: from the extension.
    columns : mapping, optional
        Standard name -> the file's column name (HDF5: dataset path); ``"gyro"`` maps one
        (n, 3) array onto gx, gy, gz.
    numeric : iterable of str, optional
        CSV: the standard columns parsed as numbers while reading (default: every standard
        column present); the other columns stay text (copied verbatim by ``apply``).
    """
    if chunk_rows < 1:
        raise ValueError("chunk_rows must be >= 1")
    fmt = fmt or log_format(path)
    required = tuple(required)
    cmap = _cmap(columns)
    if is_stdio(path):
        return spooled_stdin(lambda p: _iter_file(p, int(chunk_rows), required, fmt, cmap, numeric))
    return _iter_file(path, int(chunk_rows), required, fmt, cmap, numeric)


def iter_log_chunks(path: str | os.PathLike, units: Units = SI_UNITS,
                    chunk_rows: int = DEFAULT_CHUNK_ROWS,
                    required: Iterable[str] = REQUIRED_COLUMNS,
                    fmt: str | None = None, *,
                    columns: Mapping[str, str] | ColumnMap | None = None) -> Iterator[LogChunk]:
    """Stream a log as :class:`LogChunk` blocks in SI units (memory bounded by
    ``chunk_rows``).  ``required`` must include the three gyro columns; ``columns`` as in
    :func:`iter_table`."""
    required = tuple(required)
    if not set(GYRO_COLUMNS) <= set(required):
        raise ValueError("required columns must include gx, gy, gz")
    for ch in iter_table(path, chunk_rows, required, fmt, columns=columns):
        def col(name):
            if not ch.has(name):
                return None
            return ch.numeric(name) * units.column_factor(name)
        gyro = np.empty((ch.n, 3))
        for j, name in enumerate(GYRO_COLUMNS):
            gyro[:, j] = ch.numeric(name) * units.rate_factor
        yield LogChunk(start=ch.start, first_line=ch.first_line, t=col("t"), dither=col("dither"),
                       gyro=gyro, dither_cmd=col("dither_cmd"))


def read_log(path: str | os.PathLike, units: Units = SI_UNITS,
             required: Iterable[str] = REQUIRED_COLUMNS, fmt: str | None = None, *,
             columns: Mapping[str, str] | ColumnMap | None = None) -> Log:
    """Read a whole log into memory, in SI units.  Other columns are returned in ``extra``
    (float64 when every value is numeric, else as stored)."""
    fmt = fmt or log_format(path)
    required = tuple(required)
    cmap = _cmap(columns)
    parts: dict[str, list] = {}
    extras: list[str] = []
    used: set = set()
    for ch in iter_table(path, DEFAULT_CHUNK_ROWS, required, fmt, columns=cmap):
        used = {cmap.source(s)[0] for s in STANDARD_COLUMNS if ch.has(s)}
        extras = [n for n in ch.names if n not in used]
        for name in STANDARD_COLUMNS:
            if ch.has(name):
                parts.setdefault(name, []).append(ch.numeric(name) * units.column_factor(name))
        for name in extras:
            parts.setdefault(name, []).append(np.asarray(ch.text_or_numbers(name)))
    cols = {k: np.concatenate(v) for k, v in parts.items()}
    gyro = np.ascontiguousarray(np.column_stack([cols[c] for c in GYRO_COLUMNS]))
    return Log(t=cols.get("t"), dither=cols.get("dither"), gyro=gyro,
               dither_cmd=cols.get("dither_cmd"), extra={k: cols[k] for k in extras},
               path=None if is_stdio(path) else pathlib.Path(path), format=fmt)


# ------------------------------------------------------------------------------ writers

class _LogWriterBase:
    """Common part of the writers: the column list, the atomic temporary, the row count."""

    def __init__(self, path, names: Sequence[str], force: bool, mode) -> None:
        self.names = list(names)
        if len(set(self.names)) != len(self.names) or not self.names:
            raise ValueError("column names must be unique and non-empty")
        self.atomic = AtomicFile(path, force, mode=mode, encoding=None, newline=None) \
            if mode and "b" in mode else AtomicFile(path, force, mode=mode)
        self.path = self.atomic.path
        self.rows = 0

    def columns(self, columns: Mapping):
        missing = [n for n in self.names if n not in columns]
        if missing:
            raise ValueError(f"missing columns {missing}")
        cols = [columns[n] if isinstance(columns[n], list) or hasattr(columns[n], "to_pylist")
                else np.asarray(columns[n]) for n in self.names]
        lengths = {len(c) for c in cols}
        if len(lengths) != 1:
            raise ValueError(f"columns differ in length: {sorted(lengths)}")
        return cols, lengths.pop()


def _writer_class(fmt: str):
    from ._columnar import ArrowLogWriter, ParquetLogWriter
    from ._csv import CsvLogWriter
    from ._hdf5 import Hdf5LogWriter
    from ._npz import NpzLogWriter

    classes = {"csv": CsvLogWriter, "npz": NpzLogWriter, "hdf5": Hdf5LogWriter,
               "parquet": ParquetLogWriter, "arrow": ArrowLogWriter}
    try:
        return classes[fmt]
    except KeyError:
        raise ValueError(f"unknown log format {fmt!r}") from None


def open_log_writer(path: str | os.PathLike, names: Sequence[str], force: bool = False,
                    fmt: str | None = None):
    """A streaming atomic writer for ``path`` (format from the extension unless ``fmt``):
    use as a context manager; ``write(mapping)`` per block.  Raises ``FileExistsError`` if
    ``path`` exists and not ``force``.  ``"-"`` writes standard output (needs ``fmt``): the
    bytes go out only at commit, so a failure writes nothing there either."""
    fmt = fmt or log_format(path)
    cls = _writer_class(fmt)
    if is_stdio(path):
        return stdout_writer(cls, names, fmt)
    return cls(path, names, force)


def write_log(path: str | os.PathLike, log: Log | Mapping, units: Units = SI_UNITS,
              force: bool = False, fmt: str | None = None,
              chunk_rows: int = DEFAULT_CHUNK_ROWS) -> pathlib.Path:
    """Write a log given in SI (a :class:`Log` or a mapping with ``t``, ``dither``, optional
    ``dither_cmd``, and ``gyro`` (n, 3) or ``gx``/``gy``/``gz``; other keys are written as they
    are) converted to ``units``.  Atomic; refuses to overwrite unless ``force``."""
    if isinstance(log, Log):
        cols = {"t": log.t, "dither": log.dither, "dither_cmd": log.dither_cmd, "gyro": log.gyro}
        cols.update(log.extra)
    else:
        cols = dict(log)
    gyro = cols.pop("gyro", None)
    if gyro is not None:
        gyro = np.asarray(gyro, dtype=np.float64)
        if gyro.ndim != 2 or gyro.shape[1] != 3:
            raise ValueError(f"gyro must have shape (n, 3), got {gyro.shape}")
        cols.update(gx=gyro[:, 0], gy=gyro[:, 1], gz=gyro[:, 2])
    cols = {k: v for k, v in cols.items() if v is not None}
    order = [c for c in STANDARD_COLUMNS if c in cols] + [c for c in cols if c not in STANDARD_COLUMNS]
    out = {}
    for name in order:
        v = np.asarray(cols[name])
        if name in STANDARD_COLUMNS:
            v = v.astype(np.float64) / units.column_factor(name)
        out[name] = v
    if not is_stdio(path):
        check_writable(path, force)
    n = len(next(iter(out.values())))
    with open_log_writer(path, order, force, fmt) as w:
        for s in range(0, max(n, 1), chunk_rows):
            w.write({k: v[s:s + chunk_rows] for k, v in out.items()})
    return pathlib.Path(path)
