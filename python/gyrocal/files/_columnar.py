"""Parquet and Arrow IPC logs (pyarrow), read and written in row blocks.

Parquet is read with ``ParquetFile.iter_batches`` (one row group's pages at a time), Arrow IPC
(file or stream format) batch by batch from an ordinary file (no mmap); blocks are re-cut to
``chunk_rows`` rows.  Writers take their schema from the first block; each block is one
Parquet row group or one IPC record batch.
"""
from __future__ import annotations

import pathlib
from typing import Iterable, Iterator, Mapping, Sequence

import numpy as np

from ._table import CommitOnExit, ColumnMap, TableChunk, check_names, f64_to_arrow
from .errors import FileFormatError

__all__ = ["pyarrow_module", "iter_parquet", "iter_arrow_ipc", "rechunk", "ParquetLogWriter",
           "ArrowLogWriter"]

_EXTRA_HINT = "pip install 'gyrocal[arrow]'"


def pyarrow_module():
    try:
        import pyarrow
    except ImportError:
        raise ImportError(f"Parquet and Arrow IPC logs need pyarrow: {_EXTRA_HINT}") from None
    return pyarrow


def rechunk(batches, chunk_rows: int) -> Iterator[tuple]:
    """``(start, table)`` blocks of exactly ``chunk_rows`` rows (the last may be shorter)."""
    import pyarrow as pa

    pending, rows, start = [], 0, 0
    for b in batches:
        if b.num_rows == 0:
            continue
        pending.append(b)
        rows += b.num_rows
        while rows >= chunk_rows:
            table = pa.Table.from_batches(pending)
            yield start, table.slice(0, chunk_rows)
            start += chunk_rows
            rest = table.slice(chunk_rows)
            pending, rows = rest.to_batches(), rest.num_rows
    if rows:
        yield start, pa.Table.from_batches(pending)


def _check_schema(path, schema, required, cmap) -> list:
    import pyarrow as pa

    names = list(schema.names)
    check_names(path, names, required, None, cmap)
    if "gyro" in cmap.as_dict():
        raise FileFormatError(path, None, "the 'gyro' mapping (one (n, 3) array) is for HDF5 "
                                          "and NPZ logs; map gx, gy, gz to columns")
    for std in required:
        src = cmap.source(std)[0]
        t = schema.field(src).type
        if not (pa.types.is_floating(t) or pa.types.is_integer(t)):
            raise FileFormatError(path, None, f"column {src!r} is not numeric (type {t})")
    return names


def _chunks(path, names, batches, chunk_rows, cmap, total) -> Iterator[TableChunk]:
    import pyarrow as pa

    got = 0
    try:
        for start, table in rechunk(batches, chunk_rows):
            got += table.num_rows
            yield TableChunk(path, names, start, None, {n: table.column(n) for n in names},
                             table.num_rows, cmap)
    except (pa.ArrowException, OSError) as err:
        if isinstance(err, FileNotFoundError):
            raise
        raise FileFormatError(path, None, f"damaged file: {str(err)[:200]}") from None
    if got == 0:
        raise FileFormatError(path, None, "no data rows")
    if total is not None and got != total:
        raise FileFormatError(path, None, f"damaged file: {got} rows of {total}")


def iter_parquet(path, chunk_rows: int, required: Iterable[str], cmap: ColumnMap) -> Iterator[TableChunk]:
    pa = pyarrow_module()
    import pyarrow.parquet as pq

    if not pathlib.Path(path).is_file():
        raise FileNotFoundError(f"{path} does not exist")
    try:
        # buffered, not pre-buffered: without these the reader holds the whole file
        pf = pq.ParquetFile(path, memory_map=False, buffer_size=1 << 20, pre_buffer=False)
    except (pa.ArrowException, OSError) as err:
        raise FileFormatError(path, None, f"not a readable Parquet file: {str(err)[:200]}") from None
    names = _check_schema(path, pf.schema_arrow, tuple(required), cmap)
    return _chunks(path, names, pf.iter_batches(batch_size=chunk_rows), chunk_rows, cmap,
                   pf.metadata.num_rows)


def iter_arrow_ipc(path, chunk_rows: int, required: Iterable[str], cmap: ColumnMap) -> Iterator[TableChunk]:
    pa = pyarrow_module()

    if not pathlib.Path(path).is_file():
        raise FileNotFoundError(f"{path} does not exist")
    source = pa.OSFile(str(path), "rb")
    try:
        reader = pa.ipc.open_file(source)
        batches = (reader.get_batch(i) for i in range(reader.num_record_batches))
    except pa.ArrowException:
        source.seek(0)
        try:
            reader = pa.ipc.open_stream(source)
        except (pa.ArrowException, OSError) as err:
            source.close()
            raise FileFormatError(path, None, f"not a readable Arrow IPC file: {str(err)[:200]}") from None
        batches = iter(reader)
    names = _check_schema(path, reader.schema, tuple(required), cmap)

    def gen():
        try:
            yield from _chunks(path, names, batches, chunk_rows, cmap, None)
        finally:
            source.close()
    return gen()


def _to_arrow(c):
    import pyarrow as pa

    if isinstance(c, (pa.Array, pa.ChunkedArray)):
        return c
    if isinstance(c, list):
        return pa.array(c, pa.string())
    a = np.asarray(c)
    if a.ndim != 1:
        raise ValueError("Parquet/Arrow columns are 1-D")
    return f64_to_arrow(a)


class _ArrowWriterBase(CommitOnExit):
    def __init__(self, path, names: Sequence[str], force: bool) -> None:
        from .logs import _LogWriterBase

        pyarrow_module()
        self._base = _LogWriterBase(path, names, force, None)
        self.names, self.path = self._base.names, self._base.path
        self._writer = None
        self._schema = None

    @property
    def rows(self) -> int:
        return self._base.rows

    def _open(self, schema):  # pragma: no cover - abstract
        raise NotImplementedError

    def write(self, columns: Mapping) -> None:
        import pyarrow as pa

        cols, n = self._base.columns(columns)
        table = pa.Table.from_arrays([_to_arrow(c) for c in cols], names=self.names)
        if self._writer is None:
            self._schema = table.schema
            self._writer = self._open(table.schema)
        elif table.schema != self._schema:
            table = table.cast(self._schema)
        self._writer.write_table(table)
        self._base.rows += n

    def commit(self) -> pathlib.Path:
        import pyarrow as pa

        try:
            if self._writer is None:
                self._writer = self._open(pa.schema([(n, pa.float64()) for n in self.names]))
            self._writer.close()
        except BaseException:
            self.abort()
            raise
        return self._base.atomic.commit()

    def abort(self) -> None:
        try:
            if self._writer is not None:
                getattr(self._writer, "discard", self._writer.close)()
        except Exception:
            pass
        finally:
            self._base.atomic.abort()



class ParquetLogWriter(_ArrowWriterBase):
    """Streaming atomic Parquet writer.  Blocks are gathered into row groups of about
    :attr:`ROW_GROUP_ROWS` rows (65536-row groups cost ~3x in writing time); memory
    stays bounded at one row group (~12 MB for the six log columns)."""

    ROW_GROUP_ROWS = 1 << 18

    def _open(self, schema):
        import pyarrow.parquet as pq
        return _GatheringWriter(pq.ParquetWriter(str(self._base.atomic.tmp_path), schema),
                                self.ROW_GROUP_ROWS)


class _GatheringWriter:
    """Keeps blocks until ``rows`` are there, then writes them as one table."""

    def __init__(self, writer, rows: int) -> None:
        self._writer, self._rows = writer, rows
        self._pending: list = []
        self._n = 0

    def write_table(self, table) -> None:
        self._pending.append(table)
        self._n += table.num_rows
        if self._n >= self._rows:
            self._flush()

    def _flush(self) -> None:
        import pyarrow as pa

        if self._pending:
            self._writer.write_table(pa.concat_tables(self._pending),
                                     row_group_size=max(self._n, 1))
        self._pending, self._n = [], 0

    def close(self) -> None:
        try:
            self._flush()
        finally:
            self._writer.close()

    def discard(self) -> None:
        self._pending = []
        self._writer.close()


class ArrowLogWriter(_ArrowWriterBase):
    """Streaming atomic Arrow IPC (file format) writer."""

    def _open(self, schema):
        import pyarrow as pa
        return pa.ipc.new_file(str(self._base.atomic.tmp_path), schema)
