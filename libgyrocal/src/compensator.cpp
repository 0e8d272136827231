// Compensation, the navigation computer's hot path (SPEC section 5, docs/compensation.md).
//
// Rates: out = C (in - b); increments: out = C (in - b dt); platform-INS drift-equivalent:
// eps = (M - I) cmd. One thread applies, any number of threads update:
//  - the calibration the applier uses lives in a single-reader triple buffer
//    (internal/triple_buffer.hpp): an apply call picks up the newest published slot with one
//    acquire exchange at its start and uses that one calibration throughout, without a lock,
//    a wait or an allocation, and never sees a half-written slot;
//  - updaters serialise on `mutex`, which also guards `latest` (what get() returns) and the
//    update-side error message.
#include <atomic>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <mutex>
#include <new>

#include "internal/compensator_kernels.hpp"
#include "internal/compensator_testing.h"
#include "internal/error.hpp"
#include "internal/inverse3.hpp"
#include "internal/triple_buffer.hpp"

namespace {

// What the applier reads: one slot of the triple buffer. Plain doubles, row-major.
struct AppliedCalibration {
    double C[9];        // correction C = M^-1
    double bias[3];     // b, rad/s
    double MminusI[9];  // M - I, for the drift-equivalent form
};

// What create/update were given (and what get() returns).
struct PublishedCalibration {
    double C[9];
    double M[9];
    double bias[3];
};

// Out-of-place output blocks at least this large (bytes) are written with non-temporal
// (streaming) stores: far beyond the caches they save the read-for-ownership of every output
// line, as memcpy does; below it, ordinary stores keep the result in cache for whoever reads it
// next. In place, the output lines are already owned and streaming stores would only evict
// them. (Measured on the development machine: ordinary stores fall to ~55 % of memcpy between
// 24 and 48 MB, streaming stores keep ~80-100 %.)
constexpr std::size_t kStreamingBytes = std::size_t{32} << 20;

// The contiguous kernels in use: chosen once by the library's CPU switch (dispatch_isa), or
// forced by the
// internal test hook gyrocal_internal_compensator_kernel. One relaxed load per block call.
std::atomic<const gyrocal::comp::ContiguousKernels *> g_kernels{nullptr};

const gyrocal::comp::ContiguousKernels &active_kernels() noexcept {
    const gyrocal::comp::ContiguousKernels *k = g_kernels.load(std::memory_order_relaxed);
    if (GYROCAL_TB_UNLIKELY(k == nullptr)) {
        k = gyrocal::comp::contiguous_kernels(gyrocal::dispatch_isa());
        g_kernels.store(k, std::memory_order_relaxed);
    }
    return *k;
}

// out = K (in - beta), evaluated as (K_r0 x + K_r1 y) + K_r2 z in every path, so the
// contiguous (SIMD), streaming and strided paths give bitwise identical results.
void transform(std::size_t n, const double *in, std::ptrdiff_t is, double *out,
               std::ptrdiff_t os, const double *K, const double *beta) noexcept {
    if (is == 3 && os == 3) {
        const gyrocal::comp::ContiguousKernels &k = active_kernels();
        if (n >= kStreamingBytes / (3 * sizeof(double)) && in != out &&
            (reinterpret_cast<std::uintptr_t>(out) & 7u) == 0u) {
            k.streaming(n, in, out, K, beta);
        } else {
            k.plain(n, in, out, K, beta);
        }
        return;
    }
    gyrocal::comp::transform_strided(n, in, is, out, os, K, beta);
}

bool stride_ok(std::ptrdiff_t s) noexcept { return s >= 3 || s <= -3; }

// Byte range [lo, hi) that n samples of 3 doubles starting at p, stride s (elements), touch.
// Saturates instead of wrapping for an impossible n, so the result is still conservative.
struct ByteRange {
    std::uintptr_t lo, hi;
};
ByteRange byte_range(const double *p, std::size_t n, std::ptrdiff_t s) noexcept {
    const std::uintptr_t base = reinterpret_cast<std::uintptr_t>(p);
    const std::uintptr_t step = static_cast<std::uintptr_t>(s < 0 ? -s : s) * sizeof(double);
    const std::uintptr_t last = n > 0 ? static_cast<std::uintptr_t>(n - 1) : 0u;
    const std::uintptr_t max = static_cast<std::uintptr_t>(-1);
    const std::uintptr_t span = (step != 0 && last > (max / 2) / step) ? max / 2 : last * step;
    constexpr std::uintptr_t kRow = 3 * sizeof(double);
    if (s >= 0) return {base, base + span + kRow < base ? max : base + span + kRow};
    return {span > base ? 0u : base - span, base + kRow};
}

// True when the input and output blocks share any byte but are not the exact in-place case
// (same start, same stride). Judged on the min/max byte extents: interleaved blocks that
// touch no common element (e.g. columns 0-2 and 3-5 of one (n, 6) array) are refused too,
// because the kernels read and write whole vectors and cache lines, not single elements.
bool partial_overlap(std::size_t n, const double *in, std::ptrdiff_t is, const double *out,
                     std::ptrdiff_t os) noexcept {
    if (n == 0 || (in == out && is == os)) return false;
    const ByteRange a = byte_range(in, n, is), b = byte_range(out, n, os);
    return a.lo < b.hi && b.lo < a.hi;
}

}  // namespace

struct gyrocal_compensator {
    explicit gyrocal_compensator(const AppliedCalibration &applied,
                                 const PublishedCalibration &published) noexcept
        : buffer(applied), latest(published) {}

    // Applier side.
    gyrocal::TripleBuffer<AppliedCalibration> buffer;
    gyrocal::ErrorSlot apply_error;  // written only by the applying thread

    // Updater side, guarded by mutex.
    mutable std::mutex mutex;
    PublishedCalibration latest;
    gyrocal::ErrorSlot update_error;

    // Which slot holds the newest message: 0 none, 1 apply_error, 2 update_error.
    std::atomic<int> last_error_kind{0};

    gyrocal_status fail_apply(gyrocal_status status, const char *message) noexcept {
        apply_error.set(status, "%s", message);
        last_error_kind.store(1, std::memory_order_release);
        return status;
    }

    void record_update_error(const gyrocal::ErrorSlot &message) noexcept {
        try {
            std::lock_guard<std::mutex> lock(mutex);
            update_error = message;
            last_error_kind.store(2, std::memory_order_release);
        } catch (...) {
            // The mutex could not be locked: the status still reports the failure.
        }
    }
};

namespace {

// Validates a calibration and completes it: from C (given_is_model false) or from M.
// Returns OK or a failure with a message in slot.
gyrocal_status prepare(gyrocal::ErrorSlot &slot, const char *function, const double *matrix,
                       bool given_is_model, const double *bias, AppliedCalibration &applied,
                       PublishedCalibration &published) noexcept {
    const char *name = given_is_model ? "forward_model_M" : "correction_C";
    if (matrix == nullptr) return slot.set(GYROCAL_E_NULL, "%s: %s is NULL", function, name);
    for (int i = 0; i < 9; ++i) {
        if (!std::isfinite(matrix[i])) {
            return slot.set(GYROCAL_E_INVALID_ARG, "%s: %s[%d] is not finite (%g)", function,
                            name, i, matrix[i]);
        }
    }
    if (bias != nullptr) {
        for (int i = 0; i < 3; ++i) {
            if (!std::isfinite(bias[i])) {
                return slot.set(GYROCAL_E_INVALID_ARG, "%s: bias_rad_s[%d] is not finite (%g)",
                                function, i, bias[i]);
            }
        }
    }
    const double rcond = gyrocal::reciprocal_condition3(matrix);
    if (!(rcond >= gyrocal::kMinReciprocalCondition)) {
        return slot.set(GYROCAL_E_SINGULAR,
                        "%s: %s is singular or ill-conditioned (reciprocal condition number %.3g "
                        "< %.0e), it cannot be inverted",
                        function, name, rcond, gyrocal::kMinReciprocalCondition);
    }
    double inverse[9];
    gyrocal::inverse3(matrix, inverse);
    if (!gyrocal::all_finite(inverse, 9)) {
        return slot.set(GYROCAL_E_SINGULAR,
                        "%s: the inverse of %s overflows (its entries are too small, e.g. %g)",
                        function, name, matrix[0]);
    }
    const double *C = given_is_model ? inverse : matrix;
    const double *M = given_is_model ? matrix : inverse;
    for (int i = 0; i < 9; ++i) {
        applied.C[i] = C[i];
        published.C[i] = C[i];
        published.M[i] = M[i];
        // Exact for the diagonal of a near-identity M (Sterbenz), no rounding off-diagonal.
        applied.MminusI[i] = (i % 4 == 0) ? M[i] - 1.0 : M[i];
    }
    for (int i = 0; i < 3; ++i) {
        const double b = bias != nullptr ? bias[i] : 0.0;
        applied.bias[i] = b;
        published.bias[i] = b;
    }
    return GYROCAL_OK;
}

gyrocal_status create(const char *function, const double *matrix, bool given_is_model,
                      const double *bias, gyrocal_compensator **out) noexcept {
    gyrocal::ErrorSlot &slot = gyrocal::create_error_slot();
    if (out == nullptr) return slot.set(GYROCAL_E_NULL, "%s: out is NULL", function);
    *out = nullptr;
    return gyrocal::guarded(slot, [&]() -> gyrocal_status {
        AppliedCalibration applied;
        PublishedCalibration published;
        const gyrocal_status status =
            prepare(slot, function, matrix, given_is_model, bias, applied, published);
        if (status != GYROCAL_OK) return status;
        gyrocal_compensator *comp = new (std::nothrow) gyrocal_compensator(applied, published);
        if (comp == nullptr) return slot.set(GYROCAL_E_NO_MEMORY, "%s: out of memory", function);
        *out = comp;
        slot.clear();
        return GYROCAL_OK;
    });
}

gyrocal_status update(const char *function, gyrocal_compensator *comp, const double *matrix,
                      bool given_is_model, const double *bias) noexcept {
    if (comp == nullptr) return GYROCAL_E_NULL;
    gyrocal::ErrorSlot message;  // filled off the lock, recorded under it on failure
    const gyrocal_status status = gyrocal::guarded(message, [&]() -> gyrocal_status {
        AppliedCalibration applied;
        PublishedCalibration published;
        const gyrocal_status st =
            prepare(message, function, matrix, given_is_model, bias, applied, published);
        if (st != GYROCAL_OK) return st;
        std::lock_guard<std::mutex> lock(comp->mutex);
        comp->buffer.back() = applied;
        comp->buffer.publish();
        comp->latest = published;
        return GYROCAL_OK;
    });
    if (status != GYROCAL_OK) comp->record_update_error(message);
    return status;
}

// Common checks of the block functions; on success the applier's current calibration.
inline gyrocal_status check_block(gyrocal_compensator *comp, const char *function,
                                  std::size_t n, const double *in, std::ptrdiff_t in_stride, const double *out,
                                  std::ptrdiff_t out_stride) noexcept {
    if (in == nullptr || out == nullptr) {
        comp->apply_error.set(GYROCAL_E_NULL, "%s: %s is NULL", function,
                              in == nullptr ? "the input array" : "the output array");
        comp->last_error_kind.store(1, std::memory_order_release);
        return GYROCAL_E_NULL;
    }
    if (!stride_ok(in_stride) || !stride_ok(out_stride)) {
        comp->apply_error.set(GYROCAL_E_INVALID_ARG,
                              "%s: strides must satisfy |stride| >= 3 (in %td, out %td)",
                              function, in_stride, out_stride);
        comp->last_error_kind.store(1, std::memory_order_release);
        return GYROCAL_E_INVALID_ARG;
    }
    if (in == out && in_stride != out_stride) {
        comp->apply_error.set(GYROCAL_E_INVALID_ARG,
                              "%s: in-place use (in == out) needs equal strides (in %td, out %td)",
                              function, in_stride, out_stride);
        comp->last_error_kind.store(1, std::memory_order_release);
        return GYROCAL_E_INVALID_ARG;
    }
    if (partial_overlap(n, in, in_stride, out, out_stride)) {
        // A sample would be read after an earlier one's output overwrote it: garbage with OK.
        comp->apply_error.set(GYROCAL_E_INVALID_ARG,
                              "%s: the input and output blocks overlap partially (in %p stride %td, "
                              "out %p stride %td, %zu samples); only exact in-place use "
                              "(in == out, equal strides) or disjoint blocks are allowed",
                              function, static_cast<const void *>(in), in_stride,
                              static_cast<const void *>(out), out_stride, n);
        comp->last_error_kind.store(1, std::memory_order_release);
        return GYROCAL_E_INVALID_ARG;
    }
    return GYROCAL_OK;
}

}  // namespace

extern "C" {

gyrocal_status gyrocal_compensator_create_from_correction(const double correction_C[9],
                                                          const double bias_rad_s[3],
                                                          gyrocal_compensator **out) {
    return create("gyrocal_compensator_create_from_correction", correction_C, false, bias_rad_s,
                  out);
}

gyrocal_status gyrocal_compensator_create_from_model(const double forward_model_M[9],
                                                     const double bias_rad_s[3],
                                                     gyrocal_compensator **out) {
    return create("gyrocal_compensator_create_from_model", forward_model_M, true, bias_rad_s,
                  out);
}

gyrocal_status gyrocal_compensator_update_correction(gyrocal_compensator *comp,
                                                     const double correction_C[9],
                                                     const double bias_rad_s[3]) {
    return update("gyrocal_compensator_update_correction", comp, correction_C, false,
                  bias_rad_s);
}

gyrocal_status gyrocal_compensator_update_model(gyrocal_compensator *comp,
                                                const double forward_model_M[9],
                                                const double bias_rad_s[3]) {
    return update("gyrocal_compensator_update_model", comp, forward_model_M, true, bias_rad_s);
}

int gyrocal_internal_compensator_kernel(int isa) {
    namespace comp = gyrocal::comp;
    if (isa == -1) {
        g_kernels.store(comp::contiguous_kernels(gyrocal::dispatch_isa()), std::memory_order_relaxed);
    } else if (isa >= 0 && isa < gyrocal::kIsaCount) {
        const comp::ContiguousKernels *k = comp::contiguous_kernels(static_cast<gyrocal::Isa>(isa));
        if (k != nullptr) g_kernels.store(k, std::memory_order_relaxed);
    }
    const comp::ContiguousKernels *now = &active_kernels();
    for (int i = 0; i < gyrocal::kIsaCount; ++i) {
        if (comp::contiguous_kernels(static_cast<gyrocal::Isa>(i)) == now) return i;
    }
    return -1;
}

// The apply functions cannot throw (no allocation, no locks), so they need no guarded().

gyrocal_status gyrocal_compensator_apply_rate(gyrocal_compensator *comp, size_t n,
                                              const double *in, ptrdiff_t in_stride,
                                              double *out, ptrdiff_t out_stride) {
    if (comp == nullptr) return GYROCAL_E_NULL;
    const gyrocal_status status =
        check_block(comp, "gyrocal_compensator_apply_rate", n, in, in_stride, out, out_stride);
    if (status != GYROCAL_OK) return status;
    const AppliedCalibration &cal = comp->buffer.read();
    transform(n, in, in_stride, out, out_stride, cal.C, cal.bias);
    return GYROCAL_OK;
}

gyrocal_status gyrocal_compensator_apply_increment(gyrocal_compensator *comp, size_t n,
                                                   const double *in, ptrdiff_t in_stride,
                                                   double *out, ptrdiff_t out_stride,
                                                   double dt_s) {
    if (comp == nullptr) return GYROCAL_E_NULL;
    const gyrocal_status status =
        check_block(comp, "gyrocal_compensator_apply_increment", n, in, in_stride, out, out_stride);
    if (status != GYROCAL_OK) return status;
    if (!(dt_s > 0.0) || !std::isfinite(dt_s)) {
        return comp->fail_apply(GYROCAL_E_INVALID_ARG,
                                "gyrocal_compensator_apply_increment: dt_s must be finite and > 0");
    }
    const AppliedCalibration &cal = comp->buffer.read();
    const double beta[3] = {cal.bias[0] * dt_s, cal.bias[1] * dt_s, cal.bias[2] * dt_s};
    transform(n, in, in_stride, out, out_stride, cal.C, beta);
    return GYROCAL_OK;
}

void gyrocal_compensator_apply1(gyrocal_compensator *comp, const double in[3], double out[3]) {
    const AppliedCalibration &cal = comp->buffer.read();
    gyrocal::comp::transform_one(cal.C, cal.bias, in, out);
}

gyrocal_status gyrocal_compensator_drift_equivalent(gyrocal_compensator *comp, size_t n,
                                                    const double *cmd, ptrdiff_t cmd_stride,
                                                    double *eps, ptrdiff_t eps_stride) {
    if (comp == nullptr) return GYROCAL_E_NULL;
    const gyrocal_status status = check_block(comp, "gyrocal_compensator_drift_equivalent", n, cmd,
                                              cmd_stride, eps, eps_stride);
    if (status != GYROCAL_OK) return status;
    const AppliedCalibration &cal = comp->buffer.read();
    static const double kZero[3] = {0.0, 0.0, 0.0};
    transform(n, cmd, cmd_stride, eps, eps_stride, cal.MminusI, kZero);
    return GYROCAL_OK;
}

gyrocal_status gyrocal_compensator_get(gyrocal_compensator *comp, double correction_C[9],
                                       double forward_model_M[9], double bias_rad_s[3]) {
    if (comp == nullptr) return GYROCAL_E_NULL;
    gyrocal::ErrorSlot message;
    const gyrocal_status status = gyrocal::guarded(message, [&]() -> gyrocal_status {
        std::lock_guard<std::mutex> lock(comp->mutex);
        if (correction_C != nullptr) std::memcpy(correction_C, comp->latest.C, sizeof comp->latest.C);
        if (forward_model_M != nullptr) {
            std::memcpy(forward_model_M, comp->latest.M, sizeof comp->latest.M);
        }
        if (bias_rad_s != nullptr) std::memcpy(bias_rad_s, comp->latest.bias, sizeof comp->latest.bias);
        return GYROCAL_OK;
    });
    if (status != GYROCAL_OK) comp->record_update_error(message);
    return status;
}

void gyrocal_compensator_destroy(gyrocal_compensator *comp) { delete comp; }

const char *gyrocal_compensator_last_error(const gyrocal_compensator *comp) {
    // NULL: the handle of a failed create, so its message (the same rule for every handle).
    if (comp == nullptr) return gyrocal_create_error();
    switch (comp->last_error_kind.load(std::memory_order_acquire)) {
    case 1:
        return comp->apply_error.message;
    case 2: {
        // Copied under the updaters' mutex, so an updater failing meanwhile cannot tear it.
        static thread_local gyrocal::ErrorSlot copy;
        try {
            std::lock_guard<std::mutex> lock(comp->mutex);
            copy = comp->update_error;
        } catch (...) {
            return "error message unavailable (mutex lock failed)";
        }
        return copy.message;
    }
    default:
        return "";
    }
}

}  // extern "C"
