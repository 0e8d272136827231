"""Pool Monte Carlo tables run in parts (e.g. on two cores) into one markdown table.

    gyrocal montecarlo --scenario sea_lines --runs 50 --seed 0 --method ls -o a.json
    gyrocal montecarlo --scenario sea_lines --runs 50 --seed 50 --method ls -o b.json
    python bench/pool_montecarlo.py a.json b.json

Per angle and scale factor: RMS as the root of the pooled mean square, the largest error of
any run, the CRB of the first part (the same plan in every part), RMS/CRB and the pooled 95 %
coverage. The parts must be of one scenario and method with disjoint seeds.
"""
from __future__ import annotations

import json
import math
import sys


def pooled_rows(tables: list[dict], key: str, unit: str) -> list[tuple]:
    """``(name, rms, max_abs, crb, rms_over_crb, coverage95, runs, crb_sea)`` per row of ``key``
    (``crb_sea``: the bound with the sea no other gyro measures, ``swell``; else the CRB)."""
    rows = []
    for parts in zip(*(t[key] for t in tables)):
        name = parts[0].get("angle") or parts[0].get("scale_factor")
        runs = sum(p["runs"] for p in parts)
        rms = math.sqrt(sum(p["runs"] * p[f"rms_{unit}"] ** 2 for p in parts) / runs)
        worst = max(p[f"max_abs_{unit}"] for p in parts)
        crb = parts[0][f"crb_{unit}"]
        cover = sum(p["runs"] * p["coverage95"] for p in parts) / runs
        crb_sea = parts[0].get(f"crb_sea_{unit}", crb)
        rows.append((name, rms, worst, crb, rms / crb, cover, runs, crb_sea))
    return rows


def main(argv: list[str]) -> int:
    if len(argv) < 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    tables = [json.load(open(path)) for path in argv[1:]]
    scenarios = {t["scenario"] for t in tables}
    if len(scenarios) != 1:
        print(f"pool_montecarlo: the parts are of different scenarios: {sorted(scenarios)}", file=sys.stderr)
        return 2
    seeds = [set(range(t["seed"], t["seed"] + t["runs"])) for t in tables]
    if sum(len(s) for s in seeds) != len(set().union(*seeds)):
        print("pool_montecarlo: the parts' seeds overlap", file=sys.stderr)
        return 2
    for key, unit, label in (("rows", "arcsec", "angle"), ("scale_factor_rows", "ppm", "scale factor")):
        u = '"' if unit == "arcsec" else " ppm"
        rows = pooled_rows(tables, key, unit)
        sea = any(r[7] != r[3] for r in rows)     # swell: the sea bound differs, print it too
        extra = " CRBsea | RMS/CRBsea |" if sea else ""
        print(f"| {label} | RMS | max\\|e\\| | CRB | RMS/CRB | cover95 | runs |{extra}")
        print("|---|---:|---:|---:|---:|---:|---:|" + ("---:|---:|" if sea else ""))
        for name, rms, worst, crb, ratio, cover, runs, crb_sea in rows:
            tail = f" {crb_sea:.4f}{u} | {rms / crb_sea:.2f} |" if sea else ""
            print(f"| {name} | {rms:.4f}{u} | {worst:.2f}{u} | {crb:.4f}{u} | {ratio:.2f} | "
                  f"{100 * cover:.1f} % | {runs} |{tail}")
        print()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
