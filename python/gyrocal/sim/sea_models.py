"""Random seas for the ``sea_lines`` and ``swell`` scenarios (docs/simulator.md, "Seas").

Both draw from their own generator (``rng_sea``), never from the motion stream of the
sinusoidal scenarios, so ``paper2003`` / ``lab`` / ``moored`` stay bitwise identical.

- :func:`draw_sea_lines`: a few non-harmonic lines per axis (heading, pitch, roll), periods
  log-uniform, none within ``sea_harmonic_guard`` (relative) of a multiple of f0/2, all lines
  more than ``sea_line_spacing_hz`` apart (one bin of a 500 s record; independent of the
  duration, so a seed's sea is the same at every record length).
- :func:`swell_spectrum` / :func:`draw_swell`: a two-peak wave spectrum (a JONSWAP wind sea
  plus a Pierson-Moskowitz long swell), synthesised as many sinusoids at random frequencies,
  plus a slow autopilot heading oscillation.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import quad

DEG = np.pi / 180.0

__all__ = ["SeaAxes", "draw_sea_lines", "swell_spectrum", "draw_swell", "near_half_dither_harmonic"]

#: Rejection sampling gives up after this many tries of one line (bad parameters, not bad luck).
_MAX_TRIES = 10000


@dataclass(frozen=True)
class SeaAxes:
    """Ship angles before isolation as (amp rad, freq Hz, phase rad) arrays per axis."""

    heading: tuple   # (amp, f_hz, phase) arrays, heading oscillation about K0
    pitch: tuple
    roll: tuple
    info: dict       # what the truth records (lines, autopilot), JSON-ready


def near_half_dither_harmonic(f_hz: float, f0_hz: float, guard: float) -> bool:
    """True if ``f_hz`` lies within ``guard * k f0/2`` of some ``k f0/2`` (k >= 1)."""
    half = 0.5 * f0_hz
    k = max(1, int(round(f_hz / half)))
    return any(abs(f_hz - j * half) < guard * j * half for j in (k - 1, k, k + 1) if j >= 1)


def draw_sea_lines(p, rng: np.random.Generator) -> SeaAxes:
    """Draw ``sea_lines_per_axis`` lines for heading, pitch and roll.

    Per axis the total amplitude (sum of the lines' amplitudes, deg) is uniform in the
    scenario's range and split by weights uniform in [0.5, 1.5].  A period is redrawn while its
    frequency is within ``sea_harmonic_guard`` (relative) of k f0/2 or within
    ``sea_line_spacing_hz`` of a line already drawn (any axis).
    """
    f0 = 1.0 / p.dither_period_s
    sep = p.sea_line_spacing_hz
    lo, hi = np.log(p.sea_period_min_s), np.log(p.sea_period_max_s)
    J = int(p.sea_lines_per_axis)
    taken: list[float] = []
    axes = []
    for name, (amin, amax) in (("heading", (p.sea_heading_min_deg, p.sea_heading_max_deg)),
                               ("pitch", (p.sea_tilt_min_deg, p.sea_tilt_max_deg)),
                               ("roll", (p.sea_tilt_min_deg, p.sea_tilt_max_deg))):
        freqs = []
        for _ in range(J):
            for _try in range(_MAX_TRIES):
                f = 1.0 / np.exp(rng.uniform(lo, hi))
                if (not near_half_dither_harmonic(f, f0, p.sea_harmonic_guard)
                        and all(abs(f - g) > sep for g in taken)):
                    break
            else:
                raise ValueError(f"sea_lines: cannot place {J} lines per axis in "
                                 f"[{p.sea_period_min_s}, {p.sea_period_max_s}] s with the "
                                 f"harmonic guard {p.sea_harmonic_guard} and spacing {sep} Hz")
            freqs.append(f)
            taken.append(f)
        total = rng.uniform(amin, amax) * DEG
        w = rng.uniform(0.5, 1.5, J)
        amp = total * w / w.sum()
        phase = rng.uniform(0.0, 2 * np.pi, J)
        axes.append((amp, np.array(freqs), phase))
    info = {"model": "sea_lines"}
    for name, (amp, f, ph) in zip(("heading", "pitch", "roll"), axes):
        info[name] = {"freq_hz": f.tolist(), "amp_deg": (amp / DEG).tolist(),
                      "phase_rad": ph.tolist()}
    return SeaAxes(axes[0], axes[1], axes[2], info)


def _pm(f, fp):
    """Pierson-Moskowitz shape f^-5 exp(-5/4 (fp/f)^4) (Hs and constants drop out)."""
    f = np.asarray(f, dtype=float)
    return f ** -5.0 * np.exp(-1.25 * (fp / f) ** 4)


def _jonswap(f, fp, gamma):
    f = np.asarray(f, dtype=float)
    sigma = np.where(f <= fp, 0.07, 0.09)
    return _pm(f, fp) * gamma ** np.exp(-((f - fp) ** 2) / (2.0 * sigma ** 2 * fp ** 2))


def swell_spectrum(p):
    """The unit-variance swell shape S^(f) (1/Hz) on [swell_fmin_hz, swell_fmax_hz], 0 outside.

    ``S^ = (1 - a) J(f; Tp, gamma) / int J + a PM(f; T_long) / int PM`` with both integrals
    over the band; an axis with rms angle sigma has S(f) = sigma^2 S^(f) (rad^2/Hz).
    """
    fmin, fmax = p.swell_fmin_hz, p.swell_fmax_hz
    fp, fl, g, a = 1.0 / p.swell_peak_period_s, 1.0 / p.swell_long_period_s, p.swell_gamma, \
        p.swell_long_fraction
    nj = quad(lambda f: float(_jonswap(f, fp, g)), fmin, fmax, points=[fp], limit=200)[0]
    npm = quad(lambda f: float(_pm(f, fl)), fmin, fmax, points=[fl], limit=200)[0]

    def shape(f):
        f = np.asarray(f, dtype=float)
        inside = (f >= fmin) & (f <= fmax)
        fc = np.clip(f, fmin, fmax)
        s = (1.0 - a) * _jonswap(fc, fp, g) / nj + a * _pm(fc, fl) / npm
        return np.where(inside, s, 0.0)

    return shape


def _synthesise(shape, p, rms_rad, rng):
    """N components, f_i ~ U[fmin, fmax] iid, a_i = sqrt(2 S(f_i) (fmax - fmin) / N), random
    phases: the expected power spectrum is S (each component's power a_i^2/2 is S(f_i) times
    the mean frequency spacing)."""
    N = int(p.swell_components)
    f = rng.uniform(p.swell_fmin_hz, p.swell_fmax_hz, N)
    phase = rng.uniform(0.0, 2 * np.pi, N)
    amp = rms_rad * np.sqrt(2.0 * shape(f) * (p.swell_fmax_hz - p.swell_fmin_hz) / N)
    return amp, f, phase


def draw_swell(p, rng: np.random.Generator) -> SeaAxes:
    """Heading, pitch and roll from the swell spectrum.  The heading also carries the autopilot
    line (period uniform in [autopilot_period_min_s, max], amplitude uniform in
    [autopilot_amp_min_deg, max], random phase), appended as its last component."""
    shape = swell_spectrum(p)
    h = _synthesise(shape, p, p.swell_heading_rms_deg * DEG, rng)
    pi = _synthesise(shape, p, p.swell_pitch_rms_deg * DEG, rng)
    ro = _synthesise(shape, p, p.swell_roll_rms_deg * DEG, rng)
    T_ap = rng.uniform(p.autopilot_period_min_s, p.autopilot_period_max_s)
    a_ap = rng.uniform(p.autopilot_amp_min_deg, p.autopilot_amp_max_deg) * DEG
    ph_ap = rng.uniform(0.0, 2 * np.pi)
    h = (np.append(h[0], a_ap), np.append(h[1], 1.0 / T_ap), np.append(h[2], ph_ap))
    info = {"model": "swell", "components_per_axis": int(p.swell_components),
            "autopilot": {"period_s": float(T_ap), "amp_deg": float(a_ap / DEG),
                          "phase_rad": float(ph_ap)}}
    return SeaAxes(h, pi, ro, info)
