// The normals (docs/estimators.md, "Method ls"): the regression's normal equations summed over
// the complete periods, A = sum_k T_k A_loc T_k^T and b = sum_k T_k sum_j r_loc_j y_j, formed
// once per period from the local table of its length (block_regressors.hpp) and its map
// (period_map.hpp), and each period's Hann-windowed dither-line rows for the noise levels.
// Fixed storage; no allocation.
#pragma once

#include <cstdint>

#include "internal/block_regressors.hpp"
#include "internal/estimator_setup.hpp"
#include "internal/noise_levels.hpp"
#include "internal/period_clock.hpp"
#include "internal/period_map.hpp"
#include "internal/taper_store.hpp"

namespace gyrocal {

class PeriodNormals {
public:
    void configure(const EstimatorSetup &setup, BlockRegressors &regressors, const PeriodMaps &maps,
                   int n_series, bool need_noise);
    void reset();

    // The clock's current period begins.
    void start_period(const PeriodClock &clock);
    // A block of the current period was kept with L samples / was dropped.
    void block_kept(int L) { period_samples_ += L; }
    void block_dropped() { ++period_dropped_; }
    // The clock's current period is complete: its blocks' means are in `blocks`. Adds its A
    // and b to the sums, and (with the noise) its F rows to `noise`.
    void close_period(const PeriodClock &clock, const PeriodStore &blocks, NoiseLevels &noise);

    int64_t periods() const { return periods_; }
    int64_t samples_committed() const { return samples_committed_; }
    // P x P, block upper triangle (the rest unused); b per series.
    const double *a() const { return a_; }
    const double *b(int series) const { return b_[series]; }

private:
    friend class RegressionState;  // the saved state (regression_state.cpp)
    void downdate_dropped(const PeriodClock &clock, const PeriodStore &blocks);
    void commit() {
        samples_committed_ += period_samples_;
        ++periods_;
    }

    const EstimatorSetup *setup_ = nullptr;
    BlockRegressors *regressors_ = nullptr;
    const PeriodMaps *maps_ = nullptr;
    int n_series_ = 0;
    bool need_noise_ = true;
    int P_ = 0;

    const BlockRegressors::LocalNormal *local_cur_ = nullptr;  // the current period's
    // T_k of the current period: exact (polar) every kMapAnchor periods, in between the
    // previous period's phasors times the step over its length. It depends only on the period
    // index, never on the push chunking.
    static constexpr int kMapAnchor = 16;
    PeriodMap map_cur_;
    double step_c_[kMaxFrequencies], step_s_[kMaxFrequencies];

    // Current period (its A goes straight into a_ when it completes).
    // The period's dither-line rows with a Hann window h over the period, for the noise
    // batches: their projections must not see far-off lines through rectangular sidelobes.
    double ah_period_[2][kMaxRegressors];
    double ah2_period_[2][2];
    int64_t period_samples_ = 0;
    int period_dropped_ = 0;      // dropped blocks in the current period
    // close_period's scratch: T_k A_loc (block upper triangle).
    alignas(64) double scratch_[kMaxRegressors * kMaxRegressors];

    // Complete periods.
    int64_t periods_ = 0;
    int64_t samples_committed_ = 0;
    alignas(64) double a_[kMaxRegressors * kMaxRegressors];  // P x P, block upper triangle (the rest unused)
    double b_[kMaxSeries][kMaxRegressors];
};

}  // namespace gyrocal
