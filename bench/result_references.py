"""result() with and without the plan's coupling priors (the references stage of the ls at sea)
on one swell session, medians of 3, the two estimators timed alternately in one process.

    python bench/result_references.py
"""
import math
import time

import numpy as np

import gyrocal
from gyrocal import sim
from gyrocal.calibration import plan_coupling_prior
s = sim.simulate("swell", seed=0)
for e in s.experiments:
    mu, sd = plan_coupling_prior(e.dither_axis, e.psi_deg)
    ests = {}
    for name, kw in (("none", {}), ("priors", dict(coupling_prior=mu, coupling_prior_std=sd))):
        est = gyrocal.DitherEstimator(100., 20., math.radians(5), **kw)
        est.push(e.t, e.dither, e.gyro)
        ests[name] = est
    t = {k: [] for k in ests}
    for rep in range(3):
        for k, est in ests.items():
            t0 = time.perf_counter(); est.result(); t[k].append(time.perf_counter() - t0)
    med = {k: float(np.median(v)) for k, v in t.items()}
    print(e.name, f"result() none {med['none']:.2f} s, priors {med['priors']:.2f} s, ratio {med['priors']/med['none']:.2f}")
