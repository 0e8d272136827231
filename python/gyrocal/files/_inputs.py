"""Opening input files safely: say what a path is when it is not a regular file, and read
small files (manifests, calibration files) with a size bound, so a directory, a FIFO or
``/dev/zero`` is reported as what it is instead of "not found" or an endless read.
"""
from __future__ import annotations

import os
import pathlib

from .errors import FileFormatError

__all__ = ["describe_path", "read_small_file"]


def describe_path(path: str | os.PathLike) -> str:
    """What ``path`` is, for a message: "does not exist", "is a directory", "is a FIFO (named
    pipe)", "is a character device", ..., or "is a regular file"."""
    import stat

    try:
        st = os.stat(path)
    except FileNotFoundError:
        return "does not exist" if not os.path.islink(path) else "is a dangling symbolic link"
    except OSError as err:
        return f"cannot be examined ({err.strerror or err})"
    mode = st.st_mode
    for test, what in ((stat.S_ISREG, "is a regular file"), (stat.S_ISDIR, "is a directory"),
                       (stat.S_ISFIFO, "is a FIFO (named pipe)"),
                       (stat.S_ISCHR, "is a character device"), (stat.S_ISBLK, "is a block device"),
                       (stat.S_ISSOCK, "is a socket")):
        if test(mode):
            return what
    return "is not a regular file"


def read_small_file(path: pathlib.Path, limit: int, what: str) -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes.

    A directory, FIFO or device (``/dev/zero`` would never end) is refused as what it is,
    an ``OSError``; a bigger file is a ``FileFormatError``."""
    import stat

    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise FileNotFoundError(f"{what} {path} does not exist") from None
    if not stat.S_ISREG(st.st_mode):
        cls = IsADirectoryError if stat.S_ISDIR(st.st_mode) else OSError
        raise cls(f"{what} {path} {describe_path(path)}, not a regular file")
    with open(path, "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise FileFormatError(path, None, f"larger than {limit >> 20} MiB: not a {what}")
    return data
