// Block regressor sums and the per-length local normal tables (block_regressors.hpp).
#include <algorithm>

#include "internal/block_regressors.hpp"

namespace gyrocal {

namespace {

// Complex product without std::complex's Inf/NaN recovery branch (C99 Annex G semantics):
// every operand here is a finite unit phasor or kernel sum, and the branch cost a quarter of
// the per-block time.
inline std::complex<double> mul(std::complex<double> a, std::complex<double> b) {
    return {a.real() * b.real() - a.imag() * b.imag(), a.real() * b.imag() + a.imag() * b.real()};
}

}  // namespace

void BlockRegressors::configure(const EstimatorSetup &setup, bool need_noise, int max_blocks) {
    setup_ = &setup;
    need_noise_ = need_noise;
    P_ = setup.n_regressors;
    // Each column of the b sums is formed on its own, so dropping the two noise columns
    // changes no other column's bits.
    stride_ = (P_ + (need_noise ? 2 : 0) + 3) / 4 * 4;
    n_freq_ = setup.cfg.harmonics + setup.n_lines;
    for (int h = 1; h <= setup.cfg.harmonics; ++h) omega_[h - 1] = h * setup.w0;
    for (int l = 0; l < setup.n_lines; ++l)
        omega_[setup.cfg.harmonics + l] = 2.0 * M_PI * setup.line_hz[l];
    for (auto &k : kernels_) k.length = -1;
    for (auto &c : local_) {
        c.length = -1;
        c.n_blocks = 0;
        c.a.assign(static_cast<size_t>(P_) * static_cast<size_t>(P_), 0.0);
        c.ah.assign(static_cast<size_t>(2 * P_), 0.0);
        c.c.assign(static_cast<size_t>(max_blocks) * static_cast<size_t>(stride_), 0.0);
    }
    local_next_ = 0;
}

void BlockRegressors::phases(int64_t start, cplx *phase) const {
    const double tau = static_cast<double>(start) * setup_->dt;
    for (int f = 0; f < n_freq_; ++f) phase[f] = std::polar(1.0, omega_[f] * tau);
}

// g[f] = sum_{m<L} e^{i w_f m dt}, g_ramp = sum_{m<L} m e^{i w0 m dt}, by direct recurrence
// (accurate to L ulps, unlike the closed forms, whose (1 - z)^2 denominator loses digits).
void BlockRegressors::kernel_sums(int length, Kernel &k) const {
    k.length = length;
    for (int f = 0; f < n_freq_; ++f) {
        const cplx z = std::polar(1.0, omega_[f] * setup_->dt);
        cplx zm(1.0, 0.0), sum(0.0, 0.0), ramp(0.0, 0.0);
        for (int m = 0; m < length; ++m) {
            sum += zm;
            if (f == 0) ramp += static_cast<double>(m) * zm;
            // Re-evaluate exactly every 64 terms to bound the recurrence's drift.
            zm = ((m + 1) % 64 == 0) ? std::polar(1.0, omega_[f] * setup_->dt * (m + 1)) : zm * z;
        }
        k.g[f] = sum;
        if (f == 0) k.g_ramp = ramp;
    }
}

const BlockRegressors::Kernel &BlockRegressors::kernel(int length) {
    if (kernels_[0].length == length) return kernels_[0];
    for (auto &k : kernels_)
        if (k.length == length) return k;
    // Slot 0 holds the full length; the others rotate.
    Kernel *hit = (length == setup_->block_length) ? &kernels_[0]
                                                   : (kernels_[1].length < 0 ? &kernels_[1] : &kernels_[2]);
    if (hit == &kernels_[2]) kernels_[1] = kernels_[2];
    kernel_sums(length, *hit);
    return *hit;
}

const BlockRegressors::LocalNormal *BlockRegressors::find_local(int64_t length) const {
    for (auto &c : local_)
        if (c.length == length) return &c;
    return nullptr;
}

// The normal matrix of a whole period of `length` samples laid out from a start at tau = 0,
// u = 0, its noise rows and its blocks' local regressors (cached per length: a fractional N0
// gives two lengths).
const BlockRegressors::LocalNormal &BlockRegressors::local_normal(int64_t length) {
    if (const LocalNormal *hit = find_local(length)) return *hit;
    LocalNormal &c = local_[local_next_];
    local_next_ = (local_next_ + 1) % static_cast<int>(sizeof local_ / sizeof local_[0]);
    fill_local(c, length);
    return c;
}

// The table of one length into slot c (also what load() rebuilds each saved slot with).
void BlockRegressors::fill_local(LocalNormal &c, int64_t length) {
    c.length = length;
    for (int f = 0; f < n_freq_; ++f) {
        const cplx z = std::polar(1.0, omega_[f] * (static_cast<double>(length) * setup_->dt));
        c.step_c[f] = z.real();
        c.step_s[f] = z.imag();
    }
    const int P = P_;
    const int S = stride_;
    std::fill(c.a.begin(), c.a.end(), 0.0);
    std::fill(c.ah.begin(), c.ah.end(), 0.0);
    for (double &v : c.ah2) v = 0.0;
    const int D = setup_->block_length;
    cplx phase[kMaxFrequencies];
    double r[kMaxRegressors];
    int j = 0;
    for (int64_t start = 0; start < length; start += D, ++j) {
        const int L = static_cast<int>(std::min<int64_t>(D, length - start));
        phases(start, phase);
        block_regressors(phase, static_cast<double>(start) / setup_->samples_per_period, L, r);
        const double w = 1.0 / static_cast<double>(L);
        for (int i = 0; i < P; ++i)
            for (int q = 0; q < P; ++q) c.a[static_cast<size_t>(i * P + q)] += r[i] * w * r[q];
        const double h = period_window(start, L, length);
        for (int f = 0; f < 2; ++f) {
            for (int q = 0; q < P; ++q) c.ah[static_cast<size_t>(f * P + q)] += h * r[f] * w * r[q];
            c.ah2[2 * f] += h * h * r[f] * w * r[0];
            c.ah2[2 * f + 1] += h * h * r[f] * w * r[1];
        }
        // The b side multiplies these by the block means.
        double *cj = c.c.data() + static_cast<size_t>(j) * static_cast<size_t>(S);
        for (int i = 0; i < P; ++i) cj[i] = r[i];
        int i = P;
        if (need_noise_) {
            cj[i++] = h * r[0];
            cj[i++] = h * r[1];
        }
        for (; i < S; ++i) cj[i] = 0.0;
    }
    c.n_blocks = j;
}

// The block's regressor sums from the phasors at its first sample, its start in periods (ub)
// and its length: sums of e^{i w tau} are e^{i w tau_b} g(L), and u e^{i w tau} adds the ramp.
void BlockRegressors::block_regressors(const cplx *phase, double ub, int L, double *r) {
    block_regressors(phase, ub, L, kernel(L), r);
}

void BlockRegressors::block_regressors(const cplx *phase, double ub, int L, const Kernel &k, double *r) const {
    const EstimatorSetup &s = *setup_;
    const double n0 = s.samples_per_period;
    const cplx e0 = mul(phase[0], k.g[0]);
    const cplx e0u = mul(phase[0], ub * k.g[0] + k.g_ramp / n0);
    r[0] = e0.real();
    r[1] = e0.imag();
    r[2] = e0u.real();
    r[3] = e0u.imag();
    for (int h = 0; h < s.n_harmonic_pairs; ++h) {
        const cplx e = mul(phase[1 + h], k.g[1 + h]);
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
        const cplx e = mul(phase[f], k.g[f]);
        r[l0 + 2 * l] = e.real();
        r[l0 + 2 * l + 1] = e.imag();
    }
}

}  // namespace gyrocal
