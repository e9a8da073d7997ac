// The step loop: Verlet list with Lees–Edwards images, the contact law, SLLOD leapfrog.
//
// Determinism: every floating-point sum has a fixed order that does not depend on the thread
// count. Pair forces are computed per pair (pass 1) and added to both disks' sums in pair order.
// On a team, member t owns a contiguous range of disks and evaluates, in pair order, every pair
// that touches one of them, adding to its own disks' sums only: a pair whose disks have two
// owners is evaluated twice, from the same inputs, so each disk's sum is the one-thread sum.
// Stress sums go through fixed-size blocks of pairs, summed in order. Hence the same state steps
// to the same bits on any thread count. The 2-lane
// vector code (SSE2 through GCC vector extensions) does in each lane the operations the scalar
// code does, in the same order; with -ffp-contract=off that gives the same bits.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>
#include <numeric>
#include <sstream>
#include <type_traits>
#include <tuple>
#include <utility>

#include "dem/num.h"
#include "world_impl.h"

namespace dem {
namespace {

constexpr std::size_t kStressBlock = 2048;  // pairs per stress partial sum
// Thread fallback (see advance): a probe of 32 one-thread steps, then 32 team steps (8 when all 8
// were slower than one thread), every 4096 steps; a load that arrives while the team runs is
// noticed within a window of 256 team steps. A period that chose one thread lasts 512 steps, and
// each further choice of one thread in a row doubles it up to 4096: a probe misled by a moment's
// load on an idle machine then costs 512 one-thread steps, not 4096.
constexpr uint64_t kAdaptPeriod = 4096;  // and World::Impl::kAdaptProbe = 32
constexpr uint64_t kAdaptFirstSinglePeriod = 512;
constexpr std::size_t kAdaptProbeCut = 8;
constexpr int kAdaptWindow = 256;
using Clock = std::chrono::steady_clock;

template <std::size_t K>
double medianOf(std::array<double, K> v) {
    std::nth_element(v.begin(), v.begin() + K / 2, v.end());
    return v[K / 2];
}

std::string describePosition(const Particles& p, std::size_t k) {
    std::ostringstream s;
    s.precision(17);
    s << "particle id " << p.id[k] << " at (" << p.x[k] << ", " << p.y[k] << ") with velocity (" << p.cx[k]
      << ", " << p.cy[k] << ") and spin " << p.w[k];
    return s.str();
}

// Where pass 1 puts a pair's results: added at once to the sums of its disks (pacc), in pair order.
// The sums of the disk that is i of a run of consecutive pairs stay in registers while the run
// lasts (no other pair of the run touches that disk); apart pairs add nothing (zeros leave a sum
// begun at +0.0 unchanged). On a team (kAllOwned false) a member adds only to its own disks' sums,
// so that each disk's sum is added by one thread, in pair order, as on one thread.
template <bool kAllOwned>
struct ScatterSink {
    PairOut* acc;
    uint32_t lo = 0, len = 0;  // the member's disks [lo, lo + len) (kAllOwned: every disk)
    uint32_t cur = UINT32_MAX;  // the disk whose sums are in f, ts
    Lanes f = {0.0, 0.0}, ts = {0.0, 0.0};
    static constexpr Lanes minus_one = {-1.0, -1.0};  // j gets -F (MODEL.md §2) as -1.0 * F, for any value
    void apart(std::size_t) {}
    void put(std::size_t, uint32_t i, uint32_t j, Lanes fi, Lanes tsi) {
        if (i != cur) {
            flush();
            cur = i;
            f = acc[i].f;
            ts = acc[i].ft_stick;
        }
        f += fi;
        ts += tsi;
        if (kAllOwned || j - lo < len) {
            acc[j].f += minus_one * fi;
            acc[j].ft_stick += tsi;
        }
    }
    void flush() {
        if (cur == UINT32_MAX) return;
        acc[cur].f = f;
        acc[cur].ft_stick = ts;
    }
    double ut(const NeighborPair& q, std::size_t) const { return q.ut; }
    void setUt(NeighborPair& q, std::size_t, double v) const { q.ut = v; }
};

// A team member's foreign pairs: their first disk belongs to another member, which owns the pair's
// history and writes it during this pass; so the evaluation here reads u_t as the step began and
// adds only to the second disk's sums. Same inputs as the owner's evaluation: the same bits.
struct ForeignSink {
    PairOut* acc;
    const double* ut_before;
    static constexpr Lanes minus_one = {-1.0, -1.0};
    void apart(std::size_t) {}
    void put(std::size_t, uint32_t, uint32_t j, Lanes fi, Lanes tsi) const {
        acc[j].f += minus_one * fi;
        acc[j].ft_stick += tsi;
    }
    void flush() const {}
    double ut(const NeighborPair&, std::size_t k) const { return ut_before[k]; }
    void setUt(NeighborPair&, std::size_t, double) const {}
};

}  // namespace

double World::Impl::maxDiameter() const {
    double dmax = 0;
    for (double d : p.d) dmax = std::max(dmax, d);
    return dmax;
}

void World::Impl::deriveInverseMasses() {
    const std::size_t n = p.size();
    inv_m.resize(n);
    inv_I.resize(n);
    for (std::size_t k = 0; k < n; ++k) {
        inv_m[k] = 1.0 / p.m[k];
        inv_I[k] = 1.0 / diskInertia(p.m[k], p.d[k]);
    }
}

// docs/MODEL.md §5: the list stays valid while no pair can have closed a gap of `skin`:
// |Δr_ij| <= 2 max_k |non-affine displacement of k| + |Δγ| |Δy_ij|, with |Δy_ij| bounded by
// the largest pair cutoff plus one skin.
void World::Impl::maybeRebuild() {
    if (!rebuild_pending) {
        const double dgamma = shear.strain(time) - strain_ref;
        double max2 = max_disp2;
        if (!max_disp2_valid) {  // after setShear or a restore: recompute what the last drift measured
            max2 = 0;
            for (std::size_t k = 0; k < p.size(); ++k) {
                const double ux = p.x[k] - x_ref[k] - dgamma * y_ref[k];
                const double uy = p.y[k] - y_ref[k];
                max2 = std::max(max2, ux * ux + uy * uy);
            }
        }
        const double reach = m_dmax + 2.0 * ep.skin;
        if (2.0 * std::sqrt(max2) + std::fabs(dgamma) * reach <= ep.skin) return;
    }
    rebuild();
}

void World::Impl::rebuild() {
    const std::size_t n = p.size();
    const double off = offset();

    // Wrap into [0, L)^2 through the Lees–Edwards images (MODEL.md §5): crossing the top
    // shifts x by -gamma L; peculiar velocities are unchanged.
    for (std::size_t k = 0; k < n; ++k) {
        const double ky = std::floor(p.y[k] / L);
        if (ky != 0.0) {
            p.y[k] -= ky * L;
            p.x[k] -= ky * off;
        }
        const double kx = std::floor(p.x[k] / L);
        if (kx != 0.0) p.x[k] -= kx * L;
        // floor() can leave exactly L after the subtraction of a tiny negative coordinate.
        if (p.y[k] >= L) p.y[k] -= L;
        if (p.x[k] >= L) p.x[k] -= L;
    }

    // Cells of at least the largest cutoff; fewer than 5 per side and the stencil would meet
    // itself, so small boxes use the all-pairs search instead.
    m_dmax = maxDiameter();
    const double rc = m_dmax + ep.skin;
    // More cells than ~4 per disk only cost memory (and a corrupt L must not overflow int).
    const double max_cells = 2.0 * std::sqrt(static_cast<double>(n)) + 8.0;
    const int nc = static_cast<int>(std::min(std::floor(L / rc), max_cells));
    const bool use_cells = nc >= 5;
    const int ncell = use_cells ? nc : 1;
    const double cs = L / ncell;
    auto cellOf = [&](std::size_t k) {
        int cx = std::min(ncell - 1, static_cast<int>(p.x[k] / cs));
        int cy = std::min(ncell - 1, static_cast<int>(p.y[k] / cs));
        return cy * ncell + cx;
    };

    // Spatial sort by cell (counting sort, stable): neighbors end up close in memory.
    cell_start.assign(static_cast<std::size_t>(ncell) * ncell + 1, 0);
    for (std::size_t k = 0; k < n; ++k) ++cell_start[cellOf(k) + 1];
    std::partial_sum(cell_start.begin(), cell_start.end(), cell_start.begin());
    perm.resize(n);
    {
        std::vector<uint32_t> fill(cell_start.begin(), cell_start.end() - 1);
        for (std::size_t k = 0; k < n; ++k) perm[fill[cellOf(k)]++] = static_cast<uint32_t>(k);
    }
    scratch.resize(n);
    for (std::size_t k = 0; k < n; ++k) p.copyTo(perm[k], scratch, k);
    std::swap(p, scratch);
    deriveInverseMasses();

    // History of the old list, keyed by the id pair (order-free: u_t is symmetric in i, j).
    struct Keyed {
        uint64_t key;
        double ut;
    };
    std::vector<Keyed> old;
    old.reserve(pairs.size());
    for (const auto& q : pairs) {
        if (q.ut == 0.0) continue;
        const uint32_t a = scratch.id[q.i], b = scratch.id[q.j];  // scratch holds the old order
        const uint64_t key = (static_cast<uint64_t>(std::min(a, b)) << 32) | std::max(a, b);
        old.push_back({key, q.ut});
    }
    std::sort(old.begin(), old.end(), [](const Keyed& u, const Keyed& v) { return u.key < v.key; });

    pairs.clear();
    auto consider = [&](uint32_t i, uint32_t j, int ky) {
        double dx = p.x[i] - p.x[j] - ky * off;
        const double kx = std::nearbyint(dx / L);
        dx -= kx * L;
        const double dy = p.y[i] - p.y[j] - ky * L;
        const double cut = 0.5 * (p.d[i] + p.d[j]) + ep.skin;
        if (dx * dx + dy * dy >= cut * cut) return;
        NeighborPair q;
        q.i = i;
        q.j = j;
        q.kx = static_cast<int32_t>(kx);
        q.ky = ky;
        pairs.push_back(q);
    };
    if (use_cells) {
        for (uint32_t i = 0; i < n; ++i) {
            const int cyi = std::min(ncell - 1, static_cast<int>(p.y[i] / cs));
            for (int drow = -1; drow <= 1; ++drow) {
                int row = cyi + drow;
                int ky = 0;
                if (row < 0) row += ncell, ky = -1;
                if (row >= ncell) row -= ncell, ky = 1;
                // Across the y boundary the neighbor row is shifted by the offset (MODEL.md §5).
                const double xs = p.x[i] - ky * off;
                const int c0 = static_cast<int>(std::floor((xs - rc) / cs));
                const int c1 = static_cast<int>(std::floor((xs + rc) / cs));
                for (int c = c0; c <= c1; ++c) {
                    const int col = ((c % ncell) + ncell) % ncell;
                    const int cell = row * ncell + col;
                    for (uint32_t j = cell_start[cell]; j < cell_start[cell + 1]; ++j)
                        if (j > i) consider(i, j, ky);
                }
            }
        }
    } else {
        for (uint32_t i = 0; i < n; ++i)
            for (uint32_t j = i + 1; j < n; ++j) {
                const double dy = p.y[i] - p.y[j];
                consider(i, j, static_cast<int>(std::nearbyint(dy / L)));
            }
    }

    for (auto& q : pairs) {
        const uint32_t a = p.id[q.i], b = p.id[q.j];
        const uint64_t key = (static_cast<uint64_t>(std::min(a, b)) << 32) | std::max(a, b);
        auto it = std::lower_bound(old.begin(), old.end(), key, [](const Keyed& u, uint64_t k) { return u.key < k; });
        if (it != old.end() && it->key == key) q.ut = it->ut;
    }

    x_ref = p.x;
    y_ref = p.y;
    strain_ref = shear.strain(time);
    rebuild_pending = false;
    ++stats.rebuilds;
    indexPairs();
}

void World::Impl::indexPairs() {
    const std::size_t n = p.size();
    const std::size_t np = pairs.size();
    pacc.assign(n, PairOut{});
    img_kxL.resize(np);
    img_kyL.resize(np);
    img_ky.resize(np);
    for (std::size_t k = 0; k < np; ++k) {
        img_kxL[k] = pairs[k].kx * L;  // the products geometry() forms
        img_kyL[k] = pairs[k].ky * L;
        img_ky[k] = pairs[k].ky;
    }
    stats.pairs = np;

    // The team's partition: contiguous disk ranges, the same split as the particle pass. Each pair
    // goes to the runs of its first disk's owner and, where the second disk has another owner, to
    // that member's runs as foreign; appended in pair order, so every run list is in pair order.
    const int members = ep.threads;
    if (members <= 1) return;
    member_begin.resize(members + 1);
    for (int t = 0; t <= members; ++t) member_begin[t] = static_cast<uint32_t>(n * t / members);
    std::vector<uint8_t> owner(n);  // members <= 256 (validate)
    for (int t = 0; t < members; ++t)
        std::fill(owner.begin() + member_begin[t], owner.begin() + member_begin[t + 1], static_cast<uint8_t>(t));
    runs_of.assign(members, {});
    for (auto* v : {&next_x, &next_y, &next_cx, &next_cy, &next_w}) v->resize(n);
    shared_pairs.clear();
    ut_before.resize(np);  // written for the shared pairs before each team step
    auto append = [&](int t, uint32_t k, bool foreign) {
        auto& runs = runs_of[t];
        if (!runs.empty() && runs.back().end == k && runs.back().foreign == foreign)
            ++runs.back().end;
        else
            runs.push_back({k, k + 1, foreign});
    };
    const std::size_t nblocks = (np + kStressBlock - 1) / kStressBlock;
    block_slot.assign(nblocks, 0);
    for (uint32_t k = 0; k < np; ++k) {
        const int oi = owner[pairs[k].i], oj = owner[pairs[k].j];
        append(oi, k, false);
        if (oj != oi) {
            append(oj, k, true);
            shared_pairs.push_back(k);
        }
        if (owner[pairs[k / kStressBlock * kStressBlock].i] != oi) block_slot[k / kStressBlock] = 1;
    }
    uint32_t mixed = 0;
    for (uint32_t& slot : block_slot)
        if (slot) slot = ++mixed;
    stress_terms.resize(2 * kStressBlock * mixed);
}

// One leapfrog step (MODEL.md §4). Time levels:
//  - positions r^n at time t^n; velocities c, w at t^n - dt/2;
//  - dashpots and the SLLOD term use those half-step velocities and gdot(t^n - dt/2);
//  - the drift streams with the exact strain increment gamma(t^{n+1}) - gamma(t^n) at the
//    midpoint height, so a contact-free affine flow stays affine to rounding.
template <bool kStress>
StressTensor World::Impl::advance() {
    maybeRebuild();

    const std::size_t n = p.size();
    const std::size_t np = pairs.size();
    const double dt = ep.dt;
    const double off = offset();
    const double gdot_half = shear.rate(time - 0.5 * dt);
    const double dgamma = shear.strain(time + dt) - shear.strain(time);
    const double max_step2 = 0.25 * ep.skin * ep.skin;
    const std::size_t nblocks = kStress ? (np + kStressBlock - 1) / kStressBlock : 0;
    if constexpr (kStress) block_sums.resize(2 * nblocks);  // grows once; no allocation in steady state

    double max_overlap = 0.0;
    double max_disp2_new = 0.0;
    const double dgamma_ref = shear.strain(time + dt) - strain_ref;
    int bad_particle = 0;  // any non-finite or over-fast particle (located after the loop)

    const ContactParams cp = this->cp;
    const double* d = p.d.data();
    NeighborPair* pr = pairs.data();
    // Spin self-damping per sticking contact, dt zeta_t (d_i/2)^2 / I_i (MODEL.md §4); 0 disables.
    const double self_damping = ep.implicit_spin_damping ? dt * cp.zeta_t * 0.25 : 0.0;

    // ---- pass 1: pair forces (MODEL.md §2) ----
    // Returns the force on i and the pair's separation, so that the stress pass can sum r (x) F
    // in registers; apart pairs give a zero force (and add exact zeros to those sums).
    struct PairResult {
        double fx, fy, dx, dy, overlap;
    };
    // Captures by value: a lambda holding references to these locals made the compiler reload
    // each of them after every store of a pair result (the stores might alias them).
    const double L = this->L;
    double *px = p.x.data(), *py = p.y.data(), *pcx = p.cx.data(), *pcy = p.cy.data(), *pw = p.w.data();
    auto pairForce = [=](std::size_t k, auto& sink) __attribute__((always_inline)) {
        NeighborPair& q = pr[k];
        const uint32_t i = q.i, j = q.j;
        // Geometry through the pair's Lees–Edwards image (MODEL.md §5), as PairGeometry/geometry().
        PairGeometry g;
        const double sx = q.kx * L + q.ky * off;
        const double sy = q.ky * L;
        g.dx = (px[i] - px[j]) - sx;
        g.dy = (py[i] - py[j]) - sy;
        g.r2 = g.dx * g.dx + g.dy * g.dy;
        g.dij = 0.5 * (d[i] + d[j]);
        if (g.r2 >= g.dij * g.dij) {  // apart: no force, history erased (MODEL.md §2)
            sink.apart(k);
            sink.setUt(q, k, 0.0);
            return PairResult{0.0, 0.0, g.dx, g.dy, 0.0};
        }
        // Laboratory relative velocity: c_i - c_j + gdot dy e_x (MODEL.md §3).
        const double dvx = pcx[i] - pcx[j] + gdot_half * g.dy;
        const double dvy = pcy[i] - pcy[j];
        const double spin = d[i] * pw[i] + d[j] * pw[j];
        const ContactEval c = evalContact(cp, g, dvx, dvy, spin, sink.ut(q, k), dt);
        sink.setUt(q, k, c.ut);
        const double fx = c.fn * c.nx - c.ft * c.ny;
        const double fy = c.fn * c.ny + c.ft * c.nx;
        sink.put(k, i, j, Lanes{fx, fy}, Lanes{c.ft, c.sliding ? 0.0 : 1.0});
        return PairResult{fx, fy, g.dx, g.dy, -c.un / g.dij};
    };
    // Pairs k and k + 1 at once, one per lane (returns false when both are apart): pairForce's
    // operations in the same order in each lane (evalContact written out for Lanes), so the same
    // bits. Both lanes compute the contact law; an apart pair's lane is then replaced by
    // pairForce's apart results (zeros, history erased). The zero force of an apart pair reaches j
    // as -0.0 here and +0.0 in pairForce: the same sums, since a sum begun at +0.0 is never -0.0
    // and adding a zero leaves it unchanged.
    const double *kxL = img_kxL.data(), *kyL = img_kyL.data(), *kyd = img_ky.data();
    auto at2 = [](const double* a, std::size_t k) __attribute__((always_inline)) {
        Lanes v;
        std::memcpy(&v, a + k, sizeof v);
        return v;
    };
    auto pairForce2 = [=](std::size_t k, PairResult& r0, PairResult& r1, auto& sink) __attribute__((always_inline)) {
        NeighborPair& q0 = pr[k];
        NeighborPair& q1 = pr[k + 1];
        const uint32_t i0 = q0.i, j0 = q0.j, i1 = q1.i, j1 = q1.j;
        auto of = [](const double* a, uint32_t u, uint32_t v) __attribute__((always_inline)) { return Lanes{a[u], a[v]}; };
        const Lanes sx = at2(kxL, k) + at2(kyd, k) * off;  // kx L + ky off, as geometry()
        const Lanes sy = at2(kyL, k);
        const Lanes dx = (of(px, i0, i1) - of(px, j0, j1)) - sx;
        const Lanes dy = (of(py, i0, i1) - of(py, j0, j1)) - sy;
        const Lanes r2 = dx * dx + dy * dy;
        const Lanes di = of(d, i0, i1), dj = of(d, j0, j1);
        const Lanes dij = 0.5 * (di + dj);
        const LaneMask touch = ~(r2 >= dij * dij);  // pairForce's test, negated (a NaN r2 touches)
        const Lanes zero = {0.0, 0.0};
        if (!touch[0] && !touch[1]) {
            sink.apart(k);
            sink.apart(k + 1);
            sink.setUt(q0, k, 0.0);
            sink.setUt(q1, k + 1, 0.0);
            r0 = PairResult{0.0, 0.0, dx[0], dy[0], 0.0};
            r1 = PairResult{0.0, 0.0, dx[1], dy[1], 0.0};
            return false;
        }
        // Laboratory relative velocity: c_i - c_j + gdot dy e_x (MODEL.md §3).
        const Lanes dvx = of(pcx, i0, i1) - of(pcx, j0, j1) + gdot_half * dy;
        const Lanes dvy = of(pcy, i0, i1) - of(pcy, j0, j1);
        const Lanes spin = di * of(pw, i0, i1) + dj * of(pw, j0, j1);
        const Lanes ut = {sink.ut(q0, k), sink.ut(q1, k + 1)};
        // evalContact (world_impl.h, MODEL.md §2, §4), lane by lane.
        const Lanes r = sqrtLanes(r2);
        const Lanes inv_r = 1.0 / r;
        const Lanes nx = dx * inv_r, ny = dy * inv_r;
        const Lanes vn = dvx * nx + dvy * ny;
        const Lanes vt = -dvx * ny + dvy * nx - 0.5 * spin;
        const Lanes un = r - dij;
        const Lanes fn_el = -cp.kn * un;
        const Lanes fn = fn_el - cp.zeta_n * vn;
        const Lanes ut_trial = ut + vt * dt;
        const Lanes ft_trial = -cp.kt * ut_trial - cp.zeta_t * vt;
        const Lanes cap = cp.mu * fn_el;
        const LaneMask sign = (LaneMask)Lanes{-0.0, -0.0};
        const Lanes abs_ft = (Lanes)((LaneMask)ft_trial & ~sign);                    // std::fabs
        const LaneMask sliding = ~(abs_ft < cap);
        const Lanes capped = (Lanes)(((LaneMask)cap & ~sign) | ((LaneMask)ft_trial & sign));  // std::copysign
        const Lanes ft = sliding ? capped : ft_trial;
        const Lanes ut_new = sliding ? ut : ut_trial;
        const Lanes fx_c = fn * nx - ft * ny;
        const Lanes fy_c = fn * ny + ft * nx;
        const Lanes overlap_c = -un / dij;
        // Apart lanes take pairForce's apart results.
        const Lanes fx = touch ? fx_c : zero, fy = touch ? fy_c : zero;
        const Lanes ftm = touch ? ft : zero, stick = (touch & ~sliding) ? Lanes{1.0, 1.0} : zero;
        const Lanes ut_out = touch ? ut_new : zero, overlap = touch ? overlap_c : zero;
        sink.setUt(q0, k, ut_out[0]);
        sink.setUt(q1, k + 1, ut_out[1]);
        sink.put(k, i0, j0, Lanes{fx[0], fy[0]}, Lanes{ftm[0], stick[0]});  // pair k first, then k + 1
        sink.put(k + 1, i1, j1, Lanes{fx[1], fy[1]}, Lanes{ftm[1], stick[1]});
        r0 = PairResult{fx[0], fy[0], dx[0], dy[0], overlap[0]};
        r1 = PairResult{fx[1], fy[1], dx[1], dy[1], overlap[1]};
        return true;
    };
    // Pass 1 over pairs [kb, ke), results to `sink`; returns the largest overlap. With stress the
    // range lies in one stress block and adds its pairs' r (x) F: summed in registers and stored as
    // the block's sum when the range is the whole block, or (terms) stored pair by pair in the
    // block's slot of stress_terms when the block has pairs of several team members. Blocks are
    // summed in order afterwards, so the sum does not depend on the thread count.
    auto pairRange = [&](std::size_t kb, std::size_t ke, auto& sink_io, auto with_stress, auto terms) {
        const auto force = pairForce;  // local copies: their captures stay in registers
        const auto force2 = pairForce2;
        // And the sink's: through a reference, its register-held sums could alias the stores to pacc.
        auto sink = sink_io;
        double overlap = 0.0;
        if constexpr (decltype(with_stress)::value) {
            const std::size_t b = kb / kStressBlock, base = b * kStressBlock;
            Lanes* term = nullptr;
            if constexpr (decltype(terms)::value) term = stress_terms.data() + 2 * kStressBlock * (block_slot[b] - 1);
            // Two lanes (F_x, F_y) per row of r (x) F: the same multiplications and sums as
            // four scalars, lane by lane, in half the instructions.
            Lanes sx = {0.0, 0.0}, sy = {0.0, 0.0};  // (sxx, sxy), (syx, syy)
            auto add = [&](const PairResult& r, std::size_t k) __attribute__((always_inline)) {
                overlap = std::max(overlap, r.overlap);
                const Lanes f = {r.fx, r.fy};
                if constexpr (decltype(terms)::value) {
                    term[2 * (k - base)] = r.dx * f;
                    term[2 * (k - base) + 1] = r.dy * f;
                } else {
                    sx += r.dx * f;
                    sy += r.dy * f;
                }
            };
            std::size_t k = kb;
            for (; k + 1 < ke; k += 2) {
                PairResult r0, r1;
                // Two apart pairs add exact zeros to the sums (a sum begun at +0.0 stays as it
                // is), so they are skipped; a stored term is written whatever it is.
                if (force2(k, r0, r1, sink) || decltype(terms)::value) {
                    add(r0, k);  // pair order kept: k, then k + 1
                    add(r1, k + 1);
                }
            }
            if (k < ke) add(force(k, sink), k);
            if constexpr (!decltype(terms)::value) {
                block_sums[2 * b] = sx;
                block_sums[2 * b + 1] = sy;
            }
        } else {
            std::size_t k = kb;
            for (; k + 1 < ke; k += 2) {
                PairResult r0, r1;
                if (force2(k, r0, r1, sink)) overlap = std::max(overlap, std::max(r0.overlap, r1.overlap));
            }
            if (k < ke) overlap = std::max(overlap, force(k, sink).overlap);
        }
        sink_io = sink;
        return overlap;
    };
    constexpr std::bool_constant<kStress> stress_flag{};
    // Pass 1 over pairs [kb, ke), cut at stress blocks (with stress; on one thread, and on a team
    // in a block of one owner, the cuts fall only at a block's ends, so it is summed whole); the
    // caller flushes the sink.
    auto pairPass = [&](std::size_t kb, std::size_t ke, auto& sink, bool on_team) {
        if constexpr (!kStress) return pairRange(kb, ke, sink, stress_flag, std::false_type{});
        double overlap = 0.0;
        for (std::size_t s = kb; s < ke;) {
            const std::size_t b = s / kStressBlock, e = std::min(ke, (b + 1) * kStressBlock);
            const double o = on_team && block_slot[b] ? pairRange(s, e, sink, stress_flag, std::true_type{})
                                                      : pairRange(s, e, sink, stress_flag, std::false_type{});
            overlap = std::max(overlap, o);
            s = e;
        }
        return overlap;
    };
    // ---- pass 2: gather, kick, drift (MODEL.md §4) over particles [ib, ie) ----
    // Accumulates in locals and stores once: the per-thread result slots share a cache line, and
    // writing them per particle made two threads 2.5x slower than one (false sharing).
    const double *inv_mp = inv_m.data(), *inv_Ip = inv_I.data(), *xr = x_ref.data(), *yr = y_ref.data();
    // The kick and drift of particles i (T = double) or i, i + 1 (T = Lanes, one particle per lane):
    // the same operations in the same order in every lane, so the same bits as one at a time.
    // Returns the squared non-affine displacement(s); flags a particle that is non-finite or outran
    // the skin (T = double: sets bad; Lanes: clears that lane of the ok mask).
    // Where the new positions and velocities go: in place on one thread; on a team into next_*,
    // swapped in after the team, since other members' pairs read the old ones meanwhile.
    struct StateOut {
        double *x, *y, *cx, *cy, *w;
    };
    auto kickDriftOf = [=](std::size_t i, auto fx, auto fy, auto ft, auto sticking, auto& bad,
                           const StateOut& o) __attribute__((always_inline)) {
        using T = decltype(fx);
        auto at = [i](const double* a) __attribute__((always_inline)) {
            T v;
            std::memcpy(&v, a + i, sizeof v);
            return v;
        };
        auto put = [i](double* a, T v) __attribute__((always_inline)) { std::memcpy(a + i, &v, sizeof v); };
        const T di = at(d), inv_Ii = at(inv_Ip), inv_mi = at(inv_mp);
        const T torque = -0.5 * di * ft;  // -(d_i/2) F_t on both disks (MODEL.md §2)
        // Implicit self-damping: with a = dt zeta_t S (d_i/2)^2 / I_i for S sticking contacts,
        // taking that part of the torque at w^{n+1/2} turns the kick into w += dt T/(I (1 + a)).
        const T spin_gain = 1.0 / (1.0 + self_damping * sticking * di * di * inv_Ii);
        const T cy_old = at(pcy), y_old = at(py);
        const T cx = at(pcx) + dt * (fx * inv_mi - gdot_half * cy_old);  // SLLOD: -gdot c_y e_x
        const T cy = cy_old + dt * fy * inv_mi;
        const T w = at(pw) + dt * torque * inv_Ii * spin_gain;
        const T y_mid = y_old + 0.5 * dt * cy;
        const T xn = at(px) + dt * cx + dgamma * y_mid;
        const T yn = y_old + dt * cy;
        put(o.cx, cx);
        put(o.cy, cy);
        put(o.w, w);
        put(o.x, xn);
        put(o.y, yn);
        const T step2 = dt * dt * (cx * cx + cy * cy);
        const T sum = xn + yn + cx + cy + w;
        if constexpr (std::is_same_v<T, double>) {
            bad |= !std::isfinite(sum) || step2 > max_step2;
        } else {
            // ok (all ones) while s - s == 0 (s finite) and step2 <= max_step2. Only whether some
            // disk failed matters here (the failure is located and checked again after the loop),
            // and a NaN step2 comes with a non-finite sum, so this flags the disks the scalar test does.
            bad &= ((sum - sum) == 0.0) & (step2 <= max_step2);
        }
        const T ux = xn - at(xr) - dgamma_ref * at(yr);  // non-affine, for the rebuild test
        const T uy = yn - at(yr);
        return ux * ux + uy * uy;
    };
    // Particle i's sums from pass 1, lane by lane: (F_x, F_y) and (F_t, sticking contacts; a small
    // whole number, exact in a double); left zero for the next step.
    PairOut* accp = pacc.data();
    auto gather = [=](std::size_t i, Lanes& f, Lanes& ts) __attribute__((always_inline)) {
        f = accp[i].f;
        ts = accp[i].ft_stick;
        accp[i] = PairOut{};
    };
    auto kickDrift = [=](std::size_t ib, std::size_t ie, double& disp2_out, int& bad_out,
                         const StateOut& o) __attribute__((always_inline)) {
        double disp2 = 0.0;
        int bad = 0;
        Lanes disp2v = {0.0, 0.0};
        LaneMask okv = {-1, -1};
        std::size_t i = ib;
        for (; i + 1 < ie; i += 2) {
            Lanes f0, ts0, f1, ts1;
            gather(i, f0, ts0);
            gather(i + 1, f1, ts1);
            const Lanes fx = {f0[0], f1[0]}, fy = {f0[1], f1[1]}, ft = {ts0[0], ts1[0]}, st = {ts0[1], ts1[1]};
            const Lanes u2 = kickDriftOf(i, fx, fy, ft, st, okv, o);
            disp2v = disp2v < u2 ? u2 : disp2v;  // std::max per lane (a NaN is flagged by bad)
        }
        for (; i < ie; ++i) {
            Lanes f, ts;
            gather(i, f, ts);
            disp2 = std::max(disp2, kickDriftOf(i, f[0], f[1], ts[0], ts[1], bad, o));
        }
        disp2 = std::max(disp2, std::max(disp2v[0], disp2v[1]));
        disp2_out = std::max(disp2_out, disp2);
        bad_out |= bad | (okv[0] == 0) | (okv[1] == 0);
    };

    auto particlePass = [&](std::size_t ib, std::size_t ie, double& disp2_out, int& bad_out, const StateOut& o) {
        const auto body = kickDrift;  // a local copy: its captures stay in registers
        body(ib, ie, disp2_out, bad_out, o);
    };

    const int threads = ep.threads;
    // Thread fallback: with engine.threads > 1, every period (kAdaptPeriod steps, shorter after a
    // choice of one thread: kAdaptFirstSinglePeriod) starts by timing
    // kAdaptProbe steps on one thread and kAdaptProbe on the team (cut short at kAdaptProbeCut
    // when the team is plainly the slower), and runs the rest of the period
    // on whichever had the shorter median step (a median, since one step that the machine delayed
    // made a sum pick the slower way for a whole period). When another process holds a core, the
    // team waits for it at every step and one thread is faster. A probe (a millisecond or two) is
    // shorter than the scheduler's slice, so it can miss that the partner core is shared: the
    // team's steps are timed on, and a window of kAdaptWindow of them that took longer than as
    // many one-thread steps (at the probe's median) starts a new period, with a new probe. The
    // choice never changes results (same bits on any count).
    bool single = threads == 1;
    bool timed = false, watched = false;
    uint64_t probe_phase = 0;  // this step's place in the probe, when timed
    Clock::time_point t0{};
    // Started before any probe: the threads' start-up is no part of a team step, and in the first
    // probe it made the team look slower than one thread for the whole first period.
    if (threads > 1 && (!team || team->size() != threads)) team = std::make_unique<ThreadTeam>(threads);
    if (threads > 1 && adaptive_threads) {
        const uint64_t phase = adapt_phase;
        if (phase < 2 * kAdaptProbe) {
            single = phase < kAdaptProbe;  // one thread first, then the team
            timed = true;
            probe_phase = phase;
            t0 = Clock::now();
        } else {
            if (phase == 2 * kAdaptProbe) {
                adapt_single = adapt_probe_cut || adapt_single_median < medianOf(adapt_team_dt);
                adapt_probe_cut = false;
                adapt_single_streak = adapt_single ? std::min(adapt_single_streak + 1, 4) : 0;
                adapt_period = adapt_single ? kAdaptFirstSinglePeriod << (adapt_single_streak - 1)  // 512 ... 4096
                                            : kAdaptPeriod;
                adapt_window_s = 0.0;
                adapt_window_steps = 0;
            }
            single = adapt_single;
            if (!single) {
                watched = true;
                t0 = Clock::now();
            }
        }
        if (++adapt_phase == adapt_period) adapt_phase = 0;
    }
    if (single) {
        // One thread: no team, no synchronization.
        ScatterSink<true> sink{pacc.data()};
        max_overlap = pairPass(0, np, sink, false);
        sink.flush();
        particlePass(0, n, max_disp2_new, bad_particle, StateOut{px, py, pcx, pcy, pw});
        if (threads > 1) ++stats.single_thread_steps;
    } else {
        // Each member evaluates, in pair order, the pairs of its disks (indexPairs) and adds to its
        // own disks' sums only, then kicks and drifts its own disks into next_*: the old positions,
        // which other members' pairs read, stay as they are until the team has finished, so the
        // step's one synchronisation is its end. Who computes what changes, never the order of a
        // sum: results match one thread.
        constexpr int kMaxThreads = 256;
        double overlap_of[kMaxThreads] = {}, disp2_of[kMaxThreads] = {};
        int bad_of[kMaxThreads] = {};
        for (uint32_t k : shared_pairs) ut_before[k] = pairs[k].ut;  // before any owner writes its new u_t
        const StateOut next{next_x.data(), next_y.data(), next_cx.data(), next_cy.data(), next_w.data()};
        auto task = [&](int member, int) {
            const uint32_t lo = member_begin[member], hi = member_begin[member + 1];
            double overlap = 0.0;
            for (const PairRun& r : runs_of[member]) {
                if (r.foreign) {  // no stress here: the pair's owner adds its r (x) F
                    ForeignSink sink{pacc.data(), ut_before.data()};
                    overlap = std::max(overlap, pairRange(r.begin, r.end, sink, std::false_type{}, std::false_type{}));
                } else {
                    ScatterSink<false> sink{pacc.data(), lo, hi - lo};
                    overlap = std::max(overlap, pairPass(r.begin, r.end, sink, true));
                    sink.flush();
                }
            }
            overlap_of[member] = overlap;
            particlePass(lo, hi, disp2_of[member], bad_of[member], next);
        };
        team->run(task);
        std::swap(p.x, next_x);
        std::swap(p.y, next_y);
        std::swap(p.cx, next_cx);
        std::swap(p.cy, next_cy);
        std::swap(p.w, next_w);
        for (int t = 0; t < threads; ++t) {
            max_overlap = std::max(max_overlap, overlap_of[t]);
            max_disp2_new = std::max(max_disp2_new, disp2_of[t]);
            bad_particle |= bad_of[t];
        }
        if constexpr (kStress) {
            // The blocks of several owners, in pair order from their stored terms: the sums that
            // one thread forms in registers (pairRange).
            for (std::size_t b = 0; b < nblocks; ++b) {
                if (!block_slot[b]) continue;
                const Lanes* term = stress_terms.data() + 2 * kStressBlock * (block_slot[b] - 1);
                const std::size_t count = std::min(np, (b + 1) * kStressBlock) - b * kStressBlock;
                Lanes sx = {0.0, 0.0}, sy = {0.0, 0.0};
                for (std::size_t k = 0; k < count; ++k) {
                    sx += term[2 * k];
                    sy += term[2 * k + 1];
                }
                block_sums[2 * b] = sx;
                block_sums[2 * b + 1] = sy;
            }
        }
    }
    if (timed) {
        const double dt_step = std::chrono::duration<double>(Clock::now() - t0).count();
        if (single) {
            adapt_single_dt[probe_phase] = dt_step;
            if (probe_phase + 1 == kAdaptProbe) adapt_single_median = medianOf(adapt_single_dt);
        } else {
            // A team whose first kAdaptProbeCut steps were all slower than one thread's median
            // ends its probe there: on a busy machine each of those steps can wait for a
            // descheduled partner, and 32 of them were most of the fallback's cost.
            const std::size_t m = probe_phase - kAdaptProbe;
            adapt_team_dt[m] = dt_step;
            if (m + 1 >= kAdaptProbeCut &&
                std::all_of(adapt_team_dt.begin(), adapt_team_dt.begin() + m + 1,
                            [&](double t) { return t > adapt_single_median; })) {
                adapt_probe_cut = true;
                adapt_phase = 2 * kAdaptProbe;  // the next step decides
            }
        }
    } else if (watched) {
        adapt_window_s += std::chrono::duration<double>(Clock::now() - t0).count();
        if (++adapt_window_steps == kAdaptWindow) {
            if (adapt_window_s > kAdaptWindow * adapt_single_median) adapt_phase = 0;  // a new period, a new probe
            adapt_window_s = 0.0;
            adapt_window_steps = 0;
        }
    }

    StressTensor s;
    if constexpr (kStress) {
        const double a = -1.0 / (L * L);  // sigma_ab = -(1/L^2) sum r_a F_b (MODEL.md §6)
        for (std::size_t b = 0; b < nblocks; ++b) {
            s.xx += block_sums[2 * b][0];
            s.xy += block_sums[2 * b][1];
            s.yx += block_sums[2 * b + 1][0];
            s.yy += block_sums[2 * b + 1][1];
        }
        s.xx *= a;
        s.xy *= a;
        s.yx *= a;
        s.yy *= a;
    }

    // Failures are flagged in the loops and located here, so the hot path stays branch-light.
    if (max_overlap > ep.max_overlap_fraction) {
        std::ostringstream m;
        m.precision(6);
        m << "runaway overlap at step " << step << " (t = " << time << "): an overlap reached " << max_overlap
          << " of the contact diameter, beyond engine.max_overlap_fraction = " << ep.max_overlap_fraction;
        // Name the pair with the largest overlap at the new positions (the one that tripped it, to O(dt)).
        double worst = -1;
        std::size_t wk = 0;
        for (std::size_t k = 0; k < np; ++k) {
            const PairGeometry g = geometry(pairs[k], shear.strain(time + dt) * L);
            const double ov = g.r2 < g.dij * g.dij ? (g.dij - std::sqrt(g.r2)) / g.dij : 0.0;
            if (ov > worst) worst = ov, wk = k;
        }
        uint32_t pid = np ? p.id[pairs[wk].i] : 0;
        if (np) m << "; worst pair: ids " << p.id[pairs[wk].i] << " and " << p.id[pairs[wk].j] << ", "
                  << describePosition(p, pairs[wk].i);
        throw SimulationError(SimulationError::Kind::RunawayOverlap, step, time, pid, max_overlap, m.str());
    }
    if (bad_particle) {
        for (std::size_t i = 0; i < n; ++i) {
            const double cx = p.cx[i], cy = p.cy[i];
            const bool finite = std::isfinite(p.x[i] + p.y[i] + cx + cy + p.w[i]);
            const double step2 = dt * dt * (cx * cx + cy * cy);
            if (finite && !(step2 > max_step2)) continue;
            std::ostringstream m;
            m.precision(6);
            if (!finite) {
                m << "non-finite value at step " << step << " (t = " << time << "): " << describePosition(p, i);
                throw SimulationError(SimulationError::Kind::NotFinite, step, time, p.id[i], cx, m.str());
            }
            m << "particle outran the Verlet skin at step " << step << " (t = " << time << "): it moved "
              << std::sqrt(step2) << " in one step, more than skin/2 = " << 0.5 * ep.skin << "; "
              << describePosition(p, i) << ". A smaller engine.dt (now " << dt << ") or a larger engine.skin (now "
              << ep.skin << ") lets the Verlet list keep up";
            throw SimulationError(SimulationError::Kind::OutranSkin, step, time, p.id[i], std::sqrt(step2), m.str());
        }
    }

    time += dt;
    ++step;
    max_disp2 = max_disp2_new;
    max_disp2_valid = true;
    return s;
}

namespace {

void requireValid(const WorldState& s) {
    const auto errors = validate(s);
    if (!errors.empty()) throw std::invalid_argument("invalid simulation state: " + describe(errors));
}

}  // namespace

std::vector<FieldError> validate(const WorldState& s) {
    std::vector<FieldError> e = validate(s.contact);
    for (auto& x : validate(s.engine)) e.push_back(x);
    const Particles& p = s.particles;
    const std::size_t n = p.size();
    auto bad = [&](const std::string& field, const std::string& value, const std::string& allowed) {
        if (e.size() < 20) e.push_back({field, value, allowed});  // enough to act on, never megabytes
    };
    if (!(std::isfinite(s.L) && s.L > 0 && s.L <= 1e7)) bad("L", num(s.L), "(0, 1e7]");
    if (n < 1 || n > 50'000'000) bad("particles.size", std::to_string(n), "[1, 5e7]");
    for (const auto* v : {&p.y, &p.cx, &p.cy, &p.w, &p.d, &p.m})
        if (v->size() != n) bad("particles", "arrays of unequal length", "x, y, cx, cy, w, d, m and id of one length");
    if (p.id.size() != n) bad("particles.id", "length " + std::to_string(p.id.size()), "length " + std::to_string(n));
    if (!e.empty()) return e;
    const double L = s.L;
    for (std::size_t k = 0; k < n; ++k) {
        // Built by appending: "[" + std::to_string(k) draws a false -Wrestrict from GCC 12 here.
        const std::string at = std::string("[").append(std::to_string(k)).append("]");
        // Between rebuilds disks are not wrapped, but they never stray further than this.
        if (!(std::isfinite(p.x[k]) && p.x[k] >= -L && p.x[k] <= 2 * L)) bad("particles.x" + at, num(p.x[k]), "[-L, 2L]");
        if (!(std::isfinite(p.y[k]) && p.y[k] >= -L && p.y[k] <= 2 * L)) bad("particles.y" + at, num(p.y[k]), "[-L, 2L]");
        if (!std::isfinite(p.cx[k] + p.cy[k] + p.w[k])) bad("particles.velocity" + at, "non-finite", "finite values");
        // The minimum image is unique only while a pair cutoff stays below L/2 (MODEL.md §5).
        if (!(std::isfinite(p.d[k]) && p.d[k] > 0 && p.d[k] + s.engine.skin < 0.5 * L))
            bad("particles.d" + at, num(p.d[k]), "(0, L/2 - skin)");
        if (!(std::isfinite(p.m[k]) && p.m[k] > 0 && p.m[k] < 1e12)) bad("particles.m" + at, num(p.m[k]), "(0, 1e12)");
    }
    std::vector<uint32_t> ids = p.id;
    std::sort(ids.begin(), ids.end());
    if (auto dup = std::adjacent_find(ids.begin(), ids.end()); dup != ids.end())
        bad("particles.id", "id " + std::to_string(*dup) + " more than once", "unique ids");
    const Oscillation& o = s.shear;
    const std::pair<const char*, double> clock[] = {{"time", s.time},          {"shear.gamma0", o.gamma0},
                                                    {"shear.omega", o.omega},  {"shear.theta", o.theta},
                                                    {"shear.t_origin", o.t_origin}, {"shear.base", o.base},
                                                    {"strain_ref", s.strain_ref}};
    for (const auto& [field, v] : clock)
        if (!std::isfinite(v)) bad(field, num(v), "a finite number");
    const double strain = o.strain(s.time);
    if (!(o.omega >= 0 && std::isfinite(strain) && std::fabs(strain) <= 1e6 && std::isfinite(o.rate(s.time))))
        bad("shear", "strain " + num(strain) + " at t = " + num(s.time), "a finite strain of at most 1e6 in magnitude");
    // A pair and its mirror (j, i, -kx, -ky) are one contact; listed twice, its force would count twice.
    std::vector<std::tuple<uint64_t, int64_t, int64_t>> keys;
    keys.reserve(s.pairs.size());
    for (std::size_t k = 0; k < s.pairs.size(); ++k) {
        const NeighborPair& q = s.pairs[k];
        // kx by comparisons, not std::abs: abs(INT32_MIN) overflows (found by fuzz_state).
        if (q.i >= n || q.j >= n || q.i == q.j || q.ky < -1 || q.ky > 1 || q.kx < -1'000'000 || q.kx > 1'000'000 ||
            !std::isfinite(q.ut)) {
            bad("pairs[" + std::to_string(k) + "]",
                "(" + std::to_string(q.i) + ", " + std::to_string(q.j) + ") image (" + std::to_string(q.kx) + ", " +
                    std::to_string(q.ky) + ") ut " + num(q.ut),
                "distinct indices below N = " + std::to_string(n) + ", |kx| <= 1e6, ky in {-1, 0, 1}, finite ut");
            return e;
        }
        const bool flip = q.i > q.j;
        const int64_t kx = q.kx, ky = q.ky;
        keys.emplace_back((uint64_t{flip ? q.j : q.i} << 32) | (flip ? q.i : q.j), flip ? -kx : kx, flip ? -ky : ky);
    }
    std::sort(keys.begin(), keys.end());
    if (auto dup = std::adjacent_find(keys.begin(), keys.end()); dup != keys.end())
        bad("pairs", "(" + std::to_string(std::get<0>(*dup) >> 32) + ", " + std::to_string(std::get<0>(*dup) & 0xffffffffu) +
                         ") image (" + std::to_string(std::get<1>(*dup)) + ", " + std::to_string(std::get<2>(*dup)) +
                         ") listed more than once",
            "each pair once (a pair and its mirror are the same contact)");
    if (!s.x_ref.empty() || !s.y_ref.empty()) {
        bool ok = s.x_ref.size() == n && s.y_ref.size() == n;
        for (std::size_t k = 0; ok && k < n; ++k) ok = std::isfinite(s.x_ref[k] + s.y_ref[k]);
        if (!ok)
            bad("x_ref/y_ref", std::to_string(s.x_ref.size()) + "/" + std::to_string(s.y_ref.size()) + " entries",
                "empty, or N = " + std::to_string(n) + " finite reference positions each");
    }
    return e;
}

World::World(const ContactParams& contact, const EngineParams& engine, Particles particles, double L)
    : m_impl(std::make_unique<Impl>()) {
    {
        WorldState check;
        check.contact = contact;
        check.engine = engine;
        check.L = L;
        check.particles = std::move(particles);
        requireValid(check);
        particles = std::move(check.particles);
    }
    m_impl->cp = contact;
    m_impl->ep = engine;
    m_impl->p = std::move(particles);
    m_impl->L = L;
    m_impl->deriveInverseMasses();
    m_impl->rebuild_pending = true;
}

World::World(const WorldState& s, int threads) : m_impl(std::make_unique<Impl>()) {
    requireValid(s);
    Impl& m = *m_impl;
    m.cp = s.contact;
    m.ep = s.engine;
    m.ep.threads = threads;
    m.L = s.L;
    m.time = s.time;
    m.step = s.step;
    m.shear = s.shear;
    m.p = s.particles;
    m.pairs = s.pairs;
    m.x_ref = s.x_ref;
    m.y_ref = s.y_ref;
    m.strain_ref = s.strain_ref;
    m.deriveInverseMasses();
    m.m_dmax = m.maxDiameter();
    // A state without a list (e.g. imported) gets one built at the first step.
    m.rebuild_pending = m.x_ref.size() != m.p.size();
    m.indexPairs();
}

World::~World() = default;
World::World(World&&) noexcept = default;
World& World::operator=(World&&) noexcept = default;

WorldState World::state() const {
    const Impl& m = *m_impl;
    WorldState s;
    s.contact = m.cp;
    s.engine = m.ep;
    s.L = m.L;
    s.time = m.time;
    s.step = m.step;
    s.shear = m.shear;
    s.particles = m.p;
    // The pairs carry the tangential histories, so they travel even when a rebuild is pending
    // (e.g. right after scaleBox): the restored world rebuilds from them and keeps every u_t.
    s.pairs = m.pairs;
    if (!m.rebuild_pending) {
        s.x_ref = m.x_ref;
        s.y_ref = m.y_ref;
        s.strain_ref = m.strain_ref;
    }
    return s;
}

void World::setShear(const Oscillation& shear) {
    m_impl->shear = shear;
    m_impl->max_disp2_valid = false;
}
const Oscillation& World::shear() const { return m_impl->shear; }

void World::step(uint64_t n) {
    for (uint64_t k = 0; k < n; ++k) m_impl->advance<false>();
}

StressTensor World::stepMeasuringStress() { return m_impl->advance<true>(); }

void World::scaleBox(double factor) {
    Impl& m = *m_impl;
    for (std::size_t k = 0; k < m.p.size(); ++k) {
        m.p.x[k] *= factor;
        m.p.y[k] *= factor;
    }
    m.L *= factor;
    m.rebuild_pending = true;
}

void World::setTimeStep(double dt) {
    m_impl->ep.dt = dt;
    m_impl->max_disp2_valid = false;
}

double World::time() const { return m_impl->time; }
uint64_t World::stepCount() const { return m_impl->step; }
double World::strain() const { return m_impl->shear.strain(m_impl->time); }
double World::strainRate() const { return m_impl->shear.rate(m_impl->time); }
double World::boxSide() const { return m_impl->L; }
double World::areaFraction() const { return totalDiskArea(m_impl->p) / (m_impl->L * m_impl->L); }
std::size_t World::size() const { return m_impl->p.size(); }
const Particles& World::particles() const { return m_impl->p; }
const ContactParams& World::contactParams() const { return m_impl->cp; }
const EngineParams& World::engineParams() const { return m_impl->ep; }
WorldStats World::stats() const { return m_impl->stats; }
void World::setAdaptiveThreads(bool on) { m_impl->adaptive_threads = on; }

}  // namespace dem
