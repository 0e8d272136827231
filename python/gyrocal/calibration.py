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
# The plan's 1-sigma bounds on misalignment (rad) and scale factor (-) that calibrate() turns
# into the ls estimator's coupling priors (defined with the other shared constants).
from ._names import PRIOR_MISALIGNMENT_RAD, PRIOR_SCALE_FACTOR
from ._prior_report import prior_text
from .files import calibration_file as _cf
from .files.errors import FileFormatError
from .files.logs import DEFAULT_CHUNK_ROWS, REQUIRED_COLUMNS, data_line, iter_log_chunks
from .files.manifest import Manifest, ManifestExperiment, load_manifest
from .plausibility import check_experiment, check_model

__all__ = ["Calibration", "ExperimentResult", "calibrate", "compensator", "ARCSEC_PER_RAD",
           "PARAMETER_NAMES", "METHODS", "PRIOR_MISALIGNMENT_RAD", "PRIOR_SCALE_FACTOR",
           "plan_coupling_prior"]

ANGLES = ANGLE_NAMES
#: Solver observability keys -> the parameter names used in messages and reports.
PARAMETER_NAMES = {**{k: f"m_{k}" for k in ANGLES}, **{f"scale_{a}": f"k_{a}" for a in AXES}}


# ------------------------------------------------------------------------------ priors

def _prior_bounds(misalignment_rad: Any, scale_factor: Any) -> tuple[float, float]:
    """The two prior bounds as floats; InvalidInputError unless finite and >= 0."""
    out = []
    for name, v in (("prior misalignment", misalignment_rad), ("prior scale factor", scale_factor)):
        try:
            f = float(v)
        except (TypeError, ValueError):
            f = math.nan
        if not (math.isfinite(f) and f >= 0):
            raise InvalidInputError(f"{name} 1-sigma must be a finite number >= 0, got {v!r}")
        out.append(f)
    return out[0], out[1]


def plan_coupling_prior(dither_axis: Any, psi_deg: float, misalignment_rad: float = PRIOR_MISALIGNMENT_RAD,
                        scale_factor: float = PRIOR_SCALE_FACTOR) -> tuple[np.ndarray, np.ndarray]:
    """What the plan says of an experiment's three couplings before the data.

    Parameters
    ----------
    dither_axis : {"x", "y", "z"} or array_like (3,)
        Dither axis ``a`` in the gimbal frame G (normalised, as :class:`gyrocal.Solver` does).
    psi_deg : float
        Azimuth lock angle (deg), the one given to the solver.
    misalignment_rad, scale_factor : float
        1-sigma of every misalignment angle (rad) and scale-factor error (-), finite, >= 0.

    Returns
    -------
    mu, std : ndarray, shape (3,)
        Nominal couplings ``mu_i = d_i`` with ``d = Rz(psi)^T a`` (the ideal gyros, M = I)
        and their 1-sigma ``sqrt(d_i^2 scale_factor^2 + (1 - d_i^2) misalignment_rad^2)``:
        ``c_i = M[i, :] . d`` moves with the scale factor along ``d_i`` and with the two
        misalignment angles of row ``i`` across it (SPEC section 2).

    Raises
    ------
    InvalidInputError
        A bad axis, or a negative or non-finite sigma.
    """
    from .plausibility import dither_direction
    from .solver import gimbal_axis

    misalignment_rad, scale_factor = _prior_bounds(misalignment_rad, scale_factor)
    a = gimbal_axis(dither_axis)
    norm = float(np.linalg.norm(a))
    if not (math.isfinite(norm) and norm > 0):
        raise InvalidInputError(f"dither axis {dither_axis!r} is not a direction")
    d = dither_direction(a / norm, psi_deg)
    d2 = d * d
    std = np.sqrt(d2 * scale_factor ** 2 + np.maximum(1.0 - d2, 0.0) * misalignment_rad ** 2)
    return d, std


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
    n_spikes: int = 0                # isolated spikes skipped (0 where the estimator has no detector)
    # the priors the estimator was given (nominal coupling, its 1-sigma; std 0 = none)
    coupling_prior: np.ndarray = field(default_factory=lambda: np.zeros(3))
    coupling_prior_std: np.ndarray = field(default_factory=lambda: np.zeros(3))
    file: str | None = None          # log file (absolute path) or None for in-memory data
    sha256: str | None = None        # of the log file
    # the gyro sampling aperture the estimator was told (s; 0, 0: instantaneous rates)
    gyro_aperture_s: float = 0.0
    gyro_aperture_end_s: float = 0.0

    _ARRAYS = ("coupling", "quadrature", "coupling_std", "quadrature_std", "noise_rad_s",
               "bias_rad_s", "residual", "coupling_prior", "coupling_prior_std")
    _FLOATS = ("psi_deg", "psi_used_deg", "dither_amplitude_rad", "dither_frequency_hz",
               "dither_phase_rad", "nominal_amplitude_rad", "nominal_period_s", "settle_s",
               "sample_rate_hz", "gyro_aperture_s", "gyro_aperture_end_s")
    _INTS = ("periods", "samples_used", "samples", "flags", "n_nonfinite", "n_saturated",
             "n_spikes")

    def to_dict(self) -> dict:
        d = {}
        for k in self.__dataclass_fields__:
            v = getattr(self, k)
            d[k] = list(v) if isinstance(v, tuple) else v
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "ExperimentResult":
        """Decode one ``experiments`` entry; ``_FieldError`` names the field at fault."""
        if not isinstance(d, dict):
            raise _FieldError((), "must be an object")
        kw = {}
        for k in cls.__dataclass_fields__:
            if k not in d:
                if k in ("disturbance_hz",):
                    kw[k] = []
                    continue
                if k == "n_spikes":      # files written before the spike detector
                    kw[k] = 0
                    continue
                if k in ("file", "sha256"):
                    kw[k] = None
                    continue
                if k in ("coupling_prior", "coupling_prior_std"):  # files before the priors
                    kw[k] = np.zeros(3)
                    continue
                if k in ("gyro_aperture_s", "gyro_aperture_end_s"):  # files before the aperture
                    kw[k] = 0.0
                    continue
                raise _FieldError((), f"missing key {k!r}")
            v = d[k]
            try:
                if k in cls._ARRAYS:
                    v = _cf.floats_from_json(v)
                    if v.shape != (3,):
                        raise ValueError("must be a list of 3 numbers")
                elif k in cls._FLOATS:
                    v = _cf.float_from_json(v)
                elif k in cls._INTS:
                    v = _whole_number(v)
                elif k == "disturbance_hz":
                    if not isinstance(v, list):
                        raise ValueError("must be a list of numbers")
                    v = [_cf.float_from_json(x) for x in v]
                elif k == "flag_names":
                    if not (isinstance(v, list) and all(isinstance(x, str) for x in v)):
                        raise ValueError("must be a list of strings")
                    v = list(v)
                elif k in ("name", "method") and not isinstance(v, str):
                    raise ValueError("must be a string")
            except (TypeError, ValueError) as err:
                raise _FieldError((k,), str(err)) from None
            kw[k] = v
        return cls(**kw)


class _FieldError(ValueError):
    """A bad field of a calibration document: its key path (relative) and the problem."""

    def __init__(self, keypath: tuple, problem: str) -> None:
        super().__init__(problem)
        self.keypath = tuple(keypath)
        self.problem = problem


def _whole_number(v) -> int:
    """A count from JSON: an integer, or a float with an integral value; never truncated."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"must be a whole number, got {_cf.to_json_value(v)!r:.40}")
    if isinstance(v, float) and not (math.isfinite(v) and v == int(v)):
        raise ValueError(f"must be a whole number, got {v!r}")
    return int(v)


def _field_name(keypath: tuple) -> str:
    out = ""
    for k in keypath:
        out += f"[{k}]" if isinstance(k, int) else (("." if out else "") + str(k))
    return out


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
                      bias_rad_s: Any = None, provenance: dict | None = None,
                      solver: dict | None = None) -> "Calibration":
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
        solver : dict, optional
            Merged over the solver diagnostics taken from ``solution`` (chi2, dof, residuals,
            ...), e.g. ``{"unmeasured": {name: reason}}`` as :func:`calibrate` records for
            parameters the plan observes but the data did not.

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
        diagnostics = {
            "chi2": float(solution.chi2), "dof": int(solution.dof),
            "residuals": np.array(solution.residuals, float),
            "row_covariance": np.array(solution.row_covariance, float),
            "misalignment_rad": {k: float(v) for k, v in solution.misalignment_rad.items()},
            "misalignment_std_rad": {k: float(v) for k, v in solution.misalignment_std_rad.items()},
            "scale_factor": {k: float(v) for k, v in solution.scale_factor.items()},
            "scale_factor_std": {k: float(v) for k, v in solution.scale_factor_std.items()},
        }
        diagnostics.update(solver or {})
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
            provenance=prov, solver=diagnostics)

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
    def from_dict(cls, doc: dict, path: str | os.PathLike = "<calibration>",
                  lines: dict | None = None) -> "Calibration":
        """Build from a decoded calibration document (as :func:`read_calibration_file` gives);
        ``FileFormatError`` naming ``path``, the line (when ``lines`` maps key paths to
        lines) and the field for anything malformed."""
        lines = lines or {}

        def fail(keypath, problem) -> FileFormatError:
            kp = tuple(keypath)
            while kp and kp not in lines:
                kp = kp[:-1]
            name = _field_name(keypath)
            return FileFormatError(path, lines.get(kp), f"{name!r}: {problem}" if name else problem)

        def number(v, keypath):
            try:
                return _cf.float_from_json(v)
            except TypeError:
                raise fail(keypath, "must be a number") from None

        def table(key, names, nullable=False):
            t = doc.get(key)
            if not isinstance(t, dict):
                raise fail((key,), "must be an object")
            out = {}
            for n in names:
                if n not in t:
                    raise fail((key,), f"missing key {n!r}")
                out[n] = None if (nullable and t[n] is None) else number(t[n], (key, n))
            return out

        if not isinstance(doc, dict):
            raise fail((), "a calibration file must hold a JSON object")
        for key in ("M", "C", "misalignment_arcsec", "misalignment_sigma_arcsec",
                    "scale_factor_ppm", "bias_rad_s"):
            if key not in doc:
                raise fail((), f"missing key {key!r}")
        solver = doc.get("solver", {})
        if not isinstance(solver, dict):
            raise fail(("solver",), "must be an object")
        solver = dict(solver)
        for k in ("residuals", "row_covariance"):
            if k in solver:
                try:
                    solver[k] = _cf.floats_from_json(solver[k])
                except (TypeError, ValueError):
                    raise fail(("solver", k), "must be nested lists of numbers") from None
        for k in ("misalignment_rad", "misalignment_std_rad", "scale_factor", "scale_factor_std"):
            if k in solver:
                if not isinstance(solver[k], dict):
                    raise fail(("solver", k), "must be an object")
                solver[k] = {n: number(v, ("solver", k, n)) for n, v in solver[k].items()}
        if "chi2" in solver:
            solver["chi2"] = number(solver["chi2"], ("solver", "chi2"))
        sf = table("scale_factor_ppm", AXES, nullable=True)
        sfs = (table("scale_factor_sigma_ppm", AXES, nullable=True)
               if "scale_factor_sigma_ppm" in doc else {a: None for a in AXES})
        sig = table("misalignment_sigma_arcsec", ANGLES, nullable=True)
        observable = doc.get("observable")
        if observable is None:  # derive from the sigmas (files written by other tools)
            observable = {k: sig[k] is not None for k in ANGLES}
            observable.update({f"scale_{a}": sf[a] is not None for a in AXES})
        if not isinstance(observable, dict):
            raise fail(("observable",), "must be an object")
        exps_doc = doc.get("experiments", [])
        if not isinstance(exps_doc, list):
            raise fail(("experiments",), "must be a list")
        exps = []
        for i, e in enumerate(exps_doc):
            try:
                exps.append(ExperimentResult.from_dict(e))
            except _FieldError as err:
                raise fail(("experiments", i) + err.keypath, err.problem) from None
        provenance = doc.get("provenance", {})
        if not isinstance(provenance, dict):
            raise fail(("provenance",), "must be an object")
        try:
            M, C = _cf.floats_from_json(doc["M"]), _cf.floats_from_json(doc["C"])
            bias = None if doc["bias_rad_s"] is None else _cf.floats_from_json(doc["bias_rad_s"])
        except (TypeError, ValueError):
            raise fail((), "'M', 'C' and 'bias_rad_s' must be numbers") from None
        if M.shape != (3, 3) or C.shape != (3, 3) or (bias is not None and bias.shape != (3,)):
            raise fail((), "'M' and 'C' must be 3x3, 'bias_rad_s' null or 3 numbers")
        return cls(
            M=M, C=C, misalignment_arcsec=table("misalignment_arcsec", ANGLES),
            misalignment_sigma_arcsec={k: math.nan if v is None else v for k, v in sig.items()},
            scale_factor_ppm=sf, scale_factor_sigma_ppm=sfs,
            observable={k: bool(v) for k, v in observable.items()},
            bias_rad_s=bias, method=str(doc.get("method", "")), experiments=exps,
            provenance=dict(provenance), solver=solver)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "Calibration":
        """Read a calibration file (``FileFormatError`` naming file and line on bad input,
        including an unknown ``schema`` and a model whose parts disagree, e.g. ``C M != I``)."""
        doc, lines = _cf.read_calibration_document(path)
        return cls.from_dict(doc, path, lines)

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
            # what the estimator was told before the data: a prior changes the couplings
            out.append(f"  {'':<10s} {prior_text(e.method, e.coupling_prior, e.coupling_prior_std)}")
        unmeasured = self.solver.get("unmeasured") or {}
        by_plan = [n for n in self.unobservable if n not in unmeasured]
        if by_plan:
            out.append("not observable with this plan: " + ", ".join(by_plan))
        for name, why in unmeasured.items():
            out.append(f"{name} {why}")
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
    saturation_rad_s: float | None = None
    decl: str | None = None          # where it is declared, "MANIFEST:LINE" (messages)
    psi_key: str = "psi_deg"         # the key psi_used_deg came from (messages)
    units_text: str | None = None    # declared log units (messages)
    gyro_aperture_s: float = 0.0     # the declared sampling aperture, s
    gyro_aperture_end_s: float = 0.0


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
    seen: dict = {}
    for e in man.experiments:
        # One record per experiment: two experiments reading one log both fit all of it, and
        # the solver then sees one dither under two declarations (singular or implausible).
        try:
            st = os.stat(e.file)
            ident = (st.st_dev, st.st_ino)
        except OSError:
            ident = str(e.file)
        if ident in seen:
            raise FileFormatError(man.path, e.line, f"experiments {seen[ident]!r} and {e.name!r} "
                                  f"read the same log {e.file_as_written!r}: each experiment "
                                  f"needs its own record")
        seen[ident] = e.name
        out.append(_Spec(
            name=e.name, dither_axis=e.dither_axis if isinstance(e.dither_axis, str) else list(e.dither_axis),
            axis_vector=tuple(e.dither_axis_vector), psi_deg=e.psi_deg, psi_used_deg=e.psi_used_deg,
            amplitude_rad=e.dither_amplitude_rad, period_s=e.dither_period_s, settle_s=e.settle_s,
            sample_rate_hz=e.sample_rate_hz, disturbance_hz=tuple(e.disturbance_hz),
            dither_start_s=e.dither_start_s, feed=_feed_file(e, chunk_rows, columns), file=str(e.file),
            sha256=(lambda p=e.file: _sha256_file(p)), saturation_rad_s=e.saturation_rad_s,
            decl=f"{man.path}:{e.line}" if e.line else str(man.path),
            psi_key="psi_measured_deg" if e.psi_measured_deg is not None else "psi_deg",
            units_text=f"angle {e.units.angle}, rate {e.units.rate}",
            gyro_aperture_s=e.gyro_aperture_s, gyro_aperture_end_s=e.gyro_aperture_end_s))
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
            dither_start_s=getattr(e, "dither_start_s", None), feed=feed,
            psi_key="psi_measured_deg" if psi_meas is not None else "psi_deg",
            # the simulator declares its own (interval means over each sample, centred)
            gyro_aperture_s=float(getattr(e, "gyro_aperture_s", 0.0)),
            gyro_aperture_end_s=float(getattr(e, "gyro_aperture_end_s", 0.0))))
    return out


def _utc_now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def calibrate(source, method: str = "ls", require_all: bool = False, *,
              chunk_rows: int = DEFAULT_CHUNK_ROWS, estimator_options: dict | None = None,
              progress: Callable[[str], None] | None = None,
              allow_implausible: bool = False, columns: dict | None = None,
              prior_misalignment_rad: float = PRIOR_MISALIGNMENT_RAD,
              prior_scale_factor: float = PRIOR_SCALE_FACTOR) -> Calibration:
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
        unless given here, and so are the plan's priors (below) unless ``coupling_prior`` or
        ``coupling_prior_std`` is given here (``{"coupling_prior_std": [0, 0, 0]}``: none).
    progress : callable, optional
        Called with each experiment's name before it is processed.
    allow_implausible : bool
        Return a model no INS could have (see :mod:`gyrocal.plausibility`) instead of raising
        :class:`gyrocal.plausibility.ImplausibleModelError`.
    columns : dict, optional
        The logs' column names (standard name -> name in the log, see
        :func:`gyrocal.files.iter_table`) for experiments whose manifest gives no ``columns``.
    prior_misalignment_rad, prior_scale_factor : float
        ``ls``: the plan's 1-sigma bound on every misalignment angle (rad, default
        :data:`PRIOR_MISALIGNMENT_RAD`) and scale-factor error (-, default
        :data:`PRIOR_SCALE_FACTOR`), from which each experiment's estimator gets its
        couplings' priors (:func:`plan_coupling_prior`: nominal ``d``, the dither direction in
        the platform frame). 0 for both: no prior. Recorded per experiment in
        ``ExperimentResult.coupling_prior`` / ``coupling_prior_std``.

    Raises
    ------
    InvalidInputError
        A bad option: ``method``, ``chunk_rows``, a prior sigma negative or not finite, or
        an ``estimator_options`` value the estimator rejects (the message names the
        experiment).
    FileFormatError
        Bad manifest or log (``FILE:LINE: problem``), timestamps off the sample grid included.
    InsufficientDataError, NoDitherError
        An experiment's record is too short, gave no usable coupling, or has no dither; the
        message names the experiment (and file).
    UnobservableError
        The plan observes none of the angles, or (``require_all``) not all parameters; a
        parameter the plan observes but the data did not (bad samples) is named as such.
    ImplausibleModelError
        An experiment's coupling or the solved model is far outside what an INS can have
        (a units or plan mistake; the message says which), unless ``allow_implausible``.
    """
    from . import DitherEstimator, Solver

    if method not in METHODS:
        raise InvalidInputError(f"method must be one of {', '.join(METHODS)}, got {method!r}")
    chunk_rows = int(chunk_rows)
    if chunk_rows < 1:
        raise InvalidInputError("chunk_rows must be >= 1")
    options = dict(estimator_options or {})
    prior_misalignment_rad, prior_scale_factor = _prior_bounds(prior_misalignment_rad,
                                                               prior_scale_factor)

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
    priors = []
    for spec in specs:
        if progress is not None:
            progress(spec.name)
        kw = dict(method=method, channels=3, settle_s=spec.settle_s,
                  disturbance_hz=spec.disturbance_hz, dither_start_s=spec.dither_start_s)
        if spec.saturation_rad_s is not None:
            kw["saturation_rad_s"] = spec.saturation_rad_s
        if spec.gyro_aperture_s or spec.gyro_aperture_end_s:
            kw["gyro_aperture_s"] = spec.gyro_aperture_s
            kw["gyro_aperture_end_s"] = spec.gyro_aperture_end_s
        if method == "ls":  # the paper's lock-in has no use for them
            # mu = d exactly as the solver forms it (psi used, axis normalised), so that the
            # prior and the solver agree on what an ideal gyro reads.
            mu, b = plan_coupling_prior(spec.axis_vector, spec.psi_used_deg,
                                        prior_misalignment_rad, prior_scale_factor)
            kw["coupling_prior"], kw["coupling_prior_std"] = mu, b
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
        if not allow_implausible:
            check_experiment(spec.decl or "session", spec.name, res.coupling, res.coupling_std,
                             spec.dither_axis if isinstance(spec.dither_axis, str)
                             else spec.axis_vector, spec.psi_used_deg, spec.psi_key,
                             spec.units_text)
        solver.add(np.asarray(spec.axis_vector), math.radians(spec.psi_used_deg),
                   res.coupling, res.coupling_std)
        measured.append((spec, res, est.samples))
        config = est.config
        priors.append((est.coupling_prior, est.coupling_prior_std,  # not est: it holds MBs
                       (config["gyro_aperture_s"], config["gyro_aperture_end_s"])))

    src_name = src_info.get("path") or "session"
    try:
        sol = solver.solve()
    except (InvalidInputError, InsufficientDataError, UnobservableError) as err:
        raise type(err)(f"{src_name}: solving experiments {', '.join(s.name for s in specs)}: "
                        f"{_strip_c_prefix(str(err))}{_same_log_hint(specs)}") from err
    unmeasured = _unmeasured(specs, measured, sol)
    if require_all and sol.unobservable:
        by_plan = [PARAMETER_NAMES[k] for k in sol.unobservable if k not in unmeasured]
        parts = []
        if by_plan:
            parts.append(f"the plan of {len(specs)} experiment(s) "
                         f"({', '.join(s.name for s in specs)}) cannot observe: "
                         f"{', '.join(by_plan)}")
        parts += [f"{PARAMETER_NAMES[k]}: {why}" for k, why in unmeasured.items()]
        raise UnobservableError(f"{src_name}: " + "; ".join(parts))

    exps = []
    for i, ((spec, res, samples), (prior, prior_std, aperture)) in enumerate(zip(measured, priors)):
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
            n_spikes=int(getattr(res, "n_spikes", 0) or 0), disturbance_hz=list(spec.disturbance_hz),
            coupling_prior=_recorded_prior(prior), coupling_prior_std=_recorded_prior(prior_std),
            gyro_aperture_s=float(aperture[0]), gyro_aperture_end_s=float(aperture[1]),
            file=spec.file,
            sha256=spec.sha256() if spec.sha256 else None))

    cal = Calibration.from_solution(
        sol, method=method, experiments=exps,
        provenance={
            "source": src_info,
            "inputs": [{"experiment": e.name, "file": e.file, "sha256": e.sha256} for e in exps],
            "estimator_options": {k: _cf.to_json_value(v) for k, v in options.items()},
        },
        solver={"unmeasured": {PARAMETER_NAMES[k]: why for k, why in unmeasured.items()}})
    if not allow_implausible:
        # only the observable parameters: the others carry no number worth judging
        check_model(src_name,
                    {k: v for k, v in cal.misalignment_arcsec.items() if cal.observable[k]},
                    {a: v for a, v in cal.scale_factor_ppm.items() if v is not None},
                    cal.misalignment_sigma_arcsec, cal.scale_factor_sigma_ppm)
    return cal


def _recorded_prior(values) -> np.ndarray:
    """An estimator's prior as recorded per experiment: 3 values, zeros for none."""
    return np.zeros(3) if values is None else np.array(values, dtype=float)


def _strip_c_prefix(msg: str) -> str:
    """``"gyrocal_solver_solve: M is singular"`` -> ``"M is singular"``: the C function's
    name tells a user of the command line nothing."""
    head, sep, rest = msg.partition(": ")
    return rest if sep and head.replace("_", "").isalnum() and "solve" in head else msg


def _same_log_hint(specs) -> str:
    seen: dict = {}
    for s in specs:
        if s.file:
            seen.setdefault(s.file, []).append(s.name)
    dups = [f"experiments {', '.join(repr(n) for n in names)} all read {f}"
            for f, names in seen.items() if len(names) > 1]
    return f" ({'; '.join(dups)}: one log per experiment?)" if dups else ""


#: A coupling 1-sigma above this (the coupling is ~1, the angles ~1e-4) measures nothing.
_USELESS_STD = 1e-2


def _bad_samples(res) -> int:
    return int(res.n_nonfinite) + int(res.n_saturated) + int(getattr(res, "n_spikes", 0) or 0)


def _unmeasured(specs, measured, sol) -> dict:
    """Parameters the plan observes but the data did not, with the reason.

    The same plan is solved again with the nominal couplings and unit uncertainty on every
    channel: whatever that observes and the real solve did not was lost to the data (bad
    samples, a channel without a finite uncertainty), not to the plan -- and must not be
    reported as "not observable with this plan" (issue 14)."""
    from . import Solver
    from .plausibility import dither_direction

    if not sol.unobservable:
        return {}
    plan = Solver()
    for spec in specs:
        d = dither_direction(spec.axis_vector, spec.psi_used_deg)
        plan.add(np.asarray(spec.axis_vector), math.radians(spec.psi_used_deg), d, np.ones(3))
    try:
        structural = plan.solve().observable
    except Exception:   # noqa: BLE001 - a plan the solver rejects explains itself
        return {}
    out = {}
    for key in sol.unobservable:
        if not structural.get(key, False):
            continue
        row = "xyz".index(key[0] if not key.startswith("scale_") else key[-1])
        why = []
        for spec, res, samples in measured:
            std = float(np.asarray(res.coupling_std, float)[row])
            bad = _bad_samples(res)
            useless = not (math.isfinite(std) and 0 < std <= _USELESS_STD)
            if not (bad or useless):
                continue
            parts = []
            if bad:
                parts.append(f"lost {bad} sample(s) to bad samples (non-finite "
                             f"{res.n_nonfinite}, saturated {res.n_saturated}"
                             + (f", spikes {res.n_spikes}" if getattr(res, "n_spikes", 0)
                                else "") + ")")
            if useless:
                parts.append(f"its g{'xyz'[row]} coupling has a 1-sigma of {std:.3g} (a coupling "
                             f"is about 1): a bad value or a broken channel in the log"
                             + ("" if bad else "; no sample was flagged (the manifest's "
                                               "'saturation' key skips values beyond it)"))
            what = f"experiment {spec.name!r}" + (f" ({spec.file})" if spec.file else "")
            why.append(f"{what} {' and '.join(parts)}")
        out[key] = ("observable with this plan but not measured: " + "; ".join(why)) if why else (
            "observable with this plan but not measured: the data do not determine it")
    return out
