// The instruction-set choice for the dispatched kernels (internal/cpu_dispatch.hpp).
#include "internal/cpu_dispatch.hpp"

#include <cstdlib>
#include <cstring>

namespace gyrocal {

namespace {

Isa detect() noexcept {
#if GYROCAL_HAVE_DISPATCH
    __builtin_cpu_init();
    Isa best = Isa::baseline;
    // libgcc's feature bits include the OS check (XGETBV) for the AVX and AVX-512 states.
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) best = Isa::avx2;
    if (best == Isa::avx2 && __builtin_cpu_supports("avx512f")) best = Isa::avx512;
    const char *cap = std::getenv("GYROCAL_MAX_ISA");
    if (cap) {
        Isa limit = best;
        if (std::strcmp(cap, "baseline") == 0) limit = Isa::baseline;
        else if (std::strcmp(cap, "avx2") == 0) limit = Isa::avx2;
        else if (std::strcmp(cap, "avx512") == 0) limit = Isa::avx512;
        if (static_cast<int>(limit) < static_cast<int>(best)) best = limit;
    }
    return best;
#else
    return Isa::baseline;
#endif
}

}  // namespace

Isa dispatch_isa() noexcept {
    // A function-local static: initialised once, thread-safe, then a plain load.
    static const Isa isa = detect();
    return isa;
}

}  // namespace gyrocal
