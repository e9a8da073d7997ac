// Every protobuf <-> core conversion of the daemon, and the validation of every request field.
// Nothing else in server/ builds a dem:: spec from a message or a message from a dem:: result.
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "dem/bisection.h"
#include "dem/config.h"
#include "dem/ensemble.h"
#include "dem/protocols.h"
#include "dem/world.h"
#include "spec_hash.h"
#include "shearjam/v1/shearjam.pb.h"
#include "shearjam/v1/worker.pb.h"

namespace shearjam {

struct StateRecord;
struct CycleRecord;
struct ResultRecord;
struct ProvenanceRecord;
struct ValueRange;

// v1:: below is the nested namespace shearjam::v1 itself (an alias of the same name is ill-formed; clang rejects it).

// Configurable limits (shearjamd flags), with safe defaults.
struct Limits {
    uint64_t max_n = 20000;            // disks per job
    uint32_t max_queue = 10000;        // jobs QUEUED or RUNNING at once (a sweep counts its points)
    int max_samples_per_cycle = 4096;  // loop samples per cycle
    int max_message_bytes = 64 << 20;  // gRPC receive/send limit
    std::size_t max_list_size = 1000;  // entries of phi_targets / sweep lists
    int max_streams = 256;             // WatchJob + StreamLoop calls open at once (each holds a gRPC thread)
};

// The API's own limits: where the daemon accepts less than the core's physical validity
// (dem::validate, which every spec passes as well). One row per field, the only place these
// numbers are written; docs/RELIABILITY.md ("API limits") lists them. The daemon's configurable
// limits (--max-n, --max-samples-per-cycle, ...) are in Limits above.
struct ApiLimit {
    const char* field;  // shearjam.v1 message.field; a sweep's lists use their element's row
    double lo, hi;
    bool open_lo, open_hi;
    const char* why;
};
const std::vector<ApiLimit>& apiLimits();
// The row of `field`; throws std::logic_error for a field without one (a programming error).
const ApiLimit& apiLimit(const std::string& field);
// The allowed range as messages and docs write it, e.g. "(0, 0.1]".
std::string describeRange(const ApiLimit& limit);

// Fills every unset optional field of `spec` with the engine's default (the canonical form, whose
// deterministic serialization is the deduplication key) and validates every field. Field paths
// are named from the request root, e.g. "spec.preparation.dphi". Returns the errors (none: valid).
std::vector<dem::FieldError> canonicalize(v1::JobSpec& spec, const Limits& limits);
std::vector<dem::FieldError> canonicalize(v1::ContactParams& p, const std::string& path);
std::vector<dem::FieldError> canonicalize(v1::EngineParams& p, const std::string& path);

// The peak strain rate gamma0 omega up to which docs/VALIDATION.md found the moduli rate
// independent and the runs free of runaway overlaps ("Large amplitudes need a lower omega").
inline constexpr double kValidatedPeakStrainRate = 1e-2;
// What an accepted (canonical) spec asks beyond what was validated: one line each, naming the
// fields and what to change. SubmitJob returns them as warnings; the job runs as asked.
std::vector<std::string> specWarnings(const v1::JobSpec& canonical);

// Other request fields.
std::vector<dem::FieldError> validatePriority(int32_t priority);
std::vector<dem::FieldError> validatePageSize(int32_t page_size, int32_t max, const std::string& path);
std::vector<dem::FieldError> validateRange(const v1::Range& r, const std::string& path);
std::vector<dem::FieldError> validateImport(v1::ImportStateRequest& req);
std::vector<dem::FieldError> validateThresholds(v1::GetPhaseDiagramRequest& req);
// A bisection's own fields (defaults filled in: resolution, thresholds) against its preparation's
// spec; the probes' oscillation fields are checked by canonicalize.
std::vector<dem::FieldError> validateBisect(v1::BisectRequest& req, const v1::PreparationSpec& preparation);

// Deterministic bytes of a message; their specHash (spec_hash.h) is the deduplication key.
std::string canonicalBytes(const google::protobuf::Message& m);
// The canonical spec as JSON (Provenance.canonical_spec): the one rendering every result, state
// and export carries. Deterministic; parses back (JsonStringToMessage) to the same message.
std::string canonicalJson(const google::protobuf::Message& m);

// Sweep expansion: the preparation (phi_targets = the sweep's phis, sorted) and one oscillation
// spec per (phi, gamma0_I, theta), in that nesting order. Their source is
// FromPreparation{preparation_job_id, phi}. Requires a canonical sweep.
// A sweep's placement seeds: seeds.values, or {preparation.seed} without a seed list.
std::vector<uint64_t> sweepSeeds(const v1::SweepSpec& sweep);
v1::PreparationSpec sweepPreparation(const v1::SweepSpec& sweep);  // for its first seed
v1::PreparationSpec sweepPreparation(const v1::SweepSpec& sweep, uint64_t seed);
std::vector<v1::OscillationSpec> sweepPoints(const v1::SweepSpec& sweep, uint64_t preparation_job_id);
// Copies the oscillation parameters set in `p` into `spec` (a sweep point, a bisection probe).
void copyOscillationParams(const v1::OscillationParams& p, v1::OscillationSpec& spec);

// proto -> core (canonical specs only; threads is the daemon's --threads-per-job).
dem::ContactParams toCore(const v1::ContactParams& p);
dem::EngineParams toCore(const v1::EngineParams& p, int threads);
dem::PreparationSpec toCore(const v1::PreparationSpec& p, int threads);
dem::OscillationSpec toCore(const v1::OscillationSpec& p);
dem::Thresholds toCore(const v1::GetPhaseDiagramRequest& req);
dem::CycleModuli toCore(const v1::CycleModuli& c);  // a remote worker's cycle
// A validated bisection of the preparation `prep` (its compression grid: phi_initial + k dphi).
dem::BisectPlan toCore(const v1::BisectRequest& req, const v1::PreparationSpec& prep);
dem::LoopSample toCore(const v1::LoopSample& s);    // a remote worker's sample

// core -> proto
void toProto(const dem::ContactParams& c, v1::ContactParams* out);
void toProto(const dem::RelaxationRecord& r, v1::RelaxationRecord* out);
dem::RelaxationRecord toCore(const v1::RelaxationRecord& r);
// The same record on the worker's wire: WorkerStateRequest's flat relax_* fields.
void toProto(const dem::RelaxationRecord& r, v1::WorkerStateRequest* out);
dem::RelaxationRecord relaxationOf(const v1::WorkerStateRequest& req);
void toProto(const dem::EngineParams& e, v1::EngineParams* out);
void toProto(const dem::Progress& p, v1::Progress* out);
void toProto(const dem::LoopSample& s, v1::LoopSample* out);
void toProto(const dem::CycleModuli& c, v1::CycleModuli* out);
// The quality of a result; `stress_anisotropy` of the row is cleared when P is below its floor.
void toProto(const dem::ModulusQuality& q, v1::ModulusQuality* out);
void toProto(const dem::ContactForce& f, v1::ContactForce* out);
void toProto(const dem::PhaseLabel& l, v1::PhaseLabel* out);
void toProto(const dem::DstPoint& d, v1::DstPoint* out);
void toProto(const dem::ThresholdPoint& t, v1::ThresholdPoint* out);
v1::Phase toProto(dem::Phase p);
// Ensembles over seeds (docs/MODEL.md §10).
void toProto(const dem::Estimate& e, v1::Estimate* out);
void toProto(const dem::EnsemblePoint& p, v1::EnsembleRow* out);  // the point's own fields only
void toProto(const dem::Uncertain& u, v1::Uncertain* out);
void toProto(const dem::PhaseCell& c, v1::PhaseCell* out);
void toProto(const dem::EnsembleThreshold& t, v1::ThresholdEstimate* out);
void toProto(const dem::EnsembleDst& d, v1::DstEstimate* out);
void toProto(const dem::EnsemblePhaseDiagram& d, v1::GetPhaseDiagramResponse* out);  // the ensemble fields

// The records layer's rows (records.h; convert_records.cc). A state's info takes the decoded
// state for the fields that live in its bytes (box side, strain, contact, engine), or null.
void toProto(const StateRecord& s, const dem::WorldState* w, v1::StateInfo* out);
void toProto(const StateRecord& s, v1::PreparedStateInfo* out);
void toProto(const CycleRecord& c, v1::CycleModuli* out);  // NULL columns stay unset
void toProto(const ResultRecord& r, v1::ResultRow* out);  // provenance apart (service_common.h)
// What the record holds; one not recorded gets git revision "unknown" and its canonical spec from
// the job's stored bytes. Its seed, when not recorded, is the caller's to find (it may live in
// another job's spec).
void toProto(const ProvenanceRecord& p, v1::Provenance* out);
// One line for LAMMPS comments: "shearjam job 7: spec_hash ..., engine ..., git ..., seed 1".
std::string provenanceLine(const v1::Provenance& p);
ValueRange toRecords(const v1::Range& r);

// Area fraction of a state: sum pi d^2/4 / L^2 (docs/MODEL.md §1).
double areaFraction(const dem::WorldState& s);

}  // namespace shearjam
