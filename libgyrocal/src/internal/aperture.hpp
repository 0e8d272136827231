// The gyro sampling aperture (docs/estimators.md, "Sampling aperture"): a gyro sample that is
// the mean rate over [t + e - a, t + e] responds to a rate exp(i w t) with
//     H(f) = sinc(pi f a) exp(i 2 pi f (e - a/2)),    sinc(x) = sin(x) / x,
// the mean of exp(i w s) over the interval divided by exp(i w t): the boxcar's gain, and the
// phase of its centre's offset e - a/2 from the stamp (a delay of a/2 for an increment that
// ends at its stamp). The estimators read the dither-rate coupling from the gyro's phasor at
// the dither frequency, so dividing that phasor (or the coupling factor kappa) by H(f)
// undoes the aperture exactly for the dither line.
#pragma once

#include <cmath>
#include <complex>

#include "gyrocal/gyrocal.h"

namespace gyrocal {

// H(f) for the configured aperture; exactly 1 when none is declared.
inline std::complex<double> aperture_response(const gyrocal_estimator_config &cfg, double f_hz) {
    const double a = cfg.gyro_aperture_s, e = cfg.gyro_aperture_end_s;
    const double x = M_PI * f_hz * a;
    const double gain = x == 0.0 ? 1.0 : std::sin(x) / x;  // sin(x)/x is exact to rounding for small x
    const double phase = 2.0 * M_PI * f_hz * (e - 0.5 * a);  // rad
    return {gain * std::cos(phase), gain * std::sin(phase)};
}

// True when a declared aperture changes the result (else the read-out is left bitwise alone).
inline bool has_aperture(const gyrocal_estimator_config &cfg) {
    return cfg.gyro_aperture_s != 0.0 || cfg.gyro_aperture_end_s != 0.0;
}

}  // namespace gyrocal
