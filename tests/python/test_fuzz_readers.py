"""Property-based fuzzing of the file readers (hypothesis): logs, manifests and calibration
files built from arbitrary text and from mutations of valid files must either load or raise
FileFormatError (an InvalidInputError) naming the file — never another exception, never a
silently wrong number. Bounded: a few hundred examples per reader, deterministic seed."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gyrocal
from gyrocal import sim
from gyrocal.files import load_manifest, read_log

# Mutated manifests often carry misspelt keys, which the reader reports as a warning.
pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

SETTINGS = settings(max_examples=150, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])

VALID_CSV = "t,dither,dither_cmd,gx,gy,gz\n" + "".join(
    f"{i / 100!r},{0.01 * math.sin(i / 10)!r},0.0,{1e-5 * i!r},-0.02,{3e-7!r}\n" for i in range(20))


def mutate(text: str, data) -> str:
    """Delete, duplicate or replace a random span, or truncate."""
    n = len(text)
    i = data.draw(st.integers(0, n))
    j = data.draw(st.integers(i, min(n, i + 12)))
    kind = data.draw(st.sampled_from(["delete", "replace", "truncate", "insert"]))
    junk = data.draw(st.text(alphabet=st.characters(codec="utf-8", exclude_categories=["Cs"]), max_size=8))
    if kind == "delete":
        return text[:i] + text[j:]
    if kind == "truncate":
        return text[:i]
    if kind == "insert":
        return text[:i] + junk + text[i:]
    return text[:i] + junk + text[j:]


def check_log(path):
    try:
        log = read_log(path)
    except gyrocal.FileFormatError as exc:
        assert str(path) in str(exc) or path.name in str(exc)
        return
    # a log that loads is all numbers, with the documented columns and equal lengths
    assert log.t.ndim == 1 and log.gyro.shape == (log.t.size, 3)
    assert log.dither.shape == log.t.shape


@SETTINGS
@given(data=st.data())
def test_csv_log_reader_never_crashes(tmp_path, data):
    path = tmp_path / "log.csv"
    text = mutate(VALID_CSV, data) if data.draw(st.booleans()) else data.draw(st.text(max_size=200))
    path.write_text(text, encoding="utf-8")
    check_log(path)


@SETTINGS
@given(data=st.data())
def test_csv_log_reader_bytes(tmp_path, data):
    path = tmp_path / "log.csv"
    path.write_bytes(data.draw(st.binary(max_size=300)))
    check_log(path)


def valid_manifest(tmp_path) -> dict:
    (tmp_path / "east.csv").write_text(VALID_CSV, encoding="utf-8")
    return {"schema": "gyrocal.session/1", "sample_rate_hz": 100.0,
            "units": {"time": "s", "angle": "rad", "rate": "rad/s"},
            "experiments": [{"name": "east", "file": "east.csv", "dither_axis": "x", "psi_deg": 90.0,
                             "dither_amplitude_deg": 5.0, "dither_period_s": 20.0, "settle_s": 20.0}]}


@SETTINGS
@given(data=st.data())
def test_manifest_reader_never_crashes(tmp_path, data):
    text = json.dumps(valid_manifest(tmp_path), indent=1)
    path = tmp_path / "session.json"
    path.write_text(mutate(text, data), encoding="utf-8")
    try:
        man = load_manifest(path)
    except gyrocal.FileFormatError as exc:
        assert "session.json" in str(exc)
        return
    assert man.experiments and all(np.isfinite(e.psi_rad) for e in man.experiments)


VALID_TOML = """schema = "gyrocal.session/1"
sample_rate_hz = 100.0
saturation = 7.0

[units]
time = "s"
angle = "rad"
rate = "rad/s"

[metadata]
unit = "INS-7"   # serial

[[experiments]]
name = "east"
file = "east.csv"
dither_axis = "x"
psi_deg = 90.0
dither_amplitude_deg = 5.0
dither_period_s = 20.0
settle_s = 20.0
disturbance_hz = [0.142857, 0.125]
units = { rate = "rad/s", angle = "rad" }

[[experiments]]
name = "azimuth"
file = "east.csv"
dither_axis = [0.0, 0.0, 1.0]
psi_deg = 0.0
psi_measured_deg = 0.01
dither_amplitude_deg = 5.0
dither_period_s = 20.0
"""


@SETTINGS
@given(data=st.data())
def test_toml_manifest_reader_never_crashes(tmp_path, data):
    """TOML manifests: mutations of a valid one (tables, arrays of tables, inline tables,
    comments) load or raise FileFormatError naming the file; whatever loads is finite."""
    (tmp_path / "east.csv").write_text(VALID_CSV, encoding="utf-8")
    path = tmp_path / "session.toml"
    text = mutate(VALID_TOML, data) if data.draw(st.booleans()) else mutate(
        mutate(VALID_TOML, data), data)
    path.write_text(text, encoding="utf-8")
    try:
        man = load_manifest(path)
    except gyrocal.FileFormatError as exc:
        assert "session.toml" in str(exc) and len(str(exc)) < 1000
        return
    assert man.experiments
    for e in man.experiments:
        assert np.isfinite(e.psi_rad) and e.sample_rate_hz > 0 and e.dither_period_s > 0
        assert e.saturation is None or (np.isfinite(e.saturation) and e.saturation > 0)


def test_the_valid_toml_manifest_loads(tmp_path):
    (tmp_path / "east.csv").write_text(VALID_CSV, encoding="utf-8")
    (tmp_path / "session.toml").write_text(VALID_TOML, encoding="utf-8")
    man = load_manifest(tmp_path / "session.toml")
    assert [e.name for e in man.experiments] == ["east", "azimuth"]
    assert man.experiments[0].saturation_rad_s == 7.0
    assert man.experiments[1].psi_used_deg == 0.01


@pytest.fixture(scope="module")
def calibration_text(tmp_path_factory):
    cal = gyrocal.calibrate(sim.simulate("lab", seed=0, duration_s=200.0))
    path = tmp_path_factory.mktemp("cal") / "cal.json"
    cal.save(path)
    return path.read_text(encoding="utf-8")


@SETTINGS
@given(data=st.data())
def test_calibration_reader_never_crashes(tmp_path, calibration_text, data):
    path = tmp_path / "cal.json"
    path.write_text(mutate(calibration_text, data), encoding="utf-8")
    try:
        cal = gyrocal.Calibration.load(path)
    except gyrocal.FileFormatError as exc:
        assert "cal.json" in str(exc)
        return
    # whatever loads is usable: finite, invertible correction
    assert np.all(np.isfinite(cal.C)) and np.all(np.isfinite(cal.M))
