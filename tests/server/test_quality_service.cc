// The quality of a modulus through the API (docs/MODEL.md §8, "Quality of a modulus"): drift,
// noise floors and flags in every result, tau/P unset at a noise-level pressure, flags in the
// phase diagram, more probe cycles on request, and the new spec fields validated.
#include <cmath>

#include "server_fixture.h"

using namespace shearjam;
using namespace shearjam::test;

namespace {

struct QualityServiceTest : DaemonTest {
    std::vector<v1::ResultRow> results(uint64_t sweep) {
        grpc::ClientContext ctx;
        v1::QueryResultsRequest q;
        q.set_sweep_id(sweep);
        q.set_include_cycles(true);
        v1::QueryResultsResponse resp;
        EXPECT_TRUE(stub().QueryResults(&ctx, q, &resp).ok());
        return {resp.rows().begin(), resp.rows().end()};
    }
};

v1::JobSpec twoDensitySweep() {
    // phi = 0.76 is far below jamming for 64 frictional disks, phi = 0.88 far above.
    v1::JobSpec spec;
    auto* sw = spec.mutable_sweep();
    *sw->mutable_preparation() = smallPreparation({});
    for (double phi : {0.76, 0.88}) sw->add_phis(phi);
    sw->add_gamma0_initials(0.01);
    for (double t : {0.0, M_PI / 2}) sw->add_thetas(t);
    *sw->mutable_oscillation() = quickOscillationParams();
    return spec;
}

}  // namespace

TEST_F(QualityServiceTest, EveryResultCarriesItsQualityAndTauOverPIsUnsetAtNoiseLevelPressure) {
    auto sweep = waitTerminal(stub(), submitOk(stub(), twoDensitySweep()).id());
    ASSERT_EQ(sweep.state(), v1::JOB_STATE_SUCCEEDED) << sweep.error();
    const auto rows = results(sweep.id());
    ASSERT_EQ(rows.size(), 4u);
    for (const auto& r : rows) {
        ASSERT_TRUE(r.has_quality()) << "job " << r.job_id();
        const auto& q = r.quality();
        EXPECT_GE(q.noise_floor(), 0.0);
        ASSERT_TRUE(q.has_drift_storage());  // two probe cycles: a drift exists
        ASSERT_EQ(r.cycles_size(), 3);
        for (const auto& c : r.cycles()) EXPECT_TRUE(c.has_noise() && c.has_pressure_spread());
        // The floor is 3 x the last probe cycle's noise (MODEL.md §8).
        EXPECT_DOUBLE_EQ(q.noise_floor(), 3 * r.cycles(2).noise());
        EXPECT_EQ(r.has_stress_anisotropy(), !q.pressure_below_noise());
        if (r.phi() > 0.85) {
            EXPECT_FALSE(q.storage_below_noise());
            EXPECT_LT(q.noise_floor(), 0.1 * r.storage_modulus());
            EXPECT_FALSE(q.pressure_below_noise());
        } else {
            EXPECT_TRUE(q.storage_below_noise()) << "G' " << r.storage_modulus() << " floor " << q.noise_floor();
        }
    }

    // The phase diagram: with a G_th far below the noise, raw values would call any positive
    // noise "solid"; the flags keep the dilute density unjammed.
    grpc::ClientContext ctx;
    v1::GetPhaseDiagramRequest pd;
    pd.set_sweep_id(sweep.id());
    pd.set_storage_modulus_threshold(1e-9);
    v1::GetPhaseDiagramResponse d;
    ASSERT_TRUE(stub().GetPhaseDiagram(&ctx, pd, &d).ok());
    ASSERT_EQ(d.labels_size(), 2);
    for (const auto& l : d.labels()) {
        if (l.phi() < 0.8) {
            EXPECT_EQ(l.name(), "UJ");
            EXPECT_TRUE(l.storage_modulus_zero_below_noise());
            EXPECT_EQ(l.storage_modulus_zero(), 0.0);
        } else {
            EXPECT_EQ(l.name(), "J");
            EXPECT_FALSE(l.storage_modulus_zero_below_noise());
        }
    }
}

TEST_F(QualityServiceTest, MoreProbeCyclesOnRequestAndTheSpecFieldsAreValidated) {
    v1::JobSpec prep;
    *prep.mutable_preparation() = smallPreparation({0.88});
    const auto p = waitTerminal(stub(), submitOk(stub(), prep).id());
    ASSERT_EQ(p.state(), v1::JOB_STATE_SUCCEEDED) << p.error();

    // A tolerance no run meets: probe cycles are added up to max_cycles_probe.
    v1::JobSpec spec;
    *spec.mutable_oscillation() = smallOscillation(p.id(), 0.88, 1, 2, 0.01, 0.0, 0);
    spec.mutable_oscillation()->set_drift_tolerance(1e-12);
    spec.mutable_oscillation()->set_max_cycles_probe(4);
    auto job = waitTerminal(stub(), submitOk(stub(), spec).id());
    ASSERT_EQ(job.state(), v1::JOB_STATE_SUCCEEDED) << job.error();
    EXPECT_EQ(job.spec().oscillation().max_cycles_probe(), 4);
    EXPECT_EQ(job.spec().oscillation().drift_tolerance(), 1e-12);
    auto r = resultOf(stub(), job.id());
    EXPECT_EQ(r.cycles_size(), 1 + 4);
    EXPECT_TRUE(r.quality().unconverged());
    EXPECT_EQ(r.storage_modulus(), r.cycles(4).storage_modulus());

    // Unset, the quality fields stay out of the canonical spec (old specs keep their hash).
    v1::JobSpec plain;
    *plain.mutable_oscillation() = smallOscillation(p.id(), 0.88, 1, 2, 0.01, 0.0, 0);
    job = submitOk(stub(), plain);
    EXPECT_FALSE(job.spec().oscillation().has_drift_tolerance());
    EXPECT_FALSE(job.spec().oscillation().has_max_cycles_probe());

    // Bad values: INVALID_ARGUMENT naming the field, nothing stored.
    grpc::ClientContext lc;
    v1::ListJobsResponse before;
    ASSERT_TRUE(stub().ListJobs(&lc, v1::ListJobsRequest(), &before).ok());
    for (auto [tol, max, field] : {std::tuple{0.0, 0, "drift_tolerance"}, std::tuple{0.05, 1, "max_cycles_probe"},
                                   std::tuple{0.05, -3, "max_cycles_probe"}}) {
        v1::JobSpec bad = plain;
        bad.mutable_oscillation()->set_drift_tolerance(tol);
        bad.mutable_oscillation()->set_max_cycles_probe(max);
        v1::SubmitJobResponse resp;
        const auto st = submit(stub(), bad, &resp);
        EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT) << field;
        EXPECT_NE(st.error_message().find(field), std::string::npos) << st.error_message();
    }
    v1::JobSpec bad_sweep = twoDensitySweep();
    bad_sweep.mutable_sweep()->mutable_oscillation()->set_drift_tolerance(-1);
    v1::SubmitJobResponse resp;
    const auto st = submit(stub(), bad_sweep, &resp);
    EXPECT_EQ(st.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
    EXPECT_NE(st.error_message().find("oscillation.drift_tolerance"), std::string::npos) << st.error_message();
    grpc::ClientContext lc2;
    v1::ListJobsResponse after;
    ASSERT_TRUE(stub().ListJobs(&lc2, v1::ListJobsRequest(), &after).ok());
    EXPECT_EQ(after.jobs_size(), before.jobs_size());
}
