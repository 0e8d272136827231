// T_k, the map of a period (docs/estimators.md, "Method ls"): every regressor of the period
// starting at used sample s_k is a fixed linear map of the same regressor laid out from
// tau = 0 (phasor rotations by w tau_k, and u -> u_k + u for the ramp and polynomial terms).
// The normals map each period's local table with it; the solve maps the stored taper periods.
#pragma once

#include <cstddef>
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

// Inline, so each caller's constant n and stride fold in (out of line, the vector calls cost
// twice the instructions). T is block diagonal: 2 x 2 rotations, the dither line's
// [R 0; u_k R R] and the polynomial's shear, so every row operation runs along whole rows.
// Upper: the rows of each diagonal block of T only from that block's first column on (the
// block upper triangle of a P x P matrix, all a symmetric product needs).
template <bool Accumulate, bool Upper>
inline void PeriodMaps::apply(const PeriodMap &t, const double *in, double *out, int n, int stride) const {
    const EstimatorSetup &s = *setup_;
    auto lo = [](int g0) { return Upper ? g0 : 0; };
    auto row = [&](int i) { return in + static_cast<ptrdiff_t>(i) * stride; };
    auto orow = [&](int i) { return out + static_cast<ptrdiff_t>(i) * stride; };
    auto put = [](double &o, double v) {
        if (Accumulate) o += v;
        else o = v;
    };
    const double u = t.uk;
    {
        const double c = t.c[0], sn = t.s[0];
        const double *__restrict i0 = row(0), *__restrict i1 = row(1), *__restrict i2 = row(2),
                     *__restrict i3 = row(3);
        double *__restrict o0 = orow(0), *__restrict o1 = orow(1), *__restrict o2 = orow(2),
               *__restrict o3 = orow(3);
        for (int q = 0; q < n; ++q) {  // lo(0) == 0
            const double v0 = c * i0[q] - sn * i1[q], v1 = sn * i0[q] + c * i1[q];
            put(o0[q], v0);
            put(o1[q], v1);
            put(o2[q], u * v0 + (c * i2[q] - sn * i3[q]));
            put(o3[q], u * v1 + (sn * i2[q] + c * i3[q]));
        }
    }
    auto rot = [&](int i, double c, double sn) {
        const double *__restrict ia = row(i), *__restrict ib = row(i + 1);
        double *__restrict oa = orow(i), *__restrict ob = orow(i + 1);
        for (int q = lo(i); q < n; ++q) {
            const double a = ia[q], b = ib[q];
            put(oa[q], c * a - sn * b);
            put(ob[q], sn * a + c * b);
        }
    };
    for (int h = 0; h < s.n_harmonic_pairs; ++h) rot(4 + 2 * h, t.c[1 + h], t.s[1 + h]);
    {
        const int p0 = s.poly_offset;
        const double *__restrict i0 = row(p0);
        double *__restrict o0 = orow(p0);
        if (s.n_poly == 1) {
            for (int q = lo(p0); q < n; ++q) put(o0[q], i0[q]);
        } else if (s.n_poly == 2) {
            const double *__restrict i1 = row(p0 + 1);
            double *__restrict o1 = orow(p0 + 1);
            for (int q = lo(p0); q < n; ++q) {
                put(o0[q], i0[q]);
                put(o1[q], u * i0[q] + i1[q]);
            }
        } else {
            const double *__restrict i1 = row(p0 + 1), *__restrict i2 = row(p0 + 2);
            double *__restrict o1 = orow(p0 + 1), *__restrict o2 = orow(p0 + 2);
            for (int q = lo(p0); q < n; ++q) {
                put(o0[q], i0[q]);
                put(o1[q], u * i0[q] + i1[q]);
                put(o2[q], u * u * i0[q] + 2.0 * u * i1[q] + i2[q]);
            }
        }
    }
    const int l0 = s.poly_offset + s.n_poly;
    for (int l = 0; l < s.n_lines; ++l) rot(l0 + 2 * l, t.c[s.cfg.harmonics + l], t.s[s.cfg.harmonics + l]);
}

}  // namespace gyrocal
