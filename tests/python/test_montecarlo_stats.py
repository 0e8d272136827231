"""``gyrocal montecarlo``'s scale-factor rows and its counting of the runs without a
calibration, against independent truth: the CRB derived by hand from the coupling CRB, the
simulator's true scale factors with calibrations run here, and runs whose outcome the test
itself decides."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gyrocal import calibrate
from gyrocal._errors import InsufficientDataError, NoDitherError
from gyrocal.cli import main
from gyrocal.cli.montecarlo import angle_crb, coupling_crb, scale_factor_crb
from gyrocal.plausibility import ImplausibleModelError
from gyrocal.sim import simulate

LAB_K_PPM = {"x": 120.0, "y": -80.0, "z": 60.0}     # the scenarios' scale-factor truth
OLD_ANGLE_KEYS = ["method", "angle", "true_arcsec", "runs", "failed", "bias_arcsec", "rms_arcsec",
                  "max_abs_arcsec", "mean_sigma_arcsec", "crb_arcsec", "rms_over_crb",
                  "coverage95"]


def mc(capsys, tmp_path, *argv):
    out = tmp_path / "mc.json"
    code = main(["montecarlo", "--scenario", "lab", "--method", "ls", "--no-progress",
                 "-o", str(out), *map(str, argv)])
    stdout, stderr = capsys.readouterr()
    return code, stdout, stderr, (json.loads(out.read_text()) if out.exists() else None)


# ------------------------------------------------------------------------------ CRB

def test_scale_factor_crb_of_a_lone_pitch_dither_is_its_coupling_crb():
    # Pitch dither at psi = 0 alone: gyro x's coupling is c_x = M_xx, and with m_xy, m_xz
    # unobservable (held at 0) the solver's k_x = |M_x| - 1 = c_x - 1 exactly: its CRB is
    # the coupling's. k_y, k_z are not observed.
    s = simulate("lab", seed=0, duration_s=60, overrides={"experiments": [["north", "x", 0.0]]})
    c = coupling_crb(s)[0]
    assert c > 0
    k = scale_factor_crb(s)
    assert k["x"] == pytest.approx(c * 1e6, rel=1e-12)
    assert math.isnan(k["y"]) and math.isnan(k["z"])


def test_scale_factor_crb_with_a_repeated_dither_direction():
    # East, north, south (psi 180: d = -e_x) and azimuth: every component of every row is
    # measured once with variance c^2, except M_ix, measured twice (variance c^2 / 2).  With
    # k_i = |M_i| - 1, dk_i/dM_il = u_il (u_i the unit row): var k_i = c^2 (u_ix^2 / 2 +
    # u_iy^2 + u_iz^2), evaluated at the true M.
    plan = [["east", "x", 90.0], ["north", "x", 0.0], ["south", "x", 180.0],
            ["azimuth", "z", 0.0]]
    s = simulate("lab", seed=0, duration_s=60, overrides={"experiments": plan})
    crb = coupling_crb(s)
    assert crb == pytest.approx([crb[0]] * 4, rel=1e-12)      # same length and dither
    c = crb[0]
    M = np.asarray(s.truth.M, float)
    k = scale_factor_crb(s)
    for i, a in enumerate("xyz"):
        u = M[i] / np.linalg.norm(M[i])
        by_hand = c * math.sqrt(u[0] ** 2 / 2 + u[1] ** 2 + u[2] ** 2) * 1e6
        assert k[a] == pytest.approx(by_hand, rel=1e-9), a
    # u_ix is ~1 only for gyro x: its bound is the 1/sqrt(2) one, the others' nearly c
    assert k["x"] == pytest.approx(c * 1e6 / math.sqrt(2), rel=1e-6)
    assert k["y"] == pytest.approx(c * 1e6, rel=1e-6)
    # and the angles' still come from the same solve: m_yx = M_yx / |M_y|, gradient
    # (e_x - u_yx u_y) / |M_y|, its first component the one measured twice
    u = M[1] / np.linalg.norm(M[1])
    g = (np.array([1.0, 0.0, 0.0]) - u[0] * u) / np.linalg.norm(M[1])
    by_hand = c * math.sqrt(g[0] ** 2 / 2 + g[1] ** 2 + g[2] ** 2) * 648000 / math.pi
    assert angle_crb(s)["yx"] == pytest.approx(by_hand, rel=1e-9)


# ------------------------------------------------------------------------------ rows

def test_scale_factor_rows_against_simulator_truth(capsys, tmp_path):
    code, out, err, doc = mc(capsys, tmp_path, "--runs", 2, "--duration", 60)
    assert code == 0, err
    # the angle rows keep their format (new key appended), the scale factors come apart
    assert [r["angle"] for r in doc["rows"]] == [f"m_{k}" for k in ("xy", "xz", "yx", "yz", "zx", "zy")]
    for r in doc["rows"]:
        assert list(r) == OLD_ANGLE_KEYS + ["implausible", "crb_sea_arcsec", "rms_over_crb_sea"]
    rows = {r["scale_factor"]: r for r in doc["scale_factor_rows"]}
    assert list(rows) == ["k_x", "k_y", "k_z"]
    # the same runs, calibrated here: error = estimate - the simulator's truth
    err_k, sig_k = [], []
    for seed in (0, 1):
        s = simulate("lab", seed=seed, duration_s=60)
        assert s.truth.scale_factor_ppm == LAB_K_PPM
        cal = calibrate(s, method="ls")
        err_k.append([cal.scale_factor_ppm[a] - LAB_K_PPM[a] for a in "xyz"])
        sig_k.append([cal.scale_factor_sigma_ppm[a] for a in "xyz"])
    err_k, sig_k = np.array(err_k), np.array(sig_k)
    crb = scale_factor_crb(simulate("lab", seed=0, duration_s=60))
    for j, a in enumerate("xyz"):
        r = rows[f"k_{a}"]
        e, sg = err_k[:, j], sig_k[:, j]
        assert (r["method"], r["true_ppm"], r["runs"], r["failed"], r["implausible"]) == \
            ("ls", LAB_K_PPM[a], 2, 0, 0)
        assert r["bias_ppm"] == pytest.approx(e.mean(), rel=1e-12, abs=1e-12)
        assert r["rms_ppm"] == pytest.approx(math.sqrt(np.mean(e ** 2)), rel=1e-12)
        assert r["max_abs_ppm"] == pytest.approx(np.max(np.abs(e)), rel=1e-12)
        assert r["mean_sigma_ppm"] == pytest.approx(sg.mean(), rel=1e-12)
        assert r["coverage95"] == np.mean(np.abs(e) <= 1.959963984540054 * sg)
        assert r["crb_ppm"] == pytest.approx(crb[a], rel=1e-12) and r["crb_ppm"] > 0
        assert r["rms_over_crb"] == pytest.approx(r["rms_ppm"] / r["crb_ppm"], rel=1e-12)
        # the estimator cannot beat the white-noise bound by much, nor miss it by 10x on lab
        assert 0.05 < r["rms_over_crb"] < 10
    assert doc["crb_ppm"] == pytest.approx(crb, rel=1e-12)
    line = next(x for x in out.splitlines() if x.startswith("ls     k_y"))
    assert float(line.split()[2]) == -80.0
    assert "ls: 2 of 2 runs calibrated" in out


# ------------------------------------------------------------------------------ outcomes

def test_implausible_runs_are_counted_apart_from_failed_ones(capsys, tmp_path):
    # a 3 % scale-factor error is beyond the plausibility limit (1 %): calibrate refuses it
    over = {"scale_factor_ppm.x": 30000.0}
    with pytest.raises(ImplausibleModelError):
        calibrate(simulate("lab", seed=0, duration_s=60, overrides=over), method="ls")
    code, out, err, doc = mc(capsys, tmp_path, "--runs", 2, "--duration", 60,
                             "--set", "scale_factor_ppm.x=30000")
    assert code == 3                       # no calibration at all, as before
    for r in doc["rows"]:                  # (main before this change: failed == 2)
        assert (r["runs"], r["failed"]) == (0, 0) and r["implausible"] == 2
    for r in doc["scale_factor_rows"]:
        assert (r["runs"], r["failed"], r["implausible"]) == (0, 0, 2)
    assert doc["outcomes"] == {"ls": {"calibrated": 0, "implausible": 2, "failed": 0,
                                      "failed_by_error": {}}}
    assert "ls: 0 of 2 runs calibrated; 2 implausible" in out
    assert "ls: 2 run(s) implausible, first: seed 0:" in err and "k_x" in err
    assert "failed" not in err


def test_failures_are_counted_per_reason(monkeypatch, capsys, tmp_path):
    import gyrocal.calibration as calibration

    real = calibration.calibrate
    made = {0: ImplausibleModelError("made implausible"), 1: InsufficientDataError("made short"),
            2: NoDitherError("made still"), 3: InsufficientDataError("made short again")}

    def decided(session, **kw):
        if session.seed in made:
            raise made[session.seed]
        return real(session, **kw)

    monkeypatch.setattr(calibration, "calibrate", decided)
    code, out, err, doc = mc(capsys, tmp_path, "--runs", 5, "--duration", 60)
    assert code == 0
    for r in doc["rows"]:                  # (main before this change: failed == 4)
        assert (r["runs"], r["failed"]) == (1, 3) and r["implausible"] == 1
    for r in doc["scale_factor_rows"]:
        assert (r["runs"], r["failed"], r["implausible"]) == (1, 3, 1)
    assert doc["outcomes"]["ls"] == {"calibrated": 1, "implausible": 1, "failed": 3,
                                     "failed_by_error": {"InsufficientDataError": 2,
                                                         "NoDitherError": 1}}
    footer = next(x for x in out.splitlines() if x.startswith("ls: "))
    assert footer.startswith("ls: 1 of 5 runs calibrated; 1 implausible (")
    assert footer.endswith("; 3 failed: 2 InsufficientDataError, 1 NoDitherError")
    assert "ls: 3 run(s) failed, first: seed 1: made short" in err
    assert "ls: 1 run(s) implausible, first: seed 0: made implausible" in err
    # the one calibrated run (seed 4) is the whole statistics
    cal = real(simulate("lab", seed=4, duration_s=60), method="ls")
    kx = next(r for r in doc["scale_factor_rows"] if r["scale_factor"] == "k_x")
    assert kx["bias_ppm"] == pytest.approx(cal.scale_factor_ppm["x"] - LAB_K_PPM["x"], rel=1e-12)


def test_implausible_count_matches_calibrate_run_by_run(capsys, tmp_path):
    # m_xy 1" beyond the 3600" limit: a run is refused when its estimate exceeds the limit by
    # more than 5 of its own sigmas (~0.2" here), so noise decides, run by run
    over = {"misalignment_arcsec.xy": 3601.0}
    refused = 0
    for seed in range(6):
        try:
            calibrate(simulate("lab", seed=seed, duration_s=60, overrides=over), method="ls")
        except ImplausibleModelError:
            refused += 1
    assert 0 < refused < 6                  # the case is mixed, else it tests nothing new
    code, out, err, doc = mc(capsys, tmp_path, "--runs", 6, "--duration", 60,
                             "--set", "misalignment_arcsec.xy=3601")
    assert code == 0
    assert doc["outcomes"]["ls"] == {"calibrated": 6 - refused, "implausible": refused,
                                     "failed": 0, "failed_by_error": {}}
    assert f"ls: {6 - refused} of 6 runs calibrated; {refused} implausible" in out
