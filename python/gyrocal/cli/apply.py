"""``gyrocal apply``: calibration + log -> corrected log, streaming in blocks.

Rates: ``C (omega - b)``; increments: ``C (dtheta - b dt)``.  Only ``gx``, ``gy``, ``gz`` change;
every other column is copied (CSV: verbatim text).  The output is written atomically, so an
error at any line leaves no output behind.
"""
from __future__ import annotations

import os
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
    """Checks that the t column is uniform and yields the sample interval (increments)."""

    def __init__(self, path, time_factor: float) -> None:
        self.path = path
        self.factor = time_factor
        self.dt = None
        self.last = None
        self.last_line = None

    def feed(self, chunk) -> float:
        from ..files import FileFormatError

        t = chunk.numeric("t") * self.factor
        lines0 = chunk.first_line
        if self.last is not None:
            t_all = np.concatenate([[self.last], t])
            offset = -1
        else:
            t_all = t
            offset = 0
        d = np.diff(t_all)
        if self.dt is None:
            if d.size == 0:
                return float("nan")
            self.dt = float(d[0])
            if not self.dt > 0:
                line = None if lines0 is None else lines0 + 1
                raise FileFormatError(self.path, line, f"time does not increase (dt = {self.dt!r} s)")
        bad = np.flatnonzero(~(np.abs(d - self.dt) <= 1e-6 * self.dt))
        if bad.size:
            i = int(bad[0]) + 1 + offset    # row index in this chunk of the later sample
            line = None if lines0 is None else lines0 + i
            row = chunk.start + i
            raise FileFormatError(self.path, line, f"non-uniform time step at row {row} "
                                  f"({d[bad[0]]!r} s, expected {self.dt!r} s); pass --dt")
        self.last = float(t[-1]) if t.size else self.last
        return self.dt


def run(args) -> int:
    from ..calibration import Calibration
    from ..files import (GYRO_COLUMNS, STANDARD_COLUMNS, check_writable, iter_table, log_format,
                         open_log_writer, unit_factor)

    src = pathlib.Path(args.input)
    dst = pathlib.Path(args.output)
    try:
        in_fmt, out_fmt = log_format(src), log_format(dst)
    except ValueError as err:
        raise UsageError(str(err)) from None
    u_in, u_out = _units(args.kind, args.in_units, args.units)
    if not src.is_file():
        raise FileNotFoundError(f"input log {src} does not exist")
    if dst.exists() and os.path.samefile(src, dst):
        raise FileExistsError(f"{dst} is the input; inputs are never modified (choose another -o)")
    check_writable(dst, args.force)

    cal = Calibration.load(args.cal)
    comp = cal.compensator()
    has_bias = cal.bias_rad_s is not None and np.any(np.asarray(cal.bias_rad_s) != 0.0)
    f_in, f_out = unit_factor(u_in), unit_factor(u_out)

    need_t = args.kind == "increment" and has_bias and args.dt is None
    required = GYRO_COLUMNS + (("t",) if need_t else ())
    steps = _Steps(src, 1.0) if need_t else None   # t is in seconds (the only time unit)

    writer = None
    rows = 0
    try:
        for ch in iter_table(src, args.chunk_rows, required, in_fmt):
            x = np.empty((ch.n, 3))
            for j, name in enumerate(GYRO_COLUMNS):
                x[:, j] = ch.numeric(name)
            x *= f_in
            if args.kind == "rate":
                y = comp.apply(x)
            else:
                dt = args.dt if args.dt is not None else (steps.feed(ch) if steps else 1.0)
                if not np.isfinite(dt):   # a one-row log: no interval to read, no bias to remove
                    dt = 1.0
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
