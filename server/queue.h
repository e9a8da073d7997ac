// The job queue. The database is the record: states, priorities, dependencies and leases live in
// the jobs table, and every transition is one writer transaction. An Executor leases runnable jobs
// from here (local worker threads now; remote Slurm workers later through the same lease calls).
//
// States QUEUED -> RUNNING -> SUCCEEDED | FAILED | CANCELLED. Runnable = QUEUED, not a sweep, and
// every dependency SUCCEEDED; order = priority DESC, then id (FIFO within a priority). A failed
// or cancelled job fails its queued dependents (recursively), naming itself. A sweep's state
// follows its members.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <optional>
#include <string>
#include <vector>

#include "records.h"
#include "store.h"

namespace shearjam {

// One job of a submission. Indices refer to earlier entries of the same plan.
struct NewJob {
    JobKind kind = JobKind::Preparation;
    int parent = -1;                  // plan index of the sweep creating it
    std::vector<int> depends_on_plan; // plan indices
    std::vector<uint64_t> depends_on; // existing job ids
    // Builds the canonical spec bytes once the ids of earlier plan entries are known (a sweep's
    // points reference their preparation's id).
    std::function<std::string(const std::vector<uint64_t>& ids)> spec;
    // Runs in the submission's transaction right after the job is inserted (not when it is
    // deduplicated), before any executor can lease it: e.g. its first checkpoint.
    std::function<void(Connection& c, uint64_t id)> on_insert;
};

struct SubmitPlan {
    std::vector<NewJob> jobs;  // jobs[0] is what the client submitted
    int priority = 0;
    bool force_rerun = false;
};

struct SubmitOutcome {
    std::vector<uint64_t> ids;      // per plan entry
    std::vector<bool> deduplicated; // per plan entry
};

class QueueFull : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};
class UnknownDependency : public std::runtime_error {
public:
    using std::runtime_error::runtime_error;
};

class JobQueue {
public:
    JobQueue(Store& store, std::string engine_version, uint32_t max_queue);

    // Commits the plan (dedup by spec hash + engine version unless force_rerun) and returns after
    // COMMIT. Throws QueueFull / UnknownDependency.
    SubmitOutcome submit(const SubmitPlan& plan);

    // Leases the next runnable job to `owner` (RUNNING, attempts + 1, lease until now + ttl).
    std::optional<JobRow> lease(const std::string& owner, std::chrono::milliseconds ttl);
    // Renews a lease; false if the job is no longer leased to `owner`.
    void heartbeat(uint64_t id, const std::string& owner, std::chrono::milliseconds ttl, const std::string& progress);

    // Transitions, for composing with other writes in one writer transaction. setTerminal also
    // moves the job's sweeps and fails its queued dependents; endRun is a run's end as the
    // runners write it (the checkpoint dropped with it, the stored progress replaced when given).
    static void setTerminal(Connection& c, uint64_t id, JobState state, const std::string& error);
    static void endRun(Connection& c, uint64_t id, JobState state, const std::string& error,
                       const std::string* final_progress = nullptr);

    // A run's end (FAILED or CANCELLED; a cancel also drops the checkpoint), written as an
    // essential write (store.h). If even that cannot be written (the disk is full beyond the
    // reserve), the end is kept in memory: get() and list() show it at once, and it is written when
    // the store has space again (onSpaceBack). Never throws.
    void recordEnd(uint64_t id, JobState state, const std::string& error);
    // The store has space again: writes the ends kept in memory. Runs on the writer thread (it posts).
    void onSpaceBack();
    // Ends kept in memory, not yet written.
    std::size_t unwrittenEnds() const;
    static void requeue(Connection& c, uint64_t id);

    // Cancels: QUEUED jobs at once; RUNNING ones get cancel_requested and are returned so that the
    // executor can stop them. A sweep cancels its own unfinished members.
    std::vector<uint64_t> cancel(uint64_t id);

    // Reorders the queue: a QUEUED job gets `priority`; a sweep that has not finished gets it with
    // the QUEUED members it created (as cancel: a point shared with another sweep is left alone).
    // One writer transaction, so a job cannot be leased between the check and the change.
    // nullopt: no such job. Otherwise the job's kind and state as the transaction found them, and
    // how many rows changed (0 for a RUNNING or finished job: nothing was written).
    struct PriorityChange {
        JobKind kind = JobKind::Preparation;
        JobState state = JobState::Queued;
        int changed = 0;
    };
    std::optional<PriorityChange> setPriority(uint64_t id, int priority);

    // Startup recovery: RUNNING jobs whose owner starts with `dead_owner_prefix` (a previous local
    // daemon) or whose lease expired go back to QUEUED; those with a cancel request are CANCELLED.
    int recover(const std::string& dead_owner_prefix);
    // Lease reaper (remote workers): RUNNING jobs whose lease expired and whose owner does not
    // start with `live_prefix` are requeued.
    int requeueExpired(const std::string& live_prefix);

    // Reads.
    std::optional<JobRow> get(uint64_t id);
    std::vector<JobRow> list(const JobFilter& f);
    std::vector<uint64_t> members(uint64_t sweep_id);
    std::size_t activeCount();

    // Change notification (any job): version increments on every committed transition.
    void notifyChanged();
    uint64_t version() const;
    void waitForChange(uint64_t seen, std::chrono::milliseconds timeout) const;

    const std::string& engineVersion() const { return m_engine_version; }
    Store& store() { return m_store; }

private:
    Store& m_store;
    std::string m_engine_version;
    uint32_t m_max_queue;
    struct PendingEnd {
        JobState state;
        std::string error;
        int64_t finished_ms;
    };
    void overlay(JobRow& row) const;
    // An Essential write (never shed under load) that wakes the waiters once committed.
    template <class F>
    auto writeEssentialAndNotify(F&& f);

    mutable std::mutex m_mutex;
    mutable std::condition_variable m_cv;
    uint64_t m_version = 0;
    std::map<uint64_t, PendingEnd> m_pending_ends;  // guarded by m_mutex
};

}  // namespace shearjam
