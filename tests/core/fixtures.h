// Helpers the core tests share: bit-for-bit comparison of states (the determinism promise is
// about bits, not tolerances), the Lees–Edwards minimum image as SPEC.md writes it, and an
// oscillation short enough for a unit test.
#pragma once

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <utility>
#include <vector>

#include "dem/protocols.h"
#include "dem/world.h"

namespace dem::fixtures {

inline uint64_t bits(double v) { return std::bit_cast<uint64_t>(v); }
inline bool sameBits(double a, double b) { return bits(a) == bits(b); }
template <class T>
bool sameBits(const std::vector<T>& a, const std::vector<T>& b) {
    return a.size() == b.size() && (a.empty() || std::memcmp(a.data(), b.data(), a.size() * sizeof(T)) == 0);
}

inline void expectSameBits(const std::vector<double>& a, const std::vector<double>& b, const char* what) {
    ASSERT_EQ(a.size(), b.size()) << what;
    for (std::size_t k = 0; k < a.size(); ++k) EXPECT_EQ(bits(a[k]), bits(b[k])) << what << "[" << k << "]";
}

// Every field of the two states, bit for bit (-0.0 differs from 0.0, NaNs by their payload).
inline void expectSameState(const WorldState& a, const WorldState& b) {
    EXPECT_EQ(bits(a.contact.kn), bits(b.contact.kn));
    EXPECT_EQ(bits(a.contact.kt), bits(b.contact.kt));
    EXPECT_EQ(bits(a.contact.zeta_n), bits(b.contact.zeta_n));
    EXPECT_EQ(bits(a.contact.zeta_t), bits(b.contact.zeta_t));
    EXPECT_EQ(bits(a.contact.mu), bits(b.contact.mu));
    EXPECT_EQ(bits(a.engine.dt), bits(b.engine.dt));
    EXPECT_EQ(bits(a.engine.skin), bits(b.engine.skin));
    EXPECT_EQ(bits(a.engine.max_overlap_fraction), bits(b.engine.max_overlap_fraction));
    EXPECT_EQ(a.engine.threads, b.engine.threads);
    EXPECT_EQ(bits(a.L), bits(b.L));
    EXPECT_EQ(bits(a.time), bits(b.time));
    EXPECT_EQ(a.step, b.step);
    EXPECT_EQ(bits(a.shear.gamma0), bits(b.shear.gamma0));
    EXPECT_EQ(bits(a.shear.omega), bits(b.shear.omega));
    EXPECT_EQ(bits(a.shear.theta), bits(b.shear.theta));
    EXPECT_EQ(bits(a.shear.t_origin), bits(b.shear.t_origin));
    EXPECT_EQ(bits(a.shear.base), bits(b.shear.base));
    EXPECT_EQ(a.particles.id, b.particles.id);
    expectSameBits(a.particles.x, b.particles.x, "x");
    expectSameBits(a.particles.y, b.particles.y, "y");
    expectSameBits(a.particles.cx, b.particles.cx, "cx");
    expectSameBits(a.particles.cy, b.particles.cy, "cy");
    expectSameBits(a.particles.w, b.particles.w, "w");
    expectSameBits(a.particles.d, b.particles.d, "d");
    expectSameBits(a.particles.m, b.particles.m, "m");
    expectSameBits(a.x_ref, b.x_ref, "x_ref");
    expectSameBits(a.y_ref, b.y_ref, "y_ref");
    EXPECT_EQ(bits(a.strain_ref), bits(b.strain_ref));
    ASSERT_EQ(a.pairs.size(), b.pairs.size());
    for (std::size_t k = 0; k < a.pairs.size(); ++k) {
        EXPECT_EQ(a.pairs[k].i, b.pairs[k].i);
        EXPECT_EQ(a.pairs[k].j, b.pairs[k].j);
        EXPECT_EQ(a.pairs[k].kx, b.pairs[k].kx);
        EXPECT_EQ(a.pairs[k].ky, b.pairs[k].ky);
        EXPECT_EQ(bits(a.pairs[k].ut), bits(b.pairs[k].ut)) << "pair " << k;
    }
}

// SPEC's minimum image under Lees–Edwards at strain gamma (MODEL.md §5): wrap y, shift x by the
// image's offset, wrap x.
inline std::pair<double, double> minImage(double dx, double dy, double L, double gamma) {
    const double k = std::nearbyint(dy / L);
    dy -= k * L;
    dx -= k * gamma * L;
    dx -= L * std::nearbyint(dx / L);
    return {dx, dy};
}

// Two initial and two probe cycles at omega = 0.05 (about 2500 steps each at dt = 0.05): short
// enough for a unit test, long enough to measure a modulus.
inline OscillationSpec quickOscillation(int samples_per_cycle) {
    return {.gamma0_initial = 1e-2, .gamma0_probe = 1e-3, .omega = 0.05, .theta = 0.4, .cycles_initial = 2,
            .cycles_probe = 2, .samples_per_cycle = samples_per_cycle};
}

}  // namespace dem::fixtures
