// The calibration image: a fixed 480-byte little-endian layout that firmware reads from flash
// or a memory buffer (docs/file-formats.md, "Calibration image"). Every field is serialised
// byte by byte from its integer value, never by copying a struct, so the image is the same
// on every host byte order, alignment and compiler padding.
#include <cmath>
#include <cstdint>
#include <cstring>
#include <limits>

#include "internal/calibration_image.hpp"
#include "internal/error.hpp"

static_assert(std::numeric_limits<double>::is_iec559,
              "the image stores IEEE-754 binary64 values");

namespace gyrocal {
namespace image {

namespace {

constexpr std::uint32_t kObservableMask = 0x1FFu;  // 6 angles + 3 scale factors

void put_u16(unsigned char *p, std::uint16_t v) {
    p[0] = static_cast<unsigned char>(v & 0xFFu);
    p[1] = static_cast<unsigned char>(v >> 8);
}
void put_u32(unsigned char *p, std::uint32_t v) {
    for (int i = 0; i < 4; ++i) p[i] = static_cast<unsigned char>((v >> (8 * i)) & 0xFFu);
}
void put_u64(unsigned char *p, std::uint64_t v) {
    for (int i = 0; i < 8; ++i) p[i] = static_cast<unsigned char>((v >> (8 * i)) & 0xFFu);
}
std::uint16_t get_u16(const unsigned char *p) {
    return static_cast<std::uint16_t>(p[0] | (p[1] << 8));
}
std::uint32_t get_u32(const unsigned char *p) {
    std::uint32_t v = 0;
    for (int i = 3; i >= 0; --i) v = (v << 8) | p[i];
    return v;
}
std::uint64_t get_u64(const unsigned char *p) {
    std::uint64_t v = 0;
    for (int i = 7; i >= 0; --i) v = (v << 8) | p[i];
    return v;
}
// A double's bit pattern as an integer (scalar copy, so byte order of the host cancels out).
void put_f64(unsigned char *p, double d) {
    std::uint64_t bits;
    std::memcpy(&bits, &d, sizeof bits);
    put_u64(p, bits);
}
double get_f64(const unsigned char *p) {
    const std::uint64_t bits = get_u64(p);
    double d;
    std::memcpy(&d, &bits, sizeof d);
    return d;
}
void put_f64s(unsigned char *p, const double *v, int n) {
    for (int i = 0; i < n; ++i) put_f64(p + 8 * i, v[i]);
}
void get_f64s(const unsigned char *p, double *v, int n) {
    for (int i = 0; i < n; ++i) v[i] = get_f64(p + 8 * i);
}

double det3(const double *a) {
    return a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) +
           a[2] * (a[3] * a[7] - a[4] * a[6]);
}

// Finite and |det| above 1e-12 of the scale max|a|^3: not singular to working precision.
bool usable_matrix(const double *a) {
    double scale = 0.0;
    for (int i = 0; i < 9; ++i) {
        if (!std::isfinite(a[i])) return false;
        scale = std::fmax(scale, std::fabs(a[i]));
    }
    const double d = det3(a);
    return scale > 0.0 && std::isfinite(d) && std::fabs(d) > 1e-12 * scale * scale * scale;
}

const char *const kAngleNames[6] = {"xy", "xz", "yx", "yz", "zx", "zy"};
const int kAngleRow[6] = {0, 0, 1, 1, 2, 2};
const int kAngleCol[6] = {1, 2, 0, 2, 0, 1};

}  // namespace

gyrocal_status check_content(const gyrocal_calibration &cal, ErrorSlot &err, const char *fn) {
    const double *M = cal.forward_model_M;
    const double *C = cal.correction_C;
    if (!usable_matrix(M)) {
        return err.set(GYROCAL_E_IMAGE_MATRIX, "%s: forward model M is non-finite or singular", fn);
    }
    if (!usable_matrix(C)) {
        return err.set(GYROCAL_E_IMAGE_MATRIX, "%s: correction C is non-finite or singular", fn);
    }
    double worst = 0.0;
    for (int i = 0; i < 3; ++i) {
        for (int j = 0; j < 3; ++j) {
            const double p = M[3 * i] * C[j] + M[3 * i + 1] * C[3 + j] + M[3 * i + 2] * C[6 + j];
            worst = std::fmax(worst, std::fabs(p - (i == j ? 1.0 : 0.0)));
        }
    }
    if (!(worst <= GYROCAL_CALIBRATION_INVERSE_TOL)) {
        return err.set(GYROCAL_E_IMAGE_NOT_INVERSE,
                       "%s: M and C are not inverses: max |(M C - I)_ij| = %.3g > %.0e", fn,
                       worst, GYROCAL_CALIBRATION_INVERSE_TOL);
    }
    if ((cal.observable & ~kObservableMask) != 0u) {
        return err.set(GYROCAL_E_IMAGE_FIELD, "%s: unknown observability bits 0x%x", fn,
                       static_cast<unsigned>(cal.observable & ~kObservableMask));
    }
    // Row norms as the solver defines the angles: m_ij = M[i][j] / |M_i|, |M_i| = 1 + k_i,
    // taken as 1 when k_i is unobservable.
    double norm[3];
    for (int i = 0; i < 3; ++i) {
        const bool obs = (cal.observable & (GYROCAL_OBS_SCALE_X << i)) != 0u;
        const double *r = M + 3 * i;
        norm[i] = obs ? std::sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) : 1.0;
        const double k = cal.scale_factor[i], ks = cal.scale_factor_std[i];
        if (obs) {
            if (!std::isfinite(k) || !std::isfinite(ks) || ks < 0.0) {
                return err.set(GYROCAL_E_IMAGE_FIELD,
                               "%s: observable scale factor k_%c or its sigma is not finite", fn,
                               "xyz"[i]);
            }
            if (!(std::fabs(k - (norm[i] - 1.0)) <= kAgreementTol)) {
                return err.set(GYROCAL_E_IMAGE_FIELD,
                               "%s: scale factor k_%c = %.9g disagrees with |M_%c| - 1 = %.9g",
                               fn, "xyz"[i], k, "xyz"[i], norm[i] - 1.0);
            }
        } else if (!std::isnan(k) || !std::isnan(ks)) {
            return err.set(GYROCAL_E_IMAGE_FIELD,
                           "%s: unobservable scale factor k_%c must be NaN (with its sigma)", fn,
                           "xyz"[i]);
        }
    }
    for (int p = 0; p < 6; ++p) {
        const double m = cal.misalignment_rad[p], s = cal.misalignment_std_rad[p];
        const bool obs = (cal.observable & (1u << p)) != 0u;
        if (!std::isfinite(m)) {
            return err.set(GYROCAL_E_IMAGE_FIELD, "%s: angle m_%s is not finite", fn,
                           kAngleNames[p]);
        }
        if (obs ? (!std::isfinite(s) || s < 0.0) : !std::isnan(s)) {
            return err.set(GYROCAL_E_IMAGE_FIELD, "%s: sigma of m_%s must be %s", fn,
                           kAngleNames[p], obs ? "finite and >= 0" : "NaN (unobservable)");
        }
        if (obs) {
            const int i = kAngleRow[p], j = kAngleCol[p];
            const double from_m = M[3 * i + j] / norm[i];
            if (!(std::fabs(m - from_m) <= kAgreementTol)) {
                return err.set(GYROCAL_E_IMAGE_FIELD,
                               "%s: angle m_%s = %.9g rad disagrees with M (%.9g rad)", fn,
                               kAngleNames[p], m, from_m);
            }
        }
    }
    const double *b = cal.bias_rad_s;
    const int finite_bias = std::isfinite(b[0]) + std::isfinite(b[1]) + std::isfinite(b[2]);
    const int nan_bias = std::isnan(b[0]) + std::isnan(b[1]) + std::isnan(b[2]);
    if (finite_bias != 3 && nan_bias != 3) {
        return err.set(GYROCAL_E_IMAGE_FIELD,
                       "%s: bias must be three finite values or three NaN (not estimated)", fn);
    }
    if (cal.created_unix_us < 0) {
        return err.set(GYROCAL_E_IMAGE_FIELD, "%s: creation time %lld us is before 1970", fn,
                       static_cast<long long>(cal.created_unix_us));
    }
    const void *nul = std::memchr(cal.source, '\0', sizeof cal.source);
    if (nul == nullptr) {
        return err.set(GYROCAL_E_IMAGE_FIELD, "%s: source is not NUL-terminated within %d bytes",
                       fn, GYROCAL_CALIBRATION_SOURCE_SIZE);
    }
    return GYROCAL_OK;
}

}  // namespace image
}  // namespace gyrocal

using namespace gyrocal::image;

extern "C" {

gyrocal_status gyrocal_calibration_image_read(const void *buf, size_t len,
                                              gyrocal_calibration *cal) {
    gyrocal::ErrorSlot &err = gyrocal::create_error_slot();
    err.clear();  // as every create: a success leaves ""
    static const char *const fn = "gyrocal_calibration_image_read";
    if (buf == nullptr) return err.set(GYROCAL_E_NULL, "%s: buf is NULL", fn);
    if (cal == nullptr) return err.set(GYROCAL_E_NULL, "%s: cal is NULL", fn);
    const unsigned char *p = static_cast<const unsigned char *>(buf);
    if (len < kHeaderSize) {
        return err.set(GYROCAL_E_IMAGE_SIZE, "%s: %zu bytes, shorter than the %zu-byte header",
                       fn, len, kHeaderSize);
    }
    if (std::memcmp(p + kOffMagic, kMagic, sizeof kMagic) != 0) {
        return err.set(GYROCAL_E_IMAGE_MAGIC, "%s: bad magic: not a gyrocal calibration image",
                       fn);
    }
    const std::uint16_t bom = get_u16(p + kOffByteOrder);
    if (bom != kByteOrderMark) {
        return err.set(GYROCAL_E_IMAGE_BYTE_ORDER,
                       "%s: byte order marker 0x%04x, expected 0x%04x (the layout is little "
                       "endian; this image was written byte-swapped)",
                       fn, bom, kByteOrderMark);
    }
    const std::uint16_t version = get_u16(p + kOffVersion);
    if (version != GYROCAL_CALIBRATION_IMAGE_VERSION) {
        return err.set(GYROCAL_E_IMAGE_VERSION,
                       "%s: unknown image layout version %u (this library reads version %d)", fn,
                       version, GYROCAL_CALIBRATION_IMAGE_VERSION);
    }
    const std::uint32_t declared = get_u32(p + kOffSize);
    if (declared != GYROCAL_CALIBRATION_IMAGE_SIZE || len != GYROCAL_CALIBRATION_IMAGE_SIZE) {
        return err.set(GYROCAL_E_IMAGE_SIZE,
                       "%s: wrong size: buffer %zu bytes, image header says %lu, version %d "
                       "images are %d bytes",
                       fn, len, static_cast<unsigned long>(declared),
                       GYROCAL_CALIBRATION_IMAGE_VERSION, GYROCAL_CALIBRATION_IMAGE_SIZE);
    }
    const std::uint32_t stored = get_u32(p + kOffCrc);
    const std::uint32_t actual = gyrocal::crc32(p, kOffCrc);
    if (stored != actual) {
        return err.set(GYROCAL_E_IMAGE_CRC, "%s: CRC-32 mismatch: image says 0x%08lx, bytes give "
                       "0x%08lx (corrupted or truncated)", fn, static_cast<unsigned long>(stored),
                       static_cast<unsigned long>(actual));
    }
    if (get_u32(p + kOffReserved1) != 0u || get_u32(p + kOffReserved2) != 0u) {
        return err.set(GYROCAL_E_IMAGE_FIELD, "%s: reserved bytes are not zero", fn);
    }

    gyrocal_calibration out;
    std::memset(&out, 0, sizeof out);
    out.struct_size = sizeof out;
    out.observable = get_u32(p + kOffObservable);
    get_f64s(p + kOffM, out.forward_model_M, 9);
    get_f64s(p + kOffC, out.correction_C, 9);
    get_f64s(p + kOffBias, out.bias_rad_s, 3);
    get_f64s(p + kOffAngles, out.misalignment_rad, 6);
    get_f64s(p + kOffAngleStd, out.misalignment_std_rad, 6);
    get_f64s(p + kOffScale, out.scale_factor, 3);
    get_f64s(p + kOffScaleStd, out.scale_factor_std, 3);
    out.created_unix_us = static_cast<std::int64_t>(get_u64(p + kOffCreated));
    std::memcpy(out.source, p + kOffSource, kSourceSize);
    const double nan = std::numeric_limits<double>::quiet_NaN();
    for (auto &row : out.row_covariance) {
        for (double &v : row) v = nan;
    }
    out.chi2 = nan;
    // The source field must be NUL-padded after its text, so that decoding and re-encoding
    // gives back the same bytes (checked before check_content looks for the NUL).
    const void *nul = std::memchr(out.source, '\0', kSourceSize);
    if (nul != nullptr) {
        const std::size_t used = static_cast<std::size_t>(static_cast<const char *>(nul) - out.source);
        for (std::size_t i = used; i < kSourceSize; ++i) {
            if (out.source[i] != '\0') {
                return err.set(GYROCAL_E_IMAGE_FIELD,
                               "%s: source has non-zero bytes after its terminating NUL", fn);
            }
        }
    }
    const gyrocal_status st = check_content(out, err, fn);
    if (st != GYROCAL_OK) return st;
    *cal = out;
    return GYROCAL_OK;
}

gyrocal_status gyrocal_calibration_image_write(const gyrocal_calibration *cal, void *buf,
                                               size_t len, size_t *written) {
    gyrocal::ErrorSlot &err = gyrocal::create_error_slot();
    err.clear();  // as every create: a success leaves ""
    static const char *const fn = "gyrocal_calibration_image_write";
    if (written != nullptr) *written = 0;
    if (cal == nullptr) return err.set(GYROCAL_E_NULL, "%s: cal is NULL", fn);
    if (buf == nullptr) return err.set(GYROCAL_E_NULL, "%s: buf is NULL", fn);
    if (len < GYROCAL_CALIBRATION_IMAGE_SIZE) {
        return err.set(GYROCAL_E_IMAGE_SIZE, "%s: buffer of %zu bytes is smaller than the %d-byte "
                       "image", fn, len, GYROCAL_CALIBRATION_IMAGE_SIZE);
    }
    const gyrocal_status st = check_content(*cal, err, fn);
    if (st != GYROCAL_OK) return st;

    // Build the whole image aside, then copy: buf is only touched by a complete image.
    unsigned char img[GYROCAL_CALIBRATION_IMAGE_SIZE];
    std::memset(img, 0, sizeof img);
    std::memcpy(img + kOffMagic, kMagic, sizeof kMagic);
    put_u16(img + kOffVersion, GYROCAL_CALIBRATION_IMAGE_VERSION);
    put_u16(img + kOffByteOrder, kByteOrderMark);
    put_u32(img + kOffSize, GYROCAL_CALIBRATION_IMAGE_SIZE);
    put_u32(img + kOffObservable, cal->observable);
    put_f64s(img + kOffM, cal->forward_model_M, 9);
    put_f64s(img + kOffC, cal->correction_C, 9);
    put_f64s(img + kOffBias, cal->bias_rad_s, 3);
    put_f64s(img + kOffAngles, cal->misalignment_rad, 6);
    put_f64s(img + kOffAngleStd, cal->misalignment_std_rad, 6);
    put_f64s(img + kOffScale, cal->scale_factor, 3);
    put_f64s(img + kOffScaleStd, cal->scale_factor_std, 3);
    put_u64(img + kOffCreated, static_cast<std::uint64_t>(cal->created_unix_us));
    // Text up to the NUL, zeros after it (bytes past the NUL in cal->source are not copied).
    const std::size_t used = std::strlen(cal->source);  // check_content found the NUL
    std::memcpy(img + kOffSource, cal->source, used);
    put_u32(img + kOffCrc, gyrocal::crc32(img, kOffCrc));
    std::memcpy(buf, img, sizeof img);
    if (written != nullptr) *written = sizeof img;
    return GYROCAL_OK;
}

}  // extern "C"
