"""Exact rotation kinematics (no small-angle formula).

An attitude is a product of elementary rotations ``R = A_1 A_2 ... A_n`` with
``A_k = R_{axis_k}(angle_k(t))``; each factor is given as ``(axis, angle, rate)`` with
``axis`` in {0, 1, 2} (x, y, z) and ``angle``, ``rate`` arrays over time (``rate`` the exact
time derivative of ``angle``).  ``R`` maps vectors from the last frame to the first
(``v_N = R_NP v_P``).

Body rate (angular velocity of the last frame w.r.t. the first, in the last frame):
``[w]x = R^T dR/dt``, and for a product
``w = A_n^T ( ... A_2^T (A_1^T w_0 + e_1 rate_1) + e_2 rate_2 ... ) + e_n rate_n``,
where ``w_0`` is the angular velocity of the first frame (here the earth rate in N).
"""
from __future__ import annotations

import numpy as np

__all__ = ["W_IE", "rot", "compose", "body_rate", "earth_rate_enu", "axis_index"]

#: Earth rotation rate, rad/s (WGS-84).
W_IE = 7.2921150e-5

_AXES = {"x": 0, "y": 1, "z": 2}


def axis_index(axis) -> int:
    """'x'|'y'|'z' (or 0|1|2) -> 0|1|2."""
    if isinstance(axis, str):
        return _AXES[axis]
    if axis in (0, 1, 2):
        return int(axis)
    raise ValueError(f"bad axis {axis!r}")


def earth_rate_enu(latitude_rad: float) -> np.ndarray:
    """Earth rate in the local-level ENU frame: w_ie (0, cos L, sin L), rad/s."""
    return W_IE * np.array([0.0, np.cos(latitude_rad), np.sin(latitude_rad)])


def rot(axis, angle) -> np.ndarray:
    """Elementary rotation matrices R_axis(angle), shape angle.shape + (3, 3).

    Rx = [[1,0,0],[0,c,-s],[0,s,c]], Ry = [[c,0,s],[0,1,0],[-s,0,c]],
    Rz = [[c,-s,0],[s,c,0],[0,0,1]]  (right-handed, active).
    """
    i = axis_index(axis)
    a = np.asarray(angle, dtype=float)
    c, s = np.cos(a), np.sin(a)
    R = np.zeros(a.shape + (3, 3))
    j, k = (i + 1) % 3, (i + 2) % 3
    R[..., i, i] = 1.0
    R[..., j, j] = c
    R[..., k, k] = c
    R[..., j, k] = -s
    R[..., k, j] = s
    return R


def compose(factors, shape=None) -> np.ndarray:
    """Product A_1 A_2 ... A_n of the factors' rotation matrices, shape (N, 3, 3)."""
    R = None
    for axis, angle, _rate in factors:
        A = rot(axis, angle)
        R = A if R is None else np.matmul(R, A)
    if R is None:
        R = np.broadcast_to(np.eye(3), tuple(shape or ()) + (3, 3)).copy()
    return R


def _rotT_apply(i, c, s, v):
    """R_i(a)^T v for stacked vectors v (N, 3), in place on a copy-free basis."""
    j, k = (i + 1) % 3, (i + 2) % 3
    vj = v[:, j].copy()
    vk = v[:, k]
    v[:, j] = c * vj + s * vk
    v[:, k] = c * vk - s * vj


def body_rate(factors, omega0, n: int) -> np.ndarray:
    """Angular velocity of the last frame in the last frame, shape (n, 3).

    ``omega0``: angular velocity of the first frame expressed in it (3,) or (n, 3)
    (e.g. the earth rate in N); each factor's ``angle``/``rate`` is a scalar or an (n,) array.
    """
    w = np.empty((n, 3))
    w[:] = omega0
    for axis, angle, rate in factors:
        i = axis_index(axis)
        a = np.asarray(angle, dtype=float)
        if a.ndim == 0 and a == 0.0:
            pass
        else:
            _rotT_apply(i, np.cos(a), np.sin(a), w)
        w[:, i] += rate
    return w
