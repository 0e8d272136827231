#!/usr/bin/env python3
"""Python-level benchmark of libgyrocal against numpy/scipy (SPEC section 9).

1. ``gyrocal.DitherEstimator.push`` (ls and paper, 3 channels, 1e6 samples) against the
   numpy+scipy lock-in pipeline on the same data::

       sosfilt(butter(3, f0/10, fs=fs, output='sos'), gyro * cos(w0 t)[:, None], axis=0)

2. ``gyrocal.Compensator.apply`` (into a preallocated ``out=``, and allocating) against
   ``np.copyto`` of the same bytes and against ``x @ C.T``, for 1e4, 1e6 and 1e7 samples.

3. Memory: ``push`` over records of 1e5, 1e6 and 1e7 samples (in chunks of 1e5), each in a
   fresh child process; peak RSS growth over the push loop (``resource.getrusage``) and the
   peak of Python-side allocations (``tracemalloc``). Flat = memory constant in record length.

Every timing is a ratio against its baseline measured in the same process, interleaved
(A, B, A, B, ...), pinned to one CPU, with single-threaded BLAS. Reported: per-sample times
(minimum over repetitions) and ratios as (ratio of the minima) [median of per-pair ratios].

Usage: python3 bench/bench_python.py [--quick] [--skip-memory]
"""
from __future__ import annotations

import os

# Single-threaded numpy/BLAS: must be set before numpy is imported.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import resource  # noqa: E402
import statistics  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import tracemalloc  # noqa: E402

import numpy as np  # noqa: E402

# The paper2003 shape: 100 Hz, T0 = 20 s, theta0 = 5 deg, settle 20 s.
FS = 100.0
T0 = 20.0
F0 = 1.0 / T0
W0 = 2.0 * np.pi * F0
THETA0 = np.deg2rad(5.0)
SETTLE = 20.0
T_FIRST = 1000.0
LINES = (1.0 / 7.0, 1.0 / 8.0)
COUPLING = np.array([1.0e-4, -6.0e-5, 2.0e-5])


def pin_to_one_cpu() -> int:
    cpu = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {cpu})
    return cpu


def make_record(first: int, n: int, rng: np.random.Generator):
    """Samples first .. first+n-1 of a synthetic dither record: t (s), dither (rad), gyro (rad/s)."""
    t = T_FIRST + (first + np.arange(n)) / FS
    tau = t - (T_FIRST + SETTLE)
    dither = THETA0 * np.sin(W0 * tau) + 2.4e-6 * rng.uniform(-1.0, 1.0, n)
    rate = THETA0 * W0 * np.cos(W0 * tau)
    gyro = rate[:, None] * COUPLING[None, :] + 3e-7 * rng.uniform(-1.0, 1.0, (n, 3))
    gyro += np.array([5e-8, 1e-7, 1.5e-7])
    gyro[:, 0] += 2e-6 * np.sin(2 * np.pi * LINES[1] * t)
    gyro[:, 1] += 2e-6 * np.sin(2 * np.pi * LINES[1] * t)
    gyro[:, 2] += 1e-3 * np.sin(2 * np.pi * LINES[0] * t)
    return t, dither, gyro


def interleaved(fns, reps: int, inner: int = 1):
    """Per-call times (s) of each callable, run f0, f1, ..., f0, f1, ... reps times."""
    for f in fns:  # warm-up (first touch, caches, lazy imports)
        f()
    times = [[] for _ in fns]
    for _ in range(reps):
        for j, f in enumerate(fns):
            t0 = time.perf_counter_ns()
            for _ in range(inner):
                f()
            times[j].append((time.perf_counter_ns() - t0) * 1e-9 / inner)
    return times


def ratios(t_num, t_den):
    """(ratio of the minima, median of per-repetition ratios) of t_num / t_den."""
    return min(t_num) / min(t_den), statistics.median(a / b for a, b in zip(t_num, t_den))


def fmt_ratio(r) -> str:
    return f"({r[0]:.2f}) [{r[1]:.2f}]"


# --------------------------------------------------------------------------------------------
# 1. estimator push vs numpy + scipy
# --------------------------------------------------------------------------------------------

def bench_estimator(quick: bool) -> list[dict]:
    from scipy.signal import butter, sosfilt

    import gyrocal

    n = 1_000_000
    rng = np.random.default_rng(1)
    t, dither, gyro = make_record(0, n, rng)

    def scipy_pipeline():
        sos = butter(3, F0 / 10, fs=FS, output="sos")
        return sosfilt(sos, gyro * np.cos(W0 * t)[:, None], axis=0)

    reps = 5 if quick else 11
    rows = []
    print("## DitherEstimator.push vs the numpy+scipy pipeline (3 channels, 1e6 samples)\n")
    print("speedup = pipeline time / push time; SPEC target >= 5\n")
    print("| method | lines | push ns/sample | numpy+scipy ns/sample | speedup (min) [median] "
          "| c0 est (true 1e-4) |")
    print("|---|---:|---:|---:|---:|---:|")
    configs = [("ls", 0, {}), ("ls", 2, {}), ("ls plain", 0, PLAIN), ("paper", 0, {}), ("paper", 2, {})]
    for label, lines, extra in configs:
        method = label.split()[0]
        est = gyrocal.DitherEstimator(FS, T0, THETA0, method=method, channels=3,
                                      settle_s=SETTLE, disturbance_hz=LINES[:lines], **extra)

        def push():
            est.reset()
            est.push(t, dither, gyro)

        tp, ts = interleaved([push, scipy_pipeline], reps)
        r = ratios(ts, tp)
        c0 = est.result().coupling[0]
        rows.append(dict(method=label, lines=lines, push_ns=min(tp) / n * 1e9,
                         scipy_ns=min(ts) / n * 1e9, speedup_min=r[0], speedup_median=r[1]))
        print(f"| {label} | {lines} | {min(tp) / n * 1e9:.2f} | {min(ts) / n * 1e9:.2f} | "
              f"{fmt_ratio(r)} | {c0:.4g} |", flush=True)
    print()
    return rows


#: The plain ls fit (no kinematic columns, no line search), for comparison.
PLAIN = dict(kinematic_regressors=False, max_lines=0)


def bench_result(quick: bool) -> list[dict]:
    """What result() costs at sea: one 600 s experiment per scenario, against the push of the
    same record in the same process (a ratio, as everything here)."""
    import gyrocal
    from gyrocal import sim

    rows = []
    print("## DitherEstimator.result() at sea (600 s of dither, 3 channels, nothing declared)\n")
    print("| scenario | experiment | lines found | result() ms (min) | push ms (min) | result / push |")
    print("|---|---|---|---:|---:|---:|")
    reps = 2 if quick else 3
    for scenario in ("paper2003", "sea_lines"):
        for e in sim.simulate(scenario, seed=1).experiments:
            est = gyrocal.DitherEstimator(FS, T0, THETA0, settle_s=e.settle_s)

            def push():
                est.reset()
                est.push(e.t, e.dither, e.gyro)

            def result():
                return est.result()

            push()
            tp, tr = [], []
            for _ in range(reps):
                a = time.perf_counter(); push(); tp.append(time.perf_counter() - a)
                a = time.perf_counter(); res = result(); tr.append(time.perf_counter() - a)
            lines = "/".join(str(len(x)) for x in res.lines_hz)
            rows.append(dict(scenario=scenario, experiment=e.name, result_ms=min(tr) * 1e3,
                             push_ms=min(tp) * 1e3))
            print(f"| {scenario} | {e.name} | {lines} | {min(tr) * 1e3:.0f} | {min(tp) * 1e3:.1f} | "
                  f"{min(tr) / min(tp):.0f} |", flush=True)
    print()
    return rows


# --------------------------------------------------------------------------------------------
# 2. Compensator.apply vs np.copyto and x @ C.T
# --------------------------------------------------------------------------------------------

def bench_compensator(quick: bool) -> list[dict]:
    import gyrocal

    arcsec = np.pi / (180 * 3600)
    M = np.array([[1.0012, 20 * arcsec, -12 * arcsec],
                  [-8 * arcsec, 1.0010, 30 * arcsec],
                  [40 * arcsec, -4 * arcsec, 1.0011]])
    bias = np.array([4.8e-8, -3.9e-8, 5.8e-8])
    comp = gyrocal.Compensator.from_model(M, bias)
    C = comp.correction
    CT = C.T
    rng = np.random.default_rng(2)
    sizes = (10_000, 1_000_000) if quick else (10_000, 1_000_000, 10_000_000)
    rows = []
    print("## Compensator.apply vs np.copyto of the same bytes and vs x @ C.T\n")
    print("vs copyto = copyto time / apply time (SPEC target >= 0.80); "
          "vs matmul = (x @ C.T) time / apply time (SPEC target >= 1.5); each ratio from its "
          "own two-way interleaving; ns/sample = minimum over all runs\n")
    print("| samples | apply(out=) ns/sample | apply() ns/sample | copyto ns/sample | "
          "x @ C.T ns/sample | apply(out=) vs copyto | apply() vs copyto | "
          "apply(out=) vs matmul | apply() vs matmul |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for n in sizes:
        x = rng.uniform(-0.01, 0.01, (n, 3))
        y = np.zeros_like(x)
        inner = max(1, 2_000_000 // n)
        reps = (5 if quick else 9) if n >= 10_000_000 else (7 if quick else 21)

        def apply_out():
            comp.apply(x, out=y)

        def apply_alloc():
            comp.apply(x)

        def copy():
            np.copyto(y, x)

        def matmul():
            return x @ CT

        # Four two-way interleavings. In the like-for-like pairs both sides write the same
        # output: apply(out=y) and copyto write y; apply() and x @ C.T write the block each
        # allocation gets back. So neither side inherits a warmer cache from the other.
        ta, tc = interleaved([apply_out, copy], reps, inner)
        r_out_copy = ratios(tc, ta)
        tn, tc2 = interleaved([apply_alloc, copy], reps, inner)
        r_alloc_copy = ratios(tc2, tn)
        ta2, tm = interleaved([apply_out, matmul], reps, inner)
        r_out_mm = ratios(tm, ta2)
        tn2, tm2 = interleaved([apply_alloc, matmul], reps, inner)
        r_alloc_mm = ratios(tm2, tn2)
        assert np.allclose(comp.apply(x[:5]), (x[:5] - bias) @ CT, rtol=1e-12, atol=0)
        t_out, t_alloc = min(ta + ta2), min(tn + tn2)
        t_copy, t_mm = min(tc + tc2), min(tm + tm2)
        rows.append(dict(n=n, apply_out_ns=t_out / n * 1e9, apply_alloc_ns=t_alloc / n * 1e9,
                         copyto_ns=t_copy / n * 1e9, matmul_ns=t_mm / n * 1e9,
                         out_vs_copy=r_out_copy, alloc_vs_copy=r_alloc_copy,
                         out_vs_matmul=r_out_mm, alloc_vs_matmul=r_alloc_mm))
        print(f"| {n:.0e} | {t_out / n * 1e9:.3f} | {t_alloc / n * 1e9:.3f} | "
              f"{t_copy / n * 1e9:.3f} | {t_mm / n * 1e9:.3f} | {fmt_ratio(r_out_copy)} | "
              f"{fmt_ratio(r_alloc_copy)} | {fmt_ratio(r_out_mm)} | {fmt_ratio(r_alloc_mm)} |",
              flush=True)
        del x, y
        gc.collect()
    print()
    return rows


# --------------------------------------------------------------------------------------------
# 3. memory in record length
# --------------------------------------------------------------------------------------------

CHUNK = 100_000


def memory_child(method: str, n_total: int) -> dict:
    """Runs in a fresh process: push n_total samples in chunks, report the memory growth."""
    import gyrocal

    rng = np.random.default_rng(3)

    def make():
        return gyrocal.DitherEstimator(FS, T0, THETA0, method=method, channels=3,
                                       settle_s=SETTLE, disturbance_hz=LINES)

    # Warm-up with a throwaway estimator and one chunk, so that first-call allocations and
    # the per-chunk temporaries are already in the baseline.
    warm = make()
    warm.push(*make_record(0, CHUNK, rng))
    del warm
    est = make()
    gc.collect()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    tracemalloc.start()
    for first in range(0, n_total, CHUNK):
        est.push(*make_record(first, min(CHUNK, n_total - first), rng))
    _, py_peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    res = est.result()
    return dict(method=method, n=n_total, rss0_kib=rss0, rss1_kib=rss1,
                growth_kib=rss1 - rss0, py_peak_kib=py_peak / 1024.0,
                periods=int(res.periods), samples=int(est.samples))


def bench_memory(quick: bool) -> list[dict]:
    lengths = (100_000, 1_000_000) if quick else (100_000, 1_000_000, 10_000_000)
    rows = []
    print("## Memory of push over the record length (chunks of 1e5 samples, 3 channels, "
          "2 lines; one fresh process each)\n")
    print("peak RSS ratio = peak RSS / peak RSS of the 1e5 record (same method); "
          "flat = 1.00 and growth ~ 0\n")
    print("| method | samples | periods | peak RSS MiB | RSS growth during push KiB | "
          "peak RSS ratio vs 1e5 | tracemalloc peak KiB (Python-side) | tracemalloc ratio vs 1e5 |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for method in ("ls", "paper"):
        base = None
        for n in lengths:
            out = subprocess.run([sys.executable, os.path.abspath(__file__), "--memory-child",
                                  method, str(n)], check=True, capture_output=True, text=True)
            row = json.loads(out.stdout.strip().splitlines()[-1])
            if base is None:
                base = row
            rows.append(row)
            print(f"| {method} | {n:.0e} | {row['periods']} | {row['rss1_kib'] / 1024:.1f} | "
                  f"{row['growth_kib']} | {row['rss1_kib'] / base['rss1_kib']:.3f} | "
                  f"{row['py_peak_kib']:.0f} | {row['py_peak_kib'] / base['py_peak_kib']:.3f} |",
                  flush=True)
    print()
    return rows


# --------------------------------------------------------------------------------------------

def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions and sizes")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--json", help="also write the measured rows to this file")
    ap.add_argument("--memory-child", nargs=2, metavar=("METHOD", "N"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    cpu = pin_to_one_cpu()
    if args.memory_child:
        print(json.dumps(memory_child(args.memory_child[0], int(args.memory_child[1]))))
        return 0

    import scipy

    import gyrocal

    print(f"# bench_python: gyrocal {gyrocal.__version__} ({gyrocal._core.__file__}), "
          f"numpy {np.__version__}, scipy {scipy.__version__}, Python {platform.python_version()}, "
          f"pinned to cpu {cpu}, OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS')}"
          f"{', --quick' if args.quick else ''}")
    print("# ratio columns: (ratio of the minima) [median of the per-pair ratios]\n")
    gc.disable()
    results = {}
    # Memory first: the children are separate processes, but run them before this process
    # has allocated the big compensation arrays so the machine is in the same state for all.
    if not args.skip_memory:
        results["memory"] = bench_memory(args.quick)
    results["estimator"] = bench_estimator(args.quick)
    results["result_at_sea"] = bench_result(args.quick)
    results["compensator"] = bench_compensator(args.quick)
    gc.enable()
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
