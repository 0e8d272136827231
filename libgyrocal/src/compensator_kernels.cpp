// Compensation kernels: out = K (in - beta) on blocks of samples (internal/compensator_kernels.hpp).
//
// Built with -ffp-contract=off (CMakeLists.txt): under target("avx2") / target("avx512f") GCC
// would otherwise fuse the multiplies and adds into FMAs (its GNU default is
// -ffp-contract=fast), and the SIMD results would differ from the scalar ones in the last bit.
// No kernel enables the "fma" target either.
#include "internal/compensator_kernels.hpp"
#include "internal/cpu_dispatch.hpp"

#include <cstdint>

#if GYROCAL_HAVE_SSE2
#include <emmintrin.h>
#include <xmmintrin.h>
#endif
#if GYROCAL_HAVE_DISPATCH
#include <immintrin.h>
#endif

namespace gyrocal {
namespace comp {

namespace {

// Contiguous kernels prefetch the input this far ahead (bytes); the hardware prefetcher alone
// leaves the memory-bound case ~20 % slower.
constexpr std::uintptr_t kPrefetchBytes = 3072;
// The AVX-512 kernel prefetches 1 KiB ahead on blocks up to 1 MiB (L2-resident), where it is
// compute-bound and the longer distance only costs (0.56 against 0.59 ns/sample at 1e4).
constexpr std::uintptr_t kShortPrefetchBytes = 1024;
// From this size (32 MiB, the streaming threshold) the AVX2 and AVX-512 kernels run two
// streams.
constexpr std::size_t kTwoStreamSamples = (std::size_t{32} << 20) / 24;
constexpr std::size_t kShortPrefetchSamples = (std::size_t{1} << 20) / 24;

// Integer arithmetic: the prefetched address may lie past the end of the input.
inline const char *ahead(const double *p, std::uintptr_t bytes) noexcept {
    return reinterpret_cast<const char *>(reinterpret_cast<std::uintptr_t>(p) + bytes);
}

// Samples to do one by one so that out + 3 * i is `align`-byte aligned (out 8-byte aligned):
// 24 i covers every multiple of 8 modulo 64, so at most align / 8 - 1 of them.
inline std::size_t samples_to_align(const double *out, std::uintptr_t align) noexcept {
    std::size_t i = 0;
    while ((reinterpret_cast<std::uintptr_t>(out + 3 * i) & (align - 1)) != 0u) ++i;
    return i;
}

#if GYROCAL_HAVE_SSE2 || GYROCAL_HAVE_DISPATCH
// The samples after the last whole vector, for the SIMD kernels (none on other CPUs).
void tail(std::size_t i, std::size_t n, const double *in, double *out, const double *K,
          const double *beta) noexcept {
    for (; i < n; ++i) transform_one(K, beta, in + 3 * i, out + 3 * i);
}
#endif

void contiguous_scalar(std::size_t n, const double *in, double *out, const double *K,
                       const double *beta) noexcept {
    transform_strided(n, in, 3, out, 3, K, beta);
}

#if GYROCAL_HAVE_SSE2
// Two samples at a time: the six doubles of a pair are transposed into X = (x0, x1), Y, Z,
// combined with broadcast coefficients and transposed back. Each pair is fully loaded before
// it is stored, so in == out works.
template <bool Streaming>
void contiguous_sse2(std::size_t n, const double *in, double *out, const double *K,
                     const double *beta) noexcept {
    std::size_t i = 0;
    if (Streaming) {
        // _mm_stream_pd needs 16-byte alignment; one scalar sample fixes an 8-byte offset.
        i = samples_to_align(out, 16);
        if (i > n) i = n;
        tail(0, i, in, out, K, beta);
    }
    const __m128d k00 = _mm_set1_pd(K[0]), k01 = _mm_set1_pd(K[1]), k02 = _mm_set1_pd(K[2]);
    const __m128d k10 = _mm_set1_pd(K[3]), k11 = _mm_set1_pd(K[4]), k12 = _mm_set1_pd(K[5]);
    const __m128d k20 = _mm_set1_pd(K[6]), k21 = _mm_set1_pd(K[7]), k22 = _mm_set1_pd(K[8]);
    const __m128d b0 = _mm_set1_pd(beta[0]), b1 = _mm_set1_pd(beta[1]),
                  b2 = _mm_set1_pd(beta[2]);
    for (; i + 2 <= n; i += 2) {
        const double *p = in + 3 * i;
        double *q = out + 3 * i;
        _mm_prefetch(ahead(p, kPrefetchBytes), _MM_HINT_T0);
        const __m128d v0 = _mm_loadu_pd(p);      // x0 y0
        const __m128d v1 = _mm_loadu_pd(p + 2);  // z0 x1
        const __m128d v2 = _mm_loadu_pd(p + 4);  // y1 z1
        const __m128d x = _mm_sub_pd(_mm_shuffle_pd(v0, v1, 2), b0);  // x0 x1
        const __m128d y = _mm_sub_pd(_mm_shuffle_pd(v0, v2, 1), b1);  // y0 y1
        const __m128d z = _mm_sub_pd(_mm_shuffle_pd(v1, v2, 2), b2);  // z0 z1
        const __m128d o0 =
            _mm_add_pd(_mm_add_pd(_mm_mul_pd(k00, x), _mm_mul_pd(k01, y)), _mm_mul_pd(k02, z));
        const __m128d o1 =
            _mm_add_pd(_mm_add_pd(_mm_mul_pd(k10, x), _mm_mul_pd(k11, y)), _mm_mul_pd(k12, z));
        const __m128d o2 =
            _mm_add_pd(_mm_add_pd(_mm_mul_pd(k20, x), _mm_mul_pd(k21, y)), _mm_mul_pd(k22, z));
        const __m128d w0 = _mm_unpacklo_pd(o0, o1);    // ox0 oy0
        const __m128d w1 = _mm_shuffle_pd(o2, o0, 2);  // oz0 ox1
        const __m128d w2 = _mm_unpackhi_pd(o1, o2);    // oy1 oz1
        if (Streaming) {
            _mm_stream_pd(q, w0);
            _mm_stream_pd(q + 2, w1);
            _mm_stream_pd(q + 4, w2);
        } else {
            _mm_storeu_pd(q, w0);
            _mm_storeu_pd(q + 2, w1);
            _mm_storeu_pd(q + 4, w2);
        }
    }
    if (Streaming) _mm_sfence();
    tail(i, n, in, out, K, beta);
}

const ContiguousKernels kSse2Kernels = {contiguous_sse2<false>, contiguous_sse2<true>};
#endif

#if GYROCAL_HAVE_DISPATCH
// AVX2: four samples (12 doubles) per iteration, the SSE2 pair scheme in each 128-bit half:
// the halves hold samples (0, 1) and (2, 3), so every shuffle stays within its half.
struct Avx2Constants {
    __m256d k00, k01, k02, k10, k11, k12, k20, k21, k22, b0, b1, b2;
};

__attribute__((target("avx2"))) inline Avx2Constants avx2_constants(const double *K,
                                                                   const double *beta) noexcept {
    return Avx2Constants{_mm256_set1_pd(K[0]), _mm256_set1_pd(K[1]), _mm256_set1_pd(K[2]),
                         _mm256_set1_pd(K[3]), _mm256_set1_pd(K[4]), _mm256_set1_pd(K[5]),
                         _mm256_set1_pd(K[6]), _mm256_set1_pd(K[7]), _mm256_set1_pd(K[8]),
                         _mm256_set1_pd(beta[0]), _mm256_set1_pd(beta[1]), _mm256_set1_pd(beta[2])};
}

// Samples p[0..11] -> q[0..11]; Streaming: q is 32-byte aligned.
template <bool Streaming>
__attribute__((target("avx2"), always_inline)) inline void avx2_block(const Avx2Constants &c,
                                                                       const double *p,
                                                                       double *q) noexcept {
    // a = (x0 y0 | x2 y2), b = (z0 x1 | z2 x3), c = (y1 z1 | y3 z3)
    const __m256d a = _mm256_loadu2_m128d(p + 6, p);
    const __m256d b = _mm256_loadu2_m128d(p + 8, p + 2);
    const __m256d d = _mm256_loadu2_m128d(p + 10, p + 4);
    const __m256d x = _mm256_sub_pd(_mm256_shuffle_pd(a, b, 0xA), c.b0);  // x0 x1 | x2 x3
    const __m256d y = _mm256_sub_pd(_mm256_shuffle_pd(a, d, 0x5), c.b1);  // y0 y1 | y2 y3
    const __m256d z = _mm256_sub_pd(_mm256_shuffle_pd(b, d, 0xA), c.b2);  // z0 z1 | z2 z3
    const __m256d o0 = _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(c.k00, x), _mm256_mul_pd(c.k01, y)), _mm256_mul_pd(c.k02, z));
    const __m256d o1 = _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(c.k10, x), _mm256_mul_pd(c.k11, y)), _mm256_mul_pd(c.k12, z));
    const __m256d o2 = _mm256_add_pd(
        _mm256_add_pd(_mm256_mul_pd(c.k20, x), _mm256_mul_pd(c.k21, y)), _mm256_mul_pd(c.k22, z));
    const __m256d w0 = _mm256_unpacklo_pd(o0, o1);     // ox0 oy0 | ox2 oy2
    const __m256d w1 = _mm256_shuffle_pd(o2, o0, 0xA); // oz0 ox1 | oz2 ox3
    const __m256d w2 = _mm256_unpackhi_pd(o1, o2);     // oy1 oz1 | oy3 oz3
    if (Streaming) {
        _mm256_stream_pd(q, _mm256_permute2f128_pd(w0, w1, 0x20));
        _mm256_stream_pd(q + 4, _mm256_permute2f128_pd(w2, w0, 0x30));
        _mm256_stream_pd(q + 8, _mm256_permute2f128_pd(w1, w2, 0x31));
    } else {
        _mm256_storeu2_m128d(q + 6, q, w0);
        _mm256_storeu2_m128d(q + 8, q + 2, w1);
        _mm256_storeu2_m128d(q + 10, q + 4, w2);
    }
}

// Two streams half the block apart, as in the AVX-512 kernel below (1e7 samples, 4 KiB pages,
// forced AVX2 kernel: out of place 0.76 -> 0.85 of memcpy, in place 1.00 -> 1.15). h is a
// multiple of 4 samples, so both outputs keep the alignment of the first. Out of line: inside
// the kernel it cost the single-stream loop ~5 % at 1e4.
template <bool Streaming>
__attribute__((target("avx2"), noinline)) std::size_t two_streams_avx2(
    std::size_t i, std::size_t n, const double *in, double *out, const Avx2Constants &c) noexcept {
    const std::size_t h = ((n - i) / 8) * 4;
    const std::size_t i1 = i + h;
    for (std::size_t k = 0; k < h; k += 4) {
        const double *pa = in + 3 * (i + k), *pb = in + 3 * (i1 + k);
        _mm_prefetch(ahead(pa, kPrefetchBytes), _MM_HINT_T0);
        _mm_prefetch(ahead(pb, kPrefetchBytes), _MM_HINT_T0);
        avx2_block<Streaming>(c, pa, out + 3 * (i + k));
        avx2_block<Streaming>(c, pb, out + 3 * (i1 + k));
    }
    return i1 + h;
}

template <bool Streaming>
__attribute__((target("avx2"))) void contiguous_avx2(std::size_t n, const double *in,
                                                     double *out, const double *K,
                                                     const double *beta) noexcept {
    std::size_t i = 0;
    if (Streaming) {
        // _mm256_stream_pd needs 32-byte alignment.
        i = samples_to_align(out, 32);
        if (i > n) i = n;
        tail(0, i, in, out, K, beta);
    }
    const Avx2Constants c = avx2_constants(K, beta);
    if (Streaming || n >= kTwoStreamSamples) i = two_streams_avx2<Streaming>(i, n, in, out, c);
    for (; i + 4 <= n; i += 4) {
        const double *p = in + 3 * i;
        _mm_prefetch(ahead(p, kPrefetchBytes), _MM_HINT_T0);
        avx2_block<Streaming>(c, p, out + 3 * i);
    }
    if (Streaming) _mm_sfence();
    tail(i, n, in, out, K, beta);
}

const ContiguousKernels kAvx2Kernels = {contiguous_avx2<false>, contiguous_avx2<true>};

// AVX-512F: eight samples (24 doubles = 3 zmm) per iteration, computed in sample order
// (array of structures): output lane j of w0 = out[0..7], w1 = out[8..15], w2 = out[16..23]
// is row r(j) of sample s(j), so it is (K_r0 x_s + K_r1 y_s) + K_r2 z_s with coefficient
// vectors that cycle through the rows and X', Y', Z' vectors that repeat each sample's
// component in the lanes of its three outputs. Those are gathered with one permute each from
// the bias-subtracted input (its three vectors plus in[9..16]), so the only shuffles are the
// nine gathers: 9 permutes + 4 subtractions + 15 multiplies and adds per 8 samples.
// GCC 12 warns that _mm512_permutexvar_pd's _mm512_undefined_pd() "may be used uninitialized".
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
// Lane j gets v[stride * ((first + j) % 3)] (_mm512_set_pd takes lane 7 first).
__attribute__((target("avx512f"))) inline __m512d cycle(const double *v, int stride,
                                                        int first) noexcept {
    return _mm512_set_pd(v[stride * ((first + 7) % 3)], v[stride * ((first + 6) % 3)],
                         v[stride * ((first + 5) % 3)], v[stride * ((first + 4) % 3)],
                         v[stride * ((first + 3) % 3)], v[stride * ((first + 2) % 3)],
                         v[stride * ((first + 1) % 3)], v[stride * (first % 3)]);
}

struct Avx512Constants {
    __m512d kx0, ky0, kz0, kx1, ky1, kz1, kx2, ky2, kz2, bias0, bias1, bias2;
    __m512i gx0, gy0, gz0, gx1, gy1, gz1, gx2, gy2, gz2;
};

__attribute__((target("avx512f"))) inline Avx512Constants avx512_constants(
    const double *K, const double *beta) noexcept {
    Avx512Constants c;
    // Row of lane j: w0 (0 1 2 0 1 2 0 1), w1 (2 0 1 2 0 1 2 0), w2 (1 2 0 1 2 0 1 2); the
    // bias pattern of a vector starting at element e follows the same cycle (e mod 3).
    c.kx0 = cycle(K + 0, 3, 0), c.ky0 = cycle(K + 1, 3, 0), c.kz0 = cycle(K + 2, 3, 0);
    c.kx1 = cycle(K + 0, 3, 2), c.ky1 = cycle(K + 1, 3, 2), c.kz1 = cycle(K + 2, 3, 2);
    c.kx2 = cycle(K + 0, 3, 1), c.ky2 = cycle(K + 1, 3, 1), c.kz2 = cycle(K + 2, 3, 1);
    c.bias0 = cycle(beta, 1, 0), c.bias1 = cycle(beta, 1, 2), c.bias2 = cycle(beta, 1, 1);
    // Gather indices (_mm512_set_epi64 takes lane 7 first). Two-table indices 0-7 select the
    // first operand, 8-15 the second.
    c.gx0 = _mm512_set_epi64(6, 6, 3, 3, 3, 0, 0, 0);        // r0
    c.gy0 = _mm512_set_epi64(7, 7, 4, 4, 4, 1, 1, 1);        // r0
    c.gz0 = _mm512_set_epi64(8, 8, 5, 5, 5, 2, 2, 2);        // r0, r1
    c.gx1 = _mm512_set_epi64(15, 12, 12, 12, 9, 9, 9, 6);    // r0, r1
    c.gy1 = _mm512_set_epi64(15, 12, 12, 12, 9, 9, 9, 7);    // r0, d
    c.gz1 = _mm512_set_epi64(9, 6, 6, 6, 3, 3, 3, 0);        // r1, r2
    c.gx2 = _mm512_set_epi64(13, 13, 13, 10, 10, 10, 7, 7);  // r1, r2
    c.gy2 = _mm512_set_epi64(6, 6, 6, 3, 3, 3, 0, 0);        // r2
    c.gz2 = _mm512_set_epi64(7, 7, 7, 4, 4, 4, 1, 1);        // r2
    return c;
}

// Eight samples from p to q (q == p allowed: everything is loaded before it is stored).
template <bool Streaming>
__attribute__((target("avx512f"), always_inline)) inline void avx512_block(
    const Avx512Constants &c, const double *p, double *q) noexcept {
    const __m512d r0 = _mm512_sub_pd(_mm512_loadu_pd(p), c.bias0);       // in[0..7] - beta
    const __m512d r1 = _mm512_sub_pd(_mm512_loadu_pd(p + 8), c.bias1);   // in[8..15]
    const __m512d r2 = _mm512_sub_pd(_mm512_loadu_pd(p + 16), c.bias2);  // in[16..23]
    const __m512d d = _mm512_sub_pd(_mm512_loadu_pd(p + 9), c.bias0);    // in[9..16]
    const __m512d x0 = _mm512_permutexvar_pd(c.gx0, r0);
    const __m512d y0 = _mm512_permutexvar_pd(c.gy0, r0);
    const __m512d z0 = _mm512_permutex2var_pd(r0, c.gz0, r1);
    const __m512d x1 = _mm512_permutex2var_pd(r0, c.gx1, r1);
    const __m512d y1 = _mm512_permutex2var_pd(r0, c.gy1, d);
    const __m512d z1 = _mm512_permutex2var_pd(r1, c.gz1, r2);
    const __m512d x2 = _mm512_permutex2var_pd(r1, c.gx2, r2);
    const __m512d y2 = _mm512_permutexvar_pd(c.gy2, r2);
    const __m512d z2 = _mm512_permutexvar_pd(c.gz2, r2);
    const __m512d w0 = _mm512_add_pd(
        _mm512_add_pd(_mm512_mul_pd(c.kx0, x0), _mm512_mul_pd(c.ky0, y0)),
        _mm512_mul_pd(c.kz0, z0));
    const __m512d w1 = _mm512_add_pd(
        _mm512_add_pd(_mm512_mul_pd(c.kx1, x1), _mm512_mul_pd(c.ky1, y1)),
        _mm512_mul_pd(c.kz1, z1));
    const __m512d w2 = _mm512_add_pd(
        _mm512_add_pd(_mm512_mul_pd(c.kx2, x2), _mm512_mul_pd(c.ky2, y2)),
        _mm512_mul_pd(c.kz2, z2));
    if (Streaming) {
        _mm512_stream_pd(q, w0);
        _mm512_stream_pd(q + 8, w1);
        _mm512_stream_pd(q + 16, w2);
    } else {
        _mm512_storeu_pd(q, w0);
        _mm512_storeu_pd(q + 8, w1);
        _mm512_storeu_pd(q + 16, w2);
    }
}

__attribute__((target("avx512f"), always_inline)) inline void prefetch3(const double *p,
                                                                         std::uintptr_t d) {
    _mm_prefetch(ahead(p, d), _MM_HINT_T0);
    _mm_prefetch(ahead(p, d + 64), _MM_HINT_T0);
    _mm_prefetch(ahead(p, d + 128), _MM_HINT_T0);
}

template <bool Streaming>
__attribute__((target("avx512f"))) void contiguous_avx512(std::size_t n, const double *in,
                                                          double *out, const double *K,
                                                          const double *beta) noexcept {
    std::size_t i = 0;
    if (Streaming) {
        // _mm512_stream_pd needs 64-byte alignment: at most 7 samples one by one.
        i = samples_to_align(out, 64);
        if (i > n) i = n;
        tail(0, i, in, out, K, beta);
    }
    const Avx512Constants c = avx512_constants(K, beta);
    if (Streaming || n >= kTwoStreamSamples) {
        // Blocks from 32 MiB (streaming, or in place): two streams, half the block apart,
        // advanced in turn. With 4 KiB pages this keeps two page walks and two sets of
        // hardware-prefetcher streams in flight instead of one (1e7 samples here: out of
        // place ~2.4 instead of ~3.2 ns/sample, in place ~2.0 instead of ~2.6). h is a
        // multiple of 8 samples, so both outputs keep the alignment of the first.
        const std::size_t h = ((n - i) / 16) * 8;
        const std::size_t i1 = i + h;
        for (std::size_t k = 0; k < h; k += 8) {
            const double *pa = in + 3 * (i + k), *pb = in + 3 * (i1 + k);
            prefetch3(pa, kPrefetchBytes);
            prefetch3(pb, kPrefetchBytes);
            avx512_block<Streaming>(c, pa, out + 3 * (i + k));
            avx512_block<Streaming>(c, pb, out + 3 * (i1 + k));
        }
        i = i1 + h;
    }
    // Blocks that fit in L2 run ~5 % faster with a shorter prefetch distance.
    const std::uintptr_t distance = n <= kShortPrefetchSamples ? kShortPrefetchBytes : kPrefetchBytes;
    for (; i + 8 <= n; i += 8) {
        const double *p = in + 3 * i;
        prefetch3(p, distance);
        avx512_block<Streaming>(c, p, out + 3 * i);
    }
    if (Streaming) _mm_sfence();
    tail(i, n, in, out, K, beta);
}

#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

const ContiguousKernels kAvx512Kernels = {contiguous_avx512<false>, contiguous_avx512<true>};
#endif

const ContiguousKernels kScalarKernels = {contiguous_scalar, contiguous_scalar};

}  // namespace

void transform_strided(std::size_t n, const double *in, std::ptrdiff_t is, double *out,
                       std::ptrdiff_t os, const double *K, const double *beta) noexcept {
    const double k00 = K[0], k01 = K[1], k02 = K[2], k10 = K[3], k11 = K[4], k12 = K[5],
                 k20 = K[6], k21 = K[7], k22 = K[8];
    const double b0 = beta[0], b1 = beta[1], b2 = beta[2];
    for (std::size_t i = 0; i < n; ++i) {
        const std::ptrdiff_t s = static_cast<std::ptrdiff_t>(i);
        const double *p = in + s * is;
        double *q = out + s * os;
        const double x = p[0] - b0;
        const double y = p[1] - b1;
        const double z = p[2] - b2;
        const double o0 = k00 * x + k01 * y + k02 * z;
        const double o1 = k10 * x + k11 * y + k12 * z;
        const double o2 = k20 * x + k21 * y + k22 * z;
        q[0] = o0;
        q[1] = o1;
        q[2] = o2;
    }
}

const ContiguousKernels *contiguous_kernels(Isa isa) noexcept {
    if (!cpu_has(isa)) return nullptr;
    switch (isa) {
    case Isa::portable:
        return &kScalarKernels;
#if GYROCAL_HAVE_SSE2
    case Isa::sse2:
        return &kSse2Kernels;
#endif
#if GYROCAL_HAVE_DISPATCH
    case Isa::avx2:
        return &kAvx2Kernels;
    case Isa::avx512:
        return &kAvx512Kernels;
#endif
    default:
        return nullptr;
    }
}

}  // namespace comp
}  // namespace gyrocal
