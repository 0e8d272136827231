// The ls and paper feeders (push_feeders.hpp).
#include <algorithm>

#include "internal/push_feeders.hpp"

namespace gyrocal {

void feed_paper(PeriodClock &clock, Regression &reg, LockIn &lockin, const FeedRun &run) {
    const int done = run.n;
    const int row = static_cast<int>(run.row_stride);
    const unsigned char *bad = run.bad;
    // The lock-in forms the dither angle's block sums as it filters (LockIn::AngleSums).
    double sums[kMaxFeedRun + 2];
    const int D = clock.block_length();
    lockin.run(done, run.gyro, row, row, bad,
               {run.theta, reg.block_sums()[0], static_cast<int>(clock.block_room()), D, sums});
    int b = 0;
    for (int j = 0; j < done;) {
        const int piece = static_cast<int>(std::min<int64_t>(done - j, clock.block_room()));
        double theta_sum[kMaxSeries];
        for (int k = 0; k < kMaxSeries; ++k) theta_sum[k] = reg.block_sums()[k];
        theta_sum[0] = sums[b++];
        bool piece_bad = false;
        if (run.any_bad)
            for (int q = j; q < j + piece; ++q) piece_bad |= bad[q] != 0;
        reg.add_run(clock, theta_sum, piece, piece_bad);
        j += piece;
        if (clock.block_full() && reg.close_block(clock))
            lockin.close_period(reg.periods(), clock.used_samples());
    }
}

}  // namespace gyrocal
