// The records layer: every SQL statement of the daemon outside the schema (store.cc migrations).
// Typed calls on a Connection, so that a caller composes several of them in one writer
// transaction (Store::write / post) or reads them on one snapshot (Store::read). Handlers,
// the queue and the run driver decide; this layer only stores and finds. It knows the schema
// and core types, never protobuf: bytes that are protobuf messages (a job's spec, its progress)
// pass through as blobs.
//
// Adding a query: a typed function here (a struct for a row with more than a few columns), its
// SQL in records_jobs.cc (jobs, dependencies, sweeps, leases) or records_results.cc (states,
// checkpoints, samples, cycles, results). Bound values are typed; enum values are written as
// their integers only inside this layer.
#pragma once

#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "dem/protocols.h"
#include "store.h"

namespace shearjam {

// Numeric values equal to shearjam.v1.JobState / JobKind / StateOrigin (stored as such).
enum class JobState : int { Queued = 1, Running = 2, Succeeded = 3, Failed = 4, Cancelled = 5 };
enum class JobKind : int { Preparation = 1, Oscillation = 2, Sweep = 3 };
enum class StateOrigin : int { Prepared = 1, Imported = 2, Final = 3 };

inline bool isTerminal(JobState s) { return s == JobState::Succeeded || s == JobState::Failed || s == JobState::Cancelled; }

struct JobRow {
    uint64_t id = 0;
    JobKind kind = JobKind::Preparation;
    JobState state = JobState::Queued;
    std::string spec;  // canonical serialized shearjam.v1.JobSpec
    std::string spec_hash, engine_version;
    int priority = 0;
    uint64_t parent_id = 0;
    int attempts = 0;
    std::string error;
    int64_t created_ms = 0, started_ms = 0, finished_ms = 0;
    std::string progress;  // serialized shearjam.v1.Progress (may be empty)
    std::string lease_owner;
    int64_t lease_heartbeat_ms = 0, lease_expires_ms = 0;
    bool cancel_requested = false;
    std::vector<uint64_t> depends_on;
};

struct JobFilter {
    std::vector<JobState> states;
    std::vector<JobKind> kinds;
    uint64_t parent_id = 0;  // members of this sweep
    uint64_t after_id = 0;
    int limit = 100;
};

// A stored state (the states table). `data` is dem::encodeState's bytes (only when asked for).
struct StateRecord {
    uint64_t id = 0;
    StateOrigin origin = StateOrigin::Prepared;
    uint64_t job_id = 0;   // 0 for an imported state
    double phi = 0;        // the requested phi (preparation target) or the measured one
    double phi_actual = 0; // of the stored disks (written, not read back)
    uint64_t n = 0;
    std::string name;
    double pressure = 0, z = 0;
    dem::RelaxationRecord relaxation;  // prepared states only
    std::string data;
};

// A stored cycle: the three noise columns are NULL for cycles stored before schema 2.
struct CycleRecord {
    dem::CycleModuli moduli;
    bool has_noise = false, has_pressure_mean = false, has_pressure_spread = false;
};

// A results row: an oscillation's moduli with the metadata of its source.
struct ResultRecord {
    uint64_t job_id = 0;
    uint64_t sweep_id = 0;  // jobs.parent_id (read only)
    uint64_t n = 0, seed = 0;
    double mu = 0, phi = 0, gamma0_initial = 0, gamma0_probe = 0, theta = 0, omega = 0;
    double storage_modulus = 0, loss_modulus = 0, viscosity = 0;
    double stress_anisotropy = 0, fabric_anisotropy = 0, z = 0, z_nonrattler = 0, pressure = 0, shear_stress = 0;
    uint64_t steps = 0;
    double dt = 0;
    std::optional<dem::ModulusQuality> quality;  // unset: stored before quality was measured
};

// Where a job's results and states come from (docs/CLIENTS.md, "Provenance"). Written when a job
// succeeds, by the binary that ran it (records::saveProvenance); read back with the job's own
// spec hash, engine version and spec bytes, so that a job finished before provenance was
// recorded still has those (recorded = false, git revision and canonical spec empty).
struct ProvenanceRecord {
    uint64_t job_id = 0;
    std::string spec_hash, engine_version, git_revision;
    std::optional<uint64_t> seed;  // unset: not recorded
    std::string canonical_spec;    // JSON; empty: not recorded
    std::string spec;              // the job's canonical serialized shearjam.v1.JobSpec (read only)
    bool recorded = false;
};

struct ValueRange {
    std::optional<double> min, max;  // inclusive bounds; unset: open
};
struct ResultFilter {
    uint64_t after_job_id = 0;
    uint64_t sweep_id = 0;  // 0: any
    ValueRange phi, gamma0_initial, theta, mu, n, omega;
    int limit = 1000;
};

namespace records {

// ----- jobs (records_jobs.cc) -----
struct NewJobRecord {
    JobKind kind = JobKind::Preparation;
    std::string spec, spec_hash, engine_version;
    int priority = 0;
    uint64_t parent_id = 0;
    int64_t created_ms = 0;
};
// A QUEUED job; returns its id.
uint64_t insertJob(Connection& c, const NewJobRecord& job);
void addDependency(Connection& c, uint64_t job_id, uint64_t depends_on);
// With its dependencies.
std::optional<JobRow> job(Connection& c, uint64_t id);
std::optional<JobState> jobState(Connection& c, uint64_t id);
std::optional<std::string> jobSpec(Connection& c, uint64_t id);
std::vector<uint64_t> dependencies(Connection& c, uint64_t id);  // ascending
// Jobs with these exact canonical bytes that are not FAILED or CANCELLED, newest first.
std::vector<uint64_t> liveJobsWithSpec(Connection& c, const std::string& spec_hash, const std::string& engine_version,
                                       const std::string& spec, JobKind kind);
// Ordered by id, dependencies loaded.
std::vector<JobRow> listJobs(Connection& c, const JobFilter& f);
// QUEUED or RUNNING jobs, sweeps not counted (the --max-queue measure).
std::size_t activeJobCount(Connection& c);

// Runnable: QUEUED, not a sweep, no cancel request, every dependency SUCCEEDED.
// The next one by priority (descending), then id.
std::optional<uint64_t> nextRunnable(Connection& c);
std::size_t runnableCount(Connection& c);
// RUNNING jobs whose lease owner starts with owner_prefix.
std::size_t leasedCount(Connection& c, std::string_view owner_prefix);
// QUEUED -> RUNNING: attempts + 1, started_ms kept from the first attempt.
void markLeased(Connection& c, uint64_t id, const std::string& owner, int64_t now_ms, int64_t expires_ms);
// Only while the job is RUNNING and leased to `owner`.
void renewLease(Connection& c, uint64_t id, const std::string& owner, int64_t now_ms, int64_t expires_ms,
                const std::string& progress);
bool holdsLease(Connection& c, uint64_t id, const std::string& owner);
struct LeasedJob {
    uint64_t id = 0;
    bool cancel_requested = false;
};
// RUNNING non-sweep jobs whose owner starts with dead_owner_prefix or whose lease expired.
std::vector<LeasedJob> staleLeases(Connection& c, const std::string& dead_owner_prefix, int64_t now_ms);
// RUNNING non-sweep jobs whose lease expired and whose owner does not start with live_prefix.
std::vector<uint64_t> expiredLeases(Connection& c, const std::string& live_prefix, int64_t now_ms);
// A terminal state; the lease is cleared.
void endJob(Connection& c, uint64_t id, JobState state, const std::string& error, int64_t now_ms);
// RUNNING -> QUEUED (a no-op in any other state).
void requeue(Connection& c, uint64_t id);
void requestCancel(Connection& c, uint64_t id);
// A QUEUED job's new priority; false (and nothing written) in any other state.
bool setQueuedPriority(Connection& c, uint64_t id, int priority);
// A sweep's own priority (its state is its members', so no state guard).
void setSweepPriority(Connection& c, uint64_t id, int priority);
void setProgress(Connection& c, uint64_t id, const std::string& progress);
// QUEUED jobs depending on `id`.
std::vector<uint64_t> queuedDependents(Connection& c, uint64_t id);

// ----- sweeps (records_jobs.cc) -----
void addSweepMember(Connection& c, uint64_t sweep_id, uint64_t job_id);
struct MemberState {
    uint64_t id = 0;
    JobState state = JobState::Queued;
    std::string error;
};
std::vector<MemberState> sweepMembers(Connection& c, uint64_t sweep_id);  // by id
// The members this sweep created (parent_id), newest first: a deduplicated point shared with
// another sweep is not among them.
std::vector<uint64_t> ownSweepMembers(Connection& c, uint64_t sweep_id);
std::size_t sweepOscillationCount(Connection& c, uint64_t sweep_id);
std::vector<uint64_t> sweepsOf(Connection& c, uint64_t job_id);
// A sweep's end (started_ms set if it never started), its start, and its end on a cancel
// (only while QUEUED or RUNNING; error kept).
void finishSweep(Connection& c, uint64_t id, JobState state, const std::string& error, int64_t now_ms);
void startSweep(Connection& c, uint64_t id, int64_t now_ms);
void cancelSweep(Connection& c, uint64_t id, int64_t now_ms);

// ----- provenance (records_jobs.cc) -----
// Replaces an earlier one of the job (a job that is rerun after a reset records its last run).
void saveProvenance(Connection& c, const ProvenanceRecord& p);
// The job's provenance: the recorded one, or what the job row itself holds. Nothing for no such job.
std::optional<ProvenanceRecord> provenance(Connection& c, uint64_t job_id);

// ----- checkpoints (records_results.cc) -----
std::optional<std::string> checkpoint(Connection& c, uint64_t job_id);
void saveCheckpoint(Connection& c, uint64_t job_id, const std::string& data, uint64_t next_seq);
void dropCheckpoint(Connection& c, uint64_t job_id);

// ----- states (records_results.cc) -----
// Prepared and final states replace the one of the same (job, origin, phi), keeping its id
// (a resumed preparation re-emits the same state); imported ones are always new. Returns the id
// of a new row.
uint64_t saveState(Connection& c, const StateRecord& s);
std::optional<StateRecord> stateById(Connection& c, uint64_t id, bool with_data);
// The prepared state of a job at phi (|phi - target| <= 1e-12).
std::optional<StateRecord> preparedState(Connection& c, uint64_t job_id, double phi, bool with_data);
std::optional<StateRecord> finalState(Connection& c, uint64_t job_id, bool with_data);
std::vector<StateRecord> preparedStates(Connection& c, uint64_t job_id);  // by phi, without data
// Ordered by id; job_id 0: every job.
std::vector<StateRecord> listStates(Connection& c, uint64_t after_id, uint64_t job_id, int limit, bool with_data);

// ----- loop samples and cycles (records_results.cc) -----
void saveSamples(Connection& c, uint64_t job_id, const std::vector<dem::LoopSample>& samples);
// Drops samples from first_seq on (an interrupted attempt's, regenerated by the next).
void dropSamplesFrom(Connection& c, uint64_t job_id, uint64_t first_seq);
// Up to `limit` samples with seq >= from_seq, ascending (a hole is not filled).
std::vector<dem::LoopSample> samples(Connection& c, uint64_t job_id, uint64_t from_seq, int limit);
// max(seq) + 1, or nothing when no sample is stored.
std::optional<uint64_t> samplesStored(Connection& c, uint64_t job_id);
void saveCycle(Connection& c, uint64_t job_id, const dem::CycleModuli& m);  // replaces an earlier attempt's
void dropCycles(Connection& c, uint64_t job_id);
std::vector<CycleRecord> cycles(Connection& c, uint64_t job_id);  // by cycle

// ----- results (records_results.cc) -----
void saveResult(Connection& c, const ResultRecord& r);  // replaces an earlier one of the job
std::vector<ResultRecord> results(Connection& c, const ResultFilter& f);  // by job id
// The moduli of a sweep's finished points, by (phi, gamma0_I, theta), for classification.
std::vector<dem::ModulusPoint> sweepModuli(Connection& c, uint64_t sweep_id);

}  // namespace records
}  // namespace shearjam
