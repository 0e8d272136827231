"""Two strong lines straddling the dither frequency, on a hand-made record.

One gyro channel (the line search alone, docs/estimators.md "Line search"): the coupling times
the dither rate, a bias, white noise and two ship lines, 0.94 Rayleigh bins below and 0.76
above ``f0 = 0.05`` Hz, of 20 and 17 times the dither response's amplitude. Refined with the
other absent, the first line found is pulled by the second; which way depends on the phases:

- "not separable" (phases 2.78, 2.04 rad): it walks into the spacing rule around f0, and so
  does it refined with every found line, since there is none. The search used to pass over the
  peak and stop (the second is less significant): no line at all, 7000" off with a sigma of
  19000" (honest, useless);
- "walks" (phases 0, 1.57 rad): it settles 0.14 bins below its frequency, 0.09 bins from its
  peak. Its dither sideband columns then fit part of the second line (a line at f has columns at
  |f - 2 f0|, the mirror of f about f0), the search took the leftover at f + 2 f0 as a line of
  its own and never found the second: 24700" off with a sigma of 2500" (a confident wrong
  number).

Truth: the coupling put in and the two frequencies. A new line that is not separable, or that
walks more than 0.05 bins from its peak, is now tried together with the largest significant
peak within 4 Rayleigh bins of it (the walked one kept if its fit is not better by the 99 %
point of chi-square(8)), and both lines are found where they are.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyrocal

FS = 10.0               # Hz
T0 = 20.0               # dither period, s
PERIODS = 31
T = PERIODS * T0        # s
F0 = 1.0 / T0           # Hz
THETA0 = math.radians(5.0)
COUPLING = 3e-4         # rad (62")
NOISE = 1e-5            # rad/s per sample, white
#: rad/s, Hz: the two lines
LINES = ((1.2e-2, F0 - 0.94 / T), (1.0e-2, F0 + 0.76 / T))
#: rad: their phases in each case
PHASES = {"not separable": (2.78, 2.04), "walks": (0.0, 1.57)}
ARCSEC = math.pi / 648000.0


def record(seed: int, phases: tuple[float, float]):
    t = np.arange(int(T * FS)) / FS
    w0 = 2.0 * math.pi / T0
    theta = THETA0 * np.sin(w0 * t)
    rng = np.random.default_rng(seed)
    gyro = COUPLING * THETA0 * w0 * np.cos(w0 * t) + 1e-6 + NOISE * rng.standard_normal(t.size)
    for (a, f), phase in zip(LINES, phases):
        gyro += a * np.cos(2.0 * math.pi * f * t + phase)
    return t, theta, gyro


@pytest.mark.parametrize("case", sorted(PHASES))
@pytest.mark.parametrize("seed", [0, 1])
def test_two_lines_within_a_bin_of_f0_are_found_as_a_pair(seed, case):
    t, theta, gyro = record(seed, PHASES[case])
    est = gyrocal.DitherEstimator(FS, T0, THETA0, channels=1, settle_s=0.0)
    est.push(t, theta, gyro[:, None])
    r = est.result()
    lines = np.asarray(r.lines_hz[0])
    for _, f in LINES:
        assert np.min(np.abs(lines - f)) < 0.01 / T, (f, sorted(lines))
    err = (r.coupling[0] - COUPLING) / ARCSEC
    sd = r.coupling_std[0] / ARCSEC
    assert abs(err) < 3.0 * sd, (err, sd)
    # measured 7.8" and 6.6" (seeds 0, 1): the two lines' columns overlap the dither line's
    assert sd < 20.0, (err, sd)
