/* The compensator is bitwise the same on every path and every CPU: its outputs on a fixed
 * input equal, bit for bit, golden values computed independently in Python binary64 with the
 * documented evaluation order (golden/make_compensator_golden.py) -- rates, increments and
 * the drift-equivalent form, as contiguous blocks (SIMD kernels on x86-64), strided blocks,
 * in place and one sample at a time. On x86-64 ctest runs it on every kernel
 * (GYROCAL_MAX_ISA variants); scripts/cross-test.sh runs it on aarch64 and big-endian s390x. */
#include <gyrocal/gyrocal.h>

#include <stdio.h>
#include <string.h>

#include "golden/compensator_golden.h"
#include "testing.h"

enum { N = GOLDEN_COMP_N, STRIDE = 5 };

static int same_rows(const double *got, ptrdiff_t stride, const double *want, const char *what) {
    int i, j, bad = 0;
    for (i = 0; i < N; ++i) {
        for (j = 0; j < 3; ++j) {
            const double g = got[i * stride + j], w = want[3 * i + j];
            if (memcmp(&g, &w, sizeof g) != 0) {
                if (bad < 3) fprintf(stderr, "  %s row %d [%d]: %a, golden %a\n", what, i, j, g, w);
                ++bad;
            }
        }
    }
    return bad == 0;
}

int main(void) {
    gyrocal_compensator *comp = NULL, *model = NULL;
    static double out[N * STRIDE], strided_in[N * STRIDE], inplace[3 * N];
    int i, j;

    CHECK_STATUS(gyrocal_compensator_create_from_correction(GOLDEN_COMP_C, GOLDEN_COMP_BIAS, &comp),
                 GYROCAL_OK);
    CHECK_STATUS(gyrocal_compensator_create_from_model(GOLDEN_COMP_M, NULL, &model), GYROCAL_OK);
    if (comp == NULL || model == NULL) return gyrocal_test_finish("test_compensator_golden");
    for (i = 0; i < N; ++i) {
        for (j = 0; j < 3; ++j) strided_in[i * STRIDE + j] = GOLDEN_COMP_IN[3 * i + j];
    }

    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, GOLDEN_COMP_IN, 3, out, 3), GYROCAL_OK);
    CHECK(same_rows(out, 3, GOLDEN_COMP_RATE, "rate contiguous"), "rates == golden, contiguous");
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, strided_in, STRIDE, out, STRIDE), GYROCAL_OK);
    CHECK(same_rows(out, STRIDE, GOLDEN_COMP_RATE, "rate strided"), "rates == golden, strided");
    memcpy(inplace, GOLDEN_COMP_IN, sizeof inplace);
    CHECK_STATUS(gyrocal_compensator_apply_rate(comp, N, inplace, 3, inplace, 3), GYROCAL_OK);
    CHECK(same_rows(inplace, 3, GOLDEN_COMP_RATE, "rate in place"), "rates == golden, in place");
    for (i = 0; i < N; ++i) gyrocal_compensator_apply1(comp, GOLDEN_COMP_IN + 3 * i, out + 3 * i);
    CHECK(same_rows(out, 3, GOLDEN_COMP_RATE, "apply1"), "apply1 == golden");

    CHECK_STATUS(gyrocal_compensator_apply_increment(comp, N, GOLDEN_COMP_IN, 3, out, 3, GOLDEN_COMP_DT),
                 GYROCAL_OK);
    CHECK(same_rows(out, 3, GOLDEN_COMP_INCREMENT, "increment"), "increments == golden");
    CHECK_STATUS(gyrocal_compensator_apply_increment(comp, N, strided_in, STRIDE, out, STRIDE,
                                                     GOLDEN_COMP_DT), GYROCAL_OK);
    CHECK(same_rows(out, STRIDE, GOLDEN_COMP_INCREMENT, "increment strided"), "strided increments");

    CHECK_STATUS(gyrocal_compensator_drift_equivalent(model, N, GOLDEN_COMP_IN, 3, out, 3), GYROCAL_OK);
    CHECK(same_rows(out, 3, GOLDEN_COMP_DRIFT, "drift"), "drift equivalent == golden");
    CHECK_STATUS(gyrocal_compensator_drift_equivalent(model, N, strided_in, STRIDE, out, STRIDE),
                 GYROCAL_OK);
    CHECK(same_rows(out, STRIDE, GOLDEN_COMP_DRIFT, "drift strided"), "strided drift equivalent");

    gyrocal_compensator_destroy(comp);
    gyrocal_compensator_destroy(model);
    return gyrocal_test_finish("test_compensator_golden");
}
