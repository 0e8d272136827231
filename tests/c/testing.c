#include "testing.h"

#include <math.h>
#include <string.h>

int gyrocal_test_failures = 0;
int gyrocal_test_checks = 0;

void gyrocal_test_check(int ok, const char *file, int line, const char *expr, const char *what) {
    ++gyrocal_test_checks;
    if (!ok) {
        ++gyrocal_test_failures;
        fprintf(stderr, "%s:%d: FAILED %s (%s)\n", file, line, expr, what);
    }
}

void gyrocal_test_close(double actual, double expected, double rtol, double atol,
                        const char *file, int line, const char *what) {
    double tol = atol + rtol * fabs(expected);
    ++gyrocal_test_checks;
    if (!(fabs(actual - expected) <= tol)) { /* NaN fails too */
        ++gyrocal_test_failures;
        fprintf(stderr, "%s:%d: FAILED %s: got %.17g, expected %.17g (tol %.3g, off by %.3g)\n",
                file, line, what, actual, expected, tol, fabs(actual - expected));
    }
}

int gyrocal_test_finish(const char *name) {
    printf("%s: %d checks, %d failed\n", name, gyrocal_test_checks, gyrocal_test_failures);
    return gyrocal_test_failures == 0 ? 0 : 1;
}

uint32_t gyrocal_test_crc32(const unsigned char *p, size_t n) {
    static uint32_t table[256];
    if (table[1] == 0)
        for (uint32_t i = 0; i < 256; ++i) {
            uint32_t c = i;
            for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
            table[i] = c;
        }
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; ++i) c = table[(c ^ p[i]) & 0xFFu] ^ (c >> 8);
    return ~c;
}

void gyrocal_test_restamp(unsigned char *blob, size_t size) {
    const uint32_t c = gyrocal_test_crc32(blob, size - 4);
    memcpy(blob + size - 4, &c, 4);
}
