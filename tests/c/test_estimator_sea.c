/* The ls estimator at sea (docs/estimators.md, "Method ls at sea") against known couplings:
 * a strong line nobody declared, a broadband vertical rate seen through the dither tilt, the
 * white-noise bound of the coupling's sigma, and the fallback past max_record_s. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "signals.h"
#include "testing.h"

#define ARCSEC (M_PI / 648000.0)


static gyrocal_estimator_config plain_ls(void) {
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.kinematic_regressors = 0;
    cfg.max_lines = 0;
    return cfg;
}

/* White-noise bound of the in-phase coupling over T seconds at fs: sqrt(2 / (fs T)) sigma /
 * (theta0 w0), the variance of a least-squares cosine amplitude. */
static double coupling_bound(double sigma, double fs, double T, double theta0, double w0) {
    return sqrt(2.0 / (fs * T)) * sigma / (theta0 * w0);
}

/* The couplings every line test uses: two misalignments and a dither-axis scale factor. */
static const double kCoupling[3] = {62 * ARCSEC, -1.0002, 35 * ARCSEC};

/* signal_default() with kCoupling, the paper2003 gyros' ARW at 100 Hz (1.45e-6 rad/s) and one
 * undeclared line at dist_hz of dist_rates times the full dither rate on every channel. */
static signal_spec line_spec(double dist_rates, double dist_hz, unsigned seed) {
    signal_spec s;
    signal_default(&s);
    const double w0 = 2.0 * M_PI / 20.0;
    for (int k = 0; k < 3; ++k) {
        s.coupling[k] = kCoupling[k];
        s.noise[k] = 1.45e-6;
        s.dist_amp[k] = dist_rates * s.theta0 * w0;
    }
    s.dist_hz = dist_hz;
    s.seed = seed;
    return s;
}

/* Whether channel k's found lines include f to within tol Hz. */
static int has_line(const gyrocal_dither_result *r, int k, double f, double tol) {
    for (int l = 0; l < r->n_lines[k]; ++l)
        if (fabs(r->lines_hz[k][l] - f) < tol) return 1;
    return 0;
}

static void test_undeclared_line_is_found_and_removed(void) {
    /* three times the full dither rate at 13.7 s: not a dither harmonic, nobody declares it */
    const signal_spec s = line_spec(3.0, 0.0731, 7);
    const double w0 = 2.0 * M_PI / 20.0;
    const double *c = kCoupling;
    signal_data d = signal_make(&s);
    gyrocal_dither_result plain, sea;
    gyrocal_estimator_config cfg = plain_ls();
    CHECK_STATUS(signal_run(&cfg, &d, &plain), GYROCAL_OK);
    cfg = signal_config(GYROCAL_METHOD_LS);
    CHECK_STATUS(signal_run(&cfg, &d, &sea), GYROCAL_OK);
    const double bound = coupling_bound(1.45e-6, 100.0, 600.0, s.theta0, w0);
    for (int k = 0; k < 3; ++k) {
        /* the plain fit leaks the line: 3 full dither rates at 0.023 Hz from f0, through the
         * taper's sidelobes */
        CHECK(fabs(plain.coupling[k] - c[k]) > 10.0 * bound, "the plain ls is hurt by the undeclared line");
        CHECK_CLOSE(sea.coupling[k], c[k], 0.0, 4.0 * sea.coupling_std[k], "ls at sea within 4 sigma");
        CHECK(sea.coupling_std[k] > 0.8 * bound && sea.coupling_std[k] < 2.0 * bound,
              "ls at sea sigma near the white-noise bound");
        CHECK(has_line(&sea, k, s.dist_hz, 1e-5), "the line's frequency is found to 1e-5 Hz");
    }
    CHECK(!(sea.flags & GYROCAL_FLAG_SEA_OFF), "the sea stage ran");
    signal_free(&d);
}

/* A ship line 1.2 Rayleigh bins above the dither frequency (600 s record: f0 + 0.002 Hz), a
 * third of the dither rate on every channel. The line search used to keep max(0.05 f0, 2/T)
 * away from f0, so this line was never modelled and moved the couplings by many sigma (a
 * heading line 1.2 bins from f0 moved a scale factor by 8 % on sea_lines); now it is found
 * and the couplings are within 4 sigma, with a sigma that pays for the closeness. */
static void test_line_close_to_the_dither_frequency_is_found(void) {
    const signal_spec s = line_spec(0.3, 0.05 + 1.2 / 600.0, 5);
    const double w0 = 2.0 * M_PI / 20.0;
    const double *c = kCoupling;
    signal_data d = signal_make(&s);
    gyrocal_dither_result sea;
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    CHECK_STATUS(signal_run(&cfg, &d, &sea), GYROCAL_OK);
    const double bound = coupling_bound(1.45e-6, 100.0, 600.0, s.theta0, w0);
    for (int k = 0; k < 3; ++k) {
        CHECK_CLOSE(sea.coupling[k], c[k], 0.0, 4.0 * sea.coupling_std[k], "close line: within 4 sigma");
        CHECK(sea.coupling_std[k] < 20.0 * bound, "close line: sigma stays useful");
        CHECK(has_line(&sea, k, s.dist_hz, 1e-4), "the close line is found");
    }
    CHECK(!(sea.flags & GYROCAL_FLAG_SEA_OFF), "the sea stage ran");
    signal_free(&d);
}

/* Two ship lines a few bins apart below f0, the nearer 0.77 bins from it (600 s record; a
 * sea_lines seed has them so): both are found, and the couplings stay within 4 sigma with a
 * useful sigma. (The sea_lines seed itself, where each line refined alone settled off its
 * frequency, is in tests/python/test_sea_regressions.py.) */
static void test_two_close_lines_below_the_dither_frequency(void) {
    const signal_spec s = line_spec(0.3, 0.05 - 0.77 / 600.0, 9);
    const double w0 = 2.0 * M_PI / 20.0;
    const double *c = kCoupling;
    signal_data d = signal_make(&s);
    const double f2 = 0.05 - 3.9 / 600.0, a2[3] = {0.2, 0.25, 0.3};
    for (size_t m = 0; m < d.n; ++m)
        for (int k = 0; k < 3; ++k)
            d.gyro[3 * m + k] += a2[k] * s.theta0 * w0 * sin(2.0 * M_PI * f2 * d.t[m] + 0.3 * k);
    gyrocal_dither_result sea;
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    CHECK_STATUS(signal_run(&cfg, &d, &sea), GYROCAL_OK);
    const double bound = coupling_bound(1.45e-6, 100.0, 600.0, s.theta0, w0);
    for (int k = 0; k < 3; ++k) {
        CHECK_CLOSE(sea.coupling[k], c[k], 0.0, 4.0 * sea.coupling_std[k], "two close lines: within 4 sigma");
        CHECK(sea.coupling_std[k] < 20.0 * bound, "two close lines: sigma stays useful");
        CHECK(has_line(&sea, k, s.dist_hz, 2e-5) && has_line(&sea, k, f2, 2e-5), "both lines found to 2e-5 Hz");
    }
    signal_free(&d);
}

/* Two strong lines of equal amplitude 1.3 bins apart (600 s record), above f0: on channel 2,
 * whose second line's phase is 1.5 rad from the first's, their periodogram peaks merge and the
 * first line found lands between them (0.0702 Hz). The second, refined alone, walked onto it and
 * was dropped, so the search stopped there: 80" off with a sigma of 5000" (sea_lines seed 31
 * east's vertical gyro, heading lines 1.3 bins apart: 81" with 645"). Now every found line is
 * refined together with it, and both are found. */
static void test_two_strong_lines_whose_peaks_merge(void) {
    const double f1 = 0.0691, f2 = f1 + 1.3 / 600.0;
    const signal_spec s = line_spec(0.6, f1, 9);
    const double w0 = 2.0 * M_PI / 20.0;
    const double *c = kCoupling;
    signal_data d = signal_make(&s);
    for (size_t m = 0; m < d.n; ++m)
        for (int k = 0; k < 3; ++k)
            d.gyro[3 * m + k] += 0.6 * s.theta0 * w0 * sin(2.0 * M_PI * f2 * d.t[m] + 0.7 + 0.4 * k);
    gyrocal_dither_result sea;
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    CHECK_STATUS(signal_run(&cfg, &d, &sea), GYROCAL_OK);
    const double bound = coupling_bound(1.45e-6, 100.0, 600.0, s.theta0, w0);
    for (int k = 0; k < 3; ++k) {
        CHECK(has_line(&sea, k, f1, 1e-4) && has_line(&sea, k, f2, 1e-4), "merged peaks: both lines found");
        CHECK_CLOSE(sea.coupling[k], c[k], 0.0, 4.0 * sea.coupling_std[k], "merged peaks: within 4 sigma");
        CHECK(sea.coupling_std[k] < 2.0 * bound, "merged peaks: sigma near the white-noise bound");
    }
    signal_free(&d);
}

/* A broadband vertical rate omega_v (200 random tones over 0.01-1 Hz plus the earth's
 * vertical rate, none declared): the vertical gyro 2 reads omega_v cos(theta), the horizontal
 * gyro 0, perpendicular to the dither axis, omega_v sin(theta) through the dither tilt. The
 * kinematic column g2 tan(theta) removes it from gyro 0 exactly. */
static void test_kinematic_product_removes_the_tilted_vertical_rate(void) {
    signal_spec s;
    signal_default(&s);
    const double w0 = 2.0 * M_PI / 20.0;
    const double c[3] = {62 * ARCSEC, -1.0002, 35 * ARCSEC};
    for (int k = 0; k < 3; ++k) {
        s.coupling[k] = c[k];
        s.noise[k] = 1.45e-6;
    }
    s.seed = 11;
    signal_data d = signal_make(&s);
    static signal_tones tones;
    signal_tones_make(&tones, 200, 0.01, 100.0, 0.01, 2e-3, 7.0, 12345);
    for (size_t i = 0; i < d.n; ++i) {
        const double wv = signal_tones_at(&tones, d.t[i], 5.7e-5);  /* + the earth's rate */
        const double th = s.theta0 * sin(w0 * d.t[i]);
        d.gyro[3 * i + 0] += wv * sin(th);
        d.gyro[3 * i + 2] += wv * cos(th);
    }
    gyrocal_dither_result plain, sea;
    gyrocal_estimator_config cfg = plain_ls();
    CHECK_STATUS(signal_run(&cfg, &d, &plain), GYROCAL_OK);
    cfg = signal_config(GYROCAL_METHOD_LS);
    CHECK_STATUS(signal_run(&cfg, &d, &sea), GYROCAL_OK);
    const double bound = coupling_bound(1.45e-6, 100.0, 600.0, s.theta0, w0);
    CHECK(fabs(plain.coupling[0] - c[0]) > 5.0 * bound, "the plain fit is hurt by the tilted vertical rate");
    CHECK_CLOSE(sea.coupling[0], c[0], 0.0, 4.0 * sea.coupling_std[0], "gyro 0 within 4 sigma at sea");
    CHECK(sea.coupling_std[0] < 3.0 * bound, "gyro 0: sigma within 3x the white-noise bound");
    CHECK_CLOSE(sea.coupling[0], c[0], 0.0, 4.0 * bound, "gyro 0 within 4x the white-noise bound");
    /* gyro 2 has omega_v at f0 itself and nobody measures it for it: sigma must say so */
    CHECK_CLOSE(sea.coupling[2], c[2], 0.0, 4.0 * sea.coupling_std[2], "gyro 2 within its (large) sigma");
    CHECK(sea.coupling_std[2] > 10.0 * bound, "gyro 2's sigma admits the motion at f0");
    signal_free(&d);
}

static void test_record_past_max_record_s_is_the_plain_fit(void) {
    signal_spec s;
    signal_default(&s);
    for (int k = 0; k < 3; ++k) s.noise[k] = 1e-6;
    s.coupling[1] = -1.0;
    signal_data d = signal_make(&s);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.max_record_s = 300.0;  /* the record has 600 s of whole periods */
    gyrocal_dither_result capped, plain;
    CHECK_STATUS(signal_run(&cfg, &d, &capped), GYROCAL_OK);
    gyrocal_estimator_config pcfg = plain_ls();
    CHECK_STATUS(signal_run(&pcfg, &d, &plain), GYROCAL_OK);
    CHECK(capped.flags & GYROCAL_FLAG_SEA_OFF, "SEA_OFF flagged");
    for (int k = 0; k < 3; ++k) {
        CHECK(capped.coupling[k] == plain.coupling[k], "bitwise the plain fit");
        CHECK(capped.coupling_std[k] == plain.coupling_std[k], "bitwise the plain std");
        CHECK(capped.n_lines[k] == 0, "no lines");
    }
    /* invalid settings are refused with the field's name */
    gyrocal_estimator *e = NULL;
    cfg.max_lines = GYROCAL_MAX_FOUND_LINES + 1;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_create_error(), "max_lines") != NULL, "message names max_lines");
    cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.line_false_alarm = 1.0;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_create_error(), "line_false_alarm") != NULL, "message names line_false_alarm");
    signal_free(&d);
}

/* One channel: no kinematic columns to offer, the line search alone. */
static void test_one_channel_line_search(void) {
    signal_spec s;
    signal_default(&s);
    const double w0 = 2.0 * M_PI / 20.0;
    s.coupling[0] = 62 * ARCSEC;
    s.noise[0] = 1.45e-6;
    s.dist_amp[0] = 3.0 * s.theta0 * w0;
    s.dist_hz = 0.0731;
    s.seed = 5;
    signal_data d = signal_make(&s);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.channels = 1;
    gyrocal_dither_result r;
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    CHECK(r.n_lines[0] >= 1 && fabs(r.lines_hz[0][0] - s.dist_hz) < 1e-5, "the line found on one channel");
    CHECK_CLOSE(r.coupling[0], s.coupling[0], 0.0, 4.0 * r.coupling_std[0], "one channel within 4 sigma");
    CHECK(!(r.flags & GYROCAL_FLAG_SEA_OFF), "the sea stage ran");
    signal_free(&d);
}

/* Two strong lines straddling f0 on one channel (10 Hz, 31 periods, 1e-5 rad/s white noise):
 * 1.2e-2 and 1e-2 rad/s at 0.94 bins below and 0.76 above f0. Refined with the other absent,
 * the first line found either walks into the spacing rule around f0 (phases 2.78, 2.04 rad: no
 * line at all, 7000" off with a sigma of 19000") or settles off its frequency (phases 0, 1.57:
 * its dither-sideband columns fit part of the other line, which was never found, 24700" off
 * with a sigma of 2500"). The line is now tried with its partner, the largest significant peak
 * within 4 bins, and both are found (tests/python/test_sea_line_pair.py; the whole phase grid in
 * bench/line_pair_phases.py). */
static void test_two_lines_straddling_f0_are_found_as_a_pair(void) {
    const double phases[4][2] = {{2.78, 2.04}, {0.0, 1.57}, {0.0, 0.0}, {4.71, 0.79}};
    const double T = 620.0, f0 = 0.05;
    const double f1 = f0 - 0.94 / T, f2 = f0 + 0.76 / T;
    for (int c = 0; c < 4; ++c) {
        signal_spec s;
        signal_default(&s);
        s.fs = 10.0;
        s.duration_s = T;
        s.coupling[0] = kCoupling[0];
        s.noise[0] = 1e-5;
        s.seed = 3 + (unsigned)c;
        signal_data d = signal_make(&s);
        for (size_t m = 0; m < d.n; ++m)
            d.gyro[3 * m] += 1.2e-2 * cos(2.0 * M_PI * f1 * d.t[m] + phases[c][0]) +
                             1.0e-2 * cos(2.0 * M_PI * f2 * d.t[m] + phases[c][1]);
        gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
        cfg.sample_rate_hz = 10.0;
        cfg.settle_s = 0.0;
        cfg.channels = 1;
        gyrocal_dither_result r;
        CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
        CHECK(has_line(&r, 0, f1, 0.01 / T) && has_line(&r, 0, f2, 0.01 / T), "straddling pair: both lines found");
        CHECK_CLOSE(r.coupling[0], s.coupling[0], 0.0, 3.0 * r.coupling_std[0], "straddling pair: within 3 sigma");
        CHECK(r.coupling_std[0] < 20.0 * ARCSEC, "straddling pair: a useful sigma");
        signal_free(&d);
    }
}

int main(void) {
    test_one_channel_line_search();
    test_undeclared_line_is_found_and_removed();
    test_line_close_to_the_dither_frequency_is_found();
    test_two_close_lines_below_the_dither_frequency();
    test_two_strong_lines_whose_peaks_merge();
    test_two_lines_straddling_f0_are_found_as_a_pair();
    test_kinematic_product_removes_the_tilted_vertical_rate();
    test_record_past_max_record_s_is_the_plain_fit();
    return gyrocal_test_finish("test_estimator_sea");
}
