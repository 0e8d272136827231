"""The coupling's std next to a ship line near the dither frequency, against its Cramer-Rao bound.

    python bench/line_near_f0_crb.py [periods] [taper_periods]

A gyro channel at sea: the coupling's dither response (a sinusoid at ``f0``), a polynomial
(bias, drift) and one ship line ``m`` Rayleigh bins (``1/T``) from ``f0`` with its dither
sidebands, in white noise. For a line's phases 0.3 and 1.5 rad and offsets of 0.5-3 bins the
table prints, in units of the Cramer-Rao bound of the coupling with the line's amplitude,
phase and frequency unknown (the dither frequency known: the encoder measures it):

- ``free slope``: the design the sea stage had until the fourteenth round, the dither line with
  free slope columns ``u c1, u s1`` (4 columns) and the line's 8 columns;
- ``gyro columns``: the dither line shaped as the dither angle is (2 columns, the coupling and
  the quadrature) and the same 8 line columns (docs/estimators.md, "Data").

Both with the ``ls`` taper (raised-cosine ramps of ``taper_periods`` periods at both ends). The
first column is the bound itself over the white-noise bound without the line. Analytic (the
covariance of weighted least squares, no Monte Carlo), so the numbers are exact for the model.
"""
from __future__ import annotations

import sys

import numpy as np

T0 = 20.0           # dither period, s
FS = 10.0           # samples per second (the block rate of the sea stage)
THETA0 = np.radians(5.0)


def _cov(X: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Covariance per unit noise variance of weighted least squares with weights v."""
    G = np.linalg.inv(X.T @ (v[:, None] * X))
    return G @ (X.T @ ((v * v)[:, None] * X)) @ G


def table(periods: int = 30, taper_periods: int = 3) -> list[tuple]:
    """Rows ``(bins, phase, crb_over_white, free_slope_over_crb, gyro_columns_over_crb)``."""
    T = periods * T0
    t = np.arange(0.0, T, 1.0 / FS)
    u = t / T0
    ubar = periods / 2.0
    w0 = 2.0 * np.pi / T0
    theta = THETA0 * np.sin(w0 * t)
    R = min(taper_periods, periods // 3)

    def ramp(x):
        return np.where(x < R, 0.5 * (1.0 - np.cos(np.pi * x / R)), 1.0) if R > 0 else np.ones_like(x)

    taper = ramp(u) * ramp(periods - u)
    ones = np.ones_like(t)
    c1, s1 = np.cos(w0 * t), np.sin(w0 * t)
    poly = [ones, u, u * u]
    rows = []
    for bins in (0.5, 0.6, 0.73, 0.9, 1.0, 1.3, 2.0, 3.0):
        w = w0 + 2.0 * np.pi * bins / T
        c, s = np.cos(w * t), np.sin(w * t)
        line8 = [c, s, c * theta, s * theta, c * theta ** 2, s * theta ** 2, u * c, u * s]
        for phase in (0.3, 1.5):
            # the bound: the line's amplitude, phase and frequency unknown (its derivative
            # with respect to frequency, t sin(w t + phase), at unit amplitude)
            bound = np.column_stack([c1, s1] + poly + [c, s, t * np.sin(w * t + phase)])
            crb = _cov(bound, ones)[0, 0]
            white = _cov(np.column_stack([c1, s1] + poly), ones)[0, 0]
            ratios = []
            for dither in ([c1, s1, u * c1, u * s1], [c1, s1]):
                X = np.column_stack(dither + poly + line8)
                a = np.zeros(X.shape[1])
                a[0] = 1.0
                if len(dither) == 4:
                    a[2] = ubar      # the centre phasor p_c = b0 + b2 ubar
                ratios.append(float(np.sqrt(a @ _cov(X, taper) @ a / crb)))
            rows.append((bins, phase, float(np.sqrt(crb / white)), ratios[0], ratios[1]))
    return rows


def main(argv: list[str]) -> int:
    periods = int(argv[1]) if len(argv) > 1 else 30
    taper_periods = int(argv[2]) if len(argv) > 2 else 3
    print(f"coupling std over its CRB, {periods} periods, taper {taper_periods} periods")
    print("| line from f0 (bins) | phase (rad) | CRB / white | free slope | gyro columns |")
    print("|---:|---:|---:|---:|---:|")
    for bins, phase, crb, free, gyro in table(periods, taper_periods):
        print(f"| {bins:.2f} | {phase:.1f} | {crb:.2f} | {free:.2f} | {gyro:.2f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
