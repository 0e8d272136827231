"""Log formats beyond CSV: Parquet and Arrow IPC in and out, HDF5 (n, 3) datasets at any path,
NPZ read lazily (damaged archives refused), the column mapping (API, manifest, CLI), ``-`` for
standard input/output, constant memory, and progress on a terminal."""
from __future__ import annotations

import io
import json
import math
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from gyrocal import Calibration
from gyrocal.cli import main
from gyrocal.files import FileFormatError, iter_log_chunks, load_manifest, read_log, write_log

pa = pytest.importorskip("pyarrow")
pq = pytest.importorskip("pyarrow.parquet")
h5py = pytest.importorskip("h5py")


def make_log(n=700, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 100.0
    return {"t": t, "dither": 0.08 * np.sin(2 * math.pi * t / 20.0),
            "gyro": rng.normal(scale=1e-4, size=(n, 3))}


@pytest.fixture(scope="module")
def cal_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("formats")
    assert main(["simulate", "--scenario", "lab", "-o", str(d / "s"), "--duration", "60",
                 "--seed", "2"]) == 0
    assert main(["calibrate", str(d / "s" / "session.json"), "-o", str(d / "cal.json"),
                 "--quiet"]) == 0
    return d / "cal.json"


def corrected(cal_file, gyro):
    return Calibration.load(cal_file).compensator().apply(np.ascontiguousarray(gyro))


@pytest.mark.parametrize("ext", ["parquet", "arrow"])
def test_parquet_and_arrow_round_trip_exactly_in_blocks(tmp_path, ext):
    log = make_log(n=1001)
    write_log(tmp_path / f"a.{ext}", log, chunk_rows=300)
    back = read_log(tmp_path / f"a.{ext}")
    np.testing.assert_array_equal(back.gyro, log["gyro"])
    np.testing.assert_array_equal(back.t, log["t"])
    chunks = list(iter_log_chunks(tmp_path / f"a.{ext}", chunk_rows=400))
    assert [c.n for c in chunks] == [400, 400, 201]
    np.testing.assert_array_equal(np.concatenate([c.gyro for c in chunks]), log["gyro"])


@pytest.mark.parametrize("src_ext,dst_ext", [("csv", "parquet"), ("parquet", "parquet"),
                                             ("arrow", "csv"), ("parquet", "arrow"),
                                             ("h5", "parquet"), ("npz", "arrow")])
def test_apply_between_formats(tmp_path, cal_file, capsys, src_ext, dst_ext):
    log = make_log()
    src, dst = tmp_path / f"in.{src_ext}", tmp_path / f"out.{dst_ext}"
    write_log(src, log)
    assert main(["apply", "--cal", str(cal_file), str(src), "-o", str(dst)]) == 0
    out = read_log(dst)
    np.testing.assert_array_equal(out.gyro, corrected(cal_file, log["gyro"]))
    np.testing.assert_array_equal(out.t, log["t"])


def test_parquet_bad_input(tmp_path):
    p = tmp_path / "a.parquet"
    pq.write_table(pa.table({"t": [0.0], "dither": [0.0], "gx": [1.0], "gy": ["x"], "gz": [1.0]}), p)
    with pytest.raises(FileFormatError, match="'gy' is not numeric"):
        read_log(p)
    pq.write_table(pa.table({"t": [0.0, 1.0], "dither": [0.0, 0.0], "gx": [1.0, None],
                             "gy": [1.0, 2.0], "gz": [1.0, 2.0]}), p)
    with pytest.raises(FileFormatError, match="'gx'.*null.*row 1"):
        read_log(p)
    (tmp_path / "b.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(FileFormatError, match="Parquet"):
        read_log(tmp_path / "b.parquet")
    (tmp_path / "c.arrow").write_bytes(b"nope")
    with pytest.raises(FileFormatError, match="Arrow IPC"):
        read_log(tmp_path / "c.arrow")


# ------------------------------------------------------------------------------ HDF5 datasets

def _imu_h5(path, log):
    with h5py.File(path, "w") as f:
        g = f.create_group("imu")
        g["gyro"] = log["gyro"]
        g["t"] = log["t"]
        g["dither"] = log["dither"]
        f["meta_temp"] = np.full(len(log["t"]), 21.5)


def test_hdf5_n3_dataset_at_a_path(tmp_path):
    log = make_log()
    p = tmp_path / "imu.h5"
    _imu_h5(p, log)
    back = read_log(p, columns={"gyro": "/imu/gyro", "t": "/imu/t", "dither": "/imu/dither"})
    np.testing.assert_array_equal(back.gyro, log["gyro"])
    np.testing.assert_array_equal(back.t, log["t"])
    np.testing.assert_array_equal(back.extra["meta_temp"], 21.5)
    with pytest.raises(FileFormatError, match="no dataset '/imu/nope'"):
        read_log(p, columns={"gyro": "/imu/nope", "t": "/imu/t", "dither": "/imu/dither"})
    with pytest.raises(FileFormatError, match=r"must have shape \(n, 3\)"):
        read_log(p, columns={"gyro": "/meta_temp", "t": "/imu/t", "dither": "/imu/dither"})


def test_apply_hdf5_gyro_dataset_options(tmp_path, cal_file):
    log = make_log()
    p = tmp_path / "imu.h5"
    _imu_h5(p, log)
    assert main(["apply", "--cal", str(cal_file), str(p), "-o", str(tmp_path / "o.h5"),
                 "--gyro-dataset", "/imu/gyro"]) == 0
    with h5py.File(tmp_path / "o.h5") as f:            # the layout is kept
        np.testing.assert_array_equal(f["imu/gyro"][:], corrected(cal_file, log["gyro"]))
        np.testing.assert_array_equal(f["meta_temp"][:], 21.5)
    assert main(["apply", "--cal", str(cal_file), str(p), "-o", str(tmp_path / "o.csv"),
                 "--gyro-dataset", "/imu/gyro"]) == 0  # flat formats get gx, gy, gz
    np.testing.assert_array_equal(read_log(tmp_path / "o.csv", required=("gx", "gy", "gz")).gyro,
                                  corrected(cal_file, log["gyro"]))


def test_calibrate_from_hdf5_imu_layout_via_manifest_columns(tmp_path):
    assert main(["simulate", "--scenario", "lab", "-o", str(tmp_path / "s"), "--duration", "60",
                 "--seed", "4"]) == 0
    doc = json.loads((tmp_path / "s" / "session.json").read_text())
    for e in doc["experiments"]:
        log = read_log(tmp_path / "s" / e["file"])
        stem = e["file"].rsplit(".", 1)[0]
        _imu_h5(tmp_path / "s" / f"{stem}.h5", {"t": log.t, "dither": log.dither, "gyro": log.gyro})
        e["file"] = f"{stem}.h5"
    doc["columns"] = {"gyro": "/imu/gyro", "t": "/imu/t", "dither": "/imu/dither"}
    (tmp_path / "s" / "h5.json").write_text(json.dumps(doc))
    assert main(["calibrate", str(tmp_path / "s" / "session.json"), "-o", str(tmp_path / "a.json"),
                 "--quiet"]) == 0
    assert main(["calibrate", str(tmp_path / "s" / "h5.json"), "-o", str(tmp_path / "b.json"),
                 "--quiet"]) == 0
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert a["misalignment_arcsec"] == b["misalignment_arcsec"] and a["M"] == b["M"]


# ------------------------------------------------------------------------------ column mapping

def _euroc_csv(path, log):
    """EuRoC's imu0/data.csv naming: timestamp [ns], w_RS_S_x.. [rad/s], a_RS_S_x.."""
    lines = ["#timestamp [ns],w_RS_S_x [rad s^-1],w_RS_S_y [rad s^-1],w_RS_S_z [rad s^-1],dith"]
    for i in range(len(log["t"])):
        g = log["gyro"][i]
        lines.append(",".join(repr(float(v)) for v in (log["t"][i], g[0], g[1], g[2], log["dither"][i])))
    path.write_text("\n".join(lines) + "\n")


EUROC = ("t=#timestamp [ns],gx=w_RS_S_x [rad s^-1],gy=w_RS_S_y [rad s^-1],"
         "gz=w_RS_S_z [rad s^-1],dither=dith")


def test_apply_with_a_column_mapping_keeps_the_loggers_names(tmp_path, cal_file):
    log = make_log()
    src = tmp_path / "data.csv"
    _euroc_csv(src, log)
    assert main(["apply", "--cal", str(cal_file), str(src), "-o", str(tmp_path / "o.csv")]) == 3
    assert main(["apply", "--cal", str(cal_file), str(src), "-o", str(tmp_path / "o.csv"),
                 "--columns", EUROC]) == 0
    head = (tmp_path / "o.csv").read_text().splitlines()[0]
    assert head == src.read_text().splitlines()[0]
    out = read_log(tmp_path / "o.csv", columns=dict(kv.split("=", 1) for kv in EUROC.split(",")))
    np.testing.assert_array_equal(out.gyro, corrected(cal_file, log["gyro"]))


def test_column_mapping_errors(tmp_path, cal_file, capsys):
    src = tmp_path / "data.csv"
    _euroc_csv(src, make_log(n=20))
    assert main(["apply", "--cal", str(cal_file), str(src), "-o", str(tmp_path / "o.csv"),
                 "--columns", "gq=x"]) == 2
    assert "unknown column 'gq'" in capsys.readouterr().err
    assert main(["apply", "--cal", str(cal_file), str(src), "-o", str(tmp_path / "o.csv"),
                 "--columns", "gx=nope,gy=w_RS_S_y [rad s^-1],gz=w_RS_S_z [rad s^-1]"]) == 3
    err = capsys.readouterr().err
    assert f"{src}:1:" in err and "nope (mapped to gx)" in err


def test_manifest_columns_key_is_checked_with_its_line(tmp_path):
    doc = {"schema": "gyrocal.session/1", "sample_rate_hz": 100.0,
           "columns": {"t": "timestamp", "gyro_x": "w"},
           "experiments": [{"name": "e", "file": "e.csv", "dither_axis": "x", "psi_deg": 0.0,
                            "dither_amplitude_deg": 5.0, "dither_period_s": 20.0}]}
    (tmp_path / "e.csv").write_text("t,dither,gx,gy,gz\n0,0,0,0,0\n")
    p = tmp_path / "m.json"
    p.write_text(json.dumps(doc, indent=2))
    with pytest.raises(FileFormatError) as info:
        load_manifest(p)
    assert info.value.line == 4 and "unknown column 'gyro_x'" in info.value.problem
    doc["columns"] = {"t": "timestamp"}
    doc["experiments"][0]["columns"] = {"gx": "w_x"}
    p.write_text(json.dumps(doc, indent=2))
    assert load_manifest(p).experiments[0].columns == {"gx": "w_x"}   # the experiment's wins


def test_calibrate_columns_option_equals_renamed_logs(tmp_path):
    assert main(["simulate", "--scenario", "lab", "-o", str(tmp_path / "s"), "--duration", "60",
                 "--seed", "6"]) == 0
    assert main(["calibrate", str(tmp_path / "s" / "session.json"), "-o", str(tmp_path / "a.json"),
                 "--quiet"]) == 0
    for f in ("east.csv", "north.csv", "azimuth.csv"):
        p = tmp_path / "s" / f
        lines = p.read_text().splitlines()
        lines[0] = lines[0].replace("gx", "wx").replace("gy", "wy").replace("gz", "wz")
        p.write_text("\n".join(lines) + "\n")
    assert main(["calibrate", str(tmp_path / "s" / "session.json"), "-o", str(tmp_path / "b.json"),
                 "--quiet", "--columns", "gx=wx,gy=wy,gz=wz"]) == 0
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert a["M"] == b["M"]


# ------------------------------------------------------------------------------ NPZ

def _npz(path, log, compressed=False):
    cols = {"t": log["t"], "dither": log["dither"], "gx": log["gyro"][:, 0],
            "gy": log["gyro"][:, 1], "gz": log["gyro"][:, 2]}
    (np.savez_compressed if compressed else np.savez)(path, **cols)


@pytest.mark.parametrize("compressed", [False, True])
def test_npz_read_in_blocks_stored_or_compressed(tmp_path, compressed):
    log = make_log(n=1001)
    _npz(tmp_path / "a.npz", log, compressed)
    chunks = list(iter_log_chunks(tmp_path / "a.npz", chunk_rows=400))
    assert [c.n for c in chunks] == [400, 400, 201]
    np.testing.assert_array_equal(np.concatenate([c.gyro for c in chunks]), log["gyro"])


def test_npz_damaged_truncated_or_npy_is_exit_3_not_internal_error(tmp_path, cal_file, capsys):
    log = make_log(n=5000)
    good = tmp_path / "good.npz"
    _npz(good, log)
    data = good.read_bytes()
    cases = {}
    cases["truncated.npz"] = data[: len(data) // 2]
    # flip a byte inside the data of the member 'gy': its CRC-32 no longer matches
    with zipfile.ZipFile(good) as zf:
        info = zf.getinfo("gy.npy")
    off = info.header_offset + 30 + len(info.filename) + len(info.extra) + 200
    cases["crc.npz"] = data[:off] + bytes([data[off] ^ 0xFF]) + data[off + 1:]
    buf = io.BytesIO()
    np.save(buf, log["gyro"])
    cases["single.npz"] = buf.getvalue()
    for name, blob in cases.items():
        p = tmp_path / name
        p.write_bytes(blob)
        code = main(["apply", "--cal", str(cal_file), str(p), "-o", str(tmp_path / f"o_{name}")])
        err = capsys.readouterr().err
        assert code == 3 and f"{p}: " in err and "internal error" not in err, (name, err)
        assert not (tmp_path / f"o_{name}").exists()


def test_npz_member_of_huge_items_is_refused_before_reading(tmp_path):
    log = make_log(n=10)
    p = tmp_path / "a.npz"
    np.savez(p, t=log["t"], dither=log["dither"], gx=log["gyro"][:, 0], gy=log["gyro"][:, 1],
             gz=log["gyro"][:, 2], note=np.array(["x" * 300] * 10))
    with pytest.raises(FileFormatError, match="1200-byte items"):
        read_log(p)


def _peak_mb(code: str) -> int:
    script = code + ("\nhwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
                     "print(int(hwm.split()[1]) // 1024)\n")
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    return int(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("ext,big,slack_mb", [("npz", 4_000_000, 60), ("parquet", 4_000_000, 60),
                                              ("csv", 4_000_000, 60)])
def test_apply_memory_does_not_grow_with_the_file(tmp_path, cal_file, ext, big, slack_mb):
    """Peak RSS of apply on ``big`` rows stays within ``slack_mb`` of that on 4e5 rows; holding
    the extra rows of five float64 columns would take 144 MB.  Both sizes
    span several read blocks and Parquet row groups, whose size bounds the memory (the Parquet
    writer's and the CSV reader's peaks vary by ~30 MB from run to run, hence 60 MB of slack)."""
    peaks = []
    for n in (400_000, big):
        src = tmp_path / f"in{n}.{ext}"
        rng = np.random.default_rng(0)
        g = rng.standard_normal((n, 3))
        write_log(src, {"t": np.arange(n) * 0.01, "dither": np.zeros(n), "gyro": g},
                  chunk_rows=1 << 18)
        del g
        peaks.append(_peak_mb(f"from gyrocal.cli import main\nassert main(['apply', '--cal', "
                              f"{str(cal_file)!r}, {str(src)!r}, '-o', "
                              f"{str(tmp_path / ('o' + str(n) + '.' + ext))!r}]) == 0"))
        src.unlink()
    assert peaks[1] < peaks[0] + slack_mb, peaks


# ------------------------------------------------------------------------------ stdin / stdout

def _cli(args, stdin=None):
    return subprocess.run([sys.executable, "-m", "gyrocal.cli"] + [str(a) for a in args],
                          input=stdin, capture_output=True, timeout=300)


def test_stdin_to_stdout_csv_and_parquet(tmp_path, cal_file):
    log = make_log()
    src = tmp_path / "in.csv"
    write_log(src, log)
    p = _cli(["apply", "--cal", cal_file, "-", "-o", "-", "--format", "csv"], src.read_bytes())
    assert p.returncode == 0, p.stderr
    assert b"wrote standard output" in p.stderr
    (tmp_path / "o.csv").write_bytes(p.stdout)
    np.testing.assert_array_equal(read_log(tmp_path / "o.csv").gyro, corrected(cal_file, log["gyro"]))
    p = _cli(["apply", "--cal", cal_file, "-", "-o", "-", "--in-format", "csv",
              "--out-format", "parquet"], src.read_bytes())
    assert p.returncode == 0, p.stderr
    np.testing.assert_array_equal(pq.read_table(pa.BufferReader(p.stdout)).column("gx").to_numpy(),
                                  corrected(cal_file, log["gyro"])[:, 0])


def test_stdin_parquet_and_arrow_stream(tmp_path, cal_file):
    log = make_log()
    write_log(tmp_path / "in.parquet", log)
    p = _cli(["apply", "--cal", cal_file, "-", "-o", tmp_path / "o.csv", "--in-format", "parquet"],
             (tmp_path / "in.parquet").read_bytes())
    assert p.returncode == 0, p.stderr
    np.testing.assert_array_equal(read_log(tmp_path / "o.csv").gyro, corrected(cal_file, log["gyro"]))
    table = pq.read_table(tmp_path / "in.parquet")
    sink = pa.BufferOutputStream()
    with pa.ipc.new_stream(sink, table.schema) as w:      # the IPC stream format, as piped
        w.write_table(table, max_chunksize=97)
    p = _cli(["apply", "--cal", cal_file, "-", "-o", tmp_path / "o.arrow", "--in-format", "arrow"],
             sink.getvalue().to_pybytes())
    assert p.returncode == 0, p.stderr
    np.testing.assert_array_equal(read_log(tmp_path / "o.arrow").gyro, corrected(cal_file, log["gyro"]))


def test_stdin_errors_name_stdin_and_write_nothing(tmp_path, cal_file):
    bad = b"t,dither,gx,gy,gz\n0,0,1,2,3\n0.01,0,1,x,3\n"
    p = _cli(["apply", "--cal", cal_file, "-", "-o", "-", "--format", "csv"], bad)
    assert p.returncode == 3 and b"<stdin>:3: column 'gy'" in p.stderr and p.stdout == b""
    p = _cli(["apply", "--cal", cal_file, "-", "-o", tmp_path / "o.csv"], bad)
    assert p.returncode == 2 and b"--format" in p.stderr


# ------------------------------------------------------------------------------ progress

class _Tty(io.StringIO):
    def isatty(self):
        return True


def test_progress_on_a_terminal_only(tmp_path, cal_file, monkeypatch, capsys):
    log = make_log(n=50_000)
    src = tmp_path / "in.csv"
    write_log(src, log)
    tty = _Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    assert main(["apply", "--cal", str(cal_file), str(src), "-o", str(tmp_path / "o.csv"),
                 "--chunk-rows", "5000"]) == 0
    assert "\rapply [" in tty.getvalue() and "/" in tty.getvalue()
    monkeypatch.undo()
    assert main(["apply", "--cal", str(cal_file), str(src), "-o", str(tmp_path / "o2.csv")]) == 0
    assert "apply [" not in capsys.readouterr().err


def test_calibrate_progress_on_a_terminal(tmp_path, monkeypatch):
    assert main(["simulate", "--scenario", "lab", "-o", str(tmp_path / "s"), "--duration", "40"]) == 0
    tty = _Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    assert main(["calibrate", str(tmp_path / "s" / "session.json"), "-o", str(tmp_path / "c.json"),
                 "--quiet"]) == 0
    text = tty.getvalue()
    assert "calibrate" in text and "3/3" in text and "azimuth" in text


def test_apply_increments_csv_keeps_the_time_text_verbatim(tmp_path, cal_file):
    doc = json.loads(cal_file.read_text())
    doc["bias_rad_s"] = [1e-5, -2e-5, 3e-6]        # so t is needed for dt
    cal = tmp_path / "bias.json"
    cal.write_text(json.dumps(doc))
    src = tmp_path / "inc.csv"
    src.write_text("t,dither,gx,gy,gz\n0.000,0,1e-4,2e-4,3e-4\n0.010,0,1e-4,2e-4,3e-4\n"
                   "0.020,0,1e-4,2e-4,3e-4\n")
    assert main(["apply", "--cal", str(cal), str(src), "-o", str(tmp_path / "o.csv"),
                 "--kind", "increment"]) == 0
    out = (tmp_path / "o.csv").read_text().splitlines()
    assert [ln.split(",")[0] for ln in out] == ["t", "0.000", "0.010", "0.020"]
