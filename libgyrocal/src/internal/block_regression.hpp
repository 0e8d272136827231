// The ls estimator's regression: block sums, per-period normal equations and the sums that
// the uncertainty needs (docs/estimators.md, "Method ls"). Fixed storage, no allocation.
#pragma once

#include <complex>
#include <cstdint>
#include <vector>

#include "internal/estimator_setup.hpp"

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

// Noise batches of 1, 2, 4, ... 2^23 periods. A level is only ever chosen while it has 8 to 15
// complete batches (the next level has fewer than 8), so each keeps at most 16 batches.
constexpr int kNoiseLevels = 24;
constexpr int kBatchesKept = 16;

class BlockRegression {
public:
    using cplx = std::complex<double>;

    // n_series: the dither angle plus the gyro channels that go through the regression.
    void configure(const EstimatorSetup &setup, int n_series);
    void reset();

    int64_t periods() const { return periods_; }
    int64_t samples_committed() const { return samples_committed_; }
    int block_length() const { return setup_->block_length; }

    // Hot path, batched: the owner continues the block's running sums (read with
    // block_sums(), so the additions happen in sample order whatever the chunking) over
    // `count` more used samples and hands them back here.
    const double *block_sums() const { return block_sum_; }
    inline void add_run(const double *sums, int count, bool bad) {
        for (int s = 0; s < n_series_; ++s) block_sum_[s] = sums[s];
        block_bad_ |= bad;
        block_count_ += count;
        m_ += count;
    }
    // Samples the current block still needs.
    int64_t block_room() const { return block_end_ - m_; }
    // True when the last add_run() filled the current block: the owner then calls close_block().
    bool block_full() const { return m_ == block_end_; }
    // Closes the block; returns true when that also completed a period.
    bool close_block();
    int64_t block_end() const { return block_end_; }
    int64_t used_samples() const { return m_; }

    // Solves over the complete periods; returns GYROCAL_E_INSUFFICIENT_DATA with a message
    // when K < 2 or the equations are not separable.
    gyrocal_status solve(RegressionSolution &out, ErrorSlot &slot) const;

private:
    // The blocks of one period, kept for the taper (first and last taper_periods periods).
    struct PeriodStore {
        int n_blocks = 0;
        std::vector<double> r;      // n_blocks x P block regressor sums
        std::vector<double> y;      // n_blocks x n_series block data sums
        std::vector<double> len;    // samples per block
        std::vector<double> start;  // first used-sample index of each block
    };
    // Batches of 2^level periods for the noise estimate: the dither-line rows F = {0, 1} of
    // each batch's A and b, kept so the residual projections can be formed directly (no
    // cancellation) when a result is asked for.
    struct NoiseLevel {
        int64_t periods_in_part = 0;
        double a_part[2][kMaxRegressors];
        double a2_part[2][2];
        double b_part[kMaxSeries][2];
        int64_t batches = 0;        // complete batches so far
        std::vector<double> a_kept; // kBatchesKept x 2 x P: h-windowed F rows of A
        std::vector<double> a2_kept; // kBatchesKept x 2 x 2: h^2-windowed [F,F]
        std::vector<double> b_kept; // kBatchesKept x n_series x 2: h-windowed F rows of b
    };

    struct Kernel;
    struct LocalNormal;
    void start_period();
    const Kernel &kernel(int length);
    void block_regressors(const cplx *phase, double ub, int length, double *r);
    const LocalNormal &local_normal(int64_t length);
    void close_period();

    const EstimatorSetup *setup_ = nullptr;
    int n_series_ = 0;
    int P_ = 0;
    int n_freq_ = 0;                 // f0, 2f0..Hf0, then the lines
    double omega_[1 + kMaxHarmonics + kMaxLines] = {0};

    // Sums over a block of length L of e^{i w m dt} (per frequency) and of m e^{i w0 m dt},
    // cached for the full length and for up to two other (end-of-period) lengths.
    struct Kernel {
        int length = -1;
        cplx g[1 + kMaxHarmonics + kMaxLines];
        cplx g_ramp;
    };
    Kernel kernels_[3];
    // Normal matrices of a whole period laid out from tau = 0, per period length.
    struct LocalNormal {
        int64_t length = -1;
        std::vector<double> a;   // P x P
        std::vector<double> ah;  // 2 x P: Hann-windowed dither-line rows
        double ah2[4] = {0, 0, 0, 0};  // 2 x 2: h^2-windowed [F,F]
    };
    LocalNormal local_[3];
    // Hann weights of the blocks of a period, per period length (two lengths at most).
    struct WindowTable {
        int64_t length = -1;
        std::vector<double> h;
    };
    WindowTable windows_[2];
    const double *window_ = nullptr;  // the current period's table
    int local_next_ = 0;
    int64_t period_start_ = 0;    // first used-sample index of the current period
    int64_t period_length_ = 0;   // its length in samples
    cplx period_phase_[1 + kMaxHarmonics + kMaxLines];  // e^{i w tau} at its start
    cplx full_step_[1 + kMaxHarmonics + kMaxLines];  // e^{i w D dt}

    // Clock (used-sample indices m from t_start).
    int64_t m_ = 0;
    int64_t period_index_ = 0;
    int64_t period_end_ = 0;
    int64_t block_start_ = 0;
    int64_t block_end_ = 0;
    cplx phase_[1 + kMaxHarmonics + kMaxLines];  // e^{i w tau} at the block start

    // Current block.
    double block_sum_[kMaxSeries] = {0};
    int block_count_ = 0;
    bool block_bad_ = false;

    // Current period.
    double a_period_[kMaxRegressors * kMaxRegressors];
    // The period's dither-line rows with a Hann window h over the period, for the noise
    // batches: their projections must not see far-off lines through rectangular sidelobes.
    double ah_period_[2][kMaxRegressors];
    double ah2_period_[2][2];
    double bh_period_[kMaxSeries][2];
    double b_period_[kMaxSeries][kMaxRegressors];
    int64_t period_samples_ = 0;

    // Complete periods.
    int64_t periods_ = 0;
    int64_t samples_committed_ = 0;
    double a_[kMaxRegressors * kMaxRegressors];
    double b_[kMaxSeries][kMaxRegressors];
    NoiseLevel levels_[kNoiseLevels];

    // Taper storage: the current period, the first R periods, a ring of the last R.
    int taper_ = 0;
    PeriodStore current_;
    std::vector<PeriodStore> first_;
    std::vector<PeriodStore> ring_;
    const PeriodStore *stored_period(int64_t k) const;
};

}  // namespace gyrocal
