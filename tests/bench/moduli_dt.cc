// G' and G'' of the dense jammed scene (scene.h) by the real OscillationRun at several time steps,
// to price what the time discretization does to the moduli (docs/MODEL.md §4). Not a test: it
// prints one line per dt.
//   moduli_dt [--dt=0.05,0.025,0.0125] [--gamma0=0.001] [--omega=0.01] [--cycles=2] [--seed=1]
//             [--dense_cache=FILE] [--threads=1]
// Each run: cycles_initial = 1 and cycles_probe = cycles - 1 at the same amplitude (theta = 0);
// printed are G', G'' of the last cycle and of every cycle.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <vector>

#include "scene.h"

namespace {

std::vector<double> parseDoubles(const std::string& v) {
    std::vector<double> out;
    std::size_t pos = 0;
    while (pos <= v.size()) {
        const std::size_t comma = std::min(v.find(',', pos), v.size());
        out.push_back(std::strtod(v.substr(pos, comma - pos).c_str(), nullptr));
        pos = comma + 1;
    }
    return out;
}

}  // namespace

int main(int argc, char** argv) {
    std::vector<double> dts = {0.05, 0.025, 0.0125};
    double gamma0 = 1e-3, omega = 0.01;
    int cycles = 2, threads = 1;
    uint64_t seed = 1;
    std::string cache;
    for (int k = 1; k < argc; ++k) {
        const std::string a = argv[k];
        auto val = [&](const char* name) { return a.substr(std::string(name).size()); };
        if (a.rfind("--dt=", 0) == 0) dts = parseDoubles(val("--dt="));
        else if (a.rfind("--gamma0=", 0) == 0) gamma0 = std::strtod(val("--gamma0=").c_str(), nullptr);
        else if (a.rfind("--omega=", 0) == 0) omega = std::strtod(val("--omega=").c_str(), nullptr);
        else if (a.rfind("--cycles=", 0) == 0) cycles = std::atoi(val("--cycles=").c_str());
        else if (a.rfind("--threads=", 0) == 0) threads = std::atoi(val("--threads=").c_str());
        else if (a.rfind("--seed=", 0) == 0) seed = std::strtoull(val("--seed=").c_str(), nullptr, 10);
        else if (a.rfind("--dense_cache=", 0) == 0) cache = val("--dense_cache=");
        else {
            std::fprintf(stderr, "moduli_dt: unknown argument '%s'\n", a.c_str());
            return 2;
        }
    }
    if (cycles < 2) {
        std::fprintf(stderr, "moduli_dt: --cycles must be >= 2\n");
        return 2;
    }
    try {
        const bench::Scene scene = bench::denseScene(cache.empty() ? bench::defaultDenseCache(seed) : cache, seed);
        std::printf("# %s\n# gamma0 %g omega %g cycles %d\n# dt_requested dt steps G'_last G''_last | G' G'' per cycle\n",
                    bench::describe(scene.info).c_str(), gamma0, omega, cycles);
        for (double dt : dts) {
            dem::WorldState start = scene.state;
            start.engine.dt = dt;
            dem::OscillationSpec spec;
            spec.gamma0_initial = spec.gamma0_probe = gamma0;
            spec.omega = omega;
            spec.cycles_initial = 1;
            spec.cycles_probe = cycles - 1;
            spec.samples_per_cycle = 0;
            dem::OscillationRun run(spec, start, threads);
            run.run({});
            const dem::OscillationResult& r = run.result();
            std::printf("%g %.10g %llu %.10g %.10g |", dt, r.dt, static_cast<unsigned long long>(r.steps), r.storage_modulus,
                        r.loss_modulus);
            for (const auto& c : r.cycles) std::printf(" %.10g %.10g", c.storage_modulus, c.loss_modulus);
            std::printf("\n");
            std::fflush(stdout);
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "moduli_dt: %s\n", e.what());
        return 1;
    }
    return 0;
}
