"""ls error versus record length against the Cramer-Rao bound, Monte Carlo on a scenario.

    python bench/accuracy_vs_length.py --scenario paper2003 --runs 30 --plot docs/img/accuracy_vs_length.png

For each dither duration per experiment, simulates `runs` seeded sessions, calibrates them
with the ls method and prints, per angle, the RMS error and the white-noise CRB (the bound the
`gyrocal montecarlo` table uses), then plots both against the record length.
"""
from __future__ import annotations

import argparse
import math

import numpy as np

import gyrocal
from gyrocal import sim
from gyrocal.cli.montecarlo import ANGLES, angle_crb

ARCSEC = math.pi / 180 / 3600


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="paper2003")
    ap.add_argument("--runs", type=int, default=30)
    ap.add_argument("--durations", default="160,240,360,480,600")
    ap.add_argument("--plot", default=None)
    args = ap.parse_args()
    durations = [float(x) for x in args.durations.split(",")]
    rms = np.zeros((len(durations), len(ANGLES)))
    crb = np.zeros_like(rms)
    print(f"scenario {args.scenario}, {args.runs} runs per duration; RMS and CRB in arcsec")
    print("duration_s " + " ".join(f"{'m_' + a:>8} {'crb':>6}" for a in ANGLES))
    for i, d in enumerate(durations):
        err = []
        bound = []
        for seed in range(args.runs):
            s = sim.simulate(args.scenario, seed=seed, duration_s=d)
            # every run counts: a short record at sea leaves the vertical gyro's angles far
            # off (with the sigma to say so), which the plausibility check would refuse
            cal = gyrocal.calibrate(s, method="ls", allow_implausible=True)
            err.append([cal.misalignment_arcsec[a] - s.truth.misalignment_arcsec[a] for a in ANGLES])
            b = angle_crb(s)
            bound.append([b[a] for a in ANGLES])
        rms[i] = np.sqrt(np.mean(np.square(err), axis=0))
        crb[i] = np.mean(bound, axis=0)
        print(f"{d:10.0f} " + " ".join(f"{r:8.4f} {c:6.4f}" for r, c in zip(rms[i], crb[i])))
    print("RMS/CRB per duration:", [f"{x:.2f}" for x in np.max(rms / crb, axis=1)], "(worst angle)")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for j, a in enumerate(ANGLES):
            ax.loglog(durations, rms[:, j], "o-", ms=4, label=f"ls RMS m_{a}")
        ax.loglog(durations, crb[:, 0], "k--", lw=2, label="CRB (white noise)")
        ax.loglog(durations, 1.5 * crb[:, 0], "k:", label="1.5 x CRB")
        ax.set_xlabel("dither time per experiment (s)")
        ax.set_ylabel("error (arcsec)")
        ax.set_title(f"{args.scenario}: ls error vs record length, {args.runs} runs each")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8, ncol=2)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print("wrote", args.plot)


if __name__ == "__main__":
    main()
