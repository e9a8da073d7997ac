// The paper's protocols on top of World: preparation by slow compression, oscillatory shear
// with a probe, the moduli, and the phase classification (docs/MODEL.md §7–9).
// Pure library code: callbacks report progress and samples; nothing here does I/O.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "dem/config.h"
#include "dem/world.h"

namespace dem {

struct Progress {
    double fraction = 0;          // of the whole run, in [0, 1]
    int cycle = 0;                // current cycle (oscillation), or compression increment
    int cycles_total = 0;
    double steps_per_second = 0;  // measured over the last report interval
    double eta_seconds = 0;       // estimated remaining wall time
    uint64_t step = 0;
};

// Cooperative stop: checked often enough (every ~1000 steps) that a cancel lands within a second.
using StopToken = std::function<bool()>;

// ---------- Preparation (MODEL.md §7) ----------

struct PreparationSpec {
    std::size_t n = 4000;
    uint64_t seed = 1;
    double phi_initial = 0.75;
    double dphi = 1e-4;
    // Mechanical equilibrium after every placement and compression (MODEL.md §7): a relaxation
    // ends at the first test where T < T_th AND the largest net force and torque on a non-rattler
    // are below force_balance_tolerance times the mean contact force (World::forceBalance()).
    double temperature_threshold = 1e-8;    // T_th
    double force_balance_tolerance = 1e-4;  // measured in docs/VALIDATION.md, "Relaxation"
    std::vector<double> phi_targets;        // sorted ascending on use; each >= phi_initial
    uint64_t max_relax_steps = 20'000'000;  // per increment; exceeded -> error
    int check_interval = 10;                // steps between two equilibrium tests
    // Remove the random placement's overlaps by FIRE energy minimisation before the first
    // relaxation (MODEL.md §7 step 1): the states at phi >= 0.78 are unchanged (VALIDATION.md).
    bool minimize_placement = true;
    ContactParams contact;
    EngineParams engine;
};
std::vector<FieldError> validate(const PreparationSpec& spec);

// How a relaxation ended, and what the relaxations up to it cost (MODEL.md §7).
struct RelaxationRecord {
    uint64_t steps = 0;        // this increment's relaxation
    uint64_t steps_total = 0;  // all relaxations since the placement, this one included
    uint64_t steps_max = 0;    // the longest single relaxation since the placement
    double temperature = 0;    // T when it ended
    double force_residual = 0; // ForceBalance::residual() when it ended
};

struct CompressionIncrement {
    double phi = 0, pressure = 0, z = 0;
    uint64_t relax_steps = 0;  // == relaxation.steps
    RelaxationRecord relaxation;
};

// Resumable position of a compression: the world plus which targets are done.
struct PreparationCheckpoint {
    WorldState world;
    std::size_t increments_done = 0;   // increments of dphi applied so far
    std::size_t targets_emitted = 0;   // phi_targets (sorted) already emitted
    bool relaxed = false;              // the current increment's relaxation has finished
    uint64_t relax_steps_done = 0;     // steps of the current increment's relaxation so far
    uint64_t relax_steps_total = 0;    // steps of all finished relaxations
    uint64_t relax_steps_max = 0;      // the longest finished relaxation
};

struct PreparationCallbacks {
    std::function<void(const CompressionIncrement&)> on_increment;
    // Once per target, with the target as requested; the state is the relaxed one at the first
    // increment phi_initial + k dphi that reaches it (within 1e-12).
    // on_increment of the increment that reached it comes just before (its RelaxationRecord is
    // the state's), except when two targets fall on the same increment.
    std::function<void(double phi, const WorldState& state)> on_prepared;
    std::function<void(const PreparationCheckpoint&)> on_checkpoint;      // after each emitted target
    std::function<void(const Progress&)> on_progress;
    StopToken stop;
};

enum class RunStatus { Finished, Stopped };

// Moves the disks of a periodic L x L box (no shear) to a nearby configuration without overlaps by
// FIRE minimisation of the harmonic overlap energy (MODEL.md §7 step 1). Velocities are left
// alone. Ends when no pair overlaps, when the largest net force falls below 1e-12 (a packing
// above jamming has no overlap-free configuration), or after max_iterations. Returns the
// iterations used. Deterministic: the same input gives the same output, bit for bit.
std::size_t removeOverlaps(Particles& p, double L, std::size_t max_iterations = 1'000'000);

// The checkpoint a compression under `spec` saves right after it emits its state at target
// `phi` (MODEL.md §7, "Extending a preparation"): `state` and `relaxation` as that emission gave
// them (the prepared state and its record), no target of `spec` emitted yet. The compression's
// path does not depend on its targets (only where it stops does), so prepare(spec, ...) from
// this checkpoint emits every target of `spec` (all beyond `phi`'s increment) bit for bit as a
// compression from the placement would. The caller vouches that `state` came from a compression
// with the same parameters as `spec` but phi_targets (same n, seed, phi_initial, dphi, contact,
// engine, relaxation criterion). Throws std::invalid_argument when phi's increment is not before
// that of spec's first target, the state's size differs from spec.n, or `relaxation` is empty (a state
// stored before relaxation records existed cannot continue the records).
PreparationCheckpoint checkpointAfterTarget(const PreparationSpec& spec, double phi, const WorldState& state,
                                            const RelaxationRecord& relaxation);

// Runs (or resumes) a compression. Returns Stopped when stop() turned true; `checkpoint`
// then holds where to resume. Throws SimulationError on numerical failure and
// std::runtime_error when a relaxation exceeds max_relax_steps.
RunStatus prepare(const PreparationSpec& spec, const PreparationCallbacks& callbacks,
                  PreparationCheckpoint* checkpoint /* in: resume point if non-empty; out */);

// ---------- Oscillation (MODEL.md §8) ----------

struct OscillationSpec {
    double gamma0_initial = 0.1;  // gamma0_I
    double gamma0_probe = 1e-4;   // gamma0_F
    double omega = 1e-4;
    double theta = 0.0;
    int cycles_initial = 10;      // Nc_I (0 allowed: G'0 measurement)
    int cycles_probe = 10;        // Nc_F (>= 1)
    int samples_per_cycle = 256;  // loop samples delivered per cycle (0: none)
    // Quality (MODEL.md §8, "Quality of a modulus"): a modulus above its noise floor whose last
    // two probe cycles differ by more than this fraction is `unconverged`.
    double drift_tolerance = 0.05;
    // Optional extension: while the result is unconverged after cycles_probe probe cycles, run
    // one more probe cycle, up to this many in all (0, or <= cycles_probe: never extend).
    int max_cycles_probe = 0;
};
std::vector<FieldError> validate(const OscillationSpec& spec);

struct LoopSample {
    uint64_t seq = 0;  // 0, 1, 2, ... over the whole run; gap-free
    int cycle = 0;     // 0-based over initial then probe cycles
    double t = 0, gamma = 0, shear_stress = 0, pressure = 0;
};

struct CycleModuli {
    int cycle = 0;
    bool probe = false;
    double gamma0 = 0;
    double storage_modulus = 0;  // G' of this cycle
    double loss_modulus = 0;     // G''
    double viscosity = 0;        // eta = G''/omega
    // Probe noise of this cycle (MODEL.md §8, "Quality of a modulus"): the RMS of the six
    // Fourier coefficients of sigma_xy at 2, 3 and 4 omega, normalised like G' and G'', which a
    // linear response leaves at zero, after removing a linear trend (a drift is not noise); and
    // the mean and the RMS spread about its linear trend of the pressure over the cycle.
    double noise = 0;
    double pressure_mean = 0, pressure_spread = 0;
};

// How far a result can be trusted (MODEL.md §8, "Quality of a modulus").
struct ModulusQuality {
    // |G_last - G_previous| / |G_last| over the last two probe cycles; unset with one probe cycle.
    std::optional<double> drift_storage, drift_loss;
    // The |G| that probe noise alone stays below: 3 x the RMS noise of the last probe cycle.
    double noise_floor = 0;
    // The pressure that its own fluctuations stay below: 3 x its spread over the last probe cycle.
    double pressure_noise_floor = 0;
    bool storage_below_noise = false;   // G' < noise_floor: counts as below G_th
    bool loss_below_noise = false;      // G'' < noise_floor: eta counts as below eta_th
    bool pressure_below_noise = false;  // after-switch P < pressure_noise_floor: tau/P is unset
    bool unconverged = false;           // a modulus above its floor drifted more than drift_tolerance
};

struct OscillationResult {
    double storage_modulus = 0, loss_modulus = 0, viscosity = 0;  // from the last probe cycle
    Measurements after_switch;  // tau/P, R1-R2, Z right after the amplitude is reduced
    std::vector<CycleModuli> cycles;
    uint64_t steps = 0;
    double dt = 0;  // the step actually used (a whole number of steps per cycle)
    ModulusQuality quality;  // set when the run finishes (assessQuality)
};

// The quality of a result from its probe cycles and after-switch pressure (MODEL.md §8).
ModulusQuality assessQuality(const OscillationResult& result, double drift_tolerance);

// Where an oscillation stands: enough to continue bit for bit.
struct OscillationCheckpoint {
    WorldState world;
    uint64_t step_in_run = 0;
    double acc_cos = 0, acc_sin = 0;  // running trapezoid sums of the current cycle
    double sigma_prev = 0;            // stress at the previous step (trapezoid)
    // Running sums of the current cycle for its noise (MODEL.md §8, "Quality of a modulus"),
    // over its steps k so far, with u = k/S - 1/2 and the phase p: sigma, u sigma, sigma cos p,
    // sigma sin p, sigma cos(m p) for m = 2, 3, 4, sigma sin(m p) for m = 2, 3, 4; then the
    // pressure at the cycle's first step P_0, and the sums of P - P_0, (P - P_0)^2, u (P - P_0).
    static constexpr int kNoiseSums = 14;
    double noise_sums[kNoiseSums] = {};
    uint64_t next_seq = 0;
    OscillationResult partial;
};

struct OscillationCallbacks {
    std::function<void(const LoopSample&)> on_sample;
    std::function<void(const CycleModuli&)> on_cycle;
    std::function<void(const OscillationCheckpoint&)> on_checkpoint;  // at cycle boundaries
    std::function<void(const Progress&)> on_progress;
    StopToken stop;
    int checkpoint_every_cycles = 1;  // 0: never
};

class OscillationRun {
public:
    // Starts from a prepared state at gamma = 0.
    OscillationRun(const OscillationSpec& spec, const WorldState& prepared, int threads = 1);
    // Continues from a checkpoint of a run with the same spec.
    OscillationRun(const OscillationSpec& spec, const OscillationCheckpoint& checkpoint, int threads = 1);
    ~OscillationRun();

    RunStatus run(const OscillationCallbacks& callbacks);
    OscillationCheckpoint checkpoint() const;
    bool done() const;
    const OscillationResult& result() const;
    const World& world() const;

private:
    struct Impl;
    std::unique_ptr<Impl> m_impl;
};

// ---------- Classification (MODEL.md §9) ----------

enum class Phase { Jammed, ShearJammed, Fragile, Unjammed };
const char* phaseName(Phase p);  // "J", "SJ", "F", "UJ"

struct Thresholds {
    double storage_modulus = 1e-4;  // G_th
    double viscosity = 1e-3;        // eta_th
};

struct ModulusPoint {
    double phi = 0, gamma0_initial = 0, theta = 0;
    double storage_modulus = 0, viscosity = 0;
    // Quality flags (ModulusQuality): a below-noise G' counts as below G_th (and as 0 where
    // phi_th interpolates), a below-noise G'' as eta below eta_th; unconverged is passed on.
    bool storage_below_noise = false, loss_below_noise = false, unconverged = false;
};

struct PhaseLabel {
    double phi = 0, gamma0_initial = 0;
    Phase phase = Phase::Unjammed;
    double storage_modulus_zero = 0;  // G'0(phi): G' at the smallest gamma0_I for this phi
    bool storage_modulus_zero_below_noise = false;  // every G' averaged into G'0 was below its noise floor
    bool unconverged = false;  // some point of this (phi, gamma0_I), or of G'0, was unconverged
};

// One label per (phi, gamma0_I) present in the table (exact matches group).
std::vector<PhaseLabel> classify(const std::vector<ModulusPoint>& points, const Thresholds& th = {});

// gamma_DST(theta) per phi: the smallest gamma0_I whose eta exceeds eta_th (nullopt if none).
struct DstPoint { double phi = 0, theta = 0; std::optional<double> gamma_dst; };
std::vector<DstPoint> dstStrain(const std::vector<ModulusPoint>& points, const Thresholds& th = {});

// phi_th(gamma0_I, theta): linear interpolation in phi of where G' crosses G_th (first upward
// crossing in increasing phi); nullopt if no crossing in the table.
struct ThresholdPoint { double gamma0_initial = 0, theta = 0; std::optional<double> phi_th; };
std::vector<ThresholdPoint> thresholdDensity(const std::vector<ModulusPoint>& points, const Thresholds& th = {});

// phi_iso = lim_{gamma0_I -> 0} phi_th (the table's smallest gamma0_I, averaged over the thetas that
// cross there) and phi_SJ = phi_th(gamma0_sj, theta_sj), paper: gamma0_I = 4, theta = 0 (MODEL.md §9).
struct CharacteristicDensities { std::optional<double> phi_iso, phi_sj; };
CharacteristicDensities characteristicDensities(const std::vector<ModulusPoint>& points, const Thresholds& th = {},
                                                double gamma0_sj = 4.0, double theta_sj = 0.0);

}  // namespace dem
