// Running jobs. An Executor leases runnable jobs from the JobQueue and runs them with a JobRunner:
// the LocalExecutor with worker threads in this process. The SlurmExecutor (slurm_executor.h)
// starts remote workers whose calls (worker_service.h) go through the same queue calls (lease,
// heartbeat, setTerminal, requeue) and the same row writers below (on records.h); the lease
// owner names who holds a job.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "queue.h"
#include "dem/protocols.h"
#include "sample_log.h"
#include "shearjam/v1/shearjam.pb.h"
#include "store.h"

namespace shearjam {

// Latest in-memory progress of running jobs (WatchJob, GetJob); the database gets it throttled
// with the heartbeats.
// What a finished job shows: its last progress report with fraction 1 and no ETA (and, for an
// oscillation, every cycle done). Used by the local runner and for jobs finished by remote workers.
std::string finishedProgress(shearjam::v1::Progress last, bool whole_cycles);

class ProgressBoard {
public:
    void set(uint64_t job_id, const shearjam::v1::Progress& p);
    std::optional<shearjam::v1::Progress> get(uint64_t job_id) const;
    void erase(uint64_t job_id);

private:
    mutable std::mutex m_mutex;
    std::map<uint64_t, shearjam::v1::Progress> m_progress;
};

struct RunnerOptions {
    int threads_per_job = 1;
    int checkpoint_every_cycles = 1;
    std::chrono::milliseconds lease_ttl{60'000};
    std::chrono::milliseconds heartbeat_interval{5'000};
    std::size_t sample_batch = 256;  // loop samples per database write
};

// Why a run should stop; the protocols poll it through their StopToken (every ~1000 steps).
struct JobControl {
    std::atomic<bool> cancel{false};    // the user cancelled: the job ends CANCELLED
    std::atomic<bool> shutdown{false};  // the daemon stops: checkpoint and requeue
    bool stopRequested() const { return cancel.load(std::memory_order_relaxed) || shutdown.load(std::memory_order_relaxed); }
};

// The database side of a run, shared by the JobRunner and the remote workers' service (issue 8),
// so that a remote run's rows are written exactly as a local run's.
struct SourceState {
    dem::WorldState world;
    uint64_t n = 0, seed = 0;
    double mu = 0, phi = 0;
};
// The placement seed of a stored preparation spec (0 for any other spec).
uint64_t preparationSeed(const std::string& spec_bytes);
// The prepared (or imported) state an oscillation starts from, with the metadata of its results row.
SourceState loadSource(Store& store, const shearjam::v1::OscillationSpec& spec);
std::optional<std::string> loadCheckpoint(Store& store, uint64_t job_id);
// A prepared or final state of a run (its phi_actual and n from `st`).
// `relaxation`: how a prepared state was relaxed (null for final states).
void saveRunState(Connection& c, StateOrigin origin, uint64_t job_id, double phi, const dem::WorldState& st,
                  double pressure, double z, const std::string& data, const dem::RelaxationRecord* relaxation = nullptr);
// A new preparation job whose spec is a stored preparation's but for its targets (MODEL.md §7,
// "Extending a preparation"): its first checkpoint, written in the transaction that inserts it,
// is the compression right after emitting the latest state of `sources` whose increment comes
// before `spec`'s first target, so that it continues from there rather than from the placement
// (the same bits). Returns the phi it starts from, or nothing (no usable state: it starts afresh).
std::optional<double> startFromStoredState(Connection& c, uint64_t job_id, const v1::PreparationSpec& spec,
                                           const std::vector<uint64_t>& sources);

// Which binary ran a job: its provenance (records.h ProvenanceRecord).
struct RunIdentity {
    std::string engine_version, git_revision;
};
// This process's (SHEARJAM_ENGINE_VERSION, the build's git revision).
RunIdentity thisBinary();
// The provenance of a job that succeeded: its spec hash, `who`, the seed and its canonical spec
// as JSON, in the transaction that ends it.
void recordProvenance(Connection& c, uint64_t job_id, uint64_t seed, const RunIdentity& who);
// The results row, the per-cycle rows, the final state, the provenance; drops the checkpoint,
// stores the final progress; SUCCEEDED.
void writeOscillationResult(Connection& c, uint64_t job_id, const SourceState& source, const dem::OscillationSpec& spec,
                            const dem::OscillationResult& r, const dem::WorldState& final_state,
                            const std::string& final_data, double final_pressure, double final_z,
                            const std::string& final_progress, const RunIdentity& who);

class JobRunner {
public:
    JobRunner(JobQueue& queue, SampleHub& hub, ProgressBoard& progress, RunnerOptions options);
    // Runs a leased job to its end (terminal state, or requeued with a checkpoint on shutdown).
    // Never throws: failures become FAILED with the error message.
    void run(const JobRow& job, JobControl& control, const std::string& owner);

private:
    class StoreSink;  // the store side of a run (executor.cc)
    // The serialized Progress a finished job keeps.
    std::string finalProgress(uint64_t job_id, bool whole_cycles) const;

    JobQueue& m_queue;
    Store& m_store;
    SampleHub& m_hub;
    ProgressBoard& m_progress;
    RunnerOptions m_options;
};

class Executor {
public:
    virtual ~Executor() = default;
    virtual void start() = 0;
    // New work may be runnable (a submission, a finished dependency).
    virtual void wake() = 0;
    // Stops a running job within a second; it ends CANCELLED.
    virtual void cancel(uint64_t job_id) = 0;
    // Checkpoints and requeues the running jobs, then returns (the daemon is stopping).
    virtual void shutdown() = 0;
    virtual int runningCount() const = 0;
    // The lease owner prefix of this executor's jobs.
    virtual std::string ownerPrefix() const = 0;
};

class LocalExecutor : public Executor {
public:
    LocalExecutor(JobQueue& queue, JobRunner& runner, int workers);
    ~LocalExecutor() override;
    void start() override;
    void wake() override;
    void cancel(uint64_t job_id) override;
    void shutdown() override;
    int runningCount() const override;
    std::string ownerPrefix() const override { return m_prefix; }

private:
    void workerLoop(int index);

    JobQueue& m_queue;
    JobRunner& m_runner;
    int m_workers;
    std::string m_prefix;
    mutable std::mutex m_mutex;
    std::condition_variable m_cv;
    bool m_stop = false;
    uint64_t m_wakes = 0;
    std::map<uint64_t, JobControl*> m_running;
    std::vector<std::thread> m_threads;
};

}  // namespace shearjam
