// Fuzz target: native state decoding (dem::decodeState, decodePreparationCheckpoint,
// decodeOscillationCheckpoint). The promise under test (core/codec/src/codec.cc): any bytes
// either throw dem::CodecError or give a state the engine can run; nothing reads outside the
// input, nothing else is thrown, and an accepted blob re-encodes to the same bytes (older
// blobs without the spin-damping flag: to one byte more, and canonically from then on).
#include <algorithm>
#include <cmath>
#include <string>
#include <string_view>
#include <type_traits>
#include <vector>

#include "dem/codec.h"
#include "dem/world.h"
#include "fuzz_common.h"

namespace {

// The states the engine can run: coordinates within the box and one image either side (the
// engine wraps them at each Verlet rebuild, MODEL.md §5), a bounded and finite strain, the area
// fraction of a packing, contact and engine parameters in their validated ranges. The codec
// round-trips any finite values by design (tests/core/test_codec.cc,
// AwkwardStateRoundTripsBitForBit) and World(WorldState) checks nothing, so a state outside this
// range reaches undefined behaviour in World::Impl::rebuild (int conversions at
// core/src/world.cc:92/98/142, an out-of-range cell index; docs/RELIABILITY.md, "Fuzzing").
// Until the engine refuses such states itself, only states inside the range are stepped here.
bool engineRunnable(const dem::WorldState& s) {
    const dem::Particles& p = s.particles;
    if (!(s.L >= 1e-3) || p.size() == 0) return false;
    // The parameters the engine validates on every other path (dem::validate; the codec only
    // requires them positive): a skin of 1e217 would make the margin below meaningless.
    dem::EngineParams e = s.engine;
    e.threads = 1;
    if (!dem::validate(s.contact).empty() || !dem::validate(e).empty()) return false;
    if (!(std::fabs(s.shear.base) <= 100 && std::fabs(s.shear.gamma0) <= 100)) return false;
    // omega (t - t_origin) + theta overflowing to inf makes the strain NaN (consider() then casts
    // NaN to int, core/src/world.cc:142); the first step evaluates the schedule up to t + dt.
    for (double t : {s.time - s.engine.dt, s.time, s.time + s.engine.dt})
        if (!std::isfinite(s.shear.strain(t)) || !std::isfinite(s.shear.rate(t))) return false;
    double area = 0, dmax = 0;
    for (double d : p.d) {
        area += M_PI * d * d / 4;
        dmax = std::max(dmax, d);
    }
    const double phi = area / (s.L * s.L);
    if (!(phi >= 0.01 && phi <= 10)) return false;
    const double margin = s.L + 2 * (s.engine.skin + dmax);
    for (const std::vector<double>* v : {&p.x, &p.y, &s.x_ref, &s.y_ref})
        for (double c : *v)
            if (!(c >= -margin && c <= s.L + margin)) return false;
    return true;
}

// What the daemon does with a decoded state (server/executor.cc): build a World and step it.
// A numerical failure is a clean outcome (the job fails with a message); a crash is not.
void runLikeTheDaemon(const dem::WorldState& s) {
    if (!engineRunnable(s)) return;
    dem::World w(s, 1);
    try {
        (void)w.measure();
        w.step(1);
        (void)w.measure();
    } catch (const dem::SimulationError&) {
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
    // +1 byte) and, in oscillation checkpoints, a 40-byte OSCL (before the noise sums, +112) and
    // 37-byte cycle records (before the per-cycle noise, +24 each). Every other accepted blob is
    // canonical. Either way one round trip must reach a fixed point.
    if (again != bytes) {
        std::string third;
        if constexpr (std::is_same_v<T, dem::WorldState>) third = dem::encodeState(decode(again));
        else third = dem::encodeCheckpoint(decode(again));
        std::size_t cycle_growth = 0, oscl_growth = 0;
        if constexpr (std::is_same_v<T, dem::OscillationCheckpoint>) {
            cycle_growth = 24 * value.partial.cycles.size();
            oscl_growth = 112;
        }
        bool upgrade = false;
        for (std::size_t engn : {std::size_t{0}, std::size_t{1}})
            for (std::size_t oscl : {std::size_t{0}, oscl_growth})
                for (std::size_t cyc : {std::size_t{0}, cycle_growth})
                    upgrade = upgrade || (engn + oscl + cyc > 0 && again.size() == bytes.size() + engn + oscl + cyc);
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
