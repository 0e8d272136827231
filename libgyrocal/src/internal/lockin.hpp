// The paper's lock-in (docs/estimators.md, "Method paper"): mix with the nominal reference,
// Butterworth low-pass, average the output over whole periods after the filter has settled.
#pragma once

#include <cstdint>

#include "internal/estimator_setup.hpp"
#include "internal/sos_cascade.hpp"

namespace gyrocal {

constexpr int kLockInLanes = 2 * GYROCAL_MAX_CHANNELS;  // in-phase and quadrature per channel

class LockIn {
public:
    void configure(const EstimatorSetup &setup);
    void reset();

    // Hot path: one used sample's gyro channels.
    inline void add(const double *gyro, bool bad) {
        double x[kLockInLanes];
        if (bad) {
            for (int l = 0; l < kLockInLanes; ++l) x[l] = held_[l];
        } else {
            for (int c = 0; c < GYROCAL_MAX_CHANNELS; ++c) {
                x[c] = gyro[c] * ref_cos_;
                x[GYROCAL_MAX_CHANNELS + c] = gyro[c] * ref_sin_;
            }
            for (int l = 0; l < kLockInLanes; ++l) held_[l] = x[l];
        }
        cascade_.step(x);
        for (int l = 0; l < kLockInLanes; ++l) last_[l] = x[l];
        if (window_active_) {
            if (period_count_ == 0)
                for (int l = 0; l < kLockInLanes; ++l) shift_[l] = x[l];
            for (int l = 0; l < kLockInLanes; ++l) {
                const double d = x[l] - shift_[l];
                sum_[l] += d;
                sum2_[l] += d * d;
            }
        }
        ++period_count_;
        // The reference rotates by one sample; every 64 samples it is recomputed exactly so
        // the recurrence's rounding never accumulates (the filter amplifies nothing, but a
        // tiny coupling riding on a large disturbance would feel it).
        if ((period_count_ & 63) == 0) {
            anchor_reference(current_start_m_ + period_count_, current_start_m_);
        } else {
            const double c = ref_cos_ * step_cos_ - ref_sin_ * step_sin_;
            ref_sin_ = ref_sin_ * step_cos_ + ref_cos_ * step_sin_;
            ref_cos_ = c;
        }
    }

    // The owner calls this when a period ends; next_start_m is the first used-sample index of
    // the next period and next_index that period's number.
    void close_period(int64_t next_index, int64_t next_start_m);
    // t_start - t_d (s): the reference phase at t_start is w0 times this; known once the
    // first sample has come.
    void set_phase_offset(double offset_s);

    struct Reading {
        bool settled = false;
        int64_t samples = 0;          // samples in the read-out window
        double mean[kLockInLanes];    // w1 per lane (or the latest output if not settled)
        double stdev[kLockInLanes];   // sample standard deviation of the output in the window
    };
    void read(Reading &out) const;

private:
    // Sets the reference to sample m exactly; period_start_m is the current period's start.
    void anchor_reference(int64_t m, int64_t period_start_m);

    const EstimatorSetup *setup_ = nullptr;
    SosCascade<kLockInLanes> cascade_;
    int64_t window_first_period_ = 0;  // k_e
    double phase_offset_ = 0.0;        // t_start - t_d, s
    int64_t current_start_m_ = 0;      // first used-sample index of the current period
    double step_cos_ = 1.0, step_sin_ = 0.0;
    double ref_cos_ = 1.0, ref_sin_ = 0.0;
    double held_[kLockInLanes];
    double last_[kLockInLanes];
    // Current period's window sums, shifted by the period's first output for accuracy.
    bool window_active_ = false;
    int64_t period_count_ = 0;
    double shift_[kLockInLanes];
    double sum_[kLockInLanes];
    double sum2_[kLockInLanes];
    // Window so far: count, mean and sum of squared deviations (combined period by period).
    int64_t window_count_ = 0;
    double window_mean_[kLockInLanes];
    double window_m2_[kLockInLanes];
};

}  // namespace gyrocal
