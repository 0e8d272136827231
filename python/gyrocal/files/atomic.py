"""Atomic output files: write to a temporary file in the target's directory, then
``os.replace`` it into place, so a reader never sees a half-written file and a failure (an
exception, Ctrl-C) leaves the target untouched and no temporary behind.  An existing target is
never replaced unless ``force``.
"""
from __future__ import annotations

import os
import pathlib
import tempfile
from typing import IO

__all__ = ["AtomicFile", "atomic_write_text", "atomic_write_bytes", "check_writable",
           "check_not_an_input"]


def _default_mode() -> int:
    """The permissions a plain ``open(path, "w")`` would give: 0o666 minus the umask
    (``mkstemp`` makes its files 0o600, which would leak onto the renamed output)."""
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def check_writable(path: str | os.PathLike, force: bool = False) -> pathlib.Path:
    """Raise ``FileExistsError`` if ``path`` exists and not ``force``; ``IsADirectoryError``
    if it is a directory; ``FileNotFoundError`` if its directory does not exist."""
    p = pathlib.Path(path)
    if p.is_dir():
        raise IsADirectoryError(f"{p} is a directory")
    if p.exists() and not force:
        raise FileExistsError(f"{p} exists (use --force, or force=True, to overwrite)")
    if not p.parent.is_dir():
        raise FileNotFoundError(f"directory {p.parent} of the output {p.name} does not exist")
    return p


def check_not_an_input(output: str | os.PathLike, inputs, what: str = "an input") -> None:
    """Raise ``FileExistsError`` if ``output`` is one of ``inputs`` (SPEC §6: inputs are never
    modified, not even with ``--force``).

    Two names are the same file if they resolve to the same path, or -- through symbolic or
    hard links, bind mounts -- if ``os.stat`` gives the same ``(st_dev, st_ino)``.  An output
    that does not exist yet can only clash by its resolved path.
    """
    out = pathlib.Path(output)
    try:
        out_res = out.resolve()
    except (OSError, RuntimeError):   # a symlink loop: the write will fail on its own
        return
    try:
        st = os.stat(out)
        out_id = (st.st_dev, st.st_ino)
    except OSError:
        out_id = None
    for src in inputs:
        src = pathlib.Path(src)
        same = False
        try:
            same = src.resolve() == out_res
        except (OSError, RuntimeError):
            pass
        if not same and out_id is not None:
            try:
                s2 = os.stat(src)
                same = (s2.st_dev, s2.st_ino) == out_id
            except OSError:
                pass
        if same:
            raise FileExistsError(f"{out} is {what} ({src}); inputs are never modified, not even "
                                  f"with --force (choose another -o)")


class AtomicFile:
    """Context manager yielding a temporary path (or open file) next to ``path``.

    On a clean exit the temporary file is fsync'ed and renamed onto ``path``; on any
    exception it is removed.  ``mode`` None: the caller writes ``self.tmp_path`` itself
    (e.g. with h5py); otherwise ``self.file`` is the open temporary file.
    """

    def __init__(self, path: str | os.PathLike, force: bool = False, mode: str | None = "w",
                 encoding: str | None = "utf-8", newline: str | None = "\n") -> None:
        self.path = check_writable(path, force)
        self.force = force
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix="." + self.path.name + ".",
                                   suffix=".tmp")
        self.tmp_path = pathlib.Path(tmp)
        self.file: IO | None = None
        if mode is None:
            os.close(fd)
        else:
            kwargs = {} if "b" in mode else {"encoding": encoding, "newline": newline}
            self.file = os.fdopen(fd, mode, **kwargs)
        self._done = False

    def commit(self) -> pathlib.Path:
        if self._done:
            return self.path
        try:
            if self.file is not None:
                self.file.flush()
                os.fsync(self.file.fileno())
                self.file.close()
            else:
                with open(self.tmp_path, "rb+") as fh:
                    os.fsync(fh.fileno())
            os.chmod(self.tmp_path, _default_mode())
            if not self.force and self.path.exists():
                raise FileExistsError(f"{self.path} appeared while writing (use --force, or "
                                      f"force=True, to overwrite)")
            os.replace(self.tmp_path, self.path)
        except BaseException:
            self.abort()
            raise
        self._done = True
        return self.path

    def abort(self) -> None:
        if self._done:
            return
        self._done = True
        try:
            if self.file is not None and not self.file.closed:
                self.file.close()
        finally:
            try:
                os.unlink(self.tmp_path)
            except FileNotFoundError:
                pass

    def __enter__(self) -> "AtomicFile":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()

    def __del__(self) -> None:  # never leave a temporary behind, even if not used as a context
        try:
            self.abort()
        except Exception:
            pass


def atomic_write_text(path: str | os.PathLike, text: str, force: bool = False) -> pathlib.Path:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically."""
    with AtomicFile(path, force) as f:
        f.file.write(text)
    return f.path


def atomic_write_bytes(path: str | os.PathLike, data: bytes, force: bool = False) -> pathlib.Path:
    with AtomicFile(path, force, mode="wb") as f:
        f.file.write(data)
    return f.path
