// The same flow once over a real TCP port on 127.0.0.1 (a free one picked by the kernel), plus
// the standard health service.
#include <grpcpp/generic/generic_stub.h>

#include <future>

#include "server_fixture.h"

using namespace shearjam;
using namespace shearjam::test;

namespace {

// grpc.health.v1.Health/Check with an empty service name, encoded by hand: the request is the
// empty message, the response's field 1 is the status (1 = SERVING, 2 = NOT_SERVING).
int healthStatus(const std::shared_ptr<grpc::Channel>& channel) {
    grpc::GenericStub generic(channel);
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    grpc::ByteBuffer request, response;
    grpc::Slice empty("", 0);
    request = grpc::ByteBuffer(&empty, 1);
    std::promise<grpc::Status> done;
    generic.UnaryCall(&ctx, "/grpc.health.v1.Health/Check", grpc::StubOptions(), &request, &response,
                      [&](grpc::Status s) { done.set_value(s); });
    auto st = done.get_future().get();
    if (!st.ok()) return -st.error_code();
    std::vector<grpc::Slice> slices;
    response.Dump(&slices);
    std::string bytes;
    for (auto& s : slices) bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
    if (bytes.size() == 2 && bytes[0] == 0x08) return bytes[1];
    return 0;  // field absent: UNKNOWN
}

// grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo with list_services (field 7, an
// empty string): the response lists the registered services by name.
std::string reflectionListServices(const std::shared_ptr<grpc::Channel>& channel) {
    grpc::GenericStub generic(channel);
    grpc::CompletionQueue cq;
    grpc::ClientContext ctx;
    ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
    auto call = generic.PrepareCall(&ctx, "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo", &cq);
    void* tag = nullptr;
    bool ok = false;
    auto step = [&](void* t) {
        EXPECT_TRUE(cq.Next(&tag, &ok));
        EXPECT_EQ(tag, t);
        return ok;
    };
    call->StartCall(reinterpret_cast<void*>(1));
    if (!step(reinterpret_cast<void*>(1))) return "";
    const char req[] = {0x3a, 0x00};
    grpc::Slice slice(req, sizeof req);
    grpc::ByteBuffer request(&slice, 1);
    call->Write(request, reinterpret_cast<void*>(2));
    step(reinterpret_cast<void*>(2));
    grpc::ByteBuffer response;
    call->Read(&response, reinterpret_cast<void*>(3));
    std::string bytes;
    if (step(reinterpret_cast<void*>(3))) {
        std::vector<grpc::Slice> slices;
        response.Dump(&slices);
        for (auto& s : slices) bytes.append(reinterpret_cast<const char*>(s.begin()), s.size());
    }
    call->WritesDone(reinterpret_cast<void*>(4));
    step(reinterpret_cast<void*>(4));
    grpc::Status status;
    call->Finish(&status, reinterpret_cast<void*>(5));
    step(reinterpret_cast<void*>(5));
    cq.Shutdown();
    while (cq.Next(&tag, &ok)) {
    }
    return bytes;
}

}  // namespace

TEST(Tcp, SubmitRunStreamAndQueryOverALoopbackPort) {
    TempDir dir;
    auto options = testOptions(dir.file("tcp.db"));
    options.listen = "127.0.0.1:0";
    Daemon d(options);
    d.start();
    ASSERT_GT(d.server().port(), 0);
    auto channel = grpc::CreateChannel("127.0.0.1:" + std::to_string(d.server().port()), grpc::InsecureChannelCredentials());
    auto stub = v1::ShearJam::NewStub(channel);
    EXPECT_EQ(healthStatus(channel), 1);
    EXPECT_NE(reflectionListServices(channel).find("shearjam.v1.ShearJam"), std::string::npos);

    grpc::ClientContext ictx;
    v1::GetServerInfoResponse info;
    ASSERT_TRUE(stub->GetServerInfo(&ictx, {}, &info).ok());
    EXPECT_FALSE(info.engine_version().empty());

    v1::JobSpec prep;
    *prep.mutable_preparation() = smallPreparation({0.80});
    auto p = waitTerminal(*stub, submitOk(*stub, prep).id());
    ASSERT_EQ(p.state(), v1::JOB_STATE_SUCCEEDED) << p.error();
    v1::JobSpec osc;
    *osc.mutable_oscillation() = smallOscillation(p.id(), 0.80, 2, 2, 0.1, 0.0, 16);
    auto job = submitOk(*stub, osc);
    auto live = streamLoop(*stub, job.id(), 0, false);
    job = waitTerminal(*stub, job.id());
    ASSERT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.error();
    EXPECT_EQ(live.size(), 4u * 16u);
    expectSameSamples(live, streamLoop(*stub, job.id(), 0, true));
    auto r = resultOf(*stub, job.id());
    EXPECT_TRUE(std::isfinite(r.storage_modulus()));
    EXPECT_EQ(r.cycles_size(), 4);

    // A deadline the server cannot meet is honoured.
    grpc::ClientContext short_ctx;
    short_ctx.set_deadline(std::chrono::system_clock::now() + std::chrono::milliseconds(100));
    v1::WatchJobRequest w;
    w.set_job_id(job.id());
    v1::Job pending_spec_job;
    {
        v1::JobSpec long_osc;
        *long_osc.mutable_oscillation() = smallOscillation(p.id(), 0.80, 500, 1, 0.1, 0.0, 1);
        pending_spec_job = submitOk(*stub, long_osc);
    }
    w.set_job_id(pending_spec_job.id());
    auto reader = stub->WatchJob(&short_ctx, w);
    v1::JobEvent ev;
    while (reader->Read(&ev)) {
    }
    EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
    d.stop();  // stops the long job (checkpointed, requeued) quickly
}
