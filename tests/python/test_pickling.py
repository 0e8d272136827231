"""Pickling for process-based engines (multiprocessing, Dask, Spark): a Compensator, a
Calibration, a Solver and a DitherEstimator travel whole and give bit-identical results; an estimator
pickled mid-record resumes bitwise, in this process or another one (docs/estimators.md
"Pickling"), and a damaged pickle is refused with InvalidInputError."""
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


def _same_result(a, b):
    for name in ("coupling", "quadrature", "coupling_std", "quadrature_std", "noise_rad_s",
                 "bias_rad_s"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("periods", "samples_used", "dither_amplitude_rad", "dither_frequency_hz",
                 "dither_phase_rad", "flags", "n_nonfinite", "n_saturated", "n_spikes", "lines_hz"):
        assert getattr(a, name) == getattr(b, name), name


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
    _same_result(a, b)
    # ... and it is the signal's truth (couplings 1, 2e-4, -1e-4 up to np.gradient's error and
    # the noise), not two equal NaNs.
    np.testing.assert_allclose(b.coupling, [1.0, 2e-4, -1e-4], atol=1e-5)


@pytest.mark.parametrize("options", [
    dict(method="ls"),
    dict(method="ls", kinematic_regressors=False, max_lines=0),
    dict(method="paper", lpf_settle_s=40.0),
    dict(method="ls", channels=1),
], ids=["ls", "ls-plain", "paper", "ls-1-channel"])
def test_every_method_resumes_bitwise_and_keeps_its_attributes(options):
    t, dither, gyro = _record()
    if options.get("channels") == 1:
        gyro = gyro[:, 0].copy()
    gyro[2500] = np.nan  # a skipped sample before the cut
    make = lambda: DitherEstimator(100.0, 20.0, np.radians(5.0), settle_s=1.0, min_periods=2, **options)
    whole = make()
    whole.push(t, dither, gyro)
    first = make()
    first.push(t[:5437], dither[:5437], gyro[:5437])
    first.note = "kept"  # an attribute of the object itself travels too
    copy = pickle.loads(pickle.dumps(first))
    assert type(copy) is DitherEstimator and copy.note == "kept"
    assert (copy.method, copy.channels, copy.sample_rate_hz, copy.dither_period_s,
            copy.dither_amplitude_rad) == (first.method, first.channels, 100.0, 20.0, np.radians(5.0))
    assert repr(copy) == repr(first) and copy.samples == 5437
    for est in (first, copy):
        est.push(t[5437:], dither[5437:], gyro[5437:])
    _same_result(first.result(), copy.result())
    _same_result(whole.result(), copy.result())
    assert copy.result().n_nonfinite == 1


def test_deepcopy_is_independent_of_the_original():
    import copy
    t, dither, gyro = _record()
    est = _estimator()
    est.push(t[:4000], dither[:4000], gyro[:4000])
    twin = copy.deepcopy(est)
    est.reset()
    twin.push(t[4000:], dither[4000:], gyro[4000:])
    assert est.samples == 0 and twin.samples == len(t)
    whole = _estimator()
    whole.push(t, dither, gyro)
    _same_result(whole.result(), twin.result())


def _resume_in_child(blob, t, dither, gyro):
    est = pickle.loads(blob)
    est.push(t, dither, gyro)
    return pickle.dumps(est.result())


def test_pickled_estimator_resumes_bitwise_in_another_process():
    t, dither, gyro = _record()
    whole = _estimator()
    whole.push(t, dither, gyro)
    first = _estimator()
    first.push(t[:3001], dither[:3001], gyro[:3001])
    blob = pickle.dumps(first)
    # spawn: a fresh interpreter that imports gyrocal itself and rebuilds the estimator
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        got = pickle.loads(pool.apply(_resume_in_child, (blob, t[3001:], dither[3001:], gyro[3001:])))
    _same_result(whole.result(), got)


def test_a_damaged_pickle_is_refused_with_a_message():
    first = _estimator()
    t, dither, gyro = _record()
    first.push(t[:3001], dither[:3001], gyro[:3001])
    state = first._core.state()
    assert state[:4] == b"GCES"
    from gyrocal.estimator import _restore
    for bad, match in [(state[:-1], "truncated"), (state + b"\0", "truncated"),
                       (state[:100] + bytes([state[100] ^ 1]) + state[101:], "CRC"),
                       (b"XXXX" + state[4:], "magic"), (b"", "shorter")]:
        with pytest.raises(gyrocal.InvalidInputError, match=match):
            _restore(DitherEstimator, bad, {})


# ------------------------------------------------------------------------ Solver

def _plan():
    """Five experiments (the paper's three, a y dither and an oblique one) with the couplings
    c = M d of a known model M, plus noise: the solve has degrees of freedom left."""
    from gyrocal.plausibility import dither_direction
    from gyrocal.solver import gimbal_axis
    rng = np.random.default_rng(17)
    m = _model()
    plan = [(e["dither_axis"], e["psi_rad"]) for e in gyrocal.plan_paper()]
    plan += [("y", np.radians(30.0)), ([1.0, 0.0, 1.0], np.radians(-45.0))]
    out = []
    for axis, psi in plan:
        a = gimbal_axis(axis)
        d = dither_direction(a / np.linalg.norm(a), np.degrees(psi))
        std = np.full(3, 2e-6)
        out.append((axis, psi, m @ d + rng.normal(scale=2e-6, size=3), std, d))
    return m, out


def _same_solution(a, b):
    for name in ("M", "C", "row_covariance", "residuals"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    for name in ("misalignment_rad", "misalignment_std_rad", "scale_factor", "scale_factor_std",
                 "observable", "dof"):
        assert getattr(a, name) == getattr(b, name), name
    assert a.chi2 == b.chi2 or (np.isnan(a.chi2) and np.isnan(b.chi2))


def test_solver_pickles_with_bitwise_identical_solutions():
    m, plan = _plan()
    solver = gyrocal.Solver()
    for axis, psi, c, sd, _ in plan[:4]:
        solver.add(axis, psi, c, sd)
    solver.note = "kept"
    copy = pickle.loads(pickle.dumps(solver))
    assert type(copy) is gyrocal.Solver and copy.note == "kept" and copy.experiments == 4
    _same_solution(solver.solve(), copy.solve())
    # both go on the same way after the round trip
    for s in (solver, copy):
        s.add(*plan[4][:4])
    a, b = solver.solve(), copy.solve()
    _same_solution(a, b)
    # ... and the solution is the model's, not two equal NaNs: it explains every coupling
    assert b.dof > 0 and all(b.observable.values())
    for axis, psi, c, sd, d in plan:
        np.testing.assert_allclose(b.M @ d, c, rtol=0, atol=2e-5)
    np.testing.assert_allclose(b.M, m, rtol=0, atol=2e-5)


def test_solver_pickle_holds_only_what_was_accepted_and_follows_reset():
    _, plan = _plan()
    solver = gyrocal.Solver()
    assert pickle.loads(pickle.dumps(solver)).experiments == 0
    for axis, psi, c, sd, _ in plan[:3]:
        solver.add(axis, psi, c, sd)
    with pytest.raises(gyrocal.InvalidInputError):
        solver.add([0.0, 0.0, 0.0], 0.0, [1.0, 0.0, 0.0], np.full(3, 1e-6))  # refused by C
    assert solver.experiments == 3
    copy = pickle.loads(pickle.dumps(solver))
    assert copy.experiments == 3
    _same_solution(solver.solve(), copy.solve())
    # the caller's arrays changing after add() changes neither
    axis, psi, c, sd, _ = plan[3]
    c = c.copy()
    solver.add(axis, psi, c, sd)
    c[:] = 0.0
    _same_solution(solver.solve(), pickle.loads(pickle.dumps(solver)).solve())
    solver.reset()
    assert pickle.loads(pickle.dumps(solver)).experiments == 0


def _solve_in_child(solver):
    return solver.solve()


def test_solver_in_a_process_pool():
    _, plan = _plan()
    solver = gyrocal.Solver()
    for axis, psi, c, sd, _ in plan:
        solver.add(axis, psi, c, sd)
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        got = pool.apply(_solve_in_child, (solver,))
    _same_solution(solver.solve(), got)
