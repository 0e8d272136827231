"""Gyro triad model: misaligned input axes, interval-mean sampling, force-feedback lag,
bias, bias drift, angle random walk, output quantisation and saturation.
"""
from __future__ import annotations

import numpy as np
from scipy import signal

from .._names import ARCSEC  # defined once for the whole package
DEG_H = np.pi / 180.0 / 3600.0        # 1 deg/h in rad/s

__all__ = ["misalignment_matrix", "interval_mean", "ff_lag", "bias_drift", "output_stage",
           "ARCSEC", "DEG_H"]


def misalignment_matrix(misalignment_arcsec: dict, scale_factor_ppm: dict) -> np.ndarray:
    """Forward model M: row i = (1 + k_i) u_i, u_i the unit input axis of gyro i in P.

    ``u_i . e_j = m_ij`` exactly (direction cosines); the diagonal component is
    sqrt(1 - m_ij^2 - m_ik^2).
    """
    M = np.zeros((3, 3))
    for i, a in enumerate("xyz"):
        u = np.zeros(3)
        for j, b in enumerate("xyz"):
            if i != j:
                u[j] = misalignment_arcsec[a + b] * ARCSEC
        u[i] = np.sqrt(1.0 - u @ u)
        M[i] = (1.0 + scale_factor_ppm[a] * 1e-6) * u
    return M


def _gauss(nodes: int):
    x, w = np.polynomial.legendre.leggauss(nodes)
    return x, w / 2.0              # weights of the mean over [-1, 1]


def interval_mean(f, t, dt, breakpoints=(), nodes: int = 4) -> np.ndarray:
    """Mean of f over [t_n - dt/2, t_n + dt/2] for every t_n, by Gauss-Legendre quadrature.

    ``f`` maps a 1-D array of times to an array (len, m).  An interval that contains a
    breakpoint (where f is not smooth) is split there and each part integrated separately.
    """
    t = np.asarray(t, dtype=float)
    x, w = _gauss(nodes)
    tt = (t[:, None] + (0.5 * dt) * x[None, :]).ravel()
    vals = np.asarray(f(tt))
    m = vals.shape[1]
    out = np.einsum("nkm,k->nm", vals.reshape(t.size, nodes, m), w)
    for b in breakpoints:
        lo = t - 0.5 * dt
        n = int(np.searchsorted(lo, b, side="left")) - 1    # lo[n] < b
        if n < 0 or not (lo[n] < b < t[n] + 0.5 * dt):
            continue
        a0, a1 = lo[n], t[n] + 0.5 * dt
        parts = []
        for (u0, u1) in ((a0, b), (b, a1)):
            tp = 0.5 * (u0 + u1) + 0.5 * (u1 - u0) * x
            parts.append((u1 - u0) * (w @ np.asarray(f(tp))))
        out[n] = (parts[0] + parts[1]) / dt
    return out


def ff_lag(x: np.ndarray, tau: float, dt: float) -> np.ndarray:
    """First-order lag y' = (x - y) / tau applied to the sampled sequence x (n, m).

    Discrete equivalent for an input linear between samples (first-order hold, exact for
    piecewise-linear x):  y_n = a y_{n-1} + beta x_n + (1 - a - beta) x_{n-1},
    a = exp(-dt/tau), beta = 1 - (tau/dt)(1 - a).  Starts in steady state (y_{-1} = x_0).
    tau = 0 returns x unchanged.
    """
    if tau == 0.0:
        return x
    a = np.exp(-dt / tau)
    beta = 1.0 - (tau / dt) * (1.0 - a)
    b = np.array([beta, 1.0 - a - beta])
    den = np.array([1.0, -a])
    zi = signal.lfilter_zi(b, den)
    y, _ = signal.lfilter(b, den, x, axis=0, zi=zi[:, None] * x[:1, :])
    return y


def bias_drift(n: int, dt: float, rw_rad_s_rts: float, markov_rad_s: float, markov_tau_s: float,
               rng: np.random.Generator) -> np.ndarray:
    """Bias drift (n, 3), rad/s: random walk from 0 (increment std q sqrt(dt)) plus a
    stationary first-order Gauss-Markov process (std sigma, correlation time tau)."""
    z = rng.standard_normal((2, n, 3))      # fixed draw count, whatever is switched on
    out = np.zeros((n, 3))
    if rw_rad_s_rts > 0.0:
        out += np.cumsum(rw_rad_s_rts * np.sqrt(dt) * z[0], axis=0)
    if markov_rad_s > 0.0:
        phi = np.exp(-dt / markov_tau_s)
        e = markov_rad_s * np.sqrt(1.0 - phi * phi) * z[1]
        e[0] = markov_rad_s * z[1, 0]
        out += signal.lfilter([1.0], [1.0, -phi], e, axis=0)
    return out


def output_stage(rate: np.ndarray, lsb: float, max_rate: float) -> np.ndarray:
    """Saturation at +-max_rate (0 = none), then quantisation to lsb (0 = none)."""
    y = rate
    if max_rate > 0.0:
        y = np.clip(y, -max_rate, max_rate)
    if lsb > 0.0:
        y = np.round(y / lsb) * lsb
    return np.ascontiguousarray(y, dtype=np.float64)
