// The regressors of one block (docs/estimators.md, "Method ls"): the sums over a block of each
// regressor, from closed-form kernel sums, and per period length the local normal table of a
// period laid out from tau = 0, u = 0 (its normal matrix, Hann-windowed noise rows and each
// block's regressors), which the normals map to every period of that length. Storage is fixed
// at configure(); no allocation afterwards.
#pragma once

#include <cmath>
#include <complex>
#include <cstdint>
#include <vector>

#include "internal/estimator_setup.hpp"

namespace gyrocal {

constexpr int kMaxFrequencies = 1 + kMaxHarmonics + kMaxLines;

// Hann weight of a block within its period for the noise batches: sin^2(pi (c + 1/2) / N) at
// the block's centre c (samples from the period start), N the period's length.
inline double period_window(int64_t offset, int length, int64_t period_length) {
    const double c = static_cast<double>(offset) + 0.5 * (length - 1);
    const double s = std::sin(M_PI * (c + 0.5) / static_cast<double>(period_length));
    return s * s;
}

class BlockRegressors {
public:
    using cplx = std::complex<double>;

    // Sums over a block of length L of e^{i w m dt} (per frequency) and of m e^{i w0 m dt}.
    struct Kernel {
        int length = -1;
        cplx g[kMaxFrequencies];
        cplx g_ramp;
    };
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
        double step_c[kMaxFrequencies], step_s[kMaxFrequencies];
        // n_blocks x stride: r_loc / L (P values), h r_loc[F] / L (2 values), zero padding.
        std::vector<double> c;
    };

    // need_noise: the local tables carry the two Hann-windowed noise columns.
    void configure(const EstimatorSetup &setup, bool need_noise, int max_blocks);

    int n_freq() const { return n_freq_; }
    const double *omega() const { return omega_; }  // rad/s per frequency
    int stride() const { return stride_; }          // of LocalNormal::c
    // The phasors e^{i w tau} at used sample `start`, per frequency.
    void phases(int64_t start, cplx *phase) const;

    // The table of a period of `length` samples, built on first use (two slots, rotating).
    const LocalNormal &local_normal(int64_t length);
    const LocalNormal *find_local(int64_t length) const;
    // The block's regressor sums from the phasors at its first sample, its start in periods
    // (ub) and its length.
    void block_regressors(const cplx *phase, double ub, int length, double *r);
    void block_regressors(const cplx *phase, double ub, int length, const Kernel &k, double *r) const;
    void kernel_sums(int length, Kernel &k) const;

private:
    friend class RegressionState;  // the saved state (regression_state.cpp)
    const Kernel &kernel(int length);
    void fill_local(LocalNormal &c, int64_t length);

    const EstimatorSetup *setup_ = nullptr;
    bool need_noise_ = true;
    int P_ = 0;
    int n_freq_ = 0;                 // f0, 2f0..Hf0, then the lines
    double omega_[kMaxFrequencies] = {0};
    // Cached for the full length and for up to two other (end-of-period) lengths.
    Kernel kernels_[3];
    LocalNormal local_[2];
    int local_next_ = 0;
    int stride_ = 0;                 // P (+ 2 with the noise rows) rounded up to 4
};

}  // namespace gyrocal
