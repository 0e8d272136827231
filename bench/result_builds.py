"""result() of two builds of the package on one session (seed 0 unless given, with the plan's priors, as
calibrate gives them, or with none, as the C default configuration is), the two run
alternately in fresh interpreters, medians over the runs, and their ratio per experiment. Use it
for a change to the sea stage (docs/performance.md):

    python bench/result_builds.py BEFORE_PYTHONPATH AFTER_PYTHONPATH [scenario] [runs] [priors|none] [seed]

Each PYTHONPATH holds a built `gyrocal` package (its _core extension beside it).
"""
import json
import os
import subprocess
import sys

import numpy as np

CHILD = r"""
import json, math, sys, time
import gyrocal
from gyrocal import sim
from gyrocal.calibration import plan_coupling_prior
s = sim.simulate(sys.argv[1], seed=int(sys.argv[3]))
out = {}
for e in s.experiments:
    mu, sd = plan_coupling_prior(e.dither_axis, e.psi_deg)
    priors = dict(coupling_prior=mu, coupling_prior_std=sd) if sys.argv[2] == "priors" else {}
    est = gyrocal.DitherEstimator(s.sample_rate_hz, e.dither_period_s, math.radians(e.dither_amplitude_deg),
                                  settle_s=e.settle_s, **priors)
    est.push(e.t, e.dither, e.gyro)
    t0 = time.perf_counter(); est.result(); out[e.name] = time.perf_counter() - t0
print(json.dumps(out))
"""


def run(pythonpath: str, scenario: str, priors: str, seed: int) -> dict:
    env = {**os.environ, "PYTHONPATH": pythonpath}
    proc = subprocess.run([sys.executable, "-c", CHILD, scenario, priors, str(seed)], env=env, capture_output=True,
                          text=True, check=True)
    return json.loads(proc.stdout)


def main() -> None:
    before, after = sys.argv[1], sys.argv[2]
    scenario = sys.argv[3] if len(sys.argv) > 3 else "sea_lines"
    runs = int(sys.argv[4]) if len(sys.argv) > 4 else 3
    priors = sys.argv[5] if len(sys.argv) > 5 else "priors"
    if priors not in ("priors", "none"):
        sys.exit(f"result_builds.py: the fifth argument is priors or none, not {priors!r}")
    seed = int(sys.argv[6]) if len(sys.argv) > 6 else 0
    times = {"before": [], "after": []}
    for _ in range(runs):
        times["before"].append(run(before, scenario, priors, seed))
        times["after"].append(run(after, scenario, priors, seed))
    for name in times["before"][0]:
        b = float(np.median([t[name] for t in times["before"]]))
        a = float(np.median([t[name] for t in times["after"]]))
        print(f"{scenario} seed {seed} ({priors}) {name}: result() before {b:.2f} s, after {a:.2f} s, after/before {a / b:.2f}")


if __name__ == "__main__":
    main()
