"""End-to-end tests of the ``gyrocal`` command line: simulate -> calibrate -> apply against the
simulator's truth, the exit-code contract (0 ok, 1 other, 2 usage, 3 bad input naming file and
line, nothing written), no overwrite without --force, montecarlo and demo."""
from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from gyrocal.cli import main
from gyrocal.files import read_log, write_log

DEG = math.pi / 180.0


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


def names(directory):
    return sorted(p.name for p in directory.iterdir())


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A simulated lab session written by the CLI, calibrated by the CLI."""
    d = tmp_path_factory.mktemp("cli")
    assert main(["simulate", "--scenario", "lab", "-o", str(d / "s"), "--duration", "200",
                 "--seed", "5", "--truth"]) == 0
    assert main(["calibrate", str(d / "s" / "session.json"), "-o", str(d / "cal.json"),
                 "--quiet"]) == 0
    return d


# ------------------------------------------------------------------------------ end to end

def test_simulate_writes_the_session_folder(session):
    assert names(session / "s") == ["azimuth.csv", "east.csv", "north.csv", "session.json", "truth.json"]
    doc = json.loads((session / "s" / "session.json").read_text())
    assert doc["schema"] == "gyrocal.session/1" and doc["metadata"]["seed"] == 5


def test_calibrate_prints_a_report(session, capsys):
    code, out, _ = run(capsys, "calibrate", session / "s" / "session.json", "-o",
                       session / "cal2.json", "--method", "ls")
    assert code == 0
    assert "m_xy" in out and "k_z" in out and "east" in out and "wrote" in out
    cal = json.loads((session / "cal2.json").read_text())
    truth = json.loads((session / "s" / "truth.json").read_text())
    for k, v in truth["misalignment_arcsec"].items():   # bounds: see test_calibration.py
        err = abs(cal["misalignment_arcsec"][k] - v)
        assert err < 4 * cal["misalignment_sigma_arcsec"][k] and err < (2.0 if k[0] == "z" else 1.0), k


def test_apply_corrects_to_the_truth_within_noise(session, capsys):
    src = session / "s" / "east.csv"
    before = sha(src)
    code, out, _ = run(capsys, "apply", "--cal", session / "cal.json", src, "-o", session / "east_c.csv")
    assert code == 0 and "22000 samples" in out
    assert sha(src) == before                                   # input never modified
    truth = json.loads((session / "s" / "truth.json").read_text())
    M = np.array(truth["M"])
    raw = read_log(src)
    corr = read_log(session / "east_c.csv")
    ideal = raw.gyro @ np.linalg.inv(M).T                       # corrected with the true M
    sigma = truth["arw_rad_rts"] * math.sqrt(100.0)             # white noise per sample
    err_after = np.abs(corr.gyro - ideal).max()
    err_before = np.abs(raw.gyro - ideal).max()
    assert err_after < sigma and err_after < err_before / 50, (err_after, err_before, sigma)
    # every other column is copied verbatim
    a = [line.split(",")[:3] for line in src.read_text().splitlines()]
    b = [line.split(",")[:3] for line in (session / "east_c.csv").read_text().splitlines()]
    assert a == b


def test_apply_output_units_and_binary_formats(session, capsys):
    src = session / "s" / "north.csv"
    assert run(capsys, "apply", "--cal", session / "cal.json", src, "-o", session / "n_si.csv")[0] == 0
    assert run(capsys, "apply", "--cal", session / "cal.json", src, "-o", session / "n_dh.csv",
               "--units", "deg/h", "--chunk-rows", "5000")[0] == 0
    si, dh = read_log(session / "n_si.csv"), read_log(session / "n_dh.csv")
    np.testing.assert_allclose(dh.gyro * DEG / 3600.0, si.gyro, rtol=1e-15, atol=0)
    # NPZ and HDF5 in -> same numbers out (CSV floats are exact)
    log = read_log(src)
    for ext in ("npz", "h5"):
        write_log(session / f"n.{ext}", log)
        assert run(capsys, "apply", "--cal", session / "cal.json", session / f"n.{ext}",
                   "-o", session / f"n_c.{ext}")[0] == 0
        np.testing.assert_array_equal(read_log(session / f"n_c.{ext}").gyro, si.gyro)
        np.testing.assert_array_equal(read_log(session / f"n_c.{ext}").t, si.t)
    # and CSV -> NPZ across formats
    assert run(capsys, "apply", "--cal", session / "cal.json", src, "-o", session / "x.npz")[0] == 0
    np.testing.assert_array_equal(read_log(session / "x.npz").gyro, si.gyro)


def test_apply_increments_removes_bias_times_dt(session, capsys, tmp_path):
    cal = json.loads((session / "cal.json").read_text())
    bias = [1e-5, -2e-5, 3e-5]
    cal["bias_rad_s"] = bias
    (tmp_path / "cal_b.json").write_text(json.dumps(cal))
    log = read_log(session / "s" / "azimuth.csv")
    dt = 0.01
    inc = {"t": log.t, "gyro": log.gyro * dt}
    write_log(tmp_path / "inc.csv", inc)
    code, _, err = run(capsys, "apply", "--cal", tmp_path / "cal_b.json", tmp_path / "inc.csv",
                       "-o", tmp_path / "inc_c.csv", "--kind", "increment", "--units", "arcsec")
    assert code == 0, err
    C = np.array(cal["C"])
    expect = (log.gyro * dt - np.array(bias) * dt) @ C.T / (DEG / 3600.0)
    out = read_log(tmp_path / "inc_c.csv", required=("t", "gx", "gy", "gz"))
    np.testing.assert_allclose(out.gyro, expect, rtol=1e-12, atol=1e-12)
    # a non-uniform t column is bad input (the interval is ambiguous) unless --dt is given
    text = (tmp_path / "inc.csv").read_text().splitlines()
    text[10] = text[10].replace(text[10].split(",")[0], "0.0905", 1)
    (tmp_path / "inc2.csv").write_text("\n".join(text) + "\n")
    code, _, err = run(capsys, "apply", "--cal", tmp_path / "cal_b.json", tmp_path / "inc2.csv",
                       "-o", tmp_path / "o.csv", "--kind", "increment")
    assert code == 3 and f"{tmp_path / 'inc2.csv'}:11:" in err and "--dt" in err
    assert not (tmp_path / "o.csv").exists()
    assert run(capsys, "apply", "--cal", tmp_path / "cal_b.json", tmp_path / "inc2.csv",
               "-o", tmp_path / "o.csv", "--kind", "increment", "--dt", "0.01")[0] == 0


# ------------------------------------------------------------------------------ exit code 3

def _copy_session(session, dst):
    dst.mkdir()
    for p in (session / "s").iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    return dst


def _edit_line(path, lineno, fn):
    lines = path.read_text().splitlines()
    lines[lineno - 1] = fn(lines[lineno - 1])
    path.write_text("\n".join(lines) + "\n")


def _assert_bad_input(code, err, path, line, tmp_path, before, *words):
    assert code == 3, err
    assert f"{path}:{line}: " in err, err
    for w in words:
        assert w in err, (w, err)
    assert names(tmp_path) == before          # nothing written, no temporaries left


@pytest.mark.parametrize("case", ["manifest_axis", "manifest_schema", "manifest_unit",
                                  "log_cell", "log_fields", "log_truncated", "log_header",
                                  "log_time"])
def test_calibrate_bad_input_exits_3_naming_file_and_line(session, capsys, tmp_path, case):
    d = _copy_session(session, tmp_path / "d")
    man = d / "session.json"
    east = (d / "east.csv").resolve()
    if case == "manifest_axis":
        text = man.read_text().replace('"dither_axis": "z"', '"dither_axis": "up"')
        man.write_text(text)
        path, line, words = man, 1 + text.splitlines().index('      "dither_axis": "up",'), ["'up'"]
    elif case == "manifest_schema":
        man.write_text(man.read_text().replace("gyrocal.session/1", "gyrocal.session/3"))
        path, line, words = man, 2, ["gyrocal.session/3"]
    elif case == "manifest_unit":
        text = man.read_text().replace('"angle": "rad"', '"angle": "grad"')
        man.write_text(text)
        path, line, words = man, 1 + text.splitlines().index('    "angle": "grad",'), ["grad"]
    elif case == "log_cell":
        _edit_line(east, 1234, lambda s: s.replace(",", ",1.2.3", 1))
        path, line, words = east, 1234, ["column 'dither'", "1.2.3"]
    elif case == "log_fields":
        _edit_line(east, 20000, lambda s: s + ",7")
        path, line, words = east, 20000, ["expected 6 fields"]
    elif case == "log_truncated":
        text = east.read_text()
        east.write_text(text[:len(text) - 25])
        path, line, words = east, 22001, ["truncated"]
    elif case == "log_header":
        _edit_line(east, 1, lambda s: s.replace("gy", "gyy"))
        path, line, words = east, 1, ["missing column 'gy'"]
    else:
        _edit_line(east, 9000, lambda s: "89.5" + s[s.index(","):])
        path, line, words = east, 9000, ["timestamp"]
    before = names(tmp_path)
    code, _, err = run(capsys, "calibrate", man, "-o", tmp_path / "cal.json")
    _assert_bad_input(code, err, path, line, tmp_path, before, *words)


def test_apply_bad_input_exits_3_and_writes_nothing(session, capsys, tmp_path):
    src = tmp_path / "east.csv"
    src.write_bytes((session / "s" / "east.csv").read_bytes())
    _edit_line(src, 15000, lambda s: s.replace(s.split(",")[4], "NaNx"))
    before = names(tmp_path)
    code, _, err = run(capsys, "apply", "--cal", session / "cal.json", src, "-o",
                       tmp_path / "out.csv", "--chunk-rows", "1000")
    _assert_bad_input(code, err, src, 15000, tmp_path, before, "column 'gy'")
    # a bad calibration file
    cal = tmp_path / "cal.json"
    cal.write_text((session / "cal.json").read_text().replace("gyrocal.calibration/1", "gyrocal.calibration/2"))
    before = names(tmp_path)
    code, _, err = run(capsys, "apply", "--cal", cal, session / "s" / "east.csv", "-o", tmp_path / "out.csv")
    _assert_bad_input(code, err, cal, 2, tmp_path, before, "gyrocal.calibration/2")


def test_require_all_on_a_partial_plan_exits_3(capsys, tmp_path):
    code, _, err = run(capsys, "simulate", "--scenario", "lab", "-o", tmp_path / "p", "--duration", "60",
                       "--set", 'experiments=[["east", "x", 90], ["north", "x", 0]]')
    assert code == 0, err
    code, _, err = run(capsys, "calibrate", tmp_path / "p" / "session.json", "-o", tmp_path / "c.json",
                       "--require-all")
    assert code == 3 and "cannot observe: m_xz, m_yz, k_z" in err
    assert not (tmp_path / "c.json").exists()


# ------------------------------------------------------------------------------ usage, overwrite

@pytest.mark.parametrize("argv", [
    [], ["bogus"], ["simulate", "-o", "x"], ["simulate", "--scenario", "atlantis", "-o", "x"],
    ["simulate", "--scenario", "lab", "-o", "x", "--set", "novalue"],
    ["simulate", "--scenario", "lab", "-o", "x", "--set", "warp_factor=9"],
    ["simulate", "--scenario", "lab", "-o", "x", "--set", "arw_deg_rth=lots"],
    ["simulate", "--scenario", "lab", "-o", "x", "--duration", "-5"],
    ["calibrate", "m.json"], ["calibrate", "m.json", "-o", "c.json", "--method", "fft"],
    ["apply", "in.csv", "-o", "out.csv"],
    ["apply", "--cal", "c.json", "in.csv", "-o", "out.csv", "--kind", "bogus"],
    ["apply", "--cal", "c.json", "in.csv", "-o", "out.csv", "--units", "furlong/s"],
    ["apply", "--cal", "c.json", "in.csv", "-o", "out.csv", "--kind", "increment", "--units", "deg/s"],
    ["apply", "--cal", "c.json", "in.csv", "-o", "out.dat"],
    ["montecarlo", "--scenario", "lab", "--runs", "0"],
    ["montecarlo", "--scenario", "lab", "--runs", "2", "-o", "table.txt"],
])
def test_usage_errors_exit_2(capsys, tmp_path, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    code, _, err = run(capsys, *argv)
    assert code == 2 and "error" in err
    assert names(tmp_path) == []


def test_help_exits_0(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0 and "simulate" in out and "montecarlo" in out


def test_no_overwrite_without_force(session, capsys, tmp_path):
    out = tmp_path / "s"
    assert run(capsys, "simulate", "--scenario", "lab", "-o", out, "--duration", "40")[0] == 0
    stamp = sha(out / "east.csv")
    code, _, err = run(capsys, "simulate", "--scenario", "lab", "-o", out, "--duration", "40", "--seed", "1")
    assert code == 1 and "overwrite" in err and sha(out / "east.csv") == stamp
    assert run(capsys, "simulate", "--scenario", "lab", "-o", out, "--duration", "40", "--seed", "1",
               "--force")[0] == 0
    assert sha(out / "east.csv") != stamp

    cal = tmp_path / "cal.json"
    cal.write_text("mine")
    code, _, err = run(capsys, "calibrate", session / "s" / "session.json", "-o", cal)
    assert code == 1 and "--force" in err and cal.read_text() == "mine"
    assert run(capsys, "calibrate", session / "s" / "session.json", "-o", cal, "--force", "--quiet")[0] == 0
    assert json.loads(cal.read_text())["schema"] == "gyrocal.calibration/1"

    dst = tmp_path / "o.csv"
    dst.write_text("mine")
    code, _, err = run(capsys, "apply", "--cal", cal, session / "s" / "east.csv", "-o", dst)
    assert code == 1 and dst.read_text() == "mine"
    # the input itself can never be the output, even with --force
    src = tmp_path / "in.csv"
    src.write_bytes((session / "s" / "east.csv").read_bytes())
    stamp = sha(src)
    code, _, err = run(capsys, "apply", "--cal", cal, src, "-o", src, "--force")
    assert code == 1 and "input" in err and sha(src) == stamp


def test_missing_input_exits_1(capsys, tmp_path):
    code, _, err = run(capsys, "calibrate", tmp_path / "none.json", "-o", tmp_path / "c.json")
    assert code == 1 and "none.json" in err
    code, _, err = run(capsys, "apply", "--cal", tmp_path / "none.json", tmp_path / "in.csv",
                       "-o", tmp_path / "o.csv")
    assert code == 1


# ------------------------------------------------------------------------------ montecarlo, demo

def test_montecarlo_table(capsys, tmp_path):
    code, out, err = run(capsys, "montecarlo", "--scenario", "lab", "--runs", "3", "--duration", "100",
                         "--method", "ls", "-o", tmp_path / "mc.json")
    assert code == 0, err
    assert "RMS/CRB" in out and "m_zy" in out and "3/3" in err      # table + progress bar
    doc = json.loads((tmp_path / "mc.json").read_text())
    rows = doc["rows"]
    assert [r["angle"] for r in rows] == [f"m_{k}" for k in ("xy", "xz", "yx", "yz", "zx", "zy")]
    for r in rows:
        assert r["runs"] == 3 and r["crb_arcsec"] > 0 and 0.0 <= r["coverage95"] <= 1.0
        assert r["rms_arcsec"] >= abs(r["bias_arcsec"])
        # the largest of 3 errors lies between the RMS and sqrt(3) RMS
        assert r["rms_arcsec"] <= r["max_abs_arcsec"] <= math.sqrt(3) * r["rms_arcsec"] * (1 + 1e-12)
        # RMS cannot beat the white-noise bound beyond the scatter of 3 runs (P < 1e-4)
        assert r["rms_over_crb"] > 0.05
    code, out, _ = run(capsys, "montecarlo", "--scenario", "lab", "--runs", "2", "--duration", "60",
                       "--method", "ls", "-o", tmp_path / "mc.csv", "--no-progress")
    assert code == 0
    lines = (tmp_path / "mc.csv").read_text().splitlines()
    assert lines[0].startswith("method,angle,true_arcsec") and len(lines) == 7


def test_crb_formula_matches_white_noise_least_squares():
    from gyrocal.cli.montecarlo import coupling_crb
    from gyrocal.sim import simulate
    s = simulate("lab", seed=0, duration_s=200)
    sigma = s.truth.arw_rad_rts * 10.0                                  # fs = 100 Hz
    n = 20000                                                           # 10 whole periods
    a = math.radians(5.0) * 2 * math.pi / 20.0
    assert coupling_crb(s) == pytest.approx([math.sqrt(2 * sigma**2 / (n * a * a))] * 3, rel=1e-12)


def test_demo_prints_the_table_and_plots(capsys, tmp_path):
    png = tmp_path / "demo.png"
    code, out, err = run(capsys, "demo", "--plot", png)
    assert code == 0, err
    for word in ("m_xy", "m_zy", "true", "paper", "ls 1-sigma", 'measured 63"', "62.000"):
        assert word in out, word
    row = next(line for line in out.splitlines() if line.startswith("m_xy"))
    true, paper, ls, sigma = (float(x) for x in row.split()[1:5])
    assert true == 62.0 and abs(ls - true) < 1.0 and abs(paper - true) < 2.0 and sigma > 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code, _, err = run(capsys, "demo", "--plot", png, "--duration", "100")
    assert code == 1 and "--force" in err


def test_console_entry_propagates_exit_codes(tmp_path):
    r = subprocess.run([sys.executable, "-m", "gyrocal.cli", "--version"], capture_output=True, text=True)
    assert r.returncode == 0 and r.stdout.startswith("gyrocal ")
    r = subprocess.run([sys.executable, "-m", "gyrocal.cli", "calibrate"], capture_output=True, text=True)
    assert r.returncode == 2
    bad = tmp_path / "m.json"
    bad.write_text('{"schema": "gyrocal.session/1",\n "sample_rate_hz": "fast"}\n')
    r = subprocess.run([sys.executable, "-m", "gyrocal.cli", "calibrate", str(bad), "-o",
                        str(tmp_path / "c.json")], capture_output=True, text=True)
    assert r.returncode == 3 and f"{bad}:2: " in r.stderr


def test_nan_cells_are_skipped_and_flagged_in_the_report(session, capsys, tmp_path):
    d = _copy_session(session, tmp_path / "d")
    _edit_line(d / "east.csv", 5001, lambda s: ",".join(
        "nan" if i == 3 else v for i, v in enumerate(s.split(","))))
    code, out, err = run(capsys, "calibrate", d / "session.json", "-o", tmp_path / "cal.json")
    assert code == 0, err
    east = [line for line in out.splitlines() if line.strip().startswith("east")]
    assert east and "NONFINITE" in east[0], out
    cal = json.loads((tmp_path / "cal.json").read_text())
    truth = json.loads((session / "s" / "truth.json").read_text())
    # one dropped block barely moves the estimate
    assert abs(cal["misalignment_arcsec"]["xy"] - truth["misalignment_arcsec"]["xy"]) < 1.0


def test_no_dither_exits_3_naming_the_file_and_writes_nothing(session, capsys, tmp_path):
    d = _copy_session(session, tmp_path / "d")
    north = d / "north.csv"
    lines = north.read_text().splitlines()
    north.write_text("\n".join([lines[0]] + [",".join(
        "0.0" if i == 1 else v for i, v in enumerate(l.split(","))) for l in lines[1:]]) + "\n")
    before = names(tmp_path)
    code, _, err = run(capsys, "calibrate", d / "session.json", "-o", tmp_path / "cal.json")
    assert code == 3, err
    assert "north.csv" in err and "no dither" in err, err
    assert names(tmp_path) == before


@pytest.mark.parametrize("argv", [["--help"], ["apply", "--help"], ["calibrate", "--help"],
                                  ["simulate", "--help"]])
def test_help_does_not_import_scipy(argv):
    # Start-up: the parser lists the simulator's scenarios by name (gyrocal._names) instead of
    # importing the simulator, which loads scipy (issue 11). Checked in a fresh interpreter.
    code = ("import sys\nfrom gyrocal.cli import main\ntry:\n    main(%r)\nfinally:\n"
            "    print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('scipy', 'matplotlib', 'pandas', 'h5py')))" % (argv,))
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == "[]"
    assert "usage: gyrocal" in r.stdout


def test_scenario_choices_are_the_simulators_scenarios():
    from gyrocal import _names, sim
    assert tuple(sim.scenario_names()) == _names.SCENARIO_NAMES
    for name in _names.SCENARIO_NAMES:
        sim.scenario_params(name)  # every listed name is a real scenario
    r = subprocess.run([sys.executable, "-m", "gyrocal.cli", "simulate", "--help"],
                       capture_output=True, text=True)
    assert "{" + ",".join(_names.SCENARIO_NAMES) + "}" in r.stdout
