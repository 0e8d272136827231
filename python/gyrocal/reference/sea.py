"""Method ``ls`` at sea: kinematic regressors, automatic line search, sigma near f0.

Whole-array transcription of docs/estimators.md ("Method ls at sea"). The data are the block
means of the complete periods (the same blocks as the plain ``ls`` regression); the regressors
are evaluated per block in closed form; everything else is dense linear algebra on the
(blocks x regressors) design matrix.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .common import EstimatorConfig, InsufficientDataError, block_length
from .sea_tilt import VERTICAL, ChannelDesign, tilt_stage

__all__ = ["SeaFit", "fit_sea", "block_table", "MAX_SEA_REGRESSORS",
           "GOLDEN_STEPS", "ZERO_PAD"]

#: Regressors at most per channel (common + kinematic + lines).
MAX_SEA_REGRESSORS = 160
#: Golden-section steps of the line-frequency refinement.
GOLDEN_STEPS = 20
#: Zero-padding factor of the line-search periodogram.
ZERO_PAD = 4
#: A declared line is kept down to this many Rayleigh bins (1/T_rec) from a harmonic, where the
#: search stops at half a bin (docs, "Line search"): half the padded periodogram's fine bin.
DECLARED_GUARD_BINS = 0.5 / ZERO_PAD
#: A line beside f0 (closer than the search's half bin, down to DECLARED_GUARD_BINS) is kept if it
#: moves the coupling by more than BESIDE_Z sigma of the difference (docs, "A line beside f0");
#: none is looked for in a channel whose coupling is above DITHER_AXIS_COUPLING (the dither-axis
#: gyro's scale factor).
BESIDE_Z = 4.0
#: Its frequency is searched on a grid of this step (Rayleigh bins) over the ring.
BESIDE_STEP_BINS = 0.0625
DITHER_AXIS_COUPLING = 0.5
#: Passes that move the common columns to the dither frequency the dither angle measures.
DITHER_FREQUENCY_PASSES = 3
#: Smaller steps (relative to f0) are not taken.
DITHER_FREQUENCY_STEP = 1e-9
#: Before the passes, the dither frequency is acquired on a grid of ACQUIRE_STEP / T_rec over
#: f0 (1 +- frequency_tol); a grid of more than ACQUIRE_MAX_STEPS steps is not searched.
ACQUIRE_STEP = 0.25
ACQUIRE_MAX_STEPS = 100000
#: Passes of the joint line-frequency refinement after each new line, at most: it stops after
#: a pass that moved no line by more than REFINE_TOL fine bins.
REFINE_PASSES = 10
REFINE_TOL = 1e-9
#: Peaks not separable that a channel's search goes past, at most, and the half-width of the
#: band excluded around each, in units of the line spacing max(0.01 f0, 1/T_rec).
MAX_PASSED = 2
PASSED_WIDTH = 2.0
#: A new line that is not separable, or (within PAIR_WIDTH Rayleigh bins of f0) that walks more
#: than PAIR_WALK Rayleigh bins from its peak when refined, is tried with a partner: the largest
#: searchable peak within PAIR_WIDTH Rayleigh bins of it that passes the threshold. A walked
#: line's pair replaces it if its fit is better by more than PAIR_CHI2, the 99 % point of
#: chi-square with 8 degrees of freedom (the partner's columns; scipy.stats.chi2.ppf(0.99, 8)).
PAIR_WIDTH = 4.0
PAIR_WALK = 0.05
PAIR_CHI2 = 20.090235029663233
#: Columns of a line whose frequency another channel measured: no u c, u s (docs, "Lines
#: shared between channels").
FIXED_LINE_COLUMNS = 6
#: The 99 % point of chi-square with one degree of freedom (scipy.stats.chi2.ppf(0.99, 1)).
SHARE_CHI2 = 6.634896601021214
RCOND_MIN = 1e-12
_LN2 = math.log(2.0)
_GOLD = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass(frozen=True)
class BlockTable:
    """Block means of the complete periods."""
    m: np.ndarray        # (B,) first used-sample index of each block
    L: np.ndarray        # (B,) samples in the block (nominal length)
    good: np.ndarray     # (B,) bool: no bad sample
    theta: np.ndarray    # (B,) mean dither angle, rad
    g: np.ndarray        # (B, nch) mean gyro rates, rad/s
    gt: np.ndarray       # (B, nch) mean of gyro * tan(dither angle), rad/s
    tt: np.ndarray       # (B,) mean of tan(dither angle)
    period: np.ndarray   # (B,) period index of each block
    K: int


def block_table(config: EstimatorConfig, bounds: np.ndarray, bad: np.ndarray, dither: np.ndarray,
                gyro: np.ndarray) -> BlockTable:
    """Block sums (in sample order) over the complete periods, as means."""
    from .least_squares import _block_layout

    K = len(bounds) - 1
    n = int(bounds[-1])
    D = block_length(config)
    starts, L, first = _block_layout(bounds, D)
    th = dither[:n]
    g = gyro[:n]
    with np.errstate(invalid="ignore", over="ignore"):
        s_th = np.add.reduceat(th, starts)
        s_g = np.add.reduceat(g, starts, axis=0)
        s_gt = np.add.reduceat(g * np.tan(th)[:, None], starts, axis=0)
        s_tt = np.add.reduceat(np.tan(th), starts)
    good = np.add.reduceat(bad[:n].astype(np.int64), starts) == 0
    Lf = L.astype(float)
    period = np.repeat(np.arange(K), np.diff(np.append(first, len(L))))
    return BlockTable(m=starts, L=L, good=good, theta=np.where(good, s_th / Lf, 0.0),
                      g=np.where(good[:, None], s_g / Lf[:, None], 0.0),
                      gt=np.where(good[:, None], s_gt / Lf[:, None], 0.0),
                      tt=np.where(good, s_tt / Lf, 0.0), period=period, K=K)


def _dirichlet(omega: float, L: np.ndarray, dt: float) -> np.ndarray:
    """Mean of e^{i omega k dt} over k = 0..L-1 relative to its centre: sin(w L dt/2)/(L sin(w dt/2))."""
    if omega == 0.0:
        return np.ones(L.shape)
    return np.sin(0.5 * omega * L * dt) / (L * np.sin(0.5 * omega * dt))


def _line_columns(f: float, tau: np.ndarray, L: np.ndarray, dt: float, u: np.ndarray | None):
    w = 2.0 * math.pi * f
    d = _dirichlet(w, L, dt)
    c, s = d * np.cos(w * tau), d * np.sin(w * tau)
    cols = [c, s]
    if u is not None:
        cols += [u * c, u * s]
    return cols


def _tau_u(config: EstimatorConfig, bt: BlockTable):
    tau = (bt.m + 0.5 * (bt.L.astype(float) - 1.0)) * config.dt
    return tau, tau / config.dither_period_s


def common_columns(config: EstimatorConfig, bt: BlockTable, f_ref: float | None = None) -> np.ndarray:
    """Dither line and its drift, harmonics 2..H, polynomial (docs order), the dither line at
    ``f_ref`` (Hz; default the configured frequency)."""
    dt = config.dt
    f = config.f0 if f_ref is None else f_ref
    Lf = bt.L.astype(float)
    tau, u = _tau_u(config, bt)
    cols = _line_columns(f, tau, Lf, dt, u)
    for h in range(2, config.harmonics + 1):
        cols += _line_columns(h * f, tau, Lf, dt, None)
    cols += [np.ones_like(u), u, u * u][: config.drift_order + 1]
    return np.column_stack(cols)


def gyro_columns(Xc: np.ndarray, u: np.ndarray, ubar: float, r: complex) -> np.ndarray:
    """The gyro channels' common columns: the dither line shaped as the dither angle is,
    ``Re[(1 + r (u - ubar)) (c1 + i s1)]`` and its quadrature, ``r = X1 / Theta`` (coefficients:
    the centre phasor ``p_c, p_s``), then the harmonics and the polynomial of ``Xc``."""
    a = 1.0 + r.real * (u - ubar)
    b = r.imag * (u - ubar)
    c1, s1 = Xc[:, 0], Xc[:, 1]
    return np.column_stack([a * c1 - b * s1, b * c1 + a * s1, Xc[:, 4:]])


def _centre_value(coef: np.ndarray, ubar: float) -> float:
    """The polynomial ``sum_p coef[p] u^p`` at ``u = ubar``, summed in order (as the C library)."""
    value, upow = 0.0, 1.0
    for c in coef:
        value += float(c) * upow
        upow *= ubar
    return value


def line_columns(config: EstimatorConfig, bt: BlockTable, f: float) -> np.ndarray:
    """The 8 columns of a line at f: cos, sin, their products with the measured dither angle
    and its square (the dither's kinematic sidebands f +- f0, f +- 2 f0), u cos, u sin."""
    tau, u = _tau_u(config, bt)
    c, s = _line_columns(f, tau, bt.L.astype(float), config.dt, None)
    th = bt.theta
    th2 = th * th
    return np.column_stack([c, s, c * th, s * th, c * th2, s * th2, u * c, u * s])


LINE_COLUMNS = 8


def _taper(config: EstimatorConfig, bt: BlockTable, bounds: np.ndarray) -> np.ndarray:
    N0 = config.samples_per_period
    R_eff = min(int(config.taper_periods), bt.K // 3)
    if R_eff == 0:
        return np.ones(len(bt.L))
    centre = (bt.m + 0.5 * (bt.L - 1)) / N0
    u_end = bounds[-1] / N0

    def ramp(xv):
        return np.where(xv < R_eff, 0.5 * (1.0 - np.cos(np.pi * xv / R_eff)), 1.0)

    return ramp(centre) * ramp(u_end - centre)


class _Wls:
    """Weighted least squares with weights v (equilibrated Cholesky; docs)."""

    def __init__(self, X: np.ndarray, v: np.ndarray):
        A = X.T @ (X * v[:, None])
        d = np.sqrt(np.diag(A))
        if not np.all(np.isfinite(d)) or np.any(d <= 0):
            raise InsufficientDataError("a regressor has no data (all its blocks were dropped)")
        Ae = A / np.outer(d, d)
        try:
            Lc = np.linalg.cholesky(Ae)
        except np.linalg.LinAlgError:
            raise InsufficientDataError("singular normal equations") from None
        diag = np.diag(Lc)
        rcond = (diag.min() / diag.max()) ** 2
        if not rcond >= RCOND_MIN:
            raise InsufficientDataError(f"normal equations ill-conditioned (rcond {rcond:.3g} < {RCOND_MIN})")
        self.X, self.v, self.d, self.Lc = X, v, d, Lc

    @property
    def G(self) -> np.ndarray:
        """(X' V X)^-1."""
        Li = np.linalg.inv(self.Lc)
        return (Li.T @ Li) / np.outer(self.d, self.d)

    def solve(self, y: np.ndarray) -> np.ndarray:
        rhs = (self.X.T @ (self.v * y)) / self.d
        z = np.linalg.solve(self.Lc, rhs)
        return np.linalg.solve(self.Lc.T, z) / self.d


def _golden_max(J, lo: float, hi: float) -> float:
    a, b = lo, hi
    c = b - _GOLD * (b - a)
    d = a + _GOLD * (b - a)
    fc, fd = J(c), J(d)
    for _ in range(GOLDEN_STEPS):
        if fc >= fd:
            b, d, fd = d, c, fc
            c = b - _GOLD * (b - a)
            fc = J(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLD * (b - a)
            fd = J(d)
    return 0.5 * (a + b)


def _dft_power(s: np.ndarray, tau: np.ndarray, f: float) -> float:
    """``|sum_b s_b e^{-i 2 pi f tau_b}|^2``: the line search's J (docs, step 6) and the
    dither frequency's acquisition."""
    ph = 2.0 * math.pi * f * tau
    return float(np.sum(s * np.cos(ph)) ** 2 + np.sum(s * np.sin(ph)) ** 2)


def _acquire_dither_frequency(config: EstimatorConfig, s: np.ndarray, tau: np.ndarray, f0: float,
                              T_rec: float) -> float:
    """The frequency the passes start from (docs, "Dither angle"): the dither angle's power
    ``|sum_b s_b e^{-i 2 pi f tau_b}|^2`` (``s = v theta``) on a grid of ``ACQUIRE_STEP / T_rec``
    over ``f0 (1 +- frequency_tol)``, refined by golden section around its first maximum; f0
    unless that is more than a grid step away."""
    tol = config.frequency_tol
    df = ACQUIRE_STEP / T_rec
    m = int(math.floor(2.0 * tol * f0 / df))
    if not m >= 1 or m > ACQUIRE_MAX_STEPS:
        return f0

    def J(f):
        return _dft_power(s, tau, f)

    lo = f0 * (1.0 - tol)
    powers = [J(lo + k * df) for k in range(m + 1)]
    f_best = lo + int(np.argmax(powers)) * df
    f_c = _golden_max(J, f_best - df, f_best + df)
    return f_c if abs(f_c - f0) > df else f0


def _coupling_and_variance(ch, kr: float, ki: float) -> tuple[float, float]:
    """The coupling kr pc + ki ps of a channel's dither phasor pc - i ps, and its variance."""
    pc, ps = ch.phasor.real, -ch.phasor.imag
    a = np.array([kr, ki])
    return kr * pc + ki * ps, float(a @ ch.cov_pc_ps @ a)


def _collides(f, g: float, excl: float):
    """True where a line at f would repeat the line at g (within excl)."""
    return np.abs(np.asarray(f, dtype=float) - g) < excl


def _near_harmonic(f, f0: float, guard: float, guard_dc: float, harmonics: int):
    """True where f is within guard_dc of 0 Hz or within guard of a harmonic h f0 with
    1 <= h <= H + 2: the modelled ones and the two whose line columns reach them (docs,
    "Line search")."""
    f = np.asarray(f, dtype=float)
    h = np.rint(f / f0)
    near = ~(f >= guard_dc)
    for dk in (-1.0, 0.0, 1.0):
        k = h + dk
        near |= (k >= 1.0) & (k <= harmonics + 2.0) & ~(np.abs(f - k * f0) >= guard)
    return near


def _kept(f: float, config: EstimatorConfig, f_top: float, lines: list[float], excl: float,
          guard: float, guard_dc: float, skip: int = -1) -> bool:
    """The spacing rule (docs): inside (0, f_top), at least guard (guard_dc at 0 Hz) from every
    harmonic h f0, h = 0..H+2, and at least excl from every line but lines[skip]."""
    if not (0.0 < f < f_top):
        return False
    if bool(_near_harmonic(f, config.f0, guard, guard_dc, config.harmonics)):
        return False
    return not any(bool(_collides(f, g, excl)) for k, g in enumerate(lines) if k != skip)


@dataclass
class ChannelFit:
    beta: np.ndarray          # coefficients
    phasor: complex           # p_c - i p_s
    cov_pc_ps: np.ndarray     # (2, 2) covariance of (p_c, p_s)
    sigma2: float
    bias: float
    lines_hz: list            # found base lines, Hz
    n_regressors: int
    refs: dict = field(default_factory=dict)   # reference j -> [rate coef, angle coef, angle's dither phasor]
    phasor1: complex = 0j     # without the references (the composition's own-channel term)
    cov1: np.ndarray | None = None
    # the tilt column not modelled (sea_tilt): its (p_c, p_s) taken out, and a systematic
    tilt: tuple = ((0.0, 0.0), (0.0, 0.0))
    # the test beside f0 kept a line (docs, "A line beside f0"): the read-out takes the second
    # pass where only it found one
    beside: bool = False


@dataclass
class SeaFit:
    K: int
    ubar: float
    theta_phasor: complex
    theta_slope: complex
    channels: list
    samples_used: int
    f_ref: float          # Hz: the frequency of the common columns, the phasors' reference
    # the second pass (docs, "Lent columns"): every channel fitted with the others' rates and
    # angles as base columns, composed with ``channels`` as the lenders; None: no second pass
    lent: list | None = None


def fit_sea(config: EstimatorConfig, bounds: np.ndarray, bad: np.ndarray, dither: np.ndarray,
            gyro: np.ndarray, lent: dict | None = None) -> SeaFit:
    """The sea-aware ls fit of every channel (docs/estimators.md, "Method ls at sea").

    ``lent`` (the second pass, internal): lender ``j`` -> its (rate, floor), (angle, floor)
    columns and the angle's dither phasor, offered to every other channel as base columns.
    """
    bt = block_table(config, bounds, bad, dither, gyro)
    K = bt.K
    nch = bt.g.shape[1]
    dt = config.dt
    f0 = config.f0
    D = block_length(config)
    f_top = 0.5 / (D * dt)                 # Nyquist of the block rate
    T_rec = bounds[-1] * dt
    Lf = bt.L.astype(float)
    tau, u = _tau_u(config, bt)
    taper = _taper(config, bt, bounds)
    v = np.where(bt.good, taper * Lf, 0.0)
    Lg = np.where(bt.good, Lf, 0.0)
    declared = [float(f) for f in config.disturbance_hz]
    ubar = K / 2.0

    # the common columns at the dither frequency the dither angle measures (docs): from the
    # acquired frequency (f0 unless the dither angle's power peaks more than a grid step off
    # it), each pass moves it by the slope phasor's reading
    f_ref = _acquire_dither_frequency(config, v * bt.theta, tau, f0, T_rec)
    for pass_ in range(DITHER_FREQUENCY_PASSES + 1):
        Xc = common_columns(config, bt, f_ref)
        common = _Wls(Xc, v)
        beta_th = common.solve(bt.theta)
        Theta = (beta_th[0] + beta_th[2] * ubar) - 1j * (beta_th[1] + beta_th[3] * ubar)
        X1 = beta_th[2] - 1j * beta_th[3]
        if pass_ == DITHER_FREQUENCY_PASSES or not abs(Theta) > 0:
            break
        step = (X1 / Theta).imag / (2.0 * math.pi * config.dither_period_s)
        if not abs(step) > DITHER_FREQUENCY_STEP * f0:
            break       # negligible: a dither on time keeps f0 exactly
        if not abs((f_ref + step) / f0 - 1.0) <= config.frequency_tol:
            break       # an unmeasurable dither keeps the configured frequency
        f_ref = f_ref + step
    # a gyro's dither response has the dither's shape: its columns are the dither line
    # with the dither angle's own slope (Theta(u) = Theta + X1 (u - ubar)), two of them, whose
    # coefficients are the centre phasor (docs, "Data": the gyro columns)
    Xg = gyro_columns(Xc, u, ubar, X1 / Theta if abs(Theta) > 0 else 0j)
    # the coupling's direction in the dither phasor (pc, ps), as the references read it
    kr = ki = 0.0
    if abs(Theta) > 0:
        kappa_c = 1.0 / (1j * 2.0 * math.pi * (f_ref + (X1 / Theta).imag / (2.0 * math.pi * config.dither_period_s))
                         * Theta)
        kr, ki = kappa_c.real, kappa_c.imag
    gcommon = _Wls(Xg, v)
    Pc = Xc.shape[1]
    Pg = Xg.shape[1]

    # kinematic columns: every channel's rate * tan(dither angle), as it is (docs: why the
    # rates themselves are no columns)
    # (less the channel's own bias, its polynomial at the centre, times tan(theta), which would
    # lie at f0; only that constant: the drift terms of a fit without the lines hold their
    # leakage, docs)
    poly = slice(4 + 2 * (config.harmonics - 1), Pc)
    kin = [bt.gt[:, j] - _centre_value(common.solve(bt.g[:, j])[poly], ubar) * bt.tt
           for j in range(nch)] if config.kinematic_regressors else []

    # noise batches (as plain ls): B = 2^l periods, the largest l leaving >= 8 batches
    level = max([l for l in range(24) if K // 2 ** l >= 8] or [0])
    B = 2 ** level
    nb = K // B
    p_start = bounds[:-1][bt.period]
    p_len = np.diff(bounds)[bt.period]
    h = np.sin(np.pi * ((bt.m - p_start) + 0.5 * (Lf - 1.0) + 0.5) / p_len) ** 2
    batch = bt.period // B
    in_batch = batch < nb
    q = (Lg * h)[:, None] * Xc[:, 0:2]
    q[~in_batch] = 0.0

    # the line search's grid: blocks at their index on a uniform grid of D samples
    grid = np.rint((bt.m + 0.5 * (Lf - 1.0)) / D - 0.5 * (D - 1) / D).astype(np.int64)
    n_grid = int(grid[-1]) + 1
    nfft = 1 << int(math.ceil(math.log2(ZERO_PAD * n_grid)))
    freqs = np.arange(nfft // 2 + 1) / (nfft * D * dt)
    df_fine = 1.0 / (nfft * D * dt)
    # half a Rayleigh bin from the dither line and its harmonics, more room at 0 Hz (docs)
    guard_dc = max(0.05 * f0, 2.0 / T_rec)
    guard = 0.5 / T_rec
    excl = max(0.01 * f0, 1.0 / T_rec)
    base_mask = (freqs > 0) & (freqs < f_top) & ~_near_harmonic(freqs, f0, guard, guard_dc, config.harmonics)

    def periodogram(x, weight=v):
        spec = np.zeros(nfft)
        np.add.at(spec, grid, weight * x)
        return np.abs(np.fft.rfft(spec)) ** 2

    kept_idx = np.flatnonzero(bt.good)

    def filled(x):
        # dropped blocks by linear interpolation in block index between the nearest kept
        # ones (the nearest one at an end), so that the floor's window has no notch (docs)
        if kept_idx.size == 0:
            return np.zeros_like(x)
        return np.interp(np.arange(len(x), dtype=float), kept_idx.astype(float), x[kept_idx])

    # white-noise floors: the median periodogram over the upper half of the block-rate band,
    # of the filled series, every block weighing w_b L_b
    vf = taper * Lf
    upper = (freqs >= 0.5 * f_top) & (freqs < f_top)
    floor_kin = [float(np.median(periodogram(filled(col), vf)[upper])) for col in kin]
    floor_ch = [float(np.median(periodogram(filled(bt.g[:, j]), vf)[upper])) for j in range(nch)]

    def searchable(lines, passed=()):
        # the searchable bins given the lines so far and the peaks passed over (docs, "Line
        # search", steps 3 and 7)
        mask = base_mask.copy()
        for g in lines:
            mask &= ~_collides(freqs, g, excl)
        for g in passed:
            mask &= ~_collides(freqs, g, PASSED_WIDTH * excl)
        return np.flatnonzero(mask)

    def background(P, idx, f):
        # the background mu around f (step 4)
        dist = np.abs(freqs[idx] - f)
        near = idx[(dist <= max(0.25 * f0, 16.0 / T_rec)) & (dist >= 2.0 / T_rec)]
        if near.size < 8:
            near = idx
        return float(np.median(P[near])) / _LN2

    def line_power(sres, f):
        # J(f) (step 6)
        return _dft_power(sres, tau, f)

    def partner(P, sres, lines, passed, f_hat, eta, n_cols, n_found):
        # the partner of a peak at f_hat that is not separable (step 7): the largest searchable
        # peak (f_hat's band excluded) within PAIR_WIDTH / T_rec of it, if it passes the
        # threshold and two more lines fit; its frequency as step 6
        if n_found + 2 > config.max_lines or n_cols + 2 * LINE_COLUMNS > MAX_SEA_REGRESSORS:
            return None
        idx = searchable(lines + [f_hat], passed)
        near = idx[np.abs(freqs[idx] - f_hat) <= PAIR_WIDTH / T_rec]
        if near.size == 0:
            return None
        k = int(near[np.argmax(P[near])])
        if not P[k] > eta * background(P, idx, freqs[k]):
            return None
        f = _golden_max(lambda x: line_power(sres, x), freqs[k] - df_fine, freqs[k] + df_fine)
        return f if _kept(f, config, f_top, lines + [f_hat], excl, guard, guard_dc) else None

    def line_significant(e, lines, f, eta):
        # the search's periodogram test of the residual e, at a given frequency f
        idx = searchable(lines)
        if idx.size == 0:
            return False
        return line_power(v * e, f) > eta * background(periodogram(e), idx, f)

    def share(i):
        # lines shared between channels (docs): channel i is offered the lines the others
        # found, strongest first; returns (X, fit, beta, e, found, lines, fixed) of its new
        # design, or None when it took nothing
        Xb, lines, nd, snr = stage1[i][0], list(stage1[i][1]), stage1[i][2], list(stage1[i][3])
        y = bt.g[:, i]
        offers = sorted(((stage1[j][3][l], stage1[j][1][l]) for j in range(nch) if j != i
                         for l in range(stage1[j][2], len(stage1[j][1]))), key=lambda o: -o[0])
        uniq = []
        for o in offers:
            if all(abs(o[1] - u[1]) >= excl for u in uniq):
                uniq.append(o)
        if not uniq:
            return None
        fixed = [False] * len(lines)

        def design(L, F):
            return np.column_stack([Xb] + [line_columns(config, bt, f)[:, :FIXED_LINE_COLUMNS] if x
                                           else line_columns(config, bt, f) for f, x in zip(L, F)])

        def solve(L, F):
            X = design(L, F)
            fit = _Wls(X, v)
            beta = fit.solve(y)
            return X, fit, beta, np.where(bt.good, y - X @ beta, 0.0)

        X, fit, beta, e = solve(lines, fixed)
        rss = float(np.sum(v * e * e))
        eta = math.log(len(uniq) / config.line_false_alarm)
        changed = False
        for snr_c, fc in uniq:
            near = [l for l in range(nd, len(lines)) if abs(lines[l] - fc) < excl]
            if near:
                # the same line: the better-measured frequency, where this channel's fit agrees
                l = min(near, key=lambda l: abs(lines[l] - fc))
                if not snr_c > snr[l] or lines[l] == fc:
                    continue
                L2 = list(lines)
                L2[l] = fc
                if not _kept(fc, config, f_top, L2, excl, guard, guard_dc, skip=l):
                    continue
                F2 = list(fixed)
                F2[l] = True
                try:
                    trial = solve(L2, F2)
                except InsufficientDataError:
                    continue
                rss1 = float(np.sum(v * trial[3] * trial[3]))
                s2 = rss / max(n_good - X.shape[1], 1)
                if (rss1 - rss) / s2 < SHARE_CHI2:
                    lines, fixed, (X, fit, beta, e), rss = L2, F2, trial, rss1
                    snr[l] = snr_c
                    changed = True
                continue
            # a line this channel did not find: added where its residual shows it
            if len(lines) - nd >= config.max_lines or X.shape[1] + LINE_COLUMNS > MAX_SEA_REGRESSORS:
                continue
            if not _kept(fc, config, f_top, lines, excl, guard, guard_dc):
                continue
            if not line_significant(e, lines, fc, eta):
                continue
            try:
                trial = solve(lines + [fc], fixed + [True])
            except InsufficientDataError:
                continue
            lines, fixed, (X, fit, beta, e) = lines + [fc], fixed + [True], trial
            rss = float(np.sum(v * e * e))
            snr.append(snr_c)
            changed = True
        if not changed:
            return None
        return X, fit, beta, e, lines[nd:], lines, fixed

    def read(X, fit, beta, e, found, tilt=((0.0, 0.0), (0.0, 0.0))):
        # sigma: batch projections of the residual on the Hann-windowed dither line, against
        # their exact expectation for white noise (docs)
        G = fit.G
        Vx = X * v[:, None]
        cov_unit = G @ (X.T @ (X * (v * v / np.where(Lg > 0, Lg, 1.0))[:, None])) @ G
        Z = 0.0
        E = 0.0
        for kb in range(nb):
            sel = batch == kb
            Qk = np.zeros((len(v), 2))
            Qk[sel] = q[sel]
            z = Qk.T @ e
            Z += float(z @ z)
            MQ = Qk - Vx @ (G @ (X.T @ Qk))
            E += float(np.sum(MQ[bt.good] ** 2 / Lg[bt.good, None]))
        sigma2 = Z / E if E > 0 else float("nan")
        shift, sys_ = tilt
        cov = sigma2 * cov_unit[0:2, 0:2] + np.outer(sys_, sys_)
        pc = beta[0] - shift[0]
        ps = beta[1] - shift[1]
        poly = slice(2 + 2 * (config.harmonics - 1), 2 + 2 * (config.harmonics - 1) + config.drift_order + 1)
        bias = _centre_value(beta[poly], ubar)
        return ChannelFit(beta=beta, phasor=complex(pc - 1j * ps), cov_pc_ps=cov,
                          sigma2=sigma2, bias=bias, lines_hz=found, n_regressors=X.shape[1],
                          tilt=tilt)

    n_good = int(np.count_nonzero(bt.good))
    channels = []
    beside = []     # per channel: the test beside f0 kept a line
    lent_at = []    # per channel: ((lender, 0 rate | 1 angle), column) of its lent columns
    finals = []
    stage2 = {}
    stage1 = []     # per channel: base design, lines (declared first), declared count, snr
    designs = []    # per channel: its current design (ChannelDesign)
    for i in range(nch):
        y = bt.g[:, i]
        # kinematic columns of the other channels, less any that would add more white noise
        # to this channel than half its own (errors in variables, docs)
        # (second pass: then the other channels' lent rate and angle, by channel, the same rule)
        cand = [j for j in range(len(kin)) if j != i and floor_kin[j] > 0] if config.kinematic_regressors else []
        offered = {j: (kin[j], floor_kin[j]) for j in cand}
        for j, cols in (lent or {}).items():
            if j != i:
                for k in (0, 1):
                    offered[(j, k)] = cols[k]
                    cand.append((j, k))
        while True:
            Xb = np.column_stack([Xg] + [offered[j][0] for j in cand])
            if not cand or not floor_ch[i] > 0:   # noise-free channel: nothing to amplify
                break
            beta = _Wls(Xb, v).solve(y)
            gains = [beta[Pg + c] ** 2 * offered[j][1] / floor_ch[i] for c, j in enumerate(cand)]
            worst = int(np.argmax(gains))
            if not gains[worst] > 0.5:
                break
            del cand[worst]
        Pb = Xb.shape[1]
        lent_at.append([(j, Pg + c) for c, j in enumerate(cand) if isinstance(j, tuple)])
        lines = []
        for f in declared:      # down to an eighth of a bin from the harmonics (docs)
            if _kept(f, config, f_top, lines, excl, DECLARED_GUARD_BINS / T_rec, guard_dc):
                lines.append(f)
        n_declared = len(lines)

        def design():
            return np.column_stack([Xb] + [line_columns(config, bt, f) for f in lines])

        def refine(X, first, beside=-1):
            # lines[first:] take their frequency from their own slope phasor, as the dither
            # line does (docs): f += Im(X1 / X) / (2 pi T0), at most one fine bin a pass
            # (X: the current design, a fresh array of its own, updated in place)
            for _ in range(REFINE_PASSES):
                beta = _Wls(X, v).solve(y)
                moved = 0.0     # Hz: the largest step taken in this pass
                for l in range(first, len(lines)):
                    o = Pb + LINE_COLUMNS * l
                    Xl = complex(beta[o] + beta[o + 6] * ubar, -(beta[o + 1] + beta[o + 7] * ubar))
                    X1 = complex(beta[o + 6], -beta[o + 7])
                    if abs(Xl) > 0:
                        step = (X1 / Xl).imag / (2.0 * math.pi * config.dither_period_s)
                        f_new = lines[l] + max(-df_fine, min(df_fine, step))
                        # a step that breaks the spacing rule is not taken: a declared line
                        # keeps its frequency, a found one is not separable (dropped)
                        spacing = DECLARED_GUARD_BINS / T_rec if l == beside else guard
                        if _kept(f_new, config, f_top, lines, excl, spacing, guard_dc, skip=l):
                            moved = max(moved, abs(f_new - lines[l]))
                            lines[l] = f_new
                        elif l >= n_declared:
                            raise InsufficientDataError(
                                f"ls at sea: line at {lines[l]:.6g} Hz refined into the spacing rule")
                for l in range(first, len(lines)):     # the moved lines' columns, in place
                    X[:, Pb + LINE_COLUMNS * l:Pb + LINE_COLUMNS * (l + 1)] = line_columns(config, bt, lines[l])
                if not moved > REFINE_TOL * df_fine:
                    break       # converged (or nothing moves)
            return X

        def rss_of(X):
            beta = _Wls(X, v).solve(y)
            e = np.where(bt.good, y - X @ beta, 0.0)
            return float(np.sum(v * e * e))

        def refine_pair(before, f_hat, pair):
            # the lines before, a new one at f_hat and its partner, every found line refined
            # together (docs, step 7): the design, or None and the lines before restored if
            # they are not separable
            lines[:] = before + [f_hat, pair]
            try:
                return refine(design(), n_declared)
            except InsufficientDataError:
                lines[:] = before
                return None

        def walked(X, before, f_hat, P, sres, passed, eta):
            # a new line that walked off its peak when refined alone was pulled by something
            # not modelled beside it (docs, step 7): with a partner, refined with every found
            # line, if that fits better by more than PAIR_CHI2; returns the design taken
            pair = partner(P, sres, before, passed, f_hat, eta, X.shape[1] - LINE_COLUMNS,
                           len(before) - n_declared)
            if pair is None:
                return X
            single = list(lines)
            rss_single = rss_of(X)
            Xp = refine_pair(before, f_hat, pair)
            if Xp is not None:
                try:
                    rss_pair = rss_of(Xp)
                    s2 = rss_pair / max(n_good - Xp.shape[1], 1)
                    if (rss_single - rss_pair) / s2 > PAIR_CHI2:
                        return Xp
                except InsufficientDataError:
                    pass
            lines[:] = single
            return X

        X = design()
        if lines:
            X = refine(X, 0)
        just_added = False
        passed = []         # peaks not separable, searched past (step 7)
        bar = 0.0           # their largest I / mu: a later peak must be more significant
        while True:
            try:
                fit = _Wls(X, v)
            except InsufficientDataError:
                if not just_added:
                    raise
                # the refined line is not separable after all: drop it and stop
                lines.pop()
                X = design()
                fit = _Wls(X, v)
                beta = fit.solve(y)
                e = np.where(bt.good, y - X @ beta, 0.0)
                break
            just_added = False
            beta = fit.solve(y)
            e = np.where(bt.good, y - X @ beta, 0.0)
            if len(lines) - n_declared >= config.max_lines or X.shape[1] + LINE_COLUMNS > MAX_SEA_REGRESSORS:
                break
            sres = v * e
            P = periodogram(e)
            idx = searchable(lines, passed)
            if idx.size < 8:
                break
            k = int(idx[np.argmax(P[idx])])
            fk = freqs[k]
            mu = background(P, idx, fk)
            eta = math.log((idx.size / ZERO_PAD) / config.line_false_alarm)
            if not P[k] > eta * mu or not P[k] > bar * mu:
                break
            f_hat = _golden_max(lambda f: line_power(sres, f), fk - df_fine, fk + df_fine)
            if not _kept(f_hat, config, f_top, lines, excl, guard, guard_dc):
                break
            before = list(lines)
            lines.append(f_hat)
            try:
                X = refine(design(), len(lines) - 1)
                if abs(lines[-1] - f_hat) > PAIR_WALK / T_rec and abs(f_hat - f0) <= PAIR_WIDTH / T_rec:
                    X = walked(X, before, f_hat, P, sres, passed, eta)
            except InsufficientDataError:
                # two close lines whose merged peak placed the first found between them: the new
                # one, refined alone, walks onto it. Every found line together, the new one from
                # its peak (docs); if that fails too, its columns are not separable from the
                # others: drop it, the others where they were. The peak is structure next to a
                # strong line that no line of its own explains; the search goes past it (at most
                # MAX_PASSED times) only to a peak more significant than it (docs)
                lines[:] = before + [f_hat]
                try:
                    X = refine(design(), n_declared)
                except InsufficientDataError:
                    lines[:] = before
                    X = design()
                    # a second line not found yet beside it (sea_lines seed 105 north): the
                    # two refined together (docs, step 7)
                    pair = partner(P, sres, lines, passed, f_hat, eta, X.shape[1],
                                   len(lines) - n_declared)
                    Xp = None if pair is None else refine_pair(before, f_hat, pair)
                    if Xp is not None:
                        X = Xp
                        just_added = True
                        continue
                    if len(passed) >= MAX_PASSED or not mu > 0.0:
                        break
                    passed.append(f_hat)
                    bar = max(bar, P[k] / mu)
                    continue
            just_added = True
        # joint refinement of every found line; should it fail, the frequencies before it stay
        if len(lines) > n_declared:
            saved = list(lines)
            try:
                X = refine(design(), n_declared)
            except InsufficientDataError:
                lines[:] = saved
                X = design()
            fit = _Wls(X, v)
            beta = fit.solve(y)
            e = np.where(bt.good, y - X @ beta, 0.0)
        # a line beside f0, closer than the search's half bin (docs, "A line beside f0"), in every
        # channel off the dither axis
        kept_beside = False
        if (abs(Theta) > 0 and len(lines) - n_declared < config.max_lines
                and X.shape[1] + LINE_COLUMNS <= MAX_SEA_REGRESSORS and floor_ch[i] > 0
                and abs(kr * beta[0] + ki * beta[1]) < DITHER_AXIS_COUPLING):
            # its frequency: the least weighted RSS on a grid over the ring, both sides of f0
            f_hat, rss_best = None, math.inf
            for side in (-1, 1):
                d = DECLARED_GUARD_BINS
                while d < 0.5:
                    f = f0 + side * d / T_rec
                    d += BESIDE_STEP_BINS
                    if not _kept(f, config, f_top, lines, excl, DECLARED_GUARD_BINS / T_rec, guard_dc):
                        continue
                    try:
                        rss = rss_of(np.column_stack([X, line_columns(config, bt, f)]))
                    except np.linalg.LinAlgError:
                        continue
                    if rss < rss_best:
                        f_hat, rss_best = f, rss
            if f_hat is not None:
                out = read(X, fit, beta, e, lines[n_declared:])
                c_out, v_out = _coupling_and_variance(out, kr, ki)
                saved = list(lines)
                lines.append(f_hat)
                try:
                    # every found line refined again, this one down to an eighth of a bin
                    X2 = refine(design(), n_declared, beside=len(lines) - 1)
                    fit2 = _Wls(X2, v)
                    beta2 = fit2.solve(y)
                    e2 = np.where(bt.good, y - X2 @ beta2, 0.0)
                    c_in, v_in = _coupling_and_variance(read(X2, fit2, beta2, e2, lines[n_declared:]), kr, ki)
                    # kept where it makes the coupling better determined, or moves it by more
                    # than BESIDE_Z sigma of the difference (Hausman)
                    keep = (math.isfinite(c_in) and math.isfinite(v_in)
                            and (v_in < v_out or (c_in - c_out) ** 2 > BESIDE_Z ** 2 * (v_in - v_out)))
                except (InsufficientDataError, np.linalg.LinAlgError):
                    keep = False
                if keep:
                    X, fit, beta, e = X2, fit2, beta2, e2
                    kept_beside = True
                else:
                    lines[:] = saved
        beside.append(kept_beside)
        found = lines[n_declared:]
        finals.append((X, fit, beta, e, found))
        channels.append(read(X, fit, beta, e, found))
        # each line's |phasor|^2 against the channel's white floor: how well it measures it
        snr = []
        for l in range(len(lines)):
            o = Pb + LINE_COLUMNS * l
            xl = complex(beta[o] + beta[o + 6] * ubar, -(beta[o + 1] + beta[o + 7] * ubar))
            snr.append(abs(xl) ** 2 / floor_ch[i] if floor_ch[i] > 0 else 0.0)
        stage1.append((Xb, list(lines), n_declared, snr))
        designs.append(ChannelDesign(Xb, list(lines), n_declared, [False] * len(lines)))

    # lines shared between channels (docs), each channel against the others' first-stage lines
    if config.max_lines > 0 and nch > 1:
        shared = {i: share(i) for i in range(nch) if floor_ch[i] > 0}
        for i, new in shared.items():
            if new is not None:
                X, fit, beta, e, found = new[:5]
                finals[i] = (X, fit, beta, e, found)
                channels[i] = read(X, fit, beta, e, found)
                designs[i] = ChannelDesign(stage1[i][0], list(new[5]), stage1[i][2], list(new[6]))

    # the tilt stage (docs, "The yaw seen through the residual tilt"): with three gyros
    if config.kinematic_regressors and nch == VERTICAL + 1:
        def line_block(f, fx):
            cols = line_columns(config, bt, f)
            return cols[:, :FIXED_LINE_COLUMNS] if fx else cols

        def floor_of(x):
            return float(np.median(periodogram(filled(x), vf)[upper]))

        tilted = tilt_stage(config, bt.good, tau, u, v, Xg, bt.g, ubar, guard, floor_ch, designs,
                            finals, line_block, floor_of, read)
        for i, (X, fit, beta, e, found, ch) in tilted.items():
            finals[i] = (X, fit, beta, e, found)
            channels[i] = ch

    # references (docs, "References"): a channel whose own data say less about its coupling
    # than its prior does (sigma > prior std) lends every other channel two columns, its rate
    # and the angle it measures (the rate's running integral), each less its dither line; the
    # coupling is composed from them in the read-out (estimate_ls). A better-determined
    # channel would only carry its own error at f0 into the others.
    for ch, b in zip(channels, beside):
        ch.beside = b
    amp = abs(Theta)
    if lent is not None:
        # the second pass: the lent columns' coefficients, composed as the references' are
        for i, ch in enumerate(channels):
            for (j, k), col in lent_at[i]:
                ch.refs.setdefault(j, [0.0, 0.0, lent[j][2]])[k] = float(finals[i][2][col])
        return SeaFit(K=K, ubar=ubar, theta_phasor=complex(Theta), theta_slope=complex(X1),
                      channels=channels, samples_used=int(bt.L[bt.good].sum()), f_ref=f_ref)
    refs = []
    lenders = []
    if config.coupling_prior_std and amp > 0:
        jc = np.array([kr, ki])     # the coupling's direction (above)
        for j in range(nch):
            sd = math.sqrt(max(float(jc @ channels[j].cov_pc_ps @ jc), 0.0))
            if config.coupling_prior_std[j] > 0 and floor_ch[j] > 0 and sd > config.coupling_prior_std[j]:
                refs.append(j)
    if amp > 0:
        # every channel with white noise lends its columns to the second pass (docs, "Lent
        # columns"), with or without a prior
        lenders = [j for j in range(nch) if floor_ch[j] > 0]
    ref_cols = {}
    for j in lenders:
        rate = np.where(bt.good, bt.g[:, j] - Xg[:, 0:2] @ finals[j][2][0:2], 0.0)
        step = filled(bt.g[:, j]) * Lf * dt          # the rotation of each block, rad
        angle = np.where(bt.good, np.cumsum(step) - 0.5 * step, 0.0)
        gamma = gcommon.solve(angle)[0:2]
        angle = np.where(bt.good, angle - Xg[:, 0:2] @ gamma, 0.0)
        ang_phasor = complex(gamma[0] - 1j * gamma[1])
        floor_angle = float(np.median(periodogram(filled(angle), vf)[upper]))
        ref_cols[j] = ((rate, floor_ch[j]), (angle, floor_angle), ang_phasor)
    for i in range(nch):
        X, _, _, _, found = finals[i]
        cand = [(j, k) for j in refs if j != i for k in (0, 1)]
        P = X.shape[1]
        while cand:
            X2 = np.column_stack([X] + [ref_cols[j][k][0] for j, k in cand])
            try:
                fit2 = _Wls(X2, v)
            except InsufficientDataError:
                cand = []       # not separable: the channel keeps its fit without references
                break
            beta2 = fit2.solve(bt.g[:, i])
            if not floor_ch[i] > 0:
                break
            gains = [beta2[P + c] ** 2 * ref_cols[j][k][1] / floor_ch[i] for c, (j, k) in enumerate(cand)]
            worst = int(np.argmax(gains))
            if not gains[worst] > 0.5:
                break
            del cand[worst]
        if not cand:
            continue
        e2 = np.where(bt.good, bt.g[:, i] - X2 @ beta2, 0.0)
        ch = read(X2, fit2, beta2, e2, found, channels[i].tilt)
        ch.phasor1, ch.cov1 = channels[i].phasor, channels[i].cov_pc_ps
        ch.bias = channels[i].bias     # the channel's own bias (a column carries the other's)
        ch.beside = channels[i].beside
        for c, (j, k) in enumerate(cand):
            r = ch.refs.setdefault(j, [0.0, 0.0, ref_cols[j][2]])
            r[k] = float(beta2[P + c])
        stage2[i] = ch
    for i, ch in stage2.items():
        channels[i] = ch
    second = None
    if lenders and nch > 1:     # (one channel: nobody to lend to)
        try:
            second = fit_sea(config, bounds, bad, dither, gyro,
                             lent={j: ref_cols[j] for j in lenders}).channels
        except InsufficientDataError:
            second = None       # the first pass stands
    used = int(bt.L[bt.good].sum())
    return SeaFit(K=K, ubar=ubar, theta_phasor=complex(Theta), theta_slope=complex(X1),
                  channels=channels, samples_used=used, f_ref=f_ref, lent=second)
