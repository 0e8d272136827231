"""``gyrocal montecarlo``: repeat simulate + calibrate over seeds; per angle, scale factor and
method the bias, RMS error, the largest error of any run, Cramer-Rao bound, RMS/CRB and the
coverage of the 95 % intervals, and why the runs that gave no calibration failed.

The CRB is the white-noise least-squares bound of the coupling: with per-sample noise
``sigma = arw sqrt(fs)`` (the simulator's angle random walk), ``N`` samples in whole dither
periods after the settle time and dither amplitude ``theta0`` at ``w0``,
``var(c) = 2 sigma^2 / (N (theta0 w0)^2)`` -- the variance of the in-phase amplitude of a
sinusoid of amplitude ``theta0 w0`` in white noise.  It is propagated to the angles through
the same :class:`gyrocal.Solver` (couplings predicted from the true M, std = the CRB), and
so are the scale factors' (the solver's ``scale_factor_std``: ``k_i = |M_i| - 1``).  It
ignores the other noise sources of the simulator (bias drift, lock error, quantisation), so
it is a lower bound.

Where the sea has a continuous spectrum (``swell``), a gyro also senses at the dither frequency
rates no other gyro measures (the platform's residual tilt, the heading): noise to every
estimator.  The table then adds ``CRBsea``, the same bound with that density added
(:func:`sea_coupling_crb`), and ``RMS/CRBsea``; for every other scenario the two bounds are equal and
the columns are left out.
"""
from __future__ import annotations

import json
import math
import sys
from typing import TYPE_CHECKING

import numpy as np

from .._names import ANGLE_NAMES, AXES
from .progress import ProgressBar

if TYPE_CHECKING:
    from ..solver import Solution

__all__ = ["run", "coupling_crb", "sea_coupling_crb", "angle_crb", "scale_factor_crb",
           "summarise", "summarise_scale_factors", "format_table", "format_footer", "ANGLES",
           "SCALES"]

ANGLES = ANGLE_NAMES
SCALES = AXES
Z95 = 1.959963984540054


def _used_samples(e, fs: float) -> int:
    """Samples in the whole dither periods after the settle time (as the estimators use)."""
    n = len(e.t)
    n_s = math.ceil(e.settle_s * fs - 1e-9)
    n0 = fs * e.dither_period_s
    k = 0
    while _round((k + 1) * n0) <= n - n_s:
        k += 1
    return _round(k * n0)


def _round(x: float) -> int:
    return int(math.floor(abs(x) + 0.5)) * (1 if x >= 0 else -1)


def coupling_crb(session) -> list:
    """1-sigma CRB of every experiment's couplings (the same for the three channels)."""
    return [float(sd[0]) for sd in _coupling_bounds(session, sea=False)]


def sea_coupling_crb(session) -> list:
    """Per experiment, the ``(3,)`` 1-sigma coupling bounds with the sea no other gyro measures.

    At sea a gyro also senses, at the dither frequency, rates no other gyro measures (the
    platform's residual tilt in a horizontal gyro, the heading in the vertical one), of
    one-sided density ``S(f0)`` (:func:`gyrocal.sim.sea_floor.unmeasured_rate_psd`).  The
    asymptotic Cramer-Rao bound of the in-phase amplitude in stationary noise gives, per
    channel, ``var(c) = (2 N^2 + S(f0)) / (T (theta0 w0)^2)`` (``N`` the ARW in rad/sqrt(s),
    ``T`` the time in whole periods); with ``S = 0`` (every sea of lines, a still ship) it is
    :func:`coupling_crb` exactly."""
    return _coupling_bounds(session, sea=True)


def _coupling_bounds(session, sea: bool) -> list:
    """Per experiment the ``(3,)`` bounds: white noise, plus the unmeasured sea if ``sea``."""
    fs = float(session.sample_rate_hz)
    sigma = float(session.truth.arw_rad_rts) * math.sqrt(fs)
    out = []
    for e in session.experiments:
        n = _used_samples(e, fs)
        if n <= 0:
            out.append(np.full(3, math.inf))
            continue
        a = math.radians(e.dither_amplitude_deg) * 2.0 * math.pi / e.dither_period_s
        density = np.zeros(3)   # S(f0) in rad^2/s^2/Hz; fs S / n = S / T
        if sea:
            from ..sim.sea_floor import unmeasured_rate_psd
            density = unmeasured_rate_psd(session.params, e.psi_deg, 1.0 / e.dither_period_s)
        out.append(np.sqrt((2.0 * sigma * sigma + fs * density) / (n * a * a)))
    return out


def _crb_solution(session, coupling_std=None) -> "Solution | None":
    """The solver's solution for couplings predicted from the true M with std = their CRB
    (``coupling_std``: per experiment a scalar or a ``(3,)`` per channel; default the white-noise
    :func:`coupling_crb`); None without a finite positive CRB (no white noise)."""
    from .. import Solver

    crb = coupling_crb(session) if coupling_std is None else coupling_std
    crb = [np.broadcast_to(np.asarray(sd, float), (3,)) for sd in crb]
    if not all(np.all(np.isfinite(sd)) and np.all(sd > 0) for sd in crb):
        return None
    s = Solver()
    for e, sd in zip(session.experiments, crb):
        s.add(e.dither_axis, math.radians(e.psi_deg), session.true_coupling(e), np.array(sd))
    return s.solve()


def angle_crb(session, coupling_std=None) -> dict:
    """CRB (arcsec) of each misalignment angle for this session's plan; NaN if unobservable
    or without white noise.  ``coupling_std`` as in :func:`_crb_solution`."""
    from ..calibration import ARCSEC_PER_RAD

    sol = _crb_solution(session, coupling_std)
    if sol is None:
        return {k: math.nan for k in ANGLES}
    return {k: sol.misalignment_std_rad[k] * ARCSEC_PER_RAD for k in ANGLES}


def scale_factor_crb(session, coupling_std=None) -> dict:
    """CRB (ppm) of each scale-factor error ``k_x, k_y, k_z`` for this session's plan, by the
    same propagation as :func:`angle_crb`; NaN if unobservable or without white noise."""
    sol = _crb_solution(session, coupling_std)
    if sol is None:
        return {a: math.nan for a in SCALES}
    return {a: sol.scale_factor_std[a] * 1e6 if sol.observable[f"scale_{a}"] else math.nan
            for a in SCALES}


def _stats(err: np.ndarray, sig: np.ndarray, c: float, c_sea: float = math.nan) -> dict:
    """Bias, RMS, max|e|, mean sigma, RMS/CRB, coverage over the runs with a finite error
    (an unobservable scale factor has none)."""
    have = np.isfinite(err)
    err, sig = err[have], sig[have]
    n = int(err.size)
    rms = float(np.sqrt(np.mean(err ** 2))) if n else math.nan
    ok = np.isfinite(sig)
    return {
        "runs": n,
        "bias": float(np.mean(err)) if n else math.nan,
        "rms": rms,
        # the worst run: RMS hides a single bad one, and targets say "every run within"
        "max_abs": float(np.max(np.abs(err))) if n else math.nan,
        "mean_sigma": float(np.mean(sig[ok])) if ok.any() else math.nan,
        "crb": float(c),
        "rms_over_crb": rms / c if (c > 0 and math.isfinite(c)) else math.nan,
        "crb_sea": float(c_sea),
        "rms_over_crb_sea": rms / c_sea if (c_sea > 0 and math.isfinite(c_sea)) else math.nan,
        "coverage95": float(np.mean(np.abs(err[ok]) <= Z95 * sig[ok])) if ok.any() else math.nan,
    }


def _rows(errors: dict, sigmas: dict, crb: dict, truth: dict, failed: dict, implausible: dict,
          names: tuple, label: str, prefix: str, unit: str, crb_sea: dict | None = None) -> list:
    """Rows of the named parameters (``label`` = ``prefix`` + name, values in ``unit``);
    ``crb_sea`` the bounds with the unmeasured sea (:func:`sea_coupling_crb`), default ``crb``."""
    crb_sea = crb if crb_sea is None else crb_sea
    rows = []
    for method in errors:
        for k in names:
            err = np.array([_value(e[k]) for e in errors[method]], float)
            sig = np.array([_value(s[k]) for s in sigmas[method]], float)
            st = _stats(err, sig, crb.get(k, math.nan), crb_sea.get(k, math.nan))
            # the key order is the CSV's column order: old columns first, new ones appended
            rows.append({
                "method": method, label: f"{prefix}{k}", f"true_{unit}": float(truth[k]),
                "runs": st["runs"], "failed": int(failed.get(method, 0)),
                f"bias_{unit}": st["bias"], f"rms_{unit}": st["rms"],
                f"max_abs_{unit}": st["max_abs"], f"mean_sigma_{unit}": st["mean_sigma"],
                f"crb_{unit}": st["crb"], "rms_over_crb": st["rms_over_crb"],
                "coverage95": st["coverage95"],
                "implausible": int(implausible.get(method, 0)),
                f"crb_sea_{unit}": st["crb_sea"], "rms_over_crb_sea": st["rms_over_crb_sea"],
            })
    return rows


def _value(v: float | None) -> float:
    return math.nan if v is None else float(v)


def summarise(errors: dict, sigmas: dict, crb: dict, truth: dict, failed: dict,
              implausible: dict | None = None, crb_sea: dict | None = None) -> list:
    """Table rows from per-method lists of per-run error and sigma dicts (arcsec).

    ``failed`` and ``implausible`` count per method the runs without a calibration: refused
    by the plausibility check (``implausible``) or failed for any other reason."""
    return _rows(errors, sigmas, crb, truth, failed, implausible or {}, ANGLES, "angle", "m_",
                 "arcsec", crb_sea)


def summarise_scale_factors(errors: dict, sigmas: dict, crb: dict, truth: dict, failed: dict,
                            implausible: dict | None = None, crb_sea: dict | None = None) -> list:
    """As :func:`summarise` for the scale-factor errors ``k_x, k_y, k_z`` (ppm; a None value,
    unobservable, is left out of the statistics and of ``runs``)."""
    return _rows(errors, sigmas, crb, truth, failed, implausible or {}, SCALES, "scale_factor",
                 "k_", "ppm", crb_sea)


def format_table(rows: list, scale_rows: list | None = None) -> str:
    """The angle table (arcsec) and, if given, the scale-factor table (ppm) below it, in the
    same columns."""
    q = '"'
    out = _block(rows, "angle", "arcsec", "angle", q)
    if scale_rows:
        out += ["", *_block(scale_rows, "scale_factor", "ppm", "scale", "ppm")]
    return "\n".join(out)


def _block(rows: list, label: str, unit: str, name: str, u: str) -> list:
    # widths as the angle table always had; the ppm headers drop the brackets to fit
    arcsec = u == '"'

    def h(word: str) -> str:
        return f"{word}[{u}]" if arcsec else f"{word}/{u}"
    # the sea bound only where some sea is noise to every estimator (swell), so the tables
    # of every other scenario read as they always did
    sea = any(_differs(r["crb_" + unit], r["crb_sea_" + unit]) for r in rows)
    head = (f"{'method':<6} {name:<5} {h('true'):>8} {h('bias'):>9} "
            f"{h('RMS'):>8} {'max|e|' + (u if arcsec else ''):>8} {h('CRB'):>8} "
            f"{'RMS/CRB':>8} {'cover95':>8} {'runs':>5} {'implausible':>11}")
    if sea:
        head += f" {h('CRBsea'):>10} {'RMS/CRBsea':>10}"
    out = [head, "-" * len(head)]
    for r in rows:
        cover = r["coverage95"]
        cover = f"{100 * cover:7.1f}%" if math.isfinite(cover) else f"{'n/a':>8}"
        out.append(f"{r['method']:<6} {r[label]:<5} {r['true_' + unit]:8.2f} "
                   f"{_num(r['bias_' + unit], 9, 4, '+')} {_num(r['rms_' + unit], 8, 4)} "
                   f"{_num(r['max_abs_' + unit], 8, 4)} {_num(r['crb_' + unit], 8, 4)} "
                   f"{_num(r['rms_over_crb'], 8, 2)} {cover} {r['runs']:5d} "
                   f"{r['implausible']:11d}"
                   + (f" {_num(r['crb_sea_' + unit], 10, 4)} {_num(r['rms_over_crb_sea'], 10, 2)}"
                      if sea else "")
                   + (f"  ({r['failed']} failed)" if r["failed"] else ""))
    return out


def _differs(a: float, b: float) -> bool:
    if not (math.isfinite(a) and math.isfinite(b)):
        return math.isfinite(a) != math.isfinite(b)
    return abs(a - b) > 1e-9 * max(abs(a), abs(b))


def format_footer(runs: int, calibrated: dict, implausible: dict, reasons: dict) -> str:
    """One line per method: how many of ``runs`` gave a calibration, and why the others did
    not (refused as implausible; failed, counted per error class)."""
    out = []
    for m, n in calibrated.items():
        line = f"{m}: {n} of {runs} runs calibrated"
        if implausible.get(m):
            line += (f"; {implausible[m]} implausible (refused by the plausibility check, "
                     f"as gyrocal calibrate without --allow-implausible)")
        why = reasons.get(m) or {}
        if why:
            line += (f"; {sum(why.values())} failed: "
                     + ", ".join(f"{c} {name}" for name, c in sorted(why.items())))
        out.append(line)
    return "\n".join(out)


def _num(x: float, width: int, digits: int, sign: str = "") -> str:
    return f"{x:{sign}{width}.{digits}f}" if math.isfinite(x) else f"{'n/a':>{width}}"


def _write(path, doc: dict, rows: list, force: bool) -> None:
    from ..files import atomic_write_text
    from ..files.calibration_file import to_json_value

    if str(path).lower().endswith(".csv"):
        keys = list(rows[0]) if rows else []
        lines = [",".join(keys)]
        for r in rows:
            lines.append(",".join(repr(v) if isinstance(v, float) else str(v) for v in r.values()))
        atomic_write_text(path, "\n".join(lines) + "\n", force=force)
    else:
        atomic_write_text(path, json.dumps(to_json_value(doc), indent=2, allow_nan=False) + "\n",
                          force=force)


def run(args) -> int:
    from .._errors import GyrocalError
    from ..calibration import calibrate
    from ..files import check_writable
    from ..plausibility import ImplausibleModelError
    from .simulate import overrides_from_args, simulate_session
    from ._priors import prior_arguments
    from ._usage import UsageError

    if args.output:
        if not str(args.output).lower().endswith((".json", ".csv")):
            raise UsageError("-o must name a .json or .csv file")
        check_writable(args.output, args.force)
    methods = ["ls", "paper"] if args.method == "both" else [args.method]
    priors = prior_arguments(args)
    errors = {m: [] for m in methods}
    sigmas = {m: [] for m in methods}
    k_errors = {m: [] for m in methods}
    k_sigmas = {m: [] for m in methods}
    failed = {m: 0 for m in methods}
    implausible = {m: 0 for m in methods}
    reasons = {m: {} for m in methods}      # error class name -> runs, of the failed ones
    first_failure = {}
    first_implausible = {}
    crb = k_crb = crb_sea = k_crb_sea = None
    truth = k_truth = None
    bar = ProgressBar(args.runs, label="montecarlo", enabled=not args.no_progress)
    with bar:
        for i in range(args.runs):
            session = simulate_session(args.scenario, args.seed + i, args.duration, args.overrides)
            if crb is None:
                crb = angle_crb(session)
                k_crb = scale_factor_crb(session)
                sea_std = sea_coupling_crb(session)
                crb_sea = angle_crb(session, sea_std)
                k_crb_sea = scale_factor_crb(session, sea_std)
                truth = dict(session.truth.misalignment_arcsec)
                k_truth = dict(session.truth.scale_factor_ppm)
            for m in methods:
                try:
                    cal = calibrate(session, method=m, **priors)
                except ImplausibleModelError as err:
                    # a model no INS could have (exit 3 in calibrate): not a failure of the
                    # estimator to produce a number, so counted apart
                    implausible[m] += 1
                    first_implausible.setdefault(m, f"seed {args.seed + i}: {err}")
                    continue
                except GyrocalError as err:
                    failed[m] += 1
                    name = type(err).__name__
                    reasons[m][name] = reasons[m].get(name, 0) + 1
                    first_failure.setdefault(m, f"seed {args.seed + i}: {err}")
                    continue
                errors[m].append({k: cal.misalignment_arcsec[k] - truth[k] for k in ANGLES})
                sigmas[m].append(dict(cal.misalignment_sigma_arcsec))
                k_errors[m].append({a: None if cal.scale_factor_ppm[a] is None
                                    else cal.scale_factor_ppm[a] - k_truth[a] for a in SCALES})
                k_sigmas[m].append(dict(cal.scale_factor_sigma_ppm))
            bar.update(i + 1)
    rows = summarise(errors, sigmas, crb, truth, failed, implausible, crb_sea)
    k_rows = summarise_scale_factors(k_errors, k_sigmas, k_crb, k_truth, failed, implausible,
                                     k_crb_sea)
    calibrated = {m: len(errors[m]) for m in methods}
    dur = f"{args.duration:g} s" if args.duration is not None else "the scenario's dither time"
    print(f"montecarlo: scenario {args.scenario}, {args.runs} runs (seeds {args.seed}.."
          f"{args.seed + args.runs - 1}), {dur} per experiment")
    print(format_table(rows, k_rows))
    if any(_differs(crb[k], crb_sea[k]) for k in ANGLES):
        print("CRBsea: the bound with the sea no other gyro measures at the dither frequency "
              "(residual tilt, heading), docs/accuracy.md")
    print(format_footer(args.runs, calibrated, implausible, reasons))
    for m, msg in first_failure.items():
        print(f"{m}: {failed[m]} run(s) failed, first: {msg}", file=sys.stderr)
    for m, msg in first_implausible.items():
        print(f"{m}: {implausible[m]} run(s) implausible, first: {msg}", file=sys.stderr)
    if args.output:
        doc = {"schema": "gyrocal.montecarlo/1", "scenario": args.scenario, "runs": args.runs,
               "seed": args.seed, "duration_s": args.duration,
               "overrides": overrides_from_args(args.overrides), "methods": methods,
               "prior_misalignment_arcsec": args.prior_misalignment_arcsec,
               "prior_scale_factor_ppm": args.prior_scale_factor_ppm,
               "crb_arcsec": crb, "rows": rows,
               # added after the first readers: "rows" stays the six angles per method
               "crb_ppm": k_crb, "scale_factor_rows": k_rows,
               "crb_sea_arcsec": crb_sea, "crb_sea_ppm": k_crb_sea,
               "outcomes": {m: {"calibrated": calibrated[m], "implausible": implausible[m],
                                "failed": failed[m], "failed_by_error": dict(reasons[m])}
                            for m in methods}}
        _write(args.output, doc, rows, args.force)
        print(f"wrote {args.output}")
    if all(calibrated[m] == 0 for m in methods):
        return 3    # no method produced a single calibration: the data cannot support it
    return 0
