// The daemon through its gRPC API on an in-process channel: submit -> run -> results, sweeps,
// streaming, cancellation, deduplication and bad input.
#include <cmath>
#include <thread>

#include "server_fixture.h"

using namespace shearjam;
using namespace shearjam::test;

namespace {

struct ServiceTest : DaemonTest {
    // A finished preparation at the given targets.
    v1::Job prepared(std::vector<double> targets) {
        v1::JobSpec spec;
        *spec.mutable_preparation() = smallPreparation(targets);
        auto job = submitOk(stub(), spec);
        job = waitTerminal(stub(), job.id());
        EXPECT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.error();
        return job;
    }
};

}  // namespace

// The comparison behind expectSameResult and expectSameSamples: one ulp is a difference, fields
// it is not asked about are not, and a misspelt field name fails rather than passes.
TEST(Fixture, FieldDifferencesSeeOneUlpInTheNamedFieldsOnly) {
    v1::ResultRow a;
    a.set_job_id(1);
    a.set_storage_modulus(0.25);
    v1::ResultRow b = a;
    b.set_job_id(2);
    EXPECT_EQ(fieldDifferences(a, b, {"storage_modulus"}), "");
    b.set_storage_modulus(std::nextafter(0.25, 1.0));
    EXPECT_NE(fieldDifferences(a, b, {"storage_modulus"}).find("storage_modulus"), std::string::npos);
    EXPECT_NE(fieldDifferences(a, a, {"storage_moduls"}), "");
}

TEST_F(ServiceTest, SubmitRunAndQueryResults) {
    auto prep = prepared({0.80});
    ASSERT_EQ(prep.prepared_size(), 1);
    EXPECT_EQ(prep.prepared(0).phi(), 0.80);
    EXPECT_EQ(prep.prepared(0).n(), 64u);
    // How it was relaxed (MODEL.md §7): the record of the increment that reached 0.80.
    const auto& relax = prep.prepared(0).relaxation();
    EXPECT_GT(relax.steps(), 0u);
    EXPECT_GE(relax.steps_total(), relax.steps_max());
    EXPECT_GE(relax.steps_max(), relax.steps());
    EXPECT_LT(relax.temperature(), prep.spec().preparation().temperature_threshold());
    EXPECT_LT(relax.force_residual(), prep.spec().preparation().force_balance_tolerance());
    {  // the same record in the state's info
        grpc::ClientContext c;
        v1::GetStateRequest gs;
        gs.mutable_state()->set_state_id(prep.prepared(0).state_id());
        v1::GetStateResponse st;
        ASSERT_TRUE(stub().GetState(&c, gs, &st).ok());
        ASSERT_TRUE(st.info().has_relaxation());
        EXPECT_EQ(st.info().relaxation().steps_total(), relax.steps_total());
        EXPECT_EQ(st.info().relaxation().force_residual(), relax.force_residual());
    }

    v1::JobSpec spec;
    *spec.mutable_oscillation() = smallOscillation(prep.id(), 0.80);
    auto job = submitOk(stub(), spec);
    EXPECT_EQ(job.kind(), v1::JOB_KIND_OSCILLATION);
    EXPECT_EQ(job.depends_on_size(), 1);  // the preparation, implicitly
    job = waitTerminal(stub(), job.id());
    ASSERT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.error();
    EXPECT_EQ(job.attempts(), 1);
    EXPECT_EQ(job.progress().fraction(), 1.0);
    EXPECT_EQ(job.samples_stored(), 4u * 32u);  // 2 + 2 cycles, 32 samples each
    EXPECT_NE(job.final_state_id(), 0u);

    auto r = resultOf(stub(), job.id());
    EXPECT_EQ(r.n(), 64u);
    EXPECT_EQ(r.phi(), 0.80);
    EXPECT_EQ(r.mu(), 1.0);
    EXPECT_EQ(r.omega(), 0.1);
    EXPECT_TRUE(std::isfinite(r.storage_modulus()));
    EXPECT_TRUE(std::isfinite(r.loss_modulus()));
    EXPECT_DOUBLE_EQ(r.viscosity(), r.loss_modulus() / r.omega());  // eta = G''/omega
    ASSERT_EQ(r.cycles_size(), 4);
    EXPECT_FALSE(r.cycles(1).probe());
    EXPECT_TRUE(r.cycles(2).probe());
    EXPECT_EQ(r.cycles(3).storage_modulus(), r.storage_modulus());  // the last probe cycle
    EXPECT_GT(r.z(), 0.0);

    // Range filters: outside phi -> nothing; inside -> the row.
    grpc::ClientContext ctx;
    v1::QueryResultsRequest q;
    q.mutable_phi()->set_min(0.81);
    v1::QueryResultsResponse resp;
    ASSERT_TRUE(stub().QueryResults(&ctx, q, &resp).ok());
    EXPECT_EQ(resp.rows_size(), 0);

    // The states: native round trip, LAMMPS data text, force chains.
    grpc::ClientContext c2;
    v1::GetStateRequest gs;
    gs.mutable_state()->set_job_final(job.id());
    gs.set_format(v1::STATE_FORMAT_LAMMPS_DATA);
    v1::GetStateResponse state;
    ASSERT_TRUE(stub().GetState(&c2, gs, &state).ok());
    EXPECT_NE(state.lammps_data().find("atoms"), std::string::npos);
    EXPECT_EQ(state.info().n(), 64u);

    grpc::ClientContext c3;
    v1::GetForceChainsRequest fc;
    fc.mutable_state()->mutable_prepared()->set_job_id(prep.id());
    fc.mutable_state()->mutable_prepared()->set_phi(0.80);
    v1::GetForceChainsResponse chains;
    ASSERT_TRUE(stub().GetForceChains(&c3, fc, &chains).ok());
    EXPECT_EQ(chains.x_size(), 64);
    EXPECT_EQ(chains.diameter_size(), 64);
    EXPECT_GT(chains.contacts_size(), 0);  // phi = 0.80 is dense enough to touch

    // Import the LAMMPS text back: a prepared state an oscillation can start from.
    grpc::ClientContext c4;
    v1::ImportStateRequest imp;
    imp.set_lammps_data(state.lammps_data());
    imp.set_name("round trip");
    v1::ImportStateResponse imported;
    auto st = stub().ImportState(&c4, imp, &imported);
    ASSERT_TRUE(st.ok()) << st.error_message();
    EXPECT_EQ(imported.info().n(), 64u);
    EXPECT_NEAR(imported.info().phi(), 0.80, 1e-9);
    v1::JobSpec from_import;
    *from_import.mutable_oscillation() = smallOscillation(0, 0, 1, 1);
    from_import.mutable_oscillation()->set_state_id(imported.info().state_id());
    auto j2 = waitTerminal(stub(), submitOk(stub(), from_import).id());
    EXPECT_EQ(j2.state(), v1::JOB_STATE_SUCCEEDED) << j2.error();
}

TEST_F(ServiceTest, SweepSharesOnePreparationAndYieldsAPhaseDiagram) {
    v1::JobSpec spec;
    auto* sw = spec.mutable_sweep();
    *sw->mutable_preparation() = smallPreparation({});
    for (double phi : {0.78, 0.80}) sw->add_phis(phi);
    for (double g : {0.05, 0.2}) sw->add_gamma0_initials(g);
    for (double t : {0.0, M_PI / 2}) sw->add_thetas(t);
    sw->mutable_oscillation()->set_omega(0.1);
    sw->mutable_oscillation()->set_gamma0_probe(1e-3);
    sw->mutable_oscillation()->set_cycles_initial(1);
    sw->mutable_oscillation()->set_cycles_probe(1);
    sw->mutable_oscillation()->set_samples_per_cycle(8);
    auto sweep = submitOk(stub(), spec);
    EXPECT_EQ(sweep.kind(), v1::JOB_KIND_SWEEP);
    ASSERT_EQ(sweep.children_size(), 1 + 8);

    grpc::ClientContext ctx;
    v1::ListJobsRequest lr;
    lr.set_parent_id(sweep.id());
    v1::ListJobsResponse children;
    ASSERT_TRUE(stub().ListJobs(&ctx, lr, &children).ok());
    ASSERT_EQ(children.jobs_size(), 9);
    int preparations = 0;
    uint64_t prep_id = 0;
    for (const auto& j : children.jobs())
        if (j.kind() == v1::JOB_KIND_PREPARATION) {
            ++preparations;
            prep_id = j.id();
            EXPECT_EQ(j.spec().preparation().phi_targets_size(), 2);
        }
    EXPECT_EQ(preparations, 1);
    for (const auto& j : children.jobs())
        if (j.kind() == v1::JOB_KIND_OSCILLATION) {
            ASSERT_EQ(j.depends_on_size(), 1);
            EXPECT_EQ(j.depends_on(0), prep_id);
            EXPECT_EQ(j.spec().oscillation().preparation().job_id(), prep_id);
            EXPECT_EQ(j.parent_id(), sweep.id());
        }

    sweep = waitTerminal(stub(), sweep.id());
    ASSERT_EQ(sweep.state(), v1::JOB_STATE_SUCCEEDED) << sweep.error();

    grpc::ClientContext c2;
    v1::GetPhaseDiagramRequest pd;
    pd.set_sweep_id(sweep.id());
    v1::GetPhaseDiagramResponse diagram;
    ASSERT_TRUE(stub().GetPhaseDiagram(&c2, pd, &diagram).ok());
    EXPECT_EQ(diagram.points_total(), 8u);
    EXPECT_EQ(diagram.points_finished(), 8u);
    EXPECT_EQ(diagram.labels_size(), 4);  // one per (phi, gamma0_I)
    for (const auto& l : diagram.labels()) EXPECT_FALSE(l.name().empty());
    EXPECT_EQ(diagram.dst_size(), 4);     // one per (phi, theta)

    grpc::ClientContext c3;
    v1::QueryResultsRequest q;
    q.set_sweep_id(sweep.id());
    q.mutable_theta()->set_max(0.0);
    v1::QueryResultsResponse rows;
    ASSERT_TRUE(stub().QueryResults(&c3, q, &rows).ok());
    EXPECT_EQ(rows.rows_size(), 4);

    // The same sweep again is deduplicated as a whole.
    v1::SubmitJobResponse again;
    ASSERT_TRUE(submit(stub(), spec, &again).ok());
    EXPECT_TRUE(again.deduplicated());
    EXPECT_EQ(again.job().id(), sweep.id());
    // gamma0_I = 0.2 at omega = 0.1 is a peak strain rate of 0.02, above the validated 1e-2: it runs,
    // with a warning that names the rate and the omega that would stay within the bound.
    ASSERT_EQ(again.warnings_size(), 1);
    EXPECT_NE(again.warnings(0).find("gamma0_I omega = 0.02 exceeds 0.01"), std::string::npos)
        << again.warnings(0);
    EXPECT_NE(again.warnings(0).find("lower omega to at most 0.05"), std::string::npos) << again.warnings(0);
}

TEST_F(ServiceTest, StreamReplaysStoredSamplesThenFollowsLiveWithoutGapOrDuplicate) {
    auto prep = prepared({0.80});
    v1::JobSpec spec;
    *spec.mutable_oscillation() = smallOscillation(prep.id(), 0.80, 20, 20, 0.1, 0.0, 16);
    spec.mutable_oscillation()->set_omega(0.05);  // 40 cycles of 2513 steps: long enough to join mid-run
    auto job = submitOk(stub(), spec);
    // One subscriber from the start, a second one joining mid-run from seq 50 (it replays 50..
    // from the database, then follows the ring), a third resuming from a seq not yet produced.
    std::vector<v1::LoopSample> live_all, live_late, live_ahead;
    std::thread first([&] { live_all = streamLoop(stub(), job.id(), 0, false); });
    auto mid = waitUntil(stub(), job.id(), [](const v1::Job& j) {
        return j.samples_stored() >= 100 || j.state() == v1::JOB_STATE_SUCCEEDED;
    });
    EXPECT_EQ(mid.state(), v1::JOB_STATE_RUNNING) << "the job ended before the late subscribers joined";
    std::thread second([&] { live_late = streamLoop(stub(), job.id(), 50, false); });
    std::thread third([&] { live_ahead = streamLoop(stub(), job.id(), 600, false); });
    first.join();
    second.join();
    third.join();
    job = waitTerminal(stub(), job.id());
    ASSERT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.error();

    auto stored = streamLoop(stub(), job.id(), 0, true);
    ASSERT_EQ(stored.size(), 40u * 16u);
    for (std::size_t k = 0; k < stored.size(); ++k) ASSERT_EQ(stored[k].seq(), k);
    expectSameSamples(live_all, stored);
    expectSameSamples(live_late, std::vector<v1::LoopSample>(stored.begin() + 50, stored.end()));
    expectSameSamples(live_ahead, std::vector<v1::LoopSample>(stored.begin() + 600, stored.end()));
    // Resuming from a sequence number after the end gives nothing, and ends.
    EXPECT_TRUE(streamLoop(stub(), job.id(), stored.size(), false).empty());
}

TEST_F(ServiceTest, CancelStopsARunningJob) {
    auto prep = prepared({0.80});
    v1::JobSpec spec;
    *spec.mutable_oscillation() = smallOscillation(prep.id(), 0.80, 2000, 1);  // minutes if not stopped
    auto job = submitOk(stub(), spec);
    waitUntil(stub(), job.id(), [](const v1::Job& j) { return j.state() == v1::JOB_STATE_RUNNING && j.samples_stored() > 0; });
    grpc::ClientContext ctx;
    v1::CancelJobRequest req;
    req.set_job_id(job.id());
    v1::Job after;
    ASSERT_TRUE(stub().CancelJob(&ctx, req, &after).ok());
    // CancelJob waits (up to 3 s) for the run to stop; on a loaded machine the run may take longer
    // to reach its next stop check, so the end is awaited rather than timed.
    if (after.state() != v1::JOB_STATE_CANCELLED) after = waitTerminal(stub(), job.id());
    EXPECT_EQ(after.state(), v1::JOB_STATE_CANCELLED) << after.error();
    // A stream of a cancelled job ends.
    auto samples = streamLoop(stub(), job.id(), 0, false);
    EXPECT_FALSE(samples.empty());
}

TEST_F(ServiceTest, IdenticalSubmissionIsDeduplicatedUnlessForcedAndRerunsIdentically) {
    auto prep = prepared({0.80});
    v1::JobSpec spec;
    *spec.mutable_oscillation() = smallOscillation(prep.id(), 0.80, 1, 1);
    v1::SubmitJobResponse a, b, c;
    ASSERT_TRUE(submit(stub(), spec, &a).ok());
    // Spelled differently (defaults explicit vs absent), same canonical spec.
    v1::JobSpec same = spec;
    same.mutable_oscillation()->set_cycles_initial(1);
    ASSERT_TRUE(submit(stub(), same, &b).ok());
    EXPECT_FALSE(a.deduplicated());
    EXPECT_TRUE(b.deduplicated());
    EXPECT_EQ(a.job().id(), b.job().id());
    ASSERT_TRUE(submit(stub(), spec, &c, /*force_rerun=*/true).ok());
    EXPECT_FALSE(c.deduplicated());
    EXPECT_NE(c.job().id(), a.job().id());
    ASSERT_EQ(waitTerminal(stub(), a.job().id()).state(), v1::JOB_STATE_SUCCEEDED);
    ASSERT_EQ(waitTerminal(stub(), c.job().id()).state(), v1::JOB_STATE_SUCCEEDED);
    expectSameResult(resultOf(stub(), a.job().id()), resultOf(stub(), c.job().id()));
}

TEST_F(ServiceTest, BadInputIsRefusedNamingTheFieldAndStoresNothing) {
    auto prep = prepared({0.80});
    const std::size_t before = jobCount(stub());
    struct Case {
        const char* what;
        v1::JobSpec spec;
        const char* field;
    };
    std::vector<Case> cases;
    auto add = [&](const char* what, const char* field, auto mutate) {
        Case c{what, {}, field};
        mutate(c.spec);
        cases.push_back(c);
    };
    add("empty spec", "spec = unset", [](v1::JobSpec&) {});
    add("n = 0", "spec.preparation.n = 0", [](v1::JobSpec& s) { *s.mutable_preparation() = smallPreparation({0.8}); s.mutable_preparation()->set_n(0); });
    add("n beyond --max-n", "spec.preparation.n = 100000000", [](v1::JobSpec& s) { *s.mutable_preparation() = smallPreparation({0.8}); s.mutable_preparation()->set_n(100000000); });
    add("negative dphi", "spec.preparation.dphi = -0.001", [](v1::JobSpec& s) { *s.mutable_preparation() = smallPreparation({0.8}); s.mutable_preparation()->set_dphi(-1e-3); });
    add("no targets", "spec.preparation.phi_targets", [](v1::JobSpec& s) { *s.mutable_preparation() = smallPreparation({}); });
    add("negative friction", "spec.preparation.contact.mu = -1", [](v1::JobSpec& s) { *s.mutable_preparation() = smallPreparation({0.8}); s.mutable_preparation()->mutable_contact()->set_mu(-1); });
    add("theta out of range", "spec.oscillation.theta = 7", [&](v1::JobSpec& s) { *s.mutable_oscillation() = smallOscillation(prep.id(), 0.8); s.mutable_oscillation()->set_theta(7); });
    add("omega = 0", "spec.oscillation.omega = 0", [&](v1::JobSpec& s) { *s.mutable_oscillation() = smallOscillation(prep.id(), 0.8); s.mutable_oscillation()->set_omega(0); });
    add("too many samples", "spec.oscillation.samples_per_cycle = 1000000", [&](v1::JobSpec& s) { *s.mutable_oscillation() = smallOscillation(prep.id(), 0.8); s.mutable_oscillation()->set_samples_per_cycle(1000000); });
    add("unknown preparation", "spec.oscillation.preparation.job_id = 9999", [&](v1::JobSpec& s) { *s.mutable_oscillation() = smallOscillation(9999, 0.8); });
    add("phi not prepared", "spec.oscillation.preparation.phi", [&](v1::JobSpec& s) { *s.mutable_oscillation() = smallOscillation(prep.id(), 0.79); });
    add("unknown state", "spec.oscillation.state_id = 4242", [&](v1::JobSpec& s) { *s.mutable_oscillation() = smallOscillation(0, 0); s.mutable_oscillation()->set_state_id(4242); });
    add("sweep without thetas", "spec.sweep.thetas", [](v1::JobSpec& s) {
        *s.mutable_sweep()->mutable_preparation() = smallPreparation({});
        s.mutable_sweep()->add_phis(0.8);
        s.mutable_sweep()->add_gamma0_initials(0.1);
    });
    for (const auto& c : cases) {
        v1::SubmitJobResponse r;
        auto st = submit(stub(), c.spec, &r);
        EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << c.what;
        EXPECT_NE(st.error_message().find(c.field), std::string::npos) << c.what << ": " << st.error_message();
    }
    v1::SubmitJobResponse r;
    v1::JobSpec ok;
    *ok.mutable_preparation() = smallPreparation({0.8}, 3);
    EXPECT_EQ(submit(stub(), ok, &r, false, 5000).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_EQ(jobCount(stub()), before);

    grpc::ClientContext ctx;
    v1::ImportStateRequest imp;
    imp.set_lammps_data("this is not a LAMMPS data file");
    v1::ImportStateResponse ir;
    auto st = stub().ImportState(&ctx, imp, &ir);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("lammps_data"), std::string::npos) << st.error_message();

    grpc::ClientContext c2;
    v1::GetJobRequest gj;
    gj.set_job_id(12345);
    v1::Job j;
    EXPECT_EQ(stub().GetJob(&c2, gj, &j).error_code(), grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServiceTest, WatchReportsStateChangesAndEndsWhenTheJobEnds) {
    auto prep = prepared({0.80});
    v1::JobSpec spec;
    *spec.mutable_oscillation() = smallOscillation(prep.id(), 0.80, 2, 2);
    auto job = submitOk(stub(), spec);
    grpc::ClientContext ctx;
    v1::WatchJobRequest req;
    req.set_job_id(job.id());
    auto reader = stub().WatchJob(&ctx, req);
    std::vector<v1::JobEvent> events;
    v1::JobEvent ev;
    while (reader->Read(&ev)) events.push_back(ev);
    ASSERT_TRUE(reader->Finish().ok());
    ASSERT_GE(events.size(), 2u);
    EXPECT_EQ(events.front().type(), v1::JobEvent::TYPE_SNAPSHOT);
    EXPECT_EQ(events.back().type(), v1::JobEvent::TYPE_STATE_CHANGED);
    EXPECT_EQ(events.back().job().state(), v1::JOB_STATE_SUCCEEDED);
}

namespace {

grpc::Status setPriority(v1::ShearJam::Stub& stub, uint64_t id, int priority, v1::Job* out) {
    v1::SetPriorityRequest req;
    req.set_job_id(id);
    req.set_priority(priority);
    return callWithDeadline(stub, &v1::ShearJam::Stub::SetPriority, req, out);
}

// One worker, so that the queue's order is the order in which jobs run.
struct OneWorkerTest : ::testing::Test {
    TempDir dir;
    Daemon daemon{[this] {
        auto o = testOptions(dir.file("jobs.db"));
        o.workers = 1;
        return o;
    }()};
    void SetUp() override { daemon.start(); }
    v1::ShearJam::Stub& stub() { return daemon.stub(); }
};

}  // namespace

// SetPriority through the API: while one job holds the only worker, a later job raised above an
// earlier one runs first (read from the jobs' own start and end times, not from a clock); bad
// input and a running or finished job are refused and change nothing.
TEST_F(OneWorkerTest, SetPriorityReordersTheQueueAndRefusesWhatItCannotChange) {
    v1::JobSpec prep_spec, blocker_spec;
    *prep_spec.mutable_preparation() = smallPreparation({0.80});
    const auto prep = submitOk(stub(), prep_spec);
    *blocker_spec.mutable_oscillation() = smallOscillation(prep.id(), 0.80, 2000, 1);  // minutes if not stopped
    const auto blocker = submitOk(stub(), blocker_spec);
    waitUntil(stub(), blocker.id(), [](const v1::Job& j) { return j.state() == v1::JOB_STATE_RUNNING; });
    v1::JobSpec first_spec, second_spec;
    *first_spec.mutable_preparation() = smallPreparation({0.80}, 2);
    *second_spec.mutable_preparation() = smallPreparation({0.80}, 3);
    const auto first = submitOk(stub(), first_spec);
    const auto second = submitOk(stub(), second_spec);

    v1::Job out;
    auto st = setPriority(stub(), second.id(), 5000, &out);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("priority = 5000 is out of range: allowed [-1000, 1000]"), std::string::npos)
        << st.error_message();
    EXPECT_EQ(setPriority(stub(), 99999, 1, &out).error_code(), grpc::StatusCode::NOT_FOUND);
    st = setPriority(stub(), blocker.id(), 7, &out);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(st.error_message().find("is RUNNING"), std::string::npos) << st.error_message();
    EXPECT_EQ(getJob(stub(), blocker.id()).priority(), 0);
    EXPECT_EQ(getJob(stub(), second.id()).priority(), 0);

    ASSERT_TRUE(setPriority(stub(), second.id(), 7, &out).ok());
    EXPECT_EQ(out.priority(), 7);
    EXPECT_EQ(out.state(), v1::JOB_STATE_QUEUED);

    grpc::ClientContext ctx;
    v1::CancelJobRequest cancel;
    cancel.set_job_id(blocker.id());
    v1::Job cancelled;
    ASSERT_TRUE(stub().CancelJob(&ctx, cancel, &cancelled).ok());
    const auto a = waitTerminal(stub(), first.id());
    const auto b = waitTerminal(stub(), second.id());
    ASSERT_EQ(a.state(), v1::JOB_STATE_SUCCEEDED) << a.error();
    ASSERT_EQ(b.state(), v1::JOB_STATE_SUCCEEDED) << b.error();
    // One worker: the raised job ran to its end before the earlier one started.
    EXPECT_LE(b.finished_unix_ms(), a.started_unix_ms());
    EXPECT_EQ(a.attempts(), 1);
    EXPECT_EQ(b.attempts(), 1);

    st = setPriority(stub(), first.id(), 1, &out);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::FAILED_PRECONDITION);
    EXPECT_NE(st.error_message().find("is SUCCEEDED"), std::string::npos) << st.error_message();
    EXPECT_EQ(getJob(stub(), first.id()).priority(), 0);
}
