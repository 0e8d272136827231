"""Reported values against independent truth, where the old tests only checked presence or
round trips (mutation survivors of issue 14): the calibration's scale factors and their sigmas
against the simulator's truth, and the unit factors against constants written here.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from gyrocal.calibration import calibrate
from gyrocal.files import Units, read_log
from gyrocal.files import units as units_mod
from gyrocal.sim import simulate

DEG = math.pi / 180.0          # independent of the package's tables
ARCSEC = DEG / 3600.0


@pytest.fixture(scope="module")
def lab():
    return simulate("lab", seed=11, duration_s=400)


def test_scale_factors_match_the_simulator_truth(lab):
    cal = calibrate(lab)
    for axis, truth_ppm in lab.truth.scale_factor_ppm.items():
        got, sigma = cal.scale_factor_ppm[axis], cal.scale_factor_sigma_ppm[axis]
        assert got is not None and sigma is not None, axis
        # White-noise floor: the full-rate coupling's std is about sigma_g / (theta0 w0
        # sqrt(N / 2)) = 1.45e-6 / (0.0274 * sqrt(20000)) ~ 0.37 ppm for this 400 s record,
        # so sigma is a fraction of a ppm: never the value itself, nor a variance (1e-7 ppm).
        assert 0.1 < sigma < 5.0, (axis, sigma)
        assert abs(got - truth_ppm) <= max(5.0 * sigma, 2.0), (axis, got, truth_ppm, sigma)
    # the truth is 60..120 ppm: a factor 1e3 (ppm written as 1e-3 units) cannot pass above
    assert min(abs(v) for v in lab.truth.scale_factor_ppm.values()) >= 50.0


def test_unit_factors_are_the_physical_constants():
    assert units_mod.ANGLE_UNITS["rad"] == 1.0
    assert math.isclose(units_mod.ANGLE_UNITS["deg"], DEG, rel_tol=1e-15)
    assert math.isclose(units_mod.ANGLE_UNITS["arcsec"], ARCSEC, rel_tol=1e-15)
    assert units_mod.RATE_UNITS["rad/s"] == 1.0
    assert math.isclose(units_mod.RATE_UNITS["deg/s"], DEG, rel_tol=1e-15)
    assert math.isclose(units_mod.RATE_UNITS["deg/h"], DEG / 3600.0, rel_tol=1e-15)
    assert math.isclose(Units(angle="deg").angle_factor * 180.0, math.pi, rel_tol=1e-15)


@pytest.mark.parametrize("angle,rate", [("deg", "deg/s"), ("arcsec", "deg/h"), ("rad", "rad/s")])
def test_a_log_in_other_units_reads_as_si(tmp_path, angle, rate):
    # The file is written here with numpy's own conversions, not the package's table, so a
    # wrong factor in the table (deg/s as deg/h, an inverted deg) fails.
    n = 50
    t = np.arange(n) / 100.0
    dither_rad = 0.087 * np.sin(0.3 * np.arange(n))
    gyro_rad_s = 1e-3 * np.cos(np.outer(np.arange(n), [0.1, 0.2, 0.3]))
    to_angle = {"deg": np.rad2deg(1.0), "arcsec": np.rad2deg(1.0) * 3600.0, "rad": 1.0}[angle]
    to_rate = {"deg/s": np.rad2deg(1.0), "deg/h": np.rad2deg(1.0) * 3600.0, "rad/s": 1.0}[rate]
    path = tmp_path / "log.csv"
    with open(path, "w") as f:
        f.write("t,dither,gx,gy,gz\n")
        for i in range(n):
            g = gyro_rad_s[i] * to_rate
            f.write(",".join(repr(float(v)) for v in (t[i], dither_rad[i] * to_angle, *g)) + "\n")
    log = read_log(path, units=Units(angle=angle, rate=rate))
    np.testing.assert_allclose(log.dither, dither_rad, rtol=1e-14, atol=0)
    np.testing.assert_allclose(log.gyro, gyro_rad_s, rtol=1e-14, atol=0)
