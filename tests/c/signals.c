#include "signals.h"

#include <stdio.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

void signal_default(signal_spec *s) {
    memset(s, 0, sizeof *s);
    s->fs = 100.0;
    s->duration_s = 20.0 + 600.0;
    s->theta0 = 5.0 * M_PI / 180.0;
    s->period_s = 20.0;
    s->seed = 1;
}

gyrocal_estimator_config signal_config(gyrocal_method method) {
    gyrocal_estimator_config cfg;
    gyrocal_estimator_config_init(&cfg);
    cfg.sample_rate_hz = 100.0;
    cfg.dither_amplitude_rad = 5.0 * M_PI / 180.0;
    cfg.dither_period_s = 20.0;
    cfg.method = method;
    return cfg;
}

/* xorshift32 + Box-Muller: reproducible on every platform. */
static double uniform(unsigned *state) {
    unsigned x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *state = x;
    return (x + 0.5) / 4294967296.0;
}

double signal_gauss(unsigned *state) {
    double u1 = uniform(state), u2 = uniform(state);
    return sqrt(-2.0 * log(u1)) * cos(2.0 * M_PI * u2);
}

signal_data signal_make(const signal_spec *s) {
    signal_data d;
    d.n = (size_t)floor(s->duration_s * s->fs + 0.5);
    d.t = malloc(d.n * sizeof *d.t);
    d.dither = malloc(d.n * sizeof *d.dither);
    d.gyro = malloc(3 * d.n * sizeof *d.gyro);
    unsigned state = s->seed ? s->seed : 1;
    const double w = 2.0 * M_PI / s->period_s;
    for (size_t i = 0; i < d.n; ++i) {
        const double t = (double)i / s->fs;
        const double theta = s->theta0 * sin(w * t);
        const double theta_dot = s->theta0 * w * cos(w * t);
        d.t[i] = t;
        d.dither[i] = s->encoder_lsb > 0.0 ? s->encoder_lsb * floor(theta / s->encoder_lsb + 0.5) : theta;
        for (int c = 0; c < 3; ++c) {
            double g = s->coupling[c] * theta_dot + s->quadrature[c] * w * theta + s->bias[c] +
                       s->drift[c] * t + s->dist_amp[c] * sin(2.0 * M_PI * s->dist_hz * t + 0.3);
            if (s->noise[c] > 0.0) g += s->noise[c] * signal_gauss(&state);
            d.gyro[3 * i + c] = g;
        }
    }
    return d;
}

void signal_tones_make(signal_tones *tones, int n, double f_lo_hz, double ratio, double jitter,
                       double amp_rad_s, double phase_div, unsigned seed) {
    if (n > SIGNAL_MAX_TONES) n = SIGNAL_MAX_TONES;
    tones->n = n;
    unsigned state = seed;
    for (int j = 0; j < n; ++j) {
        tones->f_hz[j] = f_lo_hz * pow(ratio, (double)(j + 0.5) / n) * (1.0 + jitter * signal_gauss(&state));
        tones->amp_rad_s[j] = amp_rad_s * signal_gauss(&state);
        tones->phase_rad[j] = 2.0 * M_PI * (double)j / phase_div;
    }
}

double signal_tones_at(const signal_tones *tones, double t_s, double base) {
    double w = base;
    for (int j = 0; j < tones->n; ++j)
        w += tones->amp_rad_s[j] * sin(2.0 * M_PI * tones->f_hz[j] * t_s + tones->phase_rad[j]);
    return w;
}

void signal_free(signal_data *d) {
    free(d->t);
    free(d->dither);
    free(d->gyro);
    memset(d, 0, sizeof *d);
}

gyrocal_status signal_run(const gyrocal_estimator_config *cfg, const signal_data *d,
                          gyrocal_dither_result *r) {
    gyrocal_estimator *e = NULL;
    gyrocal_status st = gyrocal_estimator_create(cfg, &e);
    if (st != GYROCAL_OK) {
        fprintf(stderr, "create: %s\n", gyrocal_create_error());
        return st;
    }
    st = gyrocal_estimator_push(e, d->n, d->t, 1, d->dither, 1, d->gyro, 3, 1);
    if (st == GYROCAL_OK) st = gyrocal_estimator_result(e, r);
    if (st != GYROCAL_OK) fprintf(stderr, "estimator: %s\n", gyrocal_estimator_last_error(e));
    gyrocal_estimator_destroy(e);
    return st;
}
