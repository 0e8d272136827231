"""Write a simulated session as SPEC §6 files (manifest, one CSV per experiment, truth)."""
from __future__ import annotations

import json
import os
import pathlib
import tempfile

import numpy as np

from .records import SimSession
from .version import SIM_VERSION

__all__ = ["write_session", "SESSION_SCHEMA", "TRUTH_SCHEMA"]

SESSION_SCHEMA = "gyrocal.session/1"
TRUTH_SCHEMA = "gyrocal.sim_truth/1"
CSV_HEADER = "t,dither,dither_cmd,gx,gy,gz"


def _atomic_write(path: pathlib.Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name + ".", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a session is an ordinary file
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _csv_text(e) -> str:
    # repr() of a Python float is the shortest string that reads back to the same double
    # (exact round trip, like %.17g, without the noise digits)
    cols = np.column_stack([e.t, e.dither, e.dither_cmd, e.gyro]).astype(np.float64)
    body = "\n".join(",".join(map(repr, row)) for row in cols.tolist())
    return CSV_HEADER + "\n" + body + ("\n" if body else "")


def _json(obj) -> str:
    return json.dumps(obj, indent=2, allow_nan=False) + "\n"


def _aperture(e) -> dict:
    """The manifest keys of an experiment's declared sampling aperture (none if undeclared)."""
    a, end = float(getattr(e, "gyro_aperture_s", 0.0)), float(getattr(e, "gyro_aperture_end_s", 0.0))
    return {"gyro_aperture_s": a, "gyro_aperture_end_s": end} if a or end else {}


def write_session(session: SimSession, directory, truth: bool = False,
                  overwrite: bool = False) -> pathlib.Path:
    """Write ``session.json`` and ``<name>.csv`` per experiment (and ``truth.json`` if
    ``truth``) into ``directory`` (created if missing).  Every file is written atomically
    (temporary file in the same directory + ``os.replace``), the manifest last.  Raises
    ``FileExistsError`` if any of these files exists, unless ``overwrite``.
    Returns the path of ``session.json``."""
    d = pathlib.Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    manifest = d / "session.json"
    files = [d / f"{e.name}.csv" for e in session.experiments]
    targets = [manifest] + files + ([d / "truth.json"] if truth else [])
    if not overwrite:
        existing = [str(p) for p in targets if p.exists()]
        if existing:
            raise FileExistsError(f"refusing to overwrite {', '.join(existing)} (pass overwrite=True)")

    entries = []
    for e, path in zip(session.experiments, files):
        _atomic_write(path, _csv_text(e))
        entry = {
            "name": e.name, "file": path.name, "dither_axis": e.dither_axis,
            "psi_deg": float(e.psi_deg), "dither_amplitude_deg": float(e.dither_amplitude_deg),
            "dither_period_s": float(e.dither_period_s), "settle_s": float(e.settle_s),
        }
        if e.disturbance_hz:    # only a declared sea (declare_sea=true) is written
            entry["disturbance_hz"] = [float(f) for f in e.disturbance_hz]
        aperture = _aperture(e)
        if aperture != _aperture(session.experiments[0]):   # else the session's, below
            entry.update(aperture or {"gyro_aperture_s": 0.0, "gyro_aperture_end_s": 0.0})
        entries.append(entry)
    if truth:
        tr = session.truth
        _atomic_write(d / "truth.json", _json({
            "schema": TRUTH_SCHEMA,
            "M": np.asarray(tr.M, float).tolist(),
            "misalignment_arcsec": {k: float(v) for k, v in tr.misalignment_arcsec.items()},
            "scale_factor_ppm": {k: float(v) for k, v in tr.scale_factor_ppm.items()},
            "bias_rad_s": np.asarray(tr.bias_rad_s, float).tolist(),
            "arw_rad_rts": float(tr.arw_rad_rts),
            # the sea each experiment had (declared or not): lines, drawn lines, autopilot
            "sea": {e.name: e.sea for e in session.experiments},
        }))
    _atomic_write(manifest, _json({
        "schema": SESSION_SCHEMA,
        "sample_rate_hz": float(session.sample_rate_hz),
        "units": {"time": "s", "angle": "rad", "rate": "rad/s"},
        **_aperture(session.experiments[0]),
        "experiments": entries,
        "metadata": {
            "scenario": session.scenario, "seed": int(session.seed),
            "simulator": "gyrocal.sim", "simulator_version": SIM_VERSION,
            "params": session.params,
        },
    }))
    return manifest
