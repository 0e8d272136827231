/* Butterworth design against scipy.signal.butter golden values (golden/make_butter_golden.py)
 * and the design function's argument checking. */
#include <math.h>
#include <string.h>

#include "golden/butter_sos.h"
#include "gyrocal/gyrocal.h"
#include "testing.h"

static void test_matches_scipy(void) {
    size_t n_cases = sizeof BUTTER_CASES / sizeof BUTTER_CASES[0];
    for (size_t i = 0; i < n_cases; ++i) {
        const butter_case *c = &BUTTER_CASES[i];
        double sos[4][6];
        size_t n = 0;
        char what[96];
        snprintf(what, sizeof what, "order %d fc %g fs %g", c->order, c->fc, c->fs);
        CHECK_STATUS(gyrocal_butter_sos(c->order, c->fc, c->fs, &sos[0][0], 4, &n), GYROCAL_OK);
        CHECK(n == (size_t)c->n, what);
        CHECK(gyrocal_butter_sections(c->order) == (size_t)c->n, what);
        for (int s = 0; s < c->n; ++s)
            for (int j = 0; j < 6; ++j) {
                /* b carries the gain (down to 1e-37): compare relatively; a is O(1). */
                double atol = j < 3 ? 0.0 : 1e-12;
                CHECK_CLOSE(sos[s][j], c->sos[s][j], 1e-12, atol, what);
            }
    }
}

static void test_dc_gain_is_one(void) {
    /* A low-pass Butterworth has unit gain at DC: the product over sections of
     * (b0 + b1 + b2) / (1 + a1 + a2) is exactly 1 analytically. */
    for (int order = 1; order <= 8; ++order) {
        double sos[4][6];
        size_t n = 0;
        gyrocal_butter_sos(order, 1.0, 100.0, &sos[0][0], 4, &n);
        double gain = 1.0;
        for (size_t s = 0; s < n; ++s)
            gain *= (sos[s][0] + sos[s][1] + sos[s][2]) / (1.0 + sos[s][4] + sos[s][5]);
        CHECK_CLOSE(gain, 1.0, 1e-11, 0.0, "DC gain");
    }
}

static void test_bad_arguments(void) {
    double sos[4][6];
    size_t n = 99;
    CHECK_STATUS(gyrocal_butter_sos(0, 1.0, 100.0, &sos[0][0], 4, &n), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_create_error(), "order") != NULL, "message names the order");
    CHECK(n == 0, "n_sections cleared on error");
    CHECK_STATUS(gyrocal_butter_sos(9, 1.0, 100.0, &sos[0][0], 4, &n), GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_butter_sos(3, 50.0, 100.0, &sos[0][0], 4, &n), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_create_error(), "cutoff") != NULL, "message names the cutoff");
    CHECK_STATUS(gyrocal_butter_sos(3, -1.0, 100.0, &sos[0][0], 4, &n), GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_butter_sos(3, 1.0, NAN, &sos[0][0], 4, &n), GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_butter_sos(5, 1.0, 100.0, &sos[0][0], 2, &n), GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_butter_sos(3, 1.0, 100.0, NULL, 4, &n), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_butter_sos(3, 1.0, 100.0, &sos[0][0], 4, NULL), GYROCAL_E_NULL);
    CHECK(gyrocal_butter_sections(0) == 0 && gyrocal_butter_sections(9) == 0, "sections of bad order");
}

int main(void) {
    test_matches_scipy();
    test_dc_gain_is_one();
    test_bad_arguments();
    return gyrocal_test_finish("test_butterworth");
}
