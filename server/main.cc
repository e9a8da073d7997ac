// shearjamd: the daemon. Flags: see --help.
#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include <csignal>
#include <thread>

#include "server.h"

int main(int argc, char** argv) {
    shearjam::ServerOptions o;
    o.workers = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    std::string log_level = "info";
    CLI::App app{"shearjamd: a queue of DEM runs of frictional disks under oscillatory shear, with SQLite persistence "
                 "and live stress-strain streaming (gRPC, shearjam.v1)"};
    app.add_option("--listen", o.listen, "address:port to serve gRPC on (loopback by default)")->capture_default_str();
    app.add_option("--db", o.db, "SQLite database file")->capture_default_str();
    app.add_option("--workers", o.workers, "jobs run at once")->capture_default_str()->check(CLI::Range(1, 4096));
    app.add_option("--threads-per-job", o.threads_per_job, "engine threads per job (results do not depend on it)")
        ->capture_default_str()->check(CLI::Range(1, 1024));
    app.add_option("--checkpoint-every-cycles", o.checkpoint_every_cycles,
                   "oscillation checkpoint interval in cycles (0: only on shutdown)")
        ->capture_default_str()->check(CLI::Range(0, 1000000));
    app.add_option("--max-n", o.limits.max_n, "largest number of disks per job")->capture_default_str()->check(CLI::Range(2, 100000000));
    app.add_option("--max-queue", o.limits.max_queue, "most jobs queued or running at once")->capture_default_str()->check(CLI::Range(1, 100000000));
    app.add_option("--max-samples-per-cycle", o.limits.max_samples_per_cycle, "most loop samples per cycle")
        ->capture_default_str()->check(CLI::Range(0, 1000000));
    app.add_option("--max-message-bytes", o.limits.max_message_bytes, "gRPC message size limit")
        ->capture_default_str()->check(CLI::Range(1 << 16, 1 << 30));
    app.add_option("--log-level", log_level, "trace, debug, info, warn, error")->capture_default_str();
    CLI11_PARSE(app, argc, argv);
    spdlog::set_level(spdlog::level::from_str(log_level));

    // Signals are taken synchronously by one thread (sigwait), so the shutdown runs in normal
    // context rather than in a signal handler.
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);  // inherited by every thread started below

    shearjam::Server server(o);
    try {
        server.start();
    } catch (const std::exception& e) {
        spdlog::critical("cannot start: {}", e.what());
        return 1;
    }
    std::thread signals([&] {
        int sig = 0;
        sigwait(&set, &sig);
        spdlog::info("signal {}: stopping (checkpointing running jobs)", sig);
        server.stop();
    });
    server.wait();
    signals.join();
    return 0;
}
