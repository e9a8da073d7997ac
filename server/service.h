// The shearjam.v1.ShearJam gRPC service (synchronous API: each call runs on a gRPC thread; the
// streaming handlers follow route_guide's ListFeatures and wait on condition variables with short
// timeouts so that cancellation and shutdown are noticed within ~200 ms).
#pragma once

#include <atomic>

#include "auth.h"
#include "convert.h"
#include "executor.h"
#include "queue.h"
#include "sample_log.h"
#include "shearjam/v1/shearjam.grpc.pb.h"
#include "store.h"

namespace shearjam {

struct ServiceContext {
    Store& store;
    JobQueue& queue;
    Executor& executor;
    SampleHub& hub;
    ProgressBoard& progress;
    Limits limits;
    int workers = 1;
    TokenCheck auth;  // checked first by every shearjam.v1 handler (not by grpc.health.v1)
};

class ShearJamService final : public v1::ShearJam::Service {
public:
    explicit ShearJamService(ServiceContext ctx) : m_ctx(ctx) {}
    // Streams end with UNAVAILABLE from here on.
    void beginShutdown() { m_shutdown = true; }

    grpc::Status GetServerInfo(grpc::ServerContext*, const v1::GetServerInfoRequest*, v1::GetServerInfoResponse*) override;
    grpc::Status SubmitJob(grpc::ServerContext*, const v1::SubmitJobRequest*, v1::SubmitJobResponse*) override;
    grpc::Status GetJob(grpc::ServerContext*, const v1::GetJobRequest*, v1::Job*) override;
    grpc::Status ListJobs(grpc::ServerContext*, const v1::ListJobsRequest*, v1::ListJobsResponse*) override;
    grpc::Status CancelJob(grpc::ServerContext*, const v1::CancelJobRequest*, v1::Job*) override;
    grpc::Status SetPriority(grpc::ServerContext*, const v1::SetPriorityRequest*, v1::Job*) override;
    grpc::Status WatchJob(grpc::ServerContext*, const v1::WatchJobRequest*, grpc::ServerWriter<v1::JobEvent>*) override;
    grpc::Status StreamLoop(grpc::ServerContext*, const v1::StreamLoopRequest*, grpc::ServerWriter<v1::LoopSample>*) override;
    grpc::Status QueryResults(grpc::ServerContext*, const v1::QueryResultsRequest*, v1::QueryResultsResponse*) override;
    grpc::Status Bisect(grpc::ServerContext*, const v1::BisectRequest*, v1::BisectResponse*) override;
    grpc::Status QueryEnsemble(grpc::ServerContext*, const v1::QueryEnsembleRequest*, v1::QueryEnsembleResponse*) override;
    grpc::Status GetState(grpc::ServerContext*, const v1::GetStateRequest*, v1::GetStateResponse*) override;
    grpc::Status ListStates(grpc::ServerContext*, const v1::ListStatesRequest*, v1::ListStatesResponse*) override;
    grpc::Status GetForceChains(grpc::ServerContext*, const v1::GetForceChainsRequest*, v1::GetForceChainsResponse*) override;
    grpc::Status ImportState(grpc::ServerContext*, const v1::ImportStateRequest*, v1::ImportStateResponse*) override;
    grpc::Status GetPhaseDiagram(grpc::ServerContext*, const v1::GetPhaseDiagramRequest*, v1::GetPhaseDiagramResponse*) override;

private:
    bool jobToProto(uint64_t id, v1::Job* out);
    void jobToProto(const JobRow& row, v1::Job* out);

    // A slot of --max-streams, released when the stream ends; an empty slot: refused.
    struct StreamSlot {
        std::atomic<int>* open = nullptr;
        StreamSlot(std::atomic<int>& n, int max);
        ~StreamSlot();
        StreamSlot(const StreamSlot&) = delete;
        StreamSlot& operator=(const StreamSlot&) = delete;
        explicit operator bool() const { return open != nullptr; }
    };
    grpc::Status tooManyStreams() const;

    ServiceContext m_ctx;
    std::atomic<bool> m_shutdown{false};
    std::atomic<int> m_open_streams{0};
};

}  // namespace shearjam
