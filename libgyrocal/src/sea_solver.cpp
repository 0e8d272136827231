// The ls estimator at sea, transcribed from docs/estimators.md ("Method ls at sea"); the
// reference python/gyrocal/reference/sea.py is written from the same page.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "internal/sea_solver.hpp"

namespace gyrocal {

namespace {

constexpr double kGold = 0.6180339887498949;  // (sqrt(5) - 1) / 2

// The polynomial sum_p coef[p] u^p, p = 0..order, at u (rad/s): a channel's bias at the centre.
double polynomial_at(const double *coef, int order, double u) {
    double value = 0.0, upow = 1.0;
    for (int p = 0; p <= order; ++p, upow *= u) value += coef[p] * upow;
    return value;
}
constexpr double kRcondMin = 1e-12;

// Mean of e^{i w k dt}, k = 0..L-1, relative to the block centre.
inline double dirichlet(double omega, double L, double dt) {
    if (omega == 0.0) return 1.0;
    return std::sin(0.5 * omega * L * dt) / (L * std::sin(0.5 * omega * dt));
}

}  // namespace

// numpy's median: the middle value, or the mean of the two middle values (reorders x).
double median_of(double *x, size_t m) {
    if (m == 0) return NAN;
    std::nth_element(x, x + m / 2, x + m);
    const double hi = x[m / 2];
    if (m % 2) return hi;
    const double lo = *std::max_element(x, x + m / 2);
    return (lo + hi) / 2.0;
}

int64_t SeaSolver::capacity_blocks(const EstimatorSetup &s) {
    const double n0 = s.samples_per_period;
    const int64_t periods =
        static_cast<int64_t>(std::floor(s.cfg.max_record_s * s.cfg.sample_rate_hz / n0)) + 2;
    const int64_t per_period = (static_cast<int64_t>(std::ceil(n0)) + 1) / s.block_length + 2;
    return periods * per_period;
}

void SeaSolver::configure(const EstimatorSetup &setup, int channels) {
    setup_ = &setup;
    nch_ = channels;
    cap_ = capacity_blocks(setup);
    const size_t cap = static_cast<size_t>(cap_);
    for (auto *vec : {&tau_, &u_, &L_, &v_, &vf_, &Lg_, &h_, &theta_, &e_, &s_, &y_, &vx_}) vec->assign(cap, 0.0);
    period_.assign(cap, 0);
    grid_.assign(cap, 0);
    rec_good_.assign(cap, 0);
    X_.assign(cap * kMaxDesignColumns, 0.0);
    ref_.assign(cap * 2 * static_cast<size_t>(channels), 0.0);
    lend_.assign(cap * 2 * static_cast<size_t>(channels), 0.0);
    tilt_.assign(channels == GYROCAL_MAX_CHANNELS ? cap * kVertical : 0, 0.0);
    kin_.assign(cap * static_cast<size_t>(channels), 0.0);
    pc_ = 4 + 2 * (setup.cfg.harmonics - 1) + setup.cfg.drift_order + 1;
    Xc_.assign(cap * static_cast<size_t>(pc_), 0.0);
    pg_ = pc_ - 2;
    Xg_.assign(cap * static_cast<size_t>(pg_), 0.0);
    const size_t PP = static_cast<size_t>(kMaxDesignColumns) * kMaxDesignColumns;
    for (auto *vec : {&A_, &Ae_, &chol_, &inv_}) vec->assign(PP, 0.0);
    for (auto *vec : {&d_, &rhs_, &tmp_, &beta_}) vec->assign(kMaxDesignColumns, 0.0);
    tmp2_.assign(4 * cap, 0.0);
    // The periodogram grid: one slot per block rate sample of the longest record, zero padded.
    const double max_used = setup.cfg.max_record_s * setup.cfg.sample_rate_hz + setup.samples_per_period;
    const size_t n_grid = static_cast<size_t>(max_used / setup.block_length) + 4;
    const size_t nfft = next_pow2(kZeroPad * n_grid);
    fft_.configure(nfft);
    spec_.assign(nfft, std::complex<double>(0.0, 0.0));
    power_.assign(nfft / 2 + 1, 0.0);
    freqs_.assign(nfft / 2 + 1, 0.0);
    scratch_.assign(nfft / 2 + 1, 0.0);
    base_mask_.assign(nfft / 2 + 1, 0);
    mask_.assign(nfft / 2 + 1, 0);
    idx_.assign(nfft / 2 + 1, 0);
}

bool SeaSolver::fits(int64_t periods) const {
    const int64_t n = round_half_away(static_cast<double>(periods) * setup_->samples_per_period);
    return !(static_cast<double>(n) * setup_->dt > setup_->cfg.max_record_s);
}

// A[p][q] for q in [first, first + count) and every p < P, both halves.
void SeaSolver::set_column_products(int first, int count, int P) {
    const size_t ld = static_cast<size_t>(kMaxDesignColumns);
    double *vx = vx_.data();  // v x_q, once per column
    for (int q = first; q < first + count; ++q) {
        const double *xq = X_.data() + static_cast<size_t>(q) * cap_;
        for (int64_t b = 0; b < n_; ++b) vx[b] = v_[b] * xq[b];
        for (int p = 0; p < P; ++p) {
            const double *xp = X_.data() + static_cast<size_t>(p) * cap_;
            double a = 0.0;
            for (int64_t b = 0; b < n_; ++b) a += xp[b] * vx[b];
            A_[static_cast<size_t>(p) * ld + q] = a;
            A_[static_cast<size_t>(q) * ld + p] = a;
        }
    }
}

// Weighted least squares over the first P columns with the normal matrix A_ (equilibrated,
// Cholesky, condition from the factor's diagonal). inverse: leaves (X'VX)^-1 in inv_.
gyrocal_status SeaSolver::wls(int P, const double *y, double *beta, bool inverse, ErrorSlot &slot) {
    const size_t ld = static_cast<size_t>(kMaxDesignColumns);
    for (int p = 0; p < P; ++p) {
        const double a = A_[static_cast<size_t>(p) * ld + p];
        d_[p] = std::sqrt(a);
        if (!(std::isfinite(d_[p]) && d_[p] > 0.0))
            return slot.set(GYROCAL_E_INSUFFICIENT_DATA,
                            "ls at sea: a regressor has no data (all its blocks were dropped)");
    }
    for (int p = 0; p < P; ++p)
        for (int q = 0; q < P; ++q)
            Ae_[p * ld + q] = A_[p * ld + q] / (d_[p] * d_[q]);
    // Cholesky Ae = C C^T (lower).
    for (int j = 0; j < P; ++j) {
        double s = Ae_[j * ld + j];
        for (int k = 0; k < j; ++k) s -= chol_[j * ld + k] * chol_[j * ld + k];
        if (!(s > 0.0)) return slot.set(GYROCAL_E_INSUFFICIENT_DATA, "ls at sea: singular normal equations");
        const double cjj = std::sqrt(s);
        chol_[j * ld + j] = cjj;
        for (int i = j + 1; i < P; ++i) {
            double t = Ae_[i * ld + j];
            for (int k = 0; k < j; ++k) t -= chol_[i * ld + k] * chol_[j * ld + k];
            chol_[i * ld + j] = t / cjj;
        }
    }
    // Condition: (min/max of the Cholesky diagonal)^2 of the equilibrated matrix (docs).
    double dmin = chol_[0], dmax = chol_[0];
    for (int j = 1; j < P; ++j) {
        dmin = std::fmin(dmin, chol_[j * ld + j]);
        dmax = std::fmax(dmax, chol_[j * ld + j]);
    }
    const double rcond = (dmin / dmax) * (dmin / dmax);
    if (!(rcond >= kRcondMin))
        return slot.set(GYROCAL_E_INSUFFICIENT_DATA,
                        "ls at sea: normal equations ill-conditioned (rcond %.3g < %g)", rcond, kRcondMin);
    if (inverse) {
        // (X'VX)^-1 column by column through the factor, then un-equilibrated.
        for (int q = 0; q < P; ++q) {
            for (int i = 0; i < P; ++i) {
                double t = i == q ? 1.0 : 0.0;
                for (int k = 0; k < i; ++k) t -= chol_[i * ld + k] * tmp_[k];
                tmp_[i] = t / chol_[i * ld + i];
            }
            for (int i = P - 1; i >= 0; --i) {
                double t = tmp_[i];
                for (int k = i + 1; k < P; ++k) t -= chol_[k * ld + i] * inv_[k * ld + q];
                inv_[i * ld + q] = t / chol_[i * ld + i];
            }
        }
        for (int p = 0; p < P; ++p)
            for (int q = 0; q < P; ++q) inv_[p * ld + q] /= d_[p] * d_[q];
    }
    for (int p = 0; p < P; ++p) {
        const double *xp = X_.data() + static_cast<size_t>(p) * cap_;
        double r = 0.0;
        for (int64_t b = 0; b < n_; ++b) r += xp[b] * (v_[b] * y[b]);
        rhs_[p] = r / d_[p];
    }
    for (int i = 0; i < P; ++i) {
        double t = rhs_[i];
        for (int k = 0; k < i; ++k) t -= chol_[i * ld + k] * tmp_[k];
        tmp_[i] = t / chol_[i * ld + i];
    }
    for (int i = P - 1; i >= 0; --i) {
        double t = tmp_[i];
        for (int k = i + 1; k < P; ++k) t -= chol_[k * ld + i] * beta[k];
        beta[i] = t / chol_[i * ld + i];
    }
    for (int p = 0; p < P; ++p) beta[p] /= d_[p];
    return GYROCAL_OK;
}

// The 8 columns of a line at f from column col: c, s, c th, s th, c th^2, s th^2, u c, u s
// (the first `count` of them).
void SeaSolver::line_columns(int col, double f, int count) {
    const double w = 2.0 * M_PI * f;
    const double dt = setup_->dt;
    double *x = X_.data() + static_cast<size_t>(col) * cap_;
    const size_t n = static_cast<size_t>(cap_);
    for (int64_t b = 0; b < n_; ++b) {
        const double d = dirichlet(w, L_[b], dt);
        const double c = d * std::cos(w * tau_[b]), s = d * std::sin(w * tau_[b]);
        const double th = theta_[b], th2 = th * th;
        x[b] = c;
        x[n + b] = s;
        x[2 * n + b] = c * th;
        x[3 * n + b] = s * th;
        x[4 * n + b] = c * th2;
        x[5 * n + b] = s * th2;
        if (count > kFixedLineColumns) {
            x[6 * n + b] = u_[b] * c;
            x[7 * n + b] = u_[b] * s;
        }
    }
}

void SeaSolver::common_columns() {
    const auto &c = setup_->cfg;
    const double f0 = f_ref_, dt = setup_->dt;
    const size_t n = static_cast<size_t>(cap_);
    double *x = Xc_.data();
    auto put = [&](int col, double freq, bool slope) {
        const double w = 2.0 * M_PI * freq;
        for (int64_t b = 0; b < n_; ++b) {
            const double d = dirichlet(w, L_[b], dt);
            const double cc = d * std::cos(w * tau_[b]), ss = d * std::sin(w * tau_[b]);
            x[col * n + b] = cc;
            x[(col + 1) * n + b] = ss;
            if (slope) {
                x[(col + 2) * n + b] = u_[b] * cc;
                x[(col + 3) * n + b] = u_[b] * ss;
            }
        }
    };
    put(0, f0, true);
    int col = 4;
    for (int h = 2; h <= c.harmonics; ++h, col += 2) put(col, h * f0, false);
    for (int p = 0; p <= c.drift_order; ++p, ++col)
        for (int64_t b = 0; b < n_; ++b)
            x[col * n + b] = p == 0 ? 1.0 : p == 1 ? u_[b] : u_[b] * u_[b];
}

// A gyro senses c dtheta/dt + q w theta: its dither response has the dither's shape, so its
// dither line is the angle's, with the angle's own slope, and has two coefficients, the centre
// phasor. Free slope columns u c1, u s1 in every gyro channel (as the plain ls has) let a ship
// line a bin from f0 trade its amplitude drift for the coupling's: 4-8x the Cramer-Rao bound
// of the coupling at 0.6-0.7 bins (docs/estimators.md).
void SeaSolver::gyro_columns(std::complex<double> r) {
    const size_t n = static_cast<size_t>(cap_);
    const double *c1 = Xc_.data(), *s1 = Xc_.data() + n;
    double *x = Xg_.data();
    for (int64_t b = 0; b < n_; ++b) {
        const double du = u_[b] - ubar_;
        const double a = 1.0 + r.real() * du, bb = r.imag() * du;
        x[b] = a * c1[b] - bb * s1[b];
        x[n + b] = bb * c1[b] + a * s1[b];
    }
    std::memcpy(x + 2 * n, Xc_.data() + 4 * n, sizeof(double) * n * static_cast<size_t>(pg_ - 2));
}

double SeaSolver::line_power(const double *s, double f) const {
    const double w = 2.0 * M_PI * f;
    double re = 0.0, im = 0.0;
    for (int64_t b = 0; b < n_; ++b) {
        const double ph = w * tau_[b];
        re += s[b] * std::cos(ph);
        im += s[b] * std::sin(ph);
    }
    return re * re + im * im;
}

size_t SeaSolver::residual_periodogram(const double *lines, int n_lines, const double *passed,
                                       int n_passed) {
    const double *e = e_.data();
    double *s = s_.data();
    for (size_t q = 0; q < nfft_; ++q) spec_[q] = 0.0;
    for (int64_t b = 0; b < n_; ++b) {
        s[b] = v_[b] * e[b];
        spec_[static_cast<size_t>(grid_[b])] += s[b];
    }
    fft_.forward(spec_.data(), nfft_);
    size_t count = 0;
    for (size_t q = 0; q < nfft_ / 2 + 1; ++q) {
        power_[q] = std::norm(spec_[q]);
        bool ok = base_mask_[q] != 0;
        for (int l = 0; l < n_lines && ok; ++l)
            if (std::fabs(freqs_[q] - lines[l]) < excl_) ok = false;
        for (int l = 0; l < n_passed && ok; ++l)
            if (std::fabs(freqs_[q] - passed[l]) < kPassedWidth * excl_) ok = false;
        if (ok) idx_[count++] = static_cast<int64_t>(q);
    }
    return count;
}

double SeaSolver::background(double f, size_t count) {
    const double f0 = 1.0 / setup_->cfg.dither_period_s;
    const double near_w = std::fmax(0.25 * f0, 16.0 / T_rec_), near_min = 2.0 / T_rec_;
    size_t m = 0;
    for (size_t r = 0; r < count; ++r) {
        const double dist = std::fabs(freqs_[static_cast<size_t>(idx_[r])] - f);
        if (dist <= near_w && dist >= near_min) scratch_[m++] = power_[static_cast<size_t>(idx_[r])];
    }
    if (m < 8) {
        m = count;
        for (size_t r = 0; r < count; ++r) scratch_[r] = power_[static_cast<size_t>(idx_[r])];
    }
    return median_of(scratch_.data(), m) / std::log(2.0);
}

double SeaSolver::pair_partner(double f_hat, double eta, size_t count) {
    size_t m = 0;
    for (size_t r = 0; r < count; ++r)
        if (!(std::fabs(freqs_[static_cast<size_t>(idx_[r])] - f_hat) < excl_)) idx_[m++] = idx_[r];
    const double width = kPairWidth / T_rec_;
    int64_t best = -1;
    for (size_t r = 0; r < m; ++r) {
        const int64_t q = idx_[r];
        if (std::fabs(freqs_[static_cast<size_t>(q)] - f_hat) <= width &&
            (best < 0 || power_[static_cast<size_t>(q)] > power_[static_cast<size_t>(best)]))
            best = q;
    }
    if (best < 0) return NAN;
    const double fk = freqs_[static_cast<size_t>(best)];
    if (!(power_[static_cast<size_t>(best)] > eta * background(fk, m))) return NAN;
    return golden_max(s_.data(), fk - df_fine_, fk + df_fine_);
}

double SeaSolver::golden_max(const double *s, double lo, double hi) const {
    auto J = [&](double f) { return line_power(s, f); };
    double a = lo, b = hi;
    double c = b - kGold * (b - a), d = a + kGold * (b - a);
    double fc = J(c), fd = J(d);
    for (int i = 0; i < kGoldenSteps; ++i) {
        if (fc >= fd) {
            b = d;
            d = c;
            fd = fc;
            c = b - kGold * (b - a);
            fc = J(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + kGold * (b - a);
            fd = J(d);
        }
    }
    return 0.5 * (a + b);
}

// Dropped blocks of x filled by linear interpolation (in block index) between their nearest
// kept neighbours (the nearest one at an end), into f.
// The floor of a block series: dropped blocks are filled (fill_dropped), and every block weighs w_b L_b, so a dropped
// block leaves no notch in the window. A notch spreads the series' low-frequency content (the
// dither response, the bias) over every frequency: one block dropped for a spike raised two
// channels' floors a million-fold and flipped the drop rule (test_spikes, paper2003 seed 5).
void SeaSolver::fill_dropped(const double *x, double *f) const {
    int64_t prev = -1;  // last kept block
    for (int64_t b = 0; b < n_;) {
        if (rec_good_[static_cast<size_t>(b)]) {
            f[b] = x[b];
            prev = b++;
            continue;
        }
        int64_t next = b + 1;  // first kept block after this gap (n_: none)
        while (next < n_ && !rec_good_[static_cast<size_t>(next)]) ++next;
        for (; b < next; ++b) {
            if (prev < 0 && next >= n_) f[b] = 0.0;
            else if (prev < 0) f[b] = x[next];
            else if (next >= n_) f[b] = x[prev];
            else  // numpy.interp's arithmetic, as the reference
                f[b] = (x[next] - x[prev]) / static_cast<double>(next - prev) * static_cast<double>(b - prev) + x[prev];
        }
    }
}

double SeaSolver::noise_floor(const double *x) {
    double *f = y_.data();
    fill_dropped(x, f);
    for (size_t q = 0; q < nfft_; ++q) spec_[q] = 0.0;
    for (int64_t b = 0; b < n_; ++b) spec_[static_cast<size_t>(grid_[b])] += vf_[b] * f[b];
    fft_.forward(spec_.data(), nfft_);
    size_t m = 0;
    for (size_t q = 0; q < nfft_ / 2 + 1; ++q)
        if (freqs_[q] >= 0.5 * f_top_ && freqs_[q] < f_top_) scratch_[m++] = std::norm(spec_[q]);
    return median_of(scratch_.data(), m);
}

// The least weighted RSS on a grid of kBesideStepBins over the ring on both sides of f0, each
// point fitted with the line's columns at P (the residual's periodogram cannot place such a
// line: the dither columns take most of it, and on sea_lines seed 250 east, read over 280 s, its
// largest ring bin lay on the other side of f0, from where the line walked into the dither line).
double SeaSolver::beside_f0_frequency(const SeaRecord &rec, const double *y, int P, const double *lines,
                                      int n_lines) {
    const double f0 = 1.0 / setup_->cfg.dither_period_s;
    double f_hat = NAN, rss_best = INFINITY;
    ErrorSlot quiet;
    for (int side = -1; side <= 1; side += 2)
        for (double d = kDeclaredGuardBins; d < 0.5; d += kBesideStepBins) {
            const double f = f0 + side * d / T_rec_;
            if (!kept(f, lines, n_lines, -1, guard_declared_)) continue;
            line_columns(P, f);
            set_column_products(P, kLineColumns, P + kLineColumns);
            if (wls(P + kLineColumns, y, beta_.data(), false, quiet) != GYROCAL_OK) continue;
            const double rss = weighted_rss(rec, y, P + kLineColumns);
            if (rss < rss_best) rss_best = rss, f_hat = f;
        }
    return f_hat;
}

bool SeaSolver::coupling_direction(const SeaSolution &out, double T0, double &kr, double &ki) {
    kr = ki = 0.0;
    if (!(std::abs(out.theta) > 0.0)) return false;
    const double f_m = out.f_ref + (out.theta_slope / out.theta).imag() / (2.0 * M_PI * T0);
    const std::complex<double> kappa = 1.0 / (std::complex<double>(0.0, 2.0 * M_PI * f_m) * out.theta);
    kr = kappa.real(), ki = kappa.imag();
    return true;
}

double SeaSolver::coupling_of(const SeaChannel &ch, double kr, double ki, double &var) {
    var = kr * kr * ch.cov[0][0] + 2.0 * kr * ki * ch.cov[0][1] + ki * ki * ch.cov[1][1];
    return kr * ch.pc + ki * ch.ps;
}

// The harmonics h f0 up to H + 2 are guarded, not only the modelled h <= H: a line at (H+1) f0
// or (H+2) f0 has dither-sideband columns (times theta, theta^2) on the modelled harmonics, and
// through the dither angle's own harmonics on f0 (a noise-free record took the earth rate's 4th
// harmonic, 1e-10 rad/s, as a sea line and moved the dither-axis coupling by 12.8"). Leaving such
// a line out costs nothing: over whole periods it is orthogonal to the dither line. Higher
// harmonics stay searchable: a line found there has no column near f0 or the harmonics, and
// guarding them made the search stop early on their leakage (docs, "Line search").
bool SeaSolver::near_harmonic(double f, double f0, double guard) const {
    if (!(f >= guard_dc_)) return true;
    const double top = setup_->cfg.harmonics + 2.0;
    const double h = std::nearbyint(f / f0);
    for (double k = std::fmax(1.0, h - 1.0); k <= std::fmin(h + 1.0, top); k += 1.0)
        if (!(std::fabs(f - k * f0) >= guard)) return true;
    return false;
}

bool SeaSolver::kept(double f, const double *lines, int n_lines, int skip, double guard) const {
    const double f0 = 1.0 / setup_->cfg.dither_period_s;
    if (!(f > 0.0 && f < f_top_)) return false;
    if (near_harmonic(f, f0, guard)) return false;
    for (int l = 0; l < n_lines; ++l)
        if (l != skip && std::fabs(f - lines[l]) < excl_) return false;
    return true;
}

// e = y - X beta over the first P columns (beta_), 0 for dropped blocks.
void SeaSolver::residual(const SeaRecord &rec, const double *y, int P, double *e) const {
    const size_t n = static_cast<size_t>(cap_);
    const double *beta = beta_.data();
    for (int64_t b = 0; b < n_; ++b) {
        if (!rec.good[static_cast<size_t>(b)]) {
            e[b] = 0.0;
            continue;
        }
        double fit = 0.0;
        for (int p = 0; p < P; ++p) fit += X_[static_cast<size_t>(p) * n + b] * beta[p];
        e[b] = y[b] - fit;
    }
}

// The errors-in-variables rule (docs/estimators.md, "Kinematic regressors"): of the columns
// whose coefficients are beta[0..n_cand), column c costing beta^2 floors[cand[c]] /
// channel_floor of the channel's own white noise, the first costliest one above 1/2, or -1.
int SeaSolver::costliest_column(const double *beta, const int *cand, int n_cand, const double *floors,
                                double channel_floor) {
    int worst = -1;
    double worst_gain = 0.5;
    for (int c = 0; c < n_cand; ++c) {
        const double gain = beta[c] * beta[c] * floors[cand[c]] / channel_floor;
        if (gain > worst_gain) worst_gain = gain, worst = c;
    }
    return worst;
}

// The final fit of a channel's design (the first P columns, with the inverse), its residual
// and the noise at f0 from batch projections of it (docs/estimators.md, "Result and sigma").
gyrocal_status SeaSolver::finish_channel(const SeaRecord &rec, const double *y, int P, int64_t nb, int64_t B,
                                         SeaChannel &ch, ErrorSlot &slot) {
    const size_t n = static_cast<size_t>(cap_);
    double *beta = beta_.data();
    double *e = e_.data();
    const gyrocal_status st = wls(P, y, beta, true, slot);
    if (st != GYROCAL_OK) return st;
    residual(rec, y, P, e);
    const size_t ld = static_cast<size_t>(kMaxDesignColumns);
    // cov_unit[0..1][0..1] = (G X' diag(v^2/L) X G) via r_j = X G[:, j]: the gyro columns'
    // coefficients are the centre phasor (pc, ps).
    double *r4 = tmp2_.data();
    for (int j = 0; j < 2; ++j)
        for (int64_t b = 0; b < n_; ++b) {
            double t = 0.0;
            for (int p = 0; p < P; ++p) t += X_[static_cast<size_t>(p) * n + b] * inv_[p * ld + j];
            r4[static_cast<size_t>(j) * n + b] = t;
        }
    double cu[2][2];
    for (int a = 0; a < 2; ++a)
        for (int c = 0; c < 2; ++c) {
            double t = 0.0;
            for (int64_t b = 0; b < n_; ++b) {
                const double lg = Lg_[b] > 0.0 ? Lg_[b] : 1.0;
                t += r4[static_cast<size_t>(a) * n + b] * (v_[b] * v_[b] / lg) * r4[static_cast<size_t>(c) * n + b];
            }
            cu[a][c] = t;
        }
    double Z = 0.0, E = 0.0;
    const double *q0 = Xc_.data(), *q1 = Xc_.data() + n;
    for (int64_t kb = 0; kb < nb; ++kb) {
        double z0 = 0.0, z1 = 0.0;
        // t = X' Q_k (P x 2), then u = G t.
        for (int p = 0; p < P; ++p) tmp_[p] = 0.0, rhs_[p] = 0.0;
        for (int64_t b = 0; b < n_; ++b) {
            if (period_[b] / B != kb) continue;
            const double w = Lg_[b] * h_[b];
            const double qa = w * q0[b], qb = w * q1[b];
            z0 += qa * e[b];
            z1 += qb * e[b];
            for (int p = 0; p < P; ++p) {
                const double x = X_[static_cast<size_t>(p) * n + b];
                tmp_[p] += x * qa;
                rhs_[p] += x * qb;
            }
        }
        Z += z0 * z0 + z1 * z1;
        double ua[kMaxDesignColumns], ub[kMaxDesignColumns];
        for (int p = 0; p < P; ++p) {
            double ta = 0.0, tb = 0.0;
            for (int q = 0; q < P; ++q) {
                ta += inv_[p * ld + q] * tmp_[q];
                tb += inv_[p * ld + q] * rhs_[q];
            }
            ua[p] = ta;
            ub[p] = tb;
        }
        for (int64_t b = 0; b < n_; ++b) {
            if (!rec.good[static_cast<size_t>(b)]) continue;
            double xa = 0.0, xb = 0.0;
            for (int p = 0; p < P; ++p) {
                const double x = X_[static_cast<size_t>(p) * n + b];
                xa += x * ua[p];
                xb += x * ub[p];
            }
            const bool in = period_[b] / B == kb;
            const double w = in ? Lg_[b] * h_[b] : 0.0;
            const double ma = w * q0[b] - v_[b] * xa, mb = w * q1[b] - v_[b] * xb;
            E += (ma * ma + mb * mb) / Lg_[b];
        }
    }
    ch.sigma2 = E > 0.0 ? Z / E : NAN;
    ch.cov[0][0] = ch.sigma2 * cu[0][0];
    ch.cov[0][1] = ch.cov[1][0] = ch.sigma2 * cu[0][1];
    ch.cov[1][1] = ch.sigma2 * cu[1][1];
    // The tilt column this design could not hold (sea_tilt.cpp): its part at f0 and the
    // systematic of that correction.
    ch.cov[0][0] += ch.tilt_sys[0] * ch.tilt_sys[0];
    ch.cov[0][1] += ch.tilt_sys[0] * ch.tilt_sys[1];
    ch.cov[1][0] = ch.cov[0][1];
    ch.cov[1][1] += ch.tilt_sys[1] * ch.tilt_sys[1];
    ch.pc = beta[0] - ch.tilt_shift[0];
    ch.ps = beta[1] - ch.tilt_shift[1];
    const int po = 2 + 2 * (setup_->cfg.harmonics - 1);
    ch.bias = polynomial_at(beta + po, setup_->cfg.drift_order, ubar_);
    ch.n_regressors = P;
    return GYROCAL_OK;
}

double SeaSolver::acquire_dither_frequency(double f0) {
    // The dither angle's power |sum_b v_b theta_b e^{-i 2 pi f tau_b}|^2 on a grid of
    // kAcquireStep / T_rec over f0 (1 +- frequency_tol) (the first of equal maxima), refined by
    // golden section over the grid step around it.
    const double tol = setup_->cfg.frequency_tol, df = kAcquireStep / T_rec_;
    double *s = s_.data();
    for (int64_t b = 0; b < n_; ++b) s[b] = v_[b] * theta_[b];
    const double lo = f0 * (1.0 - tol);
    // The count is bounded as a double first: a hostile frequency_tol (any finite value > 0 is
    // valid) would overflow int64_t, which is undefined behaviour.
    const double steps = std::floor(2.0 * tol * f0 / df);
    if (!(steps >= 1.0) || steps > static_cast<double>(kAcquireMaxSteps)) return f0;
    const int64_t m = static_cast<int64_t>(steps);
    double best = -1.0, f_best = f0;
    for (int64_t k = 0; k <= m; ++k) {
        const double f = lo + static_cast<double>(k) * df;
        const double p = line_power(s, f);
        if (p > best) best = p, f_best = f;
    }
    const double f_c = golden_max(s, f_best - df, f_best + df);
    // Close to f0 the passes find it themselves (and a dither on time keeps f0 exactly).
    return std::fabs(f_c - f0) > df ? f_c : f0;
}

void SeaSolver::record_design(ChannelDesign &dz, SeaChannel &ch) {
    for (int p = 0; p < 2; ++p) dz.dither[p] = beta_[static_cast<size_t>(p)];
    ch.n_lines = dz.n_lines - dz.n_declared;
    for (int l = 0; l < ch.n_lines; ++l) ch.lines_hz[l] = dz.lines[dz.n_declared + l];
    ch.pc1 = ch.pc, ch.ps1 = ch.ps;
    std::memcpy(ch.cov1, ch.cov, sizeof ch.cov);
    ch.n_refs = 0;
    // The second pass: the lent columns' coefficients, composed like references'.
    for (int c = 0; c < dz.n_kin; ++c) {
        if (dz.kin[c] < kLentIds) continue;
        const int j = (dz.kin[c] - kLentIds) / 2;
        const double b = beta_[static_cast<size_t>(pg_ + c)];
        int q = 0;
        while (q < ch.n_refs && ch.ref[q] != j) ++q;
        if (q == ch.n_refs) {
            ++ch.n_refs;
            ch.ref[q] = j;
            ch.ref_rate[q] = ch.ref_angle[q] = 0.0;
            ch.ref_angle_pc[q] = lend_pc_[j];
            ch.ref_angle_ps[q] = lend_ps_[j];
        }
        ((dz.kin[c] - kLentIds) % 2 == 0 ? ch.ref_rate[q] : ch.ref_angle[q]) = b;
    }
}

gyrocal_status SeaSolver::solve(const SeaRecord &rec, int64_t K, SeaSolution &out, ErrorSlot &slot) {
    const auto &cfg = setup_->cfg;
    const double n0 = setup_->samples_per_period, dt = setup_->dt, T0 = cfg.dither_period_s;
    const double f0 = 1.0 / T0;
    const int D = setup_->block_length, H = cfg.harmonics;
    const int64_t end = round_half_away(static_cast<double>(K) * n0);
    n_ = 0;
    while (n_ < rec.n && rec.m[static_cast<size_t>(n_)] < end) ++n_;
    f_top_ = 0.5 / (D * dt);
    T_rec_ = static_cast<double>(end) * dt;
    ubar_ = static_cast<double>(K) / 2.0;
    const int R_eff = static_cast<int>(std::min<int64_t>(cfg.taper_periods, K / 3));
    const double u_end = static_cast<double>(end) / n0;
    auto ramp = [&](double x) { return x < R_eff ? 0.5 * (1.0 - std::cos(M_PI * x / R_eff)) : 1.0; };
    int64_t k = 0, p_start = 0, p_end = round_half_away(n0);
    int64_t used = 0;
    for (int64_t b = 0; b < n_; ++b) {
        const size_t i = static_cast<size_t>(b);
        const int64_t m = rec.m[i];
        while (m >= p_end) {
            ++k;
            p_start = p_end;
            p_end = round_half_away(static_cast<double>(k + 1) * n0);
        }
        const double L = static_cast<double>(rec.length[i]);
        L_[i] = L;
        tau_[i] = (static_cast<double>(m) + 0.5 * (L - 1.0)) * dt;
        u_[i] = tau_[i] / T0;
        period_[i] = k;
        double w = 1.0;
        if (R_eff > 0) {
            const double centre = (static_cast<double>(m) + 0.5 * (L - 1.0)) / n0;
            w = ramp(centre) * ramp(u_end - centre);
        }
        const bool good = rec.good[i] != 0;
        v_[i] = good ? w * L : 0.0;
        vf_[i] = w * L;
        rec_good_[i] = good ? 1 : 0;
        Lg_[i] = good ? L : 0.0;
        if (good) used += rec.length[i];
        const double sh = std::sin(M_PI * (static_cast<double>(m - p_start) + 0.5 * (L - 1.0) + 0.5) /
                                   static_cast<double>(p_end - p_start));
        h_[i] = sh * sh;
        theta_[i] = rec.theta[i];
        grid_[i] = static_cast<int64_t>(
            std::nearbyint((static_cast<double>(m) + 0.5 * (L - 1.0)) / D - 0.5 * (D - 1.0) / D));
    }
    out.periods = K;
    out.samples_used = used;
    out.ubar = ubar_;

    // Common columns and the dither angle's fit, at the dither frequency the angle measures
    // (from a coarse estimate where the configured one is more than a grid step off: the
    // passes hold while the phase drifts by a fraction of a period over the record, and past
    // that the fit on columns at f0 averages the dither out: 8000 ppm over 1800 s read the
    // dither-axis couplings as 0 with sigmas below 1", docs/accuracy.md):
    // the dither line's slope columns follow a frequency offset only to first order, and the
    // rest (the phase's second order over the record) went into the scale factor's residual
    // (a log 2000 ppm off the configured period: k's sigma 0.3 -> 780 ppm). From the acquired
    // frequency, each pass moves it by the slope phasor's reading, as the readout does.
    const size_t n = static_cast<size_t>(cap_);
    double *beta = beta_.data();
    f_ref_ = acquire_dither_frequency(f0);
    for (int pass = 0; pass <= kDitherFrequencyPasses; ++pass) {
        common_columns();
        std::memcpy(X_.data(), Xc_.data(), sizeof(double) * n * static_cast<size_t>(pc_));
        set_column_products(0, pc_, pc_);
        const gyrocal_status st = wls(pc_, theta_.data(), beta, false, slot);
        if (st != GYROCAL_OK) return st;
        out.theta = std::complex<double>(beta[0] + beta[2] * ubar_, -(beta[1] + beta[3] * ubar_));
        out.theta_slope = std::complex<double>(beta[2], -beta[3]);
        out.f_ref = f_ref_;
        if (pass == kDitherFrequencyPasses || !(std::abs(out.theta) > 0.0)) break;
        const double step = (out.theta_slope / out.theta).imag() / (2.0 * M_PI * T0);
        // A step below kDitherFrequencyStep f0 is not taken: its phase over any record is
        // negligible, and a frequency on time keeps f0 exactly (so C and the reference, whose
        // last bits of such a step differ, evaluate the same columns).
        if (!(std::fabs(step) > kDitherFrequencyStep * f0)) break;
        // (an unmeasurable dither keeps the configured frequency: NO_DITHER says so)
        if (!(std::fabs((f_ref_ + step) / f0 - 1.0) <= cfg.frequency_tol)) break;
        f_ref_ += step;
    }
    gyrocal_status st = GYROCAL_OK;

    // Kinematic columns (docs/estimators.md): every channel's rate * tan(dither angle). The
    // gyro that is horizontal and perpendicular to the dither axis senses the vertical rate
    // through the dither tilt, omega_v sin(theta), while the vertical gyro reads
    // omega_v cos(theta): their ratio is tan(theta). A dither response times tan(theta) lies
    // at 0 and 2 f0, never at f0, so these columns cannot take the coupling along. The rates
    // themselves are no columns: as they are, each carries its own channel's dither response
    // into the coupling (all of it where the sea turns the platform about the dither axis);
    // projected off the dither columns, they could not change the coupling at all
    // (Frisch-Waugh) and would only hide from the residual, and so from sigma, the motion
    // they leave in it.
    // The channel's own bias (its fit's polynomial at the centre) is taken out of
    // the product first: times tan(theta) it would lie at f0. Only the constant: the fit has
    // no lines yet, so its drift terms hold the ship lines' leakage (a heading line 2.4 bins
    // from f0 leaked a slope that, times tan(theta), put a ramp at f0 into the horizontal
    // gyro's residual: 330 times its white level, sea_lines seed 29 east), and a slow vertical
    // rate (the autopilot) is one the other gyros sense, so it belongs in the column.
    const bool kin = cfg.kinematic_regressors != 0;
    if (kin) {
        const int po = 4 + 2 * (H - 1);
        for (int j = 0; j < nch_; ++j) {
            st = wls(pc_, rec.g[j].data(), beta, false, slot);
            if (st != GYROCAL_OK) return st;
            double *col = kin_.data() + static_cast<size_t>(j) * n;
            const double bias = polynomial_at(beta + po, cfg.drift_order, ubar_);
            for (int64_t b = 0; b < n_; ++b)
                col[b] = rec.gt[j][static_cast<size_t>(b)] - bias * rec.tan_theta[static_cast<size_t>(b)];
        }
    }
    // From here on the design's first columns are the gyro channels' (X_ held the common ones).
    gyro_columns(std::abs(out.theta) > 0.0 ? out.theta_slope / out.theta : std::complex<double>(0.0, 0.0));
    std::memcpy(X_.data(), Xg_.data(), sizeof(double) * n * static_cast<size_t>(pg_));
    set_column_products(0, pg_, pg_);

    // The periodogram's grid and its searchable bins.
    const int64_t n_grid = n_ > 0 ? grid_[static_cast<size_t>(n_ - 1)] + 1 : 1;
    nfft_ = next_pow2(static_cast<size_t>(kZeroPad * n_grid));
    if (nfft_ > fft_.max_size())
        return slot.set(GYROCAL_E_INTERNAL, "ls at sea: periodogram of %zu points exceeds its %zu", nfft_,
                        fft_.max_size());
    const size_t nbins = nfft_ / 2 + 1;
    df_fine_ = 1.0 / (static_cast<double>(nfft_ * static_cast<size_t>(D)) * dt);
    // Lines are searched down to half a Rayleigh bin (0.5/T_rec) from the dither line and its
    // harmonics: a ship line left out of the fit leaks into the coupling with a sigma that
    // does not show it (measured on sea_lines: a heading line 1.2 bins from f0, unmodelled,
    // moved the vertical gyro's scale factor by 8 %; lines 0.6-1 bin away, unmodelled at a
    // guard of one bin, gave 3000" errors), while a modelled one costs variance, which sigma
    // shows. Near 0 Hz the drift polynomial needs more room.
    guard_dc_ = std::fmax(0.05 * f0, 2.0 / T_rec_);
    guard_ = 0.5 / T_rec_;
    guard_declared_ = kDeclaredGuardBins / T_rec_;
    excl_ = std::fmax(0.01 * f0, 1.0 / T_rec_);
    for (size_t q = 0; q < nbins; ++q) {
        const double f = static_cast<double>(q) / (static_cast<double>(nfft_ * static_cast<size_t>(D)) * dt);
        freqs_[q] = f;
        base_mask_[q] = (f > 0.0 && f < f_top_ && !near_harmonic(f, f0, guard_)) ? 1 : 0;
    }

    // White-noise floors (the median periodogram over the upper half of the block-rate band,
    // where ship motion has no energy) of every kinematic column, then of every channel.
    bool priors = false;
    for (int j = 0; j < nch_; ++j) priors = priors || cfg.coupling_prior_std[j] > 0.0;
    const bool share = cfg.max_lines > 0 && nch_ > 1;
    for (int j = 0; j < nch_; ++j) {
        if (kin) floor_[j] = noise_floor(kin_.data() + static_cast<size_t>(j) * n);
        if (kin || priors || share) floor_[nch_ + j] = noise_floor(rec.g[j].data());
    }

    // Batches for the noise (as the plain ls): B = 2^l periods, >= 8 complete batches.
    int level = 0;
    for (int l = 0; l < 24; ++l)
        if (K / (int64_t(1) << l) >= 8) level = l;
    const int64_t B = int64_t(1) << level, nb = K / B;

    out.n_lent = 0;
    st = fit_channels(rec, nb, B, false, out, slot);
    if (st != GYROCAL_OK) return st;
    if (priors) {
        // The references are composed with the channels as the first pass left them (before
        // their own references), which the second pass composes with too.
        st = references(rec, nb, B, out);
        if (st != GYROCAL_OK) return st;
    }
    second_pass(rec, nb, B, out);  // with or without priors
    return GYROCAL_OK;
}

const double *SeaSolver::base_column(int id) const {
    const size_t n = static_cast<size_t>(cap_);
    return id < kLentIds ? kin_.data() + static_cast<size_t>(id) * n
                         : lend_.data() + static_cast<size_t>(id - kLentIds) * n;
}

gyrocal_status SeaSolver::fit_channels(const SeaRecord &rec, int64_t nb, int64_t B, bool lent, SeaSolution &out,
                                       ErrorSlot &slot) {
    const auto &cfg = setup_->cfg;
    const double T0 = cfg.dither_period_s;
    const size_t n = static_cast<size_t>(cap_);
    double *beta = beta_.data();
    const bool kin = cfg.kinematic_regressors != 0;
    const bool share = cfg.max_lines > 0 && nch_ > 1;
    gyrocal_status st = GYROCAL_OK;
    int64_t n_good = 0;
    for (int64_t b = 0; b < n_; ++b) n_good += rec_good_[static_cast<size_t>(b)] ? 1 : 0;
    // The coupling's direction in the dither phasor (pc, ps), as the references read it.
    double kr, ki;
    const bool have_kappa = coupling_direction(out, T0, kr, ki);
    for (int i = 0; i < nch_; ++i) {
        SeaChannel &ch = out.ch[i];
        ch.tilt_shift[0] = ch.tilt_shift[1] = ch.tilt_sys[0] = ch.tilt_sys[1] = 0.0;
        ch.beside = 0;
        const double *y = rec.g[i].data();
        // Base design: common columns, then the kinematic columns of the other channels, less
        // any that would add more white noise to this channel than half its own (a noisy,
        // scaled copy of a disturbance is no regressor: errors in variables, docs).
        // In the second pass the other channels' lent columns (rate, then angle, by channel)
        // follow: the same rule.
        int Pb = pg_;
        int kin_used[kMaxBaseIds] = {0};  // the ids of the base columns kept
        int *cand = kin_used, n_cand = 0;
        if (kin)
            for (int j = 0; j < nch_; ++j)
                if (j != i && floor_[j] > 0.0) cand[n_cand++] = j;  // (a dead channel offers nothing)
        if (lent)
            for (int j = 0; j < nch_; ++j)
                if (j != i && lenders_[j]) cand[n_cand++] = kLentIds + 2 * j, cand[n_cand++] = kLentIds + 2 * j + 1;
        if (n_cand > 0) {
            for (;;) {
                Pb = pg_;
                for (int c2 = 0; c2 < n_cand; ++c2, ++Pb)
                    std::memcpy(X_.data() + static_cast<size_t>(Pb) * n, base_column(cand[c2]),
                                sizeof(double) * static_cast<size_t>(n_));
                set_column_products(pg_, Pb - pg_, Pb);
                // (noise-free channel: nothing to amplify, every column stays)
                if (n_cand == 0 || !(floor_[nch_ + i] > 0.0)) break;
                st = wls(Pb, y, beta, false, slot);
                if (st != GYROCAL_OK) return st;
                const int worst = costliest_column(beta + pg_, cand, n_cand, floor_, floor_[nch_ + i]);
                if (worst < 0) break;
                for (int c2 = worst; c2 + 1 < n_cand; ++c2) cand[c2] = cand[c2 + 1];
                --n_cand;
            }
        }
        double lines[kMaxSeaLines];
        int n_lines = 0;
        // A declared line is taken down to an eighth of a bin from the harmonics: its frequency
        // is the caller's, not a peak that the dither line's leakage can place (sea_lines seed
        // 250 east, 300 s, declared: a heading line 0.35 bins from f0 was dropped, and the
        // vertical gyro was 37000" off with a sigma of 4900"). Closer, its columns are the
        // dither line's. Its refinement keeps guard_: a step into it is not taken.
        for (int j = 0; j < cfg.n_disturbances; ++j)
            if (kept(cfg.disturbance_hz[j], lines, n_lines, -1, guard_declared_))
                lines[n_lines++] = cfg.disturbance_hz[j];
        const int n_declared = n_lines;
        int P = Pb + kLineColumns * n_lines;
        // A line's columns and their products with every column of the design (both halves
        // of A_: a later line's update overwrites what an earlier one saw of it).
        auto add_line = [&](int l) {
            line_columns(Pb + kLineColumns * l, lines[l]);
            set_column_products(Pb + kLineColumns * l, kLineColumns, P);
        };
        for (int l = 0; l < n_lines; ++l) add_line(l);
        // Lines from `first` on take their frequency from their own slope phasor. A step that
        // would break the spacing rule is not taken: a declared line keeps its frequency, a
        // found one is not separable (GYROCAL_E_INSUFFICIENT_DATA: the caller drops it). A line
        // walking onto the dither line is taking the dither response for ship motion.
        int beside = -1;  // the line beside f0, held to guard_declared_ from the harmonics
        auto refine = [&](int first, ErrorSlot &where) -> gyrocal_status {
            for (int pass = 0; pass < kRefinePasses; ++pass) {
                const gyrocal_status s2 = wls(P, y, beta, false, where);
                if (s2 != GYROCAL_OK) return s2;
                double moved = 0.0;  // Hz: the largest step taken in this pass
                for (int l = first; l < n_lines; ++l) {
                    const int o = Pb + kLineColumns * l;
                    const std::complex<double> xl(beta[o] + beta[o + 6] * ubar_, -(beta[o + 1] + beta[o + 7] * ubar_));
                    const std::complex<double> x1(beta[o + 6], -beta[o + 7]);
                    if (std::abs(xl) > 0.0) {
                        const double step = (x1 / xl).imag() / (2.0 * M_PI * T0);
                        const double f_new = lines[l] + std::max(-df_fine_, std::min(df_fine_, step));
                        if (kept(f_new, lines, n_lines, l, l == beside ? guard_declared_ : guard_)) {
                            moved = std::max(moved, std::abs(f_new - lines[l]));
                            lines[l] = f_new;
                        } else if (l >= n_declared)
                            return where.set(GYROCAL_E_INSUFFICIENT_DATA,
                                             "ls at sea: line at %.6g Hz refined into the spacing rule", lines[l]);
                    }
                }
                for (int l = first; l < n_lines; ++l) add_line(l);
                if (!(moved > kRefineTol * df_fine_)) break;  // converged (or nothing moves)
            }
            return GYROCAL_OK;
        };
        if (n_lines > 0) {
            st = refine(0, slot);
            if (st != GYROCAL_OK) return st;
        }
        // Lines[0..n_saved) from saved, the found ones' columns rebuilt: undoes a trial.
        auto restore_lines = [&](const double *saved, int n_saved) {
            n_lines = n_saved;
            P = Pb + kLineColumns * n_saved;
            std::memcpy(lines, saved, sizeof(double) * static_cast<size_t>(n_saved));
            for (int l = n_declared; l < n_lines; ++l) add_line(l);
        };
        // The partner (Hz) of a new line at f_hat after lines[0..n_before), if two more lines
        // are allowed and it keeps the spacing rule with f_hat among them; NaN otherwise. Uses
        // the periodogram of the residual before the line (count searchable bins).
        auto partner_of = [&](int n_before, double f_hat, double eta, size_t count) -> double {
            if (!(n_before - n_declared + 2 <= cfg.max_lines &&
                  Pb + kLineColumns * (n_before + 2) <= kMaxSeaRegressors))
                return NAN;
            const double f_pair = pair_partner(f_hat, eta, count);
            const double was = lines[n_before];
            lines[n_before] = f_hat;
            const bool ok = std::isfinite(f_pair) && kept(f_pair, lines, n_before + 1);
            lines[n_before] = was;
            return ok ? f_pair : NAN;
        };
        // Lines[0..n_before), f_hat and its partner, every found line refined together.
        auto refine_pair = [&](int n_before, double f_hat, double f_pair, ErrorSlot &where) {
            lines[n_before] = f_hat;
            lines[n_before + 1] = f_pair;
            n_lines = n_before + 2;
            P = Pb + kLineColumns * n_lines;
            add_line(n_before);
            add_line(n_before + 1);
            return refine(n_declared, where);
        };
        // A new line at f_hat (lines[n_before], after the n_before lines before it), within
        // kPairWidth bins of f0, that walked more than kPairWalk bins off its peak when refined
        // alone: something not modelled beside it pulled it, and beside f0 its misfit is read
        // as coupling. (Farther out, the search's next line and the joint refinement take care
        // of it.) The line and its partner, refined with every found line, replace it if they
        // fit better by more than kPairChi2 (test_sea_line_pair.py, one channel,
        // lines 0.94 bins below and 0.76 above f0: the first settled 0.14 bins off its
        // frequency, its dither-sideband columns took part of the other line, which was never
        // found, 24700" off with a sigma of 2500").
        auto walked = [&](int n_before, double f_hat, double eta, size_t count) {
            const double f_pair = partner_of(n_before, f_hat, eta, count);
            ErrorSlot quiet;
            if (!std::isfinite(f_pair) || wls(P, y, beta, false, quiet) != GYROCAL_OK) return;
            const double rss_single = weighted_rss(rec, y, P);
            double single[kMaxSeaLines];
            std::memcpy(single, lines, sizeof(double) * static_cast<size_t>(n_lines));
            if (refine_pair(n_before, f_hat, f_pair, quiet) == GYROCAL_OK &&
                wls(P, y, beta, false, quiet) == GYROCAL_OK) {
                const double rss_pair = weighted_rss(rec, y, P);
                const double s2 = rss_pair / static_cast<double>(std::max<int64_t>(n_good - P, 1));
                if ((rss_single - rss_pair) / s2 > kPairChi2) return;
            }
            restore_lines(single, n_before + 1);
        };
        double *e = e_.data();
        double *s = s_.data();
        bool just_added = false;
        double passed[kMaxPassedPeaks];  // Hz: peaks not separable, searched past (step 7)
        int n_passed = 0;
        double bar = 0.0;  // their largest I / mu: a later peak must be more significant
        for (;;) {
            st = wls(P, y, beta, false, slot);
            if (st != GYROCAL_OK && just_added) {
                // The refined line is not separable after all: drop it and stop.
                --n_lines;
                P -= kLineColumns;
                st = wls(P, y, beta, false, slot);
                if (st != GYROCAL_OK) return st;
                break;
            }
            if (st != GYROCAL_OK) return st;
            just_added = false;
            residual(rec, y, P, e);
            if (n_lines - n_declared >= cfg.max_lines || P + kLineColumns > kMaxSeaRegressors) break;
            const size_t count = residual_periodogram(lines, n_lines, passed, n_passed);
            if (count < 8) break;
            size_t best = static_cast<size_t>(idx_[0]);
            for (size_t r = 1; r < count; ++r)
                if (power_[static_cast<size_t>(idx_[r])] > power_[best]) best = static_cast<size_t>(idx_[r]);
            const double fk = freqs_[best];
            const double mu = background(fk, count);
            const double eta = std::log((static_cast<double>(count) / kZeroPad) / cfg.line_false_alarm);
            const double peak = power_[best];
            if (!(peak > eta * mu) || !(peak > bar * mu)) break;
            const double f_hat = golden_max(s, fk - df_fine_, fk + df_fine_);
            if (!kept(f_hat, lines, n_lines)) break;
            double before[kMaxSeaLines];
            std::memcpy(before, lines, sizeof(double) * static_cast<size_t>(n_lines));
            lines[n_lines++] = f_hat;
            P += kLineColumns;
            add_line(n_lines - 1);
            ErrorSlot quiet;  // a line that does not fit is not an error of the result
            if (refine(n_lines - 1, quiet) == GYROCAL_OK) {
                if (std::fabs(lines[n_lines - 1] - f_hat) > kPairWalk / T_rec_ &&
                    std::fabs(f_hat - 1.0 / T0) <= kPairWidth / T_rec_)
                    walked(n_lines - 1, f_hat, eta, count);
            } else {
                // Two close lines whose merged peak placed the first found between them: the
                // new one, refined alone, walks onto it. Refine every found line together, the
                // new one from its peak (sea_lines seed 31 east: the vertical gyro's heading
                // lines 1.3 bins apart, 81" off with a sigma of 645" -> 0.03" with 0.06").
                lines[n_lines - 1] = f_hat;
                add_line(n_lines - 1);
                if (refine(n_declared, quiet) != GYROCAL_OK) {
                    // Not separable from the columns already there: drop the line, the others
                    // where they were.
                    const int n_before = n_lines - 1;
                    restore_lines(before, n_before);
                    // A second line not found yet beside it can be what pulls it away: two
                    // strong lines straddling f0 within a bin of it, each walking into the
                    // spacing rule with the other absent (sea_lines seed 105 north: the
                    // vertical gyro had no line of its own, 1497" off with a sigma of 319").
                    // Refine the two together, with every found line.
                    const double f_pair = partner_of(n_before, f_hat, eta, count);
                    if (std::isfinite(f_pair)) {
                        if (refine_pair(n_before, f_hat, f_pair, quiet) == GYROCAL_OK) {
                            just_added = true;
                            continue;
                        }
                        restore_lines(before, n_before);
                    }
                    // Then the peak is structure beside a strong line that no line of its own
                    // explains, and the search picks the largest power, not the most
                    // significant: a strong line elsewhere can wait behind it (sea_lines seed
                    // 70 north, the vertical gyro's 0.062 Hz heading line, 5.1" off with a
                    // sigma of 14"). Go past it, but only to a more significant peak: going on
                    // to any peak took the dither line's own leakage for lines (sea_lines seeds
                    // 0-39: the RMS over channel z's couplings 0.09" -> 7.8").
                    if (n_passed >= kMaxPassedPeaks || !(mu > 0.0)) break;
                    passed[n_passed++] = f_hat;
                    bar = std::fmax(bar, peak / mu);
                    continue;
                }
            }
            just_added = true;
        }
        // Joint refinement of every found line: each was refined with the later ones absent,
        // so two lines a few bins apart (or one near f0) settled off their frequencies, and
        // the misfit leaked into the coupling (measured on sea_lines: 3" and 4000" errors with
        // 10-16 sigma, gone after this). Should it fail, the frequencies before it stay.
        if (n_lines > n_declared) {
            double saved[kMaxSeaLines];
            std::memcpy(saved, lines, sizeof(double) * static_cast<size_t>(n_lines));
            ErrorSlot quiet;
            if (refine(n_declared, quiet) != GYROCAL_OK) restore_lines(saved, n_lines);
        }
        // A line beside f0, closer than the search's half bin (docs/estimators.md, "A line beside
        // f0"), in every channel off the dither axis.
        if (have_kappa && n_lines - n_declared < cfg.max_lines &&
            P + kLineColumns <= kMaxSeaRegressors && floor_[nch_ + i] > 0.0) {
            st = wls(P, y, beta, false, slot);
            if (st != GYROCAL_OK) return st;
            // Not on the dither axis, whose coupling (its scale factor, near 1) such a line
            // moves where there is none (sea_lines seed 250 north, 300 s, a line declared 0.35
            // bins above f0: the x gyro's scale factor 25" (121 ppm) off with a sigma of 4.6").
            if (std::fabs(kr * beta[0] + ki * beta[1]) < kDitherAxisCoupling) {
                const double f_hat = beside_f0_frequency(rec, y, P, lines, n_lines);
                if (std::isfinite(f_hat)) {
                    // The channel without the line, then with it (every found line refined
                    // again, this one down to an eighth of a bin from f0): the coupling and its
                    // variance of each.
                    st = finish_channel(rec, y, P, nb, B, ch, slot);
                    if (st != GYROCAL_OK) return st;
                    double v_out = 0.0;
                    const double c_out = coupling_of(ch, kr, ki, v_out);
                    double saved[kMaxSeaLines];
                    const int n_saved = n_lines;
                    std::memcpy(saved, lines, sizeof(double) * static_cast<size_t>(n_lines));
                    lines[n_lines++] = f_hat;
                    P += kLineColumns;
                    add_line(n_lines - 1);
                    ErrorSlot quiet;
                    beside = n_lines - 1;
                    bool keep = refine(n_declared, quiet) == GYROCAL_OK &&
                                finish_channel(rec, y, P, nb, B, ch, quiet) == GYROCAL_OK;
                    if (keep) {
                        double v_in = 0.0;
                        const double c_in = coupling_of(ch, kr, ki, v_in);
                        // Kept where it makes the coupling better determined, or moves it by more
                        // than kBesideZ sigma of the difference, whose variance is v_in - v_out
                        // where no line is there (Hausman): leaving out a line costs bias, which
                        // sigma does not show, and modelling one costs variance, which it does.
                        const double dc = c_in - c_out;
                        keep = std::isfinite(c_in) && std::isfinite(v_in) &&
                               (v_in < v_out || dc * dc > kBesideZ * kBesideZ * (v_in - v_out));
                    }
                    if (keep)
                        ch.beside = 1;
                    else
                        restore_lines(saved, n_saved), beside = -1;
                }
            }
        }
        // Final fit with the inverse, its residual, and the noise from batch projections.
        st = finish_channel(rec, y, P, nb, B, ch, slot);
        if (st != GYROCAL_OK) return st;
        ChannelDesign &dz = design_[i];
        dz.n_kin = Pb - pg_;
        dz.tilt = false;
        for (int p = 0; p < dz.n_kin; ++p) dz.kin[p] = kin_used[p];
        dz.n_lines = n_lines;
        dz.n_declared = n_declared;
        const double floor_i = floor_[nch_ + i];
        for (int l = 0; l < n_lines; ++l) {
            dz.lines[l] = lines[l];
            dz.fixed[l] = 0;
            const int o = Pb + kLineColumns * l;
            const double re = beta[o] + beta[o + 6] * ubar_, im = beta[o + 1] + beta[o + 7] * ubar_;
            dz.snr[l] = floor_i > 0.0 ? (re * re + im * im) / floor_i : 0.0;
        }
        record_design(dz, ch);
    }
    if (share) {
        st = share_lines(rec, nb, B, out, slot);
        if (st != GYROCAL_OK) return st;
    }
    if (kin && nch_ == GYROCAL_MAX_CHANNELS) tilt_stage(rec, nb, B, out);
    return GYROCAL_OK;
}

}  // namespace gyrocal
