"""A ship line under a Rayleigh bin from the dither frequency, on a hand-made record.

One gyro channel (the line search alone, docs/estimators.md "Method ls at sea"): the coupling
times the dither rate, a bias, one sinusoid ``m`` bins (``1/T``) above ``f0`` and white noise.
Truth: the coupling put in, and the white-noise bound of its std, ``sqrt(2 sigma^2 / (N
(theta0 w0)^2))`` (docs/cli.md, ``montecarlo``); the bound with the line's amplitude, phase and
frequency unknown is 1.5-1.7x that at 0.6-0.73 bins (bench/line_near_f0_crb.py).

With free slope columns on the gyro's dither line (the sea stage until the fourteenth round)
the coupling's sigma was 8-12x the white bound at 0.65 bins; with the gyro columns (the dither
line shaped as the dither angle) 2.5-3.8x (analytic: about 3x there, and sigma is itself an
estimate with some 18 % scatter).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyrocal

FS = 10.0               # Hz
T0 = 20.0               # dither period, s
PERIODS = 30
THETA0 = math.radians(5.0)
COUPLING = 3e-4         # rad (62")
NOISE = 1e-5            # rad/s per sample, white
LINE_RATE = 2e-3        # rad/s, the ship line's amplitude in this gyro


def record(bins: float, phase: float, seed: int):
    t = np.arange(int(PERIODS * T0 * FS)) / FS
    w0 = 2.0 * math.pi / T0
    theta = THETA0 * np.sin(w0 * t)
    f_line = 1.0 / T0 + bins / (PERIODS * T0)
    rng = np.random.default_rng(seed)
    gyro = (COUPLING * THETA0 * w0 * np.cos(w0 * t) + 1e-6
            + LINE_RATE * np.cos(2.0 * math.pi * f_line * t + phase) + NOISE * rng.standard_normal(t.size))
    return t, theta, gyro


def white_bound(n: int) -> float:
    return math.sqrt(2.0 * NOISE ** 2 / (n * (THETA0 * 2.0 * math.pi / T0) ** 2))


@pytest.mark.parametrize("bins,phase", [(0.65, 0.3), (0.73, 1.5), (0.8, 2.5)])
def test_the_coupling_next_to_a_line_under_a_bin_from_f0_has_a_useful_and_honest_sigma(bins, phase):
    ratios, z = [], []
    for seed in range(4):
        t, theta, gyro = record(bins, phase, seed)
        est = gyrocal.DitherEstimator(FS, T0, THETA0, channels=1, settle_s=0.0)
        est.push(t, theta, gyro[:, None])
        r = est.result()
        assert r.flag_names == [], r.flag_names
        # the line was found, near where it is
        f_line = 1.0 / T0 + bins / (PERIODS * T0)
        assert np.min(np.abs(np.asarray(r.lines_hz[0]) - f_line)) < 0.1 / (PERIODS * T0), r.lines_hz[0]
        ratios.append(r.coupling_std[0] / white_bound(r.samples_used))
        z.append((r.coupling[0] - COUPLING) / r.coupling_std[0])
    assert max(ratios) < 4.5, ratios
    assert max(abs(v) for v in z) < 4.0, z
