"""Method ``ls``: least squares over whole dither periods against the measured dither angle.

Whole-array transcription of docs/estimators.md ("Method ls"): per-sample regressors, block
sums (``np.add.reduceat``), per-period normal equations ``A_k, b_k``, their sums, the
uncertainty sums ``Q, v, s, trF``, the equilibrated solve and the phasor read-out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .common import (
    FLAG_AMPLITUDE_OFF, FLAG_FEW_PERIODS, FLAG_FREQUENCY_OFF, FLAG_NO_DITHER, FLAG_NONFINITE,
    FLAG_SATURATED, FLAG_SEA_OFF, FLAG_SPIKES, EstimatorConfig, EstimatorResult,
    InsufficientDataError, NoDitherError, bad_samples, block_length, check_inputs, check_times,
    period_bounds, poly_slice,
    regressor_matrix, wrap_pi,
)
from .spikes import spike_mask

__all__ = ["estimate_ls", "fit_series", "SeriesFit", "RCOND_MIN", "NO_DITHER_FRACTION"]

RCOND_MIN = 1e-12
NO_DITHER_FRACTION = 0.05


@dataclass(frozen=True)
class SeriesFit:
    """The regression of S series (columns) over K complete periods."""
    K: int
    P: int
    samples_used: int          # samples in the blocks that were kept
    x: np.ndarray              # (P, S) coefficients
    A: np.ndarray              # (P, P)
    A_inv: np.ndarray          # (P, P)
    phasor: np.ndarray         # (S,) complex centre phasor X = p_c - i p_s
    slope: np.ndarray          # (S,) complex slope phasor X1 = x2 - i x3
    sigma2: np.ndarray         # (S,) white-equivalent per-sample variance at the dither line
    Z: np.ndarray              # (S,) sum_k |b_k[F] - A_k[F,:] x|^2 (used for sigma2)
    Z_expanded: np.ndarray     # (S,) the same as the doc writes it: s - 2 x.v + x.Q.x
    dof: float                 # trF - tr(A^-1 Q)
    cov_pc_ps: np.ndarray      # (S, 2, 2) covariance of (p_c, p_s)
    ubar: float


def _block_layout(bounds: np.ndarray, D: int):
    """Blocks restart at every period boundary.  Returns block starts (in m), lengths, and the
    index of each period's first block."""
    lens = np.diff(bounds)
    nb = -(-lens // D)                       # ceil(len / D), >= 1 since every period has >= 2 samples
    first = np.cumsum(nb) - nb               # index of each period's first block
    j = np.arange(int(nb.sum())) - np.repeat(first, nb)
    starts = np.repeat(bounds[:-1], nb) + j * D
    ends = np.minimum(starts + D, np.repeat(bounds[1:], nb))
    return starts, ends - starts, first


def fit_series(config: EstimatorConfig, bounds: np.ndarray, bad: np.ndarray,
               series: np.ndarray) -> SeriesFit:
    """Least-squares fit of ``series`` (shape (bounds[-1], S), used samples m = 0..) over the
    complete periods given by ``bounds``; ``bad`` flags samples whose block is dropped."""
    K = len(bounds) - 1
    if K < 2:
        raise InsufficientDataError(f"{K} complete dither period(s); at least 2 are needed")
    n = int(bounds[-1])
    D = block_length(config)
    starts, L, first = _block_layout(bounds, D)

    # per-sample regressors and block sums
    R = regressor_matrix(config, np.arange(n, dtype=float))          # (n, P)
    P = R.shape[1]
    Rb = np.add.reduceat(R, starts, axis=0)                         # (B, P)
    with np.errstate(invalid="ignore"):
        Yb = np.add.reduceat(series, starts, axis=0)                # (B, S)
    good = np.add.reduceat(bad.astype(np.int64), starts) == 0       # block has no bad sample

    # weights 1/L_b, applied as 1/sqrt(L_b) on both factors; dropped blocks get weight 0
    w = np.where(good, 1.0 / np.sqrt(L), 0.0)
    Rw = Rb * w[:, None]
    Yw = np.where(good[:, None], Yb, 0.0) * w[:, None]

    # raised-cosine taper over R_eff = min(taper_periods, K // 3) periods at both ends,
    # evaluated at each block's centre (in periods from t_start)
    N0 = config.samples_per_period
    R_eff = min(int(config.taper_periods), K // 3)
    taper = np.ones(len(L))
    if R_eff > 0:
        centre = (starts + 0.5 * (L - 1)) / N0
        u_end = bounds[-1] / N0

        def ramp(xv):
            return np.where(xv < R_eff, 0.5 * (1.0 - np.cos(np.pi * xv / R_eff)), 1.0)

        taper = ramp(centre) * ramp(u_end - centre)

    # per-period (unweighted) normal equations, and the weighted totals
    A_k = np.add.reduceat(Rw[:, :, None] * Rw[:, None, :], first, axis=0)   # (K, P, P)
    b_k = np.add.reduceat(Rw[:, :, None] * Yw[:, None, :], first, axis=0)   # (K, P, S)
    A = np.einsum("b,bp,bq->pq", taper, Rw, Rw)
    A2 = np.einsum("b,bp,bq->pq", taper ** 2, Rw, Rw)
    b = np.einsum("b,bp,bs->ps", taper, Rw, Yw)

    # equilibrated solve
    d = np.sqrt(np.diag(A))
    if not np.all(np.isfinite(d)) or np.any(d <= 0):
        raise InsufficientDataError("a regressor has no data (all its blocks were dropped)")
    Ae = A / np.outer(d, d)
    try:
        Ae_inv = np.linalg.inv(Ae)
    except np.linalg.LinAlgError:
        raise InsufficientDataError("singular normal equations") from None
    rcond = 1.0 / (np.linalg.norm(Ae, 1) * np.linalg.norm(Ae_inv, 1))
    if not rcond >= RCOND_MIN:
        raise InsufficientDataError(f"normal equations ill-conditioned (rcond {rcond:.3g} < {RCOND_MIN})")
    x = np.linalg.solve(Ae, b / d[:, None]) / d[:, None]
    A_inv = Ae_inv / np.outer(d, d)
    cov_x = A_inv @ A2 @ A_inv          # covariance of x per unit noise variance

    # phasors at the centre
    ubar = K / 2.0
    p_c = x[0] + x[2] * ubar
    p_s = x[1] + x[3] * ubar
    phasor = p_c - 1j * p_s
    slope = x[2] - 1j * x[3]

    # noise at the dither line from batch residual projections: batches of B = 2^l periods,
    # the largest l <= 23 that leaves >= 8 complete batches (l = 0 if none does)
    F = slice(0, 2)
    level = max([l for l in range(24) if K // 2 ** l >= 8] or [0])
    B = 2 ** level
    nb = K // B
    # Hann window h over each period for the noise rows: sin^2(pi (c + 1/2) / N_k) at each
    # block's centre c (samples from its period's start), N_k the period's length
    period_of_block = np.repeat(np.arange(K), np.diff(np.append(first, len(L))))
    p_start = bounds[:-1][period_of_block]
    p_len = np.diff(bounds)[period_of_block]
    c_local = (starts - p_start) + 0.5 * (L - 1)
    h = np.sin(np.pi * (c_local + 0.5) / p_len) ** 2

    def per_batch(weights, Y=None, cols=None):
        right = Rw if Y is None else Y
        per_k = np.add.reduceat((weights[:, None] * Rw[:, F])[:, :, None] * right[:, None, :], first, axis=0)
        if cols is not None:
            per_k = per_k[:, :, cols]
        return per_k[: nb * B].reshape(nb, B, *per_k.shape[1:]).sum(axis=1)

    A_bh = per_batch(h)                      # (nb, 2, P) h-windowed F rows
    A_bh2 = per_batch(h ** 2, cols=F)        # (nb, 2, 2)
    A_bhw = per_batch(h * taper)             # (nb, 2, P)
    b_bh = per_batch(h, Yw)                  # (nb, 2, S)
    resid = b_bh - np.einsum("nfp,ps->nfs", A_bh, x)
    Z = np.einsum("nfs,nfs->s", resid, resid)
    Z_expanded = Z
    dof = (float(np.sum(A_bh2[:, 0, 0] + A_bh2[:, 1, 1]))
           - 2.0 * float(np.einsum("nfp,pq,nfq->", A_bh, A_inv, A_bhw))
           + float(np.einsum("nfp,pq,nfq->", A_bh, cov_x, A_bh)))
    sigma2 = Z / dof

    W = np.zeros((2, P))
    W[0, 0], W[0, 2], W[1, 1], W[1, 3] = 1.0, ubar, 1.0, ubar
    C_unit = W @ cov_x @ W.T
    cov = sigma2[:, None, None] * C_unit[None, :, :]
    used = int(L[good].sum())
    return SeriesFit(K=K, P=P, samples_used=used, x=x, A=A, A_inv=A_inv, phasor=phasor,
                     slope=slope, sigma2=sigma2, Z=Z, Z_expanded=Z_expanded, dof=dof, cov_pc_ps=cov, ubar=ubar)


def dither_readout(config: EstimatorConfig, Theta: complex, X1: complex, t_start: float,
                   f_ref: float | None = None):
    """Measured dither amplitude, frequency (Hz) and phase (rad), and their flags; ``f_ref``
    (Hz) the phasors' reference frequency (the sea stage's), default the configured one."""
    amp = abs(Theta)
    flags = 0
    theta0 = float(config.dither_amplitude_rad)
    w_fit = config.w0 if f_ref is None else 2.0 * math.pi * f_ref
    if amp > 0:
        f_m = (config.f0 if f_ref is None else f_ref) + (X1 / Theta).imag / (2.0 * math.pi * config.dither_period_s)
        t_d = t_start if math.isnan(config.dither_start_s) else float(config.dither_start_s)
        # DECISION (doc sign): theta ~ |Theta| cos(w0 (t - t_start) + arg Theta)
        #   = |Theta| sin(w0 (t - t_d) + phi_d)  <=>  phi_d = arg Theta + pi/2 - w0 (t_start - t_d).
        # The doc's "+ w0 (t_start - t_d)" contradicts its own parenthesis; we follow the
        # parenthesis (the stated meaning).
        phase = wrap_pi(math.atan2(Theta.imag, Theta.real) + math.pi / 2
                        - w_fit * (t_start - t_d))
    else:
        f_m = float("nan")
        phase = float("nan")
    if amp < NO_DITHER_FRACTION * theta0:
        flags |= FLAG_NO_DITHER
    if abs(amp / theta0 - 1.0) > config.amplitude_tol:
        flags |= FLAG_AMPLITUDE_OFF
    # (literal comparisons: an unmeasurable (NaN) frequency does not raise FREQUENCY_OFF;
    # NO_DITHER says it all in that case)
    if abs(f_m / config.f0 - 1.0) > config.frequency_tol:
        flags |= FLAG_FREQUENCY_OFF
    return amp, f_m, phase, flags


def prepare(config: EstimatorConfig, t, dither, gyro):
    """Common front end of both methods: input and time checks, settle skip, bad samples,
    period bounds.  Returns a dict of the used-sample arrays and bookkeeping."""
    t, dither, gyro = check_inputs(config, t, dither, gyro)
    check_times(config, t)
    n = t.shape[0]
    n_s = config.settle_samples
    if n == 0:
        raise InsufficientDataError("no samples")
    t_start = float(t[0]) + n_s * config.dt
    th = dither[n_s:]
    g = gyro[n_s:]
    M = th.shape[0]
    # DECISION: bad samples are counted over every used sample (m >= 0), including those of
    # the trailing incomplete period; samples before n_s are only time-checked.
    nonfinite, saturated = bad_samples(config, th, g)
    spikes = spike_mask(th, g, config.saturation_rad_s, nonfinite | saturated)
    bad = nonfinite | saturated | spikes
    flags = 0
    n_nonfinite = int(nonfinite.sum())
    n_saturated = int(saturated.sum())
    n_spikes = int(spikes.sum())
    if n_nonfinite:
        flags |= FLAG_NONFINITE
    if n_saturated:
        flags |= FLAG_SATURATED
    if n_spikes:
        flags |= FLAG_SPIKES
    bounds = period_bounds(config, M)
    K = len(bounds) - 1
    if K < 2:
        raise InsufficientDataError(
            f"{K} complete dither period(s) after the {config.settle_s} s settle time; at least 2 are needed")
    if K < config.min_periods:
        flags |= FLAG_FEW_PERIODS
    return dict(t_start=t_start, dither=th, gyro=g, M=M, bad=bad, flags=flags,
                n_nonfinite=n_nonfinite, n_saturated=n_saturated, n_spikes=n_spikes,
                bounds=bounds, K=K)


#: A channel's own estimate farther than this many combined sigmas from its prior is taken to
#: show the prior wrong (the prior is then not used; docs, "Raw-rate references").
PRIOR_CONFLICT_SIGMAS = 3.0


#: The second pass is taken where its coupling std is below the first's times this (half the
#: variance).
SQRT1_2 = math.sqrt(0.5)


def compose_references(config: EstimatorConfig, channels, lenders, kappa: complex, w_m: float,
                       coupling, quadrature, c_std, q_std):
    """Couplings of the channels fitted with raw-rate references (docs/estimators.md).

    ``channels`` are the ChannelFits composed (their ``refs``), ``lenders`` the first pass's
    ChannelFits they refer to.

    Channel ``i``'s fit with reference ``j``'s rate (less ``j``'s own dither line) reads
    ``c_i' = a_i + beta c_j^``, where ``a_i = c_i - beta c_j`` is what the data determine and
    ``c_j^`` is ``j``'s own estimate. The coupling is ``a_i + beta c_j~``, with ``c_j~`` the
    precision-weighted combination of ``c_j^`` and the prior ``N(mu_j, b_j^2)`` (quadrature:
    prior ``N(0, b_j^2)``), and its variance adds ``beta^2 b_j^2 s_j^2 / (b_j^2 + s_j^2)``.
    """
    own = []
    for c in lenders:
        ph = c.phasor1 if c.refs else c.phasor
        cv = c.cov1 if c.refs else c.cov_pc_ps
        rho = ph * kappa
        kr, ki = kappa.real, kappa.imag
        jc, jq = np.array([kr, ki]), np.array([-ki, kr])
        own.append((rho.real, -rho.imag, float(np.sqrt(jc @ cv @ jc)), float(np.sqrt(jq @ cv @ jq))))
    coupling, quadrature = coupling.copy(), quadrature.copy()
    c_var, q_var = c_std ** 2, q_std ** 2
    for i, ch in enumerate(channels):
        for j, (b_rate, b_angle, ang_phasor) in ch.refs.items():
            # (a lender of the second pass may have no prior: b = 0, its own estimate)
            mu, b = ((config.coupling_prior[j], config.coupling_prior_std[j]) if config.coupling_prior_std
                     else (0.0, 0.0))
            est, var = [], []
            for val, sd, mean in ((own[j][0], own[j][2], mu), (own[j][1], own[j][3], 0.0)):
                if (not b > 0 or not (sd > 0 and math.isfinite(sd))
                        or abs(val - mean) > PRIOR_CONFLICT_SIGMAS * math.hypot(sd, b)):
                    est.append(val)                  # the data rule (no prior, or nothing to weigh)
                    var.append(sd * sd)
                else:
                    w = b * b / (b * b + sd * sd)
                    est.append(mean + w * (val - mean))
                    var.append(w * sd * sd)
            rho_t = complex(est[0], -est[1])         # the combined c - i q of channel j
            rho_h = complex(own[j][0], -own[j][1])   # its own estimate
            # rate column: its dither content was j's own estimate; angle column: the fitted
            # dither content of the angle, whose truth is the combined rate over i w
            d_rho = b_rate * (rho_t - rho_h) + b_angle * (rho_t / (1j * w_m) - ang_phasor * kappa)
            coupling[i] += d_rho.real
            quadrature[i] += -d_rho.imag
            ga = b_angle / w_m
            c_var[i] += b_rate ** 2 * var[0] + ga ** 2 * var[1]
            q_var[i] += b_rate ** 2 * var[1] + ga ** 2 * var[0]
    return coupling, quadrature, np.sqrt(c_var), np.sqrt(q_var)


def estimate_ls(config: EstimatorConfig, t, dither, gyro) -> EstimatorResult:
    pre = prepare(config, t, dither, gyro)
    bounds, K = pre["bounds"], pre["K"]
    n = int(bounds[-1])
    nch = config.channels
    sea_flags = 0
    if config.sea and n * config.dt > config.max_record_s:
        sea_flags = FLAG_SEA_OFF    # the record outgrew the sea stage: plain ls
    sea = None
    if config.sea and not sea_flags:
        from .sea import fit_sea

        try:
            sea = fit_sea(config, bounds, pre["bad"], pre["dither"], pre["gyro"])
        except InsufficientDataError:
            sea_flags = FLAG_SEA_OFF    # not separable: the plain ls fit, flagged
    f_ref = None
    if sea is not None:
        Theta, X1, f_ref = sea.theta_phasor, sea.theta_slope, sea.f_ref
        G = np.array([c.phasor for c in sea.channels])
        sigma2 = np.array([c.sigma2 for c in sea.channels])
        bias = np.array([c.bias for c in sea.channels])
        cov_all = np.array([c.cov_pc_ps for c in sea.channels])
        samples_used = sea.samples_used
    else:
        series = np.column_stack([pre["gyro"][:n], pre["dither"][:n]])
        fit = fit_series(config, bounds, pre["bad"][:n], series)
        Theta, X1 = complex(fit.phasor[nch]), complex(fit.slope[nch])
        G = fit.phasor[:nch]
        sigma2 = fit.sigma2[:nch]
        bias = fit.x[poly_slice(config), :nch].T @ (fit.ubar ** np.arange(config.drift_order + 1))
        cov_all = fit.cov_pc_ps[:nch]
        samples_used = fit.samples_used
    amp, f_m, phase, dflags = dither_readout(config, Theta, X1, pre["t_start"], f_ref)
    flags = pre["flags"] | dflags | sea_flags
    nan = np.full(nch, np.nan)
    if flags & FLAG_NO_DITHER:
        res = EstimatorResult(
            coupling=nan.copy(), quadrature=nan.copy(), coupling_std=nan.copy(),
            quadrature_std=nan.copy(), noise_rad_s=np.sqrt(sigma2), bias_rad_s=bias,
            periods=K, samples_used=samples_used, dither_amplitude_rad=amp,
            dither_frequency_hz=f_m, dither_phase_rad=phase, flags=flags,
            n_nonfinite=pre["n_nonfinite"], n_saturated=pre["n_saturated"], n_spikes=pre["n_spikes"])
        raise NoDitherError(
            f"measured dither amplitude {amp!r} rad is below {NO_DITHER_FRACTION} x nominal "
            f"{config.dither_amplitude_rad!r} rad", res)

    w_m = 2.0 * math.pi * f_m
    # the gyro phasor is H(f_m) rho i w_m Theta: a declared aperture is divided out with the rate
    kappa = 1.0 / (1j * w_m * Theta * config.aperture_response(f_m))
    rho = G * kappa
    coupling = rho.real
    quadrature = -rho.imag
    kr, ki = kappa.real, kappa.imag
    jc = np.array([kr, ki])
    jq = np.array([-ki, kr])
    cov = cov_all
    c_std = np.sqrt(np.einsum("i,sij,j->s", jc, cov, jc))
    q_std = np.sqrt(np.einsum("i,sij,j->s", jq, cov, jq))
    if sea is not None:
        coupling, quadrature, c_std, q_std = compose_references(
            config, sea.channels, sea.channels, kappa, w_m, coupling, quadrature, c_std, q_std)
    if sea is not None and sea.lent is not None:
        # the second pass where it halves the coupling's variance, or where only it kept a line
        # beside f0 (docs, "Lent columns"); the bias stays the first pass's (a rate column
        # carries the other's)
        rho2 = np.array([c.phasor for c in sea.lent]) * kappa
        cov2 = np.array([c.cov_pc_ps for c in sea.lent])
        c2, q2, cs2, qs2 = compose_references(
            config, sea.lent, sea.channels, kappa, w_m, rho2.real, -rho2.imag,
            np.sqrt(np.einsum("i,sij,j->s", jc, cov2, jc)), np.sqrt(np.einsum("i,sij,j->s", jq, cov2, jq)))
        only_second = np.array([b.beside and not a.beside for a, b in zip(sea.channels, sea.lent)])
        second = (cs2 < c_std * SQRT1_2) | only_second
        coupling = np.where(second, c2, coupling)
        quadrature = np.where(second, q2, quadrature)
        c_std = np.where(second, cs2, c_std)
        q_std = np.where(second, qs2, q_std)
        sigma2 = np.where(second, [c.sigma2 for c in sea.lent], sigma2)
    return EstimatorResult(
        coupling=coupling, quadrature=quadrature, coupling_std=c_std, quadrature_std=q_std,
        noise_rad_s=np.sqrt(sigma2), bias_rad_s=bias, periods=K, samples_used=samples_used,
        dither_amplitude_rad=amp, dither_frequency_hz=f_m, dither_phase_rad=phase, flags=flags,
        n_nonfinite=pre["n_nonfinite"], n_saturated=pre["n_saturated"], n_spikes=pre["n_spikes"])
