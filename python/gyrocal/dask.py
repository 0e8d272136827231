"""Fleet-scale compensation and calibration on Dask (``pip install 'gyrocal[dask]'``).

* :func:`apply_dataframe` / :func:`apply_array`: a calibration applied to a Dask DataFrame
  (``map_partitions``) or an (n, 3) Dask Array (``map_blocks``).  The compensator pickles, so
  process-based workers get it whole; every row is corrected by the same C kernel as in one
  process, so the result is bitwise that of ``Compensator.apply`` on the whole array.
* :func:`calibrate_sessions`: many sessions calibrated in parallel, one task per manifest
  (each session's estimators live in its worker; a ``DitherEstimator`` also pickles with its
  mid-record state, so a task may hand one on and it resumes bitwise).
* :func:`apply_dataset`: a Parquet dataset (a folder of files) corrected file by file, each
  task the streaming ``gyrocal apply`` of one file; the output folder is built aside and
  renamed into place, so it appears whole or not at all.  ``gyrocal apply --dask [SCHEDULER]``.

A missing optional dependency is an ``ImportError`` naming the extra (exit 1 on the command
line).
"""
from __future__ import annotations

import os
import pathlib
import shutil
import tempfile
from typing import Any, Iterable, Sequence

import numpy as np

__all__ = ["apply_dataframe", "apply_array", "calibrate_sessions", "apply_dataset",
           "apply_dataset_cli", "EXTRA_HINT"]

EXTRA_HINT = "pip install 'gyrocal[dask]'"
_GYRO = ("gx", "gy", "gz")


def _require(*modules: str):
    """Import ``modules`` or raise one ImportError naming the extra."""
    import importlib

    out = []
    for name in modules:
        try:
            out.append(importlib.import_module(name))
        except ImportError:
            raise ImportError(f"gyrocal.dask needs {name.split('.')[0]}: {EXTRA_HINT}") from None
    return out[0] if len(out) == 1 else tuple(out)


def _compensator(calibration):
    from . import Calibration, Compensator

    if isinstance(calibration, Compensator):
        return calibration
    if isinstance(calibration, (str, os.PathLike)):
        calibration = Calibration.load(calibration)
    return calibration.compensator()


def _correct(x: np.ndarray, comp, kind: str, dt: float | None, f_in: float, f_out: float):
    x = np.array(x, dtype=np.float64, order="C", copy=True)
    if f_in != 1.0:
        x *= f_in
    if kind == "rate":
        y = comp.apply(x, out=x)
    else:
        if dt is None:
            raise ValueError("kind='increment' needs dt (s) on Dask: partitions do not see "
                             "each other's time steps")
        y = comp.apply_increment(x, float(dt), out=x)
    if f_out != 1.0:
        y /= f_out
    return y


def _partition(pdf, comp, cols: Sequence[str], kind, dt, f_in, f_out):
    out = pdf.copy()
    y = _correct(pdf[list(cols)].to_numpy(dtype=np.float64), comp, kind, dt, f_in, f_out)
    for j, c in enumerate(cols):
        out[c] = y[:, j]
    return out


def _factors(kind: str, in_units: str | None, out_units: str | None) -> tuple:
    from .cli.apply import _units
    from .files import unit_factor

    u_in, u_out = _units(kind, in_units, out_units)
    return unit_factor(u_in), unit_factor(u_out)


def apply_dataframe(df, calibration, *, columns: Sequence[str] = _GYRO, kind: str = "rate",
                    dt: float | None = None, in_units: str | None = None,
                    out_units: str | None = None):
    """Correct the gyro columns of a Dask DataFrame, partition by partition.

    Parameters
    ----------
    df : dask.dataframe.DataFrame
        Holds the three gyro columns ``columns`` (rates, or increments with ``dt``).
    calibration : Calibration, Compensator or path
        What to apply: ``C (omega - b)`` (rates) or ``C (dtheta - b dt)`` (increments).
    columns : sequence of 3 str
        The gyro columns, x, y, z.
    kind : {"rate", "increment"}
    dt : float, optional
        Increment sample interval (s); required for increments.
    in_units, out_units : str, optional
        As ``gyrocal apply --in-units/--units`` (default SI, output as input).

    Returns
    -------
    dask.dataframe.DataFrame
        The same frame (lazy) with the gyro columns corrected, other columns untouched.
    """
    _require("dask.dataframe")
    if len(columns) != 3:
        raise ValueError("columns must name the x, y, z gyro columns")
    comp = _compensator(calibration)
    f_in, f_out = _factors(kind, in_units, out_units)
    meta = df._meta.copy()
    for c in columns:
        meta[c] = meta[c].astype(np.float64)
    return df.map_partitions(_partition, comp, list(columns), kind, dt, f_in, f_out, meta=meta)


def apply_array(arr, calibration, *, kind: str = "rate", dt: float | None = None,
                in_units: str | None = None, out_units: str | None = None):
    """Correct an (n, 3) Dask Array of gyro samples block by block (``map_blocks``); the
    array must not be chunked along its second axis (it is rechunked if it is)."""
    _require("dask.array")
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"expected an (n, 3) array, got shape {arr.shape}")
    if len(arr.chunks[1]) != 1:
        arr = arr.rechunk({1: 3})
    comp = _compensator(calibration)
    f_in, f_out = _factors(kind, in_units, out_units)
    return arr.map_blocks(_correct, comp, kind, dt, f_in, f_out, dtype=np.float64)


def _client(scheduler):
    """A distributed Client: an address, an existing Client, or None/'local' for a local
    cluster (started here; the caller closes it)."""
    distributed = _require("distributed")
    if isinstance(scheduler, distributed.Client):
        return scheduler, None
    if scheduler in (None, "local"):
        cluster = distributed.LocalCluster(n_workers=min(4, os.cpu_count() or 1),
                                           threads_per_worker=1, processes=True,
                                           host="127.0.0.1", dashboard_address=None)
        return distributed.Client(cluster), cluster
    return distributed.Client(scheduler), None


def calibrate_sessions(manifests: Iterable[str | os.PathLike], method: str = "ls", *,
                       scheduler=None, **options) -> list:
    """Calibrate many sessions in parallel, one Dask task per manifest.

    ``scheduler``: a ``distributed.Client``, a scheduler address, or None (a local cluster
    started for the call).  ``options`` go to :func:`gyrocal.calibrate`.  Returns the
    :class:`~gyrocal.Calibration` objects in the order of ``manifests``; the first failure is
    raised (its message names the manifest's file and line).
    """
    from . import calibrate

    client, cluster = _client(scheduler)
    try:
        paths = [os.fspath(pathlib.Path(m).resolve()) for m in manifests]
        futures = client.map(lambda p, o=options: calibrate(p, method=method, **o), paths,
                             pure=False)
        return client.gather(futures)
    finally:
        if cluster is not None:
            client.close()
            cluster.close()


def _apply_one(src: str, dst: str, cal, kw: dict) -> int:
    from .cli.apply import apply_file
    rows, _ = apply_file(src, dst, cal, **kw)
    return rows


def _dataset_files(src: pathlib.Path) -> list:
    files = sorted(p for p in src.rglob("*") if p.is_file() and p.suffix.lower() in
                   (".parquet", ".pq") and not any(part.startswith((".", "_"))
                                                   for part in p.relative_to(src).parts))
    if not files:
        from .files import FileFormatError
        raise FileFormatError(src, None, "no Parquet files (*.parquet) in the dataset folder")
    return files


def apply_dataset(src: str | os.PathLike, dst: str | os.PathLike, calibration, *,
                  scheduler=None, force: bool = False, kind: str = "rate",
                  in_units: str | None = None, out_units: str | None = None,
                  dt: float | None = None, chunk_rows: int = 65536, columns=None) -> tuple:
    """Correct every Parquet file of the dataset folder ``src`` into the folder ``dst`` (same
    relative paths), one Dask task per file.

    ``dst`` is built in a hidden sibling folder and renamed into place at the end: it appears
    whole or not at all; an existing ``dst`` is replaced only with ``force``; ``src`` is never
    written.  Returns ``(files, rows)``.
    """
    from . import Calibration

    src, dst = pathlib.Path(src), pathlib.Path(dst)
    if not src.is_dir():
        raise FileNotFoundError(f"dataset folder {src} does not exist")
    if dst.exists() and not force:
        raise FileExistsError(f"{dst} exists (use --force, or force=True, to overwrite)")
    if dst.resolve() == src.resolve() or src.resolve() in dst.resolve().parents \
            or dst.resolve() in src.resolve().parents:
        raise FileExistsError(f"{dst} overlaps the input dataset {src}; inputs are never modified")
    if not dst.parent.is_dir():
        raise FileNotFoundError(f"directory {dst.parent} of the output {dst.name} does not exist")
    files = _dataset_files(src)
    cal = calibration if not isinstance(calibration, (str, os.PathLike)) else Calibration.load(calibration)
    work = pathlib.Path(tempfile.mkdtemp(dir=dst.parent, prefix=f".{dst.name}."))
    kw = dict(kind=kind, in_units=in_units, out_units=out_units, dt=dt, chunk_rows=chunk_rows,
              columns=columns, force=False)
    client, cluster = _client(scheduler)
    try:
        outs = []
        for f in files:
            o = work / f.relative_to(src)
            o.parent.mkdir(parents=True, exist_ok=True)
            outs.append(str(o))
        cal_future = client.scatter(cal, broadcast=True)
        futures = [client.submit(_apply_one, str(f), o, cal_future, kw, pure=False)
                   for f, o in zip(files, outs)]
        rows = sum(client.gather(futures))
        _swap_into_place(work, dst)
    except BaseException:
        shutil.rmtree(work, ignore_errors=True)
        raise
    finally:
        if cluster is not None:
            client.close()
            cluster.close()
    return len(files), rows


def _swap_into_place(work: pathlib.Path, dst: pathlib.Path) -> None:
    """Rename the finished folder onto ``dst``; an old ``dst`` is moved aside first and
    removed only once the new one is in place."""
    old = None
    if dst.exists():
        old = pathlib.Path(tempfile.mkdtemp(dir=dst.parent, prefix=f".{dst.name}.old."))
        os.rmdir(old)
        os.replace(dst, old)
    try:
        os.replace(work, dst)
    except BaseException:
        if old is not None:
            os.replace(old, dst)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def apply_dataset_cli(args: Any) -> int:
    """``gyrocal apply --dask [SCHEDULER] --cal CAL IN_DIR -o OUT_DIR``."""
    import sys

    from .cli.apply import _column_map, _units

    _require("dask", "distributed", "pyarrow")
    u_in, u_out = _units(args.kind, args.in_units, args.units)
    scheduler = None if args.dask == "local" else args.dask
    files, rows = apply_dataset(args.input, args.output, args.cal, scheduler=scheduler,
                                force=args.force, kind=args.kind, in_units=u_in,
                                out_units=u_out, dt=args.dt, chunk_rows=args.chunk_rows,
                                columns=_column_map(args))
    print(f"wrote {args.output}: {files} files, {rows} samples, {args.kind} in {u_in} -> "
          f"{u_out}, C from {args.cal} (Dask: {args.dask})")
    sys.stdout.flush()
    return 0
