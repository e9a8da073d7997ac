// Private state of World, shared by the step loop (world.cc) and the measurements (measure.cc).
#pragma once

#include <array>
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

// A disk's sums over its pairs in one step: the force on it, the tangential forces (same for both
// disks of a pair: MODEL.md §2) and the count of its sticking contacts (their dashpot acts on the
// spin), one 32-byte record, added in two vector additions.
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

    // Verlet list, and per disk the sums of its pair forces in the current step.
    std::vector<NeighborPair> pairs;
    std::vector<PairOut> pacc;  // 1 per disk: its sums, added in pair order (all zero between steps)
    // Per pair, from its image (kx, ky) and L at the last rebuild or restore (indexPairs; L only
    // changes in scaleBox, which forces a rebuild): kx L, ky L and ky as doubles, the factors of the
    // image shift (kx L + ky gamma L, ky L) that do not change between rebuilds.
    std::vector<double> img_kxL, img_kyL, img_ky;

    // The team's partition (indexPairs, engine.threads > 1; the "Determinism" note of world.cc).
    // Member t owns disks [member_begin[t], member_begin[t + 1]) and evaluates, in pair order, every
    // pair that touches one of them: its own pairs (first disk owned) and its foreign ones (only
    // the second disk owned), the latter again after their owner, for the sums of its own disk.
    struct PairRun {
        uint32_t begin, end;  // pairs [begin, end)
        bool foreign;
    };
    std::vector<uint32_t> member_begin;
    std::vector<double> next_x, next_y, next_cx, next_cy, next_w;  // a team step's new state, swapped into p
    std::vector<std::vector<PairRun>> runs_of;  // per member, in pair order
    std::vector<uint32_t> shared_pairs;         // pairs whose two disks have different owners
    std::vector<double> ut_before;              // per pair: u_t as the step began, read by foreign evaluations
    // Stress blocks whose pairs have more than one owner: each owner stores its pairs' r (x) F in
    // stress_terms (2 per pair, in the block's slot), and the block is summed in order after the team.
    std::vector<uint32_t> block_slot;  // per stress block: 0 if one member owns all its pairs, else 1 + slot
    std::vector<Lanes> stress_terms;
    std::vector<double> x_ref, y_ref;
    double strain_ref = 0;
    bool rebuild_pending = true;
    double max_disp2 = 0;          // largest squared non-affine displacement since the rebuild
    bool max_disp2_valid = false;  // measured by the last drift under the current schedule
    double m_dmax = 0;             // largest diameter, at the last rebuild
    std::vector<Lanes> block_sums;  // 2 per stress block: (sxx, sxy), (syx, syy)

    // Cell list scratch (reused between rebuilds; never touched by the step loop).
    std::vector<uint32_t> cell_start, perm;
    Particles scratch;

    WorldStats stats;
    std::unique_ptr<ThreadTeam> team;  // created at the first step with engine.threads > 1
    // Thread fallback (advance() in world.cc): not part of the state, never changes results.
    bool adaptive_threads = true;
    static constexpr std::size_t kAdaptProbe = 32;  // steps timed on each way per period
    uint64_t adapt_phase = 0;                        // steps into this period
    uint64_t adapt_period = UINT64_MAX;              // this period's length, set by its probe's choice
    int adapt_single_streak = 0;                     // periods in a row that chose one thread
    bool adapt_probe_cut = false;                    // this probe's team was cut short: one thread
    std::array<double, kAdaptProbe> adapt_team_dt{}, adapt_single_dt{};  // this period's probe steps, s
    bool adapt_single = false;                       // this period runs on one thread
    double adapt_single_median = 0;                  // of this period's one-thread probe, s
    double adapt_window_s = 0;                       // the team's steps since the probe or the last window
    int adapt_window_steps = 0;

    double offset() const { return shear.strain(time) * L; }  // unwrapped image shift gamma L
    double maxDiameter() const;
    double strainRate() const { return shear.rate(time); }

    void deriveInverseMasses();
    void maybeRebuild();
    void rebuild();
    void indexPairs();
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
