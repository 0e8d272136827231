// Butterworth low-pass design into second-order sections (shared by the C API and the
// estimator's lock-in).
#pragma once

#include <cstddef>

namespace gyrocal {

constexpr int kButterMaxOrder = 8;
constexpr int kButterMaxSections = (kButterMaxOrder + 1) / 2;

// Writes (order + 1) / 2 rows [b0 b1 b2 1 a1 a2] to sos. Arguments must already be valid:
// 1 <= order <= 8, 0 < cutoff_hz < sample_rate_hz / 2.
void butter_lowpass_sos(int order, double cutoff_hz, double sample_rate_hz, double *sos);

// Noise-equivalent bandwidth (Hz) of an analog order-N Butterworth low-pass, cutoff fc:
// integral of |H|^2 over 0..inf = fc (pi / 2N) / sin(pi / 2N).
double butter_noise_bandwidth(int order, double cutoff_hz);

}  // namespace gyrocal
