#include "sample_log.h"

#include <stdexcept>
#include <string>

namespace shearjam {

SampleLog::SampleLog(uint64_t first_seq, std::size_t capacity)
    : m_first(first_seq), m_next(first_seq), m_committed(first_seq), m_capacity(capacity < 1 ? 1 : capacity) {}

void SampleLog::append(const dem::LoopSample& s) {
    bool wake = false;
    {
        std::lock_guard lock(m_mutex);
        if (s.seq != m_next)
            throw std::logic_error("loop sample seq " + std::to_string(s.seq) + " out of order, expected " +
                                   std::to_string(m_next));
        m_ring.push_back(s);
        ++m_next;
        // Evict only what the database already holds; beyond capacity the ring grows rather than
        // lose a sample that a reader could no longer find anywhere.
        while (m_ring.size() > m_capacity && m_ring.front().seq < m_committed) {
            m_ring.pop_front();
            ++m_first;
        }
        wake = !m_targets.empty() && *m_targets.begin() < m_next;
    }
    if (wake) m_cv.notify_all();
}

void SampleLog::markCommitted(uint64_t through) {
    std::lock_guard lock(m_mutex);
    if (through > m_committed) m_committed = through;
    while (m_ring.size() > m_capacity && m_ring.front().seq < m_committed) {
        m_ring.pop_front();
        ++m_first;
    }
}

void SampleLog::finish() {
    {
        std::lock_guard lock(m_mutex);
        m_finished = true;
    }
    m_cv.notify_all();
}

SampleLog::ReadStatus SampleLog::read(uint64_t cursor, std::size_t max, std::vector<dem::LoopSample>& out) const {
    std::lock_guard lock(m_mutex);
    if (cursor < m_first) return ReadStatus::InDatabase;
    for (uint64_t k = cursor - m_first; k < m_ring.size() && max > 0; ++k, --max) out.push_back(m_ring[k]);
    return ReadStatus::Ok;
}

void SampleLog::waitFor(uint64_t cursor, std::chrono::milliseconds timeout) const {
    std::unique_lock lock(m_mutex);
    auto it = m_targets.insert(cursor);
    m_cv.wait_for(lock, timeout, [&] { return m_finished || m_next > cursor; });
    m_targets.erase(it);
}

uint64_t SampleLog::next() const {
    std::lock_guard lock(m_mutex);
    return m_next;
}
uint64_t SampleLog::committed() const {
    std::lock_guard lock(m_mutex);
    return m_committed;
}
bool SampleLog::finished() const {
    std::lock_guard lock(m_mutex);
    return m_finished;
}
std::size_t SampleLog::retained() const {
    std::lock_guard lock(m_mutex);
    return m_ring.size();
}

std::shared_ptr<SampleLog> SampleHub::open(uint64_t job_id, uint64_t first_seq) {
    auto log = std::make_shared<SampleLog>(first_seq, m_capacity);
    {
        std::lock_guard lock(m_mutex);
        m_logs[job_id] = log;
        ++m_version;
    }
    m_cv.notify_all();
    return log;
}

std::shared_ptr<SampleLog> SampleHub::get(uint64_t job_id) const {
    std::lock_guard lock(m_mutex);
    auto it = m_logs.find(job_id);
    return it == m_logs.end() ? nullptr : it->second;
}

void SampleHub::close(uint64_t job_id, const std::shared_ptr<SampleLog>& log) {
    {
        std::lock_guard lock(m_mutex);
        auto it = m_logs.find(job_id);
        if (it != m_logs.end() && it->second == log) m_logs.erase(it);
        ++m_version;
    }
    m_cv.notify_all();
}

void SampleHub::waitForChange(uint64_t seen, std::chrono::milliseconds timeout) const {
    std::unique_lock lock(m_mutex);
    m_cv.wait_for(lock, timeout, [&] { return m_version != seen; });
}

uint64_t SampleHub::version() const {
    std::lock_guard lock(m_mutex);
    return m_version;
}

}  // namespace shearjam
