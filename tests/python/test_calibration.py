"""Tests of gyrocal.calibration: calibrate() on simulated sessions (in memory and from files),
the lossless calibration-file round trip, observability, and the compensator it yields."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

import gyrocal
from gyrocal.calibration import Calibration, calibrate
from gyrocal.files import FileFormatError, load_manifest
from gyrocal.sim import simulate, write_session

ANGLES = ("xy", "xz", "yx", "yz", "zx", "zy")

#: Absolute accuracy the angles must reach (arcsec).  Horizontal gyros (rows x, y): 1", the
#: paper's own result (62" measured as 63") and half the +-2" azimuth lock control accuracy of
#: SPEC §1; the white-noise CRB of these records is <= 0.1".  Vertical gyro (row z): its input
#: axis is the azimuth axis, so it senses the lock loop's +-2" control motion directly as a
#: rate; lines of that motion leak onto the dither line over a finite record by about
#: 2" * 2 f0 / (K theta0 w0) ~ 0.4" per line at K = 20 periods -- bound 2" (the lock accuracy).
ABS_BOUND_ARCSEC = {"xy": 1.0, "xz": 1.0, "yx": 1.0, "yz": 1.0, "zx": 2.0, "zy": 2.0}


@pytest.fixture(scope="module")
def lab():
    return simulate("lab", seed=3, duration_s=400)


@pytest.fixture(scope="module")
def lab_cal(lab):
    return calibrate(lab)


@pytest.fixture(scope="module")
def lab_files(lab, tmp_path_factory):
    d = tmp_path_factory.mktemp("lab")
    return write_session(lab, d, truth=True)


def assert_recovers_truth(cal, truth, k_sigma=4.0):
    for k in ANGLES:
        err = cal.misalignment_arcsec[k] - truth.misalignment_arcsec[k]
        sig = cal.misalignment_sigma_arcsec[k]
        assert math.isfinite(sig) and sig > 0, k
        assert abs(err) <= k_sigma * sig, (k, err, sig)
        assert abs(err) <= ABS_BOUND_ARCSEC[k], (k, err)


# ------------------------------------------------------------------------------ accuracy

def test_lab_ls_recovers_the_true_angles(lab, lab_cal):
    assert_recovers_truth(lab_cal, lab.truth)
    assert lab_cal.unobservable == []
    assert all(v is not None for v in lab_cal.scale_factor_ppm.values())
    np.testing.assert_allclose(lab_cal.M @ lab_cal.C, np.eye(3), atol=1e-14)


def test_paper2003_ls_recovers_the_true_angles_under_ship_motion():
    # the ship's lines declared: today's ls needs them (issue 10 removes that need)
    s = simulate("paper2003", seed=1, duration_s=600,      # SPEC §9's record length
                 overrides={"declare_sea": True})
    cal = calibrate(s, method="ls")
    assert s.experiments[0].disturbance_hz
    assert_recovers_truth(cal, s.truth)
    assert cal.experiments[0].disturbance_hz == list(s.experiments[0].disturbance_hz)


def test_paper_method_on_a_static_base_is_as_good_as_the_paper():
    # the lock-in needs its filter settled (~320 s) plus whole periods: 600 s as in the paper
    s = simulate("lab", seed=0, duration_s=600)
    cal = calibrate(s, method="paper")
    for k in ANGLES:
        assert abs(cal.misalignment_arcsec[k] - s.truth.misalignment_arcsec[k]) <= ABS_BOUND_ARCSEC[k], k
    assert cal.method == "paper" and cal.provenance["method"] == "paper"


def test_paper_method_on_a_short_record_says_why_it_cannot():
    short = simulate("lab", seed=0, duration_s=200)       # < the ~320 s filter settling
    with pytest.raises(gyrocal.InsufficientDataError, match=r"experiment 'east'.*NOT_SETTLED"):
        calibrate(short, method="paper")


# ------------------------------------------------------------------------------ from files

def test_manifest_gives_the_same_calibration_as_memory(lab_cal, lab_files):
    # the CSV logs hold every double exactly (%.17g), and the estimator is chunk-invariant
    cal = calibrate(lab_files, chunk_rows=777)
    for k in ANGLES:
        assert cal.misalignment_arcsec[k] == pytest.approx(lab_cal.misalignment_arcsec[k],
                                                           rel=1e-12, abs=1e-9)
    assert cal.provenance["source"]["kind"] == "manifest"
    assert all(len(i["sha256"]) == 64 for i in cal.provenance["inputs"])
    assert cal.experiments[0].file.endswith("east.csv")
    # a loaded Manifest works as well as its path
    assert calibrate(load_manifest(lab_files), chunk_rows=777).misalignment_arcsec == cal.misalignment_arcsec


def test_toml_manifest_binary_logs_and_units_give_the_same_calibration(lab, lab_cal, tmp_path):
    from gyrocal.files import Units, write_log
    units = Units(angle="deg", rate="deg/h")
    lines = ['schema = "gyrocal.session/1"', "sample_rate_hz = 100.0", "",
             "[units]", 'angle = "deg"', 'rate = "deg/h"', ""]
    for e, ext in zip(lab.experiments, ("npz", "h5", "csv")):
        write_log(tmp_path / f"{e.name}.{ext}", {"t": e.t, "dither": e.dither, "gyro": e.gyro},
                  units=units)
        lines += ["[[experiments]]", f'name = "{e.name}"', f'file = "{e.name}.{ext}"',
                  f'dither_axis = "{e.dither_axis}"', f"psi_deg = {e.psi_deg!r}",
                  "dither_amplitude_deg = 5.0", "dither_period_s = 20.0", "settle_s = 20.0", ""]
    (tmp_path / "s.toml").write_text("\n".join(lines))
    cal = calibrate(tmp_path / "s.toml", chunk_rows=5000)
    for k in ANGLES:   # the unit round trip costs ~1 ulp per sample, nothing measurable
        assert cal.misalignment_arcsec[k] == pytest.approx(lab_cal.misalignment_arcsec[k], abs=1e-6)


def test_measured_psi_is_used_when_logged(tmp_path):
    # the north experiment really sat at psi = 0.01 deg (36"): a calibration that believes the
    # nominal 0 moves m_yx by ~36"; giving psi_measured_deg restores the truth
    plan = [["east", "x", 90.0], ["north", "x", 0.01], ["azimuth", "z", 0.0]]
    s = simulate("lab", seed=0, duration_s=200, overrides={"experiments": plan})
    path = write_session(s, tmp_path)
    doc = json.loads(path.read_text())
    doc["experiments"][1]["psi_deg"] = 0.0
    (tmp_path / "nominal.json").write_text(json.dumps(doc))
    doc["experiments"][1]["psi_measured_deg"] = 0.01
    (tmp_path / "measured.json").write_text(json.dumps(doc))
    nominal = calibrate(tmp_path / "nominal.json")
    measured = calibrate(tmp_path / "measured.json")
    true = s.truth.misalignment_arcsec["yx"]
    assert abs(nominal.misalignment_arcsec["yx"] - true) > 30.0
    assert abs(measured.misalignment_arcsec["yx"] - true) <= ABS_BOUND_ARCSEC["yx"]
    assert measured.experiments[1].psi_deg == 0.0 and measured.experiments[1].psi_used_deg == 0.01


def test_timestamp_gap_in_a_log_is_reported_at_its_line(tmp_path):
    s = simulate("lab", seed=0, duration_s=60)
    path = write_session(s, tmp_path)
    east = tmp_path / "east.csv"
    lines = east.read_text().splitlines()
    del lines[4001]                          # data rows 4000 .. shift: row 4000 is now t=40.01
    east.write_text("\n".join(lines) + "\n")
    with pytest.raises(FileFormatError) as info:
        calibrate(path)
    assert info.value.line == 4002 and str(info.value).startswith(f"{east.resolve()}:4002: ")
    assert "timestamp" in info.value.problem


def test_no_dither_names_the_experiment(tmp_path):
    s = simulate("lab", seed=0, duration_s=100, overrides={"dither_amplitude_deg": 5.0})
    s.experiments[2].dither[:] = 0.0
    with pytest.raises(gyrocal.NoDitherError, match="experiment 'azimuth'"):
        calibrate(s)


def test_bad_arguments(lab):
    with pytest.raises(gyrocal.InvalidInputError, match="method"):
        calibrate(lab, method="fft")
    with pytest.raises(gyrocal.InvalidInputError, match="SimSession"):
        calibrate(42)


# ------------------------------------------------------------------------------ observability

@pytest.fixture(scope="module")
def partial():
    plan = [["east", "x", 90.0], ["north", "x", 0.0]]     # no azimuth dither
    return simulate("lab", seed=0, duration_s=100, overrides={"experiments": plan})


def test_require_all_names_what_a_partial_plan_cannot_observe(partial):
    with pytest.raises(gyrocal.UnobservableError) as info:
        calibrate(partial, require_all=True)
    msg = str(info.value)
    assert "cannot observe: m_xz, m_yz, k_z" in msg


def test_partial_plan_reports_unobservable_parameters(partial, tmp_path):
    cal = calibrate(partial)
    assert cal.unobservable == ["m_xz", "m_yz", "k_z"]
    assert math.isnan(cal.misalignment_sigma_arcsec["xz"]) and cal.scale_factor_ppm["z"] is None
    for k in ("xy", "yx", "zx", "zy"):
        assert abs(cal.misalignment_arcsec[k] - partial.truth.misalignment_arcsec[k]) <= 4 * ABS_BOUND_ARCSEC[k]
    back = Calibration.load(cal.save(tmp_path / "p.json"))
    assert back.unobservable == cal.unobservable and back.scale_factor_ppm["z"] is None
    assert math.isnan(back.misalignment_sigma_arcsec["xz"])
    doc = json.loads((tmp_path / "p.json").read_text())
    assert doc["scale_factor_ppm"]["z"] is None and doc["misalignment_sigma_arcsec"]["yz"] is None
    assert "unobservable" in cal.report()


# ------------------------------------------------------------------------------ file

def _assert_same(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_same(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _assert_same(x, y)
    elif isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray) and a.shape == b.shape and a.dtype == b.dtype
        np.testing.assert_array_equal(a, b)          # NaN == NaN here, bit-exact otherwise
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b)
    else:
        assert type(a) is type(b) and a == b, (a, b)


def test_save_load_is_lossless(lab_cal, tmp_path):
    path = lab_cal.save(tmp_path / "cal.json")
    back = Calibration.load(path)
    for name in lab_cal.__dataclass_fields__:
        if name == "experiments":
            for e1, e2 in zip(lab_cal.experiments, back.experiments):
                _assert_same(e1.to_dict(), e2.to_dict())
        else:
            _assert_same(getattr(lab_cal, name), getattr(back, name))
    assert back.to_json() == lab_cal.to_json() == path.read_text()
    # a second save of the loaded calibration is byte-identical
    assert back.save(tmp_path / "again.json").read_bytes() == path.read_bytes()


def test_file_has_the_spec_minimum_keys(lab_cal, tmp_path):
    doc = json.loads(lab_cal.save(tmp_path / "cal.json").read_text())
    assert doc["schema"] == "gyrocal.calibration/1"
    assert set(doc["misalignment_arcsec"]) == set(ANGLES) == set(doc["misalignment_sigma_arcsec"])
    assert set(doc["scale_factor_ppm"]) == {"x", "y", "z"}
    assert np.array(doc["M"]).shape == (3, 3) == np.array(doc["C"]).shape
    assert doc["bias_rad_s"] is None
    prov = doc["provenance"]
    assert prov["library_version"] == gyrocal.__version__ and prov["method"] == "ls"
    assert prov["created_utc"].endswith("Z")
    assert [e["name"] for e in doc["experiments"]] == ["east", "north", "azimuth"]
    e = doc["experiments"][0]
    for key in ("coupling", "quadrature", "coupling_std", "periods", "flags", "flag_names",
                "dither_amplitude_rad", "dither_frequency_hz", "residual"):
        assert key in e


def test_save_refuses_to_overwrite(lab_cal, tmp_path):
    path = tmp_path / "cal.json"
    path.write_text("keep")
    with pytest.raises(FileExistsError):
        lab_cal.save(path)
    assert path.read_text() == "keep"
    lab_cal.save(path, force=True)
    assert Calibration.load(path).misalignment_arcsec == lab_cal.misalignment_arcsec


def _edit(tmp_path, lab_cal, fn):
    doc = json.loads(lab_cal.to_json())
    fn(doc)
    path = tmp_path / "edited.json"
    path.write_text(json.dumps(doc, indent=2))
    return path


def test_load_rejects_bad_files_with_file_and_line(lab_cal, tmp_path):
    path = _edit(tmp_path, lab_cal, lambda d: d.update(schema="gyrocal.calibration/9"))
    with pytest.raises(FileFormatError, match=r"edited\.json:2: unsupported calibration schema "
                                              r"version 'gyrocal\.calibration/9'"):
        Calibration.load(path)
    path = _edit(tmp_path, lab_cal, lambda d: d.pop("M"))
    with pytest.raises(FileFormatError, match=r"edited\.json:1: missing key 'M'"):
        Calibration.load(path)
    path = _edit(tmp_path, lab_cal, lambda d: d["C"][1].pop())
    with pytest.raises(FileFormatError, match=r"edited\.json:\d+: 'C' must be a 3x3"):
        Calibration.load(path)
    path = _edit(tmp_path, lab_cal, lambda d: d["misalignment_arcsec"].update(zy="big"))
    text = path.read_text().splitlines()
    line = next(i for i, s in enumerate(text, 1) if '"zy": "big"' in s)
    with pytest.raises(FileFormatError, match=rf"edited\.json:{line}: 'misalignment_arcsec\.zy' must be a number"):
        Calibration.load(path)
    path.write_text('{\n  "schema": "gyrocal.calibration/1",\n  "M": [1, 2,\n')
    with pytest.raises(FileFormatError, match=r"edited\.json:4: invalid JSON"):
        Calibration.load(path)


# ------------------------------------------------------------------------------ compensator

def test_compensator_inverts_the_solved_model(lab_cal, tmp_path):
    rng = np.random.default_rng(0)
    w = rng.normal(size=(100, 3))
    meas = w @ lab_cal.M.T
    np.testing.assert_allclose(lab_cal.compensator().apply(meas), w, rtol=0, atol=1e-14)
    from gyrocal.calibration import compensator
    path = lab_cal.save(tmp_path / "c.json")
    np.testing.assert_array_equal(compensator(path).correction, lab_cal.C)
    np.testing.assert_array_equal(gyrocal.Compensator(lab_cal).correction, lab_cal.C)


def test_compensator_reduces_the_true_misalignment_error(lab, lab_cal):
    # residual cross-axis error of C_cal M_true vs the uncompensated M_true
    before = np.abs(lab.truth.M - np.diag(np.diag(lab.truth.M))).max()
    after = lab_cal.C @ lab.truth.M
    after = np.abs(after - np.diag(np.diag(after))).max()
    assert after < before / 50
    assert after * 648000 / math.pi < max(ABS_BOUND_ARCSEC.values())
