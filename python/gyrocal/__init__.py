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

import importlib
from typing import TYPE_CHECKING, Any

#: Public name -> the submodule that defines it. The package imports them on first use (PEP
#: 562), so that ``import gyrocal.cli`` loads no numpy and no extension module: the console
#: script is inside ``main()`` -- where Ctrl-C and SIGTERM give a clean exit code -- before
#: any heavy import runs (issue 14, item 3). ``from gyrocal import X`` works as before.
_EXPORTS: dict[str, str] = {
    "GyrocalError": "._errors", "InvalidInputError": "._errors", "TimeError": "._errors",
    "InsufficientDataError": "._errors", "NoDitherError": "._errors",
    "SingularMatrixError": "._errors", "UnobservableError": "._errors",
    "CapacityError": "._errors", "ConcurrentUseError": "._errors",
    "Compensator": ".compensator",
    "DitherEstimator": ".estimator", "DitherResult": ".estimator", "butter_sos": ".estimator",
    "FLAG_NAMES": ".estimator",
    "Solver": ".solver", "Solution": ".solver", "plan_paper": ".solver", "ANGLE_NAMES": ".solver",
    "Calibration": ".calibration", "calibrate": ".calibration",
    "FileFormatError": ".files", "Log": ".files", "LogChunk": ".files", "Manifest": ".files",
    "ManifestExperiment": ".files", "Units": ".files", "iter_log_chunks": ".files",
    "load_manifest": ".files", "open_log_writer": ".files", "read_log": ".files",
    "write_log": ".files",
}
#: Submodules reachable as attributes (``gyrocal.sim``) without an explicit import, as when the
#: package imported them eagerly.
_SUBMODULES = frozenset({"_core", "_errors", "_names", "calibration", "cli", "compensator", "dask",
                         "estimator", "files", "plausibility", "reference", "sim", "solver"})

__all__ = ["__version__", *_EXPORTS]

if TYPE_CHECKING:  # what static checkers and IDEs see
    from ._errors import (CapacityError, ConcurrentUseError, GyrocalError, InsufficientDataError,
                          InvalidInputError, NoDitherError, SingularMatrixError, TimeError,
                          UnobservableError)
    from .calibration import Calibration, calibrate
    from .compensator import Compensator
    from .estimator import FLAG_NAMES, DitherEstimator, DitherResult, butter_sos
    from .files import (FileFormatError, Log, LogChunk, Manifest, ManifestExperiment, Units,
                        iter_log_chunks, load_manifest, open_log_writer, read_log, write_log)
    from .solver import ANGLE_NAMES, Solution, Solver, plan_paper

    __version__: str


def __getattr__(name: str) -> Any:
    """Import a public name's submodule on first use and cache the name (PEP 562)."""
    if name == "__version__":
        value: Any = importlib.import_module("._core", __name__).version()
    elif name in _EXPORTS:
        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
    elif name in _SUBMODULES:
        value = importlib.import_module("." + name, __name__)
    else:
        raise AttributeError(f"module 'gyrocal' has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS) | _SUBMODULES | {"__version__"})
