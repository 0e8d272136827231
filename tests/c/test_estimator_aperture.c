/* The declared gyro sampling aperture (gyro_aperture_s, gyro_aperture_end_s; docs/estimators.md
 * "Sampling aperture"). The records are built here by integrating the gyro's analytic rate
 * over each sample's interval (a closed form of sin and cos, not the library's response
 * formula), so the truth is independent of the code under test:
 *   - declared, both methods give back the coupling and quadrature the rate was made with;
 *   - undeclared, ls reads the hand-derived biased values: a centred interval scales the
 *     coupling by sin(x)/x, x = pi f0 a, and one ending at the stamp also rotates it by -x;
 *   - a config from the header before the aperture was added is accepted (instantaneous
 *     rates), and the aperture is saved in and loaded from the estimator state. */
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static const double ARCSEC = M_PI / 180.0 / 3600.0;
static const double FS = 100.0, T0 = 20.0, DURATION = 620.0;
static const double THETA0 = 5.0 * M_PI / 180.0;

/* theta = theta0 sin(w t), g_k = c_k dtheta/dt + q_k w theta, each gyro sample the exact mean
 * of g_k over [t + end - a, t + end] (a = 0: the value at t + end). */
static signal_data aperture_record(const double *c, const double *q, double a, double end) {
    signal_data d;
    const double w = 2.0 * M_PI / T0;
    d.n = (size_t)(DURATION * FS + 0.5);
    d.t = (double *)malloc(d.n * sizeof(double));
    d.dither = (double *)malloc(d.n * sizeof(double));
    d.gyro = (double *)malloc(3 * d.n * sizeof(double));
    for (size_t i = 0; i < d.n; ++i) {
        const double t = (double)i / FS;
        const double u1 = t + end, u0 = u1 - a;
        /* means of cos(w s) and sin(w s) over [u0, u1] */
        const double mc = a > 0.0 ? (sin(w * u1) - sin(w * u0)) / (w * a) : cos(w * u1);
        const double ms = a > 0.0 ? (cos(w * u0) - cos(w * u1)) / (w * a) : sin(w * u1);
        d.t[i] = t;
        d.dither[i] = THETA0 * sin(w * t);
        for (int k = 0; k < 3; ++k) d.gyro[3 * i + (size_t)k] = THETA0 * w * (c[k] * mc + q[k] * ms);
    }
    return d;
}

static gyrocal_estimator_config config(gyrocal_method method, int sea, double a, double end) {
    gyrocal_estimator_config cfg = signal_config(method);
    if (!sea) {
        cfg.kinematic_regressors = 0;
        cfg.max_lines = 0;
    }
    cfg.gyro_aperture_s = a;
    cfg.gyro_aperture_end_s = end;
    return cfg;
}

static const double C[3] = {-62 * ARCSEC, -(1.0 + 30e-6), 35 * ARCSEC};
static const double Q[3] = {4e-4, 0.0, -3e-3};

/* ls, plain and at sea: declared, the rate's own c and q; undeclared, the hand-derived
 * values. a = 0.5 s makes x = pi f0 a = 0.0785 (x^2/6 = 1e-3): far above every tolerance. */
static void test_ls(int sea, double a, double end) {
    signal_data d = aperture_record(C, Q, a, end);
    gyrocal_estimator_config cfg = config(GYROCAL_METHOD_LS, sea, a, end);
    gyrocal_dither_result r;
    const double tol = sea ? 1e-8 : 1e-9; /* of the full-rate signal, as test_estimator_analytic */
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    for (int k = 0; k < 3; ++k) {
        CHECK_CLOSE(r.coupling[k], C[k], 0.0, tol, "declared aperture: coupling");
        CHECK_CLOSE(r.quadrature[k], Q[k], 0.0, tol, "declared aperture: quadrature");
    }
    /* Undeclared: rho = c - i q is read as H rho, H = (sin x / x) exp(i 2 x (end/a - 1/2)). */
    cfg = config(GYROCAL_METHOD_LS, sea, 0.0, 0.0);
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    const double x = M_PI * a / T0, gain = x == 0.0 ? 1.0 : sin(x) / x, phi = 2.0 * M_PI * (end - 0.5 * a) / T0;
    for (int k = 0; k < 3; ++k) {
        const double cm = gain * (C[k] * cos(phi) + Q[k] * sin(phi));
        const double qm = gain * (Q[k] * cos(phi) - C[k] * sin(phi));
        CHECK_CLOSE(r.coupling[k], cm, 0.0, tol, "undeclared aperture: hand-derived coupling");
        CHECK_CLOSE(r.quadrature[k], qm, 0.0, tol, "undeclared aperture: hand-derived quadrature");
    }
    if (end == 0.0) {
        /* ending at the stamp: the full-rate channel's scale factor loses 2 x^2 / 3 to first
         * order (x^2/6 from the gain, x^2/2 from the a/2 delay), its quadrature reads c x */
        CHECK_CLOSE(-r.coupling[1] / (1.0 + 30e-6) - 1.0, -2.0 * x * x / 3.0, 0.02, 0.0, "-(2/3) x^2");
        CHECK_CLOSE(r.quadrature[1], C[1] * x, 0.02, 0.0, "delay a/2 into quadrature: c x");
    } else if (end == 0.5 * a) {
        CHECK_CLOSE(-r.coupling[1] / (1.0 + 30e-6) - 1.0, -x * x / 6.0, 0.01, 0.0, "-x^2/6");
    }
    signal_free(&d);
}

/* paper: the lock-in's own read-out error (transient, 2 f0 leakage) is ~1e-3 of the signal,
 * so the truth here is the same lock-in on instantaneous rates: a declared aperture brings
 * the interval-mean record's result onto it to the leakage's aperture difference. */
static void test_paper(double a, double end) {
    signal_data inst = aperture_record(C, Q, 0.0, 0.0), mean = aperture_record(C, Q, a, end);
    gyrocal_estimator_config cfg = config(GYROCAL_METHOD_PAPER, 0, 0.0, 0.0);
    gyrocal_dither_result ri, rm, ru;
    CHECK_STATUS(signal_run(&cfg, &inst, &ri), GYROCAL_OK);
    CHECK_STATUS(signal_run(&cfg, &mean, &ru), GYROCAL_OK);
    cfg = config(GYROCAL_METHOD_PAPER, 0, a, end);
    CHECK_STATUS(signal_run(&cfg, &mean, &rm), GYROCAL_OK);
    const double x = M_PI * a / T0;
    for (int k = 0; k < 3; ++k) {
        const double scale = fabs(C[k]) + fabs(Q[k]);
        CHECK_CLOSE(rm.coupling[k], ri.coupling[k], 0.0, 3e-5 * scale, "paper: declared = instantaneous");
        CHECK_CLOSE(rm.quadrature[k], ri.quadrature[k], 0.0, 3e-5 * scale, "paper: declared = instantaneous");
        CHECK(rm.coupling_std[k] == rm.coupling_std[k], "a std (not NaN)");
    }
    /* and undeclared it is off by what ls shows: the effect is resolved */
    CHECK(fabs(-ru.coupling[1] / ri.coupling[1] + 1.0) > 0.5 * x * x / 6.0, "undeclared paper is biased");
    signal_free(&inst);
    signal_free(&mean);
}

/* A real angle-increment gyro at 100 Hz (a = dt, ending at the stamp) and the simulator's
 * centred interval: the 0.4 ppm systematic of docs/accuracy.md, hand-derived. */
static void test_one_sample_aperture(void) {
    signal_data d = aperture_record(C, Q, 1.0 / FS, 0.5 / FS);
    gyrocal_estimator_config cfg = config(GYROCAL_METHOD_LS, 0, 0.0, 0.0);
    gyrocal_dither_result r;
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    const double x = M_PI / (T0 * FS);
    CHECK_CLOSE(-r.coupling[1] / (1.0 + 30e-6) - 1.0, -x * x / 6.0, 1e-3, 0.0, "-0.41 ppm undeclared");
    CHECK_CLOSE(x * x / 6.0, 0.41e-6, 0.01, 0.0, "the documented number");
    cfg = config(GYROCAL_METHOD_LS, 0, 1.0 / FS, 0.5 / FS);
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    CHECK_CLOSE(r.coupling[1], C[1], 0.0, 1e-12, "declared: below 1e-12");
    signal_free(&d);
}

static void test_validation(void) {
    gyrocal_estimator_config bad;
    gyrocal_estimator *e = NULL;
#define EXPECT_INVALID(stmt, field)                                                  \
    do {                                                                             \
        bad = signal_config(GYROCAL_METHOD_LS);                                      \
        stmt;                                                                        \
        e = (gyrocal_estimator *)&bad;                                               \
        CHECK_STATUS(gyrocal_estimator_create(&bad, &e), GYROCAL_E_INVALID_ARG);     \
        CHECK(e == NULL, "no handle");                                               \
        CHECK(strstr(gyrocal_create_error(), "config." field " ") != NULL, gyrocal_create_error()); \
    } while (0)
    EXPECT_INVALID(bad.gyro_aperture_s = -1e-3, "gyro_aperture_s");
    EXPECT_INVALID(bad.gyro_aperture_s = NAN, "gyro_aperture_s");
    EXPECT_INVALID(bad.gyro_aperture_s = INFINITY, "gyro_aperture_s");
    EXPECT_INVALID(bad.gyro_aperture_s = 5.0 * (1.0 + 1e-12), "gyro_aperture_s"); /* > T0/4 */
    EXPECT_INVALID(bad.gyro_aperture_end_s = NAN, "gyro_aperture_end_s");
    EXPECT_INVALID(bad.gyro_aperture_end_s = -INFINITY, "gyro_aperture_end_s");
    EXPECT_INVALID(bad.gyro_aperture_end_s = -5.01, "gyro_aperture_end_s");
    EXPECT_INVALID(bad.gyro_aperture_end_s = 5.01, "gyro_aperture_end_s");
    /* between the pre-aperture size and the current one: no layout the library knows */
    EXPECT_INVALID(bad.struct_size = offsetof(gyrocal_estimator_config, gyro_aperture_s) + 8, "struct_size");
#undef EXPECT_INVALID
    /* the limits themselves are allowed, and a pure delay (a = 0) */
    bad = signal_config(GYROCAL_METHOD_PAPER);
    bad.gyro_aperture_s = 5.0;
    bad.gyro_aperture_end_s = -5.0;
    CHECK_STATUS(gyrocal_estimator_create(&bad, &e), GYROCAL_OK);
    gyrocal_estimator_destroy(e);
    bad.gyro_aperture_s = 0.0;
    bad.gyro_aperture_end_s = 0.01;
    CHECK_STATUS(gyrocal_estimator_create(&bad, &e), GYROCAL_OK);
    gyrocal_estimator_destroy(e);
}

/* A caller built against the header before the aperture passes the shorter struct: it is
 * accepted, nothing past its struct_size is read (the copy is exactly that long: ASan sees a
 * read beyond it), its priors are kept and the aperture is 0. */
static void test_pre_aperture_config_is_accepted(void) {
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS), back;
    gyrocal_estimator *e = NULL;
    const size_t old_size = offsetof(gyrocal_estimator_config, gyro_aperture_s);
    unsigned char *old = (unsigned char *)malloc(old_size);
    CHECK(old != NULL, "malloc");
    if (!old) return;
    cfg.struct_size = old_size;
    cfg.coupling_prior[1] = -1.0;
    cfg.coupling_prior_std[1] = 1e-3;
    memcpy(old, &cfg, old_size);
    CHECK_STATUS(gyrocal_estimator_create((const gyrocal_estimator_config *)(void *)old, &e), GYROCAL_OK);
    if (e) {
        memset(&back, 0xff, sizeof back);
        CHECK_STATUS(gyrocal_estimator_get_config(e, &back), GYROCAL_OK);
        CHECK(back.struct_size == sizeof back, "get_config gives the current layout");
        CHECK(back.coupling_prior[1] == -1.0 && back.coupling_prior_std[1] == 1e-3, "priors as given");
        CHECK(back.gyro_aperture_s == 0.0 && back.gyro_aperture_end_s == 0.0, "instantaneous rates");
        gyrocal_estimator_destroy(e);
    }
    free(old);
}

/* The aperture is part of the saved state: a loaded handle holds it and resumes bitwise. */
static void test_state_keeps_aperture(void) {
    signal_data d = aperture_record(C, Q, 0.01, 0.005);
    gyrocal_estimator_config cfg = config(GYROCAL_METHOD_LS, 1, 0.01, 0.005), back;
    gyrocal_estimator *e = NULL, *loaded = NULL;
    gyrocal_dither_result r1, r2;
    const size_t half = d.n / 2;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    if (!e) return;
    CHECK_STATUS(gyrocal_estimator_push(e, half, d.t, 1, d.dither, 1, d.gyro, 3, 1), GYROCAL_OK);
    const size_t size = gyrocal_estimator_state_size(e);
    unsigned char *blob = (unsigned char *)malloc(size);
    CHECK(blob != NULL, "malloc");
    if (blob) {
        CHECK_STATUS(gyrocal_estimator_state_save(e, blob, size), GYROCAL_OK);
        CHECK_STATUS(gyrocal_estimator_state_load(blob, size, &loaded), GYROCAL_OK);
    }
    if (loaded) {
        CHECK_STATUS(gyrocal_estimator_get_config(loaded, &back), GYROCAL_OK);
        CHECK(back.gyro_aperture_s == 0.01 && back.gyro_aperture_end_s == 0.005, "aperture loaded");
        const size_t rest = d.n - half;
        CHECK_STATUS(gyrocal_estimator_push(e, rest, d.t + half, 1, d.dither + half, 1, d.gyro + 3 * half, 3, 1),
                     GYROCAL_OK);
        CHECK_STATUS(gyrocal_estimator_push(loaded, rest, d.t + half, 1, d.dither + half, 1, d.gyro + 3 * half, 3, 1),
                     GYROCAL_OK);
        CHECK_STATUS(gyrocal_estimator_result(e, &r1), GYROCAL_OK);
        CHECK_STATUS(gyrocal_estimator_result(loaded, &r2), GYROCAL_OK);
        CHECK(memcmp(r1.coupling, r2.coupling, sizeof r1.coupling) == 0, "bitwise resumption");
        CHECK_CLOSE(r2.coupling[1], C[1], 0.0, 1e-8, "with the aperture applied");
        gyrocal_estimator_destroy(loaded);
    }
    free(blob);
    gyrocal_estimator_destroy(e);
    signal_free(&d);
}

int main(void) {
    test_ls(0, 0.5, 0.25); /* centred */
    test_ls(0, 0.5, 0.0);  /* ending at the stamp */
    test_ls(1, 0.5, 0.0);
    test_ls(0, 0.0, -0.3); /* a pure delay of the gyro */
    test_paper(0.5, 0.0);
    test_paper(0.5, 0.25);
    test_one_sample_aperture();
    test_validation();
    test_pre_aperture_config_is_accepted();
    test_state_keeps_aperture();
    return gyrocal_test_finish("test_estimator_aperture");
}
