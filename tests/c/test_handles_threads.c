/* The threading contract of the estimator and the solver (gyrocal.h): separate handles may be
 * used from separate threads at the same time, with no hidden shared state. Four threads each
 * run their own ls and paper estimators and their own solver on the same record, concurrently
 * and in chunks of different sizes; every thread's results must equal the one-thread results
 * bitwise. Under scripts/sanitize.sh thread a data race in the library's statics (CPU dispatch,
 * error slots, kernel selection) fails this test. */
#include <gyrocal/gyrocal.h>

#include <pthread.h>
#include <string.h>

#include "signals.h"
#include "testing.h"

enum { NTHREADS = 4, ROUNDS = 2 };

static signal_data data;
static gyrocal_dither_result expected[2];
static gyrocal_calibration expected_cal;

typedef struct outcome {
    int index;
    int ok;
    gyrocal_dither_result result[2];
    gyrocal_calibration cal;
} outcome;

static int estimate(gyrocal_method method, size_t chunk, gyrocal_dither_result *r) {
    gyrocal_estimator_config cfg = signal_config(method);
    gyrocal_estimator *e = NULL;
    if (gyrocal_estimator_create(&cfg, &e) != GYROCAL_OK) return 0;
    int ok = 1;
    for (size_t i = 0; i < data.n && ok; i += chunk) {
        const size_t m = data.n - i < chunk ? data.n - i : chunk;
        ok = gyrocal_estimator_push(e, m, data.t + i, 1, data.dither + i, 1, data.gyro + 3 * i,
                                    3, 1) == GYROCAL_OK;
    }
    ok = ok && gyrocal_estimator_result(e, r) == GYROCAL_OK;
    gyrocal_estimator_destroy(e);
    return ok;
}

static int solve(const gyrocal_dither_result *r, gyrocal_calibration *cal) {
    gyrocal_experiment_def plan[3];
    gyrocal_solver *s = NULL;
    if (gyrocal_plan_paper(plan, 3) != 3 || gyrocal_solver_create(&s) != GYROCAL_OK) return 0;
    /* The one measured record stands in for the east experiment; the other two are the
     * nominal couplings of the paper's plan, so the solve is well posed. */
    const double north[3] = {1.0, 1e-4, -2e-4}, azimuth[3] = {3e-4, -1e-4, 1.0};
    const double sd[3] = {1e-6, 1e-6, 1e-6};
    int ok = gyrocal_solver_add(s, plan[0].dither_axis_g, plan[0].psi_rad, r->coupling,
                                sd) == GYROCAL_OK;
    ok = ok && gyrocal_solver_add(s, plan[1].dither_axis_g, plan[1].psi_rad, north, sd) == GYROCAL_OK;
    ok = ok && gyrocal_solver_add(s, plan[2].dither_axis_g, plan[2].psi_rad, azimuth, sd) == GYROCAL_OK;
    ok = ok && gyrocal_solver_solve(s, cal) == GYROCAL_OK;
    gyrocal_solver_destroy(s);
    return ok;
}

static void *worker(void *arg) {
    outcome *o = (outcome *)arg;
    const size_t chunk = 997 + 1013 * (size_t)o->index; /* each thread its own chunking */
    o->ok = 1;
    for (int round = 0; round < ROUNDS && o->ok; ++round) {
        o->ok = estimate(GYROCAL_METHOD_LS, chunk, &o->result[0]) &&
                estimate(GYROCAL_METHOD_PAPER, chunk + 5, &o->result[1]) &&
                solve(&o->result[0], &o->cal);
    }
    return NULL;
}

int main(void) {
    signal_spec spec;
    signal_default(&spec);
    spec.duration_s = 260.0;
    spec.coupling[0] = -3e-4;
    spec.coupling[1] = -1.0;
    spec.coupling[2] = 1.5e-4;
    spec.noise[0] = spec.noise[1] = spec.noise[2] = 1e-6;
    data = signal_make(&spec);

    CHECK(estimate(GYROCAL_METHOD_LS, data.n, &expected[0]), "one-thread ls");
    CHECK(estimate(GYROCAL_METHOD_PAPER, data.n, &expected[1]), "one-thread paper");
    CHECK(solve(&expected[0], &expected_cal), "one-thread solve");

    pthread_t threads[NTHREADS];
    outcome out[NTHREADS];
    memset(out, 0, sizeof out);
    for (int k = 0; k < NTHREADS; ++k) out[k].index = k;
    for (int k = 0; k < NTHREADS; ++k)
        CHECK(pthread_create(&threads[k], NULL, worker, &out[k]) == 0, "thread started");
    for (int k = 0; k < NTHREADS; ++k) pthread_join(threads[k], NULL);

    for (int k = 0; k < NTHREADS; ++k) {
        CHECK(out[k].ok, "every call in the thread succeeded");
        for (int m = 0; m < 2; ++m) {
            CHECK(memcmp(out[k].result[m].coupling, expected[m].coupling, sizeof expected[m].coupling) == 0,
                  "coupling bitwise equal to the one-thread run (chunking never matters)");
            CHECK(memcmp(out[k].result[m].quadrature, expected[m].quadrature,
                         sizeof expected[m].quadrature) == 0,
                  "quadrature bitwise equal to the one-thread run");
        }
        CHECK(memcmp(out[k].cal.misalignment_rad, expected_cal.misalignment_rad,
                     sizeof expected_cal.misalignment_rad) == 0,
              "solved angles bitwise equal to the one-thread solve");
    }
    /* The ls estimate itself is right (so the comparison above is not of two broken runs). */
    CHECK_CLOSE(expected[0].coupling[0], -3e-4, 0.0, 1e-7, "ls coupling vs the signal's truth");
    signal_free(&data);
    return gyrocal_test_finish("test_handles_threads");
}
