"""The part of the simulated sea that no gyro but the one it enters measures.

Every estimator of a coupling sees, besides the gyro's white noise, whatever rate reaches the
gyro at the dither frequency ``f0`` and is measured by no other gyro.  In the ``swell`` scenario
that rate is a stationary random process (docs/simulator.md, "Seas"):

- a horizontal gyro senses the platform's residual tilt rate with unit gain (the residual pitch
  and roll, ``isolation`` times the ship's); the other gyros see it only through their
  misalignment (1e-4 of it), and nothing else in the logs measures it;
- the vertical gyro senses the ship's heading rate with unit gain; the horizontal gyros see it
  only through their misalignment.

Its power spectral density at ``f0`` is therefore noise as far as any estimator can tell: a
record of length ``T`` cannot give a coupling better than the in-phase amplitude of a sinusoid
in noise of that density, ``var(c) = (2 N^2 + S(f0)) / (T (theta0 w0)^2)`` (``N`` the white
rate noise density in rad/sqrt(s), ``2 N^2`` its one-sided PSD; the asymptotic Cramer-Rao bound
in stationary Gaussian noise).  :func:`unmeasured_rate_psd` gives ``S(f)`` from the scenario's
parameters so that ``gyrocal montecarlo`` can report that bound beside the white-noise one.

The random *lines* of ``sea_lines`` and the sinusoids of the other scenarios are deterministic
(an amplitude, a frequency and a phase each): a bound treats them as parameters to estimate, not
as noise, so their density here is 0.
"""
from __future__ import annotations

import math

import numpy as np

from .scenarios import SimParams, scenario_params
from .sea_models import swell_spectrum

__all__ = ["unmeasured_rate_psd"]

DEG = math.pi / 180.0


def _params(p) -> SimParams:
    if isinstance(p, SimParams):
        return p
    return scenario_params("paper2003", dict(p))   # every field is given: the base is moot


def unmeasured_rate_psd(params, psi_deg: float, f_hz: float) -> np.ndarray:
    """One-sided PSD at ``f_hz`` of the sea rate each gyro senses alone, rad^2/s^2/Hz.

    Parameters
    ----------
    params : SimParams or dict
        The scenario's parameters (``SimSession.params`` is such a dict).
    psi_deg : float
        The experiment's azimuth lock angle, deg: the platform's x axis is at ``psi`` from
        the ship's, so a horizontal gyro senses ``cos^2`` and ``sin^2`` shares of the ship's
        residual pitch and roll rates (independent processes in the simulator).
    f_hz : float
        Frequency, Hz (the dither frequency for a coupling's bound).

    Returns
    -------
    numpy.ndarray
        ``(3,)``: the x, y, z gyros' densities.  Zeros unless the sea is ``swell`` and the ship
        moves.  To first order in the dither angle and the misalignments (the dither tilt mixes
        a few per cent of one horizontal tilt rate into the other gyro, at ``f +- f0``).
    """
    p = _params(params)
    if p.sea_model != "swell" or not p.motion:
        return np.zeros(3)
    shape = float(swell_spectrum(p)(float(f_hz)))
    w2 = (2.0 * math.pi * float(f_hz)) ** 2
    tilt = (p.isolation * DEG) ** 2 * w2 * shape
    s_pitch = tilt * p.swell_pitch_rms_deg ** 2
    s_roll = tilt * p.swell_roll_rms_deg ** 2
    c2 = math.cos(math.radians(psi_deg)) ** 2
    s2 = 1.0 - c2
    heading = (p.swell_heading_rms_deg * DEG) ** 2 * w2 * shape
    return np.array([s_pitch * c2 + s_roll * s2, s_pitch * s2 + s_roll * c2, heading])
