// Writes the benchmark scene (scene.h) as a LAMMPS data file, so that LAMMPS runs exactly the
// configuration our engine is timed on (tests/bench/run_vs_lammps.sh). File I/O lives here, not
// in core. Prints one line of facts about the scene (N, L, total mass, contact pressure) that the
// script compares with what LAMMPS reads.
//   export_scene --n=4000 --out=scene.data [--seed=1]
//   export_scene --dense --out=scene.data [--seed=1] [--dense_cache=FILE]   the dense scene (N = 4000)
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <numeric>
#include <string>

#include "dem/codec.h"
#include "scene.h"

int main(int argc, char** argv) {
    std::size_t n = 4000;
    uint64_t seed = 1;
    std::string out, dense_cache;
    bool dense = false;
    for (int k = 1; k < argc; ++k) {
        const std::string a = argv[k];
        if (a.rfind("--n=", 0) == 0) n = std::strtoull(a.c_str() + 4, nullptr, 10);
        else if (a.rfind("--seed=", 0) == 0) seed = std::strtoull(a.c_str() + 7, nullptr, 10);
        else if (a.rfind("--out=", 0) == 0) out = a.substr(6);
        else if (a == "--dense") dense = true, n = bench::kDenseN;
        else if (a.rfind("--dense_cache=", 0) == 0) dense_cache = a.substr(14);
        else {
            std::fprintf(stderr, "export_scene: unknown argument '%s'\nusage: export_scene (--n=4000 | --dense [--dense_cache=FILE]) --out=FILE [--seed=1]\n",
                         a.c_str());
            return 2;
        }
    }
    if (out.empty() || !bench::validSceneSize(n)) {
        std::fprintf(stderr, "export_scene: need --out=FILE and --n = 1000 k^2 (got %zu)\n", n);
        return 2;
    }
    const bench::Scene scene =
        dense ? bench::denseScene(dense_cache.empty() ? bench::defaultDenseCache(seed) : dense_cache, seed)
              : bench::makeScene(n, seed);
    std::ofstream f(out, std::ios::binary);
    f << dem::toLammpsData(scene.state);
    f.close();
    if (!f) {
        std::fprintf(stderr, "export_scene: could not write %s\n", out.c_str());
        return 1;
    }
    const auto& m = scene.state.particles.m;
    std::fprintf(stderr, "%s\n", bench::describe(scene.info).c_str());
    std::printf("N %zu L %.17g mass %.17g pressure %.17g\n", n, scene.state.L, std::accumulate(m.begin(), m.end(), 0.0),
                scene.info.pressure);
    return 0;
}
