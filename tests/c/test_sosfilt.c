/* Streaming SOS filter: impulse response of a first-order section against its closed form,
 * magnitude at the cutoff against -3 dB, step response settling to the DC gain, strided and
 * chunked processing equal to one pass, argument checks. */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "gyrocal/gyrocal.h"
#include "testing.h"

static void test_first_order_impulse(void) {
    /* y[n] = b0 x[n] + b1 x[n-1] - a1 y[n-1]: impulse response h[0] = b0,
     * h[n] = (b1 - a1 b0) (-a1)^(n-1) for n >= 1. */
    double sos[6];
    size_t n = 0;
    gyrocal_butter_sos(1, 2.0, 100.0, sos, 1, &n);
    gyrocal_sosfilt *f = NULL;
    CHECK_STATUS(gyrocal_sosfilt_create(sos, 1, &f), GYROCAL_OK);
    double x[64] = {1.0}, y[64];
    CHECK_STATUS(gyrocal_sosfilt_process(f, x, 1, y, 1, 64), GYROCAL_OK);
    const double b0 = sos[0], b1 = sos[1], a1 = sos[4];
    CHECK_CLOSE(y[0], b0, 1e-15, 0.0, "h[0]");
    for (int k = 1; k < 64; ++k)
        CHECK_CLOSE(y[k], (b1 - a1 * b0) * pow(-a1, k - 1), 1e-12, 1e-300, "h[k]");
    gyrocal_sosfilt_destroy(f);
}

static double steady_amplitude(const double *sos, size_t n_sections, double f_hz, double fs) {
    gyrocal_sosfilt *f = NULL;
    gyrocal_sosfilt_create(sos, n_sections, &f);
    /* Project the steady-state output on sin and cos over whole cycles (f_hz divides fs). */
    const int n = 40000, start = 20000;
    double in_phase = 0.0, quadrature = 0.0;
    for (int k = 0; k < n; ++k) {
        const double phase = 2.0 * M_PI * f_hz * k / fs;
        double v = sin(phase);
        gyrocal_sosfilt_process(f, &v, 1, &v, 1, 1);
        if (k >= start) {
            in_phase += v * sin(phase);
            quadrature += v * cos(phase);
        }
    }
    gyrocal_sosfilt_destroy(f);
    return 2.0 * sqrt(in_phase * in_phase + quadrature * quadrature) / (n - start);
}

static void test_cutoff_is_minus_3db(void) {
    for (int order = 1; order <= 8; ++order) {
        double sos[4][6];
        size_t n = 0;
        gyrocal_butter_sos(order, 5.0, 100.0, &sos[0][0], 4, &n);
        /* |H(fc)| = 1/sqrt(2) for every order. Through the prewarped bilinear transform a
         * digital frequency f maps to the analog tan(pi f / fs), so
         * |H(f)| = 1/sqrt(1 + (tan(pi f/fs) / tan(pi fc/fs))^(2N)). */
        CHECK_CLOSE(steady_amplitude(&sos[0][0], n, 5.0, 100.0), 1.0 / sqrt(2.0), 1e-9, 0.0, "|H(fc)|");
        double ratio = tan(M_PI * 10.0 / 100.0) / tan(M_PI * 5.0 / 100.0);
        CHECK_CLOSE(steady_amplitude(&sos[0][0], n, 10.0, 100.0), 1.0 / sqrt(1.0 + pow(ratio, 2 * order)),
                    1e-9, 0.0, "|H(2fc)|");
    }
}

static void test_step_settles_to_one(void) {
    double sos[4][6];
    size_t n = 0;
    gyrocal_butter_sos(3, 1.0, 100.0, &sos[0][0], 4, &n);
    gyrocal_sosfilt *f = NULL;
    gyrocal_sosfilt_create(&sos[0][0], n, &f);
    double v = 0.0;
    for (int k = 0; k < 5000; ++k) {
        v = 1.0;
        gyrocal_sosfilt_process(f, &v, 1, &v, 1, 1);
    }
    CHECK_CLOSE(v, 1.0, 1e-10, 0.0, "step response final value");
    gyrocal_sosfilt_reset(f);
    v = 1.0;
    gyrocal_sosfilt_process(f, &v, 1, &v, 1, 1);
    CHECK_CLOSE(v, sos[0][0], 1e-15, 0.0, "reset restores zero state");
    gyrocal_sosfilt_destroy(f);
}

static void test_strided_and_chunked(void) {
    double sos[4][6];
    size_t n = 0;
    gyrocal_butter_sos(4, 3.0, 100.0, &sos[0][0], 4, &n);
    enum { N = 1000 };
    double x[N], y_one[N], y_chunk[N], strided[2 * N];
    srand(7);
    for (int k = 0; k < N; ++k) x[k] = (double)rand() / RAND_MAX - 0.5;
    gyrocal_sosfilt *a = NULL, *b = NULL;
    gyrocal_sosfilt_create(&sos[0][0], n, &a);
    gyrocal_sosfilt_create(&sos[0][0], n, &b);
    gyrocal_sosfilt_process(a, x, 1, y_one, 1, N);
    for (int k = 0; k < N; ++k) strided[2 * k] = x[k];
    size_t done = 0, chunk = 1;
    while (done < N) {
        size_t m = chunk < N - done ? chunk : N - done;
        gyrocal_sosfilt_process(b, strided + 2 * done, 2, strided + 2 * done, 2, m); /* in place */
        done += m;
        chunk = chunk * 3 + 1;
    }
    for (int k = 0; k < N; ++k) y_chunk[k] = strided[2 * k];
    CHECK(memcmp(y_one, y_chunk, sizeof y_one) == 0, "chunked strided in-place == one pass, bitwise");
    /* Negative stride: filtering the reversed array read backwards equals the forward pass. */
    double reversed[N], y_back[N];
    for (int k = 0; k < N; ++k) reversed[k] = x[N - 1 - k];
    gyrocal_sosfilt_reset(a);
    gyrocal_sosfilt_process(a, reversed + N - 1, -1, y_back, 1, N);
    CHECK(memcmp(y_one, y_back, sizeof y_one) == 0, "negative stride");
    gyrocal_sosfilt_destroy(a);
    gyrocal_sosfilt_destroy(b);
}

static void test_bad_arguments(void) {
    double sos[6] = {1, 0, 0, 1, 0, 0};
    gyrocal_sosfilt *f = (gyrocal_sosfilt *)&sos; /* must be overwritten with NULL */
    CHECK_STATUS(gyrocal_sosfilt_create(NULL, 1, &f), GYROCAL_E_NULL);
    CHECK(f == NULL, "out cleared");
    CHECK_STATUS(gyrocal_sosfilt_create(sos, 0, &f), GYROCAL_E_INVALID_ARG);
    sos[3] = 2.0;
    CHECK_STATUS(gyrocal_sosfilt_create(sos, 1, &f), GYROCAL_E_INVALID_ARG);
    CHECK(strstr(gyrocal_create_error(), "a0") != NULL, "message names a0");
    sos[3] = 1.0;
    sos[1] = NAN;
    CHECK_STATUS(gyrocal_sosfilt_create(sos, 1, &f), GYROCAL_E_INVALID_ARG);
    sos[1] = 0.0;
    CHECK_STATUS(gyrocal_sosfilt_create(sos, 1, &f), GYROCAL_OK);
    double v = 1.0;
    CHECK_STATUS(gyrocal_sosfilt_process(f, NULL, 1, &v, 1, 1), GYROCAL_E_NULL);
    CHECK(strlen(gyrocal_sosfilt_last_error(f)) > 0, "handle message set");
    CHECK_STATUS(gyrocal_sosfilt_process(f, &v, 0, &v, 1, 1), GYROCAL_E_INVALID_ARG);
    CHECK_STATUS(gyrocal_sosfilt_process(NULL, &v, 1, &v, 1, 1), GYROCAL_E_NULL);
    gyrocal_sosfilt_destroy(f);
    gyrocal_sosfilt_destroy(NULL);
    gyrocal_sosfilt_reset(NULL);
}

int main(void) {
    test_first_order_impulse();
    test_cutoff_is_minus_3db();
    test_step_settles_to_one();
    test_strided_and_chunked();
    test_bad_arguments();
    return gyrocal_test_finish("test_sosfilt");
}
