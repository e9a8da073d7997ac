// Run-time types between core and shearjam.v1: contact and engine parameters echoed back,
// relaxation records, progress, loop samples and cycle moduli (both ways, for the Slurm worker's
// reports). Part of the one conversion place (convert.h); the specs and their validation are in
// convert.cc.
#include "convert.h"

namespace shearjam {

void toProto(const dem::ContactParams& c, v1::ContactParams* out) {
    out->set_kn(c.kn);
    out->set_kt(c.kt);
    out->set_zeta_n(c.zeta_n);
    out->set_zeta_t(c.zeta_t);
    out->set_mu(c.mu);
}

void toProto(const dem::RelaxationRecord& r, v1::RelaxationRecord* out) {
    out->set_steps(r.steps);
    out->set_steps_total(r.steps_total);
    out->set_steps_max(r.steps_max);
    out->set_temperature(r.temperature);
    out->set_force_residual(r.force_residual);
}

dem::RelaxationRecord toCore(const v1::RelaxationRecord& r) {
    return dem::RelaxationRecord{r.steps(), r.steps_total(), r.steps_max(), r.temperature(), r.force_residual()};
}

void toProto(const dem::RelaxationRecord& r, v1::WorkerStateRequest* out) {
    out->set_relax_steps(r.steps);
    out->set_relax_steps_total(r.steps_total);
    out->set_relax_steps_max(r.steps_max);
    out->set_relax_temperature(r.temperature);
    out->set_relax_force_residual(r.force_residual);
}

dem::RelaxationRecord relaxationOf(const v1::WorkerStateRequest& req) {
    return dem::RelaxationRecord{req.relax_steps(), req.relax_steps_total(), req.relax_steps_max(), req.relax_temperature(),
                                 req.relax_force_residual()};
}

void toProto(const dem::EngineParams& e, v1::EngineParams* out) {
    out->set_dt(e.dt);
    out->set_skin(e.skin);
    out->set_max_overlap_fraction(e.max_overlap_fraction);
    out->set_implicit_spin_damping(e.implicit_spin_damping);
}

void toProto(const dem::Progress& p, v1::Progress* out) {
    out->set_fraction(p.fraction);
    out->set_cycle(p.cycle);
    out->set_cycles_total(p.cycles_total);
    out->set_steps_per_second(p.steps_per_second);
    out->set_eta_seconds(p.eta_seconds);
    out->set_step(p.step);
}

void toProto(const dem::LoopSample& s, v1::LoopSample* out) {
    out->set_seq(s.seq);
    out->set_cycle(s.cycle);
    out->set_t(s.t);
    out->set_gamma(s.gamma);
    out->set_shear_stress(s.shear_stress);
    out->set_pressure(s.pressure);
}

void toProto(const dem::CycleModuli& c, v1::CycleModuli* out) {
    out->set_cycle(c.cycle);
    out->set_probe(c.probe);
    out->set_gamma0(c.gamma0);
    out->set_storage_modulus(c.storage_modulus);
    out->set_loss_modulus(c.loss_modulus);
    out->set_viscosity(c.viscosity);
    out->set_noise(c.noise);
    out->set_pressure_mean(c.pressure_mean);
    out->set_pressure_spread(c.pressure_spread);
}

dem::LoopSample toCore(const v1::LoopSample& w) {
    return dem::LoopSample{w.seq(), w.cycle(), w.t(), w.gamma(), w.shear_stress(), w.pressure()};
}

// An unset noise (a worker of an older build) reads as 0, as it always has.
dem::CycleModuli toCore(const v1::CycleModuli& c) {
    return dem::CycleModuli{c.cycle(),     c.probe(), c.gamma0(),        c.storage_modulus(), c.loss_modulus(),
                            c.viscosity(), c.noise(), c.pressure_mean(), c.pressure_spread()};
}

}  // namespace shearjam
