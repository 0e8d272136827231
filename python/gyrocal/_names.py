"""Names and constants shared by every part of gyrocal, defined once.

Pure Python with no heavy import, so the command line's parser (``gyrocal --help``), the file
readers and the simulator can all use it without loading numpy, scipy or the extension.
"""
from __future__ import annotations

import math

__all__ = ["ANGLE_NAMES", "AXES", "GIMBAL_AXES", "ARCSEC", "ARCSEC_PER_RAD", "METHODS",
           "SCENARIO_NAMES", "PRIOR_MISALIGNMENT_RAD", "PRIOR_SCALE_FACTOR"]

#: Misalignment angles m_ij = u_i . e_j (i != j), in the order of the C API's arrays.
ANGLE_NAMES: tuple[str, ...] = ("xy", "xz", "yx", "yz", "zx", "zy")

#: Gyro channels / frame axes, in array order (gx, gy, gz).
AXES: tuple[str, ...] = ("x", "y", "z")

#: Unit vectors of the named gimbal (or platform) frame axes.
GIMBAL_AXES: dict[str, tuple[float, float, float]] = {
    "x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}

#: One arcsecond in radians, and its inverse.
ARCSEC: float = math.pi / 648000.0
ARCSEC_PER_RAD: float = 648000.0 / math.pi

#: Coupling estimators of the C library (``method=``), the default first.
METHODS: tuple[str, ...] = ("ls", "paper")

#: Scenarios of the reference simulator. gyrocal.sim.scenarios checks at import that it
#: defines exactly these, so the command line can list them without importing the simulator
#: (and scipy).
SCENARIO_NAMES: tuple[str, ...] = ("paper2003", "lab", "moored", "sea_lines", "swell")

#: The plan's bound on the installation errors, from which gyrocal.calibrate gives the ``ls``
#: estimator every coupling's prior (docs/estimators.md "References"): the 1-sigma of each
#: misalignment angle, rad (1e-3 rad, about 206 arcsec), and of each scale-factor error,
#: dimensionless (1e-3, 1000 ppm). Far above what the calibration measures, so a prior only
#: matters where the data determine a coupling worse than that (the vertical gyro in swell).
#: Here so that the command line's defaults need no numpy.
PRIOR_MISALIGNMENT_RAD: float = 1e-3
PRIOR_SCALE_FACTOR: float = 1e-3
