"""Pure numpy/scipy reference implementations of the dither estimators.

Written independently from docs/estimators.md, in plain whole-array form, so that the C
library (``gyrocal._core``) can be checked against it to 1e-10 relative.

    >>> from gyrocal.reference import EstimatorConfig, estimate
    >>> cfg = EstimatorConfig(sample_rate_hz=100.0, dither_amplitude_rad=0.0873, dither_period_s=20.0)
    >>> res = estimate(cfg, t, dither, gyro)          # gyro: (n, channels)

``estimate`` raises ``TimeError`` (timestamps off the grid), ``InsufficientDataError`` (fewer
than two whole periods, singular regression) and ``NoDitherError`` (dither below 5 % of
nominal; the flagged result is in ``exc.result``).  Invalid configurations raise
``ValueError`` naming the field, when the config is constructed.
"""

from __future__ import annotations

import numpy as np

try:
    import scipy  # noqa: F401 - optional dependency of the package, needed here
except ImportError:
    raise ImportError("the reference estimators need scipy: pip install 'gyrocal[sim]'") from None

from .common import (
    FLAG_AMPLITUDE_OFF, FLAG_FEW_PERIODS, FLAG_FREQUENCY_OFF, FLAG_NO_DITHER, FLAG_NONFINITE,
    FLAG_NOT_SETTLED, FLAG_SATURATED, FLAG_SPIKES, EstimatorConfig, EstimatorResult,
    InsufficientDataError, NoDitherError, ReferenceError, TimeError, block_length, disturbance_lines, regressor_names,
)
from .least_squares import estimate_ls
from .lockin import estimate_paper

__all__ = [
    "EstimatorConfig", "EstimatorResult", "estimate", "estimate_ls", "estimate_paper",
    "disturbance_lines", "block_length", "regressor_names",
    "ReferenceError", "InsufficientDataError", "TimeError", "NoDitherError",
    "FLAG_NOT_SETTLED", "FLAG_FEW_PERIODS", "FLAG_AMPLITUDE_OFF", "FLAG_FREQUENCY_OFF",
    "FLAG_NONFINITE", "FLAG_SATURATED", "FLAG_NO_DITHER", "FLAG_SPIKES",
]


def estimate(config: EstimatorConfig, t: np.ndarray, dither: np.ndarray,
             gyro: np.ndarray) -> EstimatorResult:
    """Estimate coupling and quadrature per gyro channel with ``config.method``.

    ``t`` (n,) log time in s, ``dither`` (n,) measured gimbal angle in rad, ``gyro``
    (n, channels) rates in rad/s.
    """
    if config.method == "ls":
        return estimate_ls(config, t, dither, gyro)
    if config.method == "paper":
        return estimate_paper(config, t, dither, gyro)
    raise ValueError(f"method must be 'ls' or 'paper', got {config.method!r}")
