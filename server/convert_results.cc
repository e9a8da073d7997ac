// Results as shearjam.v1 messages: a result's quality, contact forces, phase labels, transition
// points, seed ensembles and their phase diagrams (core -> proto). Part of the one conversion
// place (convert.h); the specs, their validation and the run-time types are in convert.cc.
#include "convert.h"

namespace shearjam {

void toProto(const dem::ModulusQuality& q, v1::ModulusQuality* out) {
    if (q.drift_storage) out->set_drift_storage(*q.drift_storage);
    if (q.drift_loss) out->set_drift_loss(*q.drift_loss);
    out->set_noise_floor(q.noise_floor);
    out->set_pressure_noise_floor(q.pressure_noise_floor);
    out->set_storage_below_noise(q.storage_below_noise);
    out->set_loss_below_noise(q.loss_below_noise);
    out->set_pressure_below_noise(q.pressure_below_noise);
    out->set_unconverged(q.unconverged);
}

void toProto(const dem::ContactForce& f, v1::ContactForce* out) {
    out->set_id_i(f.id_i);
    out->set_id_j(f.id_j);
    out->set_nx(f.nx);
    out->set_ny(f.ny);
    out->set_r(f.r);
    out->set_fn(f.fn);
    out->set_ft(f.ft);
}

v1::Phase toProto(dem::Phase p) {
    switch (p) {
        case dem::Phase::Jammed: return v1::PHASE_JAMMED;
        case dem::Phase::ShearJammed: return v1::PHASE_SHEAR_JAMMED;
        case dem::Phase::Fragile: return v1::PHASE_FRAGILE;
        case dem::Phase::Unjammed: return v1::PHASE_UNJAMMED;
    }
    return v1::PHASE_UNSPECIFIED;
}

void toProto(const dem::PhaseLabel& l, v1::PhaseLabel* out) {
    out->set_phi(l.phi);
    out->set_gamma0_initial(l.gamma0_initial);
    out->set_phase(toProto(l.phase));
    out->set_name(dem::phaseName(l.phase));
    out->set_storage_modulus_zero(l.storage_modulus_zero);
    out->set_storage_modulus_zero_below_noise(l.storage_modulus_zero_below_noise);
    out->set_unconverged(l.unconverged);
}

void toProto(const dem::DstPoint& d, v1::DstPoint* out) {
    out->set_phi(d.phi);
    out->set_theta(d.theta);
    if (d.gamma_dst) out->set_gamma_dst(*d.gamma_dst);
}

void toProto(const dem::ThresholdPoint& t, v1::ThresholdPoint* out) {
    out->set_gamma0_initial(t.gamma0_initial);
    out->set_theta(t.theta);
    if (t.phi_th) out->set_phi_th(*t.phi_th);
}

void toProto(const dem::Estimate& e, v1::Estimate* out) {
    if (e.count > 0) out->set_mean(e.mean);
    if (e.standard_error) out->set_standard_error(*e.standard_error);
    out->set_count(static_cast<uint32_t>(e.count));
}

void toProto(const dem::EnsemblePoint& p, v1::EnsembleRow* out) {
    out->set_phi(p.phi);
    out->set_gamma0_initial(p.gamma0_initial);
    out->set_theta(p.theta);
    for (uint64_t s : p.seeds) out->add_seeds(s);
    toProto(p.storage_modulus, out->mutable_storage_modulus());
    toProto(p.loss_modulus, out->mutable_loss_modulus());
    toProto(p.viscosity, out->mutable_viscosity());
    toProto(p.stress_anisotropy, out->mutable_stress_anisotropy());
    toProto(p.fabric_anisotropy, out->mutable_fabric_anisotropy());
    toProto(p.z, out->mutable_z());
    toProto(p.pressure, out->mutable_pressure());
    out->set_storage_below_noise(static_cast<uint32_t>(p.storage_below_noise));
    out->set_loss_below_noise(static_cast<uint32_t>(p.loss_below_noise));
    out->set_pressure_below_noise(static_cast<uint32_t>(p.pressure_below_noise));
    out->set_unconverged(static_cast<uint32_t>(p.unconverged));
    out->set_noise_floor(p.noise_floor);
}

void toProto(const dem::Uncertain& u, v1::Uncertain* out) {
    if (u.value) out->set_value(*u.value);
    if (u.seed_error) out->set_seed_error(*u.seed_error);
    out->set_grid_error(u.grid_error);
    out->set_error(u.error);
    out->set_count(static_cast<uint32_t>(u.count));
    out->set_seeds(static_cast<uint32_t>(u.seeds));
}

void toProto(const dem::PhaseCell& c, v1::PhaseCell* out) {
    out->set_phi(c.phi);
    out->set_gamma0_initial(c.gamma0_initial);
    out->set_jammed(static_cast<uint32_t>(c.counts[static_cast<int>(dem::Phase::Jammed)]));
    out->set_shear_jammed(static_cast<uint32_t>(c.counts[static_cast<int>(dem::Phase::ShearJammed)]));
    out->set_fragile(static_cast<uint32_t>(c.counts[static_cast<int>(dem::Phase::Fragile)]));
    out->set_unjammed(static_cast<uint32_t>(c.counts[static_cast<int>(dem::Phase::Unjammed)]));
    out->set_seeds(static_cast<uint32_t>(c.seeds));
    out->set_most(toProto(c.most));
    out->set_text(std::string(dem::phaseName(c.most)) + " " + std::to_string(c.counts[static_cast<int>(c.most)]) + "/" +
                  std::to_string(c.seeds));
    toProto(c.storage_modulus_zero, out->mutable_storage_modulus_zero());
    out->set_unconverged(c.unconverged);
}

void toProto(const dem::EnsembleThreshold& t, v1::ThresholdEstimate* out) {
    out->set_gamma0_initial(t.gamma0_initial);
    out->set_theta(t.theta);
    toProto(t.phi_th, out->mutable_phi_th());
}

void toProto(const dem::EnsembleDst& d, v1::DstEstimate* out) {
    out->set_phi(d.phi);
    out->set_theta(d.theta);
    toProto(d.gamma_dst, out->mutable_gamma_dst());
}

void toProto(const dem::EnsemblePhaseDiagram& d, v1::GetPhaseDiagramResponse* out) {
    for (uint64_t s : d.seeds) out->add_seeds(s);
    for (double t : d.thetas) out->add_thetas(t);
    for (const auto& c : d.cells) toProto(c, out->add_cells());
    for (const auto& t : d.thresholds) toProto(t, out->add_threshold_estimates());
    for (const auto& g : d.dst) toProto(g, out->add_dst_estimates());
    toProto(d.phi_iso, out->mutable_phi_iso());
    toProto(d.phi_sj, out->mutable_phi_sj());
    out->set_sj_gamma0_initial(d.sj_gamma0_initial);
    out->set_sj_theta(d.sj_theta);
}

}  // namespace shearjam
