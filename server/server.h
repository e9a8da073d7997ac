// shearjamd assembled: store, queue, executor, service and the gRPC server, so that the CLI and
// the tests can start one in-process.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

#include "auth.h"
#include "convert.h"
#include "slurm_executor.h"

namespace shearjam {

struct ServerOptions {
    std::string listen = "127.0.0.1:50051";  // empty: no port (in-process channel only); port 0: pick a free one
    std::string db = "shearjam.db";
    int workers = 0;                 // 0: the number of cores
    int threads_per_job = 1;
    int checkpoint_every_cycles = 1; // 0: never (a restart then reruns a job from its start)
    Limits limits;
    uint64_t disk_reserve_bytes = 1 << 20;  // <db>.reserve, freed when the disk fills (store.h)
    std::string executor = "local";  // "local" (worker threads) or "slurm" (shearjam-worker via sbatch, issue 8)
    SlurmOptions slurm;              // --executor slurm; server_address empty: the bound listen address
    SecurityOptions security;  // token, TLS; a non-loopback listen needs one of them or `insecure`
};

class Server {
public:
    explicit Server(ServerOptions options);
    ~Server();  // stop()
    Server(const Server&) = delete;
    Server& operator=(const Server&) = delete;

    // Opens the database, requeues jobs left RUNNING by a previous daemon, starts the workers and
    // the gRPC server. Throws on failure (database locked by another daemon, port in use...).
    void start();
    // Health NOT_SERVING, ends streams, checkpoints and requeues running jobs, stops the gRPC
    // server and flushes the database. Idempotent; well within 5 s.
    void stop();
    // Blocks until stop() has been called from elsewhere (e.g. a signal watcher).
    void wait();

    std::shared_ptr<grpc::Channel> inProcessChannel();
    int port() const;  // the bound TCP port (0 without one)
    const ServerOptions& options() const;

private:
    struct Impl;
    std::unique_ptr<Impl> m_impl;
};

}  // namespace shearjam
