"""How far the reference estimator moves when its input moves by rounding.

C and the reference agree to 1e-10 on couplings where the computation is well conditioned
(docs/estimators.md, "Implementation"). Where it is not (a weak line found in a second pass,
whose frequency sits on a flat objective: paper2003 seed 3 north, the vertical gyro, moves by
3e-9 of its coupling between OPENBLAS_NUM_THREADS=1 and 2 in the reference alone), no second
implementation can agree better than the reference agrees with itself. ``jitter`` measures that:
the reference on the gyro data scaled by ``1 +- 2^-50`` (4 ulps), the larger move per channel.
"""
from __future__ import annotations

import numpy as np

from gyrocal import reference

#: the input's relative perturbation (4 ulps of a double)
EPS = 2.0 ** -50


def jitter(config: reference.EstimatorConfig, t: np.ndarray, dither: np.ndarray, gyro: np.ndarray,
           r: reference.EstimatorResult) -> tuple[np.ndarray, np.ndarray]:
    """The reference's coupling move (rad) and coupling_std move (relative) per channel."""
    d_c = np.zeros_like(r.coupling)
    d_s = np.zeros_like(r.coupling_std)
    for eps in (EPS, -EPS):
        p = reference.estimate(config, t, dither, gyro * (1.0 + eps))
        d_c = np.maximum(d_c, np.abs(p.coupling - r.coupling))
        d_s = np.maximum(d_s, np.abs(p.coupling_std / r.coupling_std - 1.0))
    return d_c, d_s


def bounds(config: reference.EstimatorConfig, t: np.ndarray, dither: np.ndarray, gyro: np.ndarray,
           c, r: reference.EstimatorResult, c_tol: np.ndarray, s_rtol: float,
           margin: float = 10.0) -> tuple[np.ndarray, np.ndarray, bool]:
    """The C-vs-reference bounds for C's result ``c``: ``c_tol`` (rad, per channel) and
    ``s_rtol`` where C meets them; else widened to ``margin`` times the reference's own jitter
    (computed only then, it costs two reference runs). The third value says which."""
    if (np.all(np.abs(c.coupling - r.coupling) <= c_tol)
            and np.all(np.abs(c.coupling_std / r.coupling_std - 1.0) <= s_rtol)):
        return np.asarray(c_tol), np.asarray(s_rtol), False
    d_c, d_s = jitter(config, t, dither, gyro, r)
    return np.maximum(c_tol, margin * d_c), np.maximum(s_rtol, margin * d_s), True
