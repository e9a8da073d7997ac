// Ensembles over placement seeds (docs/MODEL.md §10): per-point statistics of results over the
// seeds of a sweep, and the phase diagram of an ensemble with uncertainties that combine the seed
// spread and the resolution of the phi or gamma0_I grid. Pure functions: no state, no I/O.
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <vector>

#include "dem/protocols.h"

namespace dem {

// Mean, standard error of the mean (sample standard deviation / sqrt(count), count >= 2) and count.
struct Estimate {
    double mean = 0;
    std::optional<double> standard_error;  // unset with fewer than two values
    int count = 0;
};
Estimate estimate(const std::vector<double>& values);

// One seed's result at one point of a sweep.
struct SeedResult {
    uint64_t seed = 0;
    ModulusPoint point;  // phi, gamma0_I, theta, G', eta and the quality flags
    double loss_modulus = 0;
    std::optional<double> stress_anisotropy;  // unset when P was below its noise floor
    double fabric_anisotropy = 0, z = 0, pressure = 0;
    bool pressure_below_noise = false;
    double noise_floor = 0;
};

// The seeds' results at one (phi, gamma0_I, theta).
struct EnsemblePoint {
    double phi = 0, gamma0_initial = 0, theta = 0;
    std::vector<uint64_t> seeds;  // ascending
    Estimate storage_modulus, loss_modulus, viscosity, stress_anisotropy, fabric_anisotropy, z, pressure;
    int storage_below_noise = 0, loss_below_noise = 0, pressure_below_noise = 0, unconverged = 0;  // seeds flagged
    double noise_floor = 0;  // the largest floor among the seeds
};
// One entry per (phi, gamma0_I, theta) present (exact matches group), sorted by phi, gamma0_I, theta.
std::vector<EnsemblePoint> aggregate(const std::vector<SeedResult>& results);

// A number with its uncertainty: error = sqrt(seed_error^2 + grid_error^2) (MODEL.md §10).
struct Uncertain {
    std::optional<double> value;           // unset: no seed showed the transition in the grid
    std::optional<double> seed_error;      // standard error over the seeds that showed it (>= 2 of them)
    double grid_error = 0;                 // the grid's resolution at the transition
    double error = 0;
    int count = 0;                         // seeds that showed it
    int seeds = 0;                         // seeds in the ensemble
};

struct PhaseCell {
    double phi = 0, gamma0_initial = 0;
    int counts[4] = {0, 0, 0, 0};  // seeds in J, SJ, F, UJ (indexed by Phase)
    int seeds = 0;
    Phase most = Phase::Unjammed;   // the most frequent phase (ties: the first in J, SJ, F, UJ)
    Estimate storage_modulus_zero;  // G'0(phi) over the seeds, below-noise values as 0 (MODEL.md §9)
    bool unconverged = false;
};
struct EnsembleThreshold { double gamma0_initial = 0, theta = 0; Uncertain phi_th; };
struct EnsembleDst { double phi = 0, theta = 0; Uncertain gamma_dst; };

struct EnsemblePhaseDiagram {
    std::vector<uint64_t> seeds;
    std::vector<double> thetas;  // the phases every cell combines
    std::vector<PhaseCell> cells;
    std::vector<EnsembleThreshold> thresholds;
    std::vector<EnsembleDst> dst;
    Uncertain phi_iso, phi_sj;
    double sj_gamma0_initial = 0, sj_theta = 0;  // where phi_sj was taken
};
// Classifies each seed's table on its own (classify, dstStrain, thresholdDensity) and combines them.
EnsemblePhaseDiagram ensemblePhaseDiagram(const std::map<uint64_t, std::vector<ModulusPoint>>& by_seed,
                                          const Thresholds& th, double sj_gamma0_initial, double sj_theta);

}  // namespace dem
