"""The paper's quasi-dynamic simulation (SPEC §1, scenario paper2003) over several seeds.

The paper reports one run: true 62", measured 63". These tests hold each method to what it is
measured to achieve over 200 runs (docs/accuracy.md): ls RMS 0.067" on m_xy; the paper's
lock-in RMS 1.26" (the SPEC's 1" is not met; the causes are in docs/accuracy.md). The bounds
are about 4.5 sigma of each method's scatter, so the tests fail if either gets worse.
"""
from __future__ import annotations

import numpy as np
import pytest

import gyrocal
from gyrocal import sim

SEEDS = range(5)


@pytest.fixture(scope="module")
def runs():
    out = []
    for seed in SEEDS:
        # the ship's lines declared, as the accuracy tables in docs/accuracy.md were made
        s = sim.simulate("paper2003", seed=seed, overrides={"declare_sea": True})
        out.append((s, gyrocal.calibrate(s, method="ls"), gyrocal.calibrate(s, method="paper")))
    return out


def test_ls_within_the_spec_band(runs):
    errors = np.array([[ls.misalignment_arcsec[a] - s.truth.misalignment_arcsec[a]
                        for a in gyrocal.ANGLE_NAMES] for s, ls, _ in runs])
    assert np.all(np.abs(errors) < 0.3), errors          # 4.5 x the 0.067" RMS
    # RMS over 5 runs x 6 angles: the SPEC's 0.1" with room for a 30-sample estimate
    assert np.sqrt(np.mean(errors ** 2)) < 0.1 * 1.4
    sigmas = np.array([[ls.misalignment_sigma_arcsec[a] for a in gyrocal.ANGLE_NAMES] for _, ls, _ in runs])
    assert np.all(sigmas > 0.04) and np.all(sigmas < 0.6)   # honest order of magnitude


def test_paper_method_reproduces_the_papers_headline_angle(runs):
    m_xy = np.array([paper.misalignment_arcsec["xy"] for _, _, paper in runs])
    assert np.all(np.abs(m_xy - 62.0) < 4.5 * 1.26), m_xy
    # and it is clearly worse than least squares on the same records
    ls_err = np.array([ls.misalignment_arcsec["xy"] - 62.0 for _, ls, _ in runs])
    assert np.sqrt(np.mean((m_xy - 62.0) ** 2)) > 3 * np.sqrt(np.mean(ls_err ** 2))
