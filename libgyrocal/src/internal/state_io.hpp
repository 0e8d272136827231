// Field-by-field byte streams for the estimator's saved state (estimator_state.cpp,
// docs/estimators.md "Pickling"). Values are written in the host's own representation: the
// blob is only ever read back by the same library build (its header checks that), so there
// is no byte swapping and no format to keep stable. A Reader never reads past its buffer;
// its first failure is kept (with a static message naming the field) and every later read
// fails too, so a load can check once at the end of a class.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstring>
#include <type_traits>
#include <vector>

namespace gyrocal {

class StateWriter {
public:
    // buf == nullptr: count only (state_size). Otherwise bytes go to buf[0 .. cap); a write
    // that would pass cap writes nothing and marks the writer overflowed.
    StateWriter(unsigned char *buf, size_t cap) : buf_(buf), cap_(cap) {}

    size_t size() const { return pos_; }
    bool overflowed() const { return overflow_; }

    template <class T>
    void put(const T &v) {
        static_assert(std::is_arithmetic<T>::value, "scalars only: structs have padding");
        bytes(&v, sizeof v);
    }
    void put_bool(bool v) { put(static_cast<std::uint8_t>(v ? 1 : 0)); }
    // n values, no length (the reader knows n from the configuration).
    template <class T>
    void put_array(const T *v, size_t n) {
        static_assert(std::is_arithmetic<T>::value, "scalars only");
        bytes(v, n * sizeof(T));
    }
    // The first n entries of a vector as length + data.
    template <class T>
    void put_vector(const std::vector<T> &v, size_t n) {
        put(static_cast<std::uint64_t>(n));
        put_array(v.data(), n);
    }

private:
    void bytes(const void *p, size_t n) {
        if (n == 0) return;
        if (buf_ != nullptr) {
            if (overflow_ || n > cap_ - pos_ || pos_ > cap_) {
                overflow_ = true;
            } else {
                std::memcpy(buf_ + pos_, p, n);
            }
        }
        pos_ += n;
    }

    unsigned char *buf_;
    size_t cap_;
    size_t pos_ = 0;
    bool overflow_ = false;
};

class StateReader {
public:
    StateReader(const unsigned char *data, size_t size) : data_(data), size_(size) {}

    bool ok() const { return error_ == nullptr; }
    bool at_end() const { return pos_ == size_; }
    // The first failure, e.g. "BlockRegression: block index out of range" (static text).
    const char *error() const { return error_ ? error_ : ""; }
    // Records a failure (the first one wins); returns false for `return r.fail("...")`.
    bool fail(const char *what) {
        if (error_ == nullptr) error_ = what;
        return false;
    }

    template <class T>
    bool get(T &v) {
        static_assert(std::is_arithmetic<T>::value && !std::is_same<T, bool>::value,
                      "scalars only; bools through get_bool");
        return bytes(&v, sizeof v);
    }
    // A bool is one byte 0 or 1: any other value is refused (loading it would be undefined).
    bool get_bool(bool &v) {
        std::uint8_t b = 0;
        if (!get(b)) return false;
        if (b > 1) return fail("a boolean byte is neither 0 nor 1");
        v = b == 1;
        return true;
    }
    template <class T>
    bool get_array(T *v, size_t n) {
        static_assert(std::is_arithmetic<T>::value && !std::is_same<T, bool>::value, "scalars only");
        // Checked before n * sizeof(T) is formed, so that product cannot overflow.
        if (error_ == nullptr && n > (size_ - pos_) / sizeof(T))
            return fail("the state ends early (truncated payload)");
        if (error_ != nullptr) return false;
        return bytes(v, n * sizeof(T));
    }
    // Length + data into v[0 .. n): n must be <= max_n and <= v.size() (the sizes the fresh
    // estimator's configuration allocated). The entries past n are left as they are.
    template <class T>
    bool get_vector(std::vector<T> &v, size_t max_n, size_t &n, const char *what) {
        std::uint64_t len = 0;
        if (!get(len)) return false;
        if (len > max_n || len > v.size()) return fail(what);
        n = static_cast<size_t>(len);
        return get_array(v.data(), n);
    }

private:
    bool bytes(void *p, size_t n) {
        if (error_ != nullptr) {
            std::memset(p, 0, n);
            return false;
        }
        if (n > size_ - pos_) {
            std::memset(p, 0, n);
            return fail("the state ends early (truncated payload)");
        }
        if (n > 0) std::memcpy(p, data_ + pos_, n);
        pos_ += n;
        return true;
    }

    const unsigned char *data_;
    size_t size_;
    size_t pos_ = 0;
    const char *error_ = nullptr;
};

}  // namespace gyrocal
