"""The calibration image for firmware (SPEC §6): a fixed 480-byte binary layout.

Pure Python (``struct`` and ``zlib``), written from the layout table in docs/file-formats.md
and deliberately independent of the C reader/writer (libgyrocal/src/calibration_image.cpp):
tests check that the two produce the same bytes.  Every multi-byte field is little endian
whatever the host; doubles are IEEE-754 binary64.  The checks on read are those of the C
reader, in the same order, each with its own :attr:`CalibrationImageError.kind`.

:func:`image_from_document` / :func:`document_from_image` convert to and from the calibration
file's JSON document (``gyrocal.calibration/1``).
"""
from __future__ import annotations

import datetime as _dt
import math
import os
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

from .._names import ANGLE_NAMES as _ANGLES
from .._names import ARCSEC_PER_RAD
from .._names import AXES as _AXES
from .errors import FileFormatError

__all__ = ["IMAGE_SIZE", "IMAGE_VERSION", "MAGIC", "SOURCE_SIZE", "INVERSE_TOL",
           "CalibrationImage", "CalibrationImageError", "pack_image", "unpack_image",
           "is_image", "image_from_document", "document_from_image", "source_text"]

IMAGE_SIZE = 480
IMAGE_VERSION = 1
MAGIC = b"GYROCAL\x1a"
BYTE_ORDER_MARK = 0xFEFF
SOURCE_SIZE = 128
INVERSE_TOL = 1e-9       # max |(M C - I)_ij|
AGREEMENT_TOL = 1e-9     # angles and scale factors against M (rad, -)
OBSERVABLE_BITS = {"xy": 0, "xz": 1, "yx": 2, "yz": 3, "zx": 4, "zy": 5,
                   "scale_x": 6, "scale_y": 7, "scale_z": 8}
_ROW_COL = ((0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1))

# magic, version, byte order, size, observable, reserved, M, C, bias, angles, sigmas,
# scale factors, their sigmas, creation time, source, reserved -- then the CRC-32.
_BODY = struct.Struct("<8sHHII4x9d9d3d6d6d3d3dq128s4x")
_HEADER = struct.Struct("<8sHHI")
assert _BODY.size == IMAGE_SIZE - 4


class CalibrationImageError(FileFormatError):
    """A calibration image that cannot be read (or a calibration that cannot be written).

    ``kind`` is one of ``size``, ``magic``, ``byte_order``, ``version``, ``crc``, ``matrix``
    (M or C non-finite or singular), ``not_inverse`` (M C != I beyond 1e-9), ``field``.
    """

    def __init__(self, path: str | os.PathLike, kind: str, problem: str) -> None:
        super().__init__(path, None, problem)
        self.kind = kind

    def __reduce__(self):
        return (type(self), (self.path, self.kind, self.problem))


@dataclass
class CalibrationImage:
    """The content of an image, SI units.  Angles in the order ``xy xz yx yz zx zy``;
    NaN marks an unobservable sigma or scale factor and a bias that was not estimated."""

    M: np.ndarray
    C: np.ndarray
    misalignment_rad: np.ndarray
    misalignment_std_rad: np.ndarray
    scale_factor: np.ndarray
    scale_factor_std: np.ndarray
    observable: int
    bias_rad_s: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    created_unix_us: int = 0
    source: str = ""


def is_image(data: bytes) -> bool:
    """True when ``data`` starts with the image magic (whatever else is wrong with it)."""
    return data[:len(MAGIC)] == MAGIC


def _det3(a: np.ndarray) -> float:
    a = [float(v) for v in np.asarray(a, dtype=float).reshape(9)]
    return (a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6])
            + a[2] * (a[3] * a[7] - a[4] * a[6]))


def _usable(a: np.ndarray) -> bool:
    a = np.asarray(a, dtype=float)
    if not np.all(np.isfinite(a)):
        return False
    scale = float(np.max(np.abs(a)))
    d = _det3(a)
    return scale > 0 and math.isfinite(d) and abs(d) > 1e-12 * scale * scale * scale


def _check(img: CalibrationImage, path) -> None:
    """The content checks (docs/file-formats.md), raising the first that fails."""
    with np.errstate(all="ignore"):  # huge values overflow to inf, which the checks reject
        _check_content(img, path)


def _check_content(img: CalibrationImage, path) -> None:
    M = np.asarray(img.M, dtype=float).reshape(3, 3)
    C = np.asarray(img.C, dtype=float).reshape(3, 3)

    def fail(kind, problem):
        return CalibrationImageError(path, kind, problem)

    if not _usable(M):
        raise fail("matrix", "forward model M is non-finite or singular")
    if not _usable(C):
        raise fail("matrix", "correction C is non-finite or singular")
    worst = float(np.max(np.abs(M @ C - np.eye(3))))
    if not worst <= INVERSE_TOL:
        raise fail("not_inverse", f"M and C are not inverses: max |(M C - I)_ij| = {worst:.3g} "
                                  f"> {INVERSE_TOL:.0e}")
    obs = int(img.observable)
    if obs & ~0x1FF:
        raise fail("field", f"unknown observability bits 0x{obs & ~0x1FF:x}")
    norm = np.ones(3)
    for i, a in enumerate(_AXES):
        k, ks = float(img.scale_factor[i]), float(img.scale_factor_std[i])
        if obs & (1 << (6 + i)):
            norm[i] = math.sqrt(float(M[i] @ M[i]))
            if not (math.isfinite(k) and math.isfinite(ks) and ks >= 0):
                raise fail("field", f"observable scale factor k_{a} or its sigma is not finite")
            if not abs(k - (norm[i] - 1.0)) <= AGREEMENT_TOL:
                raise fail("field", f"scale factor k_{a} = {k:.9g} disagrees with |M_{a}| - 1 = "
                                    f"{norm[i] - 1.0:.9g}")
        elif not (math.isnan(k) and math.isnan(ks)):
            raise fail("field", f"unobservable scale factor k_{a} must be NaN (with its sigma)")
    for p, name in enumerate(_ANGLES):
        m, s = float(img.misalignment_rad[p]), float(img.misalignment_std_rad[p])
        observable = bool(obs & (1 << p))
        if not math.isfinite(m):
            raise fail("field", f"angle m_{name} is not finite")
        if (not (math.isfinite(s) and s >= 0)) if observable else not math.isnan(s):
            raise fail("field", f"sigma of m_{name} must be "
                                f"{'finite and >= 0' if observable else 'NaN (unobservable)'}")
        if observable:
            i, j = _ROW_COL[p]
            from_m = float(M[i, j]) / norm[i]
            if not abs(m - from_m) <= AGREEMENT_TOL:
                raise fail("field", f"angle m_{name} = {m:.9g} rad disagrees with M "
                                    f"({from_m:.9g} rad)")
    b = np.asarray(img.bias_rad_s, dtype=float)
    if not (np.all(np.isfinite(b)) or np.all(np.isnan(b))):
        raise fail("field", "bias must be three finite values or three NaN (not estimated)")
    if int(img.created_unix_us) < 0:
        raise fail("field", f"creation time {int(img.created_unix_us)} us is before 1970")


def _source_bytes(source: str, path) -> bytes:
    raw = source.encode("utf-8")
    if len(raw) >= SOURCE_SIZE or b"\0" in raw:
        raise CalibrationImageError(path, "field", f"source is not NUL-terminated within "
                                                   f"{SOURCE_SIZE} bytes (at most "
                                                   f"{SOURCE_SIZE - 1} UTF-8 bytes, no NUL)")
    return raw


def pack_image(img: CalibrationImage, path: str | os.PathLike = "<image>") -> bytes:
    """The 480 bytes of ``img``; checked first as a reader would check it, so an image that
    is written always reads back (``CalibrationImageError`` otherwise)."""
    _check(img, path)
    src = _source_bytes(img.source, path)
    body = _BODY.pack(MAGIC, IMAGE_VERSION, BYTE_ORDER_MARK, IMAGE_SIZE, int(img.observable),
                      *np.asarray(img.M, dtype=float).reshape(9).tolist(),
                      *np.asarray(img.C, dtype=float).reshape(9).tolist(),
                      *np.asarray(img.bias_rad_s, dtype=float).reshape(3).tolist(),
                      *np.asarray(img.misalignment_rad, dtype=float).reshape(6).tolist(),
                      *np.asarray(img.misalignment_std_rad, dtype=float).reshape(6).tolist(),
                      *np.asarray(img.scale_factor, dtype=float).reshape(3).tolist(),
                      *np.asarray(img.scale_factor_std, dtype=float).reshape(3).tolist(),
                      int(img.created_unix_us), src)
    return body + struct.pack("<I", zlib.crc32(body))


def unpack_image(data: bytes, path: str | os.PathLike = "<image>") -> CalibrationImage:
    """Decode and check an image (``CalibrationImageError`` naming the problem)."""
    data = bytes(data)

    def fail(kind, problem):
        return CalibrationImageError(path, kind, problem)

    if len(data) < _HEADER.size:
        raise fail("size", f"{len(data)} bytes, shorter than the {_HEADER.size}-byte header")
    magic, version, bom, size = _HEADER.unpack_from(data)
    if magic != MAGIC:
        raise fail("magic", "bad magic: not a gyrocal calibration image")
    if bom != BYTE_ORDER_MARK:
        raise fail("byte_order", f"byte order marker 0x{bom:04x}, expected 0x{BYTE_ORDER_MARK:04x} "
                                 f"(the layout is little endian; this image was written byte-swapped)")
    if version != IMAGE_VERSION:
        raise fail("version", f"unknown image layout version {version} (this library reads "
                              f"version {IMAGE_VERSION})")
    if size != IMAGE_SIZE or len(data) != IMAGE_SIZE:
        raise fail("size", f"wrong size: buffer {len(data)} bytes, image header says {size}, version "
                           f"{IMAGE_VERSION} images are {IMAGE_SIZE} bytes")
    (stored,) = struct.unpack_from("<I", data, IMAGE_SIZE - 4)
    actual = zlib.crc32(data[:IMAGE_SIZE - 4])
    if stored != actual:
        raise fail("crc", f"CRC-32 mismatch: image says 0x{stored:08x}, bytes give 0x{actual:08x} "
                          f"(corrupted or truncated)")
    if data[20:24] != b"\0" * 4 or data[472:476] != b"\0" * 4:
        raise fail("field", "reserved bytes are not zero")
    v = _BODY.unpack(data[:IMAGE_SIZE - 4])
    observable = v[4]
    nums = np.array(v[5:44], dtype=float)
    created, raw_source = v[44], v[45]
    text, nul, rest = raw_source.partition(b"\0")
    if nul and rest.strip(b"\0"):  # NUL padding, so that decode + encode gives the same bytes
        raise fail("field", "source has non-zero bytes after its terminating NUL")
    img = CalibrationImage(M=nums[0:9].reshape(3, 3), C=nums[9:18].reshape(3, 3),
                           bias_rad_s=nums[18:21], misalignment_rad=nums[21:27],
                           misalignment_std_rad=nums[27:33], scale_factor=nums[33:36],
                           scale_factor_std=nums[36:39], observable=observable,
                           created_unix_us=created, source="")
    _check(img, path)
    if not nul:
        raise fail("field", f"source is not NUL-terminated within {SOURCE_SIZE} bytes")
    try:
        img.source = text.decode("utf-8")
    except UnicodeDecodeError:
        raise fail("field", "source is not UTF-8 text") from None
    return img


# ------------------------------------------------------------------ calibration document

_EPOCH = _dt.datetime(1970, 1, 1, tzinfo=_dt.timezone.utc)


def _unix_us(created_utc) -> int:
    if not isinstance(created_utc, str):
        return 0
    try:
        t = _dt.datetime.strptime(created_utc, "%Y-%m-%dT%H:%M:%S.%fZ")
    except ValueError:
        try:
            t = _dt.datetime.strptime(created_utc, "%Y-%m-%dT%H:%M:%SZ")
        except ValueError:
            return 0
    return (t.replace(tzinfo=_dt.timezone.utc) - _EPOCH) // _dt.timedelta(microseconds=1)


def _utc_text(us: int) -> str | None:
    if us <= 0:
        return None
    return (_EPOCH + _dt.timedelta(microseconds=int(us))).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


def source_text(doc: dict) -> str:
    """The image's provenance string for a calibration document: library version, method
    and the session it came from, cut to 127 UTF-8 bytes on a character boundary."""
    prov = doc.get("provenance") or {}
    if isinstance(prov.get("image_source"), str):  # an image converted back: keep its text
        text = prov["image_source"]
    else:
        parts = [f"gyrocal {prov.get('library_version', '?')}", str(doc.get("method") or "?")]
        src = prov.get("source") or {}
        if isinstance(src, dict):
            if src.get("path"):
                parts.append(os.path.basename(str(src["path"])))
            elif src.get("scenario"):
                parts.append(f"sim {src['scenario']} seed {src.get('seed')}")
            if src.get("sha256"):
                parts.append(f"sha256:{str(src['sha256'])[:16]}")
        text = " ".join(parts)
    raw = text.replace("\0", " ").encode("utf-8")[:SOURCE_SIZE - 1]
    return raw.decode("utf-8", errors="ignore")


def _f(v) -> float:
    return math.nan if v is None else float(v)


def image_from_document(doc: dict, path: str | os.PathLike = "<calibration>") -> CalibrationImage:
    """The image of a calibration document (as read by ``read_calibration_file``).  Radian
    values come from its ``solver`` section when present (exact), else from the arcsec/ppm
    keys."""
    solver = doc.get("solver") or {}
    obs_doc = doc.get("observable")
    if obs_doc is None:
        obs_doc = {k: doc["misalignment_sigma_arcsec"][k] is not None for k in _ANGLES}
        obs_doc.update({f"scale_{a}": doc["scale_factor_ppm"][a] is not None for a in _AXES})
    observable = sum(1 << bit for k, bit in OBSERVABLE_BITS.items() if obs_doc.get(k))

    def angles(rad_key, arcsec_key):
        if isinstance(solver.get(rad_key), dict):
            return np.array([_f(solver[rad_key][k]) for k in _ANGLES])
        return np.array([_f(doc[arcsec_key][k]) / ARCSEC_PER_RAD for k in _ANGLES])

    def scales(rad_key, ppm_key):
        if isinstance(solver.get(rad_key), dict):
            vals = [_f(solver[rad_key][a]) for a in _AXES]
        else:
            vals = [_f((doc.get(ppm_key) or {}).get(a)) * 1e-6 for a in _AXES]
        return np.array([v if observable & (1 << (6 + i)) else math.nan
                         for i, v in enumerate(vals)])

    std = angles("misalignment_std_rad", "misalignment_sigma_arcsec")
    std = np.where([bool(observable & (1 << p)) for p in range(6)], std, np.nan)
    bias = doc.get("bias_rad_s")
    prov = doc.get("provenance") or {}
    img = CalibrationImage(
        M=np.array([[_f(v) for v in row] for row in doc["M"]]),
        C=np.array([[_f(v) for v in row] for row in doc["C"]]),
        misalignment_rad=angles("misalignment_rad", "misalignment_arcsec"),
        misalignment_std_rad=std,
        scale_factor=scales("scale_factor", "scale_factor_ppm"),
        scale_factor_std=scales("scale_factor_std", "scale_factor_sigma_ppm"),
        observable=observable,
        bias_rad_s=np.full(3, np.nan) if bias is None else np.array([_f(v) for v in bias]),
        created_unix_us=_unix_us(prov.get("created_utc")),
        source=source_text(doc))
    _check(img, path)
    return img


def document_from_image(img: CalibrationImage, path: str | os.PathLike | None = None,
                        sha256: str | None = None, library_version: str | None = None) -> dict:
    """A calibration document (``gyrocal.calibration/1``) holding everything the image
    holds; per-experiment diagnostics and the solver's covariance are not in an image."""
    obs = {k: bool(img.observable & (1 << bit)) for k, bit in OBSERVABLE_BITS.items()}
    m = [float(v) for v in img.misalignment_rad]
    s = [float(v) for v in img.misalignment_std_rad]
    k = [float(v) for v in img.scale_factor]
    ks = [float(v) for v in img.scale_factor_std]

    def ppm(v):
        return None if math.isnan(v) else v * 1e6

    bias = np.asarray(img.bias_rad_s, dtype=float)
    src = {"kind": "calibration_image"}
    if path is not None:
        src["path"] = os.fspath(path)
    if sha256 is not None:
        src["sha256"] = sha256
    prov = {"library": "gyrocal", "created_utc": _utc_text(int(img.created_unix_us)),
            "image_source": img.source, "source": src}
    if library_version is not None:
        prov["library_version"] = library_version
    return {
        "schema": "gyrocal.calibration/1",
        "misalignment_arcsec": {n: m[p] * ARCSEC_PER_RAD for p, n in enumerate(_ANGLES)},
        "misalignment_sigma_arcsec": {n: None if math.isnan(s[p]) else s[p] * ARCSEC_PER_RAD
                                      for p, n in enumerate(_ANGLES)},
        "scale_factor_ppm": {a: ppm(k[i]) for i, a in enumerate(_AXES)},
        "scale_factor_sigma_ppm": {a: ppm(ks[i]) for i, a in enumerate(_AXES)},
        "observable": obs,
        "M": np.asarray(img.M, dtype=float).reshape(3, 3),
        "C": np.asarray(img.C, dtype=float).reshape(3, 3),
        "bias_rad_s": None if np.all(np.isnan(bias)) else bias,
        "method": "",
        "experiments": [],
        "solver": {"misalignment_rad": dict(zip(_ANGLES, m)),
                   "misalignment_std_rad": dict(zip(_ANGLES, s)),
                   "scale_factor": dict(zip(_AXES, k)),
                   "scale_factor_std": dict(zip(_AXES, ks))},
        "provenance": prov,
    }
