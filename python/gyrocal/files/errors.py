"""The one exception the file readers raise for bad input: :class:`FileFormatError`.

It subclasses :class:`gyrocal.InvalidInputError` (pure Python, ``gyrocal._errors``), so it is
also a ``ValueError`` and a ``GyrocalError``; the command line maps it to exit code 3.
"""
from __future__ import annotations

import os

from .._errors import InvalidInputError

__all__ = ["FileFormatError", "MESSAGE_VALUE_CHARS"]

#: Longest quotation of a file's value in a message (characters): a hostile file can hold a
#: megabyte in one cell or key, and a message must stay one readable line. Shared by every
#: reader (CSV cells, manifest and calibration-file values) so they cut alike.
MESSAGE_VALUE_CHARS = 60


class FileFormatError(InvalidInputError):
    """Bad input data in a file.

    Attributes
    ----------
    path : str
        The file.
    line : int or None
        1-based line number of the problem in a text file (None for binary formats, or when
        the problem concerns the file as a whole and no line applies).
    problem : str
        What is wrong, without the location.

    The message is ``"FILE:LINE: problem"`` (``"FILE: problem"`` when ``line`` is None).
    """

    def __init__(self, path: str | os.PathLike, line: int | None, problem: str) -> None:
        self.path = os.fspath(path)
        self.line = None if line is None else int(line)
        self.problem = str(problem)
        where = self.path if self.line is None else f"{self.path}:{self.line}"
        super().__init__(f"{where}: {self.problem}")

    def __reduce__(self):  # picklable (multiprocessing, pytest-xdist)
        return (type(self), (self.path, self.line, self.problem))
