// The Slurm executor (issue 8): jobs run in shearjam-worker processes that Slurm starts. When
// runnable jobs exist that no live worker will pick up, it submits one sbatch job array of
// workers (deploy/slurm/shearjam-worker.sbatch, throttled with %K); the workers lease jobs back
// through shearjam.v1.Workers (worker_service.h). Slurm is polled rarely and in one batch (one
// squeue for all our array ids); an id squeue no longer knows has finished. The daemon's
// database stays the record: leases, checkpoints and results live in it, and a worker that
// vanishes leaves a lease that expires and is requeued by the daemon's reaper.
#pragma once

#include <condition_variable>
#include <map>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "executor.h"
#include "queue.h"

namespace shearjam {

struct SlurmOptions {
    std::string server_address;  // what workers connect to (host:port of this daemon)
    std::string token_file;      // passed to workers (SHEARJAM_TOKEN_FILE); must be readable on the nodes
    std::string tls_ca;          // passed to workers (SHEARJAM_TLS_CA), optional
    std::string batch_script;    // deploy/slurm/shearjam-worker.sbatch
    std::string worker;          // the shearjam-worker binary as the nodes see it (SHEARJAM_WORKER)
    std::string partition;       // empty: the cluster's default
    int max_parallel = 8;        // K of --array=0-(n-1)%K
    int max_array = 1000;        // most tasks per submitted array
    int cpus_per_task = 1;
    std::string time_limit = "04:00:00";
    std::string extra_args;      // appended to sbatch, split on whitespace
    std::string log_dir;         // worker logs (--output); empty: the daemon's working directory
    std::chrono::milliseconds poll_interval{10'000};
    // Lease of a worker's job: a worker that dies without releasing it (SIGKILL, node failure)
    // holds it this long; heartbeats come every min(5 s, ttl / 3).
    std::chrono::milliseconds lease_ttl{60'000};
};

class SlurmExecutor : public Executor {
public:
    SlurmExecutor(JobQueue& queue, SlurmOptions options);
    ~SlurmExecutor() override;
    void start() override;
    void wake() override;
    // Workers see the cancel request in their next heartbeat's reply (within the heartbeat interval).
    void cancel(uint64_t job_id) override;
    // Cancels our arrays in Slurm (their workers are told to stop by SIGTERM: they checkpoint and
    // release what they can; leases they cannot release expire and are requeued at the next start).
    void shutdown() override;
    int runningCount() const override;
    // No lease is ever owned by this prefix: the reaper requeues every expired worker lease.
    std::string ownerPrefix() const override { return m_prefix; }

    // sbatch command line for an array of n workers (exposed for tests and logs).
    std::vector<std::string> sbatchCommand(int n) const;

private:
    void loop();
    void pollSlurm();
    int runnableCount();
    int leasedCount();
    void submit(int n);

    JobQueue& m_queue;
    SlurmOptions m_options;
    std::string m_prefix;
    mutable std::mutex m_mutex;
    std::condition_variable m_cv;
    bool m_stop = false;
    uint64_t m_wakes = 0;
    std::map<std::string, int> m_arrays;  // array job id -> tasks pending or running at the last poll
    std::chrono::steady_clock::time_point m_last_poll{};
    std::thread m_thread;
};

// Runs argv (no shell), returns exit status and stdout; stderr goes to the returned text too.
struct CommandResult {
    int status = -1;
    std::string output;
};
CommandResult runCommand(const std::vector<std::string>& argv);

}  // namespace shearjam
