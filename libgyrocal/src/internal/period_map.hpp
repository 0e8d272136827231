// T_k, the map of a period (docs/estimators.md, "Method ls"): every regressor of the period
// starting at used sample s_k is a fixed linear map of the same regressor laid out from
// tau = 0 (phasor rotations by w tau_k, and u -> u_k + u for the ramp and polynomial terms).
// The normals map each period's local table with it; the solve maps the stored taper periods.
#pragma once

#include <cstdint>

#include "internal/block_regressors.hpp"
#include "internal/estimator_setup.hpp"

namespace gyrocal {

// T_k of a period: the phasors at its start and its start in periods.
struct PeriodMap {
    double uk;
    double c[kMaxFrequencies], s[kMaxFrequencies];
};

class PeriodMaps {
public:
    void configure(const EstimatorSetup &setup, const BlockRegressors &regressors) {
        setup_ = &setup;
        regressors_ = &regressors;
    }
    // T_k of the period starting at used sample `start`, exact (polar).
    PeriodMap map(int64_t start) const;
    // out_i (+)= sum_m T[i][m] in_m, where element i is the row of n values at in + i * stride
    // (n = 1, stride = 1: a vector). Upper: only the block upper triangle of a P x P matrix.
    template <bool Accumulate, bool Upper = false>
    void apply(const PeriodMap &t, const double *in, double *out, int n, int stride) const;
    // out_i[q] += (in_i T^T)[q] for every row i of the P x P matrix `in`, block upper
    // triangle only.
    void right_upper(const PeriodMap &t, const double *in, double *out) const;

private:
    const EstimatorSetup *setup_ = nullptr;
    const BlockRegressors *regressors_ = nullptr;
};

}  // namespace gyrocal
