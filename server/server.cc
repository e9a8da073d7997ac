#include "server.h"

#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/health_check_service_interface.h>
#include <spdlog/spdlog.h>

#include <atomic>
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
    // Refuse an unauthenticated public bind (and read the token and PEM files) before touching the database.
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
    s.worker_service = std::make_unique<WorkerService>(
        *s.queue, s.hub, s.progress, wo, [auth](const grpc::ServerContext* ctx) { return auth.check(ctx); },
        [this] { m_impl->executor->wake(); });
    builder.RegisterService(s.worker_service.get());
    s.grpc_server = builder.BuildAndStart();
    if (!s.grpc_server || (!o.listen.empty() && s.port == 0))
        throw std::runtime_error("cannot listen on " + o.listen);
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
