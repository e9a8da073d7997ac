#include "worker_service.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <thread>

#include "convert.h"
#include "dem/codec.h"

namespace shearjam {

namespace v1 = shearjam::v1;
using grpc::Status;
using grpc::StatusCode;

namespace {

struct LeaseLost : std::runtime_error {
    using std::runtime_error::runtime_error;
};

Status leaseLost(const v1::WorkerJobRef& ref) {
    return Status(StatusCode::FAILED_PRECONDITION,
                  "job " + std::to_string(ref.job_id()) + " is not leased to '" + ref.owner() +
                      "' (lease expired and requeued, or the job ended); drop it");
}

// Runs a handler body, after the caller's token (a rejected call reads and stores nothing);
// database and decode failures become INTERNAL / INVALID_ARGUMENT.
template <class F>
Status guarded(const WorkerService::AuthCheck& auth, const grpc::ServerContext* ctx, const v1::WorkerJobRef* ref, F&& f) {
    if (auth) {
        if (Status a = auth(ctx); !a.ok()) return a;
    }
    try {
        return f();
    } catch (const LeaseLost&) {
        return leaseLost(*ref);
    } catch (const dem::CodecError& e) {
        return Status(StatusCode::INVALID_ARGUMENT, std::string("payload does not decode: ") + e.what());
    } catch (const std::exception& e) {
        return Status(StatusCode::INTERNAL, e.what());
    }
}

}  // namespace

WorkerService::WorkerService(JobQueue& queue, SampleHub& hub, ProgressBoard& progress, RunnerOptions options,
                             AuthCheck auth, std::function<void()> wake)
    : m_queue(queue),
      m_store(queue.store()),
      m_hub(hub),
      m_progress(progress),
      m_options(options),
      m_auth(std::move(auth)),
      m_wake(std::move(wake)) {}

void WorkerService::requireLease(Connection& c, const v1::WorkerJobRef& ref) {
    if (!records::holdsLease(c, ref.job_id(), ref.owner())) throw LeaseLost("lease lost");
}

Status WorkerService::checkLease(const v1::WorkerJobRef& ref) {
    auto r = m_store.read();
    if (!records::holdsLease(*r, ref.job_id(), ref.owner())) return leaseLost(ref);
    return Status::OK;
}

void WorkerService::closeLog(uint64_t job_id) {
    std::shared_ptr<SampleLog> log;
    {
        std::lock_guard lock(m_mutex);
        auto it = m_logs.find(job_id);
        if (it == m_logs.end()) return;
        log = it->second;
        m_logs.erase(it);
    }
    log->markCommitted(log->next());
    log->finish();
    m_hub.close(job_id, log);
}

Status WorkerService::LeaseJob(grpc::ServerContext* ctx, const v1::WorkerLeaseRequest* req, v1::WorkerLeaseReply* reply) {
    return guarded(m_auth, ctx, nullptr, [&]() -> Status {
        if (req->owner().rfind(kOwnerPrefix, 0) != 0 || req->owner().size() > 200)
            return Status(StatusCode::INVALID_ARGUMENT, "owner '" + req->owner() + "' must start with '" + kOwnerPrefix +
                                                            "' and be at most 200 characters");
        const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(std::clamp<int64_t>(req->wait_ms(), 0, 10'000));
        std::optional<JobRow> job;
        while (true) {
            uint64_t seen = m_queue.version();
            job = m_queue.lease(req->owner(), m_options.lease_ttl);
            if (job || std::chrono::steady_clock::now() >= deadline || ctx->IsCancelled()) break;
            m_queue.waitForChange(seen, std::chrono::milliseconds(500));
        }
        if (!job) {
            reply->set_leased(false);
            return Status::OK;
        }
        reply->set_leased(true);
        reply->set_job_id(job->id);
        reply->set_attempt(job->attempts);
        reply->set_spec(job->spec);
        reply->set_lease_ttl_ms(m_options.lease_ttl.count());
        reply->set_heartbeat_interval_ms(m_options.heartbeat_interval.count());
        reply->set_checkpoint_every_cycles(m_options.checkpoint_every_cycles);
        reply->set_sample_batch(static_cast<int>(m_options.sample_batch));
        try {
            v1::JobSpec spec;
            if (!spec.ParseFromString(job->spec)) throw std::runtime_error("stored spec does not parse");
            if (auto ck = loadCheckpoint(m_store, job->id)) reply->set_checkpoint(*ck);
            if (spec.has_oscillation()) {
                SourceState source = loadSource(m_store, spec.oscillation());
                reply->set_source_state(dem::encodeState(source.world));
                uint64_t first_seq = 0;
                if (!reply->checkpoint().empty()) first_seq = dem::decodeOscillationCheckpoint(reply->checkpoint()).next_seq;
                reply->set_first_seq(first_seq);
                // The interrupted attempt's samples after the checkpoint are regenerated (as locally).
                m_store.write([&](Connection& c) { records::dropSamplesFrom(c, job->id, first_seq); }).get();
                auto log = m_hub.open(job->id, first_seq);
                std::lock_guard lock(m_mutex);
                m_logs[job->id] = log;
            }
        } catch (const std::exception& e) {
            // The job cannot start anywhere (missing source state...): fail it as a local run would.
            std::string msg = e.what();
            spdlog::error("job {}: failed: {}", job->id, msg);
            m_store.write([&](Connection& c) { JobQueue::setTerminal(c, job->id, JobState::Failed, msg); }).get();
            m_queue.notifyChanged();
            if (m_wake) m_wake();
            reply->Clear();
            reply->set_leased(false);
            return Status::OK;
        }
        spdlog::info("job {}: leased to {} (attempt {})", job->id, req->owner(), job->attempts);
        return Status::OK;
    });
}

Status WorkerService::Heartbeat(grpc::ServerContext* ctx, const v1::WorkerHeartbeatRequest* req,
                                v1::WorkerHeartbeatReply* reply) {
    return guarded(m_auth, ctx, &req->job(), [&]() -> Status {
        if (Status s = checkLease(req->job()); !s.ok()) return s;
        v1::Progress p;
        if (!p.ParseFromString(req->progress())) return Status(StatusCode::INVALID_ARGUMENT, "progress does not parse");
        m_progress.set(req->job().job_id(), p);
        m_queue.heartbeat(req->job().job_id(), req->job().owner(), m_options.lease_ttl, req->progress());
        m_queue.notifyChanged();
        auto job = m_queue.get(req->job().job_id());
        reply->set_cancel_requested(job && job->cancel_requested);
        return Status::OK;
    });
}

Status WorkerService::PostSamples(grpc::ServerContext* ctx, const v1::WorkerSamplesRequest* req, v1::WorkerAck*) {
    return guarded(m_auth, ctx, &req->job(), [&]() -> Status {
        if (Status s = checkLease(req->job()); !s.ok()) return s;
        const uint64_t id = req->job().job_id();
        std::shared_ptr<SampleLog> log;
        {
            std::lock_guard lock(m_mutex);
            auto it = m_logs.find(id);
            if (it != m_logs.end()) log = it->second;
        }
        auto samples = std::make_shared<std::vector<dem::LoopSample>>();
        for (const auto& w : req->samples()) {
            const dem::LoopSample s = toCore(w);
            if (log && s.seq != log->next())
                return Status(StatusCode::INVALID_ARGUMENT, "sample seq " + std::to_string(s.seq) + " out of order, expected " +
                                                                std::to_string(log->next()));
            if (log) log->append(s);
            samples->push_back(s);
        }
        auto cycles = std::make_shared<std::vector<dem::CycleModuli>>();
        for (const auto& m : req->cycles()) cycles->push_back(toCore(m));
        uint64_t through = samples->empty() ? 0 : samples->back().seq + 1;
        // Posted, not awaited: the same writer-queue order as a local run's samples.
        m_store.post(
            [samples, cycles, id](Connection& c) {
                records::saveSamples(c, id, *samples);
                for (const auto& m : *cycles) records::saveCycle(c, id, m);
            },
            [log, through](std::exception_ptr e) {
                if (!e && log && through > 0) log->markCommitted(through);
            });
        return Status::OK;
    });
}

Status WorkerService::PostCheckpoint(grpc::ServerContext* ctx, const v1::WorkerCheckpointRequest* req, v1::WorkerAck*) {
    return guarded(m_auth, ctx, &req->job(), [&]() -> Status {
        // Acknowledged = committed: a worker that is killed after this reply resumes from here.
        m_store
            .write([&](Connection& c) {
                requireLease(c, req->job());
                records::saveCheckpoint(c, req->job().job_id(), req->data(), req->next_seq());
            })
            .get();
        return Status::OK;
    });
}

Status WorkerService::PostState(grpc::ServerContext* ctx, const v1::WorkerStateRequest* req, v1::WorkerAck*) {
    return guarded(m_auth, ctx, &req->job(), [&]() -> Status {
        dem::WorldState st = dem::decodeState(req->state());
        m_store
            .write([&](Connection& c) {
                requireLease(c, req->job());
                const dem::RelaxationRecord relax = relaxationOf(*req);
                saveRunState(c, StateOrigin::Prepared, req->job().job_id(), req->phi(), st, req->pressure(), req->z(),
                             req->state(), &relax);
            })
            .get();
        return Status::OK;
    });
}

Status WorkerService::FinishJob(grpc::ServerContext* ctx, const v1::WorkerFinishRequest* req, v1::WorkerAck*) {
    const uint64_t id = req->job().job_id();
    Status st = guarded(m_auth, ctx, &req->job(), [&]() -> Status {
        switch (req->outcome()) {
        case v1::WorkerFinishRequest::SUCCEEDED: {
            auto row = m_queue.get(id);
            if (!row) return leaseLost(req->job());
            v1::JobSpec spec;
            if (!spec.ParseFromString(row->spec)) throw std::runtime_error("stored spec does not parse");
            // The worker's last report (every step done); a worker of an older build sends none,
            // and then its last heartbeat's stands in.
            v1::Progress last = m_progress.get(id).value_or(v1::Progress());
            if (!req->final_progress().empty() && !last.ParseFromString(req->final_progress()))
                return Status(StatusCode::INVALID_ARGUMENT, "final_progress does not parse");
            const std::string final_progress = finishedProgress(last, spec.has_oscillation());
            // The worker ran it: its build is the provenance (an older worker's says "unknown").
            const RunIdentity who{req->engine_version(), req->git_revision()};
            if (spec.has_oscillation()) {
                dem::OscillationCheckpoint end = dem::decodeOscillationCheckpoint(req->final_checkpoint());
                dem::OscillationSpec ospec = toCore(spec.oscillation());
                SourceState source = loadSource(m_store, spec.oscillation());
                std::string final_data = dem::encodeState(end.world);
                m_store
                    .write([&](Connection& c) {
                        requireLease(c, req->job());
                        writeOscillationResult(c, id, source, ospec, end.partial, end.world, final_data, req->final_pressure(),
                                               req->final_z(), final_progress, who);
                    })
                    .get();
                spdlog::info("job {}: oscillation finished on {}, G' = {:.6g}, G'' = {:.6g}", id, req->job().owner(),
                             end.partial.storage_modulus, end.partial.loss_modulus);
            } else {
                m_store
                    .write([&](Connection& c) {
                        requireLease(c, req->job());
                        recordProvenance(c, id, preparationSeed(row->spec), who);
                        JobQueue::endRun(c, id, JobState::Succeeded, "", &final_progress);
                    })
                    .get();
                spdlog::info("job {}: preparation finished on {}", id, req->job().owner());
            }
            return Status::OK;
        }
        case v1::WorkerFinishRequest::FAILED:
        case v1::WorkerFinishRequest::CANCELLED: {
            bool failed = req->outcome() == v1::WorkerFinishRequest::FAILED;
            std::string msg = failed ? req->error() + " (on " + req->job().owner() + ")" : "cancelled by request";
            m_store
                .write([&](Connection& c) {
                    requireLease(c, req->job());
                    JobQueue::endRun(c, id, failed ? JobState::Failed : JobState::Cancelled, msg);
                })
                .get();
            spdlog::info("job {}: {}", id, msg);
            return Status::OK;
        }
        case v1::WorkerFinishRequest::RELEASED:
            m_store
                .write([&](Connection& c) {
                    requireLease(c, req->job());
                    JobQueue::requeue(c, id);
                })
                .get();
            spdlog::info("job {}: released by {} (checkpointed) and requeued", id, req->job().owner());
            return Status::OK;
        default:
            return Status(StatusCode::INVALID_ARGUMENT, "outcome " + std::to_string(req->outcome()) +
                                                            " not allowed; SUCCEEDED, FAILED, CANCELLED or RELEASED");
        }
    });
    // A stale worker (its lease lost, the job perhaps leased again) must not close the live log
    // or progress of the current attempt.
    bool current = st.ok();
    if (!current && st.error_code() == StatusCode::FAILED_PRECONDITION) {
        auto row = m_queue.get(id);
        current = !row || row->state != JobState::Running;
    }
    if (current && req->outcome() != v1::WorkerFinishRequest::OUTCOME_UNSPECIFIED) {
        closeLog(id);
        m_progress.erase(id);
        m_queue.notifyChanged();
        if (m_wake) m_wake();
    }
    return st;
}

}  // namespace shearjam
