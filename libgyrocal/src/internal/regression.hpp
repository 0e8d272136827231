// The ls estimator's regression (docs/estimators.md, "Method ls"), fed block by block on the
// estimator's period clock by either feeder (push_feeders.hpp): the ls feeder with every
// series, the paper feeder with the dither angle only. It joins the units: the current
// block's sums (here), the block regressors and period maps, the normals, the taper store,
// the noise levels, and the solve (regression_solve.cpp). Fixed storage, no allocation after
// configure().
#pragma once

#include <memory>

#include "internal/block_regressors.hpp"
#include "internal/error.hpp"
#include "internal/estimator_setup.hpp"
#include "internal/noise_levels.hpp"
#include "internal/period_clock.hpp"
#include "internal/period_map.hpp"
#include "internal/period_normals.hpp"
#include "internal/taper_store.hpp"

namespace gyrocal {

// Solution of the regression for every series at one moment.
struct RegressionSolution {
    int64_t periods = 0;
    double ubar = 0.0;
    double x[kMaxSeries][kMaxRegressors];
    double cov_unit[2][2];        // covariance of (p_c, p_s) per unit noise variance
    double sigma2[kMaxSeries];    // white-equivalent per-sample noise variance at f0
    int taper_periods = 0;        // R_eff actually used
    int batch_periods = 0;        // periods per noise batch actually used
};

class Regression {
public:
    Regression();
    ~Regression();  // out of line: SolveWorkspace is complete only in the .cpp files
    Regression(const Regression &) = delete;
    Regression &operator=(const Regression &) = delete;

    // n_series: the dither angle plus the gyro channels that go through the regression.
    // need_noise = false (the paper method, which only reads the dither angle's coefficients):
    // no noise rows or batches are formed, and solve() leaves cov_unit and sigma2 NaN.
    void configure(const EstimatorSetup &setup, int n_series, bool need_noise = true);
    // Empties the sums; the clock has just been reset to used sample 0.
    void reset(const PeriodClock &clock);

    int64_t periods() const { return normals_.periods(); }
    int64_t samples_committed() const { return normals_.samples_committed(); }

    // Hot path, batched: the feeder continues the block's running sums (read with
    // block_sums(), so the additions happen in sample order whatever the chunking) over
    // `count` more used samples and hands them back here; the clock moves on with them.
    const double *block_sums() const { return block_sum_; }
    bool block_bad() const { return block_bad_; }
    inline void add_run(PeriodClock &clock, const double *sums, int count, bool bad) {
        for (int s = 0; s < kMaxSeries; ++s) block_sum_[s] = sums[s];  // fixed size: no memcpy call
        block_bad_ |= bad;
        clock.advance(count);
    }
    // Closes the clock's (full) block; returns true when that also completed a period.
    // Inline: it runs once per block (every D samples); only a period's end leaves it.
    inline bool close_block(PeriodClock &clock) {
        const int L = clock.block_count();
        if (L > 0) {
            // Only the block's means are kept here; its regressors are fixed by its place in
            // the period, so b is formed once per period from them (the normals).
            const int j = clock.block_index();
            PeriodStore &blocks = taper_.current();
            double *y = blocks.y.data() + static_cast<size_t>(j) * static_cast<size_t>(n_series_);
            if (!block_bad_) {
                const double w = L == full_block_ ? inv_full_block_ : 1.0 / static_cast<double>(L);
                for (int k = 0; k < n_series_; ++k) y[k] = block_sum_[k] * w;
                blocks.bad[static_cast<size_t>(j)] = 0;
                normals_.block_kept(L);
            } else {
                // A dropped block: no data contribution (its means count as 0); its share of
                // the normal matrix and of the noise rows is taken back out when the period
                // completes (the normals hold complete periods only).
                for (int k = 0; k < n_series_; ++k) y[k] = 0.0;
                blocks.bad[static_cast<size_t>(j)] = 1;
                normals_.block_dropped();
            }
            blocks.n_blocks = j + 1;
        }
        for (int s = 0; s < kMaxSeries; ++s) block_sum_[s] = 0.0;
        block_bad_ = false;
        if (clock.next_block()) {
            end_period(clock);
            return true;
        }
        return false;
    }

    // Solves over the complete periods; returns GYROCAL_E_INSUFFICIENT_DATA with a message
    // when K < 2 or the equations are not separable (regression_solve.cpp).
    gyrocal_status solve(RegressionSolution &out, ErrorSlot &slot) const;

private:
    friend class RegressionState;  // the saved state (regression_state.cpp)
    void start_period(const PeriodClock &clock);
    void end_period(PeriodClock &clock);

    const EstimatorSetup *setup_ = nullptr;
    int n_series_ = 0;
    bool need_noise_ = true;
    int full_block_ = 1;          // D
    double inv_full_block_ = 1.0; // 1 / D
    // Current block.
    double block_sum_[kMaxSeries] = {0};
    bool block_bad_ = false;

    BlockRegressors regressors_;
    PeriodMaps maps_;
    PeriodNormals normals_;
    TaperStore taper_;
    NoiseLevels noise_;
    std::unique_ptr<SolveWorkspace> ws_;  // solve()'s matrices, allocated by configure()
};

}  // namespace gyrocal
