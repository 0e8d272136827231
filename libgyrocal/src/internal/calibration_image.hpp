// Byte offsets of the calibration image, layout version 1 (docs/file-formats.md is the
// normative table; python/gyrocal/files/calibration_image.py mirrors it independently).
// Every multi-byte field is little endian; doubles are IEEE-754 binary64 bit patterns.
#pragma once

#include <cstddef>
#include <cstdint>

#include "gyrocal/gyrocal.h"
#include "internal/crc32.hpp"  // the image's CRC-32 (gyrocal::crc32)
#include "internal/error.hpp"

namespace gyrocal {
namespace image {

constexpr unsigned char kMagic[8] = {'G', 'Y', 'R', 'O', 'C', 'A', 'L', 0x1A};
constexpr std::uint16_t kByteOrderMark = 0xFEFFu;  // bytes FF FE in a valid image

constexpr std::size_t kOffMagic = 0;        // 8 bytes
constexpr std::size_t kOffVersion = 8;      // u16
constexpr std::size_t kOffByteOrder = 10;   // u16
constexpr std::size_t kOffSize = 12;        // u32, total image bytes
constexpr std::size_t kHeaderSize = 16;
constexpr std::size_t kOffObservable = 16;  // u32, bits 1 << GYROCAL_M_*, GYROCAL_OBS_SCALE_*
constexpr std::size_t kOffReserved1 = 20;   // u32, zero
constexpr std::size_t kOffM = 24;           // f64[9], row-major
constexpr std::size_t kOffC = 96;           // f64[9], row-major
constexpr std::size_t kOffBias = 168;       // f64[3], rad/s, NaN = not estimated
constexpr std::size_t kOffAngles = 192;     // f64[6], rad, order GYROCAL_M_*
constexpr std::size_t kOffAngleStd = 240;   // f64[6], rad, NaN = unobservable
constexpr std::size_t kOffScale = 288;      // f64[3], -, NaN = unobservable
constexpr std::size_t kOffScaleStd = 312;   // f64[3], -
constexpr std::size_t kOffCreated = 336;    // i64, microseconds since 1970-01-01 UTC
constexpr std::size_t kOffSource = 344;     // char[128], UTF-8, NUL-padded
constexpr std::size_t kSourceSize = GYROCAL_CALIBRATION_SOURCE_SIZE;
constexpr std::size_t kOffReserved2 = 472;  // u32, zero
constexpr std::size_t kOffCrc = 476;        // u32, CRC-32 of bytes [0, 476)
static_assert(kOffSource + kSourceSize == kOffReserved2, "layout");
static_assert(kOffCrc + 4 == GYROCAL_CALIBRATION_IMAGE_SIZE, "layout");

// Angles and scale factors must agree with M to this (rad, -): M is the source of truth.
constexpr double kAgreementTol = 1e-9;

// The checks of an image's content that read and write share; message into err.
gyrocal_status check_content(const gyrocal_calibration &cal, ErrorSlot &err, const char *fn);

}  // namespace image
}  // namespace gyrocal
