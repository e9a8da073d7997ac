// The LAMMPS view of a state, shared by the data-file writer (lammps_data.cc) and the dump
// writer (lammps_dump.cc).
#include <algorithm>
#include <cmath>
#include <limits>
#include <numeric>

#include "codec_common.h"

namespace dem::codec_detail {

LammpsFrame lammpsFrame(const WorldState& s, const std::string& who) {
    validateState(s, who);
    LammpsFrame f;
    const Particles& p = s.particles;
    const std::size_t n = p.size();
    f.L = s.L;
    f.gamma = s.shear.strain(s.time);
    // Stored velocities are the half-step c^{n-1/2} (docs/MODEL.md §4), so their streaming part
    // uses the rate at the same time level.
    f.rate = s.shear.rate(s.time - 0.5 * s.engine.dt);
    const double L = s.L;
    const double gw = f.gamma - std::floor(f.gamma + 0.5);
    f.xy = gw * L;
    if (f.xy >= 0.5 * L) f.xy -= L;  // guards the rounding of gw * L
    f.order.resize(n);
    std::iota(f.order.begin(), f.order.end(), std::size_t{0});
    std::sort(f.order.begin(), f.order.end(), [&](std::size_t a, std::size_t b) { return p.id[a] < p.id[b]; });
    f.x.resize(n);
    f.y.resize(n);
    f.vx.resize(n);
    f.vy.resize(n);
    f.type.resize(n);
    double dmin = std::numeric_limits<double>::infinity(), dmax = 0;
    for (double d : p.d) {
        dmin = std::min(dmin, d);
        dmax = std::max(dmax, d);
    }
    const double dsplit = 0.5 * (dmin + dmax);
    for (std::size_t k = 0; k < n; ++k) {
        // Lees–Edwards wrap in y: the image at y + L is shifted by gamma L in x (MODEL.md §5).
        double kimg = std::floor(p.y[k] / L);
        double y = p.y[k] - kimg * L;
        if (y >= L) {
            y -= L;
            kimg += 1;
        } else if (y < 0) {
            y += L;
            kimg -= 1;
        }
        double x = p.x[k] - kimg * f.gamma * L;
        // Into the triclinic cell: xy y / L <= x < L + xy y / L.
        const double left = f.xy * y / L;
        x -= std::floor((x - left) / L) * L;
        if (x >= left + L) x -= L;
        if (x < left) x += L;
        f.x[k] = x;
        f.y[k] = y;
        f.vx[k] = p.cx[k] + f.rate * y;  // laboratory velocity (MODEL.md §3)
        f.vy[k] = p.cy[k];
        f.type[k] = (dmin == dmax || p.d[k] > dsplit) ? 1 : 2;
    }
    return f;
}

}  // namespace dem::codec_detail
