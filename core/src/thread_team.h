// A fixed team of threads for the step loop. The caller is member 0; members 1..n-1 are
// persistent std::threads. Waits spin briefly and then sleep on the atomic (futex), so that on a
// busy, shared machine a descheduled member costs its partner a sleep, not a spinning core
// (libgomp's default barrier spins and made 2 threads 8x slower than 1 under load here).
#pragma once

#include <atomic>
#include <cstdint>
#include <thread>
#include <vector>

#if defined(__x86_64__) || defined(__i386__)
#include <immintrin.h>
#endif

namespace dem {

class ThreadTeam {
public:
    explicit ThreadTeam(int size) : m_size(size) {
        for (int t = 1; t < size; ++t) m_workers.emplace_back([this, t] { workerLoop(t); });
    }
    ~ThreadTeam() {
        m_stop.store(true, std::memory_order_release);
        m_generation.fetch_add(1, std::memory_order_acq_rel);
        m_generation.notify_all();
        for (auto& w : m_workers) w.join();
    }
    ThreadTeam(const ThreadTeam&) = delete;
    ThreadTeam& operator=(const ThreadTeam&) = delete;

    int size() const { return m_size; }

    // Runs task(member, size) on every member and returns when all have finished.
    template <class Task>
    void run(Task& task) {
        m_fn = [](void* ctx, int t, int n) { (*static_cast<Task*>(ctx))(t, n); };
        m_ctx = &task;
        m_remaining.store(m_size - 1, std::memory_order_relaxed);
        m_generation.fetch_add(1, std::memory_order_acq_rel);
        m_generation.notify_all();
        task(0, m_size);
        for (int r; (r = m_remaining.load(std::memory_order_acquire)) != 0;) waitWhile(m_remaining, r);
    }

private:
    static void relax() {
#if defined(__x86_64__) || defined(__i386__)
        _mm_pause();
#endif
    }
    // Returns once `a` no longer holds `old`: spin ~ tens of microseconds, then sleep.
    template <class T>
    static void waitWhile(std::atomic<T>& a, T old) {
        for (int k = 0; k < 4000; ++k) {
            if (a.load(std::memory_order_acquire) != old) return;
            relax();
        }
        while (a.load(std::memory_order_acquire) == old) a.wait(old, std::memory_order_acquire);
    }

    void workerLoop(int t) {
        uint32_t seen = 0;
        while (true) {
            waitWhile(m_generation, seen);
            seen = m_generation.load(std::memory_order_acquire);
            if (m_stop.load(std::memory_order_acquire)) return;
            m_fn(m_ctx, t, m_size);
            if (m_remaining.fetch_sub(1, std::memory_order_acq_rel) == 1) m_remaining.notify_one();
        }
    }

    const int m_size;
    std::vector<std::thread> m_workers;
    void (*m_fn)(void*, int, int) = nullptr;
    void* m_ctx = nullptr;
    std::atomic<uint32_t> m_generation{0};  // 32-bit: wait/notify map straight onto a futex
    std::atomic<int> m_remaining{0};
    std::atomic<bool> m_stop{false};
};

}  // namespace dem
