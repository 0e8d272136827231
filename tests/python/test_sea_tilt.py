"""The yaw seen through the platform's residual tilt (docs/estimators.md, issue 10).

A horizontal gyro senses the yaw rate times the platform's tilt about the other horizontal
axis (x: -K' tau_y, y: +K' tau_x). A heading line at f_K and a tilt line at f_t make lines at
f_K +- f_t; one within half a Rayleigh bin of f0 is the dither line over the record. Truth is
the simulator's misalignment matrix.

The hand-made case: paper2003's heading line (7 s, 5.73 deg) and a roll period chosen so that
f_K - f_r lies 0.2 bins above f0 over the 600 s record. Before the tilt stage, the gyros that
sense K' tau_roll were off by 1.1-8.6" with sigmas of 0.08-0.13" (12-89 sigma; 17 of the 54
couplings of seeds 0-5).
Its other product, f_K + f_r = 2 f_K - f0 - 0.2 bins, lies on the heading's second harmonic's
dither sideband, so no fit separates the column's coefficient there: the stage takes the
near-f0 line out at the physical coefficient, which the trial's own coefficient confirms.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyrocal
from gyrocal import reference
from gyrocal.reference.sea_tilt import chi2_99

sim = pytest.importorskip("gyrocal.sim")
stats = pytest.importorskip("scipy.stats")

ARCSEC = math.pi / 648000.0
F_HEADING = 1.0 / 7.0      # paper2003's heading line, Hz
F0 = 0.05                  # its dither frequency, Hz
RECORD_S = 600.0


def near_f0_session(seed: int):
    """paper2003 with f_K - f_roll = f0 + 0.2 / T_rec."""
    roll_period = 1.0 / (F_HEADING - F0 - 0.2 / RECORD_S)
    return sim.simulate("paper2003", seed=seed, overrides={"roll_period_s": roll_period})


def estimator_for(session, exp, **options) -> gyrocal.DitherEstimator:
    return gyrocal.DitherEstimator(sample_rate_hz=session.sample_rate_hz,
                                   dither_amplitude_rad=math.radians(exp.dither_amplitude_deg),
                                   dither_period_s=exp.dither_period_s, **options)


def errors_and_sigmas(session, exp):
    est = estimator_for(session, exp)
    est.push(exp.t, exp.dither, exp.gyro)
    r = est.result()
    return (r.coupling - session.true_coupling(exp)) / ARCSEC, r.coupling_std / ARCSEC


@pytest.mark.parametrize("seed", [0, 3])
def test_a_yaw_times_tilt_line_within_half_a_bin_of_f0_is_taken_out(seed):
    session = near_f0_session(seed)
    for exp in session.experiments:
        err, sd = errors_and_sigmas(session, exp)
        assert np.all(np.abs(err) < 4.0 * sd), (exp.name, err, sd)
        # taken out, not only admitted: the error the line made was 3.5-8.6"
        assert np.all(np.abs(err) < 0.5), (exp.name, err, sd)
        assert np.all(sd < 0.5), (exp.name, err, sd)


def test_sea_lines_seed_30_azimuth_yaw_times_tilt_lines_beside_f0():
    # Two products 0.54 and 0.19 bins from f0 (0.13356 - 0.08267 Hz, 0.11269 - 0.06238 Hz):
    # the x gyro was 0.48" off with a sigma of 0.07"; the column replaces seven found lines.
    session = sim.simulate("sea_lines", seed=30, duration_s=RECORD_S)
    err, sd = errors_and_sigmas(session, session.experiments[2])
    assert np.all(np.abs(err) < 3.0 * sd), (err, sd)
    assert np.all(sd < 0.15), (err, sd)


def run_both(exp):
    kwargs = dict(sample_rate_hz=100.0, dither_period_s=exp.dither_period_s,
                  dither_amplitude_rad=np.deg2rad(exp.dither_amplitude_deg))
    est = gyrocal.DitherEstimator(**kwargs)
    est.push(exp.t, exp.dither, exp.gyro)
    ref = reference.estimate(reference.EstimatorConfig(**kwargs), exp.t, exp.dither, exp.gyro)
    return est.result(), ref


@pytest.mark.parametrize("case", ["column kept", "taken out at the physical coefficient"])
def test_c_equals_reference_in_the_tilt_stage(case):
    if case == "column kept":
        exp = sim.simulate("sea_lines", seed=30, duration_s=RECORD_S).experiments[2]
    else:
        exp = near_f0_session(0).experiments[0]
    c, r = run_both(exp)
    scale = np.maximum(np.abs(r.coupling), 1e-4)
    assert np.max(np.abs(c.coupling - r.coupling) / scale) < 1e-10
    assert np.max(np.abs(c.quadrature - r.quadrature)) < 1e-11
    assert np.max(np.abs(c.coupling_std / r.coupling_std - 1.0)) < 1e-6


@pytest.mark.parametrize("k", [5, 6, 7, 15, 47, 160])
def test_wilson_hilferty_chi2_point_is_within_half_a_percent_of_scipy(k):
    assert chi2_99(k) == pytest.approx(stats.chi2.ppf(0.99, k), rel=5e-3)


@pytest.mark.parametrize("spikes", [True, False])
def test_a_yaw_sideband_left_by_a_broken_kinematic_column_is_no_tilt_line(spikes):
    # paper2003 (declared lines) with a 2e-3 rad/s step in the vertical gyro and spikes (the
    # record of test_cross_check's spike test): the kinematic column no longer holds the
    # heading line's dither sidebands (0.0929 and 0.1929 Hz, 8.6e-3 rad/s each), the search
    # finds them in the x gyro, and taken as tilt lines they made the y gyro's column 600
    # times its physical size: the dither-axis gyro's sigma went from 4.4e-7 to 1.25e-2.
    # With the step alone the two sidebands are 1.3e-5 rad/s, as weak as a tilt line, and the
    # sigma was 2.05e-5: they are told from a tilt line by coming as a mirrored pair.
    session = sim.simulate("paper2003", seed=3, duration_s=420.0, overrides={"declare_sea": True})
    exp = session.experiments[0]
    start = int(round((exp.settle_s + 1.0) * 100.0))
    gyro, dither = exp.gyro.copy(), exp.dither.copy()
    if spikes:
        gyro[start + 3000, 0] = 1e5
        gyro[start + 4000, 1] = 1.0
        gyro[start + 5000, 2] = 1e308
        gyro[start + 6000:start + 6002, 0] = [0.3, -0.3]
        gyro[start + 7000, 1] = np.nan
        gyro[start + 7001, 1] = 0.2
        gyro[start + 7005, 1] = 0.2
        gyro[start + 8 * 512 - 1, 2] += 5e-3
        dither[start + 9000] += 1e-3
    gyro[start + 20000:, 2] += 2e-3
    est = gyrocal.DitherEstimator(sample_rate_hz=100.0, dither_period_s=exp.dither_period_s,
                                  dither_amplitude_rad=np.deg2rad(exp.dither_amplitude_deg),
                                  settle_s=exp.settle_s + 1.0, dither_start_s=exp.settle_s,
                                  disturbance_hz=tuple(exp.disturbance_hz))
    est.push(exp.t, dither, gyro)
    r = est.result()
    err = (r.coupling - session.true_coupling(exp)) / ARCSEC
    sd = r.coupling_std / ARCSEC
    assert sd[1] < 0.5, (err, sd)          # the dither-axis gyro: its scale factor, 0.1" = 0.5 ppm
    assert abs(err[1]) < 4.0 * sd[1], (err, sd)
