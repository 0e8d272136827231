// The paper's lock-in estimator.
#include <cmath>
#include <cstring>

#include "internal/butterworth.hpp"
#include "internal/lockin.hpp"

#if GYROCAL_HAVE_DISPATCH
#include <immintrin.h>
#endif

namespace gyrocal {

void LockIn::configure(const EstimatorSetup &setup) {
    setup_ = &setup;
    const auto &c = setup.cfg;
    double sos[6 * kButterMaxSections];
    butter_lowpass_sos(c.lpf_order, c.lpf_cutoff_hz, c.sample_rate_hz, sos);
    sections_ = (c.lpf_order + 1) / 2;
    for (int s = 0; s < sections_; ++s) {
        b0_[s] = sos[6 * s + 0];
        b1_[s] = sos[6 * s + 1];
        b2_[s] = sos[6 * s + 2];
        a1_[s] = sos[6 * s + 4];
        a2_[s] = sos[6 * s + 5];
    }
    // Odd orders: Butterworth's real pole gives a section with a2 = 0, and scipy's pairing puts
    // the lone zero (b2 = 0) in the last one; the AVX-512 loop skips those exact-zero products.
    odd_ = (c.lpf_order % 2 == 1) && a2_[0] == 0.0 && b2_[sections_ - 1] == 0.0;
    // k_e: the first period that starts at least lpf_settle_s after t_start, the smallest
    // k >= 0 with round(k N0) >= n_settle. It is a few steps from floor(n_settle / N0): counting
    // up from 0 took n_settle / N0 steps, up to 2^52 for a valid lpf_settle_s (a fuzzer's
    // timeout). round(k N0) is nondecreasing in k, so the two walks end at the smallest k.
    const double n0 = setup.samples_per_period;
    const int64_t n_settle = setup.lpf_settle_samples;
    int64_t k = n_settle > 0 ? static_cast<int64_t>(std::floor(static_cast<double>(n_settle) / n0)) : 0;
    while (k > 0 && round_half_away(static_cast<double>(k - 1) * n0) >= n_settle) --k;
    while (round_half_away(static_cast<double>(k) * n0) < n_settle) ++k;
    window_first_period_ = k;
    step_cos_ = std::cos(setup.w0 * setup.dt);
    step_sin_ = std::sin(setup.w0 * setup.dt);
    reset();
}

void LockIn::reset() {
    std::memset(y_, 0, sizeof y_);
    std::memset(p_, 0, sizeof p_);
    std::memset(z2_, 0, sizeof z2_);
    std::memset(held_, 0, sizeof held_);
    std::memset(last_, 0, sizeof last_);
    std::memset(sum_, 0, sizeof sum_);
    std::memset(sum2_, 0, sizeof sum2_);
    std::memset(shift_, 0, sizeof shift_);
    std::memset(window_mean_, 0, sizeof window_mean_);
    std::memset(window_m2_, 0, sizeof window_m2_);
    window_count_ = 0;
    period_count_ = 0;
    window_active_ = (window_first_period_ == 0);
    phase_offset_ = 0.0;
    anchor_reference(0, 0);
}

void LockIn::set_phase_offset(double offset_s) {
    phase_offset_ = offset_s;
    anchor_reference(current_start_m_, current_start_m_);
}

void LockIn::anchor_reference(int64_t m, int64_t period_start_m) {
    current_start_m_ = period_start_m;
    const double phase = setup_->w0 * (phase_offset_ + static_cast<double>(m) * setup_->dt);
    ref_cos_ = std::cos(phase);
    ref_sin_ = std::sin(phase);
}

// The reference's phase at sample `count` of the current period (rad).
inline double LockIn::reference_phase(int64_t count) const {
    return setup_->w0 * (phase_offset_ + static_cast<double>(current_start_m_ + count) * setup_->dt);
}

// The reference (rc, rs) moved on to sample `count`: one-sample rotation by (sc, ss), with an
// exact recomputation every 256 samples so the recurrence's rounding does not accumulate. It
// depends on `count` only, never on where a run started.
GYROCAL_ALWAYS_INLINE void LockIn::advance_reference(int64_t count, double sc, double ss, double &rc,
                                                     double &rs) const {
    if ((count & 255) == 0) {
        const double phase = reference_phase(count);
        rc = std::cos(phase);
        rs = std::sin(phase);
    } else {
        const double c = rc * sc - rs * ss;
        rs = rs * sc + rc * ss;
        rc = c;
    }
}

// The portable loop (and the one non-x86 builds run). The filter state, the reference phasor
// and the window sums live in locals for the whole run so the compiler keeps what it can in
// registers; lanes are innermost so it vectorises across them.
template <int Sections>
GYROCAL_ALWAYS_INLINE void LockIn::run_body(int n, const double *gyro, int row_stride, int row_values,
                                           const unsigned char *bad, const AngleSums &angle) {
    // The six used lanes only: the pad lanes of the state stay 0 (the SIMD paths keep them so).
    constexpr int kLanes = kLockInLanes;
    constexpr int kCh = GYROCAL_MAX_CHANNELS;
    double b0[Sections], b1[Sections], b2[Sections], a1[Sections], a2[Sections];
    alignas(32) double y[Sections][kLanes], p[Sections][kLanes], z2[Sections][kLanes];
    for (int s = 0; s < Sections; ++s) {
        b0[s] = b0_[s];
        b1[s] = b1_[s];
        b2[s] = b2_[s];
        a1[s] = a1_[s];
        a2[s] = a2_[s];
        for (int l = 0; l < kLanes; ++l) {
            y[s][l] = y_[s][l];
            p[s][l] = p_[s][l];
            z2[s][l] = z2_[s][l];
        }
    }
    alignas(32) double sum[kLanes], sum2[kLanes], shift[kLanes], x[kLanes], held[kLanes];
    for (int l = 0; l < kLanes; ++l) {
        sum[l] = sum_[l];
        sum2[l] = sum2_[l];
        shift[l] = shift_[l];
        held[l] = held_[l];
        x[l] = 0.0;
    }
    double rc = ref_cos_, rs = ref_sin_;
    const double sc = step_cos_, ss = step_sin_;
    int64_t count = period_count_;
    const bool window = window_active_;
    double tacc = angle.open;
    int left = angle.first_room;
    double *tsum = angle.sums;
    const double *th = angle.theta;
    const int block = angle.block;
    for (int i = 0; i < n; ++i) {
        tacc += th[i];
        if (--left == 0) {
            *tsum++ = tacc;
            tacc = 0.0;
            left = block;
        }
        const double *g = gyro + static_cast<ptrdiff_t>(row_stride) * i;
        if (bad[i]) {
            for (int l = 0; l < kLanes; ++l) x[l] = held[l];
        } else {
            for (int c = 0; c < kCh; ++c) {
                const double v = c < row_values ? g[c] : 0.0;
                x[c] = v * rc;
                x[kCh + c] = v * rs;
            }
            for (int l = 0; l < kLanes; ++l) held[l] = x[l];
        }
        for (int s = 0; s < Sections; ++s)
            for (int l = 0; l < kLanes; ++l) {
                const double in = x[l];
                const double out = (b0[s] * in + p[s][l]) - a1[s] * y[s][l];
                p[s][l] = b1[s] * in + z2[s][l];
                z2[s][l] = b2[s] * in - a2[s] * out;
                y[s][l] = out;
                x[l] = out;
            }
        if (window) {
            if (count == 0)
                for (int l = 0; l < kLanes; ++l) shift[l] = x[l];
            for (int l = 0; l < kLanes; ++l) {
                const double d = x[l] - shift[l];
                sum[l] += d;
                sum2[l] += d * d;
            }
        }
        ++count;
        advance_reference(count, sc, ss, rc, rs);
    }
    for (int s = 0; s < Sections; ++s)
        for (int l = 0; l < kLanes; ++l) {
            y_[s][l] = y[s][l];
            p_[s][l] = p[s][l];
            z2_[s][l] = z2[s][l];
        }
    for (int l = 0; l < kLanes; ++l) {
        sum_[l] = sum[l];
        sum2_[l] = sum2[l];
        shift_[l] = shift[l];
        held_[l] = held[l];
    }
    if (n > 0)
        for (int l = 0; l < kLanes; ++l) last_[l] = y[Sections - 1][l];
    ref_cos_ = rc;
    ref_sin_ = rs;
    period_count_ = count;
    if (left != block) *tsum = tacc;  // the block goes on in the next run
}

template <int Sections>
void LockIn::run_sections(int n, const double *gyro, int row_stride, int row_values,
                          const unsigned char *bad, const AngleSums &angle) {
    run_body<Sections>(n, gyro, row_stride, row_values, bad, angle);
}

#if GYROCAL_HAVE_DISPATCH
// Samples ahead that the SIMD loops prefetch into L2: the push checks a run (reading it from
// memory, usually) and then hands it to this loop, which computes ~4 ns per sample without
// touching new lines; fetching the run after next meanwhile overlaps the memory traffic with
// that arithmetic (-9 to -13 % on the paper push of a record read from memory; the check's own
// prefetch, one run ahead into L1, then finds it in L2). A prefetch never faults.
constexpr int kPrefetchAhead = 512;

// AVX2+FMA: the six lanes are [I0 I1 I2 Q0] and [Q1 Q2 0 0]. The recurrence is run_body's,
// operation for operation, written with vectors held by value: the auto-vectorised run_body
// keeps its state arrays in memory, so every loop-carried value went through a store and a
// reload (about 1.7x slower). The read-only coefficients are what the compiler spills when
// the 16 registers run out.
template <int Sections>
__attribute__((target("avx2,fma"))) void LockIn::run_sections_avx2(int n, const double *gyro,
                                                               int row_stride, int row_values,
                                                               const unsigned char *bad, const AngleSums &angle) {
    __m256d B0[Sections], B1[Sections], B2[Sections], A1[Sections], A2[Sections];
    __m256d Ylo[Sections], Yhi[Sections], Plo[Sections], Phi[Sections], Zlo[Sections], Zhi[Sections];
    for (int s = 0; s < Sections; ++s) {
        B0[s] = _mm256_set1_pd(b0_[s]);
        B1[s] = _mm256_set1_pd(b1_[s]);
        B2[s] = _mm256_set1_pd(b2_[s]);
        A1[s] = _mm256_set1_pd(a1_[s]);
        A2[s] = _mm256_set1_pd(a2_[s]);
        Ylo[s] = _mm256_load_pd(y_[s]);
        Yhi[s] = _mm256_load_pd(y_[s] + 4);
        Plo[s] = _mm256_load_pd(p_[s]);
        Phi[s] = _mm256_load_pd(p_[s] + 4);
        Zlo[s] = _mm256_load_pd(z2_[s]);
        Zhi[s] = _mm256_load_pd(z2_[s] + 4);
    }
    __m256d sum_lo = _mm256_load_pd(sum_), sum_hi = _mm256_load_pd(sum_ + 4);
    __m256d sq_lo = _mm256_load_pd(sum2_), sq_hi = _mm256_load_pd(sum2_ + 4);
    __m256d sh_lo = _mm256_load_pd(shift_), sh_hi = _mm256_load_pd(shift_ + 4);
    __m256d held_lo = _mm256_load_pd(held_), held_hi = _mm256_load_pd(held_ + 4);
    // A row has row_values (1 to 3) values; masked loads read no further (and cannot fault).
    const __m256i row_mask = _mm256_set_epi64x(0, row_values > 2 ? -1 : 0, row_values > 1 ? -1 : 0, -1);
    double rc = ref_cos_, rs = ref_sin_;
    const double sc = step_cos_, ss = step_sin_;
    int64_t count = period_count_;
    const bool window = window_active_;
    double tacc = angle.open;
    int left = angle.first_room;
    double *tsum = angle.sums;
    const double *th = angle.theta;
    const int block = angle.block;
    for (int i = 0; i < n; ++i) {
        tacc += th[i];
        if (--left == 0) {
            *tsum++ = tacc;
            tacc = 0.0;
            left = block;
        }
        _mm_prefetch(reinterpret_cast<const char *>(gyro + static_cast<ptrdiff_t>(row_stride) * (i + kPrefetchAhead)), _MM_HINT_T1);
        _mm_prefetch(reinterpret_cast<const char *>(th + i + kPrefetchAhead), _MM_HINT_T1);
        const __m256d row = _mm256_maskload_pd(gyro + static_cast<ptrdiff_t>(row_stride) * i, row_mask);  // [g0 g1 g2 0]
        const __m256d g_lo = _mm256_permute4x64_pd(row, 0x24);              // [g0 g1 g2 g0]
        const __m256d g_hi = _mm256_permute4x64_pd(row, 0xF9);              // [g1 g2 0 0]
        const __m256d vc = _mm256_set1_pd(rc), vs = _mm256_set1_pd(rs);
        const __m256d ref_lo = _mm256_blend_pd(vc, vs, 0x8);                // [c c c s]
        __m256d x_lo = _mm256_mul_pd(g_lo, ref_lo);
        __m256d x_hi = _mm256_mul_pd(g_hi, vs);
        if (bad[i]) {
            x_lo = held_lo;
            x_hi = held_hi;
        }
        held_lo = x_lo;
        held_hi = x_hi;
        for (int s = 0; s < Sections; ++s) {
            const __m256d out_lo = _mm256_fnmadd_pd(A1[s], Ylo[s], _mm256_fmadd_pd(B0[s], x_lo, Plo[s]));
            const __m256d out_hi = _mm256_fnmadd_pd(A1[s], Yhi[s], _mm256_fmadd_pd(B0[s], x_hi, Phi[s]));
            Plo[s] = _mm256_fmadd_pd(B1[s], x_lo, Zlo[s]);
            Phi[s] = _mm256_fmadd_pd(B1[s], x_hi, Zhi[s]);
            Zlo[s] = _mm256_fnmadd_pd(A2[s], out_lo, _mm256_mul_pd(B2[s], x_lo));
            Zhi[s] = _mm256_fnmadd_pd(A2[s], out_hi, _mm256_mul_pd(B2[s], x_hi));
            Ylo[s] = x_lo = out_lo;
            Yhi[s] = x_hi = out_hi;
        }
        if (window) {
            if (count == 0) {
                sh_lo = x_lo;
                sh_hi = x_hi;
            }
            const __m256d d_lo = _mm256_sub_pd(x_lo, sh_lo), d_hi = _mm256_sub_pd(x_hi, sh_hi);
            sum_lo = _mm256_add_pd(sum_lo, d_lo);
            sum_hi = _mm256_add_pd(sum_hi, d_hi);
            sq_lo = _mm256_fmadd_pd(d_lo, d_lo, sq_lo);
            sq_hi = _mm256_fmadd_pd(d_hi, d_hi, sq_hi);
        }
        ++count;
        advance_reference(count, sc, ss, rc, rs);
    }
    for (int s = 0; s < Sections; ++s) {
        _mm256_store_pd(y_[s], Ylo[s]);
        _mm256_store_pd(y_[s] + 4, Yhi[s]);
        _mm256_store_pd(p_[s], Plo[s]);
        _mm256_store_pd(p_[s] + 4, Phi[s]);
        _mm256_store_pd(z2_[s], Zlo[s]);
        _mm256_store_pd(z2_[s] + 4, Zhi[s]);
    }
    _mm256_store_pd(sum_, sum_lo);
    _mm256_store_pd(sum_ + 4, sum_hi);
    _mm256_store_pd(sum2_, sq_lo);
    _mm256_store_pd(sum2_ + 4, sq_hi);
    _mm256_store_pd(shift_, sh_lo);
    _mm256_store_pd(shift_ + 4, sh_hi);
    _mm256_store_pd(held_, held_lo);
    _mm256_store_pd(held_ + 4, held_hi);
    if (n > 0) {
        _mm256_store_pd(last_, Ylo[Sections - 1]);
        _mm256_store_pd(last_ + 4, Yhi[Sections - 1]);
    }
    ref_cos_ = rc;
    ref_sin_ = rs;
    period_count_ = count;
    if (left != block) *tsum = tacc;  // the block goes on in the next run
}

// AVX-512: the eight lanes [I0 I1 I2 Q0 Q1 Q2 0 0] are one register, so the whole state (three
// vectors per section, the window sums, the reference, the held mix) and the coefficients stay
// in the 32 registers. The arithmetic is run_body's, operation for operation (the compiler
// contracts run_body's a * b + c into the same fused multiply-adds written out here).
template <int Sections, bool Odd>
__attribute__((target("avx512f"))) void LockIn::run_sections_avx512(int n, const double *gyro,
                                                                 int row_stride, int row_values,
                                                                 const unsigned char *bad, const AngleSums &angle) {
    __m512d B0[Sections], B1[Sections], B2[Sections], A1[Sections], A2[Sections];
    __m512d Y[Sections], Pv[Sections], Z2[Sections];
    for (int s = 0; s < Sections; ++s) {
        B0[s] = _mm512_set1_pd(b0_[s]);
        B1[s] = _mm512_set1_pd(b1_[s]);
        B2[s] = _mm512_set1_pd(b2_[s]);
        A1[s] = _mm512_set1_pd(a1_[s]);
        A2[s] = _mm512_set1_pd(a2_[s]);
        Y[s] = _mm512_load_pd(y_[s]);
        Pv[s] = _mm512_load_pd(p_[s]);
        Z2[s] = _mm512_load_pd(z2_[s]);
    }
    __m512d sum = _mm512_load_pd(sum_), sum2 = _mm512_load_pd(sum2_);
    __m512d shift = _mm512_load_pd(shift_), held = _mm512_load_pd(held_);
    // [g0 g1 g2 g0 g1 g2 0 0] from a masked load of one row (lane 7 of it is 0); the mask
    // reads row_values values and nothing beyond (masked-off elements cannot fault).
    const __mmask8 row_mask = static_cast<__mmask8>((1u << row_values) - 1u);
    const __m512i spread = _mm512_set_epi64(7, 7, 2, 1, 0, 2, 1, 0);
    // The reference as [c c c s s s 0 0]; one rotation step is ref * [cs..] + swap(ref) * [sn..]
    // with swap exchanging the cosine and sine halves: (c cs - s sn, s cs + c sn).
    const __m512i swap = _mm512_set_epi64(7, 6, 2, 1, 0, 5, 4, 3);
    const double sc = step_cos_, ss = step_sin_;
    const __m512d SC = _mm512_set_pd(0, 0, sc, sc, sc, sc, sc, sc);
    const __m512d SS = _mm512_set_pd(0, 0, ss, ss, ss, -ss, -ss, -ss);
    const double c0 = ref_cos_, s0 = ref_sin_;
    __m512d ref = _mm512_set_pd(0, 0, s0, s0, s0, c0, c0, c0);
    int64_t count = period_count_;
    const bool window = window_active_;
    double tacc = angle.open;
    int left = angle.first_room;
    double *tsum = angle.sums;
    const double *th = angle.theta;
    const int block = angle.block;
    for (int i = 0; i < n; ++i) {
        tacc += th[i];
        if (--left == 0) {
            *tsum++ = tacc;
            tacc = 0.0;
            left = block;
        }
        // The run after next into L2 while this loop computes (kPrefetchAhead).
        _mm_prefetch(reinterpret_cast<const char *>(gyro + static_cast<ptrdiff_t>(row_stride) * (i + kPrefetchAhead)), _MM_HINT_T1);
        _mm_prefetch(reinterpret_cast<const char *>(th + i + kPrefetchAhead), _MM_HINT_T1);
        const __m512d g = _mm512_maskz_permutexvar_pd(0xFF, spread, _mm512_maskz_loadu_pd(row_mask, gyro + static_cast<ptrdiff_t>(row_stride) * i));
        __m512d x = _mm512_mul_pd(g, ref);
        if (bad[i]) x = held;  // rare: a branch costs less than a blend every sample
        held = x;
        for (int s = 0; s < Sections; ++s) {
            const __m512d out = _mm512_fnmadd_pd(A1[s], Y[s], _mm512_fmadd_pd(B0[s], x, Pv[s]));
            Pv[s] = _mm512_fmadd_pd(B1[s], x, Z2[s]);
            // Odd orders: the real-pole section (the first) has a2 = 0 and the last b2 = 0, so
            // one product of b2 x - a2 y is an exact zero; dropping it changes no bit.
            const bool a2_zero = Odd && s == 0, b2_zero = Odd && s == Sections - 1;
            if (a2_zero && b2_zero) Z2[s] = _mm512_setzero_pd();
            else if (a2_zero) Z2[s] = _mm512_mul_pd(B2[s], x);
            else if (b2_zero) Z2[s] = _mm512_mul_pd(_mm512_sub_pd(_mm512_setzero_pd(), A2[s]), out);
            else Z2[s] = _mm512_fnmadd_pd(A2[s], out, _mm512_mul_pd(B2[s], x));
            Y[s] = out;
            x = out;
        }
        if (window) {
            if (count == 0) shift = x;
            const __m512d d = _mm512_sub_pd(x, shift);
            sum = _mm512_add_pd(sum, d);
            sum2 = _mm512_fmadd_pd(d, d, sum2);
        }
        ++count;
        if ((count & 255) == 0) {
            const double phase = reference_phase(count);
            const double c = std::cos(phase), sn = std::sin(phase);
            ref = _mm512_set_pd(0, 0, sn, sn, sn, c, c, c);
        } else {
            ref = _mm512_fmadd_pd(ref, SC, _mm512_mul_pd(_mm512_maskz_permutexvar_pd(0xFF, swap, ref), SS));
        }
    }
    for (int s = 0; s < Sections; ++s) {
        _mm512_store_pd(y_[s], Y[s]);
        _mm512_store_pd(p_[s], Pv[s]);
        _mm512_store_pd(z2_[s], Z2[s]);
    }
    _mm512_store_pd(sum_, sum);
    _mm512_store_pd(sum2_, sum2);
    _mm512_store_pd(shift_, shift);
    _mm512_store_pd(held_, held);
    if (n > 0) _mm512_store_pd(last_, Y[Sections - 1]);
    alignas(64) double r[kLockInPadded];
    _mm512_store_pd(r, ref);
    ref_cos_ = r[0];
    ref_sin_ = r[3];
    period_count_ = count;
    if (left != block) *tsum = tacc;  // the block goes on in the next run
}

#endif

void LockIn::run(int n, const double *gyro, int row_stride, int row_values, const unsigned char *bad,
                 const AngleSums &angle) {
#if GYROCAL_HAVE_DISPATCH
    const Isa isa = dispatch_isa();
    if (isa == Isa::avx512) {
        switch (sections_ * 2 + (odd_ ? 1 : 0)) {
        case 2: run_sections_avx512<1, false>(n, gyro, row_stride, row_values, bad, angle); return;
        case 3: run_sections_avx512<1, true>(n, gyro, row_stride, row_values, bad, angle); return;
        case 4: run_sections_avx512<2, false>(n, gyro, row_stride, row_values, bad, angle); return;
        case 5: run_sections_avx512<2, true>(n, gyro, row_stride, row_values, bad, angle); return;
        case 6: run_sections_avx512<3, false>(n, gyro, row_stride, row_values, bad, angle); return;
        case 7: run_sections_avx512<3, true>(n, gyro, row_stride, row_values, bad, angle); return;
        case 9: run_sections_avx512<4, true>(n, gyro, row_stride, row_values, bad, angle); return;
        default: run_sections_avx512<4, false>(n, gyro, row_stride, row_values, bad, angle); return;
        }
    }
    if (isa == Isa::avx2) {
        switch (sections_) {
        case 1: run_sections_avx2<1>(n, gyro, row_stride, row_values, bad, angle); return;
        case 2: run_sections_avx2<2>(n, gyro, row_stride, row_values, bad, angle); return;
        case 3: run_sections_avx2<3>(n, gyro, row_stride, row_values, bad, angle); return;
        default: run_sections_avx2<4>(n, gyro, row_stride, row_values, bad, angle); return;
        }
    }
#endif
    switch (sections_) {
    case 1: run_sections<1>(n, gyro, row_stride, row_values, bad, angle); break;
    case 2: run_sections<2>(n, gyro, row_stride, row_values, bad, angle); break;
    case 3: run_sections<3>(n, gyro, row_stride, row_values, bad, angle); break;
    default: run_sections<4>(n, gyro, row_stride, row_values, bad, angle); break;
    }
}

void LockIn::close_period(int64_t next_index, int64_t next_start_m) {
    if (window_active_ && period_count_ > 0) {
        // Chan et al.: combine this period's (n, mean, M2) into the window's.
        const double n_b = static_cast<double>(period_count_);
        const double n_a = static_cast<double>(window_count_);
        for (int l = 0; l < kLockInLanes; ++l) {
            const double mean_b = shift_[l] + sum_[l] / n_b;
            const double m2_b = std::fmax(sum2_[l] - sum_[l] * sum_[l] / n_b, 0.0);
            const double delta = mean_b - window_mean_[l];
            window_mean_[l] += delta * n_b / (n_a + n_b);
            window_m2_[l] += m2_b + delta * delta * n_a * n_b / (n_a + n_b);
        }
        window_count_ += period_count_;
    }
    std::memset(sum_, 0, sizeof sum_);
    std::memset(sum2_, 0, sizeof sum2_);
    period_count_ = 0;
    window_active_ = next_index >= window_first_period_;
    anchor_reference(next_start_m, next_start_m);
}

void LockIn::read(Reading &out) const {
    out.settled = window_count_ > 0;
    out.samples = window_count_;
    for (int l = 0; l < kLockInLanes; ++l) {
        if (out.settled) {
            out.mean[l] = window_mean_[l];
            out.stdev[l] = window_count_ > 1
                               ? std::sqrt(window_m2_[l] / static_cast<double>(window_count_ - 1))
                               : NAN;
        } else {
            out.mean[l] = last_[l];
            out.stdev[l] = NAN;
        }
    }
}

// ---- saved state (docs/estimators.md "Pickling") ------------------------------------------

void LockIn::save(StateWriter &w) const {
    const size_t lanes = kLockInPadded;
    for (int s = 0; s < sections_; ++s) {
        w.put_array(y_[s], lanes);
        w.put_array(p_[s], lanes);
        w.put_array(z2_[s], lanes);
    }
    w.put(phase_offset_);
    w.put(current_start_m_);
    w.put(ref_cos_);
    w.put(ref_sin_);
    w.put_array(held_, lanes);
    w.put_array(last_, lanes);
    w.put_bool(window_active_);
    w.put(period_count_);
    w.put_array(shift_, lanes);
    w.put_array(sum_, lanes);
    w.put_array(sum2_, lanes);
    w.put(window_count_);
    w.put_array(window_mean_, kLockInLanes);
    w.put_array(window_m2_, kLockInLanes);
}

bool LockIn::load(StateReader &r, int64_t period_index, int64_t period_start_m, int64_t used) {
    const size_t lanes = kLockInPadded;
    for (int s = 0; s < sections_; ++s) {
        r.get_array(y_[s], lanes);
        r.get_array(p_[s], lanes);
        r.get_array(z2_[s], lanes);
    }
    r.get(phase_offset_);
    r.get(current_start_m_);
    r.get(ref_cos_);
    r.get(ref_sin_);
    r.get_array(held_, lanes);
    r.get_array(last_, lanes);
    r.get_bool(window_active_);
    r.get(period_count_);
    r.get_array(shift_, lanes);
    r.get_array(sum_, lanes);
    r.get_array(sum2_, lanes);
    r.get(window_count_);
    r.get_array(window_mean_, kLockInLanes);
    r.get_array(window_m2_, kLockInLanes);
    if (!r.ok()) return false;
    // The lock-in runs on the regression's clock (the push loop feeds both the same samples).
    if (current_start_m_ != period_start_m || period_count_ != used - period_start_m ||
        window_active_ != (period_index >= window_first_period_) || window_count_ < 0 ||
        window_count_ > period_start_m)
        return r.fail("lock-in: state disagrees with the regression's period clock");
    return true;
}

}  // namespace gyrocal
