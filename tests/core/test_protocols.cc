// Preparation by compression, oscillatory shear and the moduli (docs/MODEL.md §7, §8).
// Small systems, large dphi and large omega keep each test to about a second.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "dem/codec.h"
#include "dem/protocols.h"
#include "fixtures.h"
#include "protocols_testing.h"

namespace dem {
namespace {

using fixtures::expectSameState;
using fixtures::sameBits;

PreparationSpec smallPreparation(std::size_t n, double mu, std::vector<double> targets, double dphi = 0.01) {
    PreparationSpec s;
    s.n = n;
    s.seed = 7;
    s.dphi = dphi;
    s.phi_targets = std::move(targets);
    s.contact.mu = mu;
    return s;
}

std::map<double, WorldState> prepared(const PreparationSpec& spec) {
    std::map<double, WorldState> out;
    PreparationCallbacks cb;
    cb.on_prepared = [&](double phi, const WorldState& s) { out[phi] = s; };
    EXPECT_EQ(prepare(spec, cb, nullptr), RunStatus::Finished);
    return out;
}

bool hasField(const std::vector<FieldError>& errors, const std::string& field) {
    for (const auto& e : errors)
        if (e.field == field) return true;
    return false;
}

// ---------- Fourier integrals ----------

TEST(FourierModuli, RecoversStorageAndLossOfALinearViscoelasticStress) {
    // sigma = a gamma + b gdot with gamma = gamma0 (cos theta - cos(omega t + theta)) has
    // G' = a and G'' = b omega exactly; the trapezoid rule on a whole period is exact for
    // the trigonometric integrands up to rounding.
    const double a = 2.5, b = 7.0, gamma0 = 0.01, omega = 0.05;
    const std::size_t S = 10000;
    for (double theta : {0.0, 0.7, M_PI / 2, 2.0}) {
        std::vector<double> sigma(S + 1);
        for (std::size_t k = 0; k <= S; ++k) {
            const double t = (2 * M_PI / omega) * static_cast<double>(k) / static_cast<double>(S);
            const double ph = omega * t + theta;
            sigma[k] = a * gamma0 * (std::cos(theta) - std::cos(ph)) + b * gamma0 * omega * std::sin(ph);
        }
        const FourierModuli m = fourierModuli(sigma, omega, theta, gamma0);
        EXPECT_NEAR(m.storage, a, 1e-9 * a) << "theta " << theta;
        EXPECT_NEAR(m.loss, b * omega, 1e-9 * b * omega) << "theta " << theta;
    }
}

TEST(FourierModuli, ConstantStressCarriesNoModulus) {
    // A pre-stress (e.g. the residual shear stress of a packing) must not leak into G', G''.
    const std::vector<double> sigma(1001, 0.37);
    const FourierModuli m = fourierModuli(sigma, 0.01, 0.3, 1e-4);
    EXPECT_NEAR(m.storage, 0.0, 1e-9);
    EXPECT_NEAR(m.loss, 0.0, 1e-9);
    EXPECT_THROW(fourierModuli({1.0}, 0.01, 0.0, 1e-4), std::invalid_argument);
}

// ---------- Validation ----------

TEST(Validation, DefaultsAreValid) {
    PreparationSpec p;
    p.phi_targets = {0.8};
    EXPECT_TRUE(validate(p).empty()) << describe(validate(p));
    EXPECT_TRUE(validate(OscillationSpec{}).empty()) << describe(validate(OscillationSpec{}));
}

TEST(Validation, PreparationErrorsNameFieldValueAndRange) {
    PreparationSpec p;
    p.n = 1;
    p.dphi = -1e-4;
    p.phi_initial = 0.75;
    p.phi_targets = {0.8, 0.7};
    p.check_interval = 0;
    p.contact.mu = -1;
    const auto errors = validate(p);
    EXPECT_TRUE(hasField(errors, "n"));
    EXPECT_TRUE(hasField(errors, "dphi"));
    EXPECT_TRUE(hasField(errors, "phi_targets[1]"));
    EXPECT_FALSE(hasField(errors, "phi_targets[0]"));
    EXPECT_TRUE(hasField(errors, "check_interval"));
    EXPECT_TRUE(hasField(errors, "contact.mu"));
    for (const auto& e : errors) {
        if (e.field != "dphi") continue;
        EXPECT_EQ(e.value, "-1e-04");
        EXPECT_EQ(e.allowed, "(0, 0.1]");
    }
    PreparationSpec none;
    EXPECT_TRUE(hasField(validate(none), "phi_targets"));  // no target: nothing to prepare
    PreparationSpec nan;
    nan.phi_targets = {0.8};
    nan.temperature_threshold = std::nan("");
    EXPECT_TRUE(hasField(validate(nan), "temperature_threshold"));
    try {
        prepare(p, {}, nullptr);
        ADD_FAILURE() << "prepare accepted an invalid spec";
    } catch (const std::invalid_argument& e) {
        EXPECT_NE(std::string(e.what()).find("dphi = -1e-04"), std::string::npos) << e.what();
    }
}

TEST(Validation, OscillationErrorsNameTheField) {
    OscillationSpec s;
    s.gamma0_probe = 0;
    s.omega = 5;
    s.cycles_probe = 0;
    s.cycles_initial = -1;
    s.samples_per_cycle = -3;
    s.theta = std::nan("");
    const auto errors = validate(s);
    for (const char* f : {"gamma0_probe", "omega", "cycles_probe", "cycles_initial", "samples_per_cycle", "theta"})
        EXPECT_TRUE(hasField(errors, f)) << f;
    EXPECT_FALSE(hasField(errors, "gamma0_initial"));
    EXPECT_THROW(OscillationRun(s, WorldState{}), std::invalid_argument);
}

// ---------- Preparation ----------

TEST(Preparation, PassesTheSameStatesWhateverTargetsAreRequested) {
    // Frictional, so the tangential histories must match too. Targets unsorted and repeated.
    const auto both = prepared(smallPreparation(64, 1.0, {0.79, 0.77, 0.79}));
    const auto high = prepared(smallPreparation(64, 1.0, {0.79}));
    const auto low = prepared(smallPreparation(64, 1.0, {0.77}));
    ASSERT_EQ(both.size(), 2u);
    ASSERT_EQ(high.size(), 1u);
    ASSERT_EQ(low.size(), 1u);
    expectSameState(both.at(0.79), high.at(0.79));
    expectSameState(both.at(0.77), low.at(0.77));
    // The states are where they claim to be: phi from the box, and relaxed.
    for (const auto& [phi, s] : both) {
        World w(s);
        EXPECT_NEAR(w.areaFraction(), phi, 1e-12);
        EXPECT_LT(w.kineticTemperature(), 1e-8);
    }
}

TEST(Preparation, ReportsEveryIncrement) {
    const PreparationSpec spec = smallPreparation(64, 0.0, {0.80});
    std::vector<CompressionIncrement> incs;
    std::vector<Progress> progress;
    PreparationCallbacks cb;
    cb.on_increment = [&](const CompressionIncrement& c) { incs.push_back(c); };
    cb.on_progress = [&](const Progress& p) { progress.push_back(p); };
    PreparationCheckpoint end;
    ASSERT_EQ(prepare(spec, cb, &end), RunStatus::Finished);
    ASSERT_EQ(incs.size(), 6u);  // 0.75, 0.76, ..., 0.80
    for (std::size_t k = 0; k < incs.size(); ++k) {
        EXPECT_EQ(incs[k].phi, spec.phi_initial + static_cast<double>(k) * spec.dphi);
        EXPECT_GT(incs[k].relax_steps, 0u);
        EXPECT_EQ(incs[k].relax_steps % static_cast<uint64_t>(spec.check_interval), 0u);
        EXPECT_GE(incs[k].pressure, 0.0);
        EXPECT_GE(incs[k].z, 0.0);
    }
    ASSERT_FALSE(progress.empty());
    EXPECT_EQ(progress.back().fraction, 1.0);
    EXPECT_EQ(end.increments_done, 5u);
    EXPECT_EQ(end.targets_emitted, 1u);
}

TEST(Preparation, StopAndResumeGivesTheSameStates) {
    const PreparationSpec spec = smallPreparation(64, 1.0, {0.77, 0.79});
    const auto whole = prepared(spec);

    std::map<double, WorldState> split;
    PreparationCallbacks cb;
    cb.on_prepared = [&](double phi, const WorldState& s) { split[phi] = s; };
    int polls = 0;
    cb.stop = [&] { return ++polls % 3 == 0; };  // stop now and then, mid-relaxation or between increments
    PreparationCheckpoint ck;
    int stops = 0;
    while (prepare(spec, cb, &ck) == RunStatus::Stopped) {
        ASSERT_LT(++stops, 10000);
    }
    EXPECT_GT(stops, 1);
    ASSERT_EQ(split.size(), 2u);
    expectSameState(split.at(0.77), whole.at(0.77));
    expectSameState(split.at(0.79), whole.at(0.79));

    PreparationSpec other = spec;
    other.n = 32;
    EXPECT_THROW(prepare(other, {}, &ck), std::invalid_argument);  // a checkpoint of another spec
}

TEST(Preparation, RelaxationThatDoesNotConvergeIsAnError) {
    PreparationSpec spec = smallPreparation(64, 1.0, {0.8});
    spec.minimize_placement = false;
    spec.max_relax_steps = 10;  // the fresh random placement is far from relaxed after 10 steps
    try {
        prepare(spec, {}, nullptr);
        ADD_FAILURE() << "expected an error";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("max_relax_steps = 10"), std::string::npos) << e.what();
    }
}

// A jammed frictional packing prepared with the default relaxation criterion (MODEL.md §7).
PreparationSpec jammedPreparation(int check_interval) {
    PreparationSpec s = smallPreparation(64, 1.0, {0.86}, 1e-3);
    s.phi_initial = 0.83;
    s.check_interval = check_interval;
    return s;
}

TEST(Preparation, EveryStateIsInMechanicalEquilibriumWhateverTheCheckInterval) {
    for (int check : {1, 10, 1000}) {
        const PreparationSpec spec = jammedPreparation(check);
        RelaxationRecord last;
        PreparationCallbacks cb;
        std::map<double, WorldState> out;
        cb.on_increment = [&](const CompressionIncrement& c) { last = c.relaxation; };
        cb.on_prepared = [&](double phi, const WorldState& s) { out[phi] = s; };
        ASSERT_EQ(prepare(spec, cb, nullptr), RunStatus::Finished);
        const World w(out.at(0.86));
        const ForceBalance fb = w.forceBalance();
        EXPECT_GT(fb.non_rattlers, 32u) << "check_interval " << check << ": the packing should be jammed";
        EXPECT_LT(fb.residual(), spec.force_balance_tolerance) << "check_interval " << check;
        EXPECT_LT(w.kineticTemperature(), spec.temperature_threshold) << "check_interval " << check;
        // A jammed packing compressed by dphi is out of balance: its relaxation takes many
        // more steps than one test, even when every step is tested.
        if (check == 1) {
            EXPECT_GT(last.steps, 20u);
        }
        EXPECT_EQ(last.temperature, w.kineticTemperature());
        EXPECT_EQ(last.force_residual, fb.residual());
    }
}

// The failure of a temperature test alone (issue: the relaxation was skipped): right after an
// affine compression of a relaxed jammed packing T is still below T_th, but the forces are not
// balanced, and the force test sees it.
TEST(Preparation, AnAffineCompressionIsColdButNotBalanced) {
    const PreparationSpec spec = jammedPreparation(10);
    const WorldState s = prepared(spec).at(0.86);
    World w(s);
    w.scaleBox(std::sqrt(0.86 / (0.86 + 1e-4)));
    w.step(10);
    EXPECT_LT(w.kineticTemperature(), spec.temperature_threshold);
    EXPECT_GT(w.forceBalance().residual(), 10.0 * spec.force_balance_tolerance);
}

TEST(Preparation, RecordsHowEachIncrementWasRelaxed) {
    const PreparationSpec spec = jammedPreparation(10);
    std::vector<CompressionIncrement> incs;
    PreparationCallbacks cb;
    cb.on_increment = [&](const CompressionIncrement& c) { incs.push_back(c); };
    ASSERT_EQ(prepare(spec, cb, nullptr), RunStatus::Finished);
    ASSERT_EQ(incs.size(), 31u);
    uint64_t total = 0, longest = 0;
    for (const auto& c : incs) {
        total += c.relax_steps;
        longest = std::max(longest, c.relax_steps);
        EXPECT_EQ(c.relaxation.steps, c.relax_steps);
        EXPECT_EQ(c.relaxation.steps_total, total);
        EXPECT_EQ(c.relaxation.steps_max, longest);
        EXPECT_LT(c.relaxation.temperature, spec.temperature_threshold);
        EXPECT_LT(c.relaxation.force_residual, spec.force_balance_tolerance);
    }
}

TEST(Preparation, ResumedRecordsEqualTheUninterruptedOnes) {
    const PreparationSpec spec = jammedPreparation(10);
    auto records = [&](bool split) {
        std::vector<RelaxationRecord> out;
        PreparationCallbacks cb;
        cb.on_increment = [&](const CompressionIncrement& c) { out.push_back(c.relaxation); };
        int polls = 0;
        if (split) cb.stop = [&] { return ++polls % 5 == 0; };
        PreparationCheckpoint ck;
        int stops = 0;
        while (prepare(spec, cb, &ck) == RunStatus::Stopped) EXPECT_LT(++stops, 100000);
        if (split) {
            EXPECT_GT(stops, 1);
        }
        return out;
    };
    const auto whole = records(false), split = records(true);
    ASSERT_EQ(whole.size(), split.size());
    for (std::size_t k = 0; k < whole.size(); ++k) {
        EXPECT_EQ(whole[k].steps, split[k].steps) << k;
        EXPECT_EQ(whole[k].steps_total, split[k].steps_total) << k;
        EXPECT_EQ(whole[k].steps_max, split[k].steps_max) << k;
        EXPECT_TRUE(sameBits(whole[k].force_residual, split[k].force_residual)) << k;
    }
}

// MODEL.md §7, "Extending a preparation": a compression continued from its stored state at one
// target (checkpointAfterTarget) gives the state at a further target bit for bit as a compression
// from the placement asked for that target, with the same relaxation record, and runs only the
// steps beyond the stored state.
TEST(Preparation, ExtendedFromAStoredTargetEqualsAFreshCompressionBitForBit) {
    PreparationSpec base = smallPreparation(64, 1.0, {0.80}, 5e-3);
    struct Run {
        std::map<double, WorldState> states;
        std::map<double, RelaxationRecord> records;
        uint64_t first_step = 0;
    };
    auto run = [](const PreparationSpec& spec, PreparationCheckpoint* from) {
        Run r;
        RelaxationRecord last;
        PreparationCallbacks cb;
        cb.on_increment = [&](const CompressionIncrement& c) { last = c.relaxation; };
        cb.on_prepared = [&](double phi, const WorldState& s) {
            r.states[phi] = s;
            r.records[phi] = last;
        };
        r.first_step = from ? from->world.step : 0;
        EXPECT_EQ(prepare(spec, cb, from), RunStatus::Finished);
        return r;
    };
    const Run stored = run(base, nullptr);  // the preparation the bisection has: a state at 0.80
    for (double target : {0.8325, 0.805}) {  // a later increment; the next one
        PreparationSpec wanted = base;
        wanted.phi_targets = {target};
        const Run fresh = run(wanted, nullptr);
        PreparationCheckpoint ck = checkpointAfterTarget(wanted, 0.80, stored.states.at(0.80), stored.records.at(0.80));
        const Run extended = run(wanted, &ck);
        ASSERT_EQ(extended.states.size(), 1u);
        EXPECT_EQ(encodeState(extended.states.at(target)), encodeState(fresh.states.at(target))) << "phi " << target;
        const RelaxationRecord &a = extended.records.at(target), &b = fresh.records.at(target);
        EXPECT_EQ(a.steps, b.steps);
        EXPECT_EQ(a.steps_total, b.steps_total);
        EXPECT_EQ(a.steps_max, b.steps_max);
        EXPECT_TRUE(sameBits(a.force_residual, b.force_residual));
        // The extension runs only what lies beyond 0.80: the stored state's steps are saved.
        EXPECT_EQ(extended.first_step, stored.states.at(0.80).step);
        EXPECT_GT(extended.first_step, 0u);
    }
    // A state at or past the wanted target's increment, or without its record, cannot continue.
    for (double target : {0.79, 0.799, 0.80}) {  // 0.799 and 0.80: the same increment (0.795 < phi <= 0.80)
        PreparationSpec lower = base;
        lower.phi_targets = {target};
        EXPECT_THROW(checkpointAfterTarget(lower, 0.80, stored.states.at(0.80), stored.records.at(0.80)), std::invalid_argument)
            << target;
    }
    PreparationSpec higher = base;
    higher.phi_targets = {0.82};
    EXPECT_THROW(checkpointAfterTarget(higher, 0.80, stored.states.at(0.80), RelaxationRecord{}), std::invalid_argument);
}

// ---------- Force balance (MODEL.md §7) ----------

// An 8 x 8 square lattice of unit disks at spacing 0.99 in its periodic box: every disk has four
// equal contacts and, by symmetry, no net force.
World squareLattice(double shift_first) {
    Particles p;
    p.resize(64);
    const double a = 0.99;
    for (std::size_t k = 0; k < 64; ++k) {
        p.id[k] = static_cast<uint32_t>(k);
        p.x[k] = a * (static_cast<double>(k % 8) + 0.5);
        p.y[k] = a * (static_cast<double>(k / 8) + 0.5);
        p.cx[k] = p.cy[k] = p.w[k] = 0.0;
        p.d[k] = 1.0;
        p.m[k] = 1.0;
    }
    p.x[0] += shift_first;
    return World(ContactParams{}, EngineParams{}, std::move(p), 8 * a);
}

TEST(ForceBalance, ASymmetricLatticeIsBalancedAndADisplacedDiskIsNot) {
    const ForceBalance even = squareLattice(0.0).forceBalance();
    EXPECT_EQ(even.contacts, 128u);
    EXPECT_EQ(even.non_rattlers, 64u);
    EXPECT_NEAR(even.mean_contact_force, 0.01, 1e-12);  // kn * overlap
    EXPECT_LT(even.residual(), 1e-12);
    // Disk 0 moved by 1e-3 along x: its x neighbours push with kn (0.01 -+ 1e-3), a net 2e-3;
    // its two y contacts (force 0.01) tilt by 1e-3/0.99 rad and pull back 2 * 0.01 * 1e-3/0.99.
    const ForceBalance odd = squareLattice(1e-3).forceBalance();
    const double expected = (2e-3 - 2 * 0.01 * 1e-3 / 0.99) / 0.01;
    EXPECT_NEAR(odd.max_force, expected, 1e-5);
    EXPECT_LT(odd.max_torque, 1e-12);  // no tangential history, no motion: no tangential force
}

TEST(ForceBalance, NothingToBalanceBelowJamming) {
    // Two overlapping disks alone are rattlers (one contact each): nothing holds them.
    Particles p;
    p.resize(2);
    for (std::size_t k = 0; k < 2; ++k) {
        p.id[k] = static_cast<uint32_t>(k);
        p.x[k] = 2.0 + 0.9 * static_cast<double>(k);
        p.y[k] = 2.0;
        p.cx[k] = p.cy[k] = p.w[k] = 0.0;
        p.d[k] = p.m[k] = 1.0;
    }
    const ForceBalance fb = World(ContactParams{}, EngineParams{}, std::move(p), 5.0).forceBalance();
    EXPECT_EQ(fb.contacts, 1u);
    EXPECT_EQ(fb.non_rattlers, 0u);
    EXPECT_EQ(fb.residual(), 0.0);
}

// Golden hash of a preparation: the relaxed state at the last target and, for every increment,
// its relaxation record (steps, final T, force residual). Any change to where the relaxation
// stops (the force-balance and rattler measurements, MODEL.md §7) changes it, even one that
// leaves the arithmetic of the step alone.
TEST(Preparation, GoldenHash) {
    PreparationSpec spec = smallPreparation(128, 1.0, {0.80, 0.84}, 1e-3);
    spec.force_balance_tolerance = 1e-3;
    WorldState last;
    uint64_t h = 0;
    PreparationCallbacks cb;
    cb.on_prepared = [&](double, const WorldState& s) { last = s; };
    cb.on_increment = [&](const CompressionIncrement& c) {
        const RelaxationRecord& r = c.relaxation;
        for (uint64_t v : {r.steps, r.steps_total, r.steps_max}) h = fixtures::fnv1a(&v, sizeof v, h);
        for (double v : {r.temperature, r.force_residual}) h = fixtures::fnv1a(&v, sizeof v, h);
    };
    ASSERT_EQ(prepare(spec, cb, nullptr), RunStatus::Finished);
    EXPECT_EQ(fixtures::stateHash(last) ^ h, 13521090988294085231ull) << "golden hash of the preparation changed";
}

// A row of 12 touching disks along x at height L/2: closed into a ring through the periodic
// boundary (every disk has 2 contacts) or open, with a gap between the last disk and the first.
World diskRow(bool closed) {
    const std::size_t n = 12;
    const double a = 0.99;
    Particles p;
    p.resize(n);
    const double L = a * static_cast<double>(n) + (closed ? 0.0 : 0.5);
    for (std::size_t k = 0; k < n; ++k) {
        p.id[k] = static_cast<uint32_t>(k);
        p.x[k] = a * (static_cast<double>(k) + 0.5);
        p.y[k] = 0.5 * L;
        p.cx[k] = p.cy[k] = p.w[k] = 0.0;
        p.d[k] = p.m[k] = 1.0;
    }
    return World(ContactParams{}, EngineParams{}, std::move(p), L);
}

TEST(Rattlers, AnOpenChainPeelsFromItsEndsToNothingAndARingHolds) {
    // Frictional disks need 2 contacts (MODEL.md §6). The open chain's ends have one; removing
    // them leaves their neighbours with one, and so on inward: every disk is a rattler, found
    // in one call however long the cascade. The ring has no end to start from.
    const World open = diskRow(false), ring = diskRow(true);
    EXPECT_EQ(open.measure().contacts, 11u);
    EXPECT_EQ(open.measure().rattlers, 12u);
    EXPECT_EQ(open.forceBalance().non_rattlers, 0u);
    EXPECT_EQ(ring.measure().contacts, 12u);
    EXPECT_EQ(ring.measure().rattlers, 0u);
    EXPECT_EQ(ring.forceBalance().non_rattlers, 12u);
    EXPECT_LT(ring.forceBalance().residual(), 1e-12);  // equal overlaps, equal and opposite pushes
}

// ---------- Placement (MODEL.md §7 step 1) ----------

double smallestGap(const Particles& p, double L) {
    double gap = 1e300;
    for (std::size_t i = 0; i < p.size(); ++i)
        for (std::size_t j = i + 1; j < p.size(); ++j) {
            double dx = p.x[i] - p.x[j], dy = p.y[i] - p.y[j];
            dx -= L * std::round(dx / L);
            dy -= L * std::round(dy / L);
            gap = std::min(gap, std::sqrt(dx * dx + dy * dy) - 0.5 * (p.d[i] + p.d[j]));
        }
    return gap;
}

TEST(Placement, OverlapsAreRemovedDeterministically) {
    Particles p = makeBidisperse(500);
    const double L = boxSideForPhi(p, 0.75);
    placeUniformly(p, L, 3);
    EXPECT_LT(smallestGap(p, L), -0.5);  // the raw placement overlaps by up to a diameter
    Particles q = p;
    const std::size_t iterations = removeOverlaps(p, L);
    EXPECT_LT(iterations, 100'000u);
    EXPECT_GE(smallestGap(p, L), 0.0);
    EXPECT_EQ(removeOverlaps(q, L), iterations);
    EXPECT_TRUE(sameBits(p.x, q.x));
    EXPECT_TRUE(sameBits(p.y, q.y));
    for (double v : p.cx) EXPECT_EQ(v, 0.0);
    // Above jamming no overlap-free configuration exists: the iteration budget bounds it.
    Particles dense = makeBidisperse(100);
    const double Ld = boxSideForPhi(dense, 0.9);
    placeUniformly(dense, Ld, 3);
    EXPECT_EQ(removeOverlaps(dense, Ld, 50), 50u);
}

// ---------- Oscillation ----------

// A frictionless packing well above jamming (phi_J ≈ 0.84 for mu = 0), and a dilute one.
WorldState jammed() { return prepared(smallPreparation(64, 0.0, {0.90}, 0.03)).at(0.90); }
WorldState dilute() {
    PreparationSpec s = smallPreparation(64, 0.0, {0.60});
    s.phi_initial = 0.60;
    s.temperature_threshold = 1e-6;
    return prepared(s).at(0.60);
}

OscillationSpec quickSpec() { return fixtures::quickOscillation(64); }

TEST(Oscillation, JammedPackingIsSolidAndDiluteIsLiquid) {
    const OscillationSpec spec = quickSpec();
    OscillationRun solid(spec, jammed());
    ASSERT_EQ(solid.run({}), RunStatus::Finished);
    const Thresholds th;
    EXPECT_GT(solid.result().storage_modulus, th.storage_modulus);
    EXPECT_GT(solid.result().loss_modulus, 0.0);  // dashpots dissipate: the loop has positive area
    EXPECT_DOUBLE_EQ(solid.result().viscosity, solid.result().loss_modulus / spec.omega);
    EXPECT_GT(solid.result().after_switch.pressure, 0.0);
    EXPECT_GT(solid.result().after_switch.z, 3.0);

    OscillationRun liquid(spec, dilute());
    ASSERT_EQ(liquid.run({}), RunStatus::Finished);
    EXPECT_LT(liquid.result().storage_modulus, th.storage_modulus);
}

TEST(Oscillation, FitsAWholeNumberOfStepsPerCycleAndReportsEveryCycle) {
    const OscillationSpec spec = quickSpec();
    OscillationRun run(spec, jammed());
    std::vector<CycleModuli> cycles;
    std::vector<Progress> progress;
    uint64_t polls = 0;
    OscillationCallbacks cb;
    cb.on_cycle = [&](const CycleModuli& c) { cycles.push_back(c); };
    cb.on_progress = [&](const Progress& p) { progress.push_back(p); };
    cb.stop = [&] { return ++polls, false; };
    const double t0 = run.world().time();
    ASSERT_EQ(run.run(cb), RunStatus::Finished);
    const OscillationResult& r = run.result();
    const double period = 2 * M_PI / spec.omega;
    const uint64_t S = static_cast<uint64_t>(std::ceil(period / 0.05));
    EXPECT_NEAR(r.dt * static_cast<double>(S), period, 1e-9);
    EXPECT_LE(r.dt, 0.05);
    EXPECT_EQ(r.steps, 4 * S);
    // The stop token is polled every 1000 steps and at the three inner cycle boundaries.
    EXPECT_EQ(polls, (4 * S - 1) / 1000 + 3);
    ASSERT_FALSE(progress.empty());
    EXPECT_EQ(progress.back().fraction, 1.0);
    EXPECT_EQ(progress.back().step, 4 * S);
    EXPECT_EQ(progress.back().cycles_total, 4);
    EXPECT_NEAR(run.world().time() - t0, 4 * period, 1e-8);
    EXPECT_NEAR(run.world().strain(), 0.0, 1e-12);  // back at the base strain after whole cycles
    ASSERT_EQ(cycles.size(), 4u);
    ASSERT_EQ(r.cycles.size(), 4u);
    for (int c = 0; c < 4; ++c) {
        EXPECT_EQ(cycles[c].cycle, c);
        EXPECT_EQ(cycles[c].probe, c >= 2);
        EXPECT_EQ(cycles[c].gamma0, c >= 2 ? spec.gamma0_probe : spec.gamma0_initial);
        EXPECT_TRUE(sameBits(cycles[c].storage_modulus, r.cycles[c].storage_modulus));
    }
    EXPECT_TRUE(sameBits(r.storage_modulus, r.cycles[3].storage_modulus));
    EXPECT_TRUE(sameBits(r.loss_modulus, r.cycles[3].loss_modulus));
}

TEST(Oscillation, LoopSamplesAreDownsampledAndGapFree) {
    OscillationSpec spec = quickSpec();
    spec.samples_per_cycle = 50;
    OscillationRun run(spec, jammed());
    std::vector<LoopSample> samples;
    OscillationCallbacks cb;
    cb.on_sample = [&](const LoopSample& s) { samples.push_back(s); };
    ASSERT_EQ(run.run(cb), RunStatus::Finished);
    ASSERT_EQ(samples.size(), 4u * 50u);
    double gmax = 0;
    for (std::size_t k = 0; k < samples.size(); ++k) {
        EXPECT_EQ(samples[k].seq, k);
        EXPECT_EQ(samples[k].cycle, static_cast<int>(k / 50));
        if (k > 0) {
            EXPECT_GT(samples[k].t, samples[k - 1].t);
        }
        if (samples[k].cycle < 2) gmax = std::max(gmax, std::abs(samples[k].gamma));
    }
    // gamma = gamma0 (cos theta - cos(...)) spans up to gamma0 (1 + cos theta) in the initial cycles.
    EXPECT_NEAR(gmax, spec.gamma0_initial * (1 + std::cos(spec.theta)), 1e-3 * spec.gamma0_initial);
    EXPECT_NEAR(samples[0].gamma, 0.0, 1e-15);  // each cycle starts at gamma = 0
    EXPECT_NEAR(samples[100].gamma, 0.0, 1e-12);

    spec.samples_per_cycle = 0;  // none wanted: none delivered
    OscillationRun quiet(spec, jammed());
    std::size_t n = 0;
    cb.on_sample = [&](const LoopSample&) { ++n; };
    quiet.run(cb);
    EXPECT_EQ(n, 0u);
}

void expectSameResult(const OscillationResult& a, const OscillationResult& b) {
    EXPECT_TRUE(sameBits(a.storage_modulus, b.storage_modulus));
    EXPECT_TRUE(sameBits(a.loss_modulus, b.loss_modulus));
    EXPECT_TRUE(sameBits(a.viscosity, b.viscosity));
    EXPECT_TRUE(sameBits(a.after_switch.stress_anisotropy, b.after_switch.stress_anisotropy));
    EXPECT_TRUE(sameBits(a.after_switch.fabric_anisotropy, b.after_switch.fabric_anisotropy));
    EXPECT_TRUE(sameBits(a.after_switch.pressure, b.after_switch.pressure));
    EXPECT_EQ(a.after_switch.contacts, b.after_switch.contacts);
    EXPECT_EQ(a.steps, b.steps);
    ASSERT_EQ(a.cycles.size(), b.cycles.size());
    for (std::size_t c = 0; c < a.cycles.size(); ++c) {
        EXPECT_TRUE(sameBits(a.cycles[c].storage_modulus, b.cycles[c].storage_modulus)) << "cycle " << c;
        EXPECT_TRUE(sameBits(a.cycles[c].loss_modulus, b.cycles[c].loss_modulus)) << "cycle " << c;
    }
}

TEST(Oscillation, RunSplitByStopsAndCheckpointsEqualsTheUnsplitRun) {
    // Frictional, so that the histories carried by the checkpoint matter.
    const WorldState start = prepared(smallPreparation(64, 1.0, {0.86}, 0.03)).at(0.86);
    const OscillationSpec spec = quickSpec();

    OscillationRun whole(spec, start);
    std::vector<LoopSample> whole_samples;
    OscillationCallbacks cb;
    cb.on_sample = [&](const LoopSample& s) { whole_samples.push_back(s); };
    ASSERT_EQ(whole.run(cb), RunStatus::Finished);

    // Stop every 3 polls (mid-cycle and on boundaries); each time, rebuild the run from its
    // checkpoint in a fresh object, as a restarted server would.
    std::vector<LoopSample> split_samples;
    OscillationCallbacks scb;
    scb.on_sample = [&](const LoopSample& s) { split_samples.push_back(s); };
    int polls = 0;
    scb.stop = [&] { return ++polls % 3 == 0; };
    OscillationCheckpoint last;
    int checkpoints = 0;
    scb.on_checkpoint = [&](const OscillationCheckpoint& c) {
        last = c;
        ++checkpoints;
    };
    auto run = std::make_unique<OscillationRun>(spec, start);
    int stops = 0;
    while (run->run(scb) == RunStatus::Stopped) {
        ASSERT_LT(++stops, 1000);
        EXPECT_EQ(last.step_in_run, run->checkpoint().step_in_run);
        // Once on another thread count too (results do not depend on it); only once, because two
        // threads on a loaded two-core machine are slow for so small a system.
        run = std::make_unique<OscillationRun>(spec, last, stops == 1 ? 2 : 1);
    }
    EXPECT_GT(stops, 3);
    EXPECT_GT(checkpoints, stops);  // the cycle-boundary ones besides those of the stops
    EXPECT_TRUE(run->done());
    expectSameResult(run->result(), whole.result());
    expectSameState(run->world().state(), whole.world().state());
    ASSERT_EQ(split_samples.size(), whole_samples.size());
    for (std::size_t k = 0; k < whole_samples.size(); ++k) {
        EXPECT_EQ(split_samples[k].seq, k);
        EXPECT_TRUE(sameBits(split_samples[k].shear_stress, whole_samples[k].shear_stress)) << "sample " << k;
    }

    // The same object continues after a stop, too.
    OscillationRun again(spec, start);
    int n = 0;
    OscillationCallbacks once;
    once.stop = [&] { return ++n == 2; };
    EXPECT_EQ(again.run(once), RunStatus::Stopped);
    EXPECT_FALSE(again.done());
    EXPECT_EQ(again.run(once), RunStatus::Finished);
    expectSameResult(again.result(), whole.result());
}

TEST(Oscillation, AfterSwitchIsMeasuredRightAtTheSwitch) {
    const OscillationSpec spec = quickSpec();
    OscillationRun run(spec, jammed());
    std::vector<OscillationCheckpoint> boundaries;
    OscillationCallbacks cb;
    cb.on_checkpoint = [&](const OscillationCheckpoint& c) { boundaries.push_back(c); };
    ASSERT_EQ(run.run(cb), RunStatus::Finished);
    ASSERT_EQ(boundaries.size(), 3u);  // after cycles 0, 1, 2 (none after the last)
    // The boundary after the last initial cycle: the probe amplitude is in force, and measuring
    // there gives exactly the after-switch record.
    const OscillationCheckpoint& sw = boundaries[1];
    EXPECT_EQ(sw.world.shear.gamma0, spec.gamma0_probe);
    EXPECT_EQ(boundaries[0].world.shear.gamma0, spec.gamma0_initial);
    const Measurements m = World(sw.world).measure();
    EXPECT_TRUE(sameBits(m.stress_anisotropy, run.result().after_switch.stress_anisotropy));
    EXPECT_TRUE(sameBits(m.fabric_anisotropy, run.result().after_switch.fabric_anisotropy));
    EXPECT_EQ(m.contacts, run.result().after_switch.contacts);
}

TEST(Oscillation, WithoutInitialCyclesMeasuresAtTheStart) {
    OscillationSpec spec = quickSpec();
    spec.cycles_initial = 0;
    spec.cycles_probe = 1;
    OscillationRun run(spec, jammed());
    const Measurements at_start = run.world().measure();
    ASSERT_EQ(run.run({}), RunStatus::Finished);
    EXPECT_TRUE(sameBits(at_start.pressure, run.result().after_switch.pressure));
    ASSERT_EQ(run.result().cycles.size(), 1u);
    EXPECT_TRUE(run.result().cycles[0].probe);
    EXPECT_GT(run.result().storage_modulus, 1e-4);
}

TEST(Oscillation, RejectsACheckpointOfAnotherSpec) {
    const OscillationSpec spec = quickSpec();
    OscillationRun run(spec, jammed());
    OscillationSpec other = spec;
    other.omega = 0.1;
    EXPECT_THROW(OscillationRun(other, run.checkpoint()), std::invalid_argument);
}

}  // namespace
}  // namespace dem
