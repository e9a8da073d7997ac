#include "executor.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <thread>
#include <mutex>

#include "convert.h"
#include "run_driver.h"
#include "dem/codec.h"
#include "shearjam_version.h"

namespace shearjam {

// ---------------------------------------------------------------- ProgressBoard

void ProgressBoard::set(uint64_t id, const v1::Progress& p) {
    std::lock_guard lock(m_mutex);
    m_progress[id] = p;
}
std::optional<v1::Progress> ProgressBoard::get(uint64_t id) const {
    std::lock_guard lock(m_mutex);
    auto it = m_progress.find(id);
    if (it == m_progress.end()) return std::nullopt;
    return it->second;
}
void ProgressBoard::erase(uint64_t id) {
    std::lock_guard lock(m_mutex);
    m_progress.erase(id);
}

// ---------------------------------------------------------------- JobRunner

// The first failure of a posted (fire-and-forget) write of a run. A run must not go on, or succeed,
// once one of its samples, moduli, states or checkpoints was lost (e.g. SQLITE_FULL, disk full): it
// stops at its next stop check and fails with the database's message (tests/reliability/test_disk_full.py).
// Shared: the writer thread may complete a posted write after the run has returned.
struct PostedWriteFailure {
    std::atomic<bool> failed{false};
    std::mutex mutex;
    std::string what;
    void record(std::exception_ptr e) {
        if (!e) return;
        std::lock_guard lock(mutex);
        if (failed) return;
        try {
            std::rethrow_exception(e);
        } catch (const std::exception& x) {
            what = x.what();
        } catch (...) {
            what = "unknown error";
        }
        failed = true;
    }
    void throwIfFailed() {
        if (!failed) return;
        std::lock_guard lock(mutex);
        throw std::runtime_error("a database write of this run failed, the run was stopped: " + what);
    }
};

uint64_t preparationSeed(const std::string& spec_bytes) {
    v1::JobSpec js;
    return js.ParseFromString(spec_bytes) && js.has_preparation() ? js.preparation().seed() : 0;
}

SourceState loadSource(Store& store, const v1::OscillationSpec& spec) {
    auto r = store.read();
    std::optional<StateRecord> state;
    if (spec.has_preparation()) {
        state = records::preparedState(*r, spec.preparation().job_id(), spec.preparation().phi(), true);
        if (!state)
            throw std::runtime_error("preparation job " + std::to_string(spec.preparation().job_id()) +
                                     " has no prepared state at phi = " + std::to_string(spec.preparation().phi()));
    } else {
        state = records::stateById(*r, spec.state_id(), true);
        if (!state) throw std::runtime_error("state " + std::to_string(spec.state_id()) + " does not exist");
    }
    SourceState s;
    s.phi = state->phi;
    s.world = dem::decodeState(state->data);
    s.n = s.world.particles.size();
    s.mu = s.world.contact.mu;
    if (state->job_id != 0) {
        if (auto bytes = records::jobSpec(*r, state->job_id)) s.seed = preparationSeed(*bytes);
    }
    return s;
}

std::optional<std::string> loadCheckpoint(Store& store, uint64_t job_id) {
    auto r = store.read();
    return records::checkpoint(*r, job_id);
}

void saveRunState(Connection& c, StateOrigin origin, uint64_t job_id, double phi, const dem::WorldState& st,
                  double pressure, double z, const std::string& data, const dem::RelaxationRecord* relaxation) {
    StateRecord s;
    s.origin = origin;
    s.job_id = job_id;
    s.phi = phi;
    s.phi_actual = areaFraction(st);
    s.n = st.particles.size();
    s.pressure = pressure;
    s.z = z;
    s.data = data;
    if (relaxation) s.relaxation = *relaxation;
    records::saveState(c, s);
}

std::optional<double> startFromStoredState(Connection& c, uint64_t job_id, const v1::PreparationSpec& spec,
                                           const std::vector<uint64_t>& sources) {
    const dem::PreparationSpec core = toCore(spec, 1);
    const double first = *std::min_element(core.phi_targets.begin(), core.phi_targets.end());
    // The sources' states below the first target, latest first (a state stored before relaxation
    // records existed cannot continue them: skipped).
    std::vector<StateRecord> below;
    for (uint64_t src : sources)
        for (StateRecord& s : records::preparedStates(c, src))
            if (s.phi < first && s.relaxation.steps > 0) below.push_back(std::move(s));
    std::sort(below.begin(), below.end(), [](const StateRecord& a, const StateRecord& b) { return a.phi > b.phi; });
    for (const StateRecord& s : below) {
        auto full = records::preparedState(c, s.job_id, s.phi, true);
        if (!full) continue;
        try {
            const dem::PreparationCheckpoint ck = dem::checkpointAfterTarget(core, s.phi, dem::decodeState(full->data), s.relaxation);
            records::saveCheckpoint(c, job_id, dem::encodeCheckpoint(ck), 0);
        } catch (const std::invalid_argument&) {
            continue;  // on the first target's own increment: an earlier state will do
        }
        spdlog::info("job {}: continues preparation job {} from its state at phi = {}", job_id, s.job_id, s.phi);
        return s.phi;
    }
    return std::nullopt;
}

RunIdentity thisBinary() { return {engineVersion(), gitRevision()}; }

void recordProvenance(Connection& c, uint64_t job_id, uint64_t seed, const RunIdentity& who) {
    auto job = records::provenance(c, job_id);  // the job row's spec hash and spec bytes
    if (!job) throw std::runtime_error("job " + std::to_string(job_id) + " vanished before its provenance was recorded");
    v1::JobSpec spec;
    if (!spec.ParseFromString(job->spec)) throw std::runtime_error("job " + std::to_string(job_id) + ": stored spec does not parse");
    ProvenanceRecord p;
    p.job_id = job_id;
    p.spec_hash = job->spec_hash;  // the deduplication key's, as stored with the job
    p.engine_version = who.engine_version.empty() ? "unknown" : who.engine_version;
    p.git_revision = who.git_revision.empty() ? "unknown" : who.git_revision;
    p.seed = seed;
    p.canonical_spec = canonicalJson(spec);
    records::saveProvenance(c, p);
}

void writeOscillationResult(Connection& c, uint64_t job_id, const SourceState& source, const dem::OscillationSpec& spec,
                            const dem::OscillationResult& r, const dem::WorldState& final_state,
                            const std::string& final_data, double final_pressure, double final_z,
                            const std::string& final_progress, const RunIdentity& who) {
    const dem::Measurements& a = r.after_switch;
    ResultRecord row;
    row.job_id = job_id;
    row.n = source.n;
    row.seed = source.seed;
    row.mu = source.mu;
    row.phi = source.phi;
    row.gamma0_initial = spec.gamma0_initial;
    row.gamma0_probe = spec.gamma0_probe;
    row.theta = spec.theta;
    row.omega = spec.omega;
    row.storage_modulus = r.storage_modulus;
    row.loss_modulus = r.loss_modulus;
    row.viscosity = r.viscosity;
    row.stress_anisotropy = a.stress_anisotropy;
    row.fabric_anisotropy = a.fabric_anisotropy;
    row.z = a.z;
    row.z_nonrattler = a.z_nonrattler;
    row.pressure = a.pressure;
    row.shear_stress = a.shear_stress;
    row.steps = r.steps;
    row.dt = r.dt;
    // The quality follows from the cycles with the spec's tolerance (a remote worker's result
    // arrives as a decoded checkpoint, which does not carry it).
    row.quality = dem::assessQuality(r, spec.drift_tolerance);
    records::saveResult(c, row);
    // The per-cycle rows are rewritten from the result: identical to what on_cycle wrote,
    // and complete even for cycles reported by an earlier attempt.
    records::dropCycles(c, job_id);
    for (const auto& m : r.cycles) records::saveCycle(c, job_id, m);
    saveRunState(c, StateOrigin::Final, job_id, areaFraction(final_state), final_state, final_pressure, final_z, final_data);
    recordProvenance(c, job_id, source.seed, who);
    JobQueue::endRun(c, job_id, JobState::Succeeded, "", &final_progress);
}

JobRunner::JobRunner(JobQueue& queue, SampleHub& hub, ProgressBoard& progress, RunnerOptions options)
    : m_queue(queue), m_store(queue.store()), m_hub(hub), m_progress(progress), m_options(options) {}

std::string finishedProgress(v1::Progress p, bool whole_cycles) {
    p.set_fraction(1.0);
    p.set_eta_seconds(0);
    if (whole_cycles) p.set_cycle(p.cycles_total());  // cycles are 0-based while running: all of them are done
    return p.SerializeAsString();
}

// The store side of a run (run_driver.h): every report is posted to the writer queue (a run never
// waits for the database), progress goes to the board and, throttled, to the lease heartbeat;
// only the end waits for its commit.
class JobRunner::StoreSink final : public RunSink {
public:
    // An oscillation's sink has its source (the results row's metadata), spec and live log.
    StoreSink(JobRunner& runner, const JobRow& job, JobControl& control, const std::string& owner,
              const SourceState* source = nullptr, const dem::OscillationSpec* spec = nullptr,
              std::shared_ptr<SampleLog> log = nullptr)
        : m_r(runner), m_job(job), m_control(control), m_owner(owner), m_source(source), m_spec(spec), m_log(std::move(log)) {}

    bool stopRequested() override { return m_control.stopRequested() || m_wf->failed; }

    void progress(const dem::Progress& p) override {
        v1::Progress pp;
        toProto(p, &pp);
        m_r.m_progress.set(m_job.id, pp);
        m_r.m_queue.notifyChanged();
        auto now = std::chrono::steady_clock::now();
        if (now - m_last_heartbeat >= m_r.m_options.heartbeat_interval) {
            m_last_heartbeat = now;
            m_r.m_queue.heartbeat(m_job.id, m_owner, m_r.m_options.lease_ttl, pp.SerializeAsString());
        }
    }

    void preparedState(double phi, const dem::WorldState& st, const dem::CompressionIncrement& at) override {
        auto data = std::make_shared<std::string>(dem::encodeState(st));
        auto copy = std::make_shared<dem::WorldState>(st);
        const double p = at.pressure, z = at.z;
        const dem::RelaxationRecord relax = at.relaxation;
        m_r.m_store.post(
            [=, id = m_job.id](Connection& c) { saveRunState(c, StateOrigin::Prepared, id, phi, *copy, p, z, *data, &relax); },
            [wf = m_wf](std::exception_ptr e) { wf->record(e); });
    }

    void checkpoint(const std::string& bytes, uint64_t next_seq) override {
        auto data = std::make_shared<std::string>(bytes);
        m_r.m_store.post([=, id = m_job.id](Connection& c) { records::saveCheckpoint(c, id, *data, next_seq); },
                         [wf = m_wf](std::exception_ptr e) { wf->record(e); });
    }

    void sample(const dem::LoopSample& s) override { m_log->append(s); }

    void samples(const std::vector<dem::LoopSample>& batch, const std::vector<dem::CycleModuli>& cycles) override {
        auto out = std::make_shared<std::vector<dem::LoopSample>>(batch);
        auto done = std::make_shared<std::vector<dem::CycleModuli>>(cycles);
        const uint64_t through = batch.empty() ? 0 : batch.back().seq + 1;
        m_r.m_store.post(
            [out, done, id = m_job.id](Connection& c) {
                records::saveSamples(c, id, *out);
                for (const auto& m : *done) records::saveCycle(c, id, m);
            },
            [log = m_log, through, wf = m_wf](std::exception_ptr e) {
                if (!e && through > 0) log->markCommitted(through);
                wf->record(e);
            });
    }

    void settle() override {
        try {
            m_r.m_store.flush();  // the posted writes have completed (or failed)
        } catch (...) {
            m_wf->record(std::current_exception());
        }
        m_wf->throwIfFailed();
    }

    void preparationFinished() override {
        const std::string final_progress = m_r.finalProgress(m_job.id, false);
        m_r.m_store
            .write([&](Connection& c) {
                recordProvenance(c, m_job.id, preparationSeed(m_job.spec), thisBinary());
                JobQueue::endRun(c, m_job.id, JobState::Succeeded, "", &final_progress);
            })
            .get();
        spdlog::info("job {}: preparation finished", m_job.id);
    }

    void oscillationFinished(const dem::OscillationRun& run) override {
        const dem::OscillationResult& r = run.result();
        const dem::WorldState final_state = run.world().state();
        const std::string final_data = dem::encodeState(final_state);
        const dem::Measurements fm = run.world().measure();
        const std::string final_progress = m_r.finalProgress(m_job.id, true);
        m_r.m_store
            .write([&](Connection& c) {
                writeOscillationResult(c, m_job.id, *m_source, *m_spec, r, final_state, final_data, fm.pressure, fm.z,
                                       final_progress, thisBinary());
            })
            .get();
        spdlog::info("job {}: oscillation finished, G' = {:.6g}, G'' = {:.6g}", m_job.id, r.storage_modulus, r.loss_modulus);
    }

    // A run that stopped early: cancelled (terminal, its checkpoint dropped) or shut down
    // (requeued; the stop position's checkpoint is queued before the requeue, which commits after it).
    void stopped() override {
        if (m_control.cancel) {
            m_r.m_queue.recordEnd(m_job.id, JobState::Cancelled, "cancelled by request");
            spdlog::info("job {}: cancelled", m_job.id);
        } else {
            m_r.m_store.write([&](Connection& c) { JobQueue::requeue(c, m_job.id); }, WriteClass::Essential).get();
            spdlog::info("job {}: checkpointed and requeued", m_job.id);
        }
    }

private:
    JobRunner& m_r;
    const JobRow& m_job;
    JobControl& m_control;
    const std::string& m_owner;
    const SourceState* m_source;
    const dem::OscillationSpec* m_spec;
    std::shared_ptr<SampleLog> m_log;
    std::shared_ptr<PostedWriteFailure> m_wf = std::make_shared<PostedWriteFailure>();
    std::chrono::steady_clock::time_point m_last_heartbeat = std::chrono::steady_clock::now();
};

std::string JobRunner::finalProgress(uint64_t job_id, bool whole_cycles) const {
    // The protocols report once more at their end (every step done, fraction 1): that report, not
    // the last throttled heartbeat, is what a finished job shows ("100 %, step 900/900").
    return finishedProgress(m_progress.get(job_id).value_or(v1::Progress()), whole_cycles);
}

void JobRunner::run(const JobRow& job, JobControl& control, const std::string& owner) {
    try {
        v1::JobSpec spec;
        if (!spec.ParseFromString(job.spec)) throw std::runtime_error("stored spec does not parse");
        spdlog::info("job {}: start (attempt {}, {})", job.id, job.attempts, owner);
        RunResume resume;
        resume.job_id = job.id;
        resume.checkpoint = loadCheckpoint(m_store, job.id).value_or("");
        resume.threads = m_options.threads_per_job;
        resume.checkpoint_every_cycles = m_options.checkpoint_every_cycles;
        resume.sample_batch = m_options.sample_batch;
        if (!spec.has_oscillation()) {
            StoreSink sink(*this, job, control, owner);
            runJob(spec, resume, sink);
        } else {
            const SourceState source = loadSource(m_store, spec.oscillation());
            resume.source = source.world;
            const uint64_t first_seq =
                resume.checkpoint.empty() ? 0 : dem::decodeOscillationCheckpoint(resume.checkpoint).next_seq;
            // Samples written after the checkpoint by the interrupted attempt are regenerated (the
            // run is deterministic); dropping them keeps the stored sequence exactly this attempt's.
            m_store.write([&](Connection& c) { records::dropSamplesFrom(c, job.id, first_seq); }).get();
            auto log = m_hub.open(job.id, first_seq);
            // The live log ends with the run, however it ends; a run that reached its outcome has
            // every sample committed.
            struct LogClose {
                SampleHub& hub;
                uint64_t id;
                std::shared_ptr<SampleLog> log;
                bool complete = false;
                ~LogClose() {
                    if (complete) log->markCommitted(log->next());
                    log->finish();
                    hub.close(id, log);
                }
            } closer{m_hub, job.id, log};
            const dem::OscillationSpec core_spec = toCore(spec.oscillation());
            StoreSink sink(*this, job, control, owner, &source, &core_spec, log);
            runJob(spec, resume, sink);
            closer.complete = true;
        }
    } catch (const std::exception& e) {
        const std::string msg = runFailure(e);
        spdlog::error("job {}: failed: {}", job.id, msg);
        // An essential write: on a full disk it runs on the reserve the store freed, and if even
        // that fails the end is kept in memory (GetJob shows it) and written when space returns.
        m_queue.recordEnd(job.id, JobState::Failed, msg);
    }
    m_progress.erase(job.id);
    m_queue.notifyChanged();
}

// ---------------------------------------------------------------- LocalExecutor

LocalExecutor::LocalExecutor(JobQueue& queue, JobRunner& runner, int workers)
    : m_queue(queue), m_runner(runner), m_workers(workers < 1 ? 1 : workers) {
    char host[256] = {0};
    ::gethostname(host, sizeof host - 1);
    m_prefix = std::string("local/") + host + "/" + std::to_string(::getpid()) + "/";
}

LocalExecutor::~LocalExecutor() { shutdown(); }

void LocalExecutor::start() {
    for (int k = 0; k < m_workers; ++k) m_threads.emplace_back([this, k] { workerLoop(k); });
}

void LocalExecutor::wake() {
    {
        std::lock_guard lock(m_mutex);
        ++m_wakes;
    }
    m_cv.notify_all();
}

void LocalExecutor::cancel(uint64_t job_id) {
    std::lock_guard lock(m_mutex);
    auto it = m_running.find(job_id);
    if (it != m_running.end()) it->second->cancel = true;
}

void LocalExecutor::shutdown() {
    {
        std::lock_guard lock(m_mutex);
        if (m_stop && m_threads.empty()) return;
        m_stop = true;
        for (auto& [id, control] : m_running) control->shutdown = true;
    }
    m_cv.notify_all();
    for (auto& t : m_threads)
        if (t.joinable()) t.join();
    m_threads.clear();
}

int LocalExecutor::runningCount() const {
    std::lock_guard lock(m_mutex);
    return static_cast<int>(m_running.size());
}

void LocalExecutor::workerLoop(int index) {
    const std::string owner = m_prefix + std::to_string(index);
    while (true) {
        uint64_t wakes;
        {
            std::lock_guard lock(m_mutex);
            if (m_stop) return;
            wakes = m_wakes;
        }
        std::optional<JobRow> job;
        try {
            // A full disk takes no new runs: each would fail at its first write.
            if (!m_queue.store().diskFull()) job = m_queue.lease(owner, std::chrono::milliseconds(60'000));
        } catch (const std::exception& e) {
            spdlog::error("worker {}: cannot lease a job: {}", index, e.what());
        }
        if (!job) {
            std::unique_lock lock(m_mutex);
            // Poll anyway once a second: a dependency may have finished in another process (Slurm).
            m_cv.wait_for(lock, std::chrono::seconds(1), [&] { return m_stop || m_wakes != wakes; });
            continue;
        }
        JobControl control;
        {
            std::lock_guard lock(m_mutex);
            if (job->cancel_requested) control.cancel = true;
            if (m_stop) control.shutdown = true;
            m_running[job->id] = &control;
        }
        m_runner.run(*job, control, owner);
        {
            std::lock_guard lock(m_mutex);
            m_running.erase(job->id);
        }
        // A finished job may unblock its dependents for the other workers.
        wake();
    }
}

}  // namespace shearjam
