"""True gimbal angle about the dither axis: coarse-alignment transient + dither loop response.

Dither command (s = t - t_d, t_d = settle time):
    u(s) = theta0 sin(w0 s) for s >= 0, 0 before.
Dither loop: theta'' + 2 zeta wn theta' + wn^2 theta = wn^2 u, at rest at s = 0, solved in
closed form (steady-state phasor + homogeneous transient), so theta_dot is the exact
derivative of theta.  ``wn = 0`` means ideal tracking (theta = u).
Coarse alignment (critically damped, starts at rest from offset c0):
    theta_c(t) = c0 (1 + t/tau) exp(-t/tau) for t >= 0 (c0 before),
    theta_c'(t) = -c0 (t / tau^2) exp(-t/tau).
The gimbal angle is theta_c + theta_d (superposition).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DitherLoop", "CoarseTransient", "GimbalAngle"]


@dataclass(frozen=True)
class DitherLoop:
    amplitude: float      # theta0, rad
    omega: float          # w0, rad/s
    t_start: float        # t_d, s
    wn: float = 0.0       # natural frequency, rad/s (0 = ideal tracking)
    zeta: float = 0.7

    def command(self, t):
        t = np.asarray(t, dtype=float)
        s = t - self.t_start
        return np.where(s >= 0.0, self.amplitude * np.sin(self.omega * np.maximum(s, 0.0)), 0.0)

    def _coefficients(self):
        A, w, wn, z = self.amplitude, self.omega, self.wn, self.zeta
        G = wn * wn / complex(wn * wn - w * w, 2.0 * z * wn * w)
        sig = z * wn
        wd = wn * np.sqrt(1.0 - z * z)
        c1 = -A * G.imag
        c2 = (sig * c1 - A * G.real * w) / wd
        return G, sig, wd, c1, c2

    def steady_state_gain(self) -> complex:
        """Closed-loop frequency response at w0 (1 for ideal tracking)."""
        return 1.0 + 0j if self.wn == 0.0 else self._coefficients()[0]

    def evaluate(self, t):
        """(theta, theta_dot) of the loop's response, rad and rad/s."""
        t = np.asarray(t, dtype=float)
        s = np.maximum(t - self.t_start, 0.0)
        on = t >= self.t_start
        A, w = self.amplitude, self.omega
        if A == 0.0:
            return np.zeros(t.shape), np.zeros(t.shape)
        sw, cw = np.sin(w * s), np.cos(w * s)
        if self.wn == 0.0:
            th, thd = A * sw, A * w * cw
        else:
            G, sig, wd, c1, c2 = self._coefficients()
            e = np.exp(-sig * s)
            sd, cd = np.sin(wd * s), np.cos(wd * s)
            th = A * (G.real * sw + G.imag * cw) + e * (c1 * cd + c2 * sd)
            thd = (A * w * (G.real * cw - G.imag * sw)
                   + e * ((-sig * c1 + wd * c2) * cd + (-sig * c2 - wd * c1) * sd))
        return np.where(on, th, 0.0), np.where(on, thd, 0.0)

    def breakpoints(self):
        return (self.t_start,) if self.amplitude != 0.0 else ()


@dataclass(frozen=True)
class CoarseTransient:
    offset: float   # c0, rad
    tau: float      # s

    def evaluate(self, t):
        t = np.asarray(t, dtype=float)
        if self.offset == 0.0:
            return np.zeros(t.shape), np.zeros(t.shape)
        x = np.maximum(t, 0.0) / self.tau
        e = np.exp(-x)
        return self.offset * (1.0 + x) * e, -self.offset * x * e / self.tau

    def breakpoints(self):
        return (0.0,) if self.offset != 0.0 else ()


@dataclass(frozen=True)
class GimbalAngle:
    loop: DitherLoop
    coarse: CoarseTransient

    @classmethod
    def from_params(cls, p):
        deg = np.pi / 180.0
        loop = DitherLoop(amplitude=p.dither_amplitude_deg * deg,
                          omega=2.0 * np.pi / p.dither_period_s,
                          t_start=p.settle_s,
                          wn=2.0 * np.pi * p.dither_loop_hz,
                          zeta=p.dither_loop_zeta)
        return cls(loop, CoarseTransient(p.coarse_offset_deg * deg, p.coarse_tau_s))

    def evaluate(self, t):
        a1, r1 = self.loop.evaluate(t)
        a2, r2 = self.coarse.evaluate(t)
        return a1 + a2, r1 + r2

    def command(self, t):
        return self.loop.command(t)

    def breakpoints(self):
        return tuple(sorted(set(self.loop.breakpoints() + self.coarse.breakpoints())))
