"""Type stubs of the compiled extension gyrocal._core (thin bindings of the C API).

Use the documented wrappers in gyrocal (DitherEstimator, Solver, Compensator) instead.
"""
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

VERSION_NUMBER: int

# The header's constants (gyrocal.h), exported by the module so that Python copies none.
OK: int
E_NULL: int
E_INVALID_ARG: int
E_NO_MEMORY: int
E_TIME: int
E_INSUFFICIENT_DATA: int
E_NO_DITHER: int
E_SINGULAR: int
E_UNOBSERVABLE: int
E_CAPACITY: int
E_INTERNAL: int
E_IMAGE_SIZE: int
E_IMAGE_MAGIC: int
E_IMAGE_BYTE_ORDER: int
E_IMAGE_VERSION: int
E_IMAGE_CRC: int
E_IMAGE_MATRIX: int
E_IMAGE_NOT_INVERSE: int
E_IMAGE_FIELD: int
STATUS: dict[str, int]          # "OK", "E_NULL", ... -> code
FLAGS: dict[str, int]           # "NOT_SETTLED", ... -> GYROCAL_FLAG_* bit, in bit order
METHODS: dict[str, int]         # "ls", "paper" -> GYROCAL_METHOD_*
MAX_CHANNELS: int
MAX_DISTURBANCES: int
MAX_FOUND_LINES: int
BUTTER_MAX_ORDER: int

def version() -> str: ...
def strerror(code: int) -> str: ...
def estimator_defaults() -> dict[str, Any]: ...
def butter_sos(order: int, cutoff_hz: float, sample_rate_hz: float) -> NDArray[np.float64]: ...
CALIBRATION_IMAGE_SIZE: int
def calibration_image_write(fields: dict[str, Any]) -> bytes: ...
def calibration_image_read(data: bytes) -> dict[str, Any]: ...
def plan_paper() -> list[tuple[str, NDArray[np.float64], float]]: ...

class Estimator:
    def __init__(self, options: dict[str, Any]) -> None: ...
    def push(self, t: ArrayLike, dither: ArrayLike, gyro: ArrayLike) -> None: ...
    def result(self) -> tuple[int, str, dict[str, Any]]: ...
    def reset(self) -> None: ...
    @property
    def samples(self) -> int: ...

class Solver:
    def __init__(self) -> None: ...
    def add(self, dither_axis: ArrayLike, psi_rad: float, coupling: ArrayLike,
            coupling_std: ArrayLike) -> None: ...
    def solve(self) -> dict[str, Any]: ...
    def reset(self) -> None: ...
    @property
    def experiments(self) -> int: ...

class Compensator:
    @staticmethod
    def from_correction(correction: ArrayLike, bias: ArrayLike | None) -> "Compensator": ...
    @staticmethod
    def from_model(model: ArrayLike, bias: ArrayLike | None) -> "Compensator": ...
    def update(self, matrix: ArrayLike, bias: ArrayLike | None, is_model: bool) -> None: ...
    def apply(self, x: ArrayLike, out: NDArray[np.float64] | None, kind: int,
              dt_s: float) -> NDArray[np.float64]: ...
    def get(self) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]: ...
