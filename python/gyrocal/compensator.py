"""Compensation of gyro samples with a calibration (C implementation): the navigation
computer's hot path. See docs/compensation.md."""
from __future__ import annotations

import sys
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core

__all__ = ["Compensator"]

_RATE, _INCREMENT, _DRIFT = 0, 1, 2


def _split_frame(x: Any) -> tuple[Any, Any]:
    """(the DataFrame or None, the array to correct). pandas is optional and never imported
    here: an object can only be a DataFrame if pandas is already loaded."""
    pd = sys.modules.get("pandas")
    if pd is not None and isinstance(x, pd.DataFrame):
        return x, x.to_numpy(dtype=np.float64)
    return None, x


def _join_frame(frame: Any, y: NDArray[np.float64]) -> Any:
    """``y`` as a DataFrame with ``frame``'s index and columns, or ``y`` when no frame."""
    if frame is None:
        return y
    return sys.modules["pandas"].DataFrame(y, index=frame.index, columns=frame.columns,
                                           copy=False)


def _array_text(a: NDArray[np.float64]) -> str:
    """One line; every float printed so that it reads back to the same double."""
    return np.array2string(np.asarray(a), separator=", ", floatmode="unique",
                           max_line_width=1 << 20)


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
    A pandas DataFrame with three columns may be given wherever an ``(n, 3)`` array is; the
    result is then a DataFrame with the same index and columns.
    ``apply`` works on float64 ``(n, 3)`` arrays without copying when each row is contiguous,
    releases the GIL, and may run in one thread while another calls ``update``: every call
    uses one whole calibration, never a mix.  A compensator pickles (multiprocessing, Dask,
    Spark): the copy holds the same calibration and applies it bit for bit alike.
    """

    def __init__(self, correction: ArrayLike | object, bias: ArrayLike | None = None) -> None:
        if hasattr(correction, "C"):
            cal = correction
            correction = np.asarray(cal.C, dtype=float)
            if bias is None:
                bias = getattr(cal, "bias_rad_s", None)
        self._core = _core.Compensator.from_correction(np.asarray(correction, dtype=float),
                                                       None if bias is None else np.asarray(bias, float))
        self._from_model = False

    @classmethod
    def from_model(cls, model: ArrayLike, bias: ArrayLike | None = None) -> "Compensator":
        """From the forward model ``M`` (inverted here); raises SingularMatrixError."""
        self = cls.__new__(cls)
        self._core = _core.Compensator.from_model(np.asarray(model, dtype=float),
                                                  None if bias is None else np.asarray(bias, float))
        self._from_model = True
        return self

    def __reduce__(self):
        # Rebuilt from the matrix it was given (C, or M for from_model/update_model): the
        # other one is derived by the same inversion, so the copy applies bit for bit alike.
        correction, model, bias = self._core.get()
        if self._from_model:
            return (_rebuild, (model, bias, True))
        return (_rebuild, (correction, bias, False))

    def apply(self, x: ArrayLike, out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Correct rates (rad/s, shape (n, 3)); ``out`` may be ``x`` itself. A DataFrame in
        gives a DataFrame out (same index and columns)."""
        frame, x = _split_frame(x)
        return _join_frame(frame, self._core.apply(x, out, _RATE, 0.0))

    def apply_increment(self, x: ArrayLike, dt_s: float,
                        out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Correct angle increments (rad per sample of ``dt_s`` seconds): ``C (x - b dt_s)``.
        A DataFrame in gives a DataFrame out."""
        frame, x = _split_frame(x)
        return _join_frame(frame, self._core.apply(x, out, _INCREMENT, float(dt_s)))

    def drift_equivalent(self, cmd: ArrayLike,
                         out: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """Platform-INS form: ``(M - I) cmd`` for torquing-rate commands (rad/s, (n, 3)).
        A DataFrame in gives a DataFrame out."""
        frame, cmd = _split_frame(cmd)
        return _join_frame(frame, self._core.apply(cmd, out, _DRIFT, 0.0))

    def __repr__(self) -> str:
        # Evaluates back to an equal Compensator (tests/python/test_api.py).
        c, _, b = self._core.get()
        return f"Compensator(correction={_array_text(c)}, bias={_array_text(b)})"

    def update(self, correction: ArrayLike, bias: ArrayLike | None = None) -> None:
        """Replace the calibration (safe while another thread applies)."""
        self._core.update(np.asarray(correction, dtype=float),
                          None if bias is None else np.asarray(bias, float), False)
        self._from_model = False

    def update_model(self, model: ArrayLike, bias: ArrayLike | None = None) -> None:
        """Replace the calibration from a forward model ``M``."""
        self._core.update(np.asarray(model, dtype=float),
                          None if bias is None else np.asarray(bias, float), True)
        self._from_model = True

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


def _rebuild(matrix, bias, is_model: bool) -> Compensator:
    """Unpickle a :class:`Compensator` (module level, so pickle finds it by name)."""
    if is_model:
        return Compensator.from_model(matrix, bias)
    return Compensator(matrix, bias)
