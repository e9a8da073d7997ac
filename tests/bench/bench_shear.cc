// Oscillatory shear of the jammed phi = 0.84 scene (gamma0 = 0.01, omega = 0.01, dt = 0.05) for
// N = 1e3 ... 1.024e6 on 1 and 2 threads; reports particle-steps per second. docs/BENCHMARKS.md
// has the measured table and the commands.
//
// Our own flags (Google Benchmark's --benchmark_* flags work as usual):
//   --sizes=1000,4000,...        particle counts, each 1000 k^2 (default: 1e3 4e3 1.6e4 6.4e4 2.56e5 1.024e6)
//   --threads=1,2                EngineParams.threads values
//   --steps=20000                steps per run ...
//   --max_particle_steps=512000000  ... but at most this many particle-steps (fewer steps for large N)
//   --stress_sizes=4000          sizes also timed with the stress measured every step, as the
//                                oscillation protocol does (World::stepMeasuringStress); "none" for none
//   --seed=1                     placement seed of the base packing
//   --dense=step,stress,oscillation  runs on the dense jammed scene (scene.h, N = 4000, cached in
//                                the build folder): World::step, World::stepMeasuringStress, and the
//                                real OscillationRun (stress every step, 256 samples per cycle); "none"
//   --dense_cache=FILE           where the dense scene is kept (default: the build folder)
//   --fixed=0                    1: threads > 1 always run the team (World::setAdaptiveThreads(false));
//                                "both": each multi-thread run twice, adaptive and fixed ("/fixed" rows)
#include <benchmark/benchmark.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include "scene.h"

namespace {

struct Options {
    std::vector<std::size_t> sizes = {1000, 4000, 16000, 64000, 256000, 1024000};
    std::vector<int> threads = {1, 2};
    uint64_t steps = 20000;
    uint64_t max_particle_steps = 512'000'000;
    std::vector<std::size_t> stress_sizes = {4000};
    uint64_t seed = 1;
    std::vector<std::string> dense = {"step", "stress", "oscillation"};
    std::string dense_cache;
    std::vector<bool> fixed = {false};
};

// The comma-separated items of `v` ("none": no items).
std::vector<std::string> splitCommas(const std::string& v) {
    std::vector<std::string> out;
    if (v == "none") return out;
    std::size_t pos = 0;
    while (pos <= v.size()) {
        const std::size_t comma = std::min(v.find(',', pos), v.size());
        out.push_back(v.substr(pos, comma - pos));
        pos = comma + 1;
    }
    return out;
}

std::vector<std::string> parseWords(const std::string& flag, const std::string& v, const std::vector<std::string>& allowed) {
    std::vector<std::string> out = splitCommas(v);
    for (const std::string& item : out)
        if (std::find(allowed.begin(), allowed.end(), item) == allowed.end())
            throw std::invalid_argument(flag + ": '" + item + "' is not one of step, stress, oscillation, none");
    return out;
}

std::vector<std::size_t> parseList(const std::string& flag, const std::string& v) {
    std::vector<std::size_t> out;
    for (const std::string& item : splitCommas(v)) {
        char* end = nullptr;
        const double x = std::strtod(item.c_str(), &end);  // accepts 1e6-style counts
        if (item.empty() || *end != '\0' || !(x >= 1) || x > 1e15 || x != static_cast<double>(static_cast<uint64_t>(x)))
            throw std::invalid_argument(flag + ": '" + item + "' is not a positive whole number");
        out.push_back(static_cast<std::size_t>(x));
    }
    return out;
}

// Removes our flags from argv (Google Benchmark rejects flags it does not know).
Options parseOptions(int& argc, char** argv) {
    Options o;
    int out = 1;
    for (int k = 1; k < argc; ++k) {
        const std::string a = argv[k];
        auto value = [&](const char* name) -> const char* {
            const std::string prefix = std::string("--") + name + "=";
            return a.rfind(prefix, 0) == 0 ? argv[k] + prefix.size() : nullptr;
        };
        if (const char* v = value("sizes")) {
            o.sizes = parseList("--sizes", v);
        } else if (const char* v = value("threads")) {
            o.threads.clear();
            for (std::size_t t : parseList("--threads", v)) o.threads.push_back(static_cast<int>(t));
        } else if (const char* v = value("steps")) {
            o.steps = parseList("--steps", v).at(0);
        } else if (const char* v = value("max_particle_steps")) {
            o.max_particle_steps = parseList("--max_particle_steps", v).at(0);
        } else if (const char* v = value("stress_sizes")) {
            o.stress_sizes = parseList("--stress_sizes", v);
        } else if (const char* v = value("seed")) {
            o.seed = parseList("--seed", v).at(0);
        } else if (const char* v = value("dense")) {
            o.dense = parseWords("--dense", v, {"step", "stress", "oscillation"});
        } else if (const char* v = value("dense_cache")) {
            o.dense_cache = v;
        } else if (const char* v = value("fixed")) {
            const std::string f = v;
            if (f == "0") o.fixed = {false};
            else if (f == "1") o.fixed = {true};
            else if (f == "both") o.fixed = {false, true};
            else throw std::invalid_argument("--fixed: '" + f + "' is not 0, 1 or both");
        } else {
            argv[out++] = argv[k];
        }
    }
    argc = out;
    return o;
}

// One scene in memory at a time: runs are registered grouped by N.
struct SceneCache {
    std::size_t n = 0;
    std::unique_ptr<bench::Scene> scene;
};
SceneCache g_cache;
uint64_t g_seed = 1;

const bench::Scene& sceneFor(std::size_t n) {
    if (!g_cache.scene || g_cache.n != n) {
        g_cache.scene.reset();
        g_cache.scene = std::make_unique<bench::Scene>(bench::makeScene(n, g_seed));
        g_cache.n = n;
        std::fprintf(stderr, "%s\n", bench::describe(g_cache.scene->info).c_str());
    }
    return *g_cache.scene;
}

// The timed part alone, out of line so that profilers can select it
// (valgrind --tool=callgrind --collect-atstart=no --toggle-collect='*timedSteps*').
[[gnu::noinline]] void timedSteps(dem::World& w, uint64_t steps, bool stress) {
    if (stress) {
        for (uint64_t k = 0; k < steps; ++k) {
            const dem::StressTensor s = w.stepMeasuringStress();
            benchmark::DoNotOptimize(s);
        }
    } else {
        w.step(steps);
    }
}

void runShear(benchmark::State& st, std::size_t n, int threads, uint64_t steps, bool stress,
              bool explicit_spin = false, bool fixed = false) {
    const bench::Scene& scene = sceneFor(n);
    dem::WorldState start = scene.state;
    // The plain explicit spin kick, to price the default implicit spin damping (docs/STABILITY.md §2).
    if (explicit_spin) start.engine.implicit_spin_damping = false;
    dem::WorldStats stats{};
    uint64_t rebuilds0 = 0;
    double seconds = 0;
    double z_end = 0;
    for (auto _ : st) {
        dem::World w(start, threads);
        w.setAdaptiveThreads(!fixed);
        w.setShear(bench::benchOscillation(scene.state));
        rebuilds0 = w.stats().rebuilds;
        const auto t0 = std::chrono::steady_clock::now();
        timedSteps(w, steps, stress);
        seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        st.SetIterationTime(seconds);
        stats = w.stats();
        z_end = w.measure().z;
    }
    const double ps = static_cast<double>(n) * static_cast<double>(steps);
    st.counters["N"] = static_cast<double>(n);
    st.counters["steps"] = static_cast<double>(steps);
    st.counters["particle_steps_per_s"] = ps / seconds;
    st.counters["ns_per_particle_step"] = 1e9 * seconds / ps;
    st.counters["rebuilds"] = static_cast<double>(stats.rebuilds - rebuilds0);
    st.counters["pairs_per_particle"] = static_cast<double>(stats.pairs) / static_cast<double>(n);
    st.counters["Z_end"] = z_end;
    st.counters["single_thread_steps"] = static_cast<double>(stats.single_thread_steps);
}

std::unique_ptr<bench::Scene> g_dense;
std::string g_dense_cache;

const bench::Scene& denseScene() {
    if (!g_dense) {
        g_dense = std::make_unique<bench::Scene>(bench::denseScene(g_dense_cache, g_seed));
        std::fprintf(stderr, "dense %s (cache %s)\n", bench::describe(g_dense->info).c_str(), g_dense_cache.c_str());
    }
    return *g_dense;
}

// World-level steps on the dense scene, with or without the stress of every step.
void runDense(benchmark::State& st, int threads, uint64_t steps, bool stress, bool fixed) {
    const bench::Scene& scene = denseScene();
    const std::size_t n = scene.state.particles.size();
    double seconds = 0;
    dem::WorldStats stats{};
    for (auto _ : st) {
        dem::World w(scene.state, threads);
        w.setAdaptiveThreads(!fixed);
        w.setShear(bench::benchOscillation(scene.state));
        const auto t0 = std::chrono::steady_clock::now();
        timedSteps(w, steps, stress);
        seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        st.SetIterationTime(seconds);
        stats = w.stats();
    }
    const double ps = static_cast<double>(n) * static_cast<double>(steps);
    st.counters["N"] = static_cast<double>(n);
    st.counters["steps"] = static_cast<double>(steps);
    st.counters["particle_steps_per_s"] = ps / seconds;
    st.counters["ns_per_particle_step"] = 1e9 * seconds / ps;
    st.counters["pairs_per_particle"] = static_cast<double>(stats.pairs) / static_cast<double>(n);
    st.counters["single_thread_steps"] = static_cast<double>(stats.single_thread_steps);
}

// The real workload: OscillationRun on the dense scene, samples and cycle moduli delivered to
// callbacks as the job runner receives them.
void runDenseOscillation(benchmark::State& st, int threads) {
    const bench::Scene& scene = denseScene();
    const std::size_t n = scene.state.particles.size();
    const dem::OscillationSpec spec = bench::denseOscillation();
    double seconds = 0, g_storage = 0, dt = 0;
    uint64_t steps = 0, samples = 0;
    for (auto _ : st) {
        dem::OscillationRun run(spec, scene.state, threads);
        dem::OscillationCallbacks cb;
        samples = 0;
        cb.on_sample = [&](const dem::LoopSample& s) { samples += 1; benchmark::DoNotOptimize(s); };
        cb.on_cycle = [&](const dem::CycleModuli& c) { benchmark::DoNotOptimize(c); };
        const auto t0 = std::chrono::steady_clock::now();
        run.run(cb);
        seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        st.SetIterationTime(seconds);
        steps = run.result().steps;
        dt = run.result().dt;
        g_storage = run.result().storage_modulus;
    }
    const double ps = static_cast<double>(n) * static_cast<double>(steps);
    st.counters["N"] = static_cast<double>(n);
    st.counters["steps"] = static_cast<double>(steps);
    st.counters["dt"] = dt;
    st.counters["samples"] = static_cast<double>(samples);
    st.counters["G_storage"] = g_storage;
    st.counters["particle_steps_per_s"] = ps / seconds;
    st.counters["ns_per_particle_step"] = 1e9 * seconds / ps;
}

}  // namespace

int main(int argc, char** argv) {
    Options o;
    try {
        o = parseOptions(argc, argv);
        for (std::size_t n : o.sizes)
            if (!bench::validSceneSize(n))
                throw std::invalid_argument("--sizes: N = " + std::to_string(n) + " is not 1000 k^2 (1000, 4000, 16000, ...)");
        if (o.threads.empty()) throw std::invalid_argument("--threads: give at least one thread count");
    } catch (const std::exception& e) {
        std::fprintf(stderr, "bench_shear: %s\n", e.what());
        return 2;
    }
    g_seed = o.seed;
    g_dense_cache = o.dense_cache.empty() ? bench::defaultDenseCache(o.seed) : o.dense_cache;
    for (std::size_t n : o.sizes) {
        const uint64_t steps = std::max<uint64_t>(100, std::min(o.steps, o.max_particle_steps / n));
        const bool with_stress = std::find(o.stress_sizes.begin(), o.stress_sizes.end(), n) != o.stress_sizes.end();
        // mode 0: plain stepping; 1: stress every step; 2: plain stepping with the explicit spin kick
        for (int mode = 0; mode < (with_stress ? 3 : 1); ++mode)
            for (int t : o.threads)
              for (bool fixed : o.fixed) {
                if (fixed && t == 1 && o.fixed.size() > 1) continue;  // one thread has nothing to fix
                const bool stress = mode == 1, explicit_spin = mode == 2;
                const char* kind = stress ? "shear_stress" : explicit_spin ? "shear_explicit_spin" : "shear";
                const std::string name = std::string(kind) + "/N:" + std::to_string(n) +
                                         "/threads:" + std::to_string(t) + "/steps:" + std::to_string(steps) +
                                         (fixed && t > 1 ? "/fixed" : "");
                benchmark::RegisterBenchmark(name.c_str(),
                                             [=](benchmark::State& st) { runShear(st, n, t, steps, stress, explicit_spin, fixed); })
                    ->UseManualTime()
                    ->MeasureProcessCPUTime()
                    ->Iterations(1)
                    ->Unit(benchmark::kMillisecond);
            }
    }
    // Dense runs after the light ones; stress and plain steps interleaved per thread count.
    const uint64_t dense_steps = std::max<uint64_t>(100, std::min(o.steps, o.max_particle_steps / bench::kDenseN));
    auto wants = [&](const char* m) { return std::find(o.dense.begin(), o.dense.end(), m) != o.dense.end(); };
    for (int t : o.threads) {
        for (int stress = 0; stress < 2; ++stress)
          for (bool fixed : o.fixed) {
            if (!wants(stress ? "stress" : "step")) continue;
            if (fixed && t == 1 && o.fixed.size() > 1) continue;
            const std::string name = std::string(stress ? "dense_stress" : "dense_step") + "/N:4000/threads:" +
                                     std::to_string(t) + "/steps:" + std::to_string(dense_steps) +
                                     (fixed && t > 1 ? "/fixed" : "");
            benchmark::RegisterBenchmark(name.c_str(), [=](benchmark::State& st) { runDense(st, t, dense_steps, stress == 1, fixed); })
                ->UseManualTime()
                ->MeasureProcessCPUTime()
                ->Iterations(1)
                ->Unit(benchmark::kMillisecond);
        }
        if (wants("oscillation")) {
            const std::string name = "dense_oscillation/N:4000/threads:" + std::to_string(t);
            benchmark::RegisterBenchmark(name.c_str(), [=](benchmark::State& st) { runDenseOscillation(st, t); })
                ->UseManualTime()
                ->MeasureProcessCPUTime()
                ->Iterations(1)
                ->Unit(benchmark::kMillisecond);
        }
    }
    benchmark::Initialize(&argc, argv);
    if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
    benchmark::RunSpecifiedBenchmarks();
    benchmark::Shutdown();
    return 0;
}
