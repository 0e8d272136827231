// A cascade of second-order sections run on several independent signals ("lanes") at once,
// in scipy's transposed direct form II. Lanes are innermost so the compiler vectorises across
// them. Used by gyrocal_sosfilt; the lock-in has its own loops (lockin.cpp) with a
// regrouped recurrence.
#pragma once

#include <cstddef>

#include "internal/butterworth.hpp"

namespace gyrocal {

template <int MaxLanes>
struct SosCascade {
    int sections = 0;
    int lanes = 0;
    double b0[kButterMaxSections], b1[kButterMaxSections], b2[kButterMaxSections];
    double a1[kButterMaxSections], a2[kButterMaxSections];
    double z1[kButterMaxSections][MaxLanes];
    double z2[kButterMaxSections][MaxLanes];

    // sos rows are [b0 b1 b2 a0 a1 a2]; a0 must be 1 (checked by the caller).
    void configure(const double *sos, int n_sections, int n_lanes) {
        sections = n_sections;
        lanes = n_lanes;
        for (int s = 0; s < sections; ++s) {
            b0[s] = sos[6 * s + 0];
            b1[s] = sos[6 * s + 1];
            b2[s] = sos[6 * s + 2];
            a1[s] = sos[6 * s + 4];
            a2[s] = sos[6 * s + 5];
        }
        reset();
    }

    void reset() {
        for (int s = 0; s < kButterMaxSections; ++s)
            for (int l = 0; l < MaxLanes; ++l) z1[s][l] = z2[s][l] = 0.0;
    }

    // x: lane inputs, overwritten by the lane outputs.
    inline void step(double *x) {
        for (int s = 0; s < sections; ++s) {
            const double c0 = b0[s], c1 = b1[s], c2 = b2[s], d1 = a1[s], d2 = a2[s];
            double *w1 = z1[s];
            double *w2 = z2[s];
            for (int l = 0; l < MaxLanes; ++l) {
                const double in = x[l];
                const double out = c0 * in + w1[l];
                w1[l] = c1 * in - d1 * out + w2[l];
                w2[l] = c2 * in - d2 * out;
                x[l] = out;
            }
        }
    }
};

}  // namespace gyrocal
