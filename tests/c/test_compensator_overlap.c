/* Compensator block functions with input and output in one buffer: a partial overlap is
 * refused with GYROCAL_E_INVALID_ARG and a message (before, it returned garbage with OK);
 * the exact in-place case and disjoint blocks still work and give C (x - b). */
#include <gyrocal/gyrocal.h>

#include <math.h>
#include <string.h>

#include "testing.h"

static const double kC[9] = {1.0002, -3.1e-4, 2.2e-4, 4.5e-4, 0.9997, -1.3e-4,
                             -2.7e-4, 3.9e-4, 1.0005};
static const double kBias[3] = {1.2e-5, -3.4e-5, 5.6e-6};

enum { N = 40, CAP = 6 * N + 16 };

static void fill(double *p, size_t count) {
    size_t i;
    for (i = 0; i < count; ++i) p[i] = 0.01 * sin(0.37 * (double)i) + 1e-3 * (double)(i % 7);
}

/* One apply_rate / apply_increment / drift_equivalent call on the given layout. */
static gyrocal_status call(gyrocal_compensator *c, int kind, size_t n, const double *in,
                           ptrdiff_t is, double *out, ptrdiff_t os) {
    if (kind == 0) return gyrocal_compensator_apply_rate(c, n, in, is, out, os);
    if (kind == 1) return gyrocal_compensator_apply_increment(c, n, in, is, out, os, 0.01);
    return gyrocal_compensator_drift_equivalent(c, n, in, is, out, os);
}

static void test_partial_overlap_refused(gyrocal_compensator *comp) {
    static const char *names[3] = {"apply_rate", "apply_increment", "drift_equivalent"};
    double buf[CAP], before[CAP];
    int kind;
    for (kind = 0; kind < 3; ++kind) {
        /* The reproduction: out one sample after in, and every shift of 1..5 doubles,
         * both directions, contiguous and strided, and the negative-stride mirror. */
        struct {
            ptrdiff_t in_off, is, out_off, os;
            size_t n;
        } cases[] = {
            {0, 3, 3, 3, N},   {3, 3, 0, 3, N},      {0, 3, 1, 3, N},   {1, 3, 0, 3, N},
            {0, 3, 2, 3, N},   {0, 5, 4, 5, N},      {0, 3, 3 * (N - 1), 3, N},
            {0, 6, 3, 3, N},   {0, 3, 0, 6, N},      /* same start, different strides */
            {3 * (N - 1), -3, 3 * (N - 1) - 3, -3, N}, /* negative strides */
            {3 * (N - 1), -3, 0, 3, N},             /* the same range read backwards */
            {0, 3, 5, 3, 2},                        /* two samples, one double shared */
        };
        size_t k;
        for (k = 0; k < sizeof cases / sizeof cases[0]; ++k) {
            fill(buf, CAP);
            memcpy(before, buf, sizeof buf);
            const gyrocal_status st = call(comp, kind, cases[k].n, buf + cases[k].in_off,
                                           cases[k].is, buf + cases[k].out_off, cases[k].os);
            CHECK(st == GYROCAL_E_INVALID_ARG, names[kind]);
            /* (in == out with unequal strides has its own in-place message) */
            CHECK(strstr(gyrocal_compensator_last_error(comp), "overlap") != NULL ||
                      strstr(gyrocal_compensator_last_error(comp), "in-place") != NULL,
                  "message names the overlap");
            CHECK(memcmp(buf, before, sizeof buf) == 0, "a refused call writes nothing");
            if (st != GYROCAL_E_INVALID_ARG)
                fprintf(stderr, "  %s case %zu: status %d\n", names[kind], k, (int)st);
        }
    }
}

/* Independent truth: out = C (x - b) evaluated here in long double. */
static int rate_ok(const double *x, const double *y) {
    int r, j;
    for (r = 0; r < 3; ++r) {
        long double ref = 0.0L;
        for (j = 0; j < 3; ++j) ref += (long double)kC[3 * r + j] * ((long double)x[j] - (long double)kBias[j]);
        if (!(fabsl((long double)y[r] - ref) <= 1e-15L * fabsl(ref) + 1e-18L)) return 0;
    }
    return 1;
}

static void test_allowed_layouts(gyrocal_compensator *comp) {
    double buf[CAP], x[CAP];
    size_t i;
    /* exact in place, contiguous and strided */
    fill(buf, CAP);
    memcpy(x, buf, sizeof buf);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, buf, 3, buf, 3), GYROCAL_OK);
    for (i = 0; i < N; ++i) CHECK(rate_ok(x + 3 * i, buf + 3 * i), "in place, stride 3");
    fill(buf, CAP);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, buf, 5, buf, 5), GYROCAL_OK);
    for (i = 0; i < N; ++i) CHECK(rate_ok(x + 5 * i, buf + 5 * i), "in place, stride 5");
    /* disjoint halves of one buffer, adjacent (out starts right after in ends) */
    fill(buf, CAP);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, buf, 3, buf + 3 * N, 3), GYROCAL_OK);
    for (i = 0; i < N; ++i) CHECK(rate_ok(x + 3 * i, buf + 3 * N + 3 * i), "adjacent blocks");
    fill(buf, CAP);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, buf + 3 * N, 3, buf, 3), GYROCAL_OK);
    for (i = 0; i < N; ++i) CHECK(rate_ok(x + 3 * N + 3 * i, buf + 3 * i), "adjacent, out first");
    /* one sample: overlap is only possible within its 3 doubles */
    fill(buf, CAP);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, 1, buf, 3, buf + 3, 3), GYROCAL_OK);
    CHECK(rate_ok(x, buf + 3), "one sample, next to its input");
    /* n = 0 is a no-op whatever the pointers */
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, 0, buf, 3, buf + 1, 3), GYROCAL_OK);
}

int main(void) {
    gyrocal_compensator *comp = NULL;
    CHECK_STATUS(gyrocal_compensator_create_from_correction(kC, kBias, &comp), GYROCAL_OK);
    if (comp) {
        test_partial_overlap_refused(comp);
        test_allowed_layouts(comp);
    }
    gyrocal_compensator_destroy(comp);
    return gyrocal_test_finish("test_compensator_overlap");
}
