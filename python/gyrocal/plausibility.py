"""Is a solved model one that an INS could have?  (SPEC §7, docs/cli.md "Plausibility")

A units or plan mistake in a manifest does not make the solver fail: it returns a confident,
precise and wrong model -- psi given in radians gives m_xy = 206187" +- 0.000, a rate unit of
deg/h declared for a rad/s log a -99.97 % scale factor.  These checks catch what no installed
gyro triad can show and name the likely mistake:

- per experiment, the measured coupling vector of the three gyros is the dither direction
  seen through M: its length must be 1 within :data:`COUPLING_NORM_TOL` (a unit factor away
  from 1 means the rate and angle units disagree), and it must point within
  :data:`DIRECTION_LIMIT_DEG` of the direction the manifest's dither axis and psi give (else
  the axis or psi is wrong; radians for degrees are recognised);
- (both beyond the limit by more than 5 times the coupling's own 1-sigma)
- the solved angles must be within :data:`ANGLE_LIMIT_ARCSEC` and the scale-factor errors
  within :data:`SCALE_LIMIT_PPM`.

The thresholds are far outside any real installation (a few arcmin, a few hundred ppm) and far
inside what the mistakes give.
"""
from __future__ import annotations

import math

import numpy as np

from ._errors import InvalidInputError
from ._names import ARCSEC_PER_RAD, GIMBAL_AXES

__all__ = ["ImplausibleModelError", "check_experiment", "check_model", "ANGLE_LIMIT_ARCSEC",
           "SCALE_LIMIT_PPM", "COUPLING_NORM_TOL", "DIRECTION_LIMIT_DEG"]

#: Largest plausible misalignment angle, arcsec (1 deg).
ANGLE_LIMIT_ARCSEC = 3600.0
#: Largest plausible scale-factor error, ppm (1 %).
SCALE_LIMIT_PPM = 1.0e4
#: Largest plausible relative deviation of an experiment's coupling-vector length from 1.
COUPLING_NORM_TOL = 0.05
#: Largest plausible angle between the measured coupling vector and the declared dither
#: direction, deg (twice the angle limit: two angles of one row add up).
DIRECTION_LIMIT_DEG = 2.0

_SIGMAS = 5.0   # measured uncertainty allowed on top of each limit
_OVERRIDE = "pass --allow-implausible (allow_implausible=True) to keep this model anyway"
# (factor, what differs by it): unit pairs whose ratio a wrong declaration shows
_FACTORS = ((ARCSEC_PER_RAD, "rad/s and deg/h (or rad and arcsec)"),
            (180.0 / math.pi, "rad/s and deg/s (or rad and deg)"),
            (3600.0, "deg/s and deg/h (or deg and arcsec)"))


class ImplausibleModelError(InvalidInputError):
    """The solved model (or one experiment's coupling) is one no INS could have: a units or
    plan mistake in the session.  Exit code 3 in the command line."""


def dither_direction(axis, psi_deg: float) -> np.ndarray:
    """The dither direction in the platform frame, ``d = Rz(psi)^T a`` (docs/solver.md)."""
    a = np.asarray(GIMBAL_AXES[axis] if isinstance(axis, str) else axis, dtype=float)
    c, s = math.cos(math.radians(psi_deg)), math.sin(math.radians(psi_deg))
    return np.array([c * a[0] + s * a[1], -s * a[0] + c * a[1], a[2]])


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    cosang = float(np.dot(u, v) / (np.linalg.norm(u) * np.linalg.norm(v)))
    return math.degrees(math.acos(max(-1.0, min(1.0, cosang))))


def _units_hint(norm: float, units: str | None) -> str:
    for factor, pair in _FACTORS:
        for f, word in ((factor, "times"), (1.0 / factor, "1 /")):
            if abs(norm / f - 1.0) <= 0.05:
                ratio = f"{factor:.6g} times" if word == "times" else f"1/{factor:.6g}"
                return (f"it is {ratio} what it should be, the factor between {pair}: the units "
                        f"declared for the log{f' ({units})' if units else ''} are not the ones "
                        f"it was written in")
    return ("the gyro rates and the dither angle are not in the declared units, or the log's "
            "columns are not the gyros and the dither")


def _plan_hint(coupling: np.ndarray, axis, psi_deg: float, psi_key: str) -> str:
    """Which declaration would fit the measured coupling, if a simple mistake explains it."""
    candidates = []
    if abs(psi_deg) <= 2 * math.pi + 1e-6:
        candidates.append((axis, math.degrees(psi_deg),
                           f"{psi_key} = {psi_deg:g} looks like radians "
                           f"({math.degrees(psi_deg):.6g} deg fits the measured coupling)"))
    for name in ("x", "y", "z"):
        if name != axis:
            candidates.append((name, psi_deg, f"dither_axis {name!r} fits the measured coupling, "
                                              f"not {axis!r}: wrong axis declared"))
    for p in (0.0, 90.0, 180.0, 270.0, -90.0):
        if abs(p - psi_deg) > 1e-9:
            candidates.append((axis, p, f"psi {p:g} deg fits the measured coupling, not "
                                        f"{psi_deg:g}: wrong psi declared"))
    # the first that fits, in order of how common the mistake is (radians for degrees first:
    # 1.5708 "deg" fits as well as 90 deg does)
    for axis_c, psi_c, hint in candidates:
        if _angle_deg(coupling, dither_direction(axis_c, psi_c)) <= DIRECTION_LIMIT_DEG:
            return hint
    return "check dither_axis and psi (a wrong axis, psi in radians, or psi off by 90 deg?)"


def check_experiment(where: str, name: str, coupling, coupling_std, axis, psi_deg: float,
                     psi_key: str = "psi_deg", units: str | None = None) -> None:
    """Raise :class:`ImplausibleModelError` if one experiment's measured coupling vector is
    not the declared dither direction seen by a real gyro triad (length 1, direction within
    :data:`DIRECTION_LIMIT_DEG`).  ``where`` starts the message (``FILE:LINE``); channels
    without a finite positive std are not measured, and the check needs all three."""
    c = np.asarray(coupling, dtype=float)
    sd = np.asarray(coupling_std, dtype=float)
    if not (np.all(np.isfinite(c)) and np.all(np.isfinite(sd) & (sd > 0))):
        return
    norm = float(np.linalg.norm(c))
    # A measurement is implausible only beyond the limits by more than its own uncertainty:
    # a channel ruined by noise (std ~1) says nothing, and is reported as unmeasured instead.
    slack = _SIGMAS * float(np.sqrt(np.sum(sd ** 2)))
    head = f"{where}: experiment {name!r}: implausible"
    if not abs(norm - 1.0) <= COUPLING_NORM_TOL + slack:
        raise ImplausibleModelError(
            f"{head} dither coupling: the three gyros see {norm:.6g} times the dither rate "
            f"(a real triad sees 1 +- {COUPLING_NORM_TOL:g}); {_units_hint(norm, units)}; "
            f"{_OVERRIDE}")
    if axis is None:
        return
    off = _angle_deg(c, dither_direction(axis, psi_deg))
    if off > DIRECTION_LIMIT_DEG + math.degrees(slack / max(norm, 1e-300)):
        raise ImplausibleModelError(
            f"{head} dither direction: the gyros see the dither {off:.3g} deg away from where "
            f"dither_axis {axis!r} at {psi_key} = {psi_deg:g} puts it (a real installation: "
            f"< {DIRECTION_LIMIT_DEG:g} deg); {_plan_hint(c, axis, psi_deg, psi_key)}; "
            f"{_OVERRIDE}")


def check_model(where: str, misalignment_arcsec: dict, scale_factor_ppm: dict,
                misalignment_sigma_arcsec: dict | None = None,
                scale_factor_sigma_ppm: dict | None = None) -> None:
    """Raise :class:`ImplausibleModelError` naming every angle beyond
    :data:`ANGLE_LIMIT_ARCSEC` and scale-factor error beyond :data:`SCALE_LIMIT_PPM` by more
    than 5 of its 1-sigma (None or NaN entries, the unobservable ones, are skipped; a value
    that uncertain is reported by its sigma, not as a confident number)."""
    sa = misalignment_sigma_arcsec or {}
    ss = scale_factor_sigma_ppm or {}

    def beyond(v, limit, sigma):
        sigma = sigma if sigma is not None and math.isfinite(sigma) else 0.0
        return v is not None and math.isfinite(v) and abs(v) > limit + _SIGMAS * sigma

    bad = []
    for k, v in misalignment_arcsec.items():
        if beyond(v, ANGLE_LIMIT_ARCSEC, sa.get(k)):
            bad.append(f"m_{k} = {v:.6g} arcsec (limit {ANGLE_LIMIT_ARCSEC:g})")
    for k, v in scale_factor_ppm.items():
        if beyond(v, SCALE_LIMIT_PPM, ss.get(k)):
            bad.append(f"k_{k} = {v:.6g} ppm = {v / 1e4:.4g} % (limit {SCALE_LIMIT_PPM:g} ppm)")
    if bad:
        raise ImplausibleModelError(
            f"{where}: implausible solved model: {'; '.join(bad)}: no INS is installed that "
            f"far off; a units or plan mistake (wrong units of the log, a wrong dither_axis "
            f"or psi, psi in radians); {_OVERRIDE}")
