// Isolated-spike detector (internal/spike_filter.hpp, docs/estimators.md "Spikes").
//
// Exactness: the Python reference (gyrocal/reference/spikes.py) takes the same decisions, so
// every quantity here is one IEEE operation in a fixed order: p = 2 h1 - h2 (2 h1 is exact, so
// even a fused multiply-add rounds it the same), r = x - p, a = |r|, the median is an element
// of the kept values (no arithmetic), T = max(15 med, 16 q).
#include "internal/spike_filter.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace gyrocal {

namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr double kMaxFinite = std::numeric_limits<double>::max();
constexpr double kRoundingFloor = 0x1p-36;  // ~1.5e-11, 3e4 x the rounding of r
}  // namespace

void SpikeFilter::configure(int n_series) {
    n_series_ = std::min(std::max(n_series, 0), kMaxSeries);
    reset();
}

void SpikeFilter::reset() {
    for (Series &s : series_) {
        s.h1 = s.h2 = 0.0;
        s.threshold = kInf;
        s.quantum = kInf;
        s.warm = 0;
        s.run = 0;
        s.n_entries = 0;
    }
    m_ = 0;
}

void SpikeFilter::close_window() {
    for (int k = 0; k < n_series_; ++k) {
        Series &s = series_[k];
        if (s.n_entries >= kMinEntries) {
            double *mid = s.entries + s.n_entries / 2;
            std::nth_element(s.entries, mid, s.entries + s.n_entries);
            s.threshold = std::max(kMedianFactor * *mid, kQuantumFactor * s.quantum);
        }
        s.n_entries = 0;
    }
}

int SpikeFilter::scan(int count, const double *dither, std::ptrdiff_t dither_stride,
                      const double *gyro, std::ptrdiff_t row_stride, std::ptrdiff_t channel_stride,
                      double limit, unsigned char *bad) {
    int spikes = 0;
    const int ns = n_series_;
    for (int j = 0; j < count; ++j) {
        const std::ptrdiff_t jj = j;
        double x[kMaxSeries];
        x[0] = dither[jj * dither_stride];
        const double *row = gyro + jj * row_stride;
        for (int k = 1; k < ns; ++k) x[k] = row[(k - 1) * channel_stride];
        // A non-finite (or saturated gyro) value makes the sample bad already: not a spike.
        bool sample_bad = !(std::fabs(x[0]) < kInf);
        for (int k = 1; k < ns; ++k) sample_bad |= !(std::fabs(x[k]) < limit);
        const bool keep_entry = (m_ % kEntryStride) == 0;
        bool flagged = false;
        for (int k = 0; k < ns; ++k) {
            Series &s = series_[k];
            const double v = x[k];
            if (!(std::fabs(v) < (k == 0 ? kInf : limit))) {
                s.warm = 0;  // the history restarts after a bad value
                s.run = 0;
                continue;
            }
            if (s.warm < 2) {
                s.h2 = s.h1;
                s.h1 = v;
                ++s.warm;
                continue;
            }
            const double p = 2.0 * s.h1 - s.h2;
            const double a = std::fabs(v - p);
            if (keep_entry && a <= kMaxFinite) s.entries[s.n_entries++] = a;
            if (!(a <= s.threshold)) {
                flagged = true;
                s.h2 = s.h1;
                s.h1 = p;
                if (++s.run >= kMaxRun) {
                    s.warm = 0;  // not isolated: restart the history from the next values
                    s.run = 0;
                }
            } else {
                s.h2 = s.h1;
                s.h1 = v;
                s.run = 0;
                // Quantum candidates: |r| above the rounding of x - (2 h1 - h2) itself (a
                // quantised series' "zero" second differences are ~1e-16 |x|, not 0).
                if (a > kRoundingFloor * std::fabs(v) && a < s.quantum) s.quantum = a;
            }
        }
        if (flagged && !sample_bad) {
            ++spikes;
            if (bad != nullptr) bad[j] = 1;
        }
        ++m_;
        if (m_ % kWindow == 0) close_window();
    }
    return spikes;
}

}  // namespace gyrocal
