/* Saved estimator state (gyrocal_estimator_state_size/_save/_load, docs/estimators.md
 * "Pickling"). An estimator saved at any point of a record -- inside the coarse settle, inside
 * a block, at a block or period end, inside the taper periods, inside the paper method's
 * low-pass settle, just after a non-finite sample or a spike, after the sea record overflowed
 * -- and loaded must continue exactly as the original: the rest of the record pushed into
 * both gives bitwise the same result struct (memcmp), equal to the uninterrupted run's, and
 * that result is the signal's truth. The blob is refused, with a message and without a crash
 * (ASan/UBSan run this too), when it is truncated, extended, corrupted anywhere (CRC-32), has
 * a wrong magic / version, or -- CRC re-stamped -- holds a state its configuration cannot
 * reach; a re-stamped blob that is accepted must save back to the same bytes and run on. */
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static const double ARCSEC = M_PI / 180.0 / 3600.0;
enum { kChunk = 977 }; /* push chunk size: not a divisor of any block or period */

static gyrocal_status push_range(gyrocal_estimator *e, const signal_data *d, size_t from, size_t to) {
    gyrocal_status st = GYROCAL_OK;
    for (size_t i = from; i < to && st == GYROCAL_OK; i += kChunk) {
        const size_t m = to - i < kChunk ? to - i : kChunk;
        st = gyrocal_estimator_push(e, m, d->t + i, 1, d->dither + i, 1, d->gyro + 3 * i, 3, 1);
    }
    return st;
}

static gyrocal_status result_of(gyrocal_estimator *e, gyrocal_dither_result *r) {
    memset(r, 0xCD, sizeof *r); /* result() must set every byte it reports */
    return gyrocal_estimator_result(e, r);
}

static unsigned char *save_blob(const gyrocal_estimator *e, size_t *size) {
    *size = gyrocal_estimator_state_size(e);
    unsigned char *blob = malloc(*size);
    if (gyrocal_estimator_state_save(e, blob, *size) != GYROCAL_OK) {
        fprintf(stderr, "save: %s\n", gyrocal_estimator_last_error(e));
        free(blob);
        return NULL;
    }
    return blob;
}

/* Saves at `cut`, loads, pushes the rest into both and compares with the uninterrupted run. */
static void check_resume(const char *name, const gyrocal_estimator_config *cfg, const signal_data *d,
                         size_t cut, const gyrocal_dither_result *whole, gyrocal_status whole_status) {
    char what[160];
    snprintf(what, sizeof what, "%s, saved after %zu samples", name, cut);
    gyrocal_estimator *orig = NULL, *copy = NULL;
    CHECK_STATUS(gyrocal_estimator_create(cfg, &orig), GYROCAL_OK);
    CHECK(push_range(orig, d, 0, cut) == GYROCAL_OK, what);
    gyrocal_dither_result before;
    (void)result_of(orig, &before); /* a result() in between changes nothing saved */

    const size_t size = gyrocal_estimator_state_size(orig);
    CHECK(size > 32 && size == gyrocal_estimator_state_size(orig), "state_size is stable");
    /* Too small a buffer: refused, not one byte written. */
    unsigned char *small = malloc(size + 64);
    memset(small, 0x5A, size + 64);
    CHECK(gyrocal_estimator_state_save(orig, small, size - 1) == GYROCAL_E_CAPACITY, what);
    CHECK(strstr(gyrocal_estimator_last_error(orig), "bytes") != NULL, "capacity message");
    int untouched = 1;
    for (size_t i = 0; i < size + 64; ++i) untouched &= small[i] == 0x5A;
    CHECK(untouched, "a refused save writes nothing");
    /* Exactly size bytes are written; twice the same. */
    CHECK_STATUS(gyrocal_estimator_state_save(orig, small, size + 64), GYROCAL_OK);
    untouched = 1;
    for (size_t i = size; i < size + 64; ++i) untouched &= small[i] == 0x5A;
    CHECK(untouched, "save writes state_size bytes, no more");
    size_t size2 = 0;
    unsigned char *blob = save_blob(orig, &size2);
    CHECK(blob != NULL && size2 == size && memcmp(blob, small, size) == 0, "save is repeatable");
    free(small);
    if (!blob) return;

    CHECK_STATUS(gyrocal_estimator_state_load(blob, size, &copy), GYROCAL_OK);
    if (!copy) {
        fprintf(stderr, "%s: load: %s\n", what, gyrocal_create_error());
        free(blob);
        gyrocal_estimator_destroy(orig);
        return;
    }
    CHECK(gyrocal_estimator_samples(copy) == (int64_t)cut, what);
    size_t size3 = 0;
    unsigned char *again = save_blob(copy, &size3);
    CHECK(again != NULL && size3 == size && memcmp(again, blob, size) == 0, "a loaded state saves back to the same bytes");
    free(again);
    gyrocal_dither_result r_copy_now;
    const gyrocal_status s_now = result_of(copy, &r_copy_now);
    gyrocal_dither_result r_orig_now;
    CHECK(result_of(orig, &r_orig_now) == s_now && memcmp(&r_orig_now, &r_copy_now, sizeof r_copy_now) == 0,
          "result at the cut equal");

    CHECK(push_range(orig, d, cut, d->n) == GYROCAL_OK, what);
    CHECK(push_range(copy, d, cut, d->n) == GYROCAL_OK, what);
    gyrocal_dither_result r_orig, r_copy;
    const gyrocal_status s_orig = result_of(orig, &r_orig), s_copy = result_of(copy, &r_copy);
    CHECK(s_orig == s_copy && s_copy == whole_status, what);
    CHECK(memcmp(&r_orig, &r_copy, sizeof r_copy) == 0, what);
    CHECK(memcmp(&r_copy, whole, sizeof r_copy) == 0, "resumed result equals the uninterrupted run's");
    CHECK(gyrocal_estimator_samples(copy) == (int64_t)d->n, what);
    free(blob);
    gyrocal_estimator_destroy(orig);
    gyrocal_estimator_destroy(copy);
}

/* A noisy record with known couplings, two NaN cells and two spikes. */
static signal_data test_record(signal_spec *s, double duration_s) {
    signal_default(s);
    s->duration_s = duration_s;
    s->coupling[0] = -62 * ARCSEC;
    s->coupling[1] = 40 * ARCSEC;
    s->coupling[2] = 35 * ARCSEC;
    s->quadrature[0] = 2e-4;
    s->bias[1] = 1e-5;
    for (int c = 0; c < 3; ++c) s->noise[c] = 1.45e-6;
    signal_data d = signal_make(s);
    d.gyro[3 * 3000 + 0] = NAN;
    d.dither[30500] = NAN;
    d.gyro[3 * 4100 + 0] = 1e5; /* spikes: finite, unsaturated */
    d.dither[31000] += 0.01;
    return d;
}

static void check_config(const char *name, const gyrocal_estimator_config *cfg, const signal_data *d,
                         const signal_spec *s, const size_t *cuts, size_t n_cuts) {
    gyrocal_estimator *e = NULL;
    CHECK_STATUS(gyrocal_estimator_create(cfg, &e), GYROCAL_OK);
    CHECK(push_range(e, d, 0, d->n) == GYROCAL_OK, name);
    gyrocal_dither_result whole;
    const gyrocal_status st = result_of(e, &whole);
    gyrocal_estimator_destroy(e);
    CHECK(st == GYROCAL_OK, name);
    /* The uninterrupted run is the signal's truth, so the comparison below is not of NaNs. */
    CHECK(whole.n_nonfinite == 2 && whole.n_spikes == 2, "the record's bad cells were seen");
    for (int c = 0; c < cfg->channels; ++c)
        CHECK_CLOSE(whole.coupling[c], s->coupling[c], 0.0,
                    cfg->method == GYROCAL_METHOD_LS ? 0.5 * ARCSEC : 3.0 * ARCSEC, name);
    for (size_t i = 0; i < n_cuts; ++i)
        if (cuts[i] <= d->n) check_resume(name, cfg, d, cuts[i], &whole, st);
}

static void test_resume_every_method(void) {
    signal_spec s;
    signal_data d = test_record(&s, 20.0 + 600.0);
    /* 100 Hz, T0 = 20 s (2000 samples), settle 2000 samples, blocks of 10 samples. */
    const size_t cuts[] = {
        0,     1,     1000,  2000,  2001,  2053,  2060,  3001, /* settle, block, after a NaN */
        4000,  4101,  5537,  8000,  12345, 30501, 31001, 40000, /* period end, spike, taper, deep */
        61999, 62000,
    };
    const size_t n_cuts = sizeof cuts / sizeof cuts[0];

    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    check_config("ls default (at sea)", &cfg, &d, &s, cuts, n_cuts);

    cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.kinematic_regressors = 0;
    cfg.max_lines = 0;
    check_config("ls plain", &cfg, &d, &s, cuts, n_cuts);

    cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.kinematic_regressors = 0;
    cfg.max_lines = 0;
    cfg.taper_periods = 0;
    cfg.drift_order = 2;
    cfg.harmonics = 4;
    cfg.n_disturbances = 1;
    cfg.disturbance_hz[0] = 0.31;
    check_config("ls plain, no taper, lines", &cfg, &d, &s, cuts, n_cuts);

    cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.max_record_s = 200.0; /* the sea record overflows at 22000 samples */
    check_config("ls at sea, record overflowed", &cfg, &d, &s, cuts, n_cuts);

    cfg = signal_config(GYROCAL_METHOD_PAPER); /* low-pass settle ~318 s: cuts on both sides */
    check_config("paper", &cfg, &d, &s, cuts, n_cuts);

    cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.channels = 1;
    check_config("ls, 1 channel", &cfg, &d, &s, cuts, n_cuts);

    cfg = signal_config(GYROCAL_METHOD_PAPER);
    cfg.channels = 1;
    cfg.lpf_order = 4;
    check_config("paper, 1 channel, order 4", &cfg, &d, &s, cuts, n_cuts);
    signal_free(&d);
}

/* A small state: 8 samples per period, 60 periods, spikes and NaN inside. */
static unsigned char *small_blob(gyrocal_method method, int sea, size_t *size, signal_data *d) {
    signal_spec s;
    signal_default(&s);
    s.fs = 10.0;
    s.period_s = 0.8;
    s.duration_s = 60.0;
    s.coupling[0] = 1e-4;
    for (int c = 0; c < 3; ++c) s.noise[c] = 1e-6;
    *d = signal_make(&s);
    d->gyro[3 * 100] = NAN;
    gyrocal_estimator_config cfg;
    gyrocal_estimator_config_init(&cfg);
    cfg.sample_rate_hz = 10.0;
    cfg.dither_period_s = 0.8;
    cfg.dither_amplitude_rad = s.theta0;
    cfg.method = method;
    cfg.settle_s = 0.5;
    cfg.lpf_settle_s = 4.0;
    cfg.min_periods = 2;
    cfg.taper_periods = 2;
    cfg.kinematic_regressors = sea;
    cfg.max_lines = sea ? 2 : 0;
    cfg.max_record_s = 32.0; /* create allocates the sea workspace for this: keep it small */
    gyrocal_estimator *e = NULL;
    if (gyrocal_estimator_create(&cfg, &e) != GYROCAL_OK) {
        fprintf(stderr, "create: %s\n", gyrocal_create_error());
        return NULL;
    }
    push_range(e, d, 0, 301); /* mid-period, mid-block */
    unsigned char *blob = save_blob(e, size);
    gyrocal_estimator_destroy(e);
    return blob;
}

/* The saved configuration (docs/estimators.md "Pickling"): at offset 32, its fields one after
 * the other in the header's order, each of its own size. */
#define CFG_SIZE(f) sizeof(((gyrocal_estimator_config *)0)->f)
enum {
    kOffMethod = 32 + CFG_SIZE(struct_size) + CFG_SIZE(sample_rate_hz) + CFG_SIZE(channels) +
                 CFG_SIZE(dither_amplitude_rad) + CFG_SIZE(dither_period_s),
    kOffChannels = 32 + CFG_SIZE(struct_size) + CFG_SIZE(sample_rate_hz),
    kOffHarmonics = kOffMethod + CFG_SIZE(method) + CFG_SIZE(settle_s) + CFG_SIZE(dither_start_s) +
                    CFG_SIZE(lpf_order) + CFG_SIZE(lpf_cutoff_hz) + CFG_SIZE(lpf_settle_s),
    kOffTaper = kOffHarmonics + CFG_SIZE(harmonics) + CFG_SIZE(drift_order) + CFG_SIZE(n_disturbances) +
                CFG_SIZE(disturbance_hz) + CFG_SIZE(disturbance_sidebands),
    kConfigEnd = kOffTaper + CFG_SIZE(taper_periods) + CFG_SIZE(block_s) + CFG_SIZE(saturation_rad_s) +
                 CFG_SIZE(amplitude_tol) + CFG_SIZE(frequency_tol) + CFG_SIZE(min_periods) +
                 CFG_SIZE(time_tol) + CFG_SIZE(kinematic_regressors) + CFG_SIZE(max_lines) +
                 CFG_SIZE(line_false_alarm) + CFG_SIZE(max_record_s)
};

/* Every byte of the header, configuration, counters and clocks (the first 1 KB), then a
 * sample of the arrays of values behind them. */
static size_t next_position(size_t i) { return i < 1024 ? i + 1 : i + 97; }

static int refused(const unsigned char *blob, size_t size) {
    gyrocal_estimator *e = (gyrocal_estimator *)&e; /* must be set to NULL */
    const gyrocal_status st = gyrocal_estimator_state_load(blob, size, &e);
    const int ok = st == GYROCAL_E_INVALID_ARG && e == NULL && gyrocal_create_error()[0] != '\0';
    if (st == GYROCAL_OK) gyrocal_estimator_destroy(e);
    return ok;
}

static void test_bad_blobs(void) {
    const gyrocal_method methods[3] = {GYROCAL_METHOD_LS, GYROCAL_METHOD_LS, GYROCAL_METHOD_PAPER};
    const int sea[3] = {1, 0, 0};
    for (int k = 0; k < 3; ++k) {
        size_t size = 0;
        signal_data d;
        unsigned char *blob = small_blob(methods[k], sea[k], &size, &d);
        CHECK(blob != NULL, "small blob");
        if (!blob) continue;
        gyrocal_estimator *e = NULL;
        CHECK_STATUS(gyrocal_estimator_state_load(blob, size, &e), GYROCAL_OK);
        CHECK(strcmp(gyrocal_create_error(), "") == 0, "a successful load clears the message");
        gyrocal_estimator_destroy(e);

        /* Every prefix, and the blob with a byte more. */
        int all = 1;
        for (size_t n = 0; n < size; ++n) all &= refused(blob, n);
        CHECK(all, "every truncated prefix is refused with a message");
        unsigned char *longer = malloc(size + 1);
        memcpy(longer, blob, size);
        longer[size] = 0;
        CHECK(refused(longer, size + 1), "an extended blob is refused");
        free(longer);

        /* One flipped byte anywhere: caught (by the CRC-32 at the latest). */
        unsigned char *bad = malloc(size);
        all = 1;
        for (size_t i = 0; i < size; i = next_position(i)) {
            memcpy(bad, blob, size);
            bad[i] ^= 0x41;
            all &= refused(bad, size);
        }
        CHECK(all, "a flipped byte anywhere is refused");

        /* The header's checks, each with its own message. */
        memcpy(bad, blob, size);
        bad[0] = 'X';
        gyrocal_test_restamp(bad, size);
        CHECK(refused(bad, size) && strstr(gyrocal_create_error(), "magic") != NULL, "wrong magic");
        memcpy(bad, blob, size);
        bad[4] ^= 1; /* blob layout version */
        gyrocal_test_restamp(bad, size);
        CHECK(refused(bad, size) && strstr(gyrocal_create_error(), "version") != NULL, "wrong blob version");
        memcpy(bad, blob, size);
        bad[8] ^= 1; /* library version */
        gyrocal_test_restamp(bad, size);
        CHECK(refused(bad, size) && strstr(gyrocal_create_error(), "version") != NULL, "wrong library version");
        memcpy(bad, blob, size);
        bad[20] ^= 1; /* layout hash */
        gyrocal_test_restamp(bad, size);
        CHECK(refused(bad, size) && strstr(gyrocal_create_error(), "build") != NULL, "another build");
        memcpy(bad, blob, size);
        bad[size - 1] ^= 1;
        CHECK(refused(bad, size) && strstr(gyrocal_create_error(), "CRC") != NULL, "CRC mismatch");

        /* A state under another configuration (channels, harmonics, taper, method changed in
         * the saved configuration, re-stamped): refused. */
        const size_t edits[4] = {kOffChannels, kOffHarmonics, kOffTaper, kOffMethod};
        const int values[4] = {2, 4, 1, methods[k] == GYROCAL_METHOD_LS ? GYROCAL_METHOD_PAPER : GYROCAL_METHOD_LS};
        for (int j = 0; j < 4; ++j) {
            memcpy(bad, blob, size);
            memcpy(bad + edits[j], &values[j], sizeof(int));
            gyrocal_test_restamp(bad, size);
            CHECK(refused(bad, size) && strstr(gyrocal_create_error(), "invalid state") != NULL,
                  "a state under another configuration is refused");
        }

        /* Re-stamped edits of the state behind the configuration: refused, or accepted as a
         * state that saves back to the same bytes and runs on (values are not checked, only
         * what could break memory). The configuration itself is create's to check; its edits
         * can ask for any allocation up to create's bounds (GBs), so they are not swept. */
        int consistent = 1, accepted = 0;
        for (size_t i = kConfigEnd; i + 4 < size; i = next_position(i)) {
            for (int flip = 0; flip < 2; ++flip) {
                memcpy(bad, blob, size);
                bad[i] ^= flip ? 0x80 : 0x01;
                gyrocal_test_restamp(bad, size);
                e = NULL;
                const gyrocal_status st = gyrocal_estimator_state_load(bad, size, &e);
                if (st != GYROCAL_OK) {
                    consistent &= st == GYROCAL_E_INVALID_ARG && e == NULL && gyrocal_create_error()[0] != '\0';
                    if (!consistent) fprintf(stderr, "edit at %zu: status %d: %s\n", i, (int)st, gyrocal_create_error());
                    continue;
                }
                ++accepted;
                size_t n2 = 0;
                unsigned char *back = save_blob(e, &n2);
                consistent &= back != NULL && n2 == size && memcmp(back, bad, size) == 0;
                free(back);
                if (accepted % 4 != 1) { /* run on a quarter of them: result() is the slow part */
                    gyrocal_estimator_destroy(e);
                    continue;
                }
                const int64_t at = gyrocal_estimator_samples(e);
                if (at >= 0 && (size_t)at < d.n) {
                    size_t to = (size_t)at + 40 < d.n ? (size_t)at + 40 : d.n;
                    gyrocal_status ps = push_range(e, &d, (size_t)at, to);
                    consistent &= ps == GYROCAL_OK || ps == GYROCAL_E_TIME;
                }
                gyrocal_dither_result r;
                const gyrocal_status rs = result_of(e, &r);
                consistent &= rs == GYROCAL_OK || rs == GYROCAL_E_INSUFFICIENT_DATA || rs == GYROCAL_E_NO_DITHER;
                gyrocal_estimator_destroy(e);
            }
        }
        CHECK(consistent, "re-stamped edits: refused with a message, or a consistent state");
        CHECK(accepted > 0, "some edits of values are accepted (the sweep reached the state)");
        free(bad);
        free(blob);
        signal_free(&d);
    }
}

/* A blob (CRC re-stamped) whose configuration asks for a sea record beyond the documented
 * maximum is refused, naming the field and the limit, before create tries to allocate it (the
 * old code allocated 2 KB per block: 10^7 blocks, about 20 GB, for 1e6 s at 10 Hz). */
static void test_blob_asking_for_a_huge_record(void) {
    size_t size = 0;
    signal_data d;
    unsigned char *blob = small_blob(GYROCAL_METHOD_LS, 1, &size, &d);
    CHECK(blob != NULL, "small blob");
    if (!blob) return;
    const size_t at = kConfigEnd - CFG_SIZE(max_record_s);
    double saved;
    memcpy(&saved, blob + at, sizeof saved);
    CHECK(saved == 32.0, "the offset is the saved max_record_s");
    const double huge[] = {1e6, 2.0 * GYROCAL_MAX_RECORD_S, 1e300};
    for (size_t k = 0; k < sizeof huge / sizeof huge[0]; ++k) {
        memcpy(blob + at, &huge[k], sizeof huge[k]);
        gyrocal_test_restamp(blob, size);
        gyrocal_estimator *e = (gyrocal_estimator *)&e;
        CHECK_STATUS(gyrocal_estimator_state_load(blob, size, &e), GYROCAL_E_INVALID_ARG);
        CHECK(e == NULL, "no handle");
        const char *msg = gyrocal_create_error();
        CHECK(strstr(msg, "gyrocal_estimator_state_load") != NULL, msg);
        CHECK(strstr(msg, "config.max_record_s") != NULL && strstr(msg, "43200") != NULL, msg);
    }
    /* the same blob with its own value back loads */
    memcpy(blob + at, &saved, sizeof saved);
    gyrocal_test_restamp(blob, size);
    gyrocal_estimator *e = NULL;
    CHECK_STATUS(gyrocal_estimator_state_load(blob, size, &e), GYROCAL_OK);
    gyrocal_estimator_destroy(e);
    free(blob);
    signal_free(&d);
}

static void test_null_arguments(void) {
    gyrocal_estimator *e = NULL;
    unsigned char buf[64] = {0};
    CHECK(gyrocal_test_crc32((const unsigned char *)"123456789", 9) == 0xCBF43926u, "reference CRC-32");
    CHECK(gyrocal_estimator_state_size(NULL) == 0, "size of NULL");
    CHECK_STATUS(gyrocal_estimator_state_save(NULL, buf, sizeof buf), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_estimator_state_load(NULL, 10, &e), GYROCAL_E_NULL);
    CHECK(e == NULL && gyrocal_create_error()[0] != '\0', "NULL buf: message");
    CHECK_STATUS(gyrocal_estimator_state_load(buf, sizeof buf, NULL), GYROCAL_E_NULL);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    CHECK_STATUS(gyrocal_estimator_state_save(e, NULL, 1 << 20), GYROCAL_E_NULL);
    gyrocal_estimator_config got;
    CHECK_STATUS(gyrocal_estimator_get_config(e, &got), GYROCAL_OK);
    CHECK(got.lpf_cutoff_hz == 0.005 && got.channels == 3 && !isnan(got.lpf_settle_s),
          "get_config: defaults resolved");
    CHECK_STATUS(gyrocal_estimator_get_config(e, NULL), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_estimator_get_config(NULL, &got), GYROCAL_E_NULL);
    gyrocal_estimator_destroy(e);
}

int main(void) {
    test_null_arguments();
    test_bad_blobs();
    test_blob_asking_for_a_huge_record();
    test_resume_every_method();
    return gyrocal_test_finish("test_estimator_state");
}
