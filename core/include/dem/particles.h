// Particle storage: structure of arrays, hot data only. Ids are stable across re-sorting;
// storage indices are not (anything persistent refers to ids).
#pragma once

#include <cstddef>
#include <cstdint>
#include <vector>

namespace dem {

struct Particles {
    std::vector<uint32_t> id;
    std::vector<double> x, y;    // laboratory positions (not wrapped between neighbor rebuilds)
    std::vector<double> cx, cy;  // peculiar velocities (SLLOD), docs/MODEL.md §3
    std::vector<double> w;       // angular velocities
    std::vector<double> d;       // diameters
    std::vector<double> m;       // masses, m = m0 (d/d0)^2 (equal areal density)

    std::size_t size() const { return x.size(); }
    void resize(std::size_t n);
    // Moves particle `from` to slot `to` of `out` (used by spatial re-sorting).
    void copyTo(std::size_t from, Particles& out, std::size_t to) const;
};

// Moment of inertia of a uniform disk, I = m d^2 / 8 (docs/MODEL.md §1).
inline double diskInertia(double m, double d) { return m * d * d / 8.0; }

// Half of the disks of diameter d0 = 1, half of 1/1.4, masses ∝ d^2 (docs/MODEL.md §1).
// Large disks take ids 0..n/2-1 (for odd n the extra one is large).
Particles makeBidisperse(std::size_t n);

// Sum of disk areas, pi d^2 / 4 each.
double totalDiskArea(const Particles& p);
// The same sum for makeBidisperse(n), in closed form (no allocation: validation uses it).
double bidisperseArea(std::size_t n);

// Side of the square box that gives area fraction phi.
double boxSideForPhi(const Particles& p, double phi);

// Places all disks uniformly at random in [0, L)^2 (overlaps allowed) with zero velocities.
// The generator is splitmix64, defined in the source, so the
// same seed gives the same packing on every platform and standard library.
void placeUniformly(Particles& p, double L, uint64_t seed);

}  // namespace dem
