"""Issue 14, files and models: calibration files checked on read, a plausibility check on the
solved model, the manifest's saturation key, observations lost to bad samples never blamed
on the plan, hostile manifests and calibration files as exit 3 FILE:LINE, messages that
name the file and say what a path is.  Sessions come from the simulator (gyrocal.sim)."""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

import gyrocal
from gyrocal import sim
from gyrocal.cli import main
from gyrocal.files import load_manifest
from gyrocal.plausibility import ANGLE_LIMIT_ARCSEC, ImplausibleModelError
from gyrocal.sim import write_session

ARCSEC = math.pi / 648000.0


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def run_subprocess(*argv, timeout=30):
    """The command in a fresh interpreter, with a timeout (a read that never ends fails)."""
    try:
        p = subprocess.run([sys.executable, "-m", "gyrocal.cli", *map(str, argv)],
                           capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f"gyrocal {' '.join(map(str, argv))} did not finish in {timeout} s")
    return p.returncode, p.stdout, p.stderr


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    d = tmp_path_factory.mktemp("checks")
    session = sim.simulate("lab", seed=4, duration_s=100.0)
    write_session(session, d / "s", truth=True)
    assert main(["calibrate", str(d / "s" / "session.json"), "-o", str(d / "cal.json"),
                 "--quiet"]) == 0
    return d


def copy_session(lab, tmp_path):
    shutil.copytree(lab / "s", tmp_path / "s")
    return tmp_path / "s"


def edit_manifest(folder, fn):
    path = folder / "session.json"
    doc = json.loads(path.read_text())
    fn(doc)
    path.write_text(json.dumps(doc, indent=2))
    return path


def line_of(path, needle):
    for i, text in enumerate(path.read_text().splitlines(), start=1):
        if needle in text:
            return i
    raise AssertionError(needle)


# ------------------------------------------------------------------------------ item 5

def _edit_identity(d):
    d["C"] = np.eye(3).tolist()


def _edit_swap(d):
    d["M"], d["C"] = d["C"], d["M"]


def _edit_transpose(d):
    d["C"] = np.array(d["C"]).T.tolist()


def _edit_angle(d):
    d["misalignment_arcsec"]["xy"] += 10.0


def _edit_scale(d):
    d["scale_factor_ppm"]["y"] += 100.0


@pytest.mark.parametrize("edit, field, needle", [
    (_edit_identity, "C", "not the inverse"),
    (_edit_swap, "misalignment_arcsec.xy", "M and C swapped"),
    (_edit_transpose, "C", "transpose"),
    (_edit_angle, "misalignment_arcsec.xy", "contradicts 'M'"),
    (_edit_scale, "scale_factor_ppm.y", "contradicts 'M'"),
])
def test_calibration_file_is_checked_on_read(lab, tmp_path, capsys, edit, field, needle):
    doc = json.loads((lab / "cal.json").read_text())
    edit(doc)
    cal = tmp_path / "cal.json"
    cal.write_text(json.dumps(doc, indent=1))
    code, _, err = run(capsys, "apply", "--cal", cal, lab / "s" / "east.csv", "-o", tmp_path / "o.csv")
    assert code == 3, err
    m = re.search(r"cal\.json:(\d+): (.*)", err)
    assert m, err
    assert field.split(".")[0] in m.group(2) and needle in m.group(2), err
    key = field.split(".")[-1]
    assert f'"{key}"' in cal.read_text().splitlines()[int(m.group(1)) - 1], (m.group(1), err)
    assert not (tmp_path / "o.csv").exists()
    with pytest.raises(gyrocal.FileFormatError):
        gyrocal.Calibration.load(cal)


def test_a_consistent_calibration_file_still_loads(lab):
    cal = gyrocal.Calibration.load(lab / "cal.json")
    np.testing.assert_allclose(cal.C @ cal.M, np.eye(3), atol=1e-12)


# ------------------------------------------------------------------------------ item 6

def _psi_in_radians(doc):
    doc["experiments"][0]["psi_measured_deg"] = 1.5708        # as an encoder log in rad shows it


def _wrong_axis(doc):
    doc["experiments"][0]["dither_axis"] = "z"


def _wrong_psi(doc):
    doc["experiments"][0]["psi_deg"] = 0.0


def _deg_h_for_rad_s(doc):
    doc["units"]["rate"] = "deg/h"


@pytest.mark.parametrize("edit, words", [
    (_psi_in_radians, ["east", "psi_measured_deg", "radians"]),
    (_wrong_axis, ["east", "dither_axis 'x' fits", "wrong axis"]),
    (_wrong_psi, ["east", "psi 90 deg fits", "wrong psi"]),
    (_deg_h_for_rad_s, ["east", "rad/s and deg/h", "units"]),
])
def test_implausible_model_exits_3_naming_the_likely_mistake(lab, tmp_path, capsys, edit, words):
    s = copy_session(lab, tmp_path)
    manifest = edit_manifest(s, edit)
    out = tmp_path / "cal.json"
    code, _, err = run(capsys, "calibrate", manifest, "-o", out, "--quiet")
    assert code == 3, err
    assert re.search(re.escape(str(manifest)) + r":\d+: experiment 'east': implausible", err), err
    for w in words:
        assert w in err, (w, err)
    assert "--allow-implausible" in err and not out.exists()
    # the override writes what was solved, and it is as implausible as the message says
    code, _, err = run(capsys, "calibrate", manifest, "-o", out, "--quiet", "--allow-implausible")
    assert code == 0, err
    cal = gyrocal.Calibration.load(out)
    worst_angle = max(abs(v) for v in cal.misalignment_arcsec.values())
    worst_scale = max(abs(v) for v in cal.scale_factor_ppm.values() if v is not None)
    assert worst_angle > ANGLE_LIMIT_ARCSEC or worst_scale > 1e4, (worst_angle, worst_scale)


def test_angles_beyond_the_limit_are_implausible_even_with_plausible_couplings(tmp_path):
    # a real 5000" misalignment: each coupling is within 2 deg of its axis, the angle is not
    session = sim.simulate("lab", seed=1, duration_s=100.0,
                           overrides={"misalignment_arcsec.xy": "5000"})
    with pytest.raises(ImplausibleModelError, match=r"m_xy = 5\d\d\d(\.\d+)? arcsec"):
        gyrocal.calibrate(session)
    cal = gyrocal.calibrate(session, allow_implausible=True)
    assert abs(cal.misalignment_arcsec["xy"] - 5000.0) < 5.0


@pytest.mark.parametrize("scenario", sim.scenario_names())
def test_no_simulated_scenario_is_called_implausible(scenario):
    """The checks must not fire on a real (simulated) installation, ship motion included,
    with nothing about the sea declared (the simulator no longer writes disturbance_hz).

    Records of the SPEC's 600 s: on 100 s (5 dither periods, FEW_PERIODS) of undeclared
    sea_lines the ls-at-sea estimate is itself wrong far beyond its sigma (m_zx -11331" +- 47"
    for -27"), and calling that implausible is right, not a false alarm.  So the model that
    passes must also be the simulator's truth within 5 sigma."""
    session = sim.simulate(scenario, seed=0, duration_s=600.0)
    cal = gyrocal.calibrate(session)  # no raise
    assert np.all(np.isfinite(cal.C))
    truth = session.truth
    for k, v in cal.misalignment_arcsec.items():
        if cal.observable[k]:
            assert abs(v - truth.misalignment_arcsec[k]) <= 5 * cal.misalignment_sigma_arcsec[k], k
    for a, v in cal.scale_factor_ppm.items():
        if v is not None:
            assert abs(v - truth.scale_factor_ppm[a]) <= 5 * cal.scale_factor_sigma_ppm[a], a


def test_the_thresholds_are_documented():
    from gyrocal import plausibility as p
    doc = (__import__("pathlib").Path(__file__).parents[2] / "docs" / "cli.md").read_text()
    for value in (f"{p.ANGLE_LIMIT_ARCSEC:g} arcsec", f"{p.SCALE_LIMIT_PPM:g} ppm",
                  f"{p.COUPLING_NORM_TOL * 100:g} %", f"{p.DIRECTION_LIMIT_DEG:g} deg"):
        assert value in doc, value


# ------------------------------------------------------------------------------ item 7

def _spike(folder, name, row, value):
    path = folder / f"{name}.csv"
    lines = path.read_text().splitlines()
    f = lines[row].split(",")
    f[3] = value                                      # gx
    lines[row] = ",".join(f)
    path.write_text("\n".join(lines) + "\n")


def test_manifest_saturation_skips_and_counts_a_spike(lab, tmp_path, capsys):
    clean = gyrocal.Calibration.load(lab / "cal.json")
    s = copy_session(lab, tmp_path)
    _spike(s, "east", 6000, "1e5")                    # after the 20 s settle time
    manifest = edit_manifest(s, lambda d: d["experiments"][0].update(saturation=1.0))
    cal = gyrocal.calibrate(manifest)
    east = cal.experiments[0]
    assert east.n_saturated == 1 and "SATURATED" in east.flag_names
    assert cal.observable["xy"]
    # one sample of 10000 skipped: the estimate moves by far less than its sigma
    assert abs(cal.misalignment_arcsec["xy"] - clean.misalignment_arcsec["xy"]) < \
        clean.misalignment_sigma_arcsec["xy"]


def test_saturation_is_in_the_manifest_rate_units(lab, tmp_path):
    s = copy_session(lab, tmp_path)
    manifest = edit_manifest(s, lambda d: (d.update(saturation=400.0),
                                           d["experiments"][1].update(saturation=3600.0),
                                           d["units"].update(rate="deg/s")))
    man = load_manifest(manifest)
    assert man.experiments[0].saturation_rad_s == pytest.approx(400.0 * math.pi / 180)
    assert man.experiments[1].saturation_rad_s == pytest.approx(3600.0 * math.pi / 180)
    manifest = edit_manifest(s, lambda d: d.update(saturation=-1.0))
    with pytest.raises(gyrocal.FileFormatError, match=r"session\.json:\d+: .*saturation.*> 0"):
        load_manifest(manifest)


def test_an_observation_lost_to_bad_data_is_not_blamed_on_the_plan(capsys, tmp_path):
    """The east gyro's gx channel is broken (white noise of 2000 rad/s) and 7 samples are
    NaN: m_xy, which the paper's plan observes, is lost -- the report and --require-all must
    name the experiment and the samples, not the plan."""
    session = sim.simulate("lab", seed=2, duration_s=100.0)
    east = session.experiments[0]
    rng = np.random.default_rng(0)
    east.gyro[:, 0] += rng.normal(0.0, 2000.0, east.gyro.shape[0])
    east.gyro[3000:3007, 1] = np.nan
    write_session(session, tmp_path / "s")
    manifest = tmp_path / "s" / "session.json"
    cal = gyrocal.calibrate(manifest)
    assert not cal.observable["xy"]
    report = cal.report()
    assert "not observable with this plan" not in report or "m_xy" not in \
        report.split("not observable with this plan")[1].splitlines()[0]
    assert re.search(r"m_xy observable with this plan but not measured: experiment 'east' "
                     r"\(.*east\.csv\) lost 7 sample\(s\) to bad samples", report), report
    code, _, err = run(capsys, "calibrate", manifest, "-o", tmp_path / "c.json", "--require-all")
    assert code == 3 and "m_xy" in err and "lost 7 sample(s)" in err and "east" in err, err
    assert "cannot observe: m_xy" not in err


# ------------------------------------------------------------------------------ item 11

def _manifest_text(lab):
    return (lab / "s" / "session.json").read_text()


@pytest.mark.parametrize("case", ["digits400", "nested", "units_list", "experiment_list",
                                  "metadata_list", "toml_nested"])
def test_hostile_manifest_is_exit_3_file_line(lab, tmp_path, capsys, case):
    s = copy_session(lab, tmp_path)
    text = _manifest_text(lab)
    path = s / "session.json"
    if case == "digits400":
        text = re.sub(r'"sample_rate_hz": [0-9.]+', '"sample_rate_hz": 1' + "0" * 399, text)
    elif case == "nested":
        text = text.replace('"metadata": {', '"deep": ' + "[" * 5000 + "]" * 5000 + ', "metadata": {', 1)
    elif case == "units_list":
        text = text.replace('"units": {"time": "s", "angle": "rad", "rate": "rad/s"}', '"units": ["s"]')
        text = re.sub(r'"units": \{[^}]*\}', '"units": ["s"]', text, count=1)
    elif case == "experiment_list":
        doc = json.loads(text)
        doc["experiments"][1] = ["north.csv"]
        text = json.dumps(doc, indent=2)
    elif case == "metadata_list":
        doc = json.loads(text)
        doc["metadata"] = [1, 2]
        text = json.dumps(doc, indent=2)
    else:
        path = s / "session.toml"
        text = 'schema = "gyrocal.session/1"\nsample_rate_hz = 100.0\ndeep = ' + "[" * 5000 + "]" * 5000 + "\n"
    path.write_text(text)
    code, _, err = run(capsys, "calibrate", path, "-o", tmp_path / "c.json")
    assert code == 3, err
    assert re.search(re.escape(str(path)) + r":\d+: ", err), err
    assert "internal error" not in err and len(err) < 500


@pytest.mark.parametrize("case", ["solver_list", "experiment_list", "experiment_missing_key",
                                  "periods_fraction", "observable_list", "huge_int"])
def test_hostile_calibration_file_is_exit_3_file_line_field(lab, tmp_path, capsys, case):
    doc = json.loads((lab / "cal.json").read_text())
    field = None
    if case == "solver_list":
        doc["solver"]["misalignment_rad"] = [1, 2]
        field = "solver.misalignment_rad"
    elif case == "experiment_list":
        doc["experiments"][0] = [1, 2]
        field = "experiments[0]"
    elif case == "experiment_missing_key":
        del doc["experiments"][1]["coupling"]
        field = "experiments[1]"
    elif case == "periods_fraction":
        doc["experiments"][2]["periods"] = 2.7
        field = "experiments[2].periods"
    elif case == "observable_list":
        doc["observable"] = []
        field = "observable"
    path = tmp_path / "cal.json"
    text = json.dumps(doc, indent=1)
    if case == "huge_int":
        text = text.replace('"method": "ls"', '"method": "ls", "x": 1' + "0" * 5000, 1)
    path.write_text(text)
    code, _, err = run(capsys, "apply", "--cal", path, lab / "s" / "east.csv", "-o", tmp_path / "o.csv")
    assert code == 3, err
    assert re.search(r"cal\.json(:\d+)?: ", err), err
    if field:
        assert f"'{field}" in err and re.search(r"cal\.json:\d+: ", err), err
    for word in ("KeyError", "TypeError", "AttributeError", "internal error", "np.float64"):
        assert word not in err, err
    if case == "periods_fraction":
        assert "2.7" in err and "whole number" in err


# ------------------------------------------------------------------------------ item 12

def test_paths_that_are_not_regular_files_are_reported_as_what_they_are(lab, tmp_path):
    os.mkfifo(tmp_path / "fifo.json")
    (tmp_path / "dir.json").mkdir()
    for path, what in ((tmp_path / "dir.json", "is a directory"),
                       (tmp_path / "fifo.json", "is a FIFO"),
                       ("/dev/zero", "is a character device")):
        code, _, err = run_subprocess("calibrate", path, "-o", tmp_path / "c.json")
        assert code == 1 and what in err and "not found" not in err, (path, err)
        code, _, err = run_subprocess("apply", "--cal", path, lab / "s" / "east.csv",
                                      "-o", tmp_path / "o.csv")
        assert code == 1 and what in err, (path, err)
    code, _, err = run_subprocess("apply", "--cal", lab / "cal.json", tmp_path / "dir.json" / ".." / "dir.csv",
                                  "-o", tmp_path / "o.csv")
    assert code == 1 and "does not exist" in err


def test_a_log_that_is_a_directory_is_named_at_its_manifest_line(lab, tmp_path, capsys):
    s = copy_session(lab, tmp_path)
    (s / "east.csv").unlink()
    (s / "east.csv").mkdir()
    manifest = s / "session.json"
    code, _, err = run(capsys, "calibrate", manifest, "-o", tmp_path / "c.json")
    assert code == 3 and f"{manifest}:{line_of(manifest, 'east.csv')}:" in err, err
    assert "is a directory" in err and "not found" not in err


def test_two_experiments_on_one_log_name_the_manifest_and_the_log(lab, tmp_path, capsys):
    s = copy_session(lab, tmp_path)
    manifest = edit_manifest(s, lambda d: d["experiments"][1].update(file="east.csv"))
    code, _, err = run(capsys, "calibrate", manifest, "-o", tmp_path / "c.json")
    assert code == 3, err
    assert f"{manifest}:" in err and "east.csv" in err and "'east'" in err and "'north'" in err
    assert "solver_solve" not in err


def test_warnings_are_one_line_without_python_source(lab, tmp_path):
    s = copy_session(lab, tmp_path)
    manifest = edit_manifest(s, lambda d: d.update(opertor="me"))
    code, _, err = run_subprocess("calibrate", manifest, "-o", tmp_path / "c.json", "--quiet")
    assert code == 0, err
    assert "unknown manifest key 'opertor'" in err
    assert "warnings.warn" not in err and ".py:" not in err and "UserWarning" not in err, err
