// Fuzz target: LAMMPS data import (dem::fromLammpsData), the text that ImportState accepts
// from users (server/service.cc). Promise: any text either throws dem::CodecError or gives a
// state that encodes, and that the engine can build a World on and step; nothing else.
#include <exception>
#include <string>
#include <string_view>

#include "dem/codec.h"
#include "dem/world.h"
#include "fuzz_common.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    // The first byte picks the density convention and the shear rate, the rest is the file.
    if (size < 1) return 0;
    const dem::LammpsDensity density = (data[0] & 1) ? dem::LammpsDensity::Sphere : dem::LammpsDensity::Disc;
    const double rate = (data[0] & 2) ? 1e-3 : 0.0;
    const std::string_view text(reinterpret_cast<const char*>(data + 1), size - 1);
    dem::WorldState s;
    try {
        s = dem::fromLammpsData(text, dem::ContactParams{}, dem::EngineParams{}, rate, density);
    } catch (const dem::CodecError&) {
        return 0;
    }
    // Header promises: ids 0..N-1, positions wrapped into the primary cell [0, L)^2.
    const dem::Particles& p = s.particles;
    for (std::size_t k = 0; k < p.size(); ++k) {
        if (p.id[k] != k) fuzz::violated("imported ids are not 0..N-1 in order");
        if (!(p.x[k] >= 0 && p.x[k] < s.L && p.y[k] >= 0 && p.y[k] < s.L))
            fuzz::violated("an imported position lies outside [0, L)^2");
    }
    // An imported state is stored (encodeState) and later run (World + step).
    const std::string blob = dem::encodeState(s);
    if (dem::decodeState(blob).particles.size() != s.particles.size()) fuzz::violated("import does not round-trip");
    (void)dem::toLammpsData(s);
    // ImportState stores the state and a later job builds a World on it (server/executor.cc),
    // which catches every std::exception of the run and fails the job cleanly.
    if (const auto errors = dem::validate(s); !errors.empty())
        fuzz::violated("the import accepted a state that World refuses", dem::describe(errors));
    try {
        dem::World w(s, 1);
        w.step(1);
        (void)w.measure();
    } catch (const std::exception&) {
    }
    return 0;
}
