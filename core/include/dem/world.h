// The running simulation: particles, Lees–Edwards box, contact histories and the step loop.
//
// Units and model: docs/MODEL.md. The step is a kick–drift leapfrog (MODEL.md §4):
//   forces F^n from positions r^n and half-step velocities c^{n-1/2}, w^{n-1/2}
//   c^{n+1/2} = c^{n-1/2} + dt (F^n/m - gdot(t^n - dt/2) c_y^{n-1/2} e_x)
//   r^{n+1}   = r^n + dt c^{n+1/2} + (gamma(t^{n+1}) - gamma(t^n)) y_mid e_x
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "dem/config.h"
#include "dem/particles.h"
#include "dem/shear.h"

namespace dem {

// One entry of the Verlet list. i, j are storage indices; (kx, ky) the periodic image of j
// seen from i: r_ij = r_i - r_j - (kx L + ky offset, ky L) with offset = gamma L (unwrapped).
// ut is the tangential spring history of SPEC/MODEL §2, zero while the pair is apart.
struct NeighborPair {
    uint32_t i = 0, j = 0;
    int32_t kx = 0, ky = 0;
    double ut = 0.0;
};

// Everything needed to continue a run bit for bit: a restored World steps exactly as the
// original would have (same storage order, same Verlet list, same reference positions).
struct WorldState {
    ContactParams contact;
    EngineParams engine;  // engine.threads is not part of the physics and may differ on restore
    double L = 0.0;
    double time = 0.0;
    uint64_t step = 0;
    Oscillation shear;
    Particles particles;
    std::vector<NeighborPair> pairs;
    std::vector<double> x_ref, y_ref;  // positions at the last neighbor rebuild; empty: rebuild first
    double strain_ref = 0.0;           // strain at the last neighbor rebuild
};

struct StressTensor {
    double xx = 0, xy = 0, yx = 0, yy = 0;  // sigma_ab = -(1/L^2) sum r_a F_b (MODEL.md §6)
    double shear() const { return 0.5 * (xy + yx); }
    double pressure() const { return -0.5 * (xx + yy); }
};

struct Measurements {
    StressTensor sigma;
    double shear_stress = 0;  // symmetrized sigma_xy
    double pressure = 0;
    double sigma1 = 0, sigma2 = 0;  // principal stresses, sigma1 >= sigma2
    double tau = 0;                 // (sigma1 - sigma2)/2
    double stress_anisotropy = 0;   // tau / P (0 when P = 0)
    double fabric_xx = 0, fabric_xy = 0, fabric_yy = 0;  // R_ab = (1/N) sum n_a n_b
    double fabric_anisotropy = 0;                         // R1 - R2
    double kinetic_temperature = 0;                       // (1/2N) sum m |c|^2
    std::size_t contacts = 0;
    double z = 0;                 // 2 contacts / N
    std::size_t rattlers = 0;     // disks with too few contacts to be stable, removed recursively (MODEL.md §6)
    double z_nonrattler = 0;      // 2 contacts among non-rattlers / non-rattlers
    double elastic_energy = 0;    // sum kn u_n^2/2 + kt u_t^2/2
    double max_overlap_fraction = 0;
};

// How far a configuration is from mechanical equilibrium (MODEL.md §7): the largest net force and
// the largest net torque (divided by the disk radius, so a force) on a disk that is not a rattler,
// both relative to the mean elastic normal force of the contacts. All zero when no disk is held
// by contacts (a packing below jamming has nothing to balance).
struct ForceBalance {
    double max_force = 0;           // max |sum_j F_ij| / <|f_n|>
    double max_torque = 0;          // max |sum_j F_t,ij| / <|f_n|> (torque / (d_i/2))
    double mean_contact_force = 0;  // <|f_n|> over all contacts, elastic part
    std::size_t contacts = 0;
    std::size_t non_rattlers = 0;
    double residual() const { return max_force > max_torque ? max_force : max_torque; }
};

// One contact as a force-chain snapshot needs it.
struct ContactForce {
    uint32_t id_i = 0, id_j = 0;
    double nx = 0, ny = 0;  // unit normal from j to i
    double r = 0;           // center distance
    double fn = 0, ft = 0;  // normal and tangential force on i
};

// A numerical failure. The run stops; nothing after it is trusted.
class SimulationError : public std::runtime_error {
public:
    enum class Kind { NotFinite, RunawayOverlap, OutranSkin };
    SimulationError(Kind kind, uint64_t step, double time, uint32_t particle_id, double value,
                    const std::string& what)
        : std::runtime_error(what), kind(kind), step(step), time(time), particle_id(particle_id), value(value) {}
    Kind kind;
    uint64_t step;
    double time;
    uint32_t particle_id;
    double value;
};

struct WorldStats {
    uint64_t rebuilds = 0;
    std::size_t pairs = 0;  // current Verlet list length
    uint64_t single_thread_steps = 0;  // steps that engine.threads > 1 ran on one thread (fallback)
};

// Everything a World needs to be well defined: valid parameters, a finite box larger than two
// cutoffs, finite particle data near the box, unique ids, a consistent Verlet list. Decoded or
// imported states must pass this before they are stepped (World's constructors check it).
std::vector<FieldError> validate(const WorldState& state);

class World {
public:
    // L: box side. Particles may overlap; velocities are taken as peculiar velocities.
    // Both constructors throw std::invalid_argument naming the offending field (validate()).
    World(const ContactParams& contact, const EngineParams& engine, Particles particles, double L);
    explicit World(const WorldState& state, int threads = 1);
    ~World();
    World(World&&) noexcept;
    World& operator=(World&&) noexcept;

    WorldState state() const;

    // Imposed strain from now on. gamma must be continuous with the previous schedule for the
    // physics to make sense; the engine only requires that the Verlet list stays valid (it does).
    void setShear(const Oscillation& shear);
    const Oscillation& shear() const;

    // Advances n steps. Throws SimulationError on NaN/Inf, runaway overlap or a particle
    // outrunning the skin, naming step, particle id and the offending value.
    void step(uint64_t n = 1);
    // One step that also returns the contact stress of its force evaluation (time t^n).
    StressTensor stepMeasuringStress();

    // Affine compression/expansion of positions and box: L -> L * factor (at any strain).
    void scaleBox(double factor);

    // Changes the time step (the oscillation protocol fits a whole number of steps per cycle).
    void setTimeStep(double dt);

    double time() const;
    uint64_t stepCount() const;
    double strain() const;      // gamma(t)
    double strainRate() const;  // gdot(t)
    double boxSide() const;
    double areaFraction() const;
    std::size_t size() const;
    const Particles& particles() const;
    const ContactParams& contactParams() const;
    const EngineParams& engineParams() const;
    WorldStats stats() const;

    // With engine.threads > 1 the step loop times the team against one thread now and then and
    // runs on the faster (on a shared machine a busy core makes the team slower than one thread).
    // Off: always the team. Results are the same bits either way; this only affects speed.
    void setAdaptiveThreads(bool on);

    // Measurements of the current configuration (MODEL.md §6). They evaluate the contact law
    // on r^n and c^{n-1/2} without changing any state.
    double kineticTemperature() const;
    Measurements measure() const;
    std::vector<ContactForce> contactForces() const;
    ForceBalance forceBalance() const;

    // Opaque engine state; defined in core/src/world_impl.h for the engine's own sources.
    struct Impl;

private:
    // A World that has not stepped yet has no neighbour list, and measuring must not mutate: the
    // measurements then evaluate this copy, which has built one. Null when the list is current.
    std::unique_ptr<World> listedCopy() const;

    std::unique_ptr<Impl> m_impl;
};

}  // namespace dem
