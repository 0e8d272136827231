"""The coupling priors (issue 10, "References"): DitherEstimator's coupling_prior /
coupling_prior_std options (validation, pickling, config read back from the C handle), the
priors calibrate() derives from the plan (mu = d, b = sqrt(d^2 b_k^2 + (1 - d^2) b_m^2)) and
the command-line options that set them.  Nothing here is about the accuracy the priors buy."""
from __future__ import annotations

import copy
import json
import math
import pickle

import numpy as np
import pytest

import gyrocal
from gyrocal import _core
from gyrocal.calibration import (PRIOR_MISALIGNMENT_RAD, PRIOR_SCALE_FACTOR, Calibration,
                                 calibrate, plan_coupling_prior)
from gyrocal.cli import main
from gyrocal.sim import simulate, write_session

ARCSEC = math.pi / 648000.0
BASE = dict(sample_rate_hz=100.0, dither_period_s=20.0, dither_amplitude_rad=math.radians(5.0))
MU = (0.0, -1.0, 0.0)
STD = (1e-3, 5e-4, 1e-3)


# ------------------------------------------------------------------------ DitherEstimator

@pytest.mark.parametrize("options, words", [
    ({"coupling_prior": (1.0, 0.0), "coupling_prior_std": STD}, ["coupling_prior", "(3)"]),
    ({"coupling_prior": MU, "coupling_prior_std": (1e-3,) * 4}, ["coupling_prior_std", "(3)"]),
    ({"coupling_prior": (), "coupling_prior_std": ()}, ["coupling_prior", "(3)"]),
    ({"coupling_prior": [[0.0, 1.0, 0.0]], "coupling_prior_std": STD}, ["coupling_prior"]),
    ({"coupling_prior": ("a", 0, 0), "coupling_prior_std": STD}, ["coupling_prior", "numbers"]),
    ({"coupling_prior": (0.0, 0.0, math.nan), "coupling_prior_std": STD},
     ["coupling_prior[2]", "not finite"]),
    ({"coupling_prior": (math.inf, 0.0, 0.0), "coupling_prior_std": STD}, ["coupling_prior[0]"]),
    ({"coupling_prior": MU, "coupling_prior_std": (1e-3, -1e-3, 1e-3)},
     ["coupling_prior_std[1]", ">= 0"]),
    ({"coupling_prior": MU, "coupling_prior_std": (1e-3, 1e-3, math.nan)},
     ["coupling_prior_std[2]"]),
    ({"coupling_prior": MU}, ["coupling_prior given without coupling_prior_std"]),
    ({"coupling_prior_std": STD}, ["coupling_prior_std given without coupling_prior"]),
])
def test_estimator_rejects_bad_priors_naming_the_key(options, words):
    with pytest.raises(gyrocal.InvalidInputError) as info:
        gyrocal.DitherEstimator(**BASE, **options)
    for w in words:
        assert w in str(info.value), (w, str(info.value))


def test_one_channel_takes_one_prior_value():
    est = gyrocal.DitherEstimator(**BASE, channels=1, coupling_prior=[1.0],
                                  coupling_prior_std=[2e-3])
    assert est.config["coupling_prior"] == (1.0,) and est.config["coupling_prior_std"] == (2e-3,)
    with pytest.raises(gyrocal.InvalidInputError, match=r"coupling_prior .*\(1\)"):
        gyrocal.DitherEstimator(**BASE, channels=1, coupling_prior=MU, coupling_prior_std=STD)


@pytest.mark.parametrize("options, key", [
    ({"coupling_prior": [1.0, 0.0], "coupling_prior_std": [0.0] * 3}, "coupling_prior"),
    ({"coupling_prior": [1.0, 0.0, 0.0], "coupling_prior_std": [0.0] * 4}, "coupling_prior_std"),
    ({"coupling_prior_std": [0.0] * 2, "channels": 3}, "coupling_prior_std"),
    ({"coupling_prior": "abc"}, "coupling_prior"),
    ({"coupling_prior": [0.0, object(), 0.0]}, "coupling_prior"),
])
def test_binding_rejects_bad_prior_option_naming_the_key(options, key):
    # the extension's own check (whatever the keys' order), for callers below DitherEstimator
    with pytest.raises(gyrocal.InvalidInputError, match=key):
        _core.Estimator({**options, **BASE})


def test_binding_checks_the_length_against_channels_given_after_it():
    # dict order: the prior before channels; a 1-channel estimator takes one value
    est = _core.Estimator({"coupling_prior": [0.5], "coupling_prior_std": [1e-3], "channels": 1,
                           **BASE})
    assert est.config()["coupling_prior"] == (0.5,)


def test_default_is_no_prior_and_config_says_so():
    est = gyrocal.DitherEstimator(**BASE)
    assert est.coupling_prior is None and est.coupling_prior_std is None
    assert est.config["coupling_prior"] is None and est.config["coupling_prior_std"] is None
    assert "coupling_prior" not in repr(est)


def _pushed(est, seconds=45.0):
    fs = BASE["sample_rate_hz"]
    t = np.arange(int(seconds * fs)) / fs
    w = 2 * math.pi / BASE["dither_period_s"]
    theta = BASE["dither_amplitude_rad"] * np.sin(w * t)
    rate = BASE["dither_amplitude_rad"] * w * np.cos(w * t)
    est.push(t, theta, np.outer(rate, [1e-4, -1.0, 2e-4]))
    return est


def test_priors_reach_the_c_estimator_and_survive_pickling():
    est = _pushed(gyrocal.DitherEstimator(**BASE, coupling_prior=np.array(MU),
                                          coupling_prior_std=list(STD)))
    cfg = est.config
    # read back from the C handle (gyrocal_estimator_get_config): the values as given
    assert cfg["coupling_prior"] == MU and cfg["coupling_prior_std"] == STD
    assert est.coupling_prior == MU and est.coupling_prior_std == STD
    assert f"coupling_prior={MU!r}" in repr(est) and f"coupling_prior_std={STD!r}" in repr(est)
    for back in (pickle.loads(pickle.dumps(est)), copy.deepcopy(est)):
        assert back.config == cfg            # the C state carries them
        assert back.coupling_prior == MU and back.coupling_prior_std == STD
        assert repr(back) == repr(est)
        assert back.samples == est.samples


def test_config_round_trips_through_the_constructor():
    est = gyrocal.DitherEstimator(**BASE, harmonics=2, coupling_prior=MU, coupling_prior_std=STD)
    again = gyrocal.DitherEstimator(**est.config)
    assert again.config == est.config
    assert est.config["harmonics"] == 2 and est.config["sample_rate_hz"] == 100.0


# ------------------------------------------------------------------------ the plan's priors

def _by_hand(d, bm, bk):
    return [math.sqrt(di * di * bk * bk + (1.0 - di * di) * bm * bm) for di in d]


def test_plan_prior_by_hand_off_axis():
    # a = (1, 1, 0)/sqrt(2), psi = 30 deg: d = Rz(psi)^T a = (c a0 + s a1, -s a0 + c a1, a2)
    c, s = math.sqrt(3) / 2, 0.5
    d = [(c + s) / math.sqrt(2), (c - s) / math.sqrt(2), 0.0]
    mu, b = plan_coupling_prior([2.0, 2.0, 0.0], 30.0, 2e-3, 5e-4)   # not normalised, as given
    np.testing.assert_allclose(mu, d, rtol=0, atol=1e-15)
    np.testing.assert_allclose(b, _by_hand(d, 2e-3, 5e-4), rtol=1e-14)
    assert b[2] == pytest.approx(2e-3)       # a channel across d: the misalignment bound alone


@pytest.mark.parametrize("bm, bk", [(-1e-3, 1e-3), (1e-3, math.nan), (math.inf, 0.0),
                                    ("x", 0.0), (None, 0.0)])
def test_calibrate_rejects_bad_prior_bounds(bm, bk):
    with pytest.raises(gyrocal.InvalidInputError, match="prior"):
        calibrate(_session(), prior_misalignment_rad=bm, prior_scale_factor=bk)


_SESSION = {}


def _session():
    if "s" not in _SESSION:
        _SESSION["s"] = simulate("paper2003", seed=2, duration_s=120)
    return _SESSION["s"]


@pytest.fixture
def spy(monkeypatch):
    """Records the keyword arguments of every DitherEstimator calibrate() creates."""
    seen = []
    real = gyrocal.DitherEstimator

    class Spy(real):
        def __init__(self, *args, **kw):
            seen.append(kw)
            super().__init__(*args, **kw)

    monkeypatch.setattr(gyrocal, "DitherEstimator", Spy)
    return seen


#: The paper plan by hand: east (x dither, psi 90 deg) d = (cos 90, -sin 90, 0) = (0, -1, 0);
#: north (x, psi 0) d = (1, 0, 0); azimuth (z, psi 0) d = (0, 0, 1).  b_i is the scale-factor
#: bound along d and the misalignment bound across it.
BM, BK = 2e-3, 5e-4
PAPER_BY_HAND = {"east": ((0.0, -1.0, 0.0), (BM, BK, BM)),
                 "north": ((1.0, 0.0, 0.0), (BK, BM, BM)),
                 "azimuth": ((0.0, 0.0, 1.0), (BM, BM, BK))}


def test_calibrate_gives_each_experiment_the_plans_priors(spy):
    session = _session()
    assert [(e.name, e.dither_axis, e.psi_deg) for e in session.experiments] == [
        ("east", "x", 90.0), ("north", "x", 0.0), ("azimuth", "z", 0.0)]
    cal = calibrate(session, prior_misalignment_rad=BM, prior_scale_factor=BK)
    assert len(spy) == 3
    for kw, e in zip(spy, cal.experiments):
        mu, b = PAPER_BY_HAND[e.name]
        np.testing.assert_allclose(kw["coupling_prior"], mu, rtol=0, atol=1e-15)
        np.testing.assert_allclose(kw["coupling_prior_std"], b, rtol=1e-14)
        # and recorded per experiment, through the calibration file too
        np.testing.assert_allclose(e.coupling_prior, mu, rtol=0, atol=1e-15)
        np.testing.assert_allclose(e.coupling_prior_std, b, rtol=1e-14)
    back = Calibration.from_dict(json.loads(cal.to_json()))
    for e, f in zip(cal.experiments, back.experiments):
        np.testing.assert_array_equal(e.coupling_prior, f.coupling_prior)
        np.testing.assert_array_equal(e.coupling_prior_std, f.coupling_prior_std)


def test_prior_nominal_is_the_solvers_ideal_coupling(spy):
    # mu = d as the Solver forms it: the priors' nominal couplings with tight sigmas solve to
    # the ideal model (M = I), whatever the sign and lock-angle conventions
    calibrate(_session())
    solver = gyrocal.Solver()
    for kw, e in zip(spy, _session().experiments):
        solver.add(e.dither_axis, math.radians(e.psi_deg), kw["coupling_prior"], np.full(3, 1e-6))
    sol = solver.solve()
    np.testing.assert_allclose(sol.M, np.eye(3), rtol=0, atol=1e-12)


def test_calibrate_default_bounds_are_the_module_constants(spy):
    assert (PRIOR_MISALIGNMENT_RAD, PRIOR_SCALE_FACTOR) == (1e-3, 1e-3)
    calibrate(_session())
    for kw, e in zip(spy, _session().experiments):
        mu, _ = PAPER_BY_HAND[e.name]
        np.testing.assert_allclose(kw["coupling_prior_std"],
                                   _by_hand(mu, PRIOR_MISALIGNMENT_RAD, PRIOR_SCALE_FACTOR),
                                   rtol=1e-14)


def test_estimator_options_override_the_plans_priors(spy):
    cal = calibrate(_session(), estimator_options={"coupling_prior_std": [0, 0, 0]})
    for kw, e in zip(spy, cal.experiments):
        np.testing.assert_array_equal(kw["coupling_prior_std"], [0, 0, 0])
        np.testing.assert_allclose(kw["coupling_prior"], PAPER_BY_HAND[e.name][0], atol=1e-15)
        np.testing.assert_array_equal(e.coupling_prior_std, [0, 0, 0])
    spy.clear()
    calibrate(_session(), estimator_options={"coupling_prior": [0.5, 0.5, 0.5],
                                             "coupling_prior_std": [0.1, 0.2, 0.3]})
    assert all(kw["coupling_prior"] == [0.5, 0.5, 0.5] for kw in spy)
    assert all(kw["coupling_prior_std"] == [0.1, 0.2, 0.3] for kw in spy)


def test_paper_method_gets_no_priors(spy):
    cal = calibrate(simulate("paper2003", seed=2, duration_s=500), method="paper")
    assert spy and all("coupling_prior" not in kw for kw in spy)
    for e in cal.experiments:
        np.testing.assert_array_equal(e.coupling_prior_std, [0, 0, 0])


def test_calibrate_uses_the_measured_lock_angle(spy, tmp_path):
    # a manifest's psi_measured_deg is the angle the solver gets: the prior's d uses it too
    write_session(_session(), tmp_path)
    path = tmp_path / "session.json"
    doc = json.loads(path.read_text())
    doc["experiments"][0]["psi_measured_deg"] = 90.01
    path.write_text(json.dumps(doc))
    calibrate(path, allow_implausible=True)
    p = math.radians(90.01)
    np.testing.assert_allclose(spy[0]["coupling_prior"], [math.cos(p), -math.sin(p), 0.0],
                               rtol=0, atol=1e-15)


def test_files_without_priors_load_with_none():
    doc = json.loads(calibrate(_session()).to_json())
    for e in doc["experiments"]:
        del e["coupling_prior"], e["coupling_prior_std"]
    back = Calibration.from_dict(doc)
    for e in back.experiments:
        np.testing.assert_array_equal(e.coupling_prior_std, [0, 0, 0])


# ------------------------------------------------------------------------ command line

@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    d = tmp_path_factory.mktemp("priors")
    write_session(simulate("paper2003", seed=4, duration_s=120), d)
    return d / "session.json"


@pytest.mark.parametrize("argv, bm, bk", [
    ([], PRIOR_MISALIGNMENT_RAD, PRIOR_SCALE_FACTOR),
    (["--prior-misalignment-arcsec", "412.5", "--prior-scale-factor-ppm", "250"],
     412.5 * ARCSEC, 250e-6),
    (["--prior-misalignment-arcsec", "0", "--prior-scale-factor-ppm", "0"], 0.0, 0.0),
])
def test_calibrate_cli_priors_reach_the_file(manifest, tmp_path, argv, bm, bk):
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(manifest), "-o", str(out), "--quiet", *argv]) == 0
    doc = json.loads(out.read_text())
    for e in doc["experiments"]:
        mu, _ = PAPER_BY_HAND[e["name"]]
        np.testing.assert_allclose(e["coupling_prior"], mu, rtol=0, atol=1e-15)
        np.testing.assert_allclose(e["coupling_prior_std"], _by_hand(mu, bm, bk), rtol=1e-12,
                                   atol=0)


@pytest.mark.parametrize("argv", [["--prior-misalignment-arcsec", "-1"],
                                  ["--prior-scale-factor-ppm", "nan"],
                                  ["--prior-scale-factor-ppm", "inf"],
                                  ["--prior-misalignment-arcsec", "x"]])
def test_bad_prior_options_are_usage_errors(manifest, tmp_path, capsys, argv):
    out = tmp_path / "cal.json"
    assert main(["calibrate", str(manifest), "-o", str(out), *argv]) == 2
    assert argv[0] in capsys.readouterr().err
    assert not out.exists()
    assert main(["montecarlo", "--scenario", "lab", "--runs", "1", *argv]) == 2


def test_montecarlo_passes_the_priors_to_calibrate(monkeypatch, tmp_path, capsys):
    import gyrocal.calibration as calibration

    seen = []
    real = calibration.calibrate

    def recording(session, **kw):
        seen.append(kw)
        return real(session, **kw)

    monkeypatch.setattr(calibration, "calibrate", recording)
    out = tmp_path / "mc.json"
    assert main(["montecarlo", "--scenario", "lab", "--runs", "1", "--duration", "60",
                 "--method", "ls", "--no-progress", "--prior-misalignment-arcsec", "0",
                 "--prior-scale-factor-ppm", "0", "-o", str(out)]) == 0
    assert seen == [{"method": "ls", "prior_misalignment_rad": 0.0, "prior_scale_factor": 0.0}]
    doc = json.loads(out.read_text())
    assert (doc["prior_misalignment_arcsec"], doc["prior_scale_factor_ppm"]) == (0.0, 0.0)
    seen.clear()
    assert main(["montecarlo", "--scenario", "lab", "--runs", "1", "--duration", "60",
                 "--method", "ls", "--no-progress", "--prior-misalignment-arcsec", "103.1",
                 "--prior-scale-factor-ppm", "20"]) == 0
    assert seen[0]["prior_misalignment_rad"] == pytest.approx(103.1 * ARCSEC, rel=1e-15)
    assert seen[0]["prior_scale_factor"] == pytest.approx(20e-6, rel=1e-15)
    capsys.readouterr()
