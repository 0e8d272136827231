// CRC-32 (internal/crc32.hpp), table driven.
#include "internal/crc32.hpp"

namespace gyrocal {

namespace {

struct CrcTable {
    std::uint32_t v[256];
    constexpr CrcTable() : v() {
        for (std::uint32_t i = 0; i < 256; ++i) {
            std::uint32_t c = i;
            for (int k = 0; k < 8; ++k) c = (c & 1u) ? (0xEDB88320u ^ (c >> 1)) : (c >> 1);
            v[i] = c;
        }
    }
};
constexpr CrcTable kCrcTable;

}  // namespace

std::uint32_t crc32(const unsigned char *data, std::size_t n) {
    std::uint32_t c = 0xFFFFFFFFu;
    for (std::size_t i = 0; i < n; ++i) c = kCrcTable.v[(c ^ data[i]) & 0xFFu] ^ (c >> 8);
    return c ^ 0xFFFFFFFFu;
}

}  // namespace gyrocal
