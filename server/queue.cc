#include "queue.h"

#include <spdlog/spdlog.h>

#include <algorithm>

#include "spec_hash.h"

namespace shearjam {

namespace {

// A sweep's state from its members: RUNNING once one started, terminal once all are.
void updateSweep(Connection& c, uint64_t sweep_id) {
    auto sweep = records::job(c, sweep_id);
    if (!sweep || isTerminal(sweep->state)) return;
    int total = 0, succeeded = 0, failed = 0, cancelled = 0, started = 0;
    std::string first_error;
    for (const auto& m : records::sweepMembers(c, sweep_id)) {
        ++total;
        if (m.state == JobState::Succeeded) ++succeeded;
        if (m.state == JobState::Failed) {
            ++failed;
            if (first_error.empty()) first_error = "job " + std::to_string(m.id) + ": " + m.error;
        }
        if (m.state == JobState::Cancelled) ++cancelled;
        if (m.state != JobState::Queued) ++started;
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
        records::finishSweep(c, sweep_id, final_state, error, now);
    } else if (started > 0 && sweep->state == JobState::Queued) {
        records::startSweep(c, sweep_id, now);
    }
}

void updateSweepsOf(Connection& c, uint64_t job_id) {
    for (auto s : records::sweepsOf(c, job_id)) updateSweep(c, s);
}

}  // namespace

JobQueue::JobQueue(Store& store, std::string engine_version, uint32_t max_queue)
    : m_store(store), m_engine_version(std::move(engine_version)), m_max_queue(max_queue) {}

SubmitOutcome JobQueue::submit(const SubmitPlan& plan) {
    auto out = m_store.write([this, &plan](Connection& c) {
        SubmitOutcome o;
        for (const auto& j : plan.jobs)
            for (uint64_t dep : j.depends_on)
                if (!records::jobState(c, dep))
                    throw UnknownDependency("depends_on = " + std::to_string(dep) + " is not a job id");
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
                for (uint64_t cand : records::liveJobsWithSpec(c, hash, m_engine_version, spec, nj.kind)) {
                    if (records::dependencies(c, cand) == deps) {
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
                uint64_t id = records::insertJob(
                    c, records::NewJobRecord{nj.kind, spec, hash, m_engine_version, plan.priority, parent, now});
                o.ids.push_back(id);
                o.deduplicated.push_back(false);
                if (nj.kind != JobKind::Sweep) ++inserted_runnable;
                for (uint64_t d : deps) records::addDependency(c, id, d);
                if (nj.on_insert) nj.on_insert(c, id);
                // A dependency that already failed or was cancelled can never succeed: the job
                // fails at once, naming it (setTerminal does the same for dependencies that end later).
                std::optional<std::pair<uint64_t, JobState>> dead;
                for (uint64_t d : deps) {
                    auto st = records::jobState(c, d);
                    if (st == JobState::Failed || st == JobState::Cancelled) {
                        dead = std::make_pair(d, *st);
                        break;
                    }
                }
                if (dead && nj.kind != JobKind::Sweep)
                    setTerminal(c, id, JobState::Failed,
                                "dependency job " + std::to_string(dead->first) + " " +
                                    (dead->second == JobState::Cancelled ? "was cancelled" : "failed"));
            }
            if (nj.parent >= 0) records::addSweepMember(c, o.ids[static_cast<std::size_t>(nj.parent)], o.ids.back());
        }
        if (inserted_runnable > 0) {
            // The new jobs are already counted; the savepoint rolls the whole plan back on throw.
            const std::size_t active = records::activeJobCount(c);
            if (active > m_max_queue)
                throw QueueFull("queue is full: " + std::to_string(active - inserted_runnable) +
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
                       auto id = records::nextRunnable(c);
                       if (!id) return std::nullopt;
                       int64_t now = nowUnixMs();
                       records::markLeased(c, *id, owner, now, now + ttl.count());
                       updateSweepsOf(c, *id);
                       return records::job(c, *id);
                   })
                   .get();
    if (row) notifyChanged();
    return row;
}

void JobQueue::heartbeat(uint64_t id, const std::string& owner, std::chrono::milliseconds ttl,
                         const std::string& progress) {
    int64_t now = nowUnixMs();
    m_store.post([=](Connection& c) { records::renewLease(c, id, owner, now, now + ttl.count(), progress); });
}

void JobQueue::setTerminal(Connection& c, uint64_t id, JobState state, const std::string& error) {
    records::endJob(c, id, state, error, nowUnixMs());
    updateSweepsOf(c, id);
    if (state == JobState::Succeeded) return;
    // Queued dependents can never run: fail them, naming this job, and so on down the chain.
    const char* what = state == JobState::Cancelled ? "was cancelled" : "failed";
    for (uint64_t d : records::queuedDependents(c, id))
        setTerminal(c, d, JobState::Failed, "dependency job " + std::to_string(id) + " " + what);
}

void JobQueue::endRun(Connection& c, uint64_t id, JobState state, const std::string& error,
                      const std::string* final_progress) {
    records::dropCheckpoint(c, id);
    if (final_progress) records::setProgress(c, id, *final_progress);
    setTerminal(c, id, state, error);
}

void JobQueue::requeue(Connection& c, uint64_t id) { records::requeue(c, id); }

namespace {
// A failed local run keeps its checkpoint (as it always has); a cancelled one drops it.
void writeEnd(Connection& c, uint64_t id, JobState state, const std::string& error) {
    if (state == JobState::Cancelled)
        JobQueue::endRun(c, id, state, error);
    else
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

template <class F>
auto JobQueue::writeEssentialAndNotify(F&& f) {
    auto result = m_store.write(std::forward<F>(f), WriteClass::Essential).get();
    notifyChanged();
    return result;
}

std::vector<uint64_t> JobQueue::cancel(uint64_t id) {
    return writeEssentialAndNotify([id](Connection& c) {
        std::vector<uint64_t> running;
        std::function<void(uint64_t)> cancelOne = [&](uint64_t job) {
            auto row = records::job(c, job);
            if (!row || isTerminal(row->state)) return;
            if (row->kind == JobKind::Sweep) {
                records::requestCancel(c, job);
                // Only the members this sweep created: a deduplicated point
                // shared with another sweep keeps running for that one.
                for (uint64_t m : records::ownSweepMembers(c, job)) cancelOne(m);
                // Members shared with other sweeps may still run: finish now.
                records::cancelSweep(c, job, nowUnixMs());
                return;
            }
            if (row->state == JobState::Queued) {
                JobQueue::setTerminal(c, job, JobState::Cancelled, "cancelled by request");
            } else {
                records::requestCancel(c, job);
                running.push_back(job);
            }
        };
        cancelOne(id);
        return running;
    });
}

std::optional<JobQueue::PriorityChange> JobQueue::setPriority(uint64_t id, int priority) {
    auto out = m_store
                   .write([id, priority](Connection& c) -> std::optional<PriorityChange> {
                       auto row = records::job(c, id);
                       if (!row) return std::nullopt;
                       PriorityChange ch{row->kind, row->state, 0};
                       if (row->kind == JobKind::Sweep) {
                           if (isTerminal(row->state)) return ch;
                           records::setSweepPriority(c, id, priority);
                           ++ch.changed;
                           for (uint64_t m : records::ownSweepMembers(c, id))
                               if (records::setQueuedPriority(c, m, priority)) ++ch.changed;
                       } else if (records::setQueuedPriority(c, id, priority)) {
                           ++ch.changed;
                       }
                       return ch;
                   })
                   .get();
    if (out && out->changed > 0) notifyChanged();
    return out;
}

int JobQueue::recover(const std::string& dead_owner_prefix) {
    return writeEssentialAndNotify([&](Connection& c) {
        auto jobs = records::staleLeases(c, dead_owner_prefix, nowUnixMs());
        for (const auto& j : jobs) {
            if (j.cancel_requested)
                endRun(c, j.id, JobState::Cancelled, "cancelled by request");
            else
                records::requeue(c, j.id);
        }
        return static_cast<int>(jobs.size());
    });
}

int JobQueue::requeueExpired(const std::string& live_prefix) {
    int n = m_store
                .write([&](Connection& c) {
                    auto jobs = records::expiredLeases(c, live_prefix, nowUnixMs());
                    for (auto id : jobs) records::requeue(c, id);
                    return static_cast<int>(jobs.size());
                })
                .get();
    if (n > 0) notifyChanged();
    return n;
}

std::optional<JobRow> JobQueue::get(uint64_t id) {
    auto r = m_store.read();
    auto row = records::job(*r, id);
    if (row) overlay(*row);
    return row;
}

std::vector<JobRow> JobQueue::list(const JobFilter& f) {
    std::vector<JobRow> rows;
    {
        auto r = m_store.read();
        rows = records::listJobs(*r, f);
    }
    for (auto& row : rows) overlay(row);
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
    for (const auto& m : records::sweepMembers(*r, sweep_id)) ids.push_back(m.id);
    return ids;
}

std::size_t JobQueue::activeCount() {
    auto r = m_store.read();
    return records::activeJobCount(*r);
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
