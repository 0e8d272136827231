/* References of the ls estimator at sea (docs/estimators.md, "References") against known
 * couplings: a broadband vertical rate with energy at f0, seen by the vertical gyro and, through
 * its misalignment to the vertical, by a horizontal one. Without the plan's priors the
 * horizontal coupling carries the motion at f0 (its sigma, honestly, 8x the white bound); with them, the vertical gyro's rate is its
 * regressor and the coupling comes back to the white-noise bound. A sea the data resolve
 * leaves the result bitwise as without priors. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "signals.h"
#include "testing.h"

#define ARCSEC (M_PI / 648000.0)

/* White-noise bound of the in-phase coupling over T seconds at fs (test_estimator_sea.c). */
static double coupling_bound(double sigma, double fs, double T, double theta0, double w0) {
    return sqrt(2.0 / (fs * T)) * sigma / (theta0 * w0);
}

/* Pitch dither: gyro 0 horizontal (coupling 62"), gyro 1 on the dither axis, gyro 2 vertical
 * (35"). The priors the plan gives them: 0, -1, 0, each +- 1e-3. */
static const double kCoupling[3] = {62 * ARCSEC, -1.0002, 35 * ARCSEC};
static const double kPrior[3] = {0.0, -1.0, 0.0};

static void with_priors(gyrocal_estimator_config *cfg) {
    for (int k = 0; k < 3; ++k) {
        cfg->coupling_prior[k] = kPrior[k];
        cfg->coupling_prior_std[k] = 1e-3;
    }
}

static void test_vertical_rate_at_f0_reaches_the_horizontal_gyro_through_its_misalignment(void) {
    signal_spec s;
    signal_default(&s);
    const double w0 = 2.0 * M_PI / 20.0, m_0z = 58 * ARCSEC;
    for (int k = 0; k < 3; ++k) {
        s.coupling[k] = kCoupling[k];
        s.noise[k] = 1.45e-6;
    }
    s.seed = 21;
    signal_data d = signal_make(&s);
    /* a continuous spectrum of 300 tones over 0.02-0.4 Hz, dither band included */
    static signal_tones tones;
    signal_tones_make(&tones, 300, 0.02, 20.0, 0.005, 2e-4, 11.0, 777);
    for (size_t i = 0; i < d.n; ++i) {
        const double wv = signal_tones_at(&tones, d.t[i], 0.0);
        const double th = s.theta0 * sin(w0 * d.t[i]);
        d.gyro[3 * i + 0] += wv * sin(th) + m_0z * wv * cos(th);
        d.gyro[3 * i + 2] += wv * cos(th);
    }
    const double bound = coupling_bound(1.45e-6, 100.0, 600.0, s.theta0, w0);
    gyrocal_dither_result none, refs;
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    CHECK_STATUS(signal_run(&cfg, &d, &none), GYROCAL_OK);
    with_priors(&cfg);
    CHECK_STATUS(signal_run(&cfg, &d, &refs), GYROCAL_OK);
    /* the motion at f0 is variance nothing in the channel resolves: sigma says so */
    CHECK(none.coupling_std[0] > 5.0 * bound, "without priors gyro 0's sigma is > 5x the white bound");
    CHECK_CLOSE(none.coupling[0], kCoupling[0], 0.0, 4.0 * none.coupling_std[0], "... and covers its error");
    /* left: m_0z times gyro 2's coupling (0.01"), and sigma holds m_0z times the prior */
    CHECK_CLOSE(refs.coupling[0], kCoupling[0], 0.0, 4.0 * bound, "with priors gyro 0 within 4x the white bound");
    CHECK(refs.coupling_std[0] < 2.0 * bound, "gyro 0's sigma within 2x the white bound");
    CHECK(refs.coupling_std[0] > 0.8 * hypot(bound, m_0z * 1e-3), "gyro 0's sigma holds the prior's share");
    /* the vertical gyro lends its rate; its own result is what the data allow, unchanged */
    CHECK(refs.coupling[2] == none.coupling[2] && refs.coupling_std[2] == none.coupling_std[2],
          "gyro 2 (the reference) keeps its own fit bitwise");
    CHECK(refs.coupling_std[2] > 1e-3, "gyro 2's sigma is wider than its prior (so it lends)");
    CHECK(!(refs.flags & GYROCAL_FLAG_SEA_OFF), "the sea stage ran");
    signal_free(&d);
}

static void test_a_resolved_sea_is_bitwise_the_same_with_priors(void) {
    signal_spec s;
    signal_default(&s);
    const double w0 = 2.0 * M_PI / 20.0;
    for (int k = 0; k < 3; ++k) {
        s.coupling[k] = kCoupling[k];
        s.noise[k] = 1.45e-6;
        s.dist_amp[k] = 3.0 * s.theta0 * w0;
    }
    s.dist_hz = 0.0731;
    s.seed = 4;
    signal_data d = signal_make(&s);
    gyrocal_dither_result none, pri;
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    CHECK_STATUS(signal_run(&cfg, &d, &none), GYROCAL_OK);
    with_priors(&cfg);
    CHECK_STATUS(signal_run(&cfg, &d, &pri), GYROCAL_OK);
    for (int k = 0; k < 3; ++k) {
        CHECK(none.coupling_std[k] < 1e-3, "every coupling resolved far better than the prior");
        CHECK(pri.coupling[k] == none.coupling[k] && pri.coupling_std[k] == none.coupling_std[k] &&
                  pri.quadrature[k] == none.quadrature[k],
              "no channel lends: bitwise the result without priors");
    }
    signal_free(&d);
}

int main(void) {
    test_vertical_rate_at_f0_reaches_the_horizontal_gyro_through_its_misalignment();
    test_a_resolved_sea_is_bitwise_the_same_with_priors();
    return gyrocal_test_finish("test_estimator_references");
}
