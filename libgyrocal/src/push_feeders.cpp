// The ls and paper feeders (push_feeders.hpp).
#include <algorithm>

#include "internal/push_feeders.hpp"

namespace gyrocal {

// In batches of blocks inside one period (so every block but the batch's first is D samples,
// or shorter at the period's end): the lane kernel adds the batch and returns the sums of the
// blocks it completed, which are then closed in order. A block with a bad sample is dropped
// whole (its sums are formed but never read).
void feed_ls(const EstimatorSetup &s, PeriodClock &clock, Regression &reg, BlockLanes &lanes,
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

void feed_paper(PeriodClock &clock, Regression &reg, LockIn &lockin, const FeedRun &run) {
    const int done = run.n;
    const int row = static_cast<int>(run.row_stride);
    const unsigned char *bad = run.bad;
    lockin.run(done, run.gyro, row, row, bad);
    for (int j = 0; j < done;) {
        const int piece = static_cast<int>(std::min<int64_t>(done - j, clock.block_room()));
        double theta_sum[kMaxSeries];
        for (int k = 0; k < kMaxSeries; ++k) theta_sum[k] = reg.block_sums()[k];
        bool piece_bad = false;
        for (int q = j; q < j + piece; ++q) {
            theta_sum[0] += run.theta[q];
            piece_bad |= bad[q] != 0;
        }
        reg.add_run(clock, theta_sum, piece, piece_bad);
        j += piece;
        if (clock.block_full() && reg.close_block(clock))
            lockin.close_period(reg.periods(), clock.used_samples());
    }
}

}  // namespace gyrocal
