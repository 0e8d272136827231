// The taper store's allocation (the rest is inline in taper_store.hpp).
#include "internal/taper_store.hpp"

namespace gyrocal {

void TaperStore::configure(int taper, int max_blocks, int n_series) {
    taper_ = taper;
    auto shape = [&](PeriodStore &p) {
        p.n_blocks = 0;
        p.y.assign(static_cast<size_t>(max_blocks) * static_cast<size_t>(n_series), 0.0);
        p.bad.assign(static_cast<size_t>(max_blocks), 0);
    };
    shape(current_);
    first_.assign(static_cast<size_t>(taper_), PeriodStore());
    ring_.assign(static_cast<size_t>(taper_), PeriodStore());
    for (auto &p : first_) shape(p);
    for (auto &p : ring_) shape(p);
}

}  // namespace gyrocal
