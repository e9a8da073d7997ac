// Crash safety through a stop/restart: a daemon stopped mid-job checkpoints it; a new daemon on
// the same database resumes it from that checkpoint, and its results, per-cycle moduli and loop
// samples equal those of an uninterrupted run bit for bit.
#include "server_fixture.h"
#include "store.h"

using namespace shearjam;
using namespace shearjam::test;

TEST(Resume, StoppedMidJobResumesOnRestartAndMatchesAnUninterruptedRun) {
    TempDir dir;
    const std::string db = dir.file("resume.db");
    v1::JobSpec spec;
    uint64_t job_id = 0;
    {
        Daemon a(testOptions(db));
        a.start();
        v1::JobSpec prep;
        *prep.mutable_preparation() = smallPreparation({0.80});
        auto p = waitTerminal(a.stub(), submitOk(a.stub(), prep).id());
        ASSERT_EQ(p.state(), v1::JOB_STATE_SUCCEEDED) << p.error();
        // Long enough (40 cycles) to be caught in the middle.
        *spec.mutable_oscillation() = smallOscillation(p.id(), 0.80, 20, 20, 0.1, 0.3, 16);
        spec.mutable_oscillation()->set_omega(0.05);
        job_id = submitOk(a.stub(), spec).id();
        auto j = waitUntil(a.stub(), job_id, [](const v1::Job& j) {
            return j.state() == v1::JOB_STATE_SUCCEEDED || j.samples_stored() >= 16 * 6;
        });
        ASSERT_EQ(j.state(), v1::JOB_STATE_RUNNING) << "the job finished before it could be interrupted";
        // How fast it stops is a speed, not a test's business (ctest's timeout catches a hang);
        // what it leaves behind is checked below.
        a.stop();
    }
    uint64_t checkpoint_seq = 0;
    {
        // What the record holds between the two daemons: the job queued again, with a checkpoint.
        Store s(db);
        auto r = s.read();
        auto q = r->prepare("SELECT j.state, j.attempts, c.next_seq FROM jobs j JOIN checkpoints c ON c.job_id = j.id WHERE j.id = ?");
        q->bind(1, job_id);
        ASSERT_TRUE(q->step()) << "no checkpoint stored for the interrupted job";
        EXPECT_EQ(q->getInt(0), 1);  // QUEUED
        EXPECT_EQ(q->getInt(1), 1);
        checkpoint_seq = static_cast<uint64_t>(q->getInt(2));
        EXPECT_GT(checkpoint_seq, 0u);
    }
    Daemon b(testOptions(db));
    b.start();
    auto resumed = waitTerminal(b.stub(), job_id);
    ASSERT_EQ(resumed.state(), v1::JOB_STATE_SUCCEEDED) << resumed.error();
    EXPECT_EQ(resumed.attempts(), 2);

    auto fresh = waitTerminal(b.stub(), submitOk(b.stub(), spec, /*force_rerun=*/true).id());
    ASSERT_EQ(fresh.state(), v1::JOB_STATE_SUCCEEDED) << fresh.error();
    EXPECT_EQ(fresh.attempts(), 1);
    expectSameResult(resultOf(b.stub(), job_id), resultOf(b.stub(), fresh.id()));
    auto s1 = streamLoop(b.stub(), job_id, 0, true);
    auto s2 = streamLoop(b.stub(), fresh.id(), 0, true);
    EXPECT_EQ(s1.size(), 40u * 16u);
    expectSameSamples(s1, s2);
}
