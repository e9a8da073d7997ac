// Phase classification, gamma_DST and phi_th on hand-made tables (docs/MODEL.md §9).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <string>
#include <vector>

#include "dem/protocols.h"

namespace dem {
namespace {

constexpr double kHalfPi = M_PI / 2;

ModulusPoint pt(double phi, double gamma0, double theta, double g, double eta = 0) {
    return ModulusPoint{phi, gamma0, theta, g, eta};
}

const PhaseLabel& find(const std::vector<PhaseLabel>& labels, double phi, double gamma0) {
    auto it = std::find_if(labels.begin(), labels.end(),
                           [&](const PhaseLabel& l) { return l.phi == phi && l.gamma0_initial == gamma0; });
    if (it == labels.end()) throw std::runtime_error("no label for phi " + std::to_string(phi));
    return *it;
}

TEST(PhaseName, IsThePapersAbbreviation) {
    EXPECT_STREQ(phaseName(Phase::Jammed), "J");
    EXPECT_STREQ(phaseName(Phase::ShearJammed), "SJ");
    EXPECT_STREQ(phaseName(Phase::Fragile), "F");
    EXPECT_STREQ(phaseName(Phase::Unjammed), "UJ");
}

// A table shaped like the paper's Fig. 3: jammed well above phi_iso, shear jamming and a
// fragile window just below it, liquid far below.
std::vector<ModulusPoint> paperLikeTable() {
    return {
        // phi = 0.85: solid at every amplitude and phase -> J
        pt(0.85, 0.001, 0, 2e-2), pt(0.85, 0.001, kHalfPi, 2e-2),
        pt(0.85, 0.1, 0, 1e-2), pt(0.85, 0.1, kHalfPi, 1.2e-2),
        // phi = 0.81: liquid at small amplitude, fragile at 0.12, shear jammed at 0.2
        pt(0.81, 0.12, 0, 3e-3), pt(0.81, 0.12, kHalfPi, 1e-6),  // (listed out of order on purpose)
        pt(0.81, 0.001, 0, 0.0), pt(0.81, 0.001, kHalfPi, 2e-6),
        pt(0.81, 0.2, 0, 5e-3), pt(0.81, 0.2, kHalfPi, 4e-3),
        // phi = 0.75: liquid everywhere -> UJ
        pt(0.75, 0.001, 0, 0.0), pt(0.75, 0.2, 0, 1e-7), pt(0.75, 0.2, kHalfPi, 0.0),
    };
}

TEST(Classify, LabelsJammedShearJammedFragileAndUnjammed) {
    const auto labels = classify(paperLikeTable());
    ASSERT_EQ(labels.size(), 7u);  // one per (phi, gamma0_I)
    EXPECT_EQ(find(labels, 0.85, 0.001).phase, Phase::Jammed);
    EXPECT_EQ(find(labels, 0.85, 0.1).phase, Phase::Jammed);
    EXPECT_EQ(find(labels, 0.81, 0.001).phase, Phase::Unjammed);
    EXPECT_EQ(find(labels, 0.81, 0.12).phase, Phase::Fragile);
    EXPECT_EQ(find(labels, 0.81, 0.2).phase, Phase::ShearJammed);
    EXPECT_EQ(find(labels, 0.75, 0.001).phase, Phase::Unjammed);
    EXPECT_EQ(find(labels, 0.75, 0.2).phase, Phase::Unjammed);
}

TEST(Classify, StorageModulusAtZeroAmplitudeIsTheSmallestAmplitudeAveragedOverTheta) {
    const auto labels = classify(paperLikeTable());
    EXPECT_DOUBLE_EQ(find(labels, 0.85, 0.1).storage_modulus_zero, 2e-2);
    EXPECT_DOUBLE_EQ(find(labels, 0.81, 0.2).storage_modulus_zero, 1e-6);  // (0 + 2e-6) / 2
    // Sorted by phi, then gamma0_I.
    for (std::size_t i = 1; i < labels.size(); ++i) {
        const bool ordered = labels[i - 1].phi < labels[i].phi ||
                             (labels[i - 1].phi == labels[i].phi && labels[i - 1].gamma0_initial < labels[i].gamma0_initial);
        EXPECT_TRUE(ordered) << "label " << i;
    }
}

TEST(Classify, SolidAtEveryThetaIsJammedOnlyIfSolidWithoutShear) {
    // The same solid row becomes SJ or J depending only on G'0 at that phi.
    std::vector<ModulusPoint> sj = {pt(0.8, 0.01, 0, 5e-5), pt(0.8, 1.0, 0, 1e-3), pt(0.8, 1.0, 1.0, 2e-3)};
    std::vector<ModulusPoint> j = {pt(0.8, 0.01, 0, 5e-4), pt(0.8, 1.0, 0, 1e-3), pt(0.8, 1.0, 1.0, 2e-3)};
    EXPECT_EQ(find(classify(sj), 0.8, 1.0).phase, Phase::ShearJammed);
    EXPECT_EQ(find(classify(j), 0.8, 1.0).phase, Phase::Jammed);
}

TEST(Classify, ThresholdIsStrictAndConfigurable) {
    // G' exactly at G_th is not solid; raising G_th turns the J point into UJ.
    std::vector<ModulusPoint> table = {pt(0.84, 0.01, 0, 1e-4), pt(0.86, 0.01, 0, 1e-3)};
    const auto labels = classify(table);
    EXPECT_EQ(find(labels, 0.84, 0.01).phase, Phase::Unjammed);
    EXPECT_EQ(find(labels, 0.86, 0.01).phase, Phase::Jammed);
    Thresholds high;
    high.storage_modulus = 1e-2;
    EXPECT_EQ(find(classify(table, high), 0.86, 0.01).phase, Phase::Unjammed);
}

TEST(Classify, EmptyTableGivesNoLabels) { EXPECT_TRUE(classify({}).empty()); }

TEST(DstStrain, IsTheSmallestAmplitudeWhoseViscosityExceedsTheThreshold) {
    const std::vector<ModulusPoint> table = {
        pt(0.81, 0.2, 0, 0, 1e-2), pt(0.81, 0.01, 0, 0, 1e-4), pt(0.81, 0.1, 0, 0, 5e-3), pt(0.81, 0.05, 0, 0, 1e-3),
        pt(0.81, 0.2, kHalfPi, 0, 9e-4), pt(0.81, 0.01, kHalfPi, 0, 1e-5),  // never above eta_th = 1e-3
        pt(0.85, 0.01, 0, 0, 2e-3),
    };
    const auto dst = dstStrain(table);
    ASSERT_EQ(dst.size(), 3u);  // sorted by (phi, theta)
    EXPECT_EQ(dst[0].phi, 0.81);
    EXPECT_EQ(dst[0].theta, 0.0);
    ASSERT_TRUE(dst[0].gamma_dst.has_value());
    EXPECT_EQ(*dst[0].gamma_dst, 0.1);  // eta = 1e-3 at 0.05 is not above the threshold
    EXPECT_EQ(dst[1].theta, kHalfPi);
    EXPECT_FALSE(dst[1].gamma_dst.has_value());
    ASSERT_TRUE(dst[2].gamma_dst.has_value());
    EXPECT_EQ(*dst[2].gamma_dst, 0.01);

    Thresholds th;
    th.viscosity = 5e-3;
    const auto dst2 = dstStrain(table, th);
    ASSERT_TRUE(dst2[0].gamma_dst.has_value());
    EXPECT_EQ(*dst2[0].gamma_dst, 0.2);
}

TEST(ThresholdDensity, InterpolatesTheFirstUpwardCrossingLinearly) {
    const std::vector<ModulusPoint> table = {
        // gamma0 = 0.01, theta = 0: crosses 1e-4 between 0.82 (0) and 0.83 (3e-4) -> 0.82 + 0.01/3
        pt(0.84, 0.01, 0, 1e-3), pt(0.80, 0.01, 0, 0), pt(0.83, 0.01, 0, 3e-4), pt(0.82, 0.01, 0, 0),
        // gamma0 = 0.3: re-entrant, first crossing between 0.79 and 0.80 counts
        pt(0.78, 0.3, 0, 0), pt(0.79, 0.3, 0, 5e-5), pt(0.80, 0.3, 0, 1.5e-4), pt(0.81, 0.3, 0, 0), pt(0.82, 0.3, 0, 1e-3),
        // gamma0 = 0.01, theta = pi/2: solid already at the lowest phi -> no crossing in the table
        pt(0.80, 0.01, kHalfPi, 1e-3), pt(0.84, 0.01, kHalfPi, 2e-3),
    };
    const auto th = thresholdDensity(table);
    ASSERT_EQ(th.size(), 3u);  // sorted by (gamma0_I, theta)
    EXPECT_EQ(th[0].gamma0_initial, 0.01);
    EXPECT_EQ(th[0].theta, 0.0);
    ASSERT_TRUE(th[0].phi_th.has_value());
    EXPECT_NEAR(*th[0].phi_th, 0.82 + 0.01 / 3, 1e-12);
    EXPECT_EQ(th[1].theta, kHalfPi);
    EXPECT_FALSE(th[1].phi_th.has_value());
    EXPECT_EQ(th[2].gamma0_initial, 0.3);
    ASSERT_TRUE(th[2].phi_th.has_value());
    EXPECT_NEAR(*th[2].phi_th, 0.795, 1e-12);
}

TEST(ThresholdDensity, NoCrossingWhenLiquidEverywhere) {
    const auto th = thresholdDensity({pt(0.7, 0.1, 0, 0), pt(0.8, 0.1, 0, 5e-5)});
    ASSERT_EQ(th.size(), 1u);
    EXPECT_FALSE(th[0].phi_th.has_value());
}

TEST(CharacteristicDensities, IsotropicFromSmallestAmplitudeAndShearJammingFromTheLargest) {
    // phi_iso at gamma0 = 0.001 (two thetas: crossings at 0.82 and 0.822 -> mean 0.821),
    // phi_SJ at gamma0 = 4, theta = 0 (crossing at 0.795).
    std::vector<ModulusPoint> table = {
        pt(0.81, 0.001, 0, 0), pt(0.83, 0.001, 0, 2e-4),               // -> 0.82
        pt(0.81, 0.001, kHalfPi, 0), pt(0.83, 0.001, kHalfPi, 1e-4 / 0.55),  // -> 0.81 + 0.02 * 0.55 = 0.821
        pt(0.79, 4.0, 0, 0), pt(0.80, 4.0, 0, 2e-4),                    // -> 0.795
        pt(0.79, 4.0, kHalfPi, 0), pt(0.80, 4.0, kHalfPi, 1e-3),        // other theta: not phi_SJ
    };
    const auto c = characteristicDensities(table);
    ASSERT_TRUE(c.phi_iso.has_value());
    EXPECT_NEAR(*c.phi_iso, 0.5 * (0.82 + 0.821), 1e-12);
    ASSERT_TRUE(c.phi_sj.has_value());
    EXPECT_NEAR(*c.phi_sj, 0.795, 1e-12);
    // Without a gamma0 = 4 row there is no phi_SJ.
    EXPECT_FALSE(characteristicDensities(table, {}, 2.0, 0.0).phi_sj.has_value());
}

// ---------- Quality flags (MODEL.md §8, "Quality of a modulus") ----------

ModulusPoint noisy(ModulusPoint p) {
    p.storage_below_noise = true;
    return p;
}

TEST(ClassifyWithQuality, BelowNoiseGPrimeCountsAsBelowTheThreshold) {
    // With the paper's G_th = 1e-4, a noise-level G' of 3e-4 would make a liquid look solid.
    const Thresholds paper;
    std::vector<ModulusPoint> t = {pt(0.80, 0.01, 0, 3e-4), pt(0.80, 0.01, kHalfPi, 3e-4)};
    EXPECT_EQ(classify(t, paper).front().phase, Phase::Jammed);
    for (auto& p : t) p = noisy(p);
    const PhaseLabel l = classify(t, paper).front();
    EXPECT_EQ(l.phase, Phase::Unjammed);
    EXPECT_TRUE(l.storage_modulus_zero_below_noise);
    EXPECT_EQ(l.storage_modulus_zero, 0.0);  // below-noise values average in as 0

    // One noisy theta out of two makes it fragile, not solid.
    t = {pt(0.80, 0.01, 0, 3e-4), noisy(pt(0.80, 0.01, kHalfPi, 3e-4))};
    EXPECT_EQ(classify(t, paper).front().phase, Phase::Fragile);
}

TEST(ClassifyWithQuality, SolidPointWithNoisyZeroAmplitudeIsShearJammed) {
    const Thresholds paper;
    const std::vector<ModulusPoint> t = {noisy(pt(0.81, 0.001, 0, 5e-4)), pt(0.81, 1.0, 0, 2e-2),
                                         pt(0.81, 1.0, kHalfPi, 2e-2)};
    EXPECT_EQ(find(classify(t, paper), 0.81, 1.0).phase, Phase::ShearJammed);
}

TEST(ClassifyWithQuality, UnconvergedIsPassedOnToTheLabel) {
    std::vector<ModulusPoint> t = {pt(0.84, 0.001, 0, 2e-2), pt(0.84, 0.1, 0, 2e-2)};
    t[1].unconverged = true;
    const auto labels = classify(t);
    EXPECT_FALSE(find(labels, 0.84, 0.001).unconverged);
    EXPECT_TRUE(find(labels, 0.84, 0.1).unconverged);
    t[0].unconverged = true;  // G'0 is unconverged: every label of that phi depends on it
    EXPECT_TRUE(find(classify(t), 0.84, 0.001).unconverged);
}

TEST(ClassifyWithQuality, BelowNoiseLossIsNoThickening) {
    std::vector<ModulusPoint> t = {pt(0.80, 0.1, 0, 0, 0.5), pt(0.80, 1.0, 0, 0, 0.5)};
    t[0].loss_below_noise = true;
    const auto dst = dstStrain(t);
    ASSERT_EQ(dst.size(), 1u);
    EXPECT_EQ(dst[0].gamma_dst, 1.0);
}

TEST(ClassifyWithQuality, PhiThInterpolatesFromZeroAtABelowNoisePoint) {
    // G'(0.80) = 4e-4 is noise: the crossing to G'(0.82) = 2.1e-3 is interpolated from 0.
    const Thresholds th{1e-3, 1e-3};
    const std::vector<ModulusPoint> t = {noisy(pt(0.80, 0.01, 0, 4e-4)), pt(0.82, 0.01, 0, 2.1e-3)};
    const auto curves = thresholdDensity(t, th);
    ASSERT_EQ(curves.size(), 1u);
    ASSERT_TRUE(curves[0].phi_th);
    EXPECT_NEAR(*curves[0].phi_th, 0.80 + 0.02 * (1e-3 / 2.1e-3), 1e-12);
}

}  // namespace
}  // namespace dem
