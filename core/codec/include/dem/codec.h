// In-memory encodings of simulation states. No file I/O: callers read and write the bytes.
// - Native binary: a versioned, little-endian, self-describing blob that round-trips bit for bit
//   (doubles stored as their IEEE-754 bit patterns). Layout documented in docs/STATE_FORMAT.md.
// - LAMMPS data file (atom_style sphere, 2D, triclinic xy tilt = gamma L) and LAMMPS dump text,
//   so that OVITO and LAMMPS users can open our states and we can start from theirs.
#pragma once

#include <cstddef>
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

// How the `density` column of a LAMMPS data file relates to mass. Disc: mass = density pi d^2/4,
// the areal density that `set ... density/disc` uses (our masses give 4/pi for every disk). Sphere:
// mass = density pi d^3/6, what LAMMPS's read_data and write_data use for atom_style sphere even in 2D.
enum class LammpsDensity { Disc, Sphere };

// LAMMPS data file text. Velocities are written as laboratory velocities (peculiar + gdot y e_x,
// with gdot at the half step t - dt/2 where the stored velocities live). Positions are wrapped into
// the triclinic cell with xy = gamma L reduced into [-L/2, L/2); ids are ours + 1; type 1 = large,
// type 2 = small disks.
//
// `comment` (free text, lines separated by '\n') is written after the title line, each line as
// "# line". LAMMPS reads header lines into a 256-byte buffer, so a line longer than
// kLammpsCommentWidth is cut into pieces, each continued on a line that starts "#+ ". Readers
// (LAMMPS, fromLammpsData) skip them. The codec gives it no meaning.
inline constexpr std::size_t kLammpsCommentWidth = 200;
std::string toLammpsData(const WorldState& state, LammpsDensity density = LammpsDensity::Disc,
                         std::string_view comment = {});
// Imports a LAMMPS data file (atom_style sphere, 2D: z ignored). Diameters and masses are
// taken from the file; the tangential history starts empty; velocities are read as
// laboratory velocities and converted to peculiar ones using `shear_rate`.
// The box must be square; its xy tilt becomes a static strain gamma = xy / L (shear.base). File ids
// are mapped to 0..N-1 in increasing order. The returned state comes from a World built on the
// particles, so its Verlet list is valid.
WorldState fromLammpsData(std::string_view text, const ContactParams& contact, const EngineParams& engine,
                          double shear_rate = 0.0, LammpsDensity density = LammpsDensity::Disc);

// One frame of a LAMMPS text dump (ITEM: TIMESTEP / NUMBER OF ATOMS / BOX BOUNDS xy xz yz / ATOMS
// id type x y z vx vy vz radius omegaz).
//
// A dump has no comment lines: a non-empty `comment` goes after "ITEM: NUMBER OF ATOMS # " on that
// header line, the one place both LAMMPS (read_dump, rerun: the ITEM: TIMESTEP line must be bare)
// and OVITO (which matches the line's start) accept text. One line, at most kLammpsDumpCommentMax
// bytes (LAMMPS reads dump lines into a 1024-byte buffer); otherwise std::invalid_argument.
inline constexpr std::size_t kLammpsDumpCommentMax = 900;
std::string lammpsDumpFrame(const WorldState& state, uint64_t timestep, std::string_view comment = {});

}  // namespace dem
