// shearjam.v1.Workers (proto/shearjam/v1/worker.proto): the daemon side of remote workers
// (shearjam-worker, started by the SlurmExecutor). A worker leases a job through the same
// JobQueue::lease as a local worker thread, and what it posts is written with the same calls
// as a local run (records.h; executor.h: saveRunState, writeOscillationResult), so a job's
// rows do not depend on where it ran. Every call after LeaseJob is checked against the lease: a
// worker whose lease expired (and whose job was requeued) gets FAILED_PRECONDITION and drops it.
#pragma once

#include <functional>
#include <map>
#include <memory>
#include <mutex>

#include "executor.h"
#include "queue.h"
#include "sample_log.h"
#include "shearjam/v1/worker.grpc.pb.h"

namespace shearjam {

class WorkerService final : public shearjam::v1::Workers::Service {
public:
    using AuthCheck = std::function<grpc::Status(const grpc::ServerContext*)>;
    // `wake` is called when a job ends or goes back to the queue (its dependents or itself may run).
    WorkerService(JobQueue& queue, SampleHub& hub, ProgressBoard& progress, RunnerOptions options, AuthCheck auth,
                  std::function<void()> wake);

    grpc::Status LeaseJob(grpc::ServerContext* ctx, const shearjam::v1::WorkerLeaseRequest* req,
                          shearjam::v1::WorkerLeaseReply* reply) override;
    grpc::Status Heartbeat(grpc::ServerContext* ctx, const shearjam::v1::WorkerHeartbeatRequest* req,
                           shearjam::v1::WorkerHeartbeatReply* reply) override;
    grpc::Status PostSamples(grpc::ServerContext* ctx, const shearjam::v1::WorkerSamplesRequest* req,
                             shearjam::v1::WorkerAck* reply) override;
    grpc::Status PostCheckpoint(grpc::ServerContext* ctx, const shearjam::v1::WorkerCheckpointRequest* req,
                                shearjam::v1::WorkerAck* reply) override;
    grpc::Status PostState(grpc::ServerContext* ctx, const shearjam::v1::WorkerStateRequest* req,
                           shearjam::v1::WorkerAck* reply) override;
    grpc::Status FinishJob(grpc::ServerContext* ctx, const shearjam::v1::WorkerFinishRequest* req,
                           shearjam::v1::WorkerAck* reply) override;

    // Every lease owner given out here starts with this.
    static constexpr const char* kOwnerPrefix = "slurm/";

private:
    grpc::Status checkLease(const shearjam::v1::WorkerJobRef& ref);
    // Inside a writer transaction: throws LeaseLost unless the job is RUNNING and leased to ref.owner.
    static void requireLease(Connection& c, const shearjam::v1::WorkerJobRef& ref);
    void closeLog(uint64_t job_id);

    JobQueue& m_queue;
    Store& m_store;
    SampleHub& m_hub;
    ProgressBoard& m_progress;
    RunnerOptions m_options;
    AuthCheck m_auth;
    std::function<void()> m_wake;
    std::mutex m_mutex;
    std::map<uint64_t, std::shared_ptr<SampleLog>> m_logs;  // live logs of remote runs (StreamLoop)
};

}  // namespace shearjam
