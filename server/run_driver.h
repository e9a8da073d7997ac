// One run driver for both places a job runs: the daemon's own worker threads (JobRunner,
// executor.h, with a sink that writes to the store) and a remote shearjam-worker (worker/main.cc,
// with a sink that posts over shearjam.v1.Workers). runJob wires the engine's protocol callbacks
// (dem::prepare, dem::OscillationRun) once: what a run reports, in which order, batched how, is
// the same wherever it runs, and only where it goes differs.
#pragma once

#include <cstddef>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "dem/protocols.h"
#include "shearjam/v1/shearjam.pb.h"

namespace shearjam {

// Where a run starts: its latest checkpoint (codec bytes; empty: from the start) and, for an
// oscillation, the state it starts from without one. The knobs are the daemon's.
struct RunResume {
    uint64_t job_id = 0;  // for the log lines
    std::string checkpoint;
    dem::WorldState source;  // oscillation only
    int threads = 1;
    int checkpoint_every_cycles = 1;
    std::size_t sample_batch = 256;  // loop samples per sink.samples() call
};

// Where a run's reports go. Calls come from the run's own thread, in run order: the samples
// before a checkpoint, and the cycles they complete, are handed over before that checkpoint.
class RunSink {
public:
    virtual ~RunSink() = default;
    // Polled by the protocols (every ~1000 steps).
    virtual bool stopRequested() = 0;
    // Every protocol report (the last one of a finished run: every step done).
    virtual void progress(const dem::Progress& p) = 0;
    // A preparation reached a target; `at` is the compression increment that produced it.
    virtual void preparedState(double phi, const dem::WorldState& st, const dem::CompressionIncrement& at) = 0;
    // An encoded checkpoint (next_seq: an oscillation's next loop sample; 0 for a preparation).
    virtual void checkpoint(const std::string& data, uint64_t next_seq) = 0;
    // Each loop sample as it is made (live streams); the same samples then come in batches.
    virtual void sample(const dem::LoopSample&) {}
    // A batch of contiguous samples and the cycles that they complete (either may be empty).
    virtual void samples(const std::vector<dem::LoopSample>& batch, const std::vector<dem::CycleModuli>& cycles) = 0;
    // After the protocol returned, before the outcome: everything handed over has reached the
    // record, or this throws (a run must not succeed with a lost write).
    virtual void settle() {}
    virtual void preparationFinished() = 0;
    virtual void oscillationFinished(const dem::OscillationRun& run) = 0;
    // Stopped early (stopRequested): the sink knows whether for a cancel or a shutdown.
    virtual void stopped() = 0;
};

// Runs a job's spec (a preparation or an oscillation) to its end. Engine errors propagate
// (dem::SimulationError, dem::CodecError for a bad checkpoint, std::runtime_error for a kind that
// cannot run); runFailure() words them.
void runJob(const shearjam::v1::JobSpec& spec, const RunResume& resume, RunSink& sink);

// The message a failed run ends with (a numerical failure names step, time and particle).
std::string runFailure(const std::exception& e);

}  // namespace shearjam
