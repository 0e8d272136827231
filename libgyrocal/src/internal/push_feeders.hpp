// The two feeders of the estimator's period clock (docs/performance.md, "Lane sums"): push()
// checks a run of used samples (timestamps, values, spikes), then hands it to one of them.
//  - ls: every series (the dither angle and the rates, at sea the rate * tan(theta) sums too)
//    through the lane sums, in batches of whole blocks inside one period; each closed block
//    goes to the regression (and at sea to the record).
//  - paper: the lock-in takes the run whole (a paper run never crosses a period end) and
//    forms the dither angle's block sums on the way, which then go to the regression.
// Both advance the clock and close blocks and periods on it; neither allocates.
#pragma once

#include <algorithm>
#include <cstddef>

#include "internal/block_lanes.hpp"
#include "internal/estimator_setup.hpp"
#include "internal/lockin.hpp"
#include "internal/period_clock.hpp"
#include "internal/regression.hpp"
#include "internal/sea_record.hpp"

namespace gyrocal {

// The longest run push() hands a feeder (samples).
constexpr int kMaxFeedRun = 256;

// One checked run: n used samples, sample j's angle at theta[j * theta_stride], its channel
// c at gyro[j * row_stride + c * channel_stride]; bad[j] != 0 for a sample to drop (any_bad
// false: bad[] is all 0). vector: the AVX2 lane kernel may read the arrays (block_lanes.hpp).
struct FeedRun {
    int n;  // 1..kMaxFeedRun
    const double *theta;
    std::ptrdiff_t theta_stride;
    const double *gyro;
    std::ptrdiff_t row_stride, channel_stride;
    const unsigned char *bad;
    bool any_bad;
    bool vector;
};

// ls: the lanes hold the open block's running sums between runs and pushes; sea_record is
// filled with every closed block when setup.sea. Inline: in push()'s loop it runs ~1.5 %
// faster than called out of line (ls, 3 channels, 2 lines).
// In batches of blocks inside one period (so every block but the batch's first is D samples,
// or shorter at the period's end): the lane kernel adds the batch and returns the sums of the
// blocks it completed, which are then closed in order. A block with a bad sample is dropped
// whole (its sums are formed but never read).
inline void feed_ls(const EstimatorSetup &s, PeriodClock &clock, Regression &reg, BlockLanes &lanes,
             SeaRecord &sea_record, const FeedRun &run) {
    constexpr int kBatch = 32;
    int len[kBatch];
    double block_sums[kBatch][kLaneSeries];
    const int D = clock.block_length();
    const int nch = s.cfg.channels;
    const int done = run.n;
    const unsigned char *bad = run.bad;
    for (int j = 0; j < done;) {
        const int avail = static_cast<int>(std::min<int64_t>(done - j, clock.period_room()));
        int n_pieces = 0, taken = 0;
        const int64_t period_room = clock.period_room();
        int64_t block_room = clock.block_room();
        bool last_open = false;
        while (taken < avail && n_pieces < kBatch) {
            const int piece = static_cast<int>(std::min<int64_t>(avail - taken, block_room));
            len[n_pieces++] = piece;
            taken += piece;
            last_open = piece < block_room;
            // the next block: D samples, or up to the period's end
            block_room = std::min<int64_t>(D, period_room - taken);
        }
        add_pieces_to_lanes(lanes, nch, s.sea, run.vector, run.theta + static_cast<std::ptrdiff_t>(j) * run.theta_stride,
                            run.theta_stride, run.gyro + static_cast<std::ptrdiff_t>(j) * run.row_stride,
                            run.row_stride, run.channel_stride, len, n_pieces, last_open, clock.block_count(),
                            block_sums);
        for (int k = 0; k < n_pieces; ++k) {
            bool piece_bad = false;
            if (run.any_bad)
                for (int q = j; q < j + len[k]; ++q) piece_bad |= bad[q] != 0;
            j += len[k];
            if (k == n_pieces - 1 && last_open) {
                // The block goes on in the next run or push: its sums stay in the lanes.
                reg.add_run(clock, reg.block_sums(), len[k], piece_bad);
                break;
            }
            reg.add_run(clock, block_sums[k], len[k], piece_bad);
            if (s.sea)
                sea_record.append(clock.block_start(), clock.block_count(), reg.block_bad(), block_sums[k],
                                  block_sums[k] + kMaxSeries);
            reg.close_block(clock);
        }
    }
}


// paper: run.n must not exceed clock.period_room(); rows of run.row_stride values (1 to 3
// of them used) with run.channel_stride 1.
void feed_paper(PeriodClock &clock, Regression &regression, LockIn &lockin, const FeedRun &run);

}  // namespace gyrocal
