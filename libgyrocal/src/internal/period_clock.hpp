// The estimator's one period clock: where, in used-sample indices m (counted from t_start),
// each block of D samples and each dither period begins and ends (docs/estimators.md,
// "Method ls"). Period k covers [round(k N0), round((k + 1) N0)); its blocks are D samples,
// the last one shorter where the period ends. Both feeders (ls and paper) advance it, the
// regression and the lock-in read their boundaries from it. It depends only on how many
// samples were used, never on the push chunking.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "internal/estimator_setup.hpp"

namespace gyrocal {

class PeriodClock {
public:
    void configure(const EstimatorSetup &setup) {
        n0_ = setup.samples_per_period;
        full_block_ = setup.block_length;
        max_period_ = static_cast<int64_t>(std::ceil(n0_)) + 1;
        reset();
    }
    // Back to used sample 0, the start of period 0.
    void reset() {
        m_ = 0;
        period_index_ = 0;
        period_end_ = 0;
        start_period();
    }

    int64_t used_samples() const { return m_; }
    int64_t period_index() const { return period_index_; }
    int64_t period_start() const { return period_start_; }
    int64_t period_length() const { return period_length_; }
    int64_t period_end() const { return period_end_; }
    int block_length() const { return full_block_; }
    // The current block: its place in the period, its first used sample, its end and the
    // samples it has so far.
    int block_index() const { return block_index_; }
    int64_t block_start() const { return block_start_; }
    int64_t block_end() const { return block_end_; }
    int block_count() const { return block_count_; }
    // Samples the current block / period still needs.
    int64_t block_room() const { return block_end_ - m_; }
    int64_t period_room() const { return period_end_ - m_; }
    bool block_full() const { return m_ == block_end_; }

    // `count` more used samples in the current block (never past its end).
    void advance(int count) {
        block_count_ += count;
        m_ += count;
    }
    // Moves past the current (full) block; true when that block ended its period, and the
    // owner then closes the period and calls next_period().
    bool next_block() {
        ++block_index_;
        block_start_ = block_end_;
        block_count_ = 0;
        if (block_start_ == period_end_) return true;
        block_end_ = std::min<int64_t>(block_start_ + full_block_, period_end_);
        return false;
    }
    void next_period() {
        ++period_index_;
        start_period();
    }

    // For a loaded state: nullptr when every field lies on the grid this configuration
    // gives for its period number, else what is wrong (static text). periods: the complete
    // periods the regression counted. Checked before any index is used.
    const char *check(int64_t periods, int max_blocks) const;

private:
    friend class RegressionState;  // the saved state (regression_state.cpp)
    void start_period() {
        block_start_ = m_;
        period_end_ = round_half_away(static_cast<double>(period_index_ + 1) * n0_);
        block_end_ = std::min<int64_t>(block_start_ + full_block_, period_end_);
        period_start_ = m_;
        period_length_ = period_end_ - m_;
        block_index_ = 0;
        block_count_ = 0;
    }

    double n0_ = 1.0;           // N0 = fs T0, samples per period (may be fractional)
    int full_block_ = 1;        // D
    int64_t max_period_ = 1;    // the longest period, samples
    int64_t m_ = 0;             // used samples so far
    int64_t period_index_ = 0;  // k of the current period
    int64_t period_start_ = 0;
    int64_t period_length_ = 0;
    int64_t period_end_ = 0;
    int64_t block_start_ = 0;
    int64_t block_end_ = 0;
    int block_index_ = 0;       // within the period: (block_start_ - period_start_) / D
    int block_count_ = 0;       // samples of the current block so far
};

}  // namespace gyrocal
