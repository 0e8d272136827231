/* Drives the README's C block (extracted by scripts/test_install.sh into readme.c and
 * compiled as written): correct_rates() on the golden calibration image must give
 * C (omega - b) with the image's C, and measure_couplings() on a synthetic dither record
 * with known couplings must find them. Usage: readme IMAGE.bin */
#include <gyrocal/gyrocal.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

int correct_rates(const unsigned char image[GYROCAL_CALIBRATION_IMAGE_SIZE], double *rates,
                  size_t n);
int measure_couplings(size_t n, const double *t, const double *theta, const double *gyro,
                      double coupling[3]);

enum { NS = 100 * 20 * 40 }; /* 40 dither periods at 100 Hz (after the 20 s settle: 39) */

int main(int argc, char **argv) {
    unsigned char image[GYROCAL_CALIBRATION_IMAGE_SIZE];
    gyrocal_calibration cal;
    double rates[6] = {1e-3, -2e-3, 5e-4, 0.1, 0.2, -0.3}, in[6];
    const double truth[3] = {3e-4, -0.99992, 2.4e-4};
    const double pi = 3.14159265358979323846, w0 = 2.0 * pi / 20.0, a0 = 5.0 * pi / 180.0;
    double *t, *theta, *gyro, c[3];
    int i, j, fails = 0;
    FILE *f;
    if (argc != 2 || (f = fopen(argv[1], "rb")) == NULL) return 2;
    if (fread(image, 1, sizeof image, f) != sizeof image) return 2;
    fclose(f);
    for (i = 0; i < 6; ++i) in[i] = rates[i];
    if (correct_rates(image, rates, 2) != 0) return 1;
    if (gyrocal_calibration_image_read(image, sizeof image, &cal) != GYROCAL_OK) return 1;
    for (i = 0; i < 2; ++i) {
        for (j = 0; j < 3; ++j) {
            const double *C = cal.correction_C + 3 * j;
            const double e = C[0] * in[3 * i] + C[1] * in[3 * i + 1] + C[2] * in[3 * i + 2];
            if (fabs(rates[3 * i + j] - e) > 1e-15) ++fails;
        }
    }
    t = malloc(NS * sizeof *t);
    theta = malloc(NS * sizeof *theta);
    gyro = malloc(3 * NS * sizeof *gyro);
    if (!t || !theta || !gyro) return 1;
    for (i = 0; i < NS; ++i) {
        t[i] = i / 100.0;
        theta[i] = a0 * sin(w0 * t[i]);
        for (j = 0; j < 3; ++j) gyro[3 * i + j] = truth[j] * a0 * w0 * cos(w0 * t[i]) + 1e-5 * j;
    }
    if (measure_couplings(NS, t, theta, gyro, c) != 0) return 1;
    for (j = 0; j < 3; ++j) {
        if (fabs(c[j] - truth[j]) > 1e-9) {
            fprintf(stderr, "coupling %d: %.12g, expected %.12g\n", j, c[j], truth[j]);
            ++fails;
        }
    }
    free(t);
    free(theta);
    free(gyro);
    printf("README C block: %s\n", fails ? "FAILED" : "corrected rates and measured couplings ok");
    return fails ? 1 : 0;
}
