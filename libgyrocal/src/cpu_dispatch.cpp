// The instruction-set choice for every dispatched kernel (internal/cpu_dispatch.hpp): the one
// CPU probe of the library.
#include "internal/cpu_dispatch.hpp"

#include <cstdlib>
#include <cstring>

namespace gyrocal {

namespace {

// Bit i set: the CPU runs Isa i (and this build has it). Probed once.
unsigned probe() noexcept {
    unsigned bits = 1u << static_cast<int>(Isa::portable);
#if GYROCAL_HAVE_SSE2
    bits |= 1u << static_cast<int>(Isa::sse2);  // part of x86-64
#endif
#if GYROCAL_HAVE_DISPATCH
    __builtin_cpu_init();
    // libgcc's feature bits include the OS check (XGETBV) for the AVX and AVX-512 states.
    const bool avx2 = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
    if (avx2) bits |= 1u << static_cast<int>(Isa::avx2);
    if (avx2 && __builtin_cpu_supports("avx512f")) bits |= 1u << static_cast<int>(Isa::avx512);
#endif
    return bits;
}

unsigned cpu_bits() noexcept {
    static const unsigned bits = probe();  // function-local static: once, thread-safe
    return bits;
}

Isa cap_from_environment() noexcept {
    const char *cap = std::getenv("GYROCAL_MAX_ISA");
    if (cap == nullptr) return Isa::avx512;
    if (std::strcmp(cap, "portable") == 0) return Isa::portable;
    if (std::strcmp(cap, "baseline") == 0 || std::strcmp(cap, "sse2") == 0) return Isa::sse2;
    if (std::strcmp(cap, "avx2") == 0) return Isa::avx2;
    return Isa::avx512;
}

Isa detect() noexcept {
    const int limit = static_cast<int>(cap_from_environment());
    for (int i = limit; i > 0; --i) {
        if (cpu_bits() & (1u << i)) return static_cast<Isa>(i);
    }
    return Isa::portable;
}

}  // namespace

bool cpu_has(Isa isa) noexcept {
    const int i = static_cast<int>(isa);
    return i >= 0 && i < kIsaCount && (cpu_bits() & (1u << i)) != 0u;
}

Isa dispatch_isa() noexcept {
    static const Isa isa = detect();
    return isa;
}

}  // namespace gyrocal
