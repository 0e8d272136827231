/* Isolated spikes (issue 14 item 7): one bad cell (gx = 1e5, 1.0, 1e308, a dither cell off by
 * 0.01 rad) is finite and unsaturated, so before the spike detector it went into the estimate
 * (1e5 hid m_xy, 1.0 moved it by ~1600", 1e308 gave an infinite std without a flag). Now it is
 * skipped and counted: the result must equal bitwise the result of the same record with that
 * cell made NaN (the non-finite path, which is the definition of "skipped"), n_spikes = 1,
 * FLAG_SPIKES set, and the estimate matches the signal's truth. Clean records (noise,
 * quantised encoder, noise-free, large smooth motion) must never trip it, and the decisions
 * must not depend on the chunking. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static const double ARCSEC = M_PI / 180.0 / 3600.0;

static gyrocal_status run_chunked(const gyrocal_estimator_config *cfg, const signal_data *d,
                                  size_t chunk, gyrocal_dither_result *r) {
    gyrocal_estimator *e = NULL;
    gyrocal_status st = gyrocal_estimator_create(cfg, &e);
    if (st != GYROCAL_OK) return st;
    for (size_t i = 0; i < d->n && st == GYROCAL_OK; i += chunk) {
        const size_t m = d->n - i < chunk ? d->n - i : chunk;
        st = gyrocal_estimator_push(e, m, d->t + i, 1, d->dither + i, 1, d->gyro + 3 * i, 3, 1);
    }
    if (st == GYROCAL_OK) st = gyrocal_estimator_result(e, r);
    if (st != GYROCAL_OK) fprintf(stderr, "estimator: %s\n", gyrocal_estimator_last_error(e));
    gyrocal_estimator_destroy(e);
    return st;
}

static void noisy_spec(signal_spec *s) {
    signal_default(s);
    s->duration_s = 20.0 + 400.0;
    s->encoder_lsb = 0.5 * ARCSEC;
    s->coupling[0] = -62 * ARCSEC;
    s->coupling[1] = -1.0;
    s->coupling[2] = 35 * ARCSEC;
    s->quadrature[0] = 2e-4;
    for (int c = 0; c < 3; ++c) s->noise[c] = 1.45e-6; /* 0.0005 deg/sqrt(h) at 100 Hz */
}

static int same_estimate(const gyrocal_dither_result *a, const gyrocal_dither_result *b) {
    return memcmp(a->coupling, b->coupling, sizeof a->coupling) == 0 &&
           memcmp(a->quadrature, b->quadrature, sizeof a->quadrature) == 0 &&
           memcmp(a->coupling_std, b->coupling_std, sizeof a->coupling_std) == 0 &&
           a->samples_used == b->samples_used;
}

/* One cell of value `value` at sample `at`, column `column` (0 = dither, 1..3 = gyro). */
static void check_one_cell(gyrocal_method method, int column, double value, size_t at,
                           const char *what) {
    signal_spec s;
    noisy_spec(&s);
    signal_data d = signal_make(&s);
    double *cell = column == 0 ? &d.dither[at] : &d.gyro[3 * at + (column - 1)];
    const double original = *cell;
    gyrocal_estimator_config cfg = signal_config(method);
    gyrocal_dither_result spiked, skipped, clean;

    *cell = NAN;
    CHECK_STATUS(run_chunked(&cfg, &d, d.n, &skipped), GYROCAL_OK);
    *cell = value;
    CHECK_STATUS(run_chunked(&cfg, &d, d.n, &spiked), GYROCAL_OK);
    *cell = original;
    CHECK_STATUS(run_chunked(&cfg, &d, d.n, &clean), GYROCAL_OK);

    CHECK(spiked.n_spikes == 1, what);
    CHECK(spiked.n_nonfinite == 0, "a finite spike is not counted as non-finite");
    CHECK((spiked.flags & GYROCAL_FLAG_SPIKES) != 0, "FLAG_SPIKES set");
    CHECK(same_estimate(&spiked, &skipped), "spike skipped exactly like a NaN cell");
    CHECK(clean.n_spikes == 0 && (clean.flags & GYROCAL_FLAG_SPIKES) == 0, "clean record: no spike");
    /* Truth: the signal's couplings, within the noise (coupling_std ~ 0.01" here). */
    for (int c = 0; c < 3; ++c) {
        CHECK(isfinite(spiked.coupling_std[c]), "finite std");
        /* paper: its full-rate channel carries the lock-in's own ~4e-4 relative bias */
        CHECK_CLOSE(spiked.coupling[c], s.coupling[c], method == GYROCAL_METHOD_LS ? 0.0 : 1e-3,
                    method == GYROCAL_METHOD_LS ? 0.5 * ARCSEC : 2.0 * ARCSEC, what);
    }
    signal_free(&d);
}

static void test_issue_cells(void) {
    const gyrocal_method methods[2] = {GYROCAL_METHOD_LS, GYROCAL_METHOD_PAPER};
    for (int k = 0; k < 2; ++k) {
        check_one_cell(methods[k], 1, 1e5, 12345, "gx = 1e5 is one spike");
        check_one_cell(methods[k], 1, 1.0, 23456, "gx = 1.0 is one spike");
        check_one_cell(methods[k], 1, 1e308, 34567, "gx = 1e308 is one spike");
        check_one_cell(methods[k], 3, -2e-3, 20001, "gz = -2e-3 rad/s is one spike");
        check_one_cell(methods[k], 0, 0.01, 30003, "dither off by 0.01 rad is one spike");
    }
}

/* The same spiked record in chunks of 1, 7, 511, 512, 1000 and whole: bitwise the same. */
static void test_chunk_invariance(void) {
    signal_spec s;
    noisy_spec(&s);
    signal_data d = signal_make(&s);
    d.gyro[3 * 5000 + 0] = 1.0;
    d.gyro[3 * 5001 + 0] = -1.0;   /* a two-cell spike */
    d.gyro[3 * 9000 + 1] += 0.05;
    d.dither[15000] += 0.02;
    const size_t chunks[5] = {1, 7, 511, 512, 1000};
    const gyrocal_method methods[2] = {GYROCAL_METHOD_LS, GYROCAL_METHOD_PAPER};
    for (int k = 0; k < 2; ++k) {
        gyrocal_estimator_config cfg = signal_config(methods[k]);
        gyrocal_dither_result whole, part;
        CHECK_STATUS(run_chunked(&cfg, &d, d.n, &whole), GYROCAL_OK);
        CHECK(whole.n_spikes == 4, "two-cell spike counted as two samples, plus two more");
        for (int j = 0; j < 5; ++j) {
            CHECK_STATUS(run_chunked(&cfg, &d, chunks[j], &part), GYROCAL_OK);
            CHECK(part.n_spikes == whole.n_spikes, "spike count independent of the chunking");
            CHECK(same_estimate(&part, &whole), "estimate bitwise independent of the chunking");
        }
    }
    signal_free(&d);
}

/* Clean records never trip the detector: noise-free, quantised encoder, noise, a large fast
 * disturbance, a scale-factor-sized full-rate channel, drift and bias. */
static void test_no_false_positives(void) {
    const gyrocal_method methods[2] = {GYROCAL_METHOD_LS, GYROCAL_METHOD_PAPER};
    for (int variant = 0; variant < 4; ++variant) {
        signal_spec s;
        signal_default(&s);
        s.duration_s = 20.0 + 200.0;
        s.coupling[0] = -62 * ARCSEC;
        s.coupling[1] = -1.0003;
        s.coupling[2] = 20 * ARCSEC;
        s.bias[2] = 1e-5;
        s.drift[0] = 1e-9;
        if (variant >= 1) s.encoder_lsb = 0.5 * ARCSEC;
        if (variant >= 2) for (int c = 0; c < 3; ++c) s.noise[c] = 1e-6 * (c + 1);
        if (variant == 3) {
            /* ship-like motion much larger than the dither, period 7 s */
            s.dist_amp[0] = s.dist_amp[1] = s.dist_amp[2] = 0.2;
            s.dist_hz = 1.0 / 7.0;
        }
        signal_data d = signal_make(&s);
        for (int k = 0; k < 2; ++k) {
            gyrocal_estimator_config cfg = signal_config(methods[k]);
            gyrocal_dither_result r;
            run_chunked(&cfg, &d, 333, &r);
            CHECK(r.n_spikes == 0, "no spike in a clean record");
            if (r.n_spikes != 0) fprintf(stderr, "  variant %d method %d: %lld spikes\n", variant,
                                         k, (long long)r.n_spikes);
        }
        signal_free(&d);
    }
}

/* A step (not isolated) costs at most kMaxRun = 3 samples, then the history restarts on the
 * new level: no cascade of rejected samples. */
static void test_step_is_not_a_cascade(void) {
    signal_spec s;
    noisy_spec(&s);
    signal_data d = signal_make(&s);
    for (size_t i = 20000; i < d.n; ++i) d.gyro[3 * i + 2] += 1e-3;
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    gyrocal_dither_result r;
    CHECK_STATUS(run_chunked(&cfg, &d, 1000, &r), GYROCAL_OK);
    CHECK(r.n_spikes >= 1 && r.n_spikes <= 3, "a step costs at most 3 samples");
    signal_free(&d);
}

/* One and two channels (the unused vector lanes must never flag): a spike in the last
 * configured channel is found and skipped like a NaN cell, gyro rows of `channels` values. */
static void test_fewer_channels(void) {
    signal_spec s;
    noisy_spec(&s);
    signal_data d = signal_make(&s);
    for (int nch = 1; nch <= 2; ++nch) {
        double *rows = malloc(d.n * (size_t)nch * sizeof *rows);
        for (size_t i = 0; i < d.n; ++i)
            for (int c = 0; c < nch; ++c) rows[(size_t)nch * i + (size_t)c] = d.gyro[3 * i + (size_t)c];
        gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_PAPER);
        cfg.channels = nch;
        gyrocal_dither_result r[2];
        for (int k = 0; k < 2; ++k) {
            rows[(size_t)nch * 25000 + (size_t)(nch - 1)] = k == 0 ? 0.7 : NAN;
            gyrocal_estimator *e = NULL;
            CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
            CHECK_STATUS(gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, rows, nch, 1), GYROCAL_OK);
            CHECK_STATUS(gyrocal_estimator_result(e, &r[k]), GYROCAL_OK);
            gyrocal_estimator_destroy(e);
        }
        CHECK(r[0].n_spikes == 1 && r[1].n_spikes == 0 && r[1].n_nonfinite == 1, "one spike, one NaN");
        CHECK(memcmp(r[0].coupling, r[1].coupling, sizeof r[0].coupling) == 0 &&
                  memcmp(r[0].quadrature, r[1].quadrature, sizeof r[0].quadrature) == 0,
              "fewer channels: the spike is skipped like a NaN cell");
        free(rows);
    }
    signal_free(&d);
}

/* A quantised channel that is flat most of the time (single-LSB flicker in 4 of 16 groups,
 * so the median group maximum is 0 and the quantum floor 16 q is the threshold). Its second
 * differences are exact multiples of the LSB, except where the rounding of a ramp leaves
 * ~1e-18 instead of 0: taking that as the quantum made the threshold ~1e-17 and every
 * flicker a spike. One real spike of 50 LSB is still found. */
static void test_quantised_flat_channel(void) {
    signal_spec s;
    noisy_spec(&s);
    signal_data d = signal_make(&s);
    const double B = 0.0123, q = 1e-6;
    for (size_t m = 0; 2000 + m < d.n; ++m) {
        int k = m < 62 ? 0 : m == 62 ? 1 : 2;   /* a ramp ending at m = 63, a group end */
        if (m >= 1024 && ((m + 1) % 32 == 0) && ((m / 32) % 4 == 0)) k = 3;  /* flicker */
        d.gyro[3 * (2000 + m) + 2] = B + (double)k * q;
    }
    d.gyro[3 * (2000 + 30010) + 2] += 50.0 * q;
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    gyrocal_dither_result r;
    CHECK_STATUS(run_chunked(&cfg, &d, 700, &r), GYROCAL_OK);
    CHECK(r.n_spikes == 1, "flicker of one LSB is not a spike; 50 LSB is");
    if (r.n_spikes != 1) fprintf(stderr, "  %lld spikes\n", (long long)r.n_spikes);
    signal_free(&d);
}

int main(void) {
    test_quantised_flat_channel();
    test_fewer_channels();
    test_issue_cells();
    test_chunk_invariance();
    test_no_false_positives();
    test_step_is_not_a_cascade();
    return gyrocal_test_finish("test_spikes");
}
