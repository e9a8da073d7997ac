// The dashboard: shearjamd --http ADDR serves pages that show the queue, a job (its σ(γ) loop live)
// and a sweep's phase diagram. Every page and every /api call reads through the daemon's own
// gRPC service over its in-process channel, carrying the caller's token, so the data, the limits
// (--max-streams) and the token check are the API's, not a second copy. The HTTP side adds only
// what a browser needs: a login form that keeps the token in a session cookie, JSON (protobuf's
// JSON mapping), server-sent events for the live loop and job progress, and error pages.
#pragma once

#include <grpcpp/grpcpp.h>

#include <chrono>
#include <memory>
#include <string>

#include "auth.h"

namespace shearjam {

struct DashboardOptions {
    std::string listen;          // host:port; port 0 picks a free one
    SecurityOptions security;    // the daemon's: the same token file, TLS certificate and loopback rule
    int threads = 16;            // HTTP worker threads: each open live stream holds one
    // An idle live stream sends a comment line this often, so that proxies (nginx cuts at 60 s by
    // default) and browsers do not take it for dead (--http-keepalive).
    std::chrono::milliseconds keepalive{15000};
};

class Dashboard {
public:
    Dashboard(std::shared_ptr<grpc::Channel> channel, DashboardOptions options);
    ~Dashboard();  // stop()
    Dashboard(const Dashboard&) = delete;
    Dashboard& operator=(const Dashboard&) = delete;

    // Checks the security rules (checkSecurity: loopback only unless a token or TLS), binds and
    // serves on a thread. Throws std::runtime_error naming the address ("address in use").
    void start();
    void stop();  // idempotent; ends open streams
    int port() const;

    // Refuses (std::runtime_error naming the flag and value) what start() would: a malformed
    // address, a port beyond 65535, an exposed port without token or TLS. For main(), before the
    // database is opened.
    static void checkOptions(const DashboardOptions& options);

private:
    struct Impl;
    std::unique_ptr<Impl> m_impl;
};

}  // namespace shearjam
