// Lane sums of the ls push (internal/block_lanes.hpp): a portable kernel, one sample at a
// time, and an AVX2 kernel for contiguous input, four block positions per vector.
#include "internal/block_lanes.hpp"

#include <cmath>

#include "internal/cpu_dispatch.hpp"
#include "internal/sea_record.hpp"

#if GYROCAL_HAVE_DISPATCH
#include <immintrin.h>
#endif

namespace gyrocal {

namespace {

template <int NCH, bool Sea>
void lanes_portable(BlockLanes &lanes, const double *theta, std::ptrdiff_t theta_stride,
                    const double *gyro, std::ptrdiff_t row_stride, std::ptrdiff_t channel_stride,
                    int count, int pos0) {
    double(*s)[kLanes] = lanes.s;
    for (int q = 0; q < count; ++q) {
        const int r = (pos0 + q) & (kLanes - 1);
        const double th = theta[static_cast<std::ptrdiff_t>(q) * theta_stride];
        const double *row = gyro + static_cast<std::ptrdiff_t>(q) * row_stride;
        s[0][r] += th;
        for (int c = 0; c < NCH; ++c) s[1 + c][r] += row[c * channel_stride];
        if (Sea) {
            // the kinematic products of the ls at sea (docs/estimators.md)
            const double tt = kinematic_tan(th);
            for (int c = 0; c < NCH; ++c) s[kMaxSeries + c][r] += row[c * channel_stride] * tt;
            s[kMaxSeries + GYROCAL_MAX_CHANNELS][r] += tt;
        }
    }
}

#if GYROCAL_HAVE_DISPATCH
// kinematic_tan on four lanes where all are within its polynomial's range (|x| <= 0.1): the
// same polynomial, operation for operation. No call may sit in the kernel's loop (every ymm
// register is caller-saved, so GCC kept the lane sums in memory), so pieces_any checks the
// range for a whole batch first.
__attribute__((target("avx2"), always_inline)) inline __m256d tan4(__m256d x) {
    constexpr double c0 = 1.0 / 3.0, c1 = 2.0 / 15.0, c2 = 17.0 / 315.0, c3 = 62.0 / 2835.0,
                     c4 = 1382.0 / 155925.0, c5 = 21844.0 / 6081075.0, c6 = 929569.0 / 638512875.0;
    const __m256d z = _mm256_mul_pd(x, x), z2 = _mm256_mul_pd(z, z), z4 = _mm256_mul_pd(z2, z2);
    const __m256d a = _mm256_add_pd(_mm256_set1_pd(c0), _mm256_mul_pd(_mm256_set1_pd(c1), z));
    const __m256d b = _mm256_mul_pd(z2, _mm256_add_pd(_mm256_set1_pd(c2), _mm256_mul_pd(_mm256_set1_pd(c3), z)));
    const __m256d c = _mm256_mul_pd(
        z4, _mm256_add_pd(_mm256_add_pd(_mm256_set1_pd(c4), _mm256_mul_pd(_mm256_set1_pd(c5), z)),
                          _mm256_mul_pd(z2, _mm256_set1_pd(c6))));
    const __m256d p = _mm256_add_pd(_mm256_add_pd(a, b), c);
    return _mm256_add_pd(x, _mm256_mul_pd(_mm256_mul_pd(x, z), p));
}

// True when every |theta[j]| <= 0.1 (false for a NaN): tan4 holds for the whole piece.
__attribute__((target("avx2"))) bool tan_in_range(const double *theta, int count) {
    const __m256d abs_mask = _mm256_castsi256_pd(_mm256_set1_epi64x(0x7fffffffffffffffLL));
    const __m256d range = _mm256_set1_pd(0.1);
    int j = 0;
    for (; j + kLanes <= count; j += kLanes) {
        const __m256d a = _mm256_and_pd(_mm256_loadu_pd(theta + j), abs_mask);
        if (_mm256_movemask_pd(_mm256_cmp_pd(a, range, _CMP_LE_OQ)) != 0xF) return false;
    }
    for (; j < count; ++j)
        if (!(std::fabs(theta[j]) <= 0.1)) return false;
    return true;
}

// The four rows of NCH values at g (12, 8 or 4 doubles) as NCH vectors, one per channel;
// mask: the rows' values to read (the rest read as 0.0 and are not touched in memory).
template <int NCH, bool Masked>
__attribute__((target("avx2"), always_inline)) inline void load_columns(const double *g, const __m256i *mask,
                                                                         __m256d *col) {
    __m256d v[NCH];
    for (int k = 0; k < NCH; ++k) v[k] = Masked ? _mm256_maskload_pd(g + 4 * k, mask[k]) : _mm256_loadu_pd(g + 4 * k);
    if (NCH == 1) {
        col[0] = v[0];
    } else if (NCH == 2) {
        // [a0 b0 a1 b1] [a2 b2 a3 b3] -> [a0 a2 a1 a3] [b0 b2 b1 b3] -> in order
        col[0] = _mm256_permute4x64_pd(_mm256_unpacklo_pd(v[0], v[1]), _MM_SHUFFLE(3, 1, 2, 0));
        col[1] = _mm256_permute4x64_pd(_mm256_unpackhi_pd(v[0], v[1]), _MM_SHUFFLE(3, 1, 2, 0));
    } else {
        // [a0 b0 c0 a1] [b1 c1 a2 b2] [c2 a3 b3 c3]
        const __m256d x = v[0], y = v[1], z = v[NCH - 1];
        const __m256d a = _mm256_blend_pd(_mm256_blend_pd(x, y, 0x4), z, 0x2);  // [a0 a3 a2 a1]
        const __m256d b = _mm256_blend_pd(_mm256_blend_pd(x, y, 0x9), z, 0x4);  // [b1 b0 b3 b2]
        const __m256d c = _mm256_blend_pd(_mm256_blend_pd(x, y, 0x2), z, 0x9);  // [c2 c1 c0 c3]
        col[0] = _mm256_permute4x64_pd(a, _MM_SHUFFLE(1, 2, 3, 0));
        col[1] = _mm256_permute_pd(b, 0x5);
        col[NCH - 1] = _mm256_permute4x64_pd(c, _MM_SHUFFLE(3, 0, 1, 2));
    }
}

// One group of four block positions, lane l = position 4k + l: acc += value per series, in
// the order lanes_portable adds them. Masked (the first or last group of a piece): only the
// lanes [lo, hi) are read, at theta[l] and the rows at gyro + NCH l, and the others are 0.0;
// a lane sum plus +0.0 is itself (a lane sum starts at +0.0 and so is never -0.0), so
// they add nothing. Masked loads, not a zero-padded copy: a vector load of freshly stored
// scalars stalls on store forwarding (it cost a third of this kernel).
// The lane sums of one pieces_avx2 call, in registers: named, not an array (GCC kept an array
// of them on the stack).
struct Acc {
    __m256d th, g0, g1, g2;   // dither angle, rates
    __m256d gt0, gt1, gt2, tt;  // rate * tan(angle), tan(angle)
};

template <int NCH, bool Sea, bool Masked>
__attribute__((target("avx2"), always_inline)) inline void add_group(const double *theta,
                                                                      const double *gyro, int lo,
                                                                      int hi, Acc &acc) {
    __m256d th;
    __m256i gmask[NCH];
    if (Masked) {
        const __m256i lane = _mm256_set_epi64x(3, 2, 1, 0);
        const __m256i vlo = _mm256_set1_epi64x(lo), vhi = _mm256_set1_epi64x(hi);
        // lo <= l < hi: not (lo > l) and hi > l
        const __m256i in = _mm256_andnot_si256(_mm256_cmpgt_epi64(vlo, lane), _mm256_cmpgt_epi64(vhi, lane));
        th = _mm256_maskload_pd(theta, in);
        const __m256i elo = _mm256_set1_epi64x(NCH * lo), ehi = _mm256_set1_epi64x(NCH * hi);
        for (int k = 0; k < NCH; ++k) {
            const __m256i e = _mm256_add_epi64(lane, _mm256_set1_epi64x(4 * k));
            gmask[k] = _mm256_andnot_si256(_mm256_cmpgt_epi64(elo, e), _mm256_cmpgt_epi64(ehi, e));
        }
    } else {
        th = _mm256_loadu_pd(theta);
    }
    __m256d col[NCH];
    load_columns<NCH, Masked>(gyro, gmask, col);
    acc.th = _mm256_add_pd(acc.th, th);
    acc.g0 = _mm256_add_pd(acc.g0, col[0]);
    if (NCH > 1) acc.g1 = _mm256_add_pd(acc.g1, col[NCH > 1 ? 1 : 0]);
    if (NCH > 2) acc.g2 = _mm256_add_pd(acc.g2, col[NCH - 1]);
    if (Sea) {
        const __m256d tt = tan4(th);
        acc.gt0 = _mm256_add_pd(acc.gt0, _mm256_mul_pd(col[0], tt));
        if (NCH > 1) acc.gt1 = _mm256_add_pd(acc.gt1, _mm256_mul_pd(col[NCH > 1 ? 1 : 0], tt));
        if (NCH > 2) acc.gt2 = _mm256_add_pd(acc.gt2, _mm256_mul_pd(col[NCH - 1], tt));
        acc.tt = _mm256_add_pd(acc.tt, tt);
    }
}

// (l0 + l1) + (l2 + l3) of two series at once, as BlockLanes::combine forms it (each IEEE
// addition is commutative, so hadd's operand order changes nothing).
__attribute__((target("avx2"), always_inline)) inline void combine2(__m256d a, __m256d b, double *out) {
    const __m256d h = _mm256_hadd_pd(a, b);  // [a0+a1, b0+b1, a2+a3, b2+b3]
    _mm_storeu_pd(out, _mm_add_pd(_mm256_castpd256_pd128(h), _mm256_extractf128_pd(h, 1)));
}

template <int NCH, bool Sea>
__attribute__((target("avx2"))) void pieces_avx2(BlockLanes &lanes, const double *theta,
                                                 const double *gyro, const int *len, int n_pieces,
                                                 bool last_open, int pos0, double (*sums)[kLaneSeries]) {
    double(*s)[kLanes] = lanes.s;
    constexpr int kT = kMaxSeries;  // first sea series
    Acc acc{_mm256_load_pd(s[0]),      _mm256_load_pd(s[1]),      _mm256_load_pd(s[2]),
            _mm256_load_pd(s[3]),      _mm256_load_pd(s[kT]),     _mm256_load_pd(s[kT + 1]),
            _mm256_load_pd(s[kT + 2]), _mm256_load_pd(s[kT + 3])};
    const __m256d zero = _mm256_setzero_pd();
    int pos = pos0;
    for (int k = 0; k < n_pieces; ++k) {
        const int count = len[k];
        int q = 0;
        const int head = pos & (kLanes - 1);
        if (head != 0 && count > 0) {
            // The block continues a group begun in an earlier push (or call): positions
            // head.. of the group, read from the group's (virtual) start `head` samples back.
            const int hi = count < kLanes - head ? head + count : kLanes;
            add_group<NCH, Sea, true>(theta - head, gyro - NCH * head, head, hi, acc);
            q = hi - head;
        }
        for (; q + kLanes <= count; q += kLanes) add_group<NCH, Sea, false>(theta + q, gyro + NCH * q, 0, kLanes, acc);
        if (q < count) add_group<NCH, Sea, true>(theta + q, gyro + NCH * q, 0, count - q, acc);
        theta += count;
        gyro += NCH * count;
        pos = 0;
        if (k == n_pieces - 1 && last_open) break;
        combine2(acc.th, acc.g0, sums[k]);
        combine2(acc.g1, acc.g2, sums[k] + 2);
        combine2(acc.gt0, acc.gt1, sums[k] + kT);
        combine2(acc.gt2, acc.tt, sums[k] + kT + 2);
        acc = Acc{zero, zero, zero, zero, zero, zero, zero, zero};
    }
    _mm256_store_pd(s[0], acc.th);
    _mm256_store_pd(s[1], acc.g0);
    _mm256_store_pd(s[2], acc.g1);
    _mm256_store_pd(s[3], acc.g2);
    _mm256_store_pd(s[kT], acc.gt0);
    _mm256_store_pd(s[kT + 1], acc.gt1);
    _mm256_store_pd(s[kT + 2], acc.gt2);
    _mm256_store_pd(s[kT + 3], acc.tt);
}
#endif

template <int NCH, bool Sea>
void pieces_portable(BlockLanes &lanes, const double *theta, std::ptrdiff_t theta_stride,
                     const double *gyro, std::ptrdiff_t row_stride, std::ptrdiff_t channel_stride,
                     const int *len, int n_pieces, bool last_open, int pos0,
                     double (*sums)[kLaneSeries]) {
    int pos = pos0;
    for (int k = 0; k < n_pieces; ++k) {
        lanes_portable<NCH, Sea>(lanes, theta, theta_stride, gyro, row_stride, channel_stride, len[k], pos);
        theta += static_cast<std::ptrdiff_t>(len[k]) * theta_stride;
        gyro += static_cast<std::ptrdiff_t>(len[k]) * row_stride;
        pos = 0;
        if (k == n_pieces - 1 && last_open) break;
        lanes.combine(sums[k]);
        lanes.reset();
    }
}

template <int NCH, bool Sea>
void pieces_any(BlockLanes &lanes, bool vector, const double *theta, std::ptrdiff_t theta_stride,
                const double *gyro, std::ptrdiff_t row_stride, std::ptrdiff_t channel_stride,
                const int *len, int n_pieces, bool last_open, int pos0, double (*sums)[kLaneSeries]) {
#if GYROCAL_HAVE_DISPATCH
    if (vector) {
        int total = 0;
        for (int k = 0; k < n_pieces; ++k) total += len[k];
        // A dither angle beyond 5.7 deg (or not finite: its block is dropped anyway) needs
        // std::tan: those batches go one sample at a time, with the same arithmetic.
        if (!Sea || tan_in_range(theta, total)) {
            pieces_avx2<NCH, Sea>(lanes, theta, gyro, len, n_pieces, last_open, pos0, sums);
            return;
        }
        theta_stride = 1;
        row_stride = NCH;
        channel_stride = 1;
    }
#else
    (void)vector;
#endif
    pieces_portable<NCH, Sea>(lanes, theta, theta_stride, gyro, row_stride, channel_stride, len,
                              n_pieces, last_open, pos0, sums);
}

}  // namespace

void add_pieces_to_lanes(BlockLanes &lanes, int nch, bool sea, bool vector, const double *theta,
                         std::ptrdiff_t theta_stride, const double *gyro, std::ptrdiff_t row_stride,
                         std::ptrdiff_t channel_stride, const int *len, int n_pieces,
                         bool last_open, int pos0, double (*sums)[kLaneSeries]) {
#define GYROCAL_PIECES(NCH, SEA)                                                                      \
    pieces_any<NCH, SEA>(lanes, vector, theta, theta_stride, gyro, row_stride, channel_stride, len, \
                         n_pieces, last_open, pos0, sums)
    if (sea) {
        if (nch == 1) GYROCAL_PIECES(1, true);
        else if (nch == 2) GYROCAL_PIECES(2, true);
        else GYROCAL_PIECES(3, true);
    } else {
        if (nch == 1) GYROCAL_PIECES(1, false);
        else if (nch == 2) GYROCAL_PIECES(2, false);
        else GYROCAL_PIECES(3, false);
    }
#undef GYROCAL_PIECES
}

}  // namespace gyrocal
