"""Two strong lines straddling f0, over a grid of their phases: how often the search fails.

    python bench/line_pair_phases.py [--seeds 2] [--step-deg 45]

One channel (the line search alone), the record of tests/python/test_sea_line_pair.py: 10 Hz,
31 dither periods of 20 s, 5 deg, a coupling of 3e-4 rad, white noise of 1e-5 rad/s, and lines of
1.2e-2 and 1e-2 rad/s at 0.94 Rayleigh bins below and 0.76 above f0. For every pair of phases on
the grid and every noise seed it runs ``DitherEstimator`` (the C library) and prints the
coupling error in sigmas and the sigma (arcsec), then a summary: records more than 4 sigma off,
records with a useless sigma (over 1000"), and the largest |error|/sigma.

Run it with two builds of the library on PYTHONPATH to compare them.
"""
from __future__ import annotations

import argparse
import math

import numpy as np

import gyrocal

FS = 10.0
T0 = 20.0
PERIODS = 31
THETA0 = math.radians(5.0)
COUPLING = 3e-4
NOISE = 1e-5
ARCSEC = math.pi / 648000.0


def run(p1: float, p2: float, seed: int) -> tuple[float, float]:
    """(error / sigma, sigma in arcsec) of one record."""
    T = PERIODS * T0
    f0 = 1.0 / T0
    t = np.arange(int(T * FS)) / FS
    w0 = 2.0 * math.pi / T0
    theta = THETA0 * np.sin(w0 * t)
    rng = np.random.default_rng(seed)
    gyro = (COUPLING * THETA0 * w0 * np.cos(w0 * t) + 1e-6
            + 1.2e-2 * np.cos(2.0 * math.pi * (f0 - 0.94 / T) * t + p1)
            + 1.0e-2 * np.cos(2.0 * math.pi * (f0 + 0.76 / T) * t + p2)
            + NOISE * rng.standard_normal(t.size))
    est = gyrocal.DitherEstimator(FS, T0, THETA0, channels=1, settle_s=0.0)
    est.push(t, theta, gyro[:, None])
    r = est.result()
    return (r.coupling[0] - COUPLING) / r.coupling_std[0], r.coupling_std[0] / ARCSEC


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--step-deg", type=float, default=45.0)
    a = ap.parse_args()
    phases = np.radians(np.arange(0.0, 360.0, a.step_deg))
    z_all, sd_all = [], []
    for p1 in phases:
        for p2 in phases:
            row = [run(p1, p2, seed) for seed in range(a.seeds)]
            z_all += [z for z, _ in row]
            sd_all += [sd for _, sd in row]
            print(f"{math.degrees(p1):5.0f} {math.degrees(p2):5.0f} deg  "
                  + "  ".join(f"{z:+7.1f} sigma ({sd:8.1f}\")" for z, sd in row), flush=True)
    z, sd = np.abs(np.array(z_all)), np.array(sd_all)
    print(f"{z.size} records: {int(np.sum(z > 4))} more than 4 sigma off, "
          f"{int(np.sum((sd > 1000) & (z <= 4)))} more with a sigma over 1000\"; "
          f"largest |error|/sigma {z.max():.1f}; sigma {sd.min():.1f}-{sd.max():.1f}\"")


if __name__ == "__main__":
    main()
