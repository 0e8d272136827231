/* Links against the installed libgyrocal and checks that the header and the library agree
 * and that the estimator and the compensator work from a plain C99 program. */
#include <math.h>
#include <stdio.h>

#include <gyrocal/gyrocal.h>

int main(void) {
    if (gyrocal_version_number() != GYROCAL_VERSION_NUMBER) {
        fprintf(stderr, "header %d vs library %d\n", GYROCAL_VERSION_NUMBER, gyrocal_version_number());
        return 1;
    }
    gyrocal_estimator_config cfg;
    gyrocal_estimator_config_init(&cfg);
    cfg.sample_rate_hz = 10.0;
    cfg.dither_amplitude_rad = 0.087;
    cfg.dither_period_s = 20.0;
    cfg.settle_s = 0.0;
    gyrocal_estimator *est = NULL;
    if (gyrocal_estimator_create(&cfg, &est) != GYROCAL_OK) {
        fprintf(stderr, "%s\n", gyrocal_create_error());
        return 1;
    }
    const double w = 2.0 * 3.14159265358979323846 / 20.0;
    for (int i = 0; i < 2000; ++i) {
        double t = i / 10.0, theta = 0.087 * sin(w * t);
        double g[3] = {1e-4 * 0.087 * w * cos(w * t), -0.087 * w * cos(w * t), 0.0};
        gyrocal_estimator_push(est, 1, &t, 1, &theta, 1, g, 3, 1);
    }
    gyrocal_dither_result r;
    if (gyrocal_estimator_result(est, &r) != GYROCAL_OK || fabs(r.coupling[0] - 1e-4) > 1e-12) {
        fprintf(stderr, "estimate %g: %s\n", r.coupling[0], gyrocal_estimator_last_error(est));
        return 1;
    }
    gyrocal_estimator_destroy(est);
    const double C[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
    gyrocal_compensator *comp = NULL;
    if (gyrocal_compensator_create_from_correction(C, NULL, &comp) != GYROCAL_OK) return 1;
    double in[3] = {1, 2, 3}, out[3];
    gyrocal_compensator_apply1(comp, in, out);
    gyrocal_compensator_destroy(comp);
    printf("consumer ok: libgyrocal %s, coupling %.6g\n", gyrocal_version_string(), r.coupling[0]);
    return out[2] == 3.0 ? 0 : 1;
}
