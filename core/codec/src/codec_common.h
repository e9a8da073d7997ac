// Private to dem_codec: what the native, LAMMPS-data and LAMMPS-dump units share. Not installed,
// not included outside core/codec/src.
#pragma once

#include <charconv>
#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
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

// Appends text pieces and numbers in order: a line of a LAMMPS file in one statement. An int is
// ambiguous here on purpose (double or uint64_t?): the caller says which.
inline void appendPiece(std::string& out, std::string_view s) { out += s; }
inline void appendPiece(std::string& out, char c) { out += c; }
inline void appendPiece(std::string& out, double v) { appendNumber(out, v); }
inline void appendPiece(std::string& out, uint64_t v) { appendNumber(out, v); }
template <class... Pieces>
void appendText(std::string& out, const Pieces&... pieces) {
    (appendPiece(out, pieces), ...);
}

// Room for a header and n lines of up to about 160 characters, so the writers append in place.
inline std::string textBuffer(std::size_t n) {
    std::string out;
    out.reserve(256 + n * 160);
    return out;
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
