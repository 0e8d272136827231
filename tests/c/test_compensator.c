/* Compensator: apply against a hand-written long-double C (x - b), every layout; inversion;
 * rejected inputs. */
#include <gyrocal/gyrocal.h>

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "internal/compensator_testing.h" /* library-internal kernel selection */
#include "testing.h"

static const double kC[9] = {1.0002, -3.1e-4, 2.2e-4, 4.5e-4, 0.9997, -1.3e-4,
                             -2.7e-4, 3.9e-4, 1.0005};
static const double kBias[3] = {1.2e-5, -3.4e-5, 5.6e-6};

static uint64_t rng_state = 0x2545F4914F6CDD1Dull;
static double uniform(double lo, double hi) {
    uint64_t x = rng_state;
    x ^= x >> 12;
    x ^= x << 25;
    x ^= x >> 27;
    rng_state = x;
    return lo + (hi - lo) * (double)((x * 0x2545F4914F6CDD1Dull) >> 11) / 9007199254740992.0;
}

static void fill(double *p, size_t count) {
    size_t i;
    for (i = 0; i < count; ++i) p[i] = uniform(-0.5, 0.5);
}

/* |out - K (x - beta)| <= 1e-15 * sum_j |K_rj (x_j - beta_j)| (+ tiny), in long double. */
static int matches(const double K[9], const double beta[3], const double *x, const double *out) {
    int r, j;
    for (r = 0; r < 3; ++r) {
        long double ref = 0.0L, mag = 0.0L;
        for (j = 0; j < 3; ++j) {
            long double t = (long double)K[3 * r + j] * ((long double)x[j] - (long double)beta[j]);
            ref += t;
            mag += fabsl(t);
        }
        if (!(fabsl((long double)out[r] - ref) <= 1e-15L * mag + 1e-300L)) {
            fprintf(stderr, "  row %d: got %.17g expected %.17Lg\n", r, out[r], ref);
            return 0;
        }
    }
    return 1;
}

static void check_block(const double K[9], const double beta[3], size_t n, const double *in,
                        ptrdiff_t is, const double *out, ptrdiff_t os, const char *what) {
    size_t i;
    int ok = 1;
    for (i = 0; i < n && ok; ++i) {
        ok = matches(K, beta, in + (ptrdiff_t)i * is, out + (ptrdiff_t)i * os);
        if (!ok) fprintf(stderr, "  %s: sample %zu\n", what, i);
    }
    CHECK(ok, what);
}

static void test_apply_layouts(void) {
    enum { N = 101 };
    gyrocal_compensator *comp = NULL;
    double in[5 * N], out[5 * N], work[5 * N], beta[3], zero[3] = {0, 0, 0};
    const double dt = 0.01;
    size_t i;
    int j;

    CHECK_STATUS(gyrocal_compensator_create_from_correction(kC, kBias, &comp), GYROCAL_OK);
    fill(in, 5 * N);

    /* contiguous, every block length 0..9 (SIMD pairs and the scalar tail) */
    for (i = 0; i < 10; ++i) {
        memset(out, 0, sizeof out);
        CHECK_STATUS(gyrocal_compensator_apply_rate(comp, i, in, 3, out, 3), GYROCAL_OK);
        check_block(kC, kBias, i, in, 3, out, 3, "rate, contiguous, short block");
        CHECK(out[3 * i] == 0.0, "nothing written past the block");
    }
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, in, 3, out, 3), GYROCAL_OK);
    check_block(kC, kBias, N, in, 3, out, 3, "rate, contiguous");
    /* unaligned start */
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N - 1, in + 1, 3, out + 1, 3), GYROCAL_OK);
    check_block(kC, kBias, N - 1, in + 1, 3, out + 1, 3, "rate, contiguous, unaligned");

    /* strided: stride 5 in, 3 out; 3 in, 5 out; 5 and 5 */
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, in, 5, out, 3), GYROCAL_OK);
    check_block(kC, kBias, N, in, 5, out, 3, "rate, stride 5 -> 3");
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N / 2, in, 3, out, 5), GYROCAL_OK);
    check_block(kC, kBias, N / 2, in, 3, out, 5, "rate, stride 3 -> 5");
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, in, 5, out, 5), GYROCAL_OK);
    check_block(kC, kBias, N, in, 5, out, 5, "rate, stride 5 -> 5");
    /* negative strides: walk backwards from the last sample */
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, in + 5 * (N - 1), -5, out, 3),
                 GYROCAL_OK);
    check_block(kC, kBias, N, in + 5 * (N - 1), -5, out, 3, "rate, stride -5 -> 3");
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, in, 3, out + 3 * (N - 1), -3),
                 GYROCAL_OK);
    check_block(kC, kBias, N, in, 3, out + 3 * (N - 1), -3, "rate, stride 3 -> -3");

    /* in place, contiguous and strided */
    memcpy(work, in, sizeof in);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, work, 3, work, 3), GYROCAL_OK);
    check_block(kC, kBias, N, in, 3, work, 3, "rate, in place, contiguous");
    memcpy(work, in, sizeof in);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, work, 5, work, 5), GYROCAL_OK);
    check_block(kC, kBias, N, in, 5, work, 5, "rate, in place, stride 5");
    for (i = 0; i < N; ++i) {
        CHECK(work[5 * i + 3] == in[5 * i + 3] && work[5 * i + 4] == in[5 * i + 4],
              "padding untouched");
    }

    /* increments: out = C (in - b dt) */
    for (j = 0; j < 3; ++j) beta[j] = kBias[j] * dt;
    CHECK_STATUS(gyrocal_compensator_apply_increment(comp, N, in, 3, out, 3, dt), GYROCAL_OK);
    check_block(kC, beta, N, in, 3, out, 3, "increment, contiguous");
    CHECK_STATUS(gyrocal_compensator_apply_increment(comp, N, in + 5 * (N - 1), -5, out, 5, dt),
                 GYROCAL_OK);
    check_block(kC, beta, N, in + 5 * (N - 1), -5, out, 5, "increment, stride -5 -> 5");
    memcpy(work, in, sizeof in);
    CHECK_STATUS(gyrocal_compensator_apply_increment(comp, N, work, 3, work, 3, dt), GYROCAL_OK);
    check_block(kC, beta, N, in, 3, work, 3, "increment, in place");

    /* one sample */
    for (i = 0; i < 5; ++i) {
        gyrocal_compensator_apply1(comp, in + 3 * i, out);
        CHECK(matches(kC, kBias, in + 3 * i, out), "apply1");
    }
    memcpy(work, in, 3 * sizeof(double));
    gyrocal_compensator_apply1(comp, work, work);
    CHECK(matches(kC, kBias, in, work), "apply1 in place");

    /* drift-equivalent: eps = (M - I) cmd, M from get() */
    {
        double M[9], D[9];
        CHECK_STATUS(gyrocal_compensator_get(comp, NULL, M, NULL), GYROCAL_OK);
        for (j = 0; j < 9; ++j) D[j] = M[j] - (j % 4 == 0 ? 1.0 : 0.0);
        CHECK_STATUS(gyrocal_compensator_drift_equivalent(comp, N, in, 5, out, 3), GYROCAL_OK);
        check_block(D, zero, N, in, 5, out, 3, "drift equivalent");
        CHECK_STATUS(gyrocal_compensator_drift_equivalent(comp, N, in, 3, out, 3), GYROCAL_OK);
        check_block(D, zero, N, in, 3, out, 3, "drift equivalent, contiguous");
    }

    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, 0, in, 3, out, 3), GYROCAL_OK);
    gyrocal_compensator_destroy(comp);
}

/* Blocks far beyond the caches take the streaming-store path: same bits as small blocks. */
static void test_large_block(void) {
    const size_t n = (size_t)3000001;
    gyrocal_compensator *comp = NULL;
    double *in = malloc((3 * n + 1) * sizeof(double));
    double *big = malloc((3 * n + 1) * sizeof(double));
    double *small = malloc((3 * n + 1) * sizeof(double));
    size_t i, k;
    int offset, same;
    if (in == NULL || big == NULL || small == NULL) {
        CHECK(0, "allocation for the large block");
        free(in), free(big), free(small);
        return;
    }
    CHECK_STATUS(gyrocal_compensator_create_from_correction(kC, kBias, &comp), GYROCAL_OK);
    fill(in, 3 * n + 1);
    for (offset = 0; offset < 2; ++offset) { /* 16-byte aligned and misaligned outputs */
        CHECK_STATUS(gyrocal_compensator_apply_rate(comp, n, in, 3, big + offset, 3), GYROCAL_OK);
        for (k = 0; k < n; k += 1000) {
            size_t m = n - k < 1000 ? n - k : 1000;
            gyrocal_compensator_apply_rate(comp, m, in + 3 * k, 3, small + 3 * k, 3);
        }
        same = memcmp(big + offset, small, 3 * n * sizeof(double)) == 0;
        CHECK(same, "large block == the same data in small blocks, bitwise");
        for (i = 0; i < n; i += 99991) CHECK(matches(kC, kBias, in + 3 * i, small + 3 * i), "large");
    }
    gyrocal_compensator_destroy(comp);
    free(in), free(big), free(small);
}

/* Every contiguous kernel this CPU runs (scalar, SSE2, AVX2, AVX-512F, forced through the
 * internal hook) against apply1, the scalar reference, BITWISE: every length 0..40 and odd
 * ones, unaligned input and output, in place, all three block functions, and blocks on both
 * sides of the 32 MB streaming threshold with every output alignment. The inputs include
 * -0.0 and infinities (not NaN: which NaN payload survives an add of two NaNs depends on
 * operand order, which the compiler may commute). */
static void reference_block(gyrocal_compensator *comp, size_t n, const double *in, double *out) {
    size_t i;
    for (i = 0; i < n; ++i) gyrocal_compensator_apply1(comp, in + 3 * i, out + 3 * i);
}

static void test_kernels_bitwise(void) {
    static const char *const names[] = {"scalar", "SSE2", "AVX2", "AVX-512F"};
    const size_t big = 1398102; /* 32 MiB / 24 rounded up: the first streaming size */
    const size_t cap = 3 * (big + 2) + 16;
    gyrocal_compensator *comp = NULL, *drift = NULL, *incr = NULL;
    double *in = malloc(cap * sizeof(double));
    double *out = malloc(cap * sizeof(double));
    double *ref = malloc(cap * sizeof(double));
    double M[9], D[9], zero[3] = {0, 0, 0}, beta[3];
    const double dt = 0.005;
    int isa, tested = 0, j;
    if (in == NULL || out == NULL || ref == NULL) {
        CHECK(0, "allocation for the kernel test");
        free(in), free(out), free(ref);
        return;
    }
    fill(in, cap);
    in[7] = -0.0, in[20] = INFINITY, in[33] = -INFINITY, in[46] = 0.0, in[47] = -0.0;
    CHECK_STATUS(gyrocal_compensator_create_from_correction(kC, kBias, &comp), GYROCAL_OK);
    /* drift_equivalent and apply_increment run the same kernels with K = M - I, beta = 0 and
     * beta = b dt: their references are compensators created with exactly those. */
    CHECK_STATUS(gyrocal_compensator_get(comp, NULL, M, NULL), GYROCAL_OK);
    for (j = 0; j < 9; ++j) D[j] = M[j] - (j % 4 == 0 ? 1.0 : 0.0);
    for (j = 0; j < 3; ++j) beta[j] = kBias[j] * dt;
    CHECK_STATUS(gyrocal_compensator_create_from_correction(D, zero, &drift), GYROCAL_OK);
    CHECK_STATUS(gyrocal_compensator_create_from_correction(kC, beta, &incr), GYROCAL_OK);

    for (isa = 0; isa < 4; ++isa) {
        size_t n, k;
        int ioff, ooff, same = 1;
        if (gyrocal_internal_compensator_kernel(isa) != isa) {
            fprintf(stderr, "  kernel %s: not available here, skipped\n", names[isa]);
            continue;
        }
        ++tested;
        /* short and odd lengths, every 8-byte offset of input and output in a 64-byte line */
        for (n = 0; n <= 40 && same; ++n) {
            for (ioff = 0; ioff < 8 && same; ++ioff) {
                for (ooff = 0; ooff < 8 && same; ++ooff) {
                    memset(out, 0, (3 * n + 16) * sizeof(double));
                    reference_block(comp, n, in + ioff, ref);
                    gyrocal_compensator_apply_rate(comp, n, in + ioff, 3, out + ooff, 3);
                    same = memcmp(out + ooff, ref, 3 * n * sizeof(double)) == 0 &&
                           out[ooff + 3 * n] == 0.0 && (ooff == 0 || out[ooff - 1] == 0.0);
                }
            }
        }
        CHECK(same, "contiguous kernel == apply1 bitwise, short blocks, all offsets");
        {
            static const size_t odd[] = {101, 1001, 4097, 10007};
            for (k = 0; k < sizeof odd / sizeof odd[0]; ++k) {
                n = odd[k];
                reference_block(comp, n, in + 1, ref);
                gyrocal_compensator_apply_rate(comp, n, in + 1, 3, out + 3, 3);
                CHECK(memcmp(out + 3, ref, 3 * n * sizeof(double)) == 0, "odd length, unaligned");
                memcpy(out, in + 1, 3 * n * sizeof(double)); /* in place, unaligned */
                gyrocal_compensator_apply_rate(comp, n, out, 3, out, 3);
                CHECK(memcmp(out, ref, 3 * n * sizeof(double)) == 0, "in place");
                reference_block(drift, n, in, ref);
                gyrocal_compensator_drift_equivalent(comp, n, in, 3, out, 3);
                CHECK(memcmp(out, ref, 3 * n * sizeof(double)) == 0, "drift_equivalent");
                reference_block(incr, n, in + 2, ref);
                gyrocal_compensator_apply_increment(comp, n, in + 2, 3, out + 5, 3, dt);
                CHECK(memcmp(out + 5, ref, 3 * n * sizeof(double)) == 0, "apply_increment");
            }
        }
        /* both sides of the streaming threshold; streaming: every output alignment */
        reference_block(comp, big + 1, in + 1, ref);
        for (n = big - 1; n <= big + 1; ++n) {
            for (ooff = 0; ooff < 8; ++ooff) {
                if (n < big && ooff > 0) break;
                gyrocal_compensator_apply_rate(comp, n, in + 1, 3, out + ooff, 3);
                same = memcmp(out + ooff, ref, 3 * n * sizeof(double)) == 0;
                if (!same) fprintf(stderr, "  %s: n %zu, output offset %d\n", names[isa], n, ooff);
                CHECK(same, "large block (streaming from 32 MiB) == apply1 bitwise");
            }
        }
        memcpy(out, in + 1, 3 * big * sizeof(double)); /* in place never streams */
        gyrocal_compensator_apply_rate(comp, big, out, 3, out, 3);
        CHECK(memcmp(out, ref, 3 * big * sizeof(double)) == 0, "large block in place");
        fprintf(stderr, "  kernel %s: bitwise equal to apply1\n", names[isa]);
    }
    CHECK(tested >= 1, "at least the scalar kernel ran");
    CHECK(gyrocal_internal_compensator_kernel(-1) >= 0, "back to the automatic kernel");
    gyrocal_compensator_destroy(comp);
    gyrocal_compensator_destroy(drift);
    gyrocal_compensator_destroy(incr);
    free(in), free(out), free(ref);
}

static void test_inversion(void) {
    static const double M[9] = {1.0003, 3.006e-4, -1.697e-4, 2.327e-4, 0.9998, -3.442e-4,
                                1.115e-4, 4.363e-4, 1.0005};
    gyrocal_compensator *comp = NULL;
    double C[9], Mg[9], b[3];
    int i, j, k;

    CHECK_STATUS(gyrocal_compensator_create_from_model(M, NULL, &comp), GYROCAL_OK);
    CHECK_STATUS(gyrocal_compensator_get(comp, C, Mg, b), GYROCAL_OK);
    CHECK(memcmp(M, Mg, sizeof M) == 0, "get returns the M given");
    CHECK(b[0] == 0.0 && b[1] == 0.0 && b[2] == 0.0, "NULL bias is zero");
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            long double s = 0.0L, t = 0.0L;
            for (k = 0; k < 3; ++k) {
                s += (long double)C[3 * i + k] * M[3 * k + j];
                t += (long double)M[3 * i + k] * C[3 * k + j];
            }
            CHECK_CLOSE((double)s, i == j ? 1.0 : 0.0, 0.0, 1e-15, "C M = I");
            CHECK_CLOSE((double)t, i == j ? 1.0 : 0.0, 0.0, 1e-15, "M C = I");
        }
    }
    gyrocal_compensator_destroy(comp);

    CHECK_STATUS(gyrocal_compensator_create_from_correction(kC, kBias, &comp), GYROCAL_OK);
    CHECK_STATUS(gyrocal_compensator_get(comp, C, Mg, b), GYROCAL_OK);
    CHECK(memcmp(C, kC, sizeof C) == 0 && memcmp(b, kBias, sizeof b) == 0,
          "get returns the C and bias given");
    for (i = 0; i < 3; ++i) {
        for (j = 0; j < 3; ++j) {
            long double s = 0.0L;
            for (k = 0; k < 3; ++k) s += (long double)Mg[3 * i + k] * kC[3 * k + j];
            CHECK_CLOSE((double)s, i == j ? 1.0 : 0.0, 0.0, 1e-15, "M = C^-1");
        }
    }
    CHECK_STATUS(gyrocal_compensator_get(comp, NULL, NULL, NULL), GYROCAL_OK);

    /* update switches the calibration */
    CHECK_STATUS(gyrocal_compensator_update_model(comp, M, kBias), GYROCAL_OK);
    CHECK_STATUS(gyrocal_compensator_get(comp, C, Mg, b), GYROCAL_OK);
    CHECK(memcmp(Mg, M, sizeof M) == 0, "update_model published");
    {
        double x[3] = {0.1, -0.2, 0.3}, y[3];
        gyrocal_compensator_apply1(comp, x, y);
        CHECK(matches(C, kBias, x, y), "apply uses the update");
    }
    CHECK_STATUS(gyrocal_compensator_update_correction(comp, kC, NULL), GYROCAL_OK);
    CHECK_STATUS(gyrocal_compensator_get(comp, C, NULL, b), GYROCAL_OK);
    CHECK(memcmp(C, kC, sizeof C) == 0 && b[0] == 0.0, "update_correction published");
    gyrocal_compensator_destroy(comp);
}

static void test_rejected(void) {
    static const double singular[9] = {1, 2, 3, 2, 4, 6, 0, 0, 1};
    static const double ill[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1e-10};
    static const double zero[9] = {0, 0, 0, 0, 0, 0, 0, 0, 0};
    gyrocal_compensator *comp = (gyrocal_compensator *)&rng_state; /* must be reset to NULL */
    double bad[9], badb[3] = {0, NAN, 0}, C[9], x[6] = {0}, y[6];
    memcpy(bad, kC, sizeof bad);
    bad[4] = INFINITY;

    CHECK_STATUS(gyrocal_compensator_create_from_model(singular, NULL, &comp), GYROCAL_E_SINGULAR);
    CHECK(comp == NULL, "out is NULL after a failed create");
    CHECK(strstr(gyrocal_create_error(), "singular") != NULL, "singular message");
    CHECK(strstr(gyrocal_create_error(), "forward_model_M") != NULL, "names the matrix");
    CHECK_STATUS(gyrocal_compensator_create_from_model(ill, NULL, &comp), GYROCAL_E_SINGULAR);
    CHECK_STATUS(gyrocal_compensator_create_from_model(zero, NULL, &comp), GYROCAL_E_SINGULAR);
    CHECK_STATUS(gyrocal_compensator_create_from_correction(singular, NULL, &comp),
                 GYROCAL_E_SINGULAR);
    CHECK(strstr(gyrocal_create_error(), "correction_C") != NULL, "names C");
    CHECK_STATUS(gyrocal_compensator_create_from_model(bad, NULL, &comp), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_create_error(), "forward_model_M[4]") != NULL, "names the element");
    bad[4] = NAN;
    CHECK_STATUS(gyrocal_compensator_create_from_correction(bad, NULL, &comp),
                 GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_compensator_create_from_correction(kC, badb, &comp),
                 GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_create_error(), "bias_rad_s[1]") != NULL, "names the bias");
    CHECK_STATUS(gyrocal_compensator_create_from_correction(NULL, NULL, &comp), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_compensator_create_from_model(kC, NULL, NULL), GYROCAL_E_NULL);
    CHECK(strlen(gyrocal_create_error()) > 0, "NULL out message");

    CHECK_STATUS(gyrocal_compensator_create_from_correction(kC, kBias, &comp), GYROCAL_OK);
    CHECK(strcmp(gyrocal_compensator_last_error(comp), "") == 0, "no error yet");
    CHECK_STATUS(gyrocal_compensator_update_model(comp, singular, NULL), GYROCAL_E_SINGULAR);
    CHECK(strstr(gyrocal_compensator_last_error(comp), "singular") != NULL, "update message");
    CHECK_STATUS(gyrocal_compensator_update_correction(comp, bad, NULL), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_compensator_last_error(comp), "correction_C[4]") != NULL,
          "update names the element");
    CHECK_STATUS(gyrocal_compensator_update_correction(comp, NULL, NULL), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_compensator_get(comp, C, NULL, NULL), GYROCAL_OK);
    CHECK(memcmp(C, kC, sizeof C) == 0, "failed updates leave the calibration alone");

    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, 2, NULL, 3, y, 3), GYROCAL_E_NULL);
    CHECK(strstr(gyrocal_compensator_last_error(comp), "input") != NULL, "NULL input named");
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, 2, x, 3, NULL, 3), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, 2, x, 2, y, 3), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_compensator_last_error(comp), "stride") != NULL, "stride named");
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, 2, x, 3, y, 0), GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, 2, x, -2, y, 3), GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, 1, x, 3, x, 4), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_compensator_last_error(comp), "in-place") != NULL, "in-place named");
    CHECK_STATUS(gyrocal_compensator_apply_increment(comp, 2, x, 3, y, 3, 0.0),
                 GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_compensator_last_error(comp), "dt_s") != NULL, "dt named");
    CHECK_STATUS(gyrocal_compensator_apply_increment(comp, 2, x, 3, y, 3, -1.0),
                 GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_compensator_apply_increment(comp, 2, x, 3, y, 3, NAN),
                 GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_compensator_apply_increment(comp, 2, x, 3, y, 3, INFINITY),
                 GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_compensator_drift_equivalent(comp, 2, x, 3, NULL, 3), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_compensator_drift_equivalent(comp, 2, x, 1, y, 3),
                 GYROCAL_E_INVALID_ARG);
    gyrocal_compensator_destroy(comp);

    CHECK_STATUS(gyrocal_compensator_apply_rate(NULL, 1, x, 3, y, 3), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_compensator_apply_increment(NULL, 1, x, 3, y, 3, 1.0), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_compensator_drift_equivalent(NULL, 1, x, 3, y, 3), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_compensator_update_correction(NULL, kC, NULL), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_compensator_update_model(NULL, kC, NULL), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_compensator_get(NULL, C, NULL, NULL), GYROCAL_E_NULL);
    CHECK(gyrocal_compensator_last_error(NULL) != NULL, "last_error(NULL) is a string");
    gyrocal_compensator_destroy(NULL);
}

/* The compensator's automatic kernel follows the library's one CPU switch: under
 * GYROCAL_MAX_ISA (set by the ctest variants .avx2, .baseline, .portable) it never uses a
 * wider kernel than the cap allows; "portable" means the plain scalar loop. */
static void test_kernel_follows_the_cpu_switch(void) {
    const char *cap = getenv("GYROCAL_MAX_ISA");
    int automatic;
    gyrocal_internal_compensator_kernel(-1);
    automatic = gyrocal_internal_compensator_kernel(-2); /* query */
    CHECK(automatic >= 0 && automatic <= 3, "a kernel is in use");
    if (cap == NULL) return;
    fprintf(stderr, "  GYROCAL_MAX_ISA=%s: automatic kernel %d\n", cap, automatic);
    if (strcmp(cap, "portable") == 0) CHECK(automatic == 0, "portable: the scalar kernel");
    if (strcmp(cap, "baseline") == 0) CHECK(automatic <= 1, "baseline: SSE2 at most");
    if (strcmp(cap, "avx2") == 0) CHECK(automatic <= 2, "avx2: no AVX-512");
}

int main(void) {
    test_kernel_follows_the_cpu_switch();
    test_apply_layouts();
    test_large_block();
    test_kernels_bitwise();
    test_inversion();
    test_rejected();
    return gyrocal_test_finish("test_compensator");
}
