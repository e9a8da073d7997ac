// Private to dem_codec: what the native, LAMMPS-data and LAMMPS-dump units share. Not installed,
// not included outside core/codec/src.
#pragma once

#include <charconv>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "dem/codec.h"

namespace dem::codec_detail {

// What a state may hold is the engine's rule, dem::validate(WorldState) (core/src/world.cc): the
// codec adds only the format's own checks (framing, section lengths, counts, in native.cc and the
// LAMMPS parser). So every state the codec writes or reads back is one a World accepts, and a World
// refusing a decoded state is a bug (tests/fuzz/fuzz_state.cc checks it).
inline void validateState(const WorldState& s, const std::string& who) {
    if (const std::vector<FieldError> errors = validate(s); !errors.empty())
        throw CodecError(who + ": invalid simulation state: " + describe(errors));
}

// Appends the shortest representation that parses back to the same double (std::to_chars
// guarantee), so that LAMMPS text round-trips our states exactly. No temporary string: the
// writers call this a few times per particle.
inline void appendNumber(std::string& out, double v) {
    char buf[64];
    const auto res = std::to_chars(buf, buf + sizeof buf, v);
    out.append(buf, res.ptr);
}
inline void appendNumber(std::string& out, uint64_t v) {
    char buf[32];
    const auto res = std::to_chars(buf, buf + sizeof buf, v);
    out.append(buf, res.ptr);
}

// The LAMMPS view of our Lees–Edwards box at strain gamma: a triclinic cell with tilt
// xy = gamma L reduced into [-L/2, L/2) (the same lattice of images, docs/MODEL.md §5).
struct LammpsFrame {
    std::vector<std::size_t> order;  // storage indices sorted by id
    std::vector<double> x, y;        // positions inside the triclinic cell, by storage index
    std::vector<double> vx, vy;      // laboratory velocities, by storage index
    std::vector<int> type;           // 1 large, 2 small
    double L = 0, xy = 0, gamma = 0, rate = 0;
};

// Validates `s` (errors name `who`) and computes its LAMMPS view (lammps_frame.cc).
LammpsFrame lammpsFrame(const WorldState& s, const std::string& who);

}  // namespace dem::codec_detail
