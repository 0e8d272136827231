// Isolated-spike detector of the estimator's push path (docs/estimators.md, "Spikes").
//
// One bad cell (gx = 1e5, a stray 1.0, 1e308) is finite and below any saturation level, so
// the non-finite/saturation checks let it through, and one such sample moves a coupling by
// thousands of arcsec. Per series (the dither angle and each gyro channel) this tests the
// second difference against the cleaned history,
//     r = x[m] - (2 h[m-1] - h[m-2]),
// which removes the dither and the ship motion (smooth on the sample scale) up to their tiny
// curvature, and flags |r| > T, with T from the previous window of 256 samples:
//     T = max(15 * median |r| (every 8th sample of the window), 16 * q),
// q the smallest |r| > 2^-36 |x| accepted so far (the output quantum of a quantised series;
// smaller |r| are the rounding of the difference itself).
// A flagged sample is bad for the whole sample (skipped like a non-finite one); its history
// entry is the prediction 2 h[m-1] - h[m-2], so the next sample is judged against the smooth
// signal and not against the spike. Causal, per sample, so chunking never changes a decision.
#pragma once

#include <cstddef>
#include <cstdint>

#include "internal/estimator_setup.hpp"

namespace gyrocal {

class SpikeFilter {
public:
    static constexpr int kWindow = 256;                  // samples per scale window
    static constexpr int kEntryStride = 8;               // every 8th sample's |r| is kept
    static constexpr int kEntries = kWindow / kEntryStride;
    static constexpr int kMinEntries = kEntries / 2;     // fewer: the threshold stays
    static constexpr double kMedianFactor = 15.0;        // ~10 sigma for Gaussian noise
    static constexpr double kQuantumFactor = 16.0;       // |r| of rounding alone is <= 2 q
    static constexpr int kMaxRun = 3;                    // a longer run is a level change

    // n_series: the dither angle followed by the gyro channels (<= kMaxSeries).
    void configure(int n_series);
    void reset();

    // Tests `count` used samples, sample j at dither[j * dither_stride] and gyro channel c at
    // gyro[j * row_stride + c * channel_stride]. A value is bad on its own when non-finite or
    // (gyro) |x| >= limit; such a sample is never a spike. With bad != nullptr, bad[j] is set
    // to 1 for every spike (other entries untouched). Returns the number of spike samples.
    int scan(int count, const double *dither, std::ptrdiff_t dither_stride, const double *gyro,
             std::ptrdiff_t row_stride, std::ptrdiff_t channel_stride, double limit,
             unsigned char *bad);

private:
    struct Series {
        double h1, h2;        // cleaned history: value at m-1, m-2
        double threshold;     // T for the current window (+inf: not yet known)
        double quantum;       // smallest |r| > 2^-36 |x| accepted (+inf: none yet)
        int warm;             // valid history entries, 0..2
        int run;              // consecutive flagged samples
        int n_entries;
        double entries[kEntries];
    };
    void close_window();

    Series series_[kMaxSeries];
    int n_series_ = 0;
    int64_t m_ = 0;  // samples scanned since reset
};

}  // namespace gyrocal
