"""A whole calibration: from a session (manifest or simulation) to a :class:`Calibration`.

:func:`calibrate` runs one :class:`gyrocal.DitherEstimator` per experiment (streaming the log
in blocks, so any record length fits in memory), hands every experiment's couplings and
uncertainties with its dither axis and lock angle to :class:`gyrocal.Solver`, and returns a
:class:`Calibration`: the six misalignment angles (arcsec) with 1-sigma, the observable
scale-factor errors (ppm), the forward model M and the correction C = M^-1, per-experiment
diagnostics and provenance.  ``Calibration.save``/``Calibration.load`` round-trip it through
the JSON file of SPEC §6 losslessly; ``Calibration.compensator()`` gives the
:class:`gyrocal.Compensator` the navigation software applies.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import math
import os
import pathlib
import platform
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ._errors import InsufficientDataError, InvalidInputError, TimeError, UnobservableError
from ._names import ANGLE_NAMES, ARCSEC_PER_RAD, AXES, GIMBAL_AXES, METHODS
from .files import calibration_file as _cf
from .files.errors import FileFormatError
from .files.logs import DEFAULT_CHUNK_ROWS, REQUIRED_COLUMNS, data_line, iter_log_chunks
from .files.manifest import Manifest, ManifestExperiment, load_manifest

__all__ = ["Calibration", "ExperimentResult", "calibrate", "compensator", "ARCSEC_PER_RAD",
           "PARAMETER_NAMES", "METHODS"]

ANGLES = ANGLE_NAMES
#: Solver observability keys -> the parameter names used in messages and reports.
PARAMETER_NAMES = {**{k: f"m_{k}" for k in ANGLES}, **{f"scale_{a}": f"k_{a}" for a in AXES}}


# ------------------------------------------------------------------------------ data types

@dataclass
class ExperimentResult:
    """Diagnostics of one experiment: what the estimator measured and how well the solved
    model explains it.  Per-channel arrays have shape (3,), order gx, gy, gz."""

    name: str
    dither_axis: Any                 # as given: "x" | "y" | "z" | [3 floats] in G
    psi_deg: float                   # nominal lock angle
    psi_used_deg: float              # the one given to the solver (measured when logged)
    method: str
    coupling: np.ndarray
    quadrature: np.ndarray
    coupling_std: np.ndarray
    quadrature_std: np.ndarray
    noise_rad_s: np.ndarray
    bias_rad_s: np.ndarray
    residual: np.ndarray             # measured - predicted coupling (solver)
    periods: int
    samples_used: int
    samples: int                     # samples pushed (settle included)
    dither_amplitude_rad: float      # measured
    dither_frequency_hz: float       # measured
    dither_phase_rad: float          # measured
    nominal_amplitude_rad: float
    nominal_period_s: float
    settle_s: float
    sample_rate_hz: float
    flags: int
    flag_names: list
    n_nonfinite: int
    n_saturated: int
    disturbance_hz: list = field(default_factory=list)
    file: str | None = None          # log file (absolute path) or None for in-memory data
    sha256: str | None = None        # of the log file

    _ARRAYS = ("coupling", "quadrature", "coupling_std", "quadrature_std", "noise_rad_s",
               "bias_rad_s", "residual")
    _FLOATS = ("psi_deg", "psi_used_deg", "dither_amplitude_rad", "dither_frequency_hz",
               "dither_phase_rad", "nominal_amplitude_rad", "nominal_period_s", "settle_s",
               "sample_rate_hz")
    _INTS = ("periods", "samples_used", "samples", "flags", "n_nonfinite", "n_saturated")

    def to_dict(self) -> dict:
        d = {}
        for k in self.__dataclass_fields__:
            v = getattr(self, k)
            d[k] = list(v) if isinstance(v, tuple) else v
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ExperimentResult":
        kw = {}
        for k in cls.__dataclass_fields__:
            if k not in d:
                if k in ("disturbance_hz",):
                    kw[k] = []
                    continue
                if k in ("file", "sha256"):
                    kw[k] = None
                    continue
                raise KeyError(k)
            v = d[k]
            if k in cls._ARRAYS:
                v = _cf.floats_from_json(v)
            elif k in cls._FLOATS:
                v = _cf.float_from_json(v)
            elif k in cls._INTS:
                v = int(v)
            elif k == "disturbance_hz":
                v = [_cf.float_from_json(x) for x in v]
            elif k == "flag_names":
                v = list(v)
            kw[k] = v
        return cls(**kw)


@dataclass
class Calibration:
    """Result of a calibration session (SPEC §4, §6).

    ``M`` is the forward model (``omega_meas = M omega_P + b``) and ``C = M^-1`` the
    correction (``omega_corrected = C (omega_meas - b)``).  Angles ``m_ij = u_i . e_j`` in
    arcsec keyed ``xy .. zy``; their 1-sigma is NaN where the plan cannot observe them (the
    angle is then the solver's assumed 0).  ``scale_factor_ppm`` is None where unobservable.
    ``bias_rad_s`` is None: the dither procedure does not estimate the bias.
    """

    M: np.ndarray
    C: np.ndarray
    misalignment_arcsec: dict
    misalignment_sigma_arcsec: dict
    scale_factor_ppm: dict
    scale_factor_sigma_ppm: dict
    observable: dict
    bias_rad_s: np.ndarray | None = None
    method: str = "ls"
    experiments: list = field(default_factory=list)
    provenance: dict = field(default_factory=dict)
    solver: dict = field(default_factory=dict)   # chi2, dof, residuals, row_covariance, rad values

    schema = _cf.CALIBRATION_SCHEMA

    # -- derived ----------------------------------------------------------------------
    @property
    def unobservable(self) -> list:
        """Parameter names (``m_xy`` .. ``k_z``) the session could not observe."""
        return [PARAMETER_NAMES[k] for k, v in self.observable.items() if not v]

    def misalignment_rad(self) -> dict:
        return {k: v / ARCSEC_PER_RAD for k, v in self.misalignment_arcsec.items()}

    def compensator(self):
        """A :class:`gyrocal.Compensator` applying ``C (omega_meas - b)``."""
        from . import Compensator
        return Compensator(np.asarray(self.C, dtype=float),
                           None if self.bias_rad_s is None else np.asarray(self.bias_rad_s, float))

    @classmethod
    def from_solution(cls, solution: Any, *, method: str = "ls", experiments: list | None = None,
                      bias_rad_s: Any = None, provenance: dict | None = None) -> "Calibration":
        """A calibration from a :class:`gyrocal.Solution` (``Solver.solve()``), e.g. one
        solved in a script, so that it can be saved and used by ``gyrocal apply``.

        Parameters
        ----------
        solution : gyrocal.Solution
            The solved model; unobservable angles get a NaN sigma and unobservable scale
            factors ``None``, as in :func:`calibrate`.
        method : {"ls", "paper"}
            Estimator that measured the couplings (recorded in the file).
        experiments : list of ExperimentResult, optional
            Per-experiment diagnostics (none by default).
        bias_rad_s : array_like (3,), optional
            Gyro bias (rad/s) the compensation removes; ``None`` (default) for none.
        provenance : dict, optional
            Merged over the default provenance (library version, method, creation time).

        Raises
        ------
        InvalidInputError
            ``method`` is unknown or ``bias_rad_s`` does not have shape (3,).
        """
        from . import __version__

        if method not in METHODS:
            raise InvalidInputError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
        bias = None
        if bias_rad_s is not None:
            bias = np.array(bias_rad_s, dtype=float)
            if bias.shape != (3,):
                raise InvalidInputError(f"bias_rad_s must have shape (3,), got {bias.shape}")
        obs = {k: bool(v) for k, v in solution.observable.items()}
        prov = {"library": "gyrocal", "library_version": __version__, "method": method,
                "created_utc": _utc_now(), "source": {"kind": "solution"},
                "python": platform.python_version(), "numpy": np.__version__}
        prov.update(provenance or {})
        return cls(
            M=np.array(solution.M, float), C=np.array(solution.C, float),
            misalignment_arcsec={k: float(solution.misalignment_rad[k]) * ARCSEC_PER_RAD
                                 for k in ANGLES},
            misalignment_sigma_arcsec={k: float(solution.misalignment_std_rad[k]) * ARCSEC_PER_RAD
                                       if obs[k] else math.nan for k in ANGLES},
            scale_factor_ppm={a: float(solution.scale_factor[a]) * 1e6 if obs[f"scale_{a}"]
                              else None for a in AXES},
            scale_factor_sigma_ppm={a: float(solution.scale_factor_std[a]) * 1e6
                                    if obs[f"scale_{a}"] else None for a in AXES},
            observable=obs, bias_rad_s=bias, method=method, experiments=list(experiments or []),
            provenance=prov,
            solver={
                "chi2": float(solution.chi2), "dof": int(solution.dof),
                "residuals": np.array(solution.residuals, float),
                "row_covariance": np.array(solution.row_covariance, float),
                "misalignment_rad": {k: float(v) for k, v in solution.misalignment_rad.items()},
                "misalignment_std_rad": {k: float(v)
                                         for k, v in solution.misalignment_std_rad.items()},
                "scale_factor": {k: float(v) for k, v in solution.scale_factor.items()},
                "scale_factor_std": {k: float(v) for k, v in solution.scale_factor_std.items()},
            },
        )

    def __repr__(self) -> str:
        # The dataclass repr would print every experiment's arrays; this is the summary.
        angles = ", ".join(f"{k}={v:+.3f}" for k, v in self.misalignment_arcsec.items())
        scale = ", ".join(f"{a}={'None' if v is None else f'{v:+.2f}'}"
                          for a, v in self.scale_factor_ppm.items())
        return (f"Calibration(method={self.method!r}, misalignment_arcsec={{{angles}}}, "
                f"scale_factor_ppm={{{scale}}}, experiments={len(self.experiments)})")

    # -- serialisation ------------------------------------------------------------------
    def to_dict(self) -> dict:
        """The JSON document (SPEC §6 minimum keys first), values not yet JSON-encoded."""
        return {
            "schema": _cf.CALIBRATION_SCHEMA,
            "misalignment_arcsec": dict(self.misalignment_arcsec),
            "misalignment_sigma_arcsec": dict(self.misalignment_sigma_arcsec),
            "scale_factor_ppm": dict(self.scale_factor_ppm),
            "scale_factor_sigma_ppm": dict(self.scale_factor_sigma_ppm),
            "observable": dict(self.observable),
            "M": np.asarray(self.M),
            "C": np.asarray(self.C),
            "bias_rad_s": None if self.bias_rad_s is None else np.asarray(self.bias_rad_s),
            "method": self.method,
            "experiments": [e.to_dict() for e in self.experiments],
            "solver": dict(self.solver),
            "provenance": dict(self.provenance),
        }

    def to_json(self) -> str:
        return _cf.dumps_calibration(self.to_dict())

    def save(self, path: str | os.PathLike, force: bool = False) -> pathlib.Path:
        """Write the calibration file atomically; an existing file is replaced only with
        ``force`` (``FileExistsError`` otherwise)."""
        return _cf.write_calibration_file(path, self.to_dict(), force=force)

    @classmethod
    def from_dict(cls, doc: dict, path: str | os.PathLike = "<calibration>") -> "Calibration":
        def opt(v):
            return None if v is None else _cf.float_from_json(v)

        try:
            solver = dict(doc.get("solver", {}))
            for k in ("residuals", "row_covariance"):
                if k in solver:
                    solver[k] = _cf.floats_from_json(solver[k])
            for k in ("misalignment_rad", "misalignment_std_rad", "scale_factor", "scale_factor_std"):
                if k in solver:
                    solver[k] = {n: _cf.float_from_json(v) for n, v in solver[k].items()}
            if "chi2" in solver:
                solver["chi2"] = _cf.float_from_json(solver["chi2"])
            sf = doc["scale_factor_ppm"]
            sfs = doc.get("scale_factor_sigma_ppm", {a: None for a in AXES})
            observable = doc.get("observable")
            if observable is None:  # derive from the sigmas (files written by other tools)
                observable = {k: doc["misalignment_sigma_arcsec"][k] is not None for k in ANGLES}
                observable.update({f"scale_{a}": sf[a] is not None for a in AXES})
            return cls(
                M=_cf.floats_from_json(doc["M"]), C=_cf.floats_from_json(doc["C"]),
                misalignment_arcsec={k: _cf.float_from_json(doc["misalignment_arcsec"][k]) for k in ANGLES},
                misalignment_sigma_arcsec={k: _cf.float_from_json(doc["misalignment_sigma_arcsec"][k])
                                           for k in ANGLES},
                scale_factor_ppm={a: opt(sf[a]) for a in AXES},
                scale_factor_sigma_ppm={a: opt(sfs[a]) for a in AXES},
                observable={k: bool(v) for k, v in observable.items()},
                bias_rad_s=None if doc["bias_rad_s"] is None else _cf.floats_from_json(doc["bias_rad_s"]),
                method=str(doc.get("method", "")),
                experiments=[ExperimentResult.from_dict(e) for e in doc.get("experiments", [])],
                provenance=dict(doc.get("provenance", {})),
                solver=solver,
            )
        except (KeyError, TypeError, ValueError) as err:
            raise FileFormatError(path, None, f"malformed calibration: {type(err).__name__}: {err}") from None

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Calibration":
        """Read a calibration file (``FileFormatError`` naming file and line on bad input,
        including an unknown ``schema``)."""
        return cls.from_dict(_cf.read_calibration_file(path), path)

    # -- report ---------------------------------------------------------------------------
    def report(self) -> str:
        """A short human-readable report."""
        out = [f"method {self.method}: misalignment m_ij = u_i . e_j (arcsec, 1-sigma)"]
        for k in ANGLES:
            s = self.misalignment_sigma_arcsec[k]
            val = self.misalignment_arcsec[k]
            out.append(f"  m_{k} {val:+10.3f}  +- {s:.3f}" if math.isfinite(s)
                       else f"  m_{k}  unobservable (assumed 0)")
        out.append("scale factor error (ppm, 1-sigma)")
        for a in AXES:
            v = self.scale_factor_ppm[a]
            s = self.scale_factor_sigma_ppm[a]
            out.append(f"  k_{a} {v:+10.2f}  +- {s:.2f}" if v is not None
                       else f"  k_{a}  unobservable")
        chi2, dof = self.solver.get("chi2"), self.solver.get("dof")
        if chi2 is not None:
            out.append(f"solver: chi2 {chi2:.3g} with {dof} degrees of freedom")
        for e in self.experiments:
            flags = ",".join(e.flag_names) if e.flag_names else "ok"
            out.append(f"  {e.name:<10s} axis {_axis_text(e.dither_axis)} psi {e.psi_used_deg:g} deg, "
                       f"{e.periods} periods, amplitude {math.degrees(e.dither_amplitude_rad):.4f} deg, "
                       f"f {e.dither_frequency_hz:.6g} Hz, flags {flags}")
        if self.unobservable:
            out.append("not observable with this plan: " + ", ".join(self.unobservable))
        return "\n".join(out)


def _axis_text(axis) -> str:
    if isinstance(axis, str):
        return axis
    return "[" + ", ".join(f"{float(c):.4g}" for c in axis) + "]"


def compensator(calibration: "Calibration | str | os.PathLike | Any", bias=None):
    """A :class:`gyrocal.Compensator` from a :class:`Calibration`, a calibration file path,
    or a 3x3 correction matrix C (with optional ``bias``, rad/s)."""
    from . import Compensator
    if isinstance(calibration, (str, os.PathLike)):
        calibration = Calibration.load(calibration)
    if isinstance(calibration, Calibration):
        return calibration.compensator()
    return Compensator(np.asarray(calibration, dtype=float), bias)


# ------------------------------------------------------------------------------ calibrate

@dataclass
class _Spec:
    """One experiment, whatever its source."""

    name: str
    dither_axis: Any
    axis_vector: tuple
    psi_deg: float
    psi_used_deg: float
    amplitude_rad: float
    period_s: float
    settle_s: float
    sample_rate_hz: float
    disturbance_hz: tuple
    dither_start_s: float | None
    feed: Callable        # feed(estimator) pushes every sample
    file: str | None = None
    sha256: Callable | None = None


def _is_session(obj) -> bool:
    exps = getattr(obj, "experiments", None)
    return (hasattr(obj, "sample_rate_hz") and isinstance(exps, list) and bool(exps)
            and hasattr(exps[0], "gyro"))


def _feed_file(e: ManifestExperiment, chunk_rows: int, columns: dict | None = None):
    def feed(est):
        for ch in iter_log_chunks(e.file, e.units, chunk_rows, REQUIRED_COLUMNS, e.format,
                                  columns=e.columns or columns):
            try:
                est.push(ch.t, ch.dither, ch.gyro)
            except TimeError as err:
                # sample_index counts from the estimator's creation, i.e. data rows of the log
                line = (data_line(err.sample_index)
                        if err.sample_index is not None and ch.first_line is not None else None)
                raise FileFormatError(e.file, line, f"timestamp off the {e.sample_rate_hz:g} Hz "
                                                    f"grid: {err}") from err
    return feed


def _sha256_file(path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _specs_from_manifest(man: Manifest, chunk_rows: int, columns: dict | None = None) -> list:
    out = []
    for e in man.experiments:
        out.append(_Spec(
            name=e.name, dither_axis=e.dither_axis if isinstance(e.dither_axis, str) else list(e.dither_axis),
            axis_vector=tuple(e.dither_axis_vector), psi_deg=e.psi_deg, psi_used_deg=e.psi_used_deg,
            amplitude_rad=e.dither_amplitude_rad, period_s=e.dither_period_s, settle_s=e.settle_s,
            sample_rate_hz=e.sample_rate_hz, disturbance_hz=tuple(e.disturbance_hz),
            dither_start_s=e.dither_start_s, feed=_feed_file(e, chunk_rows, columns), file=str(e.file),
            sha256=(lambda p=e.file: _sha256_file(p))))
    return out


def _specs_from_session(session, chunk_rows: int) -> list:
    out = []
    fs = float(session.sample_rate_hz)
    for e in session.experiments:
        def feed(est, e=e):
            n = len(e.t)
            for s in range(0, n, chunk_rows):
                est.push(e.t[s:s + chunk_rows], e.dither[s:s + chunk_rows], e.gyro[s:s + chunk_rows])
        axis = e.dither_axis
        vec = GIMBAL_AXES[axis] if isinstance(axis, str) else tuple(float(c) for c in axis)
        psi_meas = getattr(e, "psi_measured_deg", None)
        out.append(_Spec(
            name=e.name, dither_axis=axis if isinstance(axis, str) else list(vec), axis_vector=vec,
            psi_deg=float(e.psi_deg), psi_used_deg=float(e.psi_deg if psi_meas is None else psi_meas),
            amplitude_rad=math.radians(e.dither_amplitude_deg), period_s=float(e.dither_period_s),
            settle_s=float(e.settle_s), sample_rate_hz=fs,
            disturbance_hz=tuple(float(f) for f in getattr(e, "disturbance_hz", ()) or ()),
            dither_start_s=getattr(e, "dither_start_s", None), feed=feed))
    return out


def _utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def calibrate(source, method: str = "ls", require_all: bool = False, *,
              chunk_rows: int = DEFAULT_CHUNK_ROWS, estimator_options: dict | None = None,
              progress: Callable[[str], None] | None = None,
              columns: dict | None = None) -> Calibration:
    """Calibrate from a session.

    Parameters
    ----------
    source : path, Manifest or gyrocal.sim.SimSession
        A session manifest (path or :class:`gyrocal.files.Manifest`) whose logs are streamed
        in blocks of ``chunk_rows`` rows, or an in-memory simulated session.
    method : {"ls", "paper"}
        Estimator of every experiment's couplings (see docs/estimators.md).
    require_all : bool
        Raise :class:`gyrocal.UnobservableError` naming the parameters (``m_xy`` .. ``k_z``)
        the plan cannot observe, instead of returning them as unobservable.
    estimator_options : dict, optional
        Extra keyword arguments for every :class:`gyrocal.DitherEstimator` (e.g.
        ``{"harmonics": 2}``); the per-experiment ``disturbance_hz`` of the session is used
        unless given here.
    progress : callable, optional
        Called with each experiment's name before it is processed.
    columns : dict, optional
        The logs' column names (standard name -> name in the log, see
        :func:`gyrocal.files.iter_table`) for experiments whose manifest gives no ``columns``.

    Raises
    ------
    FileFormatError
        Bad manifest or log (``FILE:LINE: problem``), timestamps off the sample grid included.
    InsufficientDataError, NoDitherError
        An experiment's record is too short, gave no usable coupling, or has no dither; the
        message names the experiment (and file).
    UnobservableError
        The plan observes none of the angles, or (``require_all``) not all parameters.
    """
    from . import DitherEstimator, Solver

    if method not in METHODS:
        raise InvalidInputError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    chunk_rows = int(chunk_rows)
    if chunk_rows < 1:
        raise InvalidInputError("chunk_rows must be >= 1")
    options = dict(estimator_options or {})

    if isinstance(source, (str, os.PathLike)):
        source = load_manifest(source)
    if isinstance(source, Manifest):
        specs = _specs_from_manifest(source, chunk_rows, columns)
        src_info = {"kind": "manifest", "path": str(source.path), "sha256": source.sha256,
                    "metadata": source.metadata}
    elif _is_session(source):
        specs = _specs_from_session(source, chunk_rows)
        src_info = {"kind": "simulation", "scenario": getattr(source, "scenario", None),
                    "seed": getattr(source, "seed", None)}
    else:
        raise InvalidInputError("calibrate() needs a manifest path, a gyrocal.files.Manifest or "
                                f"a gyrocal.sim.SimSession, got {type(source).__name__}")

    solver = Solver()
    measured = []
    for spec in specs:
        if progress is not None:
            progress(spec.name)
        kw = dict(method=method, channels=3, settle_s=spec.settle_s,
                  disturbance_hz=spec.disturbance_hz, dither_start_s=spec.dither_start_s)
        kw.update(options)
        where = f"{spec.file}: experiment {spec.name!r}" if spec.file else f"experiment {spec.name!r}"
        try:
            est = DitherEstimator(spec.sample_rate_hz, spec.period_s, spec.amplitude_rad, **kw)
        except InvalidInputError as err:
            raise InvalidInputError(f"{where}: {err}") from err
        spec.feed(est)
        try:
            res = est.result()
        except InsufficientDataError as err:  # NoDitherError included
            raise type(err)(f"{where}: {err}", getattr(err, "result", None)) from err
        std = np.asarray(res.coupling_std, dtype=float)
        if not np.any(np.isfinite(std) & (std > 0)):
            raise InsufficientDataError(
                f"{where}: no usable coupling (flags {', '.join(res.flag_names) or 'none'}); "
                f"with method 'paper' the record must outlast the filter settling "
                f"(lpf_settle_s) by whole dither periods", res)
        solver.add(np.asarray(spec.axis_vector), math.radians(spec.psi_used_deg),
                   res.coupling, res.coupling_std)
        measured.append((spec, res, est.samples))

    sol = solver.solve()
    if require_all and sol.unobservable:
        names = [PARAMETER_NAMES[k] for k in sol.unobservable]
        raise UnobservableError(f"the plan of {len(specs)} experiment(s) "
                                f"({', '.join(s.name for s in specs)}) cannot observe: "
                                f"{', '.join(names)}")

    exps = []
    for i, (spec, res, samples) in enumerate(measured):
        exps.append(ExperimentResult(
            name=spec.name, dither_axis=spec.dither_axis, psi_deg=spec.psi_deg,
            psi_used_deg=spec.psi_used_deg, method=method,
            coupling=np.array(res.coupling, float), quadrature=np.array(res.quadrature, float),
            coupling_std=np.array(res.coupling_std, float),
            quadrature_std=np.array(res.quadrature_std, float),
            noise_rad_s=np.array(res.noise_rad_s, float), bias_rad_s=np.array(res.bias_rad_s, float),
            residual=np.array(sol.residuals[i], float), periods=int(res.periods),
            samples_used=int(res.samples_used), samples=int(samples),
            dither_amplitude_rad=float(res.dither_amplitude_rad),
            dither_frequency_hz=float(res.dither_frequency_hz),
            dither_phase_rad=float(res.dither_phase_rad),
            nominal_amplitude_rad=float(spec.amplitude_rad), nominal_period_s=float(spec.period_s),
            settle_s=float(spec.settle_s), sample_rate_hz=float(spec.sample_rate_hz),
            flags=int(res.flags), flag_names=list(res.flag_names),
            n_nonfinite=int(res.n_nonfinite), n_saturated=int(res.n_saturated),
            disturbance_hz=list(spec.disturbance_hz), file=spec.file,
            sha256=spec.sha256() if spec.sha256 else None))

    return Calibration.from_solution(
        sol, method=method, experiments=exps,
        provenance={
            "source": src_info,
            "inputs": [{"experiment": e.name, "file": e.file, "sha256": e.sha256} for e in exps],
            "estimator_options": {k: _cf.to_json_value(v) for k, v in options.items()},
        })
