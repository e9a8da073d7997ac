// FNV-1a 64 (Fowler, Noll, Vo): the checksum of the native state blobs (docs/STATE_FORMAT.md) and
// the daemon's job deduplication key. Not cryptographic: it detects corruption and narrows index
// look-ups, it does not resist a forger.
#pragma once

#include <cstdint>
#include <string_view>

namespace dem {

inline constexpr uint64_t kFnv1a64Offset = 0xcbf29ce484222325ull;  // 14695981039346656037
inline constexpr uint64_t kFnv1a64Prime = 0x100000001b3ull;        // 1099511628211

// `h` continues a running hash, so that a digest over several buffers needs no copy.
constexpr uint64_t fnv1a64(std::string_view bytes, uint64_t h = kFnv1a64Offset) {
    for (const char c : bytes) {
        h ^= static_cast<unsigned char>(c);
        h *= kFnv1a64Prime;
    }
    return h;
}

}  // namespace dem
