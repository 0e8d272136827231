/* INTERNAL: a hook for the library's own tests and benchmarks, NOT part of the public API
 * (gyrocal/gyrocal.h) and not installed; it may change or go away without notice.
 *
 * gyrocal_internal_compensator_kernel(isa) selects the kernels of the contiguous (stride 3)
 * compensation paths for the whole process: 0 scalar, 1 SSE2, 2 AVX2, 3 AVX-512F; -1 goes back
 * to the automatic choice (the best the CPU runs); any other negative value only queries.
 * A kernel this build or CPU lacks is not selected. Returns the kernel in use after the call.
 * Not meant to be called while another thread applies. */
#ifndef GYROCAL_INTERNAL_COMPENSATOR_TESTING_H
#define GYROCAL_INTERNAL_COMPENSATOR_TESTING_H

#include <gyrocal/gyrocal.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Not GYROCAL_API: hidden in the shared library, reachable only by linking the static one. */
int gyrocal_internal_compensator_kernel(int isa);

#ifdef __cplusplus
}
#endif

#endif
