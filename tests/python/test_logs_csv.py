"""CSV logs through pyarrow and through the pure-Python fallback: the same numbers as Python's
``float`` (the old reader) and ``numpy.loadtxt`` bit for bit, RFC 4180 quoting, the exact
``FILE:LINE`` errors from both engines, and bounded memory and messages on hostile files."""
from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from gyrocal.files import FileFormatError, iter_table, open_log_writer, read_log
from gyrocal.files._csv import arrow_csv_available

pytest.importorskip("pyarrow")

HEADER = "t,dither,gx,gy,gz"


@pytest.fixture(params=["arrow", "python"])
def engine(request, monkeypatch):
    """Run the test with pyarrow's reader and with the pure-Python fallback."""
    monkeypatch.setenv("GYROCAL_CSV_ENGINE", request.param)
    assert arrow_csv_available() == (request.param == "arrow")
    return request.param


def bits(a):
    return np.asarray(a, dtype=np.float64).view(np.int64)


def number_texts(rng, n):
    """Texts of doubles in the forms loggers write: repr, %.17g, %.6e, fixed, signs, spaces,
    leading/trailing point, subnormals, huge, inf/nan spellings."""
    mant = rng.uniform(-1, 1, n)
    expo = rng.integers(-320, 308, n)
    x = mant * 10.0 ** expo.astype(float)
    out = []
    for i, v in enumerate(x):
        k = i % 8
        if k == 0:
            out.append(repr(float(v)))
        elif k == 1:
            out.append("%.17g" % v)
        elif k == 2:
            out.append("%.6e" % v)
        elif k == 3:
            out.append("%.9f" % (v % 1000.0))
        elif k == 4:
            out.append(" +%r " % abs(float(v)))
        elif k == 5:
            out.append("%d." % (i * 7))
        elif k == 6:
            out.append(".%d" % (i * 13))
        else:
            out.append("%.25e" % v)           # more digits than a double holds: rounding
    out += ["inf", "-inf", "Infinity", "-INF", "nan", "NaN", "4.9e-324", "2.2250738585072011e-308",
            "1.7976931348623157e308", "1e400", "-0", "0.1", "5e-325"]
    return out


def test_numbers_are_bitwise_those_of_float_and_loadtxt(tmp_path, engine):
    rng = np.random.default_rng(7)
    cells = number_texts(rng, 4000)
    n = len(cells)
    rows = [f"{i * 0.01!r},{cells[(i + 1) % n]},{cells[i]},{cells[(i + 2) % n]},"
            f"{cells[(i + 3) % n]}" for i in range(n)]
    path = tmp_path / "a.csv"
    path.write_text(HEADER + "\n" + "\n".join(rows) + "\n")
    log = read_log(path)
    old = np.array([float(c) for c in cells])            # the old reader: Python's float
    np.testing.assert_array_equal(bits(log.gyro[:, 0]), bits(old))
    np.testing.assert_array_equal(bits(log.gyro[:, 1]), bits(np.roll(old, -2)))
    loadtxt = np.loadtxt(path, delimiter=",", skiprows=1)
    finite = np.isfinite(loadtxt)
    for j, col in enumerate([log.t, log.dither, log.gyro[:, 0], log.gyro[:, 1], log.gyro[:, 2]]):
        assert np.array_equal(np.isnan(col), np.isnan(loadtxt[:, j]))
        np.testing.assert_array_equal(bits(col[finite[:, j]]), bits(loadtxt[finite[:, j], j]))


def test_writer_text_reads_back_bit_exact_through_both_engines(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    x = rng.standard_normal(5000) * 10.0 ** rng.integers(-300, 300, 5000)
    x[:6] = [0.0, -0.0, np.inf, -np.inf, 5e-324, 1e308]
    for writer_engine in ("arrow", "python"):
        monkeypatch.setenv("GYROCAL_CSV_ENGINE", writer_engine)
        p = tmp_path / f"w_{writer_engine}.csv"
        with open_log_writer(p, ["gx", "gy", "gz"]) as w:
            w.write({"gx": x, "gy": x[::-1], "gz": -x})
        for reader_engine in ("arrow", "python"):
            monkeypatch.setenv("GYROCAL_CSV_ENGINE", reader_engine)
            ch = next(iter_table(p, chunk_rows=10000, required=("gx", "gy", "gz")))
            np.testing.assert_array_equal(bits(ch.numeric("gx")), bits(x))
            np.testing.assert_array_equal(bits(ch.numeric("gz")), bits(-x))


def test_rfc4180_quoting_as_pandas_writes_it(tmp_path, engine):
    # what pandas.to_csv(quoting=csv.QUOTE_NONNUMERIC) and spreadsheet exports produce
    text = ('"t","dither","gx","gy","gz","note"\n'
            '0.0,0.1,1.5,2.5,3.5,"on deck, moored"\n'
            '0.01,0.2,"4.5",5.5,6.5,"said ""hold"""\n')
    path = tmp_path / "q.csv"
    path.write_text(text)
    log = read_log(path)
    np.testing.assert_array_equal(log.gyro, [[1.5, 2.5, 3.5], [4.5, 5.5, 6.5]])
    assert list(log.extra["note"]) == ["on deck, moored", 'said "hold"']


def test_quoted_text_round_trips_through_the_writer(tmp_path, engine):
    note = ["plain", "a,b", 'q"uote', "x"]
    with open_log_writer(tmp_path / "o.csv", ["gx", "gy", "gz", "note"]) as w:
        w.write({"gx": np.arange(4.0), "gy": np.ones(4), "gz": np.zeros(4), "note": note})
    ch = next(iter_table(tmp_path / "o.csv", required=("gx", "gy", "gz")))
    got = ch.raw("note")
    got = got.to_pylist() if hasattr(got, "to_pylist") else list(got)
    assert got == note


@pytest.mark.parametrize("cell", ["1_000", "1_0.5", "\u0661\u0662", "\uff11", "1.5\u00a0", "0x10",
                                  "1d5", "--1", "1e"])
def test_python_only_number_syntax_is_refused_with_the_line(tmp_path, engine, cell):
    path = tmp_path / "bad.csv"
    path.write_text(f"{HEADER}\n0,0,1,2,3\n0.01,0,1,{cell},3\n0.02,0,1,2,3\n", encoding="utf-8")
    with pytest.raises(FileFormatError) as info:
        read_log(path)
    assert info.value.line == 3 and "column 'gy'" in info.value.problem, str(info.value)


@pytest.mark.parametrize("body,line,words", [
    ('0,0,1,2,3\n0.01,0,1,"2\n5",3\n', 3, ["quoted value"]),          # value spanning lines
    ("0,0,1,2,3\n0.01,0,1,2,3\r0.02,0,1,2,3\n", 3, ["carriage return"]),
    ("0,0,1,2,3\n   \n0.02,0,1,2,3\n", 3, ["blank line inside the data"]),
    ('0,0,1,2,3\n0.01,0,1,"2"x,3\n', 3, ["quot"]),
])
def test_structure_errors_name_the_line_in_both_engines(tmp_path, engine, body, line, words):
    path = tmp_path / "bad.csv"
    path.write_bytes((HEADER + "\n" + body).encode())
    with pytest.raises(FileFormatError) as info:
        read_log(path)
    assert info.value.line == line, str(info.value)
    for w in words:
        assert w in info.value.problem, str(info.value)


def test_old_bad_input_cases_give_the_same_errors_in_both_engines(tmp_path, engine):
    from test_files import GOOD  # the readers' documented cases (test_files.py)

    cases = [
        (GOOD.replace("0.01,0.2,4,5,6", "0.01,0.2,4,abc,6"), 3, "column 'gy': cannot read 'abc'"),
        (GOOD.replace("0.01,0.2,4,5,6", "0.01,0.2,4,,6"), 3, "empty value in column 'gy'"),
        (GOOD.replace("0.02,0.3,7,8,9", "0.02,0.3,7,8,9,10"), 4, "expected 5 fields"),
        (GOOD + "0.03,0.4,1", 5, "truncated file: the last line has 3 of 5 fields"),
        (GOOD.replace("0.01,0.2,4,5,6\n", "0.01,0.2,4,5,6\n\n"), 4, "blank line inside the data"),
        ("t,dither,gx,gy,gz\n\n\n", 4, "no data rows"),
    ]
    for text, line, words in cases:
        path = tmp_path / "bad.csv"
        path.write_text(text)
        with pytest.raises(FileFormatError) as info:
            read_log(path)
        assert info.value.line == line and words in info.value.problem, (text, str(info.value))
    path.write_text(GOOD + "  \n\n \n")                    # trailing blank lines are fine
    assert read_log(path).n == 3


def test_a_huge_bad_cell_gives_a_short_message(tmp_path, engine):
    path = tmp_path / "bad.csv"
    path.write_text(f"{HEADER}\n0,0,1,{'9' * 1000}x,3\n")
    with pytest.raises(FileFormatError) as info:
        read_log(path)
    assert info.value.line == 2 and len(str(info.value)) < 300 + len(str(path))


@pytest.fixture(scope="module")
def cal_file(tmp_path_factory):
    from gyrocal.cli import main
    d = tmp_path_factory.mktemp("hostile")
    assert main(["simulate", "--scenario", "lab", "-o", str(d / "s"), "--duration", "40"]) == 0
    assert main(["calibrate", str(d / "s" / "session.json"), "-o", str(d / "cal.json"),
                 "--quiet"]) == 0
    return d / "cal.json"


def test_a_header_of_too_many_columns_is_refused_at_line_1(tmp_path, engine):
    # 100 000 columns in 1.7 MB took 540 MB and 15 s in pyarrow before the cap
    path = tmp_path / "wide.csv"
    n = 20000
    path.write_text(HEADER + "," + ",".join(f"c{i}" for i in range(n)) + "\n"
                    + ",".join(["1"] * (n + 5)) + "\n")
    with pytest.raises(FileFormatError) as info:
        read_log(path)
    assert info.value.line == 1 and "20005 columns" in info.value.problem


def _run_apply(cal, log, out, engine_name):
    code = ("import sys\nfrom gyrocal.cli import main\n"
            f"rc = main(['apply', '--cal', {str(cal)!r}, {str(log)!r}, '-o', {str(out)!r}])\n"
            # VmHWM: this process's peak (ru_maxrss would carry the parent's across exec)
            "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
            "print(int(hwm.split()[1]) // 1024)\nsys.exit(rc)\n")
    env = dict(os.environ, GYROCAL_CSV_ENGINE=engine_name)
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                       timeout=300)
    return p.returncode, p.stderr, int(p.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("engine_name", ["arrow", "python"])
@pytest.mark.parametrize("kind", ["nul", "cr_only"])
def test_hostile_csv_is_exit_3_in_bounded_memory_with_a_short_message(tmp_path, cal_file, kind,
                                                                      engine_name):
    # 64 MB: the old reader held ~11x the file (700 MB) and printed the whole line
    path = tmp_path / "hostile.csv"
    with open(path, "wb") as fh:
        if kind == "nul":
            fh.write(b"\0" * (64 << 20))
        else:
            row = b"0.01,0.0523598775598,1.5e-05,-2.25e-06,3.125e-07\r"
            fh.write(b"t,dither,gx,gy,gz\r" + row * ((64 << 20) // len(row)))
    code, err, peak_mb = _run_apply(cal_file, path, tmp_path / "o.csv", engine_name)
    assert code == 3, err
    assert f"{path}:1:" in err and len(err) < 400, err
    assert ("CR" in err) == (kind == "cr_only")
    assert peak_mb < 300, (peak_mb, err)
    assert not (tmp_path / "o.csv").exists()


def test_apply_csv_to_csv_equals_the_old_pipeline_bitwise(tmp_path, cal_file, engine):
    """The corrected numbers are C applied to float() of the old cells, written so that they
    read back to the same doubles; the other columns are the input's text."""
    from gyrocal import Calibration
    from gyrocal.cli import main

    rng = np.random.default_rng(11)
    n = 3000
    g = rng.standard_normal((n, 3)) * 1e-3
    lines = [HEADER + ",status"] + [f"{i / 100!r},{math.sin(i)!r},{float(g[i, 0])!r},{g[i, 1]:.9e},"
                                    f"{g[i, 2]:.12f},ok{i}" for i in range(n)]
    src = tmp_path / "in.csv"
    src.write_text("\n".join(lines) + "\n")
    assert main(["apply", "--cal", str(cal_file), str(src), "-o", str(tmp_path / "o.csv")]) == 0
    cells = [ln.split(",") for ln in lines[1:]]
    x = np.array([[float(c) for c in r[2:5]] for r in cells])
    want = Calibration.load(cal_file).compensator().apply(x)
    out = [ln.split(",") for ln in (tmp_path / "o.csv").read_text().splitlines()]
    assert out[0] == HEADER.split(",") + ["status"]
    got = np.array([[float(c) for c in r[2:5]] for r in out[1:]])
    np.testing.assert_array_equal(bits(got), bits(want))
    assert [r[:2] + r[5:] for r in out[1:]] == [r[:2] + r[5:] for r in cells]


# ------------------------------------------------------------------------------ differential

from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from test_fuzz_readers import VALID_CSV, mutate  # noqa: E402  the readers' fuzz corpus


def _outcome(path, engine_name):
    os.environ["GYROCAL_CSV_ENGINE"] = engine_name
    try:
        log = read_log(path)
    except FileFormatError as err:
        return ("error", err.line, err.problem)
    finally:
        del os.environ["GYROCAL_CSV_ENGINE"]
    return ("ok", bits(log.gyro).tobytes(), bits(log.t).tobytes(),
            {k: np.asarray(v).tolist() for k, v in log.extra.items()})


@settings(max_examples=300, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(data=st.data())
def test_arrow_and_python_engines_agree_on_mutated_files(tmp_path, data):
    """Same numbers, or the same error at the same line, from both engines."""
    text = VALID_CSV.replace("dither_cmd", "note", 1)
    if data.draw(st.booleans()):
        text = text.replace(",0.0,", ',"a, ""b""",', 3)
    for _ in range(data.draw(st.integers(1, 3))):
        text = mutate(text, data)
    path = tmp_path / "m.csv"
    path.write_bytes(text.encode("utf-8", errors="surrogatepass")
                     if data.draw(st.booleans()) else text.replace("\n", "\r\n").encode())
    assert _outcome(path, "arrow") == _outcome(path, "python")


def test_without_pyarrow_csv_works_and_parquet_names_the_extra(tmp_path):
    """A platform without pyarrow wheels: CSV logs through the pure-Python engine, Parquet
    refused with the extra to install."""
    code = f"""
import sys
for m in ("pyarrow", "pyarrow.csv", "pyarrow.compute", "pyarrow.parquet"):
    sys.modules[m] = None
import numpy as np
from gyrocal.files import read_log, write_log
from gyrocal.files._csv import arrow_csv_available
assert not arrow_csv_available()
g = np.random.default_rng(1).standard_normal((5000, 3))
log = {{"t": np.arange(5000) * 0.01, "dither": np.zeros(5000), "gyro": g}}
write_log({str(tmp_path / 'a.csv')!r}, log)
assert (read_log({str(tmp_path / 'a.csv')!r}).gyro == g).all()
try:
    write_log({str(tmp_path / 'a.parquet')!r}, log)
except ImportError as err:
    print(err)
"""
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr
    assert "gyrocal[arrow]" in p.stdout
