"""Compensation of gyro samples with a calibration (C implementation): the navigation
computer's hot path. See docs/compensation.md."""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core

__all__ = ["Compensator"]

_RATE, _INCREMENT, _DRIFT = 0, 1, 2


class Compensator:
    """Applies ``omega_corrected = C (omega_meas - b)``.

    Parameters
    ----------
    correction : array_like (3, 3) or Calibration
        The correction matrix ``C = M^-1`` (dimensionless), or a calibration object with
        ``C`` and ``bias_rad_s`` attributes.
    bias : array_like (3,), optional
        Gyro bias (rad/s), default zero (or the calibration's bias).

    Notes
    -----
    ``apply`` works on float64 ``(n, 3)`` arrays without copying when each row is contiguous,
    releases the GIL, and may run in one thread while another calls ``update``: every call
    uses one whole calibration, never a mix. One thread applies at a time: ``apply``,
    ``apply_increment`` or ``drift_equivalent`` called while another thread is applying with
    the same compensator raises :class:`~gyrocal.ConcurrentUseError`. ``out`` may be the
    input itself, but not a view that overlaps it otherwise (``ValueError``).
    """

    def __init__(self, correction: ArrayLike | object, bias: ArrayLike | None = None) -> None:
        if hasattr(correction, "C"):
            cal = correction
            correction = np.asarray(cal.C, dtype=float)
            if bias is None:
                bias = getattr(cal, "bias_rad_s", None)
        self._core = _core.Compensator.from_correction(np.asarray(correction, dtype=float),
                                                       None if bias is None else np.asarray(bias, float))

    @classmethod
    def from_model(cls, model: ArrayLike, bias: ArrayLike | None = None) -> "Compensator":
        """From the forward model ``M`` (inverted here); raises SingularMatrixError."""
        self = cls.__new__(cls)
        self._core = _core.Compensator.from_model(np.asarray(model, dtype=float),
                                                  None if bias is None else np.asarray(bias, float))
        return self

    def apply(self, x: ArrayLike, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Correct rates (rad/s, shape (n, 3)); ``out`` may be ``x`` itself."""
        return self._core.apply(x, out, _RATE, 0.0)

    def apply_increment(self, x: ArrayLike, dt_s: float,
                        out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Correct angle increments (rad per sample of ``dt_s`` seconds): ``C (x - b dt_s)``."""
        return self._core.apply(x, out, _INCREMENT, float(dt_s))

    def drift_equivalent(self, cmd: ArrayLike,
                         out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Platform-INS form: ``(M - I) cmd`` for torquing-rate commands (rad/s, (n, 3))."""
        return self._core.apply(cmd, out, _DRIFT, 0.0)

    def update(self, correction: ArrayLike, bias: ArrayLike | None = None) -> None:
        """Replace the calibration (safe while another thread applies)."""
        self._core.update(np.asarray(correction, dtype=float),
                          None if bias is None else np.asarray(bias, float), False)

    def update_model(self, model: ArrayLike, bias: ArrayLike | None = None) -> None:
        """Replace the calibration from a forward model ``M``."""
        self._core.update(np.asarray(model, dtype=float),
                          None if bias is None else np.asarray(bias, float), True)

    @property
    def correction(self) -> NDArray[np.float64]:
        """The correction matrix C in use."""
        return self._core.get()[0]

    @property
    def model(self) -> NDArray[np.float64]:
        """The forward model M = C^-1 in use."""
        return self._core.get()[1]

    @property
    def bias(self) -> NDArray[np.float64]:
        """The bias (rad/s) in use."""
        return self._core.get()[2]
