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
