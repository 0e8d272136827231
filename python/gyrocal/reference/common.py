"""Shared pieces of the reference estimators: configuration, errors, flags, the result
type, timing and period bookkeeping, the disturbance lines and the regressor layout.

Everything here follows docs/estimators.md literally; where that page leaves a choice,
the choice is said in a comment marked ``DECISION``.  Units are SI (s, rad, rad/s, Hz).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "EstimatorConfig", "EstimatorResult",
    "ReferenceError", "InsufficientDataError", "TimeError", "NoDitherError",
    "FLAG_NOT_SETTLED", "FLAG_FEW_PERIODS", "FLAG_AMPLITUDE_OFF", "FLAG_FREQUENCY_OFF",
    "FLAG_NONFINITE", "FLAG_SATURATED", "FLAG_NO_DITHER", "FLAG_SEA_OFF", "FLAG_SPIKES",
    "disturbance_lines", "block_length", "regressor_names",
]

FLAG_NOT_SETTLED = 1
FLAG_FEW_PERIODS = 2
FLAG_AMPLITUDE_OFF = 4
FLAG_FREQUENCY_OFF = 8
FLAG_NONFINITE = 16
FLAG_SATURATED = 32
FLAG_NO_DITHER = 64
FLAG_SEA_OFF = 128
FLAG_SPIKES = 256

METHODS = ("ls", "paper")
MAX_DISTURBANCES = 4


# --------------------------------------------------------------------------- errors

class ReferenceError(Exception):
    """Base class of the errors raised by the reference estimators."""


class InsufficientDataError(ReferenceError):
    """Fewer than two complete dither periods, or a singular regression."""


class TimeError(ReferenceError):
    """A timestamp off the nominal grid (gap, duplicate, backwards, wrong rate).

    ``index`` is the 0-based sample index, ``time`` its timestamp and ``expected`` the
    nominal time ``t_first + index / fs``.
    """

    def __init__(self, message: str, index: int, time: float, expected: float):
        super().__init__(message)
        self.index = index
        self.time = time
        self.expected = expected


class NoDitherError(ReferenceError):
    """The measured dither amplitude is below 5 % of nominal.

    ``result`` holds the (flagged, NaN coupling) result for diagnostics.
    """

    def __init__(self, message: str, result: "EstimatorResult"):
        super().__init__(message)
        self.result = result


# --------------------------------------------------------------------------- config

def _is_int(x) -> bool:
    return isinstance(x, (int, np.integer)) and not isinstance(x, bool)


#: Longest ``max_record_s``, s: the C header's ``GYROCAL_MAX_RECORD_S`` (12 h), which the C library
#: checks before allocating the sea record; the reference refuses the same configurations.
MAX_RECORD_S = 43200.0


@dataclass(frozen=True)
class EstimatorConfig:
    sample_rate_hz: float
    dither_amplitude_rad: float
    dither_period_s: float
    method: str = "ls"
    channels: int = 3
    settle_s: float = 20.0
    dither_start_s: float = float("nan")
    lpf_order: int = 3
    lpf_cutoff_hz: float | None = None
    lpf_settle_s: float | None = None
    harmonics: int = 3
    drift_order: int = 1
    disturbance_hz: tuple[float, ...] = ()
    disturbance_sidebands: int = 3
    taper_periods: int = 3
    block_s: float = 0.1
    saturation_rad_s: float = 0.0
    amplitude_tol: float = 0.1
    frequency_tol: float = 0.01
    min_periods: int = 10
    time_tol: float = 0.25
    kinematic_regressors: bool = True
    max_lines: int = 16
    line_false_alarm: float = 0.01
    max_record_s: float = 1800.0
    coupling_prior: tuple[float, ...] = ()
    coupling_prior_std: tuple[float, ...] = ()
    gyro_aperture_s: float = 0.0
    gyro_aperture_end_s: float = 0.0

    @property
    def sea(self) -> bool:
        """The ls method at sea (kinematic regressors and/or the line search) is on."""
        return self.method == "ls" and (bool(self.kinematic_regressors) or self.max_lines > 0)

    def __post_init__(self):
        # normalise the disturbance list to a tuple of floats (keeps the config hashable)
        try:
            dist = tuple(float(f) for f in np.atleast_1d(np.asarray(self.disturbance_hz, dtype=float)))
        except (TypeError, ValueError) as exc:
            raise ValueError(f"disturbance_hz: not a sequence of numbers ({exc})") from None
        object.__setattr__(self, "disturbance_hz", dist)
        for name in ("coupling_prior", "coupling_prior_std"):
            try:
                val = tuple(float(x) for x in np.atleast_1d(np.asarray(getattr(self, name), dtype=float)))
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{name}: not a sequence of numbers ({exc})") from None
            object.__setattr__(self, name, val)
        self._validate()

    # -- validation: every message starts with the field's name
    def _validate(self):
        def positive(name):
            v = getattr(self, name)
            if not (isinstance(v, (int, float, np.number)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")

        def int_range(name, lo, hi):
            v = getattr(self, name)
            if not _is_int(v) or not lo <= v <= hi:
                raise ValueError(f"{name} must be an integer in {lo}..{hi}, got {v!r}")

        positive("sample_rate_hz")
        positive("dither_amplitude_rad")
        positive("dither_period_s")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.method!r}")
        int_range("channels", 1, 3)
        int_range("lpf_order", 1, 8)
        int_range("harmonics", 1, 4)
        int_range("drift_order", 0, 2)
        int_range("disturbance_sidebands", 0, 3)
        int_range("taper_periods", 0, 8)
        int_range("max_lines", 0, 16)
        if not (isinstance(self.line_false_alarm, (int, float)) and 0 < self.line_false_alarm < 1):
            raise ValueError(f"line_false_alarm must be in (0, 1), got {self.line_false_alarm!r}")
        positive("max_record_s")
        if not self.max_record_s <= MAX_RECORD_S:
            raise ValueError(f"max_record_s {self.max_record_s!r} s is beyond {MAX_RECORD_S} s "
                             "(GYROCAL_MAX_RECORD_S)")
        positive("block_s")
        if not _is_int(self.min_periods) or self.min_periods < 0:
            raise ValueError(f"min_periods must be an integer >= 0, got {self.min_periods!r}")
        fs = float(self.sample_rate_hz)
        f0 = 1.0 / float(self.dither_period_s)
        # DECISION: the doc gives no bound here; a dither at or above Nyquist cannot be
        # regressed (and periods would be shorter than 2 samples).
        if not float(self.sample_rate_hz) * float(self.dither_period_s) <= 1e9:
            raise ValueError(
                f"dither_period_s: {float(self.sample_rate_hz) * float(self.dither_period_s)!r} samples "
                "per period; at most 1e9")
        if not float(self.settle_s) * float(self.sample_rate_hz) <= 2.0 ** 52:
            raise ValueError(f"settle_s: {self.settle_s!r} s is beyond 2^52 samples")
        if not float(self.sample_rate_hz) * float(self.dither_period_s) >= 8.0:
            raise ValueError(
                f"dither_period_s: {float(self.sample_rate_hz) * float(self.dither_period_s)!r} samples "
                "per dither period; at least 8 are needed")
        if not f0 < fs / 2:
            raise ValueError(
                f"dither_period_s: dither frequency {f0!r} Hz must be below fs/2 = {fs / 2!r} Hz")
        if not (math.isfinite(self.settle_s) and self.settle_s >= 0):
            raise ValueError(f"settle_s must be finite and >= 0, got {self.settle_s!r}")
        if math.isinf(self.dither_start_s):
            raise ValueError(f"dither_start_s must be finite or NaN, got {self.dither_start_s!r}")
        fc = self.cutoff_hz
        if not (math.isfinite(fc) and 0 < fc < fs / 2):
            raise ValueError(f"lpf_cutoff_hz must satisfy 0 < fc < fs/2 = {fs / 2!r}, got {fc!r}")
        ls = self.lpf_settle_s
        if ls is not None and not math.isnan(ls) and not (math.isfinite(ls) and ls >= 0):
            raise ValueError(f"lpf_settle_s must be finite and >= 0 (or None/NaN), got {ls!r}")
        if len(self.disturbance_hz) > MAX_DISTURBANCES:
            raise ValueError(
                f"disturbance_hz: at most {MAX_DISTURBANCES} base frequencies, got {len(self.disturbance_hz)}")
        for f in self.disturbance_hz:
            # DECISION: base frequencies must be finite and > 0 (the doc only filters lines).
            if not (math.isfinite(f) and f > 0):
                raise ValueError(f"disturbance_hz: every base frequency must be finite and > 0, got {f!r}")
        if len(self.coupling_prior) != len(self.coupling_prior_std):
            raise ValueError("coupling_prior and coupling_prior_std must have the same length")
        if self.coupling_prior and len(self.coupling_prior) != self.channels:
            raise ValueError(f"coupling_prior: one value per channel ({self.channels}), "
                             f"got {len(self.coupling_prior)}")
        for c, sd in zip(self.coupling_prior, self.coupling_prior_std):
            if not math.isfinite(c):
                raise ValueError(f"coupling_prior: every value must be finite, got {c!r}")
            if not (math.isfinite(sd) and sd >= 0):
                raise ValueError(f"coupling_prior_std: every value must be finite and >= 0, got {sd!r}")
        if not (math.isfinite(self.saturation_rad_s) and self.saturation_rad_s >= 0):
            raise ValueError(f"saturation_rad_s must be finite and >= 0, got {self.saturation_rad_s!r}")
        for name in ("amplitude_tol", "frequency_tol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be finite and >= 0, got {v!r}")
        quarter = 0.25 * float(self.dither_period_s)
        a, e = self.gyro_aperture_s, self.gyro_aperture_end_s
        if not (isinstance(a, (int, float, np.number)) and math.isfinite(a) and 0 <= a <= quarter):
            raise ValueError(f"gyro_aperture_s {a!r} s is outside [0, {quarter!r}] s "
                             "(a quarter dither period)")
        if not (isinstance(e, (int, float, np.number)) and math.isfinite(e) and abs(e) <= quarter):
            raise ValueError(f"gyro_aperture_end_s {e!r} s is outside +-{quarter!r} s "
                             "(a quarter dither period)")
        # DECISION: time_tol in (0, 0.5): at 0.5 or more two samples could claim one grid slot.
        if not (math.isfinite(self.time_tol) and 0 < self.time_tol < 0.5):
            raise ValueError(f"time_tol must be in (0, 0.5) samples, got {self.time_tol!r}")

    # -- derived quantities
    @property
    def dt(self) -> float:
        return 1.0 / float(self.sample_rate_hz)

    @property
    def f0(self) -> float:
        return 1.0 / float(self.dither_period_s)

    @property
    def w0(self) -> float:
        return 2.0 * math.pi * self.f0

    @property
    def samples_per_period(self) -> float:
        """N0 = fs T0 (not necessarily an integer)."""
        return float(self.sample_rate_hz) * float(self.dither_period_s)

    @property
    def cutoff_hz(self) -> float:
        """fc, default f0 / 10."""
        if self.lpf_cutoff_hz is None or math.isnan(self.lpf_cutoff_hz):
            return self.f0 / 10.0
        return float(self.lpf_cutoff_hz)

    @property
    def filter_settle_s(self) -> float:
        """lpf_settle_s, default 5 / (2 pi fc sin(pi / (2N)))."""
        if self.lpf_settle_s is None or math.isnan(self.lpf_settle_s):
            n = self.lpf_order
            return 5.0 / (2.0 * math.pi * self.cutoff_hz * math.sin(math.pi / (2.0 * n)))
        return float(self.lpf_settle_s)

    def aperture_response(self, f_hz: float) -> complex:
        """The gyro sampling aperture's response at ``f_hz`` (docs/estimators.md "Sampling
        aperture"): the mean of ``exp(i 2 pi f s)`` over ``[t + end - a, t + end]`` divided by
        ``exp(i 2 pi f t)``, i.e. ``sinc(f a) exp(i 2 pi f (end - a/2))`` with numpy's
        normalised ``sinc``; exactly 1 without an aperture."""
        a, e = float(self.gyro_aperture_s), float(self.gyro_aperture_end_s)
        if a == 0.0 and e == 0.0:
            return 1.0 + 0.0j
        return complex(np.sinc(f_hz * a) * np.exp(2j * math.pi * f_hz * (e - 0.5 * a)))

    @property
    def settle_samples(self) -> int:
        """n_s = ceil(settle_s fs - 1e-9)."""
        return ceil_tol(self.settle_s * float(self.sample_rate_hz))


# --------------------------------------------------------------------------- result

@dataclass(frozen=True)
class EstimatorResult:
    coupling: np.ndarray
    quadrature: np.ndarray
    coupling_std: np.ndarray
    quadrature_std: np.ndarray
    noise_rad_s: np.ndarray
    bias_rad_s: np.ndarray
    periods: int
    samples_used: int
    dither_amplitude_rad: float
    dither_frequency_hz: float
    dither_phase_rad: float
    flags: int
    n_nonfinite: int
    n_saturated: int
    n_spikes: int = 0


# --------------------------------------------------------------------------- rounding

def ceil_tol(x: float) -> int:
    """ceil(x - 1e-9), the doc's sample count for a time."""
    return int(math.ceil(x - 1e-9))


def round_half_away(x):
    """Round half away from zero, exact for doubles (no ``floor(x + 0.5)`` double rounding)."""
    x = np.asarray(x, dtype=float)
    t = np.trunc(x)
    frac = x - t  # exact
    return (t + np.where(frac >= 0.5, 1.0, 0.0) - np.where(frac <= -0.5, 1.0, 0.0)).astype(np.int64)


def period_bounds(config: EstimatorConfig, n_used: int) -> np.ndarray:
    """Start indices (in m) of periods 0..K, i.e. ``round(k N0)`` for k = 0..K, where K is the
    number of complete periods among ``n_used`` used samples.  Period k is
    ``[bounds[k], bounds[k+1])``."""
    n0 = config.samples_per_period
    kmax = int(n_used / n0) + 2
    bounds = round_half_away(np.arange(kmax + 1, dtype=float) * n0)
    k_complete = int(np.count_nonzero(bounds[1:] <= n_used))
    return bounds[: k_complete + 1]


# --------------------------------------------------------------------------- input checks

def check_inputs(config: EstimatorConfig, t, dither, gyro):
    t = np.asarray(t, dtype=float)
    dither = np.asarray(dither, dtype=float)
    gyro = np.asarray(gyro, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"t must be 1-D, got shape {t.shape}")
    n = t.shape[0]
    if dither.shape != (n,):
        raise ValueError(f"dither must have shape ({n},), got {dither.shape}")
    if gyro.ndim == 1 and config.channels == 1:
        gyro = gyro[:, None]
    if gyro.shape != (n, config.channels):
        raise ValueError(f"gyro must have shape ({n}, {config.channels}), got {gyro.shape}")
    return t, dither, gyro


def check_times(config: EstimatorConfig, t: np.ndarray) -> None:
    """Every sample n must satisfy |t_n - (t_first + n dt)| <= time_tol dt; raise TimeError
    naming the first sample that does not."""
    n = t.shape[0]
    if n == 0:
        return
    dt = config.dt
    t_first = t[0]
    if not math.isfinite(t_first):
        raise TimeError(f"sample 0: time {t_first!r} is not finite", 0, float(t_first), float("nan"))
    nominal = t_first + np.arange(n) * dt
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(t - nominal) <= config.time_tol * dt)   # NaN times are bad too
    if not bad.any():
        return
    i = int(np.argmax(bad))
    ti, te = float(t[i]), float(nominal[i])
    prev = float(t[i - 1])  # i >= 1 since sample 0 always matches
    step = ti - prev
    if not math.isfinite(ti):
        kind = "time is not finite"
    elif step == 0:
        kind = "duplicate timestamp"
    elif step < 0:
        kind = "time goes backwards"
    elif step > (1.0 + config.time_tol) * dt:
        kind = "gap"
    else:
        kind = "time drifts off the nominal grid (rate contradicts sample_rate_hz)"
    raise TimeError(
        f"sample {i}: {kind}: t[{i}] = {ti!r} s, t[{i - 1}] = {prev!r} s, expected "
        f"{te!r} s (t_first + {i}/fs) within {config.time_tol} samples",
        i, ti, te)


def bad_samples(config: EstimatorConfig, dither: np.ndarray, gyro: np.ndarray):
    """Boolean masks (nonfinite, saturated) per sample.

    A non-finite sample is counted as non-finite only, never also as saturated.
    """
    nonfinite = ~np.isfinite(dither) | ~np.isfinite(gyro).all(axis=1)
    if config.saturation_rad_s > 0:
        with np.errstate(invalid="ignore"):
            saturated = (np.abs(gyro) >= config.saturation_rad_s).any(axis=1) & ~nonfinite
    else:
        saturated = np.zeros(dither.shape, dtype=bool)
    return nonfinite, saturated


# --------------------------------------------------------------------------- regressors

def disturbance_lines(config: EstimatorConfig) -> np.ndarray:
    """The kept disturbance lines (Hz), in the doc's order: for each base ``f_j`` in the given
    order and ``s = -S..S`` ascending, ``f = |f_j + s f0|`` is kept when ``0 < f < fs/2``,
    ``|f - h f0| >= 0.05 f0`` for h = 0..H and ``|f - g| >= 0.01 f0`` for every kept g."""
    f0 = config.f0
    fs = float(config.sample_rate_hz)
    S = config.disturbance_sidebands
    H = config.harmonics
    kept: list[float] = []
    for fj in config.disturbance_hz:
        for s in range(-S, S + 1):
            f = abs(fj + s * f0)       # a line at a negative frequency is the line at |f|
            if not (f > 0 and f < fs / 2):
                continue
            if any(abs(f - h * f0) < 0.05 * f0 for h in range(H + 1)):
                continue
            if any(abs(f - g) < 0.01 * f0 for g in kept):
                continue
            kept.append(f)
    return np.array(kept, dtype=float)


def block_length(config: EstimatorConfig) -> int:
    """D = max(1, floor(fs min(T0/40, 1/(8 f_max), block_s) + 1e-9)), f_max = max(H f0, highest kept line)."""
    lines = disturbance_lines(config)
    f_max = config.harmonics * config.f0
    if lines.size:
        f_max = max(f_max, float(lines.max()))
    fs = float(config.sample_rate_hz)
    # DECISION: floor with the same 1e-9 guard as n_s, so that an exact integer computed with
    # rounding error (fs = 100, T0 = 46: 100 * (46 / 40) = 114.99999999999999) gives 115.
    return max(1, int(math.floor(fs * min(config.dither_period_s / 40.0, 1.0 / (8.0 * f_max), float(config.block_s)) + 1e-9)))


def regressor_names(config: EstimatorConfig) -> list[str]:
    names = ["cos(phi1)", "sin(phi1)", "u*cos(phi1)", "u*sin(phi1)"]
    for h in range(2, config.harmonics + 1):
        names += [f"cos(phi{h})", f"sin(phi{h})"]
    names += ["1", "u", "u^2"][: config.drift_order + 1]
    for f in disturbance_lines(config):
        names += [f"cos(2pi*{f:.9g}Hz*tau)", f"sin(2pi*{f:.9g}Hz*tau)"]
    return names


def poly_slice(config: EstimatorConfig) -> slice:
    """Columns of the polynomial (bias/drift) regressors."""
    start = 4 + 2 * (config.harmonics - 1)
    return slice(start, start + config.drift_order + 1)


def regressor_matrix(config: EstimatorConfig, m: np.ndarray) -> np.ndarray:
    """r(tau_m) for used-sample indices m, shape (len(m), P), columns as regressor_names."""
    tau = m * config.dt
    u = tau / config.dither_period_s
    w0 = config.w0
    cols = []
    c1, s1 = np.cos(w0 * tau), np.sin(w0 * tau)
    cols += [c1, s1, u * c1, u * s1]
    for h in range(2, config.harmonics + 1):
        ph = h * w0 * tau
        cols += [np.cos(ph), np.sin(ph)]
    ones = np.ones_like(tau)
    cols += [ones, u, u * u][: config.drift_order + 1]
    for f in disturbance_lines(config):
        ph = 2.0 * math.pi * f * tau
        cols += [np.cos(ph), np.sin(ph)]
    return np.column_stack(cols)


def wrap_pi(x: float) -> float:
    """Wrap to (-pi, pi]."""
    y = math.remainder(x, 2.0 * math.pi)  # in [-pi, pi]
    if y <= -math.pi:
        y += 2.0 * math.pi
    return y
