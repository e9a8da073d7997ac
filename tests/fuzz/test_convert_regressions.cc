// Regression tests of the specs the fuzz targets (tests/fuzz) showed the daemon's validation
// (server/convert.cc) to accept although the engine cannot run them. Bad input must be refused
// with the field, its value and the allowed range, before anything is stored.
#include <gtest/gtest.h>

#include <string>
#include <vector>

#include "convert.h"
#include "../sweep_spec.h"

namespace {

namespace v1 = shearjam::v1;

v1::JobSpec preparation(double phi_initial) {
    v1::JobSpec spec;
    auto* p = spec.mutable_preparation();
    p->set_n(20000);
    p->set_phi_initial(phi_initial);
    p->add_phi_targets(0.5);
    p->set_dphi(0.1);
    return spec;
}

const dem::FieldError* find(const std::vector<dem::FieldError>& errors, const std::string& field) {
    for (const auto& e : errors)
        if (e.field == field) return &e;
    return nullptr;
}

// phi_initial = 1e-300 (or 1e-6) passed as "(0, 0.9]"; the first Verlet build of the placement
// then converted L / (d + skin) ~ 1e152 to int (undefined behaviour), or allocated ~40 GB of cells
// for 20000 disks at 1e-6 (tests/fuzz/regressions/json_spec, spec).
TEST(ConvertRegressions, TinyPhiInitialIsRefusedNamingFieldValueAndRange) {
    for (double phi : {1e-300, 1e-6, 0.0099}) {
        v1::JobSpec spec = preparation(phi);
        const auto errors = shearjam::canonicalize(spec, shearjam::Limits{});
        const dem::FieldError* e = find(errors, "spec.preparation.phi_initial");
        ASSERT_NE(e, nullptr) << phi << ": " << dem::describe(errors);
        EXPECT_EQ(std::stod(e->value), phi);
        EXPECT_NE(e->allowed.find("[0.01"), std::string::npos) << e->allowed;
    }
}

TEST(ConvertRegressions, SweepPreparationHasTheSameBound) {
    v1::JobSpec spec;
    auto* s = spec.mutable_sweep();
    s->mutable_preparation()->set_n(128);
    s->mutable_preparation()->set_phi_initial(1e-9);
    s->add_phis(0.8);
    s->add_gamma0_initials(0.1);
    s->add_thetas(0);
    const auto errors = shearjam::canonicalize(spec, shearjam::Limits{});
    EXPECT_NE(find(errors, "spec.sweep.preparation.phi_initial"), nullptr) << dem::describe(errors);
}

TEST(ConvertRegressions, UsualPhiInitialsAreStillAccepted) {
    for (double phi : {0.01, 0.5, 0.75, 0.9}) {
        v1::JobSpec spec = preparation(phi);
        spec.mutable_preparation()->set_phi_targets(0, 0.9);
        const auto errors = shearjam::canonicalize(spec, shearjam::Limits{});
        EXPECT_TRUE(errors.empty()) << phi << ": " << dem::describe(errors);
    }
}

// Found by fuzz_json_spec (issue 18, regressions/json_spec/box_smaller_than_two_cutoffs.json):
// n = 6 at phi up to 0.84 gives a box of side 2.05, smaller than two pair cutoffs 2 (1 + skin),
// and the API accepted it; every such job then FAILED in its first World. It is refused at
// submit time now, naming n and the smallest n that fits.
TEST(ConvertRegressions, BoxTooSmallForTwoCutoffsIsRefusedAtSubmit) {
    for (uint64_t n : {2, 3, 4, 6}) {
        v1::JobSpec spec;
        auto* p = spec.mutable_preparation();
        p->set_n(n);
        p->set_phi_initial(0.8);
        p->set_dphi(0.001);
        p->add_phi_targets(0.84);
        p->add_phi_targets(0.82);
        const auto errors = shearjam::canonicalize(spec, shearjam::Limits{});
        const dem::FieldError* e = find(errors, "spec.preparation.n");
        ASSERT_NE(e, nullptr) << n << ": " << dem::describe(errors);
        EXPECT_EQ(e->value, std::to_string(n));
        EXPECT_NE(e->allowed.find("must exceed 2 (d_max + skin) = 2.2"), std::string::npos) << e->allowed;
        // The smallest n it names is accepted, and one fewer is not.
        const uint64_t n_min = std::stoull(e->allowed.substr(3));
        p->set_n(n_min);
        EXPECT_TRUE(shearjam::canonicalize(spec, shearjam::Limits{}).empty()) << n_min;
        v1::JobSpec fewer = spec;
        fewer.mutable_preparation()->set_n(n_min - 1);
        EXPECT_NE(find(shearjam::canonicalize(fewer, shearjam::Limits{}), "spec.preparation.n"), nullptr) << n_min;
    }
    // A sweep's preparation has the same bound (its targets are the sweep's phis).
    v1::JobSpec sweep = shearjam::test::sweepSpec(6, {0.84}, {0.1}, {0});
    sweep.mutable_sweep()->mutable_preparation()->set_phi_initial(0.8);
    EXPECT_NE(find(shearjam::canonicalize(sweep, shearjam::Limits{}), "spec.sweep.preparation.n"), nullptr);
}

}  // namespace
