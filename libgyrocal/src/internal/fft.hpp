// Radix-2 complex FFT for the ls line search's periodogram: in place, twiddles tabulated once
// for the largest size (allocated at create), forward sign e^{-2 pi i k n / N} as numpy's.
#pragma once

#include <complex>
#include <cstddef>
#include <vector>

namespace gyrocal {

class Fft {
public:
    // Prepares transforms of every power-of-two size up to max_size (a power of two >= 2).
    void configure(size_t max_size);
    size_t max_size() const { return max_size_; }
    // Forward transform of x[0..n), n a power of two <= max_size().
    void forward(std::complex<double> *x, size_t n) const;

private:
    size_t max_size_ = 0;
    std::vector<std::complex<double>> twiddle_;  // e^{-2 pi i k / max_size}, k < max_size / 2
};

// Smallest power of two >= n (n >= 1).
inline size_t next_pow2(size_t n) {
    size_t p = 1;
    while (p < n) p <<= 1;
    return p;
}

}  // namespace gyrocal
