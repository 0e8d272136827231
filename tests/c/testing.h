/* Minimal test harness for the C tests: checks count failures instead of aborting, so one
 * run reports every broken expectation; gyrocal_test_finish() prints the summary and gives
 * the process exit code ctest reads. */
#ifndef GYROCAL_TESTING_H
#define GYROCAL_TESTING_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

extern int gyrocal_test_failures;
extern int gyrocal_test_checks;

void gyrocal_test_check(int ok, const char *file, int line, const char *expr, const char *what);
void gyrocal_test_close(double actual, double expected, double rtol, double atol,
                        const char *file, int line, const char *what);
int gyrocal_test_finish(const char *name);
/* CRC-32 (zlib's) from its bitwise definition: the trailer of an estimator state blob. */
uint32_t gyrocal_test_crc32(const unsigned char *p, size_t n);
/* Re-stamps the CRC-32 trailer of a state blob of size bytes after an edit (host byte order). */
void gyrocal_test_restamp(unsigned char *blob, size_t size);

#define CHECK(cond, what) gyrocal_test_check((cond) ? 1 : 0, __FILE__, __LINE__, #cond, (what))
#define CHECK_STATUS(call, expected) \
    gyrocal_test_check((call) == (expected), __FILE__, __LINE__, #call " == " #expected, "status")
/* |actual - expected| <= atol + rtol * |expected| */
#define CHECK_CLOSE(actual, expected, rtol, atol, what) \
    gyrocal_test_close((actual), (expected), (rtol), (atol), __FILE__, __LINE__, (what))

#endif
