// What a preparation's relaxations wait for (docs/BENCHMARKS.md, "24 December 2026"; MODEL.md §7):
// continues a compression from a relaxation_scan checkpoint (--checkpoint FILE) increment by
// increment, as dem::prepare does (affine step, then a test every check_interval steps: T < T_th,
// then the force residual below the tolerance), and reports for every increment when the
// temperature test first passed, when the whole test passed, and how many disks were
// non-rattlers meanwhile. A tool, not a test; one CSV row per increment on stdout.
//
//   relaxation_trace --checkpoint FILE --increments 100 [--dphi 1e-4] [--phi0 0.75] [--tth 1e-8]
//                    [--tol 1e-4] [--check 10] [--series FILE] [--series_every 20000]
//
// Every increment also gets a census line on stderr: how many of its force tests found no
// non-rattler, 1-9, 10-99, 100-999 and 1000 or more. An unjammed increment ends only at a test
// with none (residual 0) or in balance, so the census says how rare that ending is. --series FILE
// writes every series_every-th force test of every increment, and each increment's last, as CSV
// (increment, steps, temperature, non_rattlers, contacts, residual).
//
// The compression parameters must be those of the run that wrote FILE (relaxation_scan's defaults
// are the ones here). The increments then follow that run's path, step for step, but each one is
// only as long as the test makes it.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <map>
#include <string>

#include "dem/codec.h"
#include "dem/protocols.h"
#include "dem/world.h"
#include "prep_checkpoint_file.h"
#include "tool_args.h"

int main(int argc, char** argv) {
    std::map<std::string, std::string> a = {{"checkpoint", ""}, {"increments", "100"}, {"dphi", "1e-4"},
                                            {"phi0", "0.75"},   {"tth", "1e-8"},        {"tol", "1e-4"},
                                            {"check", "10"},    {"series", ""},         {"series_every", "20000"}};
    if (!tool_args::parseOptions(argc, argv, a)) return 2;
    prep_checkpoint_file::SavedRun saved;
    if (!prep_checkpoint_file::loadRun(a["checkpoint"], saved)) {
        std::fprintf(stderr, "cannot read --checkpoint '%s'\n", a["checkpoint"].c_str());
        return 2;
    }
    const dem::PreparationCheckpoint& ck = saved.checkpoint;
    if (!ck.relaxed) {
        std::fprintf(stderr, "the checkpoint is inside a relaxation: resume it with relaxation_scan first\n");
        return 2;
    }
    const double phi0 = std::stod(a["phi0"]), dphi = std::stod(a["dphi"]), tth = std::stod(a["tth"]),
                 tol = std::stod(a["tol"]);
    const int check = std::stoi(a["check"]);
    const long increments = std::stol(a["increments"]);
    // MODEL.md §7 step 3: phi_k from the integer k, never accumulated.
    auto phiAfter = [&](std::size_t k) { return phi0 + static_cast<double>(k) * dphi; };

    const uint64_t series_every = std::stoull(a["series_every"]);
    if (series_every == 0) {
        std::fprintf(stderr, "--series_every must be at least 1\n");
        return 2;
    }
    std::FILE* series = nullptr;
    if (!a["series"].empty()) {
        series = std::fopen(a["series"].c_str(), "w");
        if (!series) {
            std::fprintf(stderr, "cannot write --series '%s'\n", a["series"].c_str());
            return 2;
        }
        std::fprintf(series, "increment,steps,temperature,non_rattlers,contacts,residual\n");
    }

    dem::World world(ck.world);
    std::printf("increment,phi,steps,steps_to_temperature,temperature_end,residual_end,max_non_rattlers,"
                "checks_failing_force_only,pressure_end,z_end\n");
    for (long n = 0; n < increments; ++n) {
        const std::size_t k = ck.increments_done + static_cast<std::size_t>(n);
        world.scaleBox(std::sqrt(phiAfter(k) / phiAfter(k + 1)));
        uint64_t steps = 0, steps_to_t = 0, failing_force_only = 0;
        uint64_t census[5] = {};  // force tests with 0, 1-9, 10-99, 100-999, >= 1000 non-rattlers
        std::size_t max_nr = 0;
        double T = 0, residual = 0;
        while (true) {
            world.step(static_cast<uint64_t>(check));
            steps += static_cast<uint64_t>(check);
            T = world.kineticTemperature();
            if (!(T < tth)) continue;
            if (steps_to_t == 0) steps_to_t = steps;
            const dem::ForceBalance fb = world.forceBalance();
            const std::size_t nr = fb.non_rattlers;
            max_nr = std::max(max_nr, nr);
            residual = fb.residual();
            ++census[nr == 0 ? 0 : nr < 10 ? 1 : nr < 100 ? 2 : nr < 1000 ? 3 : 4];
            const bool passed = residual < tol;
            if (series && (passed || (failing_force_only + 1) % series_every == 0))
                std::fprintf(series, "%zu,%llu,%.3e,%zu,%zu,%.3e\n", k + 1, static_cast<unsigned long long>(steps), T,
                             nr, fb.contacts, residual);
            if (passed) break;
            ++failing_force_only;
        }
        std::fprintf(stderr, "census increment=%zu phi=%.4f force_tests=%llu non_rattlers 0:%llu 1-9:%llu 10-99:%llu 100-999:%llu 1000+:%llu\n",
                     k + 1, phiAfter(k + 1), static_cast<unsigned long long>(failing_force_only + 1),
                     static_cast<unsigned long long>(census[0]), static_cast<unsigned long long>(census[1]),
                     static_cast<unsigned long long>(census[2]), static_cast<unsigned long long>(census[3]),
                     static_cast<unsigned long long>(census[4]));
        if (series) std::fflush(series);
        const dem::Measurements m = world.measure();
        std::printf("%zu,%.4f,%llu,%llu,%.3e,%.3e,%zu,%llu,%.4e,%.4f\n", k + 1, phiAfter(k + 1),
                    static_cast<unsigned long long>(steps), static_cast<unsigned long long>(steps_to_t), T, residual,
                    max_nr, static_cast<unsigned long long>(failing_force_only), m.pressure, m.z);
        std::fflush(stdout);
    }
    if (series) std::fclose(series);
    return 0;
}
