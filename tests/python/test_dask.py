"""gyrocal.dask on a real process-based ``distributed.LocalCluster`` (loopback only, started
and stopped here) against the single-process results, bit for bit: DataFrame and Array
compensation, many sessions calibrated in parallel, a Parquet dataset corrected by
``gyrocal apply --dask``; and the one-line message when the extra is missing."""
from __future__ import annotations

import sys

import numpy as np
import pytest

dd = pytest.importorskip("dask.dataframe")
da = pytest.importorskip("dask.array")
distributed = pytest.importorskip("distributed")
pd = pytest.importorskip("pandas")
pytest.importorskip("pyarrow")

import gyrocal  # noqa: E402
from gyrocal import Calibration  # noqa: E402
from gyrocal import dask as gdask  # noqa: E402
from gyrocal.cli import main  # noqa: E402
from gyrocal.cli.apply import apply_file  # noqa: E402
from gyrocal.files import read_log, write_log  # noqa: E402


@pytest.fixture(scope="module")
def client():
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                       host="127.0.0.1", dashboard_address=None,
                                       worker_dashboard_address=None)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def sessions(tmp_path_factory):
    d = tmp_path_factory.mktemp("dask")
    for seed in (1, 2):
        assert main(["simulate", "--scenario", "lab", "-o", str(d / f"s{seed}"), "--duration",
                     "60", "--seed", str(seed)]) == 0
    assert main(["calibrate", str(d / "s1" / "session.json"), "-o", str(d / "cal.json"),
                 "--quiet"]) == 0
    return d


def _frame(n=25_000, seed=0):
    rng = np.random.default_rng(seed)
    return pd.DataFrame({"t": np.arange(n) / 100.0, "gx": rng.normal(size=n) * 1e-3,
                         "gy": rng.normal(size=n) * 1e-3, "gz": rng.normal(size=n) * 1e-3,
                         "status": ["ok"] * n})


def test_dataframe_and_array_equal_one_process_bitwise(client, sessions):
    cal = Calibration.load(sessions / "cal.json")
    pdf = _frame()
    want = cal.compensator().apply(pdf[["gx", "gy", "gz"]].to_numpy())
    got = gdask.apply_dataframe(dd.from_pandas(pdf, npartitions=7), cal).compute()
    np.testing.assert_array_equal(got[["gx", "gy", "gz"]].to_numpy(), want)
    assert got["status"].tolist() == pdf["status"].tolist()
    np.testing.assert_array_equal(got["t"].to_numpy(), pdf["t"].to_numpy())
    arr = da.from_array(pdf[["gx", "gy", "gz"]].to_numpy(), chunks=(3001, 3))
    np.testing.assert_array_equal(gdask.apply_array(arr, cal).compute(), want)
    inc = gdask.apply_array(arr, cal, kind="increment", dt=0.01, in_units="rad",
                            out_units="arcsec").compute()
    np.testing.assert_array_equal(
        inc, cal.compensator().apply_increment(pdf[["gx", "gy", "gz"]].to_numpy(), 0.01)
        / (np.pi / 648000.0))


def test_calibrate_sessions_in_parallel_equals_one_by_one(client, sessions):
    manifests = [sessions / "s1" / "session.json", sessions / "s2" / "session.json"]
    cals = gdask.calibrate_sessions(manifests, scheduler=client)
    for m, c in zip(manifests, cals):
        one = gyrocal.calibrate(m)
        np.testing.assert_array_equal(c.M, one.M)
        assert c.misalignment_arcsec == one.misalignment_arcsec


def _dataset(root, n_files=3):
    root.mkdir()
    (root / "part=a").mkdir()
    logs = []
    for i in range(n_files):
        log = {"t": np.arange(4000) / 100.0 + 40 * i, "dither": np.zeros(4000),
               "gyro": np.random.default_rng(i).normal(size=(4000, 3)) * 1e-3}
        sub = root / "part=a" if i == 0 else root
        write_log(sub / f"f{i}.parquet", log)
        logs.append(log)
    return logs


def test_apply_dask_cli_on_a_parquet_dataset_equals_one_process(client, sessions, tmp_path, capsys):
    src = tmp_path / "ds"
    _dataset(src)
    before = {p: p.read_bytes() for p in src.rglob("*.parquet")}
    out = tmp_path / "ds_corrected"
    address = client.scheduler.address
    assert address.startswith("tcp://127.0.0.1:")
    assert main(["apply", "--dask", address, "--cal", str(sessions / "cal.json"), str(src),
                 "-o", str(out)]) == 0
    assert "3 files, 12000 samples" in capsys.readouterr().out
    cal = Calibration.load(sessions / "cal.json")
    for f in before:
        rel = f.relative_to(src)
        single = tmp_path / "single" / rel
        single.parent.mkdir(parents=True, exist_ok=True)
        apply_file(f, single, cal)
        a, b = read_log(out / rel), read_log(single)
        np.testing.assert_array_equal(a.gyro, b.gyro)
        np.testing.assert_array_equal(a.t, b.t)
    assert {p: p.read_bytes() for p in src.rglob("*.parquet")} == before     # input untouched
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".")) == []
    # no overwrite without --force; with it the folder is replaced whole
    assert main(["apply", "--dask", address, "--cal", str(sessions / "cal.json"), str(src),
                 "-o", str(out)]) == 1
    assert "--force" in capsys.readouterr().err
    (out / "stale.parquet").write_bytes(b"x")
    assert main(["apply", "--dask", address, "--cal", str(sessions / "cal.json"), str(src),
                 "-o", str(out), "--force"]) == 0
    assert not (out / "stale.parquet").exists()
    # output inside the input is refused
    assert main(["apply", "--dask", address, "--cal", str(sessions / "cal.json"), str(src),
                 "-o", str(src / "sub")]) == 1


def test_a_bad_file_in_the_dataset_is_exit_3_and_writes_nothing(client, sessions, tmp_path, capsys):
    src = tmp_path / "ds"
    _dataset(src)
    (src / "f9.parquet").write_bytes(b"not parquet")
    out = tmp_path / "out"
    assert main(["apply", "--dask", client.scheduler.address, "--cal",
                 str(sessions / "cal.json"), str(src), "-o", str(out)]) == 3
    assert "f9.parquet" in capsys.readouterr().err
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["ds"]


def test_missing_extra_is_one_line_naming_it(monkeypatch, sessions, tmp_path, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)
    assert main(["apply", "--dask", "--cal", str(sessions / "cal.json"), str(tmp_path),
                 "-o", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "gyrocal[dask]" in err and "distributed" in err
