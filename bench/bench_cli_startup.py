#!/usr/bin/env python3
"""Start-up time of the ``gyrocal`` command line against ``python -c "import numpy"``.

Target (issue 11): ``gyrocal --help`` and ``gyrocal apply --help`` each take at most 2.5x the
time of importing numpy in a fresh interpreter, measured in the same run. Every command runs
in a fresh process; the runs are interleaved (A, B, C, A, B, C, ...) so machine load hits all
of them alike, and the median of the wall times is reported, with each command's ratio to
the numpy baseline.

Usage: python3 bench/bench_cli_startup.py [--runs N] [--target R]
Exit status 1 when a ratio exceeds the target.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import shutil
import statistics
import subprocess
import sys
import time


def _gyrocal_command() -> list[str]:
    """The installed console script, as a user runs it (next to this interpreter first)."""
    here = pathlib.Path(sys.executable).with_name("gyrocal")
    exe = str(here) if here.exists() else shutil.which("gyrocal")
    if exe is None:
        sys.exit("bench_cli_startup: no 'gyrocal' console script (pip install . first)")
    return [exe]


def _wall_time(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    r = subprocess.run(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"bench_cli_startup: {' '.join(cmd)} failed ({r.returncode}): {r.stderr.decode()}")
    return dt


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=9, help="runs per command (default 9, >= 7)")
    ap.add_argument("--target", type=float, default=2.5, help="maximum ratio (default 2.5)")
    args = ap.parse_args()
    if args.runs < 7:
        ap.error("--runs must be >= 7")

    gyrocal = _gyrocal_command()
    commands = {
        'python -c "import numpy"': [sys.executable, "-c", "import numpy"],
        "gyrocal --help": gyrocal + ["--help"],
        "gyrocal apply --help": gyrocal + ["apply", "--help"],
    }
    # Run from outside any source tree, so the installed package is what starts.
    os.chdir(pathlib.Path(sys.executable).parent)
    for cmd in commands.values():  # warm the file cache (first run reads .pyc files from disk)
        _wall_time(cmd)
    times: dict[str, list[float]] = {k: [] for k in commands}
    for _ in range(args.runs):
        for name, cmd in commands.items():
            times[name].append(_wall_time(cmd))

    base_name = next(iter(commands))
    base = statistics.median(times[base_name])
    print(f"# CLI start-up, median of {args.runs} interleaved runs (python {sys.version.split()[0]})")
    print(f"{'command':<28s} {'median ms':>10s} {'min ms':>8s} {'ratio':>6s}")
    worst = 0.0
    for name, ts in times.items():
        med = statistics.median(ts)
        ratio = med / base
        if name != base_name:
            worst = max(worst, ratio)
        print(f"{name:<28s} {med * 1e3:10.1f} {min(ts) * 1e3:8.1f} {ratio:6.2f}")
    ok = worst <= args.target
    print(f"worst ratio {worst:.2f} (target <= {args.target:g}): {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
