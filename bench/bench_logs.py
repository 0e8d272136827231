#!/usr/bin/env python3
"""``gyrocal apply`` on big logs against pyarrow's own read + write of the same file.

One run, one 2e6-row log (the simulator's columns ``t, dither, dither_cmd, gx, gy, gz``,
shortest round-trip text, ~140 MB as CSV), each command a fresh process (start-up included on
both sides), interleaved A, B, A, B, ... and the minimum of each kept:

1. CSV -> CSV: ``gyrocal apply --cal CAL in.csv -o out.csv`` against
   ``pyarrow.csv.open_csv`` (streaming, float64 columns) + ``pyarrow.csv.CSVWriter`` batch by
   batch into another file.
2. Parquet -> Parquet: ``gyrocal apply --cal CAL in.parquet -o out.parquet`` against
   ``pyarrow.parquet.read_table`` + ``write_table`` (whole file in memory: the faster one).

Target (issue 12): each ratio <= 1.5.  Prints a table and, with ``--json FILE``, the numbers.

Usage: python3 bench/bench_logs.py [--rows N] [--repeat K] [--json FILE] [--dir DIR]
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numpy as np

PYARROW_CSV = """
import sys, pyarrow as pa, pyarrow.csv as pcsv
src, dst = sys.argv[1], sys.argv[2]
names = open(src).readline().strip().split(",")
reader = pcsv.open_csv(src, convert_options=pcsv.ConvertOptions(
    column_types={n: pa.float64() for n in names}))
with pcsv.CSVWriter(dst, reader.schema) as w:
    for batch in reader:
        w.write_batch(batch)
"""

PYARROW_PARQUET = """
import sys, pyarrow.parquet as pq
pq.write_table(pq.read_table(sys.argv[1]), sys.argv[2])
"""


def make_inputs(d: str, rows: int) -> tuple:
    from gyrocal.files import write_log

    rng = np.random.default_rng(12)
    t = np.arange(rows) / 100.0
    dither = np.radians(5.0) * np.sin(2 * np.pi * t / 20.0)
    log = {"t": t, "dither": dither, "dither_cmd": dither * 0.999,
           "gyro": rng.normal(scale=1e-4, size=(rows, 3)) + 7.29e-5}
    csv, parquet = os.path.join(d, "in.csv"), os.path.join(d, "in.parquet")
    write_log(csv, log, force=True, chunk_rows=1 << 17)
    write_log(parquet, log, force=True, chunk_rows=1 << 17)
    cal = os.path.join(d, "cal.json")
    from gyrocal.cli import main as cli
    assert cli(["simulate", "--scenario", "lab", "-o", os.path.join(d, "s"), "--duration", "60",
                "--force"]) == 0
    assert cli(["calibrate", os.path.join(d, "s", "session.json"), "-o", cal, "--quiet",
                "--force"]) == 0
    return csv, parquet, cal


def timed(cmd: list) -> float:
    t0 = time.perf_counter()
    p = subprocess.run(cmd, capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{p.stderr}")
    return dt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rows", type=int, default=2_000_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", metavar="FILE")
    ap.add_argument("--dir", metavar="DIR", help="work folder (default: a temporary one)")
    args = ap.parse_args()

    import pyarrow
    import gyrocal

    d = args.dir or tempfile.mkdtemp(prefix="bench_logs_")
    csv, parquet, cal = make_inputs(d, args.rows)
    py = sys.executable
    gy = [py, "-m", "gyrocal.cli", "apply", "--cal", cal, "--force"]
    cases = {
        "csv -> csv": (gy + [csv, "-o", os.path.join(d, "g.csv")],
                       [py, "-c", PYARROW_CSV, csv, os.path.join(d, "p.csv")]),
        "parquet -> parquet": (gy + [parquet, "-o", os.path.join(d, "g.parquet")],
                               [py, "-c", PYARROW_PARQUET, parquet, os.path.join(d, "p.parquet")]),
    }
    # start-up alone, to tell it from the work: the CLI's imports against pyarrow's
    start = {"gyrocal_s": min(timed([py, "-m", "gyrocal.cli", "--version"]) for _ in range(3)),
             "pyarrow_s": min(timed([py, "-c", "import pyarrow.csv, pyarrow.parquet"])
                              for _ in range(3))}
    results = {}
    for name, (ours, theirs) in cases.items():
        a, b = [], []
        for _ in range(args.repeat):
            a.append(timed(ours))
            b.append(timed(theirs))
        results[name] = {"gyrocal_s": min(a), "pyarrow_s": min(b), "ratio": min(a) / min(b),
                         "gyrocal_all_s": a, "pyarrow_all_s": b}
    size = {"csv": os.path.getsize(csv), "parquet": os.path.getsize(parquet)}
    print(f"rows {args.rows}, csv {size['csv'] / 1e6:.0f} MB, parquet {size['parquet'] / 1e6:.0f} MB; "
          f"gyrocal {gyrocal.__version__}, pyarrow {pyarrow.__version__}, python "
          f"{platform.python_version()}, {os.cpu_count()} cpus")
    print(f"start-up: gyrocal --version {start['gyrocal_s']:.2f} s, import pyarrow "
          f"{start['pyarrow_s']:.2f} s")
    print(f"{'case':20s} {'gyrocal s':>10s} {'pyarrow s':>10s} {'ratio':>6s} "
          f"{'ratio less start-up':>20s} {'MB/s (gyrocal)':>15s}")
    for name, r in results.items():
        mb = size["csv" if name.startswith("csv") else "parquet"] / 1e6
        work = ((r["gyrocal_s"] - start["gyrocal_s"]) / (r["pyarrow_s"] - start["pyarrow_s"]))
        r["ratio_less_startup"] = work
        print(f"{name:20s} {r['gyrocal_s']:10.2f} {r['pyarrow_s']:10.2f} {r['ratio']:6.2f} "
              f"{work:20.2f} {mb / r['gyrocal_s']:15.1f}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"rows": args.rows, "bytes": size, "startup": start, "results": results},
                      fh, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
