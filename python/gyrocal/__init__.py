"""gyrocal: gyro installation-error calibration by the gyro-axis dither technique.

High-level API over the libgyrocal C library:

- :class:`DitherEstimator` measures the couplings of one dither experiment (``ls`` or
  ``paper`` method), :func:`butter_sos` designs the lock-in filter;
- :class:`Solver` turns a plan of experiments into the six misalignment angles;
- :class:`Compensator` corrects gyro samples with a calibration;
- :mod:`gyrocal.reference` holds independent numpy/scipy estimators, :mod:`gyrocal.sim` the
  reference simulator.
"""
from __future__ import annotations

from . import _core
from ._errors import (CapacityError, ConcurrentUseError, GyrocalError, InsufficientDataError,
                      InvalidInputError, NoDitherError, SingularMatrixError, TimeError, UnobservableError)
from .compensator import Compensator
from .estimator import FLAG_NAMES, DitherEstimator, DitherResult, butter_sos
from .solver import ANGLE_NAMES, Solution, Solver, plan_paper
from .calibration import Calibration, calibrate
from .files import (FileFormatError, Log, LogChunk, Manifest, ManifestExperiment, Units,
                    iter_log_chunks, load_manifest, open_log_writer, read_log, write_log)

__version__: str = _core.version()

__all__ = [
    "__version__", "GyrocalError", "InvalidInputError", "TimeError", "InsufficientDataError",
    "NoDitherError", "SingularMatrixError", "UnobservableError", "CapacityError",
    "ConcurrentUseError", "DitherEstimator", "DitherResult", "butter_sos", "FLAG_NAMES", "Solver", "Solution",
    "plan_paper", "ANGLE_NAMES", "Compensator", "Calibration", "calibrate", "FileFormatError",
    "Log", "LogChunk", "Manifest", "ManifestExperiment", "Units", "iter_log_chunks",
    "load_manifest", "open_log_writer", "read_log", "write_log",
]
