// The regression's solve (docs/estimators.md, "Method ls"), in named steps:
//   1. normal_equations: the committed (unweighted) sums into the workspace;
//   2. taper: the blocks of the first and last R periods corrected by (w - 1) and (w^2 - 1)
//      for the raised-cosine ramps, and the ramp periods' noise rows;
//   3. factor: equilibrate (S A S) and Cholesky;
//   4. coefficients: x = S (S A S)^-1 S b per series;
//   5. covariance: A_w^-1 A^{w^2} A_w^-1 and its (p_c, p_s) part at the record's centre;
//   6. noise: sigma^2 from the noise levels' batches (NoiseLevels::sigma2).
// Everything lives in the workspace allocated at configure(): nothing is allocated here.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "internal/regression.hpp"
#include "internal/solve_workspace.hpp"

namespace gyrocal {

namespace {

// The regressors of block j of a stored period: T_k of its local ones, or (should its length's
// table have been replaced) computed directly.
void stored_regressors(const EstimatorSetup &s, const BlockRegressors &regressors, const PeriodMaps &maps,
                       const PeriodStore &p, const PeriodMap &t, int j, double *r) {
    const int D = s.block_length;
    const int64_t offset = static_cast<int64_t>(j) * D;
    if (const BlockRegressors::LocalNormal *loc = regressors.find_local(p.length)) {
        maps.apply<false>(t, loc->c.data() + static_cast<size_t>(j) * static_cast<size_t>(regressors.stride()), r, 1, 1);
        return;
    }
    const int L = static_cast<int>(std::min<int64_t>(D, p.length - offset));
    BlockRegressors::Kernel k;
    regressors.kernel_sums(L, k);
    BlockRegressors::cplx phase[kMaxFrequencies];
    const int64_t start = p.start + offset;
    regressors.phases(start, phase);
    regressors.block_regressors(phase, static_cast<double>(start) / s.samples_per_period, L, k, r);
}

// Step 1: aw = aw2 = A (mirrored from its block upper triangle), bw = b.
void normal_equations(const PeriodNormals &normals, int P, int n_series, SolveWorkspace &ws) {
    const double *a = normals.a();
    ws.aw.resize(P, P);
    ws.aw2.resize(P, P);
    for (int i = 0; i < P; ++i)
        for (int j = 0; j < P; ++j) ws.aw(i, j) = ws.aw2(i, j) = a[i <= j ? i * P + j : j * P + i];
    ws.bw.resize(P, n_series);
    for (int k = 0; k < n_series; ++k)
        for (int i = 0; i < P; ++i) ws.bw(i, k) = normals.b(k)[i];
}

// Step 2: the ramps over R of the K periods, into aw, aw2, bw and the ramp rows.
void taper_normals(const EstimatorSetup &s, const BlockRegressors &regressors, const PeriodMaps &maps,
                   const TaperStore &taper, int64_t K, int R, int n_series, bool need_noise,
                   SolveWorkspace &ws) {
    const int P = s.n_regressors;
    SolveMatrix &aw = ws.aw, &aw2 = ws.aw2, &bw = ws.bw;
    // (w - 1)- and (w^2 - 1)-weighted dither-line rows of each ramp period, so the noise
    // batches see the same taper as the estimate.
    RampRows &rows = ws.rows;
    std::memset(&rows, 0, sizeof rows);
    if (R == 0) return;
    const double n0 = s.samples_per_period;
    const double u_end = static_cast<double>(round_half_away(static_cast<double>(K) * n0)) / n0;
    auto ramp = [R](double x) { return x < R ? 0.5 * (1.0 - std::cos(M_PI * x / R)) : 1.0; };
    for (int64_t k = 0; k < K; ++k) {
        if (k >= R && k < K - R) continue;
        const PeriodStore *p = taper.stored(k, K);
        const PeriodMap t = maps.map(p->start);
        const int D = s.block_length;
        const int slot_index = k < R ? static_cast<int>(k) : static_cast<int>(R + (k - (K - R)));
        for (int j = 0; j < p->n_blocks; ++j) {
            if (p->bad[static_cast<size_t>(j)]) continue;
            const int64_t offset = static_cast<int64_t>(j) * D;
            const int Li = static_cast<int>(std::min<int64_t>(D, p->length - offset));
            const double L = static_cast<double>(Li);
            const double centre = (static_cast<double>(p->start + offset) + 0.5 * (L - 1.0)) / n0;
            const double w = ramp(centre) * ramp(u_end - centre);
            double r[kMaxRegressors];
            stored_regressors(s, regressors, maps, *p, t, j, r);
            const double c1 = (w - 1.0) / L, c2 = (w * w - 1.0) / L;
            if (need_noise) {
                for (int a = 0; a < P; ++a)
                    for (int b = 0; b < P; ++b) {
                        aw(a, b) += c1 * r[a] * r[b];
                        aw2(a, b) += c2 * r[a] * r[b];
                    }
                const double h = period_window(offset, Li, p->length);
                for (int f = 0; f < 2; ++f)
                    for (int b = 0; b < P; ++b) rows.w1[slot_index][f][b] += c1 * h * r[f] * r[b];
            } else {
                for (int a = 0; a < P; ++a)
                    for (int b = 0; b < P; ++b) aw(a, b) += c1 * r[a] * r[b];
            }
            // The store holds block means: c1 R y_sum = (w - 1) R y_mean.
            for (int k2 = 0; k2 < n_series; ++k2) {
                const double y = p->y[static_cast<size_t>(j) * static_cast<size_t>(n_series) + static_cast<size_t>(k2)];
                for (int a = 0; a < P; ++a) bw(a, k2) += (w - 1.0) * r[a] * y;
            }
        }
    }
}

// Step 3: scale = 1 / sqrt(diag A_w), LLT of S A_w S.
gyrocal_status factor(int P, int64_t K, SolveWorkspace &ws, SolveVector &scale, ErrorSlot &slot) {
    const SolveMatrix &aw = ws.aw;
    for (int i = 0; i < P; ++i) {
        if (!(aw(i, i) > 0.0))
            return slot.set(GYROCAL_E_INSUFFICIENT_DATA, "regressor %d has no data (all blocks dropped?)", i);
        scale(i) = 1.0 / std::sqrt(aw(i, i));
    }
    SolveMatrix &ae = ws.ae;
    ae.resize(P, P);
    for (int i = 0; i < P; ++i)
        for (int j = 0; j < P; ++j) ae(i, j) = scale(i) * aw(i, j) * scale(j);
    Eigen::LLT<SolveMatrix> &llt = ws.llt;
    llt.compute(ae);
    if (llt.info() != Eigen::Success || !(llt.rcond() >= 1e-12))
        return slot.set(GYROCAL_E_INSUFFICIENT_DATA,
                        "the regressors are not separable over %lld periods (a disturbance line too "
                        "close to the dither line for this record length?)",
                        static_cast<long long>(K));
    return GYROCAL_OK;
}

// Step 4: x per series into out.x (and, for the noise step, into ws.xs).
void coefficients(int P, int n_series, const SolveVector &scale, SolveWorkspace &ws, RegressionSolution &out,
                  bool keep) {
    if (keep) ws.xs.resize(P, n_series);
    for (int k = 0; k < n_series; ++k) {
        SolveVector x = scale.cwiseProduct(ws.bw.col(k));
        ws.llt.solveInPlace(x);
        for (int i = 0; i < P; ++i) {
            out.x[k][i] = scale(i) * x(i);
            if (keep) ws.xs(i, k) = out.x[k][i];
        }
    }
}

// Step 5: ainv = S (S A S)^-1 S, cov = ainv A^{w^2} ainv: the covariance of x per unit noise
// variance, and its (p_c, p_s) = (x0 + ubar x2, x1 + ubar x3) part.
void covariance(int P, double ubar, const SolveVector &scale, SolveWorkspace &ws, RegressionSolution &out) {
    SolveMatrix &ainv = ws.ainv, &cov = ws.cov, &tmp = ws.tmp;
    // Column by column: Eigen's triangular solve with a matrix right-hand side puts ~75 KB of
    // blocking buffers on the stack, the vector one none.
    ainv.resize(P, P);
    for (int j = 0; j < P; ++j) {
        SolveVector e = SolveVector::Zero(P);
        e(j) = 1.0;
        ws.llt.solveInPlace(e);
        for (int i = 0; i < P; ++i) ainv(i, j) = scale(i) * e(i) * scale(j);
    }
    tmp.resize(P, P);
    tmp.noalias() = ainv.lazyProduct(ws.aw2);
    cov.resize(P, P);
    cov.noalias() = tmp.lazyProduct(ainv);
    const double w[2][4] = {{1.0, 0.0, ubar, 0.0}, {0.0, 1.0, 0.0, ubar}};
    for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 2; ++c) {
            double acc = 0.0;
            for (int i = 0; i < 4; ++i)
                for (int j = 0; j < 4; ++j) acc += w[r][i] * cov(i, j) * w[c][j];
            out.cov_unit[r][c] = acc;
        }
}

}  // namespace

gyrocal_status Regression::solve(RegressionSolution &out, ErrorSlot &slot) const {
    const int P = setup_->n_regressors;
    const int64_t K = normals_.periods();
    out.periods = K;
    if (K < 2)
        return slot.set(GYROCAL_E_INSUFFICIENT_DATA,
                        "%lld whole dither period(s) after settling; at least 2 are needed",
                        static_cast<long long>(K));
    SolveWorkspace &ws = *ws_;
    normal_equations(normals_, P, n_series_, ws);
    const int R = static_cast<int>(std::min<int64_t>(taper_.taper(), K / 3));
    out.taper_periods = R;
    taper_normals(*setup_, regressors_, maps_, taper_, K, R, n_series_, need_noise_, ws);
    SolveVector scale(P);
    const gyrocal_status st = factor(P, K, ws, scale, slot);
    if (st != GYROCAL_OK) return st;
    const double ubar = 0.5 * static_cast<double>(K);
    out.ubar = ubar;
    if (!need_noise_) {
        // Only the coefficients: no inverse, no covariance, no noise batches.
        coefficients(P, n_series_, scale, ws, out, false);
        for (auto &row : out.cov_unit) row[0] = row[1] = NAN;
        for (int k = 0; k < n_series_; ++k) out.sigma2[k] = NAN;
        out.batch_periods = 0;
        return GYROCAL_OK;
    }
    covariance(P, ubar, scale, ws, out);
    coefficients(P, n_series_, scale, ws, out, true);
    out.batch_periods = noise_.sigma2(ws, R, K, out.sigma2);
    return GYROCAL_OK;
}

}  // namespace gyrocal
