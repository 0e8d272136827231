"""One source of truth between C and Python (issue 11): the header's constants and the C
config defaults come from _core, typed errors carry their fields, shared names live in
gyrocal._names."""
from __future__ import annotations

import ast
import inspect
import math
import pathlib
import pickle
import re

import numpy as np
import pytest

import gyrocal
from gyrocal import _core, _names

ROOT = pathlib.Path(__file__).resolve().parents[2]
HEADER = (ROOT / "libgyrocal" / "include" / "gyrocal" / "gyrocal.h").read_text()
PKG = pathlib.Path(gyrocal.__file__).parent


def test_status_codes_flags_methods_and_limits_are_the_headers():
    # parsed from the header text, independently of the bindings
    status = {m.group(1): int(m.group(2))
              for m in re.finditer(r"^\s*GYROCAL_(OK|E_[A-Z_]+) = (\d+)", HEADER, re.M)}
    assert status and _core.STATUS == status
    for name, code in status.items():
        assert getattr(_core, name) == code
        assert _core.strerror(code)  # every code has a description
    flags = {m.group(1): int(m.group(2), 16)
             for m in re.finditer(r"^#define GYROCAL_FLAG_([A-Z_]+) 0x([0-9a-f]+)u", HEADER, re.M)}
    assert flags and _core.FLAGS == flags
    assert gyrocal.FLAG_NAMES == {bit: name for name, bit in flags.items()}
    methods = {m.group(1).lower(): int(m.group(2))
               for m in re.finditer(r"GYROCAL_METHOD_([A-Z]+) = (\d+)", HEADER)}
    assert _core.METHODS == methods
    assert _names.METHODS == tuple(methods)          # CLI choices, the C default first
    for name in ("MAX_CHANNELS", "MAX_DISTURBANCES", "MAX_FOUND_LINES", "BUTTER_MAX_ORDER"):
        value = int(re.search(rf"^#define GYROCAL_{name} (\d+)", HEADER, re.M).group(1))
        assert getattr(_core, name) == value
    from gyrocal.files import manifest
    assert manifest.MAX_DISTURBANCES == _core.MAX_DISTURBANCES


def test_dither_estimator_defaults_are_the_c_config_defaults():
    defaults = _core.estimator_defaults()
    params = inspect.signature(gyrocal.DitherEstimator).parameters
    optional = {k: p.default for k, p in params.items() if p.default is not inspect.Parameter.empty}
    # every optional keyword is a C config field, and every C default is a keyword
    assert set(optional) == set(defaults)
    for k, v in defaults.items():
        assert optional[k] == v, k
    # and the C side accepts every default back unchanged
    _core.Estimator({"sample_rate_hz": 100.0, "dither_period_s": 20.0,
                     "dither_amplitude_rad": 0.1, **{k: (list(v) if k == "disturbance_hz" else v)
                                                     for k, v in defaults.items()}})


def test_time_error_carries_the_offending_sample_index():
    est = gyrocal.DitherEstimator(100.0, 20.0, math.radians(5.0))
    t = np.arange(100) * 0.01
    est.push(t, np.zeros(100), np.zeros((100, 3)))
    t2 = (np.arange(100) + 100) * 0.01
    t2[37:] += 0.01                                   # a gap before local sample 37
    with pytest.raises(gyrocal.TimeError) as info:
        est.push(t2, np.zeros(100), np.zeros((100, 3)))
    err = info.value
    assert (err.sample_index, err.chunk_index) == (137, 37)
    assert est.samples == 137                         # the samples before it were kept
    back = pickle.loads(pickle.dumps(err))
    assert (back.sample_index, back.chunk_index, str(back)) == (137, 37, str(err))
    # the very first sample non-finite: index 0 of both
    est2 = gyrocal.DitherEstimator(100.0, 20.0, math.radians(5.0))
    with pytest.raises(gyrocal.TimeError) as info:
        est2.push([math.nan, 0.01], [0.0, 0.0], np.zeros((2, 3)))
    assert (info.value.sample_index, info.value.chunk_index) == (0, 0)


def test_insufficient_data_error_keeps_its_partial_result_through_pickle():
    est = gyrocal.DitherEstimator(100.0, 20.0, math.radians(5.0), settle_s=0.0)
    est.push(np.arange(300) * 0.01, np.zeros(300), np.zeros((300, 3)))
    with pytest.raises(gyrocal.InsufficientDataError) as info:
        est.result()
    assert info.value.result is not None and info.value.result.periods == 0
    back = pickle.loads(pickle.dumps(info.value))
    assert type(back) is type(info.value) and back.result.periods == 0


def test_calibration_does_not_parse_error_text():
    # the typed fields replace the regex over the C message
    src = (PKG / "calibration.py").read_text()
    assert "import re" not in src and "sample_index" in src


def _imports(path: pathlib.Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {("." * n.level) + (n.module or "") for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}


def test_cli_subcommands_do_not_import_the_dispatcher():
    from gyrocal import cli
    from gyrocal.cli import _usage
    assert cli.UsageError is _usage.UsageError
    for name in ("apply", "calibrate", "simulate", "montecarlo", "demo", "progress"):
        assert "._main" not in _imports(PKG / "cli" / f"{name}.py"), name


def test_shared_names_are_defined_once():
    from gyrocal import calibration, solver
    from gyrocal.cli import demo, montecarlo
    from gyrocal.files import calibration_file, units
    from gyrocal.sim import gyro_model, scenarios, ship_motion, simulator
    assert _names.ANGLE_NAMES == ("xy", "xz", "yx", "yz", "zx", "zy")
    for mod, attr in ((solver, "ANGLE_NAMES"), (calibration_file, "MISALIGNMENT_KEYS"),
                      (scenarios, "MIS_KEYS"), (demo, "ANGLES"), (montecarlo, "ANGLES"),
                      (calibration, "ANGLES")):
        assert getattr(mod, attr) is _names.ANGLE_NAMES, mod.__name__
    for mod, attr in ((calibration_file, "AXIS_KEYS"), (scenarios, "AXIS_KEYS"),
                      (calibration, "AXES")):
        assert getattr(mod, attr) is _names.AXES, mod.__name__
    for mod in (units, gyro_model, ship_motion, simulator):
        assert mod.ARCSEC is _names.ARCSEC, mod.__name__
    assert _names.ARCSEC == math.pi / 648000.0 and _names.ARCSEC * _names.ARCSEC_PER_RAD == 1.0
    assert calibration.ARCSEC_PER_RAD is _names.ARCSEC_PER_RAD
    # no module of the package writes the numbers out again
    for path in PKG.rglob("*.py"):
        if path.name == "_names.py" or "reference" in path.parts:
            continue  # the reference estimators are an independent implementation on purpose
        text = path.read_text()
        assert "648000" not in text, path
        assert '("xy", "xz", "yx", "yz", "zx", "zy")' not in text, path
