// ls regression: block sums -> per-period normal equations -> solution with honest noise.
#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <cmath>
#include <cstring>

#include "internal/block_regression.hpp"

namespace gyrocal {

namespace {

using Matrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor,
                             kMaxRegressors, kMaxRegressors>;
using Vector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxRegressors, 1>;

}  // namespace

void BlockRegression::configure(const EstimatorSetup &setup, int n_series) {
    setup_ = &setup;
    n_series_ = n_series;
    P_ = setup.n_regressors;
    n_freq_ = setup.cfg.harmonics + setup.n_lines;
    for (int h = 1; h <= setup.cfg.harmonics; ++h) omega_[h - 1] = h * setup.w0;
    for (int l = 0; l < setup.n_lines; ++l)
        omega_[setup.cfg.harmonics + l] = 2.0 * M_PI * setup.line_hz[l];
    for (int f = 0; f < n_freq_; ++f)
        full_step_[f] = std::polar(1.0, omega_[f] * (setup.block_length * setup.dt));
    for (auto &k : kernels_) k.length = -1;
    reset();
}

void BlockRegression::reset() {
    m_ = 0;
    period_index_ = 0;
    periods_ = 0;
    samples_committed_ = 0;
    std::memset(a_, 0, sizeof a_);
    std::memset(q_, 0, sizeof q_);
    std::memset(b_, 0, sizeof b_);
    std::memset(v_, 0, sizeof v_);
    std::memset(s_, 0, sizeof s_);
    tr_f_ = 0.0;
    period_end_ = 0;
    start_period();
}

void BlockRegression::start_period() {
    const double n0 = setup_->samples_per_period;
    block_start_ = m_;
    period_end_ = round_half_away(static_cast<double>(period_index_ + 1) * n0);
    block_end_ = std::min<int64_t>(block_start_ + setup_->block_length, period_end_);
    // Re-anchor the phasors exactly at every period so no rounding accumulates over the record.
    const double tau = static_cast<double>(m_) * setup_->dt;
    for (int f = 0; f < n_freq_; ++f) phase_[f] = std::polar(1.0, omega_[f] * tau);
    std::memset(a_period_, 0, sizeof a_period_);
    std::memset(b_period_, 0, sizeof b_period_);
    std::memset(block_sum_, 0, sizeof block_sum_);
    block_count_ = 0;
    block_bad_ = false;
    period_samples_ = 0;
}

// g[f] = sum_{m<L} e^{i w_f m dt}, g_ramp = sum_{m<L} m e^{i w0 m dt}, by direct recurrence
// (accurate to L ulps, unlike the closed forms, whose (1 - z)^2 denominator loses digits).
void BlockRegression::block_kernels(int length, cplx *g, cplx &g_ramp) {
    Kernel *hit = nullptr;
    for (auto &k : kernels_)
        if (k.length == length) hit = &k;
    if (!hit) {
        // Slot 0 holds the full length; the others rotate.
        hit = (length == setup_->block_length) ? &kernels_[0]
                                                : (kernels_[1].length < 0 ? &kernels_[1] : &kernels_[2]);
        if (hit == &kernels_[2]) kernels_[1] = kernels_[2];
        hit->length = length;
        for (int f = 0; f < n_freq_; ++f) {
            const cplx z = std::polar(1.0, omega_[f] * setup_->dt);
            cplx zm(1.0, 0.0), sum(0.0, 0.0), ramp(0.0, 0.0);
            for (int m = 0; m < length; ++m) {
                sum += zm;
                if (f == 0) ramp += static_cast<double>(m) * zm;
                // Re-evaluate exactly every 64 terms to bound the recurrence's drift.
                zm = ((m + 1) % 64 == 0) ? std::polar(1.0, omega_[f] * setup_->dt * (m + 1)) : zm * z;
            }
            hit->g[f] = sum;
            if (f == 0) hit->g_ramp = ramp;
        }
    }
    for (int f = 0; f < n_freq_; ++f) g[f] = hit->g[f];
    g_ramp = hit->g_ramp;
}

bool BlockRegression::close_block() {
    const int L = block_count_;
    const EstimatorSetup &s = *setup_;
    if (!block_bad_ && L > 0) {
        cplx g[1 + kMaxHarmonics + kMaxLines];
        cplx g_ramp;
        block_kernels(L, g, g_ramp);
        const double n0 = s.samples_per_period;
        const double ub = static_cast<double>(block_start_) / n0;
        double r[kMaxRegressors];
        const cplx e0 = phase_[0] * g[0];
        const cplx e0u = phase_[0] * (ub * g[0] + g_ramp / n0);
        r[0] = e0.real();
        r[1] = e0.imag();
        r[2] = e0u.real();
        r[3] = e0u.imag();
        for (int h = 0; h < s.n_harmonic_pairs; ++h) {
            const cplx e = phase_[1 + h] * g[1 + h];
            r[4 + 2 * h] = e.real();
            r[5 + 2 * h] = e.imag();
        }
        const double Ld = static_cast<double>(L);
        const double s1 = 0.5 * Ld * (Ld - 1.0);
        const double s2 = (Ld - 1.0) * Ld * (2.0 * Ld - 1.0) / 6.0;
        const int p0 = s.poly_offset;
        r[p0] = Ld;
        if (s.n_poly > 1) r[p0 + 1] = Ld * ub + s1 / n0;
        if (s.n_poly > 2) r[p0 + 2] = Ld * ub * ub + 2.0 * ub * s1 / n0 + s2 / (n0 * n0);
        const int l0 = p0 + s.n_poly;
        for (int l = 0; l < s.n_lines; ++l) {
            const int f = s.cfg.harmonics + l;
            const cplx e = phase_[f] * g[f];
            r[l0 + 2 * l] = e.real();
            r[l0 + 2 * l + 1] = e.imag();
        }
        const double w = 1.0 / Ld;
        const int P = P_;
        for (int i = 0; i < P; ++i) {
            const double ri = r[i] * w;
            double *row = a_period_ + i * P;
            for (int j = i; j < P; ++j) row[j] += ri * r[j];
        }
        for (int k = 0; k < n_series_; ++k) {
            const double y = block_sum_[k] * w;
            double *b = b_period_[k];
            for (int i = 0; i < P; ++i) b[i] += r[i] * y;
        }
        period_samples_ += L;
    }
    const bool full = (L == s.block_length);
    block_start_ = block_end_;
    std::memset(block_sum_, 0, sizeof block_sum_);
    block_count_ = 0;
    block_bad_ = false;
    if (block_start_ == period_end_) {
        close_period();
        ++period_index_;
        start_period();
        return true;
    }
    if (full) {
        for (int f = 0; f < n_freq_; ++f) phase_[f] *= full_step_[f];
    } else {
        const double tau = static_cast<double>(block_start_) * s.dt;
        for (int f = 0; f < n_freq_; ++f) phase_[f] = std::polar(1.0, omega_[f] * tau);
    }
    block_end_ = std::min<int64_t>(block_start_ + s.block_length, period_end_);
    return false;
}

void BlockRegression::close_period() {
    const int P = P_;
    // Mirror the period's upper triangle, then fold it into the committed sums.
    for (int i = 0; i < P; ++i)
        for (int j = 0; j < i; ++j) a_period_[i * P + j] = a_period_[j * P + i];
    for (int i = 0; i < P * P; ++i) a_[i] += a_period_[i];
    // Q += A_k[:,F] A_k[F,:] with F = {0, 1}.
    for (int i = 0; i < P; ++i) {
        const double c0 = a_period_[i * P + 0], c1 = a_period_[i * P + 1];
        double *qrow = q_ + i * P;
        for (int j = 0; j < P; ++j) qrow[j] += c0 * a_period_[0 * P + j] + c1 * a_period_[1 * P + j];
    }
    for (int k = 0; k < n_series_; ++k) {
        const double bf0 = b_period_[k][0], bf1 = b_period_[k][1];
        for (int i = 0; i < P; ++i) {
            b_[k][i] += b_period_[k][i];
            v_[k][i] += a_period_[i * P + 0] * bf0 + a_period_[i * P + 1] * bf1;
        }
        s_[k] += bf0 * bf0 + bf1 * bf1;
    }
    tr_f_ += a_period_[0] + a_period_[P + 1];
    samples_committed_ += period_samples_;
    ++periods_;
}

gyrocal_status BlockRegression::solve(RegressionSolution &out, ErrorSlot &slot) const {
    const int P = P_;
    out.periods = periods_;
    if (periods_ < 2)
        return slot.set(GYROCAL_E_INSUFFICIENT_DATA,
                        "%lld whole dither period(s) after settling; at least 2 are needed",
                        static_cast<long long>(periods_));
    Matrix a(P, P);
    for (int i = 0; i < P; ++i)
        for (int j = 0; j < P; ++j) a(i, j) = a_[i * P + j];
    Vector scale(P);
    for (int i = 0; i < P; ++i) {
        if (!(a(i, i) > 0.0))
            return slot.set(GYROCAL_E_INSUFFICIENT_DATA, "regressor %d has no data (all blocks dropped?)", i);
        scale(i) = 1.0 / std::sqrt(a(i, i));
    }
    const Matrix ae = scale.asDiagonal() * a * scale.asDiagonal();
    Eigen::LLT<Matrix> llt(ae);
    if (llt.info() != Eigen::Success || !(llt.rcond() >= 1e-12))
        return slot.set(GYROCAL_E_INSUFFICIENT_DATA,
                        "the regressors are not separable over %lld periods (a disturbance line too "
                        "close to the dither line for this record length?)",
                        static_cast<long long>(periods_));
    Matrix identity = Matrix::Identity(P, P);
    const Matrix ainv = scale.asDiagonal() * llt.solve(identity) * scale.asDiagonal();

    const double ubar = 0.5 * static_cast<double>(periods_);
    out.ubar = ubar;
    // W maps coefficients to the centre phasor components (p_c, p_s).
    const double w[2][4] = {{1.0, 0.0, ubar, 0.0}, {0.0, 1.0, 0.0, ubar}};
    for (int r = 0; r < 2; ++r)
        for (int c = 0; c < 2; ++c) {
            double acc = 0.0;
            for (int i = 0; i < 4; ++i)
                for (int j = 0; j < 4; ++j) acc += w[r][i] * ainv(i, j) * w[c][j];
            out.cov_unit[r][c] = acc;
        }
    Matrix q(P, P);
    for (int i = 0; i < P; ++i)
        for (int j = 0; j < P; ++j) q(i, j) = q_[i * P + j];
    const double expected_unit = tr_f_ - (ainv.cwiseProduct(q.transpose())).sum();

    for (int k = 0; k < n_series_; ++k) {
        Vector b(P), v(P);
        for (int i = 0; i < P; ++i) {
            b(i) = b_[k][i];
            v(i) = v_[k][i];
        }
        const Vector x = scale.asDiagonal() * llt.solve(scale.asDiagonal() * b);
        for (int i = 0; i < P; ++i) out.x[k][i] = x(i);
        const double z = s_[k] - 2.0 * x.dot(v) + x.dot(q * x);
        out.sigma2[k] = expected_unit > 0.0 ? std::fmax(z, 0.0) / expected_unit : NAN;
    }
    return GYROCAL_OK;
}

}  // namespace gyrocal
