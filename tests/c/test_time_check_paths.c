/* Every timestamp check path refuses a repeated or backwards time after the settle time:
 * the per-sample loop (strided input, ls) and the vectorised check of the paper method's
 * contiguous layout (t and dither stride 1, rows of 3: AVX2/AVX-512, four samples at a time).
 * Dropping the abs() of the vectorised check let both through on AVX2/AVX-512 (mutation
 * survivor of issue 14): no paper test pushed a bad time contiguously in >= 4-sample runs.
 * Also: the samples before the bad one are kept, the estimator stays usable, and the
 * message names the sample. */
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static void check_bad_time(gyrocal_method method, int strided, size_t at, double new_t,
                           const char *what, const char *message) {
    signal_spec s;
    signal_default(&s);
    s.duration_s = 60.0;
    s.coupling[1] = -1.0;
    signal_data d = signal_make(&s);
    d.t[at] = new_t;
    /* The strided layout: the same values in rows of 5 with t and dither interleaved. */
    double *wide = NULL;
    gyrocal_estimator_config cfg = signal_config(method);
    gyrocal_estimator *e = NULL;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    gyrocal_status st;
    if (strided) {
        wide = malloc(5 * d.n * sizeof *wide);
        for (size_t i = 0; i < d.n; ++i) {
            wide[5 * i] = d.t[i];
            wide[5 * i + 1] = d.dither[i];
            memcpy(wide + 5 * i + 2, d.gyro + 3 * i, 3 * sizeof(double));
        }
        st = gyrocal_estimator_push(e, d.n, wide, 5, wide + 1, 5, wide + 2, 5, 1);
    } else {
        st = gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1);
    }
    CHECK(st == GYROCAL_E_TIME, what);
    CHECK(gyrocal_estimator_samples(e) == (int64_t)at, "the samples before the bad one are kept");
    CHECK(strstr(gyrocal_estimator_last_error(e), message) != NULL, "message says what is wrong");
    /* usable afterwards: the rest of the record, from the bad sample on with its true time */
    d.t[at] = (double)at / s.fs;
    CHECK_STATUS(gyrocal_estimator_push(e, d.n - at, d.t + at, 1, d.dither + at, 1, d.gyro + 3 * at, 3, 1),
                 GYROCAL_OK);
    CHECK(gyrocal_estimator_samples(e) == (int64_t)d.n, "all samples after the retry");
    gyrocal_estimator_destroy(e);
    free(wide);
    signal_free(&d);
}

int main(void) {
    const gyrocal_method methods[2] = {GYROCAL_METHOD_PAPER, GYROCAL_METHOD_LS};
    for (int k = 0; k < 2; ++k) {
        for (int strided = 0; strided < 2; ++strided) {
            /* after the 20 s settle, at each position inside a group of four */
            for (size_t at = 3001; at < 3005; ++at) {
                check_bad_time(methods[k], strided, at, (double)(at - 1) / 100.0,
                               "a repeated timestamp is refused", "goes backwards or repeats");
                check_bad_time(methods[k], strided, at, (double)(at - 3) / 100.0,
                               "a backwards timestamp is refused", "goes backwards or repeats");
                check_bad_time(methods[k], strided, at, (double)(at + 1) / 100.0,
                               "a gap is refused", "leaves a gap");
            }
            check_bad_time(methods[k], strided, 1500, 14.0, "during the settle time too",
                           "goes backwards or repeats");
            /* just beyond time_tol (0.25 samples), in the settle time and after it */
            check_bad_time(methods[k], strided, 1500, 15.0 + 0.3 / 100.0,
                           "0.3 samples off the grid in the settle time", "off the sample grid");
            check_bad_time(methods[k], strided, 3002, 30.02 - 0.3 / 100.0,
                           "0.3 samples off the grid after the settle time", "off the sample grid");
        }
    }
    return gyrocal_test_finish("test_time_check_paths");
}
