"""Ship motion and the residual platform motion it leaves (angles with exact rates).

Ship heading (the azimuth is rotation-locked to the ship, so the platform yaws with it):
    K(t) = K0 + K1 sin(2 pi t / T_K + phi_K)
Ship pitch / roll, seen by the platform through the isolation ratio ``iso``:
    p(t) = iso * P sin(2 pi t / T_p + phi_p),   r(t) = iso * R sin(2 pi t / T_r + phi_r)
Azimuth lock control error (bounded by ``A`` in absolute value):
    a(t) = (A / J) sum_j sin(2 pi f_j t + phi_j),  f_j log-uniform in [fmin, fmax]
The ``sea_lines`` and ``swell`` seas (``sea_model``) replace the single heading / pitch / roll
lines by the sums of :mod:`.sea_models`, drawn from their own generator.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .sea_models import draw_sea_lines, draw_swell

#: The manifest (and the estimator) take at most this many declared base lines.
MAX_DECLARED_LINES = 4

ARCSEC = np.pi / 648000.0
DEG = np.pi / 180.0

__all__ = ["ShipMotion", "Sinusoids"]


@dataclass(frozen=True)
class Sinusoids:
    """offset + sum_j amp_j sin(w_j t + phase_j) with its exact derivative."""

    offset: float
    amp: np.ndarray      # (J,)
    omega: np.ndarray    # (J,) rad/s
    phase: np.ndarray    # (J,) rad

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        ang = np.full(t.shape, self.offset)
        rate = np.zeros(t.shape)
        for a, w, ph in zip(self.amp, self.omega, self.phase):
            if a == 0.0:
                continue
            x = w * t + ph
            ang += a * np.sin(x)
            rate += a * w * np.cos(x)
        return ang, rate

    @property
    def is_constant(self) -> bool:
        return not np.any(self.amp != 0.0)


def _sin1(offset, amp, period, phase):
    return Sinusoids(float(offset), np.array([amp], float), np.array([2 * np.pi / period]),
                     np.array([phase], float))


@dataclass(frozen=True)
class ShipMotion:
    heading: Sinusoids   # K(t), rad
    pitch: Sinusoids     # residual platform pitch iso * p_ship(t), rad
    roll: Sinusoids      # residual platform roll iso * r_ship(t), rad
    az_error: Sinusoids  # azimuth lock error, rad
    disturbance_hz: tuple  # the lines a crew could declare (what declare_sea writes), Hz
    sea: dict = field(default_factory=dict)  # truth of the random seas (lines, autopilot)

    @classmethod
    def from_params(cls, p, rng: np.random.Generator,
                    rng_sea: np.random.Generator | None = None) -> "ShipMotion":
        """Draw the per-experiment phases / lock-error lines from ``rng`` (always the same
        number of draws, so switching motion off does not shift other random streams).  The
        random seas (``sea_model`` ``lines`` or ``swell``) draw from ``rng_sea`` only."""
        ph = rng.uniform(0.0, 2 * np.pi, 3)
        J = int(p.az_lock_error_components)
        f = np.exp(rng.uniform(np.log(p.az_lock_error_fmin_hz), np.log(p.az_lock_error_fmax_hz), J))
        fph = rng.uniform(0.0, 2 * np.pi, J)
        if not p.random_phases:
            ph = np.array([p.heading_phase_deg, p.pitch_phase_deg, p.roll_phase_deg]) * DEG
        on = 1.0 if p.motion else 0.0
        iso = p.isolation
        heading = _sin1(p.heading_deg * DEG, on * p.heading_amp_deg * DEG, p.heading_period_s, ph[0])
        pitch = _sin1(0.0, on * iso * p.pitch_amp_deg * DEG, p.pitch_period_s, ph[1])
        roll = _sin1(0.0, on * iso * p.roll_amp_deg * DEG, p.roll_period_s, ph[2])
        a = on * p.az_lock_error_arcsec * ARCSEC / max(J, 1)
        az = Sinusoids(0.0, np.full(J, a), 2 * np.pi * f, fph)
        lines = []
        for s, period in ((heading, p.heading_period_s), (pitch, p.pitch_period_s),
                          (roll, p.roll_period_s)):
            if not s.is_constant:
                lines.append(1.0 / period)
        dist = []
        for x in sorted(lines):
            if not dist or abs(x - dist[-1]) > 1e-12 * x:
                dist.append(x)
        # The yaw rate seen through the residual tilt (and the tilt rates through the yawing
        # frame) puts lines at the heading frequency plus and minus each tilt frequency; the
        # estimator takes at most four lines, so the bases come first.
        if not heading.is_constant:
            f_h = 1.0 / p.heading_period_s
            for s_, period in ((pitch, p.pitch_period_s), (roll, p.roll_period_s)):
                if s_.is_constant:
                    continue
                for x in (abs(f_h - 1.0 / period), f_h + 1.0 / period):
                    if len(dist) < 4 and x > 0 and all(abs(x - d) > 1e-9 for d in dist):
                        dist.append(x)
        dist = tuple(dist)
        if p.sea_model == "sinusoid":
            return cls(heading, pitch, roll, az, dist)
        if rng_sea is None:
            raise ValueError(f"sea_model {p.sea_model!r} needs its own generator (rng_sea)")
        if p.sea_model == "lines":
            sea = draw_sea_lines(p, rng_sea)
        else:
            sea = draw_swell(p, rng_sea)
        heading = Sinusoids(p.heading_deg * DEG, on * sea.heading[0], 2 * np.pi * sea.heading[1],
                            sea.heading[2])
        pitch = Sinusoids(0.0, on * iso * sea.pitch[0], 2 * np.pi * sea.pitch[1], sea.pitch[2])
        roll = Sinusoids(0.0, on * iso * sea.roll[0], 2 * np.pi * sea.roll[1], sea.roll[2])
        dist = ()
        if p.sea_model == "lines" and p.motion:
            # the gyros see rates: rank the lines by the platform rate amplitude they carry
            # (heading lines at full size, tilt lines through the isolation ratio) and keep as
            # many as a manifest can declare
            rate = [(a * w, w / (2 * np.pi)) for s_ in (heading, pitch, roll)
                    for a, w in zip(s_.amp, s_.omega)]
            rate.sort(reverse=True)
            dist = tuple(sorted(f for _, f in rate[:MAX_DECLARED_LINES]))
        return cls(heading, pitch, roll, az, dist, sea.info)

    def factors(self, t):
        """Rotation factors Rz(K) Rx(p) Ry(r) Rz(a) of R_NG (N -> gimbal, before dither)."""
        out = []
        for axis, s in ((2, self.heading), (0, self.pitch), (1, self.roll), (2, self.az_error)):
            if s.is_constant and s.offset == 0.0:
                continue
            ang, rate = s(t)
            out.append((axis, ang, rate))
        return out
