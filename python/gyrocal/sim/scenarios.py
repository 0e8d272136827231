"""Scenario parameters of the reference simulator (SPEC §8).

One flat dataclass, :class:`SimParams`, holds every knob of the simulator.  Field names carry
their unit (``_deg``, ``_s``, ``_hz``, ``_arcsec``, ``_ppm``, ``_deg_h``, ``_deg_rth`` ...);
the simulator converts to SI internally.  A scenario is a named set of field values;
:func:`scenario_params` applies user overrides by field name (``"arw_deg_rth"``) or, for the
dict-valued truth fields, by dotted name (``"misalignment_arcsec.xy"``).  String values (as
from a command line ``--set key=value``) are converted to the field's type.
"""
from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field

from .._names import ANGLE_NAMES, ARCSEC, AXES, SCENARIO_NAMES

__all__ = ["SimParams", "scenario_names", "scenario_params", "PAPER_PLAN"]

MIS_KEYS = ANGLE_NAMES
AXIS_KEYS = AXES

#: The paper's experiment plan (SPEC §4): (name, dither axis in G, azimuth lock angle psi, deg).
PAPER_PLAN = (("east", "x", 90.0), ("north", "x", 0.0), ("azimuth", "z", 0.0))


def _mis_default():
    return {"xy": 62.0, "xz": -41.0, "yx": 35.0, "yz": 58.0, "zx": -27.0, "zy": 49.0}


def _sf_default():
    return {"x": 120.0, "y": -80.0, "z": 60.0}


def _bias_default():
    return {"x": 0.010, "y": -0.008, "z": 0.012}


@dataclass
class SimParams:
    """Every simulator parameter (defaults = scenario ``paper2003``)."""

    # --- site, timing, plan ---------------------------------------------------------------
    latitude_deg: float = 39.0          # geodetic latitude, deg (N positive)
    earth_rate: bool = True             # include the earth rate w_ie (0, cos L, sin L)
    sample_rate_hz: float = 100.0       # log sample rate fs, Hz
    settle_s: float = 20.0              # coarse alignment before the dither starts, s
    dither_s: float = 600.0             # dither time per experiment after settle, s
    experiments: tuple = PAPER_PLAN     # ((name, axis 'x'|'y'|'z', psi_deg), ...)

    # --- dither and its loop ----------------------------------------------------------------
    dither_amplitude_deg: float = 5.0   # theta0, deg
    dither_period_s: float = 20.0       # T0 = 2 pi / w0, s
    dither_loop_hz: float = 5.0         # natural frequency of the 2nd-order dither loop, Hz; 0 = ideal
    dither_loop_zeta: float = 0.7       # damping ratio, 0 < zeta < 1
    coarse_offset_deg: float = 3.0      # gimbal angle offset at t = 0, deg; 0 = no transient
    coarse_tau_s: float = 1.5           # time constant of the critically damped coarse transient, s
    encoder_lsb_arcsec: float = 0.5     # encoder resolution, arcsec; 0 = no quantisation

    # --- ship and platform motion -----------------------------------------------------------
    motion: bool = True                 # master switch: ship motion and azimuth lock error
    heading_deg: float = 15.0           # K0, deg (Rz(K): counter-clockwise positive, see docs)
    heading_amp_deg: float = 5.73       # K1, deg
    heading_period_s: float = 7.0       # T of K = K0 + K1 sin(2 pi t / T + phase), s
    pitch_amp_deg: float = 15.0         # ship pitch amplitude, deg
    pitch_period_s: float = 8.0         # s
    roll_amp_deg: float = 15.0          # ship roll amplitude, deg
    roll_period_s: float = 8.0          # s
    random_phases: bool = True          # draw heading/pitch/roll phases per experiment
    heading_phase_deg: float = 0.0      # used when random_phases is False, deg
    pitch_phase_deg: float = 0.0        # deg
    roll_phase_deg: float = 90.0        # deg
    isolation: float = 1e-4             # residual platform pitch/roll = isolation * ship pitch/roll
    az_lock_error_arcsec: float = 2.0   # peak azimuth lock error (sum of sinusoids), arcsec
    az_lock_error_components: int = 5   # number of sinusoids in the lock error
    az_lock_error_fmin_hz: float = 0.5  # their frequencies: log-uniform in [fmin, fmax], Hz
    az_lock_error_fmax_hz: float = 5.0

    # --- random seas (scenarios sea_lines and swell; docs/simulator.md "Seas") ----------------
    sea_model: str = "sinusoid"         # "sinusoid" (the heading/pitch/roll lines above),
    #                                     "lines" (random multi-tone), "swell" (wave spectrum)
    declare_sea: bool = False           # write the sea's lines as disturbance_hz in the manifest
    declare_aperture: bool = True       # declare the gyro's sampling (the mean rate over each
    #                                     sample interval, centred) as gyro_aperture_s/_end_s
    sea_lines_per_axis: int = 3         # lines per axis (heading, pitch, roll) of "lines"
    sea_period_min_s: float = 5.0       # their periods: log-uniform in [min, max], s
    sea_period_max_s: float = 30.0
    sea_heading_min_deg: float = 3.0    # heading: sum of the line amplitudes, uniform in [min, max], deg
    sea_heading_max_deg: float = 6.0
    sea_tilt_min_deg: float = 5.0       # pitch and roll (ship, before isolation): same, deg
    sea_tilt_max_deg: float = 15.0
    sea_harmonic_guard: float = 0.02    # no line within this fraction of k f0/2 (relative)
    sea_line_spacing_hz: float = 0.002  # lines at least this far apart, Hz (> 1/record for >= 500 s)
    swell_components: int = 300         # sinusoids per axis of "swell"
    swell_fmin_hz: float = 0.02         # band of the synthesised spectrum, Hz
    swell_fmax_hz: float = 0.4
    swell_peak_period_s: float = 10.0   # JONSWAP wind sea: peak period Tp, s
    swell_gamma: float = 3.3            # its peak enhancement factor (1 = Pierson-Moskowitz)
    swell_long_period_s: float = 18.0   # Pierson-Moskowitz long swell: peak period, s
    swell_long_fraction: float = 0.2    # its share of the variance, 0..1
    swell_heading_rms_deg: float = 1.5  # rms ship angles of the swell, deg (before isolation)
    swell_pitch_rms_deg: float = 3.0
    swell_roll_rms_deg: float = 5.0
    autopilot_period_min_s: float = 120.0  # autopilot heading oscillation: period uniform, s
    autopilot_period_max_s: float = 400.0
    autopilot_amp_min_deg: float = 0.5  # and amplitude uniform in [min, max], deg
    autopilot_amp_max_deg: float = 2.0

    # --- gyros ------------------------------------------------------------------------------
    misalignment_arcsec: dict = field(default_factory=_mis_default)  # m_ij = u_i . e_j, arcsec
    scale_factor_ppm: dict = field(default_factory=_sf_default)      # k_i, ppm
    bias_deg_h: dict = field(default_factory=_bias_default)          # constant bias, deg/h
    noise: bool = True                  # master switch: ARW, bias random walk, bias Markov
    arw_deg_rth: float = 0.0005         # angle random walk, deg/sqrt(h)
    bias_rw_deg_h_rth: float = 0.001    # bias (rate) random walk, (deg/h)/sqrt(h)
    bias_markov_deg_h: float = 0.0      # first-order Markov bias, stationary 1-sigma, deg/h
    bias_markov_tau_s: float = 300.0    # its correlation time, s
    ff_lag_s: float = 1e-3              # force-feedback loop time constant, s; 0 = none
    gyro_lsb_rad_s: float = 1e-9        # output quantisation step, rad/s; 0 = none
    gyro_max_rate_deg_s: float = 20.0   # output saturation, deg/s; 0 = none
    quad_nodes: int = 4                 # Gauss-Legendre nodes per sample interval

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["experiments"] = [list(e) for e in self.experiments]
        return d


_LAB = dict(
    heading_deg=0.0, heading_amp_deg=0.0, pitch_amp_deg=0.0, roll_amp_deg=0.0,
)
_MOORED = dict(
    heading_amp_deg=0.3, heading_period_s=9.0,
    pitch_amp_deg=1.0, pitch_period_s=6.0,
    # 11 s, not 10 s: a roll at exactly T0/2 would put its dither sideband on the dither line
    roll_amp_deg=2.0, roll_period_s=11.0,
)
# Seas a crew cannot declare (SPEC §9): the manifest carries no disturbance_hz by default.
_SEA_LINES = dict(sea_model="lines")
_SWELL = dict(sea_model="swell")
_SCENARIOS = {"paper2003": {}, "lab": _LAB, "moored": _MOORED, "sea_lines": _SEA_LINES,
              "swell": _SWELL}
SEA_MODELS = ("sinusoid", "lines", "swell")
# The command line lists gyrocal._names.SCENARIO_NAMES without importing the simulator; a
# scenario added here must be added there too (and the reverse).
if tuple(_SCENARIOS) != SCENARIO_NAMES:
    raise ImportError(f"gyrocal._names.SCENARIO_NAMES {SCENARIO_NAMES} differs from the "
                      f"simulator's scenarios {tuple(_SCENARIOS)}")


def scenario_names() -> list[str]:
    """Names accepted by :func:`scenario_params` and ``simulate``."""
    return list(SCENARIO_NAMES)


def _parse_bool(key, v):
    if isinstance(v, bool):
        return v
    if isinstance(v, (int, float)) and v in (0, 1):
        return bool(v)
    if isinstance(v, str) and v.strip().lower() in ("1", "true", "yes", "on"):
        return True
    if isinstance(v, str) and v.strip().lower() in ("0", "false", "no", "off"):
        return False
    raise ValueError(f"parameter {key!r}: cannot interpret {v!r} as a boolean")


def _coerce(key, template, v):
    """Convert ``v`` to the type of ``template`` (the default value of field ``key``)."""
    try:
        if isinstance(template, bool):
            return _parse_bool(key, v)
        if isinstance(template, int):
            if isinstance(v, str):
                v = float(v)
            if float(v) != int(v):
                raise ValueError
            return int(v)
        if isinstance(template, float):
            if isinstance(v, bool):
                raise ValueError
            return float(v)
        if isinstance(template, str):
            if not isinstance(v, str):
                raise ValueError
            return v
    except (TypeError, ValueError):
        raise ValueError(f"parameter {key!r}: expected {type(template).__name__}, got {v!r}") from None
    return v


def _norm_plan(v):
    if isinstance(v, str):
        v = json.loads(v)
    plan = []
    for e in v:
        name, axis, psi = e
        if axis not in AXIS_KEYS:
            raise ValueError(f"parameter 'experiments': dither axis {axis!r} not one of x, y, z")
        plan.append((str(name), str(axis), float(psi)))
    names = [p[0] for p in plan]
    if len(set(names)) != len(names) or not plan:
        raise ValueError("parameter 'experiments': names must be unique and the plan non-empty")
    return tuple(plan)


def _validate(p: SimParams):
    def need(cond, msg):
        if not cond:
            raise ValueError(msg)

    for k, v in dataclasses.asdict(p).items():
        if isinstance(v, float):
            need(math.isfinite(v), f"parameter {k!r} must be finite, got {v!r}")
    need(p.sample_rate_hz > 0, "sample_rate_hz must be > 0")
    need(p.settle_s >= 0 and p.dither_s >= 0, "settle_s and dither_s must be >= 0")
    need(round((p.settle_s + p.dither_s) * p.sample_rate_hz) >= 1, "record has no samples")
    need(p.dither_period_s > 0, "dither_period_s must be > 0")
    need(p.dither_loop_hz >= 0, "dither_loop_hz must be >= 0")
    need(p.dither_loop_hz == 0 or 0 < p.dither_loop_zeta < 1, "dither_loop_zeta must be in (0, 1)")
    need(p.coarse_tau_s > 0 or p.coarse_offset_deg == 0, "coarse_tau_s must be > 0")
    need(p.heading_period_s > 0 and p.pitch_period_s > 0 and p.roll_period_s > 0,
         "motion periods must be > 0")
    need(p.az_lock_error_components >= 0, "az_lock_error_components must be >= 0")
    need(0 < p.az_lock_error_fmin_hz <= p.az_lock_error_fmax_hz, "need 0 < az_lock_error_fmin_hz <= fmax")
    need(p.arw_deg_rth >= 0 and p.bias_rw_deg_h_rth >= 0 and p.bias_markov_deg_h >= 0,
         "noise levels must be >= 0")
    need(p.bias_markov_tau_s > 0, "bias_markov_tau_s must be > 0")
    need(p.ff_lag_s >= 0 and p.gyro_lsb_rad_s >= 0 and p.gyro_max_rate_deg_s >= 0
         and p.encoder_lsb_arcsec >= 0, "lag, LSBs and max rate must be >= 0")
    need(1 <= p.quad_nodes <= 16, "quad_nodes must be in 1..16")
    need(p.sea_model in SEA_MODELS, f"sea_model must be one of {', '.join(SEA_MODELS)}, got {p.sea_model!r}")
    need(p.sea_lines_per_axis >= 0, "sea_lines_per_axis must be >= 0")
    need(0 < p.sea_period_min_s <= p.sea_period_max_s, "need 0 < sea_period_min_s <= sea_period_max_s")
    need(0 <= p.sea_heading_min_deg <= p.sea_heading_max_deg
         and 0 <= p.sea_tilt_min_deg <= p.sea_tilt_max_deg, "sea amplitude ranges need 0 <= min <= max")
    need(0 <= p.sea_harmonic_guard < 0.5, "sea_harmonic_guard must be in [0, 0.5)")
    need(p.sea_line_spacing_hz >= 0, "sea_line_spacing_hz must be >= 0")
    need(p.swell_components >= 1, "swell_components must be >= 1")
    need(0 < p.swell_fmin_hz < p.swell_fmax_hz, "need 0 < swell_fmin_hz < swell_fmax_hz")
    need(p.swell_peak_period_s > 0 and p.swell_long_period_s > 0, "swell periods must be > 0")
    need(p.swell_gamma >= 1, "swell_gamma must be >= 1")
    need(0 <= p.swell_long_fraction <= 1, "swell_long_fraction must be in [0, 1]")
    need(min(p.swell_heading_rms_deg, p.swell_pitch_rms_deg, p.swell_roll_rms_deg) >= 0,
         "swell rms angles must be >= 0")
    need(0 < p.autopilot_period_min_s <= p.autopilot_period_max_s,
         "need 0 < autopilot_period_min_s <= autopilot_period_max_s")
    need(0 <= p.autopilot_amp_min_deg <= p.autopilot_amp_max_deg, "need 0 <= autopilot_amp_min_deg <= max")
    mis = p.misalignment_arcsec
    for i in AXIS_KEYS:
        off = [mis[k] for k in MIS_KEYS if k[0] == i]
        s = sum((a * ARCSEC) ** 2 for a in off)
        need(s < 1.0, f"misalignments of gyro {i} leave no unit input axis")
    for k in AXIS_KEYS:
        need(p.scale_factor_ppm[k] > -1e6, "scale factor error must be > -1e6 ppm")


def scenario_params(name: str, overrides: dict | None = None) -> SimParams:
    """Parameters of scenario ``name`` with ``overrides`` applied.

    ``overrides`` maps field names (or ``"misalignment_arcsec.xy"``-style dotted names for the
    dict fields) to values.  An unknown scenario, key or sub-key raises ``ValueError`` naming it.
    """
    if name not in _SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(_SCENARIOS)}")
    p = SimParams(**_SCENARIOS[name])
    fields = {f.name for f in dataclasses.fields(SimParams)}
    dict_keys = {"misalignment_arcsec": MIS_KEYS, "scale_factor_ppm": AXIS_KEYS, "bias_deg_h": AXIS_KEYS}
    for key, value in (overrides or {}).items():
        top, _, sub = str(key).partition(".")
        if top not in fields:
            raise ValueError(f"unknown simulator parameter {key!r}")
        if top in dict_keys:
            cur = dict(getattr(p, top))
            if sub:
                items = {sub: value}
            elif isinstance(value, dict):
                items = value
            elif isinstance(value, str):
                items = json.loads(value)
            else:
                raise ValueError(f"parameter {key!r}: expected a dict or a '{top}.<key>' name")
            for k, v in items.items():
                if k not in dict_keys[top]:
                    raise ValueError(f"unknown simulator parameter {top + '.' + str(k)!r}")
                cur[k] = _coerce(f"{top}.{k}", 0.0, v)
            setattr(p, top, cur)
        elif sub:
            raise ValueError(f"unknown simulator parameter {key!r}")
        elif top == "experiments":
            p.experiments = _norm_plan(value)
        else:
            setattr(p, top, _coerce(top, getattr(SimParams(), top), value))
    _validate(p)
    return p
