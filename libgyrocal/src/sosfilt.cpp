// C API of the streaming second-order-section filter.
#include <cmath>
#include <new>

#include "internal/error.hpp"
#include "internal/sos_cascade.hpp"

struct gyrocal_sosfilt {
    gyrocal::ErrorSlot error;
    gyrocal::SosCascade<1> cascade;
};

namespace {

// The cascade has fixed storage (no allocation in process); this is its capacity.
constexpr std::size_t kMaxApiSections = static_cast<std::size_t>(gyrocal::kButterMaxSections);

}  // namespace

extern "C" {

gyrocal_status gyrocal_sosfilt_create(const double *sos, size_t n_sections, gyrocal_sosfilt **out) {
    auto &slot = gyrocal::create_error_slot();
    return gyrocal::guarded(slot, [&]() -> gyrocal_status {
        if (!out) return slot.set(GYROCAL_E_NULL, "gyrocal_sosfilt_create: out is NULL");
        *out = nullptr;
        if (!sos) return slot.set(GYROCAL_E_NULL, "gyrocal_sosfilt_create: sos is NULL");
        if (n_sections < 1 || n_sections > kMaxApiSections)
            return slot.set(GYROCAL_E_INVALID_ARG,
                            "gyrocal_sosfilt_create: %zu sections, expected 1..%zu", n_sections,
                            kMaxApiSections);
        for (size_t s = 0; s < n_sections; ++s) {
            for (int j = 0; j < 6; ++j)
                if (!std::isfinite(sos[6 * s + j]))
                    return slot.set(GYROCAL_E_INVALID_ARG,
                                    "gyrocal_sosfilt_create: sos[%zu][%d] is not finite", s, j);
            if (sos[6 * s + 3] != 1.0)
                return slot.set(GYROCAL_E_INVALID_ARG,
                                "gyrocal_sosfilt_create: sos[%zu][3] (a0) is %g, must be 1", s,
                                sos[6 * s + 3]);
        }
        auto *filter = new (std::nothrow) gyrocal_sosfilt();
        if (!filter) return slot.set(GYROCAL_E_NO_MEMORY, "gyrocal_sosfilt_create: out of memory");
        filter->cascade.configure(sos, static_cast<int>(n_sections), 1);
        *out = filter;
        slot.clear();
        return GYROCAL_OK;
    });
}

gyrocal_status gyrocal_sosfilt_process(gyrocal_sosfilt *filter, const double *x, ptrdiff_t x_stride,
                                       double *y, ptrdiff_t y_stride, size_t n) {
    if (!filter) return GYROCAL_E_NULL;
    if (n == 0) return GYROCAL_OK;
    if (!x || !y) return filter->error.set(GYROCAL_E_NULL, "gyrocal_sosfilt_process: x or y is NULL");
    if (x_stride == 0 || y_stride == 0)
        return filter->error.set(GYROCAL_E_INVALID_ARG, "gyrocal_sosfilt_process: stride is 0");
    for (size_t i = 0; i < n; ++i) {
        double v = x[static_cast<ptrdiff_t>(i) * x_stride];
        filter->cascade.step(&v);
        y[static_cast<ptrdiff_t>(i) * y_stride] = v;
    }
    return GYROCAL_OK;
}

void gyrocal_sosfilt_reset(gyrocal_sosfilt *filter) {
    if (filter) filter->cascade.reset();
}

void gyrocal_sosfilt_destroy(gyrocal_sosfilt *filter) { delete filter; }

const char *gyrocal_sosfilt_last_error(const gyrocal_sosfilt *filter) {
    // NULL: the handle of a failed create, so its message (the same rule for every handle).
    return filter ? filter->error.message : gyrocal_create_error();
}

}  // extern "C"
