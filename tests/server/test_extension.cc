// Extending a preparation (MODEL.md §7, §11; issue 13 item 3): a new preparation job with a stored
// preparation's spec but a further target gets, in the transaction that inserts it, a first
// checkpoint at the latest usable stored state below its target; a job that is deduplicated gets
// none, and with no usable state (none below the target) it starts from the placement.
#include <gtest/gtest.h>

#include "convert.h"
#include "dem/codec.h"
#include "executor.h"
#include "queue.h"
#include "temp_dir.h"

using namespace shearjam;

namespace {

v1::PreparationSpec prepSpec(std::vector<double> targets) {
    v1::JobSpec s;
    auto* p = s.mutable_preparation();
    p->set_n(64);
    p->set_seed(3);
    p->set_dphi(5e-3);
    for (double t : targets) p->add_phi_targets(t);
    EXPECT_TRUE(canonicalize(s, Limits{}).empty());
    return s.preparation();
}

struct ExtensionTest : ::testing::Test {
    test::TempDir dir;
    Store store{dir.file("x.db")};
    JobQueue queue{store, "test-engine", 100};

    uint64_t submit(const v1::PreparationSpec& p, std::function<void(Connection&, uint64_t)> on_insert = {}) {
        v1::JobSpec s;
        *s.mutable_preparation() = p;
        NewJob j;
        j.kind = JobKind::Preparation;
        const std::string bytes = canonicalBytes(s);
        j.spec = [bytes](const std::vector<uint64_t>&) { return bytes; };
        j.on_insert = std::move(on_insert);
        SubmitPlan plan;
        plan.jobs.push_back(j);
        return queue.submit(plan).ids[0];
    }
};

}  // namespace

TEST_F(ExtensionTest, ANewPreparationStartsFromTheLatestStoredStateBelowItsTarget) {
    // The source: a compression run here, its states stored as a preparation job stores them.
    const v1::PreparationSpec source_spec = prepSpec({0.77, 0.79});
    const uint64_t source = submit(source_spec);
    dem::RelaxationRecord last;
    dem::PreparationCallbacks cb;
    cb.on_increment = [&](const dem::CompressionIncrement& c) { last = c.relaxation; };
    std::map<double, dem::WorldState> states;
    cb.on_prepared = [&](double phi, const dem::WorldState& st) {
        states[phi] = st;
        store.write([&](Connection& c) { saveRunState(c, StateOrigin::Prepared, source, phi, st, 0, 0, dem::encodeState(st), &last); })
            .get();
    };
    ASSERT_EQ(dem::prepare(toCore(source_spec, 1), cb, nullptr), dem::RunStatus::Finished);

    // An extension to 0.80 continues from 0.79 (increment 8 of 5e-3 from 0.75).
    const v1::PreparationSpec ext = prepSpec({0.80});
    std::optional<double> from;
    const uint64_t id = submit(ext, [&](Connection& c, uint64_t job) { from = startFromStoredState(c, job, ext, {source}); });
    ASSERT_TRUE(from);
    EXPECT_EQ(*from, 0.79);
    auto ck = loadCheckpoint(store, id);
    ASSERT_TRUE(ck);
    const dem::PreparationCheckpoint c = dem::decodePreparationCheckpoint(*ck);
    EXPECT_EQ(c.increments_done, 8u);
    EXPECT_TRUE(c.relaxed);
    EXPECT_EQ(c.targets_emitted, 0u);
    EXPECT_EQ(dem::encodeState(c.world), dem::encodeState(states.at(0.79)));

    // The same spec again is deduplicated: no second job, its checkpoint untouched.
    bool called = false;
    EXPECT_EQ(submit(ext, [&](Connection&, uint64_t) { called = true; }), id);
    EXPECT_FALSE(called);

    // Nothing stored below the target: no checkpoint, the job compresses from the placement.
    const v1::PreparationSpec low = prepSpec({0.76});
    const uint64_t fresh = submit(low, [&](Connection& c, uint64_t job) { from = startFromStoredState(c, job, low, {source}); });
    EXPECT_FALSE(from);
    EXPECT_FALSE(loadCheckpoint(store, fresh));
}
