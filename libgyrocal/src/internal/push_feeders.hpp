// The two feeders of the estimator's period clock (docs/performance.md, "Lane sums"): push()
// checks a run of used samples (timestamps, values, spikes), then hands it to one of them.
//  - ls: every series (the dither angle and the rates, at sea the rate * tan(theta) sums too)
//    through the lane sums, in batches of whole blocks inside one period; each closed block
//    goes to the regression (and at sea to the record).
//  - paper: the lock-in takes the run whole (a paper run never crosses a period end), then
//    the dither angle's block sums go to the regression, in the same sample order.
// Both advance the clock and close blocks and periods on it; neither allocates.
#pragma once

#include <cstddef>

#include "internal/block_lanes.hpp"
#include "internal/estimator_setup.hpp"
#include "internal/lockin.hpp"
#include "internal/period_clock.hpp"
#include "internal/regression.hpp"
#include "internal/sea_record.hpp"

namespace gyrocal {

// One checked run: n used samples, sample j's angle at theta[j * theta_stride], its channel
// c at gyro[j * row_stride + c * channel_stride]; bad[j] != 0 for a sample to drop (any_bad
// false: bad[] is all 0). vector: the AVX2 lane kernel may read the arrays (block_lanes.hpp).
struct FeedRun {
    int n;
    const double *theta;
    std::ptrdiff_t theta_stride;
    const double *gyro;
    std::ptrdiff_t row_stride, channel_stride;
    const unsigned char *bad;
    bool any_bad;
    bool vector;
};

// ls: the lanes hold the open block's running sums between runs and pushes; sea_record is
// filled with every closed block when setup.sea.
void feed_ls(const EstimatorSetup &setup, PeriodClock &clock, Regression &regression, BlockLanes &lanes,
             SeaRecord &sea_record, const FeedRun &run);

// paper: run.n must not exceed clock.period_room(); rows of run.row_stride values (1 to 3
// of them used) with run.channel_stride 1.
void feed_paper(PeriodClock &clock, Regression &regression, LockIn &lockin, const FeedRun &run);

}  // namespace gyrocal
