// Plain descriptions of a simulation: what the user asks for, before any state exists.
// A World is built from these; nothing here allocates per-particle data.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

namespace dem {

// Contact law parameters, in units of d0 = m0 = kn = 1 (docs/MODEL.md §1).
struct ContactParams {
    double kn = 1.0;      // normal spring
    double kt = 0.2;      // tangential spring, kt = 0.2 kn (paper App. A)
    double zeta_n = 1.0;  // normal dashpot, sqrt(m0 kn)
    double zeta_t = 1.0;  // tangential dashpot
    double mu = 1.0;      // Coulomb friction on the elastic normal force
};

// Numerical parameters of the integrator and the neighbor list.
struct EngineParams {
    double dt = 0.05;                   // leapfrog step (paper: 0.05 t0)
    double skin = 0.1;                  // Verlet skin in units of d0 (docs/MODEL.md §5)
    double max_overlap_fraction = 0.2;  // |u_n| / d_ij beyond which the run is declared runaway
    int threads = 1;                    // worker threads in the step loop (results do not depend on it)
    // Spin kick with the tangential dashpot's self-damping at the new spin (docs/MODEL.md §4):
    // stable at dt = 0.05 where the plain explicit kick is not (dense small-disk regions).
    bool implicit_spin_damping = true;
};

// One bad field of a user request: which field, what it held, what is allowed.
struct FieldError {
    std::string field;
    std::string value;
    std::string allowed;
    std::string message() const { return field + " = " + value + " is out of range: allowed " + allowed; }
};

std::vector<FieldError> validate(const ContactParams& p);
std::vector<FieldError> validate(const EngineParams& p);

// Joins the messages of a list of errors with "; " (empty string when there are none).
std::string describe(const std::vector<FieldError>& errors);

}  // namespace dem
