/* The paper method against its definition (docs/estimators.md, "Method paper"), re-derived
 * here in long double from scipy's Butterworth coefficients (golden/butter_sos.h): mix with
 * cos/sin(w0 tau_m), hold a bad sample's mixed values, transposed-direct-form-II sections from
 * zero state, mean over the read-out window of complete periods after lpf_settle_s,
 * c = 2 w1 / (theta0 w0). The library must agree to ~1e-10 of the channel's full-rate scale;
 * the old check (7e-3 relative to the truth, the filter transient's size) let a one-sample
 * phase error of the reference through (it moves q by w0 dt |c| = 3e-3 |c|). Bad samples on
 * channels 1-2 check the hold of the quadrature lanes on every dispatch path (an AVX2 hold of
 * the low half only passed before). */
#include <math.h>
#include <string.h>

#include "golden/butter_sos.h"
#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static const double ARCSEC = M_PI / 180.0 / 3600.0;

static const butter_case *golden(int order, double fc, double fs) {
    for (size_t i = 0; i < sizeof BUTTER_CASES / sizeof BUTTER_CASES[0]; ++i)
        if (BUTTER_CASES[i].order == order && BUTTER_CASES[i].fs == fs &&
            fabs(BUTTER_CASES[i].fc - fc) <= 1e-15 * fc)
            return &BUTTER_CASES[i];
    return NULL;
}

/* The definition, literally, for the default configuration (settle 20 s, t_d = t_start,
 * order 3, fc = f0/10, lpf_settle_s = 5 / (2 pi fc sin(pi/6))). Returns c and q per channel. */
static int expected(const signal_data *d, double saturation, double c_out[3], double q_out[3]) {
    const double fs = 100.0, T0 = 20.0, theta0 = 5.0 * M_PI / 180.0, fc = 1.0 / T0 / 10.0;
    const butter_case *b = golden(3, fc, fs);
    if (!b) return 0;
    const long double w0 = 2.0L * (long double)M_PI / (long double)T0, dt = 1.0L / (long double)fs;
    const size_t n_s = 2000, N0 = 2000;
    const double lpf_settle_s = 5.0 / (2.0 * M_PI * fc * sin(M_PI / 6.0));
    const size_t settle_samples = (size_t)ceil(lpf_settle_s * fs - 1e-9);
    const size_t M = d->n - n_s, K = M / N0;
    size_t k_e = 0;
    while (k_e * N0 < settle_samples) ++k_e;
    long double z[6][2][2];      /* lane (3 in-phase, 3 quadrature), section, state */
    long double held[6] = {0, 0, 0, 0, 0, 0};
    long double sum[6] = {0, 0, 0, 0, 0, 0};
    memset(z, 0, sizeof z);
    size_t used = 0;
    for (size_t m = 0; m < K * N0; ++m) {
        const double *g = d->gyro + 3 * (n_s + m);
        int bad = !isfinite(d->dither[n_s + m]);
        for (int c = 0; c < 3; ++c)
            bad |= !isfinite(g[c]) || (saturation > 0.0 && fabs(g[c]) >= saturation);
        const long double ph = w0 * (long double)m * dt;
        for (int lane = 0; lane < 6; ++lane) {
            long double x = bad ? held[lane]
                                : (long double)g[lane % 3] * (lane < 3 ? cosl(ph) : sinl(ph));
            held[lane] = x;
            for (int s = 0; s < b->n; ++s) {
                const double *c = b->sos[s];
                const long double y = c[0] * x + z[lane][s][0];
                z[lane][s][0] = c[1] * x - c[4] * y + z[lane][s][1];
                z[lane][s][1] = c[2] * x - c[5] * y;
                x = y;
            }
            if (m >= k_e * N0) sum[lane] += x;
        }
        if (m >= k_e * N0) ++used;
    }
    const long double scale = 2.0L / ((long double)theta0 * w0 * (long double)used);
    for (int c = 0; c < 3; ++c) {
        c_out[c] = (double)(scale * sum[c]);
        q_out[c] = (double)(scale * sum[3 + c]);
    }
    return 1;
}

static void spec(signal_spec *s) {
    signal_default(s);
    s->coupling[0] = -62 * ARCSEC;
    s->coupling[1] = -1.0002;
    s->coupling[2] = 35 * ARCSEC;
    s->quadrature[0] = 5e-4;
    s->quadrature[1] = -2e-3;
    s->quadrature[2] = -3e-4;
    s->bias[2] = 1e-6;
}

/* One run: library vs definition. bad: cells set to `value` at these samples and channels. */
static void check(const char *what, const size_t *rows, const int *cols, int n_bad, double value,
                  double saturation) {
    signal_spec s;
    spec(&s);
    signal_data d = signal_make(&s);
    for (int i = 0; i < n_bad; ++i) d.gyro[3 * rows[i] + cols[i]] = value;
    double c_exp[3], q_exp[3];
    CHECK(expected(&d, saturation, c_exp, q_exp), "golden order-3 coefficients found");
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_PAPER);
    cfg.saturation_rad_s = saturation;
    gyrocal_estimator *e = NULL;
    gyrocal_dither_result r;
    CHECK_STATUS(gyrocal_estimator_create(&cfg, &e), GYROCAL_OK);
    CHECK_STATUS(gyrocal_estimator_push(e, d.n, d.t, 1, d.dither, 1, d.gyro, 3, 1), GYROCAL_OK);
    CHECK_STATUS(gyrocal_estimator_result(e, &r), GYROCAL_OK);
    for (int c = 0; c < 3; ++c) {
        /* The lock-in's rounding is relative to the channel's mixed content, at most the
         * full-rate channel's theta0 w0 / 2 (the library regroups the section arithmetic).
         * 1e-10 of it is 3e7 times below the one-sample phase error. */
        const double tol = 1e-10 * (fabs(s.coupling[c]) + fabs(s.quadrature[c]) + 1e-3);
        CHECK_CLOSE(r.coupling[c], c_exp[c], 0.0, tol, what);
        CHECK_CLOSE(r.quadrature[c], q_exp[c], 0.0, tol, what);
        /* and the definition itself is near the truth (its transient ~7e-3, as documented) */
        CHECK_CLOSE(c_exp[c], s.coupling[c], 0.0, 7e-3 * (fabs(s.coupling[c]) + fabs(s.quadrature[c])) + 2e-6, "definition vs truth");
    }
    gyrocal_estimator_destroy(e);
    signal_free(&d);
}

int main(void) {
    check("clean record", NULL, NULL, 0, 0.0, 0.0);
    {
        /* NaN on channels 1 and 2 (the quadrature lanes in the upper half of an AVX2 pair),
         * one on channel 0, a run of three, inside and before the read-out window */
        const size_t rows[6] = {2000 + 5000, 2000 + 40001, 2000 + 40002, 2000 + 40003, 2000 + 45000, 2000 + 50000};
        const int cols[6] = {1, 2, 2, 1, 0, 2};
        check("non-finite cells held", rows, cols, 6, NAN, 0.0);
        check("saturated cells held", rows, cols, 6, 0.5, 0.1);
    }
    return gyrocal_test_finish("test_paper_exact");
}
