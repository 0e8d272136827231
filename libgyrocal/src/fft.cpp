// Radix-2 decimation-in-time FFT (bit reversal, then log2 N butterfly passes).
#include <cmath>
#include <utility>

#include "internal/fft.hpp"

namespace gyrocal {

void Fft::configure(size_t max_size) {
    max_size_ = max_size;
    twiddle_.assign(max_size / 2, std::complex<double>(1.0, 0.0));
    for (size_t k = 0; k < max_size / 2; ++k) {
        const double a = -2.0 * M_PI * static_cast<double>(k) / static_cast<double>(max_size);
        twiddle_[k] = std::complex<double>(std::cos(a), std::sin(a));
    }
}

void Fft::forward(std::complex<double> *x, size_t n) const {
    for (size_t i = 1, j = 0; i < n; ++i) {
        size_t bit = n >> 1;
        for (; j & bit; bit >>= 1) j ^= bit;
        j ^= bit;
        if (i < j) std::swap(x[i], x[j]);
    }
    for (size_t len = 2; len <= n; len <<= 1) {
        const size_t half = len / 2, step = max_size_ / len;
        for (size_t start = 0; start < n; start += len) {
            for (size_t k = 0; k < half; ++k) {
                const std::complex<double> t = twiddle_[k * step] * x[start + k + half];
                x[start + k + half] = x[start + k] - t;
                x[start + k] += t;
            }
        }
    }
}

}  // namespace gyrocal
