// Validation and canonical form of job specs (server/convert.cc), and the Workers wire format.
#include <google/protobuf/descriptor.pb.h>
#include <google/protobuf/dynamic_message.h>
#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <fstream>
#include <iterator>
#include <memory>
#include <sstream>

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

// OscillationSpec.params (nested, as a sweep's) and the flat fields a client older than params
// sends are one job: the same canonical bytes, so the same stored spec and dedup hash, and the
// same run. The hash is the one the daemon before params stored for this job (shearjamd at
// 62a4bea: `shearjam submit oscillate --from-prep 1 --phi 0.8 --gamma0 0.1 --omega 0.1
// --cycles-initial 0 --cycles-probe 1 --drift-tolerance 0.2`, jobs.spec_hash of that job), so a
// database written before keeps deduplicating.
TEST(Convert, NestedOscillationParamsAreTheSameJobAsTheOldFlatFields) {
    Limits limits;
    v1::JobSpec flat, nested;
    for (v1::JobSpec* s : {&flat, &nested}) {
        s->mutable_oscillation()->mutable_preparation()->set_job_id(1);
        s->mutable_oscillation()->mutable_preparation()->set_phi(0.8);
        s->mutable_oscillation()->set_gamma0_initial(0.1);
    }
    v1::OscillationSpec& f = *flat.mutable_oscillation();
    f.set_omega(0.1);
    f.set_cycles_initial(0);
    f.set_cycles_probe(1);
    f.set_drift_tolerance(0.2);
    v1::OscillationParams& p = *nested.mutable_oscillation()->mutable_params();
    p.set_omega(0.1);
    p.set_cycles_initial(0);
    p.set_cycles_probe(1);
    p.set_drift_tolerance(0.2);
    const dem::OscillationSpec before_flat = toCore(flat.oscillation()), before_nested = toCore(nested.oscillation());
    EXPECT_EQ(before_nested.omega, before_flat.omega);  // toCore reads either form
    EXPECT_EQ(before_nested.drift_tolerance, before_flat.drift_tolerance);

    ASSERT_TRUE(canonicalize(flat, limits).empty()) << joined(canonicalize(flat, limits));
    ASSERT_TRUE(canonicalize(nested, limits).empty()) << joined(canonicalize(nested, limits));
    EXPECT_FALSE(nested.oscillation().has_params());  // folded into the flat canonical form
    EXPECT_EQ(canonicalBytes(nested), canonicalBytes(flat));
    EXPECT_EQ(specHash(canonicalBytes(flat)), "2daf3d70d95f20cd");
    const dem::OscillationSpec a = toCore(flat.oscillation()), b = toCore(nested.oscillation());
    EXPECT_EQ(a.omega, 0.1);
    EXPECT_EQ(b.omega, 0.1);
    EXPECT_EQ(a.cycles_probe, b.cycles_probe);
    EXPECT_EQ(a.samples_per_cycle, b.samples_per_cycle);
    EXPECT_EQ(a.drift_tolerance, b.drift_tolerance);
    EXPECT_EQ(a.gamma0_probe, b.gamma0_probe);
}

TEST(Convert, NestedOscillationParamsAreCheckedUnderTheirOwnNameAndNotMixedWithFlatOnes) {
    Limits limits;
    limits.max_samples_per_cycle = 100;
    v1::JobSpec s;
    s.mutable_oscillation()->set_state_id(3);
    s.mutable_oscillation()->mutable_params()->set_omega(0);
    s.mutable_oscillation()->mutable_params()->set_samples_per_cycle(101);
    std::string msg = joined(canonicalize(s, limits));
    for (const char* f : {"spec.oscillation.params.omega = 0", "spec.oscillation.params.samples_per_cycle = 101"})
        EXPECT_NE(msg.find(f), std::string::npos) << f << " missing in: " << msg;
    EXPECT_EQ(msg.find("spec.oscillation.omega"), std::string::npos) << msg;

    v1::JobSpec both;
    both.mutable_oscillation()->set_state_id(3);
    both.mutable_oscillation()->set_omega(0.01);
    both.mutable_oscillation()->mutable_params()->set_cycles_probe(3);
    msg = joined(canonicalize(both, limits));
    EXPECT_NE(msg.find("spec.oscillation.params = set together with flat fields (omega: 0.01)"), std::string::npos)
        << msg;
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

// One validator per concept (issue 15 item 3): a field the API limits more strictly than the core
// has one row in apiLimits(), and that row is what the API applies (just outside it: refused with
// the row's range) and what docs/RELIABILITY.md lists. A field without a row is checked with the
// core's own range alone.
TEST(Convert, ApiLimitsAreOneTableAppliedAndDocumented) {
    std::ifstream in(std::string(SHEARJAM_SOURCE_DIR) + "/docs/RELIABILITY.md");
    const std::string doc{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
    ASSERT_FALSE(doc.empty());
    struct Probe {
        const char* row;
        const char* field;  // as the error names it
        std::function<void(v1::JobSpec&, double)> set;
        bool preparation;
    };
    const std::vector<Probe> probes = {
        {"EngineParams.dt", "spec.preparation.engine.dt",
         [](v1::JobSpec& s, double v) { s.mutable_preparation()->mutable_engine()->set_dt(v); }, true},
        {"EngineParams.max_overlap_fraction", "spec.preparation.engine.max_overlap_fraction",
         [](v1::JobSpec& s, double v) { s.mutable_preparation()->mutable_engine()->set_max_overlap_fraction(v); }, true},
        {"PreparationSpec.phi_initial", "spec.preparation.phi_initial",
         [](v1::JobSpec& s, double v) { s.mutable_preparation()->set_phi_initial(v); }, true},
        {"PreparationSpec.temperature_threshold", "spec.preparation.temperature_threshold",
         [](v1::JobSpec& s, double v) { s.mutable_preparation()->set_temperature_threshold(v); }, true},
        {"PreparationSpec.max_relax_steps", "spec.preparation.max_relax_steps",
         [](v1::JobSpec& s, double v) { s.mutable_preparation()->set_max_relax_steps(static_cast<uint64_t>(v)); }, true},
        {"OscillationSpec.gamma0_initial", "spec.oscillation.gamma0_initial",
         [](v1::JobSpec& s, double v) { s.mutable_oscillation()->set_gamma0_initial(v); }, false},
        {"OscillationSpec.theta", "spec.oscillation.theta",
         [](v1::JobSpec& s, double v) { s.mutable_oscillation()->set_theta(v); }, false},
        {"OscillationParams.gamma0_probe", "spec.oscillation.gamma0_probe",
         [](v1::JobSpec& s, double v) { s.mutable_oscillation()->set_gamma0_probe(v); }, false},
        {"OscillationParams.cycles_initial", "spec.oscillation.cycles_initial",
         [](v1::JobSpec& s, double v) { s.mutable_oscillation()->set_cycles_initial(static_cast<int>(v)); }, false},
        {"OscillationParams.cycles_probe", "spec.oscillation.cycles_probe",
         [](v1::JobSpec& s, double v) { s.mutable_oscillation()->set_cycles_probe(static_cast<int>(v)); }, false},
    };
    std::size_t probed = 0;
    for (const ApiLimit& row : apiLimits()) {
        const std::string range = describeRange(row);
        std::ostringstream docrow;
        docrow << "| `" << row.field << "` | " << range << " |";
        EXPECT_NE(doc.find(docrow.str()), std::string::npos) << "docs/RELIABILITY.md lacks the row " << docrow.str();
        auto it = std::find_if(probes.begin(), probes.end(), [&](const Probe& p) { return p.row == std::string(row.field); });
        if (it == probes.end()) continue;  // phi_targets: below
        ++probed;
        const std::string f = row.field;
        const bool integral = f == "PreparationSpec.max_relax_steps" || f.find(".cycles_") != std::string::npos;
        const double step = integral ? 1.0 : 1e-9 * std::max(1.0, row.hi);
        for (double v : {row.hi + (row.open_hi ? 0.0 : step), row.lo - (row.open_lo ? 0.0 : step)}) {
            if (v < 0 && integral) continue;  // unsigned or not representable: nothing to send
            v1::JobSpec s;
            if (it->preparation) {
                s.mutable_preparation()->set_n(64);
                s.mutable_preparation()->add_phi_targets(0.91);
            } else {
                s.mutable_oscillation()->set_state_id(1);
            }
            it->set(s, v);
            const auto errors = canonicalize(s, Limits{});
            auto e = std::find_if(errors.begin(), errors.end(), [&](const dem::FieldError& x) { return x.field == it->field; });
            ASSERT_NE(e, errors.end()) << row.field << " = " << v << " accepted: " << joined(errors);
            EXPECT_EQ(e->allowed, range) << joined(errors);
        }
    }
    EXPECT_EQ(probed, probes.size());
    // phi_targets: the API's upper bound, the core's lower one (phi_initial).
    v1::JobSpec s;
    s.mutable_preparation()->set_n(64);
    s.mutable_preparation()->add_phi_targets(0.95);
    EXPECT_NE(joined(canonicalize(s, Limits{})).find("phi_targets[0] = 0.95 is out of range: allowed (0, 0.95)"),
              std::string::npos)
        << joined(canonicalize(s, Limits{}));
}

// The fields without an API row get the core's ranges, also in a sweep (which has no per-point
// check before it is expanded): omega, dphi, skin, contact parameters.
TEST(Convert, FieldsWithoutAnApiLimitGetTheCoreRange) {
    v1::JobSpec s;
    auto* w = s.mutable_sweep();
    w->mutable_preparation()->set_n(64);
    w->mutable_preparation()->set_dphi(0.2);
    w->mutable_preparation()->mutable_engine()->set_skin(2);
    w->mutable_preparation()->mutable_contact()->set_mu(101);
    w->mutable_oscillation()->set_omega(1e-9);
    w->add_phis(0.8);
    w->add_gamma0_initials(0.1);
    w->add_thetas(0);
    const std::string msg = joined(canonicalize(s, Limits{}));
    EXPECT_NE(msg.find("spec.sweep.oscillation.omega = 1e-09 is out of range: allowed [1e-8, 1]"),
              std::string::npos) << msg;
    EXPECT_NE(msg.find("spec.sweep.preparation.engine.skin = 2 is out of range: allowed (0, 1]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("spec.sweep.preparation.contact.mu = 101 is out of range: allowed [0, 100]"), std::string::npos) << msg;
    EXPECT_NE(msg.find("spec.sweep.preparation.dphi = 0.2 is out of range: allowed (0, 0.1]"),
              std::string::npos) << msg;
}

// Issue 11 item 5: a spec whose peak strain rate gamma0 omega exceeds docs/VALIDATION.md's
// validated 1e-2 is accepted with a warning; at the bound (with its rounding) there is none.
TEST(Convert, PeakStrainRateAboveTheValidatedBoundWarns) {
    auto osc = [](double g0, double omega) {
        v1::JobSpec s;
        s.mutable_oscillation()->set_state_id(1);
        s.mutable_oscillation()->set_gamma0_initial(g0);
        s.mutable_oscillation()->set_omega(omega);
        EXPECT_TRUE(canonicalize(s, Limits{}).empty()) << joined(canonicalize(s, Limits{}));
        return specWarnings(s);
    };
    EXPECT_TRUE(osc(0.2, 0.05).empty());  // 0.010000000000000002: the bound, rounded
    EXPECT_TRUE(osc(0.5, 0.02).empty());  // the README's main command
    const auto w = osc(1.0, 0.02);        // the README's old Python example, which ended FAILED
    ASSERT_EQ(w.size(), 1u);
    EXPECT_NE(w[0].find("spec.oscillation: the peak strain rate gamma0_I omega = 0.02 exceeds 0.01"), std::string::npos)
        << w[0];
    EXPECT_NE(w[0].find("lower omega to at most 0.01"), std::string::npos) << w[0];
    v1::JobSpec prep;
    prep.mutable_preparation()->set_n(64);
    prep.mutable_preparation()->add_phi_targets(0.8);
    EXPECT_TRUE(specWarnings(prep).empty());
}

// worker.proto once re-declared LoopSample and CycleModuli as WorkerSample and WorkerCycle (the
// noise fields without presence); it now carries the v1 messages. A worker and a daemon of
// different builds must still read each other's PostSamples: the old layout is rebuilt here from
// its declaration, and the bytes go both ways.
TEST(Convert, WorkerMessagesOfEarlierBuildsParse) {
    google::protobuf::FileDescriptorProto file;
    ASSERT_TRUE(google::protobuf::TextFormat::ParseFromString(R"pb(
        name: "old_worker.proto" package: "old" syntax: "proto3"
        message_type { name: "WorkerSample"
          field { name: "seq" number: 1 type: TYPE_UINT64 label: LABEL_OPTIONAL }
          field { name: "cycle" number: 2 type: TYPE_INT32 label: LABEL_OPTIONAL }
          field { name: "t" number: 3 type: TYPE_DOUBLE label: LABEL_OPTIONAL }
          field { name: "gamma" number: 4 type: TYPE_DOUBLE label: LABEL_OPTIONAL }
          field { name: "shear_stress" number: 5 type: TYPE_DOUBLE label: LABEL_OPTIONAL }
          field { name: "pressure" number: 6 type: TYPE_DOUBLE label: LABEL_OPTIONAL } }
        message_type { name: "WorkerCycle"
          field { name: "cycle" number: 1 type: TYPE_INT32 label: LABEL_OPTIONAL }
          field { name: "probe" number: 2 type: TYPE_BOOL label: LABEL_OPTIONAL }
          field { name: "gamma0" number: 3 type: TYPE_DOUBLE label: LABEL_OPTIONAL }
          field { name: "storage_modulus" number: 4 type: TYPE_DOUBLE label: LABEL_OPTIONAL }
          field { name: "loss_modulus" number: 5 type: TYPE_DOUBLE label: LABEL_OPTIONAL }
          field { name: "viscosity" number: 6 type: TYPE_DOUBLE label: LABEL_OPTIONAL }
          field { name: "noise" number: 7 type: TYPE_DOUBLE label: LABEL_OPTIONAL }
          field { name: "pressure_mean" number: 8 type: TYPE_DOUBLE label: LABEL_OPTIONAL }
          field { name: "pressure_spread" number: 9 type: TYPE_DOUBLE label: LABEL_OPTIONAL } }
        message_type { name: "WorkerSamplesRequest"
          field { name: "samples" number: 2 type: TYPE_MESSAGE label: LABEL_REPEATED type_name: ".old.WorkerSample" }
          field { name: "cycles" number: 3 type: TYPE_MESSAGE label: LABEL_REPEATED type_name: ".old.WorkerCycle" } }
    )pb", &file));
    google::protobuf::DescriptorPool pool;
    ASSERT_NE(pool.BuildFile(file), nullptr);
    google::protobuf::DynamicMessageFactory factory(&pool);
    const auto* req_type = pool.FindMessageTypeByName("old.WorkerSamplesRequest");
    std::unique_ptr<google::protobuf::Message> old(factory.GetPrototype(req_type)->New());
    const auto* refl = old->GetReflection();

    const dem::LoopSample sample{41, 3, 12.5, -0.0625, 1.25e-3, 0.5};
    const dem::CycleModuli cycle{3, true, 0.01, 0.75, 0.125, 6.25, 2.5e-4, 0.5, 1e-3};
    auto* s = refl->AddMessage(old.get(), req_type->FindFieldByName("samples"), &factory);
    const double sd[] = {sample.t, sample.gamma, sample.shear_stress, sample.pressure};
    s->GetReflection()->SetUInt64(s, s->GetDescriptor()->FindFieldByNumber(1), sample.seq);
    s->GetReflection()->SetInt32(s, s->GetDescriptor()->FindFieldByNumber(2), sample.cycle);
    for (int k = 0; k < 4; ++k) s->GetReflection()->SetDouble(s, s->GetDescriptor()->FindFieldByNumber(3 + k), sd[k]);
    auto* c = refl->AddMessage(old.get(), req_type->FindFieldByName("cycles"), &factory);
    const double cd[] = {cycle.gamma0, cycle.storage_modulus, cycle.loss_modulus, cycle.viscosity,
                         cycle.noise, cycle.pressure_mean, cycle.pressure_spread};
    c->GetReflection()->SetInt32(c, c->GetDescriptor()->FindFieldByNumber(1), cycle.cycle);
    c->GetReflection()->SetBool(c, c->GetDescriptor()->FindFieldByNumber(2), cycle.probe);
    for (int k = 0; k < 7; ++k) c->GetReflection()->SetDouble(c, c->GetDescriptor()->FindFieldByNumber(3 + k), cd[k]);

    // An old worker's bytes, read by this daemon.
    v1::WorkerSamplesRequest now;
    ASSERT_TRUE(now.ParseFromString(old->SerializeAsString()));
    ASSERT_EQ(now.samples_size(), 1);
    ASSERT_EQ(now.cycles_size(), 1);
    const dem::LoopSample s2 = toCore(now.samples(0));
    EXPECT_EQ(s2.seq, sample.seq);
    EXPECT_EQ(s2.cycle, sample.cycle);
    EXPECT_EQ(s2.t, sample.t);
    EXPECT_EQ(s2.gamma, sample.gamma);
    EXPECT_EQ(s2.shear_stress, sample.shear_stress);
    EXPECT_EQ(s2.pressure, sample.pressure);
    const dem::CycleModuli c2 = toCore(now.cycles(0));
    EXPECT_EQ(c2.cycle, cycle.cycle);
    EXPECT_EQ(c2.probe, cycle.probe);
    EXPECT_EQ(c2.gamma0, cycle.gamma0);
    EXPECT_EQ(c2.storage_modulus, cycle.storage_modulus);
    EXPECT_EQ(c2.loss_modulus, cycle.loss_modulus);
    EXPECT_EQ(c2.viscosity, cycle.viscosity);
    EXPECT_EQ(c2.noise, cycle.noise);
    EXPECT_EQ(c2.pressure_mean, cycle.pressure_mean);
    EXPECT_EQ(c2.pressure_spread, cycle.pressure_spread);

    // This worker's bytes, read by an old daemon: the same fields.
    v1::WorkerSamplesRequest mine;
    toProto(sample, mine.add_samples());
    toProto(cycle, mine.add_cycles());
    std::unique_ptr<google::protobuf::Message> back(factory.GetPrototype(req_type)->New());
    ASSERT_TRUE(back->ParseFromString(mine.SerializeAsString()));
    EXPECT_EQ(back->SerializeAsString(), old->SerializeAsString());

    // An old worker's cycle without noise (0 is not sent without presence) reads as 0.
    v1::CycleModuli quiet;
    quiet.set_cycle(1);
    EXPECT_EQ(toCore(quiet).noise, 0.0);
}
