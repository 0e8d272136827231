// ls regression: block sums -> per-period normal equations -> solution with honest noise.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <cstring>
#include <utility>

#include "internal/block_regression.hpp"
#include "internal/cpu_dispatch.hpp"

// The per-period b sums have an AVX2+FMA build chosen at run time (internal/cpu_dispatch.hpp).
#if GYROCAL_HAVE_DISPATCH
#include <immintrin.h>
#endif

namespace gyrocal {

namespace {

using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor,
                             kMaxRegressors, kMaxRegressors>;
using Vector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxRegressors, 1>;
// The two dither-line rows (F) of a batch: 2 x P and 2 x n_series, sized to fit.
using Rows2 = Eigen::Matrix<double, 2, Eigen::Dynamic, Eigen::RowMajor, 2, kMaxRegressors>;
using Rows2Series = Eigen::Matrix<double, 2, Eigen::Dynamic, Eigen::RowMajor, 2, kMaxSeries>;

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

}  // namespace

// Everything solve() works in, allocated once by configure(): with P up to 69 these matrices
// are ~40 KB each, ~0.5 MB in all, which as locals put result() beyond the stacks that
// real-time threads are given. Eigen's products here are lazy (coefficient-wise, no blocking
// buffers on the stack either); at P <= 69 and once per result that costs well under 1 ms.
struct BlockRegression::SolveWorkspace {
    Matrix aw, aw2, ae, ainv, cov, tmp, bw, xs;
    Eigen::LLT<Matrix> llt;
    RampRows rows;
};

BlockRegression::BlockRegression() = default;
BlockRegression::~BlockRegression() = default;

namespace {

// Hann weight of a block within its period for the noise batches: sin^2(pi (c + 1/2) / N) at
// the block's centre c (samples from the period start), N the period's length.
inline double period_window(int64_t offset, int length, int64_t period_length) {
    const double c = static_cast<double>(offset) + 0.5 * (length - 1);
    const double s = std::sin(M_PI * (c + 0.5) / static_cast<double>(period_length));
    return s * s;
}

// The period's local sums out[k * S + i] = sum_j c[j * S + i] y[j * NS + k] over its nb blocks
// (S a multiple of 4), each added in block order.
template <int NS>
void period_sums_portable(const double *c, int S, const double *y, int nb, double *out) {
    for (int k = 0; k < NS; ++k)
        for (int i = 0; i < S; ++i) out[k * S + i] = 0.0;
    for (int j = 0; j < nb; ++j) {
        const double *cj = c + static_cast<ptrdiff_t>(j) * S;
        for (int k = 0; k < NS; ++k) {
            const double yk = y[j * NS + k];
            double *o = out + k * S;
            for (int i = 0; i < S; ++i) o[i] += cj[i] * yk;
        }
    }
}

#if GYROCAL_HAVE_DISPATCH
// The same sums with NS x T accumulators held in registers over all blocks, for 4 T columns.
template <int NS, int T>
__attribute__((target("avx2,fma"))) inline void period_tile_avx2(const double *c, int S, const double *y,
                                                                 int nb, double *out, int i0) {
    __m256d acc[NS][T];
    for (int k = 0; k < NS; ++k)
        for (int t = 0; t < T; ++t) acc[k][t] = _mm256_setzero_pd();
    for (int j = 0; j < nb; ++j) {
        const double *cj = c + static_cast<ptrdiff_t>(j) * S + i0;
        __m256d cv[T];
        for (int t = 0; t < T; ++t) cv[t] = _mm256_loadu_pd(cj + 4 * t);
        for (int k = 0; k < NS; ++k) {
            const __m256d yk = _mm256_broadcast_sd(y + j * NS + k);
            for (int t = 0; t < T; ++t) acc[k][t] = _mm256_fmadd_pd(cv[t], yk, acc[k][t]);
        }
    }
    for (int k = 0; k < NS; ++k)
        for (int t = 0; t < T; ++t) _mm256_storeu_pd(out + k * S + i0 + 4 * t, acc[k][t]);
}

template <int NS>
__attribute__((target("avx2,fma"))) void period_sums_avx2(const double *c, int S, const double *y, int nb,
                                                          double *out) {
    // 16 vector registers: NS T accumulators, T columns and one broadcast.
    constexpr int T = NS >= 3 ? 3 : (NS == 2 ? 5 : 7);
    int i = 0;
    for (; i + 4 * T <= S; i += 4 * T) period_tile_avx2<NS, T>(c, S, y, nb, out, i);
    for (; i < S; i += 4) period_tile_avx2<NS, 1>(c, S, y, nb, out, i);
}
#endif

void period_sums(int ns, const double *c, int S, const double *y, int nb, double *out) {
#if GYROCAL_HAVE_DISPATCH
    if (dispatch_isa() >= Isa::avx2) {
        switch (ns) {
        case 1: period_sums_avx2<1>(c, S, y, nb, out); return;
        case 2: period_sums_avx2<2>(c, S, y, nb, out); return;
        case 3: period_sums_avx2<3>(c, S, y, nb, out); return;
        default: period_sums_avx2<4>(c, S, y, nb, out); return;
        }
    }
#endif
    switch (ns) {
    case 1: period_sums_portable<1>(c, S, y, nb, out); return;
    case 2: period_sums_portable<2>(c, S, y, nb, out); return;
    case 3: period_sums_portable<3>(c, S, y, nb, out); return;
    default: period_sums_portable<4>(c, S, y, nb, out); return;
    }
}

}  // namespace

void BlockRegression::configure(const EstimatorSetup &setup, int n_series, bool need_noise) {
    setup_ = &setup;
    n_series_ = n_series;
    need_noise_ = need_noise;
    if (!ws_) ws_.reset(new SolveWorkspace());
    P_ = setup.n_regressors;
    full_block_ = setup.block_length;
    inv_full_block_ = 1.0 / static_cast<double>(full_block_);
    // Each column of the b sums is formed on its own, so dropping the two noise columns
    // changes no other column's bits.
    stride_ = (P_ + (need_noise ? 2 : 0) + 3) / 4 * 4;
    n_freq_ = setup.cfg.harmonics + setup.n_lines;
    for (int h = 1; h <= setup.cfg.harmonics; ++h) omega_[h - 1] = h * setup.w0;
    for (int l = 0; l < setup.n_lines; ++l)
        omega_[setup.cfg.harmonics + l] = 2.0 * M_PI * setup.line_hz[l];
    for (auto &k : kernels_) k.length = -1;

    // Everything the blocks, the taper and the noise batches will ever need is allocated here, once.
    taper_ = setup.cfg.taper_periods;
    const int max_period = static_cast<int>(std::ceil(setup.samples_per_period)) + 1;
    const int max_blocks = max_period / setup.block_length + 2;
    auto shape = [&](PeriodStore &p) {
        p.n_blocks = 0;
        p.y.assign(static_cast<size_t>(max_blocks) * static_cast<size_t>(n_series_), 0.0);
        p.bad.assign(static_cast<size_t>(max_blocks), 0);
    };
    shape(current_);
    first_.assign(static_cast<size_t>(taper_), PeriodStore());
    ring_.assign(static_cast<size_t>(taper_), PeriodStore());
    for (auto &p : first_) shape(p);
    for (auto &p : ring_) shape(p);
    for (auto &c : local_) {
        c.length = -1;
        c.n_blocks = 0;
        c.a.assign(static_cast<size_t>(P_) * static_cast<size_t>(P_), 0.0);
        c.ah.assign(static_cast<size_t>(2 * P_), 0.0);
        c.c.assign(static_cast<size_t>(max_blocks) * static_cast<size_t>(stride_), 0.0);
    }
    local_next_ = 0;
    for (auto &level : levels_) {
        if (!need_noise_) {
            level.a_kept.clear();
            level.a2_kept.clear();
            level.b_kept.clear();
            continue;
        }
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
    period_start_ = m_;
    period_length_ = period_end_ - m_;
    // The period's local regressors depend only on its length: built once per length.
    local_cur_ = &local_normal(period_length_);
    if (period_index_ % kMapAnchor == 0) {
        map_cur_ = period_map(period_start_);
    } else {
        map_cur_.uk = static_cast<double>(period_start_) / setup_->samples_per_period;
        for (int f = 0; f < n_freq_; ++f) {
            const double c = map_cur_.c[f], sn = map_cur_.s[f];
            map_cur_.c[f] = c * step_c_[f] - sn * step_s_[f];
            map_cur_.s[f] = c * step_s_[f] + sn * step_c_[f];
        }
    }
    // The next period's map advances this one by its length.
    for (int f = 0; f < n_freq_; ++f) {
        step_c_[f] = local_cur_->step_c[f];
        step_s_[f] = local_cur_->step_s[f];
    }
    std::memset(ah_period_, 0, sizeof ah_period_);
    std::memset(ah2_period_, 0, sizeof ah2_period_);
    std::memset(block_sum_, 0, sizeof block_sum_);
    block_count_ = 0;
    block_bad_ = false;
    block_index_ = 0;
    period_samples_ = 0;
    period_dropped_ = 0;
    current_.n_blocks = 0;
    current_.start = period_start_;
    current_.length = period_length_;
}

// g[f] = sum_{m<L} e^{i w_f m dt}, g_ramp = sum_{m<L} m e^{i w0 m dt}, by direct recurrence
// (accurate to L ulps, unlike the closed forms, whose (1 - z)^2 denominator loses digits).
void BlockRegression::kernel_sums(int length, Kernel &k) const {
    k.length = length;
    for (int f = 0; f < n_freq_; ++f) {
        const cplx z = std::polar(1.0, omega_[f] * setup_->dt);
        cplx zm(1.0, 0.0), sum(0.0, 0.0), ramp(0.0, 0.0);
        for (int m = 0; m < length; ++m) {
            sum += zm;
            if (f == 0) ramp += static_cast<double>(m) * zm;
            // Re-evaluate exactly every 64 terms to bound the recurrence's drift.
            zm = ((m + 1) % 64 == 0) ? std::polar(1.0, omega_[f] * setup_->dt * (m + 1)) : zm * z;
        }
        k.g[f] = sum;
        if (f == 0) k.g_ramp = ramp;
    }
}

const BlockRegression::Kernel &BlockRegression::kernel(int length) {
    if (kernels_[0].length == length) return kernels_[0];
    for (auto &k : kernels_)
        if (k.length == length) return k;
    // Slot 0 holds the full length; the others rotate.
    Kernel *hit = (length == setup_->block_length) ? &kernels_[0]
                                                   : (kernels_[1].length < 0 ? &kernels_[1] : &kernels_[2]);
    if (hit == &kernels_[2]) kernels_[1] = kernels_[2];
    kernel_sums(length, *hit);
    return *hit;
}

const BlockRegression::LocalNormal *BlockRegression::find_local(int64_t length) const {
    for (auto &c : local_)
        if (c.length == length) return &c;
    return nullptr;
}

// The normal matrix of a whole period of `length` samples laid out from a start at tau = 0,
// u = 0, its noise rows and its blocks' local regressors (cached per length: a fractional N0
// gives two lengths).
const BlockRegression::LocalNormal &BlockRegression::local_normal(int64_t length) {
    if (const LocalNormal *hit = find_local(length)) return *hit;
    LocalNormal &c = local_[local_next_];
    local_next_ = (local_next_ + 1) % static_cast<int>(sizeof local_ / sizeof local_[0]);
    fill_local(c, length);
    return c;
}

// The table of one length into slot c (also what load() rebuilds each saved slot with).
void BlockRegression::fill_local(LocalNormal &c, int64_t length) {
    c.length = length;
    for (int f = 0; f < n_freq_; ++f) {
        const cplx z = std::polar(1.0, omega_[f] * (static_cast<double>(length) * setup_->dt));
        c.step_c[f] = z.real();
        c.step_s[f] = z.imag();
    }
    const int P = P_;
    const int S = stride_;
    std::fill(c.a.begin(), c.a.end(), 0.0);
    std::fill(c.ah.begin(), c.ah.end(), 0.0);
    for (double &v : c.ah2) v = 0.0;
    const int D = setup_->block_length;
    cplx phase[1 + kMaxHarmonics + kMaxLines];
    double r[kMaxRegressors];
    int j = 0;
    for (int64_t start = 0; start < length; start += D, ++j) {
        const int L = static_cast<int>(std::min<int64_t>(D, length - start));
        const double tau = static_cast<double>(start) * setup_->dt;
        for (int f = 0; f < n_freq_; ++f) phase[f] = std::polar(1.0, omega_[f] * tau);
        block_regressors(phase, static_cast<double>(start) / setup_->samples_per_period, L, r);
        const double w = 1.0 / static_cast<double>(L);
        for (int i = 0; i < P; ++i)
            for (int q = 0; q < P; ++q) c.a[static_cast<size_t>(i * P + q)] += r[i] * w * r[q];
        const double h = period_window(start, L, length);
        for (int f = 0; f < 2; ++f) {
            for (int q = 0; q < P; ++q) c.ah[static_cast<size_t>(f * P + q)] += h * r[f] * w * r[q];
            c.ah2[2 * f] += h * h * r[f] * w * r[0];
            c.ah2[2 * f + 1] += h * h * r[f] * w * r[1];
        }
        // The b side multiplies these by the block means.
        double *cj = c.c.data() + static_cast<size_t>(j) * static_cast<size_t>(S);
        for (int i = 0; i < P; ++i) cj[i] = r[i];
        int i = P;
        if (need_noise_) {
            cj[i++] = h * r[0];
            cj[i++] = h * r[1];
        }
        for (; i < S; ++i) cj[i] = 0.0;
    }
    c.n_blocks = j;
}

// The block's regressor sums from the phasors at its first sample, its start in periods (ub)
// and its length: sums of e^{i w tau} are e^{i w tau_b} g(L), and u e^{i w tau} adds the ramp.
void BlockRegression::block_regressors(const cplx *phase, double ub, int L, double *r) {
    block_regressors(phase, ub, L, kernel(L), r);
}

void BlockRegression::block_regressors(const cplx *phase, double ub, int L, const Kernel &k, double *r) const {
    const EstimatorSetup &s = *setup_;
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

// The out-of-line part of close_block(): the period's end.
void BlockRegression::end_period() {
    close_period();
    ++period_index_;
    start_period();
}

// Takes the current period's dropped blocks out of a_ and of the noise rows (rare).
void BlockRegression::downdate_dropped() {
    const EstimatorSetup &s = *setup_;
    const int P = P_;
    for (int j = 0; j < current_.n_blocks; ++j) {
        if (!current_.bad[static_cast<size_t>(j)]) continue;
        const int64_t offset = static_cast<int64_t>(j) * s.block_length;
        const int L = static_cast<int>(std::min<int64_t>(s.block_length, period_length_ - offset));
        const int64_t start = period_start_ + offset;
        cplx phase[1 + kMaxHarmonics + kMaxLines];
        const double tau = static_cast<double>(start) * s.dt;
        for (int f = 0; f < n_freq_; ++f) phase[f] = std::polar(1.0, omega_[f] * tau);
        double r[kMaxRegressors];
        block_regressors(phase, static_cast<double>(start) / s.samples_per_period, L, r);
        const double w = 1.0 / static_cast<double>(L);
        for (int i = 0; i < P; ++i) {
            const double ri = r[i] * w;
            for (int q = i; q < P; ++q) {
                const double v = ri * r[q];
                a_[i * P + q] -= v;
                if (q != i) a_[q * P + i] -= v;
            }
        }
        if (!need_noise_) continue;
        const double h = period_window(offset, L, period_length_);
        for (int f = 0; f < 2; ++f) {
            const double hr = h * r[f] * w;
            for (int i = 0; i < P; ++i) ah_period_[f][i] -= hr * r[i];
            ah2_period_[f][0] -= h * hr * r[0];
            ah2_period_[f][1] -= h * hr * r[1];
        }
    }
}

// T_k of the period starting at used sample `start`: every regressor of the period is this
// fixed linear map of the same regressor laid out from tau = 0 (phasor rotations by w tau_k,
// and u -> u_k + u for the ramp and polynomial terms).
BlockRegression::PeriodMap BlockRegression::period_map(int64_t start) const {
    PeriodMap t;
    t.uk = static_cast<double>(start) / setup_->samples_per_period;
    const double tau = static_cast<double>(start) * setup_->dt;
    for (int f = 0; f < n_freq_; ++f) {
        const cplx p = std::polar(1.0, omega_[f] * tau);
        t.c[f] = p.real();
        t.s[f] = p.imag();
    }
    return t;
}

// out_i (+)= sum_m T[i][m] in_m, where element i is the row of n values at in + i * stride
// (n = 1, stride = 1: a vector). T is block diagonal: 2 x 2 rotations, the dither line's
// [R 0; u_k R R] and the polynomial's shear, so every row operation runs along whole rows.
// Upper: the rows of each diagonal block of T only from that block's first column on (the
// block upper triangle of a P x P matrix, all a symmetric product needs).
template <bool Accumulate, bool Upper>
void BlockRegression::apply_map(const PeriodMap &t, const double *in, double *out, int n, int stride) const {
    const EstimatorSetup &s = *setup_;
    auto lo = [](int g0) { return Upper ? g0 : 0; };
    auto row = [&](int i) { return in + static_cast<ptrdiff_t>(i) * stride; };
    auto orow = [&](int i) { return out + static_cast<ptrdiff_t>(i) * stride; };
    auto put = [](double &o, double v) {
        if (Accumulate) o += v;
        else o = v;
    };
    const double u = t.uk;
    {
        const double c = t.c[0], sn = t.s[0];
        const double *__restrict i0 = row(0), *__restrict i1 = row(1), *__restrict i2 = row(2),
                     *__restrict i3 = row(3);
        double *__restrict o0 = orow(0), *__restrict o1 = orow(1), *__restrict o2 = orow(2),
               *__restrict o3 = orow(3);
        for (int q = 0; q < n; ++q) {  // lo(0) == 0
            const double v0 = c * i0[q] - sn * i1[q], v1 = sn * i0[q] + c * i1[q];
            put(o0[q], v0);
            put(o1[q], v1);
            put(o2[q], u * v0 + (c * i2[q] - sn * i3[q]));
            put(o3[q], u * v1 + (sn * i2[q] + c * i3[q]));
        }
    }
    auto rot = [&](int i, double c, double sn) {
        const double *__restrict ia = row(i), *__restrict ib = row(i + 1);
        double *__restrict oa = orow(i), *__restrict ob = orow(i + 1);
        for (int q = lo(i); q < n; ++q) {
            const double a = ia[q], b = ib[q];
            put(oa[q], c * a - sn * b);
            put(ob[q], sn * a + c * b);
        }
    };
    for (int h = 0; h < s.n_harmonic_pairs; ++h) rot(4 + 2 * h, t.c[1 + h], t.s[1 + h]);
    {
        const int p0 = s.poly_offset;
        const double *__restrict i0 = row(p0);
        double *__restrict o0 = orow(p0);
        if (s.n_poly == 1) {
            for (int q = lo(p0); q < n; ++q) put(o0[q], i0[q]);
        } else if (s.n_poly == 2) {
            const double *__restrict i1 = row(p0 + 1);
            double *__restrict o1 = orow(p0 + 1);
            for (int q = lo(p0); q < n; ++q) {
                put(o0[q], i0[q]);
                put(o1[q], u * i0[q] + i1[q]);
            }
        } else {
            const double *__restrict i1 = row(p0 + 1), *__restrict i2 = row(p0 + 2);
            double *__restrict o1 = orow(p0 + 1), *__restrict o2 = orow(p0 + 2);
            for (int q = lo(p0); q < n; ++q) {
                put(o0[q], i0[q]);
                put(o1[q], u * i0[q] + i1[q]);
                put(o2[q], u * u * i0[q] + 2.0 * u * i1[q] + i2[q]);
            }
        }
    }
    const int l0 = s.poly_offset + s.n_poly;
    for (int l = 0; l < s.n_lines; ++l) rot(l0 + 2 * l, t.c[s.cfg.harmonics + l], t.s[s.cfg.harmonics + l]);
}

// out_i[q] += (in_i T^T)[q] for every row i of the P x P matrix `in`, only for the columns q of
// the block upper triangle (from the first column of row i's diagonal block of T): the same
// maps as apply_map as column operations along each row, so all accesses are contiguous.
void BlockRegression::right_map_upper(const PeriodMap &t, const double *in, double *out) const {
    const EstimatorSetup &s = *setup_;
    const int P = P_;
    const int p0 = s.poly_offset, np = s.n_poly, l0 = p0 + np;
    const int nh = s.n_harmonic_pairs, nl = s.n_lines;
    const double u = t.uk;
    const double c0 = t.c[0], s0 = t.s[0];
    const double *__restrict hc = t.c + 1, *__restrict hs = t.s + 1;
    const double *__restrict lc = t.c + s.cfg.harmonics, *__restrict ls = t.s + s.cfg.harmonics;
    for (int i = 0; i < P; ++i) {
        const double *__restrict x = in + static_cast<ptrdiff_t>(i) * P;
        double *__restrict o = out + static_cast<ptrdiff_t>(i) * P;
        const int g = i < 4 ? 0 : i < p0 ? 4 + ((i - 4) & ~1) : i < l0 ? p0 : l0 + ((i - l0) & ~1);
        if (g == 0) {
            const double v0 = c0 * x[0] - s0 * x[1], v1 = s0 * x[0] + c0 * x[1];
            o[0] += v0;
            o[1] += v1;
            o[2] += u * v0 + (c0 * x[2] - s0 * x[3]);
            o[3] += u * v1 + (s0 * x[2] + c0 * x[3]);
        }
        if (g < p0) {
            for (int h = g <= 4 ? 0 : (g - 4) / 2; h < nh; ++h) {
                const double a = x[4 + 2 * h], b = x[5 + 2 * h];
                o[4 + 2 * h] += hc[h] * a - hs[h] * b;
                o[5 + 2 * h] += hs[h] * a + hc[h] * b;
            }
        }
        if (g <= p0) {
            o[p0] += x[p0];
            if (np == 2) {
                o[p0 + 1] += u * x[p0] + x[p0 + 1];
            } else if (np == 3) {
                o[p0 + 1] += u * x[p0] + x[p0 + 1];
                o[p0 + 2] += u * u * x[p0] + 2.0 * u * x[p0 + 1] + x[p0 + 2];
            }
        }
        const double *__restrict xl = x + l0;
        double *__restrict ol = o + l0;
        for (int l = g <= l0 ? 0 : (g - l0) / 2; l < nl; ++l) {
            const double a = xl[2 * l], b = xl[2 * l + 1];
            ol[2 * l] += lc[l] * a - ls[l] * b;
            ol[2 * l + 1] += ls[l] * a + lc[l] * b;
        }
    }
}

void BlockRegression::close_period() {
    const int P = P_;
    const int S = stride_;
    const LocalNormal &loc = *local_cur_;
    const PeriodMap &t = map_cur_;
    // A_k = T_k A_loc T_k^T: O(P^2) per period instead of O(P^2) per block, by row operations
    // (T_k A_loc) and then column operations along each row (. T_k^T), both only over the
    // block upper triangle (A_k is symmetric; solve() mirrors it); then the dropped blocks
    // come back out.
    double *m = scratch_;
    apply_map<false, true>(t, loc.a.data(), m, P, P);
    right_map_upper(t, m, a_);
    if (period_dropped_ > 0) downdate_dropped();
    // The data side: b_k = T_k sum_j r_loc_j y_j over the kept blocks (a dropped block's means
    // are 0), and (with the noise) its Hann-windowed F rows Rot sum_j h_j r_loc_j[F] y_j.
    alignas(32) double bl[kMaxSeries * (kMaxRegressors + 8)];
    period_sums(n_series_, loc.c.data(), S, current_.y.data(), current_.n_blocks, bl);
    if (!need_noise_) {
        for (int k = 0; k < n_series_; ++k) apply_map<true>(t, bl + k * S, b_[k], 1, 1);
        commit_period();
        return;
    }
    // The noise rows: F rows of T_k AH_loc T_k^T = Rot (AH_loc[F,:] T_k^T), and Rot AH2 Rot^T.
    const double r0[2][2] = {{t.c[0], -t.s[0]}, {t.s[0], t.c[0]}};  // the f0 rotation
    {
        double right[2][kMaxRegressors];
        for (int f = 0; f < 2; ++f) apply_map<false>(t, loc.ah.data() + f * P, right[f], 1, 1);
        for (int f = 0; f < 2; ++f)
            for (int i = 0; i < P; ++i) ah_period_[f][i] += r0[f][0] * right[0][i] + r0[f][1] * right[1][i];
        for (int f = 0; f < 2; ++f)
            for (int g = 0; g < 2; ++g) {
                double acc = 0.0;
                for (int q = 0; q < 2; ++q)
                    for (int p = 0; p < 2; ++p) acc += r0[f][q] * loc.ah2[2 * q + p] * r0[g][p];
                ah2_period_[f][g] += acc;
            }
    }
    double bh[kMaxSeries][2];
    for (int k = 0; k < n_series_; ++k) {
        const double *v = bl + k * S;
        apply_map<true>(t, v, b_[k], 1, 1);
        for (int f = 0; f < 2; ++f) bh[k][f] = r0[f][0] * v[P] + r0[f][1] * v[P + 1];
    }

    // Noise batches: level 0 takes each period's F rows of A and b; every batch a level
    // completes (2^level periods) feeds the level above, which completes after two, so a
    // period touches about two levels. A level keeps its completed batches while it can still
    // be chosen (fewer than 16).
    double carry_a[2][kMaxRegressors], carry_a2[2][2], carry_b[kMaxSeries][2];
    std::memcpy(carry_a, ah_period_, sizeof carry_a);
    std::memcpy(carry_a2, ah2_period_, sizeof carry_a2);
    for (int k = 0; k < n_series_; ++k)
        for (int f = 0; f < 2; ++f) carry_b[k][f] = bh[k][f];
    for (int l = 0; l < kNoiseLevels; ++l) {
        NoiseLevel &level = levels_[l];
        for (int f = 0; f < 2; ++f) {
            for (int i = 0; i < P; ++i) level.a_part[f][i] += carry_a[f][i];
            level.a2_part[f][0] += carry_a2[f][0];
            level.a2_part[f][1] += carry_a2[f][1];
        }
        for (int k = 0; k < n_series_; ++k)
            for (int f = 0; f < 2; ++f) level.b_part[k][f] += carry_b[k][f];
        level.periods_in_part += l == 0 ? 1 : int64_t{1} << (l - 1);
        if (level.periods_in_part < (int64_t{1} << l)) break;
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
        std::memcpy(carry_a, level.a_part, sizeof carry_a);
        std::memcpy(carry_a2, level.a2_part, sizeof carry_a2);
        std::memcpy(carry_b, level.b_part, sizeof carry_b);
        std::memset(level.a_part, 0, sizeof level.a_part);
        std::memset(level.a2_part, 0, sizeof level.a2_part);
        std::memset(level.b_part, 0, sizeof level.b_part);
    }
    commit_period();
}

// Keeps the completed period's blocks for the taper and counts it.
void BlockRegression::commit_period() {
    if (taper_ > 0) {
        // The first R periods are copied once; every period then trades buffers with its ring
        // slot (no copy: the old slot's contents are overwritten by the next period's blocks).
        if (period_index_ < taper_) first_[static_cast<size_t>(period_index_)] = current_;
        std::swap(ring_[static_cast<size_t>(period_index_ % taper_)], current_);
    }
    samples_committed_ += period_samples_;
    ++periods_;
}

// The regressors of block j of a stored period: T_k of its local ones, or (should its length's
// table have been replaced) computed directly.
void BlockRegression::stored_regressors(const PeriodStore &p, const PeriodMap &t, int j, double *r) const {
    const int D = setup_->block_length;
    const int64_t offset = static_cast<int64_t>(j) * D;
    if (const LocalNormal *loc = find_local(p.length)) {
        apply_map<false>(t, loc->c.data() + static_cast<size_t>(j) * static_cast<size_t>(stride_), r, 1, 1);
        return;
    }
    const int L = static_cast<int>(std::min<int64_t>(D, p.length - offset));
    Kernel k;
    kernel_sums(L, k);
    cplx phase[1 + kMaxHarmonics + kMaxLines];
    const int64_t start = p.start + offset;
    const double tau = static_cast<double>(start) * setup_->dt;
    for (int f = 0; f < n_freq_; ++f) phase[f] = std::polar(1.0, omega_[f] * tau);
    block_regressors(phase, static_cast<double>(start) / setup_->samples_per_period, L, k, r);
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
    SolveWorkspace &ws = *ws_;
    Matrix &aw = ws.aw, &aw2 = ws.aw2, &bw = ws.bw;
    aw.resize(P, P);
    aw2.resize(P, P);
    for (int i = 0; i < P; ++i)
        for (int j = 0; j < P; ++j) aw(i, j) = aw2(i, j) = a_[i <= j ? i * P + j : j * P + i];
    bw.resize(P, n_series_);
    for (int k = 0; k < n_series_; ++k)
        for (int i = 0; i < P; ++i) bw(i, k) = b_[k][i];
    const int R = static_cast<int>(std::min<int64_t>(taper_, K / 3));
    out.taper_periods = R;
    // (w - 1)- and (w^2 - 1)-weighted dither-line rows of each ramp period, so the noise
    // batches below see the same taper as the estimate.
    RampRows &rows = ws.rows;
    std::memset(&rows, 0, sizeof rows);
    if (R > 0) {
        const double n0 = setup_->samples_per_period;
        const double u_end = static_cast<double>(round_half_away(static_cast<double>(K) * n0)) / n0;
        auto ramp = [R](double x) { return x < R ? 0.5 * (1.0 - std::cos(M_PI * x / R)) : 1.0; };
        for (int64_t k = 0; k < K; ++k) {
            if (k >= R && k < K - R) continue;
            const PeriodStore *p = stored_period(k);
            const PeriodMap t = period_map(p->start);
            const int D = setup_->block_length;
            const int slot_index = k < R ? static_cast<int>(k) : static_cast<int>(R + (k - (K - R)));
            for (int j = 0; j < p->n_blocks; ++j) {
                if (p->bad[static_cast<size_t>(j)]) continue;
                const int64_t offset = static_cast<int64_t>(j) * D;
                const int Li = static_cast<int>(std::min<int64_t>(D, p->length - offset));
                const double L = static_cast<double>(Li);
                const double centre = (static_cast<double>(p->start + offset) + 0.5 * (L - 1.0)) / n0;
                const double w = ramp(centre) * ramp(u_end - centre);
                double r[kMaxRegressors];
                stored_regressors(*p, t, j, r);
                const double c1 = (w - 1.0) / L, c2 = (w * w - 1.0) / L;
                if (need_noise_) {
                    for (int a = 0; a < P; ++a)
                        for (int b = 0; b < P; ++b) {
                            aw(a, b) += c1 * r[a] * r[b];
                            aw2(a, b) += c2 * r[a] * r[b];
                        }
                    const double h = period_window(offset, Li, p->length);
                    for (int f = 0; f < 2; ++f)
                        for (int b = 0; b < P; ++b) rows.w1[slot_index][f][b] += c1 * h * r[f] * r[b];
                } else {
                    for (int a = 0; a < P; ++a)
                        for (int b = 0; b < P; ++b) aw(a, b) += c1 * r[a] * r[b];
                }
                // The store holds block means: c1 R y_sum = (w - 1) R y_mean.
                for (int k2 = 0; k2 < n_series_; ++k2) {
                    const double y = p->y[static_cast<size_t>(j) * static_cast<size_t>(n_series_) + static_cast<size_t>(k2)];
                    for (int a = 0; a < P; ++a) bw(a, k2) += (w - 1.0) * r[a] * y;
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
    Matrix &ae = ws.ae;
    ae.resize(P, P);
    for (int i = 0; i < P; ++i)
        for (int j = 0; j < P; ++j) ae(i, j) = scale(i) * aw(i, j) * scale(j);
    Eigen::LLT<Matrix> &llt = ws.llt;
    llt.compute(ae);
    if (llt.info() != Eigen::Success || !(llt.rcond() >= 1e-12))
        return slot.set(GYROCAL_E_INSUFFICIENT_DATA,
                        "the regressors are not separable over %lld periods (a disturbance line too "
                        "close to the dither line for this record length?)",
                        static_cast<long long>(K));
    const double ubar = 0.5 * static_cast<double>(K);
    out.ubar = ubar;
    if (!need_noise_) {
        // Only the coefficients: no inverse, no covariance, no noise batches.
        for (int k = 0; k < n_series_; ++k) {
            Vector x = scale.cwiseProduct(bw.col(k));
            llt.solveInPlace(x);
            for (int i = 0; i < P; ++i) out.x[k][i] = scale(i) * x(i);
        }
        for (auto &row : out.cov_unit) row[0] = row[1] = NAN;
        for (int k = 0; k < n_series_; ++k) out.sigma2[k] = NAN;
        out.batch_periods = 0;
        return GYROCAL_OK;
    }
    // ainv = S (S A S)^-1 S, cov = ainv A^{w^2} ainv: the covariance of x per unit noise variance.
    Matrix &ainv = ws.ainv, &cov = ws.cov, &tmp = ws.tmp;
    // Column by column: Eigen's triangular solve with a matrix right-hand side puts ~75 KB of
    // blocking buffers on the stack, the vector one none.
    ainv.resize(P, P);
    for (int j = 0; j < P; ++j) {
        Vector e = Vector::Zero(P);
        e(j) = 1.0;
        llt.solveInPlace(e);
        for (int i = 0; i < P; ++i) ainv(i, j) = scale(i) * e(i) * scale(j);
    }
    tmp.resize(P, P);
    tmp.noalias() = ainv.lazyProduct(aw2);
    cov.resize(P, P);
    cov.noalias() = tmp.lazyProduct(ainv);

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
    Matrix &xs = ws.xs;
    xs.resize(P, n_series_);
    for (int k = 0; k < n_series_; ++k) {
        Vector x = scale.cwiseProduct(bw.col(k));
        llt.solveInPlace(x);
        for (int i = 0; i < P; ++i) out.x[k][i] = xs(i, k) = scale(i) * x(i);
    }
    for (int j = 0; j < nb; ++j) {
        const double *a = level.a_kept.data() + static_cast<size_t>(j) * static_cast<size_t>(2 * P);
        const double *a2 = level.a2_kept.data() + static_cast<size_t>(j) * 4;
        const double *bk = level.b_kept.data() + static_cast<size_t>(j) * static_cast<size_t>(2 * n_series_);
        // row_h = A_b^h[F,:] (Hann over each period), row_hw the same with the taper as well.
        Rows2 row_h(2, P), row_hw(2, P);
        Rows2Series bh(2, n_series_);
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
        expected_unit += a2[0] + a2[3] - 2.0 * (row_h.lazyProduct(ainv).lazyProduct(row_hw.transpose())).trace() +
                         (row_h.lazyProduct(cov).lazyProduct(row_h.transpose())).trace();
        const Rows2Series resid = bh - row_h.lazyProduct(xs);
        for (int k = 0; k < n_series_; ++k) z[k] += resid.col(k).squaredNorm();
    }
    for (int k = 0; k < n_series_; ++k) out.sigma2[k] = expected_unit > 0.0 ? z[k] / expected_unit : NAN;
    return GYROCAL_OK;
}

// ---- saved state (docs/estimators.md "Pickling") ------------------------------------------
// Written in this order, read back in the same order. Only the used parts of the fixed
// arrays are written (P regressors, n_series series, n_freq frequencies, the blocks a period
// store holds, the batches a noise level keeps); what configure() derives (the layout, the
// frequencies, the workspace, setup_) is the fresh regression's own.

void BlockRegression::save(StateWriter &w) const {
    const int P = P_;
    for (const Kernel &k : kernels_) w.put(k.length);
    for (const LocalNormal &c : local_) w.put(c.length);
    w.put(local_next_);
    w.put(static_cast<int>(local_cur_ - local_));
    w.put(map_cur_.uk);
    w.put_array(map_cur_.c, static_cast<size_t>(n_freq_));
    w.put_array(map_cur_.s, static_cast<size_t>(n_freq_));
    w.put_array(step_c_, static_cast<size_t>(n_freq_));
    w.put_array(step_s_, static_cast<size_t>(n_freq_));
    w.put(period_start_);
    w.put(period_length_);
    w.put(m_);
    w.put(period_index_);
    w.put(period_end_);
    w.put(block_start_);
    w.put(block_end_);
    w.put(block_index_);
    w.put_array(block_sum_, kMaxSeries);
    w.put(block_count_);
    w.put_bool(block_bad_);
    for (int f = 0; f < 2; ++f) w.put_array(ah_period_[f], static_cast<size_t>(P));
    w.put_array(&ah2_period_[0][0], 4);
    w.put(period_samples_);
    w.put(period_dropped_);
    w.put(periods_);
    w.put(samples_committed_);
    w.put_array(a_, static_cast<size_t>(P) * static_cast<size_t>(P));
    for (int k = 0; k < n_series_; ++k) w.put_array(b_[k], static_cast<size_t>(P));
    for (const NoiseLevel &level : levels_) {
        w.put(level.periods_in_part);
        w.put(level.batches);
        // An empty part is all zeros (reset() and every completed batch clear it).
        if (level.periods_in_part > 0) {
            for (int f = 0; f < 2; ++f) w.put_array(level.a_part[f], static_cast<size_t>(P));
            w.put_array(&level.a2_part[0][0], 4);
            for (int k = 0; k < n_series_; ++k) w.put_array(level.b_part[k], 2);
        }
        if (!need_noise_) continue;
        const size_t nb = static_cast<size_t>(std::min<int64_t>(level.batches, kBatchesKept));
        w.put_vector(level.a_kept, nb * static_cast<size_t>(2 * P));
        w.put_vector(level.a2_kept, nb * 4);
        w.put_vector(level.b_kept, nb * static_cast<size_t>(2 * n_series_));
    }
    auto store = [&](const PeriodStore &p) {
        w.put(p.n_blocks);
        w.put(p.start);
        w.put(p.length);
        w.put_vector(p.y, static_cast<size_t>(p.n_blocks) * static_cast<size_t>(n_series_));
        w.put_vector(p.bad, static_cast<size_t>(p.n_blocks));
    };
    store(current_);
    for (const PeriodStore &p : first_) store(p);
    for (const PeriodStore &p : ring_) store(p);
}

bool BlockRegression::load_store(StateReader &r, PeriodStore &p) {
    r.get(p.n_blocks);
    r.get(p.start);
    r.get(p.length);
    if (!r.ok()) return false;
    const size_t max_blocks = p.bad.size();
    if (p.n_blocks < 0 || static_cast<size_t>(p.n_blocks) > max_blocks)
        return r.fail("regression: a period store's block count is out of range");
    size_t n = 0;
    const size_t nb = static_cast<size_t>(p.n_blocks);
    if (!r.get_vector(p.y, nb * static_cast<size_t>(n_series_), n, "regression: period store data too long"))
        return false;
    if (n != nb * static_cast<size_t>(n_series_)) return r.fail("regression: period store data length");
    if (!r.get_vector(p.bad, nb, n, "regression: period store flags too long")) return false;
    if (n != nb) return r.fail("regression: period store flags length");
    return true;
}

bool BlockRegression::load(StateReader &r) {
    const int P = P_;
    const double n0 = setup_->samples_per_period;
    const int64_t D = setup_->block_length;
    const int64_t max_period = static_cast<int64_t>(std::ceil(n0)) + 1;
    int kernel_length[3], local_cur = -1;
    int64_t local_length[2];
    for (int &l : kernel_length) r.get(l);
    for (int64_t &l : local_length) r.get(l);
    r.get(local_next_);
    r.get(local_cur);
    r.get(map_cur_.uk);
    r.get_array(map_cur_.c, static_cast<size_t>(n_freq_));
    r.get_array(map_cur_.s, static_cast<size_t>(n_freq_));
    r.get_array(step_c_, static_cast<size_t>(n_freq_));
    r.get_array(step_s_, static_cast<size_t>(n_freq_));
    r.get(period_start_);
    r.get(period_length_);
    r.get(m_);
    r.get(period_index_);
    r.get(period_end_);
    r.get(block_start_);
    r.get(block_end_);
    r.get(block_index_);
    r.get_array(block_sum_, kMaxSeries);
    r.get(block_count_);
    r.get_bool(block_bad_);
    for (int f = 0; f < 2; ++f) r.get_array(ah_period_[f], static_cast<size_t>(P));
    r.get_array(&ah2_period_[0][0], 4);
    r.get(period_samples_);
    r.get(period_dropped_);
    r.get(periods_);
    r.get(samples_committed_);
    r.get_array(a_, static_cast<size_t>(P) * static_cast<size_t>(P));
    for (int k = 0; k < n_series_; ++k) r.get_array(b_[k], static_cast<size_t>(P));
    if (!r.ok()) return false;

    // The clock: every index follows from the period number and the samples of the current
    // block (start_period / close_block), so a state off that layout is refused before any
    // of it can index an array. The period number is bounded so no product overflows.
    if (periods_ < 0 || period_index_ != periods_ || !((static_cast<double>(periods_) + 1.0) * n0 < 0x1p61))
        return r.fail("regression: period count out of range");
    const int64_t k = period_index_;
    const int64_t start = k == 0 ? 0 : round_half_away(static_cast<double>(k) * n0);
    if (period_start_ != start || period_end_ != round_half_away(static_cast<double>(k + 1) * n0) ||
        period_length_ != period_end_ - period_start_ || period_length_ < 1 || period_length_ > max_period)
        return r.fail("regression: the current period is off the period grid");
    const int64_t max_blocks = static_cast<int64_t>(current_.bad.size());
    if (block_index_ < 0 || block_index_ >= max_blocks ||
        block_start_ != period_start_ + static_cast<int64_t>(block_index_) * D || block_start_ >= period_end_ ||
        block_end_ != std::min<int64_t>(block_start_ + D, period_end_))
        return r.fail("regression: the current block is off the block grid");
    if (block_count_ < 0 || block_count_ >= block_end_ - block_start_ || m_ != block_start_ + block_count_)
        return r.fail("regression: sample count of the current block out of range");
    if (period_dropped_ < 0 || period_dropped_ > block_index_ || period_samples_ < 0 ||
        period_samples_ > block_start_ - period_start_ || samples_committed_ < 0 ||
        samples_committed_ > period_start_)
        return r.fail("regression: period sample counts out of range");
    if (local_next_ < 0 || local_next_ > 1 || local_cur < 0 || local_cur > 1 ||
        local_length[local_cur] != period_length_)
        return r.fail("regression: local normal table index out of range");
    for (int64_t l : local_length)
        if (l != -1 && (l < 1 || l > max_period)) return r.fail("regression: local normal length out of range");
    for (int l : kernel_length)
        if (l != -1 && (l < 1 || l > D)) return r.fail("regression: kernel length out of range");

    for (int l = 0; l < kNoiseLevels; ++l) {
        NoiseLevel &level = levels_[l];
        r.get(level.periods_in_part);
        r.get(level.batches);
        if (!r.ok()) return false;
        // Level l holds the periods since its last complete batch of 2^l (close_period).
        const int64_t in_part = need_noise_ && l > 0 ? ((periods_ >> (l - 1)) & 1) << (l - 1) : 0;
        const int64_t batches = need_noise_ ? periods_ >> l : 0;
        if (level.periods_in_part != in_part || level.batches != batches)
            return r.fail("regression: noise batch counts disagree with the period count");
        if (level.periods_in_part > 0) {
            for (int f = 0; f < 2; ++f) r.get_array(level.a_part[f], static_cast<size_t>(P));
            r.get_array(&level.a2_part[0][0], 4);
            for (int s = 0; s < n_series_; ++s) r.get_array(level.b_part[s], 2);
        }
        if (!need_noise_) continue;
        const size_t nb = static_cast<size_t>(std::min<int64_t>(level.batches, kBatchesKept));
        size_t n = 0;
        const size_t na = nb * static_cast<size_t>(2 * P), na2 = nb * 4, nbk = nb * static_cast<size_t>(2 * n_series_);
        if (!r.get_vector(level.a_kept, na, n, "regression: noise batch rows too long") || n != na ||
            !r.get_vector(level.a2_kept, na2, n, "regression: noise batch rows too long") || n != na2 ||
            !r.get_vector(level.b_kept, nbk, n, "regression: noise batch rows too long") || n != nbk)
            return r.fail("regression: noise batch rows length");
    }

    if (!load_store(r, current_)) return false;
    if (current_.n_blocks != block_index_ || current_.start != period_start_ || current_.length != period_length_)
        return r.fail("regression: the current period's store disagrees with its clock");
    for (PeriodStore &p : first_)
        if (!load_store(r, p)) return false;
    for (PeriodStore &p : ring_)
        if (!load_store(r, p)) return false;
    // The stores solve() reads (the first and the last taper_ complete periods) hold exactly
    // their period's blocks.
    auto exact = [&](const PeriodStore &p, int64_t period) {
        const int64_t s0 = period == 0 ? 0 : round_half_away(static_cast<double>(period) * n0);
        const int64_t len = round_half_away(static_cast<double>(period + 1) * n0) - s0;
        return p.start == s0 && p.length == len && p.n_blocks == (len + D - 1) / D;
    };
    for (int64_t q = 0; q < std::min<int64_t>(periods_, taper_); ++q)
        if (!exact(first_[static_cast<size_t>(q)], q)) return r.fail("regression: a stored first period is off the period grid");
    for (int64_t q = std::max<int64_t>(0, periods_ - taper_); q < periods_; ++q)
        if (!exact(ring_[static_cast<size_t>(q % taper_)], q)) return r.fail("regression: a stored last period is off the period grid");

    // The caches, rebuilt from their lengths: the tables first (filling them goes through
    // kernel()), then the kernel slots as they were.
    for (int i = 0; i < 2; ++i) {
        local_[i].length = -1;
        local_[i].n_blocks = 0;
        if (local_length[i] != -1) fill_local(local_[i], local_length[i]);
    }
    local_cur_ = &local_[local_cur];
    for (int i = 0; i < 3; ++i) {
        kernels_[i].length = -1;
        if (kernel_length[i] != -1) kernel_sums(kernel_length[i], kernels_[i]);
    }
    return r.ok();
}

}  // namespace gyrocal
