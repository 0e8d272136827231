"""The firmware calibration image: the pure-Python codec (gyrocal.files.calibration_image)
and the C codec (through the bindings) write the same bytes and read each other's images,
reject the same corruptions with the same kind, and `gyrocal export` round-trips JSON ->
image -> JSON -> image and writes a C header that compiles and holds the exact values."""
from __future__ import annotations

import dataclasses
import json
import math
import shutil
import struct
import subprocess
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import gyrocal
from gyrocal import _core
from gyrocal.calibration import Calibration, calibrate
from gyrocal.cli import main
from gyrocal.files import calibration_image as ci
from gyrocal.files.calibration_file import read_calibration_file
from gyrocal.sim import simulate

ANGLES = ("xy", "xz", "yx", "yz", "zx", "zy")


@pytest.fixture(scope="module")
def full_cal():
    return calibrate(simulate("lab", seed=5, duration_s=100))


@pytest.fixture(scope="module")
def partial_cal():
    plan = [["east", "x", 90.0], ["north", "x", 0.0]]  # no azimuth dither: m_xz, m_yz, k_z
    return calibrate(simulate("lab", seed=1, duration_s=100, overrides={"experiments": plan}))


@pytest.fixture(scope="module", params=["full", "partial"])
def cal(request, full_cal, partial_cal):
    return full_cal if request.param == "full" else partial_cal


def c_write(img: ci.CalibrationImage) -> bytes:
    return _core.calibration_image_write(dataclasses.asdict(img))


def bits(a) -> bytes:
    return np.ascontiguousarray(np.asarray(a, dtype=np.float64)).tobytes()


def test_python_and_c_write_the_same_bytes(cal):
    img = ci.image_from_document(cal.to_dict())
    py = ci.pack_image(img)
    assert len(py) == ci.IMAGE_SIZE == _core.CALIBRATION_IMAGE_SIZE
    assert c_write(img) == py
    img.bias_rad_s = np.array([1e-6, -2e-7, 3e-8])
    assert c_write(img) == ci.pack_image(img)


def test_layout_fields_at_their_documented_offsets(cal):
    img = ci.image_from_document(cal.to_dict())
    data = ci.pack_image(img)
    assert data[:8] == b"GYROCAL\x1a" and data[8:12] == b"\x01\x00\xff\xfe"
    assert struct.unpack_from("<I", data, 12)[0] == 480
    assert struct.unpack_from("<9d", data, 24) == tuple(np.asarray(cal.M).reshape(9))
    assert struct.unpack_from("<9d", data, 96) == tuple(np.asarray(cal.C).reshape(9))
    m = struct.unpack_from("<6d", data, 192)
    for p, k in enumerate(ANGLES):
        assert m[p] == cal.solver["misalignment_rad"][k]
    k = struct.unpack_from("<3d", data, 288)
    for i, a in enumerate("xyz"):
        assert (cal.scale_factor_ppm[a] is None) == math.isnan(k[i])
    assert struct.unpack_from("<I", data, 476)[0] == zlib.crc32(data[:476])
    created = struct.unpack_from("<q", data, 336)[0]
    assert ci._utc_text(created) == cal.provenance["created_utc"]


def test_each_codec_reads_the_other(cal):
    img = ci.image_from_document(cal.to_dict())
    data = c_write(img)
    back_py = ci.unpack_image(data)
    back_c = _core.calibration_image_read(ci.pack_image(img))
    for name in ("M", "C", "bias_rad_s", "misalignment_rad", "misalignment_std_rad",
                 "scale_factor", "scale_factor_std"):
        assert bits(getattr(back_py, name)) == bits(getattr(img, name)), name
        assert bits(back_c[name]) == bits(getattr(img, name)), name
    assert back_py.observable == back_c["observable"] == img.observable
    assert back_py.created_unix_us == back_c["created_unix_us"] == img.created_unix_us
    assert back_py.source == back_c["source"].decode() == img.source


def test_image_holds_what_the_calibration_says(partial_cal):
    img = ci.image_from_document(partial_cal.to_dict())
    assert img.observable == 0b011110101 and np.isnan(img.scale_factor[2])
    assert np.isnan(img.misalignment_std_rad[1]) and img.misalignment_rad[1] == 0.0
    assert np.all(np.isnan(img.bias_rad_s))
    assert img.source.startswith(f"gyrocal {gyrocal.__version__} ls sim lab seed 1")


def _corruptions(data: bytes):
    def edit(offset, new):
        b = bytearray(data)
        b[offset:offset + len(new)] = new
        return bytes(b)

    def restamp(b):
        return b[:476] + struct.pack("<I", zlib.crc32(b[:476]))

    m = struct.unpack_from("<9d", data, 24)
    c01 = struct.unpack_from("<d", data, 104)[0]
    yield "size", data[:-1]
    yield "size", data + b"\0"
    yield "size", data[:10]
    yield "magic", edit(0, b"GYROCAM")
    yield "byte_order", restamp(edit(10, b"\xfe\xff"))
    yield "version", restamp(edit(8, b"\x02\x00"))
    yield "crc", edit(200, bytes([data[200] ^ 1]))
    yield "matrix", restamp(edit(24, struct.pack("<d", math.nan)))
    yield "matrix", restamp(edit(48, struct.pack("<3d", *m[0:3])))
    yield "not_inverse", restamp(edit(104, struct.pack("<d", c01 + 1e-6)))
    yield "field", restamp(edit(192, struct.pack("<d", 1e-3)))
    yield "field", restamp(edit(472, b"\x01"))
    yield "field", restamp(edit(344, b"x" * 128))
    yield "field", restamp(edit(168, struct.pack("<d", 1e-6)))


def test_both_codecs_reject_each_corruption_with_its_kind(full_cal):
    data = ci.pack_image(ci.image_from_document(full_cal.to_dict()))
    for kind, bad in _corruptions(data):
        with pytest.raises(ci.CalibrationImageError) as py_err:
            ci.unpack_image(bad, "x.bin")
        with pytest.raises(ci.CalibrationImageError) as c_err:
            _core.calibration_image_read(bad)
        assert py_err.value.kind == c_err.value.kind == kind
        assert py_err.value.path == "x.bin" and py_err.value.line is None
        # the same words: the C message is "gyrocal_calibration_image_read: " + problem
        assert str(c_err.value).endswith(py_err.value.problem), (kind, str(c_err.value))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(edits=st.lists(st.tuples(st.integers(0, 479), st.integers(0, 255)), min_size=1, max_size=4),
       fix_crc=st.booleans())
def test_codecs_agree_on_any_mutated_image(full_cal, edits, fix_crc):
    b = bytearray(ci.pack_image(ci.image_from_document(full_cal.to_dict())))
    for off, val in edits:
        b[off] = val
    if fix_crc:
        b[476:480] = struct.pack("<I", zlib.crc32(bytes(b[:476])))
    data = bytes(b)
    try:
        py = ci.unpack_image(data)
        py_kind = None
    except ci.CalibrationImageError as e:
        py_kind = e.kind
    try:
        c = _core.calibration_image_read(data)
        c_kind = None
    except ci.CalibrationImageError as e:
        c_kind = e.kind
    if py_kind == "field" and c_kind is None:  # only Python checks that the source is UTF-8
        with pytest.raises(UnicodeDecodeError):
            c["source"].decode("utf-8")
        return
    assert py_kind == c_kind
    if py_kind is None:
        assert ci.pack_image(py) == data and c_write(py) == data


def test_source_text_is_cut_on_a_character_boundary():
    doc = {"provenance": {"image_source": "é" * 100}}
    text = ci.source_text(doc)
    assert len(text.encode()) == 126 and text == "é" * 63


# ------------------------------------------------------------------ gyrocal export

def test_export_round_trips_json_image_json_image(cal, tmp_path, capsys):
    js = tmp_path / "cal.json"
    cal.save(js)
    assert main(["export", str(js), "-o", str(tmp_path / "cal.bin")]) == 0
    assert main(["export", str(tmp_path / "cal.bin"), "-o", str(tmp_path / "back.json")]) == 0
    assert main(["export", str(tmp_path / "back.json"), "-o", str(tmp_path / "again.bin")]) == 0
    assert main(["export", str(tmp_path / "cal.bin"), "-o", str(tmp_path / "copy.img")]) == 0
    first = (tmp_path / "cal.bin").read_bytes()
    assert (tmp_path / "again.bin").read_bytes() == first
    assert (tmp_path / "copy.img").read_bytes() == first
    back = Calibration.load(tmp_path / "back.json")
    assert bits(back.M) == bits(cal.M) and bits(back.C) == bits(cal.C)
    assert back.observable == cal.observable
    for k in ANGLES:
        assert math.isclose(back.misalignment_arcsec[k], cal.misalignment_arcsec[k],
                            rel_tol=1e-15, abs_tol=1e-12)
        assert back.solver["misalignment_rad"][k] == cal.solver["misalignment_rad"][k]
    for a in "xyz":
        assert (back.scale_factor_ppm[a] is None) == (cal.scale_factor_ppm[a] is None)
    assert back.bias_rad_s is None
    assert back.provenance["created_utc"] == cal.provenance["created_utc"]
    assert back.provenance["source"]["kind"] == "calibration_image"
    np.testing.assert_array_equal(back.compensator().apply(np.eye(3)), cal.compensator().apply(np.eye(3)))
    read_calibration_file(tmp_path / "back.json")  # the file-level checks pass


HEADER_PROBE = r"""
#include <stdio.h>
#include "cal.h"
int main(void) {
    int i;
    for (i = 0; i < 9; ++i) printf("%a %a\n", gyrocal_cal_M[i], gyrocal_cal_C[i]);
    for (i = 0; i < 6; ++i) printf("%a %a\n", gyrocal_cal_misalignment_rad[i], gyrocal_cal_misalignment_std_rad[i]);
    for (i = 0; i < 3; ++i) printf("%a %a %a\n", gyrocal_cal_scale_factor[i], gyrocal_cal_scale_factor_std[i], gyrocal_cal_bias_rad_s[i]);
    printf("%x %lld %s\n", GYROCAL_CAL_OBSERVABLE, GYROCAL_CAL_CREATED_UNIX_US, GYROCAL_CAL_SOURCE);
    for (i = 0; i < GYROCAL_CAL_IMAGE_SIZE; ++i) printf("%02x", gyrocal_cal_image[i]);
    printf("\n");
    return 0;
}
"""


@pytest.mark.skipif(shutil.which("cc") is None, reason="needs a C compiler")
def test_export_header_compiles_under_c99_and_holds_the_exact_values(cal, tmp_path):
    js = tmp_path / "cal.json"
    cal.save(js)
    assert main(["export", str(js), "-o", str(tmp_path / "cal.h")]) == 0
    assert main(["export", str(js), "-o", str(tmp_path / "cal.bin")]) == 0
    (tmp_path / "probe.c").write_text(HEADER_PROBE)
    subprocess.run(["cc", "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Werror", "probe.c",
                    "-o", "probe"], cwd=tmp_path, check=True)
    out = subprocess.run([str(tmp_path / "probe")], capture_output=True, text=True,
                         check=True).stdout.splitlines()
    img = ci.image_from_document(cal.to_dict())

    def parse(tok):
        return math.nan if "nan" in tok else float.fromhex(tok)

    values = [parse(t) for line in out[:18] for t in line.split()]
    expect = []
    for i in range(9):
        expect += [img.M.reshape(9)[i], img.C.reshape(9)[i]]
    for p in range(6):
        expect += [img.misalignment_rad[p], img.misalignment_std_rad[p]]
    for i in range(3):
        expect += [img.scale_factor[i], img.scale_factor_std[i], img.bias_rad_s[i]]
    assert len(values) == len(expect)
    for got, want in zip(values, expect):
        assert (math.isnan(got) and math.isnan(want)) or got == want
    obs, created, source = out[18].split(" ", 2)
    assert int(obs, 16) == img.observable and int(created) == img.created_unix_us
    assert source == img.source
    assert bytes.fromhex(out[19]) == (tmp_path / "cal.bin").read_bytes()
    # the same header from the image
    assert main(["export", str(tmp_path / "cal.bin"), "-o", str(tmp_path / "cal2.h"),
                 "--c-prefix", "ins_cal"]) == 0
    assert "static const double ins_cal_M[9]" in (tmp_path / "cal2.h").read_text()


def test_export_bad_input_exits_3_and_writes_nothing(full_cal, tmp_path, capsys):
    js = tmp_path / "cal.json"
    full_cal.save(js)
    assert main(["export", str(js), "-o", str(tmp_path / "cal.bin")]) == 0
    data = bytearray((tmp_path / "cal.bin").read_bytes())
    data[300] ^= 0x40
    (tmp_path / "bad.bin").write_bytes(bytes(data))
    capsys.readouterr()
    assert main(["export", str(tmp_path / "bad.bin"), "-o", str(tmp_path / "out.json")]) == 3
    assert f"{tmp_path / 'bad.bin'}: CRC-32 mismatch" in capsys.readouterr().err
    assert not (tmp_path / "out.json").exists()
    # JSON whose C is not M^-1
    bad = tmp_path / "notinv.json"
    doc = json.loads(js.read_text())
    doc["C"][0][0] += 1e-6
    bad.write_text(json.dumps(doc))
    capsys.readouterr()
    assert main(["export", str(bad), "-o", str(tmp_path / "out.bin")]) == 3
    # the calibration file's own read check (issue 14) names it before the image writer could
    err = capsys.readouterr().err
    assert "'C' is not the inverse of 'M'" in err and "notinv.json" in err
    assert not (tmp_path / "out.bin").exists()


@pytest.mark.parametrize("argv_tail, code", [
    (["-o", "{d}/cal.txt"], 2),      # unknown output kind
    (["-o", "{d}/other.json"], 2),   # JSON -> JSON is no conversion
    (["-o", "{d}/cal.bin", "--c-prefix", "x"], 2),
    (["-o", "{d}/cal.h", "--c-prefix", "1bad"], 2),
    (["-o", "{d}/cal.json"], 1),     # the output is the input
    (["-o", "{d}/exists.bin"], 1),   # exists, no --force
])
def test_export_usage_and_other_errors(full_cal, tmp_path, capsys, argv_tail, code):
    js = tmp_path / "cal.json"
    full_cal.save(js)
    (tmp_path / "exists.bin").write_bytes(b"old")
    argv = ["export", str(js)] + [a.format(d=tmp_path) for a in argv_tail]
    assert main(argv) == code
    assert (tmp_path / "exists.bin").read_bytes() == b"old"
    assert main(["export", str(tmp_path / "missing.json"), "-o", str(tmp_path / "m.bin")]) == 1
