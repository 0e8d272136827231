"""A strong ship line closer than half a Rayleigh bin to the dither frequency, on a hand-made
record, and the same record without it.

One gyro channel (the line search alone, docs/estimators.md "Line search" and "A line beside
f0"): the coupling times the dither rate, a bias, white noise and, where asked, one ship line
0.3-0.45 Rayleigh bins from ``f0 = 0.05`` Hz at 30 times the dither response's amplitude. The
search guards half a bin around every harmonic, so until the nineteenth round such a line was
never modelled. It puts about j0(pi d) of its amplitude on the coupling (d in bins: 0.81 at
0.35 bins), and what it leaves in the residual turns slowly over the record, so the noise
batches do not show it. Before: no line found, 13000-93000" off with sigmas of 9000-12700"
(5-10 sigma on six of the eight cases). Now a line beside f0 is fitted where the search stops,
and kept if it moves the coupling by more than 4 sigma of the difference.

Truth: the coupling put in, the line's frequency, and (without the line) that there is none.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyrocal

FS = 10.0               # Hz
T0 = 20.0               # dither period, s
PERIODS = 15
T = PERIODS * T0        # s: the record of whole periods (settle_s = 0)
F0 = 1.0 / T0           # Hz
THETA0 = math.radians(5.0)
COUPLING = 3e-4         # rad (62")
NOISE = 1e-5            # rad/s per sample, white
LINE = 1.4e-2           # rad/s: the ship line's amplitude, 30x the dither response
ARCSEC = math.pi / 648000.0


def record(seed: int, offset_bins: float | None, phase: float = 0.0):
    """Time (s), dither angle (rad) and gyro rate (rad/s); no line if offset_bins is None."""
    t = np.arange(int(T * FS)) / FS
    w0 = 2.0 * math.pi / T0
    theta = THETA0 * np.sin(w0 * t)
    rng = np.random.default_rng(seed)
    gyro = COUPLING * THETA0 * w0 * np.cos(w0 * t) + 1e-6 + NOISE * rng.standard_normal(t.size)
    if offset_bins is not None:
        gyro += LINE * np.cos(2.0 * math.pi * (F0 + offset_bins / T) * t + phase)
    return t, theta, gyro


def estimate(t, theta, gyro, **options):
    est = gyrocal.DitherEstimator(FS, T0, THETA0, channels=1, settle_s=0.0, **options)
    est.push(t, theta, gyro[:, None])
    return est.result()


@pytest.mark.parametrize("offset_bins", [-0.45, -0.3, 0.3, 0.45])
@pytest.mark.parametrize("phase", [0.0, 2.0])
def test_a_line_within_half_a_bin_of_f0_is_modelled_and_sigma_covers_it(offset_bins, phase):
    r = estimate(*record(0, offset_bins, phase))
    f = F0 + offset_bins / T
    lines = np.asarray(r.lines_hz[0])
    assert lines.size and np.min(np.abs(lines - f)) < 0.01 / T, (f, sorted(lines))
    err = (r.coupling[0] - COUPLING) / ARCSEC
    sd = r.coupling_std[0] / ARCSEC
    assert abs(err) < 3.0 * sd, (err, sd)
    # the price of a line this close (the white-noise sigma is 2")
    assert sd < 60.0, (err, sd)


@pytest.mark.parametrize("seed", range(6))
def test_no_line_is_taken_beside_f0_where_there_is_none(seed):
    # The same record without the line: a free line beside f0 would cost the coupling most of
    # its precision (the sigma grows 10-100x), so it is kept only on evidence.
    r = estimate(*record(seed, None))
    lines = np.asarray(r.lines_hz[0])
    assert not np.any(np.abs(lines - F0) < 0.5 / T), sorted(lines)
    err = (r.coupling[0] - COUPLING) / ARCSEC
    sd = r.coupling_std[0] / ARCSEC
    # the white-noise sigma is 1.8-2.3" here (a line beside f0 would make it 10-100x)
    assert abs(err) < 4.0 * sd and sd < 3.0, (err, sd)


@pytest.mark.parametrize("offset_bins", [-0.3, 0.3])
def test_a_declared_line_within_half_a_bin_of_f0_is_modelled(offset_bins):
    # The same line declared: it used to be dropped by the search's guard (the coupling as
    # wrong as with nothing declared); its frequency is the caller's, taken down to an eighth.
    f = F0 + offset_bins / T
    r = estimate(*record(0, offset_bins, 2.0), disturbance_hz=(f,))
    err = (r.coupling[0] - COUPLING) / ARCSEC
    sd = r.coupling_std[0] / ARCSEC
    assert abs(err) < 3.0 * sd, (err, sd)
    assert sd < 60.0, (err, sd)
