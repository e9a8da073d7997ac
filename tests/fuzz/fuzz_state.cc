// Fuzz target: native state decoding (dem::decodeState, decodePreparationCheckpoint,
// decodeOscillationCheckpoint). The promise under test (core/codec/src/native.cc): any bytes
// either throw dem::CodecError or give a state that World accepts and steps; nothing reads
// outside the input, nothing else is thrown, and an accepted blob re-encodes to the same bytes
// (older blobs without the spin-damping flag or, for preparation checkpoints, the RLAX section:
// to a few bytes more, and canonically from then on).
#include <exception>
#include <string>
#include <string_view>
#include <type_traits>

#include "dem/codec.h"
#include "dem/world.h"
#include "fuzz_common.h"

namespace {

// What the daemon does with a decoded state (server/executor.cc, JobRunner::run): build a World
// and step it. The decoder promises that World accepts what it accepts (both apply
// dem::validate(WorldState)); a refusal here is that promise broken. The daemon catches every
// std::exception from the run and fails the job with its message, so those are clean outcomes
// here too; anything else (a sanitizer report, an abort, a foreign exception) would take the
// daemon down, and takes the harness down with it.
void runLikeTheDaemon(const dem::WorldState& s) {
    if (const auto errors = dem::validate(s); !errors.empty())
        fuzz::violated("the decoder accepted a state that World refuses", dem::describe(errors));
    try {
        dem::World w(s, 1);
        (void)w.measure();
        w.step(1);
        (void)w.measure();
    } catch (const std::exception&) {
    }
}

template <class T, class Decode>
void tryDecode(std::string_view bytes, Decode decode) {
    T value;
    try {
        value = decode(bytes);
    } catch (const dem::CodecError&) {
        return;
    }
    std::string again;
    if constexpr (std::is_same_v<T, dem::WorldState>) {
        again = dem::encodeState(value);
        runLikeTheDaemon(value);
    } else {
        again = dem::encodeCheckpoint(value);
        runLikeTheDaemon(value.world);
    }
    // Older layouts are upgraded on re-encoding: a 28-byte ENGN (before the spin-damping flag,
    // +1 byte), in oscillation checkpoints a 40-byte OSCL (before the noise sums, +112) and
    // 37-byte cycle records (before the per-cycle noise, +24 each), and in preparation checkpoints
    // a missing RLAX section (before engine 0.2.0, +12 + 16). Every other accepted blob is
    // canonical. Either way one round trip must reach a fixed point.
    if (again != bytes) {
        std::string third;
        if constexpr (std::is_same_v<T, dem::WorldState>) third = dem::encodeState(decode(again));
        else third = dem::encodeCheckpoint(decode(again));
        std::size_t cycle_growth = 0, oscl_growth = 0, rlax_growth = 0;
        if constexpr (std::is_same_v<T, dem::OscillationCheckpoint>) {
            cycle_growth = 24 * value.partial.cycles.size();
            oscl_growth = 112;
        }
        if constexpr (std::is_same_v<T, dem::PreparationCheckpoint>) rlax_growth = 28;
        bool upgrade = false;
        for (std::size_t engn : {std::size_t{0}, std::size_t{1}})
            for (std::size_t oscl : {std::size_t{0}, oscl_growth})
                for (std::size_t cyc : {std::size_t{0}, cycle_growth})
                    for (std::size_t rlax : {std::size_t{0}, rlax_growth})
                        upgrade = upgrade || (engn + oscl + cyc + rlax > 0 &&
                                              again.size() == bytes.size() + engn + oscl + cyc + rlax);
        if (third != again || !upgrade) fuzz::violated("an accepted blob does not re-encode to the same bytes");
    }
}

void decodeAll(std::string_view bytes) {
    tryDecode<dem::WorldState>(bytes, [](std::string_view b) { return dem::decodeState(b); });
    tryDecode<dem::PreparationCheckpoint>(bytes, [](std::string_view b) { return dem::decodePreparationCheckpoint(b); });
    tryDecode<dem::OscillationCheckpoint>(bytes, [](std::string_view b) { return dem::decodeOscillationCheckpoint(b); });
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string_view raw(reinterpret_cast<const char*>(data), size);
    decodeAll(raw);                               // framing and checksum checks
    decodeAll(fuzz::withValidFraming(raw));       // the sections behind a valid frame
    return 0;
}
