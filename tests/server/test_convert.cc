// Validation and canonical form of job specs (server/convert.cc).
#include <gtest/gtest.h>

#include <cmath>

#include "convert.h"

using namespace shearjam;

namespace {
std::string joined(const std::vector<dem::FieldError>& e) { return dem::describe(e); }
}  // namespace

TEST(Convert, CanonicalFormFillsEveryDefaultAndIsOrderIndependent) {
    Limits limits;
    v1::JobSpec a, b;
    a.mutable_preparation()->set_n(64);
    a.mutable_preparation()->add_phi_targets(0.80);
    a.mutable_preparation()->add_phi_targets(0.78);
    b.mutable_preparation()->set_n(64);
    b.mutable_preparation()->add_phi_targets(0.78);
    b.mutable_preparation()->add_phi_targets(0.80);
    b.mutable_preparation()->set_dphi(1e-4);           // the default, set explicitly
    b.mutable_preparation()->mutable_contact()->set_mu(1.0);
    ASSERT_TRUE(canonicalize(a, limits).empty()) << joined(canonicalize(a, limits));
    ASSERT_TRUE(canonicalize(b, limits).empty());
    EXPECT_EQ(canonicalBytes(a), canonicalBytes(b));
    EXPECT_EQ(specHash(canonicalBytes(a)), specHash(canonicalBytes(b)));
    EXPECT_TRUE(a.preparation().has_dphi());
    EXPECT_EQ(a.preparation().contact().kt(), dem::ContactParams{}.kt);
    EXPECT_EQ(a.preparation().phi_targets(0), 0.78);
    b.mutable_preparation()->set_seed(2);
    EXPECT_NE(canonicalBytes(a), canonicalBytes(b));
}

TEST(Convert, ErrorsNameFieldValueAndAllowedRange) {
    Limits limits;
    limits.max_n = 1000;
    v1::JobSpec s;
    auto* p = s.mutable_preparation();
    p->set_n(5000);
    p->set_dphi(-1);
    p->add_phi_targets(0.5);  // below phi_initial
    p->mutable_contact()->set_mu(NAN);
    auto e = canonicalize(s, limits);
    std::string msg = joined(e);
    EXPECT_NE(msg.find("spec.preparation.n = 5000"), std::string::npos) << msg;
    EXPECT_NE(msg.find("[2, 1000]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("spec.preparation.dphi = -1"), std::string::npos) << msg;
    EXPECT_NE(msg.find("spec.preparation.phi_targets[0] = 0.5"), std::string::npos) << msg;
    EXPECT_NE(msg.find("spec.preparation.contact.mu = nan"), std::string::npos) << msg;
}

TEST(Convert, OscillationNeedsASourceAndSaneParameters) {
    Limits limits;
    limits.max_samples_per_cycle = 100;
    v1::JobSpec s;
    auto* o = s.mutable_oscillation();
    o->set_theta(7.0);
    o->set_omega(0);
    o->set_cycles_probe(0);
    o->set_samples_per_cycle(101);
    std::string msg = joined(canonicalize(s, limits));
    for (const char* f : {"spec.oscillation.source", "spec.oscillation.theta = 7", "spec.oscillation.omega = 0",
                          "spec.oscillation.cycles_probe = 0", "spec.oscillation.samples_per_cycle = 101"})
        EXPECT_NE(msg.find(f), std::string::npos) << f << " missing in: " << msg;
}

TEST(Convert, SweepExpandsPhiTimesGammaTimesTheta) {
    Limits limits;
    v1::JobSpec s;
    auto* w = s.mutable_sweep();
    w->mutable_preparation()->set_n(64);
    for (double phi : {0.80, 0.78}) w->add_phis(phi);
    for (double g : {0.05, 0.1, 0.2}) w->add_gamma0_initials(g);
    for (double t : {0.0, M_PI / 2}) w->add_thetas(t);
    w->mutable_oscillation()->set_omega(0.1);
    ASSERT_TRUE(canonicalize(s, limits).empty()) << joined(canonicalize(s, limits));
    auto prep = sweepPreparation(s.sweep());
    ASSERT_EQ(prep.phi_targets_size(), 2);
    EXPECT_EQ(prep.phi_targets(0), 0.78);  // sorted for the compression
    auto points = sweepPoints(s.sweep(), 17);
    ASSERT_EQ(points.size(), 12u);
    for (const auto& p : points) {
        EXPECT_EQ(p.preparation().job_id(), 17u);
        EXPECT_EQ(p.omega(), 0.1);
    }
    EXPECT_EQ(points[0].preparation().phi(), 0.80);
    EXPECT_EQ(points[1].theta(), M_PI / 2);

    limits.max_queue = 10;
    std::string msg = joined(canonicalize(s, limits));
    EXPECT_NE(msg.find("12 points"), std::string::npos) << msg;
}
