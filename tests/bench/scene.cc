#include "scene.h"

#include <chrono>
#include <fstream>
#include <iterator>
#include <cmath>
#include <map>
#include <mutex>
#include <cstdio>
#include <sstream>
#include <stdexcept>

#include "dem/codec.h"

namespace bench {

namespace {

// The base packing: random placement at phi, frictionless relaxation (see scene.h).
dem::WorldState relaxedBase(uint64_t seed, SceneInfo& info) {
    dem::Particles p = dem::makeBidisperse(kBaseN);
    const double L = dem::boxSideForPhi(p, kPhi);
    dem::placeUniformly(p, L, seed);
    dem::ContactParams contact;
    contact.mu = 0.0;  // frictionless: the relaxed state has no tangential history to lose
    dem::EngineParams engine;
    // Random placement leaves overlaps up to the whole diameter; they are resolved in the first
    // few hundred steps. A wider skin keeps the fast early motion from outrunning the list.
    engine.max_overlap_fraction = 0.999;
    engine.skin = 0.3;
    dem::World w(contact, engine, std::move(p), L);
    constexpr uint64_t kCheck = 100, kMaxSteps = 40'000;
    constexpr double kTemperature = 1e-8;  // the paper's T_th (docs/MODEL.md §1)
    double t = 0;
    while (w.stepCount() < kMaxSteps) {
        w.step(kCheck);
        t = w.kineticTemperature();
        if (t < kTemperature) break;
    }
    info.relax_steps = w.stepCount();
    info.temperature = t;
    return w.state();
}

}  // namespace

namespace {
std::size_t tilesFor(std::size_t n) {
    return static_cast<std::size_t>(std::llround(std::sqrt(static_cast<double>(n) / kBaseN)));
}
}  // namespace

bool validSceneSize(std::size_t n) {
    const std::size_t k = tilesFor(n);
    return k >= 1 && k * k * kBaseN == n;
}

Scene makeScene(std::size_t n, uint64_t seed) {
    const auto t0 = std::chrono::steady_clock::now();
    const std::size_t k = tilesFor(n);
    if (!validSceneSize(n))
        throw std::invalid_argument("benchmark N = " + std::to_string(n) + " is not 1000 k^2 (1000, 4000, 16000, ...)");
    Scene scene;
    SceneInfo& info = scene.info;
    info.n = n;
    info.tiles_per_side = k;
    // The base packing is the slow part; every size of one process reuses it.
    static std::mutex mutex;
    static std::map<uint64_t, std::pair<dem::WorldState, SceneInfo>> cache;
    dem::WorldState base;
    {
        std::lock_guard<std::mutex> lock(mutex);
        auto it = cache.find(seed);
        if (it == cache.end()) {
            SceneInfo relaxed;
            dem::WorldState s = relaxedBase(seed, relaxed);
            it = cache.emplace(seed, std::make_pair(std::move(s), relaxed)).first;
        }
        base = it->second.first;
        info.relax_steps = it->second.second.relax_steps;
        info.temperature = it->second.second.temperature;
    }
    const dem::Particles& b = base.particles;
    const double L0 = base.L;

    // Tile k x k. Ids: large disks first (0 .. n/2 - 1), as makeBidisperse numbers them.
    dem::Particles p;
    p.resize(n);
    std::size_t slot = 0;
    for (int large = 1; large >= 0; --large)
        for (std::size_t ty = 0; ty < k; ++ty)
            for (std::size_t tx = 0; tx < k; ++tx)
                for (std::size_t q = 0; q < b.size(); ++q) {
                    if ((b.d[q] == 1.0) != (large == 1)) continue;
                    // Wrap the base positions into [0, L0)^2 first (gamma = 0: a plain wrap).
                    const double x = b.x[q] - std::floor(b.x[q] / L0) * L0;
                    const double y = b.y[q] - std::floor(b.y[q] / L0) * L0;
                    p.id[slot] = static_cast<uint32_t>(slot);
                    p.x[slot] = x + static_cast<double>(tx) * L0;
                    p.y[slot] = y + static_cast<double>(ty) * L0;
                    p.cx[slot] = b.cx[q];
                    p.cy[slot] = b.cy[q];
                    p.w[slot] = b.w[q];
                    p.d[slot] = b.d[q];
                    p.m[slot] = b.m[q];
                    ++slot;
                }

    dem::ContactParams contact;  // the paper's: mu = 1 from here on
    dem::EngineParams engine;    // defaults: dt = 0.05, skin = 0.1, overlap guard 0.1
    dem::World w(contact, engine, std::move(p), L0 * static_cast<double>(k));
    // One step at rest (gdot = 0 at theta = 0) builds the Verlet list, so the timed runs start
    // with it as a restored checkpoint would.
    w.step(1);
    const dem::Measurements m = w.measure();
    info.pressure = m.pressure;
    info.z = m.z;
    scene.state = w.state();
    info.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    return scene;
}

dem::Oscillation benchOscillation(const dem::WorldState& scene) {
    dem::Oscillation o;
    o.gamma0 = 0.01;
    o.omega = 0.01;
    o.theta = 0.0;
    o.t_origin = scene.time;
    o.base = scene.shear.strain(scene.time);
    return o;
}

std::string describe(const SceneInfo& info) {
    std::ostringstream s;
    s.precision(3);
    if (info.tiles_per_side == 0)  // the dense scene: one prepared packing
        s << "scene N=" << info.n << " (dem::prepare, phi " << kDensePhiInitial << " -> " << kDensePhi << " in steps of "
          << kDenseDphi << ", " << info.relax_steps << " relaxation steps" << (info.relax_steps ? "" : ": read from the cache")
          << ", T=" << info.temperature << "): P=" << info.pressure << " Z=" << info.z << ", made in " << info.seconds << " s";
    else
        s << "scene N=" << info.n << " (" << info.tiles_per_side << "x" << info.tiles_per_side << " tiles of " << kBaseN
          << ", base relaxed " << info.relax_steps << " steps to T=" << info.temperature << "): P=" << info.pressure
          << " Z=" << info.z << ", made in " << info.seconds << " s";
    return s.str();
}

namespace {

void fillInfo(const dem::WorldState& state, SceneInfo& info) {
    const dem::World w(state);
    const dem::Measurements m = w.measure();
    info.n = state.particles.size();
    info.tiles_per_side = 0;
    info.pressure = m.pressure;
    info.z = m.z;
    info.temperature = m.kinetic_temperature;
}

void checkDense(const SceneInfo& info) {
    // What makes it the dense scene of issue 12; a packing short of it would time the wrong thing.
    if (!(info.pressure >= 1e-2 && info.z >= 3.5)) {
        std::ostringstream s;
        s << "dense scene: P = " << info.pressure << ", Z = " << info.z << " (need P >= 1e-2 and Z >= 3.5)";
        throw std::runtime_error(s.str());
    }
}

}  // namespace

Scene makeDenseScene(uint64_t seed) {
    const auto t0 = std::chrono::steady_clock::now();
    dem::PreparationSpec spec;  // the paper's contact law (mu = 1) and the default engine
    spec.n = kDenseN;
    spec.seed = seed;
    spec.phi_initial = kDensePhiInitial;
    spec.dphi = kDenseDphi;
    spec.phi_targets = {kDensePhi};
    Scene scene;
    uint64_t steps = 0;
    dem::PreparationCallbacks cb;
    cb.on_increment = [&](const dem::CompressionIncrement& c) { steps += c.relax_steps; };
    cb.on_prepared = [&](double, const dem::WorldState& s) { scene.state = s; };
    dem::PreparationCheckpoint checkpoint;
    dem::prepare(spec, cb, &checkpoint);
    fillInfo(scene.state, scene.info);
    scene.info.relax_steps = steps;
    scene.info.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    checkDense(scene.info);
    return scene;
}

std::string defaultDenseCache(uint64_t seed) {
    return std::string(SHEARJAM_BENCH_CACHE_DIR) + "/dense_scene_seed" + std::to_string(seed) + "_phi" +
           std::to_string(kDensePhi).substr(0, 5) + "_engine" + SHEARJAM_ENGINE_VERSION + ".state";
}

Scene denseScene(const std::string& cache_file, uint64_t seed) {
    const auto t0 = std::chrono::steady_clock::now();
    if (std::ifstream in{cache_file, std::ios::binary}) {
        const std::string bytes{std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
        Scene scene;
        scene.state = dem::decodeState(bytes);
        fillInfo(scene.state, scene.info);
        scene.info.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        if (scene.info.n != kDenseN) throw std::runtime_error("dense scene cache " + cache_file + " holds another N");
        checkDense(scene.info);
        return scene;
    }
    Scene scene = makeDenseScene(seed);
    // Written aside and renamed, so that an interrupted run never leaves half a cache behind.
    const std::string tmp = cache_file + ".tmp";
    {
        std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
        out << dem::encodeState(scene.state);
        if (!out) throw std::runtime_error("could not write the dense scene cache " + tmp);
    }
    if (std::rename(tmp.c_str(), cache_file.c_str()) != 0)
        throw std::runtime_error("could not rename " + tmp + " to " + cache_file);
    return scene;
}

dem::OscillationSpec denseOscillation() {
    return {.gamma0_initial = 0.01, .gamma0_probe = 0.01, .omega = 0.01, .theta = 0.0, .cycles_initial = 1,
            .cycles_probe = 1, .samples_per_cycle = 256};
}

}  // namespace bench
