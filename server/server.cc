#include "server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include <netdb.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cstring>
#include <condition_variable>
#include <mutex>
#include <thread>

#include "executor.h"
#include "queue.h"
#include "sample_log.h"
#include "service.h"
#include "store.h"
#include "worker_service.h"

namespace shearjam {

namespace {

// The TCP port of a gRPC listen address ("host:port", "[v6]:port", "ipv4:host:port"), or -1 for
// one without (unix sockets). Throws naming the address when the port is not 0..65535: gRPC would
// otherwise parse 99999 modulo 65536 or pick a random port.
int listenPort(const std::string& listen) {
    if (listen.rfind("unix:", 0) == 0 || listen.rfind("unix-abstract:", 0) == 0) return -1;
    auto colon = listen.rfind(':');
    std::string port = colon == std::string::npos ? std::string() : listen.substr(colon + 1);
    bool digits = !port.empty() && port.size() <= 5 &&
                  std::all_of(port.begin(), port.end(), [](unsigned char ch) { return std::isdigit(ch) != 0; });
    if (!digits || std::stoi(port) > 65535)
        throw std::runtime_error("--listen " + listen + ": the port '" + port + "' is not a number in 0..65535 (HOST:PORT)");
    return std::stoi(port);
}

// Why the port cannot be bound, for the start-up error (gRPC only says that it failed).
std::string bindProblem(const std::string& listen, int port) {
    std::string host = listen.substr(0, listen.rfind(':'));
    if (host.rfind("ipv4:", 0) == 0 || host.rfind("ipv6:", 0) == 0) host = host.substr(5);
    if (host.size() >= 2 && host.front() == '[' && host.back() == ']') host = host.substr(1, host.size() - 2);
    addrinfo hints{}, *res = nullptr;
    hints.ai_socktype = SOCK_STREAM;
    hints.ai_flags = AI_PASSIVE;
    if (::getaddrinfo(host.empty() ? nullptr : host.c_str(), std::to_string(port).c_str(), &hints, &res) != 0 || !res)
        return "the host '" + host + "' does not resolve";
    std::string why;
    for (addrinfo* a = res; a && why.empty(); a = a->ai_next) {
        int fd = ::socket(a->ai_family, a->ai_socktype | SOCK_CLOEXEC, a->ai_protocol);
        if (fd < 0) continue;
        if (::bind(fd, a->ai_addr, a->ai_addrlen) != 0)
            why = errno == EADDRINUSE ? "address in use: port " + std::to_string(port) +
                                             " is taken by another process (another shearjamd?); pick another --listen port"
                                      : std::string(std::strerror(errno));
        ::close(fd);
    }
    ::freeaddrinfo(res);
    return why;
}

}  // namespace

struct Server::Impl {
    ServerOptions options;
    std::unique_ptr<Store> store;
    std::unique_ptr<JobQueue> queue;
    SampleHub hub;
    ProgressBoard progress;
    std::unique_ptr<JobRunner> runner;
    std::unique_ptr<Executor> executor;
    std::unique_ptr<WorkerService> worker_service;
    std::unique_ptr<ShearJamService> service;
    std::unique_ptr<grpc::Server> grpc_server;
    std::atomic<grpc::HealthCheckServiceInterface*> health{nullptr};
    int port = 0;
    bool started = false, stopped = false;
    std::mutex mutex;
    std::condition_variable cv;
    std::thread reaper;
};

Server::Server(ServerOptions options) : m_impl(std::make_unique<Impl>()) {
    if (options.workers <= 0) options.workers = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
    if (options.threads_per_job <= 0) options.threads_per_job = 1;
    m_impl->options = std::move(options);
}

Server::~Server() { stop(); }

const ServerOptions& Server::options() const { return m_impl->options; }
int Server::port() const { return m_impl->port; }

void Server::start() {
    Impl& s = *m_impl;
    const auto& o = s.options;
    // Refuse an unauthenticated public bind, a bad port (and read the token and PEM files) before
    // touching the database.
    const int port = o.listen.empty() ? -1 : listenPort(o.listen);
    checkSecurity(o.listen, o.security);
    TokenCheck auth = o.security.token_file.empty() ? TokenCheck() : TokenCheck(readTokenFile(o.security.token_file));
    auto credentials = serverCredentials(o.security);
    s.store = std::make_unique<Store>(o.db, o.disk_reserve_bytes);
    s.queue = std::make_unique<JobQueue>(*s.store, SHEARJAM_ENGINE_VERSION, o.limits.max_queue);
    RunnerOptions ro;
    ro.threads_per_job = o.threads_per_job;
    ro.checkpoint_every_cycles = o.checkpoint_every_cycles;
    s.runner = std::make_unique<JobRunner>(*s.queue, s.hub, s.progress, ro);
    if (o.executor == "slurm") {
        SlurmOptions so = o.slurm;
        if (so.server_address.empty()) so.server_address = o.listen;
        s.executor = std::make_unique<SlurmExecutor>(*s.queue, so);
    } else if (o.executor == "local") {
        s.executor = std::make_unique<LocalExecutor>(*s.queue, *s.runner, o.workers);
    } else {
        throw std::runtime_error("executor '" + o.executor + "' unknown; allowed: local, slurm");
    }
    // Before any write (the listener is read by the writer thread).
    s.store->setDiskFullListener([this](bool full) {
        Impl& s = *m_impl;
        if (auto* h = s.health.load()) h->SetServingStatus("shearjam.v1.ShearJam", !full);
        if (!full) {
            s.queue->onSpaceBack();
            s.executor->wake();
        }
        s.queue->notifyChanged();
    });
    // We hold the database lock, so every local lease in it belongs to a dead daemon.
    int recovered = s.queue->recover("local/");
    if (recovered > 0) spdlog::info("requeued {} job(s) left running by a previous shearjamd", recovered);

    ServiceContext ctx{*s.store, *s.queue, *s.executor, s.hub, s.progress, o.limits, o.workers, auth};
    s.service = std::make_unique<ShearJamService>(ctx);

    grpc::EnableDefaultHealthCheckService(true);
    grpc::reflection::InitProtoReflectionServerBuilderPlugin();
    grpc::ServerBuilder builder;
    // One daemon per port: gRPC sets SO_REUSEPORT by default, and a second daemon on the same port
    // then starts and takes half of the connections (and another user's submissions).
    builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
    if (!o.listen.empty()) builder.AddListeningPort(o.listen, credentials, &s.port);
    builder.SetMaxReceiveMessageSize(o.limits.max_message_bytes);
    builder.SetMaxSendMessageSize(o.limits.max_message_bytes);
    builder.RegisterService(s.service.get());
    // Remote workers (issue 8) lease and report through shearjam.v1.Workers, with the same token.
    RunnerOptions wo = ro;
    if (o.executor == "slurm") {
        wo.lease_ttl = o.slurm.lease_ttl;
        wo.heartbeat_interval = std::min(ro.heartbeat_interval, o.slurm.lease_ttl / 3);
    }
    // Only this daemon's own workers may lease: with --executor slurm, those that send the token of
    // --slurm-token-file (the file the executor hands to the workers it starts), even on loopback;
    // with --executor local there are no remote workers, and every Workers call is refused.
    WorkerService::AuthCheck worker_auth;
    if (o.executor == "slurm") {
        TokenCheck worker_token(readTokenFile(o.slurm.token_file));
        worker_auth = [worker_token](const grpc::ServerContext* ctx) { return worker_token.check(ctx); };
    } else {
        worker_auth = [](const grpc::ServerContext*) {
            return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                                "shearjam.v1.Workers: this shearjamd runs --executor local and takes no remote workers");
        };
    }
    s.worker_service = std::make_unique<WorkerService>(*s.queue, s.hub, s.progress, wo, std::move(worker_auth),
                                                       [this] { m_impl->executor->wake(); });
    builder.RegisterService(s.worker_service.get());
    s.grpc_server = builder.BuildAndStart();
    if (!s.grpc_server || (!o.listen.empty() && s.port == 0)) {
        std::string why = port > 0 ? bindProblem(o.listen, port) : std::string();
        s.grpc_server.reset();
        throw std::runtime_error("cannot listen on " + o.listen + (why.empty() ? "" : ": " + why));
    }
    auto* health = s.grpc_server->GetHealthCheckService();
    health->SetServingStatus(true);
    // The process is up ("" stays SERVING) but a full disk takes no work: the service says so.
    health->SetServingStatus("shearjam.v1.ShearJam", !s.store->diskFull());
    s.health = health;
    // A transition between the two lines above: set it again.
    health->SetServingStatus("shearjam.v1.ShearJam", !s.store->diskFull());
    s.executor->start();
    s.started = true;
    // Remote leases (Slurm workers, issue 8) that stop heartbeating go back to the queue.
    s.reaper = std::thread([this] {
        Impl& s = *m_impl;
        std::unique_lock lock(s.mutex);
        while (!s.stopped) {
            s.cv.wait_for(lock, std::chrono::seconds(10), [&] { return s.stopped; });
            if (s.stopped) break;
            lock.unlock();
            try {
                if (s.queue->requeueExpired(s.executor->ownerPrefix()) > 0) s.executor->wake();
            } catch (const std::exception& e) {
                spdlog::warn("lease reaper: {}", e.what());
            }
            lock.lock();
        }
    });
    spdlog::info("shearjamd serving on {} (port {}, {}{}{}), database {}, {} worker(s), engine {}",
                 o.listen.empty() ? "(in-process only)" : o.listen, s.port,
                 o.security.tls_cert.empty() ? "plaintext" : "TLS", o.security.tls_client_ca.empty() ? "" : ", client certificates required",
                 auth.required() ? ", bearer token required" : "", o.db, o.workers, SHEARJAM_ENGINE_VERSION);
}

void Server::stop() {
    Impl& s = *m_impl;
    {
        std::lock_guard lock(s.mutex);
        if (!s.started || s.stopped) return;
        s.stopped = true;
    }
    s.cv.notify_all();
    auto t0 = std::chrono::steady_clock::now();
    s.health = nullptr;
    if (auto* health = s.grpc_server->GetHealthCheckService()) {
        health->SetServingStatus(false);
        health->SetServingStatus("shearjam.v1.ShearJam", false);
    }
    auto ms = [&] {
        return std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t0).count();
    };
    s.service->beginShutdown();
    s.executor->shutdown();  // running jobs checkpoint and go back to QUEUED
    spdlog::debug("stop: executor down at {} ms", ms());
    // Our streams end by themselves within ~200 ms of beginShutdown(); the deadline cancels the rest.
    s.grpc_server->Shutdown(std::chrono::system_clock::now() + std::chrono::milliseconds(500));
    spdlog::debug("stop: gRPC down at {} ms", ms());
    if (s.reaper.joinable()) s.reaper.join();
    s.store->flush();
    s.grpc_server.reset();
    s.service.reset();
    s.worker_service.reset();
    s.executor.reset();
    s.runner.reset();
    s.queue.reset();
    s.store.reset();
    spdlog::info("shearjamd stopped in {} ms",
                 std::chrono::duration_cast<std::chrono::milliseconds>(std::chrono::steady_clock::now() - t0).count());
}

void Server::wait() {
    Impl& s = *m_impl;
    std::unique_lock lock(s.mutex);
    s.cv.wait(lock, [&] { return s.stopped; });
}

std::shared_ptr<grpc::Channel> Server::inProcessChannel() {
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(m_impl->options.limits.max_message_bytes);
    args.SetMaxSendMessageSize(m_impl->options.limits.max_message_bytes);
    return m_impl->grpc_server->InProcessChannel(args);
}

}  // namespace shearjam
