"""Pickling for process-based engines (multiprocessing, Dask, Spark): a Compensator and a
Calibration travel whole and give bit-identical results; a DitherEstimator says clearly that it
cannot yet (its C state has no export: see docs/estimators.md)."""
from __future__ import annotations

import multiprocessing
import pickle

import numpy as np
import pytest

import gyrocal
from gyrocal import Calibration, Compensator, DitherEstimator


def _model():
    rng = np.random.default_rng(5)
    return np.eye(3) + rng.normal(scale=3e-4, size=(3, 3))


def _x(n=10007):
    return np.random.default_rng(9).normal(scale=1e-2, size=(n, 3))


@pytest.mark.parametrize("make", [
    lambda: Compensator(np.linalg.inv(_model()), [1e-5, -2e-5, 3e-6]),
    lambda: Compensator.from_model(_model(), [1e-5, -2e-5, 3e-6]),
    lambda: Compensator.from_model(_model()),
])
def test_compensator_pickles_with_bitwise_identical_results(make):
    comp = make()
    copy = pickle.loads(pickle.dumps(comp))
    x = _x()
    np.testing.assert_array_equal(copy.apply(x), comp.apply(x))
    np.testing.assert_array_equal(copy.apply_increment(x, 0.01), comp.apply_increment(x, 0.01))
    np.testing.assert_array_equal(copy.drift_equivalent(x), comp.drift_equivalent(x))
    for a, b in zip((copy.correction, copy.model, copy.bias), (comp.correction, comp.model, comp.bias)):
        np.testing.assert_array_equal(a, b)


def test_compensator_pickle_follows_update():
    comp = Compensator(np.eye(3))
    comp.update_model(_model(), [0.0, 1e-6, 0.0])
    copy = pickle.loads(pickle.dumps(comp))
    np.testing.assert_array_equal(copy.model, comp.model)
    np.testing.assert_array_equal(copy.apply(_x()), comp.apply(_x()))
    comp.update(np.linalg.inv(_model()))
    copy = pickle.loads(pickle.dumps(comp))
    np.testing.assert_array_equal(copy.correction, comp.correction)
    np.testing.assert_array_equal(copy.apply(_x()), comp.apply(_x()))


def _apply_in_child(comp, x):
    return comp.apply(x)


def test_compensator_in_a_process_pool():
    comp = Compensator.from_model(_model(), [1e-5, 0.0, 0.0])
    x = _x(2000)
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        got = pool.apply(_apply_in_child, (comp, x))
    np.testing.assert_array_equal(got, comp.apply(x))


@pytest.fixture(scope="module")
def calibration():
    from gyrocal import sim
    session = sim.simulate("lab", seed=3, duration_s=60.0)
    return gyrocal.calibrate(session)


def test_calibration_pickles_losslessly(calibration):
    copy = pickle.loads(pickle.dumps(calibration))
    assert isinstance(copy, Calibration)
    assert copy.to_json() == calibration.to_json()
    np.testing.assert_array_equal(copy.compensator().apply(_x()), calibration.compensator().apply(_x()))


def _estimator():
    return DitherEstimator(100.0, 20.0, np.radians(5.0), settle_s=0.0, min_periods=2)


def _record(n=8000):
    t = np.arange(n) / 100.0
    dither = np.radians(5.0) * np.sin(2 * np.pi * t / 20.0)
    rng = np.random.default_rng(1)
    gyro = np.gradient(dither, t)[:, None] * [1.0, 2e-4, -1e-4] + rng.normal(scale=1e-5, size=(n, 3))
    return t, dither, gyro


def test_dither_estimator_refuses_pickling_with_a_clear_message():
    with pytest.raises(TypeError, match="cannot be pickled yet"):
        pickle.dumps(_estimator())


@pytest.mark.xfail(strict=True, raises=TypeError,
                   reason="needs gyrocal_estimator_state_save/load in the C API (design in "
                          "docs/estimators.md, 'Pickling'); remove this mark when it lands")
def test_dither_estimator_pickled_mid_record_resumes_bitwise():
    t, dither, gyro = _record()
    whole = _estimator()
    whole.push(t, dither, gyro)
    first = _estimator()
    first.push(t[:3001], dither[:3001], gyro[:3001])
    resumed = pickle.loads(pickle.dumps(first))
    resumed.push(t[3001:], dither[3001:], gyro[3001:])
    a, b = whole.result(), resumed.result()
    np.testing.assert_array_equal(a.coupling, b.coupling)
    np.testing.assert_array_equal(a.coupling_std, b.coupling_std)
    assert resumed.samples == whole.samples
