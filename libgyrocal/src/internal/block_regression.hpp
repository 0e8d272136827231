// The ls estimator's regression: block sums, per-period normal equations and the sums that
// the uncertainty needs (docs/estimators.md, "Method ls"). Fixed storage, no allocation.
#pragma once

#include <algorithm>
#include <complex>
#include <memory>
#include <cstdint>
#include <vector>

#include "internal/estimator_setup.hpp"
#include "internal/state_io.hpp"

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

    BlockRegression();
    ~BlockRegression();  // out of line: SolveWorkspace is complete only in the .cpp
    BlockRegression(const BlockRegression &) = delete;
    BlockRegression &operator=(const BlockRegression &) = delete;

    // n_series: the dither angle plus the gyro channels that go through the regression.
    // need_noise = false (the paper method, which only reads the dither angle's coefficients):
    // no noise rows or batches are formed, and solve() leaves cov_unit and sigma2 NaN.
    void configure(const EstimatorSetup &setup, int n_series, bool need_noise = true);
    void reset();

    int64_t periods() const { return periods_; }
    int64_t samples_committed() const { return samples_committed_; }
    int block_length() const { return setup_->block_length; }

    // Hot path, batched: the owner continues the block's running sums (read with
    // block_sums(), so the additions happen in sample order whatever the chunking) over
    // `count` more used samples and hands them back here.
    const double *block_sums() const { return block_sum_; }
    inline void add_run(const double *sums, int count, bool bad) {
        for (int s = 0; s < kMaxSeries; ++s) block_sum_[s] = sums[s];  // fixed size: no memcpy call
        block_bad_ |= bad;
        block_count_ += count;
        m_ += count;
    }
    // Samples the current block still needs.
    int64_t block_room() const { return block_end_ - m_; }
    // Samples the current period still needs.
    int64_t period_room() const { return period_end_ - m_; }
    // True when the last add_run() filled the current block: the owner then calls close_block().
    bool block_full() const { return m_ == block_end_; }
    // Closes the block; returns true when that also completed a period. Inline: it runs once
    // per block (every D samples); only a period's end leaves this function.
    inline bool close_block() {
        const int L = block_count_;
        if (L > 0) {
            // Only the block's means are kept here; its regressors are fixed by its place in
            // the period, so b is formed once per period from them (close_period).
            const int j = block_index_;
            double *y = current_.y.data() + static_cast<size_t>(j) * static_cast<size_t>(n_series_);
            if (!block_bad_) {
                const double w = L == full_block_ ? inv_full_block_ : 1.0 / static_cast<double>(L);
                for (int k = 0; k < n_series_; ++k) y[k] = block_sum_[k] * w;
                current_.bad[static_cast<size_t>(j)] = 0;
                period_samples_ += L;
            } else {
                // A dropped block: no data contribution (its means count as 0); its share of
                // the normal matrix and of the noise rows is taken back out when the period
                // completes (a_ holds complete periods only).
                for (int k = 0; k < n_series_; ++k) y[k] = 0.0;
                current_.bad[static_cast<size_t>(j)] = 1;
                ++period_dropped_;
            }
            current_.n_blocks = j + 1;
        }
        ++block_index_;
        block_start_ = block_end_;
        for (int s = 0; s < kMaxSeries; ++s) block_sum_[s] = 0.0;
        block_count_ = 0;
        block_bad_ = false;
        if (block_start_ == period_end_) {
            end_period();
            return true;
        }
        block_end_ = std::min<int64_t>(block_start_ + full_block_, period_end_);
        return false;
    }
    int64_t block_end() const { return block_end_; }
    // The current block, read before close_block(): its first used-sample index, its
    // samples so far and whether one of them was bad.
    int64_t block_start() const { return block_start_; }
    int block_count() const { return block_count_; }
    bool block_bad() const { return block_bad_; }
    int64_t used_samples() const { return m_; }

    // Solves over the complete periods; returns GYROCAL_E_INSUFFICIENT_DATA with a message
    // when K < 2 or the equations are not separable.
    gyrocal_status solve(RegressionSolution &out, ErrorSlot &slot) const;

    // Saved state (estimator_state.cpp, docs/estimators.md "Pickling"): save() writes every
    // mutable field below; load() reads them into a regression configured from the same
    // configuration, re-derives its caches (kernels, local normals, local_cur_) from their
    // saved lengths and refuses (false, message in r) a state this configuration cannot reach.
    void save(StateWriter &w) const;
    bool load(StateReader &r);
    int64_t period_index() const { return period_index_; }
    int64_t period_start() const { return period_start_; }

private:
    // The blocks of one period: only the data side (the regressors follow from the period's
    // start and length, see LocalNormal). Kept for the taper (first and last taper_periods
    // periods); the current period's store is also what close_period forms b from.
    struct PeriodStore {
        int n_blocks = 0;
        int64_t start = 0;          // first used-sample index of the period
        int64_t length = 0;         // its length in samples
        std::vector<double> y;      // n_blocks x n_series block data sums (0 for a dropped block)
        std::vector<unsigned char> bad;  // 1 for a dropped block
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
    // T_k of a period: the phasors at its start and its start in periods.
    struct PeriodMap {
        double uk;
        double c[1 + kMaxHarmonics + kMaxLines], s[1 + kMaxHarmonics + kMaxLines];
    };
    void start_period();
    const Kernel &kernel(int length);
    void block_regressors(const cplx *phase, double ub, int length, double *r);
    void block_regressors(const cplx *phase, double ub, int length, const Kernel &k, double *r) const;
    const LocalNormal &local_normal(int64_t length);
    void fill_local(LocalNormal &c, int64_t length);
    bool load_store(StateReader &r, PeriodStore &p);
    const LocalNormal *find_local(int64_t length) const;
    PeriodMap period_map(int64_t start) const;
    template <bool Accumulate, bool Upper = false>
    void apply_map(const PeriodMap &t, const double *in, double *out, int n, int stride) const;
    void right_map_upper(const PeriodMap &t, const double *in, double *out) const;
    void stored_regressors(const PeriodStore &p, const PeriodMap &t, int j, double *r) const;
    void kernel_sums(int length, Kernel &k) const;
    void end_period();
    void close_period();
    void commit_period();
    void downdate_dropped();

    struct SolveWorkspace;
    std::unique_ptr<SolveWorkspace> ws_;  // solve()'s matrices, allocated by configure()

    const EstimatorSetup *setup_ = nullptr;
    int n_series_ = 0;
    bool need_noise_ = true;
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
    // Everything per period length (a fractional N0 gives two lengths) for a period laid out
    // from tau = 0, u = 0: its normal matrix and noise rows, and each block's regressors, from
    // which every period's b is formed at its close (b_k = T_k sum_j c_j y_j).
    struct LocalNormal {
        int64_t length = -1;
        int n_blocks = 0;
        std::vector<double> a;   // P x P
        std::vector<double> ah;  // 2 x P: Hann-windowed dither-line rows
        double ah2[4] = {0, 0, 0, 0};  // 2 x 2: h^2-windowed [F,F]
        // e^{i w L dt} per frequency: advances T_k over a period of this length.
        double step_c[1 + kMaxHarmonics + kMaxLines], step_s[1 + kMaxHarmonics + kMaxLines];
        // n_blocks x stride: r_loc / L (P values), h r_loc[F] / L (2 values), zero padding.
        std::vector<double> c;
    };
    LocalNormal local_[2];
    int stride_ = 0;                  // of LocalNormal::c: P (+ 2 with the noise rows) rounded up to 4
    const LocalNormal *local_cur_ = nullptr;  // the current period's
    // T_k of the current period: exact (polar) every kMapAnchor periods, in between the
    // previous period's phasors times the step over its length. It depends only on the period
    // index, never on the push chunking.
    static constexpr int kMapAnchor = 16;
    PeriodMap map_cur_;
    double step_c_[1 + kMaxHarmonics + kMaxLines], step_s_[1 + kMaxHarmonics + kMaxLines];
    int local_next_ = 0;
    int64_t period_start_ = 0;    // first used-sample index of the current period
    int64_t period_length_ = 0;   // its length in samples

    // Clock (used-sample indices m from t_start).
    int64_t m_ = 0;
    int64_t period_index_ = 0;
    int64_t period_end_ = 0;
    int64_t block_start_ = 0;
    int64_t block_end_ = 0;

    // Current block.
    int block_index_ = 0;         // within the period: (block_start_ - period_start_) / D
    int full_block_ = 1;          // D
    double inv_full_block_ = 1.0; // 1 / D
    double block_sum_[kMaxSeries] = {0};
    int block_count_ = 0;
    bool block_bad_ = false;

    // Current period (its A goes straight into a_ when it completes).
    // The period's dither-line rows with a Hann window h over the period, for the noise
    // batches: their projections must not see far-off lines through rectangular sidelobes.
    double ah_period_[2][kMaxRegressors];
    double ah2_period_[2][2];
    int64_t period_samples_ = 0;
    int period_dropped_ = 0;      // dropped blocks in the current period
    // close_period's scratch: T_k A_loc (block upper triangle).
    double scratch_[kMaxRegressors * kMaxRegressors];

    // Complete periods.
    int64_t periods_ = 0;
    int64_t samples_committed_ = 0;
    double a_[kMaxRegressors * kMaxRegressors];  // P x P, block upper triangle (the rest unused)
    double b_[kMaxSeries][kMaxRegressors];
    NoiseLevel levels_[kNoiseLevels];

    // Block storage: the current period, and for the taper the first R and a ring of the last R.
    int taper_ = 0;
    PeriodStore current_;
    std::vector<PeriodStore> first_;
    std::vector<PeriodStore> ring_;
    const PeriodStore *stored_period(int64_t k) const;
};

}  // namespace gyrocal
