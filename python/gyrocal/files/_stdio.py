"""``-`` as a log path: standard input and standard output.

Standard input is spooled to an anonymous temporary file first (disk, not memory): the CSV
reader rescans on its error path and Parquet, NPZ and HDF5 need to seek.  Messages name it
``<stdin>``.  Standard output gets the bytes only when the writer commits -- the log is built
in a temporary file -- so a failure writes nothing there, like the atomic file outputs.
"""
from __future__ import annotations

import os
import shutil
import sys
import tempfile
from typing import Callable, Iterator

from .errors import FileFormatError

__all__ = ["STDIN_NAME", "is_stdio", "spooled_stdin", "stdout_writer"]

STDIN_NAME = "<stdin>"


def is_stdio(path) -> bool:
    return isinstance(path, (str, os.PathLike)) and os.fspath(path) == "-"


def _renamed(err: FileFormatError, tmp: str) -> FileFormatError:
    return FileFormatError(STDIN_NAME, err.line, err.problem.replace(tmp, STDIN_NAME))


def spooled_stdin(open_chunks: Callable[[str], Iterator]) -> Iterator:
    """Copy standard input to a temporary file, then yield ``open_chunks(tmp_path)``'s
    blocks with the messages naming ``<stdin>``."""
    fd, tmp = tempfile.mkstemp(prefix="gyrocal-stdin-", suffix=".spool")
    try:
        with os.fdopen(fd, "wb") as out:
            shutil.copyfileobj(sys.stdin.buffer, out, 1 << 20)
        try:
            for ch in open_chunks(tmp):
                ch.path = STDIN_NAME
                hook = getattr(ch, "_on_bad_cell", None)
                if hook is not None:
                    ch._on_bad_cell = _renaming(hook, tmp)
                yield ch
        except FileFormatError as err:
            raise _renamed(err, tmp) from None
    finally:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass


def _renaming(hook, tmp):
    def call(*args):
        try:
            hook(*args)
        except FileFormatError as err:
            raise _renamed(err, tmp) from None
    return call


class _StdoutWriter:
    """A file writer on a temporary file whose bytes are copied to standard output at
    commit."""

    def __init__(self, cls, names, fmt: str) -> None:
        self._dir = tempfile.mkdtemp(prefix="gyrocal-stdout-")
        self._tmp = os.path.join(self._dir, "out." + fmt)
        self._inner = cls(self._tmp, names, True)
        self.names = self._inner.names
        self.path = "-"

    @property
    def rows(self) -> int:
        return self._inner.rows

    def write(self, columns) -> None:
        self._inner.write(columns)

    def commit(self) -> str:
        try:
            self._inner.commit()
            out = sys.stdout.buffer
            with open(self._tmp, "rb") as fh:
                shutil.copyfileobj(fh, out, 1 << 20)
            out.flush()
        finally:
            shutil.rmtree(self._dir, ignore_errors=True)
        return "-"

    def abort(self) -> None:
        try:
            self._inner.abort()
        finally:
            shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()


def stdout_writer(cls, names, fmt: str) -> _StdoutWriter:
    return _StdoutWriter(cls, names, fmt)
