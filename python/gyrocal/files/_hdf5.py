"""HDF5 logs (h5py): 1-D datasets at the root, or datasets at any path through the column map.

The common IMU layout -- ``/imu/gyro`` (n, 3), ``/imu/t`` -- is read with
``ColumnMap({"gyro": "/imu/gyro", "t": "/imu/t", ...})`` (``--gyro-dataset``,
``--time-dataset``, ``--dither-dataset`` on the command line).  Rows are read in blocks by
hyperslab, so memory does not grow with the file.  The writer writes one resizable dataset per
column, at the column's name (a name with ``/`` creates its groups; a 2-D column stays 2-D).
"""
from __future__ import annotations

import pathlib
from typing import Iterable, Iterator, Mapping, Sequence

import numpy as np

from ._arrays import check_arrays
from ._table import CommitOnExit, ColumnMap, TableChunk
from .errors import FileFormatError

__all__ = ["iter_hdf5", "Hdf5LogWriter", "h5py_module"]


def h5py_module():
    try:
        import h5py
    except ImportError:
        raise ImportError("HDF5 logs need h5py: pip install 'gyrocal[hdf5]'") from None
    return h5py


def iter_hdf5(path, chunk_rows: int, required: Iterable[str], cmap: ColumnMap) -> Iterator[TableChunk]:
    h5py = h5py_module()
    if not pathlib.Path(path).is_file():
        raise FileNotFoundError(f"{path} does not exist")
    try:
        fh = h5py.File(path, "r")
    except OSError as err:
        raise FileFormatError(path, None, f"not a readable HDF5 file: {err}") from None
    with fh:
        dsets = {k: v for k, v in fh.items() if isinstance(v, h5py.Dataset)}
        for key, src in cmap.as_dict().items():
            if src in dsets:
                continue
            obj = fh.get(src)
            if obj is None:
                raise FileFormatError(path, None, f"no dataset {src!r} (mapped to {key!r}) in "
                                                  f"the file")
            if not isinstance(obj, h5py.Dataset):
                raise FileFormatError(path, None, f"{src!r} (mapped to {key!r}) is a group, "
                                                  f"not a dataset")
            dsets[src] = obj
        shapes = {k: (v.shape, v.dtype) for k, v in dsets.items()}
        n = check_arrays(path, shapes, required, cmap)
        names = list(dsets)
        for start in range(0, n, chunk_rows):
            try:
                cols = {k: v[start:start + chunk_rows] for k, v in dsets.items()}
            except OSError as err:
                raise FileFormatError(path, None, f"HDF5 read error at rows {start}..: {err}") from None
            yield TableChunk(path, names, start, None, cols, min(chunk_rows, n - start), cmap)


class Hdf5LogWriter(CommitOnExit):
    """Streaming atomic HDF5 writer: one resizable dataset per column."""

    def __init__(self, path, names: Sequence[str], force: bool = False) -> None:
        from .logs import _LogWriterBase

        h5py = h5py_module()
        self._base = _LogWriterBase(path, names, force, None)
        self.names, self.path = self._base.names, self._base.path
        self._h5py = h5py
        self._fh = h5py.File(self._base.atomic.tmp_path, "w", track_order=True)
        self._dsets: dict = {}

    @property
    def rows(self) -> int:
        return self._base.rows

    def write(self, columns: Mapping) -> None:
        cols, n = self._base.columns(columns)
        rows = self._base.rows
        for name, c in zip(self.names, cols):
            a = np.asarray(c.to_numpy(zero_copy_only=False) if hasattr(c, "to_numpy") else c)
            if a.dtype.kind == "U" or a.dtype == object:
                a = a.astype(object)
            ds = self._dsets.get(name)
            if ds is None:
                dtype = self._h5py.string_dtype() if a.dtype == object else a.dtype
                ds = self._fh.create_dataset(name, shape=(0,) + a.shape[1:],
                                             maxshape=(None,) + a.shape[1:], dtype=dtype,
                                             chunks=(min(65536, max(1024, n)),) + a.shape[1:])
                self._dsets[name] = ds
            ds.resize((rows + n,) + a.shape[1:])
            ds[rows:rows + n] = a
        self._base.rows += n

    def commit(self) -> pathlib.Path:
        try:
            for name in self.names:
                if name not in self._dsets:
                    self._fh.create_dataset(name, shape=(0,), dtype="f8")
            self._fh.close()
        except BaseException:
            self.abort()
            raise
        return self._base.atomic.commit()

    def abort(self) -> None:
        try:
            if self._fh.id.valid:
                self._fh.close()
        finally:
            self._base.atomic.abort()

