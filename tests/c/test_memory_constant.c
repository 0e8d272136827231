/* No allocation after create (gyrocal.h, SPEC section 3): every call into the heap is counted,
 * and pushing a 20 s + 200 s and a 20 s + 2000 s record through estimators of both methods,
 * asking for results along the way, resetting and pushing again, must allocate nothing at
 * all once the estimator exists. The solver (add, solve, residual) and the compensator
 * (apply, update, get) are held to the same rule.
 *
 * How allocations are counted, without LD_PRELOAD or special link flags:
 *  - plain glibc builds: this executable defines malloc, calloc, realloc, free and the aligned
 *    allocators itself (glibc supports replacing malloc this way; the dynamic linker binds
 *    every library's calls, libstdc++'s operator new included, to the executable's
 *    definitions) and forwards them to glibc's __libc_* entry points;
 *  - sanitizer builds (scripts/sanitize.sh), where the sanitizer runtime owns malloc: the
 *    runtime's allocation hook, __sanitizer_install_malloc_and_free_hooks, counts instead. */
#include <errno.h>
#include <math.h>
#include <stddef.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

#if defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define GYROCAL_TEST_SANITIZER_HOOKS 1
#endif
#endif
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define GYROCAL_TEST_SANITIZER_HOOKS 1
#endif

static volatile long allocations = 0; /* calls that returned (or asked for) memory */

#if defined(GYROCAL_TEST_SANITIZER_HOOKS)

int __sanitizer_install_malloc_and_free_hooks(void (*malloc_hook)(const volatile void *, size_t),
                                              void (*free_hook)(const volatile void *));

static void count_malloc(const volatile void *ptr, size_t size) {
    (void)ptr;
    (void)size;
    __atomic_fetch_add(&allocations, 1, __ATOMIC_RELAXED);
}
static void ignore_free(const volatile void *ptr) { (void)ptr; }

static int install_hooks(void) { return __sanitizer_install_malloc_and_free_hooks(count_malloc, ignore_free) != 0; }

#elif defined(__GLIBC__)

extern void *__libc_malloc(size_t size);
extern void *__libc_calloc(size_t count, size_t size);
extern void *__libc_realloc(void *ptr, size_t size);
extern void *__libc_memalign(size_t alignment, size_t size);
extern void __libc_free(void *ptr);

static void counted(void) { __atomic_fetch_add(&allocations, 1, __ATOMIC_RELAXED); }

void *malloc(size_t size) {
    counted();
    return __libc_malloc(size);
}
void *calloc(size_t count, size_t size) {
    counted();
    return __libc_calloc(count, size);
}
void *realloc(void *ptr, size_t size) {
    counted();
    return __libc_realloc(ptr, size);
}
void free(void *ptr) { __libc_free(ptr); }
void *memalign(size_t alignment, size_t size) {
    counted();
    return __libc_memalign(alignment, size);
}
void *aligned_alloc(size_t alignment, size_t size) {
    counted();
    return __libc_memalign(alignment, size);
}
int posix_memalign(void **out, size_t alignment, size_t size) {
    void *p;
    counted();
    if (alignment < sizeof(void *) || (alignment & (alignment - 1)) != 0) return EINVAL;
    p = __libc_memalign(alignment, size);
    if (p == NULL) return ENOMEM;
    *out = p;
    return 0;
}

static int install_hooks(void) { return 1; }

#else

static int install_hooks(void) { return 0; }

#endif

/* Installs the counter and proves it is the one in use: a malloc from here must count. */
static int install_counter(void) {
    long before;
    void *volatile p;
    if (!install_hooks()) return 0;
    before = allocations;
    p = malloc(16);
    free(p);
    return allocations > before;
}

static const double ARCSEC = M_PI / 180.0 / 3600.0;

static signal_data record(double duration_s) {
    signal_spec s;
    signal_default(&s);
    s.duration_s = duration_s;
    s.coupling[0] = 62 * ARCSEC;
    s.coupling[1] = -1.0001;
    s.coupling[2] = -20 * ARCSEC;
    s.dist_amp[2] = 1e-4;
    s.dist_hz = 1.0 / 7.0;
    for (int c = 0; c < 3; ++c) s.noise[c] = 1.45e-6;
    s.bias[0] = 1e-6;
    s.drift[1] = 1e-10;
    return signal_make(&s);
}

/* Pushes the record in irregular chunks with results in between (and a few bad samples and
 * a rejected time), twice with a reset between; returns the allocations made meanwhile. */
static long stream(gyrocal_estimator *e, signal_data *d, gyrocal_dither_result *r) {
    const long before = allocations;
    for (int pass = 0; pass < 2; ++pass) {
        size_t done = 0, step = 1;
        gyrocal_estimator_reset(e);
        while (done < d->n) {
            size_t m = step < d->n - done ? step : d->n - done;
            gyrocal_estimator_push(e, m, d->t + done, 1, d->dither + done, 1, d->gyro + 3 * done, 3, 1);
            done += m;
            step = (step * 13) % 7919 + 1;
            if (done % 17 == 0) gyrocal_estimator_result(e, r);
        }
        /* A rejected sample (its message is formatted into the handle's fixed buffer). */
        {
            double t_bad = d->t[d->n - 1], th = 0.0, g[3] = {0, 0, 0};
            gyrocal_estimator_push(e, 1, &t_bad, 1, &th, 1, g, 3, 1);
        }
        gyrocal_estimator_result(e, r);
    }
    return allocations - before;
}

static void test_estimators(void) {
    signal_data shortrec = record(20.0 + 200.0), longrec = record(20.0 + 2000.0);
    /* A few bad samples: the skip paths must not allocate either. */
    shortrec.gyro[3 * 7000] = NAN;
    longrec.gyro[3 * 70000] = NAN;
    longrec.dither[150000] = INFINITY;
    for (int method = 0; method < 2; ++method) {
        for (int disturbance = 0; disturbance < 2; ++disturbance) {
            gyrocal_estimator_config cfg;
            gyrocal_estimator_config_init(&cfg);
            cfg.sample_rate_hz = 100.0;
            cfg.dither_amplitude_rad = 5.0 * M_PI / 180.0;
            cfg.dither_period_s = 20.0;
            cfg.method = (gyrocal_method)method;
            cfg.saturation_rad_s = 1.0;
            if (disturbance) {
                cfg.n_disturbances = 1;
                cfg.disturbance_hz[0] = 1.0 / 7.0;
            }
            gyrocal_estimator *a = NULL, *b = NULL;
            gyrocal_dither_result ra, rb;
            const long c0 = allocations;
            CHECK_STATUS(gyrocal_estimator_create(&cfg, &a), GYROCAL_OK);
            const long per_create = allocations - c0;
            CHECK(per_create > 0, "the counter sees the library's own allocations (operator new)");
            const long c1 = allocations;
            CHECK_STATUS(gyrocal_estimator_create(&cfg, &b), GYROCAL_OK);
            CHECK(allocations - c1 == per_create, "create allocates the same whatever comes later");

            const long during_short = stream(a, &shortrec, &ra);
            const long during_long = stream(b, &longrec, &rb);
            char what[96];
            snprintf(what, sizeof what, "%s%s, 20 + 200 s: no allocation after create",
                     method ? "paper" : "ls", disturbance ? " + disturbance" : "");
            CHECK(during_short == 0, what);
            snprintf(what, sizeof what, "%s%s, 20 + 2000 s: no allocation after create",
                     method ? "paper" : "ls", disturbance ? " + disturbance" : "");
            CHECK(during_long == 0, what);
            if (during_short != 0 || during_long != 0)
                fprintf(stderr, "  allocations after create: %ld (200 s), %ld (2000 s)\n", during_short,
                        during_long);
            /* The streams did real work. */
            CHECK(ra.periods == 10 && rb.periods == 100, "whole periods of both records");
            CHECK(isfinite(ra.coupling[0]) && isfinite(rb.coupling[0]), "estimates");
            gyrocal_estimator_destroy(a);
            gyrocal_estimator_destroy(b);
        }
    }
    signal_free(&shortrec);
    signal_free(&longrec);
}

static void test_solver_and_compensator(void) {
    gyrocal_experiment_def plan[3];
    gyrocal_solver *s = NULL;
    gyrocal_compensator *comp = NULL;
    gyrocal_calibration cal;
    const double sd[3] = {1e-6, 1e-6, 1e-6}, c[3][3] = {{-3e-4, -1.0001, 2e-4},
                                                       {1.0002, 1e-4, -2e-4},
                                                       {1e-4, 3e-4, 0.9998}};
    double r[3], in[300], out[300], C[9], M[9], b[3];
    long before;
    size_t i;
    for (i = 0; i < 300; ++i) in[i] = sin(0.1 * (double)i);
    gyrocal_plan_paper(plan, 3);
    CHECK_STATUS(gyrocal_solver_create(&s), GYROCAL_OK);
    before = allocations;
    for (int round = 0; round < 3; ++round) {
        gyrocal_solver_reset(s);
        for (int e = 0; e < 3; ++e) gyrocal_solver_add(s, plan[e].dither_axis_g, plan[e].psi_rad, c[e], sd);
        CHECK_STATUS(gyrocal_solver_solve(s, &cal), GYROCAL_OK);
        gyrocal_solver_residual(s, 2, r);
        gyrocal_solver_add(s, plan[0].dither_axis_g, NAN, c[0], sd); /* rejected, message */
    }
    CHECK(allocations - before == 0, "solver: no allocation after create");

    CHECK_STATUS(gyrocal_compensator_create_from_model(cal.forward_model_M, NULL, &comp), GYROCAL_OK);
    before = allocations;
    for (int round = 0; round < 100; ++round) {
        gyrocal_compensator_apply_rate(comp, 100, in, 3, out, 3);
        gyrocal_compensator_apply_increment(comp, 50, in, 6, out, 6, 0.01);
        gyrocal_compensator_drift_equivalent(comp, 100, in, 3, out, 3);
        gyrocal_compensator_apply1(comp, in, out);
        gyrocal_compensator_update_model(comp, cal.forward_model_M, in);
        gyrocal_compensator_update_correction(comp, cal.correction_C, NULL);
        gyrocal_compensator_get(comp, C, M, b);
        gyrocal_compensator_apply_rate(comp, 1, in, 2, out, 3); /* rejected, message */
    }
    CHECK(allocations - before == 0, "compensator: no allocation after create");
    gyrocal_compensator_destroy(comp);
    gyrocal_solver_destroy(s);
}

int main(void) {
    CHECK(install_counter(), "allocation counter active (glibc or a sanitizer runtime is needed)");
    test_estimators();
    test_solver_and_compensator();
    return gyrocal_test_finish("test_memory_constant");
}
