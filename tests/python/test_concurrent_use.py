"""One handle used by two Python threads at once is refused with ConcurrentUseError.

The bindings release the GIL around the library's long calls, and the C library has no lock on
push, result, solve or apply (one handle, one thread at a time). Before the guard, two threads
pushing into one DitherEstimator spun forever inside push or gave wrong couplings. These tests
use real threads started together by a barrier and repeat until the threads have collided;
every thread is joined with a timeout, so a hang fails the test instead of blocking the run.
The call that raised must have done nothing: the final results equal a one-thread run bitwise.
"""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest

import gyrocal

FS, T0, THETA0 = 100.0, 20.0, 0.087
TIME_LIMIT_S = 60.0  # per test; collisions come within milliseconds on an idle machine



#: The guard is the subject here, not the estimate: the plain ls keeps result() at a
#: millisecond, so that a reader calling it back to back does not starve the pusher (the ls at
#: sea's result() takes a few hundred ms, docs/performance.md).
PLAIN = dict(kinematic_regressors=False, max_lines=0)

def record(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = np.arange(n) / FS
    w = 2 * np.pi / T0
    theta = THETA0 * np.sin(w * t)
    rate = THETA0 * w * np.cos(w * t)
    rng = np.random.default_rng(7)
    gyro = np.column_stack([3e-4 * rate, -rate, -2e-4 * rate]) + 1e-6 * rng.standard_normal((n, 3))
    return t, theta, gyro


def run_threads(*targets) -> None:
    threads = [threading.Thread(target=f, daemon=True) for f in targets]
    for th in threads:
        th.start()
    for th in threads:
        th.join(TIME_LIMIT_S)
        assert not th.is_alive(), "a thread hangs inside the library"


def test_concurrent_use_error_is_a_runtime_error():
    assert issubclass(gyrocal.ConcurrentUseError, RuntimeError)
    assert issubclass(gyrocal.ConcurrentUseError, gyrocal.GyrocalError)


def test_estimator_push_and_result_from_two_threads():
    n, chunk = 60_000, 3_000
    t, theta, gyro = record(n)
    single = gyrocal.DitherEstimator(FS, T0, THETA0, settle_s=0.0, **PLAIN)
    single.push(t, theta, gyro)
    expected = single.result()

    # A collision needs one thread inside the library while the other arrives, and a push of
    # one chunk is tens of microseconds: one round can pass without one on a loaded machine (it
    # did, in CI). So repeat whole rounds, each on a fresh handle and each checked bitwise,
    # until the threads have collided or the time limit is reached.
    deadline = time.monotonic() + TIME_LIMIT_S / 2
    collisions = 0
    while collisions == 0 and time.monotonic() < deadline:
        est = gyrocal.DitherEstimator(FS, T0, THETA0, settle_s=0.0, **PLAIN)
        barrier = threading.Barrier(2)
        done = threading.Event()
        refused = {"push": 0, "other": 0}
        errors: list[BaseException] = []

        def pusher() -> None:
            try:
                barrier.wait()
                i = 0
                while i < n:
                    try:
                        est.push(t[i:i + chunk], theta[i:i + chunk], gyro[i:i + chunk])
                        i += chunk
                    except gyrocal.ConcurrentUseError:
                        refused["push"] += 1  # refused before touching the handle: push again
            except BaseException as e:  # noqa: BLE001 - reported by the main thread
                errors.append(e)
            finally:
                done.set()

        def reader() -> None:
            try:
                barrier.wait()
                while not done.is_set():
                    for call in (est.result, lambda: est.samples, est.result):
                        try:
                            call()
                        except gyrocal.ConcurrentUseError:
                            refused["other"] += 1
                        except gyrocal.InsufficientDataError:
                            pass
                    # a breath between rounds: back to back, the reader could hold the handle
                    # so much of the time that the pusher starved past the join timeout
                    time.sleep(0.0005)
            except BaseException as e:  # noqa: BLE001
                errors.append(e)

        run_threads(pusher, reader)
        assert not errors, errors
        collisions += refused["push"] + refused["other"]
        got = est.result()
        assert est.samples == n
        np.testing.assert_array_equal(got.coupling, expected.coupling)
        np.testing.assert_array_equal(got.quadrature, expected.quadrature)
        np.testing.assert_array_equal(got.coupling_std, expected.coupling_std)
    assert collisions > 0, "the threads never collided"


def test_estimator_two_pushers_one_refused_each_time():
    t, theta, gyro = record(200_000)
    est = gyrocal.DitherEstimator(FS, T0, THETA0, settle_s=0.0, method="paper")
    deadline = time.monotonic() + TIME_LIMIT_S / 2
    collisions = 0
    while collisions == 0 and time.monotonic() < deadline:
        est.reset()
        barrier = threading.Barrier(2)
        outcome: list[str] = []

        def push_all() -> None:
            barrier.wait()
            try:
                est.push(t, theta, gyro)
                outcome.append("ok")
            except gyrocal.ConcurrentUseError:
                outcome.append("refused")
            except gyrocal.TimeError:
                outcome.append("time")  # the other thread's whole record came first

        run_threads(push_all, push_all)
        assert sorted(outcome) in (["ok", "refused"], ["ok", "time"])
        if "refused" in outcome:
            collisions += 1
            assert est.samples == len(t)  # exactly one whole record went in
    assert collisions > 0, "the threads never collided"


def test_solver_solve_from_two_threads():
    plan = gyrocal.plan_paper()
    solver = gyrocal.Solver()
    truth = np.array([3e-4, -2e-4, 1.5e-4, 4e-4, -1e-4, 2.5e-4])
    # Couplings of the paper's plan to first order, enough for a well-posed solve.
    couplings = [(-truth[0], -1.0, -truth[5]), (1.0, truth[2], truth[4]), (truth[1], truth[3], 1.0)]
    for p, c in zip(plan, couplings):
        solver.add(p["dither_axis"], p["psi_rad"], np.array(c), np.full(3, 1e-6))
    expected = solver.solve()
    barrier = threading.Barrier(2)
    refused = [0, 0]
    results: list[object] = []
    errors: list[BaseException] = []
    deadline = time.monotonic() + TIME_LIMIT_S / 2

    def worker(k: int) -> None:
        try:
            barrier.wait()
            while sum(refused) < 20 and time.monotonic() < deadline:
                try:
                    results.append(solver.solve())
                    _ = solver.experiments
                except gyrocal.ConcurrentUseError:
                    refused[k] += 1
        except BaseException as e:  # noqa: BLE001
            errors.append(e)

    run_threads(lambda: worker(0), lambda: worker(1))
    assert not errors, errors
    assert sum(refused) > 0, "the threads never collided"
    for r in results:
        assert r.misalignment_rad == expected.misalignment_rad


def test_compensator_apply_from_two_threads_update_allowed():
    rng = np.random.default_rng(3)
    x = rng.standard_normal((300_000, 3))
    C = np.eye(3) + 1e-4 * rng.standard_normal((3, 3))
    comp = gyrocal.Compensator(C)
    expected = x @ C.T
    barrier = threading.Barrier(3)
    refused = [0, 0]
    errors: list[BaseException] = []
    stop = threading.Event()
    deadline = time.monotonic() + TIME_LIMIT_S / 2

    def applier(k: int) -> None:
        out = np.empty_like(x)
        try:
            barrier.wait()
            while sum(refused) < 10 and time.monotonic() < deadline:
                try:
                    comp.apply(x, out=out)
                    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)
                except gyrocal.ConcurrentUseError:
                    refused[k] += 1
        except BaseException as e:  # noqa: BLE001
            errors.append(e)
        finally:
            stop.set()

    def updater() -> None:
        # The update side may run on any thread while one applies: never refused.
        try:
            barrier.wait()
            while not stop.is_set():
                comp.update(C)
        except BaseException as e:  # noqa: BLE001
            errors.append(e)

    run_threads(lambda: applier(0), lambda: applier(1), updater)
    assert not errors, errors
    assert sum(refused) > 0, "the threads never collided"
    np.testing.assert_allclose(comp.apply(x), expected, rtol=0, atol=1e-12)
