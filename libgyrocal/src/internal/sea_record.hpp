// The decimated record that the ls estimator at sea solves over: one entry per block (the
// plain ls regression's blocks), holding the block means of the dither angle, of every gyro
// channel and of every gyro channel times tan(dither angle). Allocated once at create and
// bounded by max_record_s (docs/estimators.md, "Method ls at sea").
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "gyrocal/gyrocal.h"

namespace gyrocal {

// tan(x) for the per-sample kinematic products, without a libm call per sample. Dither angles
// are a few degrees, where the odd Taylor polynomial through x^23 is exact to rounding
// (|x| <= 0.25: the first dropped term is below 1e-19 of tan x); larger angles take std::tan.
inline double kinematic_tan(double x) {
    if (!(std::fabs(x) <= 0.25)) return std::tan(x);
    // tan x = x + x^3/3 + 2x^5/15 + 17x^7/315 + ...: the coefficients of x^3 ... x^23.
    static constexpr double c[11] = {
        1.0 / 3.0,
        2.0 / 15.0,
        17.0 / 315.0,
        62.0 / 2835.0,
        1382.0 / 155925.0,
        21844.0 / 6081075.0,
        929569.0 / 638512875.0,
        6404582.0 / 10854718875.0,
        443861162.0 / 1856156927625.0,
        18888466084.0 / 194896477400625.0,
        113927491862.0 / 2900518163668125.0,
    };
    const double x2 = x * x;
    double p = c[10];
    for (int k = 9; k >= 0; --k) p = p * x2 + c[k];
    return x + x * x2 * p;
}

struct SeaRecord {
    int channels = 0;
    int64_t capacity = 0;   // blocks
    int64_t n = 0;          // blocks appended
    bool overflow = false;  // a block arrived with the record full
    std::vector<int64_t> m;         // first used-sample index of the block
    std::vector<int> length;        // samples in the block
    std::vector<unsigned char> good;
    std::vector<double> theta;      // mean dither angle, rad
    std::vector<double> g[GYROCAL_MAX_CHANNELS];   // mean rate, rad/s
    std::vector<double> gt[GYROCAL_MAX_CHANNELS];  // mean rate * tan(dither angle), rad/s

    void configure(int nch, int64_t blocks) {
        channels = nch;
        capacity = blocks;
        const size_t cap = static_cast<size_t>(blocks);
        m.assign(cap, 0);
        length.assign(cap, 0);
        good.assign(cap, 0);
        theta.assign(cap, 0.0);
        for (int c = 0; c < GYROCAL_MAX_CHANNELS; ++c) {
            g[c].assign(c < nch ? cap : 0, 0.0);
            gt[c].assign(c < nch ? cap : 0, 0.0);
        }
        reset();
    }
    void reset() {
        n = 0;
        overflow = false;
    }
    // sums: dither angle then the channels' rates; tsums: the channels' rate * tan(angle).
    void append(int64_t first, int count, bool bad, const double *sums, const double *tsums) {
        if (n >= capacity) {
            overflow = true;
            return;
        }
        const size_t b = static_cast<size_t>(n++);
        m[b] = first;
        length[b] = count;
        good[b] = bad ? 0 : 1;
        const double L = static_cast<double>(count);
        theta[b] = bad ? 0.0 : sums[0] / L;
        for (int c = 0; c < channels; ++c) {
            g[c][b] = bad ? 0.0 : sums[1 + c] / L;
            gt[c][b] = bad ? 0.0 : tsums[c] / L;
        }
    }
};

}  // namespace gyrocal
