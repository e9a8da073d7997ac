// shearjam: the command-line client of shearjamd. See docs/CLIENTS.md (README "Clients").
//
// Every subcommand speaks the shearjam.v1 gRPC API; nothing is computed here. With no --server
// and no daemon on 127.0.0.1:50051, an embedded daemon runs inside this process on ./shearjam.db.

#include <CLI/CLI.hpp>

#include <iostream>

#include "commands.h"
#include "exit_codes.h"
#include "shearjam_version.h"
#include "values.h"

using namespace shearjam::cli;

namespace {

constexpr const char* kFooter =
    "Exit codes: 0 ok, 2 bad usage or input, 3 daemon unreachable, 4 job failed or cancelled, 5 not found,\n"
    "6 unauthenticated, 7 deadline exceeded, 8 over a daemon limit, 9 not ready (job unfinished), 130 interrupted.\n"
    "Without --server and with no daemon on 127.0.0.1:50051, an embedded daemon runs in this process on --db.";

}  // namespace

int main(int argc, char** argv) {
    CLI::App app{"shearjam: oscillatory shear of 2D frictional disks (Otsuki & Hayakawa 2020) on a shearjamd daemon",
                 "shearjam"};
    app.footer(kFooter);
    app.set_version_flag("--version", shearjam::versionLine("shearjam"));
    app.require_subcommand(1);
    // Global flags may come after the subcommand too (`shearjam list --server H:P`).
    app.fallthrough();

    Session session;
    auto& co = session.options;
    auto* g = "Connection";
    app.add_option("--server", co.server, "daemon address host:port (default: 127.0.0.1:50051, else embedded)")
        ->envname("SHEARJAM_SERVER")
        ->group(g);
    app.add_option("--token", co.token, "bearer token (sent as `authorization: Bearer <token>`)")
        ->envname("SHEARJAM_TOKEN")
        ->group(g);
    app.add_option("--tls-ca", co.tls_ca, "PEM file of the CA of the daemon's certificate (turns TLS on)")
        ->check(CLI::ExistingFile)
        ->group(g);
    app.add_option("--tls-cert", co.tls_cert, "client certificate PEM (mutual TLS)")->check(CLI::ExistingFile)->group(g);
    app.add_option("--tls-key", co.tls_key, "client key PEM (mutual TLS)")->check(CLI::ExistingFile)->group(g);
    app.add_option("--deadline", co.deadline_s, "seconds each call may take (streams excepted)")
        ->capture_default_str()
        ->check(CLI::PositiveNumber)
        ->group(g);
    app.add_option("--db", co.db, "the embedded daemon's SQLite file")->capture_default_str()->group(g);
    app.add_option("--workers", co.workers, "the embedded daemon's concurrent jobs (0: its default)")
        ->check(CLI::NonNegativeNumber)
        ->group(g);
    app.add_flag("--no-embedded", co.no_embedded, "fail instead of starting an embedded daemon")->group(g);
    app.add_flag("-q,--quiet", co.quiet, "no progress bars or notes; ids only where a command prints one")->group(g);

    // ---- info
    auto* info = app.add_subcommand("info", "the daemon's version and limits");

    // ---- submit
    auto* submit = app.add_subcommand("submit", "submit a job: prepare, oscillate or sweep (flags, or --spec FILE)");
    SubmitOptions so;
    submit->add_option("--spec", so.spec_file, "JSON JobSpec (protobuf JSON mapping); flags given override its fields")
        ->check(CLI::ExistingFile);
    submit->add_option("--priority", so.priority, "-1000..1000, higher runs first (default 0)");
    submit->add_option("--depends-on", so.depends_on, "job ids that must succeed first")->delimiter(',');
    submit->add_flag("--force", so.force, "run again even if an identical job exists (no deduplication)");
    submit->add_flag("--wait", so.wait, "follow the job with a progress bar until it ends (always, when embedded)");
    submit->add_flag("--no-wait", so.no_wait, "embedded: only store the job (it runs when a daemon opens the db)");
    submit->add_flag("--no-report", so.no_report, "sweeps: skip the results table and phase grid at the end");
    submit->require_subcommand(0, 1);
    SpecFlags prep_flags, osc_flags, sweep_flags;
    auto* prepare = submit->add_subcommand("prepare", "compress N disks to every target phi (one prepared state each)");
    addPreparationFlags(prepare, prep_flags, false);
    auto* oscillate = submit->add_subcommand("oscillate", "oscillatory shear of a prepared state; measures G', G''");
    addOscillationFlags(oscillate, osc_flags);
    auto* sweep = submit->add_subcommand(
        "sweep", "phi x gamma0_I x theta from one compression; then the results table and the phase grid");
    addSweepFlags(sweep, sweep_flags);
    prepare->get_option("--phi")->type_name("LIST");
    for (const char* name : {"--phi", "--gamma0", "--theta"}) sweep->get_option(name)->type_name("LIST");
    for (auto* sub : {prepare, oscillate, sweep})
        sub->footer("Lists: 0.80,0.82 | 0.80:0.84:0.01 (step) | 0.01:1:x10 (factor); angles: pi/2, 3pi/4.\n"
                    "Unset values take the daemon's defaults (the paper's parameters).");

    // ---- list / show / watch / cancel / priority
    auto* list = app.add_subcommand("list", "list jobs");
    ListOptions lo;
    list->add_option("--state", lo.states, "queued, running, succeeded, failed, cancelled (repeatable)")->delimiter(',');
    list->add_option("--kind", lo.kinds, "prep, osc, sweep (repeatable)")->delimiter(',');
    list->add_option("--parent", lo.parent, "only the children of this sweep");

    uint64_t show_id = 0;
    bool show_json = false;
    auto* show = app.add_subcommand("show", "one job in detail");
    show->add_option("id", show_id, "job id")->required();
    show->add_flag("--json", show_json, "the whole job as JSON");

    uint64_t watch_id = 0;
    auto* watch = app.add_subcommand("watch", "follow a job with a progress bar (cycle, fraction, steps/s, ETA)");
    watch->add_option("id", watch_id, "job id")->required();

    uint64_t cancel_id = 0;
    auto* cancel = app.add_subcommand("cancel", "cancel a job (a sweep: all its unfinished points)");
    cancel->add_option("id", cancel_id, "job id")->required();

    uint64_t priority_id = 0;
    int priority_value = 0;
    auto* priority = app.add_subcommand("priority", "change a queued job's priority (a sweep: with its queued points)");
    priority->add_option("id", priority_id, "job id")->required();
    priority->add_option("priority", priority_value, "-1000..1000, higher runs first")->required();

    // ---- loop
    auto* loop = app.add_subcommand("loop", "stream an oscillation's sigma(gamma) loop live as CSV (or --view)");
    LoopOptions lpo;
    loop->add_option("id", lpo.job, "oscillation job id")->required();
    loop->add_option("--from-seq", lpo.from_seq, "first sample (resume with the last seq + 1)");
    loop->add_flag("--replay-only", lpo.replay_only, "only what is stored; do not follow the live run");
    loop->add_flag("--view", lpo.view, "a compact live plot in the terminal instead of CSV");
    loop->add_flag("--no-header", lpo.no_header, "CSV without the header line");

    // ---- results
    auto* results = app.add_subcommand("results", "finished results: table, --csv or --json");
    ResultsOptions ro;
    results->add_option("--sweep", ro.sweep, "only this sweep's points");
    results->add_option("--phi", ro.phi, "filter: V, MIN:MAX, MIN: or :MAX");
    results->add_option("--gamma0", ro.gamma0, "filter on gamma0_I");
    results->add_option("--theta", ro.theta, "filter on theta (pi/2 etc. allowed)");
    results->add_option("--mu", ro.mu, "filter on mu");
    results->add_option("--n", ro.n, "filter on N");
    results->add_option("--omega", ro.omega, "filter on omega");
    results->add_flag("--cycles", ro.cycles, "also the moduli of every cycle");
    results->add_flag("--csv", ro.csv, "CSV (full precision)");
    results->add_flag("--json", ro.json, "JSON (protobuf mapping)");
    results->add_flag("--ensemble", ro.ensemble, "with --sweep: one row per point, mean ± standard error over the seeds");

    // ---- state
    auto* state = app.add_subcommand("state", "download a stored state (native, or --lammps data file); --list");
    StateOptions sto;
    state->add_option("id", sto.id, "state id");
    state->add_option("--prep", sto.prep, "the state this preparation job produced at --phi");
    state->add_option("--phi", sto.phi, "with --prep");
    state->add_option("--final", sto.final_of, "the final state of this oscillation job");
    auto* lammps_flag = state->add_flag("--lammps", sto.lammps, "as a LAMMPS data file (atom_style sphere, 2D, xy tilt)");
    state->add_flag("--dump", sto.dump, "as one frame of a LAMMPS text dump (OVITO reads it)")->excludes(lammps_flag);
    state->add_option("-o,--output", sto.output, "write to FILE (default stdout)");
    state->add_flag("--list", sto.list, "list the stored states instead");
    state->add_option("--job", sto.list_job, "with --list: only this job's states");

    // ---- bisect
    auto* bisect = app.add_subcommand(
        "bisect", "locate phi_th (in phi) or gamma_DST (in log gamma0_I) by bisection; each probe is an oscillation job");
    BisectOptions bo;
    bisect->add_option("--prep", bo.prep, "the preparation job whose states (and spec) the probes use")->required();
    bisect->add_flag("--phi-th", bo.phi_th, "locate phi_th(gamma0_I, theta): G' crossing G_th");
    bisect->add_flag("--gamma-dst", bo.gamma_dst, "locate gamma_DST(phi, theta): eta crossing eta_th");
    bisect->add_option("--lo", bo.lo, "the bracket's low end (phi, or gamma0_I)")->required();
    bisect->add_option("--hi", bo.hi, "the bracket's high end")->required();
    bisect->add_option("--resolution", bo.resolution,
                       "stop at this bracket width: phi (default 1e-3, at least the preparation's dphi), or log10 gamma0_I (default 0.01)");
    bisect->add_option("--gamma0", bo.gamma0, "with --phi-th: the probes' gamma0_I");
    bisect->add_option("--phi", bo.phi, "with --gamma-dst: the probes' phi");
    bisect->add_option("--theta", bo.theta, "the probes' theta (default 0; pi/2 etc. allowed)");
    bisect->add_option("--g-th", bo.g_th, "G' threshold G_th (default 1e-4)")->check(CLI::PositiveNumber);
    bisect->add_option("--eta-th", bo.eta_th, "eta threshold eta_th (default 1e-3)")->check(CLI::PositiveNumber);
    bisect->add_option("--priority", bo.priority, "of the probe jobs (-1000..1000)");
    bisect->add_flag("--json", bo.json, "the final BisectResponse as JSON");
    bisect->add_flag("-q,--quiet", bo.quiet, "no progress lines");
    addBisectOscillationFlags(bisect, bo.osc);

    // ---- phase
    auto* phase = app.add_subcommand("phase", "a sweep's phase diagram as a J/SJ/F/UJ grid, and gamma_DST");
    PhaseOptions po;
    phase->add_option("sweep", po.sweep, "sweep job id")->required();
    phase->add_option("--g-th", po.g_th, "G' threshold G_th (default 1e-4)")->check(CLI::PositiveNumber);
    phase->add_option("--eta-th", po.eta_th, "eta threshold eta_th (default 1e-3)")->check(CLI::PositiveNumber);
    phase->add_flag("--json", po.json, "as JSON");
    phase->add_flag("--ensemble", po.ensemble,
                    "the seeds' phases per cell (J 5/5), G'0 and the transitions with uncertainties (automatic with several seeds)");
    phase->add_option("--sj-gamma0", po.sj_gamma0, "gamma0_I where phi_SJ is read (default: the sweep's largest)");
    phase->add_option("--sj-theta", po.sj_theta, "theta where phi_SJ is read (default 0)");
    phase->add_flag("--follow", po.follow, "redraw the diagram as points finish, until the sweep ends");

    // ---- import
    auto* import = app.add_subcommand("import", "import a LAMMPS data file (atom_style sphere, 2D) as a prepared state");
    ImportOptions io;
    import->add_option("file", io.file, "LAMMPS data file")->required()->check(CLI::ExistingFile);
    import->add_option("--name", io.name, "a name for the state (default: the file name)");
    import->add_option("--shear-rate", io.shear_rate, "the file's velocities are lab velocities at this shear rate");
    addContactEngineFlags(import, io.params);

    strictIntegers(&app);
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        const int rc = app.exit(e);
        return rc == 0 ? kOk : kUsage;
    }

    try {
        const int rc = [&]() -> int {
        if (app.got_subcommand(info)) return cmdInfo(session);
        if (app.got_subcommand(submit)) {
            so.quiet = co.quiet;
            if (submit->got_subcommand(prepare)) so.kind = "prepare", so.flags = &prep_flags;
            if (submit->got_subcommand(oscillate)) so.kind = "oscillate", so.flags = &osc_flags;
            if (submit->got_subcommand(sweep)) so.kind = "sweep", so.flags = &sweep_flags;
            return cmdSubmit(session, so);
        }
        if (app.got_subcommand(list)) return cmdList(session, lo);
        if (app.got_subcommand(show)) return cmdShow(session, show_id, show_json);
        if (app.got_subcommand(watch)) return cmdWatch(session, watch_id, co.quiet);
        if (app.got_subcommand(cancel)) return cmdCancel(session, cancel_id);
        if (app.got_subcommand(priority)) return cmdPriority(session, priority_id, priority_value);
        if (app.got_subcommand(loop)) return cmdLoop(session, lpo);
        if (app.got_subcommand(results)) return cmdResults(session, ro);
        if (app.got_subcommand(state)) return cmdState(session, sto);
        if (app.got_subcommand(phase)) return cmdPhase(session, po);
        if (app.got_subcommand(bisect)) return cmdBisect(session, bo);
        if (app.got_subcommand(import)) {
            io.quiet = co.quiet;
            return cmdImport(session, io);
        }
        std::cerr << app.help();
        return kUsage;
        }();
        checkWritten("output");
        return rc;
    } catch (const CliError& e) {
        std::cerr << "shearjam: error: " << e.what() << "\n";
        if (!e.hint().empty()) std::cerr << "  what to do: " << e.hint() << "\n";
        return e.code();
    } catch (const std::exception& e) {
        std::cerr << "shearjam: internal error: " << e.what() << "\n  please report it with the command line used\n";
        return kInternal;
    }
}
