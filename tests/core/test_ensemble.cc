// Ensembles over seeds (docs/MODEL.md §10): per-point statistics and the phase diagram of an
// ensemble, on hand-made tables whose answers are known.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <vector>

#include "dem/ensemble.h"

namespace dem {
namespace {

ModulusPoint pt(double phi, double gamma0, double theta, double g, double eta = 0) {
    return ModulusPoint{phi, gamma0, theta, g, eta};
}

TEST(Estimate, IsTheMeanAndTheStandardErrorOfTheMean) {
    const Estimate e = estimate({1.0, 2.0, 3.0, 4.0});
    EXPECT_DOUBLE_EQ(e.mean, 2.5);
    ASSERT_TRUE(e.standard_error);
    // sample variance 5/3, SE = sqrt(5/3 / 4)
    EXPECT_DOUBLE_EQ(*e.standard_error, std::sqrt(5.0 / 12.0));
    EXPECT_EQ(e.count, 4);
    const Estimate one = estimate({7.0});
    EXPECT_DOUBLE_EQ(one.mean, 7.0);
    EXPECT_FALSE(one.standard_error);  // one seed says nothing about the spread
    EXPECT_EQ(estimate({}).count, 0);
}

TEST(Aggregate, GroupsByPointAndCountsFlagsAndLeavesUnsetTauOverPOut) {
    std::vector<SeedResult> in;
    for (uint64_t seed : {3u, 1u, 2u}) {
        SeedResult r;
        r.seed = seed;
        r.point = pt(0.84, 0.1, 0, 1e-2 * seed, 1e-3);
        r.loss_modulus = 1e-4;
        r.fabric_anisotropy = 0.1 * seed;
        r.z = 3 + seed;
        r.pressure = 1e-3;
        r.noise_floor = 1e-5 * seed;
        if (seed != 2) r.stress_anisotropy = 0.2;
        r.pressure_below_noise = seed == 2;
        r.point.unconverged = seed == 3;
        in.push_back(r);
    }
    SeedResult other;
    other.seed = 1;
    other.point = pt(0.80, 0.1, 0, 0, 0);
    other.point.storage_below_noise = true;
    in.push_back(other);

    const auto out = aggregate(in);
    ASSERT_EQ(out.size(), 2u);
    EXPECT_EQ(out[0].phi, 0.80);  // sorted by phi
    EXPECT_EQ(out[0].storage_below_noise, 1);
    const EnsemblePoint& p = out[1];
    EXPECT_EQ(p.seeds, (std::vector<uint64_t>{1, 2, 3}));
    EXPECT_DOUBLE_EQ(p.storage_modulus.mean, 2e-2);
    EXPECT_NEAR(*p.storage_modulus.standard_error, 1e-2 / std::sqrt(3.0), 1e-15);
    EXPECT_DOUBLE_EQ(p.z.mean, 5.0);
    EXPECT_EQ(p.stress_anisotropy.count, 2);  // the seed with P at noise level has no tau/P
    EXPECT_EQ(p.pressure_below_noise, 1);
    EXPECT_EQ(p.unconverged, 1);
    EXPECT_DOUBLE_EQ(p.noise_floor, 3e-5);
}

// Seed s jams between 0.82 and 0.84 at a G' crossing that moves with the seed.
std::vector<ModulusPoint> seedTable(double g84) {
    std::vector<ModulusPoint> t;
    for (double theta : {0.0, M_PI / 2})
        for (double g0 : {0.01, 1.0}) {
            t.push_back(pt(0.80, g0, theta, 0.0, 1e-4));
            t.push_back(pt(0.82, g0, theta, 0.0, g0 > 0.5 ? 1e-2 : 1e-4));
            t.push_back(pt(0.84, g0, theta, g84, 1e-2));
        }
    return t;
}

TEST(EnsemblePhaseDiagram, CountsPhasesPerSeedAndCombinesSeedSpreadWithTheGrid) {
    const Thresholds th{1e-4, 1e-3};
    std::map<uint64_t, std::vector<ModulusPoint>> by_seed;
    // G'(0.84) = 4e-4, 2e-4: phi_th = 0.82 + 0.02 * 1e-4 / G'(0.84) = 0.825, 0.83.
    by_seed[1] = seedTable(4e-4);
    by_seed[2] = seedTable(2e-4);
    // Seed 3 stays liquid at 0.84 with theta = pi/2 and gamma0_I = 1: fragile there.
    by_seed[3] = seedTable(4e-4);
    for (auto& p : by_seed[3])
        if (p.phi == 0.84 && p.gamma0_initial == 1.0 && p.theta > 1) p.storage_modulus = 0;

    const auto d = ensemblePhaseDiagram(by_seed, th, 1.0, 0.0);
    EXPECT_EQ(d.seeds, (std::vector<uint64_t>{1, 2, 3}));
    EXPECT_EQ(d.thetas, (std::vector<double>{0.0, M_PI / 2}));
    const PhaseCell* cell = nullptr;
    for (const auto& c : d.cells)
        if (c.phi == 0.84 && c.gamma0_initial == 1.0) cell = &c;
    ASSERT_TRUE(cell);
    EXPECT_EQ(cell->seeds, 3);
    EXPECT_EQ(cell->counts[static_cast<int>(Phase::Jammed)], 2);
    EXPECT_EQ(cell->counts[static_cast<int>(Phase::Fragile)], 1);
    EXPECT_EQ(cell->most, Phase::Jammed);
    EXPECT_NEAR(cell->storage_modulus_zero.mean, (4e-4 + 2e-4 + 4e-4) / 3, 1e-15);

    // phi_iso over the three seeds: 0.825, 0.83, 0.825; the grid term is 0.02 / sqrt(12).
    ASSERT_TRUE(d.phi_iso.value);
    EXPECT_NEAR(*d.phi_iso.value, (0.825 + 0.83 + 0.825) / 3, 1e-12);
    EXPECT_EQ(d.phi_iso.count, 3);
    EXPECT_NEAR(d.phi_iso.grid_error, 0.02 / std::sqrt(12.0), 1e-12);
    const double se = *estimate({0.825, 0.83, 0.825}).standard_error;
    EXPECT_NEAR(*d.phi_iso.seed_error, se, 1e-12);
    EXPECT_NEAR(d.phi_iso.error, std::hypot(se, 0.02 / std::sqrt(12.0)), 1e-12);
    // phi_SJ at (gamma0_I = 1, theta = 0): every seed crosses there.
    EXPECT_EQ(d.phi_sj.count, 3);
    // The fragile seed's theta = pi/2 curve at gamma0_I = 1 never crosses: two of three seeds.
    for (const auto& t : d.thresholds) {
        if (t.gamma0_initial == 1.0 && t.theta > 1) EXPECT_EQ(t.phi_th.count, 2);
    }

    // gamma_DST at phi = 0.82: eta crosses at gamma0_I = 1 for every seed, bracket (0.01, 1].
    for (const auto& g : d.dst) {
        if (g.phi != 0.82) continue;
        {
            ASSERT_TRUE(g.gamma_dst.value);
            EXPECT_DOUBLE_EQ(*g.gamma_dst.value, 1.0);
            EXPECT_DOUBLE_EQ(*g.gamma_dst.seed_error, 0.0);
            EXPECT_NEAR(g.gamma_dst.grid_error, 0.99 / std::sqrt(12.0), 1e-12);
        }
    }
}

TEST(EnsemblePhaseDiagram, OneSeedHasNoSeedErrorAndMatchesTheSingleTable) {
    std::map<uint64_t, std::vector<ModulusPoint>> by_seed{{5, seedTable(4e-4)}};
    const auto d = ensemblePhaseDiagram(by_seed, Thresholds{}, 1.0, 0.0);
    const auto single = characteristicDensities(by_seed[5], Thresholds{}, 1.0, 0.0);
    ASSERT_TRUE(d.phi_iso.value && single.phi_iso);
    EXPECT_DOUBLE_EQ(*d.phi_iso.value, *single.phi_iso);
    EXPECT_FALSE(d.phi_iso.seed_error);
    EXPECT_DOUBLE_EQ(d.phi_iso.error, d.phi_iso.grid_error);
}

}  // namespace
}  // namespace dem
