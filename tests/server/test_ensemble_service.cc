// Seeds as an axis through the API (docs/MODEL.md §10): one preparation per seed and the same grid
// for each, ensemble statistics per point, the phase diagram over the seeds, deduplication of
// points computed before, and bad seed lists refused with nothing stored.
#include <cmath>
#include <map>

#include "server_fixture.h"

using namespace shearjam;
using namespace shearjam::test;

namespace {

struct EnsembleServiceTest : ::testing::Test {
    TempDir dir;
    Daemon daemon{testOptions(dir.file("jobs.db"))};
    void SetUp() override { daemon.start(); }
    v1::ShearJam::Stub& stub() { return daemon.stub(); }

    // The answer of `rpc` to a request naming `sweep`, which must succeed.
    template <class Req, class Resp>
    Resp ofSweep(grpc::Status (v1::ShearJam::Stub::*rpc)(grpc::ClientContext*, const Req&, Resp*), uint64_t sweep) {
        grpc::ClientContext ctx;
        Req q;
        q.set_sweep_id(sweep);
        Resp resp;
        EXPECT_TRUE((stub().*rpc)(&ctx, q, &resp).ok());
        return resp;
    }
    std::vector<v1::ResultRow> results(uint64_t sweep) {
        const auto resp = ofSweep(&v1::ShearJam::Stub::QueryResults, sweep);
        return {resp.rows().begin(), resp.rows().end()};
    }
    v1::QueryEnsembleResponse ensemble(uint64_t sweep) { return ofSweep(&v1::ShearJam::Stub::QueryEnsemble, sweep); }
    v1::GetPhaseDiagramResponse phase(uint64_t sweep) { return ofSweep(&v1::ShearJam::Stub::GetPhaseDiagram, sweep); }
};

// phi = 0.76 is far below jamming for 64 frictional disks, phi = 0.88 far above.
v1::JobSpec seedSweep(std::vector<uint64_t> seeds) {
    v1::JobSpec spec;
    auto* sw = spec.mutable_sweep();
    *sw->mutable_preparation() = smallPreparation({});
    sw->mutable_preparation()->clear_seed();
    for (double phi : {0.76, 0.88}) sw->add_phis(phi);
    sw->add_gamma0_initials(0.01);
    sw->add_thetas(0.0);
    for (uint64_t s : seeds) sw->mutable_seeds()->add_values(s);
    *sw->mutable_oscillation() = quickOscillationParams();
    return spec;
}

}  // namespace

TEST_F(EnsembleServiceTest, OnePreparationPerSeedAndStatisticsOverTheSeeds) {
    const auto submitted = submitOk(stub(), seedSweep({2, 1}));
    // Canonical: ascending seeds, no preparation.seed.
    ASSERT_EQ(submitted.spec().sweep().seeds().values_size(), 2);
    EXPECT_EQ(submitted.spec().sweep().seeds().values(0), 1u);
    EXPECT_FALSE(submitted.spec().sweep().preparation().has_seed());
    const auto sweep = waitTerminal(stub(), submitted.id());
    ASSERT_EQ(sweep.state(), v1::JOB_STATE_SUCCEEDED) << sweep.error();
    ASSERT_EQ(sweep.children_size(), 2 + 4);  // two preparations, two points each
    std::map<uint64_t, int> preparations;
    for (uint64_t id : sweep.children()) {
        const auto j = getJob(stub(), id);
        if (j.kind() == v1::JOB_KIND_PREPARATION) ++preparations[j.spec().preparation().seed()];
    }
    EXPECT_EQ(preparations, (std::map<uint64_t, int>{{1, 1}, {2, 1}}));

    const auto rows = results(sweep.id());
    ASSERT_EQ(rows.size(), 4u);
    const auto e = ensemble(sweep.id());
    EXPECT_EQ(e.points_total(), 4u);
    EXPECT_EQ(e.points_finished(), 4u);
    ASSERT_EQ(e.rows_size(), 2);
    for (const auto& row : e.rows()) {
        ASSERT_EQ(row.seeds_size(), 2);
        EXPECT_EQ(row.seeds(0), 1u);
        EXPECT_EQ(row.seeds(1), 2u);
        EXPECT_EQ(row.n(), 64u);
        std::vector<double> g, z;
        for (const auto& r : rows)
            if (r.phi() == row.phi()) {
                g.push_back(r.storage_modulus());
                z.push_back(r.z());
            }
        ASSERT_EQ(g.size(), 2u);
        // Two seeds really are two packings: their results differ.
        EXPECT_NE(g[0], g[1]);
        EXPECT_DOUBLE_EQ(row.storage_modulus().mean(), (g[0] + g[1]) / 2);
        EXPECT_EQ(row.storage_modulus().count(), 2u);
        // The standard error of two values is |a - b| / 2.
        EXPECT_NEAR(row.storage_modulus().standard_error(), std::abs(g[0] - g[1]) / 2, 1e-12 * std::abs(g[0]) + 1e-300);
        EXPECT_DOUBLE_EQ(row.z().mean(), (z[0] + z[1]) / 2);
        if (row.phi() < 0.8) EXPECT_EQ(row.storage_below_noise(), 2u);
        else EXPECT_EQ(row.storage_below_noise(), 0u);
    }

    const auto d = phase(sweep.id());
    ASSERT_EQ(d.seeds_size(), 2);
    ASSERT_EQ(d.thetas_size(), 1);
    EXPECT_EQ(d.thetas(0), 0.0);
    ASSERT_EQ(d.cells_size(), 2);
    for (const auto& c : d.cells()) {
        EXPECT_EQ(c.seeds(), 2u);
        EXPECT_EQ(c.text(), c.phi() < 0.8 ? "UJ 2/2" : "J 2/2");
        EXPECT_EQ(c.storage_modulus_zero().count(), 2u);
    }
    // phi_iso lies between the two densities for both seeds; its grid term is 0.12 / sqrt(12).
    ASSERT_TRUE(d.phi_iso().has_value());
    EXPECT_GT(d.phi_iso().value(), 0.76);
    EXPECT_LE(d.phi_iso().value(), 0.88);
    EXPECT_EQ(d.phi_iso().count(), 2u);
    EXPECT_NEAR(d.phi_iso().grid_error(), 0.12 / std::sqrt(12.0), 1e-12);
    EXPECT_GE(d.phi_iso().error(), d.phi_iso().grid_error());
    EXPECT_EQ(d.sj_gamma0_initial(), 0.01);  // the sweep's largest amplitude
    ASSERT_EQ(d.labels_size(), 2);  // the seed-mean table's labels

    // A third seed on the same grid: seeds 1 and 2 are deduplicated, only seed 3 runs.
    const std::size_t before = jobCount(stub());
    const auto more = waitTerminal(stub(), submitOk(stub(), seedSweep({1, 2, 3})).id());
    ASSERT_EQ(more.state(), v1::JOB_STATE_SUCCEEDED) << more.error();
    EXPECT_EQ(jobCount(stub()), before + 1 /* sweep */ + 1 /* preparation */ + 2 /* points */);
    const auto e3 = ensemble(more.id());
    ASSERT_EQ(e3.rows_size(), 2);
    EXPECT_EQ(e3.rows(0).seeds_size(), 3);
    const auto d3 = phase(more.id());
    for (const auto& c : d3.cells()) EXPECT_EQ(c.seeds(), 3u);
}

TEST_F(EnsembleServiceTest, BadSeedListsAreRefusedNamingTheFieldAndNothingIsStored) {
    const std::size_t before = jobCount(stub());
    auto expectRefused = [&](v1::JobSpec spec, const std::string& field) {
        v1::SubmitJobResponse resp;
        const auto st = submit(stub(), spec, &resp);
        EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << field;
        EXPECT_NE(st.error_message().find(field), std::string::npos) << st.error_message();
    };
    v1::JobSpec empty = seedSweep({});
    empty.mutable_sweep()->mutable_seeds();  // present, empty
    ASSERT_TRUE(empty.sweep().has_seeds());
    expectRefused(empty, "spec.sweep.seeds.values");
    expectRefused(seedSweep({4, 5, 4}), "spec.sweep.seeds.values[2]");
    std::vector<uint64_t> many;
    for (uint64_t k = 1; k <= 1001; ++k) many.push_back(k);
    expectRefused(seedSweep(many), "spec.sweep.seeds.values");
    v1::JobSpec both = seedSweep({1, 2});
    both.mutable_sweep()->mutable_preparation()->set_seed(7);
    expectRefused(both, "spec.sweep.preparation.seed");
    // 2 points x 600 seeds > --max-queue (1000 here).
    std::vector<uint64_t> six_hundred;
    for (uint64_t k = 1; k <= 600; ++k) six_hundred.push_back(k);
    daemon.stop();
    daemon.options().limits.max_queue = 1000;
    daemon.start();
    expectRefused(seedSweep(six_hundred), "seeds × phis × gamma0_initials × thetas");
    EXPECT_EQ(jobCount(stub()), before);

    grpc::ClientContext ctx;
    v1::QueryEnsembleRequest q;  // sweep_id 0
    v1::QueryEnsembleResponse resp;
    EXPECT_EQ(stub().QueryEnsemble(&ctx, q, &resp).error_code(), grpc::StatusCode::INVALID_ARGUMENT);
}

// Transitions by bisection (docs/MODEL.md §11): each step answers the probes it needs; they run as
// ordinary oscillation jobs; a probe at a phi the preparation lacks gets its own preparation.
namespace {

v1::BisectRequest phiThRequest(uint64_t prep) {
    v1::BisectRequest b;
    b.set_preparation_job_id(prep);
    b.set_transition(v1::TRANSITION_PHI_TH);
    b.set_lo(0.76);
    b.set_hi(0.88);
    b.set_resolution(0.02);
    b.set_gamma0_initial(0.01);
    *b.mutable_oscillation() = quickOscillationParams();
    return b;
}

}  // namespace

TEST_F(EnsembleServiceTest, BisectionLocatesPhiThWithFewerPointsThanAGridAndReusesThem) {
    v1::JobSpec prep;
    *prep.mutable_preparation() = smallPreparation({0.76, 0.88});
    const auto p = waitTerminal(stub(), submitOk(stub(), prep).id());
    ASSERT_EQ(p.state(), v1::JOB_STATE_SUCCEEDED) << p.error();

    const v1::BisectRequest req = phiThRequest(p.id());
    v1::BisectResponse resp;
    int steps = 0;
    for (; steps < 20; ++steps) {
        grpc::ClientContext ctx;
        resp.Clear();
        const auto st = stub().Bisect(&ctx, req, &resp);
        ASSERT_TRUE(st.ok()) << st.error_message();
        if (resp.done()) break;
        ASSERT_GT(resp.pending_size(), 0);
        for (uint64_t id : resp.pending()) {
            const auto j = waitTerminal(stub(), id);
            ASSERT_EQ(j.state(), v1::JOB_STATE_SUCCEEDED) << j.error();
        }
    }
    ASSERT_TRUE(resp.done());
    EXPECT_LE(resp.hi() - resp.lo(), 0.02 + 1e-12);
    ASSERT_TRUE(resp.has_value());
    EXPECT_GE(resp.value(), resp.lo());
    EXPECT_LE(resp.value(), resp.hi());
    EXPECT_NEAR(resp.error(), (resp.hi() - resp.lo()) / std::sqrt(12.0), 1e-12);
    // Ends liquid and solid, every probe on the compression grid 0.75 + k 5e-3.
    ASSERT_GE(resp.probes_size(), 3);
    EXPECT_FALSE(resp.probes(0).above());
    EXPECT_TRUE(resp.probes(1).above());
    for (const auto& pr : resp.probes()) EXPECT_NEAR(std::remainder(pr.x() - 0.75, 5e-3), 0.0, 1e-12) << pr.x();
    // 0.12 / 0.02 + 1 = 7 grid points; bisection: 2 ends + 3 midpoints.
    EXPECT_EQ(resp.grid_points(), 7u);
    EXPECT_EQ(resp.probes_needed(), 5u);
    EXPECT_EQ(resp.preparations_size(), 3);  // one per midpoint: 0.76 and 0.88 are targets

    // The same request again: every probe is reused, nothing new is stored.
    const std::size_t jobs = jobCount(stub());
    grpc::ClientContext ctx;
    v1::BisectResponse again;
    ASSERT_TRUE(stub().Bisect(&ctx, req, &again).ok());
    EXPECT_TRUE(again.done());
    EXPECT_EQ(again.value(), resp.value());
    EXPECT_EQ(jobCount(stub()), jobs);
    // Each continued the compression from a stored state below its phi (MODEL.md §7, "Extending
    // a preparation"); its state is the one a compression from the placement gives, bit for bit.
    for (uint64_t ext : resp.preparations()) {
        const v1::Job e = getJob(stub(), ext);
        ASSERT_EQ(e.prepared_size(), 1);
        v1::JobSpec fresh_spec = e.spec();
        const auto fresh = waitTerminal(stub(), submitOk(stub(), fresh_spec, /*force_rerun=*/true).id());
        ASSERT_EQ(fresh.state(), v1::JOB_STATE_SUCCEEDED) << fresh.error();
        ASSERT_EQ(fresh.prepared_size(), 1);
        auto native = [&](uint64_t state_id) {
            grpc::ClientContext c;
            v1::GetStateRequest g;
            g.mutable_state()->set_state_id(state_id);
            v1::GetStateResponse r;
            EXPECT_TRUE(stub().GetState(&c, g, &r).ok());
            return r.native();
        };
        EXPECT_EQ(native(e.prepared(0).state_id()), native(fresh.prepared(0).state_id())) << "phi " << e.prepared(0).phi();
        EXPECT_EQ(e.prepared(0).relaxation().steps_total(), fresh.prepared(0).relaxation().steps_total());
    }

    // A bracket both of whose ends are solid: an error naming lo and hi (after its probes ran).
    v1::BisectRequest solid = req;
    solid.set_lo(0.86);  // N = 64 is solid there (a new preparation at 0.86 is made for it)
    for (int k = 0; k < 5; ++k) {
        grpc::ClientContext c2;
        v1::BisectResponse r2;
        const auto st = stub().Bisect(&c2, solid, &r2);
        if (!st.ok()) {
            EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
            EXPECT_NE(st.error_message().find("lo, hi"), std::string::npos) << st.error_message();
            break;
        }
        ASSERT_FALSE(r2.done()) << "0.86 .. 0.88 is solid at both ends for N = 64";
        for (uint64_t id : r2.pending()) waitTerminal(stub(), id);
    }
}

TEST_F(EnsembleServiceTest, BisectionRefusesBadResolutionsAndBracketsStoringNothing) {
    v1::JobSpec prep;
    *prep.mutable_preparation() = smallPreparation({0.76, 0.88});
    const auto p = submitOk(stub(), prep);
    const std::size_t jobs = jobCount(stub());
    auto refused = [&](v1::BisectRequest r, const std::string& field) {
        grpc::ClientContext ctx;
        v1::BisectResponse resp;
        const auto st = stub().Bisect(&ctx, r, &resp);
        EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << field;
        EXPECT_NE(st.error_message().find(field), std::string::npos) << st.error_message();
    };
    v1::BisectRequest r = phiThRequest(p.id());
    r.set_resolution(1e-3);  // finer than the preparation's dphi = 5e-3
    refused(r, "resolution = 0.001");
    r.set_resolution(0);
    refused(r, "resolution = 0");
    r = phiThRequest(p.id());
    r.set_lo(0.9);  // lo > hi
    refused(r, "lo = 0.9");
    r = phiThRequest(p.id());
    r.set_transition(v1::TRANSITION_UNSPECIFIED);
    refused(r, "transition");
    r = phiThRequest(p.id());
    r.mutable_oscillation()->set_omega(-1);
    refused(r, "oscillation.omega");
    r = phiThRequest(p.id() + 100);
    refused(r, "preparation_job_id");
    EXPECT_EQ(jobCount(stub()), jobs);
}
