/* The push's fast paths give bitwise what its portable path gives (docs/performance.md,
 * "Lane sums"). Contiguous input (rows of exactly `channels` values, stride-1 time and angle)
 * takes the AVX2 checks, the four-sample spike test and the AVX2 lane-sum kernel; strided
 * input (padded rows, a strided angle) takes the per-sample checks, the per-sample spike test
 * and the portable lane sums. Both, in one push and in random chunks (so a block, a group of
 * four and a spike group are cut at every place), must give the same result struct, byte for
 * byte, for ls at sea, ls plain and paper on 1, 2 and 3 channels, with NaN, infinite,
 * saturated and spike cells at every position of a group of four and of a block, with period
 * lengths that are not a multiple of the block length, with a dither beyond the range of
 * the kinematic tan polynomial (0.1 rad), and without a saturation limit (the contiguous
 * check's groups of four then leave finiteness to the spike test). */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static const double ARCSEC = M_PI / 180.0 / 3600.0;
#define SATURATION 0.5 /* rad/s */

typedef struct variant {
    const char *name;
    double theta0;    /* rad */
    double period_s;  /* s: 20.003 s is 2000.3 samples, so periods of 2000 and 2001 */
    double block_s;   /* s: 0.07 s is 7 samples, which divides neither */
    int bad_cells;    /* NaN / inf / saturated / spike cells */
    double saturation_rad_s; /* 0: no limit (the default; the contiguous check then tests no
                              * magnitude, the cells of 0.9 rad/s are spikes) */
} variant;

static unsigned next_random(unsigned *state) {
    unsigned x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    return *state = x;
}

static signal_data make_record(const variant *v) {
    signal_spec s;
    signal_default(&s);
    s.duration_s = 20.0 + 220.0;
    s.theta0 = v->theta0;
    s.period_s = v->period_s;
    s.coupling[0] = 62 * ARCSEC;
    s.coupling[1] = -1.0001;
    s.coupling[2] = -20 * ARCSEC;
    s.dist_amp[2] = 1e-4;
    s.dist_hz = 1.0 / 7.0;
    /* unequal noise, so a threshold applied to the wrong channel changes decisions */
    for (int c = 0; c < 3; ++c) s.noise[c] = 1.45e-6 * (c == 0 ? 1.0 : c == 1 ? 3.0 : 9.0);
    signal_data d = signal_make(&s);
    if (v->bad_cells) {
        /* 24 cells 101 samples apart (101 = 1 mod 4 and mod 7 and mod 10: every position of a
         * group of four and of a block), cycling through the kinds and the columns. */
        for (size_t k = 0; k < 24; ++k) {
            const size_t at = 4003 + 101 * k;
            const int column = (int)(k % 4); /* 0 = dither, 1..3 = gyro */
            double *cell = column == 0 ? &d.dither[at] : &d.gyro[3 * at + (size_t)(column - 1)];
            switch ((k / 4) % 4) {
            case 0: *cell = NAN; break;
            case 1: *cell = column == 0 ? -INFINITY : INFINITY; break;
            case 2: *cell = column == 0 ? *cell + 0.01 : 0.9; break; /* dither: a spike instead */
            default: *cell += column == 0 ? 0.01 : 0.02; break;      /* spikes, finite, < saturation */
            }
        }
        /* Moderate spikes in channel 0: ~80 sigma, above its threshold (~35 sigma) but below
         * the other channels' (their noise is 3 and 9 times larger), at every position of a
         * group of four. */
        for (size_t k = 0; k < 8; ++k) d.gyro[3 * (15001 + 101 * k)] += 1.2e-4;
        /* a pair inside one group of four */
        d.gyro[3 * 9001 + 0] = NAN;
        d.gyro[3 * 9002 + 1] = 0.3;
    }
    return d;
}

static gyrocal_estimator_config make_config(gyrocal_method method, int plain, int channels,
                                            const variant *v) {
    gyrocal_estimator_config cfg = signal_config(method);
    cfg.channels = channels;
    cfg.dither_amplitude_rad = v->theta0;
    cfg.dither_period_s = v->period_s;
    cfg.block_s = v->block_s;
    cfg.saturation_rad_s = v->saturation_rad_s;
    if (plain) {
        cfg.kinematic_regressors = 0;
        cfg.max_lines = 0;
    }
    return cfg;
}

/* Pushes the record in chunks (chunk 0: one push; chunk < 0: random sizes 1..-chunk) from
 * rows of `row` values (row == channels: contiguous, else padded) with the angle at stride
 * theta_stride. */
static gyrocal_status run(const gyrocal_estimator_config *cfg, const signal_data *d, int row,
                          int theta_stride, long chunk, unsigned seed, gyrocal_dither_result *r) {
    const int nch = cfg->channels;
    double *g = calloc((size_t)row * d->n, sizeof *g);
    double *th = calloc((size_t)theta_stride * d->n, sizeof *th);
    for (size_t i = 0; i < d->n; ++i) {
        th[(size_t)theta_stride * i] = d->dither[i];
        for (int c = 0; c < nch; ++c) g[(size_t)row * i + (size_t)c] = d->gyro[3 * i + (size_t)c];
    }
    gyrocal_estimator *e = NULL;
    gyrocal_status st = gyrocal_estimator_create(cfg, &e);
    size_t done = 0;
    while (st == GYROCAL_OK && done < d->n) {
        size_t m = chunk == 0 ? d->n : chunk > 0 ? (size_t)chunk : 1 + next_random(&seed) % (unsigned)(-chunk);
        if (m > d->n - done) m = d->n - done;
        st = gyrocal_estimator_push(e, m, d->t + done, 1, th + (size_t)theta_stride * done, theta_stride,
                                    g + (size_t)row * done, row, 1);
        done += m;
    }
    memset(r, 0, sizeof *r);
    if (st == GYROCAL_OK) st = gyrocal_estimator_result(e, r);
    if (st != GYROCAL_OK) fprintf(stderr, "%s\n", gyrocal_estimator_last_error(e));
    gyrocal_estimator_destroy(e);
    free(g);
    free(th);
    return st;
}

static void check_paths(const variant *v) {
    signal_data d = make_record(v);
    for (int method = 0; method < 3; ++method)
        for (int channels = 1; channels <= 3; ++channels) {
            const gyrocal_method m = method == 2 ? GYROCAL_METHOD_PAPER : GYROCAL_METHOD_LS;
            const gyrocal_estimator_config cfg = make_config(m, method == 1, channels, v);
            char what[160];
            snprintf(what, sizeof what, "%s, %s, %d channel(s)", v->name,
                     method == 0 ? "ls at sea" : method == 1 ? "ls plain" : "paper", channels);
            gyrocal_dither_result whole, chunked, single, strided, strided_chunked;
            CHECK_STATUS(run(&cfg, &d, channels, 1, 0, 0, &whole), GYROCAL_OK);
            CHECK_STATUS(run(&cfg, &d, channels, 1, -600, 7u + (unsigned)channels, &chunked), GYROCAL_OK);
            CHECK_STATUS(run(&cfg, &d, channels, 1, -9, 11u + (unsigned)channels, &single), GYROCAL_OK);
            CHECK_STATUS(run(&cfg, &d, 4, 2, 0, 0, &strided), GYROCAL_OK);
            CHECK_STATUS(run(&cfg, &d, 4, 2, -600, 13u + (unsigned)channels, &strided_chunked), GYROCAL_OK);
            CHECK(memcmp(&whole, &chunked, sizeof whole) == 0, what);          /* random chunks */
            CHECK(memcmp(&whole, &single, sizeof whole) == 0, what);           /* chunks of 1..9 */
            CHECK(memcmp(&whole, &strided, sizeof whole) == 0, what);          /* portable path */
            CHECK(memcmp(&whole, &strided_chunked, sizeof whole) == 0, what);  /* its chunks */
            /* The cells reached the paths under test: counted as the kinds they are. */
            if (v->bad_cells) {
                CHECK(whole.n_nonfinite > 0 && (whole.n_saturated > 0) == (v->saturation_rad_s > 0.0) &&
                          whole.n_spikes > 0, what);
            } else {
                CHECK(whole.n_nonfinite == 0 && whole.n_saturated == 0 && whole.n_spikes == 0, what);
            }
            CHECK(fabs(whole.coupling[0] / (62 * ARCSEC) - 1.0) < 0.05, what);
        }
    signal_free(&d);
}

int main(void) {
    static const variant variants[] = {
        {"clean, paper2003 shape", 5.0 * M_PI / 180.0, 20.0, 0.1, 0, SATURATION},
        {"bad cells", 5.0 * M_PI / 180.0, 20.0, 0.1, 1, SATURATION},
        {"bad cells, no saturation limit", 5.0 * M_PI / 180.0, 20.0, 0.1, 1, 0.0},
        {"bad cells, fractional periods, 7-sample blocks", 5.0 * M_PI / 180.0, 20.003, 0.07, 1, SATURATION},
        {"dither 0.15 rad (beyond the tan polynomial)", 0.15, 20.0, 0.1, 1, SATURATION},
    };
    for (size_t k = 0; k < sizeof variants / sizeof variants[0]; ++k) check_paths(&variants[k]);
    return gyrocal_test_finish("test_push_paths");
}
