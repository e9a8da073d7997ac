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

namespace shearjam {

using grpc::Status;
using grpc::StatusCode;
using namespace std::chrono_literals;

namespace {

Status invalid(const std::vector<dem::FieldError>& errors) {
    return Status(StatusCode::INVALID_ARGUMENT, dem::describe(errors));
}
Status invalid(const std::string& field, const std::string& value, const std::string& allowed) {
    return invalid({dem::FieldError{field, value, allowed}});
}

// Runs a handler body, mapping unexpected exceptions to INTERNAL with the message (logged).
// Every shearjam.v1 call passes here first: the bearer token (auth.h) is checked before the body runs,
// so a rejected call reads and stores nothing.
template <class F>
Status guarded(const ServiceContext& c, const grpc::ServerContext* ctx, const char* rpc, F body) {
    try {
        if (Status a = c.auth.check(ctx); !a.ok()) {
            spdlog::warn("{} from {}: {}", rpc, ctx->peer(), a.error_message());
            return a;
        }
        return body();
    } catch (const DiskFull& e) {
        return Status(StatusCode::RESOURCE_EXHAUSTED, e.what());
    } catch (const SqliteError& e) {
        if ((e.code & 0xff) == SQLITE_FULL) return Status(StatusCode::RESOURCE_EXHAUSTED, c.store.diskFullMessage());
        spdlog::error("{}: database error: {}", rpc, e.what());
        return Status(StatusCode::UNAVAILABLE, std::string("database error: ") + e.what());
    } catch (const std::exception& e) {
        spdlog::error("{}: {}", rpc, e.what());
        return Status(StatusCode::INTERNAL, e.what());
    }
}

bool parseToken(const std::string& token, uint64_t& after, const char* field, Status& status) {
    after = 0;
    if (token.empty()) return true;
    try {
        std::size_t used = 0;
        after = std::stoull(token, &used);
        if (used == token.size()) return true;
    } catch (...) {
    }
    status = invalid(field, "'" + token + "'", "a next_page_token from a previous response");
    return false;
}

int pageSize(int32_t requested, int32_t fallback) { return requested == 0 ? fallback : requested; }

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

}  // namespace

// ---------------------------------------------------------------- jobs

void ShearJamService::jobToProto(const JobRow& row, v1::Job* out) {
    out->set_id(row.id);
    out->set_kind(static_cast<v1::JobKind>(row.kind));
    out->set_state(static_cast<v1::JobState>(row.state));
    out->mutable_spec()->ParseFromString(row.spec);
    out->set_priority(row.priority);
    for (auto d : row.depends_on) out->add_depends_on(d);
    out->set_parent_id(row.parent_id);
    out->set_attempts(row.attempts);
    out->set_error(row.error);
    out->set_created_unix_ms(row.created_ms);
    out->set_started_unix_ms(row.started_ms);
    out->set_finished_unix_ms(row.finished_ms);
    if (auto p = m_ctx.progress.get(row.id))
        *out->mutable_progress() = *p;
    else if (!row.progress.empty())
        out->mutable_progress()->ParseFromString(row.progress);
    if (row.state == JobState::Succeeded) {
        out->mutable_progress()->set_fraction(1.0);
        out->mutable_progress()->set_eta_seconds(0);
    }
    out->mutable_lease()->set_owner(row.lease_owner);
    out->mutable_lease()->set_heartbeat_unix_ms(row.lease_heartbeat_ms);
    out->mutable_lease()->set_expires_unix_ms(row.lease_expires_ms);
    out->set_spec_hash(row.spec_hash);
    out->set_engine_version(row.engine_version);

    auto r = m_ctx.store.read();
    if (row.kind == JobKind::Sweep) {
        // A sweep's progress counts its finished members.
        int total = 0, finished = 0;
        for (const auto& m : records::sweepMembers(*r, row.id)) {
            out->add_children(m.id);
            ++total;
            if (isTerminal(m.state)) ++finished;
        }
        auto* p = out->mutable_progress();
        p->set_cycle(finished);
        p->set_cycles_total(total);
        p->set_fraction(total > 0 ? static_cast<double>(finished) / total : 1.0);
    }
    if (row.kind == JobKind::Preparation) {
        for (const auto& s : records::preparedStates(*r, row.id)) toProto(s, out->add_prepared());
    }
    if (row.kind == JobKind::Oscillation) {
        if (auto s = records::finalState(*r, row.id, false)) out->set_final_state_id(s->id);
        if (auto n = records::samplesStored(*r, row.id)) out->set_samples_stored(*n);
    }
}

bool ShearJamService::jobToProto(uint64_t id, v1::Job* out) {
    auto row = m_ctx.queue.get(id);
    if (!row) return false;
    jobToProto(*row, out);
    return true;
}

ShearJamService::StreamSlot::StreamSlot(std::atomic<int>& n, int max) {
    if (n.fetch_add(1) < max) {
        open = &n;
    } else {
        n.fetch_sub(1);
    }
}
ShearJamService::StreamSlot::~StreamSlot() {
    if (open) open->fetch_sub(1);
}
Status ShearJamService::tooManyStreams() const {
    return Status(StatusCode::RESOURCE_EXHAUSTED,
                  "too many open streams: --max-streams = " + std::to_string(m_ctx.limits.max_streams) +
                      " WatchJob/StreamLoop calls are open; close one or retry later");
}

Status ShearJamService::GetServerInfo(grpc::ServerContext* ctx, const v1::GetServerInfoRequest*, v1::GetServerInfoResponse* out) {
    return guarded(m_ctx, ctx, "GetServerInfo", [&]() -> Status {
        out->set_version(SHEARJAM_VERSION);
        out->set_engine_version(m_ctx.queue.engineVersion());
        out->set_workers(m_ctx.workers);
        out->set_max_n(m_ctx.limits.max_n);
        out->set_max_queue(m_ctx.limits.max_queue);
        out->set_max_samples_per_cycle(m_ctx.limits.max_samples_per_cycle);
        out->set_max_message_bytes(m_ctx.limits.max_message_bytes);
        if (m_ctx.store.diskFull()) out->set_disk_full(m_ctx.store.diskFullMessage());
        return Status::OK;
    });
}

Status ShearJamService::SubmitJob(grpc::ServerContext* ctx, const v1::SubmitJobRequest* req, v1::SubmitJobResponse* out) {
    return guarded(m_ctx, ctx, "SubmitJob", [&]() -> Status {
        if (m_shutdown) return Status(StatusCode::UNAVAILABLE, "shearjamd is shutting down");
        // Refused before anything is stored: an acknowledged job must be in the database.
        if (m_ctx.store.diskFull()) return Status(StatusCode::RESOURCE_EXHAUSTED, m_ctx.store.diskFullMessage());
        v1::JobSpec spec = req->spec();
        auto errors = validatePriority(req->priority());
        auto se = canonicalize(spec, m_ctx.limits);
        errors.insert(errors.end(), se.begin(), se.end());
        for (int k = 0; k < req->depends_on_size(); ++k)
            if (req->depends_on(k) == 0) errors.push_back({"depends_on[" + std::to_string(k) + "]", "0", "a job id (>= 1)"});
        if (!errors.empty()) return invalid(errors);
        for (const std::string& w : specWarnings(spec)) {
            spdlog::warn("SubmitJob: {}", w);
            out->add_warnings(w);
        }

        // References to stored things are checked here (they exist, they have the right kind), so
        // that a job never fails later for a reason its submission could have named.
        std::vector<uint64_t> implicit_deps;
        if (spec.has_oscillation()) {
            const auto& o = spec.oscillation();
            auto r = m_ctx.store.read();
            if (o.has_preparation()) {
                auto row = m_ctx.queue.get(o.preparation().job_id());
                if (!row || row->kind != JobKind::Preparation)
                    return invalid("spec.oscillation.preparation.job_id", std::to_string(o.preparation().job_id()),
                                   "the id of a preparation job");
                v1::JobSpec ps;
                ps.ParseFromString(row->spec);
                bool found = false;
                std::string targets;
                for (double t : ps.preparation().phi_targets()) {
                    found = found || std::abs(t - o.preparation().phi()) <= 1e-12;
                    targets += (targets.empty() ? "" : ", ") + std::to_string(t);
                }
                if (!found)
                    return invalid("spec.oscillation.preparation.phi", std::to_string(o.preparation().phi()),
                                   "one of the job's phi_targets {" + targets + "}");
                if (row->state == JobState::Failed || row->state == JobState::Cancelled)
                    return Status(StatusCode::FAILED_PRECONDITION,
                                  "spec.oscillation.preparation.job_id = " + std::to_string(row->id) + " has failed or was cancelled");
                implicit_deps.push_back(row->id);
            } else {
                if (!records::stateById(*r, o.state_id(), false))
                    return invalid("spec.oscillation.state_id", std::to_string(o.state_id()), "the id of a stored state");
                // The state's preparation (if running) must finish first: it is stored when emitted.
            }
        }

        SubmitPlan plan;
        plan.priority = req->priority();
        plan.force_rerun = req->force_rerun();
        std::vector<uint64_t> deps(req->depends_on().begin(), req->depends_on().end());
        if (spec.has_sweep()) {
            auto sweep = std::make_shared<v1::JobSpec>(spec);
            NewJob root;
            root.kind = JobKind::Sweep;
            root.depends_on = deps;  // part of the sweep's dedup key, as for any job
            root.spec = [sweep](const std::vector<uint64_t>&) { return canonicalBytes(*sweep); };
            plan.jobs.push_back(root);
            // One preparation per seed and the same grid of points on each (MODEL.md §10); a
            // point computed before for that seed's preparation is reused by deduplication.
            auto points = std::make_shared<std::vector<v1::OscillationSpec>>(sweepPoints(sweep->sweep(), 0));
            for (uint64_t seed : sweepSeeds(sweep->sweep())) {
                const int prep_index = static_cast<int>(plan.jobs.size());
                NewJob prep;
                prep.kind = JobKind::Preparation;
                prep.parent = 0;
                prep.depends_on = deps;
                prep.spec = [sweep, seed](const std::vector<uint64_t>&) {
                    v1::JobSpec p;
                    *p.mutable_preparation() = sweepPreparation(sweep->sweep(), seed);
                    return canonicalBytes(p);
                };
                plan.jobs.push_back(prep);
                for (std::size_t k = 0; k < points->size(); ++k) {
                    NewJob child;
                    child.kind = JobKind::Oscillation;
                    child.parent = 0;
                    child.depends_on_plan = {prep_index};
                    child.spec = [points, k, prep_index](const std::vector<uint64_t>& ids) {
                        v1::JobSpec s;
                        *s.mutable_oscillation() = (*points)[k];
                        s.mutable_oscillation()->mutable_preparation()->set_job_id(ids[static_cast<std::size_t>(prep_index)]);
                        return canonicalBytes(s);
                    };
                    plan.jobs.push_back(child);
                }
            }
        } else {
            NewJob job;
            job.kind = spec.has_preparation() ? JobKind::Preparation : JobKind::Oscillation;
            job.depends_on = deps;
            job.depends_on.insert(job.depends_on.end(), implicit_deps.begin(), implicit_deps.end());
            auto bytes = canonicalBytes(spec);
            job.spec = [bytes](const std::vector<uint64_t>&) { return bytes; };
            plan.jobs.push_back(job);
        }

        SubmitOutcome o;
        try {
            o = m_ctx.queue.submit(plan);
        } catch (const QueueFull& e) {
            return Status(StatusCode::RESOURCE_EXHAUSTED, e.what());
        } catch (const UnknownDependency& e) {
            return Status(StatusCode::INVALID_ARGUMENT, e.what());
        }
        m_ctx.executor.wake();
        out->set_deduplicated(o.deduplicated[0]);
        if (!jobToProto(o.ids[0], out->mutable_job())) return Status(StatusCode::INTERNAL, "submitted job vanished");
        spdlog::info("SubmitJob: job {} ({}{})", o.ids[0], v1::JobKind_Name(out->job().kind()),
                     o.deduplicated[0] ? ", deduplicated" : "");
        return Status::OK;
    });
}

Status ShearJamService::GetJob(grpc::ServerContext* ctx, const v1::GetJobRequest* req, v1::Job* out) {
    return guarded(m_ctx, ctx, "GetJob", [&]() -> Status {
        if (!jobToProto(req->job_id(), out))
            return Status(StatusCode::NOT_FOUND, "job_id = " + std::to_string(req->job_id()) + " does not exist");
        return Status::OK;
    });
}

Status ShearJamService::ListJobs(grpc::ServerContext* ctx, const v1::ListJobsRequest* req, v1::ListJobsResponse* out) {
    return guarded(m_ctx, ctx, "ListJobs", [&]() -> Status {
        auto errors = validatePageSize(req->page_size(), 1000, "page_size");
        if (!errors.empty()) return invalid(errors);
        JobFilter f;
        Status st;
        if (!parseToken(req->page_token(), f.after_id, "page_token", st)) return st;
        for (int k = 0; k < req->states_size(); ++k) {
            int s = req->states(k);
            if (s < 1 || s > 5) return invalid("states[" + std::to_string(k) + "]", std::to_string(s), "JobState 1..5");
            f.states.push_back(static_cast<JobState>(s));
        }
        for (int k = 0; k < req->kinds_size(); ++k) {
            int s = req->kinds(k);
            if (s < 1 || s > 3) return invalid("kinds[" + std::to_string(k) + "]", std::to_string(s), "JobKind 1..3");
            f.kinds.push_back(static_cast<JobKind>(s));
        }
        f.parent_id = req->parent_id();
        int limit = pageSize(req->page_size(), 100);
        f.limit = limit + 1;
        auto rows = m_ctx.queue.list(f);
        for (int k = 0; k < static_cast<int>(rows.size()) && k < limit; ++k) jobToProto(rows[static_cast<std::size_t>(k)], out->add_jobs());
        if (static_cast<int>(rows.size()) > limit) out->set_next_page_token(std::to_string(rows[static_cast<std::size_t>(limit - 1)].id));
        return Status::OK;
    });
}

Status ShearJamService::CancelJob(grpc::ServerContext* ctx, const v1::CancelJobRequest* req, v1::Job* out) {
    return guarded(m_ctx, ctx, "CancelJob", [&]() -> Status {
        if (!m_ctx.queue.get(req->job_id()))
            return Status(StatusCode::NOT_FOUND, "job_id = " + std::to_string(req->job_id()) + " does not exist");
        auto running = m_ctx.queue.cancel(req->job_id());
        // Wait (bounded) for the running ones to stop, re-signalling: a job leased a moment ago may
        // have registered with the executor only after the first signal.
        auto deadline = std::chrono::steady_clock::now() + 3s;
        while (!running.empty() && std::chrono::steady_clock::now() < deadline && !ctx->IsCancelled()) {
            uint64_t seen = m_ctx.queue.version();
            std::vector<uint64_t> still;
            for (auto id : running) {
                auto row = m_ctx.queue.get(id);
                if (row && !isTerminal(row->state)) {
                    m_ctx.executor.cancel(id);
                    still.push_back(id);
                }
            }
            running.swap(still);
            if (!running.empty()) m_ctx.queue.waitForChange(seen, 100ms);
        }
        jobToProto(req->job_id(), out);
        spdlog::info("CancelJob: job {} is {}", req->job_id(), v1::JobState_Name(out->state()));
        return Status::OK;
    });
}

Status ShearJamService::WatchJob(grpc::ServerContext* ctx, const v1::WatchJobRequest* req, grpc::ServerWriter<v1::JobEvent>* writer) {
    return guarded(m_ctx, ctx, "WatchJob", [&]() -> Status {
        StreamSlot slot(m_open_streams, m_ctx.limits.max_streams);
        if (!slot) return tooManyStreams();
        v1::JobEvent ev;
        ev.set_type(v1::JobEvent::TYPE_SNAPSHOT);
        if (!jobToProto(req->job_id(), ev.mutable_job()))
            return Status(StatusCode::NOT_FOUND, "job_id = " + std::to_string(req->job_id()) + " does not exist");
        if (!writer->Write(ev)) return Status::OK;
        v1::JobState last_state = ev.job().state();
        std::string last_progress = ev.job().progress().SerializeAsString();
        auto last_progress_sent = std::chrono::steady_clock::now();
        while (ev.job().state() != v1::JOB_STATE_SUCCEEDED && ev.job().state() != v1::JOB_STATE_FAILED &&
               ev.job().state() != v1::JOB_STATE_CANCELLED) {
            if (ctx->IsCancelled()) return Status(StatusCode::CANCELLED, "client cancelled");
            if (m_shutdown) return Status(StatusCode::UNAVAILABLE, "shearjamd is shutting down");
            uint64_t seen = m_ctx.queue.version();
            m_ctx.queue.waitForChange(seen, 250ms);
            ev.Clear();
            if (!jobToProto(req->job_id(), ev.mutable_job())) return Status(StatusCode::NOT_FOUND, "job vanished");
            std::string progress = ev.job().progress().SerializeAsString();
            auto now = std::chrono::steady_clock::now();
            if (ev.job().state() != last_state) {
                ev.set_type(v1::JobEvent::TYPE_STATE_CHANGED);
            } else if (progress != last_progress && now - last_progress_sent >= 250ms) {
                ev.set_type(v1::JobEvent::TYPE_PROGRESS);  // at most 4 per second
            } else {
                continue;
            }
            last_state = ev.job().state();
            last_progress = progress;
            last_progress_sent = now;
            if (!writer->Write(ev)) return Status::OK;
        }
        return Status::OK;
    });
}

Status ShearJamService::StreamLoop(grpc::ServerContext* ctx, const v1::StreamLoopRequest* req,
                                   grpc::ServerWriter<v1::LoopSample>* writer) {
    return guarded(m_ctx, ctx, "StreamLoop", [&]() -> Status {
        StreamSlot slot(m_open_streams, m_ctx.limits.max_streams);
        if (!slot) return tooManyStreams();
        const uint64_t job_id = req->job_id();
        auto row = m_ctx.queue.get(job_id);
        if (!row) return Status(StatusCode::NOT_FOUND, "job_id = " + std::to_string(job_id) + " does not exist");
        if (row->kind != JobKind::Oscillation)
            return invalid("job_id", std::to_string(job_id), "an oscillation job (this is a " +
                                                                 v1::JobKind_Name(static_cast<v1::JobKind>(row->kind)) + ")");
        uint64_t cursor = req->from_seq();
        v1::LoopSample msg;
        std::vector<dem::LoopSample> buf;
        constexpr std::size_t kPage = 256;

        // Writes a batch. No buffer hint: a sync ServerWriter::Write waits for its write to
        // complete, and a buffered write completes only after a later unbuffered one, so a hinted
        // Write blocked the handler for good (found by tests/client; gdb showed StreamLoop inside Write).
        auto writeBatch = [&](const std::vector<dem::LoopSample>& batch) -> bool {
            for (std::size_t k = 0; k < batch.size(); ++k) {
                toProto(batch[k], &msg);
                if (!writer->Write(msg)) return false;
                ++cursor;
            }
            return true;
        };
        // Pages the database from cursor; returns how many samples were sent (or -1: writer closed).
        auto fromDatabase = [&]() -> long {
            std::vector<dem::LoopSample> page;
            {
                auto r = m_ctx.store.read();
                page = records::samples(*r, job_id, cursor, static_cast<int>(kPage));
            }
            // A hole (being rewritten by a resumed run): send up to it, then wait.
            for (std::size_t k = 0; k < page.size(); ++k)
                if (page[k].seq != cursor + k) {
                    page.resize(k);
                    break;
                }
            if (!writeBatch(page)) return -1;
            return static_cast<long>(page.size());
        };

        while (true) {
            if (ctx->IsCancelled()) return Status(StatusCode::CANCELLED, "client cancelled");
            if (m_shutdown) return Status(StatusCode::UNAVAILABLE, "shearjamd is shutting down");
            uint64_t hub_version = m_ctx.hub.version();
            auto log = m_ctx.hub.get(job_id);
            if (log && !req->replay_only()) {
                buf.clear();
                if (log->read(cursor, kPage, buf) == SampleLog::ReadStatus::InDatabase) {
                    long sent = fromDatabase();
                    if (sent < 0) return Status::OK;
                    if (sent == 0) std::this_thread::sleep_for(20ms);  // the rows are being committed
                    continue;
                }
                if (!buf.empty()) {
                    if (!writeBatch(buf)) return Status::OK;
                    continue;
                }
                if (!log->finished()) {
                    log->waitFor(cursor, 200ms);
                    // Live samples arrive one by one; gathering them for up to 50 ms (or a full
                    // page) keeps a stream at <= ~20 writes per second, whatever the sample rate.
                    if (log->next() > cursor) log->waitFor(cursor + kPage - 1, 50ms);
                    continue;
                }
                // Finished log, nothing beyond cursor in it: fall through to the record.
            }
            long sent = fromDatabase();
            if (sent < 0) return Status::OK;
            if (sent > 0) continue;
            // Nothing more stored. The job's end is committed after its last samples, so a
            // terminal job with nothing beyond cursor is complete.
            auto now = m_ctx.queue.get(job_id);
            if (!now || isTerminal(now->state) || req->replay_only()) {
                if (fromDatabase() > 0) continue;
                return Status::OK;
            }
            if (!log || log->finished()) m_ctx.hub.waitForChange(hub_version, 200ms);
        }
    });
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
            // An unknown sweep is NOT_FOUND, not an empty table that reads "no results yet".
            auto sweep = m_ctx.queue.get(req->sweep_id());
            if (!sweep) return Status(StatusCode::NOT_FOUND, "sweep_id = " + std::to_string(req->sweep_id()) + " does not exist");
            if (sweep->kind != JobKind::Sweep)
                return invalid("sweep_id", std::to_string(req->sweep_id()), "the id of a sweep job");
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
        for (std::size_t k = 0; k < rows.size() && k < static_cast<std::size_t>(limit); ++k) toProto(rows[k], out->add_rows());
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
        {
            auto r = m_ctx.store.read();
            Status st = resolveState(*r, req->state(), s);
            if (!st.ok()) return st;
        }
        dem::WorldState w = dem::decodeState(s.data);
        toProto(s, &w, out->mutable_info());
        if (req->format() == v1::STATE_FORMAT_LAMMPS_DATA)
            out->set_lammps_data(dem::toLammpsData(w));
        else if (req->format() == v1::STATE_FORMAT_LAMMPS_DUMP)
            out->set_lammps_dump(dem::lammpsDumpFrame(w, w.step));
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
            toProto(rows[k], &w, out->add_states());
        }
        if (rows.size() > static_cast<std::size_t>(limit)) out->set_next_page_token(std::to_string(rows[static_cast<std::size_t>(limit) - 1].id));
        return Status::OK;
    });
}

Status ShearJamService::GetForceChains(grpc::ServerContext* ctx, const v1::GetForceChainsRequest* req, v1::GetForceChainsResponse* out) {
    return guarded(m_ctx, ctx, "GetForceChains", [&]() -> Status {
        StateRecord s;
        {
            auto r = m_ctx.store.read();
            Status st = resolveState(*r, req->state(), s);
            if (!st.ok()) return st;
        }
        dem::WorldState w = dem::decodeState(s.data);
        toProto(s, &w, out->mutable_info());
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
    return guarded(m_ctx, ctx, "ImportState", [&]() -> Status {
        v1::ImportStateRequest req = *req_in;
        auto errors = validateImport(req);
        if (!errors.empty()) return invalid(errors);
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
        auto sweep = m_ctx.queue.get(req->sweep_id());
        if (!sweep) return Status(StatusCode::NOT_FOUND, "sweep_id = " + std::to_string(req->sweep_id()) + " does not exist");
        if (sweep->kind != JobKind::Sweep) return invalid("sweep_id", std::to_string(req->sweep_id()), "the id of a sweep job");
        v1::JobSpec spec;
        spec.ParseFromString(sweep->spec);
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
    return guarded(m_ctx, ctx, "GetPhaseDiagram", [&]() -> Status {
        v1::GetPhaseDiagramRequest req = *req_in;
        auto errors = validateThresholds(req);
        if (!errors.empty()) return invalid(errors);
        auto sweep = m_ctx.queue.get(req.sweep_id());
        if (!sweep) return Status(StatusCode::NOT_FOUND, "sweep_id = " + std::to_string(req.sweep_id()) + " does not exist");
        if (sweep->kind != JobKind::Sweep) return invalid("sweep_id", std::to_string(req.sweep_id()), "the id of a sweep job");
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
        const auto& o = req.oscillation();
        if (o.has_gamma0_probe()) tmpl.set_gamma0_probe(o.gamma0_probe());
        if (o.has_omega()) tmpl.set_omega(o.omega());
        if (o.has_cycles_initial()) tmpl.set_cycles_initial(o.cycles_initial());
        if (o.has_cycles_probe()) tmpl.set_cycles_probe(o.cycles_probe());
        if (o.has_samples_per_cycle()) tmpl.set_samples_per_cycle(o.samples_per_cycle());
        if (o.has_drift_tolerance()) tmpl.set_drift_tolerance(o.drift_tolerance());
        if (o.has_max_cycles_probe()) tmpl.set_max_cycles_probe(o.max_cycles_probe());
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

        dem::BisectPlan plan;
        plan.kind = phi_th ? dem::BisectKind::PhiThreshold : dem::BisectKind::GammaDst;
        plan.lo = req.lo();
        plan.hi = req.hi();
        plan.resolution = req.resolution();
        plan.phi_initial = prep.phi_initial();
        plan.dphi = prep.dphi();
        plan.threshold = req.storage_modulus_threshold();
        dem::BisectPlan grid = plan;  // the compression grid, for gamma_DST's fixed phi
        grid.kind = dem::BisectKind::PhiThreshold;
        std::vector<uint64_t> extensions;

        // The preparation that has a state at phi: the job itself when phi is one of its targets,
        // else the same preparation asked for that phi (the same compression history, MODEL.md §7).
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
