// The matrices the regression's solve works in (regression_solve.cpp, noise_levels.cpp),
// allocated once by configure(): with P up to 69 these are ~40 KB each, ~0.5 MB in all, which
// as locals put result() beyond the stacks that real-time threads are given. Eigen's products
// here are lazy (coefficient-wise, no blocking buffers on the stack either); at P <= 69 and
// once per result that costs well under 1 ms.
#pragma once

#include <Eigen/Cholesky>
#include <Eigen/Core>

#include "internal/estimator_setup.hpp"

namespace gyrocal {

using SolveMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor,
                                  kMaxRegressors, kMaxRegressors>;
using SolveVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxRegressors, 1>;

// Taper corrections (w - 1) h R[F] R^T / L of the noise rows, per ramp period (at most 2 x 8).
struct RampRows {
    double w1[2 * 8][2][kMaxRegressors];
};

struct SolveWorkspace {
    SolveMatrix aw, aw2, ae, ainv, cov, tmp, bw, xs;
    Eigen::LLT<SolveMatrix> llt;
    RampRows rows;
};

}  // namespace gyrocal
