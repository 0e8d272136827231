// CRC-32 of IEEE 802.3 / zlib (reflected polynomial 0xEDB88320, init and final xor ~0): the
// check of the calibration image (docs/file-formats.md) and of the saved estimator state.
#pragma once

#include <cstddef>
#include <cstdint>

namespace gyrocal {

// CRC-32 of n bytes, equal to Python's zlib.crc32(data[:n]).
std::uint32_t crc32(const unsigned char *data, std::size_t n);

}  // namespace gyrocal
