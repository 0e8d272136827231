// Status strings, version queries and the per-thread create-error message.
#include "internal/error.hpp"

namespace gyrocal {

ErrorSlot &create_error_slot() noexcept {
    static thread_local ErrorSlot slot;
    return slot;
}

}  // namespace gyrocal

extern "C" {

const char *gyrocal_strerror(gyrocal_status status) {
    switch (status) {
    case GYROCAL_OK: return "success";
    case GYROCAL_E_NULL: return "a required pointer argument is NULL";
    case GYROCAL_E_INVALID_ARG: return "an argument or configuration value is out of range";
    case GYROCAL_E_NO_MEMORY: return "out of memory";
    case GYROCAL_E_TIME: return "timestamp off the nominal sample grid";
    case GYROCAL_E_INSUFFICIENT_DATA: return "not enough data for an estimate";
    case GYROCAL_E_NO_DITHER: return "the dither is absent";
    case GYROCAL_E_SINGULAR: return "singular matrix";
    case GYROCAL_E_UNOBSERVABLE: return "the experiment plan observes none of the angles";
    case GYROCAL_E_CAPACITY: return "a fixed capacity is exhausted";
    case GYROCAL_E_INTERNAL: return "internal error in libgyrocal";
    case GYROCAL_E_IMAGE_SIZE: return "calibration image: wrong size";
    case GYROCAL_E_IMAGE_MAGIC: return "calibration image: bad magic";
    case GYROCAL_E_IMAGE_BYTE_ORDER: return "calibration image: wrong byte order marker";
    case GYROCAL_E_IMAGE_VERSION: return "calibration image: unknown layout version";
    case GYROCAL_E_IMAGE_CRC: return "calibration image: CRC-32 mismatch";
    case GYROCAL_E_IMAGE_MATRIX: return "calibration image: M or C non-finite or singular";
    case GYROCAL_E_IMAGE_NOT_INVERSE: return "calibration image: M and C are not inverses";
    case GYROCAL_E_IMAGE_FIELD: return "calibration image: a field is out of range";
    }
    return "unknown status code";
}

int gyrocal_version_number(void) { return GYROCAL_VERSION_NUMBER; }

#define GYROCAL_STR2(x) #x
#define GYROCAL_STR(x) GYROCAL_STR2(x)
const char *gyrocal_version_string(void) {
    return GYROCAL_STR(GYROCAL_VERSION_MAJOR) "." GYROCAL_STR(GYROCAL_VERSION_MINOR) "." GYROCAL_STR(
        GYROCAL_VERSION_PATCH);
}

const char *gyrocal_create_error(void) { return gyrocal::create_error_slot().message; }

}  // extern "C"
