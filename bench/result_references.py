"""result() with and without the plan's coupling priors (the references stage and the second
pass of the ls at sea, docs/estimators.md) on one session (seed 0), medians of 3, the two
estimators timed alternately in one process.

    python bench/result_references.py [scenario]      (default swell)
"""
import math
import sys
import time

import numpy as np

import gyrocal
from gyrocal import sim
from gyrocal.calibration import plan_coupling_prior
scenario = sys.argv[1] if len(sys.argv) > 1 else "swell"
s = sim.simulate(scenario, seed=0)
for e in s.experiments:
    mu, sd = plan_coupling_prior(e.dither_axis, e.psi_deg)
    ests = {}
    for name, kw in (("none", {}), ("priors", dict(coupling_prior=mu, coupling_prior_std=sd))):
        est = gyrocal.DitherEstimator(s.sample_rate_hz, e.dither_period_s, math.radians(e.dither_amplitude_deg),
                                      settle_s=e.settle_s, **kw)
        est.push(e.t, e.dither, e.gyro)
        ests[name] = est
    t = {k: [] for k in ests}
    for rep in range(3):
        for k, est in ests.items():
            t0 = time.perf_counter(); est.result(); t[k].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in t.items()}
    print(scenario, e.name, f"result() none {med['none']:.2f} s, priors {med['priors']:.2f} s, ratio {med['priors']/med['none']:.2f}")
