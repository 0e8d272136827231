"""The coupling bound with the sea that no other gyro measures (``gyrocal montecarlo``).

The white-noise bound of :mod:`.montecarlo` counts only the gyros' angle random walk.  At sea a
gyro also senses, at the dither frequency, rates no other gyro measures (the platform's residual
tilt in a horizontal gyro, the heading in the vertical one: :mod:`gyrocal.sim.sea_floor`).  To an
estimator they are noise of density ``S(f0)``, and the asymptotic Cramer-Rao bound of the
in-phase amplitude in stationary noise gives, per channel,

    var(c) = (2 N^2 + S(f0)) / (T (theta0 w0)^2),

with ``N`` the white rate noise density (rad/sqrt(s), one-sided PSD ``2 N^2``) and ``T`` the
time in whole periods after the settle time.  With ``S = 0`` (every sea of lines, a still ship)
it is the white-noise bound exactly.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["sea_coupling_crb"]


def sea_coupling_crb(session, used_samples) -> list:
    """Per experiment, the ``(3,)`` 1-sigma coupling bounds with the unmeasured sea (-).

    Parameters
    ----------
    session : gyrocal.sim.SimSession
        A simulated session (its ``params`` say what the sea was).
    used_samples : callable
        ``used_samples(experiment, fs) -> int``: samples in the whole periods the estimators use.

    Returns
    -------
    list of numpy.ndarray
        One ``(3,)`` array per experiment; ``inf`` where no whole period is used.
    """
    from ..sim.sea_floor import unmeasured_rate_psd

    fs = float(session.sample_rate_hz)
    white = 2.0 * float(session.truth.arw_rad_rts) ** 2      # one-sided PSD, rad^2/s^2/Hz
    out = []
    for e in session.experiments:
        n = used_samples(e, fs)
        if n <= 0:
            out.append(np.full(3, math.inf))
            continue
        f0 = 1.0 / e.dither_period_s
        a = math.radians(e.dither_amplitude_deg) * 2.0 * math.pi * f0
        psd = white + unmeasured_rate_psd(session.params, e.psi_deg, f0)
        out.append(np.sqrt(psd / ((n / fs) * a * a)))
    return out
