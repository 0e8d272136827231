"""Experiment logs (SPEC §6): CSV with a header row, NPZ, HDF5.

Columns (any order, more allowed): ``t`` (time), ``dither`` (measured gimbal angle),
optional ``dither_cmd`` (commanded angle), ``gx``, ``gy``, ``gz`` (gyro rates, or angle
increments for ``gyrocal apply --kind increment``).  NPZ archives and HDF5 files hold one 1-D
array/dataset per column, under the same names (HDF5: at the root group).

Readers convert to SI with the given :class:`~gyrocal.files.Units` and raise
:class:`~gyrocal.files.FileFormatError` with the exact line (CSV) for: missing column, duplicate
column, non-numeric or empty cell, wrong field count, blank line inside the data, empty file,
header without data, truncated last line, non-UTF-8 text.  Large logs are read in blocks of
``chunk_rows`` rows (:func:`iter_log_chunks`, :func:`iter_table`) so memory does not grow with
the record; writers (:func:`open_log_writer`, :func:`write_log`) stream too and are atomic.
"""
from __future__ import annotations

import os
import pathlib
from dataclasses import dataclass, field
from typing import Iterable, Iterator, Mapping, Sequence

import numpy as np

from .atomic import AtomicFile, check_writable
from .errors import FileFormatError
from .manifest import log_format
from .units import SI_UNITS, Units

__all__ = [
    "STANDARD_COLUMNS", "REQUIRED_COLUMNS", "GYRO_COLUMNS", "DEFAULT_CHUNK_ROWS",
    "Log", "LogChunk", "TableChunk", "read_log", "iter_log_chunks", "iter_table",
    "open_log_writer", "write_log", "CsvLogWriter", "NpzLogWriter", "Hdf5LogWriter",
    "data_line",
]

STANDARD_COLUMNS = ("t", "dither", "dither_cmd", "gx", "gy", "gz")
REQUIRED_COLUMNS = ("t", "dither", "gx", "gy", "gz")
GYRO_COLUMNS = ("gx", "gy", "gz")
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


class TableChunk:
    """A block of rows of any log format, columns by name, values as stored (no units)."""

    def __init__(self, path, names, start, first_line, rows=None, arrays=None) -> None:
        self.path = path
        self.names = list(names)
        self.start = start
        self.first_line = first_line
        self._rows = rows          # CSV: list of lists of str
        self._arrays = arrays      # NPZ/HDF5: dict name -> ndarray
        self._index = {n: i for i, n in enumerate(self.names)}

    @property
    def n(self) -> int:
        if self._rows is not None:
            return len(self._rows)
        return len(next(iter(self._arrays.values()))) if self._arrays else 0

    def raw(self, name: str):
        """The column as stored: a list of str (CSV) or an ndarray (NPZ/HDF5)."""
        if self._rows is not None:
            j = self._index[name]
            return [r[j] for r in self._rows]
        return self._arrays[name]

    def numeric(self, name: str) -> np.ndarray:
        """The column as float64; a non-numeric value is a FileFormatError at its line."""
        if self._rows is None:
            a = self._arrays[name]
            if a.dtype.kind not in "fiu":
                raise FileFormatError(self.path, None, f"column {name!r} is not numeric "
                                                       f"(dtype {a.dtype})")
            return np.ascontiguousarray(a, dtype=np.float64)
        cells = self.raw(name)
        try:
            return np.array(cells, dtype=np.float64)
        except ValueError:
            pass
        out = np.empty(len(cells))
        for i, s in enumerate(cells):
            try:
                out[i] = float(s)
            except ValueError:
                line = self.first_line + i
                if not s.strip():
                    raise FileFormatError(self.path, line, f"empty value in column {name!r}") from None
                raise FileFormatError(self.path, line, f"column {name!r}: cannot read {s.strip()!r} "
                                                       f"as a number") from None
        return out


# ------------------------------------------------------------------------------ readers

def _check_names(path, names: Sequence[str], required: Iterable[str], line) -> None:
    seen = set()
    for j, n in enumerate(names):
        if not n:
            raise FileFormatError(path, line, f"empty column name (column {j + 1}) in the header")
        if n in seen:
            raise FileFormatError(path, line, f"duplicate column {n!r} in the header")
        seen.add(n)
    missing = [c for c in required if c not in seen]
    if missing:
        what = "header" if line is not None else "file"
        problem = (f"missing column{'s' if len(missing) > 1 else ''} "
                   f"{', '.join(repr(c) for c in missing)} in the {what} "
                   f"(have: {', '.join(names) if names else 'none'})")
        if line is not None and names and all(_is_number(n) for n in names):
            problem += "; the first line must be a header row"
        elif line is not None and len(names) == 1 and (";" in names[0] or "\t" in names[0]):
            problem += "; columns must be separated by commas"
        raise FileFormatError(path, line, problem)


def _is_number(s: str) -> bool:
    try:
        float(s)
        return True
    except ValueError:
        return False


def _decode(path, raw: bytes, lineno: int) -> str:
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        raise FileFormatError(path, lineno, "not UTF-8 text") from None


def _iter_csv(path, chunk_rows: int, required) -> Iterator[TableChunk]:
    with open(path, "rb") as fh:
        first = fh.readline()
        if not first:
            raise FileFormatError(path, 1, "empty file: no header row")
        header = _decode(path, first, 1)
        if header.startswith("\ufeff"):
            header = header[1:]
        header = header.rstrip("\r\n")
        if not header.strip():
            raise FileFormatError(path, 1, "empty header row")
        names = [c.strip().strip('"').strip("'").strip() for c in header.split(",")]
        _check_names(path, names, required, 1)
        ncol = len(names)
        rows: list = []
        block_line = _FIRST_DATA_LINE
        start = 0
        lineno = 1
        blank_at = None
        for raw in fh:
            lineno += 1
            text = _decode(path, raw, lineno)
            terminated = text.endswith("\n") or text.endswith("\r")
            text = text.rstrip("\r\n")
            if not text.strip():
                if blank_at is None:
                    blank_at = lineno
                continue
            if blank_at is not None:
                raise FileFormatError(path, blank_at, "blank line inside the data")
            cells = text.split(",")
            if len(cells) != ncol:
                if not terminated:
                    raise FileFormatError(path, lineno, f"truncated file: the last line has "
                                                        f"{len(cells)} of {ncol} fields")
                raise FileFormatError(path, lineno, f"expected {ncol} fields "
                                                    f"({', '.join(names)}), found {len(cells)}")
            rows.append(cells)
            if len(rows) >= chunk_rows:
                yield TableChunk(path, names, start, block_line, rows=rows)
                start += len(rows)
                block_line = lineno + 1
                rows = []
        if start == 0 and not rows:
            raise FileFormatError(path, lineno + 1, "no data rows after the header")
        if rows:
            yield TableChunk(path, names, start, block_line, rows=rows)


def _check_arrays(path, arrays: Mapping[str, np.ndarray], required) -> int:
    names = list(arrays)
    _check_names(path, names, required, None)
    n = None
    for name in names:
        a = arrays[name]
        if a.ndim != 1:
            raise FileFormatError(path, None, f"column {name!r} must be 1-D, has shape {a.shape}")
        if n is None:
            n, first = a.shape[0], name
        elif a.shape[0] != n:
            raise FileFormatError(path, None, f"column {name!r} has {a.shape[0]} rows but "
                                              f"{first!r} has {n}")
    if not n:
        raise FileFormatError(path, None, "no data rows")
    for name in required:
        if arrays[name].dtype.kind not in "fiu":
            raise FileFormatError(path, None, f"column {name!r} is not numeric "
                                              f"(dtype {arrays[name].dtype})")
    return n


def _iter_npz(path, chunk_rows: int, required) -> Iterator[TableChunk]:
    try:
        with np.load(path, allow_pickle=False) as z:
            if not hasattr(z, "files"):
                raise FileFormatError(path, None, "not an NPZ archive (a single .npy array)")
            arrays = {name: z[name] for name in z.files}
    except FileFormatError:
        raise
    except (ValueError, OSError, EOFError) as err:
        if isinstance(err, FileNotFoundError):
            raise
        raise FileFormatError(path, None, f"not a readable NPZ archive: {err}") from None
    n = _check_arrays(path, arrays, required)
    for start in range(0, n, chunk_rows):
        yield TableChunk(path, list(arrays), start, None,
                         arrays={k: v[start:start + chunk_rows] for k, v in arrays.items()})


def _h5py():
    try:
        import h5py
    except ImportError:  # pragma: no cover - h5py is a declared dependency of the extras
        raise ImportError("HDF5 logs need h5py: pip install 'gyrocal[hdf5]'") from None
    return h5py


def _iter_hdf5(path, chunk_rows: int, required) -> Iterator[TableChunk]:
    h5py = _h5py()
    if not pathlib.Path(path).is_file():
        raise FileNotFoundError(f"{path} does not exist")
    try:
        fh = h5py.File(path, "r")
    except OSError as err:
        raise FileFormatError(path, None, f"not a readable HDF5 file: {err}") from None
    with fh:
        dsets = {k: v for k, v in fh.items() if isinstance(v, h5py.Dataset)}
        shapes = {k: _Shape(v) for k, v in dsets.items()}
        n = _check_arrays(path, shapes, required)
        for start in range(0, n, chunk_rows):
            try:
                arrays = {k: v[start:start + chunk_rows] for k, v in dsets.items()}
            except OSError as err:
                raise FileFormatError(path, None, f"HDF5 read error at rows {start}..: {err}") from None
            yield TableChunk(path, list(dsets), start, None, arrays=arrays)


class _Shape:
    """Shape/dtype view of an HDF5 dataset for the checks, without reading it."""

    def __init__(self, ds) -> None:
        self.ndim = ds.ndim
        self.shape = ds.shape
        self.dtype = ds.dtype


def iter_table(path: str | os.PathLike, chunk_rows: int = DEFAULT_CHUNK_ROWS,
               required: Iterable[str] = REQUIRED_COLUMNS,
               fmt: str | None = None) -> Iterator[TableChunk]:
    """Blocks of at most ``chunk_rows`` rows of any log format, values as stored."""
    if chunk_rows < 1:
        raise ValueError("chunk_rows must be >= 1")
    fmt = fmt or log_format(path)
    required = tuple(required)
    if fmt == "csv":
        return _iter_csv(path, int(chunk_rows), required)
    if fmt == "npz":
        return _iter_npz(path, int(chunk_rows), required)
    if fmt == "hdf5":
        return _iter_hdf5(path, int(chunk_rows), required)
    raise ValueError(f"unknown log format {fmt!r}")


def iter_log_chunks(path: str | os.PathLike, units: Units = SI_UNITS,
                    chunk_rows: int = DEFAULT_CHUNK_ROWS,
                    required: Iterable[str] = REQUIRED_COLUMNS,
                    fmt: str | None = None) -> Iterator[LogChunk]:
    """Stream a log as :class:`LogChunk` blocks in SI units (memory bounded by
    ``chunk_rows``).  ``required`` must include the three gyro columns."""
    required = tuple(required)
    if not set(GYRO_COLUMNS) <= set(required):
        raise ValueError("required columns must include gx, gy, gz")
    for ch in iter_table(path, chunk_rows, required, fmt):
        def col(name):
            if name not in ch.names:
                return None
            return ch.numeric(name) * units.column_factor(name)
        gyro = np.empty((ch.n, 3))
        for j, name in enumerate(GYRO_COLUMNS):
            gyro[:, j] = ch.numeric(name) * units.rate_factor
        yield LogChunk(start=ch.start, first_line=ch.first_line, t=col("t"), dither=col("dither"),
                       gyro=gyro, dither_cmd=col("dither_cmd"))


def read_log(path: str | os.PathLike, units: Units = SI_UNITS,
             required: Iterable[str] = REQUIRED_COLUMNS, fmt: str | None = None) -> Log:
    """Read a whole log into memory, in SI units.  Other columns are returned in ``extra``
    (float64 when every value is numeric, else as stored)."""
    path = pathlib.Path(path)
    fmt = fmt or log_format(path)
    required = tuple(required)
    parts: dict[str, list] = {}
    names: list[str] = []
    for ch in iter_table(path, DEFAULT_CHUNK_ROWS, required, fmt):
        names = ch.names
        for name in names:
            if name in STANDARD_COLUMNS:
                v = ch.numeric(name) * units.column_factor(name)
            else:
                v = ch.raw(name)
                if ch.first_line is not None:  # CSV text: numeric if it all parses
                    try:
                        v = np.array(v, dtype=np.float64)
                    except ValueError:
                        v = np.array(v)
            parts.setdefault(name, []).append(np.asarray(v))
    cols = {k: np.concatenate(v) for k, v in parts.items()}
    gyro = np.ascontiguousarray(np.column_stack([cols[c] for c in GYRO_COLUMNS]))
    return Log(t=cols.get("t"), dither=cols.get("dither"), gyro=gyro,
               dither_cmd=cols.get("dither_cmd"),
               extra={k: cols[k] for k in names if k not in STANDARD_COLUMNS},
               path=path, format=fmt)


# ------------------------------------------------------------------------------ writers

def _as_column(v):
    if isinstance(v, list):
        return v
    return np.asarray(v)


class _LogWriter:
    """Common part: the column list, the atomic temporary, context management."""

    def __init__(self, path, names: Sequence[str], force: bool, mode) -> None:
        self.names = list(names)
        if len(set(self.names)) != len(self.names) or not self.names:
            raise ValueError("column names must be unique and non-empty")
        self._atomic = AtomicFile(path, force, mode=mode)
        self.path = self._atomic.path
        self.rows = 0

    def _columns(self, columns: Mapping):
        missing = [n for n in self.names if n not in columns]
        if missing:
            raise ValueError(f"missing columns {missing}")
        cols = [_as_column(columns[n]) for n in self.names]
        lengths = {len(c) for c in cols}
        if len(lengths) != 1:
            raise ValueError(f"columns differ in length: {sorted(lengths)}")
        return cols, lengths.pop()

    def commit(self) -> pathlib.Path:
        return self._atomic.commit()

    def abort(self) -> None:
        self._atomic.abort()

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


class CsvLogWriter(_LogWriter):
    """Streaming atomic CSV writer.  ``write`` takes a mapping name -> float array (written
    with ``repr``: shortest text that reads back to the same double) or list of str (written
    verbatim, e.g. passed-through columns)."""

    def __init__(self, path, names: Sequence[str], force: bool = False) -> None:
        super().__init__(path, names, force, "w")
        self._atomic.file.write(",".join(self.names) + "\n")

    def write(self, columns: Mapping) -> None:
        cols, n = self._columns(columns)
        text = []
        for c in cols:
            if isinstance(c, list):
                text.append(c)
            elif c.dtype.kind == "f":
                text.append(list(map(repr, c.astype(np.float64).tolist())))
            else:
                text.append([str(x) for x in c.tolist()])
        if n:
            self._atomic.file.write("\n".join(map(",".join, zip(*text))) + "\n")
        self.rows += n


class NpzLogWriter(_LogWriter):
    """Atomic NPZ writer (an NPZ archive cannot be appended to: blocks are kept until
    ``commit``)."""

    def __init__(self, path, names: Sequence[str], force: bool = False) -> None:
        super().__init__(path, names, force, "wb")
        self._parts: dict[str, list] = {n: [] for n in self.names}

    def write(self, columns: Mapping) -> None:
        cols, n = self._columns(columns)
        for name, c in zip(self.names, cols):
            self._parts[name].append(np.asarray(c))
        self.rows += n

    def commit(self) -> pathlib.Path:
        try:
            arrays = {k: (np.concatenate(v) if v else np.empty(0)) for k, v in self._parts.items()}
            np.savez(self._atomic.file, **arrays)
        except BaseException:
            self.abort()
            raise
        return super().commit()


class Hdf5LogWriter(_LogWriter):
    """Streaming atomic HDF5 writer: one resizable 1-D dataset per column at the root."""

    def __init__(self, path, names: Sequence[str], force: bool = False) -> None:
        h5py = _h5py()
        super().__init__(path, names, force, None)
        self._h5py = h5py
        self._fh = h5py.File(self._atomic.tmp_path, "w", track_order=True)
        self._dsets: dict = {}

    def write(self, columns: Mapping) -> None:
        cols, n = self._columns(columns)
        for name, c in zip(self.names, cols):
            a = np.asarray(c)
            if a.dtype.kind == "U":
                a = a.astype(object)
            ds = self._dsets.get(name)
            if ds is None:
                dtype = self._h5py.string_dtype() if a.dtype == object else a.dtype
                ds = self._fh.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dtype,
                                             chunks=(min(65536, max(1024, n)),))
                self._dsets[name] = ds
            ds.resize((self.rows + n,))
            ds[self.rows:self.rows + n] = a
        self.rows += n

    def commit(self) -> pathlib.Path:
        try:
            for name in self.names:
                if name not in self._dsets:
                    self._fh.create_dataset(name, shape=(0,), dtype="f8")
            self._fh.close()
        except BaseException:
            self.abort()
            raise
        return super().commit()

    def abort(self) -> None:
        try:
            if self._fh.id.valid:
                self._fh.close()
        finally:
            super().abort()


def open_log_writer(path: str | os.PathLike, names: Sequence[str], force: bool = False,
                    fmt: str | None = None):
    """A streaming atomic writer for ``path`` (format from the extension unless ``fmt``):
    use as a context manager; ``write(mapping)`` per block.  Raises ``FileExistsError`` if
    ``path`` exists and not ``force``."""
    fmt = fmt or log_format(path)
    cls = {"csv": CsvLogWriter, "npz": NpzLogWriter, "hdf5": Hdf5LogWriter}[fmt]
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
    check_writable(path, force)
    n = len(next(iter(out.values())))
    with open_log_writer(path, order, force, fmt) as w:
        for s in range(0, max(n, 1), chunk_rows):
            w.write({k: v[s:s + chunk_rows] for k, v in out.items()})
    return pathlib.Path(path)
