// Provenance of every result and export (issue 13 item 6; docs/CLIENTS.md, "Provenance"): a
// finished point's row names its seed, the engine and build that ran it, the spec hash its job was
// deduplicated by and the canonical spec that parses back to the submitted one; the LAMMPS exports
// carry them in their comments; a row stored before provenance was recorded keeps its own job's
// hash and engine version and says "unknown" for the git revision.
#include <google/protobuf/util/json_util.h>
#include <google/protobuf/util/message_differencer.h>

#include "convert.h"
#include "dem/codec.h"
#include "server_fixture.h"
#include "shearjam_version.h"
#include "store.h"

using namespace shearjam;
using namespace shearjam::test;

namespace {

struct ProvenanceTest : DaemonTest {};

constexpr uint64_t kSeed = 7;  // not the default, so that a seed taken from elsewhere shows

struct Finished {
    v1::Job preparation, oscillation;
};

Finished runPoint(v1::ShearJam::Stub& stub) {
    v1::JobSpec prep;
    *prep.mutable_preparation() = smallPreparation({0.80}, kSeed);
    Finished f;
    f.preparation = submitOk(stub, prep);
    v1::JobSpec osc;
    *osc.mutable_oscillation() = smallOscillation(f.preparation.id(), 0.80, 1, 1, 0.1, 0.0, 0);
    f.oscillation = waitTerminal(stub, submitOk(stub, osc).id());
    f.preparation = getJob(stub, f.preparation.id());
    return f;
}

v1::JobSpec parseSpec(const std::string& json) {
    v1::JobSpec spec;
    const auto st = google::protobuf::util::JsonStringToMessage(json, &spec);
    EXPECT_TRUE(st.ok()) << st.ToString() << "\n" << json;
    return spec;
}

// The canonical spec parses back to the job's spec, byte for byte, and hashes to its key.
void expectSpecOf(const v1::Provenance& p, const v1::Job& job) {
    const v1::JobSpec back = parseSpec(p.canonical_spec());
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(back, job.spec()))
        << back.ShortDebugString() << "\n vs " << job.spec().ShortDebugString();
    EXPECT_EQ(canonicalBytes(back), canonicalBytes(job.spec()));
    EXPECT_EQ(specHash(canonicalBytes(back)), job.spec_hash());
}

v1::GetStateResponse exportState(v1::ShearJam::Stub& stub, uint64_t job_final, v1::StateFormat format) {
    grpc::ClientContext ctx;
    v1::GetStateRequest req;
    req.mutable_state()->set_job_final(job_final);
    req.set_format(format);
    v1::GetStateResponse resp;
    EXPECT_TRUE(stub.GetState(&ctx, req, &resp).ok());
    return resp;
}

}  // namespace

TEST_F(ProvenanceTest, FinishedPointCarriesSeedEngineBuildSpecHashAndCanonicalSpec) {
    const Finished f = runPoint(stub());
    ASSERT_EQ(f.oscillation.state(), v1::JOB_STATE_SUCCEEDED) << f.oscillation.error();

    const v1::ResultRow row = resultOf(stub(), f.oscillation.id());
    ASSERT_TRUE(row.has_provenance());
    const v1::Provenance& p = row.provenance();
    EXPECT_TRUE(p.recorded());
    EXPECT_EQ(p.job_id(), f.oscillation.id());
    EXPECT_EQ(p.seed(), kSeed);
    EXPECT_EQ(row.seed(), kSeed);
    EXPECT_EQ(p.engine_version(), engineVersion());
    EXPECT_EQ(p.git_revision(), gitRevision());
    EXPECT_EQ(p.spec_hash(), f.oscillation.spec_hash());  // the deduplication key's
    expectSpecOf(p, f.oscillation);

    // The job says the same (shearjam show prints it); so does its preparation, for its own spec.
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(f.oscillation.provenance(), p));
    const v1::Provenance& pp = f.preparation.provenance();
    EXPECT_TRUE(pp.recorded());
    EXPECT_EQ(pp.seed(), kSeed);
    EXPECT_EQ(pp.spec_hash(), f.preparation.spec_hash());
    expectSpecOf(pp, f.preparation);
}

TEST_F(ProvenanceTest, LammpsExportsCarryTheProvenanceInTheirComments) {
    const Finished f = runPoint(stub());
    ASSERT_EQ(f.oscillation.state(), v1::JOB_STATE_SUCCEEDED) << f.oscillation.error();
    const v1::Provenance& p = f.oscillation.provenance();
    const std::string line = "shearjam job " + std::to_string(f.oscillation.id()) + ": spec_hash " + p.spec_hash() +
                             ", engine " + p.engine_version() + ", git " + p.git_revision() + ", seed " +
                             std::to_string(kSeed);

    const auto data = exportState(stub(), f.oscillation.id(), v1::STATE_FORMAT_LAMMPS_DATA);
    EXPECT_TRUE(google::protobuf::util::MessageDifferencer::Equals(data.info().provenance(), p));
    const std::string& text = data.lammps_data();
    EXPECT_NE(text.find("\n# " + line), std::string::npos) << text.substr(0, 600);
    // The spec, cut into comment lines LAMMPS can read (codec.h): joined again, it parses back.
    const std::size_t at = text.find("\n# spec ");
    ASSERT_NE(at, std::string::npos) << text.substr(0, 600);
    std::string json;
    std::size_t pos = at + std::string("\n# spec ").size();
    for (;;) {
        const std::size_t end = text.find('\n', pos);
        json += text.substr(pos, end - pos);
        if (text.compare(end + 1, 3, "#+ ") != 0) break;
        pos = end + 4;
    }
    EXPECT_EQ(json, p.canonical_spec());
    // Every header line up to the first blank one fits LAMMPS's 256-byte header buffer.
    for (std::size_t k = 0, e = text.find('\n'); e != std::string::npos && e > k; k = e + 1, e = text.find('\n', k))
        EXPECT_LE(e - k, dem::kLammpsCommentWidth + 3) << "too long for LAMMPS: " << text.substr(k, 80);

    // The commented file still imports.
    grpc::ClientContext ctx;
    v1::ImportStateRequest imp;
    imp.set_lammps_data(text);
    v1::ImportStateResponse ir;
    ASSERT_TRUE(stub().ImportState(&ctx, imp, &ir).ok());
    EXPECT_FALSE(ir.info().has_provenance());  // an import has no job

    const auto dump = exportState(stub(), f.oscillation.id(), v1::STATE_FORMAT_LAMMPS_DUMP);
    EXPECT_NE(dump.lammps_dump().find("ITEM: TIMESTEP\n"), std::string::npos);
    EXPECT_NE(dump.lammps_dump().find("ITEM: NUMBER OF ATOMS # " + line), std::string::npos) << dump.lammps_dump().substr(0, 400);
}

TEST(ProvenanceOldRows, ARowStoredBeforeProvenanceKeepsItsOwnJobsEngineAndSaysUnknownRevision) {
    TempDir dir;
    const std::string db = dir.file("old.db");
    Finished f;
    {
        Daemon a(testOptions(db));
        a.start();
        f = runPoint(a.stub());
        ASSERT_EQ(f.oscillation.state(), v1::JOB_STATE_SUCCEEDED) << f.oscillation.error();
        a.stop();
    }
    {
        // What a database written by an older binary holds: no provenance rows, and jobs keyed
        // by that binary's engine version.
        Store s(db);
        s.write([&](Connection& c) {
             c.exec("DELETE FROM provenance");
             c.prepare("UPDATE jobs SET engine_version = '0.1.9' WHERE id = ?")->bind(1, f.oscillation.id()).exec();
         }).get();
    }
    Daemon b(testOptions(db));
    b.start();
    const v1::ResultRow row = resultOf(b.stub(), f.oscillation.id());
    const v1::Provenance& p = row.provenance();
    EXPECT_FALSE(p.recorded());
    EXPECT_EQ(p.engine_version(), "0.1.9");  // the job's own, not this daemon's
    EXPECT_EQ(p.git_revision(), "unknown");  // never the reading daemon's
    EXPECT_EQ(p.seed(), kSeed);
    EXPECT_EQ(p.spec_hash(), f.oscillation.spec_hash());
    expectSpecOf(p, f.oscillation);
    // A state's provenance finds the seed in its preparation's spec.
    const auto data = exportState(b.stub(), f.oscillation.id(), v1::STATE_FORMAT_LAMMPS_DATA);
    EXPECT_EQ(data.info().provenance().seed(), kSeed);
    EXPECT_NE(data.lammps_data().find("git unknown, seed 7 (not recorded at the job's end)"), std::string::npos)
        << data.lammps_data().substr(0, 400);
}
