"""Isolated spikes in simulator logs (issue 14 item 7) and no false spikes in clean ones.

The simulator's clean logs (every scenario, quantised encoder and gyro output, ship motion,
coarse-alignment transient skipped by settle_s) must never trip the spike detector; one bad
cell must be skipped and counted, leaving the couplings within their 1-sigma of the clean
record's, where before it moved them by up to thousands of arcsec or made the std infinite.
"""
from __future__ import annotations

import numpy as np
import pytest

import gyrocal
from gyrocal import sim

ARCSEC = np.pi / 180 / 3600


def estimate(exp: sim.SimExperiment, gyro: np.ndarray, method: str) -> gyrocal.DitherResult:
    est = gyrocal.DitherEstimator(100.0, exp.dither_period_s, np.deg2rad(exp.dither_amplitude_deg),
                                  method=method, settle_s=exp.settle_s + 1.0,
                                  dither_start_s=exp.settle_s)
    est.push(exp.t, exp.dither, gyro)
    return est.result()


@pytest.mark.parametrize("scenario", sim.scenario_names())
@pytest.mark.parametrize("seed", [1, 2])
def test_clean_simulator_logs_have_no_spikes(scenario, seed):
    session = sim.simulate(scenario, seed=seed, duration_s=200.0)
    for exp in session.experiments:
        for method in ("ls", "paper"):
            r = estimate(exp, exp.gyro, method)
            assert r.n_spikes == 0, f"{scenario} seed {seed} {exp.name} {method}: {r.n_spikes}"
            assert "SPIKES" not in r.flag_names


@pytest.fixture(scope="module")
def east() -> sim.SimExperiment:
    return sim.simulate("paper2003", seed=5, duration_s=420.0).experiments[0]


@pytest.mark.parametrize("value", [1e5, 1.0, 1e308, -3e-3])
@pytest.mark.parametrize("method", ["ls", "paper"])
def test_one_bad_cell_is_skipped(east, value, method):
    clean = estimate(east, east.gyro, method)
    gyro = east.gyro.copy()
    gyro[len(gyro) // 2 + 17, 0] = value
    r = estimate(east, gyro, method)
    assert r.n_spikes == 1 and r.n_nonfinite == 0 and "SPIKES" in r.flag_names
    assert np.all(np.isfinite(r.coupling_std))
    # The lost sample changes the estimate by much less than its uncertainty.
    np.testing.assert_array_less(np.abs(r.coupling - clean.coupling), 0.2 * clean.coupling_std + 1e-12)
