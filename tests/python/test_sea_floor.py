"""The unmeasured sea density of gyrocal.sim.sea_floor against the simulated platform itself.

The truth here is the simulator's own kinematics: the exact body rate of the platform
(``platform_body_rate``) for many seeds of the swell, with and without the residual tilt, is
projected on the dither frequency as a coupling estimator does; the spread of that projection
over seeds is the density the bound must use.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyrocal.sim.kinematics import earth_rate_enu
from gyrocal.sim.scenarios import scenario_params
from gyrocal.sim.sea_floor import unmeasured_rate_psd
from gyrocal.sim.ship_motion import ShipMotion
from gyrocal.sim.simulator import experiment_streams, platform_body_rate, sea_stream


class _NoDither:
    """A gimbal held at 0: the sea alone."""

    def evaluate(self, t):
        return np.zeros_like(t), np.zeros_like(t)


def _projected_variance(p_on, p_off, psi_deg, seeds, T=600.0, fs=1.0):
    """Per-axis mean of (c^2 + s^2)/2 over seeds: c, s the in-phase and quadrature amplitudes
    at f0 of the platform rate with the sea of ``p_on`` less that of ``p_off``."""
    f0 = 1.0 / p_on.dither_period_s
    t = np.arange(int(T * fs)) / fs
    cw, sw = np.cos(2 * np.pi * f0 * t), np.sin(2 * np.pi * f0 * t)
    w_ie = earth_rate_enu(math.radians(p_on.latitude_deg))
    acc = np.zeros(3)
    for seed in seeds:
        rates = []
        for p in (p_on, p_off):
            motion = ShipMotion.from_params(p, experiment_streams(seed, 0)[0], sea_stream(seed, 0))
            rates.append(platform_body_rate(t, motion, _NoDither(), "x", math.radians(psi_deg), w_ie))
        x = rates[0] - rates[1]
        c = 2.0 / t.size * (cw @ x)
        s = 2.0 / t.size * (sw @ x)
        acc += (c * c + s * s) / 2.0
    return acc / len(seeds), T, f0


@pytest.mark.parametrize("psi_deg", [0.0, 30.0])
def test_residual_tilt_density_is_what_the_horizontal_gyros_sense(psi_deg):
    # no lock error: its lines (0.5-5 Hz) would alias at this test's 1 Hz sampling (the swell
    # band ends at 0.4 Hz)
    on = scenario_params("swell", {"az_lock_error_arcsec": 0.0})
    off = scenario_params("swell", {"az_lock_error_arcsec": 0.0, "isolation": 0.0})
    var, T, f0 = _projected_variance(on, off, psi_deg, range(100))
    want = unmeasured_rate_psd(on, psi_deg, f0) / T
    # 200 chi-square(1) draws: relative std of the mean 10 %
    assert var[0] == pytest.approx(want[0], rel=0.3)
    assert var[1] == pytest.approx(want[1], rel=0.3)
    if psi_deg == 0.0:
        # the roll (5 deg rms, about the ship's y axis) is the larger sea; the y gyro senses it
        assert var[1] > 2.0 * var[0]


def test_heading_density_is_what_the_vertical_gyro_senses():
    on = scenario_params("swell", {"az_lock_error_arcsec": 0.0, "isolation": 0.0})
    off = scenario_params("swell", {"az_lock_error_arcsec": 0.0, "isolation": 0.0, "motion": False})
    var, T, f0 = _projected_variance(on, off, 0.0, range(100))
    want = unmeasured_rate_psd(on, 0.0, f0) / T
    assert var[2] == pytest.approx(want[2], rel=0.3)


@pytest.mark.parametrize("scenario", ["paper2003", "lab", "moored", "sea_lines"])
def test_seas_of_lines_have_no_density(scenario):
    # lines are parameters to estimate (an amplitude, frequency and phase each), not noise
    p = scenario_params(scenario)
    assert np.array_equal(unmeasured_rate_psd(p.to_dict(), 0.0, 0.05), np.zeros(3))


def test_still_swell_has_no_density():
    p = scenario_params("swell", {"motion": False})
    assert np.array_equal(unmeasured_rate_psd(p, 90.0, 0.05), np.zeros(3))
