"""The declared gyro sampling aperture (docs/estimators.md "Sampling aperture"): the simulator's
gyro samples are interval means over [t_n - dt/2, t_n + dt/2], which scales every coupling by
sinc(pi f0 dt) = 1 - (pi f0 dt)^2/6 (-0.41 ppm at 100 Hz and T0 = 20 s). The simulator declares
it, the estimators divide it out, the manifest carries it, and the C estimator and the numpy
reference agree on it.

Truth here is the simulator's (scale factors, angles) and the closed form of the sinc; the C
tests (tests/c/test_estimator_aperture.c) check the response formula on records integrated in
closed form.
"""
from __future__ import annotations

import json
import math
import pickle

import numpy as np
import pytest

import gyrocal
from gyrocal import reference, sim
from gyrocal.cli import main
from gyrocal.files import FileFormatError, load_manifest

import reference_jitter

FS = 100.0
#: the simulator's gyro, noise-free: no ARW/drift, no output or encoder quantisation, no
#: force-feedback lag (whose own gain and phase at f0 would add ~0.1 ppm)
CLEAN = dict(noise=False, gyro_lsb_rad_s=0.0, encoder_lsb_arcsec=0.0, ff_lag_s=0.0)


def sinc_ppm(period_s: float) -> float:
    """-(pi f0 dt)^2 / 6 in ppm: what an undeclared centred one-sample aperture costs."""
    x = math.pi / (period_s * FS)
    return (math.sin(x) / x - 1.0) * 1e6


@pytest.fixture(scope="module", params=[20.0, 10.0], ids=["T0=20s", "T0=10s"])
def lab(request):
    T0 = request.param
    out = {}
    for declared in (True, False):
        s = sim.simulate("lab", seed=0,
                         overrides={**CLEAN, "dither_period_s": T0, "declare_aperture": declared})
        out[declared] = (s, {m: gyrocal.calibrate(s, method=m) for m in ("ls", "paper")})
    return T0, out


def k_error_ppm(session, cal) -> np.ndarray:
    return np.array([cal.scale_factor_ppm[a] - session.truth.scale_factor_ppm[a] for a in "xyz"])


def test_noise_free_lab_scale_factors_are_exact(lab):
    # Before the aperture was declared this was -0.41 ppm (T0 = 20 s) and -1.64 ppm (10 s) on
    # every gyro: the simulator's interval means, read as instantaneous rates. Measured now:
    # -0.0004 ppm (the quadrature's Gauss nodes and the dither loop's own harmonics).
    T0, out = lab
    s, cals = out[True]
    assert all(e.gyro_aperture_s == 1.0 / FS and e.gyro_aperture_end_s == 0.5 / FS
               for e in s.experiments), "the simulator declares its centred one-sample aperture"
    err = k_error_ppm(s, cals["ls"])
    assert np.all(np.abs(err) < 0.005), err
    assert abs(sinc_ppm(T0)) > 80 * 0.005   # far below the effect removed


def test_default_simulated_session_is_calibrated_exactly():
    # The regression test of the defect, with nothing but the defaults: a simulated session
    # calibrated as it comes. Fails before the aperture was declared (k error -0.41 ppm).
    s = sim.simulate("lab", seed=0, overrides=CLEAN)
    cal = gyrocal.calibrate(s)
    err = k_error_ppm(s, cal)
    assert np.all(np.abs(err) < 0.005), err


def test_undeclared_aperture_costs_the_sinc(lab):
    T0, out = lab
    s, cals = out[False]
    assert all(e.gyro_aperture_s == 0.0 for e in s.experiments)
    err = k_error_ppm(s, cals["ls"])
    np.testing.assert_allclose(err, sinc_ppm(T0), rtol=0.02)
    # paper: its own (large, amplitude-driven) k error is the same either way, except the sinc
    diff = k_error_ppm(s, cals["paper"]) - k_error_ppm(out[True][0], out[True][1]["paper"])
    np.testing.assert_allclose(diff, sinc_ppm(T0), rtol=0.02)


def test_angles_do_not_move(lab):
    # the correction multiplies couplings of ~1e-4 by 1 + 4e-7: nanoarcseconds
    _, out = lab
    a = out[True][1]["ls"].misalignment_arcsec
    b = out[False][1]["ls"].misalignment_arcsec
    for k in a:
        assert abs(a[k] - b[k]) <= 1e-5 * abs(a[k]) + 1e-9, (k, a[k], b[k])


def test_calibration_records_the_aperture(lab, tmp_path):
    _, out = lab
    cal = out[True][1]["ls"]
    for e in cal.experiments:
        assert (e.gyro_aperture_s, e.gyro_aperture_end_s) == (0.01, 0.005)
    path = tmp_path / "cal.json"
    cal.save(path)
    back = gyrocal.Calibration.load(path)
    assert [(e.gyro_aperture_s, e.gyro_aperture_end_s) for e in back.experiments] == [(0.01, 0.005)] * 3
    # a calibration file written before the aperture existed reads back with none
    doc = json.loads(path.read_text())
    for e in doc["experiments"]:
        del e["gyro_aperture_s"], e["gyro_aperture_end_s"]
    path.write_text(json.dumps(doc))
    assert [e.gyro_aperture_s for e in gyrocal.Calibration.load(path).experiments] == [0.0] * 3


# ----------------------------------------------------------------- C against the reference

@pytest.fixture(scope="module")
def paper2003():
    return sim.simulate("paper2003", seed=3, duration_s=420.0, overrides={"declare_sea": True})


def estimator_options(exp, method, **options) -> dict:
    if method == "ls_plain":
        method, options = "ls", dict(kinematic_regressors=False, max_lines=0, **options)
    return dict(sample_rate_hz=FS, dither_period_s=exp.dither_period_s,
                dither_amplitude_rad=np.deg2rad(exp.dither_amplitude_deg), method=method,
                settle_s=exp.settle_s + 1.0, dither_start_s=exp.settle_s,
                disturbance_hz=tuple(exp.disturbance_hz), **options)


def run_both(exp, method, **options):
    kwargs = estimator_options(exp, method, **options)
    est = gyrocal.DitherEstimator(**kwargs)
    est.push(exp.t, exp.dither, exp.gyro)
    ref = reference.estimate(reference.EstimatorConfig(**kwargs), exp.t, exp.dither, exp.gyro)
    return est.result(), ref


@pytest.mark.parametrize("aperture", [(0.01, 0.005), (0.5, 0.0)], ids=["centred", "end-stamped"])
@pytest.mark.parametrize("method", ["ls", "ls_plain", "paper"])
def test_c_equals_reference(paper2003, method, aperture):
    exp = paper2003.experiments[1]     # north: the full-rate gyro y
    a, end = aperture
    c, r = run_both(exp, method, gyro_aperture_s=a, gyro_aperture_end_s=end)
    plain, _ = run_both(exp, method)
    scale = np.abs(r.coupling)
    if method == "paper":   # as test_cross_check: relative to the channel's content
        theta0_w0 = np.deg2rad(exp.dither_amplitude_deg) * 2 * np.pi / exp.dither_period_s
        scale = np.maximum(scale, np.sqrt(np.mean(exp.gyro ** 2, axis=0)) / theta0_w0)
    c_tol, s_rtol = 1e-10 * scale, 1e-6
    if method == "ls":
        # the vertical gyro's second pass is ill-conditioned here (test_cross_check): C must
        # agree with the reference as well as the reference agrees with itself
        opts = estimator_options(exp, method, gyro_aperture_s=a, gyro_aperture_end_s=end)
        c_tol, s_rtol, _ = reference_jitter.bounds(reference.EstimatorConfig(**opts), exp.t, exp.dither,
                                                   exp.gyro, c, r, c_tol, s_rtol)
    assert np.all(np.abs(c.coupling - r.coupling) <= c_tol), (c.coupling - r.coupling) / c_tol
    qscale = np.ones(3) if method == "ls" else np.maximum(scale, np.hypot(r.coupling, r.quadrature))
    assert np.max(np.abs(c.quadrature - r.quadrature) / qscale) <= (1e-11 if method == "ls" else 1e-10)
    assert np.all(np.abs(c.coupling_std / r.coupling_std - 1.0) <= s_rtol), c.coupling_std / r.coupling_std - 1.0
    # and the correction is the one the formula says, on the full-rate channel
    x = math.pi * a / exp.dither_period_s
    H = math.sin(x) / x * np.exp(2j * x * (end / a - 0.5))
    rho = (plain.coupling[1] - 1j * plain.quadrature[1]) / H
    assert abs(c.coupling[1] - rho.real) <= 1e-9 and abs(c.quadrature[1] + rho.imag) <= 1e-9


def test_c_equals_reference_with_references():
    # swell with the plan's priors: the vertical gyro lends its rate and angle, whose dither
    # content is composed in coupling units (the aperture divided out with the rate)
    exp = sim.simulate("swell", seed=0, duration_s=300.0).experiments[0]
    psi = np.deg2rad(exp.psi_deg)
    d = np.array([np.cos(psi), -np.sin(psi), 0.0])
    opts = dict(coupling_prior=tuple(d), coupling_prior_std=(1e-3,) * 3,
                gyro_aperture_s=0.3, gyro_aperture_end_s=0.0)
    c, r = run_both(exp, "ls", **opts)
    assert c.coupling_std[2] > 1e-3, "the vertical gyro is a reference"
    assert np.all(np.abs(c.coupling - r.coupling) <= 1e-9 * np.maximum(np.abs(r.coupling), 1e-4))
    assert np.all(np.abs(c.quadrature - r.quadrature) <= 1e-11)
    np.testing.assert_allclose(c.coupling_std, r.coupling_std, rtol=1e-6)


# ----------------------------------------------------------------------- options, validation

BASE = dict(sample_rate_hz=FS, dither_period_s=20.0, dither_amplitude_rad=np.deg2rad(5.0))


@pytest.mark.parametrize("key,value", [("gyro_aperture_s", -1e-3), ("gyro_aperture_s", math.nan),
                                       ("gyro_aperture_s", math.inf), ("gyro_aperture_s", 5.001),
                                       ("gyro_aperture_end_s", -5.001),
                                       ("gyro_aperture_end_s", math.nan)])
def test_bad_values_are_refused_naming_the_key(key, value):
    with pytest.raises(gyrocal.InvalidInputError, match=f"config.{key} "):
        gyrocal.DitherEstimator(**BASE, **{key: value})
    with pytest.raises(ValueError, match=key):
        reference.EstimatorConfig(**BASE, **{key: value})


def test_config_and_pickle_keep_the_aperture():
    est = gyrocal.DitherEstimator(**BASE, gyro_aperture_s=0.01, gyro_aperture_end_s=0.005)
    assert (est.config["gyro_aperture_s"], est.config["gyro_aperture_end_s"]) == (0.01, 0.005)
    again = gyrocal.DitherEstimator(**est.config)
    assert again.config == est.config
    back = pickle.loads(pickle.dumps(est))
    assert back.config["gyro_aperture_end_s"] == 0.005
    assert gyrocal.DitherEstimator(**BASE).config["gyro_aperture_s"] == 0.0   # the default


# ------------------------------------------------------------------------------- manifest

@pytest.fixture(scope="module")
def written(tmp_path_factory):
    s = sim.simulate("lab", seed=1, duration_s=200.0, overrides=CLEAN)
    d = tmp_path_factory.mktemp("aperture")
    return s, sim.write_session(s, d / "s")


def test_simulator_writes_and_manifest_reads_the_aperture(written):
    s, path = written
    doc = json.loads(path.read_text())
    assert (doc["gyro_aperture_s"], doc["gyro_aperture_end_s"]) == (0.01, 0.005)
    assert all("gyro_aperture_s" not in e for e in doc["experiments"])   # the session's
    man = load_manifest(path)
    assert [(e.gyro_aperture_s, e.gyro_aperture_end_s) for e in man.experiments] == [(0.01, 0.005)] * 3
    # from the files, bitwise what the in-memory session gives (exact CSV round trip)
    a, b = gyrocal.calibrate(man), gyrocal.calibrate(s)
    for ea, eb in zip(a.experiments, b.experiments):
        assert np.array_equal(ea.coupling, eb.coupling)
    undeclared = sim.simulate("lab", seed=1, duration_s=20.0, overrides={"declare_aperture": False})
    out = sim.write_session(undeclared, path.parent.parent / "u")
    assert "gyro_aperture_s" not in json.loads(out.read_text())


def _manifest(tmp_path, written, edit):
    _, path = written
    doc = json.loads(path.read_text())
    for e in doc["experiments"]:
        e["file"] = str(path.parent / e["file"])
    edit(doc)
    out = tmp_path / "session.json"
    out.write_text(json.dumps(doc, indent=2))
    return out


def test_experiment_overrides_the_session(tmp_path, written):
    def edit(doc):
        doc["experiments"][1]["gyro_aperture_s"] = 0.0
        doc["experiments"][1]["gyro_aperture_end_s"] = 0.0
        doc["experiments"][2]["gyro_aperture_end_s"] = 0.0
    man = load_manifest(_manifest(tmp_path, written, edit))
    assert [(e.gyro_aperture_s, e.gyro_aperture_end_s) for e in man.experiments] == \
        [(0.01, 0.005), (0.0, 0.0), (0.01, 0.0)]


@pytest.mark.parametrize("where,key,value,words", [
    ("top", "gyro_aperture_s", -0.01, ">= 0"),
    ("top", "gyro_aperture_s", "0.01", "must be a number"),
    ("top", "gyro_aperture_end_s", True, "must be a number"),
    ("exp", "gyro_aperture_s", 6.0, "quarter of experiments[0].dither_period_s"),
    ("exp", "gyro_aperture_end_s", -5.5, "quarter"),
])
def test_bad_manifest_values_name_file_line_and_key(tmp_path, written, where, key, value, words):
    def edit(doc):
        (doc if where == "top" else doc["experiments"][0])[key] = value
    path = _manifest(tmp_path, written, edit)
    name = key if where == "top" else f"experiments[0].{key}"
    line = 1 + next(i for i, s in enumerate(path.read_text().splitlines()) if f'"{key}"' in s
                    and (where == "top" or s.startswith("      ")))
    with pytest.raises(FileFormatError) as info:
        load_manifest(path)
    msg = str(info.value)
    assert f"{path}:{line}: " in msg and repr(name) in msg and words in msg, msg
    # the command line: exit 3, the same message, nothing written
    assert main(["calibrate", str(path), "-o", str(tmp_path / "cal.json"), "--quiet"]) == 3
    assert not (tmp_path / "cal.json").exists()
