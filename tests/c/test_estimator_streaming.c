/* Streaming behaviour of the estimator: chunking does not change a bit of the result, strided
 * input equals contiguous input, reset equals a fresh handle, bad samples are skipped and
 * flagged, timestamps off the grid are rejected with the samples before them kept, and every
 * NULL or invalid argument returns its documented code. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static const double ARCSEC = M_PI / 180.0 / 3600.0;

static gyrocal_estimator_config config(gyrocal_method method) {
    gyrocal_estimator_config cfg = signal_config(method);
    cfg.n_disturbances = 1;
    cfg.disturbance_hz[0] = 1.0 / 7.0;
    return cfg;
}

static signal_data noisy_signal(double duration_s) {
    signal_spec s;
    signal_default(&s);
    s.duration_s = duration_s;
    s.coupling[0] = 62 * ARCSEC;
    s.coupling[1] = -1.0001;
    s.coupling[2] = -20 * ARCSEC;
    s.dist_amp[2] = 1e-4;
    s.dist_hz = 1.0 / 7.0;
    for (int c = 0; c < 3; ++c) s.noise[c] = 1.45e-6;
    return signal_make(&s);
}

static int same_result(const gyrocal_dither_result *a, const gyrocal_dither_result *b) {
    return memcmp(a, b, sizeof *a) == 0;
}

static void test_chunking_is_invisible(gyrocal_method method) {
    signal_data d = noisy_signal(20.0 + 200.0);
    /* A few bad values, one pair inside one group of four samples, so the vectorised checks
     * and their sample-by-sample fallback are compared with the strided path below. */
    d.gyro[3 * 5001 + 1] = NAN;
    d.gyro[3 * 5002 + 2] = INFINITY;
    d.dither[9003] = -INFINITY;
    gyrocal_estimator_config cfg = config(method);
    gyrocal_estimator *whole = NULL, *single = NULL, *chunked = NULL;
    gyrocal_estimator_create(&cfg, &whole);
    gyrocal_estimator_create(&cfg, &single);
    gyrocal_estimator_create(&cfg, &chunked);
    CHECK_STATUS(gyrocal_estimator_push(whole, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1), GYROCAL_OK);
    for (size_t i = 0; i < d.n; ++i)
        gyrocal_estimator_push(single, 1, d.t + i, 1, d.dither + i, 1, d.gyro + 3 * i, 3, 1);
    size_t done = 0, step = 1;
    while (done < d.n) {
        size_t m = step < d.n - done ? step : d.n - done;
        gyrocal_estimator_push(chunked, m, d.t + done, 1, d.dither + done, 1, d.gyro + 3 * done, 3, 1);
        done += m;
        step = (step * 7) % 997 + 1;
    }
    gyrocal_dither_result a, b, c;
    CHECK_STATUS(gyrocal_estimator_result(whole, &a), GYROCAL_OK);
    CHECK_STATUS(gyrocal_estimator_result(single, &b), GYROCAL_OK);
    CHECK_STATUS(gyrocal_estimator_result(chunked, &c), GYROCAL_OK);
    CHECK(same_result(&a, &b), "one sample at a time == one block, bitwise");
    CHECK(same_result(&a, &c), "irregular chunks == one block, bitwise");
    CHECK(gyrocal_estimator_samples(whole) == (int64_t)d.n, "sample count");

    /* Reset equals a fresh estimator. */
    gyrocal_estimator_reset(single);
    CHECK(gyrocal_estimator_samples(single) == 0, "reset clears the count");
    gyrocal_estimator_push(single, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1);
    gyrocal_estimator_result(single, &b);
    CHECK(same_result(&a, &b), "reset == fresh");

    /* Strided, channel-major storage gives the same numbers. */
    double *t2 = malloc(2 * d.n * sizeof *t2), *th2 = malloc(3 * d.n * sizeof *th2);
    double *g_cols = malloc(3 * d.n * sizeof *g_cols);
    for (size_t i = 0; i < d.n; ++i) {
        t2[2 * i] = d.t[i];
        th2[3 * i] = d.dither[i];
        for (int ch = 0; ch < 3; ++ch) g_cols[ch * d.n + i] = d.gyro[3 * i + ch];
    }
    gyrocal_estimator_reset(single);
    gyrocal_estimator_push(single, d.n, t2, 2, th2, 3, g_cols, 1, (ptrdiff_t)d.n);
    gyrocal_estimator_result(single, &b);
    CHECK(same_result(&a, &b), "strided, channel-major input");
    free(t2);
    free(th2);
    free(g_cols);
    gyrocal_estimator_destroy(whole);
    gyrocal_estimator_destroy(single);
    gyrocal_estimator_destroy(chunked);
    signal_free(&d);
}

/* One and two channels: rows of exactly `channels` values (read in place by the paper
 * method) give bitwise what the same values give in padded rows (copied first). */
static void test_narrow_rows(void) {
    signal_data d = noisy_signal(20.0 + 200.0);
    /* Isolated bad values, 101 samples apart (so, whatever the four-sample grouping of the
     * vectorised checks, they take every position in a group), in channel 0 or 1. */
    static const int bad_channel[8] = {0, 1, 1, 1, 1, 0, 1, 1};
    for (int k = 0; k < 8; ++k)
        d.gyro[3 * (4001 + 101 * (size_t)k) + (size_t)bad_channel[k]] = k % 2 ? INFINITY : NAN;
    for (int channels = 1; channels <= 2; ++channels)
        for (int method = 0; method < 2; ++method) {
            gyrocal_estimator_config cfg = config((gyrocal_method)method);
            cfg.channels = channels;
            double *tight = malloc((size_t)channels * d.n * sizeof *tight);
            double *padded = malloc(4 * d.n * sizeof *padded);
            for (size_t i = 0; i < d.n; ++i)
                for (int c = 0; c < 4; ++c) {
                    if (c < channels) tight[(size_t)channels * i + (size_t)c] = d.gyro[3 * i + (size_t)c];
                    padded[4 * i + (size_t)c] = c < 3 ? d.gyro[3 * i + (size_t)c] : 0.0;
                }
            gyrocal_estimator *a = NULL, *b = NULL;
            gyrocal_estimator_create(&cfg, &a);
            gyrocal_estimator_create(&cfg, &b);
            size_t done = 0, step = 1;
            while (done < d.n) { /* irregular chunks for one of the two */
                size_t m = step < d.n - done ? step : d.n - done;
                gyrocal_estimator_push(a, m, d.t + done, 1, d.dither + done, 1,
                                       tight + (size_t)channels * done, channels, 1);
                done += m;
                step = (step * 5) % 601 + 1;
            }
            gyrocal_estimator_push(b, d.n, d.t, 1, d.dither, 1, padded, 4, 1);
            gyrocal_dither_result ra, rb;
            CHECK_STATUS(gyrocal_estimator_result(a, &ra), GYROCAL_OK);
            CHECK_STATUS(gyrocal_estimator_result(b, &rb), GYROCAL_OK);
            CHECK(same_result(&ra, &rb), channels == 1 ? "1 channel: tight rows == padded rows, bitwise"
                                                       : "2 channels: tight rows == padded rows, bitwise");
            CHECK(ra.n_nonfinite == (channels == 1 ? 2 : 8), "bad values of the used channels counted");
            gyrocal_estimator_destroy(a);
            gyrocal_estimator_destroy(b);
            free(tight);
            free(padded);
        }
    signal_free(&d);
}

static void test_bad_samples_are_skipped_and_flagged(void) {
    signal_data d = noisy_signal(20.0 + 200.0);
    gyrocal_estimator_config cfg = config(GYROCAL_METHOD_LS);
    cfg.saturation_rad_s = 0.5;
    gyrocal_estimator *e = NULL;
    gyrocal_estimator_create(&cfg, &e);
    gyrocal_dither_result clean, dirty;
    gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1);
    gyrocal_estimator_result(e, &clean);
    d.gyro[3 * 5000 + 1] = NAN;
    d.dither[9000] = INFINITY;
    d.gyro[3 * 12000 + 2] = 1.0; /* saturated */
    gyrocal_estimator_reset(e);
    gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1);
    CHECK_STATUS(gyrocal_estimator_result(e, &dirty), GYROCAL_OK);
    CHECK(dirty.n_nonfinite == 2 && dirty.n_saturated == 1, "counted");
    CHECK((dirty.flags & GYROCAL_FLAG_NONFINITE) && (dirty.flags & GYROCAL_FLAG_SATURATED), "flagged");
    for (int c = 0; c < 3; ++c) {
        CHECK(isfinite(dirty.coupling[c]), "still finite");
        CHECK_CLOSE(dirty.coupling[c], clean.coupling[c], 0.0, 3.0 * clean.coupling_std[c], "barely moved");
    }
    CHECK(dirty.samples_used < clean.samples_used, "the bad blocks were dropped");
    gyrocal_estimator_destroy(e);
    signal_free(&d);
}

static void test_time_errors(void) {
    signal_data d = noisy_signal(60.0);
    gyrocal_estimator_config cfg = config(GYROCAL_METHOD_LS);
    gyrocal_estimator *e = NULL;
    gyrocal_estimator_create(&cfg, &e);
    const double saved = d.t[3000];
    const double bad_times[4] = {d.t[2999], d.t[3000] + 0.02, d.t[3000] - 0.004, NAN};
    const char *words[4] = {"backwards", "gap", "grid", "finite"};
    for (int k = 0; k < 4; ++k) {
        gyrocal_estimator_reset(e);
        d.t[3000] = bad_times[k];
        CHECK_STATUS(gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1), GYROCAL_E_TIME);
        CHECK(strstr(gyrocal_estimator_last_error(e), "sample 3000") != NULL, "message names the sample");
        CHECK(strstr(gyrocal_estimator_last_error(e), words[k]) != NULL, words[k]);
        CHECK(gyrocal_estimator_samples(e) == 3000, "samples before the bad one are kept");
    }
    /* Continuing with the corrected sample works. */
    d.t[3000] = saved;
    CHECK_STATUS(gyrocal_estimator_push(e, d.n - 3000, d.t + 3000, 1, d.dither + 3000, 1, d.gyro + 9000, 3, 1),
                 GYROCAL_OK);
    gyrocal_dither_result r;
    CHECK_STATUS(gyrocal_estimator_result(e, &r), GYROCAL_OK);
    CHECK(r.periods == 2 && (r.flags & GYROCAL_FLAG_FEW_PERIODS), "2 periods, flagged as few");
    /* A rate that contradicts the config is caught at the second sample. */
    cfg.sample_rate_hz = 50.0;
    gyrocal_estimator *slow = NULL;
    gyrocal_estimator_create(&cfg, &slow);
    CHECK_STATUS(gyrocal_estimator_push(slow, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1), GYROCAL_E_TIME);
    CHECK(gyrocal_estimator_samples(slow) == 1, "stopped at sample 1");
    gyrocal_estimator_destroy(slow);
    gyrocal_estimator_destroy(e);
    signal_free(&d);
}

static void test_insufficient_and_no_dither(void) {
    signal_data d = noisy_signal(20.0 + 39.0);
    for (int method = 0; method < 2; ++method) {
        gyrocal_estimator_config cfg = config((gyrocal_method)method);
        gyrocal_estimator *e = NULL;
        gyrocal_estimator_create(&cfg, &e);
        gyrocal_dither_result r;
        CHECK_STATUS(gyrocal_estimator_result(e, &r), GYROCAL_E_INSUFFICIENT_DATA);
        gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1);
        CHECK_STATUS(gyrocal_estimator_result(e, &r), GYROCAL_E_INSUFFICIENT_DATA);
        CHECK(r.periods == 1 && isnan(r.coupling[0]), "1 period: NaN estimates, counts valid");
        CHECK(strstr(gyrocal_estimator_last_error(e), "at least 2") != NULL, "message says what is needed");
        gyrocal_estimator_destroy(e);
    }
    signal_free(&d);
    d = noisy_signal(20.0 + 100.0);
    for (size_t i = 0; i < d.n; ++i) d.dither[i] = 1e-7 * sin(0.3 * i);
    gyrocal_estimator_config cfg = config(GYROCAL_METHOD_LS);
    gyrocal_estimator *e = NULL;
    gyrocal_estimator_create(&cfg, &e);
    gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1);
    gyrocal_dither_result r;
    CHECK_STATUS(gyrocal_estimator_result(e, &r), GYROCAL_E_NO_DITHER);
    CHECK(r.flags & GYROCAL_FLAG_NO_DITHER, "flag");
    CHECK(isnan(r.coupling[0]), "no coupling without a dither");
    gyrocal_estimator_destroy(e);
    signal_free(&d);
}

static void test_invalid_arguments(void) {
    gyrocal_estimator_config cfg = config(GYROCAL_METHOD_LS);
    gyrocal_estimator *e = (gyrocal_estimator *)&cfg;
    CHECK_STATUS(gyrocal_estimator_create(NULL, &e), GYROCAL_E_NULL);
    CHECK(e == NULL, "out cleared");
    CHECK_STATUS(gyrocal_estimator_create(&cfg, NULL), GYROCAL_E_NULL);
    gyrocal_estimator_config bad;
#define EXPECT_INVALID(statement, field)                                                   \
    do {                                                                                   \
        bad = cfg;                                                                         \
        statement;                                                                         \
        CHECK_STATUS(gyrocal_estimator_create(&bad, &e), GYROCAL_E_INVALID_ARG);           \
        CHECK(strstr(gyrocal_create_error(), field) != NULL, field);                       \
    } while (0)
    EXPECT_INVALID(bad.sample_rate_hz = 0.0, "sample_rate_hz");
    EXPECT_INVALID(bad.sample_rate_hz = NAN, "sample_rate_hz");
    EXPECT_INVALID(bad.channels = 4, "channels");
    EXPECT_INVALID(bad.dither_amplitude_rad = -1.0, "dither_amplitude_rad");
    EXPECT_INVALID(bad.dither_period_s = 0.0, "dither_period_s");
    EXPECT_INVALID(bad.method = (gyrocal_method)7, "method");
    EXPECT_INVALID(bad.settle_s = -1.0, "settle_s");
    EXPECT_INVALID(bad.lpf_order = 9, "lpf_order");
    EXPECT_INVALID(bad.lpf_cutoff_hz = 60.0, "lpf_cutoff_hz");
    EXPECT_INVALID(bad.harmonics = 5, "harmonics");
    EXPECT_INVALID(bad.drift_order = 3, "drift_order");
    EXPECT_INVALID(bad.n_disturbances = 5, "n_disturbances");
    EXPECT_INVALID(bad.disturbance_hz[0] = -0.1, "disturbance_hz[0]");
    EXPECT_INVALID(bad.disturbance_sidebands = 4, "disturbance_sidebands");
    EXPECT_INVALID(bad.taper_periods = 9, "taper_periods");
    EXPECT_INVALID(bad.time_tol = 0.6, "time_tol");
    EXPECT_INVALID(bad.struct_size = 8, "struct_size");
    CHECK(e == NULL, "no handle on failure");

    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    double t = 0.0, th = 0.0, g[3] = {0};
    CHECK_STATUS(gyrocal_estimator_push(NULL, 1, &t, 1, &th, 1, g, 3, 1), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_estimator_push(e, 1, NULL, 1, &th, 1, g, 3, 1), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_estimator_push(e, 1, &t, 0, &th, 1, g, 3, 1), GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_estimator_push(e, 0, NULL, 0, NULL, 0, NULL, 0, 0), GYROCAL_OK);
    CHECK_STATUS(gyrocal_estimator_result(e, NULL), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_estimator_result(NULL, NULL), GYROCAL_E_NULL);
    gyrocal_estimator_destroy(e);
    gyrocal_estimator_destroy(NULL);
    gyrocal_estimator_reset(NULL);
    CHECK(gyrocal_estimator_samples(NULL) == 0, "samples(NULL)");
    /* NULL is the handle of a failed create: its message, "" after a successful create */
    CHECK(gyrocal_estimator_last_error(NULL) == gyrocal_create_error(), "last_error(NULL)");
}

static void test_version(void) {
    CHECK(gyrocal_version_number() == GYROCAL_VERSION_NUMBER, "runtime version == header version");
    char expected[32];
    snprintf(expected, sizeof expected, "%d.%d.%d", GYROCAL_VERSION_MAJOR, GYROCAL_VERSION_MINOR,
             GYROCAL_VERSION_PATCH);
    CHECK(strcmp(gyrocal_version_string(), expected) == 0, "version string");
    for (int s = 0; s <= 10; ++s) CHECK(strlen(gyrocal_strerror((gyrocal_status)s)) > 0, "strerror");
    CHECK(strcmp(gyrocal_strerror((gyrocal_status)99), "unknown status code") == 0, "unknown code");
}

int main(void) {
    test_chunking_is_invisible(GYROCAL_METHOD_LS);
    test_chunking_is_invisible(GYROCAL_METHOD_PAPER);
    test_narrow_rows();
    test_bad_samples_are_skipped_and_flagged();
    test_time_errors();
    test_insufficient_and_no_dither();
    test_invalid_arguments();
    test_version();
    return gyrocal_test_finish("test_estimator_streaming");
}
