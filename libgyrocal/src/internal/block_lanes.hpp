// The ls push's running block sums, kept as four lane sums per series so that four samples
// can be added at once (docs/performance.md, "Lane sums").
//
// Lane r of a series holds the sum, in sample order, of the block's samples at positions
// p = r (mod 4) (p counted from the block's first used sample). The block sum is formed once,
// at the block's close, as (lane 0 + lane 1) + (lane 2 + lane 3). Which lane a sample joins
// depends only on its place in the block, never on where a push call starts or ends, so the
// sums are bitwise the same for every chunking; and the AVX2 kernel (four aligned positions
// per vector) and the portable one (one sample at a time) do the same IEEE operations in the
// same order per lane, so every dispatch path gives the same bits. Built without FMA
// contraction (CMakeLists.txt) so no path fuses what another rounds twice.
#pragma once

#include <cstddef>

#include "internal/estimator_setup.hpp"

namespace gyrocal {

constexpr int kLanes = 4;
// Series: the dither angle, the gyro channels (padded to kMaxSeries), then each channel's
// rate * tan(angle) and tan(angle) itself (the sea sums; the layout of SeaRecord::append's
// tsums).
constexpr int kLaneSeries = 2 * kMaxSeries;

struct BlockLanes {
    alignas(32) double s[kLaneSeries][kLanes];

    void reset() {
        for (auto &series : s)
            for (double &v : series) v = 0.0;
    }
    // The block's sums, sums[k] for lane series k.
    void combine(double *sums) const {
        for (int k = 0; k < kLaneSeries; ++k) sums[k] = (s[k][0] + s[k][1]) + (s[k][2] + s[k][3]);
    }
};

// Adds consecutive pieces of input to the lanes: piece k has len[k] samples, the first
// starting at block position pos0, every other one at position 0 of a new block. Every piece
// but the last, and the last too unless last_open, ends its block: that block's sums go to
// sums[k] (BlockLanes::combine: sums[k][s] for lane series s) and the lanes restart at 0.
// Sample j's angle is at theta[j * theta_stride], its channel c at
// gyro[j * row_stride + c * channel_stride]. sea: also the sea sums (else those lanes stay 0).
// vector: the caller has checked that the AVX2 kernel may run (dispatch_isa() >= avx2,
// theta_stride 1, rows of exactly nch contiguous values).
void add_pieces_to_lanes(BlockLanes &lanes, int nch, bool sea, bool vector, const double *theta,
                         std::ptrdiff_t theta_stride, const double *gyro, std::ptrdiff_t row_stride,
                         std::ptrdiff_t channel_stride, const int *len, int n_pieces,
                         bool last_open, int pos0, double (*sums)[kLaneSeries]);

}  // namespace gyrocal
