// Butterworth low-pass design: analog prototype poles, frequency prewarping, bilinear
// transform, then grouping of poles and zeros into second-order sections. The grouping
// follows the "nearest" rule (poles closest to the unit circle go last, each with its nearest
// zeros) so the sections equal scipy.signal.butter(..., output='sos') section for section;
// that makes our filter a drop-in for the scipy pipeline users already validate against.
#include <algorithm>
#include <cmath>
#include <complex>

#include "internal/butterworth.hpp"
#include "internal/error.hpp"

namespace gyrocal {
namespace {

using cplx = std::complex<double>;

// A small fixed-capacity pool: the design never allocates.
struct Pool {
    cplx item[kButterMaxOrder + 2];
    int count = 0;
    void add(cplx v) { item[count++] = v; }
    // Removes item i keeping the order of the others (ties in nearest() keep the first).
    // std::move, not an index loop: GCC 12 on s390x reports the loop's reads of the pool as
    // maybe-uninitialized, a false positive that -Werror turns into a failed build.
    cplx take(int i) {
        const cplx v = item[i];
        std::move(item + i + 1, item + count, item + i);
        --count;
        return v;
    }
};

bool is_real(cplx v) { return v.imag() == 0.0; }

// Index of the element of pool nearest to target among those of the wanted kind
// (0 any, 1 real only, 2 complex only); -1 if none. Ties keep the first, as a stable sort does.
int nearest(const Pool &pool, cplx target, int kind) {
    int best = -1;
    double best_distance = 0.0;
    for (int i = 0; i < pool.count; ++i) {
        bool real = is_real(pool.item[i]);
        if ((kind == 1 && !real) || (kind == 2 && real)) continue;
        double distance = std::abs(pool.item[i] - target);
        if (best < 0 || distance < best_distance) {
            best = i;
            best_distance = distance;
        }
    }
    return best;
}

// Coefficients of (x - r1)(x - r2) as [1, c1, c2]; a missing root is 0, which pads the
// polynomial on the right the way a section of lower degree is stored.
void monic_quadratic(cplx r1, cplx r2, double *out) {
    out[0] = 1.0;
    out[1] = (-(r1 + r2)).real();
    out[2] = (r1 * r2).real();
}

}  // namespace

double butter_noise_bandwidth(int order, double cutoff_hz) {
    const double x = M_PI / (2.0 * order);
    return cutoff_hz * x / std::sin(x);
}

void butter_lowpass_sos(int order, double cutoff_hz, double sample_rate_hz, double *sos) {
    // Normalised as scipy does: Wn in half-cycles per sample, design at fs = 2.
    const double wn = 2.0 * cutoff_hz / sample_rate_hz;
    const double fs = 2.0;
    const double warped = 2.0 * fs * std::tan(M_PI * wn / fs);
    const double fs2 = 2.0 * fs;

    Pool poles, zeros;
    cplx analog_product(1.0, 0.0);
    for (int m = -order + 1; m < order; m += 2) {
        const cplx prototype = -std::exp(cplx(0.0, M_PI * m / (2.0 * order)));
        const cplx analog = warped * prototype;
        analog_product *= (fs2 - analog);
        poles.add((fs2 + analog) / (fs2 - analog));
        zeros.add(cplx(-1.0, 0.0));
    }
    const double gain = std::pow(warped, order) * (cplx(1.0, 0.0) / analog_product).real();

    // Odd order: a pole and a zero at the origin make every section second order.
    if (order % 2 == 1) {
        poles.add(cplx(0.0, 0.0));
        zeros.add(cplx(0.0, 0.0));
    }
    // Keep one pole of each conjugate pair (the upper one), as the pairing works on those.
    Pool half;
    for (int i = 0; i < poles.count; ++i)
        if (poles.item[i].imag() >= 0.0) half.add(poles.item[i]);
    poles = half;

    const int sections = (order + 1) / 2;
    for (int si = sections - 1; si >= 0; --si) {
        double *row = sos + 6 * si;
        int worst = 0;
        for (int i = 1; i < poles.count; ++i)
            if (std::abs(1.0 - std::abs(poles.item[i])) < std::abs(1.0 - std::abs(poles.item[worst])))
                worst = i;
        const cplx p1 = poles.take(worst);
        cplx p2;
        if (is_real(p1)) {
            int other = -1;
            for (int i = 0; i < poles.count; ++i)
                if (is_real(poles.item[i]) &&
                    (other < 0 || std::abs(std::abs(poles.item[i]) - 1.0) <
                                      std::abs(std::abs(poles.item[other]) - 1.0)))
                    other = i;
            p2 = poles.take(other);  // exists: real poles come in pairs after the padding
        } else {
            p2 = std::conj(p1);
        }
        // Zeros here are all real (-1, and 0 for odd orders): take the nearest two.
        const cplx z1 = zeros.take(nearest(zeros, p1, 0));
        const cplx z2 = zeros.take(nearest(zeros, p1, 1));
        monic_quadratic(z1, z2, row);
        monic_quadratic(p1, p2, row + 3);
    }
    for (int j = 0; j < 3; ++j) sos[j] *= gain;
}

}  // namespace gyrocal

extern "C" {

size_t gyrocal_butter_sections(int order) {
    return (order >= 1 && order <= gyrocal::kButterMaxOrder) ? static_cast<size_t>((order + 1) / 2)
                                                              : 0;
}

gyrocal_status gyrocal_butter_sos(int order, double cutoff_hz, double sample_rate_hz, double *sos,
                                  size_t max_sections, size_t *n_sections) {
    auto &slot = gyrocal::create_error_slot();
    if (!sos || !n_sections) return slot.set(GYROCAL_E_NULL, "gyrocal_butter_sos: sos or n_sections is NULL");
    *n_sections = 0;
    if (order < 1 || order > gyrocal::kButterMaxOrder)
        return slot.set(GYROCAL_E_INVALID_ARG, "gyrocal_butter_sos: order %d is outside 1..%d", order,
                        gyrocal::kButterMaxOrder);
    if (!(sample_rate_hz > 0.0) || !std::isfinite(sample_rate_hz))
        return slot.set(GYROCAL_E_INVALID_ARG, "gyrocal_butter_sos: sample rate %g Hz is not positive",
                        sample_rate_hz);
    if (!(cutoff_hz > 0.0) || !(cutoff_hz < 0.5 * sample_rate_hz))
        return slot.set(GYROCAL_E_INVALID_ARG,
                        "gyrocal_butter_sos: cutoff %g Hz is outside (0, %g) (half the sample rate)",
                        cutoff_hz, 0.5 * sample_rate_hz);
    const size_t needed = gyrocal_butter_sections(order);
    if (max_sections < needed)
        return slot.set(GYROCAL_E_INVALID_ARG,
                        "gyrocal_butter_sos: order %d needs %zu sections, capacity is %zu", order, needed,
                        max_sections);
    gyrocal::butter_lowpass_sos(order, cutoff_hz, sample_rate_hz, sos);
    *n_sections = needed;
    slot.clear();  // as every create: a success leaves ""
    return GYROCAL_OK;
}

}  // extern "C"
