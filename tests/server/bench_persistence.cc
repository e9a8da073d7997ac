// Cost of persistence and streaming: the same oscillation run (a) bare, OscillationRun with no
// callbacks, and (b) as a shearjamd job (loop samples batched to SQLite, per-cycle moduli,
// checkpoints every cycle, progress/heartbeats, final state and results) with one live StreamLoop
// subscriber. Runs alternate a, b, a, b, ... in one process so that both see the same machine
// load; the report gives the median of each and the overhead (b - a) / a, for the wall time of the
// run and for the CPU time of the whole process during it (robust to other processes' load).
//
//   bench_persistence [N=512] [cycles=4] [omega=0.01] [samples_per_cycle=256] [repeats=3] [streams=1] [checkpoint_every_cycles=1]
#include <grpcpp/grpcpp.h>
#include <spdlog/spdlog.h>

#include <sys/resource.h>

#include <algorithm>
#include <atomic>
#include <ctime>
#include <chrono>
#include <cstdio>
#include <filesystem>
#include <thread>

#include "dem/codec.h"
#include "dem/protocols.h"
#include "server.h"
#include "shearjam/v1/shearjam.grpc.pb.h"

namespace v1 = shearjam::v1;
using Clock = std::chrono::steady_clock;

namespace {

// CPU seconds of the whole process (all threads: run, writer, gRPC, the stream's reader).
double processCpu() {
    rusage u{};
    getrusage(RUSAGE_SELF, &u);
    return static_cast<double>(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * static_cast<double>(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

double threadCpu() {
    timespec ts{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

double median(std::vector<double> v) {
    std::sort(v.begin(), v.end());
    return v.size() % 2 ? v[v.size() / 2] : 0.5 * (v[v.size() / 2 - 1] + v[v.size() / 2]);
}

v1::Job waitDone(v1::ShearJam::Stub& stub, uint64_t id) {
    while (true) {
        grpc::ClientContext ctx;
        v1::GetJobRequest r;
        r.set_job_id(id);
        v1::Job j;
        stub.GetJob(&ctx, r, &j);
        if (j.state() >= v1::JOB_STATE_SUCCEEDED) return j;
        // A patient client: its polling is not the cost of the run (the timing comes from the
        // job record). The live stream, when there is one, ends with the job anyway.
        std::this_thread::sleep_for(std::chrono::milliseconds(1000));
    }
}

}  // namespace

int main(int argc, char** argv) {
    const uint64_t n = argc > 1 ? std::stoull(argv[1]) : 512;
    const int cycles = argc > 2 ? std::stoi(argv[2]) : 4;
    const double omega = argc > 3 ? std::stod(argv[3]) : 0.01;
    const int samples = argc > 4 ? std::stoi(argv[4]) : 256;
    const int repeats = argc > 5 ? std::stoi(argv[5]) : 3;
    const int streams = argc > 6 ? std::stoi(argv[6]) : 1;
    const int checkpoint_every = argc > 7 ? std::stoi(argv[7]) : 1;
    spdlog::set_level(spdlog::level::warn);

    auto dir = std::filesystem::temp_directory_path() / ("shearjam-bench-" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    shearjam::ServerOptions o;
    o.listen = "";
    o.db = (dir / "bench.db").string();
    o.workers = 1;
    o.threads_per_job = 1;
    o.checkpoint_every_cycles = checkpoint_every;
    o.limits.max_n = 1'000'000;
    shearjam::Server server(o);
    server.start();
    auto stub = v1::ShearJam::NewStub(server.inProcessChannel());

    // One preparation shared by every run.
    v1::SubmitJobRequest prep;
    auto* p = prep.mutable_spec()->mutable_preparation();
    p->set_n(n);
    p->set_dphi(5e-3);
    p->add_phi_targets(0.80);
    v1::SubmitJobResponse pr;
    {
        grpc::ClientContext ctx;
        if (!stub->SubmitJob(&ctx, prep, &pr).ok()) return 1;
    }
    auto pj = waitDone(*stub, pr.job().id());
    if (pj.state() != v1::JOB_STATE_SUCCEEDED) {
        std::fprintf(stderr, "preparation failed: %s\n", pj.error().c_str());
        return 1;
    }
    v1::GetStateResponse st;
    {
        grpc::ClientContext ctx;
        v1::GetStateRequest r;
        r.mutable_state()->mutable_prepared()->set_job_id(pj.id());
        r.mutable_state()->mutable_prepared()->set_phi(0.80);
        stub->GetState(&ctx, r, &st);
    }
    const dem::WorldState prepared = dem::decodeState(st.native());

    v1::OscillationSpec os;
    os.mutable_preparation()->set_job_id(pj.id());
    os.mutable_preparation()->set_phi(0.80);
    os.set_gamma0_initial(0.1);
    os.set_gamma0_probe(1e-3);
    os.set_omega(omega);
    os.set_cycles_initial(cycles / 2);
    os.set_cycles_probe(cycles - cycles / 2);
    os.set_samples_per_cycle(samples);
    dem::OscillationSpec core;
    core.gamma0_initial = 0.1;
    core.gamma0_probe = 1e-3;
    core.omega = omega;
    core.cycles_initial = cycles / 2;
    core.cycles_probe = cycles - cycles / 2;
    core.samples_per_cycle = samples;

    std::vector<double> bare, daemon, bare_cpu, daemon_cpu, daemon_side_cpu;
    uint64_t steps = 0, streamed = 0, bare_steps = 0;
    double bare_g = 0;
    bool identical = true;
    for (int r = 0; r < repeats; ++r) {
        {
            // On a thread of its own, as the daemon's workers run jobs.
            const double c0 = processCpu();
            std::thread t([&] {
                auto t0 = Clock::now();
                dem::OscillationRun run(core, prepared, 1);
                run.run(dem::OscillationCallbacks{});
                bare.push_back(std::chrono::duration<double>(Clock::now() - t0).count());
                steps = run.result().steps;
                bare_g = run.result().storage_modulus;
                bare_steps = run.result().steps;
            });
            t.join();
            bare_cpu.push_back(processCpu() - c0);
        }
        {
            const double c0 = processCpu();
            v1::SubmitJobRequest req;
            *req.mutable_spec()->mutable_oscillation() = os;
            req.set_force_rerun(true);
            v1::SubmitJobResponse resp;
            grpc::ClientContext ctx;
            stub->SubmitJob(&ctx, req, &resp);
            uint64_t id = resp.job().id();
            std::atomic<double> reader_cpu{0};
            std::vector<std::thread> followers;
            for (int f = 0; f < streams; ++f) followers.emplace_back([&] {
                const double r0 = threadCpu();
                grpc::ClientContext sctx;
                v1::StreamLoopRequest sr;
                sr.set_job_id(id);
                auto reader = stub->StreamLoop(&sctx, sr);
                v1::LoopSample s;
                uint64_t k = 0;
                while (reader->Read(&s)) ++k;
                reader->Finish();
                streamed = k;
                double expected = reader_cpu.load();
                while (!reader_cpu.compare_exchange_weak(expected, expected + threadCpu() - r0)) {
                }
            });
            for (auto& f : followers) f.join();
            auto j = waitDone(*stub, id);
            daemon_cpu.push_back(processCpu() - c0);
            // Without the CPU of the in-process stream readers (a client's cost, not the daemon's).
            daemon_side_cpu.push_back(daemon_cpu.back() - reader_cpu.load());
            daemon.push_back(static_cast<double>(j.finished_unix_ms() - j.started_unix_ms()) / 1000.0);
            // Same work on both sides: the daemon's result must equal the bare run's bit for bit.
            grpc::ClientContext qctx;
            v1::QueryResultsRequest q;
            q.set_page_size(10000);
            v1::QueryResultsResponse rows;
            stub->QueryResults(&qctx, q, &rows);
            for (const auto& row : rows.rows())
                if (row.job_id() == id) identical = identical && row.storage_modulus() == bare_g && row.steps() == bare_steps;
        }
        std::printf("repeat %d: wall bare %.3f s, daemon %.3f s; process CPU bare %.3f s, daemon %.3f s\n", r, bare.back(),
                    daemon.back(), bare_cpu.back(), daemon_cpu.back());
        std::fflush(stdout);
    }
    auto mn = [](const std::vector<double>& v) { return *std::min_element(v.begin(), v.end()); };
    auto pct = [](double x, double ref) { return 100.0 * (x - ref) / ref; };
    std::printf(
        "N = %llu, %d cycles at omega = %g (%llu steps), %d samples/cycle, checkpoint every %d cycle(s), %d live stream(s) "
        "(%llu samples); daemon results identical to the bare run: %s\n",
        static_cast<unsigned long long>(n), cycles, omega, static_cast<unsigned long long>(steps), samples, checkpoint_every, streams,
        static_cast<unsigned long long>(streamed), identical ? "yes" : "NO");
    std::printf("%-44s %10s %10s %9s   %10s %10s %9s\n", "", "median", "", "overhead", "min", "", "overhead");
    auto line = [&](const char* what, const std::vector<double>& ref, const std::vector<double>& x) {
        std::printf("%-44s %9.3fs %9.3fs %8.2f%%   %9.3fs %9.3fs %8.2f%%\n", what, median(ref), median(x),
                    pct(median(x), median(ref)), mn(ref), mn(x), pct(mn(x), mn(ref)));
    };
    line("wall: bare run vs daemon job", bare, daemon);
    line("process CPU: bare vs daemon (all threads)", bare_cpu, daemon_cpu);
    line("process CPU: bare vs daemon without readers", bare_cpu, daemon_side_cpu);
    server.stop();
    std::filesystem::remove_all(dir);
    return 0;
}
