"""Tests of gyrocal.files: session manifests (JSON, TOML), logs (CSV, NPZ, HDF5), the atomic
writers, and that every bad input is a FileFormatError naming the file and the exact line."""
from __future__ import annotations

import json
import math
import os
import pickle
import warnings

import numpy as np
import pytest

import gyrocal
from gyrocal.files import (FileFormatError, Units, iter_log_chunks, iter_table, load_manifest,
                           open_log_writer, read_log, write_log)
from gyrocal.files.atomic import AtomicFile, atomic_write_text

h5py = pytest.importorskip("h5py")

DEG = math.pi / 180.0


# ------------------------------------------------------------------------------ helpers

def make_log(n=500, fs=100.0, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    dither = math.radians(5.0) * np.sin(2 * math.pi * t / 20.0)
    gyro = rng.normal(scale=1e-4, size=(n, 3))
    return {"t": t, "dither": dither, "dither_cmd": dither * 0.999, "gyro": gyro}


def write_text(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def manifest_dict(**over):
    exp = {"name": "east", "file": "east.csv", "dither_axis": "x", "psi_deg": 90.0,
           "dither_amplitude_deg": 5.0, "dither_period_s": 20.0, "settle_s": 20.0}
    exp.update(over.pop("exp", {}))
    doc = {"schema": "gyrocal.session/1", "sample_rate_hz": 100.0,
           "units": {"time": "s", "angle": "rad", "rate": "rad/s"}, "experiments": [exp]}
    doc.update(over)
    return doc


@pytest.fixture
def session_dir(tmp_path):
    write_log(tmp_path / "east.csv", make_log())
    write_log(tmp_path / "north.csv", make_log(seed=2))
    return tmp_path


def dump(path, doc):
    path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return path


def line_of(path, needle, occurrence=1):
    """1-based line of the n-th line containing needle."""
    seen = 0
    for i, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if needle in line:
            seen += 1
            if seen == occurrence:
                return i
    raise AssertionError(f"{needle!r} not in {path}")


def expect_error(path, line, *words):
    """Context: the block raises FileFormatError for path:line whose message has words."""
    class _Ctx:
        def __enter__(self):
            self.raises = pytest.raises(FileFormatError)
            self.info = self.raises.__enter__()
            return self.info

        def __exit__(self, *exc):
            ok = self.raises.__exit__(*exc)
            err = self.info.value
            assert os.fspath(err.path) == os.fspath(path)
            assert err.line == line, (err.line, line, str(err))
            prefix = f"{path}:{line}: " if line is not None else f"{path}: "
            assert str(err).startswith(prefix), str(err)
            for w in words:
                assert w in str(err), (w, str(err))
            return ok
    return _Ctx()


# ------------------------------------------------------------------------------ errors

def test_file_format_error_is_located_invalid_input_and_picklable(tmp_path):
    err = FileFormatError(tmp_path / "a.csv", 7, "bad cell")
    assert str(err) == f"{tmp_path / 'a.csv'}:7: bad cell"
    assert (err.line, err.problem) == (7, "bad cell")
    assert isinstance(err, gyrocal.InvalidInputError) and isinstance(err, ValueError)
    back = pickle.loads(pickle.dumps(err))
    assert str(back) == str(err) and back.line == 7
    assert str(FileFormatError("x.npz", None, "p")) == "x.npz: p"


# ------------------------------------------------------------------------------ manifests

def test_manifest_json_spec_example_loads_with_defaults(session_dir):
    doc = manifest_dict()
    doc["experiments"][0].pop("settle_s")
    m = load_manifest(dump(session_dir / "session.json", doc))
    assert m.schema == "gyrocal.session/1" and m.sample_rate_hz == 100.0
    e = m.experiments[0]
    assert e.file == (session_dir / "east.csv").resolve() and e.format == "csv"
    assert e.dither_axis == "x" and e.psi_deg == 90.0 and e.psi_used_deg == 90.0
    assert e.settle_s == 20.0 and e.units == Units()
    assert e.dither_amplitude_rad == pytest.approx(5 * DEG, rel=1e-15)
    assert len(m.sha256) == 64


def test_manifest_file_is_relative_to_the_manifest_not_the_cwd(session_dir, tmp_path, monkeypatch):
    sub = session_dir / "logs"
    sub.mkdir()
    write_log(sub / "e.csv", make_log())
    path = dump(session_dir / "m.json", manifest_dict(exp={"file": "logs/e.csv"}))
    monkeypatch.chdir(tmp_path.parent)
    assert load_manifest(path).experiments[0].file == (sub / "e.csv").resolve()


def test_manifest_toml_equals_json(session_dir):
    toml = """
schema = "gyrocal.session/1"
sample_rate_hz = 100.0

[units]
time = "s"
angle = "deg"
rate = "deg/h"

[metadata]
unit_serial = "INS-0042"
site = "Tianjin"

[[experiments]]
name = "east"
file = "east.csv"
dither_axis = "x"
psi_deg = 90.0
psi_measured_deg = 90.0012
dither_amplitude_deg = 5.0
dither_period_s = 20.0
settle_s = 20.0
disturbance_hz = [0.142857, 0.125]

[[experiments]]
name = "north"
file = "north.csv"
dither_axis = [1.0, 0.0, 0.0]
psi_deg = 0.0
dither_amplitude_deg = 5.0
dither_period_s = 20.0
units = { rate = "rad/s" }
"""
    m = load_manifest(write_text(session_dir / "s.toml", toml))
    east, north = m.experiments
    assert m.metadata == {"unit_serial": "INS-0042", "site": "Tianjin"}
    assert east.units == Units("s", "deg", "deg/h")
    assert east.psi_used_deg == 90.0012 and east.psi_rad == pytest.approx(math.radians(90.0012))
    assert east.disturbance_hz == (0.142857, 0.125)
    # per-experiment override replaces only the named quantity
    assert north.units == Units("s", "deg", "rad/s")
    assert north.dither_axis == (1.0, 0.0, 0.0) and north.settle_s == 20.0

    doc = manifest_dict(units={"time": "s", "angle": "deg", "rate": "deg/h"},
                        metadata={"unit_serial": "INS-0042", "site": "Tianjin"})
    doc["experiments"][0].update(psi_measured_deg=90.0012, disturbance_hz=[0.142857, 0.125])
    doc["experiments"].append({"name": "north", "file": "north.csv", "dither_axis": [1.0, 0.0, 0.0],
                               "psi_deg": 0.0, "dither_amplitude_deg": 5.0, "dither_period_s": 20.0,
                               "units": {"rate": "rad/s"}})
    mj = load_manifest(dump(session_dir / "s.json", doc))
    for a, b in zip(mj.experiments, m.experiments):
        assert a.__dict__ | {"line": 0} == b.__dict__ | {"line": 0}


def test_manifest_unit_vector_axis_is_normalised(session_dir):
    m = load_manifest(dump(session_dir / "m.json", manifest_dict(exp={"dither_axis": [0, 0.7071, 0.7071]})))
    assert np.linalg.norm(m.experiments[0].dither_axis) == pytest.approx(1.0, abs=1e-15)


def test_manifest_unknown_key_warns_with_location(session_dir):
    path = dump(session_dir / "m.json", manifest_dict(exp={"setle_s": 5.0}))
    with pytest.warns(UserWarning, match=r"m\.json:\d+: unknown manifest key 'experiments\[0\]\.setle_s'"):
        m = load_manifest(path)
    assert m.experiments[0].extra == {"setle_s": 5.0}


@pytest.mark.parametrize("case", [
    # (description, manifest changes, needle on the error line, words in the message)
    ("schema version", {"schema": "gyrocal.session/2"}, '"schema"', ["gyrocal.session/2", "version"]),
    ("foreign schema", {"schema": "other/1"}, '"schema"', ["other/1"]),
    ("sample rate", {"sample_rate_hz": -5}, '"sample_rate_hz"', ["sample_rate_hz", "> 0"]),
    ("angle unit", {"units": {"angle": "degree"}}, '"angle"', ["degree", "units.angle", "rad, deg, arcsec"]),
    ("rate unit", {"units": {"rate": "rpm"}}, '"rate"', ["rpm", "rad/s, deg/s, deg/h"]),
    ("time unit", {"units": {"time": "ms"}}, '"time"', ["ms", "time unit"]),
    ("units key", {"units": {"length": "m"}}, '"length"', ["units.length"]),
    ("dither axis", {"exp": {"dither_axis": "w"}}, '"dither_axis"', ["experiments[0].dither_axis", "'w'"]),
    ("axis not unit", {"exp": {"dither_axis": [1, 1, 0]}}, '"dither_axis"', ["unit vector"]),
    ("psi type", {"exp": {"psi_deg": "ninety"}}, '"psi_deg"', ["experiments[0].psi_deg", "number"]),
    ("period", {"exp": {"dither_period_s": 0}}, '"dither_period_s"', ["dither_period_s", "> 0"]),
    ("exp units", {"exp": {"units": {"rate": "deg/min"}}}, '"deg/min"', ["experiments[0].units.rate"]),
    ("log missing", {"exp": {"file": "nope.csv"}}, '"nope.csv"', ["nope.csv", "not found"]),
    ("log format", {"exp": {"file": "east.dat"}}, '"east.dat"', [".dat", "unknown log format"]),
    ("disturbances", {"exp": {"disturbance_hz": [0.1, 0.2, 0.3, 0.4, 0.5]}}, '"disturbance_hz"', ["at most 4"]),
    ("disturbance", {"exp": {"disturbance_hz": [0.1, -2]}}, '-2', ["[1]", "> 0 Hz"]),
])
def test_manifest_bad_value_names_file_line_and_key(session_dir, case):
    _, changes, needle, words = case
    exp = changes.pop("exp", None)
    doc = manifest_dict(**changes)
    if exp:
        doc["experiments"][0].update(exp)
    path = dump(session_dir / "m.json", doc)
    with expect_error(path, line_of(path, needle), *words):
        load_manifest(path)


@pytest.mark.parametrize("key", ["name", "file", "dither_axis", "psi_deg", "dither_amplitude_deg",
                                 "dither_period_s"])
def test_manifest_missing_experiment_key_points_at_the_experiment(session_dir, key):
    doc = manifest_dict()
    doc["experiments"][0].pop(key)
    path = dump(session_dir / "m.json", doc)
    with expect_error(path, line_of(path, '"experiments"') + 1, f"missing key 'experiments[0].{key}'"):
        load_manifest(path)


@pytest.mark.parametrize("key", ["schema", "sample_rate_hz", "experiments"])
def test_manifest_missing_top_key(session_dir, key):
    doc = manifest_dict()
    doc.pop(key)
    path = dump(session_dir / "m.json", doc)
    with expect_error(path, 1, f"missing key '{key}'"):
        load_manifest(path)


def test_manifest_json_syntax_duplicate_keys_and_names(session_dir):
    path = write_text(session_dir / "m.json", '{\n  "schema": "gyrocal.session/1",\n  "sample_rate_hz": 100.0,\n'
                      '  "experiments": [\n    {"name": "east",,}\n  ]\n}\n')
    with expect_error(path, 5, "invalid JSON"):
        load_manifest(path)
    path = write_text(session_dir / "m.json", '{\n  "schema": "gyrocal.session/1",\n  "schema": "x"\n}\n')
    with expect_error(path, 3, "duplicate key 'schema'"):
        load_manifest(path)
    doc = manifest_dict()
    doc["experiments"].append(dict(doc["experiments"][0]))
    path = dump(session_dir / "m.json", doc)
    with expect_error(path, line_of(path, '"name"', 2), "duplicate experiment name 'east'"):
        load_manifest(path)
    path = write_text(session_dir / "m.json", "")
    with expect_error(path, 1, "invalid JSON"):
        load_manifest(path)


def test_manifest_toml_errors_have_lines(session_dir):
    head = 'schema = "gyrocal.session/1"\nsample_rate_hz = 100.0\n\n'
    exp = ('[[experiments]]\nname = "east"\nfile = "east.csv"\ndither_axis = "x"\npsi_deg = 90.0\n'
           'dither_amplitude_deg = 5.0\ndither_period_s = 20.0\n')
    path = write_text(session_dir / "m.toml", head + exp + "[[experiments]]\nname = \"north\"\n"
                      "file = \"north.csv\"\ndither_axis = \"q\"\n")
    with expect_error(path, 14, "experiments[1].dither_axis", "'q'"):
        load_manifest(path)
    path = write_text(session_dir / "m.toml", head + exp.replace("psi_deg = 90.0\n", ""))
    with expect_error(path, 4, "missing key 'experiments[0].psi_deg'"):
        load_manifest(path)
    path = write_text(session_dir / "m.toml", head + exp.replace('dither_axis = "x"', "dither_axis = x"))
    with expect_error(path, 7, "invalid TOML"):
        load_manifest(path)
    path = write_text(session_dir / "m.toml", head.replace("1\"", "7\"") + exp)
    with expect_error(path, 1, "gyrocal.session/7"):
        load_manifest(path)


# ------------------------------------------------------------------------------ logs

@pytest.mark.parametrize("ext", ["csv", "npz", "h5"])
def test_log_round_trip_is_exact_in_si(tmp_path, ext):
    log = make_log()
    write_log(tmp_path / f"a.{ext}", log)
    back = read_log(tmp_path / f"a.{ext}")
    np.testing.assert_array_equal(back.t, log["t"])
    np.testing.assert_array_equal(back.dither, log["dither"])
    np.testing.assert_array_equal(back.dither_cmd, log["dither_cmd"])
    np.testing.assert_array_equal(back.gyro, log["gyro"])
    assert back.gyro.flags.c_contiguous and back.gyro.shape == (500, 3)


@pytest.mark.parametrize("ext", ["csv", "npz", "h5"])
def test_log_units_are_converted_at_the_boundary(tmp_path, ext):
    log = make_log()
    units = Units(angle="arcsec", rate="deg/h")
    write_log(tmp_path / f"a.{ext}", log, units=units)
    raw = read_log(tmp_path / f"a.{ext}")                  # read as if SI: the stored numbers
    np.testing.assert_allclose(raw.gyro, log["gyro"] / (DEG / 3600.0), rtol=1e-14)
    np.testing.assert_allclose(raw.dither, log["dither"] * 648000.0 / math.pi, rtol=1e-14)
    back = read_log(tmp_path / f"a.{ext}", units=units)
    np.testing.assert_allclose(back.gyro, log["gyro"], rtol=1e-15, atol=0)
    np.testing.assert_allclose(back.dither, log["dither"], rtol=1e-15, atol=1e-300)


def test_csv_any_column_order_optional_dither_cmd_and_extra_columns(tmp_path):
    path = write_text(tmp_path / "a.csv", "gz,temp,t,gx,dither,gy,status\n"
                      "3,25.5,0.0,1,0.1,2,ok\n6,25.6,0.01,4,0.2,5,ok\n")
    log = read_log(path)
    np.testing.assert_array_equal(log.gyro, [[1, 2, 3], [4, 5, 6]])
    np.testing.assert_array_equal(log.t, [0.0, 0.01])
    assert log.dither_cmd is None
    np.testing.assert_array_equal(log.extra["temp"], [25.5, 25.6])
    assert list(log.extra["status"]) == ["ok", "ok"]


def test_csv_accepts_crlf_bom_and_missing_final_newline(tmp_path):
    path = tmp_path / "a.csv"
    path.write_bytes(b"\xef\xbb\xbft,dither,gx,gy,gz\r\n0,0,1,2,3\r\n0.01,0,4,5,6")
    np.testing.assert_array_equal(read_log(path).gyro, [[1, 2, 3], [4, 5, 6]])


GOOD = "t,dither,gx,gy,gz\n0.00,0.1,1,2,3\n0.01,0.2,4,5,6\n0.02,0.3,7,8,9\n"


@pytest.mark.parametrize("text,line,words", [
    ("", 1, ["empty file"]),
    ("\n0,0,1,2,3\n", 1, ["empty header"]),
    ("t,dither,gx,gy\n0,0,1,2\n", 1, ["missing column 'gz'", "have: t, dither, gx, gy"]),
    ("t,dither,gx,gx,gz\n0,0,1,2,3\n", 1, ["duplicate column 'gx'"]),
    ("0,0.1,1,2,3\n0.01,0.2,4,5,6\n", 1, ["header row"]),
    ("t;dither;gx;gy;gz\n0;0;1;2;3\n", 1, ["commas"]),
    ("t,dither,gx,gy,gz\n", 2, ["no data rows"]),
    ("t,dither,gx,gy,gz\n\n\n", 4, ["no data rows"]),
    (GOOD.replace("0.01,0.2,4,5,6", "0.01,0.2,4,abc,6"), 3, ["column 'gy'", "'abc'"]),
    (GOOD.replace("0.01,0.2,4,5,6", "0.01,0.2,4,,6"), 3, ["empty value in column 'gy'"]),
    (GOOD.replace("0.02,0.3,7,8,9", "0.02,0.3,7,8,9,10"), 4, ["expected 5 fields", "found 6"]),
    (GOOD.replace("0.01,0.2,4,5,6", "0.01,0.2,4"), 3, ["expected 5 fields", "found 3"]),
    (GOOD + "0.03,0.4,1", 5, ["truncated", "3 of 5"]),
    (GOOD.replace("0.01,0.2,4,5,6\n", "0.01,0.2,4,5,6\n\n"), 4, ["blank line"]),
])
def test_csv_bad_input_names_the_exact_line(tmp_path, text, line, words):
    path = write_text(tmp_path / "bad.csv", text)
    with expect_error(path, line, *words):
        read_log(path)


def test_csv_not_utf8_names_the_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_bytes(GOOD.encode() + b"0.03,0.4,\xff\xfe,1,2\n")
    with expect_error(path, 5, "UTF-8"):
        read_log(path)


def test_csv_trailing_blank_lines_are_fine(tmp_path):
    assert read_log(write_text(tmp_path / "a.csv", GOOD + "\n\n")).n == 3


def test_csv_chunked_reader_blocks_and_lines(tmp_path):
    log = make_log(n=1003)
    write_log(tmp_path / "a.csv", log)
    chunks = list(iter_log_chunks(tmp_path / "a.csv", chunk_rows=250))
    assert [c.n for c in chunks] == [250, 250, 250, 250, 3]
    assert [c.start for c in chunks] == [0, 250, 500, 750, 1000]
    assert [c.first_line for c in chunks] == [2, 252, 502, 752, 1002]
    np.testing.assert_array_equal(np.concatenate([c.gyro for c in chunks]), log["gyro"])
    np.testing.assert_array_equal(np.concatenate([c.t for c in chunks]), log["t"])


def test_csv_error_in_a_late_block_is_raised_there_with_its_line(tmp_path):
    # 3 MB: more than one of the reader's 1 MiB blocks, so the first rows stream out
    log = make_log(n=50000)
    path = tmp_path / "a.csv"
    write_log(path, log)
    lines = path.read_text().splitlines()
    lines[40001] = lines[40001].replace(",", ",x", 1)    # file line 40002 = data row 40000
    path.write_text("\n".join(lines) + "\n")
    it = iter_log_chunks(path, chunk_rows=3000)
    assert next(it).n == 3000 and next(it).n == 3000     # the first blocks stream out fine
    with expect_error(path, 40002, "column 'dither'"):
        for _ in it:
            pass


@pytest.mark.parametrize("ext", ["npz", "h5"])
def test_binary_chunked_reader(tmp_path, ext):
    log = make_log(n=1001)
    write_log(tmp_path / f"a.{ext}", log)
    chunks = list(iter_log_chunks(tmp_path / f"a.{ext}", chunk_rows=400))
    assert [c.n for c in chunks] == [400, 400, 201] and chunks[1].first_line is None
    np.testing.assert_array_equal(np.concatenate([c.gyro for c in chunks]), log["gyro"])


def _npz(path, **arrays):
    np.savez(path, **arrays)
    return path


def test_npz_bad_input(tmp_path):
    n = 10
    ok = {k: np.zeros(n) for k in ("t", "dither", "gx", "gy", "gz")}
    p = _npz(tmp_path / "a.npz", **{k: v for k, v in ok.items() if k != "gy"})
    with expect_error(p, None, "missing column 'gy'"):
        read_log(p)
    p = _npz(tmp_path / "b.npz", **(ok | {"gz": np.zeros(n - 1)}))
    with expect_error(p, None, "'gz' has 9 rows"):
        read_log(p)
    p = _npz(tmp_path / "c.npz", **(ok | {"gx": np.zeros((n, 3))}))
    with expect_error(p, None, "'gx' must be 1-D"):
        read_log(p)
    p = _npz(tmp_path / "d.npz", **(ok | {"t": np.array(["a"] * n)}))
    with expect_error(p, None, "'t' is not numeric"):
        read_log(p)
    p = _npz(tmp_path / "e.npz", **{k: np.zeros(0) for k in ok})
    with expect_error(p, None, "no data rows"):
        read_log(p)
    p = write_text(tmp_path / "f.npz", "not a zip")
    with expect_error(p, None, "NPZ"):
        read_log(p)


def test_hdf5_bad_input(tmp_path):
    p = tmp_path / "a.h5"
    with h5py.File(p, "w") as f:
        for k in ("t", "dither", "gx", "gy"):
            f[k] = np.zeros(5)
    with expect_error(p, None, "missing column 'gz'"):
        read_log(p)
    p = write_text(tmp_path / "b.h5", "not hdf5")
    with expect_error(p, None, "HDF5"):
        read_log(p)


def test_missing_log_is_an_os_error_not_a_format_error(tmp_path):
    for ext in ("csv", "npz", "h5"):
        with pytest.raises(FileNotFoundError):
            read_log(tmp_path / f"none.{ext}")


# ------------------------------------------------------------------------------ writers

def _only(tmp_path):
    return sorted(p.name for p in tmp_path.iterdir())


@pytest.mark.parametrize("ext", ["csv", "npz", "h5"])
def test_writer_failure_leaves_nothing(tmp_path, ext):
    target = tmp_path / f"out.{ext}"
    with pytest.raises(RuntimeError):
        with open_log_writer(target, ["t", "gx", "gy", "gz"]) as w:
            w.write({k: np.arange(5.0) for k in ("t", "gx", "gy", "gz")})
            raise RuntimeError("disk on fire")
    assert _only(tmp_path) == []


def test_writer_interrupt_leaves_existing_output_untouched(tmp_path):
    target = write_text(tmp_path / "out.csv", "precious\n")
    with pytest.raises(KeyboardInterrupt):
        with open_log_writer(target, ["gx", "gy", "gz"], force=True) as w:
            w.write({k: np.arange(3.0) for k in ("gx", "gy", "gz")})
            raise KeyboardInterrupt
    assert target.read_text() == "precious\n" and _only(tmp_path) == ["out.csv"]


def test_writer_is_invisible_until_commit(tmp_path):
    target = tmp_path / "out.csv"
    w = open_log_writer(target, ["gx", "gy", "gz"])
    w.write({k: np.arange(3.0) for k in ("gx", "gy", "gz")})
    assert not target.exists()
    w.commit()
    lines = target.read_text().splitlines()
    assert lines[0] == "gx,gy,gz"        # numbers in shortest round-trip text ("1" or "1.0")
    assert [[float(c) for c in ln.split(",")] for ln in lines[1:]] == [[0.0] * 3, [1.0] * 3, [2.0] * 3]
    assert _only(tmp_path) == ["out.csv"]
    # permissions as a plain open() would give them, not mkstemp's 0600
    (tmp_path / "plain").write_text("")
    assert target.stat().st_mode & 0o777 == (tmp_path / "plain").stat().st_mode & 0o777


@pytest.mark.parametrize("ext", ["csv", "npz", "h5"])
def test_no_overwrite_without_force(tmp_path, ext):
    target = tmp_path / f"out.{ext}"
    target.write_bytes(b"old")
    with pytest.raises(FileExistsError, match="--force"):
        write_log(target, make_log())
    assert target.read_bytes() == b"old" and _only(tmp_path) == [f"out.{ext}"]
    write_log(target, make_log(), force=True)
    np.testing.assert_array_equal(read_log(target).gyro, make_log()["gyro"])
    assert _only(tmp_path) == [f"out.{ext}"]


def test_atomic_file_text_and_bad_target(tmp_path):
    atomic_write_text(tmp_path / "a.txt", "hello\n")
    assert (tmp_path / "a.txt").read_text() == "hello\n"
    with pytest.raises(FileNotFoundError):
        AtomicFile(tmp_path / "no" / "dir.txt")
    with pytest.raises(IsADirectoryError):
        AtomicFile(tmp_path)
    assert _only(tmp_path) == ["a.txt"]


def test_csv_writer_floats_read_back_bit_exact(tmp_path):
    x = np.array([0.1, 1 / 3, -2.5e-300, 1e300, 5e-324, np.nan, np.inf, -0.0])
    with open_log_writer(tmp_path / "a.csv", ["gx", "gy", "gz"]) as w:
        w.write({"gx": x, "gy": x[::-1], "gz": list(map(str, range(8)))})
    chunk = next(iter_table(tmp_path / "a.csv", required=("gx",)))
    np.testing.assert_array_equal(chunk.numeric("gx"), x)
    assert np.signbit(chunk.numeric("gx")[-1])


def test_manifest_load_does_not_touch_inputs(session_dir):
    path = dump(session_dir / "m.json", manifest_dict())
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in session_dir.iterdir()}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load_manifest(path)
        read_log(session_dir / "east.csv")
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in session_dir.iterdir()}
    assert before == after
