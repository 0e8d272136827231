// The decimated record that the ls estimator at sea solves over: one entry per block (the
// plain ls regression's blocks), holding the block means of the dither angle, of every gyro
// channel and of every gyro channel times tan(dither angle). Allocated once at create and
// bounded by max_record_s (docs/estimators.md, "Method ls at sea").
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

#include "gyrocal/gyrocal.h"
#include "internal/state_io.hpp"

namespace gyrocal {

// tan(x) for the per-sample kinematic products, without a libm call per sample. Dither angles
// are a few degrees: for |x| <= 0.1 rad (5.7 deg) the odd Taylor polynomial through x^15 is
// exact to rounding (the first dropped term is below 1e-19 of tan x), evaluated by Estrin's
// scheme so that few multiplies sit on the dependency chain; larger angles take std::tan.
inline double kinematic_tan(double x) {
    if (!(std::fabs(x) <= 0.1)) return std::tan(x);
    // tan x = x + x^3 P(x^2), P(z) = 1/3 + 2z/15 + 17z^2/315 + 62z^3/2835 + ...
    constexpr double c0 = 1.0 / 3.0, c1 = 2.0 / 15.0, c2 = 17.0 / 315.0, c3 = 62.0 / 2835.0,
                     c4 = 1382.0 / 155925.0, c5 = 21844.0 / 6081075.0, c6 = 929569.0 / 638512875.0;
    const double z = x * x, z2 = z * z, z4 = z2 * z2;
    const double p = (c0 + c1 * z) + z2 * (c2 + c3 * z) + z4 * ((c4 + c5 * z) + z2 * c6);
    return x + x * z * p;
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
    std::vector<double> tan_theta;  // mean tan(dither angle)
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
        tan_theta.assign(cap, 0.0);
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
    // sums: dither angle then the channels' rates; tsums: the channels' rate * tan(angle), then
    // tan(angle).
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
        tan_theta[b] = bad ? 0.0 : tsums[GYROCAL_MAX_CHANNELS] / L;
        for (int c = 0; c < channels; ++c) {
            g[c][b] = bad ? 0.0 : sums[1 + c] / L;
            gt[c][b] = bad ? 0.0 : tsums[c] / L;
        }
    }

    // Saved state (estimator_state.cpp): the count, the overflow flag and the n blocks held.
    // load() checks the counts only; the estimator checks the blocks' layout against the
    // regression's block grid.
    void save(StateWriter &w) const {
        const size_t nb = static_cast<size_t>(n);
        w.put(n);
        w.put_bool(overflow);
        w.put_vector(m, nb);
        w.put_vector(length, nb);
        w.put_vector(good, nb);
        w.put_vector(theta, nb);
        w.put_vector(tan_theta, nb);
        for (int c = 0; c < channels; ++c) {
            w.put_vector(g[c], nb);
            w.put_vector(gt[c], nb);
        }
    }
    bool load(StateReader &r) {
        r.get(n);
        r.get_bool(overflow);
        if (!r.ok()) return false;
        if (n < 0 || n > capacity || (overflow && n != capacity))
            return r.fail("sea record: block count out of range");
        const size_t nb = static_cast<size_t>(n);
        size_t got = 0;
        auto vec = [&](auto &v) {
            return r.get_vector(v, nb, got, "sea record: too many blocks") &&
                   (got == nb || r.fail("sea record: a column's length differs from the block count"));
        };
        if (!vec(m) || !vec(length) || !vec(good) || !vec(theta) || !vec(tan_theta)) return false;
        for (int c = 0; c < channels; ++c)
            if (!vec(g[c]) || !vec(gt[c])) return false;
        return true;
    }
};

}  // namespace gyrocal
