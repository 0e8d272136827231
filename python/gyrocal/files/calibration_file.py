"""Calibration files (SPEC §6): JSON, schema ``gyrocal.calibration/1``.

This module handles the file: encoding to JSON text (floats by ``repr``, the shortest text that
reads back to the same double, so a load is lossless; NaN as ``null``, +-inf as the strings
``"inf"``/``"-inf"``), atomic writing, and reading with validation of the minimum keys other
tools rely on.  :class:`gyrocal.Calibration` (``gyrocal/calibration.py``) builds on it.
"""
from __future__ import annotations

import json
import math
import os
import pathlib
from typing import Any

import numpy as np

from .._names import ANGLE_NAMES, ARCSEC_PER_RAD, AXES
from ._inputs import read_small_file
from ._jsonlines import DuplicateKeyError, loads_with_lines, nesting_too_deep
from .atomic import atomic_write_text
from .errors import MESSAGE_VALUE_CHARS, FileFormatError

__all__ = ["CALIBRATION_SCHEMA", "read_calibration_file", "write_calibration_file",
           "to_json_value", "float_from_json", "floats_from_json", "dumps_calibration",
           "MISALIGNMENT_KEYS", "AXIS_KEYS", "CM_TOLERANCE", "ANGLE_TOLERANCE_ARCSEC",
           "SCALE_TOLERANCE_PPM", "read_calibration_document"]

CALIBRATION_SCHEMA = "gyrocal.calibration/1"
_SCHEMA_FAMILY = "gyrocal.calibration/"
MISALIGNMENT_KEYS = ANGLE_NAMES
AXIS_KEYS = AXES
#: Largest calibration file read (bytes); one with per-experiment diagnostics is ~10 kB.
MAX_CALIBRATION_BYTES = 16 << 20
_MAX_NESTING = 64
#: Consistency checked on read (docs/file-formats.md): max |(C M - I)_ij|, and how far the
#: stored angles (arcsec) and scale factors (ppm) may be from the ones M implies
#: (m_ij = M_ij / |M_i|, k_i = |M_i| - 1).  Files gyrocal writes agree to ~1e-15; the
#: tolerances leave room for other tools that round to 3 decimals.
CM_TOLERANCE = 1e-9
ANGLE_TOLERANCE_ARCSEC = 1e-2
SCALE_TOLERANCE_PPM = 1e-2


def to_json_value(obj: Any) -> Any:
    """Plain JSON-able value: numpy arrays -> lists, numpy scalars -> Python, NaN -> None,
    +-inf -> ``"inf"``/``"-inf"``, tuples -> lists, paths -> str."""
    if isinstance(obj, dict):
        return {str(k): to_json_value(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_json_value(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_json_value(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        if math.isnan(x):
            return None
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return x
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    return obj


def float_from_json(v: Any) -> float:
    """Inverse of :func:`to_json_value` for one float (None -> NaN)."""
    if v is None:
        return math.nan
    if v == "inf":
        return math.inf
    if v == "-inf":
        return -math.inf
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise TypeError(f"not a number: {v!r}")
    return float(v)


def floats_from_json(v: Any) -> np.ndarray:
    """Nested lists of JSON floats -> float64 array (None -> NaN)."""
    if isinstance(v, list):
        return np.array([floats_from_json(x) for x in v], dtype=np.float64) if v else np.empty(0)
    return np.float64(float_from_json(v))


def _dump(v: Any, level: int) -> str:
    """JSON text with objects indented and lists of scalars on one line (readable matrices)."""
    pad = "  " * (level + 1)
    if isinstance(v, dict):
        if not v:
            return "{}"
        items = [f"{pad}{json.dumps(str(k))}: {_dump(x, level + 1)}" for k, x in v.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * level + "}"
    if isinstance(v, list):
        if all(not isinstance(x, (dict, list)) for x in v):
            return "[" + ", ".join(json.dumps(x, allow_nan=False) for x in v) + "]"
        items = [pad + _dump(x, level + 1) for x in v]
        return "[\n" + ",\n".join(items) + "\n" + "  " * level + "]"
    return json.dumps(v, allow_nan=False)


def dumps_calibration(doc: dict) -> str:
    """JSON text of a calibration document (floats by ``repr``: lossless)."""
    return _dump(to_json_value(doc), 0) + "\n"


def write_calibration_file(path: str | os.PathLike, doc: dict, force: bool = False) -> pathlib.Path:
    """Write ``doc`` (must carry ``"schema": CALIBRATION_SCHEMA``) atomically."""
    if doc.get("schema") != CALIBRATION_SCHEMA:
        raise ValueError(f"calibration document must have schema {CALIBRATION_SCHEMA!r}")
    return atomic_write_text(path, dumps_calibration(doc), force=force)


class _Checker:
    def __init__(self, path, lines) -> None:
        self.path = path
        self.lines = lines

    def fail(self, keypath, problem) -> FileFormatError:
        kp = tuple(keypath)
        while kp not in self.lines and kp:
            kp = kp[:-1]
        return FileFormatError(self.path, self.lines.get(kp), problem)

    def number(self, v, keypath, nullable=False) -> None:
        if v is None and nullable:
            return
        try:
            if v is None:
                raise TypeError
            float_from_json(v)
        except TypeError:
            raise self.fail(keypath, f"{_name(keypath)} must be a number"
                                     f"{' or null' if nullable else ''}, got {_short(v)}") from None

    def finite(self, v, keypath) -> None:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(keypath, f"{_name(keypath)} must be a finite number, got {_short(v)}")

    def table(self, doc, key, names, nullable) -> None:
        if key not in doc:
            raise self.fail((), f"missing key {key!r}")
        t = doc[key]
        if not isinstance(t, dict):
            raise self.fail((key,), f"{key!r} must be an object with keys {', '.join(names)}")
        for n in names:
            if n not in t:
                raise self.fail((key,), f"missing key '{key}.{n}'")
            self.number(t[n], (key, n), nullable)

    def matrix(self, doc, key) -> None:
        if key not in doc:
            raise self.fail((), f"missing key {key!r}")
        m = doc[key]
        if not (isinstance(m, list) and len(m) == 3
                and all(isinstance(r, list) and len(r) == 3 for r in m)):
            raise self.fail((key,), f"{key!r} must be a 3x3 list of rows")
        for i, r in enumerate(m):
            for j, v in enumerate(r):
                self.finite(v, (key, i, j))


def _short(v: Any, limit: int = MESSAGE_VALUE_CHARS) -> str:
    """``repr`` of a file value for a message, cut to ``limit`` characters."""
    try:
        text = repr(v)
    except (ValueError, RecursionError):   # an int too long to print, a deep structure
        text = f"<{type(v).__name__}>"
    return text if len(text) <= limit else text[:limit - 5] + " ...>"


def _name(keypath) -> str:
    out = ""
    for k in keypath:
        out += f"[{k}]" if isinstance(k, int) else (("." if out else "") + str(k))
    return repr(out)


def read_calibration_file(path: str | os.PathLike) -> dict:
    """Read and validate a calibration file; return the decoded JSON document.

    Raises ``FileFormatError`` (``FILE:LINE: problem``) for invalid JSON, an unknown schema
    (naming it), a missing/malformed minimum key, or an inconsistent model (``C M != I``,
    angles or scale factors that contradict ``M``); ``OSError`` if it cannot be read."""
    return read_calibration_document(path)[0]


def read_calibration_document(path: str | os.PathLike) -> tuple:
    """:func:`read_calibration_file`, also returning the key path -> line map."""
    path = pathlib.Path(path)
    data = read_small_file(path, MAX_CALIBRATION_BYTES, "calibration file")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise FileFormatError(path, data[:err.start].count(b"\n") + 1, "not UTF-8 text") from None
    deep = nesting_too_deep(text, _MAX_NESTING)
    if deep is not None:
        raise FileFormatError(path, deep, f"arrays/objects nested deeper than {_MAX_NESTING} levels")
    try:
        doc, lines = loads_with_lines(text)
    except DuplicateKeyError as err:
        raise FileFormatError(path, err.line, str(err)) from None
    except json.JSONDecodeError as err:
        raise FileFormatError(path, err.lineno, f"invalid JSON: {err.msg} (column {err.colno})") from None
    except (RecursionError, ValueError) as err:   # ValueError: an integer of > 4300 digits
        raise FileFormatError(path, None, f"invalid JSON: {str(err)[:120]}") from None
    c = _Checker(path, lines)
    if not isinstance(doc, dict):
        raise c.fail((), "a calibration file must hold a JSON object")
    if "schema" not in doc:
        raise c.fail((), f"missing key 'schema' (expected {CALIBRATION_SCHEMA!r})")
    schema = doc["schema"]
    if schema != CALIBRATION_SCHEMA:
        if isinstance(schema, str) and schema.startswith(_SCHEMA_FAMILY):
            problem = (f"unsupported calibration schema version {schema!r} "
                       f"(this gyrocal reads {CALIBRATION_SCHEMA!r})")
        else:
            problem = f"not a gyrocal calibration file: schema {schema!r}"
        raise c.fail(("schema",), problem)
    c.table(doc, "misalignment_arcsec", MISALIGNMENT_KEYS, nullable=False)
    c.table(doc, "misalignment_sigma_arcsec", MISALIGNMENT_KEYS, nullable=True)
    c.table(doc, "scale_factor_ppm", AXIS_KEYS, nullable=True)
    if "scale_factor_sigma_ppm" in doc:
        c.table(doc, "scale_factor_sigma_ppm", AXIS_KEYS, nullable=True)
    c.matrix(doc, "M")
    c.matrix(doc, "C")
    if "bias_rad_s" not in doc:
        raise c.fail((), "missing key 'bias_rad_s' (null when not estimated)")
    b = doc["bias_rad_s"]
    if b is not None:
        if not (isinstance(b, list) and len(b) == 3):
            raise c.fail(("bias_rad_s",), "'bias_rad_s' must be null or a list of 3 numbers")
        for i, v in enumerate(b):
            c.finite(v, ("bias_rad_s", i))
    for key in ("experiments",):
        if key in doc and not isinstance(doc[key], list):
            raise c.fail((key,), f"{key!r} must be a list")
    for key in ("provenance", "solver", "observable"):
        if key in doc and not isinstance(doc[key], dict):
            raise c.fail((key,), f"{key!r} must be an object")
    _check_consistent(c, doc)
    return doc, lines


def _check_consistent(c: _Checker, doc: dict) -> None:
    """C M = I, and the angles and scale factors are the ones M implies (SPEC §6).

    ``apply`` uses only C and a report shows only the angles, so a file whose parts disagree
    (an identity C, M and C swapped, a transposed C, edited angles) would otherwise be used
    without a word."""
    M = np.array(doc["M"], dtype=np.float64)
    C = np.array(doc["C"], dtype=np.float64)
    with np.errstate(all="ignore"):
        err = np.abs(C @ M - np.eye(3))
    worst = float(np.max(err)) if np.all(np.isfinite(err)) else math.inf
    if not worst <= CM_TOLERANCE:
        i, j = np.unravel_index(int(np.nanargmax(np.where(np.isfinite(err), err, np.inf))), (3, 3))
        hint = ""
        if np.max(np.abs(C.T @ M - np.eye(3))) <= CM_TOLERANCE:
            hint = "; C is the transpose of M's inverse"
        elif np.max(np.abs(C - np.eye(3))) == 0.0:
            hint = "; C is the identity"
        raise c.fail(("C",), f"'C' is not the inverse of 'M': (C M - I)[{i}][{j}] = "
                             f"{float((C @ M - np.eye(3))[i, j]):.3g}, more than {CM_TOLERANCE:g}"
                             f"{hint}")
    norms = np.linalg.norm(M, axis=1)
    for i, a in enumerate(AXIS_KEYS):
        if not norms[i] > 0.0:
            raise c.fail(("M", i), f"'M' row {i} is zero")
        # An unobservable scale factor (null) means |M_i| was taken as 1 (docs/solver.md).
        norm = norms[i] if doc["scale_factor_ppm"][a] is not None else 1.0
        for j, b in enumerate(AXIS_KEYS):
            if i == j:
                continue
            key = a + b
            stored = float_from_json(doc["misalignment_arcsec"][key])
            implied = M[i, j] / norm * ARCSEC_PER_RAD
            if not abs(stored - implied) <= ANGLE_TOLERANCE_ARCSEC:
                hint = " (M and C swapped?)" if abs(stored + implied) <= max(
                    ANGLE_TOLERANCE_ARCSEC, 1e-3 * abs(stored)) and stored != 0.0 else ""
                raise c.fail(("misalignment_arcsec", key),
                             f"'misalignment_arcsec.{key}' = {stored:.6g} contradicts 'M', which "
                             f"gives {implied:.6g} arcsec{hint}")
        k = doc["scale_factor_ppm"][a]
        if k is not None:
            stored = float_from_json(k)
            implied = (norms[i] - 1.0) * 1e6
            if not abs(stored - implied) <= SCALE_TOLERANCE_PPM:
                raise c.fail(("scale_factor_ppm", a),
                             f"'scale_factor_ppm.{a}' = {stored:.6g} contradicts 'M', which gives "
                             f"{implied:.6g} ppm (|M row {i}| - 1)")
