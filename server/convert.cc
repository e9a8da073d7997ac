#include "convert.h"

#include "dem/num.h"

#include <google/protobuf/io/coded_stream.h>
#include <google/protobuf/io/zero_copy_stream_impl_lite.h>
#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <iterator>
#include <set>
#include <stdexcept>

namespace shearjam {

namespace {

constexpr double kTwoPi = 2.0 * M_PI;

using dem::num;

// Engine fields the sweep checks through OscillationParams; the core names them without a prefix.
constexpr const char* kOscillationParamFields[] = {"gamma0_probe", "omega", "cycles_initial", "cycles_probe",
                                                    "samples_per_cycle"};

// A checker for one message: collects FieldErrors with the full path.
class Check {
public:
    Check(std::vector<dem::FieldError>& errors, std::string path) : m_errors(errors), m_path(std::move(path)) {}

    std::string path(const std::string& field) const { return m_path.empty() ? field : m_path + "." + field; }

    void error(const std::string& field, const std::string& value, const std::string& allowed) {
        m_errors.push_back({path(field), value, allowed});
    }
    // The API limit `row` of apiLimits() (finite always).
    void limited(const std::string& field, double v, const char* row) {
        const ApiLimit& l = apiLimit(row);
        bool ok = std::isfinite(v) && (l.open_lo ? v > l.lo : v >= l.lo) && (l.open_hi ? v < l.hi : v <= l.hi);
        if (!ok) error(field, num(v), describeRange(l));
    }
    // lo < v <= hi (open_lo) or lo <= v <= hi; finite always.
    void real(const std::string& field, double v, double lo, double hi, bool open_lo, bool open_hi = false) {
        bool ok = std::isfinite(v) && (open_lo ? v > lo : v >= lo) && (open_hi ? v < hi : v <= hi);
        if (!ok) error(field, num(v), std::string(open_lo ? "(" : "[") + num(lo) + ", " + num(hi) + (open_hi ? ")" : "]"));
    }
    template <class T>
    // `limit`: the daemon flag that sets hi, named in the message (a configured limit, not a model bound).
    void integer(const std::string& field, T v, T lo, T hi, const char* limit = nullptr) {
        if (v < lo || v > hi)
            error(field, num(static_cast<int64_t>(v)),
                  "[" + num(static_cast<int64_t>(lo)) + ", " + num(static_cast<int64_t>(hi)) + "]" +
                      (limit ? std::string(" (upper bound: this daemon's ") + limit + ")" : std::string()));
    }

private:
    std::vector<dem::FieldError>& m_errors;
    std::string m_path;
};

// Runs the core's own validation as a second line of defence, naming fields under `path`.
void addCore(std::vector<dem::FieldError>& errors, const std::vector<dem::FieldError>& core, const std::string& path) {
    for (const auto& e : core) {
        // The core names fields relative to its struct; skip those already reported here.
        std::string full = path.empty() ? e.field : path + "." + e.field;
        bool dup = std::any_of(errors.begin(), errors.end(), [&](const dem::FieldError& x) { return x.field == full; });
        if (!dup) errors.push_back({full, e.value, e.allowed});
    }
}

// "spec.preparation.engine" -> "spec.preparation": the core prefixes its own "engine."/"contact.".
std::string parentOf(const std::string& path) {
    const std::size_t dot = path.rfind('.');
    return dot == std::string::npos ? std::string() : path.substr(0, dot);
}

// OscillationSpec repeats OscillationParams' fields flat (the v1 form, shearjam.proto), with the
// same names and types, so one template serves both messages: this copy, the checks below and
// the conversion to the core. Copies the fields set in `f`.
template <class From, class To>
void copyOscillationParams(const From& f, To& t) {
    if (f.has_gamma0_probe()) t.set_gamma0_probe(f.gamma0_probe());
    if (f.has_omega()) t.set_omega(f.omega());
    if (f.has_cycles_initial()) t.set_cycles_initial(f.cycles_initial());
    if (f.has_cycles_probe()) t.set_cycles_probe(f.cycles_probe());
    if (f.has_samples_per_cycle()) t.set_samples_per_cycle(f.samples_per_cycle());
    if (f.has_drift_tolerance()) t.set_drift_tolerance(f.drift_tolerance());
    if (f.has_max_cycles_probe()) t.set_max_cycles_probe(f.max_cycles_probe());
}

template <class M>
void oscillationParamsToCore(const M& p, dem::OscillationSpec& s) {
    if (p.has_gamma0_probe()) s.gamma0_probe = p.gamma0_probe();
    if (p.has_omega()) s.omega = p.omega();
    if (p.has_cycles_initial()) s.cycles_initial = p.cycles_initial();
    if (p.has_cycles_probe()) s.cycles_probe = p.cycles_probe();
    if (p.has_samples_per_cycle()) s.samples_per_cycle = p.samples_per_cycle();
    if (p.has_drift_tolerance()) s.drift_tolerance = p.drift_tolerance();
    if (p.has_max_cycles_probe()) s.max_cycles_probe = p.max_cycles_probe();
}

// M: v1::OscillationParams (a sweep's) or v1::OscillationSpec (its flat copies of them).
template <class M>
void canonicalizeOscillationParams(M& p, const Limits& limits, std::vector<dem::FieldError>& errors,
                                   const std::string& path) {
    const dem::OscillationSpec d;
    if (!p.has_gamma0_probe()) p.set_gamma0_probe(d.gamma0_probe);
    if (!p.has_omega()) p.set_omega(d.omega);
    if (!p.has_cycles_initial()) p.set_cycles_initial(d.cycles_initial);
    if (!p.has_cycles_probe()) p.set_cycles_probe(d.cycles_probe);
    if (!p.has_samples_per_cycle()) p.set_samples_per_cycle(std::min(d.samples_per_cycle, limits.max_samples_per_cycle));
    Check c(errors, path);
    c.limited("gamma0_probe", p.gamma0_probe(), "OscillationParams.gamma0_probe");
    c.limited("cycles_initial", p.cycles_initial(), "OscillationParams.cycles_initial");
    c.limited("cycles_probe", p.cycles_probe(), "OscillationParams.cycles_probe");
    c.integer("samples_per_cycle", p.samples_per_cycle(), 0, limits.max_samples_per_cycle, "--max-samples-per-cycle");
    // Quality fields stay unset unless given (then the core default applies), so that the
    // canonical spec, and with it the hash of every spec written before they existed, is unchanged.
    if (p.has_drift_tolerance()) c.real("drift_tolerance", p.drift_tolerance(), 0.0, 10.0, true);
    if (p.has_max_cycles_probe()) {
        c.integer("max_cycles_probe", p.max_cycles_probe(), 0, 10000);
        if (p.max_cycles_probe() > 0 && p.max_cycles_probe() < p.cycles_probe())
            c.error("max_cycles_probe", std::to_string(p.max_cycles_probe()),
                    "0 or at least cycles_probe = " + std::to_string(p.cycles_probe()));
    }
    // omega and everything else: the core's own ranges (a sweep has no other check of them).
    {
        dem::OscillationSpec core;
        oscillationParamsToCore(p, core);
        std::vector<dem::FieldError> mine;
        for (const auto& e : dem::validate(core))
            if (std::find(std::begin(kOscillationParamFields), std::end(kOscillationParamFields), e.field) !=
                std::end(kOscillationParamFields))
                mine.push_back(e);
        addCore(errors, mine, path);
    }
}

// Errors from errors[first] on that name a field of OscillationParams directly under `path` are
// renamed to path.params.<field>: the client wrote them nested, and the message names what it wrote.
void renameToParams(std::vector<dem::FieldError>& errors, std::size_t first, const std::string& path) {
    const google::protobuf::Descriptor* d = v1::OscillationParams::descriptor();
    for (std::size_t k = first; k < errors.size(); ++k)
        for (int f = 0; f < d->field_count(); ++f)
            if (errors[k].field == path + "." + d->field(f)->name()) {
                errors[k].field = path + ".params." + d->field(f)->name();
                break;
            }
}

void canonicalizeOscillation(v1::OscillationSpec& p, const Limits& limits, std::vector<dem::FieldError>& errors,
                             const std::string& path) {
    // A nested `params` folds into the flat fields, which stay the canonical form: the stored spec
    // and its deduplication hash are those of the same job written flat (by a client older than
    // `params`), so both forms name one job.
    const std::size_t first = errors.size();
    const bool nested = p.has_params();
    if (nested) {
        v1::OscillationParams flat;
        copyOscillationParams(p, flat);
        if (flat.ByteSizeLong() > 0)
            errors.push_back({path + ".params", "set together with flat fields (" + flat.ShortDebugString() + ")",
                              "params or the flat fields, not both"});
        copyOscillationParams(p.params(), p);
        p.clear_params();
    }
    const dem::OscillationSpec d;
    if (!p.has_gamma0_initial()) p.set_gamma0_initial(d.gamma0_initial);
    if (!p.has_theta()) p.set_theta(d.theta);
    Check c(errors, path);
    switch (p.source_case()) {
        case v1::OscillationSpec::kStateId:
            if (p.state_id() == 0) c.error("state_id", "0", "a stored state id (>= 1)");
            break;
        case v1::OscillationSpec::kPreparation:
            if (p.preparation().job_id() == 0) c.error("preparation.job_id", "0", "a preparation job id (>= 1)");
            c.real("preparation.phi", p.preparation().phi(), 0.0, 1.0, true, true);
            break;
        default:
            c.error("source", "unset", "state_id or preparation");
    }
    c.limited("gamma0_initial", p.gamma0_initial(), "OscillationSpec.gamma0_initial");
    c.limited("theta", p.theta(), "OscillationSpec.theta");
    // The shared parameters go through the same checks as a sweep's.
    canonicalizeOscillationParams(p, limits, errors, path);
    addCore(errors, dem::validate(toCore(p)), path);  // skips the fields already reported
    if (nested) renameToParams(errors, first, path);
}

// `targets_from_sweep`: the sweep sets the targets itself, so they must be empty here.
void canonicalizePreparation(v1::PreparationSpec& p, const Limits& limits, std::vector<dem::FieldError>& errors,
                             const std::string& path, bool targets_from_sweep) {
    const dem::PreparationSpec d;
    if (!p.has_seed()) p.set_seed(d.seed);
    if (!p.has_phi_initial()) p.set_phi_initial(d.phi_initial);
    if (!p.has_dphi()) p.set_dphi(d.dphi);
    if (!p.has_temperature_threshold()) p.set_temperature_threshold(d.temperature_threshold);
    if (!p.has_max_relax_steps()) p.set_max_relax_steps(d.max_relax_steps);
    if (!p.has_check_interval()) p.set_check_interval(d.check_interval);
    if (!p.has_force_balance_tolerance()) p.set_force_balance_tolerance(d.force_balance_tolerance);
    if (!p.has_minimize_placement()) p.set_minimize_placement(d.minimize_placement);
    Check c(errors, path);
    c.integer<uint64_t>("n", p.n(), 2, limits.max_n, "--max-n");
    c.limited("phi_initial", p.phi_initial(), "PreparationSpec.phi_initial");
    c.limited("temperature_threshold", p.temperature_threshold(), "PreparationSpec.temperature_threshold");
    c.limited("max_relax_steps", static_cast<double>(p.max_relax_steps()), "PreparationSpec.max_relax_steps");
    if (targets_from_sweep) {
        if (p.phi_targets_size() != 0)
            c.error("phi_targets", std::to_string(p.phi_targets_size()) + " values", "empty (a sweep sets them from phis)");
    } else {
        if (p.phi_targets_size() == 0 || static_cast<std::size_t>(p.phi_targets_size()) > limits.max_list_size)
            c.error("phi_targets", std::to_string(p.phi_targets_size()) + " values",
                    "1 to " + std::to_string(limits.max_list_size) + " values");
        std::set<double> seen;
        for (int k = 0; k < p.phi_targets_size(); ++k) {
            double phi = p.phi_targets(k);
            std::string f = "phi_targets[" + std::to_string(k) + "]";
            const std::size_t at = errors.size();
            if (!(phi >= p.phi_initial())) c.error(f, num(phi), "at least phi_initial = " + num(p.phi_initial()));
            else c.limited(f, phi, "PreparationSpec.phi_targets");
            if (errors.size() == at && !seen.insert(phi).second)
                c.error(f, num(phi), "distinct values (a duplicate)");
        }
        // Canonical order: the compression passes the targets in increasing phi anyway.
        std::sort(p.mutable_phi_targets()->begin(), p.mutable_phi_targets()->end());
    }
    auto ce = canonicalize(*p.mutable_contact(), path + ".contact");
    errors.insert(errors.end(), ce.begin(), ce.end());
    auto ee = canonicalize(*p.mutable_engine(), path + ".engine");
    errors.insert(errors.end(), ee.begin(), ee.end());
    // dphi, check_interval and the rest: the core's own ranges (addCore skips fields reported above).
    // A sweep's targets are its phis, checked with the box by canonicalizeSweep; here a stand-in.
    dem::PreparationSpec core = toCore(p, 1);
    if (targets_from_sweep) core.phi_targets = {core.phi_initial};
    addCore(errors, dem::validate(core), path);
}

void canonicalizeSweep(v1::SweepSpec& s, const Limits& limits, std::vector<dem::FieldError>& errors,
                       const std::string& path) {
    Check c(errors, path);
    if (!s.has_preparation()) c.error("preparation", "unset", "a PreparationSpec");
    // Seeds as an axis (MODEL.md §10): the list replaces preparation.seed, so both at once is ambiguous.
    if (s.has_seeds() && s.preparation().has_seed())
        c.error("preparation.seed", num(static_cast<int64_t>(s.preparation().seed())),
                "unset when seeds is given (the seeds list every placement seed)");
    canonicalizePreparation(*s.mutable_preparation(), limits, errors, path + ".preparation", true);
    uint64_t seeds = 1;
    if (s.has_seeds()) {
        s.mutable_preparation()->clear_seed();
        const auto& v = s.seeds().values();
        seeds = static_cast<uint64_t>(v.size());
        if (v.empty() || static_cast<std::size_t>(v.size()) > limits.max_list_size)
            c.error("seeds.values", std::to_string(v.size()) + " values", "1 to " + std::to_string(limits.max_list_size) + " seeds");
        std::set<uint64_t> seen;
        for (int k = 0; k < v.size(); ++k)
            if (!seen.insert(v[k]).second)
                c.error("seeds.values[" + std::to_string(k) + "]", num(static_cast<int64_t>(v[k])), "distinct seeds (a duplicate)");
        // Canonical order: the ensemble does not depend on the order the seeds were listed in.
        std::sort(s.mutable_seeds()->mutable_values()->begin(), s.mutable_seeds()->mutable_values()->end());
    }
    canonicalizeOscillationParams(*s.mutable_oscillation(), limits, errors, path + ".oscillation");
    auto list = [&](const char* name, const google::protobuf::RepeatedField<double>& v, auto check) {
        if (v.empty() || static_cast<std::size_t>(v.size()) > limits.max_list_size)
            c.error(name, std::to_string(v.size()) + " values", "1 to " + std::to_string(limits.max_list_size) + " values");
        std::set<double> seen;
        for (int k = 0; k < v.size(); ++k) {
            std::string f = std::string(name) + "[" + std::to_string(k) + "]";
            std::size_t before = errors.size();
            check(f, v[k]);
            if (errors.size() == before && !seen.insert(v[k]).second) c.error(f, num(v[k]), "distinct values (a duplicate)");
        }
    };
    double phi0 = s.preparation().phi_initial();
    list("phis", s.phis(), [&](const std::string& f, double v) {
        if (!(v >= phi0)) c.error(f, num(v), "at least preparation.phi_initial = " + num(phi0));
        else c.limited(f, v, "PreparationSpec.phi_targets");
    });
    list("gamma0_initials", s.gamma0_initials(),
         [&](const std::string& f, double v) { c.limited(f, v, "OscillationSpec.gamma0_initial"); });
    list("thetas", s.thetas(), [&](const std::string& f, double v) { c.limited(f, v, "OscillationSpec.theta"); });
    uint64_t points = static_cast<uint64_t>(s.phis_size()) * s.gamma0_initials_size() * s.thetas_size();
    if (!s.has_seeds() && points > limits.max_queue)
        c.error("phis × gamma0_initials × thetas", std::to_string(points) + " points",
                "at most --max-queue = " + std::to_string(limits.max_queue));
    if (s.has_seeds() && seeds > 0 && points * seeds > limits.max_queue)
        c.error("seeds × phis × gamma0_initials × thetas", std::to_string(points * seeds) + " points",
                "at most --max-queue = " + std::to_string(limits.max_queue));
    if (errors.empty()) {
        for (uint64_t seed : sweepSeeds(s)) {
            const std::size_t before = errors.size();
            addCore(errors, dem::validate(toCore(sweepPreparation(s, seed), 1)), path + ".preparation");
            if (errors.size() != before) break;  // the same complaint for every seed says nothing more
        }
    }
}

}  // namespace

void copyOscillationParams(const v1::OscillationParams& p, v1::OscillationSpec& spec) {
    copyOscillationParams<v1::OscillationParams, v1::OscillationSpec>(p, spec);
}

const std::vector<ApiLimit>& apiLimits() {
    static const std::vector<ApiLimit> rows = {
        {"EngineParams.dt", 0.0, 0.1, true, false,
         "a preparation from the random placement outruns the Verlet skin from 0.11 on, and 0.1 is the "
         "linear stability limit with the implicit spin kick (docs/STABILITY.md; tests/validation/dt_bound.sh)"},
        {"EngineParams.max_overlap_fraction", 0.0, 0.5, true, false,
         "beyond half a contact diameter the linear contact law no longer describes grains"},
        {"PreparationSpec.phi_initial", 0.01, 0.9, false, false,
         "the placement's cell grid grows as N / phi_initial (tests/fuzz/regressions/spec/tiny_phi_initial)"},
        {"PreparationSpec.phi_targets", 0.0, 0.95, true, true, "a bidisperse packing jams far below 0.95"},
        {"PreparationSpec.temperature_threshold", 0.0, 1.0, true, false,
         "a relaxation threshold above the placement's energy scale stops nothing"},
        {"PreparationSpec.max_relax_steps", 1.0, 1e10, false, false, "a job that runs for years is a typo"},
        {"OscillationSpec.gamma0_initial", 0.0, 10.0, true, false,
         "strains beyond 10 at fixed volume build runaway overlaps (docs/STABILITY.md §3); 0 has no moduli"},
        {"OscillationSpec.theta", 0.0, kTwoPi, false, true, "the canonical form of the phase, for deduplication"},
        {"OscillationParams.gamma0_probe", 0.0, 10.0, true, false, "as gamma0_initial"},
        {"OscillationParams.cycles_initial", 0.0, 10000.0, false, false, "a job that runs for years is a typo"},
        {"OscillationParams.cycles_probe", 1.0, 10000.0, false, false, "a job that runs for years is a typo"},
        // No core counterpart: the queue's order is the daemon's alone. SetPriorityRequest and
        // BisectRequest (its probes) use this row too.
        {"SubmitJobRequest.priority", -1000.0, 1000.0, false, false,
         "the scale SubmitJobRequest documents (higher runs first, FIFO within a priority)"},
    };
    return rows;
}

const ApiLimit& apiLimit(const std::string& field) {
    for (const ApiLimit& l : apiLimits())
        if (field == l.field) return l;
    throw std::logic_error("no API limit for " + field);
}

std::string describeRange(const ApiLimit& l) {
    return std::string(l.open_lo ? "(" : "[") + num(l.lo) + ", " + num(l.hi) + (l.open_hi ? ")" : "]");
}

std::vector<dem::FieldError> canonicalize(v1::ContactParams& p, const std::string& path) {
    const dem::ContactParams d;
    if (!p.has_kn()) p.set_kn(d.kn);
    if (!p.has_kt()) p.set_kt(d.kt);
    if (!p.has_zeta_n()) p.set_zeta_n(d.zeta_n);
    if (!p.has_zeta_t()) p.set_zeta_t(d.zeta_t);
    if (!p.has_mu()) p.set_mu(d.mu);
    // No API limits: the core's ranges are the only ones. Core names them "contact.kn".
    std::vector<dem::FieldError> errors;
    addCore(errors, dem::validate(toCore(p)), parentOf(path));
    return errors;
}

std::vector<dem::FieldError> canonicalize(v1::EngineParams& p, const std::string& path) {
    const dem::EngineParams d;
    if (!p.has_dt()) p.set_dt(d.dt);
    if (!p.has_skin()) p.set_skin(d.skin);
    if (!p.has_max_overlap_fraction()) p.set_max_overlap_fraction(d.max_overlap_fraction);
    if (!p.has_implicit_spin_damping()) p.set_implicit_spin_damping(d.implicit_spin_damping);
    std::vector<dem::FieldError> errors;
    Check c(errors, path);
    c.limited("dt", p.dt(), "EngineParams.dt");
    c.limited("max_overlap_fraction", p.max_overlap_fraction(), "EngineParams.max_overlap_fraction");
    // skin and the core's own ranges of the fields above. Core names them "engine.dt".
    addCore(errors, dem::validate(toCore(p, 1)), parentOf(path));
    return errors;
}

std::vector<dem::FieldError> canonicalize(v1::JobSpec& spec, const Limits& limits) {
    std::vector<dem::FieldError> errors;
    switch (spec.kind_case()) {
        case v1::JobSpec::kPreparation:
            canonicalizePreparation(*spec.mutable_preparation(), limits, errors, "spec.preparation", false);
            break;
        case v1::JobSpec::kOscillation:
            canonicalizeOscillation(*spec.mutable_oscillation(), limits, errors, "spec.oscillation");
            break;
        case v1::JobSpec::kSweep:
            canonicalizeSweep(*spec.mutable_sweep(), limits, errors, "spec.sweep");
            break;
        default:
            errors.push_back({"spec", "unset", "one of preparation, oscillation, sweep"});
    }
    return errors;
}

std::vector<std::string> specWarnings(const v1::JobSpec& spec) {
    std::vector<std::string> out;
    auto approx = [](double v) {  // three digits are what a user acts on
        char buf[32];
        std::snprintf(buf, sizeof buf, "%.3g", v);
        return std::string(buf);
    };
    auto rate = [&](const std::string& path, double gamma0_initial, double gamma0_probe, double omega) {
        const double peak = std::max(gamma0_initial, gamma0_probe) * omega;
        // The margin keeps products like 0.2 * 0.05 = 0.010000000000000002 at the bound.
        if (!(peak > kValidatedPeakStrainRate * (1 + 1e-9))) return;
        out.push_back(path + ": the peak strain rate gamma0_I omega = " + approx(peak) + " exceeds " +
                      approx(kValidatedPeakStrainRate) +
                      ", the bound validated in docs/VALIDATION.md (dense packings may stop with a runaway "
                      "overlap, and G', G'' may depend on the rate); lower omega to at most " +
                      approx(kValidatedPeakStrainRate / std::max(gamma0_initial, gamma0_probe)) + " or the amplitude");
    };
    if (spec.has_oscillation()) {
        const auto& o = spec.oscillation();
        rate("spec.oscillation", o.gamma0_initial(), o.gamma0_probe(), o.omega());
    } else if (spec.has_sweep()) {
        const auto& s = spec.sweep();
        double g = 0;
        for (double v : s.gamma0_initials()) g = std::max(g, v);
        rate("spec.sweep", g, s.oscillation().gamma0_probe(), s.oscillation().omega());
    }
    return out;
}

std::vector<dem::FieldError> validatePriority(int32_t priority) {
    std::vector<dem::FieldError> errors;
    Check(errors, "").limited("priority", priority, "SubmitJobRequest.priority");
    return errors;
}

std::vector<dem::FieldError> validatePageSize(int32_t page_size, int32_t max, const std::string& path) {
    std::vector<dem::FieldError> errors;
    Check(errors, "").integer(path, page_size, 0, max);
    return errors;
}

std::vector<dem::FieldError> validateRange(const v1::Range& r, const std::string& path) {
    std::vector<dem::FieldError> errors;
    Check c(errors, path);
    if (r.has_min() && std::isnan(r.min())) c.error("min", "nan", "a number");
    if (r.has_max() && std::isnan(r.max())) c.error("max", "nan", "a number");
    if (r.has_min() && r.has_max() && r.min() > r.max()) c.error("min", num(r.min()), "<= max = " + num(r.max()));
    return errors;
}

std::vector<dem::FieldError> validateImport(v1::ImportStateRequest& req) {
    std::vector<dem::FieldError> errors;
    Check c(errors, "");
    if (req.lammps_data().empty()) c.error("lammps_data", "empty", "the text of a LAMMPS data file");
    if (req.name().size() > 200) c.error("name", std::to_string(req.name().size()) + " characters", "at most 200");
    c.real("shear_rate", req.shear_rate(), -1.0, 1.0, false);
    auto ce = canonicalize(*req.mutable_contact(), "contact");
    errors.insert(errors.end(), ce.begin(), ce.end());
    auto ee = canonicalize(*req.mutable_engine(), "engine");
    errors.insert(errors.end(), ee.begin(), ee.end());
    return errors;
}

std::vector<dem::FieldError> validateThresholds(v1::GetPhaseDiagramRequest& req) {
    const dem::Thresholds d;
    if (!req.has_storage_modulus_threshold()) req.set_storage_modulus_threshold(d.storage_modulus);
    if (!req.has_viscosity_threshold()) req.set_viscosity_threshold(d.viscosity);
    std::vector<dem::FieldError> errors;
    Check c(errors, "");
    if (req.sweep_id() == 0) c.error("sweep_id", "0", "a sweep job id (>= 1)");
    c.real("storage_modulus_threshold", req.storage_modulus_threshold(), 0.0, 1e6, true);
    c.real("viscosity_threshold", req.viscosity_threshold(), 0.0, 1e12, true);
    // Unset: chosen from the sweep's grid by the handler.
    if (req.has_sj_gamma0_initial()) c.limited("sj_gamma0_initial", req.sj_gamma0_initial(), "OscillationSpec.gamma0_initial");
    if (req.has_sj_theta()) c.limited("sj_theta", req.sj_theta(), "OscillationSpec.theta");
    return errors;
}

std::vector<dem::FieldError> validateBisect(v1::BisectRequest& req, const v1::PreparationSpec& prep) {
    const bool phi_th = req.transition() == v1::TRANSITION_PHI_TH;
    const dem::Thresholds d;
    if (!req.has_storage_modulus_threshold()) req.set_storage_modulus_threshold(d.storage_modulus);
    if (!req.has_viscosity_threshold()) req.set_viscosity_threshold(d.viscosity);
    // phi_th: 1e-3 in phi (issue 13); gamma_DST: 0.01 in log10 gamma0_I (2.3 % in gamma0_I).
    if (!req.has_resolution()) req.set_resolution(phi_th ? 1e-3 : 1e-2);
    std::vector<dem::FieldError> errors;
    Check c(errors, "");
    c.real("storage_modulus_threshold", req.storage_modulus_threshold(), 0.0, 1e6, true);
    c.real("viscosity_threshold", req.viscosity_threshold(), 0.0, 1e12, true);
    c.limited("priority", req.priority(), "SubmitJobRequest.priority");
    if (!(std::isfinite(req.resolution()) && req.resolution() > 0))
        c.error("resolution", num(req.resolution()), "> 0");
    else if (phi_th && req.resolution() < prep.dphi() * (1 - 1e-9))
        c.error("resolution", num(req.resolution()),
                "at least the preparation's dphi = " + num(prep.dphi()) + " (no state lies between two compression steps)");
    if (phi_th) {
        if (!(req.lo() >= prep.phi_initial())) c.error("lo", num(req.lo()), "at least the preparation's phi_initial = " + num(prep.phi_initial()));
        if (!(req.hi() > 0 && req.hi() < 0.95)) c.limited("hi", req.hi(), "PreparationSpec.phi_targets");
    } else {
        c.limited("lo", req.lo(), "OscillationSpec.gamma0_initial");
        c.limited("hi", req.hi(), "OscillationSpec.gamma0_initial");
        if (!(req.phi() >= prep.phi_initial())) c.error("phi", num(req.phi()), "at least the preparation's phi_initial = " + num(prep.phi_initial()));
        else c.limited("phi", req.phi(), "PreparationSpec.phi_targets");
    }
    if (!(req.lo() < req.hi())) c.error("lo", num(req.lo()), "< hi = " + num(req.hi()));
    return errors;
}

std::string canonicalJson(const google::protobuf::Message& m) {
    // Fixed options, so that a spec always prints the same: the proto's field names, no
    // whitespace, zero-valued fields without presence left out (a canonical spec sets every
    // optional field, so its defaults print). Fields print in field-number order.
    google::protobuf::util::JsonPrintOptions opts;
    opts.add_whitespace = false;
    opts.always_print_primitive_fields = false;
    opts.always_print_enums_as_ints = false;
    opts.preserve_proto_field_names = true;
    std::string out;
    const auto st = google::protobuf::util::MessageToJsonString(m, &out, opts);
    if (!st.ok()) throw std::runtime_error("canonicalJson: " + st.ToString());
    return out;
}

std::string canonicalBytes(const google::protobuf::Message& m) {
    std::string out;
    {
        google::protobuf::io::StringOutputStream sos(&out);
        google::protobuf::io::CodedOutputStream cos(&sos);
        cos.SetSerializationDeterministic(true);
        m.SerializeToCodedStream(&cos);
    }
    return out;
}

std::vector<uint64_t> sweepSeeds(const v1::SweepSpec& sweep) {
    if (!sweep.has_seeds()) return {sweep.preparation().seed()};
    return {sweep.seeds().values().begin(), sweep.seeds().values().end()};
}

v1::PreparationSpec sweepPreparation(const v1::SweepSpec& sweep) {
    return sweepPreparation(sweep, sweepSeeds(sweep).front());
}

v1::PreparationSpec sweepPreparation(const v1::SweepSpec& sweep, uint64_t seed) {
    v1::PreparationSpec p = sweep.preparation();
    // A single-seed sweep's preparation is unchanged (its seed is preparation.seed), so that its
    // spec, hash and deduplication stay those of the sweeps before seed lists existed.
    if (sweep.has_seeds()) p.set_seed(seed);
    p.clear_phi_targets();
    std::vector<double> phis(sweep.phis().begin(), sweep.phis().end());
    std::sort(phis.begin(), phis.end());
    for (double phi : phis) p.add_phi_targets(phi);
    return p;
}

std::vector<v1::OscillationSpec> sweepPoints(const v1::SweepSpec& sweep, uint64_t preparation_job_id) {
    std::vector<v1::OscillationSpec> out;
    const auto& o = sweep.oscillation();
    for (double phi : sweep.phis())
        for (double g : sweep.gamma0_initials())
            for (double theta : sweep.thetas()) {
                v1::OscillationSpec s;
                s.mutable_preparation()->set_job_id(preparation_job_id);
                s.mutable_preparation()->set_phi(phi);
                s.set_gamma0_initial(g);
                s.set_theta(theta);
                copyOscillationParams(o, s);  // a canonical sweep sets all but the quality fields
                out.push_back(std::move(s));
            }
    return out;
}

// ---------------------------------------------------------------- proto -> core

dem::ContactParams toCore(const v1::ContactParams& p) {
    dem::ContactParams c;
    if (p.has_kn()) c.kn = p.kn();
    if (p.has_kt()) c.kt = p.kt();
    if (p.has_zeta_n()) c.zeta_n = p.zeta_n();
    if (p.has_zeta_t()) c.zeta_t = p.zeta_t();
    if (p.has_mu()) c.mu = p.mu();
    return c;
}

dem::EngineParams toCore(const v1::EngineParams& p, int threads) {
    dem::EngineParams e;
    if (p.has_dt()) e.dt = p.dt();
    if (p.has_skin()) e.skin = p.skin();
    if (p.has_max_overlap_fraction()) e.max_overlap_fraction = p.max_overlap_fraction();
    if (p.has_implicit_spin_damping()) e.implicit_spin_damping = p.implicit_spin_damping();
    e.threads = threads;
    return e;
}

dem::PreparationSpec toCore(const v1::PreparationSpec& p, int threads) {
    dem::PreparationSpec s;
    s.n = static_cast<std::size_t>(p.n());
    if (p.has_seed()) s.seed = p.seed();
    if (p.has_phi_initial()) s.phi_initial = p.phi_initial();
    if (p.has_dphi()) s.dphi = p.dphi();
    if (p.has_temperature_threshold()) s.temperature_threshold = p.temperature_threshold();
    s.phi_targets.assign(p.phi_targets().begin(), p.phi_targets().end());
    if (p.has_max_relax_steps()) s.max_relax_steps = p.max_relax_steps();
    if (p.has_check_interval()) s.check_interval = p.check_interval();
    if (p.has_force_balance_tolerance()) s.force_balance_tolerance = p.force_balance_tolerance();
    if (p.has_minimize_placement()) s.minimize_placement = p.minimize_placement();
    s.contact = toCore(p.contact());
    s.engine = toCore(p.engine(), threads);
    return s;
}

dem::OscillationSpec toCore(const v1::OscillationSpec& p) {
    dem::OscillationSpec s;
    if (p.has_gamma0_initial()) s.gamma0_initial = p.gamma0_initial();
    if (p.has_theta()) s.theta = p.theta();
    oscillationParamsToCore(p, s);
    // A spec not yet canonical may carry them nested (canonicalizeOscillation folds them).
    if (p.has_params()) oscillationParamsToCore(p.params(), s);
    return s;
}

dem::Thresholds toCore(const v1::GetPhaseDiagramRequest& req) {
    dem::Thresholds t;
    if (req.has_storage_modulus_threshold()) t.storage_modulus = req.storage_modulus_threshold();
    if (req.has_viscosity_threshold()) t.viscosity = req.viscosity_threshold();
    return t;
}

dem::BisectPlan toCore(const v1::BisectRequest& req, const v1::PreparationSpec& prep) {
    dem::BisectPlan plan;
    plan.kind = req.transition() == v1::TRANSITION_PHI_TH ? dem::BisectKind::PhiThreshold : dem::BisectKind::GammaDst;
    plan.lo = req.lo();
    plan.hi = req.hi();
    plan.resolution = req.resolution();
    plan.phi_initial = prep.phi_initial();
    plan.dphi = prep.dphi();
    plan.threshold = req.storage_modulus_threshold();
    return plan;
}

double areaFraction(const dem::WorldState& s) {
    if (s.L <= 0) return 0;
    return dem::totalDiskArea(s.particles) / (s.L * s.L);
}

}  // namespace shearjam
