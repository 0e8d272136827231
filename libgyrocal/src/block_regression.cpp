// ls regression: block sums -> per-period normal equations -> solution with honest noise.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <cstring>
#include <utility>

#include "internal/block_regression.hpp"

namespace gyrocal {

namespace {

using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor,
                             kMaxRegressors, kMaxRegressors>;
using Vector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxRegressors, 1>;

// Complex product without std::complex's Inf/NaN recovery branch (C99 Annex G semantics):
// every operand here is a finite unit phasor or kernel sum, and the branch cost a quarter of
// the per-block time.
inline std::complex<double> mul(std::complex<double> a, std::complex<double> b) {
    return {a.real() * b.real() - a.imag() * b.imag(), a.real() * b.imag() + a.imag() * b.real()};
}

// Taper corrections (w - 1) h R[F] R^T / L of the noise rows, per ramp period (at most 2 x 8).
struct RampRows {
    double w1[2 * 8][2][kMaxRegressors];
};

// Hann weight of a block within its period for the noise batches: sin^2(pi (c + 1/2) / N) at
// the block's centre c (samples from the period start), N the period's length.
inline double period_window(int64_t offset, int length, int64_t period_length) {
    const double c = static_cast<double>(offset) + 0.5 * (length - 1);
    const double s = std::sin(M_PI * (c + 0.5) / static_cast<double>(period_length));
    return s * s;
}

}  // namespace

void BlockRegression::configure(const EstimatorSetup &setup, int n_series) {
    setup_ = &setup;
    n_series_ = n_series;
    P_ = setup.n_regressors;
    n_freq_ = setup.cfg.harmonics + setup.n_lines;
    for (int h = 1; h <= setup.cfg.harmonics; ++h) omega_[h - 1] = h * setup.w0;
    for (int l = 0; l < setup.n_lines; ++l)
        omega_[setup.cfg.harmonics + l] = 2.0 * M_PI * setup.line_hz[l];
    for (int f = 0; f < n_freq_; ++f)
        full_step_[f] = std::polar(1.0, omega_[f] * (setup.block_length * setup.dt));
    for (auto &k : kernels_) k.length = -1;

    // Everything the taper and the noise batches will ever need is allocated here, once.
    taper_ = setup.cfg.taper_periods;
    const int max_period = static_cast<int>(std::ceil(setup.samples_per_period)) + 1;
    const int max_blocks = max_period / setup.block_length + 2;
    auto shape = [&](PeriodStore &p) {
        p.r.assign(static_cast<size_t>(max_blocks) * static_cast<size_t>(P_), 0.0);
        p.y.assign(static_cast<size_t>(max_blocks) * static_cast<size_t>(n_series_), 0.0);
        p.len.assign(static_cast<size_t>(max_blocks), 0.0);
        p.start.assign(static_cast<size_t>(max_blocks), 0.0);
    };
    shape(current_);
    first_.assign(static_cast<size_t>(taper_), PeriodStore());
    ring_.assign(static_cast<size_t>(taper_), PeriodStore());
    for (auto &p : first_) shape(p);
    for (auto &p : ring_) shape(p);
    for (auto &t : windows_) {
        t.length = -1;
        t.h.assign(static_cast<size_t>(max_blocks), 0.0);
    }
    for (auto &c : local_) {
        c.length = -1;
        c.a.assign(static_cast<size_t>(P_) * static_cast<size_t>(P_), 0.0);
        c.ah.assign(static_cast<size_t>(2 * P_), 0.0);
    }
    for (auto &level : levels_) {
        level.a_kept.assign(static_cast<size_t>(kBatchesKept * 2 * P_), 0.0);
        level.a2_kept.assign(static_cast<size_t>(kBatchesKept * 4), 0.0);
        level.b_kept.assign(static_cast<size_t>(kBatchesKept * n_series_ * 2), 0.0);
    }
    reset();
}

void BlockRegression::reset() {
    m_ = 0;
    period_index_ = 0;
    periods_ = 0;
    samples_committed_ = 0;
    std::memset(a_, 0, sizeof a_);
    std::memset(b_, 0, sizeof b_);
    for (auto &level : levels_) {
        level.periods_in_part = 0;
        level.batches = 0;
        std::memset(level.a_part, 0, sizeof level.a_part);
        std::memset(level.a2_part, 0, sizeof level.a2_part);
        std::memset(level.b_part, 0, sizeof level.b_part);
    }
    period_end_ = 0;
    start_period();
}

void BlockRegression::start_period() {
    const double n0 = setup_->samples_per_period;
    block_start_ = m_;
    period_end_ = round_half_away(static_cast<double>(period_index_ + 1) * n0);
    block_end_ = std::min<int64_t>(block_start_ + setup_->block_length, period_end_);
    // Re-anchor the phasors exactly at every period so no rounding accumulates over the record.
    const double tau = static_cast<double>(m_) * setup_->dt;
    for (int f = 0; f < n_freq_; ++f) period_phase_[f] = phase_[f] = std::polar(1.0, omega_[f] * tau);
    period_start_ = m_;
    period_length_ = period_end_ - m_;
    // The noise window's weights depend only on the period's length: computed once per length.
    WindowTable *table = windows_[0].length == period_length_   ? &windows_[0]
                         : windows_[1].length == period_length_ ? &windows_[1]
                                                                : nullptr;
    if (!table) {
        table = windows_[0].length < 0 ? &windows_[0] : &windows_[1];
        table->length = period_length_;
        const int D = setup_->block_length;
        size_t j = 0;
        for (int64_t start = 0; start < period_length_; start += D, ++j)
            table->h[j] = period_window(start, static_cast<int>(std::min<int64_t>(D, period_length_ - start)),
                                        period_length_);
    }
    window_ = table->h.data();
    std::memset(a_period_, 0, sizeof a_period_);
    std::memset(ah_period_, 0, sizeof ah_period_);
    std::memset(ah2_period_, 0, sizeof ah2_period_);
    std::memset(bh_period_, 0, sizeof bh_period_);
    std::memset(b_period_, 0, sizeof b_period_);
    std::memset(block_sum_, 0, sizeof block_sum_);
    block_count_ = 0;
    block_bad_ = false;
    period_samples_ = 0;
    current_.n_blocks = 0;
}

// g[f] = sum_{m<L} e^{i w_f m dt}, g_ramp = sum_{m<L} m e^{i w0 m dt}, by direct recurrence
// (accurate to L ulps, unlike the closed forms, whose (1 - z)^2 denominator loses digits).
const BlockRegression::Kernel &BlockRegression::kernel(int length) {
    if (kernels_[0].length == length) return kernels_[0];
    for (auto &k : kernels_)
        if (k.length == length) return k;
    // Slot 0 holds the full length; the others rotate.
    Kernel *hit = (length == setup_->block_length) ? &kernels_[0]
                                                   : (kernels_[1].length < 0 ? &kernels_[1] : &kernels_[2]);
    if (hit == &kernels_[2]) kernels_[1] = kernels_[2];
    hit->length = length;
    for (int f = 0; f < n_freq_; ++f) {
        const cplx z = std::polar(1.0, omega_[f] * setup_->dt);
        cplx zm(1.0, 0.0), sum(0.0, 0.0), ramp(0.0, 0.0);
        for (int m = 0; m < length; ++m) {
            sum += zm;
            if (f == 0) ramp += static_cast<double>(m) * zm;
            // Re-evaluate exactly every 64 terms to bound the recurrence's drift.
            zm = ((m + 1) % 64 == 0) ? std::polar(1.0, omega_[f] * setup_->dt * (m + 1)) : zm * z;
        }
        hit->g[f] = sum;
        if (f == 0) hit->g_ramp = ramp;
    }
    return *hit;
}

// The normal matrix of a whole period of `length` samples laid out from a start at tau = 0,
// u = 0 (cached per length: a fractional N0 gives two lengths).
const BlockRegression::LocalNormal &BlockRegression::local_normal(int64_t length) {
    for (auto &c : local_)
        if (c.length == length) return c;
    LocalNormal &c = local_[local_next_];
    local_next_ = (local_next_ + 1) % static_cast<int>(sizeof local_ / sizeof local_[0]);
    c.length = length;
    const int P = P_;
    std::fill(c.a.begin(), c.a.end(), 0.0);
    std::fill(c.ah.begin(), c.ah.end(), 0.0);
    for (double &v : c.ah2) v = 0.0;
    const int D = setup_->block_length;
    cplx phase[1 + kMaxHarmonics + kMaxLines];
    double r[kMaxRegressors];
    for (int64_t start = 0; start < length; start += D) {
        const int L = static_cast<int>(std::min<int64_t>(D, length - start));
        const double tau = static_cast<double>(start) * setup_->dt;
        for (int f = 0; f < n_freq_; ++f) phase[f] = std::polar(1.0, omega_[f] * tau);
        block_regressors(phase, static_cast<double>(start) / setup_->samples_per_period, L, r);
        const double w = 1.0 / static_cast<double>(L);
        for (int i = 0; i < P; ++i)
            for (int j = 0; j < P; ++j) c.a[static_cast<size_t>(i * P + j)] += r[i] * w * r[j];
        const double h = period_window(start, L, length);
        for (int f = 0; f < 2; ++f) {
            for (int j = 0; j < P; ++j) c.ah[static_cast<size_t>(f * P + j)] += h * r[f] * w * r[j];
            c.ah2[2 * f] += h * h * r[f] * w * r[0];
            c.ah2[2 * f + 1] += h * h * r[f] * w * r[1];
        }
    }
    return c;
}

// The block's regressor sums from the phasors at its first sample, its start in periods (ub)
// and its length: sums of e^{i w tau} are e^{i w tau_b} g(L), and u e^{i w tau} adds the ramp.
void BlockRegression::block_regressors(const cplx *phase, double ub, int L, double *r) {
    const EstimatorSetup &s = *setup_;
    const Kernel &k = kernel(L);
    const double n0 = s.samples_per_period;
    const cplx e0 = mul(phase[0], k.g[0]);
    const cplx e0u = mul(phase[0], ub * k.g[0] + k.g_ramp / n0);
    r[0] = e0.real();
    r[1] = e0.imag();
    r[2] = e0u.real();
    r[3] = e0u.imag();
    for (int h = 0; h < s.n_harmonic_pairs; ++h) {
        const cplx e = mul(phase[1 + h], k.g[1 + h]);
        r[4 + 2 * h] = e.real();
        r[5 + 2 * h] = e.imag();
    }
    const double Ld = static_cast<double>(L);
    const double s1 = 0.5 * Ld * (Ld - 1.0);
    const double s2 = (Ld - 1.0) * Ld * (2.0 * Ld - 1.0) / 6.0;
    const int p0 = s.poly_offset;
    r[p0] = Ld;
    if (s.n_poly > 1) r[p0 + 1] = Ld * ub + s1 / n0;
    if (s.n_poly > 2) r[p0 + 2] = Ld * ub * ub + 2.0 * ub * s1 / n0 + s2 / (n0 * n0);
    const int l0 = p0 + s.n_poly;
    for (int l = 0; l < s.n_lines; ++l) {
        const int f = s.cfg.harmonics + l;
        const cplx e = mul(phase[f], k.g[f]);
        r[l0 + 2 * l] = e.real();
        r[l0 + 2 * l + 1] = e.imag();
    }
}

bool BlockRegression::close_block() {
    const int L = block_count_;
    const EstimatorSetup &s = *setup_;
    const int P = P_;
    if (L > 0) {
        const double ub = static_cast<double>(block_start_) / s.samples_per_period;
        double r[kMaxRegressors];
        block_regressors(phase_, ub, L, r);
        const double w = 1.0 / static_cast<double>(L);
        if (!block_bad_) {
            // Only the data side runs per block; the normal matrix depends on nothing but the
            // sample grid and is formed once per period (close_period).
            for (int k = 0; k < n_series_; ++k) {
                const double y = block_sum_[k] * w;
                double *b = b_period_[k];
                for (int i = 0; i < P; ++i) b[i] += r[i] * y;
            }
            // The data side of the noise rows, Hann-windowed over the period (the matrix side
            // comes from the period's template in close_period).
            const double h = window_[(block_start_ - period_start_) / s.block_length];
            for (int f = 0; f < 2; ++f) {
                const double hr = h * r[f] * w;
                for (int k = 0; k < n_series_; ++k) bh_period_[k][f] += hr * block_sum_[k];
            }
            period_samples_ += L;
            // Keep the block for the taper, which is applied when a result is asked for.
            if (taper_ > 0) {
                const size_t j = static_cast<size_t>(current_.n_blocks++);
                std::copy(r, r + P, current_.r.begin() + static_cast<ptrdiff_t>(j * static_cast<size_t>(P)));
                for (int k = 0; k < n_series_; ++k)
                    current_.y[j * static_cast<size_t>(n_series_) + static_cast<size_t>(k)] = block_sum_[k];
                current_.len[j] = static_cast<double>(L);
                current_.start[j] = static_cast<double>(block_start_);
            }
        } else {
            // A dropped block: take its share back out of the period's normal matrix and of
            // the noise rows (rare).
            for (int i = 0; i < P; ++i) {
                const double ri = r[i] * w;
                double *row = a_period_ + i * P;
                for (int j = i; j < P; ++j) row[j] -= ri * r[j];
            }
            const double h = window_[(block_start_ - period_start_) / s.block_length];
            for (int f = 0; f < 2; ++f) {
                const double hr = h * r[f] * w;
                for (int i = 0; i < P; ++i) ah_period_[f][i] -= hr * r[i];
                ah2_period_[f][0] -= h * hr * r[0];
                ah2_period_[f][1] -= h * hr * r[1];
            }
        }
    }
    const bool full = (L == s.block_length);
    block_start_ = block_end_;
    std::memset(block_sum_, 0, sizeof block_sum_);
    block_count_ = 0;
    block_bad_ = false;
    if (block_start_ == period_end_) {
        close_period();
        ++period_index_;
        start_period();
        return true;
    }
    if (full) {
        for (int f = 0; f < n_freq_; ++f) phase_[f] = mul(phase_[f], full_step_[f]);
    } else {
        const double tau = static_cast<double>(block_start_) * s.dt;
        for (int f = 0; f < n_freq_; ++f) phase_[f] = std::polar(1.0, omega_[f] * tau);
    }
    block_end_ = std::min<int64_t>(block_start_ + s.block_length, period_end_);
    return false;
}

void BlockRegression::close_period() {
    const int P = P_;
    const EstimatorSetup &s = *setup_;
    // a_period_ holds the (upper-triangle) downdates of dropped blocks; mirror them.
    for (int i = 0; i < P; ++i)
        for (int j = 0; j < i; ++j) a_period_[i * P + j] = a_period_[j * P + i];
    // A_k = T_k A_loc T_k^T: every regressor of this period is a fixed linear map T_k of the
    // same regressor laid out from tau = 0 (phasor rotations by w tau_k, and u -> u_k + u for
    // the ramp and polynomial terms). T_k is block diagonal with blocks of at most 4, so this
    // costs O(P^2) per period instead of O(P^2) per block.
    const LocalNormal &loc = local_normal(period_length_);
    const double *a_loc = loc.a.data();
    const double uk = static_cast<double>(period_start_) / s.samples_per_period;
    struct Block {
        int offset, size;
        double t[4][4];
    };
    Block blocks[2 + kMaxHarmonics + kMaxLines];
    int nb = 0;
    auto rot = [&](int offset, cplx ph) {
        Block &b = blocks[nb++];
        b = Block{offset, 2, {{0}}};
        b.t[0][0] = ph.real(); b.t[0][1] = -ph.imag();
        b.t[1][0] = ph.imag(); b.t[1][1] = ph.real();
    };
    {
        Block &b = blocks[nb++];
        b = Block{0, 4, {{0}}};
        const double c = period_phase_[0].real(), sn = period_phase_[0].imag();
        const double rr[2][2] = {{c, -sn}, {sn, c}};
        for (int i = 0; i < 2; ++i)
            for (int j = 0; j < 2; ++j) {
                b.t[i][j] = rr[i][j];
                b.t[2 + i][j] = uk * rr[i][j];
                b.t[2 + i][2 + j] = rr[i][j];
            }
    }
    for (int h = 0; h < s.n_harmonic_pairs; ++h) rot(4 + 2 * h, period_phase_[1 + h]);
    {
        Block &b = blocks[nb++];
        b = Block{s.poly_offset, s.n_poly, {{0}}};
        b.t[0][0] = 1.0;
        if (s.n_poly > 1) { b.t[1][0] = uk; b.t[1][1] = 1.0; }
        if (s.n_poly > 2) { b.t[2][0] = uk * uk; b.t[2][1] = 2.0 * uk; b.t[2][2] = 1.0; }
    }
    for (int l = 0; l < s.n_lines; ++l)
        rot(s.poly_offset + s.n_poly + 2 * l, period_phase_[s.cfg.harmonics + l]);
    for (int bi = 0; bi < nb; ++bi) {
        const Block &I = blocks[bi];
        for (int bj = 0; bj < nb; ++bj) {
            const Block &J = blocks[bj];
            double tmp[4][4];
            for (int i = 0; i < I.size; ++i)
                for (int j = 0; j < J.size; ++j) {
                    double acc = 0.0;
                    for (int m = 0; m < I.size; ++m) acc += I.t[i][m] * a_loc[(I.offset + m) * P + J.offset + j];
                    tmp[i][j] = acc;
                }
            for (int i = 0; i < I.size; ++i)
                for (int j = 0; j < J.size; ++j) {
                    double acc = 0.0;
                    for (int m = 0; m < J.size; ++m) acc += tmp[i][m] * J.t[j][m];
                    a_period_[(I.offset + i) * P + J.offset + j] += acc;
                }
        }
    }
    // The noise rows: F rows of T_k AH_loc T_k^T = Rot (AH_loc[F,:] T_k^T), and Rot AH2 Rot^T.
    {
        const double(&r0)[4][4] = blocks[0].t;  // its top-left 2 x 2 is the f0 rotation
        double right[2][kMaxRegressors];
        for (int bj = 0; bj < nb; ++bj) {
            const Block &J = blocks[bj];
            for (int f = 0; f < 2; ++f)
                for (int j = 0; j < J.size; ++j) {
                    double acc = 0.0;
                    for (int m = 0; m < J.size; ++m) acc += loc.ah[static_cast<size_t>(f * P + J.offset + m)] * J.t[j][m];
                    right[f][J.offset + j] = acc;
                }
        }
        for (int f = 0; f < 2; ++f)
            for (int i = 0; i < P; ++i) ah_period_[f][i] += r0[f][0] * right[0][i] + r0[f][1] * right[1][i];
        for (int f = 0; f < 2; ++f)
            for (int g = 0; g < 2; ++g) {
                double acc = 0.0;
                for (int m = 0; m < 2; ++m)
                    for (int q = 0; q < 2; ++q) acc += r0[f][m] * loc.ah2[2 * m + q] * r0[g][q];
                ah2_period_[f][g] += acc;
            }
    }
    for (int i = 0; i < P * P; ++i) a_[i] += a_period_[i];
    for (int k = 0; k < n_series_; ++k)
        for (int i = 0; i < P; ++i) b_[k][i] += b_period_[k][i];

    // Noise batches: each level collects the F rows of A and b over 2^level periods and keeps
    // the completed batch while the level can still be chosen (fewer than 16 batches).
    for (int l = 0; l < kNoiseLevels; ++l) {
        NoiseLevel &level = levels_[l];
        for (int f = 0; f < 2; ++f) {
            for (int i = 0; i < P; ++i) level.a_part[f][i] += ah_period_[f][i];
            level.a2_part[f][0] += ah2_period_[f][0];
            level.a2_part[f][1] += ah2_period_[f][1];
        }
        for (int k = 0; k < n_series_; ++k)
            for (int f = 0; f < 2; ++f) level.b_part[k][f] += bh_period_[k][f];
        if (++level.periods_in_part < (int64_t{1} << l)) continue;
        if (level.batches < kBatchesKept) {
            const size_t j = static_cast<size_t>(level.batches);
            double *a = level.a_kept.data() + j * static_cast<size_t>(2 * P);
            for (int f = 0; f < 2; ++f)
                for (int i = 0; i < P; ++i) a[f * P + i] = level.a_part[f][i];
            double *a2 = level.a2_kept.data() + j * 4;
            for (int f = 0; f < 2; ++f)
                for (int g = 0; g < 2; ++g) a2[2 * f + g] = level.a2_part[f][g];
            double *b = level.b_kept.data() + j * static_cast<size_t>(2 * n_series_);
            for (int k = 0; k < n_series_; ++k)
                for (int f = 0; f < 2; ++f) b[2 * k + f] = level.b_part[k][f];
        }
        ++level.batches;
        level.periods_in_part = 0;
        std::memset(level.a_part, 0, sizeof level.a_part);
        std::memset(level.a2_part, 0, sizeof level.a2_part);
        std::memset(level.b_part, 0, sizeof level.b_part);
    }

    if (taper_ > 0) {
        // The first R periods are copied once; every period then trades buffers with its ring
        // slot (no copy: the old slot's contents are overwritten by the next period's blocks).
        if (period_index_ < taper_) first_[static_cast<size_t>(period_index_)] = current_;
        std::swap(ring_[static_cast<size_t>(period_index_ % taper_)], current_);
    }
    samples_committed_ += period_samples_;
    ++periods_;
}

const BlockRegression::PeriodStore *BlockRegression::stored_period(int64_t k) const {
    if (k < taper_) return &first_[static_cast<size_t>(k)];
    if (k >= periods_ - taper_) return &ring_[static_cast<size_t>(k % taper_)];
    return nullptr;
}

gyrocal_status BlockRegression::solve(RegressionSolution &out, ErrorSlot &slot) const {
    const int P = P_;
    const int64_t K = periods_;
    out.periods = K;
    if (K < 2)
        return slot.set(GYROCAL_E_INSUFFICIENT_DATA,
                        "%lld whole dither period(s) after settling; at least 2 are needed",
                        static_cast<long long>(K));
    // Weighted normal equations: the committed sums are unweighted; the blocks of the first
    // and last R periods are corrected by (w - 1) and (w^2 - 1) for the raised-cosine ramps.
    Matrix aw(P, P), aw2(P, P);
    for (int i = 0; i < P; ++i)
        for (int j = 0; j < P; ++j) aw(i, j) = aw2(i, j) = a_[i * P + j];
    Matrix bw(P, n_series_);
    for (int k = 0; k < n_series_; ++k)
        for (int i = 0; i < P; ++i) bw(i, k) = b_[k][i];
    const int R = static_cast<int>(std::min<int64_t>(taper_, K / 3));
    out.taper_periods = R;
    // (w - 1)- and (w^2 - 1)-weighted dither-line rows of each ramp period, so the noise
    // batches below see the same taper as the estimate.
    static thread_local RampRows rows;
    std::memset(&rows, 0, sizeof rows);
    if (R > 0) {
        const double n0 = setup_->samples_per_period;
        const double u_end = static_cast<double>(round_half_away(static_cast<double>(K) * n0)) / n0;
        auto ramp = [R](double x) { return x < R ? 0.5 * (1.0 - std::cos(M_PI * x / R)) : 1.0; };
        for (int64_t k = 0; k < K; ++k) {
            if (k >= R && k < K - R) continue;
            const PeriodStore *p = stored_period(k);
            const int slot_index = k < R ? static_cast<int>(k) : static_cast<int>(R + (k - (K - R)));
            for (int j = 0; j < p->n_blocks; ++j) {
                const double L = p->len[static_cast<size_t>(j)];
                const double centre = (p->start[static_cast<size_t>(j)] + 0.5 * (L - 1.0)) / n0;
                const double w = ramp(centre) * ramp(u_end - centre);
                const double *r = p->r.data() + static_cast<size_t>(j) * static_cast<size_t>(P);
                const double c1 = (w - 1.0) / L, c2 = (w * w - 1.0) / L;
                for (int a = 0; a < P; ++a)
                    for (int b = 0; b < P; ++b) {
                        aw(a, b) += c1 * r[a] * r[b];
                        aw2(a, b) += c2 * r[a] * r[b];
                    }
                const int64_t ps = round_half_away(static_cast<double>(k) * n0);
                const int64_t pe = round_half_away(static_cast<double>(k + 1) * n0);
                const double h = period_window(static_cast<int64_t>(p->start[static_cast<size_t>(j)]) - ps,
                                               static_cast<int>(L), pe - ps);
                for (int f = 0; f < 2; ++f)
                    for (int b = 0; b < P; ++b) rows.w1[slot_index][f][b] += c1 * h * r[f] * r[b];
                for (int k2 = 0; k2 < n_series_; ++k2) {
                    const double y = p->y[static_cast<size_t>(j) * static_cast<size_t>(n_series_) + static_cast<size_t>(k2)];
                    for (int a = 0; a < P; ++a) bw(a, k2) += c1 * r[a] * y;
                }
            }
        }
    }
    Vector scale(P);
    for (int i = 0; i < P; ++i) {
        if (!(aw(i, i) > 0.0))
            return slot.set(GYROCAL_E_INSUFFICIENT_DATA, "regressor %d has no data (all blocks dropped?)", i);
        scale(i) = 1.0 / std::sqrt(aw(i, i));
    }
    const Matrix ae = scale.asDiagonal() * aw * scale.asDiagonal();
    Eigen::LLT<Matrix> llt(ae);
    if (llt.info() != Eigen::Success || !(llt.rcond() >= 1e-12))
        return slot.set(GYROCAL_E_INSUFFICIENT_DATA,
                        "the regressors are not separable over %lld periods (a disturbance line too "
                        "close to the dither line for this record length?)",
                        static_cast<long long>(K));
    const Matrix identity = Matrix::Identity(P, P);
    const Matrix ainv = scale.asDiagonal() * llt.solve(identity) * scale.asDiagonal();
    const Matrix cov = ainv * aw2 * ainv;  // covariance of x per unit noise variance

    const double ubar = 0.5 * static_cast<double>(K);
    out.ubar = ubar;
    const double w[2][4] = {{1.0, 0.0, ubar, 0.0}, {0.0, 1.0, 0.0, ubar}};
    for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 2; ++c) {
            double acc = 0.0;
            for (int i = 0; i < 4; ++i)
                for (int j = 0; j < 4; ++j) acc += w[r][i] * cov(i, j) * w[c][j];
            out.cov_unit[r][c] = acc;
        }

    // Noise: the longest batches that still number at least 8 resolve the residual spectrum
    // closest to the dither line (a batch of B periods sees a band of +-1/(B T0) around it).
    int chosen = 0;
    for (int l = kNoiseLevels - 1; l > 0; --l)
        if (levels_[l].batches >= 8) {
            chosen = l;
            break;
        }
    const NoiseLevel &level = levels_[chosen];
    out.batch_periods = 1 << chosen;
    const int nb = static_cast<int>(std::min<int64_t>(level.batches, kBatchesKept));
    // For batch j, with the taper: aw = A_b^w[F,:], aw2 = A_b^{w^2}[F,:], bw = b_b^w[F].
    //   z_b = bw - aw x,   E |z_b|^2 / sigma^2 = tr aw2[F,F] - 2 tr(aw A_w^-1 aw2^T) + tr(aw cov aw^T).
    double expected_unit = 0.0;
    double z[kMaxSeries] = {0.0, 0.0, 0.0, 0.0};
    Matrix xs(P, n_series_);
    for (int k = 0; k < n_series_; ++k) {
        xs.col(k) = scale.asDiagonal() * llt.solve(scale.asDiagonal() * bw.col(k));
        for (int i = 0; i < P; ++i) out.x[k][i] = xs(i, k);
    }
    for (int j = 0; j < nb; ++j) {
        const double *a = level.a_kept.data() + static_cast<size_t>(j) * static_cast<size_t>(2 * P);
        const double *a2 = level.a2_kept.data() + static_cast<size_t>(j) * 4;
        const double *bk = level.b_kept.data() + static_cast<size_t>(j) * static_cast<size_t>(2 * n_series_);
        // row_h = A_b^h[F,:] (Hann over each period), row_hw the same with the taper as well.
        Matrix row_h(2, P), row_hw(2, P), bh(2, n_series_);
        for (int f = 0; f < 2; ++f) {
            for (int i = 0; i < P; ++i) row_h(f, i) = row_hw(f, i) = a[f * P + i];
            for (int k = 0; k < n_series_; ++k) bh(f, k) = bk[2 * k + f];
        }
        for (int64_t k = static_cast<int64_t>(j) << chosen; k < (static_cast<int64_t>(j + 1) << chosen); ++k) {
            if (R == 0 || (k >= R && k < K - R)) continue;
            const int slot_index = k < R ? static_cast<int>(k) : static_cast<int>(R + (k - (K - R)));
            for (int f = 0; f < 2; ++f)
                for (int i = 0; i < P; ++i) row_hw(f, i) += rows.w1[slot_index][f][i];
        }
        // z_b = b_b^h - A_b^h x; E|z_b|^2/sigma^2 = tr A_b^{h^2}[F,F] - 2 tr(A^h A_w^-1 A^{hw}^T) + tr(A^h cov A^h^T)
        expected_unit += a2[0] + a2[3] - 2.0 * (row_h * ainv * row_hw.transpose()).trace() +
                         (row_h * cov * row_h.transpose()).trace();
        const Matrix resid = bh - row_h * xs;
        for (int k = 0; k < n_series_; ++k) z[k] += resid.col(k).squaredNorm();
    }
    for (int k = 0; k < n_series_; ++k) out.sigma2[k] = expected_unit > 0.0 ? z[k] / expected_unit : NAN;
    return GYROCAL_OK;
}

}  // namespace gyrocal
