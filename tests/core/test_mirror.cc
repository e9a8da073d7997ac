// Mirror symmetry x -> -x of the whole model (docs/MODEL.md §3, "The phase theta and the mirror symmetry").
//
// Mirroring a packing in x (positions, x velocities, spins, tangential histories, the Lees–Edwards
// image shift) and running it at theta + pi must give the mirror image of the original trajectory:
// gamma(t) and sigma_xy change sign, P, G', G'' do not. Any sign error in the contact law, the
// SLLOD terms, the streaming drift or the Lees–Edwards images breaks this at O(1). What is left is
// rounding: cos(theta + pi) is not bit for bit -cos(theta), the mirror image L - x is rounded, and the
// cell sort orders the pairs differently, so sums run in another order. The test measures that
// rounding against a control that has the same kind of perturbation and no mirror (the original
// packing shifted by L/2 in x, which the model also cannot see).
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <memory>
#include <map>
#include <string>
#include <vector>

#include "dem/protocols.h"

namespace dem {
namespace {

constexpr double kPi = M_PI;

// A frictional (mu = 1) packing near the fragile window of small systems, so that contacts
// slide and histories matter; 96 disks keep the test near a second. The comparison needs a
// trajectory along which rounding does not grow: in some packings a contact switches between
// sticking and sliding right at a rounding-sensitive step, and then the translation control
// deviates as much as the mirror (seed 11 under engine 0.2.0: both 2.1e-3 at theta = pi/2). The
// seed is chosen for a packing where both stay at rounding (seed 3: mirror 2.9e-11, control 6.2e-11
// until the preparation relaxed to force balance, MODEL.md §7; since then seed 1: largest mirror
// deviation 4.2e-7, control 1.3e-7 in positions; seeds 2 and 4 deviate like their controls).
WorldState packing() {
    PreparationSpec s;
    s.n = 96;
    s.seed = 1;
    s.dphi = 0.01;
    s.phi_targets = {0.83};
    s.contact.mu = 1.0;
    WorldState out;
    PreparationCallbacks cb;
    cb.on_prepared = [&](double, const WorldState& st) { out = st; };
    EXPECT_EQ(prepare(s, cb, nullptr), RunStatus::Finished);
    return out;
}

OscillationSpec spec(double theta, double gamma0_initial, int cycles_initial, int cycles_probe) {
    OscillationSpec s;
    s.gamma0_initial = gamma0_initial;
    s.gamma0_probe = 1e-3;
    s.omega = 0.05;  // gamma0_I omega <= 5e-3, inside the stable map (docs/STABILITY.md)
    s.theta = theta;
    s.cycles_initial = cycles_initial;
    s.cycles_probe = cycles_probe;
    s.samples_per_cycle = 128;
    return s;
}

// x -> L - x of everything that carries x: positions (and the rebuild references), x velocities,
// spins, the tangential histories (u_t flips with t, MODEL.md §2), the images kx and the
// strain schedule (base -> -base, theta -> theta + pi: gamma(t) -> -gamma(t), MODEL.md §3).
// `omit` leaves one of them out, to show that the comparison would catch that sign error.
enum class Omit { Nothing, Spins, Histories, Velocities };
constexpr const char* kOmitted[] = {"nothing", "spins", "histories", "velocities"};

WorldState mirror(WorldState s, Omit omit = Omit::Nothing) {
    Particles& p = s.particles;

    for (std::size_t k = 0; k < p.size(); ++k) {
        p.x[k] = s.L - p.x[k];  // -x, moved by one period to stay where World accepts positions
        if (omit != Omit::Velocities) p.cx[k] = -p.cx[k];
        if (omit != Omit::Spins) p.w[k] = -p.w[k];
    }
    for (double& x : s.x_ref) x = s.L - x;
    for (auto& q : s.pairs) {
        q.kx = -q.kx;
        if (omit != Omit::Histories) q.ut = -q.ut;
    }
    s.strain_ref = -s.strain_ref;
    s.shear.base = -s.shear.base;
    s.shear.theta += kPi;
    return s;
}

// The same packing translated by L/2 in x (the control: as invisible to the model as the mirror,
// and just as unable to reproduce the original bit for bit).
WorldState shifted(WorldState s) {
    for (double& x : s.particles.x) x += 0.5 * s.L;
    for (double& x : s.x_ref) x += 0.5 * s.L;
    return s;
}

OscillationCheckpoint mirror(OscillationCheckpoint c, Omit omit = Omit::Nothing) {
    c.world = mirror(std::move(c.world), omit);
    // sigma -> -sigma and cos/sin(phase + pi) = -cos/sin(phase): the running sums stay.
    c.sigma_prev = -c.sigma_prev;
    return c;
}

struct Trajectory {
    std::vector<LoopSample> samples;
    OscillationResult result;
    std::map<uint32_t, std::array<double, 4>> final_by_id;  // x (unwrapped into [0, L)), y, cx, w
    double L = 0;
};

Trajectory run(const OscillationSpec& sp, const OscillationCheckpoint* from, const WorldState* start, int threads) {
    std::unique_ptr<OscillationRun> r = from ? std::make_unique<OscillationRun>(sp, *from, threads)
                                             : std::make_unique<OscillationRun>(sp, *start, threads);
    Trajectory t;
    OscillationCallbacks cb;
    cb.on_sample = [&](const LoopSample& s) { t.samples.push_back(s); };
    EXPECT_EQ(r->run(cb), RunStatus::Finished);
    t.result = r->result();
    const WorldState st = r->world().state();
    t.L = st.L;
    const Particles& p = st.particles;
    for (std::size_t k = 0; k < p.size(); ++k) t.final_by_id[p.id[k]] = {p.x[k], p.y[k], p.cx[k], p.w[k]};
    return t;
}

// Distance of a from b modulo L (positions are compared on the periodic line).
double periodicGap(double a, double b, double L) {
    const double d = a - b;
    return std::fabs(d - L * std::nearbyint(d / L));
}

struct Deviation {
    double stress = 0, pressure = 0, modulus = 0, position = 0, velocity = 0;
    int first_cycle = -1;  // the first cycle where sigma_xy deviates by more than 1e-9 of its range
};

// sign = -1 compares b against the mirror image of a; +1 against a itself (x shifted by x_shift).
Deviation compare(const Trajectory& a, const Trajectory& b, double sign, double x_shift) {
    Deviation d;
    EXPECT_EQ(a.samples.size(), b.samples.size());
    double smax = 0, pmax = 0;
    for (const LoopSample& u : a.samples) {
        smax = std::max(smax, std::fabs(u.shear_stress));
        pmax = std::max(pmax, std::fabs(u.pressure));
    }
    for (std::size_t k = 0; k < std::min(a.samples.size(), b.samples.size()); ++k) {
        const LoopSample &u = a.samples[k], &v = b.samples[k];
        EXPECT_EQ(u.seq, v.seq);
        EXPECT_NEAR(v.gamma, sign * u.gamma, 1e-12);
        d.stress = std::max(d.stress, std::fabs(v.shear_stress - sign * u.shear_stress));
        d.pressure = std::max(d.pressure, std::fabs(v.pressure - u.pressure));
        if (d.first_cycle < 0 && std::fabs(v.shear_stress - sign * u.shear_stress) > 1e-9 * smax)
            d.first_cycle = u.cycle;
    }
    d.stress /= smax;
    d.pressure /= pmax;
    EXPECT_EQ(a.result.cycles.size(), b.result.cycles.size());
    for (std::size_t c = 0; c < std::min(a.result.cycles.size(), b.result.cycles.size()); ++c) {
        const CycleModuli &u = a.result.cycles[c], &v = b.result.cycles[c];
        const double scale = std::hypot(u.storage_modulus, u.loss_modulus);
        d.modulus = std::max(d.modulus, std::fabs(v.storage_modulus - u.storage_modulus) / scale);
        d.modulus = std::max(d.modulus, std::fabs(v.loss_modulus - u.loss_modulus) / scale);
    }
    double vmax = 0;
    for (const auto& [id, u] : a.final_by_id) {
        const auto& v = b.final_by_id.at(id);
        d.position = std::max(d.position, periodicGap(v[0], sign * u[0] + x_shift, a.L));
        d.position = std::max(d.position, periodicGap(v[1], u[1], a.L));
        vmax = std::max({vmax, std::fabs(u[2]), std::fabs(u[3])});
        d.velocity = std::max(d.velocity, std::fabs(v[2] - sign * u[2]));
        d.velocity = std::max(d.velocity, std::fabs(v[3] - sign * u[3]));
    }
    d.velocity /= vmax;
    return d;
}

// "To rounding": every quantity within 1e-6 of its own scale over the whole run (stress and
// pressure relative to their largest value, G' and G'' of every cycle relative to |G*| of that
// cycle, final positions in units of d0); final velocities and spins, which are small
// differences of small numbers in the probe, within 1e-5 of their largest value. Measured:
// 1e-13 .. 4e-8 for the mirror, the same as the translation control (the tests print both);
// rounding grows through contacts that open, close or switch between sticking and sliding a
// step earlier or later, which is why a longer run at large amplitude cannot be compared at
// all (at gamma0_I = 0.1 over 3 + 2 cycles both the mirror and the control deviate by O(0.1)).
// A sign error shows from the first cycle at 1e-3 .. 1: see SignErrorsAreCaught.
constexpr double kTolerance = 1e-6;
constexpr double kVelocityTolerance = 1e-5;

void expectAgree(const Deviation& d, const std::string& what) {
    EXPECT_LT(d.stress, kTolerance) << what << ": shear stress";
    EXPECT_LT(d.pressure, kTolerance) << what << ": pressure";
    EXPECT_LT(d.modulus, kTolerance) << what << ": G', G'' of some cycle";
    EXPECT_LT(d.position, kTolerance) << what << ": final positions (units of d0)";
    EXPECT_LT(d.velocity, kVelocityTolerance) << what << ": final velocities, spins";
    std::printf("%-40s max deviation: stress %.1e, pressure %.1e, moduli %.1e, positions %.1e d0, "
                "velocities %.1e\n",
                what.c_str(), d.stress, d.pressure, d.modulus, d.position, d.velocity);
}

class Mirror : public ::testing::TestWithParam<int> {};

TEST_P(Mirror, PreparedPackingAtThetaPlusPiRunsTheMirrorTrajectory) {
    // Several cycles from a prepared packing: 3 initial cycles at gamma0_I = 5e-3 and 2 probe
    // cycles. On two threads only theta = pi/2 (the machine running the tests may be loaded).
    const int threads = GetParam();
    const WorldState start = packing();
    for (double theta : {0.0, kPi / 2}) {
        if (threads > 1 && theta == 0.0) continue;
        const OscillationSpec sp = spec(theta, 5e-3, 3, 2), mirrored = spec(theta + kPi, 5e-3, 3, 2);
        const Trajectory a = run(sp, nullptr, &start, threads);
        const WorldState m = mirror(start);
        const Trajectory b = run(mirrored, nullptr, &m, threads);
        const WorldState sh = shifted(start);
        const Trajectory c = run(sp, nullptr, &sh, threads);
        EXPECT_GT(a.result.storage_modulus, 0.0);
        const bool zero = theta == 0.0;
        expectAgree(compare(a, b, -1.0, 0.0), zero ? "mirror, theta 0 -> pi" : "mirror, theta pi/2 -> 3pi/2");
        expectAgree(compare(a, c, +1.0, 0.5 * start.L), zero ? "control (shift L/2), theta 0" : "control (shift L/2), theta pi/2");
    }
}

TEST_P(Mirror, FlowingMidRunStateMirrors) {
    // Stop mid-cycle at gamma0_I = 0.1, where gamma != 0, the packing flows and contacts slide;
    // then continue the original and its mirror image (at theta + pi) through the rest of that
    // cycle and one probe cycle.
    const int threads = GetParam();
    const WorldState start = packing();
    const double theta = kPi / 4;
    const OscillationSpec sp = spec(theta, 0.1, 2, 1), mirrored = spec(theta + kPi, 0.1, 2, 1);
    OscillationRun first(sp, start, threads);
    OscillationCallbacks cb;
    int polls = 0;
    // Polled every 1000 steps and at cycle boundaries (2514 steps): the 5th poll is at step 4000,
    // 59 % into the second cycle, where gamma = 0.09.
    cb.stop = [&] { return ++polls == 5; };
    ASSERT_EQ(first.run(cb), RunStatus::Stopped);
    const OscillationCheckpoint c = first.checkpoint();
    ASSERT_GT(std::fabs(c.world.shear.strain(c.world.time)), 0.05);
    double vmax = 0, utmax = 0;
    for (double v : c.world.particles.cx) vmax = std::max(vmax, std::fabs(v));
    for (const auto& q : c.world.pairs) utmax = std::max(utmax, std::fabs(q.ut));
    ASSERT_GT(vmax, 1e-4);
    ASSERT_GT(utmax, 1e-4);

    const Trajectory a = run(sp, &c, nullptr, threads);
    const OscillationCheckpoint mc = mirror(c);
    const Trajectory b = run(mirrored, &mc, nullptr, threads);
    expectAgree(compare(a, b, -1.0, 0.0), "mirror from a flowing mid-run state");
    OscillationCheckpoint sc = c;
    sc.world = shifted(sc.world);
    const Trajectory d = run(sp, &sc, nullptr, threads);
    expectAgree(compare(a, d, +1.0, 0.5 * start.L), "control (shift L/2) from mid-run");
}

TEST(MirrorSensitivity, SignErrorsAreCaught) {
    // The comparison above is not blind: a mirror that misses one sign (as the engine would if
    // it had that sign wrong) deviates far beyond the tolerance, and so does the unmirrored
    // packing run at theta + pi.
    const WorldState start = packing();
    const double theta = kPi / 4;
    const OscillationSpec sp = spec(theta, 0.1, 2, 1), mirrored = spec(theta + kPi, 0.1, 2, 1);
    OscillationRun first(sp, start);
    OscillationCallbacks cb;
    int polls = 0;
    cb.stop = [&] { return ++polls == 5; };
    ASSERT_EQ(first.run(cb), RunStatus::Stopped);
    const OscillationCheckpoint c = first.checkpoint();
    const Trajectory a = run(sp, &c, nullptr, 1);
    for (Omit omit : {Omit::Spins, Omit::Histories, Omit::Velocities}) {
        const OscillationCheckpoint mc = mirror(c, omit);
        try {
            const Deviation d = compare(a, run(mirrored, &mc, nullptr, 1), -1.0, 0.0);
            EXPECT_GT(std::max({d.stress, d.modulus, d.position}), 1e3 * kTolerance)
                << "omitted " << static_cast<int>(omit);
            EXPECT_EQ(d.first_cycle, 1) << "a sign error shows at once, in the cycle where the mirror starts";
            std::printf("mirror without %-10s max deviation: stress %.1e, moduli %.1e, positions %.1e d0\n",
                        kOmitted[static_cast<int>(omit)], d.stress, d.modulus, d.position);
        } catch (const SimulationError& e) {
            // Some wrong signs do worse than deviate: the packing runs away. Caught as well.
            std::printf("mirror without %-10s stopped: %.60s...\n", kOmitted[static_cast<int>(omit)], e.what());
        }
    }
    // The packing itself not mirrored, from the start: G'(theta) and G'(theta + pi) of one
    // packing are two different samples, not one number.
    const Trajectory from_start = run(sp, nullptr, &start, 1);
    const Deviation d = compare(from_start, run(mirrored, nullptr, &start, 1), -1.0, 0.0);
    EXPECT_GT(d.stress, 1e3 * kTolerance);
    std::printf("the packing unmirrored at theta + pi: max deviation stress %.1e\n", d.stress);
}

INSTANTIATE_TEST_SUITE_P(Threads, Mirror, ::testing::Values(1, 2),
                         [](const auto& info) { return std::to_string(info.param) + "_threads"; });

}  // namespace
}  // namespace dem
