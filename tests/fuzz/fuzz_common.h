// Shared helpers of the fuzz harnesses (tests/fuzz). Each harness defines LLVMFuzzerTestOneInput;
// libFuzzer drives it in the clang build (-DSHEARJAM_FUZZ=ON), replay_main.cc in the normal build.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include "dem/fnv1a.h"

namespace fuzz {

// A broken promise of the code under test (not a rejected input): report and abort, so that
// libFuzzer saves the input and the replay test fails.
[[noreturn]] inline void violated(const char* what, const std::string& detail = {}) {
    std::fprintf(stderr, "fuzz property violated: %s%s%s\n", what, detail.empty() ? "" : ": ", detail.c_str());
    std::abort();
}

// A random mutation almost never keeps the checksum right, so the decoder would stop at the
// trailer every time. This copy gets a consistent payload length (header bytes 16..23) and
// checksum, so that the fuzzer reaches the section parsers and the validation behind them.
inline std::string withValidFraming(std::string_view in) {
    std::string b(in);
    if (b.size() < 32) return b;
    const uint64_t payload = b.size() - 32;
    for (int k = 0; k < 8; ++k) b[16 + k] = static_cast<char>((payload >> (8 * k)) & 0xffu);
    const uint64_t sum = dem::fnv1a64(std::string_view(b).substr(0, b.size() - 8));
    for (int k = 0; k < 8; ++k) b[b.size() - 8 + k] = static_cast<char>((sum >> (8 * k)) & 0xffu);
    return b;
}

}  // namespace fuzz
