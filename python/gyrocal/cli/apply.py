"""``gyrocal apply``: calibration + log -> corrected log, streaming in blocks.

Rates: ``C (omega - b)``; increments: ``C (dtheta - b dt)``.  Only ``gx``, ``gy``, ``gz`` change;
every other column is copied (CSV: verbatim text).  The output is written atomically, so an
error at any line leaves no output behind.
"""
from __future__ import annotations

import pathlib
import sys

import numpy as np

from ._usage import UsageError

__all__ = ["run"]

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


def run(args) -> int:
    from ..calibration import Calibration
    from ..files import (GYRO_COLUMNS, STANDARD_COLUMNS, FileFormatError, check_not_an_input,
                         check_writable, describe_path, iter_table, log_format, open_log_writer,
                         unit_factor)

    src = pathlib.Path(args.input)
    dst = pathlib.Path(args.output)
    try:
        in_fmt, out_fmt = log_format(src), log_format(dst)
    except ValueError as err:
        raise UsageError(str(err)) from None
    u_in, u_out = _units(args.kind, args.in_units, args.units)
    if not src.is_file():
        raise FileNotFoundError(f"input log {src} {describe_path(src)}, not a regular file"
                                if src.exists() else f"input log {src} does not exist")
    check_not_an_input(dst, [src], "the input log")
    check_not_an_input(dst, [args.cal], "the calibration file")
    check_writable(dst, args.force)

    cal = Calibration.load(args.cal)
    comp = cal.compensator()
    has_bias = cal.bias_rad_s is not None and np.any(np.asarray(cal.bias_rad_s) != 0.0)
    f_in, f_out = unit_factor(u_in), unit_factor(u_out)

    need_t = args.kind == "increment" and has_bias and args.dt is None
    required = GYRO_COLUMNS + (("t",) if need_t else ())
    steps = _Steps(src, 1.0) if need_t else None   # t is in seconds (the only time unit)
    # Blocks of at least two rows when dt comes from t: the first block then holds the first
    # interval, so no row waits for (or guesses) it, and the output is bitwise the same for
    # every --chunk-rows (the compensator's result does not depend on the block).
    chunk_rows = max(args.chunk_rows, 2) if steps is not None else args.chunk_rows

    writer = None
    rows = 0
    try:
        for ch in iter_table(src, chunk_rows, required, in_fmt):
            x = np.empty((ch.n, 3))
            for j, name in enumerate(GYRO_COLUMNS):
                x[:, j] = ch.numeric(name)
            x *= f_in
            if args.kind == "rate":
                y = comp.apply(x)
            else:
                dt = args.dt if args.dt is not None else (steps.feed(ch) if steps else 1.0)
                if dt is None:   # a one-row log: no interval to read the bias's share from
                    raise FileFormatError(src, ch.first_line, "one sample only: the sample "
                                          "interval cannot be read from the t column to remove "
                                          "the bias from an increment; pass --dt")
                y = comp.apply_increment(x, float(dt))
            y = y / f_out
            cols = {}
            for name in ch.names:
                if name in GYRO_COLUMNS:
                    continue
                raw = ch.raw(name)
                if out_fmt != "csv" and in_fmt == "csv":
                    if name in STANDARD_COLUMNS:
                        raw = ch.numeric(name)
                    else:
                        try:
                            raw = np.array(raw, dtype=np.float64)
                        except ValueError:
                            raw = np.array(raw)
                cols[name] = raw
            for j, name in enumerate(GYRO_COLUMNS):
                cols[name] = np.ascontiguousarray(y[:, j])
            if writer is None:
                writer = open_log_writer(dst, ch.names, args.force, out_fmt)
            writer.write(cols)
            rows += ch.n
        if writer is not None:
            writer.commit()
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    print(f"wrote {dst}: {rows} samples, {args.kind} in {u_in} -> {u_out}, "
          f"C from {args.cal}{'' if has_bias else ' (no bias)'}")
    sys.stdout.flush()
    return 0
