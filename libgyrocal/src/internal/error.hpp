// Error reporting at the C boundary: a per-handle message buffer and a wrapper that turns
// every C++ exception into a status, so that none crosses the C interface.
#pragma once

#include <cstdarg>
#include <cstdio>
#include <exception>
#include <new>

#include "gyrocal/gyrocal.h"

namespace gyrocal {

// Fixed-size message buffer: reporting an error never allocates.
struct ErrorSlot {
    char message[256] = {0};

    void clear() noexcept { message[0] = '\0'; }

#if defined(__GNUC__)
    __attribute__((format(printf, 3, 4)))
#endif
    gyrocal_status
    set(gyrocal_status status, const char *format, ...) noexcept {
        va_list args;
        va_start(args, format);
        std::vsnprintf(message, sizeof message, format, args);
        va_end(args);
        return status;
    }
};

// The thread's slot for failed create() calls, which have no handle to hold a message.
ErrorSlot &create_error_slot() noexcept;

// Runs body() and maps any escaping exception to a status with a message in slot.
template <class Body>
gyrocal_status guarded(ErrorSlot &slot, Body &&body) noexcept {
    try {
        return body();
    } catch (const std::bad_alloc &) {
        return slot.set(GYROCAL_E_NO_MEMORY, "out of memory");
    } catch (const std::exception &e) {
        return slot.set(GYROCAL_E_INTERNAL, "internal error: %s", e.what());
    } catch (...) {
        return slot.set(GYROCAL_E_INTERNAL, "internal error: unknown exception");
    }
}

}  // namespace gyrocal
