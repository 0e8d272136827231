"""Session files written by gyrocal.sim.write_session (SPEC §6).

Run: PYTHONPATH=python python -m pytest tests/python/test_sim_files.py
"""
import json
import os

import numpy as np
import pytest

import gyrocal.sim as sim
from gyrocal.sim import session_files


@pytest.fixture(scope="module")
def session():
    return sim.simulate("paper2003", seed=7, duration_s=20.0)


def test_manifest_has_spec_keys(session, tmp_path):
    declared = sim.write_session(sim.simulate("paper2003", seed=7, duration_s=20.0,
                                              overrides={"declare_sea": True}), tmp_path / "decl")
    for e in json.loads(declared.read_text())["experiments"]:
        assert e["disturbance_hz"] == [1 / 8, 1 / 7, 1 / 7 - 1 / 8, 1 / 7 + 1 / 8]
    path = sim.write_session(session, tmp_path / "out")
    assert path == tmp_path / "out" / "session.json"
    m = json.loads(path.read_text())
    assert m["schema"] == "gyrocal.session/1"
    assert m["sample_rate_hz"] == 100.0
    assert m["units"] == {"time": "s", "angle": "rad", "rate": "rad/s"}
    assert [e["name"] for e in m["experiments"]] == ["east", "north", "azimuth"]
    want = [("east.csv", "x", 90.0), ("north.csv", "x", 0.0), ("azimuth.csv", "z", 0.0)]
    for e, (f, ax, psi) in zip(m["experiments"], want):
        assert set(e) == {"name", "file", "dither_axis", "psi_deg", "dither_amplitude_deg",
                          "dither_period_s", "settle_s"}   # the sea is not declared
        assert (e["file"], e["dither_axis"], e["psi_deg"]) == (f, ax, psi)
        assert (e["dither_amplitude_deg"], e["dither_period_s"], e["settle_s"]) == (5.0, 20.0, 20.0)
    md = m["metadata"]
    assert md["scenario"] == "paper2003" and md["seed"] == 7
    assert md["simulator_version"] == sim.SIM_VERSION
    assert md["params"]["misalignment_arcsec"]["xy"] == 62.0
    assert not (tmp_path / "out" / "truth.json").exists()


def test_csv_round_trip_is_exact(session, tmp_path):
    path = sim.write_session(session, tmp_path, truth=True)
    m = json.loads(path.read_text())
    for entry, e in zip(m["experiments"], session.experiments):
        f = path.parent / entry["file"]
        with open(f) as fh:
            assert fh.readline().strip() == "t,dither,dither_cmd,gx,gy,gz"
        a = np.loadtxt(f, delimiter=",", skiprows=1)
        assert a.shape == (e.t.size, 6)
        np.testing.assert_array_equal(a[:, 0], e.t)
        np.testing.assert_array_equal(a[:, 1], e.dither)
        np.testing.assert_array_equal(a[:, 2], e.dither_cmd)
        np.testing.assert_array_equal(a[:, 3:], e.gyro)
    tr = json.loads((path.parent / "truth.json").read_text())
    np.testing.assert_array_equal(np.array(tr["M"]), session.truth.M)
    assert tr["misalignment_arcsec"] == session.truth.misalignment_arcsec
    assert tr["scale_factor_ppm"] == session.truth.scale_factor_ppm
    np.testing.assert_array_equal(np.array(tr["bias_rad_s"]), session.truth.bias_rad_s)
    assert tr["arw_rad_rts"] == session.truth.arw_rad_rts > 0


def test_no_overwrite_without_flag(session, tmp_path):
    sim.write_session(session, tmp_path)
    before = (tmp_path / "east.csv").read_bytes()
    other = sim.simulate("lab", seed=1, duration_s=5.0)
    with pytest.raises(FileExistsError):
        sim.write_session(other, tmp_path)
    assert (tmp_path / "east.csv").read_bytes() == before           # untouched
    sim.write_session(other, tmp_path, overwrite=True)
    m = json.loads((tmp_path / "session.json").read_text())
    assert m["metadata"]["scenario"] == "lab"
    a = np.loadtxt(tmp_path / "east.csv", delimiter=",", skiprows=1)
    np.testing.assert_array_equal(a[:, 3:], other.experiments[0].gyro)
    # a stale log in the way also blocks a fresh write
    d = tmp_path / "stale"
    d.mkdir()
    (d / "north.csv").write_text("x\n")
    with pytest.raises(FileExistsError):
        sim.write_session(other, d)
    assert not (d / "session.json").exists()


def test_failed_write_leaves_no_partial_files(session, tmp_path, monkeypatch):
    calls = []
    real = os.replace

    def flaky(src, dst):
        calls.append(dst)
        if len(calls) == 2:
            raise OSError("disk full")
        real(src, dst)

    monkeypatch.setattr(session_files.os, "replace", flaky)
    with pytest.raises(OSError, match="disk full"):
        sim.write_session(session, tmp_path)
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == ["east.csv"]                 # finished file only; no temp, no manifest
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "east.csv", delimiter=",", skiprows=1)[:, 3:],
                                  session.experiments[0].gyro)
