// Per-job in-memory log of recent loop samples, so that StreamLoop can follow a running job live
// after replaying what the database holds (STYLE.md §7).
//
// Invariants: the ring holds the contiguous sequence numbers [first, next); it evicts a sample only
// once it is committed to the database and only beyond its capacity. Hence every seq < first is in
// the database, and a reader at `cursor` either finds it in the ring or (cursor < first) in the
// database: the handoff has no gap, and sequence numbers make it free of duplicates.
#pragma once

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <map>
#include <set>
#include <memory>
#include <mutex>
#include <vector>

#include "dem/protocols.h"

namespace shearjam {

class SampleLog {
public:
    SampleLog(uint64_t first_seq, std::size_t capacity);

    // Run thread: a new sample; seq must be next().
    void append(const dem::LoopSample& s);
    // Writer thread: every seq < through is committed.
    void markCommitted(uint64_t through);
    // The run ended (finished, failed, cancelled or stopped); no more appends.
    void finish();

    enum class ReadStatus { Ok, InDatabase };
    // Copies up to `max` samples with seq >= cursor into `out`. InDatabase when cursor is older than
    // the ring (read the database from cursor first).
    ReadStatus read(uint64_t cursor, std::size_t max, std::vector<dem::LoopSample>& out) const;
    // Waits until a sample with seq >= cursor exists, the log finished, or the timeout passed.
    // Appends wake only waiters whose sample has arrived (no wakeup per sample for a reader that
    // waits for a batch).
    void waitFor(uint64_t cursor, std::chrono::milliseconds timeout) const;

    uint64_t next() const;
    uint64_t committed() const;
    bool finished() const;
    std::size_t retained() const;

private:
    mutable std::mutex m_mutex;
    mutable std::condition_variable m_cv;
    std::deque<dem::LoopSample> m_ring;
    uint64_t m_first;  // seq of m_ring.front() (== m_next when empty)
    uint64_t m_next;
    uint64_t m_committed;
    std::size_t m_capacity;
    bool m_finished = false;
    mutable std::multiset<uint64_t> m_targets;  // the seq each waiter waits for
};

// The logs of the jobs running in this process.
class SampleHub {
public:
    explicit SampleHub(std::size_t capacity = 8192) : m_capacity(capacity) {}
    // A new log for a run starting at first_seq (replaces an earlier one of the same job).
    std::shared_ptr<SampleLog> open(uint64_t job_id, uint64_t first_seq);
    std::shared_ptr<SampleLog> get(uint64_t job_id) const;
    // Drops the log once all its samples are committed (readers holding it keep it alive).
    void close(uint64_t job_id, const std::shared_ptr<SampleLog>& log);
    // Waits until some log is opened or the timeout passed.
    void waitForChange(uint64_t seen_version, std::chrono::milliseconds timeout) const;
    uint64_t version() const;

private:
    std::size_t m_capacity;
    mutable std::mutex m_mutex;
    mutable std::condition_variable m_cv;
    std::map<uint64_t, std::shared_ptr<SampleLog>> m_logs;
    uint64_t m_version = 0;
};

}  // namespace shearjam
