"""The ls at sea follows the dither frequency the dither angle measures (docs/estimators.md,
"Dither angle, and the frequency of the common columns").

A log whose dither period differs from the configured one (the dither servo's clock against
the logger's) by 2000 ppm: the dither line's slope columns follow the offset only to first
order, and the scale factors' sigmas were 780 ppm (0.3 ppm on time) with errors of 4 ppm.
Truth is the simulator's misalignment matrix and its dither period; the configured period is
the one that is off (the same record, a wrong manifest).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyrocal
from gyrocal import reference

sim = pytest.importorskip("gyrocal.sim")

OFFSET = 2e-3   # configured period / true period - 1


def options(session, exp, offset: float) -> dict:
    return dict(sample_rate_hz=session.sample_rate_hz,
                dither_amplitude_rad=math.radians(exp.dither_amplitude_deg),
                dither_period_s=exp.dither_period_s * (1.0 + offset), settle_s=exp.settle_s)


def c_and_reference(session, exp, offset: float):
    """The C estimator's result and the reference's on one experiment, told the period off by
    ``offset``."""
    kwargs = options(session, exp, offset)
    est = gyrocal.DitherEstimator(**kwargs)
    est.push(exp.t, exp.dither, exp.gyro)
    return est.result(), reference.estimate(reference.EstimatorConfig(**kwargs), exp.t, exp.dither, exp.gyro)


@pytest.fixture(scope="module")
def lab():
    return sim.simulate("lab", seed=0)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_a_dither_period_2000_ppm_off_the_configured_one_costs_nothing(lab, index):
    exp = lab.experiments[index]
    results = {}
    for offset in (0.0, OFFSET):
        est = gyrocal.DitherEstimator(**options(lab, exp, offset))
        est.push(exp.t, exp.dither, exp.gyro)
        results[offset] = est.result()
    on, off = results[0.0], results[OFFSET]
    err = off.coupling - lab.true_coupling(exp)
    assert np.all(np.abs(err) < 4.0 * off.coupling_std), (err, off.coupling_std)
    # as precise as the record on time (was 780 ppm against 0.3 ppm on the dither axis)
    assert np.all(off.coupling_std < 1.5 * on.coupling_std), (off.coupling_std, on.coupling_std)
    # the measured frequency is the true one, not the configured one
    assert off.dither_frequency_hz == pytest.approx(1.0 / exp.dither_period_s, rel=1e-6)
    assert not any("FREQUENCY" in name for name in off.flag_names), off.flag_names


@pytest.mark.parametrize("index", [0, 1, 2])
def test_c_equals_reference_off_the_configured_frequency(lab, index):
    # (on sea_lines north with this offset the two agree to 3e-11 absolute only, 2e-7 of the
    # small couplings, with the same lines found: not yet explained, docs/accuracy.md)
    c, r = c_and_reference(lab, lab.experiments[index], OFFSET)
    scale = np.maximum(np.abs(r.coupling), 1e-4)
    assert np.max(np.abs(c.coupling - r.coupling) / scale) < 1e-10
    assert np.max(np.abs(c.quadrature - r.quadrature)) < 1e-11
    assert c.dither_frequency_hz == pytest.approx(r.dither_frequency_hz, rel=1e-12)
    assert c.dither_phase_rad == pytest.approx(r.dither_phase_rad, abs=1e-10)
    assert np.max(np.abs(c.coupling_std / r.coupling_std - 1.0)) < 1e-6


# A period 8000 ppm off over 1800 s: the phase drifts by 0.72 periods across the record, the
# dither angle's fit on columns at the configured frequency averaged the dither out, and the
# passes could not acquire it. The dither-axis couplings read 0 (an error of 1 rad) with sigmas
# of 0.45" (flagged AMPLITUDE_OFF, FREQUENCY_OFF). The coarse acquisition before the passes
# (docs/estimators.md) finds it.
LONG_OFFSET = 8e-3


@pytest.fixture(scope="module")
def long_lab():
    return sim.simulate("lab", seed=0, duration_s=1800)


@pytest.mark.parametrize("index", [0, 2])
def test_a_dither_period_8000_ppm_off_over_1800_s_is_acquired(long_lab, index):
    exp = long_lab.experiments[index]
    est = gyrocal.DitherEstimator(**options(long_lab, exp, LONG_OFFSET))
    est.push(exp.t, exp.dither, exp.gyro)
    r = est.result()
    err = r.coupling - long_lab.true_coupling(exp)
    assert np.all(np.abs(err) < 4.0 * r.coupling_std), (err, r.coupling_std)
    assert np.all(r.coupling_std < 1e-6), r.coupling_std     # 0.2"; it is 0.2-0.4e-6 on time
    assert r.dither_frequency_hz == pytest.approx(1.0 / exp.dither_period_s, rel=1e-6)
    assert not r.flag_names, r.flag_names


def test_c_equals_reference_acquiring_the_dither_frequency(long_lab):
    c, r = c_and_reference(long_lab, long_lab.experiments[1], LONG_OFFSET)
    scale = np.maximum(np.abs(r.coupling), 1e-4)
    assert np.max(np.abs(c.coupling - r.coupling) / scale) < 1e-10
    assert c.dither_frequency_hz == pytest.approx(r.dither_frequency_hz, rel=1e-12)
    assert np.max(np.abs(c.coupling_std / r.coupling_std - 1.0)) < 1e-6
