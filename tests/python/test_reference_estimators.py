"""Tests of gyrocal.reference (the numpy/scipy reference estimators) against analytic truth.

Signals are built here from the model of docs/estimators.md:
    theta = theta0 sin(w0 (t - t_d)),
    g     = c dtheta/dt + q w0 theta + bias + drift t + disturbance + noise.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy import signal

import gyrocal.reference as ref
from gyrocal.reference import (
    FLAG_AMPLITUDE_OFF, FLAG_FEW_PERIODS, FLAG_FREQUENCY_OFF, FLAG_NO_DITHER, FLAG_NONFINITE,
    FLAG_NOT_SETTLED, FLAG_SATURATED, EstimatorConfig, InsufficientDataError, NoDitherError,
    TimeError, estimate,
)
from gyrocal.reference.common import round_half_away
from gyrocal.reference.least_squares import fit_series, prepare

FS = 100.0
T0 = 20.0
W0 = 2 * math.pi / T0
THETA0 = math.radians(5.0)
ARCSEC = math.radians(1.0 / 3600.0)


def make_record(duration=620.0, fs=FS, t_first=1000.0, t_d=1003.7, c=(3e-4,), q=(0.0,),
                bias=0.0, drift=0.0, freq_factor=1.0, theta0=THETA0, period=T0):
    """Analytic dither and gyro record.  Returns t, theta, dtheta/dt, g (n, len(c))."""
    n = int(round(duration * fs))
    t = t_first + np.arange(n) / fs
    w = 2 * math.pi / period * freq_factor
    theta = theta0 * np.sin(w * (t - t_d))
    dtheta = theta0 * w * np.cos(w * (t - t_d))
    c = np.asarray(c, float)
    q = np.asarray(q, float)
    g = (dtheta[:, None] * c + (2 * math.pi / period * theta)[:, None] * q
         + bias + drift * (t - t_first)[:, None])
    return t, theta, dtheta, g


#: The plain ls fit, which this file checks against analytic truth (the ls at sea is checked
#: against the C library in test_cross_check.py and against truth in tests/c/test_estimator_sea.c).
PLAIN = dict(kinematic_regressors=False, max_lines=0)


def cfg(**kw):
    base = dict(sample_rate_hz=FS, dither_amplitude_rad=THETA0, dither_period_s=T0, channels=1, **PLAIN)
    base.update(kw)
    return EstimatorConfig(**base)


# --------------------------------------------------------------------------- ls, noise-free

def test_ls_recovers_coupling_quadrature_bias_and_drift_exactly():
    c = np.array([3.0e-4, -2.0e-4, 0.0])
    q = np.array([0.0, 5.0e-5, 4.0e-4])          # channel 3: pure quadrature, no coupling
    bias, drift = 2.0e-4, 3.0e-7                  # rad/s, rad/s^2: ~40 deg/h, large drift
    t, theta, _, g = make_record(c=c, q=q, bias=bias, drift=drift)
    conf = cfg(channels=3, dither_start_s=1003.7)
    r = estimate(conf, t, theta, g)
    scale = np.abs(c) + np.abs(q)                 # relative to the channel's dither-line size
    np.testing.assert_array_less(np.abs(r.coupling - c), 1e-9 * scale)
    np.testing.assert_array_less(np.abs(r.quadrature - q), 1e-9 * scale)
    # bias_rad_s: the polynomial at the centre of the used periods
    t_centre = 1000.0 + 20.0 + r.periods / 2 * T0
    np.testing.assert_allclose(r.bias_rad_s, bias + drift * (t_centre - 1000.0), rtol=1e-9)
    assert r.periods == 30 and r.samples_used == 60000 and r.flags == 0
    assert r.n_nonfinite == 0 and r.n_saturated == 0
    assert abs(r.dither_amplitude_rad / THETA0 - 1) < 1e-12
    assert abs(r.dither_frequency_hz * T0 - 1) < 1e-12
    # t_start - t_d = 16.3 s is not a whole period, so this checks the sign of the phase
    assert abs(r.dither_phase_rad) < 1e-12
    # noise-free: the measured noise is at rounding level, so are the stds
    assert np.all(r.noise_rad_s < 1e-15) and np.all(r.coupling_std < 1e-12)


def test_ls_dither_phase_definition():
    # theta = theta0 sin(w0 (t - t_d) + phi) must report phi, with t_start - t_d off-grid
    for phi in (0.3, -2.0, 3.0):
        t, _, _, _ = make_record(duration=100.0)
        theta = THETA0 * np.sin(W0 * (t - 1003.7) + phi)
        g = 1e-4 * np.gradient(theta, t)[:, None]
        r = estimate(cfg(dither_start_s=1003.7, settle_s=1.0), t, theta, g)
        assert abs(r.dither_phase_rad - phi) < 1e-12


def test_ls_quadratic_drift_rejected_with_drift_order_2():
    c = 3e-4
    t, theta, _, g = make_record(c=(c,))
    tt = t - t[0]
    g2 = g + 1e-4 + 2e-7 * tt[:, None] + 5e-10 * tt[:, None] ** 2
    r2 = estimate(cfg(drift_order=2), t, theta, g2)
    assert abs(r2.coupling[0] / c - 1) < 1e-9
    # the same quadratic with only a linear drift model leaks into u*cos/u*sin and the
    # slope of the dither line: the test can tell the models apart
    r1 = estimate(cfg(drift_order=1), t, theta, g2)
    assert abs(r1.coupling[0] / c - 1) > 1e-6


def test_ls_non_integer_samples_per_period():
    # N0 = fs T0 = 20.5: period bounds round half away from zero
    np.testing.assert_array_equal(round_half_away(np.arange(5) * 20.5), [0, 21, 41, 62, 82])
    np.testing.assert_array_equal(round_half_away([0.49999999999999994, 2.5, -2.5]), [0, 3, -3])
    c = -1.7e-4
    t, theta, _, g = make_record(duration=200.0, fs=10.0, period=2.05, c=(c,), q=(3e-5,),
                                 bias=1e-5, t_d=1000.0)
    conf = EstimatorConfig(10.0, THETA0, 2.05, channels=1, settle_s=3.0, **PLAIN)
    r = estimate(conf, t, theta, g)
    assert abs(r.coupling[0] / c - 1) < 1e-9
    n_used = len(t) - 30
    K = int(n_used / 20.5)
    while round_half_away(K * 20.5) > n_used:
        K -= 1
    assert r.periods == K


# --------------------------------------------------------------------------- paper

def butterworth_error_bound(order, fc, f0, t_e, T_w):
    """Bound on |mean over [t_e, t_e + T_w] of y - DC| per unit of the DC level (S) and per
    unit amplitude of the 2 f0 product line (R + T), for the analog N-th order Butterworth
    prototype driven from rest at t = 0 by  DC + a cos(2 w0 t + phi):

      * R = |H(j 2 w0)| = 1/sqrt(1 + (2 f0/fc)^(2N)): the steady ripple at 2 f0 (its mean over
        whole periods is zero; counted in full to stay conservative);
      * S: the step-response error, |s(t) - 1| <= sum_i |r_i| e^{Re p_i t},
        r_i = Res_{p_i} H(s)/s, so its window mean <= sum_i |r_i| e^{Re p_i t_e}/(|Re p_i| T_w);
      * T: the start-up transient of the 2 f0 line, residues k_i X(p_i) of H(s) X(s) with
        |X(p)| <= (|p| + 2 w0)/|p^2 + 4 w0^2|, bounded the same way.
    """
    wc = 2 * math.pi * fc
    w2 = 2 * (2 * math.pi * f0)
    i = np.arange(1, order + 1)
    p = wc * np.exp(1j * math.pi * (2 * i + order - 1) / (2 * order))    # left half plane
    gain = np.prod(-p)
    k = np.array([gain / np.prod(p[j] - np.delete(p, j)) for j in range(order)])   # Res H
    decay = np.exp(p.real * t_e) / (np.abs(p.real) * T_w)
    S = float(np.sum(np.abs(k / p) * decay))
    X = (np.abs(p) + w2) / np.abs(p ** 2 + w2 ** 2)
    T = float(np.sum(np.abs(k) * X * decay))
    R = 1.0 / math.sqrt(1.0 + (2 * f0 / fc) ** (2 * order))
    return S, R + T


def paper_bound(conf, K, c, q):
    fc = conf.cutoff_hz
    n_settle = math.ceil(conf.filter_settle_s * conf.sample_rate_hz - 1e-9)
    N0 = conf.sample_rate_hz * conf.dither_period_s
    k_e = next(k for k in range(K) if round(k * N0) >= n_settle)
    t_e = k_e * conf.dither_period_s
    T_w = (K - k_e) * conf.dither_period_s
    S, RT = butterworth_error_bound(conf.lpf_order, fc, conf.f0, t_e, T_w)
    amp2 = math.hypot(c, q)          # the 2 f0 product line has amplitude theta0 w0 |c + iq| / 2
    margin = 1.5                     # the digital (bilinear, fc/fs = 5e-5) filter vs its prototype
    return margin * (abs(c) * S + amp2 * RT), margin * (abs(q) * S + amp2 * RT)


@pytest.mark.parametrize("order", [3, 2])
def test_paper_recovers_coupling_and_quadrature_within_filter_bound(order):
    c = np.array([3.0e-4, 1.0e-5, -2.0e-4])
    q = np.array([1.0e-5, 3.0e-4, 0.0])
    t, theta, _, g = make_record(c=c, q=q)
    conf = cfg(channels=3, method="paper", dither_start_s=1003.7, lpf_order=order)
    r = estimate(conf, t, theta, g)
    assert r.flags == 0 and r.periods == 30
    assert r.samples_used > 0 and r.samples_used % 2000 == 0
    # default cutoff f0/10: the 2 f0 product line is attenuated by 1/sqrt(1 + 20^(2N))
    assert conf.cutoff_hz == pytest.approx(0.005)
    for ch in range(3):
        bc, bq = paper_bound(conf, r.periods, c[ch], q[ch])
        assert bc < 0.01 * max(abs(c[ch]), abs(q[ch]))        # the bound itself is meaningful
        assert abs(r.coupling[ch] - c[ch]) <= bc, (ch, r.coupling[ch], c[ch], bc)
        assert abs(r.quadrature[ch] - q[ch]) <= bq, (ch, r.quadrature[ch], q[ch], bq)
    # the measured dither comes from the ls regression of the encoder
    assert abs(r.dither_amplitude_rad / THETA0 - 1) < 1e-12
    assert abs(r.dither_frequency_hz * T0 - 1) < 1e-12
    assert np.all(np.isnan(r.noise_rad_s)) and np.all(np.isnan(r.bias_rad_s))


def test_paper_filter_is_scipy_butter_and_window_mean():
    # reproduce the read-out with an independent direct computation on one channel
    c, q = 2.5e-4, -4e-5
    t, theta, _, g = make_record(c=(c,), q=(q,), duration=500.0)
    conf = cfg(method="paper", dither_start_s=1003.7, lpf_cutoff_hz=0.01, lpf_order=4)
    r = estimate(conf, t, theta, g)
    n_s = 2000
    tn = t[0] + np.arange(len(t)) / FS
    mix = g[n_s:, 0] * np.cos(W0 * (tn[n_s:] - 1003.7))
    y = signal.sosfilt(signal.butter(4, 0.01, fs=FS, output="sos"), mix)
    settle = 5 / (2 * math.pi * 0.01 * math.sin(math.pi / 8))
    k_e = math.ceil(settle / T0)
    K = (len(t) - n_s) // 2000
    yw = y[k_e * 2000: K * 2000]
    assert r.coupling[0] == pytest.approx(2 * yw.mean() / (THETA0 * W0), rel=1e-12)
    Bn = 0.01 * (math.pi / 8) / math.sin(math.pi / 8)
    std = yw.std(ddof=1) / math.sqrt(2 * Bn * len(yw) / FS) * 2 / (THETA0 * W0)
    assert r.coupling_std[0] == pytest.approx(std, rel=1e-12)
    assert r.samples_used == len(yw)


def test_paper_not_settled_reads_latest_output():
    t, theta, _, g = make_record(c=(3e-4,), duration=20.0 + 5 * T0 + 7.0)
    conf = cfg(method="paper", dither_start_s=1003.7)      # lpf settle ~318 s > record
    r = estimate(conf, t, theta, g)
    assert r.flags & FLAG_NOT_SETTLED and r.flags & FLAG_FEW_PERIODS
    assert np.isnan(r.coupling_std[0]) and np.isnan(r.quadrature_std[0])
    mix = g[2000:, 0] * np.cos(W0 * (t[2000:] - 1003.7))
    y = signal.sosfilt(signal.butter(3, 0.005, fs=FS, output="sos"), mix)
    assert r.coupling[0] == pytest.approx(2 * y[-1] / (THETA0 * W0), rel=1e-12)


def test_paper_holds_mixed_value_over_bad_sample():
    t, theta, _, g = make_record(c=(3e-4,))
    conf = cfg(method="paper", dither_start_s=1003.7)
    r0 = estimate(conf, t, theta, g)
    g_bad = g.copy()
    g_bad[40000, 0] = np.nan
    r1 = estimate(conf, t, theta, g_bad)
    assert r1.flags == FLAG_NONFINITE and r1.n_nonfinite == 1
    # one held sample moves the result by at most one sample's worth of the mixed signal
    assert abs(r1.coupling[0] - r0.coupling[0]) < 1e-3 * abs(r0.coupling[0])
    mix = g[2000:, 0] * np.cos(W0 * (t[2000:] - 1003.7))
    mix[38000] = mix[37999]
    y = signal.sosfilt(signal.butter(3, 0.005, fs=FS, output="sos"), mix)
    assert r1.coupling[0] == pytest.approx(2 * y[32000:60000].mean() / (THETA0 * W0), rel=1e-12)


# --------------------------------------------------------------------------- disturbance

def test_ls_rejects_known_disturbance_line():
    c = 3e-4
    t, theta, _, g = make_record(c=(c,))
    signal_amp = c * THETA0 * W0
    dist = 3 * signal_amp * np.sin(2 * math.pi / 7.0 * (t - 1000.0) + 0.4)
    gd = g + dist[:, None]
    with_line = estimate(cfg(disturbance_hz=(1 / 7,)), t, theta, gd)
    without = estimate(cfg(taper_periods=0), t, theta, gd)
    taper_only = estimate(cfg(), t, theta, gd)
    err_with = abs(with_line.coupling[0] / c - 1)
    err_without = abs(without.coupling[0] / c - 1)
    err_taper = abs(taper_only.coupling[0] / c - 1)
    assert err_with < 2e-3
    assert err_with < 1e-9                           # noise-free: the line is in the model
    assert err_without > 2e-3                        # no regressor, no taper: it leaks
    assert err_taper < err_without / 100             # the end ramps alone suppress far lines
    # the lines and block length the doc prescribes for this case
    lines = ref.disturbance_lines(cfg(disturbance_hz=(1 / 7,)))
    # sidebands -3..3; 1/7 - 3 f0 is negative and stands for the line at its magnitude
    np.testing.assert_allclose(lines, np.abs(1 / 7 + np.array([-3, -2, -1, 0, 1, 2, 3]) * 0.05), rtol=1e-14)
    # f_max = 1/7 + 3 f0: D = floor(100 / (8 f_max)) = 42 when blocks may be long; the
    # default block_s = 0.1 s caps it at 10
    assert ref.block_length(cfg(disturbance_hz=(1 / 7,), block_s=1.0)) == 42
    assert ref.block_length(cfg(disturbance_hz=(1 / 7,))) == 10


def test_ls_rejects_kinematic_sidebands():
    # yaw rate times cos(theta) and sin(theta): lines at f_d and f_d +- f0, f_d +- 2 f0 ...
    c = 3e-4
    t, theta, _, g = make_record(c=(c,), duration=400.0)
    yaw = 1e-3 * np.cos(2 * math.pi / 7.0 * (t - 1000.0))
    gd = g + (yaw * np.sin(theta) + 0.1 * yaw * np.cos(theta))[:, None]
    r = estimate(cfg(disturbance_hz=(1 / 7,)), t, theta, gd)
    # what is left is the +-3 f0 sideband of sin(theta) (theta0^3/24 ~ 3e-5 of the line)
    assert abs(r.coupling[0] / c - 1) < 2e-3
    r0 = estimate(cfg(disturbance_hz=(1 / 7,), disturbance_sidebands=0), t, theta, gd)
    assert abs(r0.coupling[0] / c - 1) > abs(r.coupling[0] / c - 1) * 10


def test_disturbance_line_selection_and_block_length():
    f0 = 1 / T0
    # a line within 0.05 f0 of a harmonic h = 0..H is dropped (4 f0 is not one for H = 3)
    conf = cfg(disturbance_hz=(0.151,), disturbance_sidebands=1)
    np.testing.assert_allclose(ref.disturbance_lines(conf), [0.151 + f0])
    conf = cfg(disturbance_hz=(0.151,), disturbance_sidebands=1, harmonics=4)
    assert ref.disturbance_lines(conf).size == 0
    assert ref.disturbance_lines(cfg(disturbance_hz=(0.0024,), disturbance_sidebands=0)).size == 0
    np.testing.assert_allclose(
        ref.disturbance_lines(cfg(disturbance_hz=(0.0026,), disturbance_sidebands=0)), [0.0026])
    # near-duplicates of already kept lines (within 0.01 f0) are dropped, order kept
    conf = cfg(disturbance_hz=(0.33, 0.3302), disturbance_sidebands=1)
    np.testing.assert_allclose(ref.disturbance_lines(conf), [0.28, 0.33, 0.38])
    # lines at or above fs/2 (50.02, 50.07) are dropped; 0.06 - 2 f0 = -0.04 stands for 0.04
    conf = cfg(disturbance_hz=(49.97, 0.06), disturbance_sidebands=2)
    lines = ref.disturbance_lines(conf)
    assert np.all(lines > 0) and np.all(lines < 50)
    np.testing.assert_allclose(lines, [49.87, 49.92, 49.97, 0.04, 0.01, 0.06, 0.11, 0.16])
    # D = floor(fs min(T0/40, 1/(8 f_max), block_s))
    assert ref.block_length(cfg(block_s=1.0)) == 50
    assert ref.block_length(cfg()) == 10
    assert ref.block_length(cfg(disturbance_hz=(2.0,))) == 5           # f_max = 2.15 Hz
    assert ref.block_length(cfg(disturbance_hz=(49.97, 0.06))) == 1
    # 100 * (46 / 40) is 114.99999999999999 in doubles; D is the exact floor, 115
    assert ref.block_length(cfg(dither_period_s=46.0, block_s=2.0)) == 115
    names = ref.regressor_names(cfg(harmonics=2, drift_order=2, disturbance_hz=(0.33,),
                                    disturbance_sidebands=0))
    assert names[:4] == ["cos(phi1)", "sin(phi1)", "u*cos(phi1)", "u*sin(phi1)"]
    assert names[4:6] == ["cos(phi2)", "sin(phi2)"] and names[6:9] == ["1", "u", "u^2"]
    assert len(names) == 11


# --------------------------------------------------------------------------- errors in variables

def test_full_rate_channel_with_quantised_encoder_has_no_eiv_bias():
    k = 100e-6
    t, theta, dtheta, _ = make_record(t_d=1000.0)     # synchronous with the sample grid: worst
    g = (-(1 + k) * dtheta)[:, None]
    enc = np.round(theta / (0.5 * ARCSEC)) * (0.5 * ARCSEC)
    r = estimate(cfg(), t, enc, g)
    assert abs(r.coupling[0] / -(1 + k) - 1) < 0.2e-6
    # the naive alternative, a slope against the differentiated encoder, is biased low
    d = np.gradient(enc, t)[2000:]
    naive = np.dot(d, g[2000:, 0]) / np.dot(d, d)
    assert abs(naive / -(1 + k) - 1) > 1e-6


def test_dither_frequency_off_nominal():
    c, q = 3e-4, 2e-5
    t, theta, _, g = make_record(c=(c,), q=(q,), freq_factor=1.002)
    r = estimate(cfg(), t, theta, g)
    f_true = 1.002 / T0
    assert abs(r.dither_frequency_hz / f_true - 1) < 1e-5
    assert abs(r.coupling[0] / c - 1) < 1e-4
    assert not r.flags & FLAG_FREQUENCY_OFF
    r_tight = estimate(cfg(frequency_tol=1e-3), t, theta, g)
    assert r_tight.flags & FLAG_FREQUENCY_OFF


# --------------------------------------------------------------------------- statistics

def _scatter_trials(noise_fn, seed, trials=200):
    """Short record (20 periods of 2 s at 20 Hz); returns estimates, stds, noise levels."""
    fs, period, theta0 = 20.0, 2.0, 0.05
    conf = EstimatorConfig(fs, theta0, period, channels=1, settle_s=0.0, **PLAIN)
    n = int(20.5 * period * fs)
    t = np.arange(n) / fs
    w = 2 * math.pi / period
    theta = theta0 * np.sin(w * t)
    rng = np.random.default_rng(seed)
    est, std, noise = [], [], []
    for _ in range(trials):
        g = SCATTER_C * theta0 * w * np.cos(w * t) + 1e-4 + noise_fn(rng, n)
        r = estimate(conf, t, theta, g[:, None])
        assert r.periods == 20
        est.append(r.coupling[0])
        std.append(r.coupling_std[0])
        noise.append(r.noise_rad_s[0])
    return np.array(est), np.array(std), np.array(noise)


SCATTER_C = 2e-2


def _assert_honest(est, std):
    scatter = est.std(ddof=1)
    assert abs(est.mean() - SCATTER_C) < 3 * scatter / math.sqrt(len(est))
    ratio = np.sqrt(np.mean(std ** 2)) / scatter
    assert abs(ratio - 1) < 0.15, ratio
    coverage = np.mean(np.abs(est - SCATTER_C) <= 1.96 * std)
    assert 0.90 <= coverage <= 0.98, coverage


def test_ls_uncertainty_matches_scatter_white_noise():
    sigma = 1e-3
    est, std, noise = _scatter_trials(lambda rng, n: sigma * rng.standard_normal(n), seed=20240611)
    _assert_honest(est, std)
    # sigma2 estimates the per-sample white variance
    assert abs(np.sqrt(np.mean(noise ** 2)) / sigma - 1) < 0.05


def test_ls_uncertainty_honest_under_coloured_noise():
    # AR(1) noise, pole 0.9: its spectrum at the dither line is 31x the white level, its
    # broadband variance only 5.3x, so a std from the broadband variance would be 2.4x too
    # small; the per-period projections measure the noise where the signal is.
    est, std, noise = _scatter_trials(
        lambda rng, n: signal.lfilter([1.0], [1.0, -0.9], 1e-3 * rng.standard_normal(n)), seed=7)
    _assert_honest(est, std)


def test_noise_level_is_unbiased_under_white_noise():
    # sigma2 = Z / E with E the exact expectation of the batch residual energy: on white noise
    # its mean over seeds is the per-sample variance, with or without the taper.
    sigma = 1e-5
    for taper in (0, 3):
        est = []
        for seed in range(12):
            t, theta, _, g = make_record(c=(3e-4,), duration=400.0)
            g = g + sigma * np.random.default_rng(seed).standard_normal(g.shape)
            conf = cfg(taper_periods=taper)
            pre = prepare(conf, t, theta, g)
            n = int(pre["bounds"][-1])
            fit = fit_series(conf, pre["bounds"], pre["bad"][:n],
                             np.column_stack([pre["gyro"][:n], pre["dither"][:n]]))
            np.testing.assert_allclose(fit.sigma2, fit.Z / fit.dof, rtol=1e-15)
            est.append(fit.sigma2[0])
        # 12 records x (>= 8 batches x 2 components): the mean scatters by ~7 %
        assert abs(np.mean(est) / sigma ** 2 - 1) < 0.2, (taper, np.mean(est) / sigma ** 2)


# --------------------------------------------------------------------------- bad samples

def test_ls_nan_sample_drops_only_its_block():
    c, q = 3e-4, 4e-5
    t, theta, _, g = make_record(c=(c,), q=(q,), bias=1e-5)
    conf = cfg()
    r0 = estimate(conf, t, theta, g)
    g1 = g.copy()
    g1[33333, 0] = np.nan
    r1 = estimate(conf, t, theta, g1)
    assert abs(r1.coupling[0] / c - 1) < 1e-9 and abs(r1.quadrature[0] / q - 1) < 1e-9
    assert r1.flags & FLAG_NONFINITE and not r1.flags & FLAG_SATURATED
    assert r1.n_nonfinite == 1 and r1.n_saturated == 0
    assert r0.samples_used - r1.samples_used == ref.block_length(conf)
    # a non-finite encoder sample counts the same way
    th2 = theta.copy()
    th2[12345] = np.inf
    r2 = estimate(conf, t, th2, g)
    assert r2.n_nonfinite == 1 and abs(r2.coupling[0] / c - 1) < 1e-9
    # samples inside the settle time are only time-checked
    g3 = g.copy()
    g3[100, 0] = np.nan
    r3 = estimate(conf, t, theta, g3)
    assert r3.n_nonfinite == 0 and r3.flags == 0


def test_ls_saturated_sample_flagged_and_dropped():
    c = 3e-4
    t, theta, _, g = make_record(c=(c,))
    g1 = g.copy()
    g1[44444, 0] = 0.5
    conf = cfg(saturation_rad_s=0.1)
    r = estimate(conf, t, theta, g1)
    assert r.flags == FLAG_SATURATED and r.n_saturated == 1 and r.n_nonfinite == 0
    assert abs(r.coupling[0] / c - 1) < 1e-9
    r_off = estimate(cfg(), t, theta, g1)             # saturation check off: sample used
    assert r_off.flags == 0 and abs(r_off.coupling[0] / c - 1) > 1e-6


# --------------------------------------------------------------------------- flags

def test_flags_few_periods_and_amplitude_off():
    t, theta, _, g = make_record(c=(3e-4,), duration=20.0 + 5 * T0)
    r = estimate(cfg(), t, theta, g)
    assert r.periods == 5 and r.flags == FLAG_FEW_PERIODS
    assert abs(r.coupling[0] / 3e-4 - 1) < 1e-9
    r = estimate(cfg(min_periods=5), t, 1.2 * theta, 1.2 * g)
    assert r.flags == FLAG_AMPLITUDE_OFF
    assert abs(r.dither_amplitude_rad / (1.2 * THETA0) - 1) < 1e-12


# --------------------------------------------------------------------------- errors

@pytest.mark.parametrize("method", ["ls", "paper"])
def test_time_errors(method):
    t, theta, _, g = make_record(c=(3e-4,), duration=100.0)
    conf = cfg(method=method)
    dt = 1 / FS
    cases = {
        "gap": np.concatenate([t[:500], t[501:]]),
        "duplicate": np.concatenate([t[:500], t[499:500], t[500:-1]]),
        "backwards": np.where(np.arange(len(t)) == 500, t[499] - 0.5 * dt, t),
        "rate": t[0] + (t - t[0]) * 1.0013,
    }
    for kind, tt in cases.items():
        n = len(tt)
        with pytest.raises(TimeError) as ei:
            estimate(conf, tt, theta[:n], g[:n])
        msg = str(ei.value)
        expected_index = 500 if kind != "rate" else 193
        assert ei.value.index == expected_index, (kind, msg)
        assert f"sample {expected_index}" in msg and repr(float(tt[expected_index])) in msg
        assert {"gap": "gap", "duplicate": "duplicate", "backwards": "backwards",
                "rate": "rate"}[kind] in msg
    # jitter within time_tol is accepted
    jitter = t + 0.2 * dt * np.sin(np.arange(len(t)))
    estimate(conf, jitter, theta, g)


@pytest.mark.parametrize("method", ["ls", "paper"])
def test_insufficient_data(method):
    conf = cfg(method=method)
    t, theta, _, g = make_record(c=(3e-4,), duration=20.0 + 2 * T0 - 0.01)
    with pytest.raises(InsufficientDataError):
        estimate(conf, t, theta, g)
    t, theta, _, g = make_record(c=(3e-4,), duration=20.0 + 2 * T0)
    r = estimate(conf, t, theta, g)
    assert r.periods == 2
    with pytest.raises(InsufficientDataError):
        estimate(conf, t[:1000], theta[:1000], g[:1000])     # shorter than the settle time
    with pytest.raises(InsufficientDataError):
        estimate(conf, t[:0], theta[:0], g[:0])


@pytest.mark.parametrize("method", ["ls", "paper"])
def test_no_dither(method):
    t, theta, _, g = make_record(c=(3e-4,), duration=300.0)
    conf = cfg(method=method)
    rng = np.random.default_rng(3)
    for dither in (np.zeros_like(theta), 0.04 * theta + 1e-6 * rng.standard_normal(len(t))):
        with pytest.raises(NoDitherError) as ei:
            estimate(conf, t, dither, g)
        res = ei.value.result
        assert res.flags & FLAG_NO_DITHER and np.all(np.isnan(res.coupling))
    r = estimate(conf, t, 0.06 * theta, 0.06 * g)             # above 5 %: runs, flags amplitude
    assert r.flags & FLAG_AMPLITUDE_OFF and not r.flags & FLAG_NO_DITHER


@pytest.mark.parametrize("field,value", [
    ("sample_rate_hz", 0.0), ("sample_rate_hz", -100.0), ("dither_period_s", 0.0),
    ("dither_amplitude_rad", -1.0), ("lpf_order", 0), ("lpf_order", 9), ("lpf_cutoff_hz", 50.0),
    ("lpf_cutoff_hz", 0.0), ("harmonics", 0), ("harmonics", 5), ("drift_order", 3),
    ("drift_order", -1), ("disturbance_sidebands", 4), ("taper_periods", 9), ("channels", 0), ("channels", 4),
    ("disturbance_hz", (0.1, 0.2, 0.3, 0.4, 0.5)), ("method", "fft"), ("dither_period_s", 0.01),
])
def test_invalid_config_names_field(field, value):
    with pytest.raises(ValueError, match=field):
        cfg(**{field: value})


def test_input_shapes_checked():
    t, theta, _, g = make_record(c=(3e-4,), duration=100.0)
    with pytest.raises(ValueError, match="gyro"):
        estimate(cfg(channels=3), t, theta, g)
    with pytest.raises(ValueError, match="dither"):
        estimate(cfg(), t, theta[:-1], g)
    r = estimate(cfg(), t, theta, g[:, 0])        # 1-D gyro accepted for one channel
    assert r.coupling.shape == (1,)


# --------------------------------------------------------------------------- speed

@pytest.mark.parametrize("method", ["ls", "paper"])
def test_speed_620s_100hz_3ch(method):
    t, theta, _, g = make_record(c=(3e-4, -2e-4, 1e-5), q=(0, 0, 0), duration=620.0)
    conf = cfg(channels=3, method=method, disturbance_hz=(1 / 7,))
    best = min(_timed(conf, t, theta, g) for _ in range(3))
    assert best < 1.0, best


def _timed(conf, t, theta, g):
    t0 = time.perf_counter()
    estimate(conf, t, theta, g)
    return time.perf_counter() - t0
