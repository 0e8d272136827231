// The spike filter's AVX2 kernel for contiguous rows (internal/spike_filter.hpp), and push()'s
// time check fused into it (scan_clean_rows): the one pass over a run that checks its times
// and values and tests it for spikes, where two passes (check, then spike test) read the
// record twice (docs/performance.md, "Fused check").
//
// Exactness as in spike_filter.cpp: every quantity is the IEEE operation of step() (and, for
// the time check, of the push loop's gather()), in the same order, so a clean sample moves
// the state exactly as step() would and the first sample that is not clean is left to the
// exact path.
#include <algorithm>
#include <cmath>
#include <limits>

#include "internal/cpu_dispatch.hpp"
#include "internal/spike_filter.hpp"

#if GYROCAL_HAVE_DISPATCH
#include <immintrin.h>
#endif

namespace gyrocal {

#if GYROCAL_HAVE_DISPATCH
namespace {
// Folds the four-sample maxima (lane e of the dither vector: series 0; element e of gyro
// vector k: channel (4k + e) % NCH) into the per-series maxima gmax (lane = series); a
// maximum does not depend on the order. Resets them to "none".
template <int NCH>
__attribute__((target("avx2"), always_inline)) inline __m256d fold_max(__m256d gmax, __m256d &gmax_d,
                                                                        __m256d *gmax_g) {
    alignas(32) double gs[kMaxSeries], d[4], g[4 * NCH];
    _mm256_store_pd(gs, gmax);
    _mm256_store_pd(d, gmax_d);
    for (int k = 0; k < NCH; ++k) _mm256_store_pd(g + 4 * k, gmax_g[k]);
    for (int e = 0; e < 4; ++e) gs[0] = std::max(gs[0], d[e]);
    for (int e = 0; e < 4 * NCH; ++e) gs[1 + e % NCH] = std::max(gs[1 + e % NCH], g[e]);
    const __m256d none = _mm256_set1_pd(-1.0);
    gmax_d = none;
    for (int k = 0; k < NCH; ++k) gmax_g[k] = none;
    return _mm256_load_pd(gs);
}

// Sample i of contiguous input in series layout (lane k = series k, unused lanes 0).
template <int NCH>
__attribute__((target("avx2"), always_inline)) inline __m256d sample_vector(const double *dither,
                                                                             const double *gyro, int i) {
    const double *r = gyro + NCH * static_cast<std::ptrdiff_t>(i);
    return _mm256_set_pd(NCH > 2 ? r[NCH > 2 ? 2 : 0] : 0.0, NCH > 1 ? r[NCH > 1 ? 1 : 0] : 0.0, r[0], dither[i]);
}
}  // namespace

template <int NCH, bool Timed, bool Limited>
__attribute__((target("avx2"))) int SpikeFilter::run_rows_avx2(int j, int end, const double *dither,
                                                               const double *gyro, double limit,
                                                               const TimeGrid *grid) {
    const __m256d abs_mask = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
    const __m256d big = _mm256_set1_pd(kMaxFinite), floor = _mm256_set1_pd(kRoundingFloor);
    const __m256d inf = _mm256_set1_pd(kInf), none = _mm256_set1_pd(-1.0);
    // Series layout (lane k = series k), for single samples, as run_avx2.
    const __m256d lim = _mm256_set_pd(NCH > 2 ? limit : kInf, NCH > 1 ? limit : kInf, limit, kInf);
    const __m256d thr = _mm256_min_pd(_mm256_load_pd(threshold_), big);
    // Row layout, for groups of four: one dither vector (four samples) and NCH gyro vectors
    // whose element e is channel (4k + e) % NCH.
    const __m256d thr_d = _mm256_set1_pd(std::min(threshold_[0], kMaxFinite));
    const __m256d lim_g = _mm256_set1_pd(limit);
    __m256d thr_g[NCH];
    for (int k = 0; k < NCH; ++k) {
        alignas(32) double t[4];
        for (int e = 0; e < 4; ++e) t[e] = std::min(threshold_[1 + (4 * k + e) % NCH], kMaxFinite);
        thr_g[k] = _mm256_load_pd(t);
    }
    __m256d h1 = _mm256_load_pd(h1_), h2 = _mm256_load_pd(h2_);
    __m256d q = _mm256_load_pd(quantum_), gmax = _mm256_load_pd(group_max_);
    __m256d gmax_d = none, gmax_g[NCH];
    for (int k = 0; k < NCH; ++k) gmax_g[k] = none;
    // Timed: push()'s timestamp check, four samples at a time as check_contiguous_avx2 does
    // (expected = t_first + double(m) dt, m + k exact, no FMA in this target: the same bits).
    const double *times = Timed ? grid->t : nullptr;
    const double t_first = Timed ? grid->t_first : 0.0, dt = Timed ? grid->dt : 0.0;
    const double tol = Timed ? grid->tol : 0.0;
    const int64_t m0 = Timed ? grid->m0 : 0;
    const __m256d v_t0 = _mm256_set1_pd(t_first), v_dt = _mm256_set1_pd(dt), v_tol = _mm256_set1_pd(tol);
    // m0 + j + (0, 1, 2, 3), moved with j (integers below 2^53: every sum is exact)
    __m256d m4 = _mm256_add_pd(_mm256_set1_pd(static_cast<double>(m0 + j)), _mm256_set_pd(3.0, 2.0, 1.0, 0.0));
    const __m256d four = _mm256_set1_pd(4.0), one = _mm256_set1_pd(1.0);
    const int start = j;
    bool h_stale = false;  // h1, h2 not kept since the last group of four: they are the input
    int singles = 0;       // samples to take singly (after a group of four that failed)
    // Samples left in the current group of kGroup, this one included.
    int left = static_cast<int>(kGroup - m_ % kGroup);
    while (j < end) {
        if (singles == 0 && j - start >= 2 && left >= 4 && end - j >= 4) {
            // Samples j..j+3; their predecessors j-1, j-2 passed in this call, so the history
            // is the input (2 h1 - h2 on the same values, the same IEEE operations).
            const double *d = dither + j, *g = gyro + NCH * static_cast<std::ptrdiff_t>(j);
            if (Timed) {
                // The first read of the record (it usually comes from memory): ahead as the
                // separate check did.
                constexpr int kAhead = 256;
                _mm_prefetch(reinterpret_cast<const char *>(times + j + kAhead), _MM_HINT_T0);
                _mm_prefetch(reinterpret_cast<const char *>(d + kAhead), _MM_HINT_T0);
                for (int c = 0; c < NCH; ++c)
                    _mm_prefetch(reinterpret_cast<const char *>(g + NCH * kAhead + 8 * c), _MM_HINT_T0);
            }
            // a <= min(T, DBL_MAX) also says the value is finite (the history is, and x - p is
            // inf or NaN for a non-finite x), so a value needs no test of its own but the
            // saturation limit (Limited: limit < inf), taken on the largest magnitude (a maximum
            // of finite values is exact; a non-finite one has failed its a test).
            const __m256d vd = _mm256_loadu_pd(d), d1 = _mm256_loadu_pd(d - 1);
            const __m256d ad = _mm256_and_pd(_mm256_sub_pd(vd, _mm256_sub_pd(_mm256_add_pd(d1, d1), _mm256_loadu_pd(d - 2))), abs_mask);
            __m256d ok = _mm256_cmp_pd(ad, thr_d, _CMP_LE_OQ);
            __m256d ag[NCH], vmax = _mm256_setzero_pd();
            for (int k = 0; k < NCH; ++k) {
                const __m256d vg = _mm256_loadu_pd(g + 4 * k), g1 = _mm256_loadu_pd(g + 4 * k - NCH);
                ag[k] = _mm256_and_pd(_mm256_sub_pd(vg, _mm256_sub_pd(_mm256_add_pd(g1, g1), _mm256_loadu_pd(g + 4 * k - 2 * NCH))), abs_mask);
                if (Limited) vmax = _mm256_max_pd(vmax, _mm256_and_pd(vg, abs_mask));
                ok = _mm256_and_pd(ok, _mm256_cmp_pd(ag[k], thr_g[k], _CMP_LE_OQ));
            }
            if (Limited) ok = _mm256_and_pd(ok, _mm256_cmp_pd(vmax, lim_g, _CMP_LT_OQ));
            if (Timed) {
                const __m256d dev = _mm256_and_pd(
                    _mm256_sub_pd(_mm256_loadu_pd(times + j), _mm256_add_pd(v_t0, _mm256_mul_pd(m4, v_dt))), abs_mask);
                ok = _mm256_and_pd(ok, _mm256_cmp_pd(dev, v_tol, _CMP_LE_OQ));
            }
            if (_mm256_movemask_pd(ok) != 0xF) {
                singles = 4;  // one of them needs a closer look
                continue;
            }
            gmax_d = _mm256_max_pd(gmax_d, ad);
            for (int k = 0; k < NCH; ++k) gmax_g[k] = _mm256_max_pd(gmax_g[k], ag[k]);
            h_stale = true;
            j += 4;
            if (Timed) m4 = _mm256_add_pd(m4, four);
            left -= 4;
            if (left == 0) {
                // Sample j-1 ended the group: its maxima, and its quantum candidates.
                gmax = fold_max<NCH>(gmax, gmax_d, gmax_g);
                alignas(32) double lanes[kMaxSeries], a_last[kMaxSeries] = {0.0, 0.0, 0.0, 0.0};
                _mm256_store_pd(lanes, gmax);
                for (int k = 0; k < n_series_; ++k) entries_[k][n_entries_[k]++] = lanes[k];
                gmax = none;
                left = kGroup;
                alignas(32) double ad_s[4], ag_s[4 * NCH];
                _mm256_store_pd(ad_s, ad);
                for (int k = 0; k < NCH; ++k) _mm256_store_pd(ag_s + 4 * k, ag[k]);
                a_last[0] = ad_s[3];
                for (int c = 0; c < NCH; ++c) a_last[1 + c] = ag_s[3 * NCH + c];
                const __m256d a = _mm256_load_pd(a_last), av = _mm256_and_pd(sample_vector<NCH>(dither, gyro, j - 1), abs_mask);
                const __m256d cand = _mm256_blendv_pd(inf, a, _mm256_cmp_pd(a, _mm256_mul_pd(floor, av), _CMP_GT_OQ));
                q = _mm256_min_pd(q, cand);
            }
            continue;
        }
        // Timed: a sample off the time grid ends the clean prefix (gather()'s test).
        if (Timed && !(std::fabs(times[j] - (t_first + static_cast<double>(m0 + j) * dt)) <= tol)) break;
        if (h_stale) {
            h1 = sample_vector<NCH>(dither, gyro, j - 1);
            h2 = sample_vector<NCH>(dither, gyro, j - 2);
            h_stale = false;
        }
        if (singles > 0) --singles;
        const __m256d v = sample_vector<NCH>(dither, gyro, j);
        const __m256d p = _mm256_sub_pd(_mm256_add_pd(h1, h1), h2);
        const __m256d av = _mm256_and_pd(v, abs_mask);
        const __m256d a = _mm256_and_pd(_mm256_sub_pd(v, p), abs_mask);
        __m256d ok = _mm256_cmp_pd(av, lim, _CMP_LT_OQ);
        ok = _mm256_and_pd(ok, _mm256_cmp_pd(a, thr, _CMP_LE_OQ));
        if (_mm256_movemask_pd(ok) != 0xF) break;  // this sample takes the exact slow step
        gmax = _mm256_max_pd(gmax, a);
        if (--left == 0) {
            gmax = fold_max<NCH>(gmax, gmax_d, gmax_g);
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
        ++j;
        if (Timed) m4 = _mm256_add_pd(m4, one);
    }
    if (h_stale) {
        h1 = sample_vector<NCH>(dither, gyro, j - 1);
        h2 = sample_vector<NCH>(dither, gyro, j - 2);
    }
    gmax = fold_max<NCH>(gmax, gmax_d, gmax_g);
    _mm256_store_pd(h1_, h1);
    _mm256_store_pd(h2_, h2);
    _mm256_store_pd(quantum_, q);
    _mm256_store_pd(group_max_, gmax);
    for (int k = 0; k < kMaxSeries; ++k) run_[k] = j > start ? 0 : run_[k];
    m_ += j - start;
    return j;
}

template int SpikeFilter::run_rows_avx2<1, false, true>(int, int, const double *, const double *, double, const TimeGrid *);
template int SpikeFilter::run_rows_avx2<2, false, true>(int, int, const double *, const double *, double, const TimeGrid *);
template int SpikeFilter::run_rows_avx2<3, false, true>(int, int, const double *, const double *, double, const TimeGrid *);

int SpikeFilter::scan_clean_rows(int count, const TimeGrid &grid, const double *dither, const double *gyro,
                                 double limit) {
    const int ns = n_series_;
    if (dispatch_isa() < Isa::avx2 || ns < 2) return 0;
    for (int k = 0; k < ns; ++k)
        if (warm_[k] < 2) return 0;
    int j = 0;
    while (j < count) {
        // Up to the window's end: the threshold is constant inside a window (as scan()).
        const int end = static_cast<int>(std::min<int64_t>(count, j + (kWindow - m_ % kWindow)));
        const int from = j;
        // No saturation limit (the default): the a tests alone say that every value is finite.
        const bool limited = limit < kInf;
        if (ns == 2) j = limited ? run_rows_avx2<1, true, true>(j, end, dither, gyro, limit, &grid)
                                 : run_rows_avx2<1, true, false>(j, end, dither, gyro, limit, &grid);
        else if (ns == 3) j = limited ? run_rows_avx2<2, true, true>(j, end, dither, gyro, limit, &grid)
                                      : run_rows_avx2<2, true, false>(j, end, dither, gyro, limit, &grid);
        else j = limited ? run_rows_avx2<3, true, true>(j, end, dither, gyro, limit, &grid)
                         : run_rows_avx2<3, true, false>(j, end, dither, gyro, limit, &grid);
        if (j > from && m_ % kWindow == 0) close_window();
        if (j < end) break;  // sample j is not clean
    }
    return j;
}
#else
template <int NCH, bool Timed, bool Limited>
int SpikeFilter::run_rows_avx2(int j, int, const double *, const double *, double, const TimeGrid *) {
    return j;
}
template int SpikeFilter::run_rows_avx2<1, false, true>(int, int, const double *, const double *, double, const TimeGrid *);
template int SpikeFilter::run_rows_avx2<2, false, true>(int, int, const double *, const double *, double, const TimeGrid *);
template int SpikeFilter::run_rows_avx2<3, false, true>(int, int, const double *, const double *, double, const TimeGrid *);

int SpikeFilter::scan_clean_rows(int, const TimeGrid &, const double *, const double *, double) { return 0; }
#endif

}  // namespace gyrocal
