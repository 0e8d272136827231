// Isolated-spike detector (internal/spike_filter.hpp, docs/estimators.md "Spikes").
//
// Exactness: the Python reference (gyrocal/reference/spikes.py) takes the same decisions, so
// every quantity here is one IEEE operation in a fixed order: p = 2 h1 - h2 (2 h1 is exact, so
// even a fused multiply-add rounds it the same), r = x - p, a = |r|, the median is an element
// of the kept values (no arithmetic, and the same whatever their order), q a minimum (order
// free), T = max(15 med, 16 q). The AVX2 loop computes exactly these per lane.
#include "internal/spike_filter.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "internal/cpu_dispatch.hpp"

#if GYROCAL_HAVE_DISPATCH
#include <immintrin.h>
#endif

namespace gyrocal {

void SpikeFilter::configure(int n_series) {
    n_series_ = std::min(std::max(n_series, 0), kMaxSeries);
    reset();
}

void SpikeFilter::reset() {
    for (int k = 0; k < kMaxSeries; ++k) {
        h1_[k] = h2_[k] = 0.0;
        group_max_[k] = -1.0;
        threshold_[k] = kInf;
        quantum_[k] = kInf;
        warm_[k] = 0;
        run_[k] = 0;
        n_entries_[k] = 0;
    }
    m_ = 0;
}

namespace {

// The windows' medians (close_window) come from sorting each series' group maxima with a
// bitonic network: 80 min/max pairs with no data-dependent branch, the four series side by
// side (one AVX2 vector per slot). std::nth_element's branches mispredicted on noise and cost
// ~1 ns per pushed sample. A sort is exact, so the portable and the AVX2 network, and
// nth_element, give the same element.
struct Comparator {
    int i, l;
    bool ascending;
};
constexpr int kSlots = SpikeFilter::kEntries;
static_assert((kSlots & (kSlots - 1)) == 0, "the bitonic network needs a power of 2");
constexpr int kComparators = kSlots / 2 * 10;  // log2(16) (log2(16) + 1) / 2 stages of 8

struct Network {
    Comparator c[kComparators];
};
constexpr Network make_network() {
    Network net{};
    int n = 0;
    for (int k = 2; k <= kSlots; k *= 2)
        for (int j = k / 2; j > 0; j /= 2)
            for (int i = 0; i < kSlots; ++i)
                if ((i ^ j) > i) net.c[n++] = Comparator{i, i ^ j, (i & k) == 0};
    return net;
}
constexpr Network kNetwork = make_network();

void sort_slots_portable(double (*v)[kMaxSeries]) {
    for (const Comparator &c : kNetwork.c)
        for (int k = 0; k < kMaxSeries; ++k) {
            const double lo = std::min(v[c.i][k], v[c.l][k]), hi = std::max(v[c.i][k], v[c.l][k]);
            v[c.i][k] = c.ascending ? lo : hi;
            v[c.l][k] = c.ascending ? hi : lo;
        }
}

#if GYROCAL_HAVE_DISPATCH
__attribute__((target("avx2"))) void sort_slots_avx2(double (*v)[kMaxSeries]) {
    static_assert(kMaxSeries == 4, "one vector per slot");
    __m256d x[kSlots];
    for (int i = 0; i < kSlots; ++i) x[i] = _mm256_load_pd(v[i]);
#pragma GCC unroll 80
    for (int n = 0; n < kComparators; ++n) {
        const Comparator &c = kNetwork.c[n];
        // minpd/maxpd return the second operand on a tie: the values are equal then (no NaN
        // or signed zero among the maxima of |r|), so which one is irrelevant.
        const __m256d lo = _mm256_min_pd(x[c.i], x[c.l]), hi = _mm256_max_pd(x[c.i], x[c.l]);
        x[c.i] = c.ascending ? lo : hi;
        x[c.l] = c.ascending ? hi : lo;
    }
    for (int i = 0; i < kSlots; ++i) _mm256_store_pd(v[i], x[i]);
}
#endif

}  // namespace

void SpikeFilter::close_window() {
    // Slot i of every series, +inf beyond its n entries (they sort last, so index n / 2 is
    // one of the n).
    alignas(32) double v[kSlots][kMaxSeries];
    for (int i = 0; i < kSlots; ++i)
        for (int k = 0; k < kMaxSeries; ++k) v[i][k] = i < n_entries_[k] ? entries_[k][i] : kInf;
#if GYROCAL_HAVE_DISPATCH
    if (dispatch_isa() >= Isa::avx2) sort_slots_avx2(v);
    else
#endif
        sort_slots_portable(v);
    for (int k = 0; k < n_series_; ++k) {
        const int n = n_entries_[k];
        if (n >= kMinEntries) threshold_[k] = std::max(kMedianFactor * v[n / 2][k], kQuantumFactor * quantum_[k]);
        n_entries_[k] = 0;
    }
}

void SpikeFilter::end_sample() {
    ++m_;
    if (m_ % kGroup == 0) {
        for (int k = 0; k < n_series_; ++k) {
            if (group_max_[k] >= 0.0) entries_[k][n_entries_[k]++] = group_max_[k];
            group_max_[k] = -1.0;
        }
        if (m_ % kWindow == 0) close_window();
    }
}

bool SpikeFilter::step(const double *x, bool sample_bad, double limit) {
    const bool group_end = (m_ + 1) % kGroup == 0;  // quantum candidates: these samples only
    bool flagged = false;
    for (int k = 0; k < n_series_; ++k) {
        const double v = x[k];
        if (!(std::fabs(v) < (k == 0 ? kInf : limit))) {
            warm_[k] = 0;  // the history restarts after a bad value
            run_[k] = 0;
            continue;
        }
        if (warm_[k] < 2) {
            h2_[k] = h1_[k];
            h1_[k] = v;
            ++warm_[k];
            continue;
        }
        const double p = 2.0 * h1_[k] - h2_[k];
        const double a = std::fabs(v - p);
        if (a <= kMaxFinite && a > group_max_[k]) group_max_[k] = a;
        if (!(a <= threshold_[k])) {
            flagged = true;
            h2_[k] = h1_[k];
            h1_[k] = p;
            if (++run_[k] >= kMaxRun) {
                warm_[k] = 0;  // not isolated: restart the history from the next values
                run_[k] = 0;
            }
        } else {
            h2_[k] = h1_[k];
            h1_[k] = v;
            run_[k] = 0;
            // Quantum candidates: |r| above the rounding of x - (2 h1 - h2) itself (a
            // quantised series' "zero" second differences are ~1e-16 |x|, not 0).
            if (group_end && a > kRoundingFloor * std::fabs(v) && a < quantum_[k]) quantum_[k] = a;
        }
    }
    end_sample();
    return flagged && !sample_bad;
}

#if GYROCAL_HAVE_DISPATCH
__attribute__((target("avx2"))) int SpikeFilter::run_avx2(int j, int end, const double *dither,
                                                          std::ptrdiff_t dither_stride,
                                                          const double *gyro,
                                                          std::ptrdiff_t row_stride,
                                                          std::ptrdiff_t channel_stride,
                                                          double limit) {
    const int nch = n_series_ - 1;
    const __m256d abs_mask = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
    // |x| < lim per lane: the dither is only checked for finiteness, unused lanes hold 0.
    const __m256d lim = _mm256_set_pd(nch > 2 ? limit : kInf, nch > 1 ? limit : kInf,
                                      nch > 0 ? limit : kInf, kInf);
    const __m256d big = _mm256_set1_pd(kMaxFinite), floor = _mm256_set1_pd(kRoundingFloor);
    // a <= T and a finite in one comparison: a <= min(T, DBL_MAX)
    const __m256d inf = _mm256_set1_pd(kInf), thr = _mm256_min_pd(_mm256_load_pd(threshold_), big);
    __m256d h1 = _mm256_load_pd(h1_), h2 = _mm256_load_pd(h2_);
    __m256d q = _mm256_load_pd(quantum_), gmax = _mm256_load_pd(group_max_);
    const __m256d none = _mm256_set1_pd(-1.0);
    const int start = j;
    // Samples left in the current group of kGroup, this one included.
    int left = static_cast<int>(kGroup - m_ % kGroup);
    for (; j < end; ++j) {
        const double *row = gyro + static_cast<std::ptrdiff_t>(j) * row_stride;
        const double d = dither[static_cast<std::ptrdiff_t>(j) * dither_stride];
        const __m256d v = _mm256_set_pd(nch > 2 ? row[2 * channel_stride] : 0.0,
                                        nch > 1 ? row[channel_stride] : 0.0, row[0], d);
        const __m256d p = _mm256_sub_pd(_mm256_add_pd(h1, h1), h2);
        const __m256d av = _mm256_and_pd(v, abs_mask);
        const __m256d a = _mm256_and_pd(_mm256_sub_pd(v, p), abs_mask);
        __m256d ok = _mm256_cmp_pd(av, lim, _CMP_LT_OQ);
        ok = _mm256_and_pd(ok, _mm256_cmp_pd(a, thr, _CMP_LE_OQ));
        if (_mm256_movemask_pd(ok) != 0xF) break;  // this sample takes the exact slow step
        gmax = _mm256_max_pd(gmax, a);
        if (--left == 0) {
            alignas(32) double lanes[kMaxSeries];
            _mm256_store_pd(lanes, gmax);
            for (int k = 0; k < n_series_; ++k) entries_[k][n_entries_[k]++] = lanes[k];
            gmax = none;
            left = kGroup;
            const __m256d cand = _mm256_blendv_pd(inf, a, _mm256_cmp_pd(a, _mm256_mul_pd(floor, av), _CMP_GT_OQ));
            q = _mm256_min_pd(q, cand);
        }
        h2 = h1;
        h1 = v;
    }
    _mm256_store_pd(h1_, h1);
    _mm256_store_pd(h2_, h2);
    _mm256_store_pd(quantum_, q);
    _mm256_store_pd(group_max_, gmax);
    for (int k = 0; k < kMaxSeries; ++k) run_[k] = j > start ? 0 : run_[k];
    m_ += j - start;
    return j;
}

#else
int SpikeFilter::run_avx2(int j, int, const double *, std::ptrdiff_t, const double *,
                          std::ptrdiff_t, std::ptrdiff_t, double) {
    return j;
}
#endif

int SpikeFilter::scan(int count, const double *dither, std::ptrdiff_t dither_stride,
                      const double *gyro, std::ptrdiff_t row_stride, std::ptrdiff_t channel_stride,
                      double limit, unsigned char *bad) {
    const bool fast = GYROCAL_HAVE_DISPATCH && dispatch_isa() >= Isa::avx2;
    const int ns = n_series_;
    // Contiguous rows of every channel (numpy's layout): groups of four samples.
    const bool rows = ns >= 2 && dither_stride == 1 && row_stride == ns - 1 && (ns == 2 || channel_stride == 1);
    int spikes = 0;
    int j = 0;
    while (j < count) {
        bool warm = fast;
        for (int k = 0; k < ns && warm; ++k) warm = warm_[k] >= 2;
        if (warm) {
            // Up to the window's end: the threshold is constant inside a window.
            const int end = static_cast<int>(std::min<int64_t>(count, j + (kWindow - m_ % kWindow)));
            const int from = j;
            if (!rows) j = run_avx2(j, end, dither, dither_stride, gyro, row_stride, channel_stride, limit);
            else if (ns == 2) j = run_rows_avx2<1, false, true>(j, end, dither, gyro, limit, nullptr);
            else if (ns == 3) j = run_rows_avx2<2, false, true>(j, end, dither, gyro, limit, nullptr);
            else j = run_rows_avx2<3, false, true>(j, end, dither, gyro, limit, nullptr);
            if (j > from && m_ % kWindow == 0) close_window();
            if (j == end) continue;
            // else sample j needs the exact step
        }
        const std::ptrdiff_t jj = j;
        double x[kMaxSeries];
        x[0] = dither[jj * dither_stride];
        const double *row = gyro + jj * row_stride;
        for (int k = 1; k < ns; ++k) x[k] = row[(k - 1) * channel_stride];
        // A non-finite (or saturated gyro) value makes the sample bad already: not a spike.
        bool sample_bad = !(std::fabs(x[0]) < kInf);
        for (int k = 1; k < ns; ++k) sample_bad |= !(std::fabs(x[k]) < limit);
        if (step(x, sample_bad, limit)) {
            ++spikes;
            if (bad != nullptr) bad[j] = 1;
        }
        ++j;
    }
    return spikes;
}

// ---- saved state (docs/estimators.md "Pickling") ------------------------------------------
// All kMaxSeries lanes: the AVX2 path also moves the unused ones (their group maxima).

void SpikeFilter::save(StateWriter &w) const {
    w.put_array(h1_, kMaxSeries);
    w.put_array(h2_, kMaxSeries);
    w.put_array(threshold_, kMaxSeries);
    w.put_array(quantum_, kMaxSeries);
    w.put_array(group_max_, kMaxSeries);
    w.put_array(warm_, kMaxSeries);
    w.put_array(run_, kMaxSeries);
    w.put_array(n_entries_, kMaxSeries);
    for (int k = 0; k < kMaxSeries; ++k) w.put_array(entries_[k], static_cast<size_t>(n_entries_[k]));
    w.put(m_);
}

bool SpikeFilter::load(StateReader &r, int64_t used) {
    r.get_array(h1_, kMaxSeries);
    r.get_array(h2_, kMaxSeries);
    r.get_array(threshold_, kMaxSeries);
    r.get_array(quantum_, kMaxSeries);
    r.get_array(group_max_, kMaxSeries);
    r.get_array(warm_, kMaxSeries);
    r.get_array(run_, kMaxSeries);
    r.get_array(n_entries_, kMaxSeries);
    if (!r.ok()) return false;
    // Entries are added at group ends (of every series in use) and cleared at window ends:
    // more than the groups closed in this window would overrun entries_ at the next one.
    for (int k = 0; k < kMaxSeries; ++k) {
        if (warm_[k] < 0 || warm_[k] > 2 || run_[k] < 0 || run_[k] >= kMaxRun)
            return r.fail("spike filter: history counters out of range");
        if (n_entries_[k] < 0 || n_entries_[k] > (k < n_series_ ? static_cast<int>(used % kWindow) / kGroup : 0))
            return r.fail("spike filter: more window entries than closed groups");
        r.get_array(entries_[k], static_cast<size_t>(n_entries_[k]));
    }
    r.get(m_);
    if (!r.ok()) return false;
    if (m_ != used) return r.fail("spike filter: scanned samples disagree with the used samples");
    return true;
}

}  // namespace gyrocal
