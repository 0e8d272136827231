// Shared helpers of the libFuzzer harnesses: a front-to-back byte reader (so that seed inputs
// are easy to write, see make_corpus.py) and a check that aborts with a message, which
// libFuzzer reports as a crash together with the input that caused it.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <initializer_list>

#include "gyrocal/gyrocal.h"

namespace fuzz {

// Reads the input front to back; once it is exhausted every read returns 0.
class Reader {
public:
    Reader(const uint8_t *data, size_t size) : data_(data), size_(size) {}

    bool done() const { return pos_ >= size_; }
    size_t left() const { return pos_ < size_ ? size_ - pos_ : 0; }

    uint8_t u8() { return pos_ < size_ ? data_[pos_++] : 0; }
    // Little-endian; every read is sequenced (operand order is unspecified in C++).
    uint16_t u16() {
        const unsigned lo = u8();
        const unsigned hi = u8();
        return static_cast<uint16_t>(lo | (hi << 8));
    }
    uint32_t u32() {
        const uint32_t lo = u16();
        const uint32_t hi = u16();
        return lo | (hi << 16);
    }
    int32_t i32() {
        const uint32_t u = u32();
        int32_t v;
        std::memcpy(&v, &u, sizeof v);
        return v;
    }
    int8_t i8() {
        const uint8_t u = u8();
        int8_t v;
        std::memcpy(&v, &u, sizeof v);
        return v;
    }
    // Any bit pattern: NaN, infinities, subnormals, huge and negative values included.
    double f64() {
        uint64_t u = 0;
        for (int i = 0; i < 8; ++i) u |= static_cast<uint64_t>(u8()) << (8 * i);
        double v;
        std::memcpy(&v, &u, sizeof v);
        return v;
    }

private:
    const uint8_t *data_;
    size_t size_;
    size_t pos_ = 0;
};

[[noreturn]] inline void fail(const char *file, int line, const char *expr, const char *what) {
    std::fprintf(stderr, "%s:%d: invariant violated: %s (%s)\n", file, line, expr, what);
    std::abort();
}

#define FUZZ_CHECK(cond, what) \
    do {                       \
        if (!(cond)) ::fuzz::fail(__FILE__, __LINE__, #cond, (what)); \
    } while (0)

inline bool valid_status(gyrocal_status s) {
    const int v = static_cast<int>(s);
    return v >= GYROCAL_OK && v <= GYROCAL_E_IMAGE_FIELD;
}

// The status is one of the listed codes (and never INTERNAL, which means a bug).
template <class... Codes>
bool status_in(gyrocal_status s, Codes... codes) {
    if (!valid_status(s)) return false;
    bool hit = false;
    for (gyrocal_status c : {codes...}) hit = hit || (s == c);
    return hit;
}

// A message buffer is a NUL-terminated string shorter than the library's 256-byte slots.
inline bool is_message(const char *m) {
    if (m == nullptr) return false;
    for (size_t i = 0; i < 256; ++i)
        if (m[i] == '\0') return true;
    return false;
}

// Equal bit patterns, or both NaN (NaN payloads may differ between instruction sequences).
inline bool same_double(double a, double b) {
    return std::memcmp(&a, &b, sizeof a) == 0 || (std::isnan(a) && std::isnan(b));
}

}  // namespace fuzz
