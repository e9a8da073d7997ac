// In-memory encodings of simulation states. No file I/O: callers read and write the bytes.
// - Native binary: a versioned, little-endian, self-describing blob that round-trips bit for bit
//   (doubles stored as their IEEE-754 bit patterns). Layout documented in docs/STATE_FORMAT.md.
// - LAMMPS data file (atom_style sphere, 2D, triclinic xy tilt = gamma L) and LAMMPS dump text,
//   so that OVITO and LAMMPS users can open our states and we can start from theirs.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <string_view>

#include "dem/protocols.h"
#include "dem/world.h"

namespace dem {

// Thrown on malformed input; what() names the section/field and the offending value.
class CodecError : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

std::string encodeState(const WorldState& state);
WorldState decodeState(std::string_view bytes);

std::string encodeCheckpoint(const PreparationCheckpoint& checkpoint);
PreparationCheckpoint decodePreparationCheckpoint(std::string_view bytes);
std::string encodeCheckpoint(const OscillationCheckpoint& checkpoint);
OscillationCheckpoint decodeOscillationCheckpoint(std::string_view bytes);

// LAMMPS data file text. Velocities are written as laboratory velocities (peculiar + gdot y e_x).
std::string toLammpsData(const WorldState& state);
// Imports a LAMMPS data file (atom_style sphere, 2D: z ignored). Diameters and masses are
// taken from the file; the tangential history starts empty; velocities are read as
// laboratory velocities and converted to peculiar ones using `shear_rate`.
WorldState fromLammpsData(std::string_view text, const ContactParams& contact, const EngineParams& engine,
                          double shear_rate = 0.0);

// One frame of a LAMMPS text dump (ITEM: TIMESTEP / NUMBER OF ATOMS / BOX BOUNDS xy xz yz / ATOMS
// id type x y z vx vy vz radius omegaz).
std::string lammpsDumpFrame(const WorldState& state, uint64_t timestep);

}  // namespace dem
