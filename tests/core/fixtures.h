// Helpers the core tests share: bit-for-bit comparison of states (the determinism promise is
// about bits, not tolerances), the Lees–Edwards minimum image as SPEC.md writes it, and an
// oscillation short enough for a unit test.
#pragma once

#include <gtest/gtest.h>

#include <bit>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <string_view>
#include <utility>
#include <vector>

#include "dem/fnv1a.h"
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

inline uint64_t fnv1a(const void* data, std::size_t n, uint64_t h) {
    return fnv1a64(std::string_view(static_cast<const char*>(data), n), h);
}

// The bits of a state's dynamical variables, for golden hashes. The seed is not FNV's offset
// basis (a digit short): the golden hashes were taken with it.
inline uint64_t stateHash(const WorldState& s) {
    uint64_t h = 1469598103934665603ull;
    const Particles& p = s.particles;
    for (const auto* v : {&p.x, &p.y, &p.cx, &p.cy, &p.w}) h = fnv1a(v->data(), v->size() * sizeof(double), h);
    h = fnv1a(p.id.data(), p.id.size() * sizeof(uint32_t), h);
    for (const auto& q : s.pairs) h = fnv1a(&q.ut, sizeof(double), h);
    return h;
}

// Every field of the two states, bit for bit (-0.0 differs from 0.0, NaNs by their payload).
inline void expectSameState(const WorldState& a, const WorldState& b) {
    for (double ContactParams::*f : {&ContactParams::kn, &ContactParams::kt, &ContactParams::zeta_n,
                                     &ContactParams::zeta_t, &ContactParams::mu})
        EXPECT_EQ(bits(a.contact.*f), bits(b.contact.*f)) << "a contact parameter";
    for (double EngineParams::*f : {&EngineParams::dt, &EngineParams::skin, &EngineParams::max_overlap_fraction})
        EXPECT_EQ(bits(a.engine.*f), bits(b.engine.*f)) << "an engine parameter";
    EXPECT_EQ(a.engine.threads, b.engine.threads);
    EXPECT_EQ(a.engine.implicit_spin_damping, b.engine.implicit_spin_damping);
    EXPECT_EQ(bits(a.L), bits(b.L));
    EXPECT_EQ(bits(a.time), bits(b.time));
    EXPECT_EQ(a.step, b.step);
    for (double Oscillation::*f : {&Oscillation::gamma0, &Oscillation::omega, &Oscillation::theta,
                                   &Oscillation::t_origin, &Oscillation::base})
        EXPECT_EQ(bits(a.shear.*f), bits(b.shear.*f)) << "a shear parameter";
    EXPECT_EQ(a.particles.id, b.particles.id);
    const std::pair<const char*, std::vector<double> Particles::*> columns[] = {
        {"x", &Particles::x}, {"y", &Particles::y}, {"cx", &Particles::cx}, {"cy", &Particles::cy},
        {"w", &Particles::w}, {"d", &Particles::d}, {"m", &Particles::m}};
    for (const auto& [name, column] : columns) expectSameBits(a.particles.*column, b.particles.*column, name);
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
