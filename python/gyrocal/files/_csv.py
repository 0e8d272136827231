"""CSV logs: pyarrow's streaming reader and writer, with exact ``FILE:LINE`` errors.

The fast path hands the data rows to ``pyarrow.csv.open_csv`` (blocks of
:data:`~gyrocal.files._csvscan.MAX_LINE_BYTES`, numbers parsed in C, other columns kept as
text).  Whatever pyarrow refuses -- and what it would let through but the log format does not
allow: a blank line inside the data, a quoted value spanning lines, CR-only line ends, all of
which show up as a physical line count that does not match the rows -- sends the file to the
exact scanner (``_csvscan``), which raises the first problem at its line.  Without pyarrow the
scanner reads the file itself (slower, the same numbers).
"""
from __future__ import annotations

import io
import os
from typing import Iterable, Iterator, Mapping, Sequence

import numpy as np

from ._csvscan import MAX_LINE_BYTES, read_header, scan_rows
from ._table import CommitOnExit, ColumnMap, TableChunk, check_names, f64_to_arrow
from .errors import FileFormatError

__all__ = ["arrow_csv_available", "iter_csv", "CsvLogWriter"]

_FORCE_FALLBACK_ENV = "GYROCAL_CSV_ENGINE"   # "python": use the scanner even with pyarrow


def _pyarrow_csv():
    if os.environ.get(_FORCE_FALLBACK_ENV, "").lower() == "python":
        return None
    try:
        import pyarrow.csv as pcsv
    except ImportError:
        return None
    return pcsv


def arrow_csv_available() -> bool:
    """True when CSV logs go through pyarrow (installed, and not disabled with
    ``GYROCAL_CSV_ENGINE=python``)."""
    return _pyarrow_csv() is not None


def _header(path) -> list:
    with open(path, "rb") as fh:
        return read_header(path, fh)


def _rescan(path, names, numeric, chunk_rows=65536, stop_row=None) -> None:
    """Scan from the top and raise the first problem; return if there is none."""
    with open(path, "rb") as fh:
        read_header(path, fh)
        for _ in scan_rows(path, fh, names, numeric, chunk_rows, stop_row):
            pass


def _physical_lines(path) -> tuple:
    """(number of lines, trailing blank lines) of the file, reading it in blocks."""
    count, last, size = 0, b"\n", 0
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 23), b""):
            count += block.count(b"\n")
            last = block[-1:]
            size += len(block)
        lines = count + (0 if last == b"\n" or size == 0 else 1)
        tail_len = min(size, 2 * MAX_LINE_BYTES)
        fh.seek(size - tail_len)
        tail = fh.read(tail_len).decode("utf-8", errors="replace").split("\n")
    if tail and tail[-1] == "":
        tail.pop()                         # after the final line end: not a line
    blank = 0
    for text in reversed(tail):
        if text.strip():
            break
        blank += 1
    else:
        if tail_len < size:
            blank = -1                     # more blank lines than the tail shows: rescan
    return lines, blank


def _iter_python(path, names, numeric, chunk_rows, cmap) -> Iterator[TableChunk]:
    with open(path, "rb") as fh:
        read_header(path, fh)
        for start, first_line, cols in scan_rows(path, fh, names, numeric, chunk_rows):
            n = len(next(iter(cols.values())))
            yield TableChunk(path, names, start, first_line, cols, n, cmap)


def _iter_arrow(pcsv, path, names, numeric, chunk_rows, cmap) -> Iterator[TableChunk]:
    import pyarrow as pa

    def fail(err) -> None:
        _rescan(path, names, numeric)
        msg = str(err)
        raise FileFormatError(path, None, f"unreadable CSV: {msg[:200]}")

    def on_bad_cell(column: str, row: int) -> None:
        _rescan(path, names, tuple(numeric) + (column,), stop_row=row + 1)

    def on_invalid_row(row) -> str:
        # A line of spaces is a blank line (allowed at the end); the line count check below
        # finds one inside the data.  Any other malformed row goes to the exact scanner.
        return "skip" if not (row.text or "").strip() else "error"

    types = {n: (pa.float64() if n in numeric else pa.string()) for n in names}
    read = pcsv.ReadOptions(skip_rows=1, column_names=names, block_size=MAX_LINE_BYTES)
    parse = pcsv.ParseOptions(newlines_in_values=False, ignore_empty_lines=True,
                              invalid_row_handler=on_invalid_row)
    convert = pcsv.ConvertOptions(column_types=types, null_values=[], true_values=[],
                                  false_values=[], strings_can_be_null=False,
                                  quoted_strings_can_be_null=False, check_utf8=True)
    try:
        reader = pcsv.open_csv(path, read_options=read, parse_options=parse,
                               convert_options=convert)
    except pa.ArrowException as err:
        if isinstance(err, FileNotFoundError):
            raise
        fail(err)
    pending: list = []
    pending_rows = 0
    start = 0

    def emit(table) -> TableChunk:
        cols = {n: table.column(n) for n in names}
        return TableChunk(path, names, start, 2 + start, cols, table.num_rows, cmap,
                          on_bad_cell)

    while True:
        try:
            batch = reader.read_next_batch()
        except StopIteration:
            break
        except pa.ArrowException as err:
            fail(err)
        if batch.num_rows == 0:
            continue
        pending.append(batch)
        pending_rows += batch.num_rows
        while pending_rows >= chunk_rows:
            table = pa.Table.from_batches(pending)
            yield emit(table.slice(0, chunk_rows))
            start += chunk_rows
            rest = table.slice(chunk_rows)
            pending, pending_rows = rest.to_batches(), rest.num_rows
    if pending_rows:
        yield emit(pa.Table.from_batches(pending))
        start += pending_rows
    lines, blank = _physical_lines(path)
    if start == 0 or blank < 0 or lines != 1 + start + blank:
        _rescan(path, names, numeric)
        if start == 0:
            raise FileFormatError(path, 2, "no data rows after the header")
        raise FileFormatError(path, None, f"{lines} lines do not hold the header, {start} rows "
                                          f"and {blank} trailing blank lines")


def iter_csv(path, chunk_rows: int, required: Iterable[str], cmap: ColumnMap,
             numeric: Iterable[str] | None) -> Iterator[TableChunk]:
    """Blocks of at most ``chunk_rows`` rows.  ``numeric``: standard columns parsed as
    float64 while reading (default every standard column present); the others stay text."""
    from ._table import STANDARD_COLUMNS

    names = _header(path)
    check_names(path, names, required, 1, cmap)
    wanted = STANDARD_COLUMNS if numeric is None else tuple(numeric)
    num_files = [c for c in cmap.file_names(wanted) if c in names]
    pcsv = _pyarrow_csv()
    if pcsv is None:
        return _iter_python(path, names, num_files, chunk_rows, cmap)
    return _iter_arrow(pcsv, path, names, num_files, chunk_rows, cmap)


# ------------------------------------------------------------------------------ writer

def _csv_name(name: str) -> str:
    if any(c in name for c in ',"\r\n') or name != name.strip():
        return '"' + name.replace('"', '""') + '"'
    return name


class CsvLogWriter(CommitOnExit):
    """Streaming atomic CSV writer (pyarrow when installed): ``write`` takes a mapping
    name -> float array (written in the shortest text that reads back to the same double) or
    text (a list of str, a str array or a pyarrow string array, written as it is, quoted only
    if it holds a comma, a quote or a line end)."""

    def __init__(self, path, names: Sequence[str], force: bool = False) -> None:
        from .logs import _LogWriterBase

        self._base = _LogWriterBase(path, names, force, "wb")
        self.names, self.path = self._base.names, self._base.path
        self._pcsv = _pyarrow_csv()
        self._file = self._base.atomic.file
        self._file.write((",".join(_csv_name(n) for n in self.names) + "\n").encode("utf-8"))

    @property
    def rows(self) -> int:
        return self._base.rows

    def write(self, columns: Mapping) -> None:
        cols, n = self._base.columns(columns)
        if n == 0:
            return
        if self._pcsv is None:
            self._write_python(cols, n)
        else:
            self._write_arrow(cols)
        self._base.rows += n

    def _write_python(self, cols, n) -> None:
        text = []
        for c in cols:
            if isinstance(c, list):
                text.append([_csv_name(s) for s in c])
            elif hasattr(c, "to_pylist"):
                text.append([_csv_name(s) for s in c.to_pylist()])
            elif c.dtype.kind == "f":
                text.append(list(map(repr, c.astype(np.float64).tolist())))
            else:
                text.append([_csv_name(str(x)) for x in c.tolist()])
        self._file.write(("\n".join(map(",".join, zip(*text))) + "\n").encode("utf-8"))

    def _write_arrow(self, cols) -> None:
        import pyarrow as pa
        import pyarrow.compute as pc

        arrays = []
        quote = False
        for c in cols:
            if isinstance(c, (pa.Array, pa.ChunkedArray)):
                a = c
            elif isinstance(c, list) or c.dtype.kind in "USO":
                a = pa.array([str(s) for s in c] if not isinstance(c, list) else c, pa.string())
            else:
                a = f64_to_arrow(np.asarray(c))
            if pa.types.is_string(a.type) or pa.types.is_large_string(a.type):
                if pc.any(pc.match_substring_regex(a, '[,"\r\n]')).as_py():
                    quote = True
            arrays.append(a)
        table = pa.Table.from_arrays(arrays, names=[f"c{i}" for i in range(len(arrays))])
        buf = io.BytesIO()
        self._pcsv.write_csv(table, buf, self._pcsv.WriteOptions(
            include_header=False, quoting_style="needed" if quote else "none"))
        self._file.write(buf.getbuffer())

    def commit(self):
        return self._base.atomic.commit()

    def abort(self) -> None:
        self._base.atomic.abort()

