"""Session manifests (SPEC §6): JSON or TOML, schema ``gyrocal.session/1``.

A manifest lists the experiments of one calibration session: for each, its log file
(relative to the manifest), the dither axis in the gimbal frame G, the azimuth lock angle psi
(nominal, plus ``psi_measured_deg`` if the encoder measured it), the nominal dither amplitude
and period, the settle (coarse alignment) time, and the units of the log's columns.

Every problem is a :class:`~gyrocal.files.FileFormatError` naming the manifest, the line and
the key; unknown keys are kept (``extra``) and reported with a ``UserWarning``.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import pathlib
import re
import warnings
from dataclasses import dataclass, field
from typing import Any

from .._names import GIMBAL_AXES
from ._inputs import describe_path, read_small_file
from ._jsonlines import DuplicateKeyError, loads_with_lines, nesting_too_deep
from ._tomllines import toml_key_lines
from .errors import MESSAGE_VALUE_CHARS, FileFormatError
from .units import ANGLE_UNITS, RATE_UNITS, TIME_UNITS, Units

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the tomli backport has the same API
    try:
        import tomli as tomllib
    except ModuleNotFoundError:
        tomllib = None

__all__ = ["SESSION_SCHEMA", "Manifest", "ManifestExperiment", "load_manifest", "log_format",
           "MAX_DISTURBANCES"]

SESSION_SCHEMA = "gyrocal.session/1"
_SCHEMA_FAMILY = "gyrocal.session/"
#: The estimator accepts at most this many disturbance base frequencies.
MAX_DISTURBANCES = 4

_APERTURE_KEYS = {"gyro_aperture_s", "gyro_aperture_end_s"}
_TOP_KEYS = {"schema", "sample_rate_hz", "units", "experiments", "metadata", "saturation",
             "columns"} | _APERTURE_KEYS
_EXP_KEYS = {"name", "file", "dither_axis", "psi_deg", "psi_measured_deg", "dither_amplitude_deg",
             "dither_period_s", "settle_s", "units", "disturbance_hz", "dither_start_s",
             "sample_rate_hz", "metadata", "saturation", "columns"} | _APERTURE_KEYS
#: Largest manifest read (bytes): a session lists a few experiments; a bigger file is not one.
MAX_MANIFEST_BYTES = 16 << 20
#: Deepest nesting of arrays/objects accepted (the schema needs 4).
MAX_NESTING = 64
_UNIT_TABLES = {"time": TIME_UNITS, "angle": ANGLE_UNITS, "rate": RATE_UNITS}
_LOG_FORMATS = {".csv": "csv", ".txt": "csv", ".npz": "npz", ".h5": "hdf5", ".hdf5": "hdf5",
                ".hdf": "hdf5", ".parquet": "parquet", ".pq": "parquet", ".arrow": "arrow",
                ".feather": "arrow", ".ipc": "arrow", ".arrows": "arrow"}
#: Log format names (``--format``, the ``fmt`` arguments).
LOG_FORMATS = ("csv", "npz", "hdf5", "parquet", "arrow")
_AXES = GIMBAL_AXES


def log_format(path: str | os.PathLike) -> str:
    """``"csv"``, ``"npz"``, ``"hdf5"``, ``"parquet"`` or ``"arrow"`` from the file name;
    ``ValueError`` otherwise (``-``, standard input/output, needs an explicit format)."""
    if os.fspath(path) == "-":
        raise ValueError("'-' (standard input/output) needs an explicit --format "
                         f"({', '.join(LOG_FORMATS)})")
    ext = pathlib.Path(path).suffix.lower()
    try:
        return _LOG_FORMATS[ext]
    except KeyError:
        raise ValueError(f"unknown log format {ext or '(no extension)'!r} "
                         f"(use .csv, .npz, .h5, .hdf5, .parquet or .arrow)") from None


@dataclass(frozen=True)
class ManifestExperiment:
    """One experiment of a session (all values as given, units in the key names)."""

    name: str
    file: pathlib.Path              # absolute path of the log
    file_as_written: str            # the manifest's ``file`` value
    format: str                     # "csv" | "npz" | "hdf5"
    dither_axis: str | tuple        # "x" | "y" | "z" or a unit 3-vector in G
    psi_deg: float                  # nominal azimuth lock angle
    psi_measured_deg: float | None  # encoder-measured lock angle, if logged
    dither_amplitude_deg: float     # nominal theta0
    dither_period_s: float          # nominal T0
    settle_s: float                 # coarse alignment skipped at the start
    sample_rate_hz: float
    units: Units
    disturbance_hz: tuple = ()
    dither_start_s: float | None = None
    metadata: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    line: int | None = None         # manifest line where the experiment starts
    saturation: float | None = None  # |gyro| at or above which a sample is skipped, in units.rate
    # the gyro's sampling aperture (docs/file-formats.md): each sample the mean rate over
    # [t + end - a, t + end], s; 0, 0: instantaneous rates
    gyro_aperture_s: float = 0.0
    gyro_aperture_end_s: float = 0.0

    @property
    def saturation_rad_s(self) -> float | None:
        """The saturation threshold in rad/s (None: no threshold)."""
        return None if self.saturation is None else self.saturation * self.units.rate_factor
    columns: dict = field(default_factory=dict)   # standard name -> the log's column name

    @property
    def psi_used_deg(self) -> float:
        """The lock angle the solver uses: the measured one when logged, else the nominal."""
        return self.psi_deg if self.psi_measured_deg is None else self.psi_measured_deg

    @property
    def psi_rad(self) -> float:
        return math.radians(self.psi_used_deg)

    @property
    def dither_amplitude_rad(self) -> float:
        return math.radians(self.dither_amplitude_deg)

    @property
    def dither_axis_vector(self) -> tuple:
        return _AXES[self.dither_axis] if isinstance(self.dither_axis, str) else self.dither_axis


@dataclass(frozen=True)
class Manifest:
    """A loaded session manifest."""

    path: pathlib.Path
    schema: str
    sample_rate_hz: float
    units: Units
    experiments: list
    metadata: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    sha256: str = ""

    def experiment(self, name: str) -> ManifestExperiment:
        for e in self.experiments:
            if e.name == name:
                return e
        raise KeyError(name)


class _Doc:
    """The parsed document with its key -> line map, producing located errors."""

    def __init__(self, path: pathlib.Path, lines: dict) -> None:
        self.path = path
        self.lines = lines

    def line(self, keypath: tuple) -> int | None:
        keypath = tuple(keypath)
        while keypath not in self.lines and keypath:
            keypath = keypath[:-1]
        return self.lines.get(keypath)

    def error(self, keypath: tuple, problem: str) -> FileFormatError:
        return FileFormatError(self.path, self.line(keypath), problem)


def _keyname(keypath: tuple) -> str:
    out = ""
    for k in keypath:
        out += f"[{k}]" if isinstance(k, int) else (("." if out else "") + str(k))
    return out


def _number(doc: _Doc, obj: dict, key: str, where: tuple, *, required: bool = True,
            default: Any = None, positive: bool = False, nonnegative: bool = False):
    kp = where + (key,)
    if key not in obj:
        if required:
            raise doc.error(where, f"missing key {_keyname(kp)!r}")
        return default
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise doc.error(kp, f"key {_keyname(kp)!r} must be a number, got {_short(v)}")
    try:
        v = float(v)
    except OverflowError:   # an integer of hundreds of digits
        raise doc.error(kp, f"key {_keyname(kp)!r} must be a finite number, got an integer of "
                            f"{len(str(abs(v)))} digits") from None
    if not math.isfinite(v):
        raise doc.error(kp, f"key {_keyname(kp)!r} must be finite, got {v!r}")
    if positive and not v > 0.0:
        raise doc.error(kp, f"key {_keyname(kp)!r} must be > 0, got {v!r}")
    if nonnegative and v < 0.0:
        raise doc.error(kp, f"key {_keyname(kp)!r} must be >= 0, got {v!r}")
    return v


def _short(v: Any, limit: int = MESSAGE_VALUE_CHARS) -> str:
    """``repr`` of a manifest value for a message, cut to ``limit`` characters."""
    try:
        text = repr(v)
    except (ValueError, RecursionError):   # an int too long to print, a deep structure
        text = f"<{type(v).__name__}>"
    return text if len(text) <= limit else text[:limit - 5] + " ...>"


def _table(doc: _Doc, obj: dict, key: str, where: tuple) -> dict:
    v = obj.get(key, {})
    if not isinstance(v, dict):
        raise doc.error(where + (key,), f"key {_keyname(where + (key,))!r} must be a table/object")
    return v


def _columns(doc: _Doc, obj: dict, where: tuple, base: dict) -> dict:
    """The ``columns`` mapping (standard name -> the log's column name), checked; an
    experiment's own mapping replaces the session's."""
    if "columns" not in obj:
        return dict(base)
    from ._table import ColumnMap

    table = _table(doc, obj, "columns", where)
    try:
        return ColumnMap(table).as_dict()
    except ValueError as err:
        raise doc.error(where + ("columns",), f"{_keyname(where + ('columns',))}: {err}") from None


def _units(doc: _Doc, obj: dict, where: tuple, base: Units) -> Units:
    table = _table(doc, obj, "units", where)
    kp = where + ("units",)
    changes = {}
    for q, name in table.items():
        if q not in _UNIT_TABLES:
            raise doc.error(kp + (q,), f"unknown units key {_keyname(kp + (q,))!r} "
                                       f"(use time, angle, rate)")
        if not isinstance(name, str) or name not in _UNIT_TABLES[q]:
            raise doc.error(kp + (q,), f"unknown {q} unit {_short(name)} in {_keyname(kp + (q,))!r} "
                                       f"(use {', '.join(_UNIT_TABLES[q])})")
        changes[q] = name
    return base.replace(**changes)


def _dither_axis(doc: _Doc, e: dict, where: tuple):
    kp = where + ("dither_axis",)
    if "dither_axis" not in e:
        raise doc.error(where, f"missing key {_keyname(kp)!r}")
    a = e["dither_axis"]
    if isinstance(a, str):
        if a.strip().lower() in _AXES:
            return a.strip().lower()
        raise doc.error(kp, f"bad {_keyname(kp)!r}: {_short(a)} is not x, y, z or a unit 3-vector")
    if (isinstance(a, list) and len(a) == 3
            and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in a)
            and all(math.isfinite(c) for c in a)):
        norm = math.sqrt(sum(float(c) ** 2 for c in a))
        if abs(norm - 1.0) <= 1e-3:
            return tuple(float(c) / norm for c in a)
        raise doc.error(kp, f"bad {_keyname(kp)!r}: {_short(a)} is not a unit vector (norm {norm:.6g})")
    raise doc.error(kp, f"bad {_keyname(kp)!r}: {_short(a)} is not x, y, z or a unit 3-vector")


def _aperture(doc: _Doc, e: dict, where: tuple, period: float, base: float,
              base_end: float) -> tuple:
    """The experiment's ``gyro_aperture_s`` and ``gyro_aperture_end_s`` (its own, else the
    session's), each within a quarter of its dither period (the estimator's bound)."""
    out = []
    for key, default, nonneg in (("gyro_aperture_s", base, True),
                                 ("gyro_aperture_end_s", base_end, False)):
        v = _number(doc, e, key, where, required=False, default=default, nonnegative=nonneg)
        kp = where + (key,) if key in e else (key,)
        if abs(v) > 0.25 * period:
            raise doc.error(kp, f"key {_keyname(kp)!r} is {v!r} s, beyond a quarter of "
                                f"{_keyname(where + ('dither_period_s',))} ({0.25 * period!r} s): "
                                f"a sampling aperture is about one sample interval (units?)")
        out.append(v)
    return tuple(out)


def _warn_unknown(doc: _Doc, obj: dict, known: set, where: tuple) -> dict:
    extra = {k: v for k, v in obj.items() if k not in known}
    for k in extra:
        kp = where + (k,)
        line = doc.line(kp)
        loc = f"{doc.path}:{line}" if line else str(doc.path)
        warnings.warn(f"{loc}: unknown manifest key {_keyname(kp)!r} ignored", UserWarning,
                      stacklevel=4)
    return extra


def _parse(path: pathlib.Path, text: str):
    fmt = pathlib.Path(path).suffix.lower()
    if fmt not in (".json", ".toml"):
        fmt = ".json" if text.lstrip().startswith("{") else ".toml"
    deep = nesting_too_deep(text, MAX_NESTING)
    if deep is not None:
        raise FileFormatError(path, deep, f"arrays/objects nested deeper than {MAX_NESTING} levels")
    if fmt == ".json":
        try:
            return loads_with_lines(text)
        except DuplicateKeyError as err:
            raise FileFormatError(path, err.line, str(err)) from None
        except json.JSONDecodeError as err:
            raise FileFormatError(path, err.lineno, f"invalid JSON: {err.msg} "
                                                    f"(column {err.colno})") from None
        except RecursionError:   # nesting the pre-check did not see (it cannot be fooled far)
            raise FileFormatError(path, None, "arrays/objects nested too deeply") from None
    if tomllib is None:
        raise ImportError("TOML manifests need Python >= 3.11 or the 'tomli' package")
    try:
        value = tomllib.loads(text)
    except RecursionError:
        raise FileFormatError(path, None, "arrays/tables nested too deeply") from None
    except tomllib.TOMLDecodeError as err:
        msg = str(err)
        line = None
        m = re.search(r"\(at line (\d+), column (\d+)\)", msg)
        if m:
            line = int(m.group(1))
            msg = msg[:m.start()].strip() + f" (column {m.group(2)})"
        elif "end of document" in msg:
            line = max(1, text.count("\n"))
        raise FileFormatError(path, line, f"invalid TOML: {msg}") from None
    return value, toml_key_lines(text)


def load_manifest(path: str | os.PathLike, *, check_files: bool = True) -> Manifest:
    """Load and validate a session manifest (``.json`` or ``.toml``; other names are sniffed).

    ``file`` entries are resolved relative to the manifest's directory; with ``check_files``
    (default) a missing log file is an error at the line of its ``file`` key.

    Raises
    ------
    FileFormatError
        Any syntax or schema problem, as ``"FILE:LINE: problem"``.
    OSError
        The manifest itself cannot be read.
    """
    path = pathlib.Path(path)
    data = read_small_file(path, MAX_MANIFEST_BYTES, "session manifest")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as err:
        line = data[:err.start].count(b"\n") + 1
        raise FileFormatError(path, line, "not UTF-8 text") from None
    value, lines = _parse(path, text)
    doc = _Doc(path, lines)
    if not isinstance(value, dict):
        raise doc.error((), "a manifest must be an object/table at the top level")

    if "schema" not in value:
        raise doc.error((), f"missing key 'schema' (expected {SESSION_SCHEMA!r})")
    schema = value["schema"]
    if not isinstance(schema, str) or schema != SESSION_SCHEMA:
        if isinstance(schema, str) and schema.startswith(_SCHEMA_FAMILY):
            problem = (f"unsupported session schema version {schema!r} "
                       f"(this gyrocal reads {SESSION_SCHEMA!r})")
        else:
            problem = f"not a gyrocal session manifest: schema {schema!r} (expected {SESSION_SCHEMA!r})"
        raise doc.error(("schema",), problem)

    fs = _number(doc, value, "sample_rate_hz", (), positive=True)
    saturation = _number(doc, value, "saturation", (), required=False, positive=True)
    aperture = _number(doc, value, "gyro_aperture_s", (), required=False, default=0.0,
                       nonnegative=True)
    aperture_end = _number(doc, value, "gyro_aperture_end_s", (), required=False, default=0.0)
    units = _units(doc, value, (), Units())
    columns = _columns(doc, value, (), {})
    metadata = _table(doc, value, "metadata", ())
    extra = _warn_unknown(doc, value, _TOP_KEYS, ())

    if "experiments" not in value:
        raise doc.error((), "missing key 'experiments'")
    exps = value["experiments"]
    if not isinstance(exps, list) or not exps:
        raise doc.error(("experiments",), "key 'experiments' must be a non-empty list")

    out = []
    names = set()
    base_dir = path.parent
    for i, e in enumerate(exps):
        where = ("experiments", i)
        if not isinstance(e, dict):
            raise doc.error(where, f"{_keyname(where)} must be an object/table")
        if "name" not in e:
            raise doc.error(where, f"missing key {_keyname(where + ('name',))!r}")
        name = e["name"]
        if not isinstance(name, str) or not name.strip():
            raise doc.error(where + ("name",), f"key {_keyname(where + ('name',))!r} must be a "
                                               f"non-empty string, got {_short(name)}")
        if name in names:
            raise doc.error(where + ("name",), f"duplicate experiment name {name!r}")
        names.add(name)
        if "file" not in e:
            raise doc.error(where, f"missing key {_keyname(where + ('file',))!r}")
        file = e["file"]
        if not isinstance(file, str) or not file.strip():
            raise doc.error(where + ("file",), f"key {_keyname(where + ('file',))!r} must be a "
                                               f"non-empty string, got {_short(file)}")
        try:
            fmt = log_format(file)
        except ValueError as err:
            raise doc.error(where + ("file",), f"{_keyname(where + ('file',))}: {err}") from None
        resolved = (base_dir / file).resolve()
        if check_files and not resolved.is_file():
            what = describe_path(resolved)
            what = "not found" if what == "does not exist" else what + ", not a regular file"
            raise doc.error(where + ("file",), f"log file {file!r} of experiment {name!r} "
                                               f"{what} (looked for {resolved})")
        axis = _dither_axis(doc, e, where)
        psi = _number(doc, e, "psi_deg", where)
        psi_meas = _number(doc, e, "psi_measured_deg", where, required=False)
        amp = _number(doc, e, "dither_amplitude_deg", where, positive=True)
        period = _number(doc, e, "dither_period_s", where, positive=True)
        settle = _number(doc, e, "settle_s", where, required=False, default=20.0, nonnegative=True)
        efs = _number(doc, e, "sample_rate_hz", where, required=False, default=fs, positive=True)
        start = _number(doc, e, "dither_start_s", where, required=False)
        eunits = _units(doc, e, where, units)
        esat = _number(doc, e, "saturation", where, required=False, default=saturation,
                       positive=True)
        ecolumns = _columns(doc, e, where, columns)
        eap, eap_end = _aperture(doc, e, where, period, aperture, aperture_end)
        dist = e.get("disturbance_hz", [])
        kp = where + ("disturbance_hz",)
        if not isinstance(dist, list):
            raise doc.error(kp, f"key {_keyname(kp)!r} must be a list of frequencies in Hz")
        for j, f in enumerate(dist):
            if isinstance(f, bool) or not isinstance(f, (int, float)) or not (math.isfinite(f) and f > 0):
                raise doc.error(kp + (j,), f"{_keyname(kp + (j,))} must be a frequency > 0 Hz, got {_short(f)}")
        if len(dist) > MAX_DISTURBANCES:
            raise doc.error(kp, f"key {_keyname(kp)!r} lists {len(dist)} frequencies; "
                                f"at most {MAX_DISTURBANCES} are supported")
        emeta = _table(doc, e, "metadata", where)
        eextra = _warn_unknown(doc, e, _EXP_KEYS, where)
        out.append(ManifestExperiment(
            name=name, file=resolved, file_as_written=file, format=fmt, dither_axis=axis,
            psi_deg=psi, psi_measured_deg=psi_meas, dither_amplitude_deg=amp,
            dither_period_s=period, settle_s=settle, sample_rate_hz=efs, units=eunits,
            disturbance_hz=tuple(float(f) for f in dist), dither_start_s=start,
            metadata=dict(emeta), extra=eextra, line=doc.line(where), saturation=esat,
            columns=ecolumns, gyro_aperture_s=eap, gyro_aperture_end_s=eap_end))

    return Manifest(path=path.resolve(), schema=schema, sample_rate_hz=fs, units=units,
                    experiments=out, metadata=dict(metadata), extra=extra,
                    sha256=hashlib.sha256(data).hexdigest())
