// What taking the stress only every k steps would do to G' and G'' (issue 12, target 3). The stress
// does not feed back into the dynamics, so a run that evaluates it every k-th step follows the same
// trajectory, and its moduli are the trapezoid Fourier integrals (dem::fourierModuli, MODEL.md §8)
// of every k-th sample of the every-step record. This program records that once per state and
// evaluates k = 1, 2, 4, 8, 16 on it: exact for the engine, no second run needed.
//   stress_every_k [--n=1000] [--seeds=5] [--gamma0=0.001] [--omega=0.01] [--threads=1]
//                  [--fragile [--phi=0.82] [--gamma0-initial=0.12] [--cycles-initial=10]]
// Jammed (default): dem::prepare (mu = 1, phi_I = 0.80, dphi = 0.005, seed s) delivered at
// phi = 0.81 and 0.84; one warm-up cycle at gamma0, then one measured cycle, theta = 0.
// Fragile (--fragile): the same preparation delivered at phi (default 0.82, between phi_SJ and
// phi_iso = 0.827 of N = 1000), then the gamma0_I protocol (MODEL.md §8): cycles-initial cycles at
// gamma0-initial, the amplitude dropped to gamma0 at a cycle boundary, one warm-up probe cycle and
// one measured; at theta = 0 and pi/2 (the fragile state is the one whose phase depends on theta).
// The step is shortened so that a cycle holds a multiple of 16 steps.
// Prints one line per (phi, theta, seed, k) and a summary per (phi, theta, k): the largest change
// of G' and G'' against k = 1 over the seeds, relative and absolute, and the seed scatter
// (standard deviation, and sd / |mean|) at k = 1.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "dem/protocols.h"
#include "protocols_testing.h"

int main(int argc, char** argv) {
    std::size_t n = 1000;
    int seeds = 5, threads = 1;
    double gamma0 = 1e-3, omega = 0.01;
    bool fragile = false;
    double phi_fragile = 0.82, gamma0_initial = 0.12;
    int cycles_initial = 10;
    for (int k = 1; k < argc; ++k) {
        const std::string a = argv[k];
        auto val = [&](const char* p) { return a.substr(std::string(p).size()); };
        if (a.rfind("--n=", 0) == 0) n = std::strtoull(val("--n=").c_str(), nullptr, 10);
        else if (a.rfind("--seeds=", 0) == 0) seeds = std::atoi(val("--seeds=").c_str());
        else if (a.rfind("--gamma0=", 0) == 0) gamma0 = std::strtod(val("--gamma0=").c_str(), nullptr);
        else if (a.rfind("--omega=", 0) == 0) omega = std::strtod(val("--omega=").c_str(), nullptr);
        else if (a.rfind("--threads=", 0) == 0) threads = std::atoi(val("--threads=").c_str());
        else if (a == "--fragile") fragile = true;
        else if (a.rfind("--phi=", 0) == 0) phi_fragile = std::strtod(val("--phi=").c_str(), nullptr);
        else if (a.rfind("--gamma0-initial=", 0) == 0) gamma0_initial = std::strtod(val("--gamma0-initial=").c_str(), nullptr);
        else if (a.rfind("--cycles-initial=", 0) == 0) cycles_initial = std::atoi(val("--cycles-initial=").c_str());
        else {
            std::fprintf(stderr, "stress_every_k: unknown argument '%s'\n", a.c_str());
            return 2;
        }
    }
    // A case is one (phi, theta); the jammed mode has theta = 0 only.
    const std::vector<double> phis = fragile ? std::vector<double>{phi_fragile} : std::vector<double>{0.81, 0.84};
    const std::vector<double> thetas = fragile ? std::vector<double>{0.0, M_PI / 2} : std::vector<double>{0.0};
    const std::vector<int> ks = {1, 2, 4, 8, 16};
    // (case, k) -> per-seed G', G''
    std::map<std::pair<int, int>, std::vector<std::pair<double, double>>> table;
    if (fragile)
        std::printf("# N %zu: %d initial cycles at gamma0_I %g, then gamma0 %g (1 warm-up + 1 measured cycle), omega %g\n"
                    "# phi theta seed k G' G'' P Z (P, Z of the state after the initial cycles)\n",
                    n, cycles_initial, gamma0_initial, gamma0, omega);
    else
        std::printf("# N %zu gamma0 %g omega %g, theta 0, 1 warm-up + 1 measured cycle\n# phi seed k G' G'' P Z\n", n,
                    gamma0, omega);
    try {
        for (int seed = 1; seed <= seeds; ++seed) {
            dem::PreparationSpec spec;
            spec.n = n;
            spec.seed = static_cast<uint64_t>(seed);
            spec.phi_initial = 0.80;
            spec.dphi = 0.005;
            spec.phi_targets = phis;
            spec.engine.threads = threads;
            std::vector<dem::WorldState> states;
            dem::PreparationCallbacks cb;
            cb.on_prepared = [&](double, const dem::WorldState& s) { states.push_back(s); };
            dem::prepare(spec, cb, nullptr);
            for (std::size_t f = 0; f < states.size(); ++f)
                for (std::size_t h = 0; h < thetas.size(); ++h) {
                    const int c = static_cast<int>(f * thetas.size() + h);
                    dem::World w(states[f], threads);
                    const double period = 2.0 * M_PI / omega;
                    const uint64_t S = 16 * static_cast<uint64_t>(std::ceil(period / (16 * w.engineParams().dt)));
                    w.setTimeStep(period / static_cast<double>(S));
                    dem::Oscillation o;
                    o.gamma0 = fragile ? gamma0_initial : gamma0;
                    o.omega = omega;
                    o.theta = thetas[h];
                    o.t_origin = w.time();
                    o.base = w.strain();
                    w.setShear(o);
                    if (fragile) {
                        // The gamma0_I protocol: gamma is back at its base after whole cycles, so the
                        // amplitude drop keeps the strain continuous (MODEL.md §8).
                        w.step(S * static_cast<uint64_t>(cycles_initial));
                        o.gamma0 = gamma0;
                        w.setShear(o);
                    }
                    const dem::Measurements m0 = w.measure();
                    w.step(S);  // warm-up cycle
                    std::vector<double> sigma(S + 1);
                    for (uint64_t k = 0; k <= S; ++k) sigma[k] = w.stepMeasuringStress().shear();
                    for (int k : ks) {
                        std::vector<double> sub;
                        for (uint64_t j = 0; j <= S; j += static_cast<uint64_t>(k)) sub.push_back(sigma[j]);
                        const dem::FourierModuli fm = dem::fourierModuli(sub, omega, thetas[h], gamma0);
                        table[{c, k}].push_back({fm.storage, fm.loss});
                        if (fragile)
                            std::printf("%.3f %.4f %d %d %.12g %.12g %.6g %.4f\n", phis[f], thetas[h], seed, k, fm.storage,
                                        fm.loss, m0.pressure, m0.z);
                        else
                            std::printf("%.3f %d %d %.12g %.12g %.6g %.4f\n", phis[f], seed, k, fm.storage, fm.loss,
                                        m0.pressure, m0.z);
                    }
                    std::fflush(stdout);
                }
        }
    } catch (const std::exception& e) {
        std::fprintf(stderr, "stress_every_k: %s\n", e.what());
        return 1;
    }
    std::printf("# summary: phi theta k max|dG'/G'(k=1)| max|dG''/G''(k=1)| max|dG'| max|dG''| | seed scatter at k = 1:"
                " sd(G') sd(G'') sd/|mean| of G' and G''\n");
    for (std::size_t f = 0; f < phis.size(); ++f)
        for (std::size_t h = 0; h < thetas.size(); ++h) {
            const int c = static_cast<int>(f * thetas.size() + h);
            const auto& base = table[{c, 1}];
            auto sd = [&](bool loss) {
                double mean = 0, var = 0;
                for (const auto& g : base) mean += loss ? g.second : g.first;
                mean /= static_cast<double>(base.size());
                for (const auto& g : base) var += std::pow((loss ? g.second : g.first) - mean, 2);
                return std::make_pair(std::sqrt(var / std::max<double>(1.0, static_cast<double>(base.size()) - 1.0)),
                                      std::fabs(mean));
            };
            const auto [sd1, mean1] = sd(false);
            const auto [sd2, mean2] = sd(true);
            for (int k : ks) {
                const auto& row = table[{c, k}];
                double dg1 = 0, dg2 = 0, ag1 = 0, ag2 = 0;
                for (std::size_t s = 0; s < row.size(); ++s) {
                    dg1 = std::max(dg1, std::fabs(row[s].first / base[s].first - 1.0));
                    dg2 = std::max(dg2, std::fabs(row[s].second / base[s].second - 1.0));
                    ag1 = std::max(ag1, std::fabs(row[s].first - base[s].first));
                    ag2 = std::max(ag2, std::fabs(row[s].second - base[s].second));
                }
                std::printf("# %.3f %.4f %2d %.3g %.3g %.3g %.3g | %.3g %.3g %.3g %.3g\n", phis[f], thetas[h], k, dg1, dg2,
                            ag1, ag2, sd1, sd2, sd1 / mean1, sd2 / mean2);
            }
        }
    return 0;
}
