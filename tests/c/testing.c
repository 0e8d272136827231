#include "testing.h"

#include <math.h>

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
