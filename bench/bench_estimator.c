/*
 * Benchmark of gyrocal_estimator_push (SPEC section 9, docs/performance.md).
 *
 * Push throughput in ns per sample for the ls and paper methods, 1 and 3 gyro channels, with 0
 * and 2 disturbance lines (the paper2003 ship lines at 1/7 and 1/8 Hz), on a synthetic record
 * of the paper2003 shape (100 Hz, T0 = 20 s, theta0 = 5 deg, settle 20 s).
 *
 * Baselines, run in the same process and interleaved with every push measurement:
 *  - floor I:  a plain C loop that does the paper pipeline's minimum work: mix each channel
 *              with the reference cos(w0 t) (a one-sample rotation) and run the Butterworth
 *              (order 3 = 2 second-order sections, transposed direct form II) per channel,
 *              accumulating the output. This is what the numpy+scipy pipeline computes.
 *  - floor IQ: the same with the quadrature reference too (2 x channels filtered lanes): the
 *              arithmetic the paper method itself must do.
 *  - read:     a loop that only reads every value once, checks each timestamp against the
 *              grid and sums: the floor of any estimator that looks at every sample (ls).
 * The floors are compiled for AVX2+FMA when the CPU has them (the library's lock-in loop is
 * dispatched the same way), else for the baseline x86-64 ISA.
 *
 * Usage: bench_estimator [--quick] [--reassoc] [--samples N] [--chunk K]
 *                        [--profile ls|paper CHANNELS LINES SECONDS]
 */
#include <gyrocal/gyrocal.h>

#include <math.h>
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "bench_util.h"

/* ---------------------------------------------------------------------------------------- */
/* Timing harness                                                                            */
/* ---------------------------------------------------------------------------------------- */


/* ---------------------------------------------------------------------------------------- */
/* Synthetic record                                                                          */
/* ---------------------------------------------------------------------------------------- */

enum { FS_HZ = 100 };
static const double kPeriod = 20.0;                      /* T0, s */
static const double kTheta0 = 5.0 * M_PI / 180.0;        /* rad */
static const double kSettle = 20.0;                      /* s */
static const double kT0 = 1000.0;                        /* log time of the first sample, s */
static const double kCoupling[3] = {1.0e-4, -6.0e-5, 2.0e-5};
static const double kLines[2] = {1.0 / 7.0, 1.0 / 8.0};  /* Hz: yaw, pitch/roll */

typedef struct {
    size_t n;
    double *t;      /* s */
    double *theta;  /* rad */
    double *gyro3;  /* (n, 3) row-major, rad/s */
    double *gyro1;  /* (n,) channel 0 only */
} record;

static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static double uniform_pm1(void) {
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return (double)((rng_state * 2685821657736338717ull) >> 11) * 0x1.0p-52 - 1.0;
}

static double *alloc_doubles(size_t count) {
    double *p = aligned_alloc(64, ((count * sizeof(double) + 63) / 64) * 64);
    if (!p) {
        fprintf(stderr, "out of memory (%zu doubles)\n", count);
        exit(1);
    }
    return p;
}

static record make_record(size_t n) {
    record r;
    r.n = n;
    r.t = alloc_doubles(n);
    r.theta = alloc_doubles(n);
    r.gyro3 = alloc_doubles(3 * n);
    r.gyro1 = alloc_doubles(n);
    const double dt = 1.0 / FS_HZ, w0 = 2.0 * M_PI / kPeriod;
    for (size_t i = 0; i < n; ++i) {
        const double t = kT0 + (double)i * dt;
        const double tau = t - (kT0 + kSettle);
        const double rate = kTheta0 * w0 * cos(w0 * tau);
        r.t[i] = t;
        r.theta[i] = kTheta0 * sin(w0 * tau) + 2.4e-6 * uniform_pm1(); /* encoder-like noise */
        for (int c = 0; c < 3; ++c) {
            double g = kCoupling[c] * rate + 5e-8 * (c + 1) + 3e-7 * uniform_pm1();
            if (c == 2) g += 1.0e-3 * sin(2.0 * M_PI * kLines[0] * t);  /* yaw rate line */
            else g += 2.0e-6 * sin(2.0 * M_PI * kLines[1] * t);
            r.gyro3[3 * i + c] = g;
        }
        r.gyro1[i] = r.gyro3[3 * i];
    }
    return r;
}

/* ---------------------------------------------------------------------------------------- */
/* The push under test                                                                       */
/* ---------------------------------------------------------------------------------------- */

typedef struct {
    const record *rec;
    gyrocal_estimator *est;
    int channels;
    size_t chunk;  /* samples per push call; 0 = the whole record in one call */
} push_ctx;

static __attribute__((noinline)) double run_push(void *p) {
    push_ctx *c = (push_ctx *)p;
    const record *r = c->rec;
    gyrocal_estimator_reset(c->est);
    const size_t chunk = c->chunk ? c->chunk : r->n;
    const double *g = c->channels == 3 ? r->gyro3 : r->gyro1;
    const ptrdiff_t row = c->channels;
    for (size_t i = 0; i < r->n; i += chunk) {
        const size_t k = r->n - i < chunk ? r->n - i : chunk;
        if (gyrocal_estimator_push(c->est, k, r->t + i, 1, r->theta + i, 1,
                                   g + (ptrdiff_t)i * row, row, 1) != GYROCAL_OK) {
            fprintf(stderr, "push: %s\n", gyrocal_estimator_last_error(c->est));
            exit(1);
        }
    }
    return 0.0;
}

/* ---------------------------------------------------------------------------------------- */
/* Floors                                                                                    */
/* ---------------------------------------------------------------------------------------- */

typedef struct {
    const record *rec;
    int channels;
    double sos[12];  /* two sections [b0 b1 b2 1 a1 a2] */
    double w0dt;
    int reassoc;  /* 1: the floors use the reassociated recurrence (--reassoc) */
    double sink;
} floor_ctx;

/* Mix (in-phase, and quadrature if IQ) + 2-section SOS per lane + output sum, written with
 * explicit 4-wide vectors (GCC/Clang vector extensions; two SSE2 halves in the baseline build)
 * so that the filter state stays in registers whatever the compiler's auto-vectoriser does.
 * Lanes: vector 0 = (g0 g1 g2 0) * cos (or (g0 cos, g0 sin, 0, 0) with one channel), vector 1 =
 * (g0 g1 g2 0) * sin when IQ with three channels. The recurrence is evaluated in scipy's and
 * the library's order, z1 = b1 in - a1 out + z2; REASSOC evaluates z1 = (b1 in + z2) - a1 out
 * instead, which takes one operation off the loop-carried chain (a measurement for
 * docs/performance.md, not a floor the library is held to). */
typedef double v4d __attribute__((vector_size(32)));

static inline __attribute__((always_inline)) double floor_body(const floor_ctx *c, const int NCH,
                                                               const int IQ, const int REASSOC) {
    const int NV = (IQ && NCH == 3) ? 2 : 1;
    const record *r = c->rec;
    const double *g = NCH == 3 ? r->gyro3 : r->gyro1;
    v4d b0[2], b1[2], b2[2], a1[2], a2[2];
    for (int s = 0; s < 2; ++s) {
        const double *q = c->sos + 6 * s;
        b0[s] = (v4d){q[0], q[0], q[0], q[0]};
        b1[s] = (v4d){q[1], q[1], q[1], q[1]};
        b2[s] = (v4d){q[2], q[2], q[2], q[2]};
        a1[s] = (v4d){q[4], q[4], q[4], q[4]};
        a2[s] = (v4d){q[5], q[5], q[5], q[5]};
    }
    const v4d zero = {0.0, 0.0, 0.0, 0.0};
    v4d z1[2][2] = {{zero, zero}, {zero, zero}}, z2[2][2] = {{zero, zero}, {zero, zero}};
    v4d acc[2] = {zero, zero};
    const double sc = cos(c->w0dt), ss = sin(c->w0dt);
    double rc = 1.0, rs = 0.0;
    const size_t n = r->n;
    for (size_t i = 0; i < n; ++i) {
        v4d x[2];
        if (NCH == 3) {
            const double *row = g + 3 * i;
            const v4d v = {row[0], row[1], row[2], 0.0};
            x[0] = v * rc;
            x[1] = v * rs;
        } else {
            const double v = g[i];
            x[0] = IQ ? (v4d){v * rc, v * rs, 0.0, 0.0} : (v4d){v * rc, 0.0, 0.0, 0.0};
            x[1] = zero;
        }
        for (int s = 0; s < 2; ++s)
            for (int k = 0; k < NV; ++k) {
                const v4d in = x[k];
                const v4d out = b0[s] * in + z1[s][k];
                if (REASSOC) z1[s][k] = (b1[s] * in + z2[s][k]) - a1[s] * out;
                else z1[s][k] = b1[s] * in - a1[s] * out + z2[s][k];
                z2[s][k] = b2[s] * in - a2[s] * out;
                x[k] = out;
            }
        for (int k = 0; k < NV; ++k) acc[k] += x[k];
        const double nc = rc * sc - rs * ss;
        rs = rs * sc + rc * ss;
        rc = nc;
    }
    const v4d t = acc[0] + acc[1];
    return t[0] + t[1] + t[2] + t[3];
}

/* Reads t, theta and the gyro values once, checks the time grid, sums (ls's floor). */
static inline __attribute__((always_inline)) double read_body(const floor_ctx *c, const int NCH) {
    const record *r = c->rec;
    const double *g = NCH == 3 ? r->gyro3 : r->gyro1;
    const double dt = 1.0 / FS_HZ, tol = 0.25 * dt, t_first = r->t[0];
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
    size_t bad = 0;
    for (size_t i = 0; i < r->n; ++i) {
        bad += !(fabs(r->t[i] - (t_first + (double)i * dt)) <= tol);
        s0 += r->theta[i];
        s1 += g[i * (size_t)NCH];
        if (NCH == 3) {
            s2 += g[3 * i + 1];
            s3 += g[3 * i + 2];
        }
    }
    return s0 + s1 + s2 + s3 + (double)bad;
}

#define DEFINE_FLOORS(SUFFIX, ATTR)                                                          \
    static __attribute__((noinline)) ATTR double floor_i1_##SUFFIX(const floor_ctx *c, int ra) { \
        return ra ? floor_body(c, 1, 0, 1) : floor_body(c, 1, 0, 0);                         \
    }                                                                                        \
    static __attribute__((noinline)) ATTR double floor_i3_##SUFFIX(const floor_ctx *c, int ra) { \
        return ra ? floor_body(c, 3, 0, 1) : floor_body(c, 3, 0, 0);                         \
    }                                                                                        \
    static __attribute__((noinline)) ATTR double floor_iq1_##SUFFIX(const floor_ctx *c, int ra) { \
        return ra ? floor_body(c, 1, 1, 1) : floor_body(c, 1, 1, 0);                         \
    }                                                                                        \
    static __attribute__((noinline)) ATTR double floor_iq3_##SUFFIX(const floor_ctx *c, int ra) { \
        return ra ? floor_body(c, 3, 1, 1) : floor_body(c, 3, 1, 0);                         \
    }                                                                                        \
    static __attribute__((noinline)) ATTR double read1_##SUFFIX(const floor_ctx *c) {       \
        return read_body(c, 1);                                                              \
    }                                                                                        \
    static __attribute__((noinline)) ATTR double read3_##SUFFIX(const floor_ctx *c) {       \
        return read_body(c, 3);                                                              \
    }

DEFINE_FLOORS(base, )
#if defined(__x86_64__) && defined(__GNUC__)
#define HAVE_AVX2_FLOORS 1
DEFINE_FLOORS(avx2, __attribute__((target("avx2,fma"))))
#else
#define HAVE_AVX2_FLOORS 0
#endif

static int use_avx2 = 0;

static double run_floor_i(void *p) {
    floor_ctx *c = (floor_ctx *)p;
    double v;
#if HAVE_AVX2_FLOORS
    if (use_avx2) v = c->channels == 3 ? floor_i3_avx2(c, c->reassoc) : floor_i1_avx2(c, c->reassoc);
    else
#endif
        v = c->channels == 3 ? floor_i3_base(c, c->reassoc) : floor_i1_base(c, c->reassoc);
    c->sink += v;
    return v;
}

static double run_floor_iq(void *p) {
    floor_ctx *c = (floor_ctx *)p;
    double v;
#if HAVE_AVX2_FLOORS
    if (use_avx2) v = c->channels == 3 ? floor_iq3_avx2(c, c->reassoc) : floor_iq1_avx2(c, c->reassoc);
    else
#endif
        v = c->channels == 3 ? floor_iq3_base(c, c->reassoc) : floor_iq1_base(c, c->reassoc);
    c->sink += v;
    return v;
}

static double run_read(void *p) {
    floor_ctx *c = (floor_ctx *)p;
    double v;
#if HAVE_AVX2_FLOORS
    if (use_avx2) v = c->channels == 3 ? read3_avx2(c) : read1_avx2(c);
    else
#endif
        v = c->channels == 3 ? read3_base(c) : read1_base(c);
    c->sink += v;
    return v;
}

/* ---------------------------------------------------------------------------------------- */

typedef double (*bench_fn)(void *ctx);

#define MAX_REPS 64
#define MAX_FNS 4

/* fns[0] is the candidate; the others are baselines. Interleaved f0, f1, f2, ..., f0, f1, ...
 * tmin[k]: minimum ns/sample of fns[k]; ratio_min[k] = tmin[0] / tmin[k];
 * ratio_med[k] = median over repetitions of t0_r / tk_r. */
static void compare(bench_fn *fns, void **ctxs, int k, int reps, double samples, double *tmin,
                    double *ratio_min, double *ratio_med) {
    double t[MAX_FNS][MAX_REPS], ratio[MAX_REPS];
    for (int j = 0; j < k; ++j) fns[j](ctxs[j]); /* warm-up */
    for (int r = 0; r < reps; ++r)
        for (int j = 0; j < k; ++j) {
            const double t0 = now_ns();
            fns[j](ctxs[j]);
            t[j][r] = (now_ns() - t0) / samples;
        }
    for (int j = 0; j < k; ++j) {
        tmin[j] = t[j][0];
        for (int r = 1; r < reps; ++r)
            if (t[j][r] < tmin[j]) tmin[j] = t[j][r];
    }
    for (int j = 0; j < k; ++j) {
        for (int r = 0; r < reps; ++r) ratio[r] = t[0][r] / t[j][r];
        ratio_min[j] = tmin[0] / tmin[j];
        ratio_med[j] = median(ratio, reps);
    }
}

static gyrocal_estimator *make_estimator(gyrocal_method method, int channels, int lines) {
    gyrocal_estimator_config cfg;
    gyrocal_estimator_config_init(&cfg);
    cfg.sample_rate_hz = FS_HZ;
    cfg.channels = channels;
    cfg.dither_amplitude_rad = kTheta0;
    cfg.dither_period_s = kPeriod;
    cfg.method = method;
    cfg.settle_s = kSettle;
    cfg.n_disturbances = lines;
    for (int i = 0; i < lines; ++i) cfg.disturbance_hz[i] = kLines[i];
    gyrocal_estimator *est = NULL;
    if (gyrocal_estimator_create(&cfg, &est) != GYROCAL_OK) {
        fprintf(stderr, "create: %s\n", gyrocal_create_error());
        exit(1);
    }
    return est;
}

int main(int argc, char **argv) {
    int quick = 0;
    size_t n = 1000000, chunk = 0;
    const char *profile_method = NULL;
    int profile_channels = 3, profile_lines = 0;
    double profile_s = 0.0;
    int reassoc = 0;
    for (int i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "--quick") == 0) {
            quick = 1;
        } else if (strcmp(argv[i], "--reassoc") == 0) {
            reassoc = 1;
        } else if (strcmp(argv[i], "--samples") == 0 && i + 1 < argc) {
            n = (size_t)atof(argv[++i]);
        } else if (strcmp(argv[i], "--chunk") == 0 && i + 1 < argc) {
            chunk = (size_t)atof(argv[++i]);
        } else if (strcmp(argv[i], "--profile") == 0 && i + 4 < argc) {
            profile_method = argv[i + 1];
            profile_channels = atoi(argv[i + 2]);
            profile_lines = atoi(argv[i + 3]);
            profile_s = atof(argv[i + 4]);
            i += 4;
        } else {
            fprintf(stderr,
                    "usage: %s [--quick] [--reassoc] [--samples N] [--chunk K] "
                    "[--profile ls|paper CHANNELS LINES SECONDS]\n",
                    argv[0]);
            return 2;
        }
    }
    if (n < 100000) n = 100000;
    const int cpu = pin_to_one_cpu();
#if HAVE_AVX2_FLOORS
    __builtin_cpu_init();
    use_avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
#endif
    const record rec = make_record(n);

    if (profile_method) {
        const gyrocal_method m =
            strcmp(profile_method, "paper") == 0 ? GYROCAL_METHOD_PAPER : GYROCAL_METHOD_LS;
        push_ctx pc = {&rec, make_estimator(m, profile_channels, profile_lines),
                       profile_channels, chunk};
        const double t_end = now_ns() + profile_s * 1e9;
        long runs = 0;
        while (now_ns() < t_end) {
            run_push(&pc);
            ++runs;
        }
        printf("profile run: %ld pushes of %zu samples, cpu %d\n", runs, n, cpu);
        gyrocal_estimator_destroy(pc.est);
        return 0;
    }

    floor_ctx fc;
    memset(&fc, 0, sizeof fc);
    fc.rec = &rec;
    fc.reassoc = reassoc;
    size_t n_sections = 0;
    if (gyrocal_butter_sos(3, 0.1 / kPeriod, FS_HZ, fc.sos, 2, &n_sections) != GYROCAL_OK ||
        n_sections != 2) {
        fprintf(stderr, "butter_sos failed\n");
        return 1;
    }
    fc.w0dt = 2.0 * M_PI / kPeriod / FS_HZ;

    printf("# bench_estimator: libgyrocal %s, pinned to cpu %d, %zu samples per record "
           "(%s), floors built for %s%s\n",
           gyrocal_version_string(), cpu, n,
           chunk ? "pushed in chunks" : "one push call", use_avx2 ? "AVX2+FMA" : "x86-64 baseline",
           quick ? ", --quick" : "");
    if (chunk) printf("# chunk: %zu samples per push call\n", chunk);
    if (reassoc)
        printf("# --reassoc: the floors evaluate z1 = (b1 in + z2) - a1 out (not scipy's order)\n");
    gyrocal_estimator_config defaults;
    gyrocal_estimator_config_init(&defaults);
    printf("# config: fs 100 Hz, T0 20 s, theta0 5 deg, settle 20 s, lpf order 3 at f0/10; "
           "lines = 1/7 and 1/8 Hz with the library's default %d sidebands, harmonics %d, "
           "taper %d periods, block_s %g s\n",
           defaults.disturbance_sidebands, defaults.harmonics, defaults.taper_periods,
           defaults.block_s);
    printf("# ratio columns: push time / baseline time, (ratio of the minima) [median of the "
           "per-repetition ratios]; 1.00 = at the floor\n\n");
    printf("| method | ch | lines | push ns/sample | floor I ns/sample | push / floor I | "
           "floor IQ ns/sample | push / floor IQ | read ns/sample | push / read | c0 est "
           "(true 1e-4) |\n");
    printf("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
    const int reps = quick ? 5 : 15;
    for (int mi = 0; mi < 2; ++mi) {
        const gyrocal_method method = mi == 0 ? GYROCAL_METHOD_LS : GYROCAL_METHOD_PAPER;
        for (int ci = 0; ci < 2; ++ci) {
            const int channels = ci == 0 ? 1 : 3;
            for (int li = 0; li < 2; ++li) {
                const int lines = li == 0 ? 0 : 2;
                push_ctx pc = {&rec, make_estimator(method, channels, lines), channels, chunk};
                fc.channels = channels;
                bench_fn fns[4] = {run_push, run_floor_i, run_floor_iq, run_read};
                void *ctxs[4] = {&pc, &fc, &fc, &fc};
                double tmin[4], rmin[4], rmed[4];
                compare(fns, ctxs, 4, reps, (double)n, tmin, rmin, rmed);
                gyrocal_dither_result res;
                const gyrocal_status st = gyrocal_estimator_result(pc.est, &res);
                char est_text[32];
                if (st == GYROCAL_OK) snprintf(est_text, sizeof est_text, "%.4g", res.coupling[0]);
                else snprintf(est_text, sizeof est_text, "status %d", (int)st);
                printf("| %s | %d | %d | %.2f | %.2f | (%.2f) [%.2f] | %.2f | (%.2f) [%.2f] | "
                       "%.2f | (%.2f) [%.2f] | %s |\n",
                       mi == 0 ? "ls" : "paper", channels, lines, tmin[0], tmin[1], rmin[1],
                       rmed[1], tmin[2], rmin[2], rmed[2], tmin[3], rmin[3], rmed[3], est_text);
                fflush(stdout);
                gyrocal_estimator_destroy(pc.est);
            }
        }
    }
    if (!(fabs(fc.sink) < INFINITY)) printf("(floor diverged: %g)\n", fc.sink);
    return 0;
}
