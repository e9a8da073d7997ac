#include "server_fixture.h"

#include <google/protobuf/util/message_differencer.h>
#include <spdlog/spdlog.h>

#include <thread>

namespace shearjam::test {

ServerOptions testOptions(const std::string& db) {
    ServerOptions o;
    o.listen = "";
    o.db = db;
    o.workers = 2;
    o.threads_per_job = 1;
    o.checkpoint_every_cycles = 1;
    return o;
}

Daemon::Daemon(ServerOptions options) : m_options(std::move(options)) { spdlog::set_level(spdlog::level::warn); }

Daemon::~Daemon() { stop(); }

void Daemon::start() {
    m_server = std::make_unique<Server>(m_options);
    m_server->start();
    m_stub = v1::ShearJam::NewStub(m_server->inProcessChannel());
}

void Daemon::stop() {
    m_stub.reset();
    if (m_server) m_server->stop();
    m_server.reset();
}

v1::PreparationSpec smallPreparation(std::vector<double> phi_targets, uint64_t seed) {
    v1::PreparationSpec p;
    p.set_n(64);
    p.set_seed(seed);
    p.set_phi_initial(0.75);
    p.set_dphi(5e-3);
    for (double phi : phi_targets) p.add_phi_targets(phi);
    return p;
}

v1::OscillationSpec smallOscillation(uint64_t preparation_job, double phi, int cycles_initial, int cycles_probe,
                                     double gamma0_initial, double theta, int samples_per_cycle) {
    v1::OscillationSpec o;
    o.mutable_preparation()->set_job_id(preparation_job);
    o.mutable_preparation()->set_phi(phi);
    o.set_gamma0_initial(gamma0_initial);
    o.set_gamma0_probe(1e-3);
    o.set_omega(0.1);
    o.set_theta(theta);
    o.set_cycles_initial(cycles_initial);
    o.set_cycles_probe(cycles_probe);
    o.set_samples_per_cycle(samples_per_cycle);
    return o;
}

v1::OscillationParams quickOscillationParams() {
    v1::OscillationParams o;
    o.set_omega(0.1);
    o.set_gamma0_probe(1e-3);
    o.set_cycles_initial(1);
    o.set_cycles_probe(2);
    o.set_samples_per_cycle(0);
    return o;
}

grpc::Status submit(v1::ShearJam::Stub& stub, const v1::JobSpec& spec, v1::SubmitJobResponse* out, bool force_rerun,
                    int priority) {
    v1::SubmitJobRequest req;
    *req.mutable_spec() = spec;
    req.set_force_rerun(force_rerun);
    req.set_priority(priority);
    return callWithDeadline(stub, &v1::ShearJam::Stub::SubmitJob, req, out);
}

v1::Job submitOk(v1::ShearJam::Stub& stub, const v1::JobSpec& spec, bool force_rerun) {
    v1::SubmitJobResponse r;
    auto st = submit(stub, spec, &r, force_rerun);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return r.job();
}

v1::Job getJob(v1::ShearJam::Stub& stub, uint64_t id) {
    grpc::ClientContext ctx;
    v1::GetJobRequest req;
    req.set_job_id(id);
    v1::Job j;
    auto st = stub.GetJob(&ctx, req, &j);
    EXPECT_TRUE(st.ok()) << st.error_message();
    return j;
}

v1::Job waitTerminal(v1::ShearJam::Stub& stub, uint64_t id, std::chrono::seconds timeout) {
    return waitUntil(
        stub, id,
        [](const v1::Job& j) {
            return j.state() == v1::JOB_STATE_SUCCEEDED || j.state() == v1::JOB_STATE_FAILED ||
                   j.state() == v1::JOB_STATE_CANCELLED;
        },
        timeout);
}

std::vector<v1::LoopSample> streamLoop(v1::ShearJam::Stub& stub, uint64_t job, uint64_t from_seq, bool replay_only,
                                       grpc::Status* status) {
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(120));
    v1::StreamLoopRequest req;
    req.set_job_id(job);
    req.set_from_seq(from_seq);
    req.set_replay_only(replay_only);
    auto reader = stub.StreamLoop(&ctx, req);
    std::vector<v1::LoopSample> out;
    v1::LoopSample s;
    while (reader->Read(&s)) out.push_back(s);
    auto st = reader->Finish();
    if (status)
        *status = st;
    else
        EXPECT_TRUE(st.ok()) << st.error_message();
    return out;
}

v1::ResultRow resultOf(v1::ShearJam::Stub& stub, uint64_t job) {
    grpc::ClientContext ctx;
    v1::QueryResultsRequest req;
    req.set_include_cycles(true);
    req.set_page_size(10000);
    v1::QueryResultsResponse resp;
    auto st = stub.QueryResults(&ctx, req, &resp);
    EXPECT_TRUE(st.ok()) << st.error_message();
    for (const auto& r : resp.rows())
        if (r.job_id() == job) return r;
    ADD_FAILURE() << "no result for job " << job;
    return {};
}

std::size_t jobCount(v1::ShearJam::Stub& stub) {
    grpc::ClientContext ctx;
    v1::ListJobsRequest req;
    req.set_page_size(1000);
    v1::ListJobsResponse resp;
    EXPECT_TRUE(stub.ListJobs(&ctx, req, &resp).ok());
    return static_cast<std::size_t>(resp.jobs_size());
}

std::string fieldDifferences(const google::protobuf::Message& a, const google::protobuf::Message& b,
                             std::initializer_list<const char*> names) {
    std::vector<const google::protobuf::FieldDescriptor*> fields;
    for (const char* name : names) {
        const auto* f = a.GetDescriptor()->FindFieldByName(name);
        if (!f) return std::string(a.GetDescriptor()->full_name()) + " has no field " + name;
        fields.push_back(f);
    }
    std::string diff;
    bool same = false;
    {  // the report is complete once the differencer (its writer) is gone
        google::protobuf::util::MessageDifferencer d;
        d.set_float_comparison(google::protobuf::util::MessageDifferencer::EXACT);
        d.ReportDifferencesToString(&diff);
        same = d.CompareWithFields(a, b, fields, fields);
    }
    if (same) return "";
    return diff.empty() ? std::string("they differ") : diff;
}

void expectSameResult(const v1::ResultRow& a, const v1::ResultRow& b) {
    EXPECT_EQ(fieldDifferences(a, b, {"storage_modulus", "loss_modulus", "viscosity", "stress_anisotropy", "fabric_anisotropy",
                                      "z", "z_nonrattler", "pressure", "shear_stress", "steps", "dt"}),
              "");
    ASSERT_EQ(a.cycles_size(), b.cycles_size());
    for (int k = 0; k < a.cycles_size(); ++k)
        EXPECT_EQ(fieldDifferences(a.cycles(k), b.cycles(k), {"storage_modulus", "loss_modulus", "viscosity"}), "")
            << "cycle " << k;
}

void expectSameSamples(const std::vector<v1::LoopSample>& a, const std::vector<v1::LoopSample>& b) {
    ASSERT_EQ(a.size(), b.size());
    for (std::size_t k = 0; k < a.size(); ++k)
        ASSERT_EQ(fieldDifferences(a[k], b[k], {"seq", "cycle", "t", "gamma", "shear_stress", "pressure"}), "") << k;
}

}  // namespace shearjam::test
