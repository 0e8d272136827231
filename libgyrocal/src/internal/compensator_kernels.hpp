// The compensator's arithmetic: out = K (in - beta) on one sample, on strided blocks and on
// contiguous blocks (stride 3) with SIMD kernels chosen at run time (compensator_kernels.cpp).
//
// Every path evaluates (K_r0 x + K_r1 y) + K_r2 z with x = p - beta, as separate roundings
// (no fused multiply-add): compensator.cpp and compensator_kernels.cpp are compiled with
// -ffp-contract=off, so contiguous (any ISA), streaming, strided and single-sample results
// are bitwise identical.
#pragma once

#include <cstddef>

// GCC gets -ffp-contract=off from CMakeLists.txt; clang (e.g. the fuzz build, which compiles
// the sources in its own directory) honours the standard pragma, here for every includer.
#if defined(__clang__)
#pragma STDC FP_CONTRACT OFF
#endif

// Run-time dispatch to SSE2 / AVX2 / AVX-512F builds of the contiguous kernels through the
// library's one switch (internal/cpu_dispatch.hpp: gyrocal::Isa, cpu_has, dispatch_isa).
#include "internal/cpu_dispatch.hpp"

namespace gyrocal {
namespace comp {

inline void transform_one(const double *k, const double *beta, const double *p,
                          double *q) noexcept {
    const double x = p[0] - beta[0];
    const double y = p[1] - beta[1];
    const double z = p[2] - beta[2];
    const double o0 = k[0] * x + k[1] * y + k[2] * z;
    const double o1 = k[3] * x + k[4] * y + k[5] * z;
    const double o2 = k[6] * x + k[7] * y + k[8] * z;
    q[0] = o0;
    q[1] = o1;
    q[2] = o2;
}

void transform_strided(std::size_t n, const double *in, std::ptrdiff_t is, double *out,
                       std::ptrdiff_t os, const double *K, const double *beta) noexcept;

// Contiguous kernels (stride 3 in and out; in == out allowed; any 8-byte-aligned pointers).
// Streaming ones write with non-temporal stores and end with a store fence.
using ContiguousFn = void (*)(std::size_t n, const double *in, double *out, const double *K,
                              const double *beta) noexcept;

struct ContiguousKernels {
    ContiguousFn plain;
    ContiguousFn streaming;
};

// Kernels of `isa` (Isa::portable: the scalar loop), or nullptr if this build or this CPU
// lacks it (cpu_has).
const ContiguousKernels *contiguous_kernels(Isa isa) noexcept;

}  // namespace comp
}  // namespace gyrocal
