"""A strong ship line closer than half a Rayleigh bin to the dither frequency, on a hand-made
record.

One gyro channel (the line search alone, docs/estimators.md "Line search"): the coupling times
the dither rate, a bias, white noise and one ship line 0.3-0.45 Rayleigh bins from
``f0 = 0.05`` Hz, 30 times the dither response's amplitude. Until the eighteenth round the
search guarded half a bin around every harmonic, so such a line was never modelled. It puts
about j0(pi d) of its amplitude on the coupling (d in bins: 0.81 at 0.35 bins), and what it
leaves in the residual turns slowly over the record, so the noise batches, which take their
projections for independent, do not show it: on ``sea_lines`` with 300 s records (seed 250
north, a heading line 0.35 bins above ``f0``) the vertical gyro was 37000" off with a sigma of
4900", and the x gyro, which borrows its rate, 7.3" off with 0.97". Where the search would stop,
it now goes on down to an eighth of a bin (in a channel the tilt stage does not model), and the
line is found and modelled: its columns overlap the dither line's, which the sigma shows. On
this record, before: no line found, 13000-93000" off with sigmas of 9000-12700" (5-10 sigma on
six of the eight cases); now: within 0.4 sigma, with sigmas of 14-28".

Truth: the coupling put in and the line's frequency.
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


def record(seed: int, offset_bins: float, phase: float):
    t = np.arange(int(T * FS)) / FS
    w0 = 2.0 * math.pi / T0
    theta = THETA0 * np.sin(w0 * t)
    rng = np.random.default_rng(seed)
    gyro = COUPLING * THETA0 * w0 * np.cos(w0 * t) + 1e-6 + NOISE * rng.standard_normal(t.size)
    gyro += LINE * np.cos(2.0 * math.pi * (F0 + offset_bins / T) * t + phase)
    return t, theta, gyro


@pytest.mark.parametrize("offset_bins", [-0.45, -0.3, 0.3, 0.45])
@pytest.mark.parametrize("phase", [0.0, 2.0])
def test_a_line_within_half_a_bin_of_f0_is_modelled_and_sigma_covers_it(offset_bins, phase):
    t, theta, gyro = record(0, offset_bins, phase)
    est = gyrocal.DitherEstimator(FS, T0, THETA0, channels=1, settle_s=0.0)
    est.push(t, theta, gyro[:, None])
    r = est.result()
    f = F0 + offset_bins / T
    lines = np.asarray(r.lines_hz[0])
    assert lines.size and np.min(np.abs(lines - f)) < 0.01 / T, (f, sorted(lines))
    err = (r.coupling[0] - COUPLING) / ARCSEC
    sd = r.coupling_std[0] / ARCSEC
    assert abs(err) < 3.0 * sd, (err, sd)
    # measured 14" (0.45 bins) and 27" (0.3 bins): the price of a line this close, not noise
    assert sd < 60.0, (err, sd)


@pytest.mark.parametrize("offset_bins", [-0.3, 0.3])
def test_a_declared_line_within_half_a_bin_of_f0_is_modelled(offset_bins):
    # The same line declared: it used to be dropped by the same guard (the coupling as wrong as
    # with nothing declared); its frequency is the caller's, so it is taken down to an eighth.
    t, theta, gyro = record(0, offset_bins, 2.0)
    f = F0 + offset_bins / T
    est = gyrocal.DitherEstimator(FS, T0, THETA0, channels=1, settle_s=0.0, disturbance_hz=(f,))
    est.push(t, theta, gyro[:, None])
    r = est.result()
    err = (r.coupling[0] - COUPLING) / ARCSEC
    sd = r.coupling_std[0] / ARCSEC
    assert abs(err) < 3.0 * sd, (err, sd)
    assert sd < 60.0, (err, sd)
