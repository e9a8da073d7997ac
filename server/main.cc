// shearjamd: the daemon. Flags: see --help.
#include <CLI/CLI.hpp>
#include <spdlog/spdlog.h>

#include <csignal>
#include <cstdio>
#include <thread>

#include "http/dashboard.h"
#include "server.h"
#include "shearjam_version.h"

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
    app.add_option("--max-streams", o.limits.max_streams, "most WatchJob/StreamLoop calls open at once")
        ->capture_default_str()->check(CLI::Range(1, 100000));
    uint64_t reserve_kib = o.disk_reserve_bytes / 1024;
    app.add_option("--disk-reserve-kib", reserve_kib,
                   "space kept in <db>.reserve and freed when the disk fills, so that running jobs' ends are still written (0: none)")
        ->capture_default_str()->check(CLI::Range(uint64_t{0}, uint64_t{1} << 30));
    std::string http;
    app.add_option("--http", http,
                   "HOST:PORT to serve the dashboard on (off by default; the same token, TLS and loopback rules as gRPC)");
    double http_keepalive = 15;
    app.add_option("--http-keepalive", http_keepalive,
                   "seconds between the comment lines that keep an idle live stream of the dashboard open through proxies")
        ->capture_default_str()->check(CLI::Range(0.01, 3600.0));
    app.add_option("--token-file", o.security.token_file,
                   "file holding the bearer token every call must send (authorization: Bearer <token>)")
        ->check(CLI::ExistingFile);
    app.add_option("--tls-cert", o.security.tls_cert, "PEM server certificate chain (TLS; with --tls-key)")->check(CLI::ExistingFile);
    app.add_option("--tls-key", o.security.tls_key, "PEM private key of --tls-cert")->check(CLI::ExistingFile);
    app.add_option("--tls-client-ca", o.security.tls_client_ca,
                   "PEM CA that signs client certificates: mutual TLS, every client must present one")
        ->check(CLI::ExistingFile);
    app.add_flag("--insecure", o.security.insecure,
                 "allow a non-loopback --listen without token or client certificates (anyone who reaches it can submit)");
    // Slurm executor (issue 8): docs/DEPLOY.md "Slurm".
    app.add_option("--executor", o.executor, "where jobs run: local (worker threads) or slurm (shearjam-worker jobs via sbatch)")
        ->capture_default_str()->check(CLI::IsMember({"local", "slurm"}));
    app.add_option("--slurm-server-address", o.slurm.server_address,
                   "host:port the workers connect back to (default: --listen)");
    app.add_option("--slurm-batch-script", o.slurm.batch_script, "the worker batch script (deploy/slurm/shearjam-worker.sbatch)")
        ->check(CLI::ExistingFile);
    app.add_option("--slurm-worker", o.slurm.worker, "path of shearjam-worker on the compute nodes (default: found in PATH there)");
    app.add_option("--slurm-token-file", o.slurm.token_file, "token file the workers read (on the nodes; default: --token-file)");
    app.add_option("--slurm-partition", o.slurm.partition, "sbatch --partition (default: the cluster's default)");
    app.add_option("--slurm-max-parallel", o.slurm.max_parallel, "K of --array=...%K: workers running at once per array")
        ->capture_default_str()->check(CLI::Range(1, 100000));
    app.add_option("--slurm-cpus-per-task", o.slurm.cpus_per_task, "sbatch --cpus-per-task (engine threads of each worker)")
        ->capture_default_str()->check(CLI::Range(1, 1024));
    app.add_option("--slurm-time", o.slurm.time_limit, "sbatch --time of each worker")->capture_default_str();
    app.add_option("--slurm-extra-args", o.slurm.extra_args, "more sbatch arguments, split on whitespace (e.g. \"--account=x --qos=y\")");
    app.add_option("--slurm-log-dir", o.slurm.log_dir, "directory for the workers' output files (default: sbatch's)");
    int poll_s = 10, lease_ttl_s = 60;
    app.add_option("--slurm-lease-ttl-s", lease_ttl_s,
                   "lease of a worker's job: how long a dead worker's job waits before it is requeued")
        ->capture_default_str()->check(CLI::Range(3, 86400));
    app.add_option("--slurm-poll-s", poll_s, "seconds between squeue polls (one call for all our arrays)")
        ->capture_default_str()->check(CLI::Range(1, 3600));
    app.add_option("--log-level", log_level, "trace, debug, info, warn, error")
        ->capture_default_str()
        ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "critical", "off"}));
    app.set_version_flag("--version", shearjam::versionLine("shearjamd"));
    try {
        app.parse(argc, argv);
    } catch (const CLI::ParseError& e) {
        // --help / --version exit 0; a bad flag or value exits 2 (as the CLI's usage errors).
        return app.exit(e) == 0 ? 0 : 2;
    }
    o.disk_reserve_bytes = reserve_kib * 1024;
    o.slurm.poll_interval = std::chrono::seconds(poll_s);
    o.slurm.lease_ttl = std::chrono::seconds(lease_ttl_s);
    if (o.slurm.token_file.empty()) o.slurm.token_file = o.security.token_file;
    if (o.executor == "slurm" && o.slurm.batch_script.empty()) {
        std::fprintf(stderr, "--executor slurm needs --slurm-batch-script (deploy/slurm/shearjam-worker.sbatch)\n");
        return 2;
    }
    if (o.executor == "slurm" && o.slurm.token_file.empty()) {
        std::fprintf(stderr, "--executor slurm needs --slurm-token-file or --token-file (the token file the workers read)\n");
        return 2;
    }
    spdlog::set_level(spdlog::level::from_str(log_level));

    // Signals are taken synchronously by one thread (sigwait), so the shutdown runs in normal
    // context rather than in a signal handler.
    sigset_t set;
    sigemptyset(&set);
    sigaddset(&set, SIGTERM);
    sigaddset(&set, SIGINT);
    pthread_sigmask(SIG_BLOCK, &set, nullptr);  // inherited by every thread started below

    if (!http.empty()) {
        try {  // refused before the database is opened, as --listen is
            shearjam::Dashboard::checkOptions(shearjam::DashboardOptions{http, o.security});
        } catch (const std::exception& e) {
            std::fprintf(stderr, "%s\n", e.what());
            return 2;
        }
    }

    shearjam::Server server(o);
    std::unique_ptr<shearjam::Dashboard> dashboard;
    try {
        server.start();
        if (!http.empty()) {
            shearjam::DashboardOptions d{http, o.security};
            d.keepalive = std::chrono::milliseconds(static_cast<int64_t>(http_keepalive * 1000));
            dashboard = std::make_unique<shearjam::Dashboard>(server.inProcessChannel(), d);
            dashboard->start();
        }
    } catch (const std::exception& e) {
        spdlog::critical("cannot start: {}", e.what());
        server.stop();
        return 1;
    }
    std::thread signals([&] {
        int sig = 0;
        sigwait(&set, &sig);
        spdlog::info("signal {}: stopping (checkpointing running jobs)", sig);
        if (dashboard) dashboard->stop();  // its live streams first: they read through the service
        server.stop();
    });
    server.wait();
    signals.join();
    return 0;
}
