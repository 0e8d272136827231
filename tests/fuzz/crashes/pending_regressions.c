/* Regression tests for the fuzz findings of tests/fuzz/crashes/README.md, ready to move into
 * tests/c/test_bad_input.c once the library is fixed. They FAIL at the commit that added them
 * (11 of 36 checks), which is why they are not in tests/c yet. Build and run by hand:
 *   cc -std=gnu99 -Ilibgyrocal/include -Itests/c tests/fuzz/crashes/pending_regressions.c \
 *      tests/c/testing.c tests/c/signals.c -LBUILD -lgyrocal -lm -Wl,-rpath,BUILD -o pending && ./pending */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static int contains(const char *h, const char *n) { return h && strstr(h, n); }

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

int main(void) {
    test_solver_tiny_std();
    test_compensator_inverse_overflow();
    test_huge_times_are_rejected_or_honoured(); /* last: its third case hangs in push today */
    return gyrocal_test_finish("pending_regressions");
}
