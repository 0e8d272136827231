"""The Python layer over the C library: butter_sos equals scipy, errors map to the exception
hierarchy, arrays are used without copies where promised, and the GIL is released."""
from __future__ import annotations

import threading
import time

import numpy as np
import pytest
import scipy.signal as signal

import gyrocal
from gyrocal import _core


@pytest.mark.parametrize("order", range(1, 9))
@pytest.mark.parametrize("fc,fs", [(0.005, 100.0), (10.0, 100.0), (44.0, 100.0)])
def test_butter_sos_equals_scipy(order, fc, fs):
    ours = gyrocal.butter_sos(order, fc, fs)
    theirs = signal.butter(order, fc, fs=fs, output="sos")
    assert ours.shape == theirs.shape
    np.testing.assert_allclose(ours[:, :3], theirs[:, :3], rtol=1e-12, atol=0)
    np.testing.assert_allclose(ours[:, 3:], theirs[:, 3:], rtol=0, atol=1e-12)


def test_errors_are_specific():
    with pytest.raises(gyrocal.InvalidInputError, match="cutoff"):
        gyrocal.butter_sos(3, 60.0, 100.0)
    with pytest.raises(ValueError):          # InvalidInputError is a ValueError
        gyrocal.DitherEstimator(100.0, 20.0, 0.0)
    with pytest.raises(gyrocal.InvalidInputError, match="unknown estimator option"):
        _core.Estimator({"sample_rate_hz": 100.0, "bogus": 1})
    est = gyrocal.DitherEstimator(100.0, 20.0, 0.087, settle_s=0.0)
    with pytest.raises(gyrocal.InvalidInputError, match="samples but t has"):
        est.push(np.zeros(3), np.zeros(2), np.zeros((3, 3)))
    with pytest.raises(gyrocal.TimeError, match="sample 1"):
        est.push(np.array([0.0, 0.5]), np.zeros(2), np.zeros((2, 3)))
    with pytest.raises(gyrocal.InsufficientDataError) as info:
        est.result()
    assert info.value.result is not None and info.value.result.periods == 0
    assert issubclass(gyrocal.NoDitherError, gyrocal.InsufficientDataError)
    assert issubclass(gyrocal.GyrocalError, Exception)
    with pytest.raises(gyrocal.SingularMatrixError):
        gyrocal.Compensator.from_model(np.zeros((3, 3)))


def record(n=50_000, fs=100.0):
    t = np.arange(n) / fs
    w = 2 * np.pi / 20.0
    theta = 0.087 * np.sin(w * t)
    gyro = np.column_stack([3e-4 * 0.087 * w * np.cos(w * t), -0.087 * w * np.cos(w * t),
                            np.zeros(n)])
    return t, theta, gyro


def test_strided_views_equal_contiguous_copies():
    t, theta, gyro = record()
    a = gyrocal.DitherEstimator(100.0, 20.0, 0.087, settle_s=0.0)
    a.push(t, theta, gyro)
    big = np.zeros((len(t), 7))
    big[:, 1], big[:, 3], big[:, 4:7] = t, theta, gyro[:, ::-1]
    b = gyrocal.DitherEstimator(100.0, 20.0, 0.087, settle_s=0.0)
    b.push(big[:, 1], big[:, 3], big[:, 6:3:-1])      # strided, reversed channel order view
    ra, rb = a.result(), b.result()
    np.testing.assert_array_equal(ra.coupling, rb.coupling)
    # float32 input is converted, not rejected
    c = gyrocal.DitherEstimator(100.0, 20.0, 0.087, settle_s=0.0)
    c.push(t, theta, gyro.astype(np.float32))
    np.testing.assert_allclose(c.result().coupling[1], ra.coupling[1], rtol=1e-6)


def test_compensator_writes_into_out_without_copy():
    C = np.array([[1.0, 2e-4, -1e-4], [-3e-4, 1.0, 5e-5], [1e-4, 2e-4, 1.0]])
    comp = gyrocal.Compensator(C, bias=[1e-6, 2e-6, 3e-6])
    x = np.random.default_rng(1).normal(size=(1000, 3))
    out = np.empty_like(x)
    res = comp.apply(x, out=out)
    assert res is out                                   # the caller's buffer, filled in place
    np.testing.assert_allclose(out, (x - comp.bias) @ C.T, rtol=1e-14, atol=1e-15)
    y = x.copy()
    comp.apply(y, out=y)                                # in place
    np.testing.assert_array_equal(y, out)
    with pytest.raises(gyrocal.InvalidInputError, match="out must"):
        comp.apply(x, out=np.empty((1000, 3), dtype=np.float32))


def test_push_releases_the_gil():
    # While one thread pushes a long record, another Python thread keeps running.
    t, theta, gyro = record(n=3_000_000)
    est = gyrocal.DitherEstimator(100.0, 20.0, 0.087, settle_s=0.0)
    ticks = []
    done = threading.Event()

    def ticker():
        while not done.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    th = threading.Thread(target=ticker)
    th.start()
    time.sleep(0.01)
    start = time.perf_counter()
    est.push(t, theta, gyro)
    end = time.perf_counter()
    done.set()
    th.join()
    during = [x for x in ticks if start < x < end]
    # With the GIL held the ticker could not run at all during the push.
    assert end - start < 0.005 or len(during) >= 2, (end - start, len(during))


@pytest.mark.parametrize("kind", ["rate", "increment"])
def test_compensator_equals_numpy_long_double(kind):
    # out = C (x - b) for rates, C (x - b dt) for increments, against numpy in long double
    rng = np.random.default_rng(7)
    C = np.eye(3) + 3e-4 * rng.standard_normal((3, 3))
    b = 1e-5 * rng.standard_normal(3)
    x = rng.standard_normal((5000, 3)) * np.array([1e-2, 1.0, 3e-5])
    comp = gyrocal.Compensator(C, bias=b)
    dt = 0.01
    if kind == "rate":
        ours = comp.apply(x)
        exact = (x.astype(np.longdouble) - b.astype(np.longdouble)) @ C.astype(np.longdouble).T
    else:
        ours = comp.apply_increment(x, dt)
        exact = ((x.astype(np.longdouble) - b.astype(np.longdouble) * np.longdouble(dt))
                 @ C.astype(np.longdouble).T)
    # relative to each output sample's magnitude (components can cancel to ~0)
    scale = np.max(np.abs(exact), axis=1, keepdims=True)
    rel = np.max(np.abs(ours - exact.astype(float)) / scale)
    assert rel <= 1e-15, rel
    # the drift-equivalent form: (M - I) cmd with M = C^-1
    eps = comp.drift_equivalent(x)
    M = np.linalg.inv(C)
    np.testing.assert_allclose(eps, x @ (M - np.eye(3)).T, rtol=1e-9, atol=1e-18)
