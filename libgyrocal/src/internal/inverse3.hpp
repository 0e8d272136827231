// Small 3x3 helpers shared by the solver and the compensator: finiteness, the reciprocal
// condition number that decides "singular", and an accurate inverse.
#pragma once

#include <cmath>
#include <cstddef>

#include <Eigen/Core>
#include <Eigen/SVD>

namespace gyrocal {

// A matrix is treated as singular when s_min / s_max (2-norm reciprocal condition number)
// is below this. Its inverse then carries a relative error of up to eps / rcond ~ 2e-8,
// already far worse than any calibration it could represent; no real gyro triad comes close
// (a triad with axes 1e-8 rad from coplanar, or a gyro with a scale factor of 1e-8).
constexpr double kMinReciprocalCondition = 1e-8;

inline bool all_finite(const double *p, std::size_t n) noexcept {
    for (std::size_t i = 0; i < n; ++i) {
        if (!std::isfinite(p[i])) return false;
    }
    return true;
}

// s_min / s_max of the row-major 3x3 A (0 if A is zero). A must be finite.
inline double reciprocal_condition3(const double A[9]) noexcept {
    const Eigen::Matrix3d m = Eigen::Map<const Eigen::Matrix<double, 3, 3, Eigen::RowMajor>>(A);
    const Eigen::JacobiSVD<Eigen::Matrix3d> svd(m);  // singular values only
    const Eigen::Vector3d s = svd.singularValues();
    return s(0) > 0.0 ? s(2) / s(0) : 0.0;
}

// Inverse of the row-major 3x3 A by cofactors, evaluated in long double and rounded once to
// double, so that inv(A) A = I to a few ulps for well-conditioned A. Call only after
// reciprocal_condition3(A) >= kMinReciprocalCondition.
inline void inverse3(const double A[9], double out[9]) noexcept {
    using L = long double;
    const L a = A[0], b = A[1], c = A[2], d = A[3], e = A[4], f = A[5], g = A[6], h = A[7],
            k = A[8];
    const L c00 = e * k - f * h, c01 = f * g - d * k, c02 = d * h - e * g;
    const L det = a * c00 + b * c01 + c * c02;
    const L r = 1.0L / det;
    out[0] = static_cast<double>(c00 * r);
    out[1] = static_cast<double>((c * h - b * k) * r);
    out[2] = static_cast<double>((b * f - c * e) * r);
    out[3] = static_cast<double>(c01 * r);
    out[4] = static_cast<double>((a * k - c * g) * r);
    out[5] = static_cast<double>((c * d - a * f) * r);
    out[6] = static_cast<double>(c02 * r);
    out[7] = static_cast<double>((b * g - a * h) * r);
    out[8] = static_cast<double>((a * e - b * d) * r);
}

}  // namespace gyrocal
