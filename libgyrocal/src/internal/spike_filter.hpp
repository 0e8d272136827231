// Isolated-spike detector of the estimator's push path (docs/estimators.md, "Spikes").
//
// One bad cell (gx = 1e5, a stray 1.0, 1e308) is finite and below any saturation level, so
// the non-finite/saturation checks let it through, and one such sample moves a coupling by
// thousands of arcsec. Per series (the dither angle and each gyro channel) this tests the
// second difference against the cleaned history,
//     r = x[m] - (2 h[m-1] - h[m-2]),
// which removes the dither and the ship motion (smooth on the sample scale) up to their tiny
// curvature, and flags |r| > T, with T from the previous window of 512 samples:
//     T = max(6 * median over its 16 groups of 32 samples of max |r|, 16 * q),
// q the smallest |r| > 2^-36 |x| accepted so far at the last sample of each group (the
// output quantum of a quantised series; smaller |r| are the rounding of the difference).
// A flagged sample is bad for the whole sample (skipped like a non-finite one); its history
// entry is the prediction 2 h[m-1] - h[m-2], so the next sample is judged against the smooth
// signal and not against the spike. Causal, per sample, so chunking never changes a decision.
#pragma once

#include <cstddef>
#include <cstdint>
#include <limits>

#include "internal/estimator_setup.hpp"
#include "internal/state_io.hpp"

namespace gyrocal {

class SpikeFilter {
public:
    // The scale is the median of the 16 group maxima of a 512-sample window: a maximum
    // measures the tail of |r| (so noise bursts or a coloured noise raise it), the median of
    // 16 varies by ~10 % and ignores up to 7 groups with spikes, and one branch-free sort of
    // 16 slots per 512 samples (the four series side by side) costs ~0.15 ns per sample (a
    // median of every 8th |r| cost ~5 ns and fell to 0.2 sigma in one window of a test signal).
    static constexpr int kWindow = 512;                  // samples per scale window
    static constexpr int kGroup = 32;                    // samples per group maximum
    static constexpr int kEntries = kWindow / kGroup;
    static constexpr int kMinEntries = kEntries / 2;     // fewer: the threshold stays
    static constexpr double kMedianFactor = 6.0;         // ~14 sigma for Gaussian noise
    static constexpr double kQuantumFactor = 16.0;       // |r| of rounding alone is <= 2 q
    static constexpr int kMaxRun = 3;                    // a longer run is a level change
    static constexpr double kRoundingFloor = 0x1p-36;    // ~1.5e-11, 3e4 x the rounding of r
    // "no threshold yet" / "no limit", and the largest finite |r| a group maximum takes
    static constexpr double kInf = std::numeric_limits<double>::infinity();
    static constexpr double kMaxFinite = std::numeric_limits<double>::max();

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

    // push()'s timestamp test of a run: sample j is on the grid when
    // |t[j] - (t_first + double(m0 + j) dt)| <= tol.
    struct TimeGrid {
        const double *t;  // the run's times, contiguous (s)
        double t_first;   // s, time of sample 0 of the record
        int64_t m0;       // the run's first sample, counted from sample 0 of the record
        double dt, tol;   // s
    };
    // Contiguous rows (dither stride 1, rows of exactly n_series - 1 gyro values), AVX2 CPUs:
    // push()'s time and value checks and the spike test in one pass over the common case.
    // Scans, exactly as scan() would, the longest prefix of the `count` samples that are on
    // the time grid, finite, below `limit` and no spike, and returns its length (0 when a
    // history is not warm or the CPU has no AVX2). The caller checks and scans the rest, from
    // the first sample that is not clean, the separate way; bad[] of the prefix is all 0.
    int scan_clean_rows(int count, const TimeGrid &grid, const double *dither, const double *gyro,
                        double limit);

    // Saved state (estimator_state.cpp): every field below but n_series_ (configure's).
    // load() refuses (false, message in r) a state that has not scanned exactly `used`
    // samples or whose counters are out of range.
    void save(StateWriter &w) const;
    bool load(StateReader &r, int64_t used);

private:
    // One sample through the exact rule (any state); advances m_ and closes windows.
    bool step(const double *x, bool sample_bad, double limit);
    // The common case, four series in one AVX2 vector: samples [j, end) of one window while
    // every value is finite, every history warm and every |r| <= T; returns where it stopped.
    int run_avx2(int j, int end, const double *dither, std::ptrdiff_t dither_stride,
                 const double *gyro, std::ptrdiff_t row_stride, std::ptrdiff_t channel_stride,
                 double limit);
    // The same for contiguous input (dither stride 1, rows of exactly NCH values): four
    // samples per step once two samples of the call have passed (their history is then the
    // input itself), single samples around group ends and after a failed group of four.
    // Timed (scan_clean_rows): each sample's time is checked too, and the first sample off
    // the grid ends the call like one that needs the exact step (spike_rows_avx2.cpp).
    // Limited: limit < inf, tested in groups of four (else the spike test covers it).
    template <int NCH, bool Timed, bool Limited>
    int run_rows_avx2(int j, int end, const double *dither, const double *gyro, double limit,
                      const TimeGrid *grid);
    void end_sample();  // advances m_, closes groups and windows
    void close_window();

    // Per series, structure of arrays (lane k = series k), so the AVX2 path loads the state
    // as vectors. Unused lanes stay 0 with an infinite threshold: they never flag.
    alignas(32) double h1_[kMaxSeries];         // cleaned history: value at m-1
    alignas(32) double h2_[kMaxSeries];         // value at m-2
    alignas(32) double threshold_[kMaxSeries];  // T of the current window (+inf: not yet known)
    alignas(32) double quantum_[kMaxSeries];    // smallest |r| > 2^-36 |x| accepted (+inf: none)
    alignas(32) double group_max_[kMaxSeries];  // largest finite |r| of the group (-1: none)
    int warm_[kMaxSeries];                      // valid history entries, 0..2
    int run_[kMaxSeries];                       // consecutive flagged values
    int n_entries_[kMaxSeries];
    double entries_[kMaxSeries][kEntries];
    int n_series_ = 0;
    int64_t m_ = 0;  // samples scanned since reset
};

}  // namespace gyrocal
