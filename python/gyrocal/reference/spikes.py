"""Isolated-spike detection of the used samples, the rule of docs/estimators.md ("Spikes").

Per series (the dither angle, then each gyro channel) the second difference against the
cleaned history ``r[m] = x[m] - (2 h[m-1] - h[m-2])`` is compared with a threshold fixed per
window of 512 samples, ``T = max(6 * median of the previous window's 16 group maxima
(max |r| over 32 samples), 16 * q)``, ``q`` the smallest ``|r| > 2**-36 |x|`` accepted so far at the last sample of a
group. A flagged value's history
entry is the prediction ``2 h[m-1] - h[m-2]``; three flagged values in a row, or a non-finite
(saturated) value, restart the history, whose first two values are accepted untested.

The rule is sequential (a decision changes the history the next one is judged on), so this
walks window by window: a window whose values are all finite, whose histories are warm and
whose second differences all pass is done in whole-array form (then the cleaned history is the
raw one and nothing is sequential); any other window is walked sample by sample. Every number
is the same IEEE operation as in the C library, so the decisions are identical.
"""
from __future__ import annotations

import numpy as np

WINDOW = 512
GROUP = 32
MIN_ENTRIES = WINDOW // GROUP // 2
MEDIAN_FACTOR = 6.0
QUANTUM_FACTOR = 16.0
MAX_RUN = 3
ROUNDING_FLOOR = 2.0 ** -36
_MAX_FINITE = np.finfo(float).max


class _Series:
    __slots__ = ("h1", "h2", "threshold", "quantum", "warm", "run", "gmax", "entries")

    def __init__(self) -> None:
        self.h1 = self.h2 = 0.0
        self.threshold = np.inf
        self.quantum = np.inf
        self.warm = 0
        self.run = 0
        self.gmax = -1.0                  # largest finite |r| of the current group
        self.entries: list[float] = []    # group maxima of the current window

    def close_window(self) -> None:
        if len(self.entries) >= MIN_ENTRIES:
            e = np.array(self.entries)
            med = float(np.partition(e, len(e) // 2)[len(e) // 2])
            self.threshold = max(MEDIAN_FACTOR * med, QUANTUM_FACTOR * self.quantum)
        self.entries = []


    def end_group(self) -> None:
        if self.gmax >= 0.0:
            self.entries.append(self.gmax)
        self.gmax = -1.0


def _walk(s: _Series, x: np.ndarray, ok: np.ndarray, m0: int, flagged: np.ndarray) -> None:
    """Sample by sample over one window of one series (x values, ok = finite/unsaturated)."""
    for j in range(x.shape[0]):
        group_end = (m0 + j + 1) % GROUP == 0
        _walk_one(s, float(x[j]), bool(ok[j]), flagged, j, group_end)
        if group_end:
            s.end_group()


def _walk_one(s: _Series, v: float, ok: bool, flagged: np.ndarray, j: int,
              group_end: bool) -> None:
    if not ok:
        s.warm = 0
        s.run = 0
        return
    if s.warm < 2:
        s.h2, s.h1 = s.h1, v
        s.warm += 1
        return
    p = 2.0 * s.h1 - s.h2
    a = abs(v - p)
    if a <= _MAX_FINITE and a > s.gmax:
        s.gmax = a
    if not a <= s.threshold:
        flagged[j] = True
        s.h2, s.h1 = s.h1, p
        s.run += 1
        if s.run >= MAX_RUN:
            s.warm = 0
            s.run = 0
    else:
        s.h2, s.h1 = s.h1, v
        s.run = 0
        if group_end and a > ROUNDING_FLOOR * abs(v) and a < s.quantum:
            s.quantum = a


def _fast(s: _Series, x: np.ndarray) -> bool:
    """Whole-array form of one window (starting on a window edge) when no value is flagged;
    False (state untouched) if some value would be."""
    full = np.concatenate(([s.h2, s.h1], x))
    with np.errstate(over="ignore", invalid="ignore"):
        a = np.abs(x - (2.0 * full[1:-1] - full[:-2]))
    if not (np.all(a <= s.threshold) and np.all(a <= _MAX_FINITE)):
        return False
    whole = (a.shape[0] // GROUP) * GROUP
    s.entries.extend(a[:whole].reshape(-1, GROUP).max(axis=1).tolist())
    if whole < a.shape[0]:                      # the record ends inside a group
        s.gmax = max(s.gmax, float(a[whole:].max()))
    last = np.arange(GROUP - 1, a.shape[0], GROUP)     # the last sample of each group
    cand = a[last][a[last] > ROUNDING_FLOOR * np.abs(x[last])]
    if cand.size:
        s.quantum = min(s.quantum, float(cand.min()))
    s.h2, s.h1 = float(full[-2]), float(full[-1])
    s.run = 0
    return True


def spike_mask(dither: np.ndarray, gyro: np.ndarray, saturation_rad_s: float,
               already_bad: np.ndarray) -> np.ndarray:
    """Boolean mask of the spike samples among the used samples.

    ``dither`` (M,), ``gyro`` (M, channels) are the used samples in order; ``already_bad``
    marks the non-finite or saturated ones, which are never counted as spikes.
    """
    series = np.column_stack([dither, gyro]).astype(float, copy=False)
    n, ns = series.shape
    limit = saturation_rad_s if saturation_rad_s > 0 else np.inf
    with np.errstate(invalid="ignore"):
        ok = np.abs(series) < limit
        ok[:, 0] = np.abs(series[:, 0]) < np.inf
    state = [_Series() for _ in range(ns)]
    flagged = np.zeros(n, dtype=bool)
    for m0 in range(0, n, WINDOW):
        m1 = min(m0 + WINDOW, n)
        for k, s in enumerate(state):
            x, okk = series[m0:m1, k], ok[m0:m1, k]
            if not (s.warm >= 2 and okk.all() and _fast(s, x)):
                _walk(s, x, okk, m0, flagged[m0:m1])
            if m1 - m0 == WINDOW:
                s.close_window()
    return flagged & ~already_bad
