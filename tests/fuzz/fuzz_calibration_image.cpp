// libFuzzer harness of the calibration image reader and writer (calibration_image.cpp).
//
// Input: the first byte selects the mode.
//   mode 0: the rest is a buffer handed to gyrocal_calibration_image_read as it is;
//   mode 1: the rest is a list of (offset u16, value u8) edits applied to a valid image, whose
//           CRC-32 is then re-stamped (so content checks behind the CRC are reached);
//   mode 2: the rest fills a gyrocal_calibration field by field (near-valid values, raw
//           doubles, NaN) for gyrocal_calibration_image_write.
// Invariants: the status is one of the documented image statuses and comes with a message;
// a failed read leaves cal untouched, a failed write leaves buf untouched with *written 0;
// an accepted image re-encodes to exactly the same bytes; a written image reads back to the
// same fields bitwise and re-encodes identically.
#include <cmath>
#include <cstring>

#include "fuzz_input.hpp"

namespace {

using fuzz::Reader;
constexpr size_t kN = GYROCAL_CALIBRATION_IMAGE_SIZE;

uint32_t crc32(const unsigned char *p, size_t n) {
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; ++i) {
        c ^= p[i];
        for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return ~c;
}

void base_calibration(gyrocal_calibration &cal) {
    std::memset(&cal, 0, sizeof cal);
    const double m[9] = {1.0, 3e-4, -2e-4, 1.7e-4, 1.0, 2.8e-4, -1.3e-4, 2.4e-4, 1.0};
    for (int i = 0; i < 9; ++i) cal.forward_model_M[i] = m[i];
    // C = M^-1 by cofactors
    const double *a = m;
    const double det = a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) +
                       a[2] * (a[3] * a[7] - a[4] * a[6]);
    double *c = cal.correction_C;
    c[0] = (a[4] * a[8] - a[5] * a[7]) / det;
    c[1] = (a[2] * a[7] - a[1] * a[8]) / det;
    c[2] = (a[1] * a[5] - a[2] * a[4]) / det;
    c[3] = (a[5] * a[6] - a[3] * a[8]) / det;
    c[4] = (a[0] * a[8] - a[2] * a[6]) / det;
    c[5] = (a[2] * a[3] - a[0] * a[5]) / det;
    c[6] = (a[3] * a[7] - a[4] * a[6]) / det;
    c[7] = (a[1] * a[6] - a[0] * a[7]) / det;
    c[8] = (a[0] * a[4] - a[1] * a[3]) / det;
    const int row[6] = {0, 0, 1, 1, 2, 2}, col[6] = {1, 2, 0, 2, 0, 1};
    for (int p = 0; p < 6; ++p) {
        cal.misalignment_rad[p] = m[3 * row[p] + col[p]];  // scale unobservable: |M_i| = 1
        cal.misalignment_std_rad[p] = 1e-6;
    }
    cal.observable = 0x3Fu;
    for (int i = 0; i < 3; ++i) {
        cal.scale_factor[i] = cal.scale_factor_std[i] = NAN;
        cal.bias_rad_s[i] = NAN;
    }
    cal.created_unix_us = 1715933551402113LL;
    std::strcpy(cal.source, "fuzz");
}

bool is_image_status(gyrocal_status s) {
    return fuzz::status_in(s, GYROCAL_OK, GYROCAL_E_IMAGE_SIZE, GYROCAL_E_IMAGE_MAGIC,
                           GYROCAL_E_IMAGE_BYTE_ORDER, GYROCAL_E_IMAGE_VERSION,
                           GYROCAL_E_IMAGE_CRC, GYROCAL_E_IMAGE_MATRIX,
                           GYROCAL_E_IMAGE_NOT_INVERSE, GYROCAL_E_IMAGE_FIELD);
}

bool same_cal(const gyrocal_calibration &a, const gyrocal_calibration &b) {
    for (int i = 0; i < 9; ++i) {
        if (!fuzz::same_double(a.forward_model_M[i], b.forward_model_M[i]) ||
            !fuzz::same_double(a.correction_C[i], b.correction_C[i]))
            return false;
    }
    for (int i = 0; i < 6; ++i) {
        if (!fuzz::same_double(a.misalignment_rad[i], b.misalignment_rad[i]) ||
            !fuzz::same_double(a.misalignment_std_rad[i], b.misalignment_std_rad[i]))
            return false;
    }
    for (int i = 0; i < 3; ++i) {
        if (!fuzz::same_double(a.scale_factor[i], b.scale_factor[i]) ||
            !fuzz::same_double(a.scale_factor_std[i], b.scale_factor_std[i]) ||
            !fuzz::same_double(a.bias_rad_s[i], b.bias_rad_s[i]))
            return false;
    }
    return a.observable == b.observable && a.created_unix_us == b.created_unix_us &&
           std::strcmp(a.source, b.source) == 0;
}

// Reads buf; checks the invariants of a read.
void check_read(const unsigned char *buf, size_t len) {
    gyrocal_calibration cal, sentinel;
    std::memset(&cal, 0xA5, sizeof cal);
    std::memcpy(&sentinel, &cal, sizeof cal);
    const gyrocal_status st = gyrocal_calibration_image_read(buf, len, &cal);
    FUZZ_CHECK(is_image_status(st), "read status");
    FUZZ_CHECK(fuzz::is_message(gyrocal_create_error()), "message");
    if (st != GYROCAL_OK) {
        FUZZ_CHECK(gyrocal_create_error()[0] != '\0', "a failure has a message");
        FUZZ_CHECK(std::memcmp(&cal, &sentinel, sizeof cal) == 0, "failed read leaves cal");
        return;
    }
    FUZZ_CHECK(len == kN, "only a full image is accepted");
    unsigned char again[kN];
    size_t written = 0;
    FUZZ_CHECK(gyrocal_calibration_image_write(&cal, again, kN, &written) == GYROCAL_OK,
               "an accepted image can be written");
    FUZZ_CHECK(written == kN && std::memcmp(again, buf, kN) == 0, "re-encodes bitwise");
}

void fill_calibration(Reader &in, gyrocal_calibration &cal) {
    base_calibration(cal);
    double *fields[] = {cal.forward_model_M, cal.correction_C, cal.misalignment_rad,
                        cal.misalignment_std_rad, cal.scale_factor, cal.scale_factor_std,
                        cal.bias_rad_s};
    const int sizes[] = {9, 9, 6, 6, 3, 3, 3};
    const int edits = in.u8() % 8;
    for (int e = 0; e < edits && !in.done(); ++e) {
        const int f = in.u8() % 7;
        const int i = in.u8() % sizes[f];
        switch (in.u8() % 4) {
        case 0: fields[f][i] = in.f64(); break;
        case 1: fields[f][i] += 1e-9 * in.i8(); break;
        case 2: fields[f][i] = NAN; break;
        default: fields[f][i] = 0.0; break;
        }
    }
    if (in.u8() & 1) cal.observable = in.u32();
    if (in.u8() & 1) cal.created_unix_us = static_cast<int64_t>(in.u32()) - 1000;
    if (in.u8() & 1) {
        const size_t n = in.u8() % (sizeof cal.source + 1);
        for (size_t i = 0; i < n && i < sizeof cal.source; ++i) cal.source[i] = static_cast<char>(in.u8());
    }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    if (size == 0) return 0;
    const uint8_t mode = data[0] % 3;
    if (mode == 0) {
        check_read(data + 1, size - 1);
        return 0;
    }
    Reader in(data + 1, size - 1);
    if (mode == 1) {
        gyrocal_calibration cal;
        base_calibration(cal);
        unsigned char img[kN];
        FUZZ_CHECK(gyrocal_calibration_image_write(&cal, img, kN, nullptr) == GYROCAL_OK, "base");
        while (!in.done()) {
            const uint16_t off = in.u16();
            const uint8_t v = in.u8();
            img[off % kN] = v;
        }
        const uint32_t c = crc32(img, kN - 4);
        for (int i = 0; i < 4; ++i) img[kN - 4 + i] = static_cast<unsigned char>((c >> (8 * i)) & 0xFFu);
        check_read(img, kN);
        return 0;
    }
    gyrocal_calibration cal;
    fill_calibration(in, cal);
    unsigned char buf[kN + 8], sentinel[kN + 8];
    std::memset(buf, 0x3C, sizeof buf);
    std::memcpy(sentinel, buf, sizeof buf);
    const size_t len = (in.u8() & 1) ? kN + 8 : kN - 1 + (in.u8() % 2);
    size_t written = 7;
    const gyrocal_status st = gyrocal_calibration_image_write(&cal, buf, len, &written);
    FUZZ_CHECK(is_image_status(st), "write status");
    if (st != GYROCAL_OK) {
        FUZZ_CHECK(written == 0 && std::memcmp(buf, sentinel, sizeof buf) == 0, "failed write");
        FUZZ_CHECK(gyrocal_create_error()[0] != '\0', "a failure has a message");
        return 0;
    }
    FUZZ_CHECK(written == kN && len >= kN, "written size");
    FUZZ_CHECK(std::memcmp(buf + kN, sentinel + kN, sizeof buf - kN) == 0, "nothing past");
    gyrocal_calibration back;
    FUZZ_CHECK(gyrocal_calibration_image_read(buf, kN, &back) == GYROCAL_OK, "reads back");
    FUZZ_CHECK(same_cal(back, cal), "same fields");
    check_read(buf, kN);
    return 0;
}
