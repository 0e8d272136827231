// Validation of an estimator configuration and the quantities derived from it (regressor
// layout, block length, disturbance lines), exactly as docs/estimators.md defines them.
#pragma once

#include <cstdint>

#include "gyrocal/gyrocal.h"
#include "internal/error.hpp"

namespace gyrocal {

constexpr int kMaxSeries = GYROCAL_MAX_CHANNELS + 1;  // the dither angle is series 0
constexpr int kMaxLines = GYROCAL_MAX_DISTURBANCES * 7;  // sidebands -3..3
constexpr int kMaxHarmonics = 4;
constexpr int kMaxBlocksPerPeriod = 50000;
constexpr int kMaxRegressors = 4 + 2 * (kMaxHarmonics - 1) + 3 + 2 * kMaxLines;  // 69

// Everything the estimator derives once at create time.
struct EstimatorSetup {
    gyrocal_estimator_config cfg;  // with defaults resolved
    double dt = 0.0;               // s
    double w0 = 0.0;               // rad/s
    double samples_per_period = 0.0;  // N0 = fs T0 (may be fractional)
    int64_t settle_samples = 0;       // n_s
    int64_t lpf_settle_samples = 0;   // paper: samples after t_start before the read-out
    // ls regressor layout: [cos1 sin1 u*cos1 u*sin1] [cos_h sin_h]... [1 u u^2]... [cos_l sin_l]...
    int n_harmonic_pairs = 0;     // H - 1
    int n_poly = 0;               // drift_order + 1
    int n_lines = 0;
    double line_hz[kMaxLines] = {0};
    int n_regressors = 0;         // P
    int poly_offset = 0;          // index of the constant regressor
    int block_length = 0;         // D samples
    bool sea = false;             // ls at sea: kinematic regressors and/or the line search
};

// Fills setup from cfg or returns an error status with a message naming the bad field.
gyrocal_status make_setup(const gyrocal_estimator_config &cfg, EstimatorSetup &setup,
                          ErrorSlot &slot);

// Round half away from zero, as the doc's period boundaries use.
inline int64_t round_half_away(double x) {
    return static_cast<int64_t>(x < 0.0 ? x - 0.5 : x + 0.5);
}

}  // namespace gyrocal
