#include "run_driver.h"

#include <spdlog/spdlog.h>

#include <memory>

#include "convert.h"
#include "dem/codec.h"

namespace shearjam {

namespace {

void runPreparation(const v1::PreparationSpec& pspec, const RunResume& resume, RunSink& sink) {
    dem::PreparationSpec spec = toCore(pspec, resume.threads);
    dem::PreparationCheckpoint ck;
    if (!resume.checkpoint.empty()) {
        ck = dem::decodePreparationCheckpoint(resume.checkpoint);
        spdlog::info("job {}: resuming preparation at increment {} ({} targets emitted)", resume.job_id,
                     ck.increments_done, ck.targets_emitted);
    }
    // on_prepared follows the on_increment of the compression step that reached the target.
    dem::CompressionIncrement last;
    dem::PreparationCallbacks cb;
    cb.on_increment = [&](const dem::CompressionIncrement& inc) { last = inc; };
    cb.on_prepared = [&](double phi, const dem::WorldState& st) { sink.preparedState(phi, st, last); };
    cb.on_checkpoint = [&](const dem::PreparationCheckpoint& pos) { sink.checkpoint(dem::encodeCheckpoint(pos), 0); };
    cb.on_progress = [&](const dem::Progress& p) { sink.progress(p); };
    cb.stop = [&] { return sink.stopRequested(); };
    const dem::RunStatus status = dem::prepare(spec, cb, &ck);
    sink.settle();
    if (status == dem::RunStatus::Finished)
        sink.preparationFinished();
    else
        sink.stopped();
}

void runOscillation(const v1::OscillationSpec& ospec, const RunResume& resume, RunSink& sink) {
    dem::OscillationSpec spec = toCore(ospec);
    std::unique_ptr<dem::OscillationRun> run;
    if (!resume.checkpoint.empty()) {
        dem::OscillationCheckpoint ck = dem::decodeOscillationCheckpoint(resume.checkpoint);
        spdlog::info("job {}: resuming oscillation at step {} (seq {})", resume.job_id, ck.step_in_run, ck.next_seq);
        run = std::make_unique<dem::OscillationRun>(spec, ck, resume.threads);
    } else {
        run = std::make_unique<dem::OscillationRun>(spec, resume.source, resume.threads);
    }
    const std::size_t batch_max = resume.sample_batch > 0 ? resume.sample_batch : 256;
    std::vector<dem::LoopSample> batch;
    std::vector<dem::CycleModuli> cycles;
    batch.reserve(batch_max);
    auto flush = [&] {
        if (batch.empty() && cycles.empty()) return;
        sink.samples(batch, cycles);
        batch.clear();
        cycles.clear();
    };
    dem::OscillationCallbacks cb;
    cb.on_sample = [&](const dem::LoopSample& s) {
        sink.sample(s);
        batch.push_back(s);
        if (batch.size() >= batch_max) flush();
    };
    cb.on_cycle = [&](const dem::CycleModuli& m) {
        cycles.push_back(m);
        flush();
    };
    cb.on_checkpoint = [&](const dem::OscillationCheckpoint& ck) {
        flush();  // the samples before a checkpoint reach the record no later than it
        sink.checkpoint(dem::encodeCheckpoint(ck), ck.next_seq);
    };
    cb.on_progress = [&](const dem::Progress& p) { sink.progress(p); };
    cb.stop = [&] { return sink.stopRequested(); };
    cb.checkpoint_every_cycles = resume.checkpoint_every_cycles;
    dem::RunStatus status;
    try {
        status = run->run(cb);
    } catch (const dem::SimulationError&) {
        // The samples up to a numerical failure are kept, as those of any run (a failure of the
        // sink itself propagates as it is: its record is what failed).
        flush();
        throw;
    }
    flush();
    sink.settle();
    if (status == dem::RunStatus::Finished)
        sink.oscillationFinished(*run);
    else
        sink.stopped();
}

}  // namespace

void runJob(const v1::JobSpec& spec, const RunResume& resume, RunSink& sink) {
    if (spec.has_preparation())
        runPreparation(spec.preparation(), resume, sink);
    else if (spec.has_oscillation())
        runOscillation(spec.oscillation(), resume, sink);
    else
        throw std::runtime_error("job kind cannot run");
}

std::string runFailure(const std::exception& e) {
    if (const auto* s = dynamic_cast<const dem::SimulationError*>(&e))
        return std::string("numerical failure at step ") + std::to_string(s->step) + ", t = " + std::to_string(s->time) +
               ", particle " + std::to_string(s->particle_id) + ": " + s->what();
    return e.what();
}

}  // namespace shearjam
