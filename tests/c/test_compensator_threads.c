/* One thread applies continuously while others update: every output row must be bitwise the
 * result of exactly one published calibration (never a mix), one call must use one
 * calibration throughout, and the applier must pick the updates up. */
#include <gyrocal/gyrocal.h>

#include <pthread.h>
#include <string.h>

#include "testing.h"

enum { NCAL = 3, NROWS = 64, UPDATES = 100000, SECOND_UPDATES = 20000 };

/* Calibrations 0 and 1 are published with update_correction, 2 with update_model. */
static double cal_matrix[NCAL][9];
static double cal_bias[NCAL][3];
static double input[3 * NROWS];
static double expected[NCAL][3 * NROWS];      /* apply_rate, contiguous */
static double expected_inc[NCAL][3 * NROWS];  /* apply_increment, dt = 0.01 */
static double published_C[NCAL][9];           /* C as the library holds it (from get) */

static gyrocal_compensator *comp;

static pthread_mutex_t flag_mutex = PTHREAD_MUTEX_INITIALIZER;
static int stop_flag = 0;
static int failures_seen = 0; /* written by the threads under flag_mutex */

static int stopped(void) {
    int s;
    pthread_mutex_lock(&flag_mutex);
    s = stop_flag;
    pthread_mutex_unlock(&flag_mutex);
    return s;
}

static void report_failure(void) {
    pthread_mutex_lock(&flag_mutex);
    ++failures_seen;
    pthread_mutex_unlock(&flag_mutex);
}

/* Which calibration produced row r of out (stride os), or -1 if none. */
static int which(double (*table)[3 * NROWS], const double *out, ptrdiff_t os, int r) {
    int k;
    for (k = 0; k < NCAL; ++k) {
        if (memcmp(out + r * os, table[k] + 3 * r, 3 * sizeof(double)) == 0) return k;
    }
    return -1;
}

typedef struct applier_stats {
    long calls;
    long seen[NCAL];
    long switches;
    long torn_rows;   /* rows matching no calibration */
    long mixed_calls; /* calls whose rows came from different calibrations */
} applier_stats;

static void *applier(void *arg) {
    applier_stats *st = (applier_stats *)arg;
    double out[5 * NROWS], one[3];
    int last = -1;
    while (!stopped()) {
        int variant = (int)(st->calls % 4), first = -2, r;
        double(*table)[3 * NROWS] = expected;
        ptrdiff_t os = 3;
        if (variant == 0) {
            gyrocal_compensator_apply_rate(comp, NROWS, input, 3, out, 3);
        } else if (variant == 1) {
            os = 5; /* strided path */
            gyrocal_compensator_apply_rate(comp, NROWS, input, 3, out, 5);
        } else if (variant == 2) {
            table = expected_inc;
            gyrocal_compensator_apply_increment(comp, NROWS, input, 3, out, 3, 0.01);
        } else {
            gyrocal_compensator_apply1(comp, input, one);
            memcpy(out, one, sizeof one);
        }
        for (r = 0; r < (variant == 3 ? 1 : NROWS); ++r) {
            int k = which(table, out, os, r);
            if (k < 0) {
                ++st->torn_rows;
            } else if (first == -2) {
                first = k;
            } else if (k != first) {
                ++st->mixed_calls;
                first = k;
            }
        }
        if (first >= 0) {
            ++st->seen[first];
            if (last >= 0 && first != last) ++st->switches;
            last = first;
        }
        ++st->calls;
    }
    return NULL;
}

typedef struct updater_args {
    int count;
    unsigned seed;
} updater_args;

static void *updater(void *arg) {
    const updater_args *a = (const updater_args *)arg;
    unsigned x = a->seed;
    int i;
    for (i = 0; i < a->count; ++i) {
        int k;
        gyrocal_status s;
        x = x * 1664525u + 1013904223u;
        k = a->seed == 1u ? i % NCAL : (int)((x >> 16) % NCAL);
        s = k == 2 ? gyrocal_compensator_update_model(comp, cal_matrix[k], cal_bias[k])
                   : gyrocal_compensator_update_correction(comp, cal_matrix[k], cal_bias[k]);
        if (s != GYROCAL_OK) report_failure();
        if (i % 97 == 0) { /* get() from this thread: always one whole published calibration */
            double C[9], b[3];
            int j, found = 0;
            gyrocal_compensator_get(comp, C, NULL, b);
            for (j = 0; j < NCAL; ++j) {
                if (memcmp(C, published_C[j], sizeof C) == 0 &&
                    memcmp(b, cal_bias[j], sizeof b) == 0) {
                    found = 1;
                }
            }
            if (!found) report_failure();
        }
    }
    return NULL;
}

static void setup(void) {
    int k, i;
    for (k = 0; k < NCAL; ++k) {
        gyrocal_compensator *ref = NULL;
        for (i = 0; i < 9; ++i) {
            cal_matrix[k][i] = (i % 4 == 0 ? 1.0 : 0.0) + 1e-4 * (double)((i * 7 + k * 3) % 11 - 5);
        }
        for (i = 0; i < 3; ++i) cal_bias[k][i] = 1e-5 * (double)(k + 1) * (double)(i - 1);
        if (k == 2) {
            CHECK_STATUS(gyrocal_compensator_create_from_model(cal_matrix[k], cal_bias[k], &ref),
                         GYROCAL_OK);
        } else {
            CHECK_STATUS(
                gyrocal_compensator_create_from_correction(cal_matrix[k], cal_bias[k], &ref),
                GYROCAL_OK);
        }
        gyrocal_compensator_apply_rate(ref, NROWS, input, 3, expected[k], 3);
        gyrocal_compensator_apply_increment(ref, NROWS, input, 3, expected_inc[k], 3, 0.01);
        gyrocal_compensator_get(ref, published_C[k], NULL, NULL);
        gyrocal_compensator_destroy(ref);
    }
    for (k = 0; k < NCAL; ++k) { /* the calibrations must be distinguishable on every row */
        int j;
        for (j = k + 1; j < NCAL; ++j) {
            for (i = 0; i < NROWS; ++i) {
                CHECK(memcmp(expected[k] + 3 * i, expected[j] + 3 * i, 3 * sizeof(double)) != 0,
                      "distinct calibrations give distinct rows");
            }
        }
    }
}

int main(void) {
    pthread_t ta, tu1, tu2;
    applier_stats st;
    updater_args u1 = {UPDATES, 1u}, u2 = {SECOND_UPDATES, 12345u};
    double C[9], out[3 * NROWS];
    int i, k, distinct = 0, final_cal = -1;

    for (i = 0; i < 3 * NROWS; ++i) input[i] = 0.01 * (double)((i * 37) % 101 - 50) + 1e-3;
    setup();
    memset(&st, 0, sizeof st);
    CHECK_STATUS(gyrocal_compensator_create_from_correction(cal_matrix[0], cal_bias[0], &comp),
                 GYROCAL_OK);

    CHECK(pthread_create(&ta, NULL, applier, &st) == 0, "start applier");
    CHECK(pthread_create(&tu1, NULL, updater, &u1) == 0, "start updater 1");
    CHECK(pthread_create(&tu2, NULL, updater, &u2) == 0, "start updater 2");
    pthread_join(tu1, NULL);
    pthread_join(tu2, NULL);
    pthread_mutex_lock(&flag_mutex);
    stop_flag = 1;
    pthread_mutex_unlock(&flag_mutex);
    pthread_join(ta, NULL);

    for (k = 0; k < NCAL; ++k) distinct += st.seen[k] > 0;
    printf("applier: %ld calls, seen %ld/%ld/%ld, %ld switches\n", st.calls, st.seen[0],
           st.seen[1], st.seen[2], st.switches);
    CHECK(failures_seen == 0, "updates succeed and get() returns whole calibrations");
    CHECK(st.torn_rows == 0, "no output row from a torn calibration");
    CHECK(st.mixed_calls == 0, "one call uses one calibration throughout");
    CHECK(st.calls > 0, "the applier ran");
    CHECK(distinct >= 2 && st.switches > 0, "the applier observed updates");

    /* After the updaters are done, the next apply uses the latest published calibration. */
    CHECK_STATUS(gyrocal_compensator_get(comp, C, NULL, NULL), GYROCAL_OK);
    for (k = 0; k < NCAL; ++k) {
        if (memcmp(C, published_C[k], sizeof C) == 0) final_cal = k;
    }
    CHECK(final_cal >= 0, "get returns a published calibration");
    gyrocal_compensator_apply_rate(comp, NROWS, input, 3, out, 3);
    CHECK(final_cal >= 0 && memcmp(out, expected[final_cal], sizeof out) == 0,
          "the applier picks up the latest calibration");
    gyrocal_compensator_destroy(comp);
    return gyrocal_test_finish("test_compensator_threads");
}
