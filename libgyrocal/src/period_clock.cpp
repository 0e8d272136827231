// The period clock's check of a loaded state (the rest is inline in period_clock.hpp).
#include "internal/period_clock.hpp"

namespace gyrocal {

// Every index follows from the period number and the samples of the current block
// (start_period / next_block), so a state off that layout is refused before any of it can
// index an array. The period number is bounded so no product overflows.
const char *PeriodClock::check(int64_t periods, int max_blocks) const {
    if (periods < 0 || period_index_ != periods || !((static_cast<double>(periods) + 1.0) * n0_ < 0x1p61))
        return "regression: period count out of range";
    const int64_t k = period_index_;
    const int64_t start = k == 0 ? 0 : round_half_away(static_cast<double>(k) * n0_);
    if (period_start_ != start || period_end_ != round_half_away(static_cast<double>(k + 1) * n0_) ||
        period_length_ != period_end_ - period_start_ || period_length_ < 1 || period_length_ > max_period_)
        return "regression: the current period is off the period grid";
    const int64_t D = full_block_;
    if (block_index_ < 0 || block_index_ >= max_blocks ||
        block_start_ != period_start_ + static_cast<int64_t>(block_index_) * D || block_start_ >= period_end_ ||
        block_end_ != std::min<int64_t>(block_start_ + D, period_end_))
        return "regression: the current block is off the block grid";
    if (block_count_ < 0 || block_count_ >= block_end_ - block_start_ || m_ != block_start_ + block_count_)
        return "regression: sample count of the current block out of range";
    return nullptr;
}

}  // namespace gyrocal
