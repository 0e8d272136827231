"""``gyrocal apply``: calibration + log -> corrected log, streaming in blocks.

Rates: ``C (omega - b)``; increments: ``C (dtheta - b dt)``.  Only ``gx``, ``gy``, ``gz`` change;
every other column is copied (CSV to CSV: verbatim text).  Any log format in and out
(``--format`` for ``-``, standard input/output), other loggers' column names through
``--columns`` and the HDF5 dataset options.  The output is written atomically, so an error at
any line leaves no output behind (standard output gets the bytes only at the end).
"""
from __future__ import annotations

import os
import pathlib
import sys

import numpy as np

from ._usage import UsageError

__all__ = ["run", "apply_file"]

_RATE_UNITS = ("rad/s", "deg/s", "deg/h")
_ANGLE_UNITS = ("rad", "deg", "arcsec")


def _units(kind: str, in_units: str | None, out_units: str | None):
    allowed = _RATE_UNITS if kind == "rate" else _ANGLE_UNITS
    default = allowed[0]
    u_in = in_units or default
    u_out = out_units or u_in
    for opt, u in (("--in-units", u_in), ("--units", u_out)):
        if u not in allowed:
            raise UsageError(f"{opt} {u!r} is not a {kind} unit (use {', '.join(allowed)})")
    return u_in, u_out


class _Steps:
    """Checks that the t column is uniform and yields the sample interval (increments).

    The interval is the step between the first two rows of the log, wherever the chunk
    borders fall (a chunk of one row carries its time into the next), and every later step,
    the ones across chunk borders included, is checked against it.  So the result never
    depends on ``--chunk-rows``.
    """

    def __init__(self, path, time_factor: float) -> None:
        self.path = path
        self.factor = time_factor
        self.dt: float | None = None
        self.last: float | None = None      # time of the last row seen, s

    def feed(self, chunk) -> float | None:
        """Check ``chunk``'s times; return dt (s), or None while fewer than two rows were seen."""
        from ..files import FileFormatError

        t = chunk.numeric("t") * self.factor
        if t.size == 0:
            return self.dt
        lines0 = chunk.first_line
        t_all = t if self.last is None else np.concatenate([[self.last], t])
        offset = 0 if self.last is None else -1
        self.last = float(t[-1])
        d = np.diff(t_all)
        if d.size == 0:
            return self.dt
        if self.dt is None:
            self.dt = float(d[0])
            if not self.dt > 0:   # NaN included
                i = 1 + offset
                line = None if lines0 is None else lines0 + i
                raise FileFormatError(self.path, line, f"time does not increase "
                                      f"(dt = {self.dt:.9g} s at row {chunk.start + i})")
        bad = np.flatnonzero(~(np.abs(d - self.dt) <= 1e-6 * self.dt))
        if bad.size:
            i = int(bad[0]) + 1 + offset    # row index in this chunk of the later sample
            line = None if lines0 is None else lines0 + i
            raise FileFormatError(self.path, line, f"non-uniform time step at row {chunk.start + i} "
                                  f"({float(d[bad[0]]):.9g} s, expected {self.dt:.9g} s); pass --dt")
        return self.dt


def _column_map(args):
    """--columns plus the HDF5 dataset options, as one ColumnMap (UsageError if bad)."""
    from ..files import ColumnMap, parse_columns_option

    try:
        mapping = parse_columns_option(args.columns) if getattr(args, "columns", None) else {}
        for key, opt in (("gyro", "gyro_dataset"), ("t", "time_dataset"),
                         ("dither", "dither_dataset")):
            value = getattr(args, opt, None)
            if value:
                if key in mapping:
                    raise ValueError(f"--{opt.replace('_', '-')} and --columns both map {key!r}")
                mapping[key] = value
        return ColumnMap(mapping)
    except ValueError as err:
        raise UsageError(str(err)) from None


def _formats(args, src, dst):
    from ..files import LOG_FORMATS, log_format

    both = getattr(args, "format", None)
    fin = getattr(args, "in_format", None) or both
    fout = getattr(args, "out_format", None) or (both if str(dst) == "-" else None)
    for opt, f in (("--format/--in-format", fin), ("--out-format", fout)):
        if f is not None and f not in LOG_FORMATS:
            raise UsageError(f"{opt} {f!r} is not a log format (use {', '.join(LOG_FORMATS)})")
    try:
        return fin or log_format(src), fout or log_format(dst)
    except ValueError as err:
        raise UsageError(str(err)) from None


def _output_columns(ch, cmap, y, in_fmt, out_fmt):
    """The output block: the input's columns in order, the gyro ones replaced by ``y``.  A
    mapped (n, 3) gyro array stays one column in NPZ/HDF5 and becomes gx, gy, gz elsewhere."""
    from ..files import GYRO_COLUMNS, STANDARD_COLUMNS

    sources = {cmap.source(g)[0]: j for j, g in enumerate(GYRO_COLUMNS)}
    std_of = {cmap.source(s)[0]: s for s in STANDARD_COLUMNS if ch.has(s)}
    gyro2d = cmap.as_dict().get("gyro")
    cols = {}
    for name in ch.names:
        if gyro2d is not None and name == gyro2d:
            if out_fmt in ("npz", "hdf5"):
                cols[name] = y
            else:
                for j, g in enumerate(GYRO_COLUMNS):
                    cols[g] = np.ascontiguousarray(y[:, j])
            continue
        if name in sources:
            cols[name] = np.ascontiguousarray(y[:, sources[name]])
        elif out_fmt == "csv" and in_fmt == "csv":
            cols[name] = ch.raw(name)                  # text, copied verbatim
        elif name in std_of:
            cols[name] = ch.numeric(std_of[name])
        else:
            cols[name] = ch.text_or_numbers(name)
    return cols


def _progress(src, in_fmt):
    """A progress bar on stderr when it is a terminal (rows against an estimate)."""
    from .progress import ProgressBar

    try:
        tty = sys.stderr.isatty()
    except (AttributeError, ValueError):
        tty = False
    if not tty or str(src) == "-":
        return None
    size = os.path.getsize(src)
    if in_fmt == "csv":
        with open(src, "rb") as fh:
            head = fh.read(1 << 16)
        lines = max(1, head.count(b"\n") - 1)
        total = max(1, int(size / (len(head) / (lines + 1))) - 1)
    else:
        total = 0
    return ProgressBar(total, label="apply", stream=sys.stderr) if total else None


def run(args) -> int:
    from ..calibration import Calibration
    from ..files import check_not_an_input, check_writable, describe_path

    if getattr(args, "dask", None):
        from ..dask import apply_dataset_cli
        return apply_dataset_cli(args)
    src = args.input if str(args.input) == "-" else pathlib.Path(args.input)
    dst = args.output if str(args.output) == "-" else pathlib.Path(args.output)
    in_fmt, out_fmt = _formats(args, src, dst)
    u_in, u_out = _units(args.kind, args.in_units, args.units)
    cmap = _column_map(args)
    if src != "-":
        if not src.is_file():
            raise FileNotFoundError(f"input log {src} {describe_path(src)}, not a regular file"
                                    if src.exists() else f"input log {src} does not exist")
    if dst != "-":
        # inputs are never modified, not even with --force: the log and the calibration file
        # are compared by path and by (device, inode), so symbolic and hard links count too
        if src != "-":
            check_not_an_input(dst, [src], "the input log")
        check_not_an_input(dst, [args.cal], "the calibration file")
        check_writable(dst, args.force)

    cal = Calibration.load(args.cal)
    rows, has_bias = apply_file(src, dst, cal, kind=args.kind, in_units=u_in, out_units=u_out,
                                dt=args.dt, chunk_rows=args.chunk_rows, columns=cmap,
                                in_fmt=in_fmt, out_fmt=out_fmt, force=args.force,
                                progress=True)
    where = sys.stderr if dst == "-" else sys.stdout
    print(f"wrote {dst if dst != '-' else 'standard output'}: {rows} samples, {args.kind} in "
          f"{u_in} -> {u_out}, C from {args.cal}{'' if has_bias else ' (no bias)'}", file=where)
    where.flush()
    return 0


def apply_file(src, dst, cal, *, kind: str = "rate", in_units: str | None = None,
               out_units: str | None = None, dt: float | None = None, chunk_rows: int = 65536,
               columns=None, in_fmt: str | None = None, out_fmt: str | None = None,
               force: bool = False, progress: bool = False) -> tuple:
    """Correct one log file with a :class:`~gyrocal.Calibration` (streaming, atomic).

    The work of ``gyrocal apply``, also run by ``gyrocal.dask`` on each file of a dataset.
    Returns ``(rows, has_bias)``.
    """
    from ..files import (GYRO_COLUMNS, ColumnMap, FileFormatError, iter_table, log_format,
                         open_log_writer, unit_factor)

    in_fmt = in_fmt or log_format(src)
    out_fmt = out_fmt or log_format(dst)
    u_in, u_out = _units(kind, in_units, out_units)
    cmap = columns if isinstance(columns, ColumnMap) else ColumnMap(columns)
    comp = cal.compensator()
    has_bias = cal.bias_rad_s is not None and np.any(np.asarray(cal.bias_rad_s) != 0.0)
    f_in, f_out = unit_factor(u_in), unit_factor(u_out)

    need_t = kind == "increment" and has_bias and dt is None
    required = GYRO_COLUMNS + (("t",) if need_t else ())
    steps = _Steps(src, 1.0) if need_t else None   # t is in seconds (the only time unit)
    # CSV -> CSV keeps every other column as text (t included: read as a number only for
    # the step check); other outputs want numbers
    numeric = GYRO_COLUMNS if (in_fmt == "csv" and out_fmt == "csv") else None
    # Blocks of at least two rows when dt comes from t: the first block then holds the first
    # interval, so no row waits for (or guesses) it, and the output is bitwise the same for
    # every chunk_rows (the compensator's result does not depend on the block).
    chunk_rows = max(int(chunk_rows), 2) if steps is not None else int(chunk_rows)

    writer = None
    rows = 0
    bar = _progress(src, in_fmt) if progress else None
    try:
        for ch in iter_table(src, chunk_rows, required, in_fmt, columns=cmap, numeric=numeric):
            x = np.empty((ch.n, 3))
            for j, name in enumerate(GYRO_COLUMNS):
                x[:, j] = ch.numeric(name)
            if f_in != 1.0:
                x *= f_in
            if kind == "rate":
                y = comp.apply(x, out=x)
            else:
                step = dt if dt is not None else (steps.feed(ch) if steps else 1.0)
                if step is None:   # a one-row log: no interval to read the bias's share from
                    raise FileFormatError(src, ch.first_line, "one sample only: the sample "
                                          "interval cannot be read from the t column to remove "
                                          "the bias from an increment; pass --dt")
                y = comp.apply_increment(x, float(step), out=x)
            if f_out != 1.0:
                y /= f_out
            cols = _output_columns(ch, cmap, y, in_fmt, out_fmt)
            if writer is None:
                writer = open_log_writer(dst, list(cols), force, out_fmt)
            writer.write(cols)
            rows += ch.n
            if bar is not None:
                bar.update(min(rows, bar.total - 1))
        if writer is not None:
            writer.commit()
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    finally:
        if bar is not None:
            bar.close()
    return rows, bool(has_bias)
