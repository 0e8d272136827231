"""How :meth:`gyrocal.Calibration.report` shows the coupling priors one experiment's estimator
was given (``ExperimentResult.coupling_prior`` / ``coupling_prior_std``).

:func:`gyrocal.calibrate` builds each experiment's priors from two plan bounds (one 1-sigma
for every misalignment angle, one for every scale-factor error; the CLI's
``--prior-misalignment-arcsec`` / ``--prior-scale-factor-ppm``), so the report gives those two
numbers back in the CLI's units when the recorded priors are exactly of that form.  Priors of
another form (``estimator_options`` given by hand) are shown as recorded: nominal coupling and
its 1-sigma per channel.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from ._names import ARCSEC_PER_RAD

__all__ = ["prior_text", "plan_bounds"]

# Recovered bounds must reproduce the recorded sigmas to rounding: anything looser is a prior
# of another form, and printing two bounds for it would misstate what the estimator used.
_RTOL = 1e-9


def plan_bounds(mu: Any, std: Any) -> tuple[float, float] | None:
    """The plan bounds ``(misalignment_rad, scale_factor)`` that give these priors, or None.

    Parameters
    ----------
    mu, std : array_like, shape (3,)
        Recorded nominal couplings and their 1-sigma (-).

    Returns
    -------
    tuple of float or None
        The two 1-sigma bounds when ``mu`` is a unit vector ``d`` and
        ``std_i**2 == d_i**2 scale_factor**2 + (1 - d_i**2) misalignment_rad**2`` (the form of
        :func:`gyrocal.plan_coupling_prior`) determines them; None otherwise (e.g. a dither
        along a body diagonal, where only one combination of the two is known).
    """
    d = np.asarray(mu, dtype=float)
    s = np.asarray(std, dtype=float)
    if d.shape != (3,) or s.shape != (3,) or not (np.all(np.isfinite(d)) and np.all(np.isfinite(s))):
        return None
    if abs(float(d @ d) - 1.0) > 1e-9:
        return None
    d2 = d * d
    a = np.column_stack([1.0 - d2, d2])     # unknowns: misalignment^2, scale_factor^2
    if np.linalg.cond(a) > 1e6:
        return None
    x, *_ = np.linalg.lstsq(a, s * s, rcond=None)
    if np.any(x < -_RTOL * float(np.max(s * s))):
        return None
    m, k = math.sqrt(max(float(x[0]), 0.0)), math.sqrt(max(float(x[1]), 0.0))
    # d_i = cos(90 deg) is 6e-17, not 0: a bound of 0 comes back as rounding noise
    tiny = _RTOL * float(np.max(s))
    m, k = (0.0 if m <= tiny else m), (0.0 if k <= tiny else k)
    back = np.sqrt(d2 * k * k + (1.0 - d2) * m * m)
    if not np.allclose(back, s, rtol=_RTOL, atol=_RTOL * float(np.max(s))):
        return None
    return m, k


def prior_text(method: str, mu: Any, std: Any) -> str:
    """One line on the priors of one experiment, for the report.

    Parameters
    ----------
    method : str
        The experiment's estimator method; ``paper`` uses no prior.
    mu, std : array_like, shape (3,)
        Recorded nominal couplings and their 1-sigma (-); a sigma of 0 means no prior.

    Returns
    -------
    str
        ``"priors off"`` (all sigmas 0), the plan bounds in arcsec and ppm, or the
        per-channel nominal coupling and 1-sigma.
    """
    s = np.asarray(std, dtype=float)
    if method == "paper":
        return "priors none (method paper uses none)"
    if not np.any(s > 0):
        return "priors off"
    bounds = plan_bounds(mu, s)
    if bounds is not None:
        m, k = bounds
        # a bound of 0 gave its channels sigma 0, which the estimator reads as "no prior"
        mis = f"{m * ARCSEC_PER_RAD:.4g} arcsec" if m > 0 else "off"
        scale = f"{k * 1e6:.4g} ppm" if k > 0 else "off"
        return f"priors (1-sigma) misalignment {mis}, scale factor {scale}"
    channels = ", ".join(
        f"g{a} {float(c):.6g} +- {float(sd):.3g}" if sd > 0 else f"g{a} none"
        for a, c, sd in zip("xyz", np.asarray(mu, dtype=float), s))
    return f"priors (coupling, 1-sigma) {channels}"
