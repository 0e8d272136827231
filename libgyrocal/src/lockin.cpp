// The paper's lock-in estimator.
#include <cmath>
#include <cstring>

#include "internal/butterworth.hpp"
#include "internal/lockin.hpp"

namespace gyrocal {

void LockIn::configure(const EstimatorSetup &setup) {
    setup_ = &setup;
    const auto &c = setup.cfg;
    double sos[6 * kButterMaxSections];
    butter_lowpass_sos(c.lpf_order, c.lpf_cutoff_hz, c.sample_rate_hz, sos);
    cascade_.configure(sos, (c.lpf_order + 1) / 2, 2 * c.channels);
    // k_e: the first period that starts at least lpf_settle_s after t_start.
    window_first_period_ = 0;
    while (round_half_away(static_cast<double>(window_first_period_) * setup.samples_per_period) <
           setup.lpf_settle_samples)
        ++window_first_period_;
    step_cos_ = std::cos(setup.w0 * setup.dt);
    step_sin_ = std::sin(setup.w0 * setup.dt);
    reset();
}

void LockIn::reset() {
    cascade_.reset();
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

// The filter state, the reference phasor and the window sums live in locals for the whole run
// so the compiler keeps them in registers; lanes are innermost so it vectorises across them.
template <int Sections>
GYROCAL_ALWAYS_INLINE void LockIn::run_body(int n, const double *gyro, const unsigned char *bad) {
    // Six lanes are padded to eight so every per-lane array is two whole 4-wide vectors; the
    // two extra lanes filter zeros and are never read back.
    constexpr int kLanes = 8;
    constexpr int kUsed = kLockInLanes;
    constexpr int kCh = GYROCAL_MAX_CHANNELS;
    double b0[Sections], b1[Sections], b2[Sections], a1[Sections], a2[Sections];
    alignas(32) double z1[Sections][kLanes], z2[Sections][kLanes];
    for (int s = 0; s < Sections; ++s) {
        b0[s] = cascade_.b0[s];
        b1[s] = cascade_.b1[s];
        b2[s] = cascade_.b2[s];
        a1[s] = cascade_.a1[s];
        a2[s] = cascade_.a2[s];
        for (int l = 0; l < kLanes; ++l) {
            z1[s][l] = l < kUsed ? cascade_.z1[s][l] : 0.0;
            z2[s][l] = l < kUsed ? cascade_.z2[s][l] : 0.0;
        }
    }
    alignas(32) double sum[kLanes], sum2[kLanes], shift[kLanes], x[kLanes];
    for (int l = 0; l < kLanes; ++l) {
        sum[l] = l < kUsed ? sum_[l] : 0.0;
        sum2[l] = l < kUsed ? sum2_[l] : 0.0;
        shift[l] = l < kUsed ? shift_[l] : 0.0;
        x[l] = l < kUsed ? last_[l] : 0.0;
    }
    double rc = ref_cos_, rs = ref_sin_;
    const double sc = step_cos_, ss = step_sin_;
    int64_t count = period_count_;
    const bool window = window_active_;
    for (int i = 0; i < n; ++i) {
        const double *g = gyro + kCh * i;
        if (bad[i]) {
            for (int l = 0; l < kUsed; ++l) x[l] = held_[l];
        } else {
            for (int c = 0; c < kCh; ++c) {
                x[c] = g[c] * rc;
                x[kCh + c] = g[c] * rs;
            }
            for (int l = 0; l < kUsed; ++l) held_[l] = x[l];
        }
        x[6] = x[7] = 0.0;
        for (int s = 0; s < Sections; ++s)
            for (int l = 0; l < kLanes; ++l) {
                const double in = x[l];
                const double out = b0[s] * in + z1[s][l];
                z1[s][l] = b1[s] * in - a1[s] * out + z2[s][l];
                z2[s][l] = b2[s] * in - a2[s] * out;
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
        // One-sample rotation of the reference; exact recomputation every 256 samples keeps
        // the recurrence's rounding from accumulating.
        if ((count & 255) == 0) {
            const double phase =
                setup_->w0 * (phase_offset_ + static_cast<double>(current_start_m_ + count) * setup_->dt);
            rc = std::cos(phase);
            rs = std::sin(phase);
        } else {
            const double c = rc * sc - rs * ss;
            rs = rs * sc + rc * ss;
            rc = c;
        }
    }
    for (int s = 0; s < Sections; ++s)
        for (int l = 0; l < kUsed; ++l) {
            cascade_.z1[s][l] = z1[s][l];
            cascade_.z2[s][l] = z2[s][l];
        }
    for (int l = 0; l < kUsed; ++l) {
        sum_[l] = sum[l];
        sum2_[l] = sum2[l];
        shift_[l] = shift[l];
        last_[l] = x[l];
    }
    ref_cos_ = rc;
    ref_sin_ = rs;
    period_count_ = count;
}

template <int Sections>
void LockIn::run_sections(int n, const double *gyro, const unsigned char *bad) {
    run_body<Sections>(n, gyro, bad);
}

#if GYROCAL_HAVE_AVX2_DISPATCH
// The same body compiled for AVX2: six lanes fill one 4-wide and one 2-wide vector instead of
// three 2-wide ones. Chosen at run time; without it the baseline x86-64 code runs.
template <int Sections>
__attribute__((target("avx2,fma"))) void LockIn::run_sections_avx2(int n, const double *gyro,
                                                               const unsigned char *bad) {
    run_body<Sections>(n, gyro, bad);
}

static bool cpu_has_avx2() {
    static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    return has;
}
#endif

void LockIn::run(int n, const double *gyro, const unsigned char *bad) {
#if GYROCAL_HAVE_AVX2_DISPATCH
    if (cpu_has_avx2()) {
        switch (cascade_.sections) {
        case 1: run_sections_avx2<1>(n, gyro, bad); return;
        case 2: run_sections_avx2<2>(n, gyro, bad); return;
        case 3: run_sections_avx2<3>(n, gyro, bad); return;
        default: run_sections_avx2<4>(n, gyro, bad); return;
        }
    }
#endif
    switch (cascade_.sections) {
    case 1: run_sections<1>(n, gyro, bad); break;
    case 2: run_sections<2>(n, gyro, bad); break;
    case 3: run_sections<3>(n, gyro, bad); break;
    default: run_sections<4>(n, gyro, bad); break;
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

}  // namespace gyrocal
