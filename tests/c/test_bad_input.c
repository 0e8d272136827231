/* Every class of bad input of the C API that the other tests do not already exercise, each
 * with its documented status code and a message naming the problem (docs/reliability.md has
 * the full table and says which test proves which row):
 *   estimator: non-finite and saturated samples with the paper method, inside the settle
 *     time, in unused channels, in every sample; times that are non-finite from the first
 *     sample, bad across a chunk boundary, drifting from a slightly wrong rate, jittered
 *     within the tolerance; records that end before two periods or before the lock-in
 *     settles; a dither absent, weak or off its nominal amplitude or period; the saturation
 *     threshold itself; every config field out of range (NaN, Inf, negative, too large);
 *   solver: no measured channel at all, ignored stds, non-finite couplings, repeated and
 *     incomplete plans;
 *   compensator: singular updates from C, ill-conditioned matrices either side of the
 *     threshold, non-finite bias on update;
 *   NULL for every pointer argument and handle that the other tests leave out. */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static const double ARCSEC = M_PI / 180.0 / 3600.0;


static signal_data make_signal(double duration_s, double amplitude_factor, double period_factor) {
    signal_spec s;
    signal_default(&s);
    s.duration_s = duration_s;
    s.theta0 *= amplitude_factor;
    s.period_s *= period_factor;
    s.coupling[0] = 62 * ARCSEC;
    s.coupling[1] = -1.0;
    s.coupling[2] = -20 * ARCSEC;
    for (int c = 0; c < 3; ++c) s.noise[c] = 1e-6;
    return signal_make(&s);
}

static const char *method_name(int method) { return method == GYROCAL_METHOD_LS ? "ls" : "paper"; }

/* Creates, pushes everything, returns the result status; *e is left for inspection. */
static gyrocal_status run(const gyrocal_estimator_config *cfg, const signal_data *d,
                          gyrocal_estimator **e, gyrocal_dither_result *r) {
    *e = NULL;
    if (gyrocal_estimator_create(cfg, e) != GYROCAL_OK) {
        fprintf(stderr, "create: %s\n", gyrocal_create_error());
        return GYROCAL_E_INTERNAL;
    }
    gyrocal_status st = gyrocal_estimator_push(*e, d->n, d->t, 1, d->dither, 1, d->gyro, 3, 1);
    if (st != GYROCAL_OK) return st;
    return gyrocal_estimator_result(*e, r);
}

static int contains(const char *haystack, const char *needle) {
    return haystack != NULL && strstr(haystack, needle) != NULL;
}

/* ---- non-finite and saturated samples ------------------------------------------------- */

static void test_bad_samples_paper(void) {
    signal_data d = make_signal(20.0 + 400.0, 1.0, 1.0);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_PAPER);
    cfg.saturation_rad_s = 0.5;
    gyrocal_estimator *e;
    gyrocal_dither_result clean, dirty;
    CHECK_STATUS(run(&cfg, &d, &e, &clean), GYROCAL_OK);
    gyrocal_estimator_destroy(e);
    d.gyro[3 * 30000 + 0] = NAN;
    d.gyro[3 * 31000 + 2] = -INFINITY;
    d.dither[32000] = NAN;
    d.gyro[3 * 33000 + 1] = -0.5; /* |g| == threshold counts as saturated */
    d.gyro[3 * 34000 + 1] = 7.0;
    CHECK_STATUS(run(&cfg, &d, &e, &dirty), GYROCAL_OK);
    CHECK(dirty.n_nonfinite == 3 && dirty.n_saturated == 2, "paper: bad samples counted");
    CHECK((dirty.flags & GYROCAL_FLAG_NONFINITE) && (dirty.flags & GYROCAL_FLAG_SATURATED), "paper: flagged");
    for (int c = 0; c < 3; ++c) {
        CHECK(isfinite(dirty.coupling[c]) && isfinite(dirty.coupling_std[c]), "paper: still finite");
        /* A held-over mixed sample moves a 20000-sample mean by at most ~1/20000 of the mixed
         * value: bounded by the channel's full rate scale. */
        CHECK_CLOSE(dirty.coupling[c], clean.coupling[c], 0.0, 5e-4 * (c == 1 ? 1.0 : 1e-3) + 3.0 * clean.coupling_std[c],
                    "paper: barely moved");
    }
    gyrocal_estimator_destroy(e);
    signal_free(&d);
}

static void test_bad_samples_where_they_do_not_count(void) {
    signal_data d = make_signal(20.0 + 200.0, 1.0, 1.0);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.saturation_rad_s = 0.5;
    gyrocal_estimator *e;
    gyrocal_dither_result clean, r;
    CHECK_STATUS(run(&cfg, &d, &e, &clean), GYROCAL_OK);
    gyrocal_estimator_destroy(e);
    /* Inside the settle time (n < n_s): only time-checked, neither counted nor flagged. */
    d.gyro[3 * 100 + 0] = NAN;
    d.dither[200] = INFINITY;
    d.gyro[3 * 300 + 1] = 9.0;
    CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_OK);
    CHECK(r.n_nonfinite == 0 && r.n_saturated == 0 && (r.flags & (GYROCAL_FLAG_NONFINITE | GYROCAL_FLAG_SATURATED)) == 0,
          "bad samples in the settle time are not counted");
    CHECK(memcmp(&r, &clean, sizeof r) == 0, "settle-time samples do not touch the result");
    gyrocal_estimator_destroy(e);

    /* A sample both non-finite and saturated counts once, as non-finite. */
    d.gyro[3 * 5000 + 0] = NAN;
    d.gyro[3 * 5000 + 1] = 9.0;
    CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_OK);
    CHECK(r.n_nonfinite == 1 && r.n_saturated == 0, "non-finite wins over saturated");
    gyrocal_estimator_destroy(e);
    signal_free(&d);

    /* Channels beyond cfg.channels are never read: NaN there changes nothing. */
    d = make_signal(20.0 + 200.0, 1.0, 1.0);
    cfg.channels = 2;
    CHECK_STATUS(run(&cfg, &d, &e, &clean), GYROCAL_OK);
    gyrocal_estimator_destroy(e);
    for (size_t i = 0; i < d.n; i += 7) d.gyro[3 * i + 2] = NAN;
    CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_OK);
    CHECK(memcmp(&r, &clean, sizeof r) == 0 && r.n_nonfinite == 0, "an unused channel is not read");
    gyrocal_estimator_destroy(e);
    signal_free(&d);
}

static void test_every_sample_bad(void) {
    for (int method = 0; method < 2; ++method) {
        signal_data d = make_signal(20.0 + 100.0, 1.0, 1.0);
        for (size_t i = 0; i < d.n; ++i) d.gyro[3 * i + (i % 3)] = NAN;
        gyrocal_estimator_config cfg = signal_config((gyrocal_method)method);
        gyrocal_estimator *e;
        gyrocal_dither_result r;
        CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_E_INSUFFICIENT_DATA);
        CHECK(r.periods == 5 && r.n_nonfinite == 10000 && (r.flags & GYROCAL_FLAG_NONFINITE), method_name(method));
        CHECK(isnan(r.coupling[0]) && isnan(r.coupling[1]), "no estimate from no data");
        CHECK(contains(gyrocal_estimator_last_error(e), "no data"), "message: all blocks dropped");
        gyrocal_estimator_destroy(e);
        signal_free(&d);
    }
}

/* ---- timestamps ----------------------------------------------------------------------- */

static void test_time_first_sample_and_chunk_boundary(void) {
    signal_data d = make_signal(60.0, 1.0, 1.0);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_PAPER);
    gyrocal_estimator *e = NULL;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    const double saved = d.t[0];
    const double firsts[2] = {NAN, -INFINITY};
    for (int k = 0; k < 2; ++k) {
        d.t[0] = firsts[k];
        CHECK_STATUS(gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1), GYROCAL_E_TIME);
        CHECK(gyrocal_estimator_samples(e) == 0, "nothing kept");
        CHECK(contains(gyrocal_estimator_last_error(e), "sample 0") &&
                  contains(gyrocal_estimator_last_error(e), "not finite"),
              "first-sample message");
    }
    /* The first good sample then starts the grid. */
    d.t[0] = saved;
    CHECK_STATUS(gyrocal_estimator_push(e, 1000, d.t, 1, d.dither, 1, d.gyro, 3, 1), GYROCAL_OK);
    /* The offending sample is the first of the next chunk: the message gives its index in the
     * whole stream, nothing of that chunk is kept. */
    d.t[1000] += 1.0;
    CHECK_STATUS(gyrocal_estimator_push(e, 500, d.t + 1000, 1, d.dither + 1000, 1, d.gyro + 3000, 3, 1),
                 GYROCAL_E_TIME);
    CHECK(contains(gyrocal_estimator_last_error(e), "sample 1000") &&
              contains(gyrocal_estimator_last_error(e), "gap"),
          "chunk-boundary message names the stream index");
    CHECK(gyrocal_estimator_samples(e) == 1000, "the previous chunks are kept");
    /* Pushing the same bad data again is rejected again: a gap is never papered over. */
    CHECK_STATUS(gyrocal_estimator_push(e, 500, d.t + 1000, 1, d.dither + 1000, 1, d.gyro + 3000, 3, 1),
                 GYROCAL_E_TIME);
    CHECK(gyrocal_estimator_samples(e) == 1000, "still 1000");
    /* Duplicate of the last accepted time. */
    d.t[1000] = d.t[999];
    CHECK_STATUS(gyrocal_estimator_push(e, 1, d.t + 1000, 1, d.dither + 1000, 1, d.gyro + 3000, 3, 1), GYROCAL_E_TIME);
    CHECK(contains(gyrocal_estimator_last_error(e), "repeats"), "duplicate message");
    gyrocal_estimator_destroy(e);
    signal_free(&d);
}

static void test_rate_contradicting_config(void) {
    /* Data at 99.9 Hz against a 100 Hz config: the drift reaches time_tol = 0.25 samples
     * after about 250 samples, well before it could be mistaken for a gap. */
    signal_data d = make_signal(20.0, 1.0, 1.0);
    for (size_t i = 0; i < d.n; ++i) d.t[i] = (double)i / 99.9;
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    gyrocal_estimator *e = NULL;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    CHECK_STATUS(gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1), GYROCAL_E_TIME);
    const int64_t kept = gyrocal_estimator_samples(e);
    CHECK(kept >= 240 && kept <= 260, "caught where the drift exceeds time_tol");
    CHECK(contains(gyrocal_estimator_last_error(e), "rate"), "message suspects the rate");
    CHECK(contains(gyrocal_estimator_last_error(e), "100 Hz"), "message gives the configured rate");
    gyrocal_estimator_destroy(e);
    signal_free(&d);
}

static void test_jitter_within_tolerance_is_invisible(void) {
    /* Timestamps jittered by up to 0.2 samples are accepted, and the estimate uses the nominal
     * times only: the result is bitwise that of the exact grid. */
    for (int method = 0; method < 2; ++method) {
        signal_data d = make_signal(20.0 + 200.0, 1.0, 1.0);
        gyrocal_estimator_config cfg = signal_config((gyrocal_method)method);
        gyrocal_estimator *e;
        gyrocal_dither_result exact, jittered;
        CHECK_STATUS(run(&cfg, &d, &e, &exact), GYROCAL_OK);
        gyrocal_estimator_destroy(e);
        for (size_t i = 1; i < d.n; ++i) d.t[i] += 0.002 * sin(1.7 * (double)i);
        CHECK_STATUS(run(&cfg, &d, &e, &jittered), GYROCAL_OK);
        CHECK(memcmp(&exact, &jittered, sizeof exact) == 0, method_name(method));
        gyrocal_estimator_destroy(e);
        signal_free(&d);
    }
}

/* ---- too little data ------------------------------------------------------------------ */

static void test_too_little_data(void) {
    for (int method = 0; method < 2; ++method) {
        gyrocal_estimator_config cfg = signal_config((gyrocal_method)method);
        gyrocal_estimator *e;
        gyrocal_dither_result r;
        /* Only the settle time: no used sample at all. */
        signal_data d = make_signal(20.0, 1.0, 1.0);
        CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_E_INSUFFICIENT_DATA);
        CHECK(r.periods == 0 && r.samples_used == 0 && (r.flags & GYROCAL_FLAG_FEW_PERIODS), method_name(method));
        CHECK(contains(gyrocal_estimator_last_error(e), "0 whole"), "message counts the periods");
        gyrocal_estimator_destroy(e);
        signal_free(&d);
        /* One sample short of two whole periods. */
        d = make_signal(20.0 + 40.0 - 0.01, 1.0, 1.0);
        CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_E_INSUFFICIENT_DATA);
        CHECK(r.periods == 1, "1 period");
        gyrocal_estimator_destroy(e);
        signal_free(&d);
        /* Exactly two: an estimate, flagged as few periods. */
        d = make_signal(20.0 + 40.0, 1.0, 1.0);
        CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_OK);
        CHECK(r.periods == 2 && (r.flags & GYROCAL_FLAG_FEW_PERIODS), "2 periods: FEW_PERIODS");
        CHECK(isfinite(r.coupling[0]), "2 periods: an estimate");
        if (method == GYROCAL_METHOD_PAPER) {
            /* lpf_settle_s defaults to 5 / (2 pi fc sin(pi / 6)) = 318 s: not settled yet. */
            CHECK(r.flags & GYROCAL_FLAG_NOT_SETTLED, "paper: NOT_SETTLED before lpf_settle_s");
            CHECK(isnan(r.coupling_std[0]) && r.samples_used == 0, "paper: no std before settling");
        } else {
            CHECK(!(r.flags & GYROCAL_FLAG_NOT_SETTLED), "ls is never NOT_SETTLED");
        }
        gyrocal_estimator_destroy(e);
        signal_free(&d);
    }
}

/* ---- the dither itself ---------------------------------------------------------------- */

static void test_dither_off_nominal(void) {
    for (int method = 0; method < 2; ++method) {
        gyrocal_estimator_config cfg = signal_config((gyrocal_method)method);
        gyrocal_estimator *e;
        gyrocal_dither_result r;
        /* Absent (below 5 % of nominal): NO_DITHER, estimates NaN, counts valid. */
        signal_data d = make_signal(20.0 + 200.0, 0.04, 1.0);
        CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_E_NO_DITHER);
        CHECK((r.flags & GYROCAL_FLAG_NO_DITHER) && r.periods == 10 && isnan(r.coupling[0]), method_name(method));
        CHECK(contains(gyrocal_estimator_last_error(e), "no dither") &&
                  contains(gyrocal_estimator_last_error(e), "5 %"),
              "NO_DITHER message gives the threshold");
        CHECK_CLOSE(r.dither_amplitude_rad, 0.04 * cfg.dither_amplitude_rad, 1e-6, 0.0,
                    "the measured amplitude is still reported");
        gyrocal_estimator_destroy(e);
        signal_free(&d);
        /* Weak but present (6 %): an estimate, flagged AMPLITUDE_OFF. */
        d = make_signal(20.0 + 200.0, 0.06, 1.0);
        CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_OK);
        CHECK((r.flags & GYROCAL_FLAG_AMPLITUDE_OFF) && !(r.flags & GYROCAL_FLAG_NO_DITHER), "6 %: AMPLITUDE_OFF");
        gyrocal_estimator_destroy(e);
        signal_free(&d);
        /* 15 % too large, beyond amplitude_tol = 0.1. */
        d = make_signal(20.0 + 200.0, 1.15, 1.0);
        CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_OK);
        CHECK(r.flags & GYROCAL_FLAG_AMPLITUDE_OFF, "115 %: AMPLITUDE_OFF");
        CHECK(!(r.flags & GYROCAL_FLAG_FREQUENCY_OFF), "115 %: frequency fine");
        gyrocal_estimator_destroy(e);
        signal_free(&d);
        /* Period 3 % long (beyond frequency_tol = 1 %). */
        d = make_signal(20.0 + 200.0, 1.0, 1.03);
        CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_OK);
        CHECK(r.flags & GYROCAL_FLAG_FREQUENCY_OFF, "3 % off: FREQUENCY_OFF");
        CHECK_CLOSE(r.dither_frequency_hz, 1.0 / 20.6, 2e-3, 0.0, "3 % off: measured frequency");
        gyrocal_estimator_destroy(e);
        signal_free(&d);
        /* Period far off (the operator configured 20 s, the dither runs at 30 s): never a
         * silent estimate. */
        d = make_signal(20.0 + 600.0, 1.0, 1.5);
        const gyrocal_status st = run(&cfg, &d, &e, &r);
        CHECK(st == GYROCAL_E_NO_DITHER ||
                  (st == GYROCAL_OK && (r.flags & (GYROCAL_FLAG_FREQUENCY_OFF | GYROCAL_FLAG_AMPLITUDE_OFF))),
              "50 % off: NO_DITHER or flagged");
        if (st == GYROCAL_E_NO_DITHER)
            CHECK(contains(gyrocal_estimator_last_error(e), "frequency is off the configured 0.05 Hz"),
                  "NO_DITHER message names the off-frequency possibility and the configured frequency");
        gyrocal_estimator_destroy(e);
        signal_free(&d);
    }
}

/* ---- configuration -------------------------------------------------------------------- */

static void test_invalid_configs(void) {
    const gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    gyrocal_estimator_config bad;
    gyrocal_estimator *e = NULL;
    gyrocal_estimator_config_init(NULL); /* no crash */
#define EXPECT_INVALID(statement, field)                                                   \
    do {                                                                                   \
        bad = cfg;                                                                         \
        statement;                                                                         \
        e = (gyrocal_estimator *)&bad;                                                     \
        CHECK_STATUS(gyrocal_estimator_create(&bad, &e), GYROCAL_E_INVALID_ARG);           \
        CHECK(e == NULL, "no handle");                                                     \
        CHECK(contains(gyrocal_create_error(), field), field);                             \
    } while (0)
    EXPECT_INVALID(bad.sample_rate_hz = -100.0, "sample_rate_hz");
    EXPECT_INVALID(bad.sample_rate_hz = INFINITY, "sample_rate_hz");
    EXPECT_INVALID(bad.channels = 0, "channels");
    EXPECT_INVALID(bad.channels = -1, "channels");
    EXPECT_INVALID(bad.dither_amplitude_rad = 0.0, "dither_amplitude_rad");
    EXPECT_INVALID(bad.dither_amplitude_rad = NAN, "dither_amplitude_rad");
    EXPECT_INVALID(bad.dither_amplitude_rad = INFINITY, "dither_amplitude_rad");
    EXPECT_INVALID(bad.dither_period_s = -20.0, "dither_period_s");
    EXPECT_INVALID(bad.dither_period_s = NAN, "dither_period_s");
    EXPECT_INVALID(bad.dither_period_s = INFINITY, "dither_period_s");
    EXPECT_INVALID(bad.dither_period_s = 0.07, "samples per dither period"); /* 7 < 8 */
    EXPECT_INVALID(bad.method = (gyrocal_method)-1, "method");
    EXPECT_INVALID(bad.settle_s = NAN, "settle_s");
    EXPECT_INVALID(bad.settle_s = INFINITY, "settle_s");
    EXPECT_INVALID(bad.dither_start_s = INFINITY, "dither_start_s");
    EXPECT_INVALID(bad.dither_start_s = -INFINITY, "dither_start_s");
    EXPECT_INVALID(bad.lpf_order = 0, "lpf_order");
    EXPECT_INVALID(bad.lpf_cutoff_hz = -0.005, "lpf_cutoff_hz");
    EXPECT_INVALID(bad.lpf_cutoff_hz = NAN, "lpf_cutoff_hz");
    EXPECT_INVALID(bad.lpf_cutoff_hz = 50.0, "lpf_cutoff_hz"); /* == Nyquist */
    EXPECT_INVALID(bad.lpf_settle_s = -1.0, "lpf_settle_s");
    EXPECT_INVALID(bad.lpf_settle_s = INFINITY, "lpf_settle_s");
    EXPECT_INVALID(bad.harmonics = 0, "harmonics");
    EXPECT_INVALID(bad.drift_order = -1, "drift_order");
    EXPECT_INVALID(bad.n_disturbances = -1, "n_disturbances");
    EXPECT_INVALID((bad.n_disturbances = 2, bad.disturbance_hz[0] = 0.1, bad.disturbance_hz[1] = NAN),
                   "disturbance_hz[1]");
    EXPECT_INVALID((bad.n_disturbances = 1, bad.disturbance_hz[0] = 50.0), "disturbance_hz[0]");
    EXPECT_INVALID((bad.n_disturbances = 1, bad.disturbance_hz[0] = 0.0), "disturbance_hz[0]");
    EXPECT_INVALID(bad.disturbance_sidebands = -1, "disturbance_sidebands");
    EXPECT_INVALID(bad.taper_periods = -1, "taper_periods");
    EXPECT_INVALID(bad.taper_periods = 9, "taper_periods");
    EXPECT_INVALID(bad.saturation_rad_s = -1.0, "saturation_rad_s");
    EXPECT_INVALID(bad.saturation_rad_s = NAN, "saturation_rad_s");
    EXPECT_INVALID(bad.saturation_rad_s = INFINITY, "saturation_rad_s");
    EXPECT_INVALID(bad.amplitude_tol = 0.0, "amplitude_tol");
    EXPECT_INVALID(bad.amplitude_tol = NAN, "amplitude_tol");
    EXPECT_INVALID(bad.frequency_tol = -0.01, "frequency_tol");
    EXPECT_INVALID(bad.min_periods = 1, "min_periods");
    EXPECT_INVALID(bad.time_tol = 0.0, "time_tol");
    EXPECT_INVALID(bad.time_tol = NAN, "time_tol");
    EXPECT_INVALID(bad.coupling_prior[1] = NAN, "coupling_prior[1]");
    EXPECT_INVALID(bad.coupling_prior[2] = -INFINITY, "coupling_prior[2]");
    EXPECT_INVALID(bad.coupling_prior_std[0] = -1e-3, "coupling_prior_std[0]");
    EXPECT_INVALID(bad.coupling_prior_std[2] = NAN, "coupling_prior_std[2]");
    EXPECT_INVALID(bad.coupling_prior_std[1] = INFINITY, "coupling_prior_std[1]");
    EXPECT_INVALID(bad.struct_size = 0, "struct_size");
    EXPECT_INVALID(bad.struct_size = sizeof bad + 8, "struct_size");
    /* between the pre-references size and the current one: no layout the library knows */
    EXPECT_INVALID(bad.struct_size = offsetof(gyrocal_estimator_config, coupling_prior) + 8, "struct_size");
#undef EXPECT_INVALID
    /* Disturbance entries beyond n_disturbances are not read. */
    bad = cfg;
    bad.n_disturbances = 1;
    bad.disturbance_hz[0] = 1.0 / 7.0;
    bad.disturbance_hz[1] = NAN;
    CHECK_STATUS(gyrocal_estimator_create(&bad, &e), GYROCAL_OK);
    gyrocal_estimator_destroy(e);
}

/* max_record_s sizes the ls at sea workspace at create: beyond GYROCAL_MAX_RECORD_S, or a
 * record of more than GYROCAL_MAX_RECORD_BLOCKS blocks, is refused naming the field and the
 * limit, before anything is allocated (the old code tried: 1e6 s at 100 Hz is 10^7 blocks,
 * about 20 GB). */
static void test_record_limits(void) {
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    gyrocal_estimator *e = NULL;
    const double too_long[] = {GYROCAL_MAX_RECORD_S * (1.0 + 1e-12), 86400.0, 1e6, 1e300, INFINITY,
                               0.0, -1.0, NAN};
    for (size_t i = 0; i < sizeof too_long / sizeof too_long[0]; ++i) {
        cfg.max_record_s = too_long[i];
        e = (gyrocal_estimator *)&cfg;
        CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_E_INVALID_ARG);
        CHECK(e == NULL, "no handle");
        CHECK(contains(gyrocal_create_error(), "config.max_record_s"), gyrocal_create_error());
        CHECK(contains(gyrocal_create_error(), "43200"), "the message gives the limit");
    }
    /* 10 min at 1 kHz in 1 ms blocks (block_length 1): 32 periods of 20001 + 2 blocks, 640096
     * blocks, above 2^19 although far inside the seconds limit. */
    cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.sample_rate_hz = 1000.0;
    cfg.block_s = 0.001;
    cfg.max_record_s = 600.0;
    e = (gyrocal_estimator *)&cfg;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_E_INVALID_ARG);
    CHECK(e == NULL, "no handle");
    CHECK(contains(gyrocal_create_error(), "config.max_record_s 600 s needs a sea record of 640096 blocks"),
          gyrocal_create_error());
    CHECK(contains(gyrocal_create_error(), "at most 524288"), "the message gives the limit");
    /* without the sea stage nothing is sized from max_record_s: the same config is fine */
    cfg.kinematic_regressors = 0;
    cfg.max_lines = 0;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    gyrocal_estimator_destroy(e);
    /* the largest record at the default block rate is accepted (without allocating it here:
     * see test_estimator_no_memory.c), and a short one runs */
    cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.max_record_s = 60.0;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    gyrocal_estimator_destroy(e);
}

/* A caller built against the header before the references (coupling priors) were added
 * passes the shorter struct: it is accepted, nothing past its struct_size is read (the copy
 * below is exactly that long, so ASan would see a read beyond it), and the priors are 0. */
static void test_pre_references_config_is_accepted(void) {
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    gyrocal_estimator_config back;
    gyrocal_estimator *e = NULL;
    const size_t old_size = offsetof(gyrocal_estimator_config, coupling_prior);
    unsigned char *old = (unsigned char *)malloc(old_size);
    int j;
    CHECK(old != NULL, "malloc");
    if (!old) return;
    cfg.struct_size = old_size;
    memcpy(old, &cfg, old_size);
    CHECK_STATUS(gyrocal_estimator_create((const gyrocal_estimator_config *)(void *)old, &e), GYROCAL_OK);
    CHECK(e != NULL, "handle from the old struct");
    if (e) {
        memset(&back, 0xff, sizeof back); /* every prior NaN unless get_config writes it */
        CHECK_STATUS(gyrocal_estimator_get_config(e, &back), GYROCAL_OK);
        CHECK(back.struct_size == sizeof back, "get_config gives the current layout");
        CHECK(back.channels == cfg.channels && back.sample_rate_hz == cfg.sample_rate_hz &&
                  back.max_record_s == cfg.max_record_s,
              "the old fields as given");
        for (j = 0; j < GYROCAL_MAX_CHANNELS; ++j)
            CHECK(back.coupling_prior[j] == 0.0 && back.coupling_prior_std[j] == 0.0, "no prior");
        gyrocal_estimator_destroy(e);
    }
    free(old);
    /* and the current struct's priors are kept as given */
    cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.coupling_prior[0] = 1.0;
    cfg.coupling_prior_std[0] = 1e-3;
    cfg.coupling_prior_std[2] = 2e-3;
    e = NULL;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    if (e) {
        CHECK_STATUS(gyrocal_estimator_get_config(e, &back), GYROCAL_OK);
        CHECK(back.coupling_prior[0] == 1.0 && back.coupling_prior[1] == 0.0 &&
                  back.coupling_prior_std[0] == 1e-3 && back.coupling_prior_std[2] == 2e-3,
              "priors kept");
        gyrocal_estimator_destroy(e);
    }
}

/* ---- solver --------------------------------------------------------------------------- */

static void test_solver_inputs(void) {
    gyrocal_experiment_def plan[3];
    gyrocal_solver *s = NULL;
    gyrocal_calibration cal;
    const double c_east[3] = {-62 * ARCSEC, -1.0001, 20 * ARCSEC};
    const double c_north[3] = {1.0002, 30 * ARCSEC, -40 * ARCSEC};
    double sd[3] = {1e-6, 1e-6, 1e-6};
    int i;
    gyrocal_plan_paper(plan, 3);
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);

    /* No measured channel anywhere (std 0, negative, NaN, Inf): nothing observable. */
    {
        const double none[3] = {0.0, -1e-6, INFINITY};
        const double nan_sd[3] = {NAN, NAN, NAN};
        CHECK_STATUS(gyrocal_solver_add(s, plan[0].dither_axis_g, plan[0].psi_rad, c_east, none), GYROCAL_OK);
        CHECK_STATUS(gyrocal_solver_add(s, plan[1].dither_axis_g, plan[1].psi_rad, c_north, nan_sd), GYROCAL_OK);
        CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_E_UNOBSERVABLE);
        CHECK(cal.n_observations == 0 && cal.observable == 0u && cal.dof == 0, "nothing used");
        CHECK(contains(gyrocal_solver_last_error(s), "none of the six") &&
                  contains(gyrocal_solver_last_error(s), "m_xy") && contains(gyrocal_solver_last_error(s), "k_z"),
              "UNOBSERVABLE message lists everything");
        for (i = 0; i < 9; ++i) CHECK(cal.forward_model_M[i] == (i % 4 == 0 ? 1.0 : 0.0), "M held at nominal");
    }
    /* A measured channel must have a finite coupling; an unmeasured one need not. */
    gyrocal_solver_reset(s);
    {
        double c[3] = {c_east[0], INFINITY, c_east[2]};
        CHECK_STATUS(gyrocal_solver_add(s, plan[0].dither_axis_g, plan[0].psi_rad, c, sd), GYROCAL_E_INVALID_ARG);
        CHECK(contains(gyrocal_solver_last_error(s), "coupling[1]"), "names the coupling");
        sd[1] = NAN;
        CHECK_STATUS(gyrocal_solver_add(s, plan[0].dither_axis_g, plan[0].psi_rad, c, sd), GYROCAL_OK);
        sd[1] = 1e-6;
        CHECK(gyrocal_solver_experiments(s) == 1, "only the accepted one");
    }
    /* The east experiment three times: redundant, still only m_xy, m_zy, k_y; the note
     * names the rest, dof counts the repeats. */
    gyrocal_solver_reset(s);
    for (i = 0; i < 3; ++i)
        CHECK_STATUS(gyrocal_solver_add(s, plan[0].dither_axis_g, plan[0].psi_rad, c_east, sd), GYROCAL_OK);
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_OK);
    CHECK(cal.observable == ((1u << GYROCAL_M_XY) | (1u << GYROCAL_M_ZY) | GYROCAL_OBS_SCALE_Y), "repeats add nothing");
    CHECK(cal.n_observations == 9 && cal.dof == 6, "repeats add dof");
    CHECK(contains(gyrocal_solver_last_error(s), "m_xz") && contains(gyrocal_solver_last_error(s), "k_z"),
          "note names the unobservable");
    /* The paper's plan without the azimuth experiment cannot observe the z column. */
    gyrocal_solver_reset(s);
    CHECK_STATUS(gyrocal_solver_add(s, plan[0].dither_axis_g, plan[0].psi_rad, c_east, sd), GYROCAL_OK);
    CHECK_STATUS(gyrocal_solver_add(s, plan[1].dither_axis_g, plan[1].psi_rad, c_north, sd), GYROCAL_OK);
    CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_OK);
    CHECK((cal.observable & (1u << GYROCAL_M_XZ)) == 0 && (cal.observable & (1u << GYROCAL_M_YZ)) == 0 &&
              (cal.observable & GYROCAL_OBS_SCALE_Z) == 0,
          "no azimuth dither: m_xz, m_yz, k_z unobservable");
    CHECK(isnan(cal.misalignment_std_rad[GYROCAL_M_XZ]) && cal.misalignment_rad[GYROCAL_M_XZ] == 0.0,
          "unobservable angle: 0 with NaN std");
    CHECK(contains(gyrocal_solver_last_error(s), "m_xz") && contains(gyrocal_solver_last_error(s), "m_yz") &&
              !contains(gyrocal_solver_last_error(s), "m_xy"),
          "note names exactly the missing ones");
    /* A failed add leaves the fit (and its residuals) alone. */
    {
        double r[3], zero_axis[3] = {0.0, 0.0, 0.0};
        CHECK_STATUS(gyrocal_solver_add(s, zero_axis, 0.0, c_east, sd), GYROCAL_E_INVALID_ARG);
        CHECK_STATUS(gyrocal_solver_residual(s, 1, r), GYROCAL_OK);
    }
    gyrocal_solver_destroy(s);
}

/* ---- compensator ---------------------------------------------------------------------- */

static void test_compensator_inputs(void) {
    static const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    static const double rank2[9] = {1, 0, 0, 0, 1, 0, 1, 1, 0};
    double ill[9], fine[9], C[9], b[3];
    const double nan_bias[3] = {0.0, 0.0, NAN};
    gyrocal_compensator *comp = NULL;
    memcpy(ill, I, sizeof ill);
    memcpy(fine, I, sizeof fine);
    ill[8] = 1e-9;  /* reciprocal condition 1e-9 < 1e-8 */
    fine[8] = 1e-7; /* 1e-7: accepted */
    CHECK_STATUS(gyrocal_compensator_create_from_correction(ill, NULL, &comp), GYROCAL_E_SINGULAR);
    CHECK(contains(gyrocal_create_error(), "ill-conditioned") && contains(gyrocal_create_error(), "correction_C"),
          "message names the matrix and the problem");
    CHECK_STATUS(gyrocal_compensator_create_from_model(fine, NULL, &comp), GYROCAL_OK);
    gyrocal_compensator_destroy(comp);
    CHECK_STATUS(gyrocal_compensator_create_from_model(I, nan_bias, &comp), GYROCAL_E_INVALID_ARG);
    CHECK(contains(gyrocal_create_error(), "bias_rad_s[2]"), "names the bias element");

    CHECK_STATUS(gyrocal_compensator_create_from_correction(I, NULL, &comp), GYROCAL_OK);
    CHECK_STATUS(gyrocal_compensator_update_correction(comp, rank2, NULL), GYROCAL_E_SINGULAR);
    CHECK(contains(gyrocal_compensator_last_error(comp), "singular") &&
              contains(gyrocal_compensator_last_error(comp), "correction_C"),
          "update_correction: singular C named");
    CHECK_STATUS(gyrocal_compensator_update_model(comp, ill, NULL), GYROCAL_E_SINGULAR);
    CHECK_STATUS(gyrocal_compensator_update_model(comp, I, nan_bias), GYROCAL_E_INVALID_ARG);
    CHECK(contains(gyrocal_compensator_last_error(comp), "bias_rad_s[2]"), "update names the bias element");
    CHECK_STATUS(gyrocal_compensator_update_model(comp, NULL, NULL), GYROCAL_E_NULL);
    CHECK(contains(gyrocal_compensator_last_error(comp), "NULL"), "NULL matrix message");
    CHECK_STATUS(gyrocal_compensator_get(comp, C, NULL, b), GYROCAL_OK);
    CHECK(memcmp(C, I, sizeof C) == 0 && b[0] == 0.0 && b[1] == 0.0 && b[2] == 0.0,
          "failed updates keep the calibration");
    gyrocal_compensator_destroy(comp);
}

/* ---- NULL ----------------------------------------------------------------------------- */

static void test_null_everywhere(void) {
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    gyrocal_estimator *e = NULL;
    gyrocal_dither_result r;
    double t = 0.0, th = 0.0, g[3] = {0.0, 0.0, 0.0}, x[3] = {0, 0, 0}, y[3];
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    CHECK_STATUS(gyrocal_estimator_push(e, 1, &t, 1, NULL, 1, g, 3, 1), GYROCAL_E_NULL);
    CHECK(contains(gyrocal_estimator_last_error(e), "NULL"), "push NULL message");
    CHECK_STATUS(gyrocal_estimator_push(e, 1, &t, 1, &th, 1, NULL, 3, 1), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_estimator_push(e, 1, &t, 1, &th, 1, g, 3, 0), GYROCAL_E_INVALID_ARG);
    CHECK(contains(gyrocal_estimator_last_error(e), "stride"), "stride message");
    CHECK_STATUS(gyrocal_estimator_result(e, NULL), GYROCAL_E_NULL);
    CHECK(contains(gyrocal_estimator_last_error(e), "NULL"), "result NULL message");
    CHECK(gyrocal_estimator_samples(e) == 0, "NULL calls keep nothing");
    CHECK_STATUS(gyrocal_estimator_result(NULL, &r), GYROCAL_E_NULL);
    gyrocal_estimator_destroy(e);
    /* One channel: the channel stride is never used, 0 is fine. */
    cfg.channels = 1;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    CHECK_STATUS(gyrocal_estimator_push(e, 1, &t, 1, &th, 1, g, 1, 0), GYROCAL_OK);
    gyrocal_estimator_destroy(e);

    {
        const double sos[6] = {0.5, 0.5, 0.0, 1.0, 0.0, 0.0};
        gyrocal_sosfilt *f = NULL;
        double v = 1.0;
        CHECK_STATUS(gyrocal_sosfilt_create(sos, 1, NULL), GYROCAL_E_NULL);
        CHECK(contains(gyrocal_create_error(), "out"), "sosfilt out message");
        CHECK_STATUS(gyrocal_sosfilt_create(sos, 1, &f), GYROCAL_OK);
        CHECK_STATUS(gyrocal_sosfilt_process(f, &v, 1, NULL, 1, 1), GYROCAL_E_NULL);
        CHECK(contains(gyrocal_sosfilt_last_error(f), "NULL"), "sosfilt NULL message");
        CHECK_STATUS(gyrocal_sosfilt_process(f, NULL, 1, NULL, 1, 0), GYROCAL_OK);
        gyrocal_sosfilt_destroy(f);
        gyrocal_sosfilt_destroy(NULL);
        gyrocal_sosfilt_reset(NULL);
        CHECK(gyrocal_sosfilt_last_error(NULL) == gyrocal_create_error(), "sosfilt_last_error(NULL)");
    }
    {
        size_t n = 99;
        double sos[6];
        CHECK(gyrocal_plan_paper(NULL, 3) == 3, "plan_paper(NULL, 3) only counts");
        CHECK_STATUS(gyrocal_butter_sos(3, 1.0, 100.0, NULL, 0, &n), GYROCAL_E_NULL);
        CHECK_STATUS(gyrocal_butter_sos(2, 1.0, 100.0, sos, 1, NULL), GYROCAL_E_NULL);
    }
    {
        static const double I[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
        gyrocal_compensator *comp = NULL;
        CHECK_STATUS(gyrocal_compensator_create_from_model(NULL, NULL, &comp), GYROCAL_E_NULL);
        CHECK(comp == NULL && contains(gyrocal_create_error(), "forward_model_M"), "names the NULL matrix");
        CHECK_STATUS(gyrocal_compensator_create_from_correction(I, NULL, NULL), GYROCAL_E_NULL);
        CHECK_STATUS(gyrocal_compensator_create_from_correction(I, NULL, &comp), GYROCAL_OK);
        CHECK_STATUS(gyrocal_compensator_apply_increment(comp, 1, x, 3, NULL, 3, 0.01), GYROCAL_E_NULL);
        CHECK(contains(gyrocal_compensator_last_error(comp), "output"), "NULL output named");
        CHECK_STATUS(gyrocal_compensator_apply_increment(comp, 1, NULL, 3, y, 3, 0.01), GYROCAL_E_NULL);
        CHECK_STATUS(gyrocal_compensator_drift_equivalent(comp, 1, NULL, 3, y, 3), GYROCAL_E_NULL);
        CHECK_STATUS(gyrocal_compensator_update_correction(comp, NULL, NULL), GYROCAL_E_NULL);
        CHECK_STATUS(gyrocal_compensator_get(comp, NULL, NULL, NULL), GYROCAL_OK);
        gyrocal_compensator_destroy(comp);
        CHECK_STATUS(gyrocal_compensator_apply_increment(NULL, 1, x, 3, y, 3, 0.01), GYROCAL_E_NULL);
        CHECK_STATUS(gyrocal_compensator_update_correction(NULL, I, NULL), GYROCAL_E_NULL);
        gyrocal_compensator_destroy(NULL);
    }
    {
        gyrocal_solver *s = NULL;
        double r3[3];
        const double a[3] = {1, 0, 0}, c[3] = {0, 0, 0}, sd[3] = {1e-6, 1e-6, 1e-6};
        CHECK_STATUS(gyrocal_solver_add(NULL, a, 0.0, c, sd), GYROCAL_E_NULL);
        CHECK_STATUS(gyrocal_solver_residual(NULL, 0, r3), GYROCAL_E_NULL);
        CHECK(gyrocal_solver_experiments(NULL) == 0, "experiments(NULL)");
        gyrocal_solver_destroy(NULL);
        gyrocal_solver_reset(NULL);
        CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
        CHECK_STATUS(gyrocal_solver_solve(s, NULL), GYROCAL_E_NULL);
        CHECK(contains(gyrocal_solver_last_error(s), "NULL"), "solve NULL message");
        gyrocal_solver_destroy(s);
    }
    CHECK(gyrocal_create_error() != NULL, "create_error is a string");
    CHECK(gyrocal_strerror((gyrocal_status)-1) != NULL, "strerror of a negative code");
}

/* Fuzz findings (tests/fuzz/crashes/README.md), fixed: their documented behaviour. */
/* F1: settle_s, lpf_settle_s or the samples per period beyond the integer range. */
static void test_huge_times_are_rejected_or_honoured(void) {
    signal_spec s;
    signal_default(&s);
    s.duration_s = 300.0;
    s.coupling[0] = 3e-4;
    signal_data d = signal_make(&s);
    for (int k = 0; k < 3; ++k) {
        gyrocal_estimator_config cfg;
        gyrocal_estimator_config_init(&cfg);
        cfg.sample_rate_hz = 100.0;
        cfg.dither_amplitude_rad = s.theta0;
        cfg.dither_period_s = 20.0;
        const char *field = k == 0 ? "settle_s" : k == 1 ? "lpf_settle_s" : "dither_period_s";
        if (k == 0) cfg.settle_s = 1e300;
        if (k == 1) cfg.method = GYROCAL_METHOD_PAPER, cfg.lpf_settle_s = 1e300;
        if (k == 2) cfg.dither_period_s = 1e12;
        gyrocal_estimator *e = NULL;
        gyrocal_status st = gyrocal_estimator_create(&cfg, &e);
        if (st != GYROCAL_OK) {
            CHECK(st == GYROCAL_E_INVALID_ARG &&
                      (contains(gyrocal_create_error(), field) || contains(gyrocal_create_error(), "samples")),
                  field);
            continue;
        }
        CHECK_STATUS(gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1), GYROCAL_OK);
        gyrocal_dither_result r;
        st = gyrocal_estimator_result(e, &r);
        if (k == 0) CHECK(r.periods == 0 && st == GYROCAL_E_INSUFFICIENT_DATA, "settle_s 1e300: every sample is in the settle time");
        if (k == 1) CHECK(st == GYROCAL_OK && (r.flags & GYROCAL_FLAG_NOT_SETTLED), "lpf_settle_s 1e300: never settled");
        if (k == 2) CHECK(r.periods == 0 && st == GYROCAL_E_INSUFFICIENT_DATA, "1e14 samples per period: no whole period");
        gyrocal_estimator_destroy(e);
    }
    signal_free(&d);
}

/* F2: a measured channel whose 1/std overflows must not make solve depend on history. */
static void test_solver_tiny_std(void) {
    gyrocal_experiment_def plan[3];
    gyrocal_plan_paper(plan, 3);
    const double c[3] = {-3e-4, -1.0001, 2e-4}, sd[3] = {1e-310, 2e-6, 3e-6};
    gyrocal_solver *s = NULL;
    gyrocal_calibration a, b;
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
    gyrocal_status st = gyrocal_solver_add(s, plan[0].dither_axis_g, plan[0].psi_rad, c, sd);
    if (st != GYROCAL_OK) {
        CHECK(st == GYROCAL_E_INVALID_ARG && contains(gyrocal_solver_last_error(s), "coupling_std[0]"), "tiny std rejected by name");
    } else {
        const gyrocal_status s1 = gyrocal_solver_solve(s, &a);
        const gyrocal_status s2 = gyrocal_solver_solve(s, &b);
        CHECK(s1 == s2, "the same experiments solve to the same status");
        CHECK(memcmp(a.forward_model_M, b.forward_model_M, sizeof a.forward_model_M) == 0 && a.observable == b.observable,
              "the same experiments solve to the same M");
        if (s1 == GYROCAL_OK) {
            CHECK(isfinite(a.chi2), "finite chi2");
            for (int i = 0; i < 9; ++i) CHECK(isfinite(a.forward_model_M[i]), "finite M");
        }
    }
    gyrocal_solver_destroy(s);
}

/* F3: a well-conditioned matrix whose inverse overflows. */
static void test_compensator_inverse_overflow(void) {
    double A[9] = {0};
    A[0] = A[4] = A[8] = 1e-310;
    for (int from_model = 0; from_model < 2; ++from_model) {
        gyrocal_compensator *comp = NULL;
        gyrocal_status st = from_model ? gyrocal_compensator_create_from_model(A, NULL, &comp)
                                       : gyrocal_compensator_create_from_correction(A, NULL, &comp);
        if (st != GYROCAL_OK) {
            CHECK(st == GYROCAL_E_SINGULAR || st == GYROCAL_E_INVALID_ARG, "rejected");
            continue;
        }
        double C[9], M[9];
        gyrocal_compensator_get(comp, C, M, NULL);
        for (int i = 0; i < 9; ++i) CHECK(isfinite(C[i]) && isfinite(M[i]), "an accepted calibration is finite");
        gyrocal_compensator_destroy(comp);
    }
}

/* F4: frequency_tol has no upper bound (any finite value > 0 is valid); a huge one made the ls
 * dither-frequency acquisition convert its grid size, 2 tol f0 T / 0.25 = 1e190, to int64_t:
 * undefined behaviour (UBSan; on x86-64 it happened to skip the search). Documented: a grid of
 * more than 1e5 steps is not searched, so 1e188 must give what 1e6 gives, bitwise. */
static void test_huge_frequency_tol_skips_the_acquisition(void) {
    signal_data d = make_signal(20.0 + 400.0, 1.0, 1.0);
    gyrocal_dither_result r[2];
    const double tol[2] = {1e6, 1e188};
    for (int k = 0; k < 2; ++k) {
        gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
        cfg.frequency_tol = tol[k];
        gyrocal_estimator *e;
        CHECK_STATUS(run(&cfg, &d, &e, &r[k]), GYROCAL_OK);
        gyrocal_estimator_destroy(e);
    }
    CHECK(memcmp(r[0].coupling, r[1].coupling, sizeof r[0].coupling) == 0 &&
              r[0].dither_frequency_hz == r[1].dither_frequency_hz,
          "frequency_tol 1e188 gives what 1e6 gives");
    CHECK_CLOSE(r[1].coupling[0], 62 * ARCSEC, 0.0, 0.05 * ARCSEC, "frequency_tol 1e188: the coupling");
    signal_free(&d);
}

/* F5: the paper method's read-out start k_e (the first period at least lpf_settle_s after the
 * start) was counted up one period at a time: a valid lpf_settle_s of 2^52 samples at 2000
 * samples per period took 2.3e12 steps in create (a fuzzer's timeout). Create must return at
 * once, and the estimator is never settled. */
static void test_long_lpf_settle_is_immediate(void) {
    signal_data d = make_signal(20.0 + 200.0, 1.0, 1.0);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_PAPER);
    cfg.lpf_settle_s = 4503599627370496.0 / cfg.sample_rate_hz;  /* 2^52 samples, the limit */
    gyrocal_estimator *e;
    gyrocal_dither_result r;
    CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_OK);
    CHECK(r.flags & GYROCAL_FLAG_NOT_SETTLED, "lpf_settle_s of 2^52 samples: never settled");
    gyrocal_estimator_destroy(e);
    /* k_e itself: a settle time of 5 periods (2000 samples each) reads out from period 5, one
     * sample more from period 6, one sample less still from period 5 */
    const double settle[3] = {100.0, 100.01, 99.99};
    int64_t used[3];
    for (int k = 0; k < 3; ++k) {
        cfg.lpf_settle_s = settle[k];
        CHECK_STATUS(run(&cfg, &d, &e, &r), GYROCAL_OK);
        used[k] = r.samples_used;
        gyrocal_estimator_destroy(e);
    }
    CHECK(used[0] > 2000 && used[1] == used[0] - 2000 && used[2] == used[0],
          "the read-out starts at the first period boundary at or after lpf_settle_s");
    signal_free(&d);
}

/* Handle-less failures (every create, gyrocal_butter_sos) report through the per-thread
 * create-error slot, and *_last_error(NULL) -- the handle of a failed create -- returns that
 * message for every handle type (it used to be "" for two and a fixed text for the others). */
static void test_last_error_of_null_is_the_create_error(void) {
    gyrocal_estimator_config cfg;
    gyrocal_estimator *e = NULL;
    gyrocal_solver *s = NULL;
    gyrocal_sosfilt *f = NULL;
    gyrocal_compensator *comp = NULL;
    const double bad_sos[6] = {1, 0, 0, 0, 0, 0}; /* a0 = 0 */
    const double singular[9] = {1, 0, 0, 1, 0, 0, 0, 0, 1};
    double sos[6 * 4];
    size_t n = 0;

    gyrocal_estimator_config_init(&cfg); /* required fields left 0 */
    CHECK(gyrocal_estimator_create(&cfg, &e) != GYROCAL_OK && e == NULL, "estimator create fails");
    CHECK(strlen(gyrocal_create_error()) > 0, "estimator create message");
    CHECK(strcmp(gyrocal_estimator_last_error(e), gyrocal_create_error()) == 0, "estimator_last_error(NULL)");

    CHECK(gyrocal_sosfilt_create(bad_sos, 1, &f) != GYROCAL_OK && f == NULL, "sosfilt create fails");
    CHECK(strcmp(gyrocal_sosfilt_last_error(f), gyrocal_create_error()) == 0, "sosfilt_last_error(NULL)");

    CHECK_STATUS(gyrocal_compensator_create_from_model(singular, NULL, &comp), GYROCAL_E_SINGULAR);
    CHECK(comp == NULL && contains(gyrocal_compensator_last_error(comp), "singular"),
          "compensator_last_error(NULL) is the create message");

    CHECK_STATUS(gyrocal_solver_create(NULL), GYROCAL_E_NULL);
    CHECK(contains(gyrocal_solver_last_error(s), "gyrocal_solver_create"), "solver_last_error(NULL)");

    /* gyrocal_butter_sos has no handle: its message is in the same slot */
    CHECK_STATUS(gyrocal_butter_sos(9, 1.0, 100.0, sos, 4, &n), GYROCAL_E_INVALID_ARG);
    CHECK(contains(gyrocal_create_error(), "gyrocal_butter_sos: order 9"), "butter_sos message");
    CHECK(strcmp(gyrocal_estimator_last_error(NULL), gyrocal_create_error()) == 0 &&
          strcmp(gyrocal_solver_last_error(NULL), gyrocal_create_error()) == 0 &&
          strcmp(gyrocal_sosfilt_last_error(NULL), gyrocal_create_error()) == 0 &&
          strcmp(gyrocal_compensator_last_error(NULL), gyrocal_create_error()) == 0,
          "every *_last_error(NULL) is the same text");
    /* a success clears it, as a successful create does */
    CHECK_STATUS(gyrocal_butter_sos(3, 1.0, 100.0, sos, 4, &n), GYROCAL_OK);
    CHECK(strcmp(gyrocal_create_error(), "") == 0, "a success clears the message");
}

int main(void) {
    test_last_error_of_null_is_the_create_error();
    test_bad_samples_paper();
    test_bad_samples_where_they_do_not_count();
    test_every_sample_bad();
    test_time_first_sample_and_chunk_boundary();
    test_rate_contradicting_config();
    test_jitter_within_tolerance_is_invisible();
    test_too_little_data();
    test_dither_off_nominal();
    test_invalid_configs();
    test_record_limits();
    test_pre_references_config_is_accepted();
    test_solver_inputs();
    test_compensator_inputs();
    test_null_everywhere();
    test_solver_tiny_std();
    test_compensator_inverse_overflow();
    test_huge_times_are_rejected_or_honoured();
    test_huge_frequency_tol_skips_the_acquisition();
    test_long_lpf_settle_is_immediate();
    return gyrocal_test_finish("test_bad_input");
}
