"""The ls at sea on simulator seeds that once gave confident wrong numbers (issue 10).

Truth is the simulator's misalignment matrix; each case is one experiment of a ``sea_lines``
session (600 s, nothing declared) where the estimator used to be many sigma off:

- seed 18, azimuth dither: a heading line 1.03 bins above f0 was never searched (the guard
  was max(0.05 f0, 2/T)); the vertical gyro's coupling was off by 17000" with a sigma of 145";
- seed 20, pitch dither (east): heading lines at 0.77 and 3.7 bins below f0; each refined
  alone settled off its frequency, the y gyro was off by 10 sigma and the vertical one by
  14000" (sigma 110");
- seed 10, pitch dither (east): a heading line 0.93 bins above f0, not searched with a guard of
  one bin: an honest but useless sigma of 8000" on the vertical gyro;
- seed 31, pitch dither (east): heading lines of 2.2 and 1.6 deg, 1.3 bins apart, whose peaks
  merge in the vertical gyro; the first line found landed between them, the second was dropped
  when refined alone, and the search stopped: 81" off with a sigma of 645" (now every found line
  is refined together with it);
- seed 70, pitch dither (north): a peak beside a heading line that could not be separated
  stopped the search before a stronger heading line: 5.1" off with a sigma of 14" (the search
  now goes past such a peak to a more significant one);
- seed 105, pitch dither (north): heading lines 0.94 bins below and 0.76 bins above f0 (2.3 and
  1.8 deg); each pulls the other away when refined alone, so the vertical gyro found no line of
  its own, took the other channels' (not as well measured) frequencies, and was 1497" off with a
  sigma of 319" (a peak that is not separable is now tried with a partner beside it);
- seed 250, pitch dither (east), a 300 s record with the sea declared: a heading line 0.35 bins
  above f0 was dropped by the search's half-bin guard although the caller gave its frequency:
  the vertical gyro 37000" off with a sigma of 4900", the x gyro, which takes its rate, 7.1"
  off with 1.2" (a declared line is now kept down to an eighth of a bin); with nothing
  declared the same, the line never searched (a line beside f0 is now fitted where the search
  stops, and kept if it moves the coupling by more than 4 sigma of the difference).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyrocal

sim = pytest.importorskip("gyrocal.sim")

ARCSEC = math.pi / 648000.0


def calibrate_experiment(session, exp):
    """The default estimator on one experiment: its result, and the coupling errors against
    the truth and the sigmas, both in arcsec."""
    est = gyrocal.DitherEstimator(sample_rate_hz=session.sample_rate_hz,
                                  dither_amplitude_rad=math.radians(exp.dither_amplitude_deg),
                                  dither_period_s=exp.dither_period_s)
    est.push(exp.t, exp.dither, exp.gyro)
    r = est.result()
    return r, (r.coupling - session.true_coupling(exp)) / ARCSEC, r.coupling_std / ARCSEC


@pytest.mark.parametrize("seed,index,max_sigma_arcsec", [(18, 2, 5.0), (20, 0, 5.0), (10, 0, 5.0), (31, 0, 0.5)])
def test_sea_lines_seed_within_four_sigma_with_a_useful_sigma(seed, index, max_sigma_arcsec):
    session = sim.simulate("sea_lines", seed=seed, duration_s=600)
    _, err, sd = calibrate_experiment(session, session.experiments[index])
    assert np.all(np.abs(err) < 4.0 * sd), (err, sd)
    assert np.all(sd < max_sigma_arcsec), (err, sd)


def test_noise_free_record_finds_no_line_on_a_dither_harmonic_above_H():
    # A noise-free static record (lab, no white noise, no quantisation, no gyro lag): the
    # vertical gyro under azimuth dither senses the dither rate plus the earth rate seen through
    # the dither rotation, whose 4th harmonic is ~1e-10 rad/s. With nothing else in the
    # residual, the line search used to take that harmonic (0.2 Hz = 4 f0, above the modelled
    # H = 3) as a sea line; the line's dither-sideband columns times the dither angle's own
    # 3rd harmonic reach f0, and the dither-axis coupling moved by 12.8" with its quadrature off
    # by 0.1 rad. No sea line can be told from a dither harmonic.
    session = sim.simulate("lab", seed=0, duration_s=600,
                           overrides={"noise": False, "gyro_lsb_rad_s": 0.0,
                                      "encoder_lsb_arcsec": 0.0, "ff_lag_s": 0.0})
    f0 = 1.0 / session.experiments[0].dither_period_s
    for exp in session.experiments:
        est = gyrocal.DitherEstimator(sample_rate_hz=session.sample_rate_hz,
                                      dither_amplitude_rad=math.radians(exp.dither_amplitude_deg),
                                      dither_period_s=exp.dither_period_s)
        est.push(exp.t, exp.dither, exp.gyro)
        r = est.result()
        T = r.periods * exp.dither_period_s
        for lines in r.lines_hz:
            for f in lines:
                # the default H = 3: harmonics up to H + 2 are guarded (their line columns
                # reach the modelled harmonics and f0), higher ones stay searchable
                h = round(f / f0)
                assert h > 5 or abs(f - h * f0) >= 0.5 / T, (exp.name, f, h)
        err = (r.coupling - session.true_coupling(exp)) / ARCSEC
        # what is left is the interval mean's sinc(w0 dt / 2): 4e-7 of the coupling, 0.085"
        assert np.all(np.abs(err) < 0.2), (exp.name, err)
        if exp.dither_axis == "z":
            # no lag and centred samples: the vertical gyro's response is in phase
            assert abs(r.quadrature[2]) / ARCSEC < 1.0, r.quadrature / ARCSEC


def test_a_heading_line_the_vertical_gyro_measures_is_not_misplaced_by_the_weak_channel():
    # sea_lines seed 59, north (pitch dither, the x gyro on the dither axis): the ship's heading
    # line at 0.05199 Hz, 1.2 Rayleigh bins above f0, reaches the x gyro only through its
    # misalignment to the vertical (5000 times weaker than the vertical gyro sees it). The x
    # gyro's own search put it at 0.05115 Hz, and the misplaced line took 25" of the dither
    # response: its scale factor 121 ppm off at 8 sigma. The vertical gyro finds the line at
    # its frequency; shared with the x gyro (docs/estimators.md, "Lines shared between
    # channels"), the scale factor is within the 10 ppm target and the sigmas are honest.
    session = sim.simulate("sea_lines", seed=59, duration_s=600)
    exp = session.experiments[1]
    assert exp.dither_axis == "x" and exp.psi_deg == 0.0
    r, err, sd = calibrate_experiment(session, exp)
    assert abs(err[0]) * ARCSEC < 10e-6, ("k_x off by more than 10 ppm", err, sd)
    assert np.all(np.abs(err) < 4.0 * sd), (err, sd)
    # the x gyro's line near f0 is the vertical gyro's, to the bit: it was shared, not refit
    near = [f for f in r.lines_hz[0] if abs(f - 0.052) < 0.001]
    assert near and near[0] in list(r.lines_hz[2]), (r.lines_hz[0], r.lines_hz[2])


@pytest.mark.parametrize("seed,index", [(45, 1), (12, 1), (29, 0)])
def test_a_ship_line_under_a_bin_from_f0_leaves_every_coupling_within_target(seed, index):
    # A ship line 0.66-0.74 Rayleigh bins from f0 (the simulator allows them from 0.6): seed 45
    # north, a roll line at 0.05121 Hz in the y gyro; seed 12 north, a heading line at 0.05123 Hz
    # in the vertical gyro; seed 29 east, a roll line at 0.05110 Hz and a heading line 2.4 bins
    # below f0 in the x gyro. With free slope columns on every gyro's dither line, the line's
    # amplitude drift traded with the coupling's (4-8x its Cramer-Rao bound,
    # bench/line_near_f0_crb.py): 3.2" off with a sigma of 1.9", 1.8" with 0.9", 0.6" with 0.6".
    # Now a gyro's dither line has the dither angle's shape (docs/estimators.md, "Data"); and
    # the kinematic column keeps the other gyro's drift terms, which without the slope columns
    # put the heading line's leakage into the x gyro at f0 (2.4" off at 11 sigma). The issue's
    # target: every run within 1.5".
    session = sim.simulate("sea_lines", seed=seed, duration_s=600)
    _, err, sd = calibrate_experiment(session, session.experiments[index])
    assert np.all(np.abs(err) < 1.0), (err, sd)
    assert np.all(np.abs(err) < 3.0 * sd), (err, sd)
    assert np.all(sd < 0.6), (err, sd)


def test_a_peak_that_is_not_separable_does_not_hide_a_stronger_line_behind_it():
    # sea_lines seed 70 north (pitch dither): the vertical gyro's heading lines at 0.1611 and
    # 0.1123 Hz are found, then the largest residual peak is 1.3 bins above the first, structure
    # beside a strong line that no line of its own explains (refined alone and with every line,
    # it walks onto 0.1611 Hz). The search used to stop there, and the third heading line
    # (0.0621 Hz, 1.25 deg, more significant against its own background than that peak) was
    # never searched for: the vertical gyro 5.1" off with a sigma of 14". The search now goes
    # past such a peak to a more significant one (docs/estimators.md, "Line search", step 7).
    session = sim.simulate("sea_lines", seed=70, duration_s=600)
    exp = session.experiments[1]
    assert exp.dither_axis == "x" and exp.psi_deg == 0.0
    _, err, sd = calibrate_experiment(session, exp)
    assert np.all(np.abs(err) < 1.0), (err, sd)
    assert np.all(np.abs(err) < 3.0 * sd), (err, sd)
    assert np.all(sd < 0.6), (err, sd)


def test_two_lines_straddling_f0_are_refined_as_a_pair():
    # sea_lines seed 105 north (pitch dither): the vertical gyro's heading lines at 0.04850 and
    # 0.05126 Hz, 0.94 bins below and 0.76 bins above f0. The first peak, refined alone (the
    # other line absent) and then with every found line (none), walks into the spacing rule;
    # the second was never more significant than it, and the vertical gyro ended with no line
    # of its own: the lines other channels measured (0.04849 and 0.05123 Hz, without their
    # frequency columns) left the heading's misfit at f0, 1497" off with a sigma of 319". A
    # peak that is not separable is now refined together with the largest significant peak
    # within 4 Rayleigh bins of it (docs/estimators.md, "Line search", step 7).
    session = sim.simulate("sea_lines", seed=105, duration_s=600)
    exp = session.experiments[1]
    assert exp.dither_axis == "x" and exp.psi_deg == 0.0
    r, err, sd = calibrate_experiment(session, exp)
    lines = np.asarray(r.lines_hz[2])
    for f in sorted(exp.sea["heading"]["freq_hz"])[:2]:     # the two beside f0
        assert np.min(np.abs(lines - f)) < 1e-5, (f, sorted(lines))
    assert np.all(np.abs(err) < 3.0 * sd), (err, sd)
    # measured: the vertical gyro 0.99" off with a sigma of 1.41"
    assert np.all(np.abs(err) < 2.0), (err, sd)
    assert sd[2] < 3.0, (err, sd)


def test_a_declared_line_a_third_of_a_bin_from_f0_is_modelled():
    session = sim.simulate("sea_lines", seed=250, duration_s=300, overrides={"declare_sea": True})
    exp = session.experiments[0]
    f0 = 1.0 / exp.dither_period_s
    assert min(abs(f - f0) for f in exp.disturbance_hz) * 300 < 0.5, "a line inside half a bin"
    est = gyrocal.DitherEstimator(sample_rate_hz=session.sample_rate_hz,
                                  dither_amplitude_rad=math.radians(exp.dither_amplitude_deg),
                                  dither_period_s=exp.dither_period_s,
                                  disturbance_hz=exp.disturbance_hz)
    est.push(exp.t, exp.dither, exp.gyro)
    r = est.result()
    err = (r.coupling - session.true_coupling(exp)) / ARCSEC
    sd = r.coupling_std / ARCSEC
    # the x and the vertical gyro (the y gyro is on the dither axis, its coupling the scale
    # factor, 6 sigma off on this short record with the line and without it: docs/accuracy.md)
    for k in (0, 2):
        assert abs(err[k]) < 4.0 * sd[k], (k, err, sd)
    # measured 1.7" on the vertical gyro: the line's columns overlap the dither line's
    assert sd[2] < 10.0, (err, sd)


def test_a_heading_line_a_third_of_a_bin_from_f0_in_a_short_record_is_found():
    session = sim.simulate("sea_lines", seed=250, duration_s=300)
    exp = session.experiments[0]
    r, err, sd = calibrate_experiment(session, exp)
    f_line = exp.sea["heading"]["freq_hz"][1]
    assert abs(f_line - 1.0 / exp.dither_period_s) * 300 < 0.5, "the line is inside half a bin"
    assert np.min(np.abs(np.asarray(r.lines_hz[2]) - f_line)) < 0.05 / 300, (f_line, r.lines_hz[2])
    # the x and the vertical gyro (the y gyro is on the dither axis: see above)
    for k in (0, 2):
        assert abs(err[k]) < 4.0 * sd[k], (k, err, sd)
    assert sd[2] < 20.0, (err, sd)


def test_a_heading_line_half_a_bin_below_f0_beside_a_found_line_is_modelled():
    # sea_lines seed 269 east, 600 s, lines allowed within 0.2 mHz of f0: a heading line 0.50
    # bins below f0 (just inside the guard), and the search's line 0.62 bins above it, placed by
    # the missing one. Before: the vertical gyro 843" off with a sigma of 3382" (honest, useless);
    # the line beside f0 refined alone: 862" with 285"; with every found line: -1.2" with 1.7".
    session = sim.simulate("sea_lines", seed=269, duration_s=600, overrides={"sea_harmonic_guard": 0.004})
    exp = session.experiments[0]
    f0 = 1.0 / exp.dither_period_s
    f_line = exp.sea["heading"]["freq_hz"]
    assert min(abs(f - f0) for f in f_line) * 580 < 0.5, "a line inside half a bin"
    _, err, sd = calibrate_experiment(session, exp)
    assert abs(err[2]) < 4.0 * sd[2], (err, sd)
    assert sd[2] < 10.0, (err, sd)


def test_a_pitch_line_beside_f0_under_azimuth_dither_is_modelled_in_the_horizontal_gyro():
    # sea_lines seed 264, azimuth dither, a 300 s record: a pitch line 0.37 bins below f0
    # (4.2 deg), which the x gyro sees directly. The test beside f0 was not run in a gyro the
    # tilt stage models; run there, it kept the line in the second pass only, and the read-out
    # took the first (it takes the second where it halves the variance). Before: 3.4" off with
    # a sigma of 0.45"; now 0.27" with 1.05".
    session = sim.simulate("sea_lines", seed=264, duration_s=300)
    exp = session.experiments[2]
    f0 = 1.0 / exp.dither_period_s
    assert min(abs(f - f0) for f in exp.sea["pitch"]["freq_hz"]) * 300 < 0.5, "a line inside half a bin"
    _, err, sd = calibrate_experiment(session, exp)
    for k in (0, 1):        # the vertical gyro is on the dither axis
        assert abs(err[k]) < 4.0 * sd[k], (k, err, sd)
