// The engine's machinery: Lees–Edwards neighbor search, history bookkeeping, determinism,
// restore, failure detection (docs/MODEL.md §5).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <optional>
#include <random>
#include <set>

#include "dem/world.h"
#include "fixtures.h"

namespace dem {
namespace {

using fixtures::minImage;
using fixtures::fnv1a;
using fixtures::stateHash;

Particles randomPacking(std::size_t n, double phi, uint64_t seed, double* L) {
    Particles p = makeBidisperse(n);
    *L = boxSideForPhi(p, phi);
    placeUniformly(p, *L, seed);
    return p;
}

// Random placement overlaps disks almost fully; the runaway-overlap guard is for runs that
// started sane, so these tests relax it.
EngineParams randomStartEngine(int threads = 1) {
    EngineParams ep;
    ep.max_overlap_fraction = 0.999;
    ep.threads = threads;
    return ep;
}

uint64_t key(uint32_t a, uint32_t b) { return (uint64_t(std::min(a, b)) << 32) | std::max(a, b); }

TEST(NeighborList, MatchesAllPairsSearchAtManyStrains) {
    double L;
    const Particles p0 = randomPacking(700, 0.8, 21, &L);
    uint64_t s = 99;
    for (int trial = 0; trial < 25; ++trial) {
        s = s * 6364136223846793005ull + 1442695040888963407ull;
        const double gamma = -10.0 + 20.0 * ((s >> 11) * 0x1.0p-53);
        EngineParams ep = randomStartEngine();
        ep.dt = 1e-12;  // one step builds the list without moving anything measurably
        World w(ContactParams{}, ep, p0, L);
        Oscillation constant;
        constant.base = gamma;
        w.setShear(constant);
        w.step();
        const WorldState st = w.state();
        const Particles& q = st.particles;
        std::set<uint64_t> listed;
        for (const auto& pr : st.pairs) {
            // The stored image must be the minimum image.
            const double dx = q.x[pr.i] - q.x[pr.j] - (pr.kx * L + pr.ky * gamma * L);
            const double dy = q.y[pr.i] - q.y[pr.j] - pr.ky * L;
            const auto [mx, my] = minImage(q.x[pr.i] - q.x[pr.j], q.y[pr.i] - q.y[pr.j], L, gamma);
            EXPECT_NEAR(dx, mx, 1e-9);
            EXPECT_NEAR(dy, my, 1e-9);
            EXPECT_TRUE(listed.insert(key(q.id[pr.i], q.id[pr.j])).second) << "duplicate pair";
        }
        int needed = 0;
        for (std::size_t i = 0; i < q.size(); ++i)
            for (std::size_t j = i + 1; j < q.size(); ++j) {
                const auto [dx, dy] = minImage(q.x[i] - q.x[j], q.y[i] - q.y[j], L, gamma);
                const double r = std::hypot(dx, dy);
                const double cut = 0.5 * (q.d[i] + q.d[j]) + ep.skin;
                if (std::fabs(r - cut) < 1e-9) continue;  // too close to call
                const bool in = listed.count(key(q.id[i], q.id[j])) > 0;
                if (in != (r < cut))  // (an EXPECT per pair would dominate the run time)
                    ADD_FAILURE() << "gamma " << gamma << " ids " << q.id[i] << "," << q.id[j] << " r " << r
                                  << (in ? " listed beyond the cutoff" : " missing from the list");
                needed += r < cut;
            }
        EXPECT_GT(needed, 500);
    }
}

// A pair straddling the sheared boundary feels exactly the force of the same pair in the bulk.
TEST(LeesEdwards, PairAcrossTheBoundaryFeelsTheBulkForce) {
    const double L = 20.0, gamma = 3.37, gdot_target = 0.02;
    auto world = [&](bool across) {
        Particles p;
        p.resize(2);
        p.id = {0, 1};
        p.d = {1.0, 1.0 / 1.4};
        p.m = {1.0, 1.0 / 1.96};
        const double rx = 0.52, ry = 0.61;  // r_i - r_j, overlapping
        p.x = {7.0, 7.0 - rx};
        p.y = {across ? L - 0.2 : 10.0, across ? L - 0.2 - ry : 10.0 - ry};
        if (across) {
            // put disk 1 at the bottom so that only its upper image touches disk 0
            p.y[0] = 0.2;
            p.y[1] = 0.2 - ry + L;
            p.x[1] = std::fmod(7.0 - rx + gamma * L, L);  // its image at y - L is shifted by -gamma L
        }
        p.cx = {0.01, -0.02};
        p.cy = {0.03, 0.005};
        p.w = {0.1, -0.2};
        World w(ContactParams{}, EngineParams{}, std::move(p), L);
        Oscillation osc;  // strain gamma with rate gdot_target at t = 0
        osc.omega = 0.01;
        osc.gamma0 = gdot_target / osc.omega;
        osc.theta = M_PI / 2;
        osc.base = gamma;
        w.setShear(osc);
        return w;
    };
    World bulk = world(false), edge = world(true);
    const auto fb = bulk.contactForces(), fe = edge.contactForces();
    ASSERT_EQ(fb.size(), 1u);
    ASSERT_EQ(fe.size(), 1u);
    const double sign = fb[0].id_i == fe[0].id_i ? 1.0 : -1.0;
    EXPECT_NEAR(fe[0].fn, fb[0].fn, 1e-12);
    EXPECT_NEAR(fe[0].ft, fb[0].ft, 1e-12);
    EXPECT_NEAR(sign * fe[0].nx, fb[0].nx, 1e-12);
    EXPECT_NEAR(sign * fe[0].ny, fb[0].ny, 1e-12);
    // And after some steps the peculiar velocities still agree.
    bulk.step(40);
    edge.step(40);
    auto byId = [](const World& w, uint32_t id) {
        const Particles& q = w.particles();
        for (std::size_t k = 0; k < q.size(); ++k)
            if (q.id[k] == id) return std::array<double, 3>{q.cx[k], q.cy[k], q.w[k]};
        return std::array<double, 3>{};
    };
    for (uint32_t id : {0u, 1u})
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(byId(edge, id)[c], byId(bulk, id)[c], 1e-11);
}

World shearedRun(int threads, bool implicit_spin_damping = true) {
    double L;
    Particles p = randomPacking(400, 0.84, 3, &L);
    EngineParams ep = randomStartEngine(threads);
    ep.implicit_spin_damping = implicit_spin_damping;
    World w(ContactParams{}, ep, std::move(p), L);
    w.step(300);  // relax the random overlaps a little
    Oscillation osc;
    osc.gamma0 = 0.05;
    osc.omega = 0.01;
    osc.t_origin = w.time();
    w.setShear(osc);
    return w;
}

TEST(Determinism, SameBitsOnOneAndTwoThreads) {
    World a = shearedRun(1), b = shearedRun(2);
    a.step(700);
    b.step(700);
    EXPECT_EQ(stateHash(a.state()), stateHash(b.state()));
    EXPECT_GT(a.stats().rebuilds, 2u);
}

// With two threads the step loop may fall back to one thread for a while (when the team is the
// slower, e.g. on a busy machine). Whatever it chose, the bits are those of one thread, over more
// than one probe period (4096 steps) and several rebuilds.
TEST(Determinism, ThreadFallbackKeepsTheBits) {
    World one = shearedRun(1), fixed = shearedRun(2), adaptive = shearedRun(2);  // 300 steps each
    fixed.setAdaptiveThreads(false);
    const uint64_t before = adaptive.stats().single_thread_steps, fixed_before = fixed.stats().single_thread_steps;
    for (World* w : {&one, &fixed, &adaptive}) w->step(4300);
    EXPECT_EQ(stateHash(fixed.state()), stateHash(one.state()));
    EXPECT_EQ(stateHash(adaptive.state()), stateHash(one.state()));
    EXPECT_EQ(fixed.stats().single_thread_steps, fixed_before);
    EXPECT_EQ(one.stats().single_thread_steps, 0u);
    // Steps 300 ... 4600 hold the one-thread probe of the period starting at step 4096 (32 steps).
    const uint64_t single = adaptive.stats().single_thread_steps - before;
    EXPECT_GE(single, 32u);
    EXPECT_LE(single, 4300u);
}

TEST(Determinism, RestoredStateContinuesBitForBit) {
    World straight = shearedRun(1);
    straight.step(900);
    World first = shearedRun(1);
    first.step(400);
    World resumed(first.state(), 2);
    resumed.step(500);
    EXPECT_EQ(stateHash(resumed.state()), stateHash(straight.state()));
    EXPECT_EQ(resumed.stepCount(), straight.stepCount());
    EXPECT_EQ(resumed.time(), straight.time());
}

TEST(Determinism, HistorySurvivesRebuildsAndResorting) {
    World w = shearedRun(1);
    w.step(200);
    // Map id pair -> u_t. Histories below 1e-290 count as none: a contact that slid since its
    // birth (u_t = 0) and sticks in a zero-length step gets u_t = vt * 1e-300 and nothing more.
    auto histories = [](const WorldState& s) {
        std::map<uint64_t, double> m;
        for (const auto& q : s.pairs)
            if (std::fabs(q.ut) >= 1e-290) m[key(s.particles.id[q.i], s.particles.id[q.j])] = q.ut;
        return m;
    };
    // A step that moves nothing: it evaluates the contacts at the present positions (pairs that
    // separated in the last drift lose their history here) ...
    w.setTimeStep(1e-300);
    w.step();
    const auto before = histories(w.state());
    ASSERT_GT(before.size(), 50u);
    // ... and another after a forced rebuild (scaleBox(1) re-sorts, re-wraps).
    w.scaleBox(1.0);
    w.step();
    // Sticking histories are unchanged (ut += vt * 1e-300 rounds away for any |ut| >> 1e-300),
    // sliding ones are frozen by definition.
    EXPECT_EQ(histories(w.state()), before);
}

// A state taken while a rebuild is pending (right after an affine compression) still carries the
// contact histories, and a world restored from it continues exactly as the original.
TEST(Determinism, StateTakenRightAfterCompressionKeepsHistories) {
    World a = shearedRun(1);
    a.step(200);
    a.scaleBox(0.999);
    const WorldState s = a.state();
    std::size_t with_history = 0;
    for (const auto& q : s.pairs) with_history += q.ut != 0.0;
    EXPECT_GT(with_history, 50u);
    World b(s, 1);
    a.step(300);
    b.step(300);
    EXPECT_EQ(stateHash(a.state()), stateHash(b.state()));
}

// Golden hash: any change to the arithmetic of the step (order of sums, time levels, contact
// law) changes it. Update deliberately, with the reason in the commit message.
TEST(Determinism, GoldenHash) {
    World w = shearedRun(1);
    w.step(500);
    EXPECT_EQ(stateHash(w.state()), 17100330163620230483ull) << "golden hash changed";
    // The plain explicit spin kick (the paper's leapfrog, MODEL.md §4) has its own hash.
    World plain = shearedRun(1, false);
    plain.step(500);
    EXPECT_EQ(stateHash(plain.state()), 5471502289957039062ull) << "golden hash (explicit spin damping) changed";
}

// The step's vector paths (two disks per lane pair in the kick-drift, one left over at an odd
// end; the stress in 2-lane sums) must give the bits of the plain scalar step: an odd N, a
// team of 3 (chunks of 133 and 134 disks starting at odd indices) and the stress of every step
// folded into the hash. The hash was taken with the engine before the vector paths (main at
// 7c01f2c, one thread); 1 and 3 threads must both reproduce it.
// A random packing of n disks at phi = 0.84 relaxed for `relax` steps, then sheared (gamma0 = 0.05,
// omega = 0.01) for `steps` steps measuring the stress of each: the final state's hash and the
// stresses' hash (begun at h).
std::pair<uint64_t, uint64_t> shearMeasuringStress(std::size_t n, uint64_t seed, int threads, int relax, int steps,
                                                   uint64_t h = 0) {
    double L;
    Particles p = randomPacking(n, 0.84, seed, &L);
    World w(ContactParams{}, randomStartEngine(threads), std::move(p), L);
    w.setAdaptiveThreads(false);
    w.step(relax);
    Oscillation osc;
    osc.gamma0 = 0.05;
    osc.omega = 0.01;
    osc.t_origin = w.time();
    w.setShear(osc);
    for (int k = 0; k < steps; ++k) {
        const StressTensor s = w.stepMeasuringStress();
        const double v[4] = {s.xx, s.xy, s.yx, s.yy};
        h = fnv1a(v, sizeof v, h);
    }
    EXPECT_GT(w.stats().pairs, 0u);
    return {stateHash(w.state()), h};
}

TEST(Determinism, GoldenHashOddSizeThreeThreadsWithStress) {
    for (int threads : {1, 3}) {
        const auto [state, stress] = shearMeasuringStress(401, 5, threads, 300, 400, 0x9e3779b97f4a7c15ull);
        EXPECT_EQ(state ^ stress, 17995630948431840528ull) << "golden hash changed, threads = " << threads;
    }
}

// A team member owns a range of disks; a stress block whose pairs all belong to one member is summed
// in its registers, and a block with pairs of several members from their stored terms afterwards.
// With 2500 disks (about 6000 pairs, 3 blocks) both kinds occur on 2 and 3 threads, and every
// step's stress and the final state must be those of one thread.
TEST(Determinism, TeamStressBlocksOfOneAndOfSeveralOwnersGiveOneThreadsBits) {
    double L;
    Particles probe = randomPacking(2500, 0.84, 9, &L);
    World w(ContactParams{}, randomStartEngine(1), std::move(probe), L);
    w.step(1);
    ASSERT_GT(w.stats().pairs, 2u * 2048u) << "fewer than 3 stress blocks: the test would not cover pure blocks";
    const auto one = shearMeasuringStress(2500, 9, 1, 200, 150);
    EXPECT_EQ(shearMeasuringStress(2500, 9, 2, 200, 150), one);
    EXPECT_EQ(shearMeasuringStress(2500, 9, 3, 200, 150), one);
}

// A restored state keeps its Verlet list as stored, in any order and orientation (i > j allowed),
// until its next rebuild. Then a member's own and foreign pairs interleave in pair order; the
// team must still give one thread's bits.
TEST(Determinism, TeamHandlesAStoredPairListInAnyOrder) {
    World w = shearedRun(1);
    w.step(100);
    for (const uint64_t before = w.stats().rebuilds; w.stats().rebuilds == before;) w.step();  // a fresh list
    WorldState s = w.state();
    ASSERT_FALSE(s.x_ref.empty());
    int steps = 0;  // as many as the list lasts (a rebuild would sort it again)
    for (const uint64_t before = w.stats().rebuilds; w.stats().rebuilds == before && steps < 50;) w.step(), ++steps;
    --steps;
    ASSERT_GE(steps, 3);
    std::mt19937_64 rng(5);
    std::shuffle(s.pairs.begin(), s.pairs.end(), rng);
    for (std::size_t k = 0; k < s.pairs.size(); k += 3) {  // every third pair seen from its other disk
        NeighborPair& q = s.pairs[k];
        std::swap(q.i, q.j);
        q.kx = -q.kx;
        q.ky = -q.ky;
    }
    uint64_t h[3] = {};
    for (int threads : {1, 2, 3}) {
        World r(s, threads);
        r.setAdaptiveThreads(false);
        uint64_t stress = 0;
        for (int k = 0; k < steps; ++k) {
            const StressTensor t = r.stepMeasuringStress();
            const double v[4] = {t.xx, t.xy, t.yx, t.yy};
            stress = fnv1a(v, sizeof v, stress);
        }
        EXPECT_EQ(r.stats().rebuilds, 0u);
        h[threads - 1] = stateHash(r.state()) ^ stress;
    }
    EXPECT_EQ(h[1], h[0]);
    EXPECT_EQ(h[2], h[0]);
}

// The SimulationError that `steps` steps of `w` throw; none if they run through.
std::optional<SimulationError> stepError(World& w, uint64_t steps) {
    try {
        w.step(steps);
    } catch (const SimulationError& e) {
        return e;
    }
    return std::nullopt;
}

TEST(Failure, RunawayOverlapStopsWithStepAndParticle) {
    double L;
    Particles p = randomPacking(100, 0.8, 4, &L);
    p.x[1] = p.x[0] + 0.01;  // almost on top of each other
    p.y[1] = p.y[0];
    World w(ContactParams{}, EngineParams{}, std::move(p), L);
    const auto e = stepError(w, 1);
    ASSERT_TRUE(e) << "expected a SimulationError";
    EXPECT_EQ(e->kind, SimulationError::Kind::RunawayOverlap);
    EXPECT_EQ(e->step, 0u);
    EXPECT_NE(std::string(e->what()).find("ids"), std::string::npos) << e->what();
}

// Three disks far apart, so that nothing but the bad one can be named.
Particles isolatedTrio(double* L) {
    Particles p = makeBidisperse(3);
    *L = 30.0;
    p.x = {5.0, 15.0, 25.0};
    p.y = {5.0, 15.0, 25.0};
    return p;
}

TEST(Failure, NonFiniteInputIsRefusedNamingTheField) {
    double L;
    Particles p = isolatedTrio(&L);
    p.cx[1] = std::nan("");
    try {
        World w(ContactParams{}, EngineParams{}, std::move(p), L);
        FAIL() << "expected std::invalid_argument";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("particles.velocity[1]"), std::string::npos) << e.what();
    }
}

// Two disks on the same spot have no contact normal: the first force is NaN, and the step must
// stop naming one of them rather than carry NaN on.
TEST(Failure, NonFiniteValueDuringARunStopsNamingTheParticle) {
    double L;
    Particles p = isolatedTrio(&L);
    p.x[2] = p.x[1];
    p.y[2] = p.y[1];
    EngineParams ep;
    ep.max_overlap_fraction = 1.0;  // let the NaN, not the overlap guard, stop the run
    World w(ContactParams{}, ep, std::move(p), L);
    const auto e = stepError(w, 3);
    ASSERT_TRUE(e) << "expected a SimulationError";
    EXPECT_EQ(e->kind, SimulationError::Kind::NotFinite);
    EXPECT_TRUE(e->particle_id == 1 || e->particle_id == 2) << e->particle_id;
    EXPECT_EQ(e->step, 0u);
    EXPECT_NE(std::string(e->what()).find("non-finite value at step 0"), std::string::npos) << e->what();
}

TEST(Failure, ParticleOutrunningTheSkinIsReported) {
    double L;
    Particles p = isolatedTrio(&L);
    p.cx[2] = 5.0;  // 0.25 per step at dt = 0.05, more than skin/2
    World w(ContactParams{}, EngineParams{}, std::move(p), L);
    const auto e = stepError(w, 1);
    ASSERT_TRUE(e) << "expected a SimulationError";
    EXPECT_EQ(e->kind, SimulationError::Kind::OutranSkin);
    EXPECT_NEAR(e->value, 0.25, 1e-12);
    // The message says what to change (issue 11: "the error says what to change").
    EXPECT_NE(std::string(e->what()).find("A smaller engine.dt (now 0.05) or a larger engine.skin (now 0.1)"),
              std::string::npos) << e->what();
}

TEST(Measurements, StressIsSymmetricForTorqueFreeFrictionlessContacts) {
    double L;
    Particles p = randomPacking(300, 0.86, 8, &L);
    ContactParams cp;
    cp.mu = 0;
    World w(cp, randomStartEngine(), std::move(p), L);
    w.step(200);
    const Measurements m = w.measure();
    EXPECT_GT(m.pressure, 0);
    EXPECT_NEAR(m.sigma.xy, m.sigma.yx, 1e-12 * m.pressure);
    EXPECT_NEAR(m.fabric_xx + m.fabric_yy, m.z / 2.0, 1e-12);  // trace R = contacts/N = Z/2
    EXPECT_GE(m.sigma1, m.sigma2);
    EXPECT_LE(m.z_nonrattler + 1e-12, 2.0 * m.contacts / double(300 - m.rattlers) + 1e-9);
    // stepMeasuringStress reports the same stress as measure() for the same configuration
    const StressTensor s = w.stepMeasuringStress();
    EXPECT_NEAR(s.xx, m.sigma.xx, 1e-12 * m.pressure);
    EXPECT_NEAR(s.xy, m.sigma.xy, 1e-12 * m.pressure);
}

}  // namespace
}  // namespace dem
