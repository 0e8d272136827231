/* An example navigation loop on libgyrocal's hot path (C99 + pthreads), walked through in
 * docs/integration.md:
 *
 *   1. load a calibration image (here from a file; firmware passes its flash address),
 *   2. create the compensator from it,
 *   3. correct a stream of gyro rates and of angle increments in small blocks, as an IMU
 *      interrupt would deliver them,
 *   4. swap in a new calibration from another thread while the loop keeps correcting, and
 *      check that no corrected sample ever mixes the two (no torn matrix),
 *   5. the platform-INS form: the drift-equivalent correction of torquing commands.
 *
 * Usage: nav_loop CALIBRATION.bin NEW_CALIBRATION.bin   (exit 0 when every check passed)
 * ctest runs it on tests/c/golden/calibration_image_v1.bin and calibration_image_v1_b.bin.
 */
#define _POSIX_C_SOURCE 200809L /* pthreads and sched_yield under -std=c99 */
#include <gyrocal/gyrocal.h>

#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <stdio.h>
#include <string.h>

enum { BLOCK = 8, BLOCKS_PER_PHASE = 2000, SWAP_BLOCKS = 200000 };
static const double DT_S = 0.01; /* 100 Hz IMU */

static int failures = 0;
#define EXPECT(cond, what)                                                  \
    do {                                                                    \
        if (!(cond)) {                                                      \
            fprintf(stderr, "nav_loop: FAILED %s (%s:%d)\n", what, __FILE__, __LINE__); \
            ++failures;                                                     \
        }                                                                   \
    } while (0)

/* --- 1. loading an image ---------------------------------------------------------------- */

/* Reads a whole image file into buf and decodes it. Firmware skips the file and calls
 * gyrocal_calibration_image_read(flash_address, GYROCAL_CALIBRATION_IMAGE_SIZE, cal). */
static int load_image(const char *path, gyrocal_calibration *cal) {
    unsigned char buf[GYROCAL_CALIBRATION_IMAGE_SIZE + 1];
    size_t n;
    gyrocal_status st;
    FILE *f = fopen(path, "rb");
    if (f == NULL) {
        fprintf(stderr, "nav_loop: cannot open %s\n", path);
        return 0;
    }
    n = fread(buf, 1, sizeof buf, f); /* one byte more than an image: a longer file is wrong */
    fclose(f);
    st = gyrocal_calibration_image_read(buf, n, cal);
    if (st != GYROCAL_OK) {
        /* each bad-input class has its own status; the message says what and where */
        fprintf(stderr, "nav_loop: %s: %s (%s)\n", path, gyrocal_create_error(),
                gyrocal_strerror(st));
        return 0;
    }
    return 1;
}

/* Bias NULL when the calibration does not hold one (the dither procedure does not
 * estimate the bias: the nav filter does). */
static const double *bias_of(const gyrocal_calibration *cal) {
    return isnan(cal->bias_rad_s[0]) ? NULL : cal->bias_rad_s;
}

/* --- a synthetic IMU: true platform rate -> what the misaligned gyros measure ------------ */

static void true_rate(long k, double w[3]) {
    const double t = (double)k * DT_S;
    w[0] = 0.02 * sin(0.7 * t) + 7.29e-5;
    w[1] = -0.015 * cos(0.45 * t);
    w[2] = 0.05 * sin(0.12 * t + 0.3);
}

/* omega_meas = M omega + b  (the measurement model of docs/conventions.md) */
static void measure(const gyrocal_calibration *cal, const double w[3], double out[3]) {
    const double *M = cal->forward_model_M;
    const double *b = bias_of(cal);
    int i;
    for (i = 0; i < 3; ++i) {
        out[i] = M[3 * i] * w[0] + M[3 * i + 1] * w[1] + M[3 * i + 2] * w[2] + (b ? b[i] : 0.0);
    }
}

/* --- 3. correcting rates and increments ------------------------------------------------- */

static double correct_stream(gyrocal_compensator *comp, const gyrocal_calibration *cal,
                             int increments) {
    double in[3 * BLOCK], out[3 * BLOCK], truth[3 * BLOCK], worst = 0.0;
    long blk;
    int s, i;
    for (blk = 0; blk < BLOCKS_PER_PHASE; ++blk) {
        for (s = 0; s < BLOCK; ++s) {
            double w[3];
            true_rate(blk * BLOCK + s, w);
            measure(cal, w, in + 3 * s);
            for (i = 0; i < 3; ++i) {
                truth[3 * s + i] = increments ? w[i] * DT_S : w[i];
                if (increments) in[3 * s + i] *= DT_S; /* delta-theta over one sample */
            }
        }
        if (increments) {
            /* out = C (dtheta - b dt) */
            gyrocal_compensator_apply_increment(comp, BLOCK, in, 3, out, 3, DT_S);
        } else {
            /* out = C (omega - b) */
            gyrocal_compensator_apply_rate(comp, BLOCK, in, 3, out, 3);
        }
        for (i = 0; i < 3 * BLOCK; ++i) {
            const double err = fabs(out[i] - truth[i]) / (increments ? DT_S : 1.0);
            if (err > worst) worst = err;
        }
    }
    return worst; /* rad/s */
}

/* --- 4. a new calibration from another thread ------------------------------------------- */

typedef struct swap_job {
    gyrocal_compensator *comp;
    const gyrocal_calibration *next;
    pthread_mutex_t lock;
    long blocks_seen; /* set by the nav loop: the updater waits until it is running */
    int done;
} swap_job;

static void *updater(void *arg) {
    swap_job *job = (swap_job *)arg;
    long seen = 0;
    gyrocal_status st;
    while (seen < 1000) { /* let the loop run a while on the old calibration */
        pthread_mutex_lock(&job->lock);
        seen = job->blocks_seen;
        pthread_mutex_unlock(&job->lock);
        sched_yield();
    }
    /* The applying thread never blocks on this and never sees half of it. */
    st = gyrocal_compensator_update_correction(job->comp, job->next->correction_C,
                                               bias_of(job->next));
    pthread_mutex_lock(&job->lock);
    job->done = (st == GYROCAL_OK) ? 1 : -1;
    pthread_mutex_unlock(&job->lock);
    return NULL;
}

/* Runs the loop while the updater swaps; every corrected row must be bitwise the row of
 * the old or of the new calibration (refs from separate compensators), and once the new
 * one appears the old one never comes back. */
static void swap_while_correcting(gyrocal_compensator *comp, const gyrocal_calibration *a,
                                  const gyrocal_calibration *b) {
    gyrocal_compensator *ref_a = NULL, *ref_b = NULL;
    swap_job job;
    pthread_t th;
    double in[3 * BLOCK], out[3 * BLOCK], out_a[3 * BLOCK], out_b[3 * BLOCK];
    long blk, torn = 0, rows_a = 0, rows_b = 0, back_to_old = 0;
    int s, switched = 0, done = 0;

    gyrocal_compensator_create_from_correction(a->correction_C, bias_of(a), &ref_a);
    gyrocal_compensator_create_from_correction(b->correction_C, bias_of(b), &ref_b);
    EXPECT(ref_a != NULL && ref_b != NULL, "reference compensators");
    if (ref_a == NULL || ref_b == NULL) return;

    job.comp = comp;
    job.next = b;
    pthread_mutex_init(&job.lock, NULL);
    job.blocks_seen = 0;
    job.done = 0;
    EXPECT(pthread_create(&th, NULL, updater, &job) == 0, "updater thread");

    for (blk = 0; blk < SWAP_BLOCKS && !(done && blk > 0 && switched && rows_b > 4000); ++blk) {
        for (s = 0; s < BLOCK; ++s) {
            double w[3];
            true_rate(blk * BLOCK + s, w);
            measure(a, w, in + 3 * s);
        }
        gyrocal_compensator_apply_rate(comp, BLOCK, in, 3, out, 3);
        gyrocal_compensator_apply_rate(ref_a, BLOCK, in, 3, out_a, 3);
        gyrocal_compensator_apply_rate(ref_b, BLOCK, in, 3, out_b, 3);
        for (s = 0; s < BLOCK; ++s) {
            const size_t row = 3 * sizeof(double);
            if (memcmp(out + 3 * s, out_b + 3 * s, row) == 0) {
                switched = 1;
                ++rows_b;
            } else if (memcmp(out + 3 * s, out_a + 3 * s, row) == 0) {
                ++rows_a;
                if (switched) ++back_to_old;
            } else {
                ++torn;
            }
        }
        pthread_mutex_lock(&job.lock);
        job.blocks_seen = blk + 1;
        done = job.done;
        pthread_mutex_unlock(&job.lock);
    }
    pthread_join(th, NULL);
    pthread_mutex_destroy(&job.lock);
    printf("swap: %ld rows on the old calibration, %ld on the new, %ld torn, %ld back to old\n",
           rows_a, rows_b, torn, back_to_old);
    EXPECT(job.done == 1, "update_correction succeeded");
    EXPECT(torn == 0, "no torn (mixed) calibration in any corrected row");
    EXPECT(back_to_old == 0, "the old calibration never comes back");
    EXPECT(rows_a > 0 && rows_b > 0, "both calibrations were applied");
    gyrocal_compensator_destroy(ref_a);
    gyrocal_compensator_destroy(ref_b);
}

/* --- 5. platform INS: drift-equivalent correction of torquing commands ------------------- */

static void platform_form(gyrocal_compensator *comp, const gyrocal_calibration *cal) {
    /* a platform slewing at earth rate plus a small command about each axis, rad/s */
    const double cmd[3 * 2] = {1e-3, 0.0, 7.29e-5, -2e-4, 5e-4, 0.0};
    double eps[3 * 2];
    const double *M = cal->forward_model_M;
    int s, i, j;
    EXPECT(gyrocal_compensator_drift_equivalent(comp, 2, cmd, 3, eps, 3) == GYROCAL_OK,
           "drift_equivalent");
    for (s = 0; s < 2; ++s) {
        printf("platform: command [%+.3e %+.3e %+.3e] rad/s -> drift equivalent "
               "[%+.3e %+.3e %+.3e] rad/s\n",
               cmd[3 * s], cmd[3 * s + 1], cmd[3 * s + 2], eps[3 * s], eps[3 * s + 1],
               eps[3 * s + 2]);
        for (i = 0; i < 3; ++i) {
            double e = 0.0; /* (M - I) cmd */
            for (j = 0; j < 3; ++j) e += (M[3 * i + j] - (i == j ? 1.0 : 0.0)) * cmd[3 * s + j];
            EXPECT(fabs(eps[3 * s + i] - e) <= 1e-15 + 1e-12 * fabs(e), "eps = (M - I) cmd");
        }
    }
}

int main(int argc, char **argv) {
    gyrocal_calibration cal, next;
    gyrocal_compensator *comp = NULL;
    double worst;
    gyrocal_status st;

    if (argc != 3) {
        fprintf(stderr, "usage: %s CALIBRATION.bin NEW_CALIBRATION.bin\n", argv[0]);
        return 2;
    }
    /* 1. */
    if (!load_image(argv[1], &cal) || !load_image(argv[2], &next)) return 1;
    printf("calibration: %s, m_xy %.3f arcsec\n", cal.source,
           cal.misalignment_rad[GYROCAL_M_XY] * 648000.0 / 3.14159265358979323846);

    /* 2. from C (and the bias if the image holds one); _create_from_model would invert M */
    st = gyrocal_compensator_create_from_correction(cal.correction_C, bias_of(&cal), &comp);
    if (st != GYROCAL_OK) {
        fprintf(stderr, "nav_loop: %s\n", gyrocal_create_error());
        return 1;
    }

    /* 3. */
    worst = correct_stream(comp, &cal, 0);
    printf("rates: worst |corrected - true| = %.3g rad/s\n", worst);
    EXPECT(worst < 1e-15, "rates corrected to the true platform rate");
    worst = correct_stream(comp, &cal, 1);
    printf("increments: worst |corrected - true| / dt = %.3g rad/s\n", worst);
    EXPECT(worst < 1e-15, "increments corrected to the true platform increments");

    /* 4. */
    swap_while_correcting(comp, &cal, &next);

    /* 5. with the calibration now in use */
    platform_form(comp, &next);

    gyrocal_compensator_destroy(comp);
    printf("nav_loop: %s\n", failures == 0 ? "all checks passed" : "FAILED");
    return failures == 0 ? 0 : 1;
}
