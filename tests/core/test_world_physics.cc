// Physics of the engine checked against closed-form results (docs/MODEL.md §1–4).
#include <gtest/gtest.h>

#include <cmath>

#include "dem/world.h"

namespace dem {
namespace {

// Two disks of diameters da, db approaching head-on along x with relative speed v (centre of
// mass at rest), optionally with a tangential (y) relative velocity vt.
World makePair(double da, double db, double v, double vt, const ContactParams& cp, double dt) {
    Particles p;
    p.resize(2);
    const double L = 50.0;
    const double gap = 1e-9;
    const double dij = 0.5 * (da + db);
    p.id = {0, 1};
    p.d = {da, db};
    p.m = {da * da, db * db};
    p.x = {20.0, 20.0 + dij + gap};
    p.y = {25.0, 25.0};
    const double M = p.m[0] + p.m[1];
    p.cx = {v * p.m[1] / M, -v * p.m[0] / M};
    p.cy = {vt * p.m[1] / M, -vt * p.m[0] / M};
    p.w = {0.0, 0.0};
    EngineParams ep;
    ep.dt = dt;
    ep.skin = 0.3;
    return World(cp, ep, std::move(p), L);
}

struct CollisionOutcome {
    double restitution;
    double contact_time;
    World world;
};

CollisionOutcome collide(double da, double db, double v, double vt, const ContactParams& cp, double dt,
                         double t_max = 40.0) {
    World w = makePair(da, db, v, vt, cp, dt);
    const double v_before = w.particles().cx[0] - w.particles().cx[1];
    const double dij = 0.5 * (da + db);
    double t_in = -1, t_out = -1;
    while (t_out < 0 && w.time() < t_max) {
        const Particles& p = w.particles();
        const bool touching = std::hypot(p.x[0] - p.x[1], p.y[0] - p.y[1]) < dij;
        if (touching && t_in < 0) t_in = w.time();
        if (!touching && t_in >= 0) t_out = w.time();
        w.step();
    }
    const double v_after = w.particles().cx[0] - w.particles().cx[1];
    return {-v_after / v_before, t_out - t_in, std::move(w)};
}

// Linear spring–dashpot with constant zeta: e = exp(-pi g / w), t_c = pi / w, with
// m_eff = m_i m_j/(m_i+m_j), w0^2 = kn/m_eff, g = zeta_n/(2 m_eff), w = sqrt(w0^2 - g^2) (MODEL.md §1).
struct Analytic {
    double e, tc;
};
Analytic analytic(double da, double db, const ContactParams& cp) {
    const double ma = da * da, mb = db * db;
    const double meff = ma * mb / (ma + mb);
    const double w0sq = cp.kn / meff;
    const double g = cp.zeta_n / (2 * meff);
    const double w = std::sqrt(w0sq - g * g);
    return {std::exp(-M_PI * g / w), M_PI / w};
}

class CollisionPairs : public ::testing::TestWithParam<std::pair<double, double>> {};

TEST_P(CollisionPairs, RestitutionAndContactTimeMatchTheLinearDashpotAtSmallDt) {
    const auto [da, db] = GetParam();
    ContactParams cp;
    cp.mu = 0;
    const Analytic a = analytic(da, db, cp);
    const double dt = 1e-4;
    const CollisionOutcome c = collide(da, db, 1e-3, 0.0, cp, dt, 1.5 * a.tc);
    if (a.e > 1e-6) {
        // The dashpot sees the half-step velocity: an O(dt) lag, 0.3 % of e here.
        EXPECT_NEAR(c.contact_time, a.tc, 10 * dt) << "d = " << da << ", " << db;
        EXPECT_NEAR(c.restitution, a.e, 4e-3 * a.e);
    } else {
        // small–small, nearly critically damped: the rebound (e ~ 3e-10) is below what positions
        // of order 20 resolve, so only the absence of a rebound is checked.
        EXPECT_LT(std::fabs(c.restitution), 1e-6);
    }
}

// At the paper's dt = 0.05 the leapfrog differs from the continuum collision by O(dt) (for the
// strongly damped mixed pair e drops from 5.0e-3 to about 2.0e-3). The engine must reproduce the
// discrete map of MODEL.md §4 exactly: relative overlap u and velocity v obey
//   v <- v + dt (-kn u - zeta_n v) / m_eff,   u <- u + dt v   (v at half steps).
TEST_P(CollisionPairs, PaperTimeStepReproducesTheExactDiscreteLeapfrogCollision) {
    const auto [da, db] = GetParam();
    ContactParams cp;
    cp.mu = 0;
    const double dt = 0.05, v0 = 1e-3;
    const double ma = da * da, mb = db * db, meff = ma * mb / (ma + mb);
    double u = 1e-9, v = -v0;  // gap of makePair, approaching
    int steps_in = -1, steps_out = -1;
    for (int k = 0; k < 100000 && steps_out < 0; ++k) {
        if (u < 0 && steps_in < 0) steps_in = k;
        if (u >= 0 && steps_in >= 0) steps_out = k;
        const double f = u < 0 ? (-cp.kn * u - cp.zeta_n * v) : 0.0;
        v += dt * f / meff;
        u += dt * v;
    }
    const CollisionOutcome c = collide(da, db, v0, 0.0, cp, dt, 60.0);
    const Analytic a = analytic(da, db, cp);
    if (a.e > 1e-6) {
        EXPECT_NEAR(c.contact_time, (steps_out - steps_in) * dt, 1e-9);
        EXPECT_NEAR(c.restitution, v / v0, 1e-6 * std::fabs(v / v0));
    } else {
        EXPECT_LT(std::fabs(c.restitution), 1e-6);
    }
}

INSTANTIATE_TEST_SUITE_P(SizePairs, CollisionPairs,
                         ::testing::Values(std::pair{1.0, 1.0}, std::pair{1.0, 1.0 / 1.4},
                                           std::pair{1.0 / 1.4, 1.0 / 1.4}));

TEST(Collision, RestitutionOfTwoLargeDisksIsExpMinusPi) {
    const Analytic a = analytic(1.0, 1.0, ContactParams{});
    EXPECT_NEAR(a.e, std::exp(-M_PI), 1e-15);
    EXPECT_NEAR(a.tc, M_PI, 1e-14);
}

// Gross sliding throughout the impact: Coulomb's law gives a tangential impulse of mu times the
// normal impulse. Because the cap acts on the elastic force and ∫ zeta du_n/dt dt = 0 over a
// contact that opens and closes at zero overlap, the elastic impulse equals the total one.
TEST(Collision, ObliqueSlidingImpactTransfersMuTimesTheNormalImpulse) {
    ContactParams cp;
    cp.mu = 0.3;
    const double dt = 1e-4;
    World w = makePair(1.0, 1.0, 0.05, 0.2, cp, dt);
    // Impulses integrated in the contact frame, which turns as the disks slide past each other.
    double jn = 0, jt = 0;
    bool touched = false;
    for (int k = 0; k < 200000; ++k) {
        const auto f = w.contactForces();
        if (f.empty() && touched) break;
        if (!f.empty()) {
            touched = true;
            jn += f[0].fn * dt;
            jt += f[0].ft * dt;
        }
        w.step();
    }
    ASSERT_GT(jn, 0);
    EXPECT_NEAR(std::fabs(jt) / jn, cp.mu, 1e-3 * cp.mu);
    // Spins: torque -(d/2) F_t on both disks, same sign, I = m d^2 / 8.
    const Particles& p = w.particles();
    const double I = diskInertia(1.0, 1.0);
    EXPECT_NEAR(p.w[0], p.w[1], 1e-15);
    EXPECT_NEAR(p.w[0], -0.5 * jt / I, 1e-6 * std::fabs(0.5 * jt / I));
}

// Disks on a square lattice of spacing a (no overlaps) with random velocities of size v.
Particles latticeGas(int side, double a, double v, uint64_t seed, double* L) {
    Particles p = makeBidisperse(static_cast<std::size_t>(side * side));
    *L = side * a;
    uint64_t s = seed;
    auto uniform = [&s] {
        s = s * 6364136223846793005ull + 1442695040888963407ull;
        return (s >> 11) * 0x1.0p-53 - 0.5;
    };
    for (std::size_t k = 0; k < p.size(); ++k) {
        p.x[k] = (k % side + 0.5) * a;
        p.y[k] = (k / side + 0.5) * a;
        p.cx[k] = v * uniform();
        p.cy[k] = v * uniform();
    }
    return p;
}

TEST(Conservation, FrictionlessUndampedEnergyIsConserved) {
    double L;
    Particles p = latticeGas(14, 1.2, 0.05, 7, &L);
    ContactParams cp;
    cp.zeta_n = cp.zeta_t = 0;
    cp.mu = 0;
    EngineParams ep;
    ep.dt = 0.005;
    World w(cp, ep, std::move(p), L);
    auto energy = [&] {
        const Measurements m = w.measure();
        return m.kinetic_temperature * 2.0 * static_cast<double>(w.size()) / 2.0 + m.elastic_energy;
    };
    w.step(10);
    const double e0 = energy();
    double worst = 0;
    for (int k = 0; k < 40; ++k) {
        w.step(50);
        worst = std::max(worst, std::fabs(energy() - e0) / e0);
    }
    // Leapfrog with half-step kinetic energy: O(dt) bounded oscillation, no drift.
    EXPECT_LT(worst, 2e-2);
}

TEST(Conservation, MomentumIsConservedToRoundingWithoutShear) {
    double L;
    Particles p = latticeGas(16, 1.05, 0.3, 11, &L);
    double px0 = 0, py0 = 0;
    for (std::size_t k = 0; k < p.size(); ++k) px0 += p.m[k] * p.cx[k], py0 += p.m[k] * p.cy[k];
    World w(ContactParams{}, EngineParams{}, std::move(p), L);
    const double t0 = w.kineticTemperature();
    w.step(500);
    EXPECT_LT(w.kineticTemperature(), 0.9 * t0);  // collisions happened and dissipated
    double px = 0, py = 0;
    const double p0x = px0, p0y = py0;
    const Particles& q = w.particles();
    for (std::size_t k = 0; k < q.size(); ++k) {
        px += q.m[k] * q.cx[k];
        py += q.m[k] * q.cy[k];
    }
    EXPECT_LT(std::fabs(px - p0x), 1e-13 * q.size());
    EXPECT_LT(std::fabs(py - p0y), 1e-13 * q.size());
}

TEST(Shear, ContactFreeAffineFlowStaysAffine) {
    double L;
    Particles p = latticeGas(7, 3.0, 0.0, 5, &L);
    const Particles p0 = p;
    World w(ContactParams{}, EngineParams{}, std::move(p), L);
    Oscillation osc;
    osc.gamma0 = 0.7;
    osc.omega = 0.01;
    osc.theta = 0.3;
    w.setShear(osc);
    ASSERT_TRUE(w.contactForces().empty());
    w.step(1500);
    const double dg = w.strain();
    ASSERT_GT(std::fabs(dg), 0.05);
    const Particles& q = w.particles();
    for (std::size_t k = 0; k < q.size(); ++k) {
        const uint32_t id = q.id[k];
        EXPECT_EQ(q.cx[k], 0.0);
        EXPECT_EQ(q.cy[k], 0.0);
        EXPECT_EQ(q.y[k], p0.y[id]);
        double dx = q.x[k] - (p0.x[id] + dg * p0.y[id]);
        dx -= L * std::nearbyint(dx / L);
        EXPECT_NEAR(dx, 0.0, 1e-10) << "id " << id;
    }
}

}  // namespace
}  // namespace dem
