// shearjam.v1.ShearJam, the handlers over a sweep's results: seed ensembles, phase diagrams and
// transitions by bisection.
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
#include "records.h"
#include "service_common.h"

namespace shearjam {

using namespace service_detail;
using namespace std::chrono_literals;

// ---------------------------------------------------------------- phase diagram

namespace {

// Every result of a sweep's members, by (phi, gamma0_I, theta, seed).
std::vector<ResultRecord> sweepResults(Connection& c, uint64_t sweep_id) {
    ResultFilter f;
    f.sweep_id = sweep_id;
    f.limit = std::numeric_limits<int>::max();
    std::vector<ResultRecord> out = records::results(c, f);
    std::stable_sort(out.begin(), out.end(), [](const ResultRecord& a, const ResultRecord& b) {
        return std::tie(a.phi, a.gamma0_initial, a.theta, a.seed) < std::tie(b.phi, b.gamma0_initial, b.theta, b.seed);
    });
    return out;
}

// A stored result as the ensemble code sees it.
dem::SeedResult seedResult(const ResultRecord& r) {
    dem::SeedResult s;
    s.seed = r.seed;
    s.point.phi = r.phi;
    s.point.gamma0_initial = r.gamma0_initial;
    s.point.theta = r.theta;
    s.point.storage_modulus = r.storage_modulus;
    s.point.viscosity = r.viscosity;
    s.loss_modulus = r.loss_modulus;
    s.stress_anisotropy = r.stress_anisotropy;
    s.fabric_anisotropy = r.fabric_anisotropy;
    s.z = r.z;
    s.pressure = r.pressure;
    if (r.quality) {  // unset: stored before quality was measured, no flags known
        // Quality flags (MODEL.md §8): a below-noise G' counts as below G_th.
        s.point.storage_below_noise = r.quality->storage_below_noise;
        s.point.loss_below_noise = r.quality->loss_below_noise;
        s.point.unconverged = r.quality->unconverged;
        s.pressure_below_noise = r.quality->pressure_below_noise;
        s.noise_floor = r.quality->noise_floor;
        // tau/P of a pressure at noise level is noise over noise (MODEL.md §8): unset.
        if (s.pressure_below_noise) s.stress_anisotropy.reset();
    }
    return s;
}

// The table of seed means that labels an ensemble (MODEL.md §10): G' and eta averaged over the
// seeds with below-noise values as 0, below noise when every seed is, unconverged when any is.
std::vector<dem::ModulusPoint> meanTable(const std::vector<dem::SeedResult>& results) {
    struct Acc { dem::ModulusPoint p; int n = 0, g_below = 0, eta_below = 0; };
    std::map<std::tuple<double, double, double>, Acc> groups;
    for (const auto& s : results) {
        Acc& a = groups[{s.point.phi, s.point.gamma0_initial, s.point.theta}];
        a.p.phi = s.point.phi;
        a.p.gamma0_initial = s.point.gamma0_initial;
        a.p.theta = s.point.theta;
        a.p.storage_modulus += s.point.storage_below_noise ? 0.0 : s.point.storage_modulus;
        a.p.viscosity += s.point.loss_below_noise ? 0.0 : s.point.viscosity;
        a.p.unconverged = a.p.unconverged || s.point.unconverged;
        ++a.n;
        a.g_below += s.point.storage_below_noise;
        a.eta_below += s.point.loss_below_noise;
    }
    std::vector<dem::ModulusPoint> out;
    for (auto& [key, a] : groups) {
        a.p.storage_modulus /= a.n;
        a.p.viscosity /= a.n;
        a.p.storage_below_noise = a.g_below == a.n;
        a.p.loss_below_noise = a.eta_below == a.n;
        out.push_back(a.p);
    }
    return out;
}

}  // namespace

Status ShearJamService::QueryEnsemble(grpc::ServerContext* ctx, const v1::QueryEnsembleRequest* req, v1::QueryEnsembleResponse* out) {
    return guarded(m_ctx, ctx, "QueryEnsemble", [&]() -> Status {
        if (req->sweep_id() == 0) return invalid("sweep_id", "0", "a sweep job id (>= 1)");
        JobRow sweep;
        if (Status s = requireSweep(m_ctx.queue, req->sweep_id(), &sweep); !s.ok()) return s;
        v1::JobSpec spec;
        spec.ParseFromString(sweep.spec);
        for (uint64_t seed : sweepSeeds(spec.sweep())) out->add_seeds(seed);
        std::vector<ResultRecord> records;
        {
            auto r = m_ctx.store.read();
            records = sweepResults(*r, req->sweep_id());
            out->set_points_total(static_cast<uint32_t>(records::sweepOscillationCount(*r, req->sweep_id())));
        }
        out->set_points_finished(static_cast<uint32_t>(records.size()));
        std::vector<dem::SeedResult> results;
        std::map<std::tuple<double, double, double>, std::vector<const ResultRecord*>> members;
        for (const auto& rec : records) {
            results.push_back(seedResult(rec));
            members[{rec.phi, rec.gamma0_initial, rec.theta}].push_back(&rec);
        }
        for (const auto& p : dem::aggregate(results)) {
            auto* row = out->add_rows();
            toProto(p, row);
            auto group = members.at({p.phi, p.gamma0_initial, p.theta});
            std::sort(group.begin(), group.end(), [](const ResultRecord* a, const ResultRecord* b) { return a->seed < b->seed; });
            const ResultRecord& first = *group.front();
            row->set_sweep_id(req->sweep_id());
            row->set_n(first.n);
            row->set_mu(first.mu);
            row->set_gamma0_probe(first.gamma0_probe);
            row->set_omega(first.omega);
            for (const ResultRecord* rec : group) row->add_job_ids(rec->job_id);
        }
        return Status::OK;
    });
}

Status ShearJamService::GetPhaseDiagram(grpc::ServerContext* ctx, const v1::GetPhaseDiagramRequest* req_in, v1::GetPhaseDiagramResponse* out) {
    return guardedValid(m_ctx, ctx, "GetPhaseDiagram", *req_in, validateThresholds,
                        [&](const v1::GetPhaseDiagramRequest& req) -> Status {
        JobRow sweep;
        if (Status s = requireSweep(m_ctx.queue, req.sweep_id(), &sweep); !s.ok()) return s;
        std::vector<ResultRecord> records;
        {
            auto r = m_ctx.store.read();
            records = sweepResults(*r, req.sweep_id());
            out->set_points_total(static_cast<uint32_t>(records::sweepOscillationCount(*r, req.sweep_id())));
        }
        out->set_points_finished(static_cast<uint32_t>(records.size()));
        if (records.empty()) return Status::OK;
        std::vector<dem::SeedResult> results;
        std::map<uint64_t, std::vector<dem::ModulusPoint>> by_seed;
        double g_max = 0, theta_min = records.front().theta;
        bool theta_zero = false;
        for (const auto& rec : records) {
            results.push_back(seedResult(rec));
            by_seed[rec.seed].push_back(results.back().point);
            g_max = std::max(g_max, rec.gamma0_initial);
            theta_min = std::min(theta_min, rec.theta);
            theta_zero = theta_zero || rec.theta == 0.0;
        }
        const dem::Thresholds th = toCore(req);
        // One seed: its own table, as before seed lists. Several: the table of seed means labels
        // the grid, and the cells count each seed's own phase (MODEL.md §10).
        std::vector<dem::ModulusPoint> table;
        if (by_seed.size() == 1) {
            table = by_seed.begin()->second;
        } else {
            table = meanTable(results);
        }
        for (const auto& l : dem::classify(table, th)) toProto(l, out->add_labels());
        for (const auto& d : dem::dstStrain(table, th)) toProto(d, out->add_dst());
        for (const auto& t : dem::thresholdDensity(table, th)) toProto(t, out->add_thresholds());
        // phi_SJ: the paper reads it at gamma0_I = 4, theta = 0; by default the largest amplitude
        // the sweep has, at theta = 0 (or its smallest theta).
        const double sj_g = req.has_sj_gamma0_initial() ? req.sj_gamma0_initial() : g_max;
        const double sj_theta = req.has_sj_theta() ? req.sj_theta() : (theta_zero ? 0.0 : theta_min);
        toProto(dem::ensemblePhaseDiagram(by_seed, th, sj_g, sj_theta), out);
        return Status::OK;
    });
}

// ---------------------------------------------------------------- bisection

namespace {

class ProbeFailed : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

std::string shortNum(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.12g", v);
    return buf;
}

}  // namespace

Status ShearJamService::Bisect(grpc::ServerContext* ctx, const v1::BisectRequest* req_in, v1::BisectResponse* out) {
    return guarded(m_ctx, ctx, "Bisect", [&]() -> Status {
        if (m_shutdown) return Status(StatusCode::UNAVAILABLE, "shearjamd is shutting down");
        if (m_ctx.store.diskFull()) return Status(StatusCode::RESOURCE_EXHAUSTED, m_ctx.store.diskFullMessage());
        v1::BisectRequest req = *req_in;
        const bool phi_th = req.transition() == v1::TRANSITION_PHI_TH;
        if (!phi_th && req.transition() != v1::TRANSITION_GAMMA_DST)
            return invalid("transition", std::to_string(req.transition()), "TRANSITION_PHI_TH or TRANSITION_GAMMA_DST");
        auto prep_row = m_ctx.queue.get(req.preparation_job_id());
        if (!prep_row || prep_row->kind != JobKind::Preparation)
            return invalid("preparation_job_id", std::to_string(req.preparation_job_id()), "the id of a preparation job");
        if (prep_row->state == JobState::Failed || prep_row->state == JobState::Cancelled)
            return Status(StatusCode::FAILED_PRECONDITION,
                          "preparation_job_id = " + std::to_string(prep_row->id) + " has failed or was cancelled");
        v1::JobSpec prep_spec;
        prep_spec.ParseFromString(prep_row->spec);
        const v1::PreparationSpec& prep = prep_spec.preparation();

        // Everything is checked before anything is submitted: a bad request stores nothing.
        auto errors = validateBisect(req, prep);
        v1::OscillationSpec tmpl;  // a probe; its source and the bisected variable are set per probe
        tmpl.mutable_preparation()->set_job_id(prep_row->id);
        tmpl.mutable_preparation()->set_phi(phi_th ? req.lo() : req.phi());
        tmpl.set_gamma0_initial(phi_th ? req.gamma0_initial() : req.lo());
        tmpl.set_theta(req.theta());
        copyOscillationParams(req.oscillation(), tmpl);
        {
            v1::JobSpec probe;
            *probe.mutable_oscillation() = tmpl;
            for (auto e : canonicalize(probe, m_ctx.limits)) {
                // Name the request's fields: spec.oscillation.omega -> oscillation.omega.
                std::string f = e.field.substr(std::string("spec.oscillation.").size());
                if (f == "gamma0_initial") f = phi_th ? "gamma0_initial" : "lo";
                else if (f == "theta") f = "theta";
                else if (f.rfind("preparation.", 0) == 0) f = phi_th ? "lo" : "phi";
                else f = "oscillation." + f;
                errors.push_back({f, e.value, e.allowed});
            }
        }
        if (!errors.empty()) return invalid(errors);

        const dem::BisectPlan plan = toCore(req, prep);
        dem::BisectPlan grid = plan;  // the compression grid, for gamma_DST's fixed phi
        grid.kind = dem::BisectKind::PhiThreshold;
        std::vector<uint64_t> extensions;

        // The preparation that has a state at phi: the job itself when phi is one of its targets,
        // else the same preparation asked for that phi (the same compression history, MODEL.md §7).
        // A new one continues from the latest stored state below phi of this preparation or of
        // the extensions made before it ("Extending a preparation", MODEL.md §7, §11): its first
        // checkpoint is written with it, and its states are those of a compression from the
        // placement, bit for bit, at the cost of the increments beyond that state only.
        auto preparationAt = [&](double phi) -> uint64_t {
            for (double t : prep.phi_targets())
                if (std::abs(t - phi) <= 1e-12) return prep_row->id;
            v1::JobSpec ext = prep_spec;
            ext.mutable_preparation()->clear_phi_targets();
            ext.mutable_preparation()->add_phi_targets(phi);
            auto e = canonicalize(ext, m_ctx.limits);
            if (!e.empty()) throw ProbeFailed("a preparation at phi = " + shortNum(phi) + ": " + dem::describe(e));
            SubmitPlan sp;
            sp.priority = req.priority();
            NewJob job;
            job.kind = JobKind::Preparation;
            const std::string bytes = canonicalBytes(ext);
            job.spec = [bytes](const std::vector<uint64_t>&) { return bytes; };
            std::vector<uint64_t> sources{prep_row->id};
            sources.insert(sources.end(), extensions.begin(), extensions.end());
            const v1::PreparationSpec ext_prep = ext.preparation();
            job.on_insert = [sources, ext_prep](Connection& c, uint64_t id) { startFromStoredState(c, id, ext_prep, sources); };
            sp.jobs.push_back(job);
            const uint64_t id = m_ctx.queue.submit(sp).ids[0];
            if (std::find(extensions.begin(), extensions.end(), id) == extensions.end()) extensions.push_back(id);
            return id;
        };
        std::map<double, uint64_t> probe_jobs;
        auto lookup = [&](double x) -> std::optional<dem::BisectProbeResult> {
            const double phi = phi_th ? x : dem::snapProbe(grid, req.phi());
            const uint64_t prep_id = preparationAt(phi);
            v1::JobSpec probe;
            *probe.mutable_oscillation() = tmpl;
            probe.mutable_oscillation()->mutable_preparation()->set_job_id(prep_id);
            probe.mutable_oscillation()->mutable_preparation()->set_phi(phi);
            if (!phi_th) probe.mutable_oscillation()->set_gamma0_initial(x);
            canonicalize(probe, m_ctx.limits);  // fills defaults; checked above
            SubmitPlan sp;
            sp.priority = req.priority();
            NewJob job;
            job.kind = JobKind::Oscillation;
            job.depends_on = {prep_id};  // as SubmitJob makes it: the same dedup key
            const std::string bytes = canonicalBytes(probe);
            job.spec = [bytes](const std::vector<uint64_t>&) { return bytes; };
            sp.jobs.push_back(job);
            const uint64_t id = m_ctx.queue.submit(sp).ids[0];
            probe_jobs[x] = id;
            auto row = m_ctx.queue.get(id);
            if (row && (row->state == JobState::Failed || row->state == JobState::Cancelled))
                throw ProbeFailed("probe job " + std::to_string(id) + " at " + (phi_th ? "phi" : "gamma0_I") + " = " +
                                  shortNum(x) + " " + (row->state == JobState::Failed ? "failed: " + row->error : "was cancelled"));
            if (!row || row->state != JobState::Succeeded) {
                out->add_pending(id);
                return std::nullopt;
            }
            ResultFilter f;
            f.after_job_id = id - 1;
            f.limit = 1;
            std::vector<ResultRecord> rs;
            {
                auto r = m_ctx.store.read();
                rs = records::results(*r, f);
            }
            if (rs.empty() || rs[0].job_id != id) throw ProbeFailed("probe job " + std::to_string(id) + " has no result");
            const ResultRecord& res = rs[0];
            dem::BisectProbeResult p;
            const bool storage_noise = res.quality && res.quality->storage_below_noise;
            const bool loss_noise = res.quality && res.quality->loss_below_noise;
            // Solid / thickened as classification decides it (MODEL.md §9), flags included (§8).
            if (phi_th) {
                p.value = res.storage_modulus;
                p.below_noise = storage_noise;
                p.above = !storage_noise && res.storage_modulus > req.storage_modulus_threshold();
            } else {
                p.value = res.viscosity;
                p.below_noise = loss_noise;
                p.above = !loss_noise && res.viscosity > req.viscosity_threshold();
            }
            return p;
        };

        dem::BisectOutcome b;
        try {
            b = dem::bisect(plan, lookup);
        } catch (const ProbeFailed& e) {
            return Status(StatusCode::FAILED_PRECONDITION, e.what());
        } catch (const QueueFull& e) {
            return Status(StatusCode::RESOURCE_EXHAUSTED, e.what());
        }
        m_ctx.executor.wake();
        if (!b.not_straddled.empty())
            return invalid("lo, hi", shortNum(req.lo()) + ", " + shortNum(req.hi()),
                           "a bracket that straddles " + std::string(phi_th ? "phi_th" : "gamma_DST") + ": " + b.not_straddled +
                               " (the two probes are stored results, reused by the next request)");
        out->set_done(b.done);
        for (const auto& u : b.used) {
            auto* p = out->add_probes();
            p->set_x(u.x);
            p->set_job_id(probe_jobs[u.x]);
            p->set_value(u.result.value);
            p->set_above(u.result.above);
            p->set_below_noise(u.result.below_noise);
        }
        out->set_lo(b.lo);
        out->set_hi(b.hi);
        if (b.value) out->set_value(*b.value);
        out->set_error(b.error);
        out->set_probes_needed(static_cast<uint32_t>(b.used.size() + b.wanted.size()));
        out->set_grid_points(static_cast<uint32_t>(b.grid_points));
        for (uint64_t id : extensions) out->add_preparations(id);
        return Status::OK;
    });
}

}  // namespace shearjam
