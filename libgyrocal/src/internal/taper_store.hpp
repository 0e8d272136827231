// The taper store (docs/estimators.md, "Method ls", taper): the block means of the current
// period, of the first R and of the last R complete periods, so that solve() can weight the
// blocks of the raised-cosine ramps once the record's end is known. Fixed storage, allocated
// at configure(); a period trades buffers with its ring slot, so nothing is copied per period
// after the first R.
#pragma once

#include <cstddef>
#include <cstdint>
#include <utility>
#include <vector>

namespace gyrocal {

// The blocks of one period: only the data side (the regressors follow from the period's
// start and length). The current period's store is also what the normals form b from.
struct PeriodStore {
    int n_blocks = 0;
    int64_t start = 0;          // first used-sample index of the period
    int64_t length = 0;         // its length in samples
    std::vector<double> y;      // n_blocks x n_series block means (0 for a dropped block)
    std::vector<unsigned char> bad;  // 1 for a dropped block
};

class TaperStore {
public:
    // taper: R periods kept at each end; max_blocks: the most blocks a period can have.
    void configure(int taper, int max_blocks, int n_series);

    int taper() const { return taper_; }
    int max_blocks() const { return static_cast<int>(current_.bad.size()); }
    PeriodStore &current() { return current_; }
    const PeriodStore &current() const { return current_; }
    // The current period begins: no blocks yet.
    void start(int64_t start, int64_t length) {
        current_.n_blocks = 0;
        current_.start = start;
        current_.length = length;
    }
    // Keeps the completed period `index` (the current one) if it is among the first R, and
    // for the ring of the last R.
    void commit(int64_t index) {
        if (taper_ > 0) {
            // The first R periods are copied once; every period then trades buffers with its
            // ring slot (the old slot's contents are overwritten by the next period's blocks).
            if (index < taper_) first_[static_cast<size_t>(index)] = current_;
            std::swap(ring_[static_cast<size_t>(index % taper_)], current_);
        }
    }
    // Complete period k of `periods`, if stored (one of the first or last R), else nullptr.
    const PeriodStore *stored(int64_t k, int64_t periods) const {
        if (k < taper_) return &first_[static_cast<size_t>(k)];
        if (k >= periods - taper_) return &ring_[static_cast<size_t>(k % taper_)];
        return nullptr;
    }

private:
    friend class RegressionState;  // the saved state (regression_state.cpp)
    int taper_ = 0;
    PeriodStore current_;
    std::vector<PeriodStore> first_;
    std::vector<PeriodStore> ring_;
};

}  // namespace gyrocal
