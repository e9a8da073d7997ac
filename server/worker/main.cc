// shearjam-worker: a remote worker of shearjamd (issue 8), normally started by the daemon's Slurm
// executor through deploy/slurm/shearjam-worker.sbatch. It leases jobs over gRPC
// (shearjam.v1.Workers), runs them with the same engine protocols as the daemon's own workers
// (dem::prepare, dem::OscillationRun, with the daemon's checkpoint interval and the checkpoint it
// got, through the same run driver, run_driver.h), and posts samples, per-cycle moduli,
// checkpoints and results back, in run order, each call after the previous one's reply, so the
// daemon's writer commits them in that order.
//
// SIGUSR1 (Slurm's time-limit warning) or SIGTERM (scancel, preemption): the run stops at its next
// stop poll, posts its checkpoint and releases the job (requeued, resumed from that checkpoint by
// whoever leases it next), and the worker exits 0. A worker that dies without releasing leaves a
// lease that expires; the daemon's reaper requeues the job.
#include <CLI/CLI.hpp>
#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include <atomic>
#include <csignal>
#include <fstream>
#include <sstream>
#include <thread>

#include "convert.h"
#include "run_driver.h"
#include "dem/codec.h"
#include "dem/protocols.h"
#include "shearjam_version.h"
#include "shearjam/v1/shearjam.pb.h"
#include "shearjam/v1/worker.grpc.pb.h"

namespace v1 = shearjam::v1;

namespace {

std::atomic<bool> g_stop{false};
volatile std::sig_atomic_t g_signal = 0;
void onSignal(int sig) {
    g_signal = sig;
    g_stop.store(true, std::memory_order_relaxed);
}

struct LeaseLost : std::runtime_error {
    using std::runtime_error::runtime_error;
};

class Worker {
public:
    Worker(std::shared_ptr<grpc::Channel> channel, std::string token, std::string owner, int threads)
        : m_stub(v1::Workers::NewStub(channel)), m_token(std::move(token)), m_owner(std::move(owner)), m_threads(threads) {}

    // Leases and runs jobs until none is runnable for idle_s, or a signal asked us to stop.
    int loop(int idle_s) {
        auto idle_since = std::chrono::steady_clock::now();
        while (!g_stop) {
            v1::WorkerLeaseRequest req;
            req.set_owner(m_owner);
            req.set_wait_ms(2000);
            v1::WorkerLeaseReply lease;
            grpc::Status st = call([&](grpc::ClientContext* c) { return m_stub->LeaseJob(c, req, &lease); });
            if (!st.ok()) {
                spdlog::error("LeaseJob: {} ({})", st.error_message(), static_cast<int>(st.error_code()));
                if (st.error_code() == grpc::StatusCode::UNAUTHENTICATED || st.error_code() == grpc::StatusCode::INVALID_ARGUMENT)
                    return 2;
                if (std::chrono::steady_clock::now() - idle_since > std::chrono::seconds(idle_s)) return 1;
                std::this_thread::sleep_for(std::chrono::seconds(1));
                continue;
            }
            if (!lease.leased()) {
                if (std::chrono::steady_clock::now() - idle_since > std::chrono::seconds(idle_s)) {
                    spdlog::info("nothing runnable for {} s: exiting", idle_s);
                    return 0;
                }
                continue;
            }
            runJob(lease);
            idle_since = std::chrono::steady_clock::now();
        }
        spdlog::info("signal {}: exiting", static_cast<int>(g_signal));
        return 0;
    }

private:
    template <class F>
    grpc::Status call(F&& f) {
        grpc::ClientContext ctx;
        if (!m_token.empty()) ctx.AddMetadata("authorization", "Bearer " + m_token);
        ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(60));
        return f(&ctx);
    }
    // A posting call: a lost lease ends the job here; any other error is retried a few times
    // (the daemon may be restarting), then the job is abandoned to its lease expiry.
    template <class F>
    void post(const char* what, F&& f) {
        for (int attempt = 0;; ++attempt) {
            grpc::Status st = call(f);
            if (st.ok()) return;
            if (st.error_code() == grpc::StatusCode::FAILED_PRECONDITION) throw LeaseLost(st.error_message());
            if (attempt >= 5) throw std::runtime_error(std::string(what) + ": " + st.error_message());
            spdlog::warn("{}: {} (retrying)", what, st.error_message());
            std::this_thread::sleep_for(std::chrono::seconds(1 << attempt));
        }
    }

    v1::WorkerJobRef ref() const {
        v1::WorkerJobRef r;
        r.set_job_id(m_job);
        r.set_owner(m_owner);
        return r;
    }

    void heartbeat(const dem::Progress& p, bool force) {
        // Every report is kept (the last one, every step done, goes with FinishJob); only the
        // heartbeats that carry them are throttled.
        shearjam::toProto(p, &m_last_progress);
        auto now = std::chrono::steady_clock::now();
        if (!force && now - m_last_heartbeat < m_heartbeat_interval) return;
        m_last_heartbeat = now;
        v1::WorkerHeartbeatRequest req;
        *req.mutable_job() = ref();
        req.set_progress(m_last_progress.SerializeAsString());
        v1::WorkerHeartbeatReply reply;
        post("Heartbeat", [&](grpc::ClientContext* c) { return m_stub->Heartbeat(c, req, &reply); });
        if (reply.cancel_requested()) m_cancel = true;
    }

    void finish(v1::WorkerFinishRequest::Outcome outcome, v1::WorkerFinishRequest req = {}) {
        *req.mutable_job() = ref();
        req.set_outcome(outcome);
        if (outcome == v1::WorkerFinishRequest::SUCCEEDED) {
            req.set_final_progress(m_last_progress.SerializeAsString());
            // This build ran the job: the result's provenance names it, not the daemon's.
            req.set_engine_version(shearjam::engineVersion());
            req.set_git_revision(shearjam::gitRevision());
        }
        v1::WorkerAck ack;
        post("FinishJob", [&](grpc::ClientContext* c) { return m_stub->FinishJob(c, req, &ack); });
    }

    // The gRPC side of a run (run_driver.h): each report is one Workers call, made after the
    // previous one's reply, so the daemon's writer commits them in run order.
    class GrpcSink final : public shearjam::RunSink {
    public:
        explicit GrpcSink(Worker& w) : m_w(w) {}
        bool stopRequested() override { return g_stop.load(std::memory_order_relaxed) || m_w.m_cancel; }
        void progress(const dem::Progress& p) override { m_w.heartbeat(p, false); }
        void preparedState(double phi, const dem::WorldState& st, const dem::CompressionIncrement& at) override {
            v1::WorkerStateRequest req;
            *req.mutable_job() = m_w.ref();
            req.set_phi(phi);
            req.set_state(dem::encodeState(st));
            req.set_pressure(at.pressure);
            req.set_z(at.z);
            shearjam::toProto(at.relaxation, &req);
            v1::WorkerAck ack;
            m_w.post("PostState", [&](grpc::ClientContext* c) { return m_w.m_stub->PostState(c, req, &ack); });
        }
        void checkpoint(const std::string& data, uint64_t next_seq) override {
            v1::WorkerCheckpointRequest req;
            *req.mutable_job() = m_w.ref();
            req.set_data(data);
            req.set_next_seq(next_seq);
            v1::WorkerAck ack;
            m_w.post("PostCheckpoint", [&](grpc::ClientContext* c) { return m_w.m_stub->PostCheckpoint(c, req, &ack); });
        }
        void samples(const std::vector<dem::LoopSample>& batch, const std::vector<dem::CycleModuli>& cycles) override {
            v1::WorkerSamplesRequest req;
            *req.mutable_job() = m_w.ref();
            for (const auto& s : batch) shearjam::toProto(s, req.add_samples());
            for (const auto& m : cycles) shearjam::toProto(m, req.add_cycles());
            v1::WorkerAck ack;
            m_w.post("PostSamples", [&](grpc::ClientContext* c) { return m_w.m_stub->PostSamples(c, req, &ack); });
        }
        void preparationFinished() override {
            m_w.finish(v1::WorkerFinishRequest::SUCCEEDED);
            spdlog::info("job {}: preparation finished", m_w.m_job);
        }
        void oscillationFinished(const dem::OscillationRun& run) override {
            // The end-of-run checkpoint carries the final world and the complete result (codec
            // bytes: the daemon writes exactly the doubles computed here).
            v1::WorkerFinishRequest req;
            req.set_final_checkpoint(dem::encodeCheckpoint(run.checkpoint()));
            const dem::Measurements fm = run.world().measure();
            req.set_final_pressure(fm.pressure);
            req.set_final_z(fm.z);
            m_w.finish(v1::WorkerFinishRequest::SUCCEEDED, req);
            spdlog::info("job {}: oscillation finished, G' = {:.6g}, G'' = {:.6g}", m_w.m_job, run.result().storage_modulus,
                         run.result().loss_modulus);
        }
        void stopped() override {
            if (m_w.m_cancel) {
                m_w.finish(v1::WorkerFinishRequest::CANCELLED);
                spdlog::info("job {}: cancelled", m_w.m_job);
            } else {
                m_w.finish(v1::WorkerFinishRequest::RELEASED);
                spdlog::info("job {}: checkpointed and released", m_w.m_job);
            }
        }

    private:
        Worker& m_w;
    };

    void runJob(const v1::WorkerLeaseReply& lease) {
        m_job = lease.job_id();
        m_cancel = false;
        m_last_progress.Clear();
        m_heartbeat_interval = std::chrono::milliseconds(std::max<int64_t>(500, lease.heartbeat_interval_ms()));
        m_last_heartbeat = std::chrono::steady_clock::now();
        spdlog::info("job {}: leased (attempt {}){}", m_job, lease.attempt(), lease.checkpoint().empty() ? "" : ", resuming from its checkpoint");
        try {
            v1::JobSpec spec;
            if (!spec.ParseFromString(lease.spec())) throw std::runtime_error("job spec does not parse");
            shearjam::RunResume resume;
            resume.job_id = m_job;
            resume.checkpoint = lease.checkpoint();
            if (spec.has_oscillation() && lease.checkpoint().empty()) resume.source = dem::decodeState(lease.source_state());
            resume.threads = m_threads;
            resume.checkpoint_every_cycles = lease.checkpoint_every_cycles();
            resume.sample_batch = lease.sample_batch() > 0 ? static_cast<std::size_t>(lease.sample_batch()) : 256;
            GrpcSink sink(*this);
            shearjam::runJob(spec, resume, sink);
        } catch (const LeaseLost& e) {
            spdlog::warn("job {}: lease lost, dropping it: {}", m_job, e.what());
        } catch (const std::exception& e) {
            failJob(shearjam::runFailure(e));
        }
        m_job = 0;
    }

    void failJob(const std::string& msg) {
        spdlog::error("job {}: failed: {}", m_job, msg);
        try {
            v1::WorkerFinishRequest req;
            req.set_error(msg);
            finish(v1::WorkerFinishRequest::FAILED, req);
        } catch (const std::exception& e) {
            spdlog::error("job {}: cannot report the failure ({}); its lease will expire", m_job, e.what());
        }
    }

    std::unique_ptr<v1::Workers::Stub> m_stub;
    std::string m_token, m_owner;
    int m_threads;
    uint64_t m_job = 0;
    bool m_cancel = false;
    std::chrono::milliseconds m_heartbeat_interval{5000};
    std::chrono::steady_clock::time_point m_last_heartbeat;
    v1::Progress m_last_progress;  // the protocol's latest report for the current job
};

std::string readFile(const std::string& path) {
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot read token file '" + path + "'");
    std::stringstream ss;
    ss << in.rdbuf();
    std::string t = ss.str();
    auto b = t.find_first_not_of(" \t\r\n");
    auto e = t.find_last_not_of(" \t\r\n");
    if (b == std::string::npos) throw std::runtime_error("token file '" + path + "' is empty");
    return t.substr(b, e - b + 1);
}

}  // namespace

int main(int argc, char** argv) {
    std::string server, token_file, tls_ca, owner, log_level = "info";
    int threads = 1, idle_s = 30;
    CLI::App app{"shearjam-worker: leases jobs from shearjamd (shearjam.v1.Workers), runs them, posts the results back"};
    app.add_option("--server", server, "host:port of shearjamd")->required();
    app.add_option("--token-file", token_file, "file holding the daemon's bearer token (sent as authorization: Bearer)");
    app.add_option("--tls-ca", tls_ca, "PEM CA of the daemon's certificate: connect with TLS")->check(CLI::ExistingFile);
    app.add_option("--threads", threads, "engine threads per job (results do not depend on it)")
        ->capture_default_str()->check(CLI::Range(1, 1024));
    app.add_option("--idle-exit-s", idle_s, "exit after this long without a runnable job")
        ->capture_default_str()->check(CLI::Range(0, 86400));
    app.add_option("--owner", owner, "lease owner (default slurm/<SLURM_JOB_ID>_<SLURM_ARRAY_TASK_ID> or slurm/<host>/<pid>)");
    app.add_option("--log-level", log_level, "trace, debug, info, warn, error")->capture_default_str();
    app.set_version_flag("--version", shearjam::versionLine("shearjam-worker"));
    CLI11_PARSE(app, argc, argv);
    spdlog::set_level(spdlog::level::from_str(log_level));

    struct sigaction sa {};
    sa.sa_handler = onSignal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGUSR1, &sa, nullptr);
    sigaction(SIGTERM, &sa, nullptr);
    sigaction(SIGINT, &sa, nullptr);

    std::string token;
    try {
        if (!token_file.empty()) token = readFile(token_file);
    } catch (const std::exception& e) {
        spdlog::critical("{}", e.what());
        return 2;
    }
    if (owner.empty()) {
        const char* jid = std::getenv("SLURM_ARRAY_JOB_ID");
        const char* task = std::getenv("SLURM_ARRAY_TASK_ID");
        const char* plain = std::getenv("SLURM_JOB_ID");
        char host[256] = {0};
        ::gethostname(host, sizeof host - 1);
        if (jid && task)
            owner = std::string("slurm/") + jid + "_" + task;
        else if (plain)
            owner = std::string("slurm/") + plain;
        else
            owner = std::string("slurm/") + host + "/" + std::to_string(::getpid());
    }
    std::shared_ptr<grpc::ChannelCredentials> creds = grpc::InsecureChannelCredentials();
    if (!tls_ca.empty()) {
        grpc::SslCredentialsOptions o;
        try {
            o.pem_root_certs = readFile(tls_ca);
        } catch (const std::exception& e) {
            spdlog::critical("{}", e.what());
            return 2;
        }
        creds = grpc::SslCredentials(o);
    }
    grpc::ChannelArguments args;
    args.SetMaxReceiveMessageSize(1 << 30);
    args.SetMaxSendMessageSize(1 << 30);
    auto channel = grpc::CreateCustomChannel(server, creds, args);
    spdlog::info("shearjam-worker {} -> {} ({} thread(s))", owner, server, threads);
    Worker w(channel, token, owner, threads);
    return w.loop(idle_s);
}
