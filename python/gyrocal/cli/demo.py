"""``gyrocal demo``: the paper's whole procedure on the ``paper2003`` scenario.

Simulates the quasi-dynamic ship of the paper (heading 15 deg + 5.73 deg at 7 s, pitch and
roll 15 deg at 8 s, 62" installation error), runs the three experiments of the paper's plan
(east gyro at psi = 90 deg, north gyro at psi = 0 with pitch dither, azimuth dither), and
calibrates with the paper's lock-in and with least squares.  Prints true vs paper method vs
ls (with its 1-sigma) per angle, and the paper's published result for the headline angle
m_xy (true 62", measured 63").  ``--plot`` draws the demodulated lock-in signal converging and
the ls estimate against record length.
"""
from __future__ import annotations

import math
import sys

import numpy as np

from .._names import ANGLE_NAMES, ARCSEC_PER_RAD

__all__ = ["run", "PAPER_TRUE_ARCSEC", "PAPER_MEASURED_ARCSEC"]

PAPER_TRUE_ARCSEC = 62.0
PAPER_MEASURED_ARCSEC = 63.0
ANGLES = ANGLE_NAMES


def _calibrate(session, method):
    from .._errors import GyrocalError
    from ..calibration import calibrate

    try:
        return calibrate(session, method=method), None
    except GyrocalError as err:
        return None, str(err)


def table(session, cal_paper, cal_ls) -> str:
    truth = session.truth.misalignment_arcsec
    q = '"'
    out = [f"{'angle':<6} {'true[' + q + ']':>9} {'paper[' + q + ']':>10} {'ls[' + q + ']':>10} "
           f"{'ls 1-sigma[' + q + ']':>14} {'paper err':>10} {'ls err':>8}"]
    out.append("-" * len(out[0]))
    for k in ANGLES:
        t = truth[k]
        p = cal_paper.misalignment_arcsec[k] if cal_paper else math.nan
        ps = cal_paper.misalignment_sigma_arcsec[k] if cal_paper else math.nan
        p = p if math.isfinite(ps) else math.nan
        ls = cal_ls.misalignment_arcsec[k] if cal_ls else math.nan
        s = cal_ls.misalignment_sigma_arcsec[k] if cal_ls else math.nan
        out.append(f"m_{k:<4} {t:9.3f} {_num(p, 10)} {_num(ls, 10)} {_num(s, 14)} "
                   f"{_num(p - t, 10, '+')} {_num(ls - t, 8, '+')}")
    out.append(f"paper (Yang et al. 2003), m_xy: true {PAPER_TRUE_ARCSEC:.0f}{q}, measured "
               f"{PAPER_MEASURED_ARCSEC:.0f}{q} (error {PAPER_MEASURED_ARCSEC - PAPER_TRUE_ARCSEC:+.0f}{q})")
    return "\n".join(out)


def _num(x, width, sign=""):
    return f"{'n/a':>{width}}" if not math.isfinite(x) else f"{x:{sign}{width}.3f}"


def _lockin_curve(e, fs):
    """The paper's demodulated, low-passed signal of the east gyro, as an m_xy estimate."""
    from scipy.signal import sosfilt

    from .. import butter_sos

    theta0 = math.radians(e.dither_amplitude_deg)
    w0 = 2.0 * math.pi / e.dither_period_s
    n_s = math.ceil(e.settle_s * fs - 1e-9)
    t = e.t[n_s:]
    mix = e.gyro[n_s:, 0] * np.cos(w0 * (t - t[0]))
    y = sosfilt(butter_sos(3, 1.0 / e.dither_period_s / 10.0, fs), mix)
    # east experiment: the x gyro reads c_x = -(1 + k_x) m_xy
    return t - t[0], -2.0 * y / (theta0 * w0) * ARCSEC_PER_RAD


def _ls_curve(e, fs):
    """The ls estimate of m_xy (east experiment alone) after each whole dither period."""
    from .. import DitherEstimator, InsufficientDataError

    est = DitherEstimator(fs, e.dither_period_s, math.radians(e.dither_amplitude_deg),
                          settle_s=e.settle_s, disturbance_hz=e.disturbance_hz,
                          gyro_aperture_s=e.gyro_aperture_s, gyro_aperture_end_s=e.gyro_aperture_end_s)
    n_s = math.ceil(e.settle_s * fs - 1e-9)
    n0 = fs * e.dither_period_s
    est.push(e.t[:n_s], e.dither[:n_s], e.gyro[:n_s])
    lengths, values, sigmas = [], [], []
    k = 1
    pushed = n_s
    while n_s + round(k * n0) <= len(e.t):
        end = n_s + int(round(k * n0))
        est.push(e.t[pushed:end], e.dither[pushed:end], e.gyro[pushed:end])
        pushed = end
        k += 1
        try:
            r = est.result()
        except InsufficientDataError:
            continue
        lengths.append((end - n_s) / fs)
        values.append(-r.coupling[0] * ARCSEC_PER_RAD)
        sigmas.append(r.coupling_std[0] * ARCSEC_PER_RAD)
    return np.array(lengths), np.array(values), np.array(sigmas)


def plot(path, session, cal_paper, cal_ls, force: bool) -> None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise ImportError("--plot needs matplotlib: pip install 'gyrocal[plot]'") from None
    from ..files import AtomicFile

    e = session.experiments[0]
    fs = session.sample_rate_hz
    truth = session.truth.misalignment_arcsec["xy"]
    tl, ml = _lockin_curve(e, fs)
    L, v, s = _ls_curve(e, fs)

    fig, (a1, a2) = plt.subplots(2, 1, figsize=(8, 7), constrained_layout=True)
    a1.plot(tl, ml, lw=0.8, color="C0", label="paper: 2 w1(t) / (theta0 w0), 3rd-order Butterworth")
    a1.axhline(truth, color="k", lw=1, label=f"true {truth:g}\"")
    a1.axhline(PAPER_MEASURED_ARCSEC, color="C3", ls=":", lw=1, label="paper's result 63\"")
    if cal_paper is not None and math.isfinite(cal_paper.misalignment_sigma_arcsec["xy"]):
        a1.axhline(cal_paper.misalignment_arcsec["xy"], color="C0", ls="--", lw=1,
                   label=f"paper method, window mean {cal_paper.misalignment_arcsec['xy']:.2f}\"")
    # the paper's read-out: the mean of the filter output after it has settled
    settle = 5.0 / (2.0 * math.pi * (0.1 / e.dither_period_s) * math.sin(math.pi / 6.0))
    k = np.searchsorted(tl, settle)
    if k < tl.size:
        run_mean = np.cumsum(ml[k:]) / np.arange(1, tl.size - k + 1)
        a1.plot(tl[k:], run_mean, color="C2", lw=1.5,
                label=f"running mean after the filter settles ({settle:.0f} s)")
    a1.set_ylim(truth - 120, truth + 120)
    a1.set_xlabel("time since dither start (s)")
    a1.set_ylabel("m_xy (arcsec)")
    a1.set_title(f"east gyro, psi = 90 deg, pitch dither ({session.scenario}, seed {session.seed})")
    a1.legend(loc="lower right", fontsize=8)

    if L.size:
        a2.fill_between(L, v - s, v + s, color="C1", alpha=0.3, label="ls 1-sigma")
        a2.plot(L, v, "o-", color="C1", ms=3, label="ls estimate (east experiment)")
    a2.axhline(truth, color="k", lw=1, label=f"true {truth:g}\"")
    a2.set_ylim(truth - 10, truth + 10)
    a2.set_xlabel("record length after settling (s)")
    a2.set_ylabel("m_xy (arcsec)")
    a2.legend(loc="upper right", fontsize=8)
    a2.set_title("least squares against the measured dither vs record length")

    with AtomicFile(path, force, mode=None) as f:
        fig.savefig(f.tmp_path, format="png", dpi=110)
    plt.close(fig)


def run(args) -> int:
    from ..files import check_writable
    from ..sim import simulate

    if args.plot:
        check_writable(args.plot, args.force)
    # The paper's scenario as a crew would log it: nothing about the ship's motion declared
    # (the ls method finds its lines itself, docs/estimators.md).
    session = simulate("paper2003", seed=args.seed, duration_s=args.duration)
    cal_paper, err_paper = _calibrate(session, "paper")
    cal_ls, err_ls = _calibrate(session, "ls")
    dur = args.duration if args.duration is not None else session.params.get("dither_s")
    plan = ", ".join(f"{e.name} (psi {e.psi_deg:g} deg, {e.dither_axis}-dither)"
                     for e in session.experiments)
    print(f"gyrocal demo: scenario paper2003, seed {args.seed}, {dur:g} s of dither per "
          f"experiment after {session.experiments[0].settle_s:g} s coarse alignment")
    print(f"plan: {plan}")
    print(table(session, cal_paper, cal_ls))
    for name, err in (("paper", err_paper), ("ls", err_ls)):
        if err:
            print(f"{name} method failed: {err}", file=sys.stderr)
    if args.plot:
        plot(args.plot, session, cal_paper, cal_ls, args.force)
        print(f"wrote {args.plot}")
    return 0 if cal_ls is not None else 3
