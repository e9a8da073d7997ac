// Private state of World, shared by the step loop (world.cc) and the measurements (measure.cc).
#pragma once

#include <cmath>
#include <vector>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

#include "dem/world.h"
#include "thread_team.h"

namespace dem {

// Two doubles in one SSE2 register; GCC/Clang lower each operation to one instruction that does the
// scalar operation lane by lane (with -ffp-contract=off: the same bits as two scalar operations).
typedef double Lanes __attribute__((vector_size(16)));
typedef decltype(Lanes{} < Lanes{}) LaneMask;  // a comparison's result: all ones where true

// sqrt per lane, correctly rounded as std::sqrt is (IEEE 754).
inline Lanes sqrtLanes(Lanes v) {
#if defined(__SSE2__)
    return (Lanes)_mm_sqrt_pd((__m128d)v);
#else
    return Lanes{std::sqrt(v[0]), std::sqrt(v[1])};
#endif
}

// A pair's force evaluation as one of its two disks gathers it (pass 2 of the step): the force on
// that disk, the tangential force (same for both: MODEL.md §2) and 1.0 while the pair sticks (its
// dashpot acts on the spins). Stored per pair and role at index 2 pair + role, the value the
// incidence lists hold, so that the gather reads one 32-byte record per incidence and adds it in
// two vector additions.
struct alignas(32) PairOut {
    Lanes f;           // (F_x, F_y) on this disk
    Lanes ft_stick;    // (F_t, sticking)
};

// Geometry of one Verlet pair at the current positions (docs/MODEL.md §5).
struct PairGeometry {
    double dx, dy;  // r_ij through the Lees–Edwards image stored with the pair
    double r2;
    double dij;  // (d_i + d_j) / 2
};

// The contact law of docs/MODEL.md §2 for one overlapping pair: inputs are the geometry, the
// laboratory relative velocity and the spins; outputs the force on i and the new history.
struct ContactEval {
    double nx, ny;  // unit normal, j -> i
    double un;      // overlap r - d_ij (< 0)
    double fn_el;   // elastic normal force -kn u_n
    double fn;      // total normal force (not clipped at zero: MODEL.md §2)
    double ft;      // tangential force, Coulomb-capped on fn_el
    double vt;      // tangential relative velocity at the contact
    double ut;      // spring stretch after this evaluation: the one the force used, or frozen
    bool sliding;
};

// ut: the stretch of the previous evaluation, u_t^{n-1}. The spring is advanced before it acts,
// u_t^n = u_t^{n-1} + dt v_t^{n-1/2}, so that it sits at the time level of the overlap (MODEL.md §4).
inline ContactEval evalContact(const ContactParams& cp, const PairGeometry& g, double dvx, double dvy,
                               double spin_sum /* d_i w_i + d_j w_j */, double ut, double dt) {
    ContactEval c;
    const double r = std::sqrt(g.r2);
    const double inv_r = 1.0 / r;
    c.nx = g.dx * inv_r;
    c.ny = g.dy * inv_r;
    // t = (-n_y, n_x); v_n, v_t with laboratory velocities (MODEL.md §2)
    const double vn = dvx * c.nx + dvy * c.ny;
    c.vt = -dvx * c.ny + dvy * c.nx - 0.5 * spin_sum;
    c.un = r - g.dij;
    c.fn_el = -cp.kn * c.un;
    c.fn = c.fn_el - cp.zeta_n * vn;
    const double ut_trial = ut + c.vt * dt;  // du_t/dt = v_t while sticking (MODEL.md §2)
    const double ft_trial = -cp.kt * ut_trial - cp.zeta_t * c.vt;
    const double cap = cp.mu * c.fn_el;
    c.sliding = !(std::fabs(ft_trial) < cap);
    c.ft = c.sliding ? std::copysign(cap, ft_trial) : ft_trial;
    c.ut = c.sliding ? ut : ut_trial;  // frozen while sliding
    return c;
}

struct World::Impl {
    ContactParams cp;
    EngineParams ep;
    double L = 0;
    double time = 0;
    uint64_t step = 0;
    Oscillation shear;
    Particles p;

    // Derived, per storage index.
    std::vector<double> inv_m, inv_I;

    // Verlet list and its per-pair force results from the last force evaluation.
    std::vector<NeighborPair> pairs;
    std::vector<PairOut> pout;  // 2 per pair: role 0 (i of the pair), role 1 (j)
    std::vector<PairOut> pacc;  // 1 per disk: its sums, added in pair order on one thread (all zero between steps)
    // Per pair, from its image (kx, ky) and L at the last rebuild or restore (buildIncidence; L only
    // changes in scaleBox, which forces a rebuild): kx L, ky L and ky as doubles, the factors of the
    // image shift (kx L + ky gamma L, ky L) that do not change between rebuilds.
    std::vector<double> img_kxL, img_kyL, img_ky;
    // Incidence lists: for particle i, inc[inc_start[i] .. inc_start[i+1]) = 2*pair + role
    // (role 0: i of the pair, 1: j). Summation in this fixed order makes the result independent
    // of how many threads run the loop.
    std::vector<uint32_t> inc_start;
    std::vector<uint32_t> inc;

    std::vector<double> x_ref, y_ref;
    double strain_ref = 0;
    bool rebuild_pending = true;
    double max_disp2 = 0;          // largest squared non-affine displacement since the rebuild
    bool max_disp2_valid = false;  // measured by the last drift under the current schedule
    double m_dmax = 0;             // largest diameter, at the last rebuild
    std::vector<double> block_sums;

    // Cell list scratch (reused between rebuilds; never touched by the step loop).
    std::vector<uint32_t> cell_start, perm;
    Particles scratch;

    WorldStats stats;
    std::unique_ptr<ThreadTeam> team;  // created at the first step with engine.threads > 1
    // Thread fallback (advance() in world.cc): not part of the state, never changes results.
    bool adaptive_threads = true;
    uint64_t adapt_step = 0;                       // steps since the first, on engine.threads > 1
    double adapt_team_s = 0, adapt_single_s = 0;   // time of this period's probes

    double offset() const { return shear.strain(time) * L; }  // unwrapped image shift gamma L
    double maxDiameter() const;
    double strainRate() const { return shear.rate(time); }

    void deriveInverseMasses();
    void maybeRebuild();
    void rebuild();
    void buildIncidence();
    template <bool kStress>
    StressTensor advance();

    PairGeometry geometry(const NeighborPair& q, double off) const {
        PairGeometry g;
        const double sx = q.kx * L + q.ky * off;
        const double sy = q.ky * L;
        g.dx = (p.x[q.i] - p.x[q.j]) - sx;
        g.dy = (p.y[q.i] - p.y[q.j]) - sy;
        g.r2 = g.dx * g.dx + g.dy * g.dy;
        g.dij = 0.5 * (p.d[q.i] + p.d[q.j]);
        return g;
    }
};

}  // namespace dem
