// LAMMPS text dump frames (the format of `dump custom`, readable by OVITO and LAMMPS's rerun).
#include <algorithm>

#include "codec_common.h"

namespace dem {

using codec_detail::appendNumber;
using codec_detail::LammpsFrame;
using codec_detail::lammpsFrame;

std::string lammpsDumpFrame(const WorldState& state, uint64_t timestep) {
    const LammpsFrame f = lammpsFrame(state, "lammpsDumpFrame");
    const Particles& p = state.particles;
    const std::size_t n = p.size();
    std::string out;
    out.reserve(256 + n * 160);
    out += "ITEM: TIMESTEP\n";
    appendNumber(out, timestep);
    out += "\nITEM: NUMBER OF ATOMS\n";
    appendNumber(out, uint64_t{n});
    // Triclinic bounds as LAMMPS writes them: the bounding box of the tilted cell, then the tilt.
    out += "\nITEM: BOX BOUNDS xy xz yz pp pp pp\n";
    appendNumber(out, std::min(0.0, f.xy));
    out += ' ';
    appendNumber(out, f.L + std::max(0.0, f.xy));
    out += ' ';
    appendNumber(out, f.xy);
    out += "\n0 ";
    appendNumber(out, f.L);
    out += " 0\n-0.5 0.5 0\nITEM: ATOMS id type x y z vx vy vz radius omegaz\n";
    for (std::size_t k : f.order) {
        appendNumber(out, uint64_t{p.id[k]} + 1);
        out += ' ';
        appendNumber(out, uint64_t(f.type[k]));
        out += ' ';
        appendNumber(out, f.x[k]);
        out += ' ';
        appendNumber(out, f.y[k]);
        out += " 0 ";
        appendNumber(out, f.vx[k]);
        out += ' ';
        appendNumber(out, f.vy[k]);
        out += " 0 ";
        appendNumber(out, 0.5 * p.d[k]);
        out += ' ';
        appendNumber(out, p.w[k]);
        out += '\n';
    }
    return out;
}

}  // namespace dem
