"""A dependency-free progress bar for stderr."""
from __future__ import annotations

import sys
import time

__all__ = ["ProgressBar"]


def _clock(seconds: float) -> str:
    seconds = max(0, int(round(seconds)))
    h, rem = divmod(seconds, 3600)
    m, s = divmod(rem, 60)
    return f"{h:d}:{m:02d}:{s:02d}" if h else f"{m:02d}:{s:02d}"


class ProgressBar:
    """``[#######-------] 7/15  00:03 elapsed, eta 00:04`` redrawn in place with ``\\r``.

    Redraws at most every ``interval`` seconds (always on the last step).  When the stream is
    not a terminal it prints a plain line at every 10 %, so logs stay readable.
    """

    def __init__(self, total: int, label: str = "", stream=None, width: int = 30,
                 enabled: bool = True, interval: float = 0.1) -> None:
        self.total = max(0, int(total))
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.width = width
        self.enabled = enabled
        self.interval = interval
        self.start = time.monotonic()
        self._last = -1.0
        self._last_decile = -1
        self.count = 0
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False

    def _text(self) -> str:
        frac = self.count / self.total if self.total else 1.0
        fill = int(round(frac * self.width))
        elapsed = time.monotonic() - self.start
        eta = elapsed / self.count * (self.total - self.count) if self.count else float("nan")
        eta_text = _clock(eta) if self.count else "--:--"
        head = f"{self.label} " if self.label else ""
        return (f"{head}[{'#' * fill}{'-' * (self.width - fill)}] {self.count}/{self.total}  "
                f"{_clock(elapsed)} elapsed, eta {eta_text}")

    def update(self, count: int | None = None) -> None:
        self.count = self.count + 1 if count is None else int(count)
        if not self.enabled:
            return
        now = time.monotonic()
        last = self.count >= self.total
        if self.tty:
            if last or now - self._last >= self.interval:
                self.stream.write("\r" + self._text())
                self.stream.flush()
                self._last = now
        else:
            decile = int(10 * self.count / self.total) if self.total else 10
            if decile != self._last_decile or last:
                if decile != self._last_decile:
                    self.stream.write(self._text() + "\n")
                    self.stream.flush()
                self._last_decile = decile

    def close(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()

    def __enter__(self) -> "ProgressBar":
        if self.enabled and self.tty:
            self.stream.write(self._text())
            self.stream.flush()
        return self

    def __exit__(self, *exc) -> None:
        self.close()
