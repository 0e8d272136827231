"""Method ``paper``: the paper's lock-in, exactly as docs/estimators.md defines it.

Mix each gyro channel with the nominal reference ``cos(w0 (t~ - t_d))`` (and ``sin`` for the
quadrature), low-pass with ``scipy.signal.butter(N, fc, fs=fs, output='sos')`` through
``scipy.signal.sosfilt`` from zero state at the first used sample, and read the mean of the
output over the complete periods after ``lpf_settle_s``: ``c = 2 w1 / (theta0 w0)``.
The dither amplitude/frequency/phase come from the ``ls`` regression of the dither angle.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy import signal

from .common import (
    FLAG_NO_DITHER, FLAG_NOT_SETTLED, EstimatorConfig, EstimatorResult, NoDitherError, ceil_tol,
)
from .least_squares import NO_DITHER_FRACTION, dither_readout, fit_series, prepare

__all__ = ["estimate_paper", "noise_bandwidth_hz", "lowpass_sos"]


def noise_bandwidth_hz(config: EstimatorConfig) -> float:
    """B_n = fc (pi/(2N)) / sin(pi/(2N)), the Butterworth filter's noise bandwidth."""
    a = math.pi / (2.0 * config.lpf_order)
    return config.cutoff_hz * a / math.sin(a)


def lowpass_sos(config: EstimatorConfig) -> np.ndarray:
    return signal.butter(config.lpf_order, config.cutoff_hz, btype="low",
                         fs=float(config.sample_rate_hz), output="sos")


def _hold_bad(x: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Replace the rows of bad samples by the previous row fed to the filter (0 before the
    first good one): a sample-and-hold over runs of bad samples."""
    if not bad.any():
        return x
    idx = np.where(bad, -1, np.arange(bad.shape[0]))
    idx = np.maximum.accumulate(idx)
    out = x[np.maximum(idx, 0)]
    out[idx < 0] = 0.0
    return out


def estimate_paper(config: EstimatorConfig, t, dither, gyro) -> EstimatorResult:
    pre = prepare(config, t, dither, gyro)
    bounds, K, M = pre["bounds"], pre["K"], pre["M"]
    nch = config.channels
    dt = config.dt
    t_start = pre["t_start"]
    t_d = t_start if math.isnan(config.dither_start_s) else float(config.dither_start_s)

    # dither amplitude / frequency / phase from the ls regression of the dither angle alone
    n = int(bounds[-1])
    fit = fit_series(config, bounds, pre["bad"][:n], pre["dither"][:n, None])
    amp, f_m, phase, dflags = dither_readout(config, complex(fit.phasor[0]),
                                             complex(fit.slope[0]), t_start)
    flags = pre["flags"] | dflags

    # mix with the nominal reference (nominal time t~_n - t_d = (t_start - t_d) + m dt)
    arg = config.w0 * ((t_start - t_d) + np.arange(M) * dt)
    ref_c, ref_s = np.cos(arg), np.sin(arg)
    g = pre["gyro"]
    with np.errstate(invalid="ignore"):
        mixed = np.concatenate([g * ref_c[:, None], g * ref_s[:, None]], axis=1)   # (M, 2 nch)
    mixed = _hold_bad(mixed, pre["bad"])

    # low-pass: scipy's sos structure, zero initial state at m = 0
    y = signal.sosfilt(lowpass_sos(config), mixed, axis=0)

    # read-out window: complete periods k >= k_e, k_e first k with round(k N0) >= n_settle
    n_settle = ceil_tol(config.filter_settle_s * float(config.sample_rate_hz))
    scale = 2.0 / (float(config.dither_amplitude_rad) * config.w0)
    window_k = np.nonzero(bounds[:-1] >= n_settle)[0]
    nan = np.full(nch, np.nan)
    if window_k.size == 0:
        flags |= FLAG_NOT_SETTLED
        latest = y[M - 1]
        coupling, quadrature = scale * latest[:nch], scale * latest[nch:]
        c_std, q_std = nan.copy(), nan.copy()
        samples_used = 0
    else:
        lo, hi = int(bounds[window_k[0]]), int(bounds[-1])
        yw = y[lo:hi]
        w1 = yw.mean(axis=0)
        T_w = (hi - lo) * dt
        s_y = yw.std(axis=0, ddof=1) if hi - lo > 1 else np.full(2 * nch, np.nan)
        std_w1 = s_y / math.sqrt(2.0 * noise_bandwidth_hz(config) * T_w)
        coupling, quadrature = scale * w1[:nch], scale * w1[nch:]
        c_std, q_std = scale * std_w1[:nch], scale * std_w1[nch:]
        samples_used = hi - lo

    H = config.aperture_response(config.f0)
    if H != 1.0:
        # the lock-in reads H(f0) (c - i q) against the nominal reference: divide it out; its
        # two outputs are taken as independent for the std (docs, "Sampling aperture")
        rho = (coupling - 1j * quadrature) / H
        k = 1.0 / H
        coupling, quadrature = rho.real, -rho.imag
        c_std, q_std = (np.hypot(k.real * c_std, k.imag * q_std),
                        np.hypot(k.imag * c_std, k.real * q_std))
    res = EstimatorResult(
        coupling=coupling, quadrature=quadrature, coupling_std=c_std, quadrature_std=q_std,
        noise_rad_s=nan.copy(), bias_rad_s=nan.copy(), periods=K, samples_used=samples_used,
        dither_amplitude_rad=amp, dither_frequency_hz=f_m, dither_phase_rad=phase, flags=flags,
        n_nonfinite=pre["n_nonfinite"], n_saturated=pre["n_saturated"], n_spikes=pre["n_spikes"])
    if flags & FLAG_NO_DITHER:
        res = dataclasses.replace(res, coupling=nan.copy(), quadrature=nan.copy(),
                                  coupling_std=nan.copy(), quadrature_std=nan.copy())
        raise NoDitherError(
            f"measured dither amplitude {amp!r} rad is below {NO_DITHER_FRACTION} x nominal "
            f"{config.dither_amplitude_rad!r} rad", res)
    return res
