"""``gyrocal montecarlo``: repeat simulate + calibrate over seeds; per angle and method the
bias, RMS error, the largest error of any run, Cramer-Rao bound, RMS/CRB and the coverage of
the 95 % intervals.

The CRB is the white-noise least-squares bound of the coupling: with per-sample noise
``sigma = arw sqrt(fs)`` (the simulator's angle random walk), ``N`` samples in whole dither
periods after the settle time and dither amplitude ``theta0`` at ``w0``,
``var(c) = 2 sigma^2 / (N (theta0 w0)^2)`` -- the variance of the in-phase amplitude of a
sinusoid of amplitude ``theta0 w0`` in white noise.  It is propagated to the angles through
the same :class:`gyrocal.Solver` (couplings predicted from the true M, std = the CRB).  It
ignores the other noise sources of the simulator (bias drift, lock error, quantisation), so
it is a lower bound.
"""
from __future__ import annotations

import json
import math
import sys

import numpy as np

from .._names import ANGLE_NAMES
from .progress import ProgressBar

__all__ = ["run", "coupling_crb", "angle_crb", "summarise", "format_table", "ANGLES"]

ANGLES = ANGLE_NAMES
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
    fs = float(session.sample_rate_hz)
    sigma = float(session.truth.arw_rad_rts) * math.sqrt(fs)
    out = []
    for e in session.experiments:
        n = _used_samples(e, fs)
        a = math.radians(e.dither_amplitude_deg) * 2.0 * math.pi / e.dither_period_s
        out.append(math.sqrt(2.0 * sigma * sigma / (n * a * a)) if n > 0 else math.inf)
    return out


def _direction(axis, psi_rad: float) -> np.ndarray:
    a = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}[axis] \
        if isinstance(axis, str) else tuple(axis)
    c, s = math.cos(psi_rad), math.sin(psi_rad)
    return np.array([c * a[0] + s * a[1], -s * a[0] + c * a[1], a[2]])   # Rz(psi)^T a


def angle_crb(session) -> dict:
    """CRB (arcsec) of each misalignment angle for this session's plan; NaN if unobservable
    or without white noise."""
    from .. import Solver
    from ..calibration import ARCSEC_PER_RAD

    crb = coupling_crb(session)
    if not all(np.isfinite(crb)) or not all(c > 0 for c in crb):
        return {k: math.nan for k in ANGLES}
    s = Solver()
    M = np.asarray(session.truth.M, float)
    for e, sd in zip(session.experiments, crb):
        psi = math.radians(e.psi_deg)
        s.add(e.dither_axis, psi, M @ _direction(e.dither_axis, psi), np.full(3, sd))
    sol = s.solve()
    return {k: sol.misalignment_std_rad[k] * ARCSEC_PER_RAD for k in ANGLES}


def summarise(errors: dict, sigmas: dict, crb: dict, truth: dict, failed: dict) -> list:
    """Table rows from per-method lists of per-run error and sigma dicts (arcsec)."""
    rows = []
    for method in errors:
        for k in ANGLES:
            err = np.array([e[k] for e in errors[method]], float)
            sig = np.array([s[k] for s in sigmas[method]], float)
            n = int(err.size)
            rms = float(np.sqrt(np.mean(err ** 2))) if n else math.nan
            c = crb.get(k, math.nan)
            ok = np.isfinite(sig)
            rows.append({
                "method": method, "angle": f"m_{k}", "true_arcsec": float(truth[k]), "runs": n,
                "failed": int(failed.get(method, 0)),
                "bias_arcsec": float(np.mean(err)) if n else math.nan,
                "rms_arcsec": rms,
                # the worst run: RMS hides a single bad one, and targets say "every run within"
                "max_abs_arcsec": float(np.max(np.abs(err))) if n else math.nan,
                "mean_sigma_arcsec": float(np.mean(sig[ok])) if ok.any() else math.nan,
                "crb_arcsec": float(c),
                "rms_over_crb": rms / c if (c > 0 and math.isfinite(c)) else math.nan,
                "coverage95": float(np.mean(np.abs(err[ok]) <= Z95 * sig[ok])) if ok.any() else math.nan,
            })
    return rows


def format_table(rows: list) -> str:
    q = '"'
    head = (f"{'method':<6} {'angle':<5} {'true[' + q + ']':>8} {'bias[' + q + ']':>9} "
            f"{'RMS[' + q + ']':>8} {'max|e|' + q:>8} {'CRB[' + q + ']':>8} {'RMS/CRB':>8} {'cover95':>8} "
            f"{'runs':>5}")
    out = [head, "-" * len(head)]
    for r in rows:
        cover = r["coverage95"]
        cover = f"{100 * cover:7.1f}%" if math.isfinite(cover) else f"{'n/a':>8}"
        out.append(f"{r['method']:<6} {r['angle']:<5} {r['true_arcsec']:8.2f} "
                   f"{_num(r['bias_arcsec'], 9, 4, '+')} {_num(r['rms_arcsec'], 8, 4)} "
                   f"{_num(r['max_abs_arcsec'], 8, 4)} {_num(r['crb_arcsec'], 8, 4)} {_num(r['rms_over_crb'], 8, 2)} {cover} "
                   f"{r['runs']:5d}" + (f"  ({r['failed']} failed)" if r["failed"] else ""))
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
    failed = {m: 0 for m in methods}
    first_failure = {}
    crb = None
    truth = None
    bar = ProgressBar(args.runs, label="montecarlo", enabled=not args.no_progress)
    with bar:
        for i in range(args.runs):
            session = simulate_session(args.scenario, args.seed + i, args.duration, args.overrides)
            if crb is None:
                crb = angle_crb(session)
                truth = dict(session.truth.misalignment_arcsec)
            for m in methods:
                try:
                    cal = calibrate(session, method=m, **priors)
                except GyrocalError as err:
                    failed[m] += 1
                    first_failure.setdefault(m, f"seed {args.seed + i}: {err}")
                    continue
                errors[m].append({k: cal.misalignment_arcsec[k] - truth[k] for k in ANGLES})
                sigmas[m].append(dict(cal.misalignment_sigma_arcsec))
            bar.update(i + 1)
    rows = summarise(errors, sigmas, crb, truth, failed)
    dur = f"{args.duration:g} s" if args.duration is not None else "the scenario's dither time"
    print(f"montecarlo: scenario {args.scenario}, {args.runs} runs (seeds {args.seed}.."
          f"{args.seed + args.runs - 1}), {dur} per experiment")
    print(format_table(rows))
    for m, msg in first_failure.items():
        print(f"{m}: {failed[m]} run(s) failed, first: {msg}", file=sys.stderr)
    if args.output:
        doc = {"schema": "gyrocal.montecarlo/1", "scenario": args.scenario, "runs": args.runs,
               "seed": args.seed, "duration_s": args.duration,
               "overrides": overrides_from_args(args.overrides), "methods": methods,
               "prior_misalignment_arcsec": args.prior_misalignment_arcsec,
               "prior_scale_factor_ppm": args.prior_scale_factor_ppm,
               "crb_arcsec": crb, "rows": rows}
        _write(args.output, doc, rows, args.force)
        print(f"wrote {args.output}")
    if all(failed[m] == args.runs for m in methods):
        return 3    # no method produced a single calibration: the data cannot support it
    return 0
