"""Dither estimators (C implementation): the paper's lock-in and the least-squares method.

See docs/estimators.md for the exact definitions and ``gyrocal.reference`` for the
independent numpy/scipy implementation.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _core
from ._errors import InsufficientDataError, InvalidInputError, NoDitherError

__all__ = ["DitherEstimator", "DitherResult", "butter_sos", "FLAG_NAMES"]

#: Result flag bits by name, as in docs/estimators.md (the header's GYROCAL_FLAG_* values).
FLAG_NAMES: dict[int, str] = {bit: name for name, bit in _core.FLAGS.items()}

#: gyrocal_estimator_config_init()'s defaults: the keyword defaults below are these values.
_DEFAULTS: dict = _core.estimator_defaults()


def butter_sos(order: int, cutoff_hz: float, sample_rate_hz: float) -> NDArray[np.float64]:
    """Digital Butterworth low-pass as second-order sections.

    Parameters
    ----------
    order : int
        Filter order, 1 to 8.
    cutoff_hz : float
        -3 dB frequency in Hz, ``0 < cutoff_hz < sample_rate_hz / 2``.
    sample_rate_hz : float
        Sample rate in Hz.

    Returns
    -------
    ndarray, shape (n_sections, 6)
        Rows ``[b0, b1, b2, 1, a1, a2]``, equal to
        ``scipy.signal.butter(order, cutoff_hz, fs=sample_rate_hz, output='sos')``.
    """
    return _core.butter_sos(int(order), float(cutoff_hz), float(sample_rate_hz))


@dataclass(frozen=True)
class DitherResult:
    """Estimate of one dither experiment (all per-channel arrays have shape ``(channels,)``).

    Attributes
    ----------
    coupling, quadrature : ndarray
        In-phase coupling ``c`` and quadrature ``q`` (dimensionless): near the record centre the
        gyro reads ``c * dtheta/dt + q * w * theta + ...``.
    coupling_std, quadrature_std : ndarray
        1-sigma uncertainties (dimensionless).
    noise_rad_s : ndarray
        ``ls``: white-equivalent per-sample noise at the dither frequency (rad/s); NaN for paper.
    bias_rad_s : ndarray
        ``ls``: gyro bias at the record centre (rad/s); NaN for paper.
    periods, samples_used : int
        Whole dither periods used and the samples in them.
    dither_amplitude_rad, dither_frequency_hz, dither_phase_rad : float
        Measured dither (rad, Hz, rad relative to the dither start).
    flags : int
        ``GYROCAL_FLAG_*`` bits; ``flag_names`` lists them.
    n_nonfinite, n_saturated, n_spikes : int
        Samples skipped: non-finite, saturated, isolated spikes (finite values far off their
        neighbours' trend, docs/estimators.md "Spikes").
    lines_hz : list of list of float
        ``ls`` at sea: the narrow lines the search found in each channel (Hz), by its own
        first pass (docs/estimators.md, "Lent columns").
    """

    coupling: NDArray[np.float64]
    quadrature: NDArray[np.float64]
    coupling_std: NDArray[np.float64]
    quadrature_std: NDArray[np.float64]
    noise_rad_s: NDArray[np.float64]
    bias_rad_s: NDArray[np.float64]
    periods: int
    samples_used: int
    dither_amplitude_rad: float
    dither_frequency_hz: float
    dither_phase_rad: float
    flags: int
    n_nonfinite: int
    n_saturated: int
    n_spikes: int
    lines_hz: list = field(default_factory=list)
    flag_names: list[str] = field(default_factory=list)

    @property
    def std(self) -> NDArray[np.float64]:
        """Alias of ``coupling_std``."""
        return self.coupling_std


class DitherEstimator:
    """Streaming estimator of the gyro couplings of one dither experiment.

    Parameters
    ----------
    sample_rate_hz : float
        Sample rate (Hz); timestamps must lie on this grid.
    dither_period_s : float
        Nominal dither period ``T0`` (s).
    dither_amplitude_rad : float
        Nominal dither amplitude ``theta0`` (rad).
    method : {"ls", "paper"}
        ``ls`` (default): least squares over whole periods against the measured dither;
        ``paper``: the paper's lock-in with a Butterworth low-pass.
    channels : int
        Gyro channels, 1 to 3.
    settle_s : float
        Coarse-alignment time skipped at the start (s).
    lpf_order : int
        ``paper``: Butterworth order.
    lpf_cutoff_hz : float, optional
        ``paper``: cutoff (Hz); default a decade below the dither frequency.
    dither_start_s, lpf_settle_s, harmonics, drift_order, disturbance_hz, disturbance_sidebands,
    taper_periods, block_s, saturation_rad_s, amplitude_tol, frequency_tol, min_periods, time_tol
        See docs/estimators.md; ``disturbance_hz`` optionally lists up to four known
        disturbance lines (Hz), e.g. the ship's yaw and pitch/roll frequencies (hints: the
        ``ls`` method finds lines by itself).
    kinematic_regressors, max_lines, line_false_alarm, max_record_s
        ``ls`` at sea (docs/estimators.md): the other channels' rates and their products with
        tan(dither angle) as regressors (default True), at most ``max_lines`` narrow lines found
        per channel (default 16; 0 = no search), the search's false-alarm probability per step
        (0.01), and the longest record (s) the sea stage holds (1800; longer records get the
        plain ``ls`` fit and the ``SEA_OFF`` flag). ``max_record_s`` is at most 43200 s and at
        most 2^19 blocks of the sea record (about 1 GB, allocated at construction):
        :class:`~gyrocal.InvalidInputError` beyond either.
    coupling_prior, coupling_prior_std : array_like of ``channels`` floats, optional
        ``ls`` at sea, references (docs/estimators.md "References"): what the experiment
        plan says of each channel's coupling before the data (dimensionless) -- its nominal
        value ``mu_i = d_i``, the ideal gyro's input axis dotted with the dither direction
        ``d`` in the platform frame, and its 1-sigma (finite, >= 0; 0 = no prior for that
        channel). A channel whose own coupling the data determine worse than its prior (the
        vertical gyro in swell, which sees the ship's heading motion at the dither frequency
        that no other gyro measures) lends the other channels its rate and integrated angle
        as regressors, and their couplings are composed with the prior-combined estimate of
        its coupling. Both or neither; ``None`` (default): no prior on any channel.
        :func:`gyrocal.calibrate` sets them from the plan (see its ``prior_*`` arguments).
    gyro_aperture_s, gyro_aperture_end_s : float
        The gyro's sampling aperture (docs/estimators.md "Sampling aperture"), both methods:
        each gyro sample is the mean rate over ``[t + end - a, t + end]`` (s), ``t`` its time
        stamp, ``a = gyro_aperture_s`` in ``[0, dither_period_s / 4]`` (0, the default:
        instantaneous rates) and ``end = gyro_aperture_end_s`` in ``+-dither_period_s / 4``
        (0, the default: the interval ends at the stamp, as an angle-increment gyro's
        increment since the previous sample; ``a / 2``: centred on the stamp). The couplings
        are corrected for the interval's response at the dither frequency; nothing in the
        data tells an interval mean from an instantaneous rate, so it must be declared
        (an undeclared one-sample aperture costs ``-(pi f0 dt)^2 / 6`` of every coupling
        centred, four times that ending at the stamp).

    Raises
    ------
    InvalidInputError
        An option is out of range; for the priors: only one of the two given, not one
        number per channel, a non-finite value or a negative std (the message names the
        key and the channel).

    Notes
    -----
    ``push`` accepts float64 arrays of any layout without copying (other dtypes are converted)
    and releases the GIL while the C library works. Memory does not grow with the record.

    An estimator pickles at any point of a record (``pickle``, ``copy.deepcopy``,
    multiprocessing, Dask): the copy continues exactly where the original was, so the same
    pushes give bitwise the same results. The pickle holds the C state (a few KB to a few MB,
    bounded by ``max_record_s``) and is read back by the same gyrocal build only: it is not a
    storage format (docs/estimators.md "Pickling").

    One estimator serves one thread at a time: a call made while another thread is inside
    ``push``, ``result``, ``reset`` or ``samples`` of the same estimator raises
    :class:`~gyrocal.ConcurrentUseError` at once and does nothing. Separate estimators may
    run on separate threads.
    """

    def __init__(self, sample_rate_hz: float, dither_period_s: float, dither_amplitude_rad: float,
                 method: str = _DEFAULTS["method"], channels: int = _DEFAULTS["channels"],
                 settle_s: float = _DEFAULTS["settle_s"], lpf_order: int = _DEFAULTS["lpf_order"],
                 lpf_cutoff_hz: float | None = _DEFAULTS["lpf_cutoff_hz"], *,
                 dither_start_s: float | None = _DEFAULTS["dither_start_s"],
                 lpf_settle_s: float | None = _DEFAULTS["lpf_settle_s"],
                 harmonics: int = _DEFAULTS["harmonics"], drift_order: int = _DEFAULTS["drift_order"],
                 disturbance_hz: Sequence[float] = _DEFAULTS["disturbance_hz"],
                 disturbance_sidebands: int = _DEFAULTS["disturbance_sidebands"],
                 taper_periods: int = _DEFAULTS["taper_periods"], block_s: float = _DEFAULTS["block_s"],
                 saturation_rad_s: float = _DEFAULTS["saturation_rad_s"],
                 amplitude_tol: float = _DEFAULTS["amplitude_tol"],
                 frequency_tol: float = _DEFAULTS["frequency_tol"],
                 min_periods: int = _DEFAULTS["min_periods"],
                 time_tol: float = _DEFAULTS["time_tol"],
                 kinematic_regressors: bool = bool(_DEFAULTS["kinematic_regressors"]),
                 max_lines: int = _DEFAULTS["max_lines"],
                 line_false_alarm: float = _DEFAULTS["line_false_alarm"],
                 max_record_s: float = _DEFAULTS["max_record_s"],
                 coupling_prior: ArrayLike | None = _DEFAULTS["coupling_prior"],
                 coupling_prior_std: ArrayLike | None = _DEFAULTS["coupling_prior_std"],
                 gyro_aperture_s: float = _DEFAULTS["gyro_aperture_s"],
                 gyro_aperture_end_s: float = _DEFAULTS["gyro_aperture_end_s"]) -> None:
        if (coupling_prior is None) != (coupling_prior_std is None):
            given, missing = (("coupling_prior", "coupling_prior_std") if coupling_prior_std is None
                              else ("coupling_prior_std", "coupling_prior"))
            raise InvalidInputError(f"{given} given without {missing}: a prior needs both its "
                                    f"nominal couplings and their 1-sigma (or neither)")
        #: Per-channel prior (tuples of floats) or None: what the C estimator was given.
        self.channels = int(channels)
        self.coupling_prior = _prior(coupling_prior, "coupling_prior", self.channels)
        self.coupling_prior_std = _prior(coupling_prior_std, "coupling_prior_std", self.channels)
        self.method = str(method)
        self.sample_rate_hz = float(sample_rate_hz)
        self.dither_period_s = float(dither_period_s)
        self.dither_amplitude_rad = float(dither_amplitude_rad)
        self._core = _core.Estimator(dict(
            sample_rate_hz=float(sample_rate_hz), dither_period_s=float(dither_period_s),
            dither_amplitude_rad=float(dither_amplitude_rad), method=self.method,
            channels=self.channels, settle_s=float(settle_s), lpf_order=int(lpf_order),
            lpf_cutoff_hz=lpf_cutoff_hz, dither_start_s=dither_start_s, lpf_settle_s=lpf_settle_s,
            harmonics=int(harmonics), drift_order=int(drift_order),
            disturbance_hz=[float(f) for f in disturbance_hz],
            disturbance_sidebands=int(disturbance_sidebands), taper_periods=int(taper_periods),
            block_s=float(block_s),
            saturation_rad_s=float(saturation_rad_s), amplitude_tol=float(amplitude_tol),
            frequency_tol=float(frequency_tol), min_periods=int(min_periods),
            time_tol=float(time_tol), kinematic_regressors=bool(kinematic_regressors),
            max_lines=int(max_lines), line_false_alarm=float(line_false_alarm),
            max_record_s=float(max_record_s), coupling_prior=self.coupling_prior,
            coupling_prior_std=self.coupling_prior_std, gyro_aperture_s=float(gyro_aperture_s),
            gyro_aperture_end_s=float(gyro_aperture_end_s)))

    def push(self, t: ArrayLike, dither: ArrayLike, gyro: ArrayLike) -> None:
        """Add samples: times ``t`` (s, shape (n,)), measured dither angle (rad, (n,)) and gyro
        rates (rad/s, (n, channels)). Any number of calls, any sizes.

        Raises
        ------
        TimeError
            A timestamp is off the sample grid; the samples before it are kept.
            ``err.sample_index`` / ``err.chunk_index`` locate it (since creation / in this
            call).
        InvalidInputError
            Shapes do not match.
        """
        self._core.push(t, dither, gyro)

    def result(self) -> DitherResult:
        """The estimate over the whole periods pushed so far.

        Raises
        ------
        InsufficientDataError
            Fewer than two whole periods; ``err.result`` holds the partial result.
        NoDitherError
            The dither is absent; ``err.result`` holds the partial result.
        """
        status, message, fields = self._core.result()
        flags = int(fields["flags"])
        res = DitherResult(**fields, flag_names=[n for bit, n in FLAG_NAMES.items() if flags & bit])
        if status == _core.E_NO_DITHER:
            raise NoDitherError(message, res)
        if status == _core.E_INSUFFICIENT_DATA:
            raise InsufficientDataError(message, res)
        return res

    @property
    def config(self) -> dict:
        """The configuration the C estimator holds (``gyrocal_estimator_get_config``), under
        this class's keyword names, derived defaults resolved (e.g. ``lpf_cutoff_hz``);
        ``DitherEstimator(**est.config)`` configures the same estimator again. The priors
        are ``None`` when no channel has one."""
        return dict(self._core.config())

    def __reduce__(self):
        # The C state (gyrocal_estimator_state_save: configuration, counters, block sums,
        # period stores, noise batches, filter states, sea record) as bytes, plus this
        # object's own attributes: the copy continues the record bitwise like the original
        # (docs/estimators.md "Pickling"). Same gyrocal build only, like the bytes themselves.
        attributes = {k: v for k, v in self.__dict__.items() if k != "_core"}
        return (_restore, (type(self), self._core.state(), attributes))

    def reset(self) -> None:
        """Forget every sample; the configuration stays."""
        self._core.reset()

    @property
    def samples(self) -> int:
        """Samples accepted since creation or the last reset."""
        return int(self._core.samples)

    def __repr__(self) -> str:
        return (f"DitherEstimator(sample_rate_hz={self.sample_rate_hz!r}, "
                f"dither_period_s={self.dither_period_s!r}, "
                f"dither_amplitude_rad={self.dither_amplitude_rad!r}, method={self.method!r}, "
                f"channels={self.channels}"
                + ("" if self.coupling_prior is None else
                   f", coupling_prior={self.coupling_prior!r}, "
                   f"coupling_prior_std={self.coupling_prior_std!r}")
                + f", samples={self.samples})")


def _prior(value: ArrayLike | None, key: str, channels: int) -> tuple[float, ...] | None:
    """A prior option as a tuple of ``channels`` floats (None stays None); the values are
    checked by the C library, whose messages name the key and the channel."""
    if value is None:
        return None
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(f"{key} must be numbers, one per channel, got {value!r:.60}") from None
    if a.ndim != 1 or (1 <= channels <= _core.MAX_CHANNELS and a.size != channels):
        raise InvalidInputError(f"{key} must hold one number per channel ({channels}), "
                                f"got shape {a.shape}")
    return tuple(float(v) for v in a)


def _restore(cls: type, state: bytes, attributes: dict) -> DitherEstimator:
    """Unpickle a :class:`DitherEstimator` (module level, so pickle finds it by name).

    Raises
    ------
    InvalidInputError
        ``state`` is not a state written by this gyrocal build (truncated, corrupted, another
        version or build).
    """
    est = cls.__new__(cls)
    est.__dict__.update(attributes)
    est._core = _core.Estimator.from_state(bytes(state))
    return est
