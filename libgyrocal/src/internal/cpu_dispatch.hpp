// The library's one CPU switch: which instruction set every run-time dispatched kernel may use
// (the lock-in loop, the regression's batch updates, the paper input checks, the compensator's
// contiguous kernels). One enum, one CPU probe, one cap.
//
// The answer is the best of portable / SSE2 / AVX2+FMA / AVX-512F that this build has and the
// CPU (and OS) support, capped by the environment variable GYROCAL_MAX_ISA when it is set:
//   portable  plain C++ loops only (what every non-x86 build runs), on any CPU;
//   baseline  the x86-64 baseline, SSE2 (same as "sse2"; "portable" off x86-64);
//   avx2, avx512.
// So the tests can run every path on one machine and users can rule a path out. It is decided
// once, at the first call, and never changes afterwards (no locks on the hot path). An
// unknown value of GYROCAL_MAX_ISA caps nothing.
#pragma once

namespace gyrocal {

// In order of preference; the values are also those of the compensator's internal kernel
// hook (internal/compensator_testing.h).
enum class Isa : int { portable = 0, sse2 = 1, avx2 = 2, avx512 = 3 };
constexpr int kIsaCount = 4;

// Run-time dispatch (AVX2, AVX-512F builds of some kernels) is compiled in with GCC/Clang on
// x86-64 unless GYROCAL_NO_DISPATCH is defined; otherwise every kernel has its portable path
// (and SSE2 where the target has it) only.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(GYROCAL_NO_DISPATCH)
#define GYROCAL_HAVE_DISPATCH 1
#else
#define GYROCAL_HAVE_DISPATCH 0
#endif
// SSE2 kernels exist wherever the target has SSE2 (every x86-64).
#if defined(__SSE2__) || defined(_M_X64)
#define GYROCAL_HAVE_SSE2 1
#else
#define GYROCAL_HAVE_SSE2 0
#endif

// True when this build has kernels of `isa` and the CPU runs them (ignores GYROCAL_MAX_ISA).
bool cpu_has(Isa isa) noexcept;

// The best Isa with cpu_has() true, capped by GYROCAL_MAX_ISA.
Isa dispatch_isa() noexcept;

inline bool operator>=(Isa a, Isa b) noexcept { return static_cast<int>(a) >= static_cast<int>(b); }

}  // namespace gyrocal
