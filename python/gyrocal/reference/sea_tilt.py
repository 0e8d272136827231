"""Method ``ls`` at sea, the tilt stage: the yaw seen through the platform's residual tilt.

Transcription of docs/estimators.md ("The yaw seen through the residual tilt"), mirrored by
``libgyrocal/src/sea_tilt.cpp``. A horizontal gyro senses, to first order in the platform's
tilt ``tau`` (gyro frame), ``x: tau_x' - K' tau_y`` and ``y: tau_y' + K' tau_x``: every product
of a heading line and a tilt line is a line at ``f_K +- f_t``, and one within half a bin of
``f0`` moves the coupling unseen. One column per horizontal gyro, the vertical rate times the
other gyro's tilt angle, predicts them all with one coefficient; it replaces the found lines
it explains where the channel's residual agrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from .common import EstimatorConfig, InsufficientDataError

__all__ = ["TILT_CHI2_ONE", "VERTICAL", "chi2_99", "ChannelDesign", "tilt_stage"]

#: The 99 % point of chi-square with one degree of freedom (scipy.stats.chi2.ppf(0.99, 1)).
TILT_CHI2_ONE = 6.634896601021214
#: The standard normal's 99 % point (scipy.stats.norm.ppf(0.99)).
_Z99 = 2.3263478740408408
#: The physical coefficient of each horizontal channel's column (x: -K' tau_y, y: +K' tau_x).
TILT_SIGN = (-1.0, 1.0)
#: A trial coefficient within this fraction of the physical one agrees with it.
TILT_AGREE = 0.5
#: The correction at the physical coefficient leaves this fraction of it as a systematic.
TILT_SYSTEMATIC = 0.03
#: A vertical line of at least this fraction of the strongest one's amplitude is a yaw line.
YAW_LINE = 0.01
#: Two lines at a yaw line's mirrored dither sidebands within this factor of each other in
#: squared amplitude (2 in amplitude) are that yaw line seen through the dither.
SIDEBAND_PAIR = 4.0
#: Channel index of the vertical gyro (z).
VERTICAL = 2
_HORIZONTAL = 2


def chi2_99(k: int) -> float:
    """The 99 % point of chi-square with ``k`` degrees of freedom (Wilson-Hilferty)."""
    a = 2.0 / (9.0 * k)
    c = 1.0 - a + _Z99 * math.sqrt(a)
    return k * c * c * c


@dataclass
class ChannelDesign:
    """A channel's design: base columns (common, kinematic, and the tilt column when
    ``tilt``), then its lines (the declared ones first), ``fixed`` lines with 6 columns."""
    Xb: np.ndarray
    lines: list
    n_declared: int
    fixed: list
    tilt: bool = False


def tilt_stage(config: EstimatorConfig, good: np.ndarray, tau: np.ndarray, u: np.ndarray,
               v: np.ndarray, Xg: np.ndarray, g: np.ndarray, ubar: float, guard: float,
               floor_ch: list, designs: list, finals: list,
               line_block: Callable[[float, bool], np.ndarray],
               floor_of: Callable[[np.ndarray], float],
               read: Callable) -> dict:
    """The channels the tilt stage changes, ``{i: (X, fit, beta, e, found, channel_fit)}``,
    with ``designs[i]`` updated in place where the column is kept (docs/estimators.md, "The
    yaw seen through the residual tilt").

    ``Xg`` are the gyro channels' common columns (``sea.gyro_columns``),
    ``finals[i] = (X, fit, beta, e, found)`` each channel's current fit, ``line_block(f,
    fixed)`` a line's columns, ``floor_of(x)`` a block series' white floor, ``read(X, fit,
    beta, e, found, tilt)`` the channel read-out of the sea fit, ``tilt = (shift, sys)`` the
    dither phasor taken out at the physical coefficient and the systematic.
    """
    from .sea import _Wls   # the fit the sea stage uses (import here: sea imports this module)

    if not floor_ch[VERTICAL] > 0:
        return {}
    harmonics = config.harmonics
    f0 = config.f0
    po = 2 + 2 * (harmonics - 1)
    Pg = Xg.shape[1]
    bv = finals[VERTICAL][2]
    rate = np.where(good, g[:, VERTICAL] - Xg[:, 0:2] @ bv[0:2] - Xg[:, po:Pg] @ bv[po:Pg], 0.0)
    # the yaw lines: the vertical lines of at least YAW_LINE times the strongest amplitude
    dv = designs[VERTICAL]
    amp = []
    o = dv.Xb.shape[1]
    for fx in dv.fixed:
        re = bv[o] + (0.0 if fx else bv[o + 6] * ubar)
        im = bv[o + 1] + (0.0 if fx else bv[o + 7] * ubar)
        amp.append(math.sqrt(re * re + im * im))
        o += 6 if fx else 8
    top = max(amp, default=0.0)
    vert = [f for f, a in zip(dv.lines, amp) if a >= YAW_LINE * top]

    # candidates: both horizontal gyros' lines, strongest first (stable)
    cand = []
    for j in range(_HORIZONTAL):
        if not floor_ch[j] > 0:
            continue
        d = designs[j]
        beta = finals[j][2]
        o = d.Xb.shape[1]
        for f, fx in zip(d.lines, d.fixed):
            c, s = beta[o], beta[o + 1]
            cu, su = (0.0, 0.0) if fx else (beta[o + 6], beta[o + 7])
            re, im = c + cu * ubar, s + su * ubar
            cand.append((re * re + im * im, f, c, s, cu, su, j))
            o += 6 if fx else 8
    cand.sort(key=lambda x: -x[0])
    tilt_all: list[float] = []

    def intermod(f):
        return any(abs(f - abs(fa + ft)) < guard or abs(f - abs(fa - ft)) < guard
                   for fa in vert for ft in tilt_all)

    def heading(f):
        # a vertical line or its second harmonic (the earth rate turning with the heading): no tilt
        return any(abs(f - fa) < guard or abs(f - 2.0 * fa) < guard for fa in vert)

    n_tilt = [0, 0]
    cols = [np.zeros(len(v)), np.zeros(len(v))]
    def sideband(k):
        # one of a pair at a yaw line's mirrored dither sidebands (f_K + s f0 and f_K - s f0,
        # s = 1, 2), both lines of the same gyro within SIDEBAND_PAIR of each other in squared
        # amplitude: the vertical rate seen through the dither, no tilt line
        amp2, f, j = cand[k][0], cand[k][1], cand[k][6]
        for fa in vert:
            for s_ in (-2, -1, 1, 2):
                if not abs(f - abs(fa + s_ * f0)) < guard:
                    continue
                mirror = abs(fa - s_ * f0)
                for q, m in enumerate(cand):
                    if q != k and m[6] == j and abs(m[1] - mirror) < guard \
                            and m[0] <= SIDEBAND_PAIR * amp2 and amp2 <= SIDEBAND_PAIR * m[0]:
                        return True
        return False

    for k, (amp2, f, c, s, cu, su, j) in enumerate(cand):
        if heading(f) or intermod(f) or sideband(k):
            continue
        tilt_all.append(f)
        n_tilt[j] += 1
        w = 2.0 * math.pi * f
        ph = w * tau
        cols[1 - j] += ((c + cu * u) * np.sin(ph) - (s + su * u) * np.cos(ph)) / w
    cols = [col * rate for col in cols]

    n_good = int(np.count_nonzero(good))
    changed: dict = {}

    def agrees_with_physical(i, beta_t):
        # the trial's coefficient has the physical one's sign and is within TILT_AGREE of its size
        return beta_t is not None and 1.0 - TILT_AGREE < beta_t * TILT_SIGN[i] < 1.0 + TILT_AGREE

    def unmodelled(i, col, beta_t):
        # the column stays out, and with it what it holds near f0: delta, its dither phasor at
        # a unit coefficient, taken out at the physical coefficient where the trial's agrees
        # (TILT_SYSTEMATIC of it a systematic), else all of it a systematic
        gamma = finals[i][1].solve(col)
        delta = np.array([gamma[0], gamma[1]])
        sgn = TILT_SIGN[i]
        agrees = agrees_with_physical(i, beta_t)
        shift = sgn * delta if agrees else np.zeros(2)
        sys_ = TILT_SYSTEMATIC * delta if agrees else delta
        X, fit, beta, e, found = finals[i]
        changed[i] = (X, fit, beta, e, found, read(X, fit, beta, e, found, (tuple(shift), tuple(sys_))))

    def fixed_at_physical(i, col, beta_t, X_without):
        # a kept column whose coefficient agrees with the physical one: the read-out as if it
        # had been fixed there (Frisch-Waugh: the fixed fit's dither phasor is the free one plus
        # (beta_t - s) delta, delta the column's on the design without it), with TILT_SYSTEMATIC
        # of delta a systematic. Its part near f0 is the dither line over the record, and the
        # free coefficient trades with the coupling along it (docs)
        sgn = TILT_SIGN[i]
        if not agrees_with_physical(i, beta_t):
            return (0.0, 0.0), (0.0, 0.0)
        try:
            gamma = _Wls(X_without, v).solve(col)
        except InsufficientDataError:
            return (0.0, 0.0), (0.0, 0.0)
        delta = np.array([gamma[0], gamma[1]])
        return tuple((sgn - beta_t) * delta), tuple(TILT_SYSTEMATIC * delta)

    for i in range(_HORIZONTAL):
        j = 1 - i
        if n_tilt[j] == 0 or not floor_ch[i] > 0:
            continue
        col = cols[i]
        floor_col = floor_of(col)
        d = designs[i]
        y = g[:, i]
        X_a, _, _, e_a, _ = finals[i]
        rss_a = float(np.sum(v * e_a * e_a))
        lines = list(d.lines[:d.n_declared])
        fixed = list(d.fixed[:d.n_declared])
        saved = 0
        for f, fx in zip(d.lines[d.n_declared:], d.fixed[d.n_declared:]):
            if not heading(f) and intermod(f):
                saved += 6 if fx else 8
                continue
            lines.append(f)
            fixed.append(fx)
        Xb = np.column_stack([d.Xb, col])
        X = np.column_stack([Xb] + [line_block(f, fx) for f, fx in zip(lines, fixed)])
        try:
            fit = _Wls(X, v)
        except InsufficientDataError:
            unmodelled(i, col, None)
            continue
        beta = fit.solve(y)
        beta_t = float(beta[d.Xb.shape[1]])
        if floor_ch[i] > 0 and beta_t ** 2 * floor_col / floor_ch[i] > 0.5:
            unmodelled(i, col, beta_t)      # the errors-in-variables rule of the kinematic columns
            continue
        e = np.where(good, y - X @ beta, 0.0)
        rss_b = float(np.sum(v * e * e))
        s2 = rss_a / max(n_good - X_a.shape[1], 1)
        grow = (rss_b - rss_a) / s2
        if not (grow < chi2_99(saved - 1) if saved > 1 else -grow > TILT_CHI2_ONE):
            unmodelled(i, col, beta_t)
            continue
        found = lines[d.n_declared:]
        designs[i] = ChannelDesign(Xb, lines, d.n_declared, fixed, tilt=True)
        without = np.delete(X, d.Xb.shape[1], axis=1)     # the trial's design less the column
        changed[i] = (X, fit, beta, e, found, read(X, fit, beta, e, found,
                                                   fixed_at_physical(i, col, beta_t, without)))
    return changed
