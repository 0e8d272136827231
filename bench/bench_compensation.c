/*
 * Benchmark of the compensation hot path (SPEC section 9, docs/performance.md).
 *
 *  1. gyrocal_compensator_apply_rate on contiguous blocks of n samples (3 doubles each), in
 *     place and out of place, against memcpy of the same bytes (n * 24) between the same
 *     buffers: in cache (1e3, 1e4 samples) and out of cache (1e6 .. 1e7).
 *  2. gyrocal_compensator_apply1 latency: a loop of independent calls, and a dependent chain
 *     (each call's output is the next call's input), against the same loops with the 3x3
 *     multiply written inline (so the baseline carries the same loop overhead).
 *
 * Every number is measured against its baseline in the same process, interleaved
 * (A, B, A, B, ...), pinned to one CPU. Reported: ns per sample (minimum over repetitions)
 * and the ratio, both as ratio of the minima and as median of the per-pair ratios.
 *
 * Usage: bench_compensation [--quick] [--kernel ISA] [--profile-apply N SECONDS]
 *                           [--profile-apply1 SECONDS]
 *   --kernel ISA  force the contiguous kernels (0 scalar, 1 SSE2, 2 AVX2, 3 AVX-512F; default:
 *                 the library's automatic choice), through the library's internal test hook
 */
#include <gyrocal/gyrocal.h>

#include <math.h>
#include <sched.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>

#include "bench_util.h"
#include "internal/compensator_testing.h"

/* ---------------------------------------------------------------------------------------- */
/* Timing harness                                                                            */
/* ---------------------------------------------------------------------------------------- */


typedef void (*bench_fn)(void *ctx, long iters);

#define MAX_REPS 64

typedef struct {
    double a_min, b_min;   /* ns per unit, minimum over repetitions */
    double ratio_of_min;   /* a_min / b_min */
    double ratio_median;   /* median over repetitions of a_r / b_r */
} pair_stats;

/* Iterations of f that take about target_ns (one untimed warm-up call first). */
static long calibrate(bench_fn f, void *ctx, double target_ns) {
    f(ctx, 1);
    long iters = 1;
    for (;;) {
        const double t0 = now_ns();
        f(ctx, iters);
        const double dt = now_ns() - t0;
        if (dt >= 0.25 * target_ns || iters >= (1L << 40)) {
            const double want = ceil((double)iters * target_ns / (dt > 0.0 ? dt : 1.0));
            return want < 1.0 ? 1 : (long)want;
        }
        iters *= 4;
    }
}

/* A (candidate) and B (baseline), interleaved A, B, A, B, ...; `units` per iteration
 * (samples or calls) converts to ns per unit. */
static pair_stats compare(bench_fn a, void *ca, bench_fn b, void *cb, long iters, int reps,
                          double units) {
    double ta[MAX_REPS], tb[MAX_REPS], ratio[MAX_REPS];
    if (reps > MAX_REPS) reps = MAX_REPS;
    a(ca, iters);  /* warm-up of both, so that neither pays first-touch or cold-cache costs */
    b(cb, iters);
    for (int r = 0; r < reps; ++r) {
        const double t0 = now_ns();
        a(ca, iters);
        const double t1 = now_ns();
        b(cb, iters);
        const double t2 = now_ns();
        ta[r] = (t1 - t0) / ((double)iters * units);
        tb[r] = (t2 - t1) / ((double)iters * units);
        ratio[r] = ta[r] / tb[r];
    }
    pair_stats s;
    s.a_min = ta[0];
    s.b_min = tb[0];
    for (int r = 1; r < reps; ++r) {
        if (ta[r] < s.a_min) s.a_min = ta[r];
        if (tb[r] < s.b_min) s.b_min = tb[r];
    }
    s.ratio_of_min = s.a_min / s.b_min;
    s.ratio_median = median(ratio, reps);
    return s;
}

/* ---------------------------------------------------------------------------------------- */
/* Block throughput: apply_rate vs memcpy                                                    */
/* ---------------------------------------------------------------------------------------- */

typedef struct {
    gyrocal_compensator *comp;
    double *in;
    double *out;
    size_t n;
    int in_place;
} block_ctx;

static __attribute__((noinline)) void run_apply_rate(void *p, long iters) {
    block_ctx *c = (block_ctx *)p;
    double *dst = c->in_place ? c->in : c->out;
    for (long i = 0; i < iters; ++i) {
        if (gyrocal_compensator_apply_rate(c->comp, c->n, c->in, 3, dst, 3) != GYROCAL_OK) {
            fprintf(stderr, "apply_rate: %s\n", gyrocal_compensator_last_error(c->comp));
            exit(1);
        }
    }
}

static __attribute__((noinline)) void run_memcpy(void *p, long iters) {
    block_ctx *c = (block_ctx *)p;
    for (long i = 0; i < iters; ++i) memcpy(c->out, c->in, c->n * 3 * sizeof(double));
}

/* ---------------------------------------------------------------------------------------- */
/* apply1 latency                                                                            */
/* ---------------------------------------------------------------------------------------- */

#define RING 1024 /* samples cycled through by the independent-call loops (24 KiB, in L1) */

typedef struct {
    gyrocal_compensator *comp;
    double C[9];
    double b[3];
    double *in;   /* RING samples */
    double *out;  /* RING samples */
    double sink;
} single_ctx;

static __attribute__((noinline)) void run_apply1_independent(void *p, long iters) {
    single_ctx *c = (single_ctx *)p;
    gyrocal_compensator *comp = c->comp;
    const double *in = c->in;
    double *out = c->out;
    for (long i = 0; i < iters; ++i) {
        const size_t k = 3 * (size_t)(i & (RING - 1));
        gyrocal_compensator_apply1(comp, in + k, out + k);
    }
}

/* The same loop, with out = C (in - b) written inline, in the library's evaluation order. The
 * masked index keeps it a one-sample-at-a-time loop, like the calls above. */
static __attribute__((noinline)) void run_inline_independent(void *p, long iters) {
    single_ctx *c = (single_ctx *)p;
    const double k00 = c->C[0], k01 = c->C[1], k02 = c->C[2], k10 = c->C[3], k11 = c->C[4],
                 k12 = c->C[5], k20 = c->C[6], k21 = c->C[7], k22 = c->C[8];
    const double b0 = c->b[0], b1 = c->b[1], b2 = c->b[2];
    const double *in = c->in;
    double *out = c->out;
    for (long i = 0; i < iters; ++i) {
        const size_t k = 3 * (size_t)(i & (RING - 1));
        const double x = in[k] - b0, y = in[k + 1] - b1, z = in[k + 2] - b2;
        out[k] = k00 * x + k01 * y + k02 * z;
        out[k + 1] = k10 * x + k11 * y + k12 * z;
        out[k + 2] = k20 * x + k21 * y + k22 * z;
    }
}

/* Dependent chain: each call consumes the previous call's output (ping-pong buffers). */
static __attribute__((noinline)) void run_apply1_chain(void *p, long iters) {
    single_ctx *c = (single_ctx *)p;
    gyrocal_compensator *comp = c->comp;
    double u[3] = {c->in[0], c->in[1], c->in[2]}, v[3];
    for (long i = 0; i + 1 < iters; i += 2) {
        gyrocal_compensator_apply1(comp, u, v);
        gyrocal_compensator_apply1(comp, v, u);
    }
    c->sink += u[0] + u[1] + u[2];
}

static __attribute__((noinline)) void run_inline_chain(void *p, long iters) {
    single_ctx *c = (single_ctx *)p;
    const double k00 = c->C[0], k01 = c->C[1], k02 = c->C[2], k10 = c->C[3], k11 = c->C[4],
                 k12 = c->C[5], k20 = c->C[6], k21 = c->C[7], k22 = c->C[8];
    const double b0 = c->b[0], b1 = c->b[1], b2 = c->b[2];
    double u0 = c->in[0], u1 = c->in[1], u2 = c->in[2];
    for (long i = 0; i < iters; ++i) {
        const double x = u0 - b0, y = u1 - b1, z = u2 - b2;
        u0 = k00 * x + k01 * y + k02 * z;
        u1 = k10 * x + k11 * y + k12 * z;
        u2 = k20 * x + k21 * y + k22 * z;
    }
    c->sink += u0 + u1 + u2;
}

/* ---------------------------------------------------------------------------------------- */

static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static double uniform_pm1(void) { /* xorshift64*, uniform in [-1, 1) */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return (double)((rng_state * 2685821657736338717ull) >> 11) * 0x1.0p-52 - 1.0;
}


/* 64-byte aligned (2 MiB aligned and madvise(MADV_HUGEPAGE) when thp) buffer of doubles. */
static double *alloc_buffer(size_t count, int thp) {
    const size_t align = thp ? (size_t)2 << 20 : 64;
    const size_t bytes = ((count * sizeof(double) + align - 1) / align) * align;
    double *p = aligned_alloc(align, bytes);
    if (!p) {
        fprintf(stderr, "out of memory (%zu doubles)\n", count);
        exit(1);
    }
    if (thp) (void)madvise(p, bytes, MADV_HUGEPAGE);
    return p;
}

/* AnonHugePages of this process (KiB), -1 if unknown. */
static long anon_huge_kib(void) {
    FILE *f = fopen("/proc/self/smaps_rollup", "r");
    if (!f) return -1;
    char line[256];
    long kib = -1;
    while (fgets(line, sizeof line, f))
        if (strncmp(line, "AnonHugePages:", 14) == 0) kib = atol(line + 14);
    fclose(f);
    return kib;
}

static double thp_granted_mib = -1.0;

static double time_budget_ns(size_t n) { return n >= 1000000 ? 0.0 : 4e6; }

int main(int argc, char **argv) {
    int quick = 0;
    size_t profile_n = 0;
    double profile_s = 0.0;
    int profile_apply1 = 0;
    int kernel = -1;
    for (int i = 1; i < argc; ++i) {
        if (strcmp(argv[i], "--quick") == 0) {
            quick = 1;
        } else if (strcmp(argv[i], "--kernel") == 0 && i + 1 < argc) {
            kernel = atoi(argv[i + 1]);
            i += 1;
        } else if (strcmp(argv[i], "--profile-apply") == 0 && i + 2 < argc) {
            profile_n = (size_t)atof(argv[i + 1]);
            profile_s = atof(argv[i + 2]);
            i += 2;
        } else if (strcmp(argv[i], "--profile-apply1") == 0 && i + 1 < argc) {
            profile_apply1 = 1;
            profile_s = atof(argv[i + 1]);
            i += 1;
        } else {
            fprintf(stderr,
                    "usage: %s [--quick] [--kernel ISA] [--profile-apply N SECONDS] "
                    "[--profile-apply1 SECONDS]\n",
                    argv[0]);
            return 2;
        }
    }
    const int cpu = pin_to_one_cpu();
    static const char *const kernel_names[] = {"scalar", "SSE2", "AVX2", "AVX-512F"};
    const int kernel_used = gyrocal_internal_compensator_kernel(kernel);
    if (kernel >= 0 && kernel_used != kernel) {
        fprintf(stderr, "--kernel %d: not available in this build or on this CPU\n", kernel);
        return 2;
    }

    /* A forward model with scale errors of +1000..1200 ppm and misalignments of 4-40 arcsec:
     * C = M^-1 then contracts slightly, so the in-place passes and the dependent chain
     * converge to a fixed point instead of growing (no overflow, no subnormals). */
    const double as = M_PI / (180.0 * 3600.0);
    const double M[9] = {1.0012, 20 * as, -12 * as, -8 * as, 1.0010, 30 * as,
                         40 * as, -4 * as, 1.0011};
    const double bias[3] = {4.8e-8, -3.9e-8, 5.8e-8}; /* ~0.01 deg/h, rad/s */
    gyrocal_compensator *comp = NULL;
    if (gyrocal_compensator_create_from_model(M, bias, &comp) != GYROCAL_OK) {
        fprintf(stderr, "create: %s\n", gyrocal_create_error());
        return 1;
    }

    if (profile_n > 0 || profile_apply1) {
        /* For perf record: run one kernel for about profile_s seconds. */
        const size_t n = profile_n > 0 ? profile_n : RING;
        double *in = alloc_buffer(3 * n, 0), *out = alloc_buffer(3 * n, 0);
        for (size_t i = 0; i < 3 * n; ++i) in[i] = 0.01 * uniform_pm1(), out[i] = 0.0;
        block_ctx bc = {comp, in, out, n, 0};
        single_ctx sc;
        memset(&sc, 0, sizeof sc);
        sc.comp = comp;
        sc.in = in;
        sc.out = out;
        const double t_end = now_ns() + profile_s * 1e9;
        long calls = 0;
        while (now_ns() < t_end) {
            if (profile_n > 0) run_apply_rate(&bc, 1);
            else run_apply1_independent(&sc, 1000000);
            ++calls;
        }
        printf("profile run: %ld calls, cpu %d\n", calls, cpu);
        gyrocal_compensator_destroy(comp);
        return 0;
    }

    printf("# bench_compensation: libgyrocal %s, pinned to cpu %d, contiguous kernels %s%s%s\n",
           gyrocal_version_string(), cpu,
           kernel_used >= 0 && kernel_used < 4 ? kernel_names[kernel_used] : "?",
           kernel >= 0 ? " (forced)" : "", quick ? ", --quick" : "");
    printf("# ratio columns: (ratio of the minima) / [median of the per-pair ratios]\n\n");

    /* ---- block throughput ---- */
    static const double sizes_full[] = {1e3, 1e4, 1e5, 1e6, 3e6, 1e7};
    static const double sizes_quick[] = {1e3, 1e4, 1e6};
    const double *sizes = quick ? sizes_quick : sizes_full;
    const int n_sizes = quick ? 3 : 6;
    size_t n_max = 0;
    for (int s = 0; s < n_sizes; ++s)
        if ((size_t)sizes[s] > n_max) n_max = (size_t)sizes[s];

    printf("## apply_rate (contiguous, stride 3) vs memcpy of the same bytes\n\n");
    printf("throughput ratio = memcpy time / apply_rate time (1.00 = as fast as memcpy; SPEC "
           "target >= 0.80). pages: 4 KiB = plain aligned_alloc (what malloc gives); THP = the "
           "same buffers with madvise(MADV_HUGEPAGE), as numpy does for large arrays (sizes >= "
           "1e6 only: smaller blocks are TLB-resident either way)\n\n");
    printf("| samples | MB per buffer | pages | mode | apply_rate ns/sample | memcpy ns/sample | "
           "throughput vs memcpy (min) [median] |\n");
    printf("|---:|---:|---|---|---:|---:|---:|\n");
    for (int thp = 0; thp <= 1; ++thp) {
        double *in = alloc_buffer(3 * n_max, thp);
        double *out = alloc_buffer(3 * n_max, thp);
        for (size_t i = 0; i < 3 * n_max; ++i) {  /* touch every page before timing */
            in[i] = 0.01 * uniform_pm1();
            out[i] = 0.0;
        }
        const long huge_kib = anon_huge_kib();
        for (int s = 0; s < n_sizes; ++s) {
            const size_t n = (size_t)sizes[s];
            if (thp && n < 1000000) continue;
            const int reps = n >= 3000000 ? (quick ? 3 : 11) : (quick ? 5 : 21);
            for (int in_place = 0; in_place <= 1; ++in_place) {
                block_ctx ctx = {comp, in, out, n, in_place};
                const double budget = time_budget_ns(n);
                const long iters = budget > 0.0 ? calibrate(run_apply_rate, &ctx, budget) : 1;
                const pair_stats st =
                    compare(run_apply_rate, &ctx, run_memcpy, &ctx, iters, reps, (double)n);
                printf("| %.0e | %.3g | %s | %s | %.3f | %.3f | (%.2f) [%.2f] |\n", (double)n,
                       (double)n * 24.0 / 1e6, thp ? "THP" : "4 KiB",
                       in_place ? "in place" : "out of place", st.a_min, st.b_min,
                       1.0 / st.ratio_of_min, 1.0 / st.ratio_median);
                fflush(stdout);
            }
        }
        if (thp) {
            thp_granted_mib = (double)huge_kib / 1024.0;
        }
        free(in);
        free(out);
    }
    if (thp_granted_mib >= 0.0)
        printf("\n(huge pages granted to the THP buffers: %.0f MiB, for %.0f MiB of buffers)\n",
               thp_granted_mib, 2.0 * (double)n_max * 24.0 / 1048576.0);

    double *in = alloc_buffer(3 * RING, 0);
    double *out = alloc_buffer(3 * RING, 0);
    for (size_t i = 0; i < 3 * RING; ++i) out[i] = 0.0;

    /* ---- apply1 ---- */
    single_ctx sc;
    memset(&sc, 0, sizeof sc);
    sc.comp = comp;
    sc.in = in;
    sc.out = out;
    if (gyrocal_compensator_get(comp, sc.C, NULL, sc.b) != GYROCAL_OK) return 1;
    for (size_t i = 0; i < 3 * RING; ++i) in[i] = 0.01 * uniform_pm1();
    const int reps1 = quick ? 5 : 21;
    printf("\n## apply1 (one sample per call) vs the same loop with the 3x3 multiply inline\n\n");
    printf("overhead = apply1 time / inline time; SPEC target: apply1 < 20 ns\n\n");
    printf("| loop | apply1 ns/call | inline ns/sample | overhead (min) [median] |\n");
    printf("|---|---:|---:|---:|\n");
    {
        const long iters = calibrate(run_apply1_independent, &sc, 5e6);
        const pair_stats st = compare(run_apply1_independent, &sc, run_inline_independent, &sc,
                                      iters, reps1, 1.0);
        printf("| independent calls (throughput) | %.2f | %.2f | (%.2f) [%.2f] |\n", st.a_min,
               st.b_min, st.ratio_of_min, st.ratio_median);
    }
    {
        const long iters = calibrate(run_apply1_chain, &sc, 5e6) & ~1L;
        const pair_stats st =
            compare(run_apply1_chain, &sc, run_inline_chain, &sc, iters, reps1, 1.0);
        printf("| dependent chain (latency) | %.2f | %.2f | (%.2f) [%.2f] |\n", st.a_min,
               st.b_min, st.ratio_of_min, st.ratio_median);
    }
    if (!(fabs(sc.sink) < INFINITY)) printf("(chain diverged: %g)\n", sc.sink);

    free(in);
    free(out);
    gyrocal_compensator_destroy(comp);
    return 0;
}
