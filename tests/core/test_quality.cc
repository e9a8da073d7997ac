// The quality of a modulus: per-cycle noise, drift, the flags and what classification does with
// them (docs/MODEL.md §8, "Quality of a modulus"; §9).
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <memory>
#include <random>
#include <vector>

#include "dem/codec.h"
#include "dem/protocols.h"
#include "fixtures.h"
#include "protocols_testing.h"

namespace dem {
namespace {

using fixtures::sameBits;

constexpr double kTwoPi = 2.0 * M_PI;

// ---------- The noise of one cycle ----------

TEST(CycleNoise, LinearResponseConstantAndTrendAreNotNoise) {
    // sigma = sigma0 + a gamma + b gdot + drift u: a linear viscoelastic response on a relaxing
    // background. None of it is noise; the trend would otherwise leak into 2..4 omega as 1/m.
    const std::size_t S = 5000;
    const double gamma0 = 1e-4, a = 0.3, b = 2.0, omega = 0.02, theta = 0.7;
    std::vector<double> sigma(S), pressure(S);
    for (std::size_t k = 0; k < S; ++k) {
        const double ph = kTwoPi * static_cast<double>(k) / S + theta;
        const double u = static_cast<double>(k) / S - 0.5;
        sigma[k] = 1e-3 + a * gamma0 * (std::cos(theta) - std::cos(ph)) + b * gamma0 * omega * std::sin(ph) + 4e-5 * u;
        pressure[k] = 2e-3 - 3e-5 * u;
    }
    const CycleNoise n = cycleNoise(sigma, pressure, theta, gamma0);
    EXPECT_LT(n.noise, 1e-9 * a);
    EXPECT_NEAR(n.pressure_mean, 2e-3, 1e-8);  // the trend's mean over k = 0..S-1 is off by 3e-5/(2S)
    EXPECT_LT(n.pressure_spread, 1e-12);
    EXPECT_THROW(cycleNoise({1.0}, {1.0}, 0.0, 1e-4), std::invalid_argument);
}

TEST(CycleNoise, WhiteNoiseGivesTheScatterThatGPrimeHas) {
    // MODEL.md §8: for noise with a flat spectrum near omega, each coefficient at 2..4 omega has
    // the variance that noise gives G' at omega, s^2 (2/S) / gamma0^2 for white noise of standard
    // deviation s. Over 200 cycles of pure noise, the RMS of G' (fourierModuli) and the RMS of the
    // per-cycle noise estimate must both match it.
    const std::size_t S = 2000, cycles = 200;
    const double gamma0 = 1e-4, s = 1e-6, omega = 0.02, theta = 0.0;
    std::mt19937_64 rng(12345);
    std::normal_distribution<double> normal(0.0, 1.0);
    double g2 = 0, n2 = 0, spread2 = 0;
    for (std::size_t c = 0; c < cycles; ++c) {
        std::vector<double> sigma(S + 1), pressure(S);
        for (auto& v : sigma) v = s * normal(rng);
        for (auto& v : pressure) v = 1e-3 + 2 * s * normal(rng);
        const FourierModuli f = fourierModuli(sigma, omega, theta, gamma0);
        g2 += f.storage * f.storage + f.loss * f.loss;
        sigma.pop_back();  // cycleNoise takes the S steps of a cycle, k = 0..S-1
        const CycleNoise n = cycleNoise(sigma, pressure, theta, gamma0);
        n2 += n.noise * n.noise;
        spread2 += n.pressure_spread * n.pressure_spread;
    }
    const double expected = s * std::sqrt(2.0 / S) / gamma0;
    const double g_rms = std::sqrt(g2 / (2 * cycles)), n_rms = std::sqrt(n2 / cycles);
    EXPECT_NEAR(g_rms / expected, 1.0, 0.1);  // 400 coefficients: +-3.5 % statistical
    EXPECT_NEAR(n_rms / expected, 1.0, 0.1);  // 1200 coefficients: +-2 %
    EXPECT_NEAR(std::sqrt(spread2 / cycles) / (2 * s), 1.0, 0.02);
}

// ---------- Drift and flags from the cycles ----------

CycleModuli probeCycle(double g1, double g2, double noise, double spread = 1e-7) {
    CycleModuli m;
    m.probe = true;
    m.gamma0 = 1e-4;
    m.storage_modulus = g1;
    m.loss_modulus = g2;
    m.noise = noise;
    m.pressure_spread = spread;
    return m;
}

TEST(Quality, DriftAndFlagsFromTheLastTwoProbeCycles) {
    OscillationResult r;
    r.after_switch.pressure = 1e-3;
    CycleModuli initial = probeCycle(5.0, 5.0, 1.0);
    initial.probe = false;  // initial cycles never enter the quality
    r.cycles = {initial, probeCycle(0.080, 0.010, 1e-4), probeCycle(0.100, 0.0101, 2e-4)};
    ModulusQuality q = assessQuality(r, 0.05);
    ASSERT_TRUE(q.drift_storage && q.drift_loss);
    EXPECT_DOUBLE_EQ(*q.drift_storage, 0.2);  // |0.100 - 0.080| / 0.100
    EXPECT_NEAR(*q.drift_loss, 0.0001 / 0.0101, 1e-12);
    EXPECT_DOUBLE_EQ(q.noise_floor, 6e-4);  // 3 x the last probe cycle's noise
    EXPECT_DOUBLE_EQ(q.pressure_noise_floor, 3e-7);
    EXPECT_FALSE(q.storage_below_noise);
    EXPECT_FALSE(q.loss_below_noise);
    EXPECT_FALSE(q.pressure_below_noise);
    EXPECT_TRUE(q.unconverged);                 // G' drifted by 20 % > 5 %
    EXPECT_FALSE(assessQuality(r, 0.25).unconverged);

    // A noise-level G' drifts by any amount without being "unconverged": it is below noise.
    r.cycles = {probeCycle(-2e-4, 0.010, 1e-4), probeCycle(1e-4, 0.0100, 1e-4)};
    q = assessQuality(r, 0.05);
    EXPECT_TRUE(q.storage_below_noise);  // 1e-4 < 3e-4
    EXPECT_FALSE(q.loss_below_noise);
    EXPECT_GT(*q.drift_storage, 1.0);
    EXPECT_FALSE(q.unconverged);

    // One probe cycle: no drift to report, and nothing to call unconverged.
    r.cycles = {probeCycle(0.1, 0.01, 1e-4)};
    q = assessQuality(r, 0.05);
    EXPECT_FALSE(q.drift_storage.has_value());
    EXPECT_FALSE(q.drift_loss.has_value());
    EXPECT_FALSE(q.unconverged);

    // No stress at all: floor 0 and G' = 0 is below noise (strictly above the floor to count),
    // and so is P = 0 with no spread.
    r.cycles = {probeCycle(0.0, 0.0, 0.0, 0.0), probeCycle(0.0, 0.0, 0.0, 0.0)};
    r.after_switch.pressure = 0.0;
    q = assessQuality(r, 0.05);
    EXPECT_TRUE(q.storage_below_noise);
    EXPECT_TRUE(q.loss_below_noise);
    EXPECT_TRUE(q.pressure_below_noise);
    EXPECT_EQ(*q.drift_storage, 0.0);
    EXPECT_FALSE(q.unconverged);

    // Nothing measured yet: no quality.
    EXPECT_EQ(assessQuality(OscillationResult{}, 0.05).noise_floor, 0.0);
}

// ---------- On real runs ----------

WorldState prepared(std::size_t n, double mu, double phi, double phi_initial, double dphi, double t_th) {
    PreparationSpec s;
    s.n = n;
    s.seed = 7;
    s.phi_initial = phi_initial;
    s.dphi = dphi;
    s.temperature_threshold = t_th;
    s.phi_targets = {phi};
    s.contact.mu = mu;
    WorldState out;
    PreparationCallbacks cb;
    cb.on_prepared = [&](double, const WorldState& st) { out = st; };
    EXPECT_EQ(prepare(s, cb, nullptr), RunStatus::Finished);
    return out;
}

OscillationSpec quickSpec() { return fixtures::quickOscillation(0); }

TEST(Quality, JammedIsAboveItsNoiseFloorAndAGasBelow) {
    // A frictionless packing far above jamming, probed without shear history, responds
    // linearly: its noise is small next to G' (the first probe cycle rings after the start, where
    // the strain rate jumps from 0 to gamma0 omega sin theta; the second, reported, is quiet).
    OscillationSpec probe_only = quickSpec();
    probe_only.cycles_initial = 0;
    probe_only.gamma0_probe = 1e-4;
    OscillationRun solid(probe_only, prepared(64, 0.0, 0.90, 0.75, 0.03, 1e-8));
    ASSERT_EQ(solid.run({}), RunStatus::Finished);
    const OscillationResult& r = solid.result();
    EXPECT_GT(r.quality.noise_floor, 0.0);
    EXPECT_LT(r.quality.noise_floor, 0.05 * r.storage_modulus);
    // About 5x since the preparation relaxes to force balance (MODEL.md §7); over 10x while the
    // prepared state still carried the unbalanced forces of its last compression.
    EXPECT_GT(r.cycles[0].noise, 3 * r.cycles[1].noise);
    EXPECT_FALSE(r.quality.storage_below_noise);
    EXPECT_FALSE(r.quality.loss_below_noise);
    EXPECT_FALSE(r.quality.pressure_below_noise);
    for (const auto& c : r.cycles) EXPECT_GT(c.pressure_mean, 0.0);

    // A dilute packing has no contacts in the probe: G' = 0, P = 0, all below noise.
    OscillationRun gas(quickSpec(), prepared(64, 0.0, 0.60, 0.60, 0.01, 1e-6));
    ASSERT_EQ(gas.run({}), RunStatus::Finished);
    EXPECT_TRUE(gas.result().quality.storage_below_noise);
    EXPECT_TRUE(gas.result().quality.pressure_below_noise);
}

WorldState frictional() { return prepared(96, 1.0, 0.83, 0.75, 0.01, 1e-8); }

OscillationSpec transientSpec() {
    // After large-amplitude cycles the first probe cycle carries the transient of the switch.
    OscillationSpec s = quickSpec();
    s.gamma0_initial = 0.1;
    s.gamma0_probe = 1e-4;
    s.theta = M_PI / 2;
    s.cycles_probe = 2;
    return s;
}

TEST(Quality, MoreProbeCyclesUntilTheDriftIsBelowTolerance) {
    const WorldState start = frictional();
    OscillationSpec spec = transientSpec();
    OscillationRun fixed(spec, start);
    ASSERT_EQ(fixed.run({}), RunStatus::Finished);
    ASSERT_TRUE(fixed.result().quality.unconverged) << "the case must need more probe cycles";
    EXPECT_EQ(fixed.result().cycles.size(), 4u);

    spec.drift_tolerance = 0.01;
    spec.max_cycles_probe = 8;
    OscillationRun extended(spec, start);
    std::vector<int> cycles_total;
    OscillationCallbacks cb;
    cb.on_progress = [&](const Progress& p) { cycles_total.push_back(p.cycles_total); };
    ASSERT_EQ(extended.run(cb), RunStatus::Finished);
    const OscillationResult& r = extended.result();
    const std::size_t probes = r.cycles.size() - 2;
    EXPECT_GT(probes, 2u);
    EXPECT_LE(probes, 8u);
    EXPECT_TRUE(!r.quality.unconverged || probes == 8u);
    if (!r.quality.unconverged) {
        // It stopped at the first probe cycle that met the tolerance.
        EXPECT_LE(*r.quality.drift_storage, 0.01);
        OscillationResult shorter = r;
        shorter.cycles.pop_back();
        EXPECT_TRUE(assessQuality(shorter, 0.01).unconverged);
    }
    EXPECT_TRUE(sameBits(r.storage_modulus, r.cycles.back().storage_modulus));
    ASSERT_FALSE(cycles_total.empty());
    EXPECT_EQ(cycles_total.back(), static_cast<int>(r.cycles.size()));
    // The first four cycles are those of the run without extension, bit for bit.
    for (std::size_t c = 0; c < 4; ++c)
        EXPECT_TRUE(sameBits(r.cycles[c].storage_modulus, fixed.result().cycles[c].storage_modulus));
}

TEST(Quality, ExtendedRunSplitThroughEncodedCheckpointsEqualsTheWholeRun) {
    // Stops mid-cycle and on boundaries, each time through the codec (as the server stores them):
    // the noise sums and the extension decision survive, bit for bit.
    const WorldState start = frictional();
    OscillationSpec spec = transientSpec();
    spec.drift_tolerance = 0.01;
    spec.max_cycles_probe = 5;
    OscillationRun whole(spec, start);
    ASSERT_EQ(whole.run({}), RunStatus::Finished);

    OscillationCallbacks cb;
    int polls = 0;
    cb.stop = [&] { return ++polls % 4 == 0; };
    auto run = std::make_unique<OscillationRun>(spec, start);
    int stops = 0;
    while (run->run(cb) == RunStatus::Stopped) {
        ASSERT_LT(++stops, 1000);
        const OscillationCheckpoint back = decodeOscillationCheckpoint(encodeCheckpoint(run->checkpoint()));
        run = std::make_unique<OscillationRun>(spec, back);
    }
    EXPECT_GT(stops, 3);
    const OscillationResult &a = whole.result(), &b = run->result();
    ASSERT_EQ(a.cycles.size(), b.cycles.size());
    for (std::size_t c = 0; c < a.cycles.size(); ++c) {
        EXPECT_TRUE(sameBits(a.cycles[c].noise, b.cycles[c].noise)) << "cycle " << c;
        EXPECT_TRUE(sameBits(a.cycles[c].pressure_spread, b.cycles[c].pressure_spread)) << "cycle " << c;
        EXPECT_TRUE(sameBits(a.cycles[c].storage_modulus, b.cycles[c].storage_modulus)) << "cycle " << c;
    }
    EXPECT_TRUE(sameBits(a.quality.noise_floor, b.quality.noise_floor));
    EXPECT_EQ(a.quality.unconverged, b.quality.unconverged);
    EXPECT_EQ(a.steps, b.steps);
}

TEST(Quality, SpecFieldsAreValidated) {
    OscillationSpec s;
    s.drift_tolerance = 0;
    s.max_cycles_probe = -1;
    const auto errors = validate(s);
    ASSERT_EQ(errors.size(), 2u);
    EXPECT_EQ(errors[0].field, "drift_tolerance");
    EXPECT_EQ(errors[1].field, "max_cycles_probe");
}

}  // namespace
}  // namespace dem
