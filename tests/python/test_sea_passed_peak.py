"""A line search that meets a peak it cannot separate, on a hand-made record.

One gyro channel (the line search alone, docs/estimators.md "Line search"): the coupling times
the dither rate, a bias, white noise and two ship lines. Line A at 0.16 Hz is frequency
modulated (index 0.5, 1.3 Rayleigh bins): after A's own 8 columns, its FM sidebands 1.3 bins
either side are the largest peaks of the residual, and neither is separable (refined, each
walks onto A). Line B at 0.062 Hz, 7 bins above ``f0 = 0.05`` Hz, is a clean sinusoid with less
power than a sideband but far more significant against its own background (about 800 times
the threshold against the sidebands' 140-210 times).

Truth: the coupling put in, and B's frequency. The search used to stop at the first sideband
and never found B, whose leakage moved the coupling by 40-50" with a useless sigma of 835". The
fifteenth round passed over a peak that is not separable, to a more significant one: B found,
the sidebands left in the residual (a sigma of 25"). Since the sixteenth, a peak that is not
separable alone is first tried with its partner, the largest significant peak within 4 bins:
here the other sideband. The two are separable together, so A's sidebands are modelled as a
pair of lines, B is still found, and the sigma is 3.0-3.2" (seeds 0-3).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyrocal

FS = 10.0               # Hz
T0 = 20.0               # dither period, s
PERIODS = 30
T = PERIODS * T0        # s
THETA0 = math.radians(5.0)
COUPLING = 3e-4         # rad (62")
NOISE = 1e-5            # rad/s per sample, white
LINE_A = (5e-3, 0.16)   # rad/s, Hz: frequency modulated, index 0.5 at 1.3 / T
LINE_B = (1e-3, 0.062)  # rad/s, Hz: a clean sinusoid
ARCSEC = math.pi / 648000.0


def record(seed: int):
    t = np.arange(int(T * FS)) / FS
    w0 = 2.0 * math.pi / T0
    theta = THETA0 * np.sin(w0 * t)
    rng = np.random.default_rng(seed)
    fm = 0.5 * np.sin(2.0 * math.pi * (1.3 / T) * t)
    gyro = (COUPLING * THETA0 * w0 * np.cos(w0 * t) + 1e-6
            + LINE_A[0] * np.cos(2.0 * math.pi * LINE_A[1] * t + fm)
            + LINE_B[0] * np.cos(2.0 * math.pi * LINE_B[1] * t + 0.7)
            + NOISE * rng.standard_normal(t.size))
    return t, theta, gyro


@pytest.mark.parametrize("seed", [0, 1])
def test_a_line_behind_a_peak_that_is_not_separable_is_found(seed):
    t, theta, gyro = record(seed)
    est = gyrocal.DitherEstimator(FS, T0, THETA0, channels=1, settle_s=0.0)
    est.push(t, theta, gyro[:, None])
    r = est.result()
    lines = np.asarray(r.lines_hz[0])
    assert np.min(np.abs(lines - LINE_A[1])) < 0.1 / T, lines
    # B is found, where it is (the old search stopped before it: lines were [0.1599])
    assert np.min(np.abs(lines - LINE_B[1])) < 0.1 / T, lines
    # A's sidebands are modelled: a line within a bin of each
    for side in (LINE_A[1] - 1.3 / T, LINE_A[1] + 1.3 / T):
        assert np.min(np.abs(lines - side)) < 1.0 / T, lines
    err = (r.coupling[0] - COUPLING) / ARCSEC
    sd = r.coupling_std[0] / ARCSEC
    assert abs(err) < 4.0 * sd, (err, sd)
    # 3.0-3.2" measured; 25" with the sidebands left in the residual, 835" without B
    assert sd < 10.0, (err, sd)
