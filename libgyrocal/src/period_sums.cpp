// The per-period b sums (period_sums.hpp), with an AVX2+FMA build chosen at run time
// (internal/cpu_dispatch.hpp).
#include <cstddef>

#include "internal/cpu_dispatch.hpp"
#include "internal/period_sums.hpp"

#if GYROCAL_HAVE_DISPATCH
#include <immintrin.h>
#endif

namespace gyrocal {

namespace {

// The period's local sums out[k * S + i] = sum_j c[j * S + i] y[j * NS + k] over its nb blocks
// (S a multiple of 4), each added in block order.
template <int NS>
void period_sums_portable(const double *c, int S, const double *y, int nb, double *out) {
    for (int k = 0; k < NS; ++k)
        for (int i = 0; i < S; ++i) out[k * S + i] = 0.0;
    for (int j = 0; j < nb; ++j) {
        const double *cj = c + static_cast<ptrdiff_t>(j) * S;
        for (int k = 0; k < NS; ++k) {
            const double yk = y[j * NS + k];
            double *o = out + k * S;
            for (int i = 0; i < S; ++i) o[i] += cj[i] * yk;
        }
    }
}

#if GYROCAL_HAVE_DISPATCH
// The same sums with NS x T accumulators held in registers over all blocks, for 4 T columns.
template <int NS, int T>
__attribute__((target("avx2,fma"))) inline void period_tile_avx2(const double *c, int S, const double *y,
                                                                 int nb, double *out, int i0) {
    __m256d acc[NS][T];
    for (int k = 0; k < NS; ++k)
        for (int t = 0; t < T; ++t) acc[k][t] = _mm256_setzero_pd();
    for (int j = 0; j < nb; ++j) {
        const double *cj = c + static_cast<ptrdiff_t>(j) * S + i0;
        __m256d cv[T];
        for (int t = 0; t < T; ++t) cv[t] = _mm256_loadu_pd(cj + 4 * t);
        for (int k = 0; k < NS; ++k) {
            const __m256d yk = _mm256_broadcast_sd(y + j * NS + k);
            for (int t = 0; t < T; ++t) acc[k][t] = _mm256_fmadd_pd(cv[t], yk, acc[k][t]);
        }
    }
    for (int k = 0; k < NS; ++k)
        for (int t = 0; t < T; ++t) _mm256_storeu_pd(out + k * S + i0 + 4 * t, acc[k][t]);
}

template <int NS>
__attribute__((target("avx2,fma"))) void period_sums_avx2(const double *c, int S, const double *y, int nb,
                                                          double *out) {
    // 16 vector registers: NS T accumulators, T columns and one broadcast.
    constexpr int T = NS >= 3 ? 3 : (NS == 2 ? 5 : 7);
    int i = 0;
    for (; i + 4 * T <= S; i += 4 * T) period_tile_avx2<NS, T>(c, S, y, nb, out, i);
    for (; i < S; i += 4) period_tile_avx2<NS, 1>(c, S, y, nb, out, i);
}
#endif
}  // namespace

void period_sums(int ns, const double *c, int S, const double *y, int nb, double *out) {
#if GYROCAL_HAVE_DISPATCH
    if (dispatch_isa() >= Isa::avx2) {
        switch (ns) {
        case 1: period_sums_avx2<1>(c, S, y, nb, out); return;
        case 2: period_sums_avx2<2>(c, S, y, nb, out); return;
        case 3: period_sums_avx2<3>(c, S, y, nb, out); return;
        default: period_sums_avx2<4>(c, S, y, nb, out); return;
        }
    }
#endif
    switch (ns) {
    case 1: period_sums_portable<1>(c, S, y, nb, out); return;
    case 2: period_sums_portable<2>(c, S, y, nb, out); return;
    case 3: period_sums_portable<3>(c, S, y, nb, out); return;
    default: period_sums_portable<4>(c, S, y, nb, out); return;
    }
}


}  // namespace gyrocal
