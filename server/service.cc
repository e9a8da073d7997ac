// shearjam.v1.ShearJam, the job handlers: server info, submit (with sweep expansion), get, list,
// cancel, watch, and the loop-sample stream. Results and states: service_results.cc; ensembles,
// phase diagrams and bisection: service_phase.cc.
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
    service_detail::fillProvenance(*r, row.id, out->mutable_provenance());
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

Status ShearJamService::SetPriority(grpc::ServerContext* ctx, const v1::SetPriorityRequest* req, v1::Job* out) {
    return guarded(m_ctx, ctx, "SetPriority", [&]() -> Status {
        auto errors = validatePriority(req->priority());
        if (!errors.empty()) return invalid(errors);
        const auto change = m_ctx.queue.setPriority(req->job_id(), req->priority());
        if (!change) return Status(StatusCode::NOT_FOUND, "job_id = " + std::to_string(req->job_id()) + " does not exist");
        if (change->changed == 0) {
            const std::string state = v1::JobState_Name(static_cast<v1::JobState>(change->state));
            return Status(StatusCode::FAILED_PRECONDITION,
                          "job " + std::to_string(req->job_id()) + " is " + state.substr(std::string("JOB_STATE_").size()) +
                              ": a priority orders only queued jobs; its priority stays as it was");
        }
        jobToProto(req->job_id(), out);
        spdlog::info("SetPriority: job {} to {} ({} job{})", req->job_id(), req->priority(), change->changed,
                     change->changed == 1 ? "" : "s");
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

}  // namespace shearjam
