// The in-memory sample ring: contiguous seqs, eviction only of committed samples, wakeups.
#include <gtest/gtest.h>

#include <thread>

#include "sample_log.h"

using namespace shearjam;

namespace {
dem::LoopSample sample(uint64_t seq) {
    dem::LoopSample s;
    s.seq = seq;
    s.gamma = 0.001 * static_cast<double>(seq);
    return s;
}
}  // namespace

TEST(SampleLog, NeverEvictsUncommittedSamples) {
    SampleLog log(0, 4);
    for (uint64_t k = 0; k < 10; ++k) log.append(sample(k));
    EXPECT_EQ(log.retained(), 10u);  // nothing committed: the ring grows past its capacity
    std::vector<dem::LoopSample> out;
    EXPECT_EQ(log.read(0, 100, out), SampleLog::ReadStatus::Ok);
    ASSERT_EQ(out.size(), 10u);
    for (uint64_t k = 0; k < 10; ++k) EXPECT_EQ(out[k].seq, k);

    log.markCommitted(7);  // 0..6 are in the database
    EXPECT_EQ(log.retained(), 4u);
    out.clear();
    EXPECT_EQ(log.read(5, 100, out), SampleLog::ReadStatus::InDatabase);
    EXPECT_EQ(log.read(6, 100, out), SampleLog::ReadStatus::Ok);
    ASSERT_EQ(out.size(), 4u);
    EXPECT_EQ(out.front().seq, 6u);
    EXPECT_EQ(out.back().seq, 9u);
}

TEST(SampleLog, ResumedRunStartsAtItsCheckpointSeq) {
    SampleLog log(300, 8);
    std::vector<dem::LoopSample> out;
    EXPECT_EQ(log.read(0, 10, out), SampleLog::ReadStatus::InDatabase);
    EXPECT_EQ(log.read(300, 10, out), SampleLog::ReadStatus::Ok);
    EXPECT_TRUE(out.empty());
    EXPECT_THROW(log.append(sample(299)), std::logic_error);
    log.append(sample(300));
    EXPECT_EQ(log.next(), 301u);
}

TEST(SampleLog, WaitWakesOnAppendAndOnFinish) {
    // The waits' timeouts are far beyond ctest's: they return only by being woken (a missed
    // wake-up hangs and ctest's timeout reports it), whatever the machine's load. The producer's
    // pauses only make it likely that the consumer is already waiting; nothing depends on them.
    SampleLog log(0, 8);
    std::thread producer([&] {
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        log.append(sample(0));
        std::this_thread::sleep_for(std::chrono::milliseconds(20));
        log.finish();
    });
    log.waitFor(0, std::chrono::hours(1));
    EXPECT_EQ(log.next(), 1u);
    log.waitFor(1, std::chrono::hours(1));
    EXPECT_TRUE(log.finished());
    producer.join();
}

TEST(SampleHub, CloseKeepsTheLogAliveForItsReaders) {
    SampleHub hub(16);
    auto log = hub.open(7, 0);
    log->append(sample(0));
    auto reader = hub.get(7);
    ASSERT_EQ(reader, log);
    hub.close(7, log);
    EXPECT_EQ(hub.get(7), nullptr);
    std::vector<dem::LoopSample> out;
    EXPECT_EQ(reader->read(0, 10, out), SampleLog::ReadStatus::Ok);
    EXPECT_EQ(out.size(), 1u);
}
