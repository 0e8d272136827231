/* The ls estimator at sea against the yaw seen through the platform's residual tilt
 * (docs/estimators.md, "Kinematic regressors"): a gimbal tilted by p about the dither axis
 * turns part of the ship's yaw rate K' into the horizontal gyro perpendicular to it, p K'.
 * With two heading lines and one tilt line, that product has lines at every heading frequency
 * plus and minus the tilt's; here one of them lies a third of a Rayleigh bin from f0, where no
 * line search can tell it from the dither line. The rate of the vertical gyro times the angle
 * of the dither-axis gyro predicts it from the lines it puts elsewhere. */
#include <math.h>
#include <stdio.h>

#include "signals.h"
#include "testing.h"

#define ARCSEC (M_PI / 648000.0)

/* White-noise bound of the in-phase coupling over T seconds at fs (test_estimator_sea.c). */
static double coupling_bound(double sigma, double fs, double T, double theta0, double w0) {
    return sqrt(2.0 / (fs * T)) * sigma / (theta0 * w0);
}

/* Pitch dither: gyro 0 horizontal (coupling 62"), gyro 1 on the dither axis, gyro 2 vertical. */
static const double kCoupling[3] = {62 * ARCSEC, -1.0002, 35 * ARCSEC};

/* Adds the ship to d: heading lines (amplitude rad, Hz) seen by the vertical gyro and through
 * the dither tilt, the residual tilt p about the dither axis seen by gyro 1, and p K' by gyro 0. */
static void add_ship(signal_data *d, const signal_spec *s, double p_amp, double f_p, double f0) {
    const double kh_amp[2] = {2.0 * M_PI / 180.0, 1.5 * M_PI / 180.0};
    const double f0_offset = 0.3 / s->duration_s;  /* a third of a Rayleigh bin */
    const double kh_hz[2] = {f_p + f0 + f0_offset, 0.0437};
    for (size_t i = 0; i < d->n; ++i) {
        const double t = d->t[i];
        double kdot = 0.0;
        for (int j = 0; j < 2; ++j) kdot += kh_amp[j] * 2.0 * M_PI * kh_hz[j] * cos(2.0 * M_PI * kh_hz[j] * t + j);
        const double p = p_amp * sin(2.0 * M_PI * f_p * t + 0.4);
        const double pdot = p_amp * 2.0 * M_PI * f_p * cos(2.0 * M_PI * f_p * t + 0.4);
        const double th = s->theta0 * sin(2.0 * M_PI * f0 * t);
        d->gyro[3 * i + 0] += (kdot * p) * cos(th) + kdot * sin(th);
        d->gyro[3 * i + 1] += pdot;
        d->gyro[3 * i + 2] += kdot * cos(th) - (kdot * p) * sin(th);
    }
}

static void test_yaw_through_the_residual_tilt_next_to_f0(void) {
    signal_spec s;
    signal_default(&s);
    const double f0 = 1.0 / 20.0, w0 = 2.0 * M_PI * f0;
    for (int k = 0; k < 3; ++k) {
        s.coupling[k] = kCoupling[k];
        s.noise[k] = 1.45e-6;
    }
    s.seed = 9;
    signal_data d = signal_make(&s);
    add_ship(&d, &s, 2e-5, 0.0617, f0);
    const double bound = coupling_bound(1.45e-6, 100.0, 600.0, s.theta0, w0);
    gyrocal_dither_result off, on;
    gyrocal_estimator_config cfg = signal_config(GYROCAL_METHOD_LS);
    cfg.kinematic_regressors = 0;
    CHECK_STATUS(signal_run(&cfg, &d, &off), GYROCAL_OK);
    cfg.kinematic_regressors = 1;
    CHECK_STATUS(signal_run(&cfg, &d, &on), GYROCAL_OK);
    const double e_off = off.coupling[0] - kCoupling[0], e_on = on.coupling[0] - kCoupling[0];
    printf("gyro 0: error %.3f\" (sigma %.3f\") without kinematic columns, %.3f\" (%.3f\") with; bound %.3f\"\n",
           e_off / ARCSEC, off.coupling_std[0] / ARCSEC, e_on / ARCSEC, on.coupling_std[0] / ARCSEC,
           bound / ARCSEC);
    /* the line next to f0 is in the coupling (without any kinematic column, the yaw seen through
     * the dither tilt also stays in the residual, and sigma shows that) */
    CHECK(fabs(e_off) > 10.0 * bound, "without the products the line next to f0 moves gyro 0's coupling");
    CHECK_CLOSE(on.coupling[0], kCoupling[0], 0.0, 4.0 * bound, "with them gyro 0 within 4x the white bound");
    CHECK(on.coupling_std[0] < 2.0 * bound, "and its sigma within 2x the white bound");
    CHECK_CLOSE(on.coupling[2], kCoupling[2], 0.0, 4.0 * on.coupling_std[2], "gyro 2 within 4 sigma");
    CHECK(!(on.flags & GYROCAL_FLAG_SEA_OFF), "the sea stage ran");
    signal_free(&d);
}

int main(void) {
    test_yaw_through_the_residual_tilt_next_to_f0();
    return gyrocal_test_finish("test_estimator_intermod");
}
