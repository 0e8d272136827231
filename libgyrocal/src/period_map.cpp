// The period map T_k and its products (period_map.hpp).
#include <complex>

#include "internal/period_map.hpp"

namespace gyrocal {

// T_k of the period starting at used sample `start`: every regressor of the period is this
// fixed linear map of the same regressor laid out from tau = 0 (phasor rotations by w tau_k,
// and u -> u_k + u for the ramp and polynomial terms).
PeriodMap PeriodMaps::map(int64_t start) const {
    PeriodMap t;
    t.uk = static_cast<double>(start) / setup_->samples_per_period;
    const double tau = static_cast<double>(start) * setup_->dt;
    const double *omega = regressors_->omega();
    for (int f = 0; f < regressors_->n_freq(); ++f) {
        const std::complex<double> p = std::polar(1.0, omega[f] * tau);
        t.c[f] = p.real();
        t.s[f] = p.imag();
    }
    return t;
}

// out_i[q] += (in_i T^T)[q] for every row i of the P x P matrix `in`, only for the columns q of
// the block upper triangle (from the first column of row i's diagonal block of T): the same
// maps as apply() as column operations along each row, so all accesses are contiguous.
void PeriodMaps::right_upper(const PeriodMap &t, const double *in, double *out) const {
    const EstimatorSetup &s = *setup_;
    const int P = s.n_regressors;
    const int p0 = s.poly_offset, np = s.n_poly, l0 = p0 + np;
    const int nh = s.n_harmonic_pairs, nl = s.n_lines;
    const double u = t.uk;
    const double c0 = t.c[0], s0 = t.s[0];
    const double *__restrict hc = t.c + 1, *__restrict hs = t.s + 1;
    const double *__restrict lc = t.c + s.cfg.harmonics, *__restrict ls = t.s + s.cfg.harmonics;
    for (int i = 0; i < P; ++i) {
        const double *__restrict x = in + static_cast<ptrdiff_t>(i) * P;
        double *__restrict o = out + static_cast<ptrdiff_t>(i) * P;
        const int g = i < 4 ? 0 : i < p0 ? 4 + ((i - 4) & ~1) : i < l0 ? p0 : l0 + ((i - l0) & ~1);
        if (g == 0) {
            const double v0 = c0 * x[0] - s0 * x[1], v1 = s0 * x[0] + c0 * x[1];
            o[0] += v0;
            o[1] += v1;
            o[2] += u * v0 + (c0 * x[2] - s0 * x[3]);
            o[3] += u * v1 + (s0 * x[2] + c0 * x[3]);
        }
        if (g < p0) {
            for (int h = g <= 4 ? 0 : (g - 4) / 2; h < nh; ++h) {
                const double a = x[4 + 2 * h], b = x[5 + 2 * h];
                o[4 + 2 * h] += hc[h] * a - hs[h] * b;
                o[5 + 2 * h] += hs[h] * a + hc[h] * b;
            }
        }
        if (g <= p0) {
            o[p0] += x[p0];
            if (np == 2) {
                o[p0 + 1] += u * x[p0] + x[p0 + 1];
            } else if (np == 3) {
                o[p0 + 1] += u * x[p0] + x[p0 + 1];
                o[p0 + 2] += u * u * x[p0] + 2.0 * u * x[p0 + 1] + x[p0 + 2];
            }
        }
        const double *__restrict xl = x + l0;
        double *__restrict ol = o + l0;
        for (int l = g <= l0 ? 0 : (g - l0) / 2; l < nl; ++l) {
            const double a = xl[2 * l], b = xl[2 * l + 1];
            ol[2 * l] += lc[l] * a - ls[l] * b;
            ol[2 * l + 1] += ls[l] * a + lc[l] * b;
        }
    }
}

}  // namespace gyrocal
