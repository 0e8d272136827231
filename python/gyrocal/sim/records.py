"""Result containers of the simulator (the API other modules use)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["SimExperiment", "SimTruth", "SimSession"]


@dataclass
class SimExperiment:
    name: str
    dither_axis: str            # "x" or "z" (G axis)
    psi_deg: float              # azimuth lock angle, deg
    settle_s: float             # coarse alignment before the dither starts, s
    dither_amplitude_deg: float  # nominal theta0, deg
    dither_period_s: float      # nominal T0, s
    t: np.ndarray               # (n,) s
    dither: np.ndarray          # (n,) rad, encoder angle (quantised)
    dither_cmd: np.ndarray      # (n,) rad, dither command
    gyro: np.ndarray            # (n, 3) rad/s, C-contiguous float64
    disturbance_hz: list = field(default_factory=list)  # declared sea lines (declare_sea), Hz
    sea: dict = field(default_factory=dict)  # truth of the sea: lines_hz (what declare_sea
    #                                          would declare), drawn lines / autopilot
    # the declared sampling aperture (estimator options of the same names, s): each gyro
    # sample the mean rate over [t + end - a, t + end]; 0, 0: instantaneous (or undeclared)
    gyro_aperture_s: float = 0.0
    gyro_aperture_end_s: float = 0.0


@dataclass
class SimTruth:
    M: np.ndarray                   # (3, 3) forward model, omega_meas = M omega_P + b
    misalignment_arcsec: dict       # xy, xz, yx, yz, zx, zy
    scale_factor_ppm: dict          # x, y, z
    bias_rad_s: np.ndarray          # (3,) constant bias (drift excluded)
    arw_rad_rts: float              # white rate noise density used, rad/sqrt(s)


@dataclass
class SimSession:
    scenario: str
    seed: int
    sample_rate_hz: float
    experiments: list
    truth: SimTruth
    params: dict

    def true_coupling(self, experiment: SimExperiment) -> np.ndarray:
        """The couplings an experiment measures, from the true model (SPEC section 2).

        Parameters
        ----------
        experiment : SimExperiment
            One of this session's experiments.

        Returns
        -------
        numpy.ndarray
            ``(3,)`` couplings ``c = M d`` with ``d = Rz(psi)^T a`` the dither axis in the
            platform frame: what an estimator should report for each gyro (dimensionless).
        """
        from ..plausibility import dither_direction

        return np.asarray(self.truth.M, float) @ dither_direction(experiment.dither_axis, experiment.psi_deg)
