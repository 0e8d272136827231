"""``simulate``: one session (the paper's experiment plan) of a gimballed platform INS.

Per experiment (own record, t = 0 at its start):
    R_NP(t) = Rz(K) Rx(iso p) Ry(iso r) Rz(a_lock) R_a(theta) Rz(psi)
    omega_P = (R_NP^T dR_NP/dt)^vee + R_NP^T Omega_ie^N      (exact, see kinematics)
    gyro_n  = Q( sat( lag( mean_{[t_n - dt/2, t_n + dt/2]} M omega_P ) + b + drift_n + w_n ) )
    dither_n = Q_enc( theta(t_n) ),  dither_cmd_n = u(t_n)
"""
from __future__ import annotations

import numpy as np

from . import gyro_model
from .dither_loop import GimbalAngle
from .kinematics import body_rate, earth_rate_enu, axis_index
from .records import SimExperiment, SimSession, SimTruth
from .scenarios import scenario_params
from .ship_motion import ShipMotion

from .._names import ARCSEC  # defined once for the whole package
DEG = np.pi / 180.0
#: (deg/sqrt(h)) -> rad/sqrt(s)
DEG_RTH = DEG / 60.0
#: ((deg/h)/sqrt(h)) -> (rad/s)/sqrt(s)
DEG_H_RTH = DEG / 3600.0 / 60.0

__all__ = ["simulate", "platform_factors", "platform_body_rate", "experiment_streams",
           "sea_stream"]


def experiment_streams(seed: int, index: int):
    """Independent generators (motion, bias drift, white noise) of experiment ``index``."""
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(index),))
    return [np.random.default_rng(s) for s in ss.spawn(3)]


def sea_stream(seed: int, index: int) -> np.random.Generator:
    """The random seas' own generator of experiment ``index``: the fourth child of the
    experiment's seed sequence (``experiment_streams`` keeps the first three), so adding the
    seas left every earlier scenario's draws untouched."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(index), 3)))


def platform_factors(t, motion: ShipMotion, gimbal: GimbalAngle, dither_axis, psi_rad):
    """Elementary rotation factors of R_NP(t) (see module docstring)."""
    th, thd = gimbal.evaluate(t)
    f = motion.factors(t)
    f.append((axis_index(dither_axis), th, thd))
    f.append((2, psi_rad, 0.0))
    return f


def platform_body_rate(t, motion, gimbal, dither_axis, psi_rad, omega_ie_n):
    t = np.asarray(t, dtype=float)
    return body_rate(platform_factors(t, motion, gimbal, dither_axis, psi_rad), omega_ie_n, t.size)


def _experiment(p, index, name, axis, psi_deg, seed, M, bias, arw):
    rng_motion, rng_drift, rng_white = experiment_streams(seed, index)
    fs = p.sample_rate_hz
    dt = 1.0 / fs
    n = int(round((p.settle_s + p.dither_s) * fs))
    t = np.arange(n) / fs
    motion = ShipMotion.from_params(p, rng_motion, sea_stream(seed, index))
    gimbal = GimbalAngle.from_params(p)
    psi = psi_deg * DEG
    w_ie = earth_rate_enu(p.latitude_deg * DEG) if p.earth_rate else np.zeros(3)

    def rate(tt):
        return platform_body_rate(tt, motion, gimbal, axis, psi, w_ie)

    w_mean = gyro_model.interval_mean(rate, t, dt, gimbal.breakpoints(), p.quad_nodes)
    g = gyro_model.ff_lag(w_mean @ M.T, p.ff_lag_s, dt)
    g = g + bias
    on = 1.0 if p.noise else 0.0
    g += gyro_model.bias_drift(n, dt, on * p.bias_rw_deg_h_rth * DEG_H_RTH,
                               on * p.bias_markov_deg_h * DEG / 3600.0, p.bias_markov_tau_s,
                               rng_drift)
    white = rng_white.standard_normal((n, 3))
    if arw > 0.0:
        g += (arw / np.sqrt(dt)) * white
    g = gyro_model.output_stage(g, p.gyro_lsb_rad_s, p.gyro_max_rate_deg_s * DEG)

    theta, _ = gimbal.evaluate(t)
    q = p.encoder_lsb_arcsec * ARCSEC
    enc = np.round(theta / q) * q if q > 0.0 else theta
    return SimExperiment(
        name=name, dither_axis=axis, psi_deg=float(psi_deg), settle_s=float(p.settle_s),
        dither_amplitude_deg=float(p.dither_amplitude_deg),
        dither_period_s=float(p.dither_period_s),
        t=t, dither=np.ascontiguousarray(enc), dither_cmd=gimbal.command(t), gyro=g,
        disturbance_hz=list(motion.disturbance_hz) if p.declare_sea else [],
        sea=dict(motion.sea, lines_hz=list(motion.disturbance_hz)),
        # interval_mean above: each sample is the mean over [t_n - dt/2, t_n + dt/2]
        gyro_aperture_s=dt if p.declare_aperture else 0.0,
        gyro_aperture_end_s=0.5 * dt if p.declare_aperture else 0.0,
    )


def simulate(scenario: str = "paper2003", seed: int = 0, duration_s: float | None = None,
             overrides: dict | None = None) -> SimSession:
    """Simulate the paper's calibration session for ``scenario``.

    ``duration_s``: seconds of dither per experiment after the settle time (None: the
    scenario's ``dither_s``); ``overrides``: parameter overrides (see ``scenario_params``).
    """
    ov = dict(overrides or {})
    if duration_s is not None:
        ov["dither_s"] = duration_s
    p = scenario_params(scenario, ov)
    M = gyro_model.misalignment_matrix(p.misalignment_arcsec, p.scale_factor_ppm)
    bias = np.array([p.bias_deg_h[k] for k in "xyz"]) * gyro_model.DEG_H
    arw = p.arw_deg_rth * DEG_RTH if p.noise else 0.0
    exps = [_experiment(p, i, name, axis, psi, seed, M, bias, arw)
            for i, (name, axis, psi) in enumerate(p.experiments)]
    truth = SimTruth(M=M, misalignment_arcsec=dict(p.misalignment_arcsec),
                     scale_factor_ppm=dict(p.scale_factor_ppm), bias_rad_s=bias,
                     arw_rad_rts=float(arw))
    return SimSession(scenario=scenario, seed=int(seed), sample_rate_hz=float(p.sample_rate_hz),
                      experiments=exps, truth=truth, params=p.to_dict())
