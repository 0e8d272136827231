/* The calibration image (docs/file-formats.md): the byte layout checked field by field
 * against an independent encoder written here (explicit little-endian bytes, a bitwise
 * CRC-32), write -> read -> write bitwise, every bad-input class with its own status and
 * message, and the golden image written on x86-64 by the Python writer read back exactly on
 * whatever target this test runs (the cross-test runs it on big-endian s390x). */
#include <gyrocal/gyrocal.h>

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>

#include "golden/calibration_image_v1.h"
#include "testing.h"

enum { N = GYROCAL_CALIBRATION_IMAGE_SIZE };

/* ---- independent encoder: values -> little-endian bytes by arithmetic ---------------- */

static uint32_t ref_crc32(const unsigned char *p, size_t n) {
    uint32_t c = 0xFFFFFFFFu;
    size_t i;
    int k;
    for (i = 0; i < n; ++i) {
        c ^= p[i];
        for (k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return ~c;
}

static uint64_t le_bytes(const unsigned char *p, int n) {
    uint64_t v = 0;
    int i;
    for (i = n - 1; i >= 0; --i) v = (v << 8) | p[i];
    return v;
}

static void set_le(unsigned char *p, uint64_t v, int n) {
    int i;
    for (i = 0; i < n; ++i) p[i] = (unsigned char)((v >> (8 * i)) & 0xFFu);
}

/* binary64 bit pattern of a finite double by frexp/ldexp, not by reinterpretation. */
static uint64_t f64_bits(double d) {
    uint64_t sign = 0, mant;
    int e;
    double f;
    if (isnan(d)) return 0; /* not used on NaN: callers compare NaN separately */
    if (signbit(d)) {
        sign = 1;
        d = -d;
    }
    if (d == 0.0) return sign << 63;
    f = frexp(d, &e);                       /* d = f 2^e, f in [0.5, 1) */
    mant = (uint64_t)ldexp(f, 53);          /* 53-bit significand, top bit set */
    return (sign << 63) | ((uint64_t)(e - 1 + 1023) << 52) | (mant & ((1ull << 52) - 1));
}

static void refresh_crc(unsigned char *img) { set_le(img + 476, ref_crc32(img, 476), 4); }

/* ---- a realistic calibration: angles and scale factors -> M, C = M^-1 ---------------- */

static void invert3(const double *a, double *inv) {
    double det = a[0] * (a[4] * a[8] - a[5] * a[7]) - a[1] * (a[3] * a[8] - a[5] * a[6]) +
                 a[2] * (a[3] * a[7] - a[4] * a[6]);
    inv[0] = (a[4] * a[8] - a[5] * a[7]) / det;
    inv[1] = (a[2] * a[7] - a[1] * a[8]) / det;
    inv[2] = (a[1] * a[5] - a[2] * a[4]) / det;
    inv[3] = (a[5] * a[6] - a[3] * a[8]) / det;
    inv[4] = (a[0] * a[8] - a[2] * a[6]) / det;
    inv[5] = (a[2] * a[3] - a[0] * a[5]) / det;
    inv[6] = (a[3] * a[7] - a[4] * a[6]) / det;
    inv[7] = (a[1] * a[6] - a[0] * a[7]) / det;
    inv[8] = (a[0] * a[4] - a[1] * a[3]) / det;
}

static const int ROW[6] = {0, 0, 1, 1, 2, 2};
static const int COL[6] = {1, 2, 0, 2, 0, 1};

static void make_calibration(gyrocal_calibration *cal, int scale_observable) {
    const double arcsec = 3.14159265358979323846 / 648000.0;
    const double m[6] = {62.0, -41.0, 34.9, 58.0, -27.0, 49.0};
    const double k[3] = {120e-6, -80e-6, 60e-6};
    int p, i;
    memset(cal, 0, sizeof *cal);
    cal->struct_size = sizeof *cal;
    for (i = 0; i < 9; ++i) cal->forward_model_M[i] = (i % 4 == 0) ? 1.0 : 0.0;
    for (p = 0; p < 6; ++p) cal->forward_model_M[3 * ROW[p] + COL[p]] = m[p] * arcsec;
    for (i = 0; i < 3; ++i) {
        double *r = cal->forward_model_M + 3 * i, s2 = 0.0, g;
        int j;
        for (j = 0; j < 3; ++j) s2 += (j == i) ? 0.0 : r[j] * r[j];
        r[i] = sqrt(1.0 - s2); /* unit input axis */
        g = scale_observable ? 1.0 + k[i] : 1.0;
        for (j = 0; j < 3; ++j) r[j] *= g;
        cal->scale_factor[i] = scale_observable ? sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) - 1.0 : NAN;
        cal->scale_factor_std[i] = scale_observable ? 135e-6 : NAN;
    }
    invert3(cal->forward_model_M, cal->correction_C);
    for (p = 0; p < 6; ++p) {
        const double *r = cal->forward_model_M + 3 * ROW[p];
        double norm = scale_observable ? sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]) : 1.0;
        cal->misalignment_rad[p] = r[COL[p]] / norm;
        cal->misalignment_std_rad[p] = (0.3 + 0.01 * p) * arcsec;
        cal->observable |= 1u << p;
    }
    if (scale_observable) cal->observable |= GYROCAL_OBS_SCALE_X | GYROCAL_OBS_SCALE_Y | GYROCAL_OBS_SCALE_Z;
    cal->bias_rad_s[0] = cal->bias_rad_s[1] = cal->bias_rad_s[2] = NAN;
    cal->created_unix_us = 1715933551402113LL; /* 2024-05-17T08:12:31.402113Z */
    strcpy(cal->source, "gyrocal 0.1.0 ls session.json sha256:3394");
}

static int same_double(double a, double b) {
    return (isnan(a) && isnan(b)) || memcmp(&a, &b, sizeof a) == 0;
}

static int same_doubles(const double *a, const double *b, int n) {
    int i;
    for (i = 0; i < n; ++i) {
        if (!same_double(a[i], b[i])) return 0;
    }
    return 1;
}

/* ---- tests ------------------------------------------------------------------------------ */

static void test_layout(void) {
    gyrocal_calibration cal;
    unsigned char img[N + 8];
    size_t written = 99, i;
    int p;
    make_calibration(&cal, 1);
    cal.bias_rad_s[0] = 1e-6;
    cal.bias_rad_s[1] = -2e-6;
    cal.bias_rad_s[2] = 3.5e-7;
    memset(img, 0xAB, sizeof img);
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, img, sizeof img, &written), GYROCAL_OK);
    CHECK(written == N, "written = image size");
    CHECK(img[N] == 0xAB, "nothing written past the image");
    CHECK(memcmp(img, "GYROCAL\x1a", 8) == 0, "magic");
    CHECK(le_bytes(img + 8, 2) == 1, "layout version 1, little endian");
    CHECK(img[10] == 0xFF && img[11] == 0xFE, "byte order marker bytes FF FE");
    CHECK(le_bytes(img + 12, 4) == N, "size field");
    CHECK(le_bytes(img + 16, 4) == 0x1FF, "observable bits");
    CHECK(le_bytes(img + 20, 4) == 0, "reserved 1");
    for (i = 0; i < 9; ++i) {
        CHECK(le_bytes(img + 24 + 8 * i, 8) == f64_bits(cal.forward_model_M[i]), "M bytes");
        CHECK(le_bytes(img + 96 + 8 * i, 8) == f64_bits(cal.correction_C[i]), "C bytes");
    }
    for (i = 0; i < 3; ++i) {
        CHECK(le_bytes(img + 168 + 8 * i, 8) == f64_bits(cal.bias_rad_s[i]), "bias bytes");
        CHECK(le_bytes(img + 288 + 8 * i, 8) == f64_bits(cal.scale_factor[i]), "scale bytes");
        CHECK(le_bytes(img + 312 + 8 * i, 8) == f64_bits(cal.scale_factor_std[i]), "scale std");
    }
    for (p = 0; p < 6; ++p) {
        CHECK(le_bytes(img + 192 + 8 * p, 8) == f64_bits(cal.misalignment_rad[p]), "angle bytes");
        CHECK(le_bytes(img + 240 + 8 * p, 8) == f64_bits(cal.misalignment_std_rad[p]), "sigma");
    }
    CHECK(le_bytes(img + 336, 8) == (uint64_t)cal.created_unix_us, "creation time");
    CHECK(strcmp((const char *)img + 344, cal.source) == 0, "source text");
    for (i = 344 + strlen(cal.source); i < 472; ++i) CHECK(img[i] == 0, "source NUL padding");
    CHECK(le_bytes(img + 472, 4) == 0, "reserved 2");
    CHECK(le_bytes(img + 476, 4) == ref_crc32(img, 476), "CRC-32 (zlib) of bytes [0, 476)");
    /* CRC-32 check value of the standard: "123456789" -> 0xCBF43926 (our reference is right) */
    CHECK(ref_crc32((const unsigned char *)"123456789", 9) == 0xCBF43926u, "reference CRC");
}

static void test_round_trip(int scale_observable) {
    gyrocal_calibration cal, back;
    unsigned char img[N], img2[N + 1];
    size_t written = 0;
    make_calibration(&cal, scale_observable);
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, img, N, &written), GYROCAL_OK);
    CHECK(strcmp(gyrocal_create_error(), "") == 0, "success clears the message");
    /* read from an odd address: no alignment assumption */
    memcpy(img2 + 1, img, N);
    memset(&back, 0x5A, sizeof back);
    CHECK_STATUS(gyrocal_calibration_image_read(img2 + 1, N, &back), GYROCAL_OK);
    CHECK(back.struct_size == sizeof back, "struct_size");
    CHECK(same_doubles(back.forward_model_M, cal.forward_model_M, 9), "M bitwise");
    CHECK(same_doubles(back.correction_C, cal.correction_C, 9), "C bitwise");
    CHECK(same_doubles(back.misalignment_rad, cal.misalignment_rad, 6), "angles bitwise");
    CHECK(same_doubles(back.misalignment_std_rad, cal.misalignment_std_rad, 6), "sigmas");
    CHECK(same_doubles(back.scale_factor, cal.scale_factor, 3), "scale factors (NaN kept)");
    CHECK(same_doubles(back.scale_factor_std, cal.scale_factor_std, 3), "scale sigmas");
    CHECK(isnan(back.bias_rad_s[0]) && isnan(back.bias_rad_s[1]) && isnan(back.bias_rad_s[2]),
          "bias not estimated: NaN");
    CHECK(back.observable == cal.observable, "observable");
    CHECK(back.created_unix_us == cal.created_unix_us, "creation time");
    CHECK(strcmp(back.source, cal.source) == 0, "source");
    CHECK(isnan(back.chi2) && isnan(back.row_covariance[1][4]), "not in the image: NaN");
    CHECK(back.n_experiments == 0 && back.dof == 0, "counts not in the image: 0");
    CHECK_STATUS(gyrocal_calibration_image_write(&back, img2, N + 1, &written), GYROCAL_OK);
    CHECK(memcmp(img, img2, N) == 0, "write(read(image)) == image, bitwise");
}

/* Corrupts a fresh image with edit(), optionally re-stamps the CRC, expects status and a
 * message containing word; cal must stay untouched. */
typedef void (*edit_fn)(unsigned char *img);
static void expect_read(edit_fn edit, int fix_crc, size_t len, gyrocal_status expected,
                        const char *word) {
    gyrocal_calibration cal, out, sentinel;
    unsigned char img[N + 16];
    make_calibration(&cal, 0);
    memset(img, 0, sizeof img);
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, img, sizeof img, NULL), GYROCAL_OK);
    if (edit) edit(img);
    if (fix_crc) refresh_crc(img);
    memset(&out, 0x77, sizeof out);
    memcpy(&sentinel, &out, sizeof out);
    CHECK(gyrocal_calibration_image_read(img, len, &out) == expected, word);
    CHECK(strstr(gyrocal_create_error(), word) != NULL, word);
    if (strstr(gyrocal_create_error(), word) == NULL) {
        fprintf(stderr, "  message was: %s\n", gyrocal_create_error());
    }
    if (expected != GYROCAL_OK) CHECK(memcmp(&out, &sentinel, sizeof out) == 0, "cal untouched");
    CHECK(strcmp(gyrocal_strerror(expected), "unknown status code") != 0, "status has a text");
}

static void bad_magic(unsigned char *img) { img[3] = 'X'; }
static void swapped_bom(unsigned char *img) { img[10] = 0xFE; img[11] = 0xFF; }
static void version_2(unsigned char *img) { img[8] = 2; }
static void size_field(unsigned char *img) { img[12] = 0xE1; }
static void flip_bit(unsigned char *img) { img[100] ^= 0x10; }
static void nan_in_m(unsigned char *img) { set_le(img + 24 + 8 * 4, 0x7FF8000000000000ull, 8); }
static void singular_m(unsigned char *img) {
    int j;
    for (j = 0; j < 3; ++j) set_le(img + 24 + 8 * (3 + j), le_bytes(img + 24 + 8 * j, 8), 8);
}
static void inf_in_c(unsigned char *img) { set_le(img + 96, 0x7FF0000000000000ull, 8); }
static double from_bits(uint64_t bits) {
    double d;
    memcpy(&d, &bits, sizeof d); /* host integer -> host double: byte order cancels */
    return d;
}
static void c_off(unsigned char *img) { /* C[0][1] += 1e-6: M C = I fails by ~1e-6 */
    set_le(img + 104, f64_bits(from_bits(le_bytes(img + 104, 8)) + 1e-6), 8);
}
static void c_slightly_off(unsigned char *img) { /* last-bit change of C[0][0]: still inverse */
    set_le(img + 96, le_bytes(img + 96, 8) + 1, 8);
}
static void angle_off(unsigned char *img) { set_le(img + 192, f64_bits(1e-3), 8); }
static void sigma_on_unobservable(unsigned char *img) { set_le(img + 312, f64_bits(1e-6), 8); }
static void unknown_bits(unsigned char *img) { img[17] |= 0x80; }
static void reserved(unsigned char *img) { img[473] = 1; }
static void no_nul(unsigned char *img) { memset(img + 344, 'a', 128); }
static void junk_after_nul(unsigned char *img) { img[470] = 'z'; }
static void half_bias(unsigned char *img) { set_le(img + 168, f64_bits(1e-6), 8); }

static void test_bad_images(void) {
    gyrocal_calibration cal;
    unsigned char img[N];
    expect_read(NULL, 0, N - 1, GYROCAL_E_IMAGE_SIZE, "wrong size");
    expect_read(NULL, 0, N + 1, GYROCAL_E_IMAGE_SIZE, "wrong size");
    expect_read(NULL, 0, 0, GYROCAL_E_IMAGE_SIZE, "header");
    expect_read(NULL, 0, 15, GYROCAL_E_IMAGE_SIZE, "header");
    expect_read(size_field, 1, N, GYROCAL_E_IMAGE_SIZE, "wrong size");
    expect_read(bad_magic, 1, N, GYROCAL_E_IMAGE_MAGIC, "bad magic");
    expect_read(swapped_bom, 1, N, GYROCAL_E_IMAGE_BYTE_ORDER, "byte order");
    expect_read(version_2, 1, N, GYROCAL_E_IMAGE_VERSION, "version 2");
    expect_read(flip_bit, 0, N, GYROCAL_E_IMAGE_CRC, "CRC-32 mismatch");
    expect_read(nan_in_m, 1, N, GYROCAL_E_IMAGE_MATRIX, "forward model M");
    expect_read(singular_m, 1, N, GYROCAL_E_IMAGE_MATRIX, "singular");
    expect_read(inf_in_c, 1, N, GYROCAL_E_IMAGE_MATRIX, "correction C");
    expect_read(c_off, 1, N, GYROCAL_E_IMAGE_NOT_INVERSE, "not inverses");
    expect_read(c_slightly_off, 1, N, GYROCAL_OK, "");
    expect_read(angle_off, 1, N, GYROCAL_E_IMAGE_FIELD, "m_xy");
    expect_read(sigma_on_unobservable, 1, N, GYROCAL_E_IMAGE_FIELD, "k_x");
    expect_read(unknown_bits, 1, N, GYROCAL_E_IMAGE_FIELD, "observability bits");
    expect_read(reserved, 1, N, GYROCAL_E_IMAGE_FIELD, "reserved");
    expect_read(no_nul, 1, N, GYROCAL_E_IMAGE_FIELD, "NUL");
    expect_read(junk_after_nul, 1, N, GYROCAL_E_IMAGE_FIELD, "after its terminating NUL");
    expect_read(half_bias, 1, N, GYROCAL_E_IMAGE_FIELD, "bias");

    make_calibration(&cal, 1);
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, img, sizeof img, NULL), GYROCAL_OK);
    CHECK_STATUS(gyrocal_calibration_image_read(NULL, N, &cal), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_calibration_image_read(img, N, NULL), GYROCAL_E_NULL);
    CHECK(strstr(gyrocal_create_error(), "cal is NULL") != NULL, "NULL named");
}

static void test_bad_writes(void) {
    gyrocal_calibration cal;
    unsigned char img[N];
    size_t written = 5;
    make_calibration(&cal, 1);
    memset(img, 0xCD, sizeof img);
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, img, N - 1, &written), GYROCAL_E_IMAGE_SIZE);
    CHECK(written == 0 && img[0] == 0xCD && img[N - 2] == 0xCD, "too small: nothing written");
    cal.correction_C[4] += 1e-7;
    written = 5;
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, img, N, &written), GYROCAL_E_IMAGE_NOT_INVERSE);
    CHECK(written == 0 && img[0] == 0xCD && img[N - 1] == 0xCD, "bad content: nothing written");
    CHECK(strstr(gyrocal_create_error(), "gyrocal_calibration_image_write") != NULL, "fn named");
    make_calibration(&cal, 1);
    cal.forward_model_M[0] = NAN;
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, img, N, NULL), GYROCAL_E_IMAGE_MATRIX);
    make_calibration(&cal, 1);
    memset(cal.source, 'x', sizeof cal.source);
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, img, N, NULL), GYROCAL_E_IMAGE_FIELD);
    make_calibration(&cal, 1);
    cal.created_unix_us = -1;
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, img, N, NULL), GYROCAL_E_IMAGE_FIELD);
    CHECK_STATUS(gyrocal_calibration_image_write(NULL, img, N, NULL), GYROCAL_E_NULL);
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, NULL, N, NULL), GYROCAL_E_NULL);
}

/* An image written on x86-64 by python/gyrocal/files/calibration_image.py (not by this
 * library) reads back to the exact values listed in the golden header, on any target. */
static void test_golden(void) {
    unsigned char img[N + 1];
    gyrocal_calibration cal;
    size_t got, i;
    unsigned char again[N];
    FILE *f = fopen("golden/calibration_image_v1.bin", "rb");
    CHECK(f != NULL, "golden image present (ctest runs in tests/c)");
    if (f == NULL) return;
    got = fread(img, 1, sizeof img, f);
    fclose(f);
    CHECK(got == N, "golden image size");
    CHECK_STATUS(gyrocal_calibration_image_read(img, got, &cal), GYROCAL_OK);
    for (i = 0; i < 9; ++i) {
        CHECK(same_double(cal.forward_model_M[i], GOLDEN_M[i]), "golden M");
        CHECK(same_double(cal.correction_C[i], GOLDEN_C[i]), "golden C");
    }
    CHECK(same_doubles(cal.misalignment_rad, GOLDEN_ANGLES, 6), "golden angles");
    CHECK(same_doubles(cal.misalignment_std_rad, GOLDEN_ANGLE_STD, 6), "golden sigmas");
    CHECK(same_doubles(cal.scale_factor, GOLDEN_SCALE, 3), "golden scale factors");
    CHECK(same_doubles(cal.scale_factor_std, GOLDEN_SCALE_STD, 3), "golden scale sigmas");
    CHECK(same_doubles(cal.bias_rad_s, GOLDEN_BIAS, 3), "golden bias");
    CHECK(cal.observable == GOLDEN_OBSERVABLE, "golden observable");
    CHECK(cal.created_unix_us == GOLDEN_CREATED_UNIX_US, "golden time");
    CHECK(strcmp(cal.source, GOLDEN_SOURCE) == 0, "golden source");
    CHECK_STATUS(gyrocal_calibration_image_write(&cal, again, N, NULL), GYROCAL_OK);
    CHECK(memcmp(again, img, N) == 0, "this target writes the golden image bitwise");
}

int main(void) {
    test_layout();
    test_round_trip(1);
    test_round_trip(0);
    test_bad_images();
    test_bad_writes();
    test_golden();
    return gyrocal_test_finish("test_calibration_image");
}
