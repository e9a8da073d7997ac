// The queue on its own (specs are opaque bytes here): priorities, FIFO, dependencies, dedup,
// cancellation, leases and recovery, sweep state.
#include <gtest/gtest.h>

#include "queue.h"
#include "temp_dir.h"

using namespace shearjam;
using namespace std::chrono_literals;

namespace {

NewJob job(const std::string& spec, JobKind kind = JobKind::Preparation) {
    NewJob j;
    j.kind = kind;
    j.spec = [spec](const std::vector<uint64_t>&) { return spec; };
    return j;
}

uint64_t submitOne(JobQueue& q, const std::string& spec, int priority = 0, std::vector<uint64_t> deps = {},
                   bool force = false, bool* dedup = nullptr) {
    SubmitPlan p;
    p.priority = priority;
    p.force_rerun = force;
    p.jobs.push_back(job(spec));
    p.jobs[0].depends_on = deps;
    auto o = q.submit(p);
    if (dedup) *dedup = o.deduplicated[0];
    return o.ids[0];
}

void finish(Store& s, uint64_t id, JobState st, const std::string& err = "") {
    s.write([&](Connection& c) { JobQueue::setTerminal(c, id, st, err); }).get();
}

struct QueueTest : ::testing::Test {
    test::TempDir dir;
    Store store{dir.file("q.db")};
    JobQueue queue{store, "test-engine", 100};
};

}  // namespace

TEST_F(QueueTest, HigherPriorityFirstThenFifo) {
    uint64_t a = submitOne(queue, "a", 0), b = submitOne(queue, "b", 5), c = submitOne(queue, "c", 5),
             d = submitOne(queue, "d", 0);
    std::vector<uint64_t> order;
    while (auto j = queue.lease("w", 1000ms)) order.push_back(j->id);
    EXPECT_EQ(order, (std::vector<uint64_t>{b, c, a, d}));
    auto row = queue.get(b);
    EXPECT_EQ(row->state, JobState::Running);
    EXPECT_EQ(row->attempts, 1);
    EXPECT_EQ(row->lease_owner, "w");
    EXPECT_GT(row->lease_expires_ms, row->lease_heartbeat_ms);
}

TEST_F(QueueTest, DependentWaitsForItsDependencyAndFailsWithIt) {
    uint64_t first = submitOne(queue, "first");
    uint64_t second = submitOne(queue, "second", 10, {first});
    auto j = queue.lease("w", 1000ms);
    ASSERT_TRUE(j);
    EXPECT_EQ(j->id, first);  // the higher-priority dependent is blocked
    EXPECT_FALSE(queue.lease("w", 1000ms));
    finish(store, first, JobState::Failed, "boom");
    auto row = queue.get(second);
    EXPECT_EQ(row->state, JobState::Failed);
    EXPECT_NE(row->error.find("dependency job " + std::to_string(first) + " failed"), std::string::npos) << row->error;

    uint64_t third = submitOne(queue, "third");
    uint64_t fourth = submitOne(queue, "fourth", 0, {third});
    ASSERT_EQ(queue.lease("w", 1000ms)->id, third);
    finish(store, third, JobState::Succeeded);
    ASSERT_EQ(queue.lease("w", 1000ms)->id, fourth);
}

TEST_F(QueueTest, DeduplicatesUnlessForcedOrFailed) {
    bool dedup = false;
    uint64_t a = submitOne(queue, "same", 0, {}, false, &dedup);
    EXPECT_FALSE(dedup);
    EXPECT_EQ(submitOne(queue, "same", 0, {}, false, &dedup), a);
    EXPECT_TRUE(dedup);
    uint64_t forced = submitOne(queue, "same", 0, {}, true, &dedup);
    EXPECT_NE(forced, a);
    EXPECT_FALSE(dedup);
    finish(store, a, JobState::Failed, "x");
    finish(store, forced, JobState::Failed, "x");
    EXPECT_NE(submitOne(queue, "same", 0, {}, false, &dedup), a);  // failed jobs are never reused
    EXPECT_FALSE(dedup);
    // Another engine version does not match.
    JobQueue other(store, "other-engine", 100);
    EXPECT_FALSE(other.submit([] {
                          SubmitPlan p;
                          p.jobs.push_back(job("same"));
                          return p;
                      }())
                     .deduplicated[0]);
}

TEST_F(QueueTest, CancelQueuedAtOnceRunningByRequest) {
    uint64_t a = submitOne(queue, "a"), b = submitOne(queue, "b"), c = submitOne(queue, "c", 0, {b});
    ASSERT_EQ(queue.lease("w", 1000ms)->id, a);
    EXPECT_EQ(queue.cancel(a), std::vector<uint64_t>{a});  // running: the executor must stop it
    EXPECT_TRUE(queue.get(a)->cancel_requested);
    EXPECT_TRUE(queue.cancel(b).empty());
    EXPECT_EQ(queue.get(b)->state, JobState::Cancelled);
    EXPECT_EQ(queue.get(c)->state, JobState::Failed);
    EXPECT_NE(queue.get(c)->error.find("was cancelled"), std::string::npos);
}

// SetPriority's queue side: a job raised above an earlier one is leased first; a running or
// finished job keeps its priority (nothing written); a sweep takes its queued points with it.
TEST_F(QueueTest, RaisedPriorityIsLeasedFirstAndOnlyQueuedJobsChange) {
    uint64_t a = submitOne(queue, "a"), b = submitOne(queue, "b"), c = submitOne(queue, "c");
    EXPECT_FALSE(queue.setPriority(999, 5));
    auto ch = queue.setPriority(c, 5);
    ASSERT_TRUE(ch);
    EXPECT_EQ(ch->changed, 1);
    EXPECT_EQ(queue.get(c)->priority, 5);
    ASSERT_EQ(queue.lease("w", 1000ms)->id, c);  // raised above a and b, which came first
    ch = queue.setPriority(c, -5);
    ASSERT_TRUE(ch);
    EXPECT_EQ(ch->state, JobState::Running);
    EXPECT_EQ(ch->changed, 0);
    EXPECT_EQ(queue.get(c)->priority, 5);
    ASSERT_TRUE(queue.setPriority(a, -1));  // lowered below b
    EXPECT_EQ(queue.lease("w", 1000ms)->id, b);
    finish(store, b, JobState::Succeeded);
    ch = queue.setPriority(b, 9);
    EXPECT_EQ(ch->state, JobState::Succeeded);
    EXPECT_EQ(ch->changed, 0);
    EXPECT_EQ(queue.get(b)->priority, 0);
    EXPECT_EQ(queue.lease("w", 1000ms)->id, a);

    SubmitPlan p;
    p.jobs.push_back(job("sweep", JobKind::Sweep));
    p.jobs.push_back(job("prep"));
    p.jobs[1].parent = 0;
    auto point = job("point", JobKind::Oscillation);
    point.parent = 0;
    point.depends_on_plan = {1};
    p.jobs.push_back(point);
    auto o = queue.submit(p);
    const uint64_t other = submitOne(queue, "other", 3);
    ch = queue.setPriority(o.ids[0], 4);
    ASSERT_TRUE(ch);
    EXPECT_EQ(ch->kind, JobKind::Sweep);
    EXPECT_EQ(ch->changed, 3);  // the sweep, its preparation and its point
    for (uint64_t id : o.ids) EXPECT_EQ(queue.get(id)->priority, 4);
    EXPECT_EQ(queue.lease("w", 1000ms)->id, o.ids[1]);  // ahead of `other` (3)
    EXPECT_EQ(queue.lease("w", 1000ms)->id, other);     // the point waits for its preparation
}

TEST_F(QueueTest, RecoverRequeuesJobsOfADeadDaemon) {
    uint64_t a = submitOne(queue, "a"), b = submitOne(queue, "b");
    queue.lease("local/host/1/0", 60000ms);
    queue.lease("slurm/42", 60000ms);  // a live remote lease is left alone
    EXPECT_EQ(queue.recover("local/"), 1);
    EXPECT_EQ(queue.get(a)->state, JobState::Queued);
    EXPECT_EQ(queue.get(a)->attempts, 1);
    EXPECT_EQ(queue.get(b)->state, JobState::Running);
    auto again = queue.lease("local/host/2/0", 60000ms);
    ASSERT_TRUE(again);
    EXPECT_EQ(again->id, a);
    EXPECT_EQ(again->attempts, 2);
}

TEST_F(QueueTest, ExpiredRemoteLeaseIsRequeued) {
    uint64_t a = submitOne(queue, "a");
    // A lease that expired a second ago (negative ttl): no waiting, no clock race.
    queue.lease("slurm/7", -1000ms);
    EXPECT_EQ(queue.requeueExpired("local/me/"), 1);
    EXPECT_EQ(queue.get(a)->state, JobState::Queued);
}

TEST_F(QueueTest, FullQueueRefusesAndStoresNothing) {
    JobQueue small(store, "test-engine", 2);
    submitOne(small, "1");
    submitOne(small, "2");
    EXPECT_THROW(submitOne(small, "3"), QueueFull);
    EXPECT_EQ(small.list(JobFilter{}).size(), 2u);
}

TEST_F(QueueTest, SweepStateFollowsItsMembers) {
    SubmitPlan p;
    p.jobs.push_back(job("sweep", JobKind::Sweep));
    p.jobs.push_back(job("prep"));
    p.jobs[1].parent = 0;
    for (int k = 0; k < 2; ++k) {
        auto child = job("point" + std::to_string(k), JobKind::Oscillation);
        child.parent = 0;
        child.depends_on_plan = {1};
        p.jobs.push_back(child);
    }
    auto o = queue.submit(p);
    uint64_t sweep = o.ids[0];
    EXPECT_EQ(queue.members(sweep), (std::vector<uint64_t>{o.ids[1], o.ids[2], o.ids[3]}));
    EXPECT_EQ(queue.get(o.ids[2])->depends_on, std::vector<uint64_t>{o.ids[1]});
    EXPECT_EQ(queue.get(sweep)->state, JobState::Queued);
    auto prep = queue.lease("w", 1000ms);
    ASSERT_EQ(prep->id, o.ids[1]);
    EXPECT_EQ(queue.get(sweep)->state, JobState::Running);
    finish(store, prep->id, JobState::Succeeded);
    for (int k = 0; k < 2; ++k) finish(store, queue.lease("w", 1000ms)->id, JobState::Succeeded);
    EXPECT_EQ(queue.get(sweep)->state, JobState::Succeeded);
    // The same sweep again: the whole thing is deduplicated.
    auto again = queue.submit(p);
    EXPECT_TRUE(again.deduplicated[0]);
    EXPECT_EQ(again.ids[0], sweep);
}

// issue 11.3: a job submitted after a dependency that already failed (or was cancelled) can never
// run: it fails at once, naming that dependency, and so does the chain behind it.
TEST_F(QueueTest, DependingOnAFailedOrCancelledJobFailsAtOnceNamingIt) {
    uint64_t bad = submitOne(queue, "bad");
    finish(store, bad, JobState::Failed, "boom");
    uint64_t late = submitOne(queue, "late", 0, {bad});
    auto row = queue.get(late);
    EXPECT_EQ(row->state, JobState::Failed);
    EXPECT_EQ(row->error, "dependency job " + std::to_string(bad) + " failed");
    uint64_t chained = submitOne(queue, "chained", 0, {late});
    EXPECT_EQ(queue.get(chained)->state, JobState::Failed);

    uint64_t gone = submitOne(queue, "gone");
    queue.cancel(gone);
    uint64_t after = submitOne(queue, "after", 0, {gone});
    row = queue.get(after);
    EXPECT_EQ(row->state, JobState::Failed);
    EXPECT_EQ(row->error, "dependency job " + std::to_string(gone) + " was cancelled");
    EXPECT_FALSE(queue.lease("w", 1000ms));  // nothing runnable was left behind
}

// issue 11.3: the dependencies belong to the dedup key. The same spec after another dependency is
// another job (so a resubmission never returns a job stuck behind a dead dependency); the same
// spec with the same dependencies, in any order, is the same job.
TEST_F(QueueTest, DependenciesArePartOfTheDedupKey) {
    uint64_t a = submitOne(queue, "a"), b = submitOne(queue, "b");
    bool dedup = true;
    uint64_t x = submitOne(queue, "x", 0, {a, b}, false, &dedup);
    EXPECT_FALSE(dedup);
    EXPECT_EQ(submitOne(queue, "x", 0, {b, a}, false, &dedup), x);
    EXPECT_TRUE(dedup);
    uint64_t y = submitOne(queue, "x", 0, {a}, false, &dedup);
    EXPECT_FALSE(dedup);
    EXPECT_NE(y, x);
    uint64_t z = submitOne(queue, "x", 0, {}, false, &dedup);
    EXPECT_FALSE(dedup);
    EXPECT_NE(z, y);
    EXPECT_EQ(submitOne(queue, "x", 0, {}, false, &dedup), z);
    EXPECT_TRUE(dedup);
}
