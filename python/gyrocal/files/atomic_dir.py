"""A folder that changes as a whole or not at all (SPEC §6: a session folder).

:func:`build_then_swap` builds the new folder aside -- a hidden sibling
``.NAME.new-XXXXXX`` on the same file system -- and, once every file in it is complete and
synced, swaps it in:

1. with SIGINT and SIGTERM blocked (their handlers run after step 3, so an interrupt can
   come before step 1 or after step 3, never in between);
2. Linux ``renameat2(RENAME_EXCHANGE)`` exchanges the two folders in one atomic step; where
   it is not available (another OS, a file system without it) two renames: the old folder
   to ``.NAME.old-XXXXXX``, the new one to NAME (if that fails, the old one is renamed back);
   a new NAME that did not exist is one ``rename``;
3. the old folder, now under the temporary name, is removed and the parent directory synced.

Atomicity limits: an interrupt (SIGINT/SIGTERM) at any moment leaves the old folder or the
new one, never a mix, and no temporary sibling.  A crash or SIGKILL while the new folder is
being built leaves the old folder intact plus a ``.NAME.new-*`` sibling; on the two-rename
path, a crash between the renames leaves no NAME but both folders as ``.NAME.old-*`` and
``.NAME.new-*`` (restore by renaming); after an OS crash the swap is durable only once the
parent directory's fsync returned.  Readers that opened files of the old folder keep reading
the old files.
"""
from __future__ import annotations

import contextlib
import ctypes
import errno
import os
import pathlib
import shutil
import signal
import tempfile
import threading
from typing import Iterator

__all__ = ["build_then_swap"]

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


@contextlib.contextmanager
def _signals_deferred() -> Iterator[None]:
    """Block SIGINT and SIGTERM in this thread; a signal that arrives is delivered (and its
    Python handler raises) when the block ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def _exchange(a: pathlib.Path, b: pathlib.Path) -> bool:
    """Atomically exchange two paths with renameat2; False where that is not supported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _fsync_dir(path: pathlib.Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_tree(path: pathlib.Path) -> None:
    for p in path.iterdir():
        if p.is_file():
            with open(p, "rb") as fh:
                os.fsync(fh.fileno())
    _fsync_dir(path)


def _swap_in(new: pathlib.Path, target: pathlib.Path) -> None:
    """Steps 2 and 3 of the module docstring (signals already deferred)."""
    if not os.path.lexists(target):
        os.rename(new, target)     # fails if a non-empty target appeared meanwhile
        _fsync_dir(target.parent)
        return
    if _exchange(new, target):
        _fsync_dir(target.parent)
        shutil.rmtree(new)         # the old folder, now under the temporary name
        return
    old = pathlib.Path(tempfile.mktemp(dir=target.parent, prefix=f".{target.name}.old-"))
    os.rename(target, old)
    try:
        os.rename(new, target)
    except BaseException:
        os.rename(old, target)
        raise
    _fsync_dir(target.parent)
    shutil.rmtree(old)


@contextlib.contextmanager
def build_then_swap(target: str | os.PathLike) -> Iterator[pathlib.Path]:
    """Yield an empty folder next to ``target``; on a clean exit it replaces ``target`` as a
    whole (see the module docstring), on any exception it is removed and ``target`` is
    untouched.  The caller checks beforehand that ``target`` may be replaced.  A symbolic link
    ``target`` is followed: the folder it points to is replaced."""
    target = pathlib.Path(target)
    if target.is_symlink():
        target = target.resolve()
    target.parent.mkdir(parents=True, exist_ok=True)
    new = pathlib.Path(tempfile.mkdtemp(dir=target.parent, prefix=f".{target.name}.new-"))
    try:
        os.chmod(new, 0o777 & ~_umask())   # mkdtemp makes 0700; a session is an ordinary folder
        yield new
        _fsync_tree(new)
        with _signals_deferred():
            _swap_in(new, target)
    except BaseException:
        with _signals_deferred():
            shutil.rmtree(new, ignore_errors=True)
        raise


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask
