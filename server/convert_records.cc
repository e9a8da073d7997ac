// The records layer's rows (records.h) as shearjam.v1 messages: part of the one conversion place
// (convert.h), kept apart from the spec conversions and validation in convert.cc.
#include "convert.h"
#include "records.h"

namespace shearjam {

void toProto(const StateRecord& s, const dem::WorldState* w, v1::StateInfo* out) {
    out->set_state_id(s.id);
    out->set_origin(static_cast<v1::StateOrigin>(s.origin));
    out->set_job_id(s.job_id);
    out->set_n(s.n);
    out->set_phi(s.phi);
    out->set_name(s.name);
    if (s.origin == StateOrigin::Prepared) toProto(s.relaxation, out->mutable_relaxation());
    if (w) {
        out->set_box_side(w->L);
        out->set_strain(w->shear.strain(w->time));
        out->set_time(w->time);
        toProto(w->contact, out->mutable_contact());
        toProto(w->engine, out->mutable_engine());
    }
}

void toProto(const StateRecord& s, v1::PreparedStateInfo* out) {
    out->set_state_id(s.id);
    out->set_phi(s.phi);
    out->set_n(s.n);
    out->set_pressure(s.pressure);
    out->set_z(s.z);
    toProto(s.relaxation, out->mutable_relaxation());
}

void toProto(const CycleRecord& r, v1::CycleModuli* out) {
    toProto(r.moduli, out);
    if (!r.has_noise) out->clear_noise();
    if (!r.has_pressure_mean) out->clear_pressure_mean();
    if (!r.has_pressure_spread) out->clear_pressure_spread();
}

void toProto(const ResultRecord& r, v1::ResultRow* row) {
    row->set_job_id(r.job_id);
    row->set_sweep_id(r.sweep_id);
    row->set_n(r.n);
    row->set_seed(r.seed);
    row->set_mu(r.mu);
    row->set_phi(r.phi);
    row->set_gamma0_initial(r.gamma0_initial);
    row->set_gamma0_probe(r.gamma0_probe);
    row->set_theta(r.theta);
    row->set_omega(r.omega);
    row->set_storage_modulus(r.storage_modulus);
    row->set_loss_modulus(r.loss_modulus);
    row->set_viscosity(r.viscosity);
    row->set_stress_anisotropy(r.stress_anisotropy);
    row->set_fabric_anisotropy(r.fabric_anisotropy);
    row->set_z(r.z);
    row->set_z_nonrattler(r.z_nonrattler);
    row->set_pressure(r.pressure);
    row->set_shear_stress(r.shear_stress);
    row->set_steps(r.steps);
    row->set_dt(r.dt);
    if (r.quality) {
        toProto(*r.quality, row->mutable_quality());
        // tau/P of a pressure at noise level is noise over noise (MODEL.md §8).
        if (r.quality->pressure_below_noise) row->clear_stress_anisotropy();
    }
}

void toProto(const ProvenanceRecord& p, v1::Provenance* out) {
    out->set_job_id(p.job_id);
    out->set_spec_hash(p.spec_hash);
    out->set_engine_version(p.engine_version);
    // Never the reading daemon's revision: a row nobody recorded says so.
    out->set_git_revision(p.recorded && !p.git_revision.empty() ? p.git_revision : "unknown");
    if (p.seed) out->set_seed(*p.seed);
    if (!p.canonical_spec.empty()) {
        out->set_canonical_spec(p.canonical_spec);
    } else if (!p.spec.empty()) {
        v1::JobSpec spec;
        if (spec.ParseFromString(p.spec)) out->set_canonical_spec(canonicalJson(spec));
    }
    out->set_recorded(p.recorded);
}

std::string provenanceLine(const v1::Provenance& p) {
    if (p.job_id() == 0) return "shearjam: imported state (no job, no spec)";
    return "shearjam job " + std::to_string(p.job_id()) + ": spec_hash " + p.spec_hash() + ", engine " +
           p.engine_version() + ", git " + p.git_revision() + ", seed " + std::to_string(p.seed()) +
           (p.recorded() ? "" : " (not recorded at the job's end)");
}

ValueRange toRecords(const v1::Range& r) {
    ValueRange out;
    if (r.has_min()) out.min = r.min();
    if (r.has_max()) out.max = r.max();
    return out;
}

}  // namespace shearjam
