/* Long run: streams >= 1e9 samples (default 1e9 = 115 days at 100 Hz, 500 000 dither
 * periods) through one estimator in chunks of 1e5 from a deterministic, noise-free analytic
 * generator, and measures
 *   - resident memory (VmRSS from /proc/self/status) before the first push, after the
 *     first chunk and result, every 1e8 samples and at the end: after the first chunk it
 *     must not grow at all (64 kB allowance for libc page noise);
 *   - the estimate against the exact coupling of the generator at every checkpoint.
 * It prints a table and exits non-zero if memory grew or the final estimate is off.
 *
 * This is a manual measurement (minutes), not part of CI: run it with scripts/long_run.sh,
 * which builds the library in Release and this program against it (docs/reliability.md).
 *
 * Usage: long_run [--samples N] [--method ls|paper]
 *
 * Signal (fs = 100 Hz, T0 = 20 s, theta0 = 5 deg, settle 20 s): dither theta =
 * theta0 sin(w0 tau); gyro i = c_i dtheta/dt + q_i w0 theta + b_i + d_i t + (channel z) a 7 s
 * disturbance line of 1e-4 rad/s, which the estimator is told about. Every phase is formed
 * from the sample index modulo the (integer) period in samples, so the generator is exactly
 * periodic however long it runs, and the only error left in the estimate is the estimator's
 * own rounding. */
#define _GNU_SOURCE
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "gyrocal/gyrocal.h"

#define CHUNK 100000
#define CHECKPOINT 100000000LL

static const double kFs = 100.0, kT0 = 20.0, kSettle = 20.0;
static const int64_t kPeriodSamples = 2000;  /* kFs * kT0 */
static const int64_t kLineSamples = 700;     /* 7 s disturbance period */
static const double kArcsec = M_PI / 180.0 / 3600.0;

static double truth_c[3], truth_q[3];
static const double kBias[3] = {1e-5, -2e-5, 3e-6};    /* rad/s */
static const double kDrift[3] = {1e-13, 0.0, -2e-13};  /* rad/s per s: 1e-6 rad/s after 1e7 s */
static const double kLineAmp = 1e-4;                   /* rad/s, channel z */

static long vm_rss_kb(void) {
    FILE *f = fopen("/proc/self/status", "r");
    char line[256];
    long kb = -1;
    if (!f) return -1;
    while (fgets(line, sizeof line, f))
        if (strncmp(line, "VmRSS:", 6) == 0) {
            kb = strtol(line + 6, NULL, 10);
            break;
        }
    fclose(f);
    return kb;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* Samples [n0, n0 + n) into t, theta, g (row-major, 3 channels). */
static void generate(int64_t n0, size_t n, double *t, double *theta, double *g, double theta0) {
    const double w0 = 2.0 * M_PI / kT0;
    for (size_t i = 0; i < n; ++i) {
        const int64_t k = n0 + (int64_t)i;
        const double tk = (double)k / kFs;
        const double ph = 2.0 * M_PI * (double)(k % kPeriodSamples) / (double)kPeriodSamples;
        const double pl = 2.0 * M_PI * (double)(k % kLineSamples) / (double)kLineSamples;
        const double s = sin(ph), c = cos(ph);
        const double th = theta0 * s, rate = theta0 * w0 * c;
        t[i] = tk;
        theta[i] = th;
        for (int ch = 0; ch < 3; ++ch)
            g[3 * i + ch] = truth_c[ch] * rate + truth_q[ch] * w0 * th + kBias[ch] + kDrift[ch] * tk;
        g[3 * i + 2] += kLineAmp * sin(pl + 0.3);
    }
}

int main(int argc, char **argv) {
    int64_t total = 1000000000LL;
    gyrocal_method method = GYROCAL_METHOD_LS;
    for (int a = 1; a < argc; ++a) {
        if (strcmp(argv[a], "--samples") == 0 && a + 1 < argc) {
            total = (int64_t)strtod(argv[++a], NULL);
        } else if (strcmp(argv[a], "--method") == 0 && a + 1 < argc) {
            ++a;
            if (strcmp(argv[a], "paper") == 0) method = GYROCAL_METHOD_PAPER;
            else if (strcmp(argv[a], "ls") != 0) {
                fprintf(stderr, "long_run: unknown method %s\n", argv[a]);
                return 2;
            }
        } else {
            fprintf(stderr, "usage: long_run [--samples N] [--method ls|paper]\n");
            return 2;
        }
    }
    if (total < CHUNK) total = CHUNK;
    truth_c[0] = 62.0 * kArcsec;
    truth_c[1] = -1.0001;
    truth_c[2] = -20.0 * kArcsec;
    truth_q[0] = 1e-5;
    truth_q[1] = -2e-5;
    truth_q[2] = 0.0;

    gyrocal_estimator_config cfg;
    gyrocal_estimator_config_init(&cfg);
    cfg.sample_rate_hz = kFs;
    cfg.dither_amplitude_rad = 5.0 * M_PI / 180.0;
    cfg.dither_period_s = kT0;
    cfg.settle_s = kSettle;
    cfg.method = method;
    cfg.n_disturbances = 1;
    cfg.disturbance_hz[0] = 1.0 / 7.0;
    gyrocal_estimator *e = NULL;
    if (gyrocal_estimator_create(&cfg, &e) != GYROCAL_OK) {
        fprintf(stderr, "create: %s\n", gyrocal_create_error());
        return 1;
    }
    double *t = malloc(CHUNK * sizeof *t), *theta = malloc(CHUNK * sizeof *theta);
    double *g = malloc(3 * CHUNK * sizeof *g);
    if (!t || !theta || !g) return 1;
    generate(0, CHUNK, t, theta, g, cfg.dither_amplitude_rad); /* touches every buffer page */

    printf("long run: %s estimator, %lld samples (%.1f days at %g Hz, %lld dither periods), chunks of %d\n",
           method == GYROCAL_METHOD_LS ? "ls" : "paper", (long long)total, (double)total / kFs / 86400.0,
           kFs, (long long)((total - (int64_t)(kSettle * kFs)) / kPeriodSamples), CHUNK);
    printf("truth: coupling %.12g %.12g %.12g (-)\n", truth_c[0], truth_c[1], truth_c[2]);
    printf("%14s %9s %10s %8s %13s %13s %13s %9s\n", "samples", "periods", "VmRSS_kB", "dRSS_kB",
           "err_c_x", "err_c_y", "err_c_z", "elapsed_s");
    const long rss_start = vm_rss_kb();
    long rss_max = rss_start, rss_warm = rss_start;
    const double t_start = now_s();
    printf("%14d %9d %10ld %8d %13s %13s %13s %9.1f\n", 0, 0, rss_start, 0, "-", "-", "-", 0.0);

    gyrocal_dither_result r;
    gyrocal_status st = GYROCAL_OK;
    double worst_err[3] = {0, 0, 0};
    int64_t done = 0;
    while (done < total) {
        const size_t n = (size_t)((total - done) < CHUNK ? (total - done) : CHUNK);
        if (done > 0) generate(done, n, t, theta, g, cfg.dither_amplitude_rad);
        st = gyrocal_estimator_push(e, n, t, 1, theta, 1, g, 3, 1);
        if (st != GYROCAL_OK) {
            fprintf(stderr, "push at sample %lld: %s\n", (long long)done, gyrocal_estimator_last_error(e));
            return 1;
        }
        done += (int64_t)n;
        if (done == CHUNK || done % CHECKPOINT == 0 || done == total) {
            st = gyrocal_estimator_result(e, &r);
            const long rss = vm_rss_kb();
            if (done == CHUNK) rss_warm = rss; /* the first result has touched its stack */
            if (rss > rss_max) rss_max = rss;
            double err[3];
            for (int c = 0; c < 3; ++c) err[c] = r.coupling[c] - truth_c[c];
            printf("%14lld %9lld %10ld %8ld %13.3e %13.3e %13.3e %9.1f\n", (long long)done,
                   (long long)r.periods, rss, rss - rss_start, err[0], err[1], err[2], now_s() - t_start);
            fflush(stdout);
        }
    }
    st = gyrocal_estimator_result(e, &r);
    const long rss_end = vm_rss_kb();
    if (rss_end > rss_max) rss_max = rss_end;

    int ok = 1;
    const int64_t periods = (total - (int64_t)(kSettle * kFs)) / kPeriodSamples;
    if (st != GYROCAL_OK) {
        printf("FAIL: result status %d: %s\n", (int)st, gyrocal_estimator_last_error(e));
        ok = 0;
    }
    if (r.periods != periods) {
        printf("FAIL: %lld periods, expected %lld\n", (long long)r.periods, (long long)periods);
        ok = 0;
    }
    /* Noise-free data: the estimate is exact up to the rounding of the streaming sums; allow
     * 1e-9 of the full-rate scale (|c_y| ~ 1), i.e. 2e-4 arcsec on the small couplings.
     * (paper's lock-in has a deterministic ripple bias of ~1e-3 relative, docs/estimators.md:
     * its bound is 7e-3 of the largest |c| + |q| on the channel.) */
    for (int c = 0; c < 3; ++c) {
        const double err = fabs(r.coupling[c] - truth_c[c]);
        const double tol = method == GYROCAL_METHOD_LS ? 1e-9 : 7e-3 * (fabs(truth_c[c]) + fabs(truth_q[c]));
        worst_err[c] = err;
        if (!(err <= tol)) {
            printf("FAIL: channel %d coupling %.15g, truth %.15g (error %.3g > %.3g)\n", c, r.coupling[c],
                   truth_c[c], err, tol);
            ok = 0;
        }
    }
    /* Constant memory: after the first chunk and result (buffers and the solve's stack
     * touched once) nothing may grow; 64 kB allows for libc/stdio page noise. */
    if (rss_max - rss_warm > 64) {
        printf("FAIL: resident memory grew by %ld kB after the first chunk (%ld kB -> max %ld kB)\n",
               rss_max - rss_warm, rss_warm, rss_max);
        ok = 0;
    }
    const double elapsed = now_s() - t_start;
    printf("end: %lld samples in %.1f s (%.1f ns/sample incl. generator), VmRSS start %ld kB, after the "
           "first chunk %ld kB, max %ld kB, end %ld kB; |coupling error| %.2e %.2e %.2e (%.2e %.2e %.2e arcsec)\n",
           (long long)done, elapsed, 1e9 * elapsed / (double)done, rss_start, rss_warm, rss_max, rss_end,
           worst_err[0], worst_err[1], worst_err[2], worst_err[0] / kArcsec, worst_err[1] / kArcsec,
           worst_err[2] / kArcsec);
    printf("%s\n", ok ? "PASS" : "FAIL");
    gyrocal_estimator_destroy(e);
    free(t);
    free(theta);
    free(g);
    return ok ? 0 : 1;
}
