// Calibration solver (SPEC section 4, docs/solver.md).
//
// A dither about the G-axis a at lock angle psi is a rotation about d = Rz(psi)^T a in P, and
// gyro i senses the coupling c_i = M_i . d, M_i = (1 + k_i) u_i^T the i-th row of M. The model
// is exactly linear in each row and the rows are independent, so each row is solved on its own
// by weighted linear least squares over the experiments that measured gyro i - the exact
// model, solved exactly. Per row: whitened design A (rows d / sigma), right-hand side
// (c - d_i) / sigma, SVD A = U S V^T; the minimum-norm correction from the nominal row e_i is
// delta = V_r S_r^-1 U_r^T y over the r singular values above kRankTolerance * s_max, its
// covariance (A^T A)^+ = V_r S_r^-2 V_r^T. Component j of the row is observable iff e_j lies in
// the row space span(V_r). Everything lives in fixed arrays: no allocation after create.
#include <cmath>
#include <cstddef>
#include <cstring>
#include <limits>
#include <new>

#include <Eigen/Core>
#include <Eigen/SVD>

#include "internal/error.hpp"
#include "internal/inverse3.hpp"

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// Singular values below kRankTolerance * s_max count as zero.
constexpr double kRankTolerance = 1e-9;
// e_j is in the row space iff |e_j - P e_j| <= kObservableTolerance (P: projector on it).
constexpr double kObservableTolerance = 1e-9;

constexpr int kMaxExperiments = GYROCAL_SOLVER_MAX_EXPERIMENTS;

using DesignMatrix =
    Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor, kMaxExperiments, 3>;
using DesignVector = Eigen::Matrix<double, Eigen::Dynamic, 1, Eigen::ColMajor, kMaxExperiments, 1>;

const char *const kParameterNames[9] = {"m_xy", "m_xz", "m_yx", "m_yz", "m_zx",
                                        "m_zy", "k_x",  "k_y",  "k_z"};

// Index GYROCAL_M_* of m_ij, i != j.
constexpr int angle_index(int i, int j) { return 2 * i + (j < i ? j : j - 1); }

struct Experiment {
    double d[3];         // rotation axis in P: Rz(psi)^T a, unit
    double coupling[3];  // measured c_i (-)
    double sigma[3];     // 1-sigma (-); channel used iff finite and > 0
    bool used[3];
};

struct RowFit {
    double fitted[3];  // e_i + minimum-norm correction (predicts the couplings)
    double cov[3][3];  // (A^T A)^+
    bool observable[3];
    int rank;
    int observations;
};

bool channel_used(double sigma) { return std::isfinite(sigma) && sigma > 0.0; }

}  // namespace

struct gyrocal_solver {
    mutable gyrocal::ErrorSlot error;  // also written by the const residual()
    std::size_t n = 0;
    Experiment experiments[kMaxExperiments];
    double residual[kMaxExperiments][3];
    bool has_fit = false;

    // Workspace of one row's fit (fixed maximum sizes: Eigen allocates nothing).
    DesignMatrix design;
    DesignVector rhs;
    int row_experiment[kMaxExperiments];
    Eigen::JacobiSVD<DesignMatrix> svd;

    void fit_row(int i, RowFit &fit) noexcept;
};

void gyrocal_solver::fit_row(int i, RowFit &fit) noexcept {
    int rows = 0;
    for (std::size_t e = 0; e < n; ++e) {
        if (experiments[e].used[i]) row_experiment[rows++] = static_cast<int>(e);
    }
    for (int j = 0; j < 3; ++j) {
        fit.fitted[j] = (i == j) ? 1.0 : 0.0;
        fit.observable[j] = false;
        for (int l = 0; l < 3; ++l) fit.cov[j][l] = 0.0;
    }
    fit.rank = 0;
    fit.observations = rows;
    if (rows == 0) return;

    design.resize(rows, 3);
    rhs.resize(rows);
    for (int r = 0; r < rows; ++r) {
        const Experiment &x = experiments[row_experiment[r]];
        const double w = 1.0 / x.sigma[i];
        for (int j = 0; j < 3; ++j) design(r, j) = x.d[j] * w;
        rhs(r) = (x.coupling[i] - x.d[i]) * w;  // measured minus nominal prediction
    }
    svd.compute(design, Eigen::ComputeThinU | Eigen::ComputeThinV);
    if (svd.info() != Eigen::Success) {
        // Never fall through to the previous row's (or solve's) singular vectors: the row
        // stays nominal and unobserved (add() already rejects the inputs that cause this).
        return;
    }
    const auto &s = svd.singularValues();
    const auto &U = svd.matrixU();
    const auto &V = svd.matrixV();
    const Eigen::Index ns = s.size();
    int rank = 0;
    for (Eigen::Index k = 0; k < ns; ++k) {
        if (s(k) > kRankTolerance * s(0)) ++rank;
    }
    fit.rank = rank;
    double delta[3] = {0.0, 0.0, 0.0};
    for (int k = 0; k < rank; ++k) {
        const double coefficient = U.col(k).dot(rhs) / s(k);
        const double inv_s2 = 1.0 / (s(k) * s(k));
        for (int j = 0; j < 3; ++j) {
            delta[j] += V(j, k) * coefficient;
            for (int l = 0; l < 3; ++l) fit.cov[j][l] += V(j, k) * V(l, k) * inv_s2;
        }
    }
    for (int j = 0; j < 3; ++j) {
        fit.fitted[j] += delta[j];
        // Residual of e_j after projection on the row space span(V_0..V_{rank-1}).
        double off2 = 0.0;
        for (int l = 0; l < 3; ++l) {
            double p = 0.0;
            for (int k = 0; k < rank; ++k) p += V(l, k) * V(j, k);
            const double r = ((l == j) ? 1.0 : 0.0) - p;
            off2 += r * r;
        }
        fit.observable[j] = std::sqrt(off2) <= kObservableTolerance;
    }
}

namespace {

// Appends ", name" (or "name") to buf.
void append_name(char *buf, std::size_t size, const char *name) {
    const std::size_t len = std::strlen(buf);
    if (len + 1 >= size) return;
    std::snprintf(buf + len, size - len, "%s%s", len > 0 ? ", " : "", name);
}

}  // namespace

extern "C" {

size_t gyrocal_plan_paper(gyrocal_experiment_def *plan, size_t max) {
    static const gyrocal_experiment_def kPlan[3] = {
        {"east", {1.0, 0.0, 0.0}, kPi / 2.0},
        {"north", {1.0, 0.0, 0.0}, 0.0},
        {"azimuth", {0.0, 0.0, 1.0}, 0.0},
    };
    if (plan != nullptr) {
        for (size_t i = 0; i < max && i < 3; ++i) plan[i] = kPlan[i];
    }
    return 3;
}

gyrocal_status gyrocal_solver_create(gyrocal_solver **out) {
    gyrocal::ErrorSlot &slot = gyrocal::create_error_slot();
    if (out == nullptr) return slot.set(GYROCAL_E_NULL, "gyrocal_solver_create: out is NULL");
    *out = nullptr;
    return gyrocal::guarded(slot, [&]() -> gyrocal_status {
        gyrocal_solver *solver = new (std::nothrow) gyrocal_solver();
        if (solver == nullptr) {
            return slot.set(GYROCAL_E_NO_MEMORY, "gyrocal_solver_create: out of memory");
        }
        *out = solver;
        slot.clear();
        return GYROCAL_OK;
    });
}

gyrocal_status gyrocal_solver_add(gyrocal_solver *solver, const double dither_axis_g[3],
                                  double psi_rad, const double coupling[3],
                                  const double coupling_std[3]) {
    if (solver == nullptr) return GYROCAL_E_NULL;
    gyrocal::ErrorSlot &err = solver->error;
    return gyrocal::guarded(err, [&]() -> gyrocal_status {
        static const char *const fn = "gyrocal_solver_add";
        if (dither_axis_g == nullptr) return err.set(GYROCAL_E_NULL, "%s: dither_axis_g is NULL", fn);
        if (coupling == nullptr) return err.set(GYROCAL_E_NULL, "%s: coupling is NULL", fn);
        if (coupling_std == nullptr) return err.set(GYROCAL_E_NULL, "%s: coupling_std is NULL", fn);
        if (solver->n >= static_cast<std::size_t>(kMaxExperiments)) {
            return err.set(GYROCAL_E_CAPACITY, "%s: the solver already holds %d experiments (the maximum)",
                           fn, kMaxExperiments);
        }
        double scale = 0.0;
        for (int j = 0; j < 3; ++j) {
            if (!std::isfinite(dither_axis_g[j])) {
                return err.set(GYROCAL_E_INVALID_ARG, "%s: dither_axis_g[%d] is not finite (%g)",
                               fn, j, dither_axis_g[j]);
            }
            scale = std::fmax(scale, std::fabs(dither_axis_g[j]));
        }
        if (scale == 0.0) {
            return err.set(GYROCAL_E_INVALID_ARG, "%s: dither_axis_g is the zero vector", fn);
        }
        if (!std::isfinite(psi_rad)) {
            return err.set(GYROCAL_E_INVALID_ARG, "%s: psi_rad is not finite (%g)", fn, psi_rad);
        }
        Experiment x;
        for (int j = 0; j < 3; ++j) {
            x.used[j] = channel_used(coupling_std[j]);
            if (x.used[j] && !std::isfinite(coupling[j])) {
                return err.set(GYROCAL_E_INVALID_ARG,
                               "%s: coupling[%d] is not finite (%g) but its std (%g) marks it measured",
                               fn, j, coupling[j], coupling_std[j]);
            }
            // The solver whitens by 1/std: a std so small (or a coupling so large) that the
            // whitened value overflows would poison the least squares.
            if (x.used[j] && !(std::isfinite(1.0 / coupling_std[j]) &&
                               std::isfinite((std::fabs(coupling[j]) + 1.0) / coupling_std[j]))) {
                return err.set(GYROCAL_E_INVALID_ARG,
                               "%s: coupling_std[%d] = %g is too small for coupling %g (its weight overflows)",
                               fn, j, coupling_std[j], coupling[j]);
            }
            x.coupling[j] = x.used[j] ? coupling[j] : kNaN;
            x.sigma[j] = x.used[j] ? coupling_std[j] : kNaN;
        }
        double a[3];
        for (int j = 0; j < 3; ++j) a[j] = dither_axis_g[j] / scale;
        const double norm = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        for (double &v : a) v /= norm;
        // d = Rz(psi)^T a, Rz(p) = [[cos p, -sin p, 0], [sin p, cos p, 0], [0, 0, 1]].
        const double c = std::cos(psi_rad), s = std::sin(psi_rad);
        x.d[0] = c * a[0] + s * a[1];
        x.d[1] = -s * a[0] + c * a[1];
        x.d[2] = a[2];
        solver->experiments[solver->n++] = x;
        solver->has_fit = false;
        return GYROCAL_OK;
    });
}

gyrocal_status gyrocal_solver_solve(gyrocal_solver *solver, gyrocal_calibration *cal) {
    if (solver == nullptr) return GYROCAL_E_NULL;
    gyrocal::ErrorSlot &err = solver->error;
    return gyrocal::guarded(err, [&]() -> gyrocal_status {
        static const char *const fn = "gyrocal_solver_solve";
        if (cal == nullptr) return err.set(GYROCAL_E_NULL, "%s: cal is NULL", fn);
        solver->has_fit = false;
        if (solver->n == 0) {
            return err.set(GYROCAL_E_INSUFFICIENT_DATA, "%s: no experiments were added", fn);
        }

        RowFit fits[3];
        for (int i = 0; i < 3; ++i) solver->fit_row(i, fits[i]);

        // Residuals (measured - predicted by the fitted row) and chi2.
        double chi2 = 0.0;
        int observations = 0, rank = 0;
        for (std::size_t e = 0; e < solver->n; ++e) {
            const Experiment &x = solver->experiments[e];
            for (int i = 0; i < 3; ++i) {
                if (!x.used[i]) {
                    solver->residual[e][i] = kNaN;
                    continue;
                }
                const double *m = fits[i].fitted;
                const double r = x.coupling[i] - (m[0] * x.d[0] + m[1] * x.d[1] + m[2] * x.d[2]);
                solver->residual[e][i] = r;
                chi2 += (r / x.sigma[i]) * (r / x.sigma[i]);
                ++observations;
            }
        }
        for (const RowFit &f : fits) rank += f.rank;
        solver->has_fit = true;

        gyrocal_calibration out;
        std::memset(&out, 0, sizeof out);
        out.struct_size = sizeof out;
        out.n_experiments = static_cast<int>(solver->n);
        out.n_observations = observations;
        out.chi2 = chi2;
        out.dof = observations - rank;
        out.observable = 0u;
        // The dither procedure does not estimate the bias; time and source are the caller's.
        for (double &b : out.bias_rad_s) b = kNaN;

        for (int i = 0; i < 3; ++i) {
            const RowFit &f = fits[i];
            // Reported row: observable components as solved, the others held at nominal.
            double row[3];
            for (int j = 0; j < 3; ++j) {
                row[j] = f.observable[j] ? f.fitted[j] : (i == j ? 1.0 : 0.0);
                out.forward_model_M[3 * i + j] = row[j];
                for (int l = 0; l < 3; ++l) out.row_covariance[i][3 * j + l] = f.cov[j][l];
            }
            // |M_i| from the reported row; taken as 1 when the diagonal (scale) is unobservable.
            double norm = 1.0;
            if (f.observable[i]) {
                norm = std::sqrt(row[0] * row[0] + row[1] * row[1] + row[2] * row[2]);
                double u[3], var = 0.0;
                for (int j = 0; j < 3; ++j) u[j] = f.observable[j] ? row[j] / norm : 0.0;
                for (int j = 0; j < 3; ++j) {
                    for (int l = 0; l < 3; ++l) var += u[j] * f.cov[j][l] * u[l];
                }
                out.scale_factor[i] = norm - 1.0;
                out.scale_factor_std[i] = std::sqrt(std::fmax(var, 0.0));
                out.observable |= GYROCAL_OBS_SCALE_X << i;
            } else {
                out.scale_factor[i] = kNaN;
                out.scale_factor_std[i] = kNaN;
            }
            for (int j = 0; j < 3; ++j) {
                if (j == i) continue;
                const int p = angle_index(i, j);
                if (!f.observable[j]) {
                    out.misalignment_rad[p] = 0.0;
                    out.misalignment_std_rad[p] = kNaN;
                    continue;
                }
                out.observable |= 1u << p;
                out.misalignment_rad[p] = row[j] / norm;
                // Jacobian of m_ij = M_i[j] / |M_i| over the observable components:
                // (delta_jl - u_j u_l) / |M_i|, or delta_jl when |M_i| is taken as 1.
                double g[3];
                for (int l = 0; l < 3; ++l) {
                    if (!f.observable[l]) {
                        g[l] = 0.0;
                    } else if (f.observable[i]) {
                        g[l] = ((l == j ? 1.0 : 0.0) - (row[j] / norm) * (row[l] / norm)) / norm;
                    } else {
                        g[l] = (l == j) ? 1.0 : 0.0;
                    }
                }
                double var = 0.0;
                for (int a = 0; a < 3; ++a) {
                    for (int b = 0; b < 3; ++b) var += g[a] * f.cov[a][b] * g[b];
                }
                out.misalignment_std_rad[p] = std::sqrt(std::fmax(var, 0.0));
            }
        }

        char missing[160] = {0};
        for (int p = 0; p < 9; ++p) {
            if ((out.observable & (1u << p)) == 0u) append_name(missing, sizeof missing, kParameterNames[p]);
        }

        bool singular = false;
        const double rcond = gyrocal::reciprocal_condition3(out.forward_model_M);
        if (rcond >= gyrocal::kMinReciprocalCondition) {
            gyrocal::inverse3(out.forward_model_M, out.correction_C);
            if (!gyrocal::all_finite(out.correction_C, 9)) {
                singular = true;
                for (double &v : out.correction_C) v = kNaN;
            }
        } else {
            singular = true;
            for (double &v : out.correction_C) v = kNaN;
        }
        *cal = out;

        if ((out.observable & 0x3Fu) == 0u) {
            return err.set(GYROCAL_E_UNOBSERVABLE,
                           "%s: the %zu experiment(s) observe none of the six misalignment angles "
                           "(unobservable: %s)",
                           fn, solver->n, missing);
        }
        if (singular) {
            return err.set(GYROCAL_E_SINGULAR,
                           "%s: the solved forward model M is singular (reciprocal condition "
                           "number %.3g), no correction C = M^-1",
                           fn, rcond);
        }
        if (missing[0] != '\0') {
            // Success with a partial plan: leave a note naming what the plan cannot observe.
            err.set(GYROCAL_OK, "%s: unobservable with these experiments: %s", fn, missing);
        } else {
            err.clear();
        }
        return GYROCAL_OK;
    });
}

gyrocal_status gyrocal_solver_residual(const gyrocal_solver *solver, size_t experiment,
                                       double residual[3]) {
    if (solver == nullptr) return GYROCAL_E_NULL;
    gyrocal::ErrorSlot &err = solver->error;
    static const char *const fn = "gyrocal_solver_residual";
    if (residual == nullptr) return err.set(GYROCAL_E_NULL, "%s: residual is NULL", fn);
    if (!solver->has_fit) {
        return err.set(GYROCAL_E_INSUFFICIENT_DATA,
                       "%s: no solution: call gyrocal_solver_solve after the last add", fn);
    }
    if (experiment >= solver->n) {
        return err.set(GYROCAL_E_INVALID_ARG, "%s: experiment %zu out of range (%zu experiments)",
                       fn, experiment, solver->n);
    }
    for (int i = 0; i < 3; ++i) residual[i] = solver->residual[experiment][i];
    return GYROCAL_OK;
}

size_t gyrocal_solver_experiments(const gyrocal_solver *solver) {
    return solver == nullptr ? 0 : solver->n;
}

void gyrocal_solver_reset(gyrocal_solver *solver) {
    if (solver == nullptr) return;
    solver->n = 0;
    solver->has_fit = false;
    solver->error.clear();
}

void gyrocal_solver_destroy(gyrocal_solver *solver) { delete solver; }

const char *gyrocal_solver_last_error(const gyrocal_solver *solver) {
    // NULL: the handle of a failed create, so its message (the same rule for every handle).
    return solver == nullptr ? gyrocal_create_error() : solver->error.message;
}

}  // extern "C"
