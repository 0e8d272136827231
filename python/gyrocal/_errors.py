"""Exception hierarchy of gyrocal.

Pure Python so that every part of the package (file readers included) can raise and catch
these without the compiled extension. The C library's status codes map onto them one to one.
"""
from __future__ import annotations

__all__ = [
    "GyrocalError", "InvalidInputError", "TimeError", "InsufficientDataError", "NoDitherError",
    "SingularMatrixError", "UnobservableError", "CapacityError", "ConcurrentUseError",
]


class GyrocalError(Exception):
    """Base class of every error raised by gyrocal."""


class InvalidInputError(GyrocalError, ValueError):
    """An argument, configuration value or data sample is invalid."""


class TimeError(InvalidInputError):
    """Timestamps off the nominal sample grid: gap, duplicate, backwards, or wrong rate.

    Attributes
    ----------
    sample_index : int or None
        0-based index of the offending sample counted from the estimator's creation (or
        reset): the samples before it were accepted, so it is also ``estimator.samples``.
    chunk_index : int or None
        Its index within the arrays of the ``push`` call that raised.
    """

    def __init__(self, message: str, sample_index: int | None = None,
                 chunk_index: int | None = None) -> None:
        super().__init__(message)
        self.sample_index = sample_index
        self.chunk_index = chunk_index

    def __reduce__(self):  # keep the fields through pickling (multiprocessing, Dask)
        return (type(self), (str(self), self.sample_index, self.chunk_index))


class InsufficientDataError(GyrocalError, ValueError):
    """Not enough data for an estimate (fewer than two whole dither periods, ...).

    A ValueError like every other error about the caller's data, so ``except ValueError``
    catches all of them.

    ``result`` holds the partial result (counts and flags valid, estimates NaN) when one exists.
    """

    def __init__(self, message: str, result: object | None = None) -> None:
        super().__init__(message)
        self.result = result

    def __reduce__(self):
        return (type(self), (str(self), self.result))


class NoDitherError(InsufficientDataError):
    """The measured dither is absent (below 5 % of the nominal amplitude)."""


class SingularMatrixError(InvalidInputError):
    """A matrix that must be inverted is singular or too ill-conditioned."""


class UnobservableError(GyrocalError, ValueError):
    """The experiment plan cannot observe the parameters that were asked for (a ValueError:
    the plan is the caller's input)."""


class CapacityError(InvalidInputError):
    """A fixed capacity of the library (e.g. experiments per solver) is exhausted."""


class ConcurrentUseError(GyrocalError, RuntimeError):
    """One estimator, solver, or compensator's apply side was used by two threads at once.

    Raised at once in the second thread, which did nothing to the object (no lock is waited
    for). Give each thread its own object or serialise the calls; ``Compensator.update`` may
    run on any thread while one thread applies.
    """
