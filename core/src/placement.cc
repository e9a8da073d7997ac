// Overlap removal of the random placement (docs/MODEL.md §7 step 1) by FIRE, the fast inertial
// relaxation engine of Bitzek, Koskinen, Gähler, Moseler & Gumbsch, PRL 97, 170201 (2006), on
// the harmonic overlap energy E = sum_{i<j} (d_ij - r_ij)^2 / 2 (unit masses and stiffness: only
// the minimum matters, not the path).
//
// Why: at phi_I = 0.75 the placement overlaps by up to a diameter. Relaxed by the contact
// dynamics, it turns into a gas whose temperature decays only through collisions (more than
// 1e6 steps at N = 2000). The minimum of E is reached in a few hundred FIRE iterations and
// leaves the disks at rest.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <vector>

#include "dem/protocols.h"

namespace dem {

namespace {

// FIRE's parameters as published (Bitzek et al. 2006, Table/text): N_min, f_inc, f_dec,
// alpha_start, f_alpha. The time step: the stiffest mode of a disk with z contacts of unit
// stiffness has omega^2 <= 2 z; at z <= 8 dt_max = 0.2 stays under 2/omega.
constexpr int kNMin = 5;
constexpr double kFInc = 1.1, kFDec = 0.5, kAlphaStart = 0.1, kFAlpha = 0.99;
constexpr double kDtStart = 0.02, kDtMax = 0.2;
constexpr double kForceTolerance = 1e-12;

// Cell list over the periodic box, rebuilt at every iteration (the disks move by up to
// dt_max * |v| per iteration, which a persistent list would have to track).
class Cells {
public:
    Cells(double L, double dmax) : m_L(L) {
        m_nc = std::max<long>(1, static_cast<long>(std::floor(L / dmax)));
        m_start.assign(static_cast<std::size_t>(m_nc * m_nc + 1), 0);
    }
    bool usable() const { return m_nc >= 3; }  // otherwise a neighbor cell repeats
    long count() const { return m_nc; }
    void build(const std::vector<double>& x, const std::vector<double>& y) {
        const std::size_t n = x.size();
        m_cell.resize(n);
        std::fill(m_start.begin(), m_start.end(), 0u);
        for (std::size_t i = 0; i < n; ++i) {
            const long cx = std::min(m_nc - 1, static_cast<long>(x[i] / m_L * static_cast<double>(m_nc)));
            const long cy = std::min(m_nc - 1, static_cast<long>(y[i] / m_L * static_cast<double>(m_nc)));
            m_cell[i] = static_cast<uint32_t>(cy * m_nc + cx);
            ++m_start[m_cell[i] + 1];
        }
        for (std::size_t c = 1; c < m_start.size(); ++c) m_start[c] += m_start[c - 1];
        m_members.resize(n);
        std::vector<uint32_t> fill(m_start.begin(), m_start.end() - 1);
        for (std::size_t i = 0; i < n; ++i) m_members[fill[m_cell[i]]++] = static_cast<uint32_t>(i);
    }
    // Calls f(i, j) once for every unordered pair in the same or neighboring cells.
    template <class F>
    void forEachPair(F&& f) const {
        for (long cy = 0; cy < m_nc; ++cy)
            for (long cx = 0; cx < m_nc; ++cx) {
                const uint32_t c = static_cast<uint32_t>(cy * m_nc + cx);
                // Half of the 3x3 stencil: self, E, NE, N, NW.
                static constexpr int kOff[5][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}, {-1, 1}};
                for (const auto& o : kOff) {
                    const long ox = (cx + o[0] + m_nc) % m_nc, oy = (cy + o[1] + m_nc) % m_nc;
                    const uint32_t c2 = static_cast<uint32_t>(oy * m_nc + ox);
                    for (uint32_t a = m_start[c]; a < m_start[c + 1]; ++a)
                        for (uint32_t b = (c2 == c ? a + 1 : m_start[c2]); b < m_start[c2 + 1]; ++b)
                            f(m_members[a], m_members[b]);
                }
            }
    }

private:
    double m_L;
    long m_nc;
    std::vector<uint32_t> m_start, m_cell, m_members;
};

}  // namespace

std::size_t removeOverlaps(Particles& p, double L, std::size_t max_iterations) {
    const std::size_t n = p.size();
    if (n < 2) return 0;
    const double dmax = *std::max_element(p.d.begin(), p.d.end());
    for (std::size_t i = 0; i < n; ++i) {  // into [0, L): the cell index needs it
        p.x[i] -= L * std::floor(p.x[i] / L);
        p.y[i] -= L * std::floor(p.y[i] / L);
    }
    Cells cells(L, dmax);
    std::vector<double> fx(n), fy(n), vx(n, 0.0), vy(n, 0.0);
    // Overlap forces with the minimum image; returns whether any pair overlaps.
    auto forces = [&]() {
        std::fill(fx.begin(), fx.end(), 0.0);
        std::fill(fy.begin(), fy.end(), 0.0);
        bool any = false;
        auto pair = [&](uint32_t i, uint32_t j) {
            double dx = p.x[i] - p.x[j], dy = p.y[i] - p.y[j];
            dx -= L * std::round(dx / L);
            dy -= L * std::round(dy / L);
            const double dij = 0.5 * (p.d[i] + p.d[j]);
            const double r2 = dx * dx + dy * dy;
            if (r2 >= dij * dij) return;
            any = true;
            const double r = std::sqrt(r2);
            // -dE/dr_i = (d_ij - r) n_ij; coincident centres get an arbitrary but fixed direction.
            const double s = r > 0.0 ? (dij - r) / r : 0.0;
            const double ux = r > 0.0 ? dx * s : dij, uy = r > 0.0 ? dy * s : 0.0;
            fx[i] += ux, fy[i] += uy;
            fx[j] -= ux, fy[j] -= uy;
        };
        if (cells.usable()) {
            cells.build(p.x, p.y);
            cells.forEachPair(pair);
        } else {
            for (uint32_t i = 0; i < n; ++i)
                for (uint32_t j = i + 1; j < n; ++j) pair(i, j);
        }
        return any;
    };

    double dt = kDtStart, alpha = kAlphaStart;
    int positive = 0;
    std::size_t it = 0;
    for (; it < max_iterations; ++it) {
        if (!forces()) break;
        double power = 0.0, v2 = 0.0, f2 = 0.0, fmax2 = 0.0;
        for (std::size_t i = 0; i < n; ++i) {
            power += fx[i] * vx[i] + fy[i] * vy[i];
            v2 += vx[i] * vx[i] + vy[i] * vy[i];
            const double fi2 = fx[i] * fx[i] + fy[i] * fy[i];
            f2 += fi2;
            fmax2 = std::max(fmax2, fi2);
        }
        if (fmax2 < kForceTolerance * kForceTolerance) break;
        if (power > 0.0) {
            // Steer the velocity towards the force: v = (1 - alpha) v + alpha |v| F/|F|.
            const double mix = alpha * std::sqrt(v2 / f2);
            for (std::size_t i = 0; i < n; ++i) {
                vx[i] = (1.0 - alpha) * vx[i] + mix * fx[i];
                vy[i] = (1.0 - alpha) * vy[i] + mix * fy[i];
            }
            if (++positive > kNMin) {
                dt = std::min(dt * kFInc, kDtMax);
                alpha *= kFAlpha;
            }
        } else {
            // Uphill: stop, take a smaller step, restart the mixing.
            std::fill(vx.begin(), vx.end(), 0.0);
            std::fill(vy.begin(), vy.end(), 0.0);
            dt *= kFDec;
            alpha = kAlphaStart;
            positive = 0;
        }
        for (std::size_t i = 0; i < n; ++i) {  // semi-implicit Euler
            vx[i] += dt * fx[i];
            vy[i] += dt * fy[i];
            p.x[i] += dt * vx[i];
            p.y[i] += dt * vy[i];
            p.x[i] -= L * std::floor(p.x[i] / L);
            p.y[i] -= L * std::floor(p.y[i] / L);
        }
    }
    return it;
}

}  // namespace dem
