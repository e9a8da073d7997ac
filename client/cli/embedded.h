// The CLI's embedded default: a shearjamd running inside this process on a local SQLite file,
// reached through gRPC's in-process channel (no port is opened). Destroying it stops the daemon:
// running jobs stop at their next checkpoint and resume the next time a daemon opens the file.
#pragma once

#include <grpcpp/grpcpp.h>

#include <memory>
#include <string>

namespace shearjam::cli {

class EmbeddedDaemon {
public:
    // Throws CliError(kUsage) when the database cannot be opened (e.g. a daemon already holds it).
    static std::unique_ptr<EmbeddedDaemon> start(const std::string& db_path, int workers);
    virtual ~EmbeddedDaemon() = default;
    virtual std::shared_ptr<grpc::Channel> channel() = 0;
};

}  // namespace shearjam::cli
