// The noise batches (noise_levels.hpp): filled once per period, read by the solve's last step.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "internal/noise_levels.hpp"
#include "internal/solve_workspace.hpp"

namespace gyrocal {

namespace {

// The two dither-line rows (F) of a batch: 2 x P and 2 x n_series, sized to fit.
using Rows2 = Eigen::Matrix<double, 2, Eigen::Dynamic, Eigen::RowMajor, 2, kMaxRegressors>;
using Rows2Series = Eigen::Matrix<double, 2, Eigen::Dynamic, Eigen::RowMajor, 2, kMaxSeries>;

}  // namespace

void NoiseLevels::configure(int P, int n_series, bool need_noise) {
    P_ = P;
    n_series_ = n_series;
    need_noise_ = need_noise;
    for (auto &level : levels_) {
        if (!need_noise_) {
            level.a_kept.clear();
            level.a2_kept.clear();
            level.b_kept.clear();
            continue;
        }
        level.a_kept.assign(static_cast<size_t>(kBatchesKept * 2 * P_), 0.0);
        level.a2_kept.assign(static_cast<size_t>(kBatchesKept * 4), 0.0);
        level.b_kept.assign(static_cast<size_t>(kBatchesKept * n_series_ * 2), 0.0);
    }
}

void NoiseLevels::reset() {
    for (auto &level : levels_) {
        level.periods_in_part = 0;
        level.batches = 0;
        std::memset(level.a_part, 0, sizeof level.a_part);
        std::memset(level.a2_part, 0, sizeof level.a2_part);
        std::memset(level.b_part, 0, sizeof level.b_part);
    }
}

// Level 0 takes each period's F rows of A and b; every batch a level completes (2^level
// periods) feeds the level above, which completes after two, so a period touches about two
// levels. A level keeps its completed batches while it can still be chosen (fewer than 16).
void NoiseLevels::add_period(const double (*a_in)[kMaxRegressors], const double (*a2_in)[2],
                             const double (*b_in)[2]) {
    const int P = P_;
    double carry_a[2][kMaxRegressors], carry_a2[2][2], carry_b[kMaxSeries][2];
    std::memcpy(carry_a, a_in, sizeof carry_a);
    std::memcpy(carry_a2, a2_in, sizeof carry_a2);
    for (int k = 0; k < n_series_; ++k)
        for (int f = 0; f < 2; ++f) carry_b[k][f] = b_in[k][f];
    for (int l = 0; l < kNoiseLevels; ++l) {
        Level &level = levels_[l];
        for (int f = 0; f < 2; ++f) {
            for (int i = 0; i < P; ++i) level.a_part[f][i] += carry_a[f][i];
            level.a2_part[f][0] += carry_a2[f][0];
            level.a2_part[f][1] += carry_a2[f][1];
        }
        for (int k = 0; k < n_series_; ++k)
            for (int f = 0; f < 2; ++f) level.b_part[k][f] += carry_b[k][f];
        level.periods_in_part += l == 0 ? 1 : int64_t{1} << (l - 1);
        if (level.periods_in_part < (int64_t{1} << l)) break;
        if (level.batches < kBatchesKept) {
            const size_t j = static_cast<size_t>(level.batches);
            double *a = level.a_kept.data() + j * static_cast<size_t>(2 * P);
            for (int f = 0; f < 2; ++f)
                for (int i = 0; i < P; ++i) a[f * P + i] = level.a_part[f][i];
            double *a2 = level.a2_kept.data() + j * 4;
            for (int f = 0; f < 2; ++f)
                for (int g = 0; g < 2; ++g) a2[2 * f + g] = level.a2_part[f][g];
            double *b = level.b_kept.data() + j * static_cast<size_t>(2 * n_series_);
            for (int k = 0; k < n_series_; ++k)
                for (int f = 0; f < 2; ++f) b[2 * k + f] = level.b_part[k][f];
        }
        ++level.batches;
        level.periods_in_part = 0;
        std::memcpy(carry_a, level.a_part, sizeof carry_a);
        std::memcpy(carry_a2, level.a2_part, sizeof carry_a2);
        std::memcpy(carry_b, level.b_part, sizeof carry_b);
        std::memset(level.a_part, 0, sizeof level.a_part);
        std::memset(level.a2_part, 0, sizeof level.a2_part);
        std::memset(level.b_part, 0, sizeof level.b_part);
    }
}

// The longest batches that still number at least 8 resolve the residual spectrum closest to
// the dither line (a batch of B periods sees a band of +-1/(B T0) around it).
int NoiseLevels::sigma2(const SolveWorkspace &ws, int R, int64_t K, double *sigma2) const {
    const int P = P_;
    int chosen = 0;
    for (int l = kNoiseLevels - 1; l > 0; --l)
        if (levels_[l].batches >= 8) {
            chosen = l;
            break;
        }
    const Level &level = levels_[chosen];
    const int nb = static_cast<int>(std::min<int64_t>(level.batches, kBatchesKept));
    const SolveMatrix &ainv = ws.ainv, &cov = ws.cov, &xs = ws.xs;
    // For batch j, with the taper: aw = A_b^w[F,:], aw2 = A_b^{w^2}[F,:], bw = b_b^w[F].
    //   z_b = bw - aw x,   E |z_b|^2 / sigma^2 = tr aw2[F,F] - 2 tr(aw A_w^-1 aw2^T) + tr(aw cov aw^T).
    double expected_unit = 0.0;
    double z[kMaxSeries] = {0.0, 0.0, 0.0, 0.0};
    for (int j = 0; j < nb; ++j) {
        const double *a = level.a_kept.data() + static_cast<size_t>(j) * static_cast<size_t>(2 * P);
        const double *a2 = level.a2_kept.data() + static_cast<size_t>(j) * 4;
        const double *bk = level.b_kept.data() + static_cast<size_t>(j) * static_cast<size_t>(2 * n_series_);
        // row_h = A_b^h[F,:] (Hann over each period), row_hw the same with the taper as well.
        Rows2 row_h(2, P), row_hw(2, P);
        Rows2Series bh(2, n_series_);
        for (int f = 0; f < 2; ++f) {
            for (int i = 0; i < P; ++i) row_h(f, i) = row_hw(f, i) = a[f * P + i];
            for (int k = 0; k < n_series_; ++k) bh(f, k) = bk[2 * k + f];
        }
        for (int64_t k = static_cast<int64_t>(j) << chosen; k < (static_cast<int64_t>(j + 1) << chosen); ++k) {
            if (R == 0 || (k >= R && k < K - R)) continue;
            const int slot_index = k < R ? static_cast<int>(k) : static_cast<int>(R + (k - (K - R)));
            for (int f = 0; f < 2; ++f)
                for (int i = 0; i < P; ++i) row_hw(f, i) += ws.rows.w1[slot_index][f][i];
        }
        // z_b = b_b^h - A_b^h x; E|z_b|^2/sigma^2 = tr A_b^{h^2}[F,F] - 2 tr(A^h A_w^-1 A^{hw}^T) + tr(A^h cov A^h^T)
        expected_unit += a2[0] + a2[3] - 2.0 * (row_h.lazyProduct(ainv).lazyProduct(row_hw.transpose())).trace() +
                         (row_h.lazyProduct(cov).lazyProduct(row_h.transpose())).trace();
        const Rows2Series resid = bh - row_h.lazyProduct(xs);
        for (int k = 0; k < n_series_; ++k) z[k] += resid.col(k).squaredNorm();
    }
    for (int k = 0; k < n_series_; ++k) sigma2[k] = expected_unit > 0.0 ? z[k] / expected_unit : NAN;
    return 1 << chosen;
}

}  // namespace gyrocal
