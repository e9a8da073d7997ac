// The CLI's subcommands. Each returns an exit code (exit_codes.h) or throws CliError.
// Thin by design: the daemon validates, deduplicates and classifies; these build requests and
// print replies.
#pragma once

#include <CLI/CLI.hpp>

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "connection.h"
#include "shearjam/v1/shearjam.grpc.pb.h"

namespace shearjam::cli {

namespace pb = ::shearjam::v1;

// Global state shared by all subcommands; the connection is opened on first use, so that
// `--help` and flag errors never touch a daemon.
struct Session {
    ConnectionOptions options;
    Connection& connection();

private:
    std::unique_ptr<Connection> m_connection;
};

// Flags that set fields of a JobSpec; applied only when given, over a --spec file's content.
class SpecFlags {
public:
    template <class T>
    CLI::Option* add(CLI::App* app, const std::string& name, const std::string& description,
                     std::function<void(pb::JobSpec&, const T&)> set) {
        auto value = std::make_shared<T>();
        CLI::Option* opt = app->add_option(name, *value, description);
        if constexpr (std::is_same_v<T, std::string>) opt->type_name("NUMBER");  // parsed by values.h (pi/2 etc.)
        m_apply.push_back([value, opt, set](pb::JobSpec& spec) {
            if (opt->count() > 0) set(spec, *value);
        });
        return opt;
    }
    void apply(pb::JobSpec& spec) const {
        for (const auto& f : m_apply) f(spec);
    }

private:
    std::vector<std::function<void(pb::JobSpec&)>> m_apply;
};

struct SubmitOptions {
    std::string spec_file;
    int priority = 0;
    std::vector<uint64_t> depends_on;
    bool force = false;
    bool wait = false;
    bool no_wait = false;
    bool no_report = false;
    bool quiet = false;
    // The chosen subcommand's flags (prepare / oscillate / sweep), or none with --spec alone.
    std::string kind;
    const SpecFlags* flags = nullptr;
};

struct ListOptions {
    std::vector<std::string> states, kinds;
    uint64_t parent = 0;
};

struct LoopOptions {
    uint64_t job = 0;
    uint64_t from_seq = 0;
    bool replay_only = false, view = false, no_header = false;
};

struct ResultsOptions {
    uint64_t sweep = 0;
    std::string phi, gamma0, theta, mu, n, omega;
    bool cycles = false, csv = false, json = false;
    bool ensemble = false;  // one row per point, mean ± standard error over the sweep's seeds
};

struct StateOptions {
    uint64_t id = 0, prep = 0, final_of = 0;
    std::string phi;
    bool lammps = false, dump = false, list = false;
    uint64_t list_job = 0;
    std::string output;
};

struct PhaseOptions {
    uint64_t sweep = 0;
    double g_th = 0, eta_th = 0;
    bool json = false;
    bool ensemble = false;  // the seeds' phases per cell and the transitions with uncertainties (automatic with > 1 seed)
    std::string sj_gamma0, sj_theta;  // where phi_SJ is read (default: the largest gamma0_I, theta 0)
    bool follow = false;  // redraw as points finish (the sweep's WatchJob stream), until it ends
};

struct BisectOptions {
    uint64_t prep = 0;
    bool phi_th = false, gamma_dst = false;
    std::string lo, hi, resolution, gamma0, phi, theta;
    double g_th = 0, eta_th = 0;
    int priority = 0;
    bool json = false, quiet = false;
    SpecFlags osc;  // --omega, --cycles-probe, ...: written into a scratch sweep's oscillation
};

struct ImportOptions {
    std::string file, name;
    double shear_rate = 0;
    SpecFlags params;  // contact/engine flags, written into a scratch JobSpec's preparation
    bool quiet = false;
};

// Throws CliError(kUsage) naming `what` if stdout could not take what was written (a full
// device, a closed pipe): output that was lost is an error, never exit 0.
void checkWritten(const std::string& what);

int cmdInfo(Session& s);
int cmdSubmit(Session& s, const SubmitOptions& o);
int cmdList(Session& s, const ListOptions& o);
int cmdShow(Session& s, uint64_t id, bool json);
int cmdWatch(Session& s, uint64_t id, bool quiet);
int cmdLoop(Session& s, const LoopOptions& o);
int cmdResults(Session& s, const ResultsOptions& o);
int cmdCancel(Session& s, uint64_t id);
int cmdPriority(Session& s, uint64_t id, int priority);
int cmdState(Session& s, const StateOptions& o);
int cmdPhase(Session& s, const PhaseOptions& o);
int cmdImport(Session& s, const ImportOptions& o);
int cmdBisect(Session& s, const BisectOptions& o);

// The flags of `submit prepare|oscillate|sweep` and of `import` (contact/engine parameters).
void addPreparationFlags(CLI::App* app, SpecFlags& flags, bool sweep);
void addContactEngineFlags(CLI::App* app, SpecFlags& flags);
void addOscillationFlags(CLI::App* app, SpecFlags& flags);
void addSweepFlags(CLI::App* app, SpecFlags& flags);
void addBisectOscillationFlags(CLI::App* app, SpecFlags& flags);  // the probes' oscillation parameters

}  // namespace shearjam::cli
