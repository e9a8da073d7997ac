// The benchmark scene: a dense packing at phi = 0.84, made quickly and deterministically by the
// benchmark itself (no files), shared by bench_shear and export_scene so that our engine and
// LAMMPS run exactly the same configuration.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "dem/protocols.h"
#include "dem/world.h"

namespace bench {

struct SceneInfo {
    std::size_t n = 0;
    std::size_t tiles_per_side = 1;  // the base packing is repeated tiles x tiles
    uint64_t relax_steps = 0;        // steps spent relaxing the base packing
    double temperature = 0;          // kinetic temperature of the base packing at the end
    double pressure = 0;             // of the final (tiled) state, contact part
    double z = 0;                    // coordination number of the final state
    double seconds = 0;              // wall time to make it
};

struct Scene {
    dem::WorldState state;  // mu = 1, default engine parameters, at rest, gamma = 0, valid Verlet list
    SceneInfo info;
};

constexpr double kPhi = 0.84;
constexpr std::size_t kBaseN = 1000;

// Makes the scene for n = kBaseN * k^2 disks (k = 1, 2, 4, ...: 1e3, 4e3, 1.6e4, 6.4e4, 2.56e5,
// 1.024e6). Recipe (docs/BENCHMARKS.md): kBaseN bidisperse disks placed uniformly at random at
// phi = 0.84 (seed), relaxed frictionless (mu = 0) with the paper's dashpots until the kinetic
// temperature drops below 1e-8 or 40,000 steps pass; that periodic packing is repeated k x k
// (it is periodic at gamma = 0, so the copy is force-balanced as well); friction is then switched
// on (mu = 1) with zero tangential history, which leaves it in equilibrium. Throws
// std::invalid_argument if n is not of that form.
Scene makeScene(std::size_t n, uint64_t seed = 1);
bool validSceneSize(std::size_t n);

// The oscillation of the benchmark: gamma0 = 0.01, omega = 0.01, theta = 0, from the scene's clock.
dem::Oscillation benchOscillation(const dem::WorldState& scene);

std::string describe(const SceneInfo& info);

// The dense scene (issue 12): a jammed frictional packing made by the project's own compression,
// dem::prepare with the paper's contact law (mu = 1): N = 4000 disks placed at random at
// phi_I = 0.82 (seed), relaxed to mechanical equilibrium (MODEL.md §7), compressed in steps of
// 0.005 with a relaxation after each, delivered at phi = 0.845 with its tangential histories
// (seed 1: P = 0.0112, Z = 4.01). phi = 0.845, not 0.84: since the preparation relaxes to force
// balance (engine 0.2.0), seed 1 at phi = 0.84 has P = 0.0086, short of issue 12's P >= 1e-2.
// Takes a few seconds; denseScene() keeps it in cache_file (written with dem::encodeState) and
// reads it back on later runs. Throws std::runtime_error if the packing misses P >= 1e-2 or Z >= 3.5.
constexpr std::size_t kDenseN = 4000;
constexpr double kDensePhiInitial = 0.82, kDenseDphi = 0.005, kDensePhi = 0.845;
Scene makeDenseScene(uint64_t seed = 1);
Scene denseScene(const std::string& cache_file, uint64_t seed = 1);
// Default cache file: in the build folder (SHEARJAM_BENCH_CACHE_DIR), named after the seed, phi and
// the engine version, so that an engine whose results changed makes its own scene. A change to
// dem::prepare within one engine version is not seen: delete the file (or the build folder) then.
std::string defaultDenseCache(uint64_t seed);

// The real workload on the dense scene, as a user submits it: OscillationRun with stress every
// step, gamma0_I = gamma0_F = 0.01, omega = 0.01, one initial and one probe cycle, 256 loop samples
// per cycle (25,134 steps of dt = 0.0499975).
dem::OscillationSpec denseOscillation();

}  // namespace bench
