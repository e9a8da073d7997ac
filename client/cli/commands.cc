#include "commands.h"

#include <google/protobuf/util/json_util.h>

#include <algorithm>
#include <atomic>
#include <cerrno>
#include <csignal>
#include <cstring>
#include <optional>
#include <fstream>
#include <iostream>
#include <map>
#include <sstream>
#include <thread>

#include "exit_codes.h"
#include "output.h"
#include "values.h"

namespace shearjam::cli {

Connection& Session::connection() {
    if (!m_connection) m_connection = Connection::open(options);
    return *m_connection;
}

namespace {

// ---------------------------------------------------------------- Ctrl-C on streams

// While a stream is open, Ctrl-C cancels it (so an embedded daemon shuts down cleanly and
// its running job stops at a checkpoint) instead of killing the process mid-write.
std::atomic<bool> g_interrupted{false};

extern "C" void onSigint(int) { g_interrupted.store(true); }

class InterruptScope {
public:
    explicit InterruptScope(grpc::ClientContext* ctx) {
        struct sigaction sa {};
        sa.sa_handler = onSigint;
        sigemptyset(&sa.sa_mask);
        sigaction(SIGINT, &sa, &m_previous_int);
        sigaction(SIGTERM, &sa, &m_previous_term);
        m_thread = std::thread([this, ctx] {
            while (!m_done.load()) {
                if (g_interrupted.load()) {
                    ctx->TryCancel();
                    return;
                }
                std::this_thread::sleep_for(std::chrono::milliseconds(50));
            }
        });
    }
    ~InterruptScope() {
        m_done.store(true);
        m_thread.join();
        sigaction(SIGINT, &m_previous_int, nullptr);
        sigaction(SIGTERM, &m_previous_term, nullptr);
    }
    static bool interrupted() { return g_interrupted.load(); }

private:
    struct sigaction m_previous_int {}, m_previous_term {};
    std::atomic<bool> m_done{false};
    std::thread m_thread;
};

void throwIfInterrupted() {
    if (InterruptScope::interrupted())
        throw CliError(kInterrupted, "interrupted",
                       "the job keeps its state; `shearjam watch ID` picks it up again");
}

// ---------------------------------------------------------------- helpers

bool terminal(pb::JobState s) {
    return s == pb::JOB_STATE_SUCCEEDED || s == pb::JOB_STATE_FAILED || s == pb::JOB_STATE_CANCELLED;
}

pb::Job getJob(Connection& c, uint64_t id) {
    pb::GetJobRequest req;
    req.set_job_id(id);
    pb::Job job;
    auto ctx = c.context();
    c.check(c.stub().GetJob(ctx.get(), req, &job), "job " + std::to_string(id));
    return job;
}

// Every page of a paged List call, in order: `call(stub, ctx, req, resp)` sends one request and
// `take(resp)` is handed each page; `what` names the call in an error.
template <class Response, class Request, class Call, class Take>
void forEachPage(Connection& c, Request req, const char* what, const Call& call, const Take& take) {
    for (;;) {
        Response resp;
        auto ctx = c.context();
        c.check(call(c.stub(), ctx.get(), req, &resp), what);
        take(resp);
        if (resp.next_page_token().empty()) return;
        req.set_page_token(resp.next_page_token());
    }
}

std::vector<pb::Job> listJobs(Connection& c, pb::ListJobsRequest req) {
    std::vector<pb::Job> out;
    forEachPage<pb::ListJobsResponse>(
        c, std::move(req), "list", [](auto& stub, auto* ctx, const auto& r, auto* resp) { return stub.ListJobs(ctx, r, resp); },
        [&](pb::ListJobsResponse& resp) { for (auto& j : *resp.mutable_jobs()) out.push_back(std::move(j)); });
    return out;
}

std::vector<pb::ResultRow> queryResults(Connection& c, pb::QueryResultsRequest req) {
    std::vector<pb::ResultRow> out;
    forEachPage<pb::QueryResultsResponse>(
        c, std::move(req), "results",
        [](auto& stub, auto* ctx, const auto& r, auto* resp) { return stub.QueryResults(ctx, r, resp); },
        [&](pb::QueryResultsResponse& resp) { for (auto& r : *resp.mutable_rows()) out.push_back(std::move(r)); });
    return out;
}

pb::GetPhaseDiagramResponse phaseDiagram(Connection& c, const pb::GetPhaseDiagramRequest& req) {
    pb::GetPhaseDiagramResponse resp;
    auto ctx = c.context();
    c.check(c.stub().GetPhaseDiagram(ctx.get(), req, &resp), "phase diagram of sweep " + std::to_string(req.sweep_id()));
    return resp;
}

// Where a sweep stands, from its children: the fraction (the points' own fractions averaged, so
// the bar moves while long points run), the summed speed, and "points 3/8 done, 1 running".
struct SweepStatus {
    double fraction = 0, steps_per_second = 0;
    std::string text;
};

SweepStatus sweepStatus(Connection& c, uint64_t sweep_id) {
    pb::ListJobsRequest req;
    req.set_parent_id(sweep_id);
    req.set_page_size(1000);
    int done = 0, running = 0, failed = 0, total = 0;
    double sum = 0;
    SweepStatus st;
    std::string preparing;
    for (const auto& j : listJobs(c, req)) {
        if (j.state() == pb::JOB_STATE_RUNNING) st.steps_per_second += j.progress().steps_per_second();
        if (j.kind() == pb::JOB_KIND_PREPARATION) {
            if (j.state() == pb::JOB_STATE_RUNNING) preparing = "preparing " + fmt(100 * j.progress().fraction(), 3) + "%";
            continue;
        }
        ++total;
        sum += terminal(j.state()) ? 1.0 : std::clamp(j.progress().fraction(), 0.0, 1.0);
        done += j.state() == pb::JOB_STATE_SUCCEEDED;
        running += j.state() == pb::JOB_STATE_RUNNING;
        failed += j.state() == pb::JOB_STATE_FAILED || j.state() == pb::JOB_STATE_CANCELLED;
    }
    st.fraction = total ? sum / total : 0.0;
    st.text = "points " + std::to_string(done) + "/" + std::to_string(total) + " done";
    if (running) st.text += ", " + std::to_string(running) + " running";
    if (failed) st.text += ", " + std::to_string(failed) + " failed";
    if (!preparing.empty()) st.text = preparing + ", " + st.text;
    return st;
}

void sleepUnlessInterrupted(std::chrono::milliseconds total) {
    for (auto t = std::chrono::milliseconds(0); t < total && !InterruptScope::interrupted(); t += std::chrono::milliseconds(50))
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
}

// A sweep reports little itself (its state follows its children), so it is followed by polling its
// children four times a second; the bar shows their combined progress and an ETA from this clock.
pb::Job watchSweep(Connection& c, pb::Job job, bool progress) {
    grpc::ClientContext unused;  // Ctrl-C only needs the flag here: no stream is open between polls
    InterruptScope interrupt(&unused);
    ProgressBar bar(progress);
    const auto t0 = std::chrono::steady_clock::now();
    double f0 = -1;
    for (;;) {
        const SweepStatus st = sweepStatus(c, job.id());
        pb::Job shown = job;
        auto* p = shown.mutable_progress();
        p->set_fraction(std::max(p->fraction(), st.fraction));
        p->set_cycles_total(0);
        p->set_steps_per_second(st.steps_per_second);
        const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (f0 < 0) f0 = p->fraction();
        // The rate seen by this command (not since submission: the sweep may have waited in the queue).
        if (p->fraction() > f0 && elapsed > 1) p->set_eta_seconds(elapsed * (1 - p->fraction()) / (p->fraction() - f0));
        bar.update(shown, st.text);
        if (terminal(job.state())) break;
        sleepUnlessInterrupted(std::chrono::milliseconds(250));
        throwIfInterrupted();
        job = getJob(c, job.id());
    }
    bar.finish();
    return job;
}

// Follows a job until it is terminal, drawing the progress bar. Returns the last job seen.
pb::Job watchJob(Connection& c, uint64_t id, bool progress) {
    {
        const pb::Job first = getJob(c, id);
        if (first.kind() == pb::JOB_KIND_SWEEP) return watchSweep(c, first, progress);
    }
    auto ctx = c.context(true);
    InterruptScope interrupt(ctx.get());
    pb::WatchJobRequest req;
    req.set_job_id(id);
    auto reader = c.stub().WatchJob(ctx.get(), req);
    ProgressBar bar(progress);
    pb::JobEvent ev;
    pb::Job last;
    pb::JobState last_state = pb::JOB_STATE_UNSPECIFIED;
    while (reader->Read(&ev)) {
        last = ev.job();
        if (last.state() != last_state && last_state != pb::JOB_STATE_UNSPECIFIED && progress && !terminal(last.state()))
            bar.note("job " + std::to_string(id) + ": " + jobStateName(last_state) + " -> " + jobStateName(last.state()));
        last_state = last.state();
        bar.update(last);
    }
    const grpc::Status st = reader->Finish();
    bar.finish();
    throwIfInterrupted();
    c.check(st, "watch job " + std::to_string(id));
    if (!terminal(last.state())) last = getJob(c, id);  // the stream ended early: ask once more
    return last;
}

int reportOutcome(const pb::Job& job) {
    if (job.state() == pb::JOB_STATE_SUCCEEDED) return kOk;
    std::cerr << "shearjam: job " << job.id() << " " << jobStateName(job.state())
              << (job.error().empty() ? "" : ": " + job.error()) << "\n";
    if (job.state() == pb::JOB_STATE_FAILED)
        std::cerr << "  `shearjam show " << job.id() << "` has the details; fix the spec and submit again\n";
    return kJobFailed;
}

pb::ContactParams* contactOf(pb::JobSpec& s) {
    if (s.has_sweep()) return s.mutable_sweep()->mutable_preparation()->mutable_contact();
    return s.mutable_preparation()->mutable_contact();
}
pb::EngineParams* engineOf(pb::JobSpec& s) {
    if (s.has_sweep()) return s.mutable_sweep()->mutable_preparation()->mutable_engine();
    return s.mutable_preparation()->mutable_engine();
}
pb::PreparationSpec* prepOf(pb::JobSpec& s) {
    if (s.has_sweep()) return s.mutable_sweep()->mutable_preparation();
    return s.mutable_preparation();
}

// A modulus below its noise floor prints as "<floor" (its value is noise, docs/MODEL.md §8).
std::string fmtModulus(double value, bool below_noise, double floor) {
    return below_noise ? "<" + fmt(floor, 2) : fmt(value);
}

// The quality column: ok, the drift when unconverged, "-" for results stored before it existed.
std::string fmtQuality(const pb::ResultRow& r) {
    if (!r.has_quality()) return "-";
    const auto& q = r.quality();
    if (!q.unconverged()) return "ok";
    const double drift = std::max(q.storage_below_noise() ? 0.0 : q.drift_storage(), q.loss_below_noise() ? 0.0 : q.drift_loss());
    return "drift " + fmt(drift, 2);
}

void printResultsTable(const std::vector<pb::ResultRow>& rows, bool cycles, std::ostream& os) {
    Table t({"job", "N", "mu", "phi", "g0_I", "theta", "omega", "G'", "G''", "eta", "tau/P", "R1-R2", "Z", "quality"});
    for (const auto& r : rows) {
        const auto& q = r.quality();
        t.add({std::to_string(r.job_id()), std::to_string(r.n()), fmt(r.mu()), fmt(r.phi()), fmt(r.gamma0_initial()),
               fmtAngle(r.theta()), fmt(r.omega()), fmtModulus(r.storage_modulus(), q.storage_below_noise(), q.noise_floor()),
               fmtModulus(r.loss_modulus(), q.loss_below_noise(), q.noise_floor()),
               fmtModulus(r.viscosity(), q.loss_below_noise(), q.noise_floor() / r.omega()),
               r.has_stress_anisotropy() ? fmt(r.stress_anisotropy()) : "-", fmt(r.fabric_anisotropy()), fmt(r.z()),
               fmtQuality(r)});
    }
    t.print(os);
    if (std::any_of(rows.begin(), rows.end(), [](const pb::ResultRow& r) { return r.has_quality(); }))
        os << "(<x: below the probe's noise floor x; tau/P -: P below its noise floor; quality: ok, or the drift of "
              "an unconverged modulus between the last two probe cycles)\n";
    if (!cycles) return;
    for (const auto& r : rows) {
        os << "\njob " << r.job_id() << " cycles:\n";
        Table c({"cycle", "probe", "gamma0", "G'", "G''", "eta", "noise"});
        for (const auto& m : r.cycles())
            c.add({std::to_string(m.cycle()), m.probe() ? "yes" : "no", fmt(m.gamma0()), fmt(m.storage_modulus()),
                   fmt(m.loss_modulus()), fmt(m.viscosity()), m.has_noise() ? fmt(m.noise(), 3) : "-"});
        c.print(os);
    }
}

void setRange(pb::Range* r, const std::string& text, const std::string& flag) {
    if (text.empty()) return;
    auto [lo, hi] = parseRange(text, flag);
    if (lo) r->set_min(*lo);
    if (hi) r->set_max(*hi);
}

std::string readText(const std::string& path, const std::string& what) {
    return readFileNamed(path, what + " " + path, "check the path");
}

void writeOut(const std::string& path, const std::string& bytes) {
    std::ofstream out(path, std::ios::binary | std::ios::trunc);
    if (!out || !out.write(bytes.data(), static_cast<std::streamsize>(bytes.size())) || !out.flush())
        throw CliError(kUsage, "-o " + path + ": cannot write the file" + (errno ? std::string(": ") + std::strerror(errno) : std::string()),
                       "check the directory, its free space and its permissions");
}

// Every scalar column of a row message, in the proto's order: new fields appear without code
// changes. A message field (quality, an Estimate) contributes its scalar fields as
// <message>_<field>; a field with presence that is unset (tau/P at a noise-level P, the quality of
// an old result) is empty; a repeated integer field (an ensemble's seeds) is its values joined by spaces.
void printCsv(const google::protobuf::Descriptor& d, const std::vector<const google::protobuf::Message*>& rows, std::ostream& os) {
    using FD = google::protobuf::FieldDescriptor;
    struct Col {
        const FD* outer;  // the row's field
        const FD* inner;  // its subfield for a message column, else null
    };
    std::vector<Col> cols;
    for (int i = 0; i < d.field_count(); ++i) {
        const FD* f = d.field(i);
        if (f->is_repeated()) {
            if (f->cpp_type() == FD::CPPTYPE_UINT64) cols.push_back({f, nullptr});
            continue;
        }
        if (f->cpp_type() == FD::CPPTYPE_MESSAGE) {
            for (int k = 0; k < f->message_type()->field_count(); ++k) cols.push_back({f, f->message_type()->field(k)});
        } else {
            cols.push_back({f, nullptr});
        }
    }
    for (std::size_t i = 0; i < cols.size(); ++i)
        os << (i ? "," : "") << (cols[i].inner ? cols[i].outer->name() + "_" + cols[i].inner->name() : cols[i].outer->name());
    os << '\n';
    for (const google::protobuf::Message* row : rows) {
        const auto* refl = row->GetReflection();
        for (std::size_t i = 0; i < cols.size(); ++i) {
            os << (i ? "," : "");
            const google::protobuf::Message* m = row;
            const FD* f = cols[i].outer;
            if (f->is_repeated()) {
                for (int k = 0; k < refl->FieldSize(*row, f); ++k) os << (k ? " " : "") << refl->GetRepeatedUInt64(*row, f, k);
                continue;
            }
            if (cols[i].inner) {
                if (!refl->HasField(*row, f)) continue;
                m = &refl->GetMessage(*row, f);
                f = cols[i].inner;
            }
            const auto* rf = m->GetReflection();
            if (f->has_presence() && !rf->HasField(*m, f)) continue;
            switch (f->cpp_type()) {
            case FD::CPPTYPE_DOUBLE: os << fmtExact(rf->GetDouble(*m, f)); break;
            case FD::CPPTYPE_UINT64: os << rf->GetUInt64(*m, f); break;
            case FD::CPPTYPE_INT64: os << rf->GetInt64(*m, f); break;
            case FD::CPPTYPE_INT32: os << rf->GetInt32(*m, f); break;
            case FD::CPPTYPE_UINT32: os << rf->GetUInt32(*m, f); break;
            case FD::CPPTYPE_BOOL: os << rf->GetBool(*m, f); break;
            case FD::CPPTYPE_ENUM: os << rf->GetEnum(*m, f)->name(); break;
            default: {
                // RFC 4180: a quote inside a quoted field is doubled (a canonical spec is JSON).
                const std::string text = rf->GetString(*m, f);
                os << '"';
                for (char ch : text) {
                    os << ch;
                    if (ch == '"') os << '"';
                }
                os << '"';
            }
            }
        }
        os << '\n';
    }
}

}  // namespace

// ---------------------------------------------------------------- flags of submit / import

namespace {
// A spec flag that takes one number (parseNumber: also multiples of pi), as the text CLI11 hands
// over, so that a bad one is a usage error naming the flag.
template <class Set>
void addReal(CLI::App* app, SpecFlags& f, const std::string& name, const std::string& help, Set set) {
    f.add<std::string>(app, name, help, [=](pb::JobSpec& s, const std::string& v) { set(s, parseNumber(v, name)); });
}
}  // namespace

void addPreparationFlags(CLI::App* app, SpecFlags& f, bool sweep) {
    using S = pb::JobSpec;
    f.add<uint64_t>(app, "--n", "number of disks (half of diameter 1, half 1/1.4)",
                    [](S& s, const uint64_t& v) { prepOf(s)->set_n(v); });
    if (!sweep)
        f.add<std::string>(app, "--phi", "target area fractions: list, e.g. 0.80,0.82 or 0.80:0.84:0.01",
                           [](S& s, const std::string& v) {
                               auto* p = prepOf(s);
                               p->clear_phi_targets();
                               for (double x : parseList(v, "--phi")) p->add_phi_targets(x);
                           });
    f.add<uint64_t>(app, "--seed", "placement seed (default 1)", [](S& s, const uint64_t& v) { prepOf(s)->set_seed(v); });
    addReal(app, f, "--phi-initial", "area fraction of the random placement (default 0.75)",
            [](S& s, double x) { prepOf(s)->set_phi_initial(x); });
    addReal(app, f, "--dphi", "compression increment (default 1e-4)", [](S& s, double x) { prepOf(s)->set_dphi(x); });
    addReal(app, f, "--t-th", "relaxation threshold on the kinetic temperature T_th (default 1e-8)",
            [](S& s, double x) { prepOf(s)->set_temperature_threshold(x); });
    f.add<uint64_t>(app, "--max-relax-steps", "per compression increment; exceeded -> job fails (default 2e7)",
                    [](S& s, const uint64_t& v) { prepOf(s)->set_max_relax_steps(v); });
    f.add<int>(app, "--check-interval", "steps between two mechanical-equilibrium tests (default 10); also every increment's shortest "
               "relaxation, which below jamming sets the compression rate and from ~2000 on raises phi_th "
               "(docs/MODEL.md §7)",
               [](S& s, const int& v) { prepOf(s)->set_check_interval(v); });
    addReal(app, f, "--force-tol",
            "relaxation ends when T < T_th and the largest net force/torque on a non-rattler is below this "
            "times the mean contact force (default 1e-4)",
            [](S& s, double x) { prepOf(s)->set_force_balance_tolerance(x); });
    f.add<std::string>(app, "--minimize-placement",
                       "remove the random placement's overlaps by FIRE minimisation first: true or false (default true)",
                       [](S& s, const std::string& v) {
                           if (v != "true" && v != "false")
                               throw CliError(kUsage, "--minimize-placement = " + v + ": allowed true or false");
                           prepOf(s)->set_minimize_placement(v == "true");
                       });
    addContactEngineFlags(app, f);
}

void addContactEngineFlags(CLI::App* app, SpecFlags& f) {
    using S = pb::JobSpec;
    addReal(app, f, "--mu", "Coulomb friction coefficient (default 1)", [](S& s, double x) { contactOf(s)->set_mu(x); });
    addReal(app, f, "--kn", "normal stiffness (default 1)", [](S& s, double x) { contactOf(s)->set_kn(x); });
    addReal(app, f, "--kt", "tangential stiffness (default 0.2)", [](S& s, double x) { contactOf(s)->set_kt(x); });
    addReal(app, f, "--zeta-n", "normal dashpot (default 1)", [](S& s, double x) { contactOf(s)->set_zeta_n(x); });
    addReal(app, f, "--zeta-t", "tangential dashpot (default 1)", [](S& s, double x) { contactOf(s)->set_zeta_t(x); });
    addReal(app, f, "--dt", "time step (default 0.05)", [](S& s, double x) { engineOf(s)->set_dt(x); });
    addReal(app, f, "--skin", "Verlet skin (default 0.1)", [](S& s, double x) { engineOf(s)->set_skin(x); });
    f.add<std::string>(app, "--spin-damping", "implicit (default, stable at dt = 0.05) or explicit (plain leapfrog kick)",
                       [](S& s, const std::string& v) {
                           if (v != "implicit" && v != "explicit")
                               throw CliError(kUsage, "--spin-damping = '" + v + "' is not one of: implicit, explicit");
                           engineOf(s)->set_implicit_spin_damping(v == "implicit");
                       })
        ->type_name("implicit|explicit");
}

namespace {
// The parameters an oscillation shares with a sweep sit in the sweep's OscillationParams, or in an
// oscillation's nested params when the --spec file wrote them so, or else in its flat fields (the
// form every daemon reads). `set` takes either message: both name the fields alike.
template <class Set>
void setOscParam(pb::JobSpec& s, bool sweep, const Set& set) {
    if (sweep) set(*s.mutable_sweep()->mutable_oscillation());
    else if (s.oscillation().has_params()) set(*s.mutable_oscillation()->mutable_params());
    else set(*s.mutable_oscillation());
}
template <class Set>
void addOscReal(CLI::App* app, SpecFlags& f, bool sweep, const std::string& name, const std::string& desc, Set set) {
    f.add<std::string>(app, name, desc, [=](pb::JobSpec& s, const std::string& v) {
         const double x = parseNumber(v, name);
         setOscParam(s, sweep, [&](auto& m) { set(m, x); });
     })->type_name("NUMBER");
}
template <class Set>
void addOscInt(CLI::App* app, SpecFlags& f, bool sweep, const std::string& name, const std::string& desc, Set set) {
    f.add<int>(app, name, desc, [=](pb::JobSpec& s, const int& x) { setOscParam(s, sweep, [&](auto& m) { set(m, x); }); });
}
void addCommonOscFlags(CLI::App* app, SpecFlags& f, bool sweep) {
    addOscReal(app, f, sweep, "--gamma0-probe", "probe amplitude gamma0_F (default 1e-4)",
               [](auto& m, double x) { m.set_gamma0_probe(x); });
    addOscReal(app, f, sweep, "--omega", "angular frequency (default 1e-4; results are unchanged up to ~1e-2)",
               [](auto& m, double x) { m.set_omega(x); });
    addOscInt(app, f, sweep, "--cycles-initial", "initial cycles Nc_I (default 10)",
              [](auto& m, int x) { m.set_cycles_initial(x); });
    addOscInt(app, f, sweep, "--cycles-probe", "probe cycles Nc_F (default 10)",
              [](auto& m, int x) { m.set_cycles_probe(x); });
    addOscInt(app, f, sweep, "--samples-per-cycle", "loop samples stored per cycle (default 256)",
              [](auto& m, int x) { m.set_samples_per_cycle(x); });
    addOscReal(app, f, sweep, "--drift-tolerance",
               "a modulus whose last two probe cycles differ by more than this fraction is unconverged (default 0.05)",
               [](auto& m, double x) { m.set_drift_tolerance(x); });
    addOscInt(app, f, sweep, "--max-cycles-probe",
              "while unconverged, run more probe cycles, up to this many in all (default 0: never)",
              [](auto& m, int x) { m.set_max_cycles_probe(x); });
}
}  // namespace

void addBisectOscillationFlags(CLI::App* app, SpecFlags& f) { addCommonOscFlags(app, f, true); }

void addOscillationFlags(CLI::App* app, SpecFlags& f) {
    using S = pb::JobSpec;
    auto* state = f.add<uint64_t>(app, "--state", "start from this stored state id (see `shearjam state --list`)",
                                  [](S& s, const uint64_t& v) { s.mutable_oscillation()->set_state_id(v); });
    auto* from_prep = f.add<uint64_t>(app, "--from-prep", "start from the state this preparation job produces at --phi",
                                      [](S& s, const uint64_t& v) { s.mutable_oscillation()->mutable_preparation()->set_job_id(v); });
    auto* phi = f.add<std::string>(app, "--phi", "with --from-prep: which of its target area fractions",
                                   [](S& s, const std::string& v) {
                                       s.mutable_oscillation()->mutable_preparation()->set_phi(parseNumber(v, "--phi"));
                                   });
    // One source: a stored state, or a preparation's state at --phi. Both at once is refused, not
    // resolved silently in favour of one.
    state->excludes(from_prep);
    state->excludes(phi);
    f.add<std::string>(app, "--gamma0", "initial amplitude gamma0_I (default 0.1)",
                       [](S& s, const std::string& v) { s.mutable_oscillation()->set_gamma0_initial(parseNumber(v, "--gamma0")); });
    f.add<std::string>(app, "--theta", "phase theta in [0, 2pi), e.g. pi/2 (default 0)",
                       [](S& s, const std::string& v) { s.mutable_oscillation()->set_theta(parseNumber(v, "--theta")); });
    addCommonOscFlags(app, f, false);
}

void addSweepFlags(CLI::App* app, SpecFlags& f) {
    using S = pb::JobSpec;
    addPreparationFlags(app, f, true);
    f.add<std::string>(app, "--phi", "area fractions: list, e.g. 0.80,0.82 or 0.80:0.84:0.01",
                       [](S& s, const std::string& v) {
                           auto* w = s.mutable_sweep();
                           w->clear_phis();
                           for (double x : parseList(v, "--phi")) w->add_phis(x);
                       });
    f.add<std::string>(app, "--gamma0", "initial amplitudes gamma0_I: list, e.g. 0.01,0.1,1 or 0.01:1:x10",
                       [](S& s, const std::string& v) {
                           auto* w = s.mutable_sweep();
                           w->clear_gamma0_initials();
                           for (double x : parseList(v, "--gamma0")) w->add_gamma0_initials(x);
                       });
    f.add<std::string>(app, "--theta", "phases theta: list, e.g. 0,pi/4,pi/2 (default 0)",
                       [](S& s, const std::string& v) {
                           auto* w = s.mutable_sweep();
                           w->clear_thetas();
                           for (double x : parseList(v, "--theta")) w->add_thetas(x);
                       });
    f.add<std::string>(app, "--seeds",
                       "placement seeds as an axis: one preparation per seed, the same grid on each, "
                       "e.g. 1,2,3 or 1:5 (instead of --seed)",
                       [](S& s, const std::string& v) {
                           auto* list = s.mutable_sweep()->mutable_seeds();
                           list->clear_values();
                           for (uint64_t x : parseSeeds(v, "--seeds")) list->add_values(x);
                       })
        ->type_name("LIST");
    addCommonOscFlags(app, f, true);
}

// ---------------------------------------------------------------- commands

namespace {

// "mean ± se" (no ± with a single seed).
std::string fmtEstimate(const pb::Estimate& e, double scale = 1.0) {
    if (e.count() == 0) return "-";
    std::string out = fmt(e.mean() * scale);
    if (e.has_standard_error()) out += " ± " + fmt(e.standard_error() * scale, 2);
    return out;
}

// An ensemble modulus: "<floor" when every seed was below its noise floor (MODEL.md §10).
std::string fmtEnsembleModulus(const pb::Estimate& e, uint32_t below_noise, double floor, double scale = 1.0) {
    if (e.count() > 0 && below_noise == e.count()) return "<" + fmt(floor * scale, 2);
    return fmtEstimate(e, scale);
}

std::string fmtEnsembleFlags(const pb::EnsembleRow& r) {
    const std::string n = "/" + std::to_string(r.seeds_size());
    std::string out;
    auto add = [&](uint32_t k, const char* what) {
        if (k) out += (out.empty() ? "" : ", ") + std::string(what) + " " + std::to_string(k) + n;
    };
    add(r.storage_below_noise(), "G'<floor");
    add(r.loss_below_noise(), "G''<floor");
    add(r.pressure_below_noise(), "P<floor");
    add(r.unconverged(), "unconverged");
    return out.empty() ? "ok" : out;
}

void printEnsembleTable(const pb::QueryEnsembleResponse& e, std::ostream& os) {
    Table t({"phi", "g0_I", "theta", "seeds", "G'", "G''", "eta", "tau/P", "R1-R2", "Z", "P", "quality"});
    for (const auto& r : e.rows()) {
        t.add({fmt(r.phi()), fmt(r.gamma0_initial()), fmtAngle(r.theta()), std::to_string(r.seeds_size()),
               fmtEnsembleModulus(r.storage_modulus(), r.storage_below_noise(), r.noise_floor()),
               fmtEnsembleModulus(r.loss_modulus(), r.loss_below_noise(), r.noise_floor()),
               fmtEnsembleModulus(r.viscosity(), r.loss_below_noise(), r.noise_floor(), 1.0 / r.omega()),
               fmtEstimate(r.stress_anisotropy()), fmtEstimate(r.fabric_anisotropy()), fmtEstimate(r.z()),
               fmtEstimate(r.pressure()), fmtEnsembleFlags(r)});
    }
    t.print(os);
    os << "(mean ± standard error over the seeds; every seed's value enters the mean; <x: every seed below the "
          "noise floor x; quality: seeds flagged out of the point's seeds; tau/P over the seeds whose P is above its floor)\n";
    if (e.points_finished() < e.points_total())
        os << "partial: " << e.points_finished() << "/" << e.points_total() << " points finished\n";
}

}  // namespace

int cmdInfo(Session& s) {
    auto& c = s.connection();
    pb::GetServerInfoResponse info;
    auto ctx = c.context();
    c.check(c.stub().GetServerInfo(ctx.get(), pb::GetServerInfoRequest(), &info), "info");
    std::cout << "daemon:          " << c.description() << "\n"
              << "version:         " << info.version() << "\n"
              << "engine version:  " << info.engine_version() << "\n"
              << "workers:         " << info.workers() << "\n"
              << "max N:           " << info.max_n() << "\n"
              << "max queue:       " << info.max_queue() << "\n"
              << "max samples/cyc: " << info.max_samples_per_cycle() << "\n"
              << "max message:     " << info.max_message_bytes() << " bytes\n";
    return kOk;
}

int cmdSubmit(Session& s, const SubmitOptions& o) {
    pb::JobSpec spec;
    if (!o.spec_file.empty()) {
        const std::string text = readText(o.spec_file, "--spec");
        google::protobuf::util::JsonParseOptions jopts;
        const auto st = google::protobuf::util::JsonStringToMessage(text, &spec, jopts);
        if (!st.ok())
            throw CliError(kUsage, "--spec " + o.spec_file + ": not a JobSpec in protobuf's JSON mapping: " + st.ToString(),
                           "e.g. {\"sweep\": {\"preparation\": {\"n\": 128}, \"phis\": [0.82], \"gamma0_initials\": [0.1], "
                           "\"thetas\": [0]}}");
        const bool matches = o.kind.empty() || (o.kind == "prepare" && spec.has_preparation()) ||
                             (o.kind == "oscillate" && spec.has_oscillation()) || (o.kind == "sweep" && spec.has_sweep()) ||
                             spec.kind_case() == pb::JobSpec::KIND_NOT_SET;
        if (!matches)
            throw CliError(kUsage, "--spec " + o.spec_file + " holds a different kind of job than `submit " + o.kind + "`",
                           "drop the subcommand (`shearjam submit --spec FILE`) or fix the file");
    }
    if (o.kind.empty() && o.spec_file.empty())
        throw CliError(kUsage, "submit needs a subcommand (prepare, oscillate, sweep) or --spec FILE",
                       "`shearjam submit --help` shows them");
    if (o.kind == "prepare") spec.mutable_preparation();
    if (o.kind == "oscillate") spec.mutable_oscillation();
    if (o.kind == "sweep") spec.mutable_sweep();
    if (o.flags) o.flags->apply(spec);
    // The few checks that give a better message here than the daemon's field error: a flag forgotten.
    if (spec.has_sweep()) {
        auto* w = spec.mutable_sweep();
        if (w->preparation().n() == 0) throw CliError(kUsage, "submit sweep needs --n (number of disks), e.g. --n 128");
        if (w->phis_size() == 0) throw CliError(kUsage, "submit sweep needs --phi, e.g. --phi 0.80,0.82");
        if (w->gamma0_initials_size() == 0) throw CliError(kUsage, "submit sweep needs --gamma0, e.g. --gamma0 0.01,0.1,1");
        if (w->thetas_size() == 0) w->add_thetas(0.0);  // documented default
    } else if (spec.has_preparation()) {
        if (spec.preparation().n() == 0) throw CliError(kUsage, "submit prepare needs --n (number of disks), e.g. --n 128");
        if (spec.preparation().phi_targets_size() == 0)
            throw CliError(kUsage, "submit prepare needs --phi (target area fractions), e.g. --phi 0.80,0.82");
    } else if (spec.has_oscillation()) {
        const auto& osc = spec.oscillation();
        if (osc.source_case() == pb::OscillationSpec::SOURCE_NOT_SET)
            throw CliError(kUsage, "submit oscillate needs a starting state: --state ID, or --from-prep JOB --phi PHI");
    }

    auto& c = s.connection();
    pb::SubmitJobRequest req;
    *req.mutable_spec() = spec;
    req.set_priority(o.priority);
    for (auto d : o.depends_on) req.add_depends_on(d);
    req.set_force_rerun(o.force);
    pb::SubmitJobResponse resp;
    {
        auto ctx = c.context();
        c.check(c.stub().SubmitJob(ctx.get(), req, &resp), "submit");
    }
    const pb::Job& job = resp.job();
    for (const std::string& w : resp.warnings()) std::cerr << "shearjam: warning: " << w << "\n";
    if (o.quiet) {
        std::cout << job.id() << "\n";
    } else {
        std::cout << (resp.deduplicated() ? "job " : "submitted job ") << job.id() << " (" << jobKindName(job.kind())
                  << "): " << summarize(job.spec());
        if (job.kind() == pb::JOB_KIND_SWEEP) std::cout << "; " << job.children_size() << " child jobs";
        std::cout << "\n";
        if (resp.deduplicated())
            std::cout << "  an identical job existed already (" << jobStateName(job.state())
                      << "); reusing it — --force runs it again\n";
    }
    std::cout.flush();
    bool wait = o.wait || (c.embedded() && !o.no_wait);
    if (c.embedded() && o.no_wait && !o.quiet)
        std::cerr << "shearjam: stored in " << s.options.db << "; it runs when a daemon opens that file "
                  << "(`shearjamd --db " << s.options.db << "`, or any command here without --no-wait)\n";
    if (!wait) return kOk;
    const pb::Job done = watchJob(c, job.id(), !o.quiet);
    const int rc = reportOutcome(done);
    // A failed sweep still reports the points that finished (the grid then says "partial").
    if (done.kind() == pb::JOB_KIND_SWEEP && done.state() != pb::JOB_STATE_CANCELLED && !o.no_report && !o.quiet) {
        std::cout << "\nresults of sweep " << done.id() << " (G' storage, G'' loss modulus, eta = G''/omega):\n";
        const bool ensemble = done.spec().sweep().has_seeds();
        if (ensemble) {
            pb::QueryEnsembleRequest q;
            q.set_sweep_id(done.id());
            pb::QueryEnsembleResponse e;
            auto ctx = c.context();
            c.check(c.stub().QueryEnsemble(ctx.get(), q, &e), "ensemble of sweep " + std::to_string(done.id()));
            printEnsembleTable(e, std::cout);
        } else {
            pb::QueryResultsRequest q;
            q.set_sweep_id(done.id());
            printResultsTable(queryResults(c, q), false, std::cout);
        }
        pb::GetPhaseDiagramRequest p;
        p.set_sweep_id(done.id());
        std::cout << "\n";
        if (ensemble) printEnsemblePhase(phaseDiagram(c, p), std::cout);
        else printPhaseGrid(phaseDiagram(c, p), std::cout);
    }
    return rc;
}

int cmdList(Session& s, const ListOptions& o) {
    pb::ListJobsRequest req;
    for (const auto& name : o.states) {
        pb::JobState st;
        std::string up = name;
        for (auto& ch : up) ch = static_cast<char>(std::toupper(static_cast<unsigned char>(ch)));
        if (!pb::JobState_Parse("JOB_STATE_" + up, &st) || st == pb::JOB_STATE_UNSPECIFIED)
            throw CliError(kUsage, "--state = " + name + " is not a job state",
                           "use one of queued, running, succeeded, failed, cancelled");
        req.add_states(st);
    }
    for (const auto& name : o.kinds) {
        const std::map<std::string, pb::JobKind> kinds = {
            {"prep", pb::JOB_KIND_PREPARATION}, {"preparation", pb::JOB_KIND_PREPARATION},
            {"osc", pb::JOB_KIND_OSCILLATION}, {"oscillation", pb::JOB_KIND_OSCILLATION}, {"sweep", pb::JOB_KIND_SWEEP}};
        auto it = kinds.find(name);
        if (it == kinds.end()) throw CliError(kUsage, "--kind = " + name + " is not a job kind", "use prep, osc or sweep");
        req.add_kinds(it->second);
    }
    req.set_parent_id(o.parent);
    req.set_page_size(1000);
    auto& c = s.connection();
    const auto jobs = listJobs(c, req);
    Table t({"id", "kind", "state", "done", "parent", "created", "spec"});
    for (const auto& j : jobs) {
        const double f = j.state() == pb::JOB_STATE_SUCCEEDED ? 1.0 : j.progress().fraction();
        std::string spec = summarize(j.spec());
        if (!j.error().empty()) spec += "  ! " + j.error().substr(0, 60);
        t.add({std::to_string(j.id()), jobKindName(j.kind()), jobStateName(j.state()), fmt(100 * f, 3) + "%",
               j.parent_id() ? std::to_string(j.parent_id()) : "-", fmtTime(j.created_unix_ms()), spec});
    }
    if (jobs.empty()) std::cout << "no jobs" << (o.states.empty() && o.kinds.empty() && !o.parent ? "" : " match") << "\n";
    else t.print(std::cout);
    return kOk;
}

int cmdShow(Session& s, uint64_t id, bool json) {
    auto& c = s.connection();
    const pb::Job j = getJob(c, id);
    if (json) {
        std::cout << toJson(j) << "\n";
        return kOk;
    }
    const auto& p = j.progress();
    std::cout << "job " << j.id() << " (" << jobKindName(j.kind()) << ")  " << jobStateName(j.state()) << "\n"
              << "  spec:      " << summarize(j.spec()) << "\n"
              << "  progress:  " << fmt(100 * (j.state() == pb::JOB_STATE_SUCCEEDED ? 1.0 : p.fraction()), 3) << "%";
    if (p.cycles_total()) std::cout << ", cycle " << p.cycle() << "/" << p.cycles_total();
    std::cout << ", step " << p.step() << "\n"
              << "  created:   " << fmtTime(j.created_unix_ms()) << "   started: " << fmtTime(j.started_unix_ms())
              << "   finished: " << fmtTime(j.finished_unix_ms()) << "\n"
              << "  attempts:  " << j.attempts() << "   priority: " << j.priority() << "\n";
    if (j.parent_id()) std::cout << "  sweep:     " << j.parent_id() << "\n";
    if (j.depends_on_size()) {
        std::cout << "  depends on:";
        for (auto d : j.depends_on()) std::cout << " " << d;
        std::cout << "\n";
    }
    if (j.children_size()) {
        std::cout << "  children: ";
        for (auto d : j.children()) std::cout << " " << d;
        std::cout << "\n";
    }
    for (const auto& ps : j.prepared()) {
        const auto& r = ps.relaxation();
        std::cout << "  prepared:  phi=" << fmt(ps.phi()) << " -> state " << ps.state_id() << " (P=" << fmt(ps.pressure())
                  << ", Z=" << fmt(ps.z()) << "; relaxed in " << r.steps() << " steps, " << r.steps_total()
                  << " in all, longest " << r.steps_max() << ", T=" << fmt(r.temperature())
                  << ", force residual=" << fmt(r.force_residual()) << ")\n";
    }
    if (j.final_state_id()) std::cout << "  final state: " << j.final_state_id() << "\n";
    if (j.samples_stored()) std::cout << "  loop samples: " << j.samples_stored() << "\n";
    if (!j.error().empty()) std::cout << "  error:     " << j.error() << "\n";
    if (j.has_provenance()) {
        // What produced this job's results and states (docs/CLIENTS.md, "Provenance").
        const auto& pv = j.provenance();
        std::cout << "  provenance: spec hash " << pv.spec_hash() << ", engine " << pv.engine_version() << ", git "
                  << pv.git_revision() << ", seed " << pv.seed()
                  << (pv.recorded() ? " (recorded when it finished)"
                                    : j.state() == pb::JOB_STATE_SUCCEEDED ? " (finished before provenance was recorded)"
                                                                           : " (recorded when it succeeds)")
                  << "\n  canonical spec: " << pv.canonical_spec() << "\n";
    }
    std::cout << "  spec (JSON, defaults filled in):\n" << toJson(j.spec()) << "\n";
    return kOk;
}

int cmdWatch(Session& s, uint64_t id, bool quiet) {
    const pb::Job j = watchJob(s.connection(), id, !quiet);
    return reportOutcome(j);
}

void checkWritten(const std::string& what) {
    std::cout.flush();
    if (std::cout) return;
    const int err = errno;
    throw CliError(kUsage, what + ": cannot write the output to stdout" + (err ? std::string(": ") + std::strerror(err) : std::string()),
                   "free space on the device stdout goes to, or redirect it elsewhere");
}

int cmdLoop(Session& s, const LoopOptions& o) {
    auto& c = s.connection();
    auto ctx = c.context(true);
    InterruptScope interrupt(ctx.get());
    pb::StreamLoopRequest req;
    req.set_job_id(o.job);
    req.set_from_seq(o.from_seq);
    req.set_replay_only(o.replay_only);
    auto reader = c.stub().StreamLoop(ctx.get(), req);
    pb::LoopSample smp;
    LoopView view;
    const bool tty = isTerminal(stdout);
    auto last_draw = std::chrono::steady_clock::time_point{};
    const std::string title = "job " + std::to_string(o.job);
    auto draw = [&](bool final) {
        std::ostringstream os;
        view.render(os, title);
        // Redraw in place on a terminal (home + clear); on a pipe only the final frame is written.
        if (tty) std::cout << "\033[H\033[2J" << os.str() << std::flush;
        else if (final) std::cout << os.str() << std::flush;
    };
    // The header comes with the first sample (or with a stream that ended well and empty): an
    // unknown job gives the error alone, not a CSV that looks started.
    bool header_due = !o.view && !o.no_header;
    auto header = [&] {
        if (header_due) std::cout << "seq,cycle,t,gamma,shear_stress,pressure\n";
        header_due = false;
    };
    uint64_t count = 0;
    while (reader->Read(&smp)) {
        ++count;
        header();
        if (o.view) {
            view.add(smp);
            const auto now = std::chrono::steady_clock::now();
            if (now - last_draw > std::chrono::milliseconds(200)) {
                draw(false);
                last_draw = now;
            }
        } else {
            std::cout << smp.seq() << ',' << smp.cycle() << ',' << fmtExact(smp.t()) << ',' << fmtExact(smp.gamma()) << ','
                      << fmtExact(smp.shear_stress()) << ',' << fmtExact(smp.pressure()) << '\n';
            if (tty || count % 64 == 0) std::cout.flush();  // live: a reader downstream sees samples as they come
        }
        if (!std::cout) {
            ctx->TryCancel();  // nobody can read what follows: stop the stream
            reader->Finish();
            checkWritten("loop of job " + std::to_string(o.job));
        }
    }
    const grpc::Status st = reader->Finish();
    if (o.view) draw(true);
    throwIfInterrupted();
    c.check(st, "loop of job " + std::to_string(o.job));
    header();
    checkWritten("loop of job " + std::to_string(o.job));
    if (count == 0 && !s.options.quiet)
        std::cerr << "shearjam: job " << o.job << " has no loop samples from seq " << o.from_seq
                  << (o.replay_only ? " stored" : "") << "\n";
    return kOk;
}

int cmdResults(Session& s, const ResultsOptions& o) {
    if (o.csv && o.json) throw CliError(kUsage, "--csv and --json exclude each other", "pick one output format");
    if (o.ensemble) {
        if (o.sweep == 0) throw CliError(kUsage, "--ensemble needs --sweep SWEEP", "the ensemble is over one sweep's seeds");
        if (o.cycles || !o.phi.empty() || !o.gamma0.empty() || !o.theta.empty() || !o.mu.empty() || !o.n.empty() ||
            !o.omega.empty())
            throw CliError(kUsage, "--ensemble combines a whole sweep: --cycles and the filters do not apply to it",
                           "drop them, or leave out --ensemble for the per-seed rows");
        pb::QueryEnsembleRequest req;
        req.set_sweep_id(o.sweep);
        pb::QueryEnsembleResponse resp;
        auto& c = s.connection();
        auto ctx = c.context();
        c.check(c.stub().QueryEnsemble(ctx.get(), req, &resp), "ensemble of sweep " + std::to_string(o.sweep));
        if (o.json) {
            std::cout << toJson(resp) << "\n";
        } else if (o.csv) {
            std::vector<const google::protobuf::Message*> ms;
            for (const auto& r : resp.rows()) ms.push_back(&r);
            printCsv(*pb::EnsembleRow::descriptor(), ms, std::cout);
        } else if (resp.rows_size() == 0) {
            std::cout << "no results for sweep " << o.sweep << " yet\n";
        } else {
            printEnsembleTable(resp, std::cout);
        }
        return kOk;
    }
    pb::QueryResultsRequest req;
    req.set_sweep_id(o.sweep);
    setRange(req.mutable_phi(), o.phi, "--phi");
    setRange(req.mutable_gamma0_initial(), o.gamma0, "--gamma0");
    setRange(req.mutable_theta(), o.theta, "--theta");
    setRange(req.mutable_mu(), o.mu, "--mu");
    setRange(req.mutable_n(), o.n, "--n");
    setRange(req.mutable_omega(), o.omega, "--omega");
    req.set_include_cycles(o.cycles);
    auto& c = s.connection();
    const auto rows = queryResults(c, req);
    if (o.json) {
        pb::QueryResultsResponse all;
        for (const auto& r : rows) *all.add_rows() = r;
        std::cout << toJson(all) << "\n";
        return kOk;
    }
    if (o.csv) {
        if (o.cycles) {
            std::cout << "job_id,cycle,probe,gamma0,storage_modulus,loss_modulus,viscosity,noise,pressure_mean,"
                         "pressure_spread\n";
            auto opt = [](bool has, double v) { return has ? fmtExact(v) : std::string(); };
            for (const auto& r : rows)
                for (const auto& m : r.cycles())
                    std::cout << r.job_id() << ',' << m.cycle() << ',' << (m.probe() ? 1 : 0) << ',' << fmtExact(m.gamma0())
                              << ',' << fmtExact(m.storage_modulus()) << ',' << fmtExact(m.loss_modulus()) << ','
                              << fmtExact(m.viscosity()) << ',' << opt(m.has_noise(), m.noise()) << ','
                              << opt(m.has_pressure_mean(), m.pressure_mean()) << ','
                              << opt(m.has_pressure_spread(), m.pressure_spread()) << '\n';
            return kOk;
        }
        std::vector<const google::protobuf::Message*> ms;
        for (const auto& r : rows) ms.push_back(&r);
        printCsv(*pb::ResultRow::descriptor(), ms, std::cout);
        return kOk;
    }
    if (rows.empty()) {
        std::cout << "no results" << (o.sweep ? " for sweep " + std::to_string(o.sweep) + " yet" : " match") << "\n";
        return kOk;
    }
    printResultsTable(rows, o.cycles, std::cout);
    return kOk;
}

int cmdCancel(Session& s, uint64_t id) {
    auto& c = s.connection();
    const pb::Job before = getJob(c, id);
    pb::CancelJobRequest req;
    req.set_job_id(id);
    pb::Job after;
    auto ctx = c.context();
    c.check(c.stub().CancelJob(ctx.get(), req, &after), "cancel job " + std::to_string(id));
    if (terminal(before.state()) && before.state() != pb::JOB_STATE_CANCELLED)
        std::cout << "job " << id << " had already " << (before.state() == pb::JOB_STATE_SUCCEEDED ? "succeeded" : "failed")
                  << "; nothing to cancel\n";
    else
        std::cout << "job " << id << ": " << jobStateName(after.state())
                  << (after.state() == pb::JOB_STATE_RUNNING ? " (stops within a second)" : "") << "\n";
    return kOk;
}

int cmdPriority(Session& s, uint64_t id, int priority) {
    auto& c = s.connection();
    pb::SetPriorityRequest req;
    req.set_job_id(id);
    req.set_priority(priority);
    pb::Job after;
    auto ctx = c.context();
    const grpc::Status st = c.stub().SetPriority(ctx.get(), req, &after);
    if (st.error_code() == grpc::StatusCode::FAILED_PRECONDITION)  // waiting would not help: say what would
        throw CliError(kNotReady, "set the priority of job " + std::to_string(id) + ": " + st.error_message(),
                       "only queued jobs take a priority; `shearjam list --state queued` shows them");
    c.check(st, "set the priority of job " + std::to_string(id));
    std::cout << "job " << id << ": priority " << after.priority() << " (" << jobStateName(after.state()) << ")"
              << (after.kind() == pb::JOB_KIND_SWEEP ? ", with its queued points" : "") << "\n";
    return kOk;
}

int cmdState(Session& s, const StateOptions& o) {
    auto& c = s.connection();
    if (o.list) {
        pb::ListStatesRequest req;
        req.set_job_id(o.list_job);
        Table t({"state", "origin", "job", "N", "phi", "L", "strain", "name"});
        forEachPage<pb::ListStatesResponse>(
            c, req, "list states",
            [](auto& stub, auto* ctx, const auto& r, auto* resp) { return stub.ListStates(ctx, r, resp); },
            [&](const pb::ListStatesResponse& resp) {
                for (const auto& i : resp.states()) {
                    std::string origin = pb::StateOrigin_Name(i.origin());
                    origin = origin.substr(std::string("STATE_ORIGIN_").size());
                    for (auto& ch : origin) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
                    t.add({std::to_string(i.state_id()), origin, i.job_id() ? std::to_string(i.job_id()) : "-",
                           std::to_string(i.n()), fmt(i.phi()), fmt(i.box_side()), fmt(i.strain()), i.name()});
                }
            });
        if (t.size() == 0) std::cout << "no states\n";
        else t.print(std::cout);
        return kOk;
    }
    pb::GetStateRequest req;
    const int refs = (o.id != 0) + (o.prep != 0) + (o.final_of != 0);
    if (refs != 1)
        throw CliError(kUsage, "state needs exactly one of: STATE_ID, --prep JOB --phi PHI, --final JOB",
                       "`shearjam state --list` shows the stored states");
    if (o.id) req.mutable_state()->set_state_id(o.id);
    if (o.final_of) req.mutable_state()->set_job_final(o.final_of);
    if (o.prep) {
        if (o.phi.empty()) throw CliError(kUsage, "--prep needs --phi (which of the preparation's targets)");
        req.mutable_state()->mutable_prepared()->set_job_id(o.prep);
        req.mutable_state()->mutable_prepared()->set_phi(parseNumber(o.phi, "--phi"));
    }
    req.set_format(o.dump ? pb::STATE_FORMAT_LAMMPS_DUMP : o.lammps ? pb::STATE_FORMAT_LAMMPS_DATA : pb::STATE_FORMAT_NATIVE);
    if (!o.lammps && !o.dump && o.output.empty() && isTerminal(stdout))
        throw CliError(kUsage, "a native state is binary and stdout is a terminal",
                       "give -o FILE (or --lammps for a text LAMMPS data file, --dump for a LAMMPS dump frame)");
    pb::GetStateResponse resp;
    auto ctx = c.context();
    c.check(c.stub().GetState(ctx.get(), req, &resp), "state");
    const std::string& bytes = o.dump ? resp.lammps_dump() : o.lammps ? resp.lammps_data() : resp.native();
    const auto& i = resp.info();
    if (o.output.empty()) {
        std::cout.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
        std::cout.flush();
    } else {
        writeOut(o.output, bytes);
    }
    if (!s.options.quiet)
        std::cerr << "state " << i.state_id() << ": N=" << i.n() << " phi=" << fmt(i.phi()) << " L=" << fmt(i.box_side())
                  << " strain=" << fmt(i.strain()) << " (" << (o.dump ? "LAMMPS dump" : o.lammps ? "LAMMPS data" : "native") << ", " << bytes.size()
                  << " bytes" << (o.output.empty() ? "" : " -> " + o.output) << ")\n";
    if (!s.options.quiet && i.has_relaxation()) {
        const auto& r = i.relaxation();
        std::cerr << "  relaxed in " << r.steps() << " steps (" << r.steps_total() << " since the placement, longest "
                  << r.steps_max() << "), T=" << fmt(r.temperature()) << ", force residual=" << fmt(r.force_residual())
                  << "\n";
    }
    return kOk;
}

int cmdPhase(Session& s, const PhaseOptions& o) {
    pb::GetPhaseDiagramRequest req;
    req.set_sweep_id(o.sweep);
    if (o.g_th > 0) req.set_storage_modulus_threshold(o.g_th);
    if (o.eta_th > 0) req.set_viscosity_threshold(o.eta_th);
    if (!o.sj_gamma0.empty()) req.set_sj_gamma0_initial(parseNumber(o.sj_gamma0, "--sj-gamma0"));
    if (!o.sj_theta.empty()) req.set_sj_theta(parseNumber(o.sj_theta, "--sj-theta"));
    auto print = [&](const pb::GetPhaseDiagramResponse& d) {
        if (o.json) std::cout << toJson(d, false) << "\n";
        else if (o.ensemble || d.seeds_size() > 1) printEnsemblePhase(d, std::cout);
        else printPhaseGrid(d, std::cout);
        std::cout.flush();
        checkWritten("phase diagram of sweep " + std::to_string(o.sweep));
    };
    if (!o.follow) {
        print(phaseDiagram(s.connection(), req));
        return kOk;
    }
    // --follow: the sweep's WatchJob stream says when a point finished (its progress counts them);
    // the diagram is fetched and drawn again then, and once more at the end. No polling.
    auto& c = s.connection();
    auto ctx = c.context(true);
    InterruptScope interrupt(ctx.get());
    pb::WatchJobRequest wreq;
    wreq.set_job_id(o.sweep);
    auto reader = c.stub().WatchJob(ctx.get(), wreq);
    const bool tty = isTerminal(stdout) && !o.json;
    int64_t shown = -1;
    pb::JobEvent ev;
    auto draw = [&](bool last) {
        const auto d = phaseDiagram(c, req);
        if (!last && static_cast<int64_t>(d.points_finished()) == shown) return;
        shown = d.points_finished();
        if (tty) std::cout << "\033[H\033[2J";  // redraw in place
        else if (shown > 0 && !o.json) std::cout << "\n";
        print(d);
    };
    while (reader->Read(&ev)) {
        if (ev.job().kind() != pb::JOB_KIND_SWEEP)
            throw CliError(kUsage, "phase --follow: job " + std::to_string(o.sweep) + " is not a sweep");
        if (!terminal(ev.job().state())) draw(false);
    }
    const grpc::Status st = reader->Finish();
    throwIfInterrupted();
    c.check(st, "follow sweep " + std::to_string(o.sweep));
    draw(true);
    return kOk;
}

// The offset of the first byte that no text file holds (a control character other than tab,
// CR, LF, FF, or invalid UTF-8), if any.
std::optional<std::size_t> firstNonText(const std::string& d) {
    for (std::size_t k = 0; k < d.size();) {
        const auto ch = static_cast<unsigned char>(d[k]);
        if (ch < 0x80) {
            if (ch < 0x20 && ch != '\t' && ch != '\n' && ch != '\r' && ch != '\f') return k;
            if (ch == 0x7f) return k;
            ++k;
            continue;
        }
        int len = ch >= 0xf0 && ch < 0xf5 ? 4 : ch >= 0xe0 ? 3 : ch >= 0xc2 && ch < 0xe0 ? 2 : 0;
        if (len == 0 || k + len > d.size()) return k;
        for (int j = 1; j < len; ++j)
            if ((static_cast<unsigned char>(d[k + j]) & 0xc0) != 0x80) return k;
        k += len;
    }
    return std::nullopt;
}

int cmdImport(Session& s, const ImportOptions& o) {
    pb::ImportStateRequest req;
    std::string data = readText(o.file, "import");
    // The field is a protobuf string (UTF-8): binary junk would fail to serialize with a bare
    // libprotobuf log line. A data file is plain text; say so, naming the file and the byte.
    if (auto bad = firstNonText(data))
        throw CliError(kUsage, "import: " + o.file + " is not a LAMMPS data file (not text: byte " + std::to_string(*bad) +
                                   " is binary)",
                       "give a LAMMPS data file (atom_style sphere, 2D), e.g. one written by `shearjam state --lammps`");
    req.set_lammps_data(std::move(data));
    std::string name = o.name;
    if (name.empty()) name = o.file.substr(o.file.find_last_of('/') == std::string::npos ? 0 : o.file.find_last_of('/') + 1);
    req.set_name(name);
    req.set_shear_rate(o.shear_rate);
    pb::JobSpec scratch;
    scratch.mutable_preparation();
    o.params.apply(scratch);
    *req.mutable_contact() = scratch.preparation().contact();
    *req.mutable_engine() = scratch.preparation().engine();
    auto& c = s.connection();
    pb::ImportStateResponse resp;
    auto ctx = c.context();
    c.check(c.stub().ImportState(ctx.get(), req, &resp), "import " + o.file);
    const auto& i = resp.info();
    if (o.quiet) std::cout << i.state_id() << "\n";
    else
        std::cout << "imported state " << i.state_id() << " from " << o.file << ": N=" << i.n() << " phi=" << fmt(i.phi())
                  << " L=" << fmt(i.box_side()) << "\n  oscillate it with `shearjam submit oscillate --state "
                  << i.state_id() << " --gamma0 0.1`\n";
    return kOk;
}

int cmdBisect(Session& s, const BisectOptions& o) {
    if (o.phi_th == o.gamma_dst) throw CliError(kUsage, "bisect needs exactly one of --phi-th and --gamma-dst");
    pb::BisectRequest req;
    req.set_preparation_job_id(o.prep);
    req.set_transition(o.phi_th ? pb::TRANSITION_PHI_TH : pb::TRANSITION_GAMMA_DST);
    req.set_lo(parseNumber(o.lo, "--lo"));
    req.set_hi(parseNumber(o.hi, "--hi"));
    if (!o.resolution.empty()) req.set_resolution(parseNumber(o.resolution, "--resolution"));
    if (o.phi_th) {
        if (o.gamma0.empty()) throw CliError(kUsage, "--phi-th needs --gamma0 (the probes' gamma0_I)");
        req.set_gamma0_initial(parseNumber(o.gamma0, "--gamma0"));
    } else {
        if (o.phi.empty()) throw CliError(kUsage, "--gamma-dst needs --phi (the probes' density)");
        req.set_phi(parseNumber(o.phi, "--phi"));
    }
    if (!o.theta.empty()) req.set_theta(parseNumber(o.theta, "--theta"));
    if (o.g_th > 0) req.set_storage_modulus_threshold(o.g_th);
    if (o.eta_th > 0) req.set_viscosity_threshold(o.eta_th);
    req.set_priority(o.priority);
    pb::JobSpec scratch;
    scratch.mutable_sweep();
    o.osc.apply(scratch);
    *req.mutable_oscillation() = scratch.sweep().oscillation();
    auto& c = s.connection();
    const std::string var = o.phi_th ? "phi" : "gamma0_I";
    // Each step is idempotent on the daemon: it answers the probes it still needs, which run as
    // ordinary jobs; this loop waits for them and asks again.
    pb::BisectResponse resp;
    for (;;) {
        resp.Clear();
        {
            auto ctx = c.context();
            c.check(c.stub().Bisect(ctx.get(), req, &resp), "bisect");
        }
        if (resp.done()) break;
        if (!o.quiet)
            std::cerr << "bisect: [" << fmt(resp.lo(), 6) << ", " << fmt(resp.hi(), 6) << "], " << resp.probes_size()
                      << " probes done, waiting for " << resp.pending_size() << "\n";
        for (uint64_t id : resp.pending()) {
            const pb::Job j = watchJob(c, id, false);
            if (j.state() != pb::JOB_STATE_SUCCEEDED) return reportOutcome(j);
        }
    }
    if (o.json) {
        std::cout << toJson(resp) << "\n";
        return kOk;
    }
    Table t({var, "job", o.phi_th ? "G'" : "eta", o.phi_th ? "solid" : "thickened"});
    for (const auto& p : resp.probes())
        t.add({fmt(p.x(), 6), std::to_string(p.job_id()), p.below_noise() ? "<floor" : fmt(p.value()), p.above() ? "yes" : "no"});
    t.print(std::cout);
    std::cout << (o.phi_th ? "phi_th(g0_I=" + fmt(req.gamma0_initial()) : "gamma_DST(phi=" + fmt(req.phi())) << ", theta="
              << fmtAngle(req.theta()) << ") = " << fmt(resp.value(), 6) << " ± " << fmt(resp.error(), 2) << "  (bracket ["
              << fmt(resp.lo(), 6) << ", " << fmt(resp.hi(), 6) << "]; " << resp.probes_needed()
              << " points, a grid at the same resolution: " << resp.grid_points() << ")\n";
    return kOk;
}

}  // namespace shearjam::cli
