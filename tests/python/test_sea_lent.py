"""The second pass of the ls at sea: every channel's rate and angle lent to the others
(docs/estimators.md, "Lent columns").

The vertical gyro senses the ship's heading lines with unit gain; a horizontal gyro sees them
only through its misalignment to the vertical and through the earth rate turned by the
heading, some 1e-4 of that. On sea_lines east (pitch dither at psi = 90 deg) two such lines
lie 1-3 bins from f0 in the x gyro, and its own line search placed them among the platform's
roll lines there: seed 12 read m_xy 1.99" off with a sigma of 1.98", seed 37 0.95" with
5.4" (the white-noise bound is 0.063"; since the thirteenth round's joint refinement of a line
that runs into another, seed 37's first pass alone read 0.18" with 0.44"; since the
fourteenth round's gyro columns the first pass alone reads 0.09" with 0.18" and 0.13" with
0.12"). The vertical gyro's rate and angle, as base columns, explain that content at every
frequency with two coefficients. Truth is the simulator's misalignment matrix.

Until the thirteenth round only a channel with a prior lent its columns, so a C caller with the
default configuration (no priors) still read those 1.99" and 0.95". A lender without a prior is
now composed with its own estimate.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import gyrocal
from gyrocal import reference
from gyrocal.reference import sea as reference_sea
from gyrocal.calibration import plan_coupling_prior

sim = pytest.importorskip("gyrocal.sim")

ARCSEC = math.pi / 648000.0


def options(session, exp, priors: bool = True) -> dict:
    """The estimator options calibrate() gives the experiment, with or without the plan's
    priors (without them nothing lends)."""
    kw = dict(sample_rate_hz=session.sample_rate_hz, dither_period_s=exp.dither_period_s,
              dither_amplitude_rad=math.radians(exp.dither_amplitude_deg), settle_s=exp.settle_s,
              gyro_aperture_s=exp.gyro_aperture_s, gyro_aperture_end_s=exp.gyro_aperture_end_s)
    if priors:
        mu, std = plan_coupling_prior(exp.dither_axis, exp.psi_deg)
        kw.update(coupling_prior=tuple(mu), coupling_prior_std=tuple(std))
    return kw


def c_result(session, exp, priors: bool = True):
    est = gyrocal.DitherEstimator(**options(session, exp, priors))
    est.push(exp.t, exp.dither, exp.gyro)
    return est.result()


@pytest.fixture(scope="module", params=[12, 37])
def east(request):
    session = sim.simulate("sea_lines", seed=request.param)
    return session, session.experiments[0]


def reference_result(session, exp, priors: bool = True, second_pass: bool = True):
    """The reference estimator's result; ``second_pass=False``: its first pass alone (the
    reference's fit_sea with its second pass's SeaFit.lent dropped)."""
    config = reference.EstimatorConfig(**options(session, exp, priors))
    if second_pass:
        return reference.estimate(config, exp.t, exp.dither, exp.gyro)
    full = reference_sea.fit_sea

    def first_pass_only(*args, **kwargs):
        fit = full(*args, **kwargs)
        fit.lent = None
        return fit

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(reference_sea, "fit_sea", first_pass_only)
        return reference.estimate(config, exp.t, exp.dither, exp.gyro)


def test_the_first_pass_alone_places_the_heading_lines_and_the_second_takes_no_more(east):
    # the case: without the other channels' columns the x gyro's sigma was 1.98" (seed 12) and
    # 0.44" (seed 37, 5.4" before the thirteenth round); since the fourteenth round's gyro
    # columns (a gyro's dither line shaped as the dither angle, docs/estimators.md "Data") the
    # first pass alone resolves both (0.175" and 0.122"), and the second pass is taken only
    # where it halves the variance (seed 12: 0.107")
    session, exp = east
    truth = session.true_coupling(exp)
    alone = reference_result(session, exp, priors=False, second_pass=False)
    lent = c_result(session, exp, priors=False)
    assert alone.coupling_std[0] < 0.2 * ARCSEC, alone.coupling_std[0] / ARCSEC
    assert abs(alone.coupling[0] - truth[0]) < 3.0 * alone.coupling_std[0]
    sd_ratio = lent.coupling_std[0] / alone.coupling_std[0]
    assert sd_ratio < math.sqrt(0.5) or sd_ratio == pytest.approx(1.0, rel=1e-6), sd_ratio


@pytest.mark.parametrize("priors", [True, False], ids=["priors", "no priors"])
def test_the_horizontal_gyro_takes_the_vertical_gyros_heading_lines(east, priors):
    # with the lent columns, within 3x the white-noise bound (0.063"), and the error within 3
    # sigma; with or without the plan's priors (without them: the C default configuration)
    session, exp = east
    truth = session.true_coupling(exp)
    lent = c_result(session, exp, priors)
    assert lent.coupling_std[0] < 0.2 * ARCSEC, lent.coupling_std[0] / ARCSEC
    err = lent.coupling - truth
    assert np.all(np.abs(err) < 3.0 * lent.coupling_std), (err / ARCSEC, lent.coupling_std / ARCSEC)


@pytest.mark.parametrize("priors", [True, False], ids=["priors", "no priors"])
def test_c_equals_reference_where_the_second_pass_is_taken(east, priors):
    session, exp = east
    c = c_result(session, exp, priors)
    r = reference_result(session, exp, priors)
    scale = np.maximum(np.abs(r.coupling), 1e-4)
    assert np.max(np.abs(c.coupling - r.coupling) / scale) < 1e-10
    assert np.max(np.abs(c.quadrature - r.quadrature)) < 1e-11
    assert np.max(np.abs(c.coupling_std / r.coupling_std - 1.0)) < 1e-6
    assert np.max(np.abs(c.noise_rad_s / r.noise_rad_s - 1.0)) < 1e-6


@pytest.mark.parametrize("index", [0, 1, 2])
def test_where_the_data_resolve_every_channel_the_first_pass_stands(index):
    # paper2003: the lines are found in every channel and the second pass halves no variance:
    # the result with the plan's priors is bitwise the one without them, and (east, in the
    # reference) the one of the first pass alone
    session = sim.simulate("paper2003", seed=0)
    exp = session.experiments[index]
    with_priors, without = c_result(session, exp), c_result(session, exp, priors=False)
    for name in ("coupling", "quadrature", "coupling_std", "noise_rad_s", "bias_rad_s"):
        assert np.array_equal(getattr(with_priors, name), getattr(without, name)), name
    if index == 0:
        full, first = reference_result(session, exp), reference_result(session, exp, second_pass=False)
        for name in ("coupling", "quadrature", "coupling_std", "noise_rad_s"):
            assert np.array_equal(getattr(full, name), getattr(first, name)), name
