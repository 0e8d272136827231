// The noise levels (docs/estimators.md, "Method ls", noise): batches of 1, 2, 4, ... 2^23
// periods, each keeping the dither-line rows F = {0, 1} of its A and b (Hann-windowed over
// each period), so the residual projections at f0 can be formed directly (no cancellation)
// when a result is asked for. Fixed storage, allocated at configure().
#pragma once

#include <cstdint>
#include <vector>

#include "internal/estimator_setup.hpp"

namespace gyrocal {

// A level is only ever chosen while it has 8 to 15 complete batches (the next level has
// fewer than 8), so each keeps at most 16 batches.
constexpr int kNoiseLevels = 24;
constexpr int kBatchesKept = 16;

struct SolveWorkspace;

class NoiseLevels {
public:
    struct Level {
        int64_t periods_in_part = 0;
        double a_part[2][kMaxRegressors];
        double a2_part[2][2];
        double b_part[kMaxSeries][2];
        int64_t batches = 0;        // complete batches so far
        std::vector<double> a_kept; // kBatchesKept x 2 x P: h-windowed F rows of A
        std::vector<double> a2_kept; // kBatchesKept x 2 x 2: h^2-windowed [F,F]
        std::vector<double> b_kept; // kBatchesKept x n_series x 2: h-windowed F rows of b
    };

    // need_noise = false: no batches are kept (the paper method).
    void configure(int P, int n_series, bool need_noise);
    void reset();
    // One complete period's F rows: a[2][P] and a2[2][2] of A, b[n_series][2] of b.
    void add_period(const double (*a)[kMaxRegressors], const double (*a2)[2], const double (*b)[2]);

    // The solve's last step: sigma2[k] per series from the chosen level's batches, given the
    // coefficients ws.xs, A_w^-1 (ws.ainv), the covariance (ws.cov) and the taper rows of the
    // R ramp periods at each end of the K periods. Returns the batch length in periods.
    int sigma2(const SolveWorkspace &ws, int R, int64_t K, double *sigma2) const;

private:
    friend class RegressionState;  // the saved state (regression_state.cpp)
    int P_ = 0;
    int n_series_ = 0;
    bool need_noise_ = true;
    Level levels_[kNoiseLevels];
};

}  // namespace gyrocal
