// An in-process shearjamd on a temporary database, and small, fast job specs for the tests.
#pragma once

#include <gtest/gtest.h>
#include <grpcpp/grpcpp.h>

#include <chrono>
#include <initializer_list>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "server.h"
#include "shearjam/v1/shearjam.grpc.pb.h"
#include "temp_dir.h"

namespace shearjam::test {

namespace v1 = ::shearjam::v1;

class Daemon {
public:
    explicit Daemon(ServerOptions options);
    ~Daemon();
    void start();
    void stop();
    Server& server() { return *m_server; }
    v1::ShearJam::Stub& stub() { return *m_stub; }
    ServerOptions& options() { return m_options; }

private:
    ServerOptions m_options;
    std::unique_ptr<Server> m_server;
    std::unique_ptr<v1::ShearJam::Stub> m_stub;
};

// Default options of the tests: in-process only, 2 workers, checkpoint every cycle.
ServerOptions testOptions(const std::string& db);

// A test with a started daemon of testOptions() on its own temporary database.
struct DaemonTest : ::testing::Test {
    TempDir dir;
    Daemon daemon{testOptions(dir.file("jobs.db"))};
    void SetUp() override { daemon.start(); }
    v1::ShearJam::Stub& stub() { return daemon.stub(); }
};

// N = 64 disks, compressed from 0.75 by dphi = 5e-3 to the targets.
v1::PreparationSpec smallPreparation(std::vector<double> phi_targets, uint64_t seed = 1);
// omega = 0.1 (1257 steps per cycle at dt = 0.05), gamma0_F = 1e-3.
v1::OscillationSpec smallOscillation(uint64_t preparation_job, double phi, int cycles_initial = 2, int cycles_probe = 2,
                                     double gamma0_initial = 0.1, double theta = 0.0, int samples_per_cycle = 32);
// The oscillation of the sweep and bisection tests: omega = 0.1, gamma0_F = 1e-3, one initial and
// two probe cycles, no loop samples.
v1::OscillationParams quickOscillationParams();

// A unary call that gives up after 30 s, so that a daemon that never answers fails the test
// instead of hanging it.
template <class Req, class Resp>
grpc::Status callWithDeadline(v1::ShearJam::Stub& stub,
                              grpc::Status (v1::ShearJam::Stub::*rpc)(grpc::ClientContext*, const Req&, Resp*),
                              const Req& req, Resp* out) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(30));
    return (stub.*rpc)(&ctx, req, out);
}

grpc::Status submit(v1::ShearJam::Stub& stub, const v1::JobSpec& spec, v1::SubmitJobResponse* out,
                    bool force_rerun = false, int priority = 0);
v1::Job submitOk(v1::ShearJam::Stub& stub, const v1::JobSpec& spec, bool force_rerun = false);
v1::Job getJob(v1::ShearJam::Stub& stub, uint64_t id);
// Polls until the job is in a terminal state (or the timeout passes; the test then fails).
v1::Job waitTerminal(v1::ShearJam::Stub& stub, uint64_t id, std::chrono::seconds timeout = std::chrono::seconds(90));
// Polls until pred(job) holds.
template <class P>
v1::Job waitUntil(v1::ShearJam::Stub& stub, uint64_t id, P pred, std::chrono::seconds timeout = std::chrono::seconds(90)) {
    auto deadline = std::chrono::steady_clock::now() + timeout;
    v1::Job j;
    while (std::chrono::steady_clock::now() < deadline) {
        j = getJob(stub, id);
        if (pred(j)) return j;
        std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ADD_FAILURE() << "timeout waiting on job " << id << ": " << j.ShortDebugString();
    return j;
}

std::vector<v1::LoopSample> streamLoop(v1::ShearJam::Stub& stub, uint64_t job, uint64_t from_seq, bool replay_only,
                                       grpc::Status* status = nullptr);
v1::ResultRow resultOf(v1::ShearJam::Stub& stub, uint64_t job);
std::size_t jobCount(v1::ShearJam::Stub& stub);

// How the named fields of two messages of one type differ; "" when each is equal (doubles bit for
// bit, as ==), a message when a name is not a field.
std::string fieldDifferences(const google::protobuf::Message& a, const google::protobuf::Message& b,
                             std::initializer_list<const char*> names);
// Field-by-field, bit-for-bit equality of results (== on doubles).
void expectSameResult(const v1::ResultRow& a, const v1::ResultRow& b);
void expectSameSamples(const std::vector<v1::LoopSample>& a, const std::vector<v1::LoopSample>& b);

}  // namespace shearjam::test
