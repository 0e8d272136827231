"""Per-coupling errors of the C estimator on simulated seas, against the simulator's truth.

    python bench/sea_couplings.py SCENARIO FIRST_SEED END_SEED [--no-priors] [--duration S]
                                  [--set KEY=VALUE ...] [-o OUT.jsonl]
    python bench/sea_couplings.py --compare BEFORE.jsonl AFTER.jsonl

The first form runs ``DitherEstimator`` (with the plan's coupling priors, as ``calibrate``
gives them, unless ``--no-priors``) on every experiment of seeds ``FIRST_SEED .. END_SEED - 1``,
optionally writes one JSON line per experiment (couplings, stds, truth), and prints, for the
horizontal and the vertical couplings apart (the dither-axis channel, whose coupling is a scale
factor, left out): their count, RMS error, largest error, the share within 2 sigma and the
median sigma, in arcsec; then, over both, the RMS of error/sigma, the share within 2 sigma and
the largest |error|/sigma (about 1, 95 % and 3 where sigma is honest). ``--duration`` and
``--set`` are the simulator's, as in ``gyrocal montecarlo``. The second compares two such files
of the same records: how many couplings are bitwise the same, and the largest moves in sigmas.

This is the per-coupling view of ``gyrocal montecarlo`` (which reports the solved angles).
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

ARCSEC = 648000.0 / math.pi


def run(scenario: str, first: int, end: int, priors: bool, duration_s: float | None = None,
        overrides: dict | None = None) -> list[dict]:
    import gyrocal
    from gyrocal import sim
    from gyrocal.calibration import plan_coupling_prior

    records = []
    for seed in range(first, end):
        session = sim.simulate(scenario, seed=seed, duration_s=duration_s, overrides=overrides)
        for index, exp in enumerate(session.experiments):
            options = dict(settle_s=exp.settle_s, gyro_aperture_s=exp.gyro_aperture_s,
                           gyro_aperture_end_s=exp.gyro_aperture_end_s)
            if priors:
                mu, std = plan_coupling_prior(exp.dither_axis, exp.psi_deg)
                options.update(coupling_prior=tuple(mu), coupling_prior_std=tuple(std))
            est = gyrocal.DitherEstimator(session.sample_rate_hz, exp.dither_period_s,
                                          math.radians(exp.dither_amplitude_deg), **options)
            est.push(exp.t, exp.dither, exp.gyro)
            r = est.result()
            records.append(dict(seed=seed, exp=index, c=[float(x) for x in r.coupling],
                                sd=[float(x) for x in r.coupling_std],
                                truth=[float(x) for x in session.true_coupling(exp)]))
    return records


def off_axis(records: list[dict]):
    """(channel, error, sigma) in rad of every coupling but the dither-axis channel's, whose
    coupling is 1 + a scale factor."""
    for rec in records:
        for k in range(3):
            if abs(rec["truth"][k]) <= 0.5:
                yield k, rec["c"][k] - rec["truth"][k], rec["sd"][k]


def summary(records: list[dict]) -> dict:
    """``{"horizontal": {...}, "vertical": {...}}`` statistics in arcsec."""
    groups: dict = {"horizontal": [], "vertical": []}
    for k, e, sd in off_axis(records):
        groups["vertical" if k == 2 else "horizontal"].append((e * ARCSEC, sd * ARCSEC))
    out = {}
    for name, pairs in groups.items():
        if not pairs:
            continue
        e = np.array([p[0] for p in pairs])
        sd = np.array([p[1] for p in pairs])
        out[name] = dict(n=int(e.size), rms=float(np.sqrt(np.mean(e ** 2))), max=float(np.max(np.abs(e))),
                         within_2_sigma=float(np.mean(np.abs(e) <= 2.0 * sd)), median_sigma=float(np.median(sd)))
    return out


def z_scores(records: list[dict]) -> np.ndarray:
    """error / sigma of every off-axis coupling (the dither-axis channel left out)."""
    return np.array([e / sd for _, e, sd in off_axis(records)])


def compare(before: list[dict], after: list[dict]) -> None:
    old = {(r["seed"], r["exp"]): r for r in before}
    same, moves = 0, []
    for r in after:
        o = old.get((r["seed"], r["exp"]))
        if o is None:
            continue
        for k in range(3):
            if o["c"][k] == r["c"][k] and o["sd"][k] == r["sd"][k]:
                same += 1
                continue
            d = abs(r["c"][k] - o["c"][k]) / max(o["sd"][k], 1e-300)
            moves.append((d, r["seed"], r["exp"], k, (o["c"][k] - o["truth"][k]) * ARCSEC, o["sd"][k] * ARCSEC,
                          (r["c"][k] - r["truth"][k]) * ARCSEC, r["sd"][k] * ARCSEC))
    print(f"{same} of {same + len(moves)} couplings bitwise the same")
    for d, seed, exp, k, e0, s0, e1, s1 in sorted(moves, reverse=True)[:10]:
        print(f"  seed {seed} experiment {exp} channel {k}: moved {d:.3g} sigma; error {e0:+.3f}\" "
              f"(sigma {s0:.3f}\") -> {e1:+.3f}\" (sigma {s1:.3f}\")")


def _key_value(text: str):
    # the parser of `gyrocal simulate/montecarlo --set`, so the two read a setting alike;
    # imported when a --set is given, so --compare needs no gyrocal
    from gyrocal.cli._main import _key_value as parse
    return parse(text)


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("args", nargs="+")
    p.add_argument("--no-priors", action="store_true")
    p.add_argument("--compare", action="store_true")
    p.add_argument("--duration", type=float, help="seconds of dither per experiment")
    p.add_argument("--set", action="append", type=_key_value, default=[], metavar="KEY=VALUE",
                   help="a simulator parameter (docs/simulator.md)")
    p.add_argument("-o", "--output")
    a = p.parse_args(argv[1:])
    overrides = dict(a.set)
    if a.compare:
        if len(a.args) != 2:
            p.error("--compare takes BEFORE.jsonl AFTER.jsonl")
        load = [[json.loads(line) for line in open(path)] for path in a.args]
        compare(*load)
        for path, recs in zip(a.args, load):
            print(path, json.dumps(summary(recs)))
        return 0
    if len(a.args) != 3:
        p.error("give SCENARIO FIRST_SEED END_SEED")
    records = run(a.args[0], int(a.args[1]), int(a.args[2]), priors=not a.no_priors,
                  duration_s=a.duration, overrides=overrides)
    if a.output:
        with open(a.output, "w") as fh:
            for rec in records:
                fh.write(json.dumps(rec) + "\n")
    for name, s in summary(records).items():
        print(f"{name}: {s['n']} couplings, RMS {s['rms']:.3f}\", largest {s['max']:.3f}\", "
              f"within 2 sigma {100 * s['within_2_sigma']:.1f} %, median sigma {s['median_sigma']:.3f}\"")
    z = z_scores(records)
    print(f"both: {z.size} couplings, RMS of error/sigma {np.sqrt(np.mean(z ** 2)):.2f}, "
          f"within 2 sigma {100 * np.mean(np.abs(z) <= 2.0):.1f} %, largest |error|/sigma {np.max(np.abs(z)):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
