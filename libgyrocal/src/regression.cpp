// The regression's configuration and its period boundaries (regression.hpp).
#include <cmath>
#include <cstring>

#include "internal/regression.hpp"
#include "internal/solve_workspace.hpp"

namespace gyrocal {

Regression::Regression() = default;
Regression::~Regression() = default;

void Regression::configure(const EstimatorSetup &setup, int n_series, bool need_noise) {
    setup_ = &setup;
    n_series_ = n_series;
    need_noise_ = need_noise;
    if (!ws_) ws_.reset(new SolveWorkspace());
    full_block_ = setup.block_length;
    inv_full_block_ = 1.0 / static_cast<double>(full_block_);
    // Everything the blocks, the taper and the noise batches will ever need is allocated here, once.
    const int max_period = static_cast<int>(std::ceil(setup.samples_per_period)) + 1;
    const int max_blocks = max_period / setup.block_length + 2;
    regressors_.configure(setup, need_noise, max_blocks);
    maps_.configure(setup, regressors_);
    normals_.configure(setup, regressors_, maps_, n_series, need_noise);
    taper_.configure(setup.cfg.taper_periods, max_blocks, n_series);
    noise_.configure(setup.n_regressors, n_series, need_noise);
}

void Regression::reset(const PeriodClock &clock) {
    normals_.reset();
    noise_.reset();
    start_period(clock);
}

void Regression::start_period(const PeriodClock &clock) {
    normals_.start_period(clock);
    taper_.start(clock.period_start(), clock.period_length());
    std::memset(block_sum_, 0, sizeof block_sum_);
    block_bad_ = false;
}

// The out-of-line part of close_block(): the period's end.
void Regression::end_period(PeriodClock &clock) {
    normals_.close_period(clock, taper_.current(), noise_);
    taper_.commit(clock.period_index());
    clock.next_period();
    start_period(clock);
}

}  // namespace gyrocal
