// shearjam.v1.ShearJam, the handlers that read what runs stored: result rows, and states (get,
// list, force chains, import).
#include "service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <tuple>
#include <thread>

#include "dem/bisection.h"
#include "dem/codec.h"
#include "executor.h"
#include "records.h"
#include "service_common.h"

namespace shearjam {

using namespace service_detail;

namespace {

// Finds the state a StateRef names, with its bytes.
Status resolveState(Connection& c, const v1::StateRef& ref, StateRecord& out) {
    switch (ref.ref_case()) {
        case v1::StateRef::kStateId: {
            auto s = records::stateById(c, ref.state_id(), true);
            if (!s) return Status(StatusCode::NOT_FOUND, "state.state_id = " + std::to_string(ref.state_id()) + " does not exist");
            out = std::move(*s);
            return Status::OK;
        }
        case v1::StateRef::kPrepared: {
            auto s = records::preparedState(c, ref.prepared().job_id(), ref.prepared().phi(), true);
            if (!s)
                return Status(StatusCode::NOT_FOUND, "state.prepared: job " + std::to_string(ref.prepared().job_id()) +
                                                         " has no prepared state at phi = " + std::to_string(ref.prepared().phi()));
            out = std::move(*s);
            return Status::OK;
        }
        case v1::StateRef::kJobFinal: {
            auto s = records::finalState(c, ref.job_final(), true);
            if (!s)
                return Status(StatusCode::NOT_FOUND, "state.job_final: job " + std::to_string(ref.job_final()) + " has no final state");
            out = std::move(*s);
            return Status::OK;
        }
        default:
            return invalid("state", "unset", "state_id, prepared or job_final");
    }
}

// GetState and GetForceChains: the state a StateRef names, its bytes in `s`, decoded into `w`,
// and its info as ListStates gives it.
Status loadState(Store& store, const v1::StateRef& ref, StateRecord& s, dem::WorldState& w, v1::StateInfo* info) {
    {
        auto r = store.read();
        Status st = resolveState(*r, ref, s);
        if (!st.ok()) return st;
    }
    w = dem::decodeState(s.data);
    toProto(s, &w, info);
    if (s.job_id) {
        auto r = store.read();
        fillProvenance(*r, s.job_id, info->mutable_provenance());
    }
    return Status::OK;
}

// The placement seed behind a job's spec, where no provenance recorded it: a preparation's own,
// an oscillation's source preparation's (0 from an imported state), a one-seed sweep's.
std::optional<uint64_t> seedBehind(Connection& c, const std::string& spec_bytes) {
    v1::JobSpec spec;
    if (!spec.ParseFromString(spec_bytes)) return std::nullopt;
    if (spec.has_preparation()) return spec.preparation().seed();
    if (spec.has_sweep()) {
        if (spec.sweep().has_seeds()) return std::nullopt;  // several
        return spec.sweep().preparation().seed();
    }
    if (!spec.has_oscillation()) return std::nullopt;
    uint64_t source_job = 0;
    if (spec.oscillation().has_preparation()) {
        source_job = spec.oscillation().preparation().job_id();
    } else if (auto st = records::stateById(c, spec.oscillation().state_id(), false)) {
        source_job = st->job_id;
    }
    if (source_job == 0) return 0;
    auto bytes = records::jobSpec(c, source_job);
    return bytes ? std::optional<uint64_t>(preparationSeed(*bytes)) : std::nullopt;
}

// The LAMMPS comment of an exported state (the codec writes it where each format allows).
std::string lammpsComment(const v1::StateInfo& info, bool with_spec) {
    if (!info.has_provenance()) return "shearjam: imported state " + std::to_string(info.state_id()) +
                                       (info.name().empty() ? "" : " '" + info.name() + "'");
    std::string c = provenanceLine(info.provenance()) + "; state " + std::to_string(info.state_id());
    if (with_spec && !info.provenance().canonical_spec().empty()) c += "\nspec " + info.provenance().canonical_spec();
    return c;
}

}  // namespace

bool service_detail::fillProvenance(Connection& c, uint64_t job_id, v1::Provenance* out, std::optional<uint64_t> seed_hint) {
    auto p = records::provenance(c, job_id);
    if (!p) return false;
    if (!p->seed) p->seed = seed_hint ? seed_hint : seedBehind(c, p->spec);
    toProto(*p, out);
    return true;
}

// ---------------------------------------------------------------- results

Status ShearJamService::QueryResults(grpc::ServerContext* ctx, const v1::QueryResultsRequest* req, v1::QueryResultsResponse* out) {
    return guarded(m_ctx, ctx, "QueryResults", [&]() -> Status {
        std::vector<dem::FieldError> errors = validatePageSize(req->page_size(), 10000, "page_size");
        struct Col {
            const char* name;
            const v1::Range& range;
        };
        const Col cols[] = {{"phi", req->phi()},     {"gamma0_initial", req->gamma0_initial()}, {"theta", req->theta()},
                            {"mu", req->mu()},       {"n", req->n()},                           {"omega", req->omega()}};
        for (const auto& c : cols) {
            auto e = validateRange(c.range, c.name);
            errors.insert(errors.end(), e.begin(), e.end());
        }
        if (!errors.empty()) return invalid(errors);
        uint64_t after = 0;
        Status st;
        if (!parseToken(req->page_token(), after, "page_token", st)) return st;
        if (req->sweep_id()) {
            if (Status s = requireSweep(m_ctx.queue, req->sweep_id()); !s.ok()) return s;
        }

        ResultFilter f;
        f.after_job_id = after;
        f.sweep_id = req->sweep_id();
        f.phi = toRecords(req->phi());
        f.gamma0_initial = toRecords(req->gamma0_initial());
        f.theta = toRecords(req->theta());
        f.mu = toRecords(req->mu());
        f.n = toRecords(req->n());
        f.omega = toRecords(req->omega());
        int limit = pageSize(req->page_size(), 1000);
        f.limit = limit + 1;
        auto r = m_ctx.store.read();
        auto rows = records::results(*r, f);
        for (std::size_t k = 0; k < rows.size() && k < static_cast<std::size_t>(limit); ++k) {
            v1::ResultRow* row = out->add_rows();
            toProto(rows[k], row);
            fillProvenance(*r, rows[k].job_id, row->mutable_provenance(), rows[k].seed);
        }
        if (rows.size() > static_cast<std::size_t>(limit)) out->set_next_page_token(std::to_string(rows[static_cast<std::size_t>(limit) - 1].job_id));
        if (req->include_cycles()) {
            for (auto& row : *out->mutable_rows())
                for (const auto& c : records::cycles(*r, row.job_id())) toProto(c, row.add_cycles());
        }
        return Status::OK;
    });
}

// ---------------------------------------------------------------- states

Status ShearJamService::GetState(grpc::ServerContext* ctx, const v1::GetStateRequest* req, v1::GetStateResponse* out) {
    return guarded(m_ctx, ctx, "GetState", [&]() -> Status {
        if (req->format() < 0 || req->format() > v1::STATE_FORMAT_LAMMPS_DUMP)
            return invalid("format", std::to_string(req->format()),
                           "STATE_FORMAT_NATIVE, STATE_FORMAT_LAMMPS_DATA or STATE_FORMAT_LAMMPS_DUMP");
        StateRecord s;
        dem::WorldState w;
        if (Status st = loadState(m_ctx.store, req->state(), s, w, out->mutable_info()); !st.ok()) return st;
        // The provenance goes into the file's comments: a data file has room for the spec, a
        // dump's one header line only for the short form (dem/codec.h).
        if (req->format() == v1::STATE_FORMAT_LAMMPS_DATA)
            out->set_lammps_data(dem::toLammpsData(w, dem::LammpsDensity::Disc, lammpsComment(out->info(), true)));
        else if (req->format() == v1::STATE_FORMAT_LAMMPS_DUMP)
            out->set_lammps_dump(dem::lammpsDumpFrame(w, w.step, lammpsComment(out->info(), false)));
        else
            out->set_native(std::move(s.data));
        return Status::OK;
    });
}

Status ShearJamService::ListStates(grpc::ServerContext* ctx, const v1::ListStatesRequest* req, v1::ListStatesResponse* out) {
    return guarded(m_ctx, ctx, "ListStates", [&]() -> Status {
        auto errors = validatePageSize(req->page_size(), 1000, "page_size");
        if (!errors.empty()) return invalid(errors);
        uint64_t after = 0;
        Status st;
        if (!parseToken(req->page_token(), after, "page_token", st)) return st;
        int limit = pageSize(req->page_size(), 100);
        std::vector<StateRecord> rows;
        {
            auto r = m_ctx.store.read();
            rows = records::listStates(*r, after, req->job_id(), limit + 1, true);
        }
        for (std::size_t k = 0; k < rows.size() && k < static_cast<std::size_t>(limit); ++k) {
            // Every field, as GetState gives it (box side, strain, contact and engine parameters
            // live in the encoded state): a list that showed zeros there would mislead.
            dem::WorldState w = dem::decodeState(rows[k].data);
            v1::StateInfo* info = out->add_states();
            toProto(rows[k], &w, info);
            if (rows[k].job_id) {
                auto r = m_ctx.store.read();
                fillProvenance(*r, rows[k].job_id, info->mutable_provenance());
            }
        }
        if (rows.size() > static_cast<std::size_t>(limit)) out->set_next_page_token(std::to_string(rows[static_cast<std::size_t>(limit) - 1].id));
        return Status::OK;
    });
}

Status ShearJamService::GetForceChains(grpc::ServerContext* ctx, const v1::GetForceChainsRequest* req, v1::GetForceChainsResponse* out) {
    return guarded(m_ctx, ctx, "GetForceChains", [&]() -> Status {
        StateRecord s;
        dem::WorldState w;
        if (Status st = loadState(m_ctx.store, req->state(), s, w, out->mutable_info()); !st.ok()) return st;
        dem::World world(w, 1);
        const auto& p = world.particles();
        for (std::size_t k = 0; k < p.size(); ++k) {
            out->add_id(p.id[k]);
            out->add_x(p.x[k]);
            out->add_y(p.y[k]);
            out->add_diameter(p.d[k]);
        }
        for (const auto& f : world.contactForces()) toProto(f, out->add_contacts());
        return Status::OK;
    });
}

Status ShearJamService::ImportState(grpc::ServerContext* ctx, const v1::ImportStateRequest* req_in, v1::ImportStateResponse* out) {
    return guardedValid(m_ctx, ctx, "ImportState", *req_in, validateImport, [&](const v1::ImportStateRequest& req) -> Status {
        dem::WorldState w;
        try {
            w = dem::fromLammpsData(req.lammps_data(), toCore(req.contact()), toCore(req.engine(), 1), req.shear_rate());
        } catch (const std::exception& e) {
            return invalid("lammps_data", "(" + std::to_string(req.lammps_data().size()) + " bytes)",
                           std::string("a LAMMPS data file, atom_style sphere, 2D: ") + e.what());
        }
        if (w.particles.size() < 2 || w.particles.size() > m_ctx.limits.max_n)
            return invalid("lammps_data", std::to_string(w.particles.size()) + " atoms",
                           "2 to --max-n = " + std::to_string(m_ctx.limits.max_n) + " atoms");
        std::string data = dem::encodeState(w);
        double phi = areaFraction(w);
        dem::World world(w, 1);  // also proves the state is usable
        const dem::Measurements m = world.measure();
        StateRecord s;
        s.origin = StateOrigin::Imported;
        s.phi = s.phi_actual = phi;
        s.n = w.particles.size();
        s.name = req.name();
        s.pressure = m.pressure;
        s.z = m.z;
        s.data = std::move(data);
        s.id = m_ctx.store.write([&](Connection& c) { return records::saveState(c, s); }).get();
        const uint64_t id = s.id;
        toProto(s, &w, out->mutable_info());
        spdlog::info("ImportState: state {} ({} disks, phi = {:.6f})", id, w.particles.size(), phi);
        return Status::OK;
    });
}

}  // namespace shearjam
