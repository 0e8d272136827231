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

from .._names import ANGLE_NAMES, AXES
from ._jsonlines import DuplicateKeyError, loads_with_lines
from .atomic import atomic_write_text
from .errors import FileFormatError

__all__ = ["CALIBRATION_SCHEMA", "read_calibration_file", "write_calibration_file",
           "to_json_value", "float_from_json", "floats_from_json", "dumps_calibration",
           "MISALIGNMENT_KEYS", "AXIS_KEYS"]

CALIBRATION_SCHEMA = "gyrocal.calibration/1"
_SCHEMA_FAMILY = "gyrocal.calibration/"
MISALIGNMENT_KEYS = ANGLE_NAMES
AXIS_KEYS = AXES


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
                                     f"{' or null' if nullable else ''}, got {v!r}") from None

    def finite(self, v, keypath) -> None:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise self.fail(keypath, f"{_name(keypath)} must be a finite number, got {v!r}")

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


def _name(keypath) -> str:
    out = ""
    for k in keypath:
        out += f"[{k}]" if isinstance(k, int) else (("." if out else "") + str(k))
    return repr(out)


def read_calibration_file(path: str | os.PathLike) -> dict:
    """Read and validate a calibration file; return the decoded JSON document.

    Raises ``FileFormatError`` (``FILE:LINE: problem``) for invalid JSON, an unknown schema
    (naming it), or a missing/malformed minimum key; ``OSError`` if it cannot be read."""
    path = pathlib.Path(path)
    data = path.read_bytes()
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        raise FileFormatError(path, data[:err.start].count(b"\n") + 1, "not UTF-8 text") from None
    try:
        doc, lines = loads_with_lines(text)
    except DuplicateKeyError as err:
        raise FileFormatError(path, err.line, str(err)) from None
    except json.JSONDecodeError as err:
        raise FileFormatError(path, err.lineno, f"invalid JSON: {err.msg} (column {err.colno})") from None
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
    return doc
