// Checks the probe-noise floor of docs/MODEL.md §8 ("Quality of a modulus") by measurement, and
// what the quality flags do to the classification at the paper's thresholds (G_th = 1e-4,
// eta_th = 1e-3). Not a test: its output goes into docs/MODEL.md and docs/VALIDATION.md.
//
//   noise_check --n 256 --seeds 1:4 --phis 0.78,0.80,0.82,0.84 --gammas 0,0.01,0.1,0.5
//       --omega 0.01 --nc-i 4 --nc-f 2 --dphi 1e-3 --unjammed-max 0.80 > rows.csv
//
// gamma0 = 0 means Nc_I = 0 (G'0, the prepared state probed without shear history). Thetas are
// 0 and pi/2. Rows go to stdout as CSV; the summary follows as lines starting with '#'.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "dem/protocols.h"

using namespace dem;

namespace {

std::vector<double> list(const std::string& s) {
    std::vector<double> out;
    std::stringstream in(s);
    std::string item;
    while (std::getline(in, item, ',')) out.push_back(std::stod(item));
    return out;
}

struct Row {
    int seed;
    double phi, gamma0, theta;
    OscillationResult r;
};

}  // namespace

int main(int argc, char** argv) {
    std::size_t n = 256;
    int seed_lo = 1, seed_hi = 4, nc_i = 4, nc_f = 2;
    std::vector<double> phis = {0.78, 0.80, 0.82, 0.84}, gammas = {0, 0.01, 0.1, 0.5};
    double omega = 0.01, dphi = 1e-3, gamma0_probe = 1e-4, unjammed_max = 0.80;
    for (int a = 1; a + 1 < argc; a += 2) {
        const std::string k = argv[a], v = argv[a + 1];
        if (k == "--n") n = std::stoul(v);
        else if (k == "--seeds") { seed_lo = std::stoi(v.substr(0, v.find(':'))); seed_hi = std::stoi(v.substr(v.find(':') + 1)); }
        else if (k == "--phis") phis = list(v);
        else if (k == "--gammas") gammas = list(v);
        else if (k == "--omega") omega = std::stod(v);
        else if (k == "--nc-i") nc_i = std::stoi(v);
        else if (k == "--nc-f") nc_f = std::stoi(v);
        else if (k == "--dphi") dphi = std::stod(v);
        else if (k == "--gamma0-probe") gamma0_probe = std::stod(v);
        else if (k == "--unjammed-max") unjammed_max = std::stod(v);
        else { std::fprintf(stderr, "unknown flag %s\n", k.c_str()); return 2; }
    }
    std::vector<Row> rows;
    std::printf("seed,phi,gamma0_initial,theta,storage,loss,noise_floor,pressure,pressure_noise_floor,drift_storage,"
                "drift_loss,storage_below_noise,loss_below_noise,pressure_below_noise,unconverged\n");
    for (int seed = seed_lo; seed <= seed_hi; ++seed) {
        PreparationSpec ps;
        ps.n = n;
        ps.seed = static_cast<uint64_t>(seed);
        ps.dphi = dphi;
        ps.phi_targets = phis;
        std::map<double, WorldState> states;
        PreparationCallbacks cb;
        cb.on_prepared = [&](double phi, const WorldState& s) { states[phi] = s; };
        prepare(ps, cb, nullptr);
        for (double phi : phis)
            for (double g0 : gammas)
                for (double theta : {0.0, M_PI / 2}) {
                    OscillationSpec os;
                    os.gamma0_initial = g0;
                    os.gamma0_probe = gamma0_probe;
                    os.omega = omega;
                    os.theta = theta;
                    os.cycles_initial = g0 > 0 ? nc_i : 0;
                    os.cycles_probe = nc_f;
                    os.samples_per_cycle = 0;
                    OscillationRun run(os, states.at(phi));
                    try {
                        run.run({});
                    } catch (const SimulationError& e) {
                        std::printf("# seed %d phi %g gamma0 %g theta %g failed: %s\n", seed, phi, g0, theta, e.what());
                        continue;
                    }
                    const OscillationResult& r = run.result();
                    const ModulusQuality& q = r.quality;
                    std::printf("%d,%.4f,%g,%.6f,%.6e,%.6e,%.6e,%.6e,%.6e,%.6e,%.6e,%d,%d,%d,%d\n", seed, phi, g0, theta,
                                r.storage_modulus, r.loss_modulus, q.noise_floor, r.after_switch.pressure,
                                q.pressure_noise_floor, q.drift_storage.value_or(NAN), q.drift_loss.value_or(NAN),
                                q.storage_below_noise, q.loss_below_noise, q.pressure_below_noise, q.unconverged);
                    std::fflush(stdout);
                    rows.push_back({seed, phi, g0, theta, r});
                }
    }

    // 1. The floor against G' of unjammed states: phi <= --unjammed-max (below phi_iso, 0.8009 at
    // N = 256 in docs/VALIDATION.md) and gamma0_I <= 0.01 (UJ there). For pure noise G'/sigma_hat
    // (sigma_hat = floor/3) scatters like a unit normal (a t with 6 degrees of freedom).
    std::printf("# unjammed check (phi <= %g, gamma0_I <= 0.01, both thetas)\n", unjammed_max);
    double sum2_storage = 0, sum2_loss = 0;
    int count = 0, positive_above = 0, above_paper_raw = 0, above_paper_flagged = 0;
    for (const auto& w : rows) {
        if (w.phi > unjammed_max || w.gamma0 > 0.01) continue;
        const double sig = w.r.quality.noise_floor / 3;
        if (!(sig > 0)) continue;
        sum2_storage += (w.r.storage_modulus / sig) * (w.r.storage_modulus / sig);
        sum2_loss += (w.r.loss_modulus / sig) * (w.r.loss_modulus / sig);
        ++count;
        positive_above += w.r.storage_modulus > w.r.quality.noise_floor;
        above_paper_raw += w.r.storage_modulus > 1e-4;
        above_paper_flagged += w.r.storage_modulus > 1e-4 && !w.r.quality.storage_below_noise;
    }
    std::printf("# points %d: RMS G'/sigma_hat %.2f, RMS G''/sigma_hat %.2f, G' above the floor %d; "
                "G' > 1e-4 raw %d, not below noise %d\n",
                count, std::sqrt(sum2_storage / std::max(count, 1)), std::sqrt(sum2_loss / std::max(count, 1)),
                positive_above, above_paper_raw, above_paper_flagged);

    // 2. Scaling of the floor with P and N: sigma_hat gamma0_F sqrt(N) / (pressure spread), which
    // MODEL.md §8 expects to be a number of order sqrt(tau_c / T), the same for every N.
    double ratio_sum = 0;
    int ratio_n = 0;
    for (const auto& w : rows) {
        const CycleModuli& c = w.r.cycles.back();
        if (c.pressure_spread > 0 && c.noise > 0) {
            ratio_sum += std::log(c.noise * gamma0_probe / c.pressure_spread);
            ++ratio_n;
        }
    }
    std::printf("# geometric mean of (noise gamma0_F / pressure spread) over all points: %.3f (N = %zu, omega = %g)\n",
                std::exp(ratio_sum / std::max(ratio_n, 1)), n, omega);

    // 3. Classification at the paper's thresholds, per seed, with and without the flags.
    for (bool flags : {false, true}) {
        std::printf("# phases at G_th = 1e-4, eta_th = 1e-3, %s (rows gamma0_I, columns phi; seeds %d..%d)\n",
                    flags ? "with the quality flags" : "raw values", seed_lo, seed_hi);
        std::map<std::pair<double, double>, std::string> cell;
        for (int seed = seed_lo; seed <= seed_hi; ++seed) {
            std::vector<ModulusPoint> pts;
            for (const auto& w : rows) {
                if (w.seed != seed) continue;
                ModulusPoint p{w.phi, w.gamma0, w.theta, w.r.storage_modulus, w.r.viscosity};
                if (flags) {
                    p.storage_below_noise = w.r.quality.storage_below_noise;
                    p.loss_below_noise = w.r.quality.loss_below_noise;
                    p.unconverged = w.r.quality.unconverged;
                }
                pts.push_back(p);
            }
            for (const auto& l : classify(pts, Thresholds{1e-4, 1e-3})) {
                std::string& c = cell[{l.gamma0_initial, l.phi}];
                c += (c.empty() ? "" : " ") + std::string(phaseName(l.phase)) + (l.unconverged ? "*" : "");
            }
        }
        for (double g0 : gammas) {
            std::printf("# %-6g", g0);
            for (double phi : phis) std::printf(" | %-24s", cell[{g0, phi}].c_str());
            std::printf("\n");
        }
    }
    return 0;
}
