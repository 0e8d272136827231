"""NPZ logs in constant memory: members read lazily in row blocks, written through spools.

``numpy.load`` reads a whole member at once (874 MB for 8e6 rows).  Here each member is opened
with :mod:`zipfile` (stored or deflate-compressed alike: a zip member is a sequential stream,
so compressed archives are read in blocks too), its ``.npy`` header parsed with
:mod:`numpy.lib.format`, and ``chunk_rows`` rows of every column read at a time -- no mmap, so
nothing beyond one block is resident.  zipfile checks each member's CRC-32 when its end is read;
a damaged, truncated or foreign file is a FileFormatError.

The writer keeps one spool file per column beside the target (disk, not memory) and builds
the archive (uncompressed, zip64) at commit.
"""
from __future__ import annotations

import pathlib
import tempfile
import zipfile
from typing import Iterable, Iterator, Mapping, Sequence

import numpy as np
from numpy.lib import format as npformat

from ._arrays import check_arrays
from ._table import CommitOnExit, ColumnMap, TableChunk
from .errors import MESSAGE_VALUE_CHARS, FileFormatError

__all__ = ["iter_npz", "NpzLogWriter"]


#: Largest item of a column (bytes): a block is ``chunk_rows`` items, so a header claiming
#: megabyte strings would make one block gigabytes.
_MAX_ITEM_BYTES = 1024


def _header(path, name, fh) -> tuple:
    version = npformat.read_magic(fh)
    if version == (1, 0):
        shape, fortran, dtype = npformat.read_array_header_1_0(fh)
    elif version == (2, 0):
        shape, fortran, dtype = npformat.read_array_header_2_0(fh)
    else:
        shape, fortran, dtype = npformat._read_array_header(fh, version)  # 3.0: utf-8 names
    if dtype.hasobject:
        raise FileFormatError(path, None, f"member {name!r} holds Python objects (needs pickle, "
                                          f"which is never loaded)")
    if dtype.itemsize > _MAX_ITEM_BYTES:
        raise FileFormatError(path, None, f"member {name!r} has {dtype.itemsize}-byte items "
                                          f"(dtype {str(dtype)[:MESSAGE_VALUE_CHARS]}); a log column has at most "
                                          f"{_MAX_ITEM_BYTES}")
    if fortran and len(shape) > 1:
        raise FileFormatError(path, None, f"member {name!r} is in Fortran order; save it "
                                          f"C-contiguous")
    return tuple(shape), dtype


def iter_npz(path, chunk_rows: int, required: Iterable[str], cmap: ColumnMap) -> Iterator[TableChunk]:
    with open(path, "rb") as probe:
        magic = probe.read(6)
    if magic == b"\x93NUMPY":
        raise FileFormatError(path, None, "a single .npy array, not an NPZ archive (save the "
                                          "columns with numpy.savez)")
    try:
        zf = zipfile.ZipFile(path)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, EOFError) as err:
        raise FileFormatError(path, None, f"not a readable NPZ archive: {err}") from None
    with zf:
        members = {}
        for info in zf.infolist():
            if info.filename.endswith(".npy"):
                members[info.filename[:-4]] = info
        handles, shapes = {}, {}
        try:
            try:
                for name, info in members.items():
                    fh = zf.open(info)
                    handles[name] = fh
                    shapes[name] = _header(path, name, fh)
            except FileFormatError:
                raise
            except (zipfile.BadZipFile, ValueError, OSError, EOFError, NotImplementedError) as err:
                raise FileFormatError(path, None, f"not a readable NPZ archive: {err}") from None
            n = check_arrays(path, shapes, required, cmap)
            names = list(members)
            for start in range(0, n, chunk_rows):
                k = min(chunk_rows, n - start)
                cols = {}
                for name in names:
                    shape, dtype = shapes[name]
                    row = int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize
                    try:
                        data = handles[name].read(k * row)
                        if start + k == n and handles[name].read(1):   # end: CRC checked here
                            raise FileFormatError(path, None, f"member {name!r} is longer than "
                                                              f"its header says")
                    except (zipfile.BadZipFile, OSError, EOFError) as err:
                        raise FileFormatError(path, None, f"damaged NPZ archive, member "
                                                          f"{name!r}: {err}") from None
                    if len(data) != k * row:
                        raise FileFormatError(path, None, f"damaged NPZ archive: member {name!r} "
                                                          f"ends at row {start + len(data) // max(row, 1)} "
                                                          f"of {n}")
                    cols[name] = np.frombuffer(data, dtype=dtype).reshape((k,) + shape[1:])
                yield TableChunk(path, names, start, None, cols, k, cmap)
        finally:
            for fh in handles.values():
                fh.close()


class NpzLogWriter(CommitOnExit):
    """Atomic NPZ writer in constant memory: each block is appended to a per-column spool
    file beside the target; ``commit`` writes the archive (stored, zip64) and renames it."""

    def __init__(self, path, names: Sequence[str], force: bool = False) -> None:
        from .logs import _LogWriterBase

        self._base = _LogWriterBase(path, names, force, "wb")
        self.names, self.path = self._base.names, self._base.path
        self._spools: dict = {}
        self._parts: dict = {n: [] for n in self.names}   # (rows, dtype, shape[1:]) per block

    @property
    def rows(self) -> int:
        return self._base.rows

    def _spool(self, name):
        fh = self._spools.get(name)
        if fh is None:
            fh = tempfile.TemporaryFile(dir=self.path.parent, prefix="." + self.path.name + ".")
            self._spools[name] = fh
        return fh

    def write(self, columns: Mapping) -> None:
        cols, n = self._base.columns(columns)
        for name, c in zip(self.names, cols):
            a = np.asarray(c.to_numpy(zero_copy_only=False) if hasattr(c, "to_numpy") else c)
            if a.dtype.hasobject:
                a = a.astype(str)
            a = np.ascontiguousarray(a)
            self._spool(name).write(a.tobytes())
            self._parts[name].append((len(a), a.dtype, a.shape[1:]))
        self._base.rows += n

    def _member(self, zf, name) -> None:
        parts = self._parts[name]
        if parts:
            dtype = np.result_type(*[d for _, d, _ in parts])
            inner = parts[0][2]
        else:
            dtype, inner = np.dtype(np.float64), ()
        header = {"descr": npformat.dtype_to_descr(dtype), "fortran_order": False,
                  "shape": (self._base.rows,) + tuple(inner)}
        fh = self._spools.get(name)
        with zf.open(name + ".npy", "w", force_zip64=True) as out:
            npformat.write_array_header_2_0(out, header)
            if fh is None:
                return
            fh.seek(0)
            for rows, d, shape in parts:
                block = fh.read(rows * int(np.prod(shape, dtype=np.int64)) * d.itemsize)
                a = np.frombuffer(block, dtype=d)
                out.write(a.astype(dtype, copy=False).tobytes() if d != dtype else block)

    def commit(self) -> pathlib.Path:
        try:
            with zipfile.ZipFile(self._base.atomic.file, "w", zipfile.ZIP_STORED,
                                 allowZip64=True) as zf:
                for name in self.names:
                    self._member(zf, name)
        except BaseException:
            self.abort()
            raise
        self._close_spools()
        return self._base.atomic.commit()

    def _close_spools(self) -> None:
        for fh in self._spools.values():
            fh.close()
        self._spools.clear()

    def abort(self) -> None:
        self._close_spools()
        self._base.atomic.abort()

