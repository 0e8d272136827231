/* gyrocal_estimator_push() and _result() on a small thread stack: navigation computers run the
 * calibration in real-time threads with fixed stacks, so the result must not need more than
 * the header promises (push: tens of KB; result: about 100 KB at the largest regression, 4 lines with 3
 * sidebands each, 4 harmonics, drift order 2). The thread runs on a buffer painted with a
 * pattern; the bytes overwritten are the stack it used. */
#include <math.h>
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static const double ARCSEC = M_PI / 180.0 / 3600.0;
enum { STACK_BYTES = 1 << 20, PATTERN = 0xA5 };
/* The promise, with room for ASan builds (their frames carry redzones). ThreadSanitizer
 * writes into a thread's stack area itself, so the painted bytes measure nothing there. */
static const size_t STACK_LIMIT = 160 * 1024;
static const size_t PUSH_LIMIT = 48 * 1024;
#if defined(__SANITIZE_THREAD__)
#define STACK_MEASURABLE 0
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define STACK_MEASURABLE 0
#endif
#endif
#ifndef STACK_MEASURABLE
#define STACK_MEASURABLE 1
#endif

typedef struct job {
    gyrocal_estimator *e;
    const signal_data *d; /* set: push it; NULL: ask for the result */
    gyrocal_dither_result r;
    gyrocal_status status;
} job;

static void *call(void *arg) {
    job *j = (job *)arg;
    if (j->d)
        j->status = gyrocal_estimator_push(j->e, j->d->n, j->d->t, 1, j->d->dither, 1, j->d->gyro, 3, 1);
    else
        j->status = gyrocal_estimator_result(j->e, &j->r);
    return NULL;
}

/* Stack bytes the call used, or SIZE_MAX if the thread could not be run. */
static size_t stack_used(job *j) {
    unsigned char *stack = NULL;
    if (posix_memalign((void **)&stack, 4096, STACK_BYTES) != 0) return SIZE_MAX;
    memset(stack, PATTERN, STACK_BYTES);
    pthread_attr_t attr;
    pthread_t thread;
    size_t used = SIZE_MAX;
    if (pthread_attr_init(&attr) == 0 && pthread_attr_setstack(&attr, stack, STACK_BYTES) == 0 &&
        pthread_create(&thread, &attr, call, j) == 0) {
        pthread_join(thread, NULL);
        size_t untouched = 0; /* the stack grows down from stack + STACK_BYTES */
        while (untouched < STACK_BYTES && stack[untouched] == PATTERN) ++untouched;
        used = STACK_BYTES - untouched;
    }
    pthread_attr_destroy(&attr);
    free(stack);
    return used;
}

static void test_largest_regression(gyrocal_method method) {
    gyrocal_estimator_config cfg = signal_config(method);
    cfg.harmonics = 4;
    cfg.drift_order = 2;
    cfg.n_disturbances = GYROCAL_MAX_DISTURBANCES;
    cfg.disturbance_hz[0] = 1.0 / 7.0;
    cfg.disturbance_hz[1] = 1.0 / 8.0;
    cfg.disturbance_hz[2] = 1.0 / 9.0;
    cfg.disturbance_hz[3] = 1.0 / 11.0;
    cfg.disturbance_sidebands = 3;
    signal_spec s;
    signal_default(&s);
    s.duration_s = 20.0 + 600.0;
    s.coupling[0] = 62 * ARCSEC;
    s.coupling[1] = -1.0;
    s.coupling[2] = -20 * ARCSEC;
    for (int c = 0; c < 3; ++c) s.noise[c] = 1e-6;
    signal_data d = signal_make(&s);
    job j;
    memset(&j, 0, sizeof j);
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &j.e), GYROCAL_OK);
    const char *name = method == GYROCAL_METHOD_LS ? "ls" : "paper";
    j.d = &d;
    const size_t pushed = stack_used(&j);
    printf("%s: push used %zu bytes of stack\n", name, pushed);
    CHECK_STATUS(j.status, GYROCAL_OK);
    if (STACK_MEASURABLE) CHECK(pushed <= PUSH_LIMIT, "push stays within the documented stack");
    j.d = NULL;
    const size_t used = stack_used(&j);
    printf("%s: result() used %zu bytes of stack\n", name, used);
    CHECK(used != SIZE_MAX, "the thread ran on the painted stack");
    if (STACK_MEASURABLE) CHECK(used <= STACK_LIMIT, "result() stays within the documented stack");
    CHECK_STATUS(j.status, GYROCAL_OK);
    if (method == GYROCAL_METHOD_LS)
        CHECK_CLOSE(j.r.coupling[0], 62 * ARCSEC, 0.01, 0.0, "and gives the coupling");
    gyrocal_estimator_destroy(j.e);
    signal_free(&d);
}

int main(void) {
    test_largest_regression(GYROCAL_METHOD_LS);
    test_largest_regression(GYROCAL_METHOD_PAPER);
    return gyrocal_test_finish("test_stack_use");
}
