// The one header a program embedding shearjamd needs (the CLI's default daemon, client/cli/
// embedded.cc): a daemon on a SQLite file, reached through gRPC's in-process channel only (no
// port). It keeps the assembly (server.h: store, queue, executors, SQLite) out of the embedder.
#pragma once

#include <grpcpp/channel.h>

#include <memory>
#include <string>

namespace shearjam {

class Server;

class InProcessDaemon {
public:
    // Opens `db_path` (created if absent) and starts `workers` worker threads (0: one per core).
    // Throws std::runtime_error when the database cannot be opened (another daemon holds it).
    InProcessDaemon(const std::string& db_path, int workers);
    // Running jobs checkpoint and go back to QUEUED; the next daemon on this file resumes them.
    // Not copyable (it owns the server: m_server).
    ~InProcessDaemon();

    std::shared_ptr<grpc::Channel> channel();

private:
    std::unique_ptr<Server> m_server;
};

}  // namespace shearjam
