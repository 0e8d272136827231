"""The C estimators against the independent numpy/scipy reference on simulator data.

docs/estimators.md fixes the tolerances: couplings, quadratures and dither figures to 1e-10
relative; the noise-derived quantities (stds, noise level) to 1e-6, because the streaming
noise sum keeps fewer digits than the direct one. The ls at sea is checked on paper2003 (its
declared lines as hints) and, with nothing declared, on sea_lines and swell.
"""
from __future__ import annotations

import numpy as np
import pytest

import gyrocal
from gyrocal import reference, sim

import reference_jitter


@pytest.fixture(scope="module")
def session() -> sim.SimSession:
    # lines declared so the C and reference estimators are compared on the declared-lines path
    return sim.simulate("paper2003", seed=3, duration_s=420.0, overrides={"declare_sea": True})


#: "ls" is the default ls at sea; "ls_plain" the plain ls fit (no kinematic columns, no search).
PLAIN = dict(kinematic_regressors=False, max_lines=0)


def estimator_options(exp: sim.SimExperiment, method: str, **options) -> dict:
    if method == "ls_plain":
        method, options = "ls", {**PLAIN, **options}
    return dict(sample_rate_hz=100.0, dither_period_s=exp.dither_period_s,
                dither_amplitude_rad=np.deg2rad(exp.dither_amplitude_deg), method=method,
                settle_s=exp.settle_s + 1.0, dither_start_s=exp.settle_s,
                disturbance_hz=tuple(exp.disturbance_hz), **options)


def run_both(exp: sim.SimExperiment, method: str, **options):
    kwargs = estimator_options(exp, method, **options)
    est = gyrocal.DitherEstimator(**kwargs)
    est.push(exp.t, exp.dither, exp.gyro)
    ref = reference.estimate(reference.EstimatorConfig(**kwargs), exp.t, exp.dither, exp.gyro)
    return est.result(), ref


def assert_close(c, r, rtol, what, scale=None):
    """max |c - r| / scale <= rtol, scale defaulting to |r| element-wise."""
    c, r = np.asarray(c, float), np.asarray(r, float)
    assert np.array_equal(np.isnan(c), np.isnan(r)), f"{what}: NaN pattern differs: {c} vs {r}"
    c, r = np.where(np.isnan(c), 0.0, c), np.where(np.isnan(r), 0.0, r)
    scale = np.maximum(np.abs(r) if scale is None else np.asarray(scale, float), 1e-300)
    err = float(np.max(np.abs(c - r) / scale))
    assert err <= rtol, f"{what}: C {c} vs reference {r}, relative error {err:.2e} > {rtol:.0e}"


@pytest.mark.parametrize("method", ["ls", "ls_plain", "paper"])
@pytest.mark.parametrize("index", [0, 1, 2])
def test_c_equals_reference(session, method, index):
    exp = session.experiments[index]
    c, r = run_both(exp, method)
    # Relative per channel. The lock-in extracts a DC level of ~1e-7 rad/s from a channel that
    # may carry the ship's 0.09 rad/s yaw: its rounding is relative to the channel's content,
    # so for paper the scale is the larger of |c| and the channel's rms in coupling units.
    theta0_w0 = np.deg2rad(exp.dither_amplitude_deg) * 2 * np.pi / exp.dither_period_s
    scale = np.abs(r.coupling)
    if method == "paper":
        scale = np.maximum(scale, np.sqrt(np.mean(exp.gyro ** 2, axis=0)) / theta0_w0)
    c_tol, s_rtol = 1e-10 * scale, 1e-6
    if method == "ls":
        # North's vertical gyro takes the second pass, which finds weak lines on a flat
        # objective: the reference itself moves by 3e-9 of that coupling and 6e-6 of its std
        # when its input moves by 4 ulps. C must agree with it as well as it agrees with itself.
        c_tol, s_rtol, widened = reference_jitter.bounds(
            reference.EstimatorConfig(**estimator_options(exp, method)), exp.t, exp.dither, exp.gyro,
            c, r, c_tol, s_rtol)
        assert index == 1 or not widened, "only north's vertical gyro is known to need the reference's own jitter"
    assert_close(c.coupling, r.coupling, 1.0, "coupling", scale=c_tol)
    # A quadrature is a second component of the same phasor: relative to the channel's phasor.
    # (ls at sea: to 1e-11 absolute, 2e-6 arcsec: its line frequencies are refined
    # iteratively from the fit, whose rounding differs between the two implementations, and a
    # line near f0 turns the quadrature by that much)
    qscale = np.maximum(scale, np.hypot(r.coupling, r.quadrature))
    if method == "ls":
        assert_close(c.quadrature, r.quadrature, 1e-11, "quadrature", scale=np.ones(3))
    else:
        assert_close(c.quadrature, r.quadrature, 1e-10, "quadrature", scale=qscale)
    assert_close(c.coupling_std, r.coupling_std, 1.0, "coupling_std", scale=s_rtol * np.abs(r.coupling_std))
    for name in ("dither_amplitude_rad", "dither_frequency_hz"):
        assert_close(getattr(c, name), getattr(r, name), 1e-10, name)
    assert abs(c.dither_phase_rad - r.dither_phase_rad) <= 1e-10
    assert (c.periods, c.samples_used, c.flags) == (r.periods, r.samples_used, r.flags)
    if method != "paper":
        # (the noise level is the sigma's white part: the std's bound)
        assert_close(c.noise_rad_s, r.noise_rad_s, 1.0, "noise", scale=s_rtol * np.abs(r.noise_rad_s))
        assert_close(c.bias_rad_s, r.bias_rad_s, 1e-8, "bias")


@pytest.mark.parametrize("scenario", ["sea_lines", "swell"])
def test_c_equals_reference_at_sea_with_nothing_declared(scenario):
    # The ls at sea on its own ground: lines found, kinematic columns dropped or kept, sigma
    # near f0 -- every data-dependent choice must come out the same in both implementations.
    exp = sim.simulate(scenario, seed=2, duration_s=300.0).experiments[0]
    assert not exp.disturbance_hz
    c, r = run_both(exp, "ls")
    assert any(len(x) for x in c.lines_hz), "the search found lines"
    assert_close(c.coupling, r.coupling, 1e-9, "coupling", scale=np.maximum(np.abs(r.coupling), 1e-4))
    assert_close(c.coupling_std, r.coupling_std, 1e-6, "coupling_std")
    assert_close(c.noise_rad_s, r.noise_rad_s, 1e-6, "noise")
    assert c.flags == r.flags


@pytest.mark.parametrize("declared", [False, True])
def test_c_equals_reference_with_a_line_beside_f0(declared):
    # sea_lines seed 250 east, 300 s: a heading line 0.33 bins above f0 (of the 280 s the
    # estimator reads), inside the search's half-bin guard. Undeclared, the vertical gyro's
    # line beside f0 is found and kept; declared, it is held to an eighth of a bin.
    overrides = {"declare_sea": True} if declared else None
    exp = sim.simulate("sea_lines", seed=250, duration_s=300.0, overrides=overrides).experiments[0]
    f_line = exp.sea["heading"]["freq_hz"][1]
    assert abs(f_line - 1.0 / exp.dither_period_s) * 300.0 < 0.5
    assert bool(exp.disturbance_hz) == declared
    c, r = run_both(exp, "ls")
    if not declared:
        assert np.min(np.abs(np.asarray(c.lines_hz[2]) - f_line)) < 0.05 / 300.0, c.lines_hz[2]
    assert_close(c.coupling[:2], r.coupling[:2], 1e-9, "coupling", scale=np.maximum(np.abs(r.coupling[:2]), 1e-4))
    assert_close(c.coupling_std, r.coupling_std, 1e-6, "coupling_std")
    # The vertical gyro's coupling is as sensitive to rounding as the line's columns overlap
    # the dither line's (measured: up to 3e-9 relative, 8e-8 of its sigma), so it is checked
    # against its sigma.
    assert abs(c.coupling[2] - r.coupling[2]) <= 1e-6 * r.coupling_std[2], (c.coupling, r.coupling)
    assert_close(c.noise_rad_s, r.noise_rad_s, 1e-6, "noise")
    assert c.flags == r.flags


def test_c_equals_reference_with_a_line_beside_f0_in_the_second_pass_only():
    # sea_lines seed 264, azimuth dither, 300 s: a pitch line 0.37 bins below f0 that the x
    # gyro's test keeps in the second pass only, which the read-out then takes.
    exp = sim.simulate("sea_lines", seed=264, duration_s=300.0).experiments[2]
    c, r = run_both(exp, "ls")
    assert_close(c.coupling, r.coupling, 1e-9, "coupling", scale=np.maximum(np.abs(r.coupling), 1e-4))
    assert_close(c.coupling_std, r.coupling_std, 1e-6, "coupling_std")
    assert_close(c.noise_rad_s, r.noise_rad_s, 1e-6, "noise")
    assert c.flags == r.flags


@pytest.mark.parametrize("index", [0, 2])
def test_c_equals_reference_with_references(index):
    # Swell: the vertical gyro's coupling is not determined by its data, so with the plan's
    # priors it lends the other channels its rate and angle (docs/estimators.md, "References").
    # Both implementations must choose the same references and compose the same couplings.
    exp = sim.simulate("swell", seed=0, duration_s=300.0).experiments[index]
    axis = np.array([1.0, 0.0, 0.0]) if exp.dither_axis == "x" else np.array([0.0, 0.0, 1.0])
    psi = np.deg2rad(exp.psi_deg)
    d = np.array([[np.cos(psi), np.sin(psi), 0.0], [-np.sin(psi), np.cos(psi), 0.0], [0, 0, 1.0]]) @ axis
    priors = dict(coupling_prior=tuple(d), coupling_prior_std=(1e-3,) * 3)
    c, r = run_both(exp, "ls", **priors)
    plain, _ = run_both(exp, "ls")
    assert c.coupling_std[2] > 1e-3, "the vertical gyro is a reference (its sigma is wider than its prior)"
    assert np.max(np.abs(c.coupling[:2] - plain.coupling[:2])) > 1e-8, "the references changed the couplings"
    assert_close(c.coupling, r.coupling, 1e-9, "coupling", scale=np.maximum(np.abs(r.coupling), 1e-4))
    assert_close(c.quadrature, r.quadrature, 1e-11, "quadrature", scale=np.ones(3))
    assert_close(c.coupling_std, r.coupling_std, 1e-6, "coupling_std")
    assert_close(c.quadrature_std, r.quadrature_std, 1e-6, "quadrature_std")
    assert_close(c.noise_rad_s, r.noise_rad_s, 1e-6, "noise")
    assert_close(c.bias_rad_s, r.bias_rad_s, 1e-8, "bias")
    assert c.flags == r.flags


def test_c_equals_reference_with_bad_samples(session):
    exp = session.experiments[0]
    gyro = exp.gyro.copy()
    gyro[5000, 1] = np.nan
    gyro[7000, 0] = np.inf
    bad = sim.SimExperiment(**{**exp.__dict__, "gyro": gyro})
    for method in ("ls", "ls_plain", "paper"):
        c, r = run_both(bad, method, saturation_rad_s=0.05)
        assert (c.n_nonfinite, c.n_saturated) == (r.n_nonfinite, r.n_saturated)
        assert_close(c.coupling, r.coupling, 1e-10, f"{method} coupling with bad samples",
                     scale=np.maximum(np.abs(r.coupling), 1e-3))
        # The held (bad) samples enter the quadrature too, on every channel and every ISA path
        # (paper: relative to the channel's content, as in test_c_equals_reference).
        qscale = np.maximum(np.hypot(r.coupling, r.quadrature), 1e-3)
        if method == "paper":
            theta0_w0 = np.deg2rad(exp.dither_amplitude_deg) * 2 * np.pi / exp.dither_period_s
            qscale = np.maximum(qscale, np.sqrt(np.mean(exp.gyro ** 2, axis=0)) / theta0_w0)
        assert_close(c.quadrature, r.quadrature, 1e-10, f"{method} quadrature with bad samples",
                     scale=qscale)


@pytest.mark.parametrize("method", ["ls", "ls_plain", "paper"])
def test_c_equals_reference_with_bad_samples_in_unfinished_period(session, method):
    # Results asked for while the period holding a bad sample is still being pushed: only
    # complete periods count, so that bad sample must not change anything yet (a dropped block
    # once leaked into the normal matrix at the block, before its period had completed).
    exp = session.experiments[1]
    fs, n0 = 100.0, int(round(exp.dither_period_s * 100.0))
    start = int(round((exp.settle_s + 1.0) * fs))
    gyro = exp.gyro.copy()
    gyro[start + 3, 2] = np.nan                      # first (ramp) period
    gyro[start + 7 * n0 + 15, 0] = np.inf            # mid-record, twice in one block
    gyro[start + 7 * n0 + 17, 1] = np.nan
    cut = start + 18 * n0 + n0 // 2                  # half-way into period 18
    gyro[cut - 40, 0] = np.nan                       # inside the unfinished period
    bad = sim.SimExperiment(**{**exp.__dict__, "t": exp.t[:cut], "dither": exp.dither[:cut],
                               "gyro": gyro[:cut]})
    c, r = run_both(bad, method)
    assert (c.n_nonfinite, c.periods) == (r.n_nonfinite, r.periods) == (4, 18)
    assert_close(c.coupling, r.coupling, 1e-10, f"{method} coupling, bad sample in open period",
                 scale=np.maximum(np.abs(r.coupling), 1e-3))
    assert_close(c.coupling_std, r.coupling_std, 1e-6, f"{method} std, bad sample in open period")


@pytest.mark.parametrize("method", ["ls", "ls_plain", "paper"])
def test_c_equals_reference_with_spikes(session, method):
    # Isolated spikes (docs/estimators.md "Spikes"): the C detector and the reference's take
    # the same decisions, including the sequential cases (two cells in a row, a step, a spike
    # right after a NaN, at a window edge, in the dither column).
    exp = session.experiments[0]
    start = int(round((exp.settle_s + 1.0) * 100.0))
    gyro, dither = exp.gyro.copy(), exp.dither.copy()
    gyro[start + 3000, 0] = 1e5
    gyro[start + 4000, 1] = 1.0
    gyro[start + 5000, 2] = 1e308
    gyro[start + 6000:start + 6002, 0] = [0.3, -0.3]        # two cells in a row
    gyro[start + 7000, 1] = np.nan
    gyro[start + 7001, 1] = 0.2                             # right after a NaN (untested)
    gyro[start + 7005, 1] = 0.2                             # history rebuilt: tested
    gyro[start + 8 * 512 - 1, 2] += 5e-3                    # last sample of a window
    dither[start + 9000] += 1e-3
    gyro[start + 20000:, 2] += 2e-3                         # a step: not isolated
    bad = sim.SimExperiment(**{**exp.__dict__, "gyro": gyro, "dither": dither})
    c, r = run_both(bad, method)
    # As in test_c_equals_reference: paper's rounding is relative to the channel's content.
    scale = np.maximum(np.abs(r.coupling), 1e-3)
    if method == "paper":
        theta0_w0 = np.deg2rad(exp.dither_amplitude_deg) * 2 * np.pi / exp.dither_period_s
        scale = np.maximum(scale, np.sqrt(np.mean(exp.gyro ** 2, axis=0)) / theta0_w0)
    else:
        # the z gyro's step leaves its coupling barely determined (sigma ~ 1000"), with a
        # near-DC line whose refinement converges slowly: there the two agree to a fraction of
        # its sigma, which is what an implementation difference would break
        scale = np.maximum(scale, r.coupling_std)
    assert c.n_spikes == r.n_spikes >= 8
    assert c.n_nonfinite == r.n_nonfinite == 1
    assert c.flags == r.flags and c.flags & reference.FLAG_SPIKES
    # (ls at sea: 3e-9 of the 1e-3 floor, i.e. 3e-12 absolute = 6e-7 arcsec: its iterative line
    # refinement, 10 passes per line, rounds differently in the two codes; measured 1.25e-9 on
    # the vertical gyro, below 1e-9 when it took 3 passes). Since lines are shared between
    # channels (docs/estimators.md) the vertical gyro takes the x gyro's line at 0.0066 Hz,
    # found near the drift guard on this record with a step in it; the two codes' golden-section
    # brackets end 1.4e-8 Hz apart on it (a near-tie of J, within the final bracket of 8e-8 Hz),
    # and the vertical gyro's coupling then differs by 1.6e-10 (1.6e-7 of the floor, 3e-5
    # arcsec). A found frequency was never bitwise between the codes; now a channel carries
    # another's.
    assert_close(c.coupling, r.coupling, 3e-7 if method == "ls" else 1e-10, f"{method} coupling with spikes",
                 scale=scale)
    # (ls at sea: quadrature absolute, as in test_c_equals_reference; this record, with ~10
    # dropped blocks and a step, measured 1.4e-11 with 3 refinement passes and 4.2e-11 with 10
    # and the joint refinement (8e-6 arcsec) -- the sea fit's line refinement, not the spike
    # decisions, which n_spikes and the couplings show equal). With the shared line at 0.0066 Hz
    # (above): 5.1e-9 on the vertical gyro (1e-3 arcsec)
    assert_close(c.quadrature, r.quadrature, 2e-8 if method == "ls" else 1e-10,
                 f"{method} quadrature with spikes",
                 scale=np.ones(3) if method == "ls" else np.maximum(scale, np.hypot(r.coupling, r.quadrature)))
    # (ls at sea: 3e-5; measured 1.6e-6 on the dither-axis gyro once the floors fill dropped
    # blocks -- the same refinement rounding as above, seen through sigma. Since the search
    # passes over a peak it cannot separate (docs/estimators.md, "Line search", step 7), the x
    # gyro goes past one at 1.117 Hz and finds its near-DC line at 0.005174 Hz instead, whose
    # golden-section brackets end 1.8e-8 Hz apart in the two codes (every other line within
    # 1e-13 Hz); shared to the vertical gyro, whose sigma is 537" with the step, that sigma
    # differs by 1.4e-5 of itself and its coupling by 5e-8 of it)
    assert_close(c.coupling_std, r.coupling_std, 3e-5 if method == "ls" else 1e-6, f"{method} std with spikes")


def test_c_equals_reference_with_lines_shared_between_channels():
    # sea_lines seed 59, north: the x gyro takes the vertical gyro's heading line (and its
    # frequency) in place of its own misplaced one (docs/estimators.md, "Lines shared between
    # channels"); both implementations must make the same offers and take the same ones.
    exp = sim.simulate("sea_lines", seed=59, duration_s=600.0).experiments[1]
    c, r = run_both(exp, "ls")
    assert set(c.lines_hz[0]) & set(c.lines_hz[2]), "a line was shared"
    # 1e-8: the reference's own normal equations differ by 1.3e-9 here between one and two
    # OpenBLAS threads (OPENBLAS_NUM_THREADS=1, measured), so the machine's CPU count alone
    # could fail a tighter bound; a different offer taken would differ by orders more
    assert_close(c.coupling, r.coupling, 1e-8, "coupling", scale=np.maximum(np.abs(r.coupling), 1e-4))
    assert_close(c.quadrature, r.quadrature, 1e-11, "quadrature", scale=np.ones(3))
    assert_close(c.coupling_std, r.coupling_std, 1e-6, "coupling_std")
    assert_close(c.noise_rad_s, r.noise_rad_s, 1e-6, "noise")
    assert c.flags == r.flags


def test_c_equals_reference_where_merged_peaks_are_refined_together():
    # sea_lines seed 31, east: the vertical gyro's heading lines at 0.06915 and 0.07135 Hz (1.3
    # bins) merge into one periodogram peak; the first line found lands between them, and the
    # second, refined alone, runs into it. Both codes must then refine every found line
    # together and find both (docs/estimators.md, "Line search", step 7).
    exp = sim.simulate("sea_lines", seed=31, duration_s=600.0).experiments[0]
    c, r = run_both(exp, "ls")
    for f in (0.06915, 0.07135):
        assert any(abs(x - f) < 1e-4 for x in c.lines_hz[2]), (f, sorted(c.lines_hz[2]))
    # 5e-9 on the vertical gyro: the reference alone moves by 3.7e-10 of that coupling when its
    # input moves by 4 ulps (reference_jitter.py), C is 5.8e-10 from it (4.2e-10 with one BLAS
    # thread); the other two within 1e-10
    assert_close(c.coupling, r.coupling, 1.0, "coupling",
                 scale=np.array([1e-10, 1e-10, 5e-9]) * np.maximum(np.abs(r.coupling), 1e-4))
    assert_close(c.quadrature, r.quadrature, 1e-11, "quadrature", scale=np.ones(3))
    assert_close(c.coupling_std, r.coupling_std, 1e-6, "coupling_std")
    assert_close(c.noise_rad_s, r.noise_rad_s, 1e-6, "noise")
    assert c.flags == r.flags


def test_c_equals_reference_where_two_lines_are_refined_as_a_pair():
    # sea_lines seed 105, north: the vertical gyro's heading lines 0.94 bins below and 0.76
    # above f0 are not separable one at a time; both codes must try the first peak with the
    # same partner and keep the pair, and later try another peak with a partner and fail
    # (docs/estimators.md, "Line search", step 7).
    exp = sim.simulate("sea_lines", seed=105, duration_s=600.0).experiments[1]
    c, r = run_both(exp, "ls")
    for f in (0.04850, 0.05126):
        assert any(abs(x - f) < 1e-4 for x in c.lines_hz[2]), sorted(c.lines_hz[2])
    # Ill-conditioned: the reference alone moves by 4.1e-10 of the vertical coupling and 1.2e-7
    # of the y one (1.1e-6 of its std) when its input moves by 4 ulps (reference_jitter.py); C
    # is 1.2e-9 and 6.7e-8 from it. C must agree with it as well as it agrees with itself.
    c_tol, s_rtol, _ = reference_jitter.bounds(
        reference.EstimatorConfig(**estimator_options(exp, "ls")), exp.t, exp.dither, exp.gyro,
        c, r, 1e-10 * np.maximum(np.abs(r.coupling), 1e-4), 1e-6)
    assert_close(c.coupling, r.coupling, 1.0, "coupling", scale=c_tol)
    assert_close(c.quadrature, r.quadrature, 1e-11, "quadrature", scale=np.ones(3))
    assert_close(c.coupling_std, r.coupling_std, 1.0, "coupling_std", scale=s_rtol * np.abs(r.coupling_std))
    assert c.flags == r.flags


def test_c_equals_reference_where_the_search_passes_over_a_peak():
    # sea_lines seed 70, north: the vertical gyro's peak 1.3 bins above its 0.1611 Hz heading
    # line is not separable; both codes must pass over it to the more significant 0.0621 Hz
    # heading line behind it, with the same excluded band and bar (docs/estimators.md, "Line
    # search", step 7), and then take the same further lines.
    exp = sim.simulate("sea_lines", seed=70, duration_s=600.0).experiments[1]
    c, r = run_both(exp, "ls")
    assert any(abs(x - 0.0621) < 1e-4 for x in c.lines_hz[2]), sorted(c.lines_hz[2])
    # (the reference's result has no line list: a different line taken would move the
    # coupling by orders more than the bounds below). 1e-9 on the vertical gyro: measured
    # 1.6e-10 (8e-10 of its sigma), the refinement's rounding as in the merged-peaks case
    assert_close(c.coupling, r.coupling, 1.0, "coupling",
                 scale=np.array([1e-10, 1e-10, 1e-9]) * np.maximum(np.abs(r.coupling), 1e-4))
    assert_close(c.quadrature, r.quadrature, 1e-11, "quadrature", scale=np.ones(3))
    assert_close(c.coupling_std, r.coupling_std, 1e-6, "coupling_std")
    assert c.flags == r.flags
