// Which instruction set the run-time dispatched kernels may use (the lock-in loop, ...).
//
// The answer is the best of baseline / AVX2+FMA / AVX-512F that the CPU (and OS) support,
// capped by the environment variable GYROCAL_MAX_ISA = baseline | avx2 | avx512 when it is set,
// so the tests can run every path on one machine and users can rule a path out. It is decided
// once, at the first call, and never changes afterwards (no locks on the hot path).
#pragma once

namespace gyrocal {

enum class Isa { baseline = 0, avx2 = 1, avx512 = 2 };

// Run-time dispatch is compiled in with GCC/Clang on x86-64 unless GYROCAL_NO_DISPATCH is
// defined; otherwise every kernel has its portable path only and dispatch_isa() is baseline.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(GYROCAL_NO_DISPATCH)
#define GYROCAL_HAVE_DISPATCH 1
#else
#define GYROCAL_HAVE_DISPATCH 0
#endif

Isa dispatch_isa() noexcept;

inline bool operator>=(Isa a, Isa b) noexcept { return static_cast<int>(a) >= static_cast<int>(b); }

}  // namespace gyrocal
