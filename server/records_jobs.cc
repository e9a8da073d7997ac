// Records of jobs, their dependencies, sweeps and leases (records.h).
#include "records.h"

namespace shearjam::records {

namespace {

const char* const kJobColumns =
    "id, kind, state, spec, spec_hash, engine_version, priority, parent_id, attempts, error, created_ms, "
    "started_ms, finished_ms, progress, lease_owner, lease_heartbeat_ms, lease_expires_ms, cancel_requested";

int code(JobState s) { return static_cast<int>(s); }
int code(JobKind k) { return static_cast<int>(k); }

JobRow readJob(Statement& s) {
    JobRow r;
    s.getColumns(0, r.id, r.kind, r.state, r.spec, r.spec_hash, r.engine_version, r.priority, r.parent_id, r.attempts,
                 r.error, r.created_ms, r.started_ms, r.finished_ms, r.progress, r.lease_owner, r.lease_heartbeat_ms,
                 r.lease_expires_ms, r.cancel_requested);
    return r;
}

std::vector<uint64_t> ids(Query& q) {
    std::vector<uint64_t> out;
    while (q->step()) out.push_back(static_cast<uint64_t>(q->getInt(0)));
    return out;
}

std::size_t count(Query& q) {
    q->step();
    return static_cast<std::size_t>(q->getInt(0));
}

// An enum value as an SQL literal, for the fixed conditions below (bound values are bound).
std::string lit(JobState s) { return std::to_string(code(s)); }
std::string lit(JobKind k) { return std::to_string(code(k)); }

// RUNNING non-sweep jobs.
const std::string kRunningJob = "state = " + lit(JobState::Running) + " AND kind != " + lit(JobKind::Sweep);

// Runnable (records.h nextRunnable) on alias j.
const std::string kRunnable = "j.state = " + lit(JobState::Queued) + " AND j.kind != " + lit(JobKind::Sweep) +
                              " AND j.cancel_requested = 0 AND NOT EXISTS (SELECT 1 FROM job_deps d JOIN jobs p ON "
                              "p.id = d.depends_on WHERE d.job_id = j.id AND p.state != " +
                              lit(JobState::Succeeded) + ")";

}  // namespace

uint64_t insertJob(Connection& c, const NewJobRecord& j) {
    auto q = c.prepare(
        "INSERT INTO jobs(kind, state, spec, spec_hash, engine_version, priority, parent_id, created_ms) "
        "VALUES (?, ?, ?, ?, ?, ?, ?, ?)");
    q->bind(1, code(j.kind)).bind(2, code(JobState::Queued)).bindBlob(3, j.spec).bind(4, j.spec_hash);
    q->bind(5, j.engine_version).bind(6, j.priority).bind(7, j.parent_id).bind(8, j.created_ms).exec();
    return static_cast<uint64_t>(c.lastInsertRowid());
}

void addDependency(Connection& c, uint64_t job_id, uint64_t depends_on) {
    c.prepare("INSERT OR IGNORE INTO job_deps(job_id, depends_on) VALUES (?, ?)")->bind(1, job_id).bind(2, depends_on).exec();
}

std::vector<uint64_t> dependencies(Connection& c, uint64_t id) {
    auto q = c.prepare("SELECT depends_on FROM job_deps WHERE job_id = ? ORDER BY depends_on");
    q->bind(1, id);
    return ids(q);
}

std::optional<JobRow> job(Connection& c, uint64_t id) {
    std::optional<JobRow> row;
    {
        auto q = c.prepare(std::string("SELECT ") + kJobColumns + " FROM jobs WHERE id = ?");
        q->bind(1, id);
        if (q->step()) row = readJob(*q);
    }
    if (row) row->depends_on = dependencies(c, id);
    return row;
}

std::optional<JobState> jobState(Connection& c, uint64_t id) {
    auto q = c.prepare("SELECT state FROM jobs WHERE id = ?");
    q->bind(1, id);
    if (!q->step()) return std::nullopt;
    return static_cast<JobState>(q->getInt(0));
}

std::optional<std::string> jobSpec(Connection& c, uint64_t id) {
    auto q = c.prepare("SELECT spec FROM jobs WHERE id = ?");
    q->bind(1, id);
    if (!q->step()) return std::nullopt;
    return q->getBlob(0);
}

std::vector<uint64_t> liveJobsWithSpec(Connection& c, const std::string& spec_hash, const std::string& engine_version,
                                       const std::string& spec, JobKind kind) {
    auto q = c.prepare(
        "SELECT id FROM jobs WHERE spec_hash = ? AND engine_version = ? AND spec = ? AND kind = ? "
        "AND state NOT IN (?, ?) ORDER BY id DESC");
    q->bind(1, spec_hash).bind(2, engine_version).bindBlob(3, spec).bind(4, code(kind));
    q->bind(5, code(JobState::Failed)).bind(6, code(JobState::Cancelled));
    return ids(q);
}

std::vector<JobRow> listJobs(Connection& c, const JobFilter& f) {
    std::string sql = std::string("SELECT ") + kJobColumns + " FROM jobs WHERE id > ?";
    auto in = [&](const char* col, const auto& values) {
        if (values.empty()) return;
        sql += std::string(" AND ") + col + " IN (";
        for (std::size_t k = 0; k < values.size(); ++k) {
            if (k) sql += ',';
            sql += std::to_string(code(values[k]));
        }
        sql += ")";
    };
    in("state", f.states);
    in("kind", f.kinds);
    if (f.parent_id) sql += " AND id IN (SELECT job_id FROM sweep_members WHERE sweep_id = ?)";
    sql += " ORDER BY id LIMIT ?";
    std::vector<JobRow> rows;
    {
        auto q = c.prepare(sql);
        int k = 1;
        q->bind(k++, f.after_id);
        if (f.parent_id) q->bind(k++, f.parent_id);
        q->bind(k++, f.limit);
        while (q->step()) rows.push_back(readJob(*q));
    }
    for (auto& row : rows) row.depends_on = dependencies(c, row.id);
    return rows;
}

std::size_t activeJobCount(Connection& c) {
    auto q = c.prepare("SELECT count(*) FROM jobs WHERE state IN (?, ?) AND kind != ?");
    q->bind(1, code(JobState::Queued)).bind(2, code(JobState::Running)).bind(3, code(JobKind::Sweep));
    return count(q);
}

std::optional<uint64_t> nextRunnable(Connection& c) {
    auto q = c.prepare("SELECT j.id FROM jobs j WHERE " + kRunnable + " ORDER BY j.priority DESC, j.id LIMIT 1");
    if (!q->step()) return std::nullopt;
    return static_cast<uint64_t>(q->getInt(0));
}

std::size_t runnableCount(Connection& c) {
    auto q = c.prepare("SELECT count(*) FROM jobs j WHERE " + kRunnable);
    return count(q);
}

std::size_t leasedCount(Connection& c, std::string_view owner_prefix) {
    auto q = c.prepare("SELECT count(*) FROM jobs WHERE state = ? AND lease_owner LIKE ?");
    q->bind(1, code(JobState::Running)).bind(2, std::string(owner_prefix) + "%");
    return count(q);
}

void markLeased(Connection& c, uint64_t id, const std::string& owner, int64_t now_ms, int64_t expires_ms) {
    auto q = c.prepare(
        "UPDATE jobs SET state = ?, attempts = attempts + 1, "
        "started_ms = CASE WHEN started_ms = 0 THEN ? ELSE started_ms END, "
        "lease_owner = ?, lease_heartbeat_ms = ?, lease_expires_ms = ? WHERE id = ?");
    q->bind(1, code(JobState::Running)).bind(2, now_ms).bind(3, owner).bind(4, now_ms).bind(5, expires_ms).bind(6, id).exec();
}

void renewLease(Connection& c, uint64_t id, const std::string& owner, int64_t now_ms, int64_t expires_ms,
                const std::string& progress) {
    auto q = c.prepare(
        "UPDATE jobs SET lease_heartbeat_ms = ?, lease_expires_ms = ?, progress = ? "
        "WHERE id = ? AND lease_owner = ? AND state = ?");
    q->bind(1, now_ms).bind(2, expires_ms).bindBlob(3, progress).bind(4, id).bind(5, owner);
    q->bind(6, code(JobState::Running)).exec();
}

bool holdsLease(Connection& c, uint64_t id, const std::string& owner) {
    auto q = c.prepare("SELECT 1 FROM jobs WHERE id = ? AND state = ? AND lease_owner = ?");
    q->bind(1, id).bind(2, code(JobState::Running)).bind(3, owner);
    return q->step();
}

std::vector<LeasedJob> staleLeases(Connection& c, const std::string& dead_owner_prefix, int64_t now_ms) {
    auto q = c.prepare("SELECT id, cancel_requested FROM jobs WHERE " + kRunningJob +
                       " AND (substr(lease_owner, 1, ?) = ? OR lease_expires_ms < ?)");
    q->bind(1, static_cast<int>(dead_owner_prefix.size())).bind(2, dead_owner_prefix).bind(3, now_ms);
    std::vector<LeasedJob> out;
    while (q->step()) out.push_back(LeasedJob{static_cast<uint64_t>(q->getInt(0)), q->getInt(1) != 0});
    return out;
}

std::vector<uint64_t> expiredLeases(Connection& c, const std::string& live_prefix, int64_t now_ms) {
    auto q = c.prepare("SELECT id FROM jobs WHERE " + kRunningJob +
                       " AND lease_expires_ms < ? AND substr(lease_owner, 1, ?) != ?");
    q->bind(1, now_ms).bind(2, static_cast<int>(live_prefix.size())).bind(3, live_prefix);
    return ids(q);
}

void endJob(Connection& c, uint64_t id, JobState state, const std::string& error, int64_t now_ms) {
    auto q = c.prepare(
        "UPDATE jobs SET state = ?, error = ?, finished_ms = ?, lease_owner = '', lease_expires_ms = 0 WHERE id = ?");
    q->bind(1, code(state)).bind(2, error).bind(3, now_ms).bind(4, id).exec();
}

void requeue(Connection& c, uint64_t id) {
    auto q = c.prepare("UPDATE jobs SET state = ?, lease_owner = '', lease_expires_ms = 0 WHERE id = ? AND state = ?");
    q->bind(1, code(JobState::Queued)).bind(2, id).bind(3, code(JobState::Running)).exec();
}

void requestCancel(Connection& c, uint64_t id) {
    c.prepare("UPDATE jobs SET cancel_requested = 1 WHERE id = ?")->bind(1, id).exec();
}

bool setQueuedPriority(Connection& c, uint64_t id, int priority) {
    auto q = c.prepare("UPDATE jobs SET priority = ? WHERE id = ? AND state = ?");
    q->bind(1, priority).bind(2, id).bind(3, code(JobState::Queued)).exec();
    return c.changes() > 0;
}

void setSweepPriority(Connection& c, uint64_t id, int priority) {
    c.prepare("UPDATE jobs SET priority = ? WHERE id = ? AND kind = ?")->bind(1, priority).bind(2, id).bind(3, code(JobKind::Sweep)).exec();
}

void setProgress(Connection& c, uint64_t id, const std::string& progress) {
    c.prepare("UPDATE jobs SET progress = ? WHERE id = ?")->bindBlob(1, progress).bind(2, id).exec();
}

std::vector<uint64_t> queuedDependents(Connection& c, uint64_t id) {
    auto q = c.prepare("SELECT j.id FROM job_deps d JOIN jobs j ON j.id = d.job_id WHERE d.depends_on = ? AND j.state = ?");
    q->bind(1, id).bind(2, code(JobState::Queued));
    return ids(q);
}

// ---------------------------------------------------------------- sweeps

void addSweepMember(Connection& c, uint64_t sweep_id, uint64_t job_id) {
    c.prepare("INSERT OR IGNORE INTO sweep_members(sweep_id, job_id) VALUES (?, ?)")->bind(1, sweep_id).bind(2, job_id).exec();
}

std::vector<MemberState> sweepMembers(Connection& c, uint64_t sweep_id) {
    auto q = c.prepare(
        "SELECT j.id, j.state, j.error FROM sweep_members m JOIN jobs j ON j.id = m.job_id "
        "WHERE m.sweep_id = ? ORDER BY j.id");
    q->bind(1, sweep_id);
    std::vector<MemberState> out;
    while (q->step())
        out.push_back(MemberState{static_cast<uint64_t>(q->getInt(0)), static_cast<JobState>(q->getInt(1)), q->getText(2)});
    return out;
}

std::vector<uint64_t> ownSweepMembers(Connection& c, uint64_t sweep_id) {
    auto q = c.prepare(
        "SELECT m.job_id FROM sweep_members m JOIN jobs j ON j.id = m.job_id "
        "WHERE m.sweep_id = ? AND j.parent_id = ? ORDER BY m.job_id DESC");
    q->bind(1, sweep_id).bind(2, sweep_id);
    return ids(q);
}

std::size_t sweepOscillationCount(Connection& c, uint64_t sweep_id) {
    auto q = c.prepare("SELECT count(*) FROM sweep_members m JOIN jobs j ON j.id = m.job_id WHERE m.sweep_id = ? AND j.kind = ?");
    q->bind(1, sweep_id).bind(2, code(JobKind::Oscillation));
    return count(q);
}

std::vector<uint64_t> sweepsOf(Connection& c, uint64_t job_id) {
    auto q = c.prepare("SELECT sweep_id FROM sweep_members WHERE job_id = ?");
    q->bind(1, job_id);
    return ids(q);
}

void finishSweep(Connection& c, uint64_t id, JobState state, const std::string& error, int64_t now_ms) {
    auto q = c.prepare(
        "UPDATE jobs SET state = ?, error = ?, finished_ms = ?, "
        "started_ms = CASE WHEN started_ms = 0 THEN ? ELSE started_ms END WHERE id = ?");
    q->bind(1, code(state)).bind(2, error).bind(3, now_ms).bind(4, now_ms).bind(5, id).exec();
}

void startSweep(Connection& c, uint64_t id, int64_t now_ms) {
    auto q = c.prepare("UPDATE jobs SET state = ?, started_ms = ? WHERE id = ?");
    q->bind(1, code(JobState::Running)).bind(2, now_ms).bind(3, id).exec();
}

void cancelSweep(Connection& c, uint64_t id, int64_t now_ms) {
    auto q = c.prepare("UPDATE jobs SET state = ?, finished_ms = ? WHERE id = ? AND state IN (?, ?)");
    q->bind(1, code(JobState::Cancelled)).bind(2, now_ms).bind(3, id);
    q->bind(4, code(JobState::Queued)).bind(5, code(JobState::Running)).exec();
}

// ---------------------------------------------------------------- provenance

void saveProvenance(Connection& c, const ProvenanceRecord& p) {
    auto q = c.prepare(
        "INSERT OR REPLACE INTO provenance(job_id, spec_hash, engine_version, git_revision, seed, canonical_spec, "
        "recorded_ms) VALUES (?, ?, ?, ?, ?, ?, ?)");
    q->bind(1, p.job_id).bind(2, p.spec_hash).bind(3, p.engine_version).bind(4, p.git_revision);
    q->bind(5, p.seed.value_or(0)).bind(6, p.canonical_spec).bind(7, nowUnixMs()).exec();
}

std::optional<ProvenanceRecord> provenance(Connection& c, uint64_t job_id) {
    // The job row's own spec hash and engine version stand in where nothing was recorded: they
    // are the job's, never the reading daemon's.
    auto q = c.prepare(
        "SELECT j.spec_hash, j.engine_version, j.spec, p.job_id IS NOT NULL, p.spec_hash, p.engine_version, "
        "p.git_revision, p.seed, p.canonical_spec FROM jobs j LEFT JOIN provenance p ON p.job_id = j.id WHERE j.id = ?");
    q->bind(1, job_id);
    if (!q->step()) return std::nullopt;
    ProvenanceRecord p;
    p.job_id = job_id;
    p.spec = q->getBlob(2);
    p.recorded = q->getInt(3) != 0;
    if (p.recorded) {
        p.spec_hash = q->getText(4);
        p.engine_version = q->getText(5);
        p.git_revision = q->getText(6);
        p.seed = static_cast<uint64_t>(q->getInt(7));
        p.canonical_spec = q->getText(8);
    } else {
        p.spec_hash = q->getText(0);
        p.engine_version = q->getText(1);
    }
    return p;
}

}  // namespace shearjam::records
