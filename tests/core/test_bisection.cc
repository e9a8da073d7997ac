// Bisection for phi_th and gamma_DST (docs/MODEL.md §11) against synthetic transitions: where it
// converges, which probes it asks for, how many it saves over a grid, and a bracket that misses.
#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>

#include "dem/bisection.h"

namespace dem {
namespace {

// G'(phi): 0 below phi_j, rising linearly above it (a jamming transition).
std::optional<BisectProbeResult> storage(double phi, double phi_j, std::set<double>* asked) {
    if (asked) asked->insert(phi);
    BisectProbeResult r;
    r.value = phi > phi_j ? 0.5 * (phi - phi_j) : 0.0;
    r.below_noise = r.value == 0;
    r.above = !r.below_noise && r.value > 1e-4;
    return r;
}

// phi_th over [lo, hi] with probes on the compression grid 0.75 + k dphi.
BisectPlan phiThPlan(double lo, double hi, double resolution, double dphi) {
    BisectPlan plan;
    plan.kind = BisectKind::PhiThreshold;
    plan.lo = lo;
    plan.hi = hi;
    plan.resolution = resolution;
    plan.phi_initial = 0.75;
    plan.dphi = dphi;
    return plan;
}

TEST(Bisection, FindsPhiThOnTheCompressionGridAndSavesPointsOverAGrid) {
    const BisectPlan plan = phiThPlan(0.80, 0.86, 1e-3, 1e-4);
    std::set<double> asked;
    const double phi_j = 0.8312;
    const auto b = bisect(plan, [&](double x) { return storage(x, phi_j, &asked); });
    ASSERT_TRUE(b.done);
    EXPECT_TRUE(b.not_straddled.empty());
    EXPECT_LE(b.hi - b.lo, 1e-3 + 1e-12);
    // The estimate interpolates G' to G_th inside the final bracket: phi_j + 2e-4.
    ASSERT_TRUE(b.value);
    EXPECT_GE(*b.value, b.lo);
    EXPECT_LE(*b.value, b.hi);
    EXPECT_NEAR(*b.value, phi_j + 2e-4, 1e-3);
    EXPECT_NEAR(b.error, (b.hi - b.lo) / std::sqrt(12.0), 1e-15);
    // A grid at 1e-3 over [0.80, 0.86] has 61 points; bisection: 2 ends + ceil(log2(60)) = 8.
    EXPECT_EQ(b.grid_points, 61);
    EXPECT_EQ(b.used.size(), 8u);
    EXPECT_EQ(asked.size(), 8u);
    // Every probe lies on phi_initial + k dphi.
    for (double x : asked) EXPECT_NEAR(std::remainder(x - 0.75, 1e-4), 0.0, 1e-12) << x;
}

TEST(Bisection, AsksForMissingProbesAndResumesWhereItStopped) {
    const BisectPlan plan = phiThPlan(0.80, 0.84, 5e-3, 1e-3);
    std::map<double, BisectProbeResult> known;
    int steps = 0;
    BisectOutcome b;
    do {
        b = bisect(plan, [&](double x) -> std::optional<BisectProbeResult> {
            auto it = known.find(x);
            if (it == known.end()) return std::nullopt;
            return it->second;
        });
        for (double x : b.wanted) known[x] = *storage(x, 0.8231, nullptr);
        ++steps;
    } while (!b.done && steps < 20);
    ASSERT_TRUE(b.done);
    EXPECT_LT(b.lo, 0.8231 + 1e-9);
    EXPECT_GE(b.hi, 0.8231);
    // The first step wants both ends at once, then one midpoint per step.
    EXPECT_EQ(static_cast<std::size_t>(steps), b.used.size());
}

TEST(Bisection, ABracketThatDoesNotStraddleSaysWhich) {
    const BisectPlan plan = phiThPlan(0.84, 0.86, 1e-3, 1e-4);
    const auto b = bisect(plan, [&](double x) { return storage(x, 0.83, nullptr); });
    EXPECT_FALSE(b.done);
    EXPECT_NE(b.not_straddled.find("lo = 0.84"), std::string::npos) << b.not_straddled;
}

TEST(Bisection, GammaDstInLogAmplitude) {
    BisectPlan plan;
    plan.kind = BisectKind::GammaDst;
    plan.lo = 0.01;
    plan.hi = 1.0;
    plan.resolution = 0.01;
    const double g_dst = 0.137;
    const auto b = bisect(plan, [&](double g) {
        BisectProbeResult r;
        r.value = g >= g_dst ? 1.0 : 1e-4;
        r.above = r.value > 1e-3;
        return std::optional<BisectProbeResult>(r);
    });
    ASSERT_TRUE(b.done);
    EXPECT_LE(std::log10(b.hi / b.lo), 0.01 + 1e-12);
    EXPECT_GE(*b.value, g_dst);
    EXPECT_LT(*b.value / g_dst, std::pow(10.0, 0.01) + 1e-12);
    EXPECT_EQ(b.grid_points, 201);  // log10(100) / 0.01 + 1
    EXPECT_LE(b.used.size(), 2u + 8u);  // ceil(log2(200)) = 8 midpoints
}

}  // namespace
}  // namespace dem
