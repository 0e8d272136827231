/* Estimators on analytic signals: known coupling and quadrature recovered, bias, drift and a
 * strong off-frequency disturbance rejected, scale factor of a full-rate channel to ppm with a
 * quantised encoder, and a dither frequency off nominal measured. */
#include <math.h>

#include "gyrocal/gyrocal.h"
#include "signals.h"
#include "testing.h"

static const double ARCSEC = M_PI / 180.0 / 3600.0;



/* The plain ls fit (no kinematic regressors, no line search): exact to rounding on
 * noise-free data. sea = 1: the default ls at sea, whose block-centre columns for u cos and
 * u sin (docs/estimators.md) are exact to about 1e-9 of the full-rate signal. */
static void ls_recovers_coupling_quadrature_bias_drift(int sea) {
    signal_spec s;
    signal_default(&s);
    const double c[3] = {-62 * ARCSEC, -1.0002, 35 * ARCSEC};
    const double q[3] = {4e-4, -3e-3, 0.0};
    for (int k = 0; k < 3; ++k) {
        s.coupling[k] = c[k];
        s.quadrature[k] = q[k];
        s.bias[k] = 1e-5 * (k + 1);
        s.drift[k] = 2e-9 * (k - 1);
    }
    signal_data d = signal_make(&s);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    if (!sea) {
        cfg.kinematic_regressors = 0;
        cfg.max_lines = 0;
    }
    gyrocal_dither_result r;
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    for (int k = 0; k < 3; ++k) {
        /* at sea: within 1e-8 of the full-rate signal (|c| ~ 1) */
        CHECK_CLOSE(r.coupling[k], c[k], sea ? 0.0 : 1e-9, sea ? 1e-8 : 0.0, "ls coupling");
        CHECK_CLOSE(r.quadrature[k], q[k], 0.0, sea ? 1e-8 : 1e-9 * fabs(c[k]) + 1e-15, "ls quadrature");
        /* the bias at the record centre: bias + drift * (t_start + T/2) */
        CHECK_CLOSE(r.bias_rad_s[k], s.bias[k] + s.drift[k] * (20.0 + 300.0), sea ? 1e-6 : 1e-9, 1e-15, "ls bias");
        /* Noise-free: the std is only the rounding floor of the quadratic form the streaming
         * noise estimate uses (sqrt(eps) relative to the full-rate signal). */
        CHECK(r.coupling_std[k] < (sea ? 1e-6 : 1e-7) * fabs(c[1]), "noise-free std is at the rounding floor");
    }
    CHECK(r.periods == 30, "30 whole periods");
    CHECK(r.samples_used == 60000, "samples used");
    CHECK(r.flags == 0, "no flags");
    CHECK_CLOSE(r.dither_amplitude_rad, s.theta0, 1e-12, 0.0, "dither amplitude");
    CHECK_CLOSE(r.dither_frequency_hz, 0.05, 1e-12, 0.0, "dither frequency");
    CHECK_CLOSE(r.dither_phase_rad, 0.0, 0.0, 1e-10, "dither phase vs the first used sample");
    signal_free(&d);
}

static void test_paper_recovers_coupling(void) {
    signal_spec s;
    signal_default(&s);
    s.coupling[0] = -62 * ARCSEC;
    s.quadrature[0] = 5e-4;
    s.coupling[1] = -1.0;
    s.coupling[2] = 20 * ARCSEC;
    s.bias[2] = 1e-6;
    signal_data d = signal_make(&s);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_PAPER);
    gyrocal_dither_result r;
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    /* Error budget of the lock-in read-out after lpf_settle_s = 5 / (2 pi fc sin(pi/2N)):
     * the transient decays as exp(-5) ~ 6.7e-3 of the step, and a bias b leaks through the
     * mixer to w0 where the filter passes 1/sqrt(1 + (f0/fc)^6) ~ 1e-3 of it, averaging out
     * over whole periods. Bound: 7e-3 relative plus the leaked bias. */
    for (int k = 0; k < 3; ++k) {
        const double bound = 7e-3 * (fabs(s.coupling[k]) + fabs(s.quadrature[k])) +
                             1e-3 * 2.0 * fabs(s.bias[k]) / (s.theta0 * 2.0 * M_PI / 20.0);
        CHECK_CLOSE(r.coupling[k], s.coupling[k], 0.0, bound, "paper coupling");
        CHECK_CLOSE(r.quadrature[k], s.quadrature[k], 0.0, bound, "paper quadrature");
    }
    CHECK(!(r.flags & GYROCAL_FLAG_NOT_SETTLED), "settled after 600 s");
    signal_free(&d);
}

static void test_ls_rejects_strong_disturbance(void) {
    /* A 7 s line (the paper's ship yaw period) three times the signal on every channel. */
    signal_spec s;
    signal_default(&s);
    const double w = 2.0 * M_PI / 20.0;
    for (int k = 0; k < 3; ++k) {
        s.coupling[k] = (k == 1 ? -1.0 : 62 * ARCSEC);
        s.dist_amp[k] = 3.0 * fabs(s.coupling[k]) * s.theta0 * w;
    }
    s.dist_hz = 1.0 / 7.0;
    signal_data d = signal_make(&s);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.n_disturbances = 1;
    cfg.disturbance_hz[0] = 1.0 / 7.0;
    gyrocal_dither_result r;
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    for (int k = 0; k < 3; ++k) CHECK_CLOSE(r.coupling[k], s.coupling[k], 2e-3, 0.0, "7 s disturbance rejected");
    signal_free(&d);
}

static void test_scale_factor_to_ppm_with_quantised_encoder(void) {
    signal_spec s;
    signal_default(&s);
    s.encoder_lsb = 0.5 * ARCSEC;
    s.coupling[1] = -(1.0 + 100e-6);
    signal_data d = signal_make(&s);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    gyrocal_dither_result r;
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    CHECK_CLOSE(r.coupling[1], s.coupling[1], 0.2e-6, 0.0, "scale factor to 0.2 ppm");
    signal_free(&d);
}

static void test_dither_frequency_off_nominal(void) {
    signal_spec s;
    signal_default(&s);
    s.period_s = 20.0 * 1.002;
    s.coupling[0] = 62 * ARCSEC;
    s.coupling[1] = -1.0;
    signal_data d = signal_make(&s);
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    gyrocal_dither_result r;
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    CHECK_CLOSE(r.dither_frequency_hz, 1.0 / s.period_s, 1e-5, 0.0, "measured frequency");
    CHECK_CLOSE(r.coupling[0], s.coupling[0], 1e-4, 0.0, "coupling with an off-nominal frequency");
    CHECK_CLOSE(r.coupling[1], s.coupling[1], 1e-4, 0.0, "full rate with an off-nominal frequency");
    cfg.frequency_tol = 1e-3;
    CHECK_STATUS(signal_run(&cfg, &d, &r), GYROCAL_OK);
    CHECK(r.flags & GYROCAL_FLAG_FREQUENCY_OFF, "flagged beyond frequency_tol");
    signal_free(&d);
}

static void test_white_noise_std_is_honest(void) {
    /* Scatter of the estimate over seeds vs the reported std (white noise, short records). */
    enum { TRIALS = 60 };
    double sum = 0.0, sum2 = 0.0, std_mean = 0.0;
    for (int trial = 0; trial < TRIALS; ++trial) {
        signal_spec s;
        signal_default(&s);
        s.duration_s = 20.0 + 200.0;
        s.coupling[0] = 62 * ARCSEC;
        s.noise[0] = 1.45e-6;
        s.seed = 1000u + (unsigned)trial;
        signal_data d = signal_make(&s);
        gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
        gyrocal_dither_result r;
        signal_run(&cfg, &d, &r);
        sum += r.coupling[0];
        sum2 += r.coupling[0] * r.coupling[0];
        std_mean += r.coupling_std[0] / TRIALS;
        signal_free(&d);
    }
    const double mean = sum / TRIALS;
    const double scatter = sqrt((sum2 - TRIALS * mean * mean) / (TRIALS - 1));
    /* With 60 trials the empirical std itself scatters by ~9 %: allow 30 %. */
    CHECK_CLOSE(std_mean, scatter, 0.3, 0.0, "reported std vs empirical scatter");
    CHECK_CLOSE(mean, 62 * ARCSEC, 0.0, 4.0 * scatter / sqrt(TRIALS), "unbiased");
}

int main(void) {
    ls_recovers_coupling_quadrature_bias_drift(0);
    ls_recovers_coupling_quadrature_bias_drift(1);
    test_paper_recovers_coupling();
    test_ls_rejects_strong_disturbance();
    test_scale_factor_to_ppm_with_quantised_encoder();
    test_dither_frequency_off_nominal();
    test_white_noise_std_is_honest();
    return gyrocal_test_finish("test_estimator_analytic");
}
