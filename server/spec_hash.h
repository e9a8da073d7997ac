// The job deduplication key: FNV-1a 64 of a spec's canonical bytes (convert.h canonicalBytes), as
// 16 hex digits. Free of protobuf, so that the queue hashes the bytes it stores without it.
#pragma once

#include <cstdint>
#include <cstdio>
#include <string>
#include <string_view>

#include "dem/fnv1a.h"

namespace shearjam {

// The seed is a digit short of FNV's offset basis (1469598103934665603, not ...6037): a slip
// that every stored spec_hash carries, so it stays; the hash only narrows the index look-up
// (the byte comparison decides), which any seed does as well.
inline constexpr uint64_t kSpecHashSeed = 1469598103934665603ull;

inline std::string specHash(std::string_view canonical_bytes) {
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx",
                  static_cast<unsigned long long>(dem::fnv1a64(canonical_bytes, kSpecHashSeed)));
    return buf;
}

}  // namespace shearjam
