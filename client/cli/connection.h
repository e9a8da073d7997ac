// How the CLI reaches a daemon: a named server (plain, TLS, bearer token), the default address,
// or — when no server is named and none answers there — an embedded daemon in this process.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>

#include "shearjam/v1/shearjam.grpc.pb.h"

namespace shearjam::cli {

inline constexpr const char* kDefaultServer = "127.0.0.1:50051";

struct ConnectionOptions {
    std::string server;        // empty: the default address, else an embedded daemon
    std::string token;         // sent as `authorization: Bearer <token>`
    std::string tls_ca;        // PEM of the CA that signed the daemon's certificate: turns TLS on
    std::string tls_cert;      // client certificate (mutual TLS)
    std::string tls_key;       // its key
    double deadline_s = 30;    // per unary call
    std::string db = "shearjam.db";  // the embedded daemon's database
    int workers = 0;           // the embedded daemon's concurrent jobs (0: its default)
    bool no_embedded = false;  // never start an embedded daemon
    bool quiet = false;
};

class EmbeddedDaemon;  // embedded.h

class Connection {
public:
    // Connects (or starts the embedded daemon). Throws CliError(kUnreachable / kUsage).
    static std::unique_ptr<Connection> open(const ConnectionOptions& options);
    ~Connection();

    ::shearjam::v1::ShearJam::Stub& stub() { return *m_stub; }
    // A context with the token and, for unary calls, the deadline. Streams get no deadline.
    std::unique_ptr<grpc::ClientContext> context(bool stream = false) const;
    // Throws the CliError matching a failed status; `what` names the call for the message.
    void check(const grpc::Status& status, const std::string& what) const;

    bool embedded() const { return m_embedded != nullptr; }
    const std::string& description() const { return m_description; }

private:
    Connection() = default;
    ConnectionOptions m_options;
    std::unique_ptr<EmbeddedDaemon> m_embedded;
    std::shared_ptr<grpc::Channel> m_channel;
    std::unique_ptr<::shearjam::v1::ShearJam::Stub> m_stub;
    std::string m_description;
};

}  // namespace shearjam::cli
