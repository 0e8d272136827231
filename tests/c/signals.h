/* Analytic test signals for the estimator tests: a sinusoidal dither and gyro channels built
 * from known couplings, so the expected estimates are known exactly. */
#ifndef GYROCAL_TEST_SIGNALS_H
#define GYROCAL_TEST_SIGNALS_H

#include <stddef.h>

#include "gyrocal/gyrocal.h"

typedef struct signal_spec {
    double fs;             /* Hz */
    double duration_s;     /* s, whole record including settle */
    double theta0;         /* rad */
    double period_s;       /* s, actual dither period (may differ from nominal) */
    double encoder_lsb;    /* rad, 0 = no quantisation */
    double coupling[3];    /* c: g += c dtheta/dt */
    double quadrature[3];  /* q: g += q w theta */
    double bias[3];        /* rad/s */
    double drift[3];       /* rad/s per s */
    double dist_amp[3];    /* rad/s amplitude of a disturbance line */
    double dist_hz;        /* Hz */
    double noise[3];       /* rad/s white noise std (deterministic generator) */
    unsigned seed;
} signal_spec;

typedef struct signal_data {
    size_t n;
    double *t, *dither, *gyro; /* gyro: n x 3 row-major */
} signal_data;

void signal_default(signal_spec *spec);
/* Estimator configuration matching signal_default(): 100 Hz, 5 deg, 20 s, library defaults. */
gyrocal_estimator_config signal_config(gyrocal_method method);
signal_data signal_make(const signal_spec *spec);
void signal_free(signal_data *data);
double signal_gauss(unsigned *state);
/* A broadband rate (rad/s) as a sum of n random tones: frequency j of
 * f_lo_hz * ratio^((j + 0.5) / n) * (1 + jitter * g), amplitude amp_rad_s * g' (g, g' drawn by
 * signal_gauss() from seed, in that order per tone) and phase 2 pi j / phase_div (rad). */
enum { SIGNAL_MAX_TONES = 512 };
typedef struct signal_tones {
    int n;
    double f_hz[SIGNAL_MAX_TONES], amp_rad_s[SIGNAL_MAX_TONES], phase_rad[SIGNAL_MAX_TONES];
} signal_tones;
void signal_tones_make(signal_tones *tones, int n, double f_lo_hz, double ratio, double jitter,
                       double amp_rad_s, double phase_div, unsigned seed);
/* base + the tones' sum at t_s (s), added tone by tone in order. */
double signal_tones_at(const signal_tones *tones, double t_s, double base);
/* Creates an estimator from cfg, pushes the whole record, reads the result, destroys it;
 * prints the library's message on failure. */
gyrocal_status signal_run(const gyrocal_estimator_config *cfg, const signal_data *data,
                          gyrocal_dither_result *result);

#endif
