#include "queue.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "spec_hash.h"

namespace shearjam {

const char* const kJobColumns =
    "id, kind, state, spec, spec_hash, engine_version, priority, parent_id, attempts, error, created_ms, "
    "started_ms, finished_ms, progress, lease_owner, lease_heartbeat_ms, lease_expires_ms, cancel_requested";

namespace {

void loadDeps(Connection& c, JobRow& row) {
    auto q = c.prepare("SELECT depends_on FROM job_deps WHERE job_id = ? ORDER BY depends_on");
    q->bind(1, row.id);
    while (q->step()) row.depends_on.push_back(static_cast<uint64_t>(q->getInt(0)));
}

std::optional<JobRow> getJob(Connection& c, uint64_t id) {
    std::optional<JobRow> row;
    {
        auto q = c.prepare(std::string("SELECT ") + kJobColumns + " FROM jobs WHERE id = ?");
        q->bind(1, id);
        if (q->step()) row = readJobRow(*q);
    }
    if (row) loadDeps(c, *row);
    return row;
}

// A sweep's state from its members: RUNNING once one started, terminal once all are.
void updateSweep(Connection& c, uint64_t sweep_id) {
    auto sweep = getJob(c, sweep_id);
    if (!sweep || isTerminal(sweep->state)) return;
    int total = 0, succeeded = 0, failed = 0, cancelled = 0, started = 0;
    std::string first_error;
    {
        auto q = c.prepare(
            "SELECT j.id, j.state, j.error FROM sweep_members m JOIN jobs j ON j.id = m.job_id "
            "WHERE m.sweep_id = ? ORDER BY j.id");
        q->bind(1, sweep_id);
        while (q->step()) {
            ++total;
            auto st = static_cast<JobState>(q->getInt(1));
            if (st == JobState::Succeeded) ++succeeded;
            if (st == JobState::Failed) {
                ++failed;
                if (first_error.empty()) first_error = "job " + std::to_string(q->getInt(0)) + ": " + q->getText(2);
            }
            if (st == JobState::Cancelled) ++cancelled;
            if (st != JobState::Queued) ++started;
        }
    }
    int64_t now = nowUnixMs();
    if (total > 0 && succeeded + failed + cancelled == total) {
        JobState final_state = JobState::Succeeded;
        std::string error;
        if (sweep->cancel_requested || (cancelled > 0 && failed == 0)) {
            final_state = succeeded == total ? JobState::Succeeded : JobState::Cancelled;
        } else if (failed > 0) {
            final_state = JobState::Failed;
            error = std::to_string(failed) + " of " + std::to_string(total) + " jobs failed; first: " + first_error;
        }
        auto q = c.prepare("UPDATE jobs SET state = ?, error = ?, finished_ms = ?, "
                           "started_ms = CASE WHEN started_ms = 0 THEN ? ELSE started_ms END WHERE id = ?");
        q->bind(1, static_cast<int>(final_state)).bind(2, error).bind(3, now).bind(4, now).bind(5, sweep_id).exec();
    } else if (started > 0 && sweep->state == JobState::Queued) {
        auto q = c.prepare("UPDATE jobs SET state = ?, started_ms = ? WHERE id = ?");
        q->bind(1, static_cast<int>(JobState::Running)).bind(2, now).bind(3, sweep_id).exec();
    }
}

void updateSweepsOf(Connection& c, uint64_t job_id) {
    std::vector<uint64_t> sweeps;
    {
        auto q = c.prepare("SELECT sweep_id FROM sweep_members WHERE job_id = ?");
        q->bind(1, job_id);
        while (q->step()) sweeps.push_back(static_cast<uint64_t>(q->getInt(0)));
    }
    for (auto s : sweeps) updateSweep(c, s);
}

}  // namespace

JobRow readJobRow(Statement& s) {
    JobRow r;
    r.id = static_cast<uint64_t>(s.getInt(0));
    r.kind = static_cast<JobKind>(s.getInt(1));
    r.state = static_cast<JobState>(s.getInt(2));
    r.spec = s.getBlob(3);
    r.spec_hash = s.getText(4);
    r.engine_version = s.getText(5);
    r.priority = static_cast<int>(s.getInt(6));
    r.parent_id = static_cast<uint64_t>(s.getInt(7));
    r.attempts = static_cast<int>(s.getInt(8));
    r.error = s.getText(9);
    r.created_ms = s.getInt(10);
    r.started_ms = s.getInt(11);
    r.finished_ms = s.getInt(12);
    r.progress = s.getBlob(13);
    r.lease_owner = s.getText(14);
    r.lease_heartbeat_ms = s.getInt(15);
    r.lease_expires_ms = s.getInt(16);
    r.cancel_requested = s.getInt(17) != 0;
    return r;
}

JobQueue::JobQueue(Store& store, std::string engine_version, uint32_t max_queue)
    : m_store(store), m_engine_version(std::move(engine_version)), m_max_queue(max_queue) {}

SubmitOutcome JobQueue::submit(const SubmitPlan& plan) {
    auto out = m_store.write([this, &plan](Connection& c) {
        SubmitOutcome o;
        for (uint64_t dep : [&] {
                 std::vector<uint64_t> all;
                 for (const auto& j : plan.jobs) all.insert(all.end(), j.depends_on.begin(), j.depends_on.end());
                 return all;
             }()) {
            auto q = c.prepare("SELECT 1 FROM jobs WHERE id = ?");
            q->bind(1, dep);
            if (!q->step()) throw UnknownDependency("depends_on = " + std::to_string(dep) + " is not a job id");
        }
        int64_t now = nowUnixMs();
        std::size_t inserted_runnable = 0;
        for (std::size_t k = 0; k < plan.jobs.size(); ++k) {
            const NewJob& nj = plan.jobs[k];
            std::string spec = nj.spec(o.ids);
            // The index narrows, the byte comparison decides.
            std::string hash = specHash(spec);
            // The dependencies belong to the dedup key: the same spec after other jobs is another
            // job (docs/CLIENTS.md "Deduplication").
            std::vector<uint64_t> deps = nj.depends_on;
            for (int p : nj.depends_on_plan) deps.push_back(o.ids[static_cast<std::size_t>(p)]);
            std::sort(deps.begin(), deps.end());
            deps.erase(std::unique(deps.begin(), deps.end()), deps.end());
            uint64_t existing = 0;
            if (!plan.force_rerun) {
                std::vector<uint64_t> candidates;
                {
                    auto q = c.prepare(
                        "SELECT id FROM jobs WHERE spec_hash = ? AND engine_version = ? AND spec = ? AND kind = ? "
                        "AND state NOT IN (4, 5) ORDER BY id DESC");
                    q->bind(1, hash).bind(2, m_engine_version).bindBlob(3, spec).bind(4, static_cast<int>(nj.kind));
                    while (q->step()) candidates.push_back(static_cast<uint64_t>(q->getInt(0)));
                }
                for (uint64_t cand : candidates) {
                    JobRow r;
                    r.id = cand;
                    loadDeps(c, r);
                    if (r.depends_on == deps) {
                        existing = cand;
                        break;
                    }
                }
            }
            if (existing != 0) {
                o.ids.push_back(existing);
                o.deduplicated.push_back(true);
                // A deduplicated sweep already has its members: nothing more to insert.
                if (k == 0 && nj.kind == JobKind::Sweep) {
                    for (std::size_t r = 1; r < plan.jobs.size(); ++r) {
                        o.ids.push_back(0);
                        o.deduplicated.push_back(true);
                    }
                    return o;
                }
            } else {
                uint64_t parent = nj.parent >= 0 ? o.ids[static_cast<std::size_t>(nj.parent)] : 0;
                auto q = c.prepare(
                    "INSERT INTO jobs(kind, state, spec, spec_hash, engine_version, priority, parent_id, created_ms) "
                    "VALUES (?, 1, ?, ?, ?, ?, ?, ?)");
                q->bind(1, static_cast<int>(nj.kind)).bindBlob(2, spec).bind(3, hash).bind(4, m_engine_version);
                q->bind(5, plan.priority).bind(6, parent).bind(7, now).exec();
                uint64_t id = static_cast<uint64_t>(c.lastInsertRowid());
                o.ids.push_back(id);
                o.deduplicated.push_back(false);
                if (nj.kind != JobKind::Sweep) ++inserted_runnable;
                for (uint64_t d : deps) {
                    auto qd = c.prepare("INSERT OR IGNORE INTO job_deps(job_id, depends_on) VALUES (?, ?)");
                    qd->bind(1, id).bind(2, d).exec();
                }
                // A dependency that already failed or was cancelled can never succeed: the job
                // fails at once, naming it (setTerminal does the same for dependencies that end later).
                std::optional<std::pair<uint64_t, JobState>> dead;
                for (uint64_t d : deps) {
                    auto qs = c.prepare("SELECT state FROM jobs WHERE id = ?");
                    qs->bind(1, d);
                    if (qs->step()) {
                        auto st = static_cast<JobState>(qs->getInt(0));
                        if (st == JobState::Failed || st == JobState::Cancelled) {
                            dead = std::make_pair(d, st);
                            break;
                        }
                    }
                }
                if (dead && nj.kind != JobKind::Sweep)
                    setTerminal(c, id, JobState::Failed,
                                "dependency job " + std::to_string(dead->first) + " " +
                                    (dead->second == JobState::Cancelled ? "was cancelled" : "failed"));
            }
            if (nj.parent >= 0) {
                auto qm = c.prepare("INSERT OR IGNORE INTO sweep_members(sweep_id, job_id) VALUES (?, ?)");
                qm->bind(1, o.ids[static_cast<std::size_t>(nj.parent)]).bind(2, o.ids.back()).exec();
            }
        }
        if (inserted_runnable > 0) {
            auto q = c.prepare("SELECT count(*) FROM jobs WHERE state IN (1, 2) AND kind != 3");
            q->step();
            // The new jobs are already counted; the savepoint rolls the whole plan back on throw.
            if (static_cast<uint64_t>(q->getInt(0)) > m_max_queue)
                throw QueueFull("queue is full: " + std::to_string(q->getInt(0) - static_cast<int64_t>(inserted_runnable)) +
                                " jobs queued or running, " + std::to_string(inserted_runnable) +
                                " more requested, limit --max-queue = " + std::to_string(m_max_queue));
        }
        // A fully deduplicated sweep of finished points is itself finished.
        for (std::size_t k = 0; k < plan.jobs.size(); ++k)
            if (plan.jobs[k].kind == JobKind::Sweep && !o.deduplicated[k]) updateSweep(c, o.ids[k]);
        return o;
    });
    auto result = out.get();
    notifyChanged();
    return result;
}

std::optional<JobRow> JobQueue::lease(const std::string& owner, std::chrono::milliseconds ttl) {
    auto row = m_store
                   .write([&](Connection& c) -> std::optional<JobRow> {
                       uint64_t id = 0;
                       {
                           auto q = c.prepare(
                               "SELECT j.id FROM jobs j WHERE j.state = 1 AND j.kind != 3 AND j.cancel_requested = 0 "
                               "AND NOT EXISTS (SELECT 1 FROM job_deps d JOIN jobs p ON p.id = d.depends_on "
                               "WHERE d.job_id = j.id AND p.state != 3) "
                               "ORDER BY j.priority DESC, j.id LIMIT 1");
                           if (q->step()) id = static_cast<uint64_t>(q->getInt(0));
                       }
                       if (id == 0) return std::nullopt;
                       int64_t now = nowUnixMs();
                       auto q = c.prepare(
                           "UPDATE jobs SET state = 2, attempts = attempts + 1, "
                           "started_ms = CASE WHEN started_ms = 0 THEN ? ELSE started_ms END, "
                           "lease_owner = ?, lease_heartbeat_ms = ?, lease_expires_ms = ? WHERE id = ?");
                       q->bind(1, now).bind(2, owner).bind(3, now).bind(4, now + ttl.count()).bind(5, id).exec();
                       updateSweepsOf(c, id);
                       return getJob(c, id);
                   })
                   .get();
    if (row) notifyChanged();
    return row;
}

void JobQueue::heartbeat(uint64_t id, const std::string& owner, std::chrono::milliseconds ttl,
                         const std::string& progress) {
    int64_t now = nowUnixMs();
    m_store.post([=](Connection& c) {
        auto q = c.prepare(
            "UPDATE jobs SET lease_heartbeat_ms = ?, lease_expires_ms = ?, progress = ? "
            "WHERE id = ? AND lease_owner = ? AND state = 2");
        q->bind(1, now).bind(2, now + ttl.count()).bindBlob(3, progress).bind(4, id).bind(5, owner).exec();
    });
}

void JobQueue::setTerminal(Connection& c, uint64_t id, JobState state, const std::string& error) {
    int64_t now = nowUnixMs();
    {
        auto q = c.prepare(
            "UPDATE jobs SET state = ?, error = ?, finished_ms = ?, lease_owner = '', lease_expires_ms = 0 "
            "WHERE id = ?");
        q->bind(1, static_cast<int>(state)).bind(2, error).bind(3, now).bind(4, id).exec();
    }
    updateSweepsOf(c, id);
    if (state == JobState::Succeeded) return;
    // Queued dependents can never run: fail them, naming this job, and so on down the chain.
    std::vector<uint64_t> dependents;
    {
        auto q = c.prepare(
            "SELECT j.id FROM job_deps d JOIN jobs j ON j.id = d.job_id WHERE d.depends_on = ? AND j.state = 1");
        q->bind(1, id);
        while (q->step()) dependents.push_back(static_cast<uint64_t>(q->getInt(0)));
    }
    const char* what = state == JobState::Cancelled ? "was cancelled" : "failed";
    for (uint64_t d : dependents)
        setTerminal(c, d, JobState::Failed, "dependency job " + std::to_string(id) + " " + what);
}

void JobQueue::requeue(Connection& c, uint64_t id) {
    auto q = c.prepare("UPDATE jobs SET state = 1, lease_owner = '', lease_expires_ms = 0 WHERE id = ? AND state = 2");
    q->bind(1, id).exec();
}

namespace {
void writeEnd(Connection& c, uint64_t id, JobState state, const std::string& error) {
    if (state == JobState::Cancelled) c.prepare("DELETE FROM checkpoints WHERE job_id = ?")->bind(1, id).exec();
    JobQueue::setTerminal(c, id, state, error);
}
}  // namespace

void JobQueue::recordEnd(uint64_t id, JobState state, const std::string& error) {
    try {
        m_store.write([&](Connection& c) { writeEnd(c, id, state, error); }, WriteClass::Essential).get();
    } catch (const std::exception& e) {
        spdlog::error("job {}: its end ({}) cannot be written now: {}; it is kept in memory and written when the disk "
                      "has space",
                      id, state == JobState::Cancelled ? "CANCELLED" : "FAILED", e.what());
        std::lock_guard lock(m_mutex);
        m_pending_ends[id] = PendingEnd{state, error, nowUnixMs()};
    }
    notifyChanged();
}

void JobQueue::onSpaceBack() {
    std::map<uint64_t, PendingEnd> ends;
    {
        std::lock_guard lock(m_mutex);
        ends = m_pending_ends;
    }
    for (const auto& [id, end] : ends) {
        m_store.post([id = id, end = end](Connection& c) { writeEnd(c, id, end.state, end.error); },
                     [this, id = id](std::exception_ptr e) {
                         if (e) return;  // still full: the next onSpaceBack tries again
                         {
                             std::lock_guard lock(m_mutex);
                             m_pending_ends.erase(id);
                         }
                         spdlog::info("job {}: its end, kept in memory while the disk was full, is written", id);
                         notifyChanged();
                     },
                     WriteClass::Essential);
    }
}

std::size_t JobQueue::unwrittenEnds() const {
    std::lock_guard lock(m_mutex);
    return m_pending_ends.size();
}

void JobQueue::overlay(JobRow& row) const {
    std::lock_guard lock(m_mutex);
    auto it = m_pending_ends.find(row.id);
    if (it == m_pending_ends.end() || isTerminal(row.state)) return;
    row.state = it->second.state;
    row.error = it->second.error;
    row.finished_ms = it->second.finished_ms;
    row.lease_owner.clear();
    row.lease_expires_ms = 0;
}

std::vector<uint64_t> JobQueue::cancel(uint64_t id) {
    auto running = m_store
                       .write([id](Connection& c) {
                           std::vector<uint64_t> running;
                           std::function<void(uint64_t, bool)> cancelOne = [&](uint64_t job, bool top) {
                               auto row = getJob(c, job);
                               if (!row || isTerminal(row->state)) return;
                               if (row->kind == JobKind::Sweep) {
                                   auto q = c.prepare("UPDATE jobs SET cancel_requested = 1 WHERE id = ?");
                                   q->bind(1, job).exec();
                                   std::vector<uint64_t> own;
                                   {
                                       // Only the members this sweep created: a deduplicated point
                                       // shared with another sweep keeps running for that one.
                                       auto qm = c.prepare(
                                           "SELECT m.job_id FROM sweep_members m JOIN jobs j ON j.id = m.job_id "
                                           "WHERE m.sweep_id = ? AND j.parent_id = ? ORDER BY m.job_id DESC");
                                       qm->bind(1, job).bind(2, job);
                                       while (qm->step()) own.push_back(static_cast<uint64_t>(qm->getInt(0)));
                                   }
                                   for (uint64_t m : own) cancelOne(m, false);
                                   // Members shared with other sweeps may still run: finish now.
                                   auto qs = c.prepare(
                                       "UPDATE jobs SET state = 5, finished_ms = ? WHERE id = ? AND state IN (1, 2)");
                                   (void)top;
                                   qs->bind(1, nowUnixMs()).bind(2, job).exec();
                                   return;
                               }
                               if (row->state == JobState::Queued) {
                                   JobQueue::setTerminal(c, job, JobState::Cancelled, "cancelled by request");
                               } else {
                                   auto q = c.prepare("UPDATE jobs SET cancel_requested = 1 WHERE id = ?");
                                   q->bind(1, job).exec();
                                   running.push_back(job);
                               }
                           };
                           cancelOne(id, true);
                           return running;
                       }, WriteClass::Essential)
                       .get();
    notifyChanged();
    return running;
}

int JobQueue::recover(const std::string& dead_owner_prefix) {
    int n = m_store
                .write([&](Connection& c) {
                    std::vector<std::pair<uint64_t, bool>> jobs;
                    {
                        auto q = c.prepare(
                            "SELECT id, cancel_requested FROM jobs WHERE state = 2 AND kind != 3 AND "
                            "(substr(lease_owner, 1, ?) = ? OR lease_expires_ms < ?)");
                        q->bind(1, static_cast<int>(dead_owner_prefix.size())).bind(2, dead_owner_prefix).bind(3, nowUnixMs());
                        while (q->step()) jobs.emplace_back(static_cast<uint64_t>(q->getInt(0)), q->getInt(1) != 0);
                    }
                    for (auto [id, cancelled] : jobs) {
                        if (cancelled) {
                            c.prepare("DELETE FROM checkpoints WHERE job_id = ?")->bind(1, id).exec();
                            setTerminal(c, id, JobState::Cancelled, "cancelled by request");
                        } else {
                            requeue(c, id);
                        }
                    }
                    return static_cast<int>(jobs.size());
                }, WriteClass::Essential)
                .get();
    notifyChanged();
    return n;
}

int JobQueue::requeueExpired(const std::string& live_prefix) {
    int n = m_store
                .write([&](Connection& c) {
                    std::vector<uint64_t> jobs;
                    {
                        auto q = c.prepare(
                            "SELECT id FROM jobs WHERE state = 2 AND kind != 3 AND lease_expires_ms < ? "
                            "AND substr(lease_owner, 1, ?) != ?");
                        q->bind(1, nowUnixMs()).bind(2, static_cast<int>(live_prefix.size())).bind(3, live_prefix);
                        while (q->step()) jobs.push_back(static_cast<uint64_t>(q->getInt(0)));
                    }
                    for (auto id : jobs) requeue(c, id);
                    return static_cast<int>(jobs.size());
                })
                .get();
    if (n > 0) notifyChanged();
    return n;
}

std::optional<JobRow> JobQueue::get(uint64_t id) {
    auto r = m_store.read();
    auto row = getJob(*r, id);
    if (row) overlay(*row);
    return row;
}

std::vector<JobRow> JobQueue::list(const JobFilter& f) {
    std::string sql = std::string("SELECT ") + kJobColumns + " FROM jobs WHERE id > ?";
    auto in = [&](const char* col, const auto& values) {
        if (values.empty()) return;
        sql += std::string(" AND ") + col + " IN (";
        for (std::size_t k = 0; k < values.size(); ++k) sql += (k ? "," : "") + std::to_string(static_cast<int>(values[k]));
        sql += ")";
    };
    in("state", f.states);
    in("kind", f.kinds);
    if (f.parent_id) sql += " AND id IN (SELECT job_id FROM sweep_members WHERE sweep_id = " + std::to_string(f.parent_id) + ")";
    sql += " ORDER BY id LIMIT ?";
    auto r = m_store.read();
    std::vector<JobRow> rows;
    {
        auto q = r->prepare(sql);
        q->bind(1, f.after_id).bind(2, f.limit);
        while (q->step()) rows.push_back(readJobRow(*q));
    }
    for (auto& row : rows) {
        loadDeps(*r, row);
        overlay(row);
    }
    // An end kept in memory may have moved a row out of the state filter.
    if (!f.states.empty())
        std::erase_if(rows, [&](const JobRow& row) {
            return std::find(f.states.begin(), f.states.end(), row.state) == f.states.end();
        });
    return rows;
}

std::vector<uint64_t> JobQueue::members(uint64_t sweep_id) {
    auto r = m_store.read();
    std::vector<uint64_t> ids;
    auto q = r->prepare("SELECT job_id FROM sweep_members WHERE sweep_id = ? ORDER BY job_id");
    q->bind(1, sweep_id);
    while (q->step()) ids.push_back(static_cast<uint64_t>(q->getInt(0)));
    return ids;
}

std::size_t JobQueue::activeCount() {
    auto r = m_store.read();
    auto q = r->prepare("SELECT count(*) FROM jobs WHERE state IN (1, 2) AND kind != 3");
    q->step();
    return static_cast<std::size_t>(q->getInt(0));
}

void JobQueue::notifyChanged() {
    {
        std::lock_guard lock(m_mutex);
        ++m_version;
    }
    m_cv.notify_all();
}

uint64_t JobQueue::version() const {
    std::lock_guard lock(m_mutex);
    return m_version;
}

void JobQueue::waitForChange(uint64_t seen, std::chrono::milliseconds timeout) const {
    std::unique_lock lock(m_mutex);
    m_cv.wait_for(lock, timeout, [&] { return m_version != seen; });
}

}  // namespace shearjam
