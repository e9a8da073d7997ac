// Relaxation criterion experiments (docs/VALIDATION.md, "Relaxation"; docs/MODEL.md §7): prepares
// states by slow compression with a given criterion, then measures G' at a small initial
// amplitude for every target. One CSV row per (seed, phi) on stdout; a tool, not a test.
//
//   relaxation_scan --n 256 --seeds 1,2,3,4,5 --tol 1e-2 [--tth 1e-8] [--dphi 1e-4] [--check 10]
//                   [--minimize 1] [--phis 0.79:0.84:0.005] [--gamma0 1e-3] [--omega 0.01]
//                   [--ci 4] [--cp 2] [--osc 1] [--progress 0] [--checkpoint FILE] [--threads 1]
//
// --progress K > 0 writes one line to stderr every K compression increments (phi, steps so far,
// wall and CPU seconds), so that a preparation too long to finish still reports its rate and how
// far it got (docs/BENCHMARKS.md, "Preparation cost").
//
// --checkpoint FILE (one seed, --osc 0) makes a preparation longer than a session resumable: the
// compression's checkpoint is written to FILE (atomically) after every emitted target and on
// SIGINT/SIGTERM, with the wall and CPU seconds spent so far; a run that finds FILE continues
// from it bit for bit (PreparationCheckpoint), prints rows as their targets are reached, no
// header, and counts the seconds of every segment. Work after the last checkpoint of a killed
// segment is lost and not counted, so the seconds are those of one uninterrupted preparation.
// Each segment starts with a line on stderr that says where it resumes and on how many threads.
//
// --threads T steps the compression on T threads; the states do not depend on it (the engine's
// thread tests), but the CPU seconds do (a team spends more CPU for less wall time).
#include <atomic>
#include <chrono>
#include <csignal>
#include <ctime>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "dem/codec.h"
#include "dem/protocols.h"
#include "prep_checkpoint_file.h"
#include "tool_args.h"

namespace {

using prep_checkpoint_file::loadRun;
using prep_checkpoint_file::saveRun;
using prep_checkpoint_file::SavedRun;
using tool_args::parseList;

std::atomic<bool> g_stop{false};
extern "C" void onSignal(int) { g_stop = true; }

}  // namespace

int main(int argc, char** argv) {
    std::map<std::string, std::string> a = {{"n", "256"},     {"seeds", "1"},    {"tol", "1e-2"},  {"tth", "1e-8"},
                                            {"dphi", "1e-4"}, {"check", "10"},   {"minimize", "1"}, {"phis", "0.79:0.84:0.005"},
                                            {"gamma0", "1e-3"}, {"omega", "0.01"}, {"ci", "4"},      {"cp", "2"},
                                            {"osc", "1"},     {"phi0", "0.75"}, {"header", "1"},
                                            {"progress", "0"},  {"checkpoint", ""}, {"threads", "1"}};
    if (!tool_args::parseOptions(argc, argv, a)) return 2;
    const std::string ck_path = a["checkpoint"];
    SavedRun saved;
    bool resuming = false;
    if (!ck_path.empty()) {
        if (parseList(a["seeds"]).size() != 1 || a["osc"] != "0") {
            std::fprintf(stderr, "--checkpoint needs one seed and --osc 0\n");
            return 2;
        }
        resuming = loadRun(ck_path, saved);
        std::signal(SIGINT, onSignal);
        std::signal(SIGTERM, onSignal);
    }
    if (a["header"] == "1" && !resuming)
        std::printf("n,seed,dphi,tth,tol,check,minimize,phi,pressure,z,z_nr,rattlers,relax_steps,relax_steps_total,"
                    "relax_steps_max,temperature,force_residual,prep_seconds,storage_modulus,loss_modulus,"
                    "prep_cpu_seconds\n");
    const int progress = std::stoi(a["progress"]);
    for (double seed : parseList(a["seeds"])) {
        dem::PreparationSpec spec;
        spec.n = std::stoul(a["n"]);
        spec.seed = static_cast<uint64_t>(seed);
        spec.phi_initial = std::stod(a["phi0"]);
        spec.dphi = std::stod(a["dphi"]);
        spec.temperature_threshold = std::stod(a["tth"]);
        spec.force_balance_tolerance = std::stod(a["tol"]);
        spec.check_interval = std::stoi(a["check"]);
        spec.minimize_placement = a["minimize"] == "1";
        spec.phi_targets = parseList(a["phis"]);
        spec.engine.threads = std::stoi(a["threads"]);
        struct Row {
            dem::WorldState state;
            dem::RelaxationRecord rec;
            double seconds;
            double cpu_seconds;  // process CPU time: on a shared machine wall time alone says little
        };
        std::map<double, Row> rows;
        dem::RelaxationRecord last;
        if (resuming && (saved.n != spec.n || saved.seed != spec.seed)) {
            std::fprintf(stderr, "%s holds n=%zu seed=%llu, not n=%zu seed=%llu\n", ck_path.c_str(), saved.n,
                         saved.seed, spec.n, static_cast<unsigned long long>(spec.seed));
            return 2;
        }
        const auto t0 = std::chrono::steady_clock::now();
        const std::clock_t c0 = std::clock();
        const auto wall = [&] {
            return saved.wall + std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        };
        const auto cpu = [&] { return saved.cpu + static_cast<double>(std::clock() - c0) / CLOCKS_PER_SEC; };
        long increments = 0;
        dem::PreparationCallbacks cb;
        cb.on_increment = [&](const dem::CompressionIncrement& c) {
            last = c.relaxation;
            if (progress > 0 && ++increments % progress == 0) {
                std::fprintf(stderr, "progress n=%zu seed=%llu phi=%.4f steps_total=%llu steps_max=%llu wall=%.1f cpu=%.1f\n",
                             spec.n, static_cast<unsigned long long>(spec.seed), c.phi,
                             static_cast<unsigned long long>(c.relaxation.steps_total),
                             static_cast<unsigned long long>(c.relaxation.steps_max), wall(), cpu());
                std::fflush(stderr);
            }
        };
        cb.on_prepared = [&](double phi, const dem::WorldState& s) { rows[phi] = Row{s, last, wall(), cpu()}; };
        // Rows of finished targets, once: at the end, or (checkpointing) as they come, before
        // the checkpoint that makes them part of the saved run.
        auto printRows = [&] {
            for (auto& [phi, r] : rows) {
                dem::World w(r.state);
                const dem::Measurements m = w.measure();
                double gp = NAN, gpp = NAN;
                if (a["osc"] == "1") {
                    dem::OscillationSpec o;
                    o.gamma0_initial = std::stod(a["gamma0"]);
                    o.gamma0_probe = 1e-4;
                    o.omega = std::stod(a["omega"]);
                    o.cycles_initial = std::stoi(a["ci"]);
                    o.cycles_probe = std::stoi(a["cp"]);
                    o.samples_per_cycle = 0;
                    dem::OscillationRun run(o, r.state);
                    run.run({});
                    gp = run.result().storage_modulus;
                    gpp = run.result().loss_modulus;
                }
                std::printf("%zu,%llu,%g,%g,%g,%d,%d,%.4f,%.6e,%.5f,%.5f,%zu,%llu,%llu,%llu,%.3e,%.3e,%.2f,%.6e,%.6e,%.2f\n", spec.n,
                            static_cast<unsigned long long>(spec.seed), spec.dphi, spec.temperature_threshold,
                            spec.force_balance_tolerance, spec.check_interval, spec.minimize_placement ? 1 : 0, phi,
                            m.pressure, m.z, m.z_nonrattler, m.rattlers, static_cast<unsigned long long>(r.rec.steps),
                            static_cast<unsigned long long>(r.rec.steps_total),
                            static_cast<unsigned long long>(r.rec.steps_max), r.rec.temperature, r.rec.force_residual,
                            r.seconds, gp, gpp, r.cpu_seconds);
                std::fflush(stdout);
            }
            rows.clear();
        };
        dem::PreparationCheckpoint ck = resuming ? saved.checkpoint : dem::PreparationCheckpoint{};
        if (!ck_path.empty()) {
            std::fprintf(stderr, "segment %s threads=%d after wall=%.1f cpu=%.1f\n", resuming ? "resumes" : "starts",
                         spec.engine.threads, saved.wall, saved.cpu);
            cb.on_checkpoint = [&](const dem::PreparationCheckpoint& pos) {
                printRows();
                saveRun(ck_path, SavedRun{spec.n, spec.seed, cpu(), wall(), pos});
            };
            cb.stop = [] { return g_stop.load(); };
        }
        if (dem::prepare(spec, cb, &ck) == dem::RunStatus::Stopped) {
            saveRun(ck_path, SavedRun{spec.n, spec.seed, cpu(), wall(), ck});
            std::fprintf(stderr, "stopped; %s resumes the preparation\n", ck_path.c_str());
            return 1;
        }
        printRows();
    }
    return 0;
}
