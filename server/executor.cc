#include "executor.h"

#include <spdlog/spdlog.h>
#include <unistd.h>

#include <atomic>
#include <cmath>
#include <thread>
#include <mutex>

#include "convert.h"
#include "dem/codec.h"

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
        if (auto bytes = records::jobSpec(*r, state->job_id)) {
            v1::JobSpec js;
            if (js.ParseFromString(*bytes) && js.has_preparation()) s.seed = js.preparation().seed();
        }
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

void writeOscillationResult(Connection& c, uint64_t job_id, const SourceState& source, const dem::OscillationSpec& spec,
                            const dem::OscillationResult& r, const dem::WorldState& final_state,
                            const std::string& final_data, double final_pressure, double final_z,
                            const std::string& final_progress) {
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
    JobQueue::endRun(c, job_id, JobState::Succeeded, "", &final_progress);
}

JobRunner::JobRunner(JobQueue& queue, SampleHub& hub, ProgressBoard& progress, RunnerOptions options)
    : m_queue(queue), m_store(queue.store()), m_hub(hub), m_progress(progress), m_options(options) {}

void JobRunner::progress(const JobRow& job, const std::string& owner, const v1::Progress& p,
                         std::chrono::steady_clock::time_point& last_heartbeat) {
    m_progress.set(job.id, p);
    m_queue.notifyChanged();
    auto now = std::chrono::steady_clock::now();
    if (now - last_heartbeat >= m_options.heartbeat_interval) {
        last_heartbeat = now;
        m_queue.heartbeat(job.id, owner, m_options.lease_ttl, p.SerializeAsString());
    }
}

std::string finishedProgress(v1::Progress p, bool whole_cycles) {
    p.set_fraction(1.0);
    p.set_eta_seconds(0);
    if (whole_cycles) p.set_cycle(p.cycles_total());  // cycles are 0-based while running: all of them are done
    return p.SerializeAsString();
}

std::string JobRunner::finalProgress(uint64_t job_id, bool whole_cycles) const {
    // The protocols report once more at their end (every step done, fraction 1): that report, not
    // the last throttled heartbeat, is what a finished job shows ("100 %, step 900/900").
    return finishedProgress(m_progress.get(job_id).value_or(v1::Progress()), whole_cycles);
}

void JobRunner::run(const JobRow& job, JobControl& control, const std::string& owner) {
    v1::JobSpec spec;
    try {
        if (!spec.ParseFromString(job.spec)) throw std::runtime_error("stored spec does not parse");
        spdlog::info("job {}: start (attempt {}, {})", job.id, job.attempts, owner);
        if (spec.has_preparation())
            runPreparation(job, spec.preparation(), control, owner);
        else if (spec.has_oscillation())
            runOscillation(job, spec.oscillation(), control, owner);
        else
            throw std::runtime_error("job kind cannot run");
    } catch (const dem::SimulationError& e) {
        std::string msg = std::string("numerical failure at step ") + std::to_string(e.step) + ", t = " +
                          std::to_string(e.time) + ", particle " + std::to_string(e.particle_id) + ": " + e.what();
        spdlog::error("job {}: {}", job.id, msg);
        m_queue.recordEnd(job.id, JobState::Failed, msg);
    } catch (const std::exception& e) {
        spdlog::error("job {}: failed: {}", job.id, e.what());
        // An essential write: on a full disk it runs on the reserve the store freed, and if even
        // that fails the end is kept in memory (GetJob shows it) and written when space returns.
        m_queue.recordEnd(job.id, JobState::Failed, e.what());
    }
    m_progress.erase(job.id);
    m_queue.notifyChanged();
}

// A run that stopped early: cancelled (terminal, its checkpoints dropped) or shut down (requeued;
// on_checkpoint already queued the stop position, and the requeue commits after it).
static void endStopped(JobQueue& queue, uint64_t job_id, const JobControl& control) {
    if (control.cancel) {
        queue.recordEnd(job_id, JobState::Cancelled, "cancelled by request");
        spdlog::info("job {}: cancelled", job_id);
    } else {
        queue.store().write([&](Connection& c) { JobQueue::requeue(c, job_id); }, WriteClass::Essential).get();
        spdlog::info("job {}: checkpointed and requeued", job_id);
    }
}

void JobRunner::runPreparation(const JobRow& job, const v1::PreparationSpec& pspec, JobControl& control,
                               const std::string& owner) {
    dem::PreparationSpec spec = toCore(pspec, m_options.threads_per_job);
    dem::PreparationCheckpoint ck;
    if (auto data = loadCheckpoint(m_store, job.id)) {
        ck = dem::decodePreparationCheckpoint(*data);
        spdlog::info("job {}: resuming preparation at increment {} ({} targets emitted)", job.id, ck.increments_done,
                     ck.targets_emitted);
    }
    auto last_heartbeat = std::chrono::steady_clock::now();
    double last_pressure = 0, last_z = 0;
    dem::RelaxationRecord last_relaxation;
    auto wf = std::make_shared<PostedWriteFailure>();
    dem::PreparationCallbacks cb;
    cb.on_increment = [&](const dem::CompressionIncrement& inc) {
        last_pressure = inc.pressure;
        last_z = inc.z;
        last_relaxation = inc.relaxation;
    };
    cb.on_prepared = [&](double phi, const dem::WorldState& st) {
        auto data = std::make_shared<std::string>(dem::encodeState(st));
        double p = last_pressure, z = last_z;
        const dem::RelaxationRecord relax = last_relaxation;
        auto copy = std::make_shared<dem::WorldState>(st);
        m_store.post([=, id = job.id](Connection& c) { saveRunState(c, StateOrigin::Prepared, id, phi, *copy, p, z, *data, &relax); },
                     [wf](std::exception_ptr e) { wf->record(e); });
    };
    cb.on_checkpoint = [&](const dem::PreparationCheckpoint& pos) {
        auto data = std::make_shared<std::string>(dem::encodeCheckpoint(pos));
        m_store.post([=, id = job.id](Connection& c) { records::saveCheckpoint(c, id, *data, 0); },
                     [wf](std::exception_ptr e) { wf->record(e); });
    };
    cb.on_progress = [&](const dem::Progress& p) {
        v1::Progress pp;
        toProto(p, &pp);
        progress(job, owner, pp, last_heartbeat);
    };
    cb.stop = [&] { return control.stopRequested() || wf->failed; };

    dem::RunStatus status = dem::prepare(spec, cb, &ck);
    try {
        m_store.flush();  // the posted states and checkpoints have completed (or failed)
    } catch (...) {
        wf->record(std::current_exception());
    }
    wf->throwIfFailed();
    if (status == dem::RunStatus::Finished) {
        const std::string final_progress = finalProgress(job.id, false);
        m_store
            .write([&](Connection& c) { JobQueue::endRun(c, job.id, JobState::Succeeded, "", &final_progress); })
            .get();
        spdlog::info("job {}: preparation finished", job.id);
    } else {
        endStopped(m_queue, job.id, control);
    }
}

void JobRunner::runOscillation(const JobRow& job, const v1::OscillationSpec& ospec, JobControl& control,
                               const std::string& owner) {
    dem::OscillationSpec spec = toCore(ospec);
    SourceState source = loadSource(m_store, ospec);
    const int threads = m_options.threads_per_job;

    std::unique_ptr<dem::OscillationRun> run;
    uint64_t first_seq = 0;
    if (auto data = loadCheckpoint(m_store, job.id)) {
        dem::OscillationCheckpoint ck = dem::decodeOscillationCheckpoint(*data);
        first_seq = ck.next_seq;
        spdlog::info("job {}: resuming oscillation at step {} (seq {})", job.id, ck.step_in_run, first_seq);
        run = std::make_unique<dem::OscillationRun>(spec, ck, threads);
    } else {
        run = std::make_unique<dem::OscillationRun>(spec, source.world, threads);
    }
    // Samples written after the checkpoint by the interrupted attempt are regenerated (the run is
    // deterministic); dropping them keeps the stored sequence exactly what this attempt produces.
    m_store
        .write([&](Connection& c) { records::dropSamplesFrom(c, job.id, first_seq); })
        .get();

    auto wf = std::make_shared<PostedWriteFailure>();
    auto log = m_hub.open(job.id, first_seq);
    auto batch = std::make_shared<std::vector<dem::LoopSample>>();
    auto flushSamples = [&]() {
        if (batch->empty()) return;
        auto out = std::move(batch);
        batch = std::make_shared<std::vector<dem::LoopSample>>();
        batch->reserve(m_options.sample_batch);
        uint64_t through = out->back().seq + 1;
        m_store.post(
            [out, id = job.id](Connection& c) { records::saveSamples(c, id, *out); },
            [log, through, wf](std::exception_ptr e) {
                if (!e) log->markCommitted(through);
                wf->record(e);
            });
    };

    auto last_heartbeat = std::chrono::steady_clock::now();
    dem::OscillationCallbacks cb;
    cb.on_sample = [&](const dem::LoopSample& s) {
        log->append(s);
        batch->push_back(s);
        if (batch->size() >= m_options.sample_batch) flushSamples();
    };
    cb.on_cycle = [&](const dem::CycleModuli& m) {
        flushSamples();
        m_store.post([m, id = job.id](Connection& c) { records::saveCycle(c, id, m); },
                     [wf](std::exception_ptr e) { wf->record(e); });
    };
    cb.on_checkpoint = [&](const dem::OscillationCheckpoint& ck) {
        // Samples before the checkpoint are queued before it: they commit no later than it does.
        flushSamples();
        auto data = std::make_shared<std::string>(dem::encodeCheckpoint(ck));
        m_store.post([=, id = job.id, next = ck.next_seq](Connection& c) { records::saveCheckpoint(c, id, *data, next); },
                     [wf](std::exception_ptr e) { wf->record(e); });
    };
    cb.on_progress = [&](const dem::Progress& p) {
        v1::Progress pp;
        toProto(p, &pp);
        progress(job, owner, pp, last_heartbeat);
    };
    cb.stop = [&] { return control.stopRequested() || wf->failed; };
    cb.checkpoint_every_cycles = m_options.checkpoint_every_cycles;

    dem::RunStatus status;
    try {
        status = run->run(cb);
        flushSamples();
    } catch (...) {
        flushSamples();
        log->finish();
        m_hub.close(job.id, log);
        throw;
    }
    // The run's posted writes have all completed (or failed) before it is judged.
    try {
        m_store.flush();
    } catch (...) {
        wf->record(std::current_exception());
    }
    if (wf->failed) {
        log->finish();
        m_hub.close(job.id, log);
        wf->throwIfFailed();
    }

    if (status == dem::RunStatus::Finished) {
        const dem::OscillationResult& r = run->result();
        dem::WorldState final_state = run->world().state();
        std::string final_data = dem::encodeState(final_state);
        const dem::Measurements fm = run->world().measure();
        const std::string final_progress = finalProgress(job.id, true);
        m_store
            .write([&](Connection& c) {
                writeOscillationResult(c, job.id, source, spec, r, final_state, final_data, fm.pressure, fm.z, final_progress);
            })
            .get();
        spdlog::info("job {}: oscillation finished, G' = {:.6g}, G'' = {:.6g}", job.id, r.storage_modulus, r.loss_modulus);
    } else {
        endStopped(m_queue, job.id, control);
    }
    log->markCommitted(log->next());
    log->finish();
    m_hub.close(job.id, log);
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
