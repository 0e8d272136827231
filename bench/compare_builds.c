/* Push time of two builds of libgyrocal in one process, interleaved (A, B, A, B, ...), so a
 * change can be measured on a shared machine: both builds see the same load. Each library is
 * dlopen()ed with RTLD_LOCAL, so their symbols do not mix; the estimator config struct must
 * be the same in both (gyrocal.h of this tree).
 *
 *   built by bench/CMakeLists.txt (scripts/bench.sh: build/bench/bench/compare_builds), or
 *   cc -O2 -o compare_builds bench/compare_builds.c -Ilibgyrocal/include -ldl -lm
 *   taskset -c 0 ./compare_builds OLD/libgyrocal.so NEW/libgyrocal.so ls|plain|paper LINES [REPS]
 *
 * The record is bench_estimator.c's (1e6 samples, 3 channels, one push call; PUSH_N=N for
 * another length). FLUSH_MB=N
 * writes N MB between pushes so the record comes from memory, as in bench_python.py, where
 * the numpy+scipy pipeline evicts it (this machine's L3 holds the 40 MB record otherwise).
 * Prints per build the minimum and median ns/sample and the ratios A/B (of the minima, and the
 * median of the per-pair ratios). */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "gyrocal/gyrocal.h"

#define MAX_REPS 64

typedef void (*config_init_fn)(gyrocal_estimator_config *);
typedef gyrocal_status (*create_fn)(const gyrocal_estimator_config *, gyrocal_estimator **);
typedef gyrocal_status (*push_fn)(gyrocal_estimator *, size_t, const double *, ptrdiff_t,
                                  const double *, ptrdiff_t, const double *, ptrdiff_t, ptrdiff_t);
typedef void (*reset_fn)(gyrocal_estimator *);

static double now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

static int by_value(const void *a, const void *b) {
    const double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double median(const double *v, int n) {
    double s[MAX_REPS];
    memcpy(s, v, (size_t)n * sizeof *s);
    qsort(s, (size_t)n, sizeof *s, by_value);
    return s[n / 2];
}

static double uniform_pm1(unsigned *state) {
    unsigned x = *state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    *state = x;
    return 2.0 * ((x + 0.5) / 4294967296.0) - 1.0;
}

int main(int argc, char **argv) {
    if (argc < 5) {
        fprintf(stderr, "usage: %s LIB_A LIB_B ls|plain|paper LINES [REPS]\n", argv[0]);
        return 2;
    }
    const char *method = argv[3];
    const int lines = atoi(argv[4]);
    int reps = argc > 5 ? atoi(argv[5]) : 11;
    if (reps < 1) reps = 1;
    if (reps > MAX_REPS) reps = MAX_REPS;
    /* PUSH_N=N: N samples instead of 1e6 (e.g. 40000, 1.6 MB, to see the push in L2). */
    const size_t n = getenv("PUSH_N") ? (size_t)atol(getenv("PUSH_N")) : 1000000;
    const double fs = 100.0, period = 20.0, theta0 = 5.0 * M_PI / 180.0, settle = 20.0, t0 = 1000.0;
    const double coupling[3] = {1.0e-4, -6.0e-5, 2.0e-5}, w0 = 2.0 * M_PI / period;
    double *t = malloc(n * sizeof *t), *dither = malloc(n * sizeof *dither);
    double *gyro = malloc(3 * n * sizeof *gyro);
    unsigned seed = 1;
    for (size_t i = 0; i < n; ++i) {
        t[i] = t0 + (double)i / fs;
        const double tau = t[i] - (t0 + settle), rate = theta0 * w0 * cos(w0 * tau);
        dither[i] = theta0 * sin(w0 * tau) + 2.4e-6 * uniform_pm1(&seed);
        for (int c = 0; c < 3; ++c) {
            double g = coupling[c] * rate + 5e-8 * (c + 1) + 3e-7 * uniform_pm1(&seed);
            g += c == 2 ? 1.0e-3 * sin(2.0 * M_PI * t[i] / 7.0) : 2.0e-6 * sin(2.0 * M_PI * t[i] / 8.0);
            gyro[3 * i + (size_t)c] = g;
        }
    }
    const size_t flush_n = getenv("FLUSH_MB") ? (size_t)(atof(getenv("FLUSH_MB")) * 131072.0) : 0;
    double *flush = flush_n ? calloc(flush_n, sizeof *flush) : NULL;
    double sink = 0.0;

    gyrocal_estimator *est[2];
    push_fn push[2];
    reset_fn reset[2];
    for (int k = 0; k < 2; ++k) {
        void *lib = dlopen(argv[1 + k], RTLD_NOW | RTLD_LOCAL);
        if (!lib) {
            fprintf(stderr, "%s\n", dlerror());
            return 1;
        }
        config_init_fn init;
        create_fn create;
        /* dlsym returns an object pointer; ISO C has no cast to a function pointer, POSIX
         * guarantees the representation, so the bytes are copied. */
        void *sym[4] = {dlsym(lib, "gyrocal_estimator_config_init"), dlsym(lib, "gyrocal_estimator_create"),
                        dlsym(lib, "gyrocal_estimator_push"), dlsym(lib, "gyrocal_estimator_reset")};
        for (int q = 0; q < 4; ++q)
            if (!sym[q]) {
                fprintf(stderr, "%s: %s\n", argv[1 + k], dlerror());
                return 1;
            }
        memcpy(&init, &sym[0], sizeof init);
        memcpy(&create, &sym[1], sizeof create);
        memcpy(&push[k], &sym[2], sizeof push[k]);
        memcpy(&reset[k], &sym[3], sizeof reset[k]);
        gyrocal_estimator_config cfg;
        init(&cfg);
        cfg.sample_rate_hz = fs;
        cfg.channels = 3;
        cfg.dither_amplitude_rad = theta0;
        cfg.dither_period_s = period;
        cfg.settle_s = settle;
        cfg.method = strcmp(method, "paper") == 0 ? GYROCAL_METHOD_PAPER : GYROCAL_METHOD_LS;
        cfg.n_disturbances = lines;
        cfg.disturbance_hz[0] = 1.0 / 7.0;
        cfg.disturbance_hz[1] = 1.0 / 8.0;
        if (strcmp(method, "plain") == 0) {
            cfg.kinematic_regressors = 0;
            cfg.max_lines = 0;
        }
        if (create(&cfg, &est[k]) != GYROCAL_OK) {
            fprintf(stderr, "create failed with %s\n", argv[1 + k]);
            return 1;
        }
    }
    double times[2][MAX_REPS], ratio[MAX_REPS], tmin[2];
    for (int r = -1; r < reps; ++r) /* r = -1: warm-up */
        for (int k = 0; k < 2; ++k) {
            for (size_t z = 0; z < flush_n; ++z) flush[z] += 1.0;
            if (flush_n) sink += flush[flush_n / 2];
            reset[k](est[k]);
            const double start = now_ns();
            if (push[k](est[k], n, t, 1, dither, 1, gyro, 3, 1) != GYROCAL_OK) return 1;
            if (r >= 0) times[k][r] = (now_ns() - start) / (double)n;
        }
    for (int k = 0; k < 2; ++k) {
        tmin[k] = times[k][0];
        for (int r = 1; r < reps; ++r) tmin[k] = times[k][r] < tmin[k] ? times[k][r] : tmin[k];
    }
    for (int r = 0; r < reps; ++r) ratio[r] = times[0][r] / times[1][r];
    printf("%s, %d lines: A %.2f min %.2f median | B %.2f min %.2f median ns/sample | A/B (%.2f) [%.2f]\n",
           method, lines, tmin[0], median(times[0], reps), tmin[1], median(times[1], reps),
           tmin[0] / tmin[1], median(ratio, reps));
    return sink < 0.0;
}
