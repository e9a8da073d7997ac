// LAMMPS text dump frames (the format of `dump custom`, readable by OVITO and LAMMPS's rerun).
#include <algorithm>
#include <stdexcept>
#include <string>

#include "codec_common.h"

namespace dem {

using codec_detail::appendText;
using codec_detail::textBuffer;
using codec_detail::LammpsFrame;
using codec_detail::lammpsFrame;

std::string lammpsDumpFrame(const WorldState& state, uint64_t timestep, std::string_view comment) {
    if (comment.find('\n') != std::string_view::npos || comment.size() > kLammpsDumpCommentMax)
        throw std::invalid_argument("lammpsDumpFrame: the comment must be one line of at most " +
                                    std::to_string(kLammpsDumpCommentMax) + " bytes (LAMMPS's dump line buffer)");
    const LammpsFrame f = lammpsFrame(state, "lammpsDumpFrame");
    const Particles& p = state.particles;
    std::string out = textBuffer(p.size());
    // Triclinic bounds as LAMMPS writes them: the bounding box of the tilted cell, then the tilt.
    appendText(out, "ITEM: TIMESTEP\n", timestep, "\nITEM: NUMBER OF ATOMS");
    if (!comment.empty()) {
        out += " # ";
        out.append(comment.data(), comment.size());
    }
    appendText(out, "\n", uint64_t{p.size()},
               "\nITEM: BOX BOUNDS xy xz yz pp pp pp\n", std::min(0.0, f.xy), ' ', f.L + std::max(0.0, f.xy), ' ', f.xy,
               "\n0 ", f.L, " 0\n-0.5 0.5 0\nITEM: ATOMS id type x y z vx vy vz radius omegaz\n");
    for (std::size_t k : f.order)
        appendText(out, uint64_t{p.id[k]} + 1, ' ', uint64_t(f.type[k]), ' ', f.x[k], ' ', f.y[k], " 0 ", f.vx[k], ' ',
                   f.vy[k], " 0 ", 0.5 * p.d[k], ' ', p.w[k], '\n');
    return out;
}

}  // namespace dem
