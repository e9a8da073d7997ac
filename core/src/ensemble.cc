// Ensembles over placement seeds (docs/MODEL.md §10).
#include "dem/ensemble.h"

#include <algorithm>
#include <cmath>
#include <set>
#include <tuple>

namespace dem {

namespace {

// The standard deviation of a uniform distribution over an interval of this width: where in a
// grid bracket the transition lies is unknown beyond the bracket (MODEL.md §10).
double uniformSigma(double width) { return width / std::sqrt(12.0); }

bool near(double a, double b) { return std::abs(a - b) <= 1e-9 * std::max(1.0, std::abs(b)); }

// One seed's value of a transition and the grid term of its bracket.
struct SeedValue {
    double value = 0, grid = 0;
};

Uncertain combine(const std::vector<SeedValue>& v, int seeds) {
    Uncertain u;
    u.seeds = seeds;
    u.count = static_cast<int>(v.size());
    if (v.empty()) return u;
    std::vector<double> values;
    double grid = 0;
    for (const auto& s : v) {
        values.push_back(s.value);
        grid += s.grid;
    }
    const Estimate e = estimate(values);
    u.value = e.mean;
    u.seed_error = e.standard_error;
    // The grid term is the same for every seed on a shared grid, so averaging seeds does not
    // shrink it: it adds to the seed spread in quadrature as a systematic term.
    u.grid_error = grid / static_cast<double>(v.size());
    const double se = e.standard_error.value_or(0.0);
    u.error = std::sqrt(se * se + u.grid_error * u.grid_error);
    return u;
}

// phi_th of one seed's curves with the width of the grid bracket it was interpolated in.
std::map<std::pair<double, double>, SeedValue> seedThresholds(const std::vector<ModulusPoint>& points, const Thresholds& th) {
    std::map<std::pair<double, double>, std::vector<double>> phis;  // (gamma0_I, theta) -> grid phis
    for (const auto& p : points) phis[{p.gamma0_initial, p.theta}].push_back(p.phi);
    std::map<std::pair<double, double>, SeedValue> out;
    for (const auto& t : thresholdDensity(points, th)) {
        if (!t.phi_th) continue;
        std::vector<double> grid = phis.at({t.gamma0_initial, t.theta});
        std::sort(grid.begin(), grid.end());
        // thresholdDensity interpolates between neighbours a < phi_th <= b.
        auto b = std::lower_bound(grid.begin(), grid.end(), *t.phi_th);
        double width = 0;
        if (b != grid.end() && b != grid.begin()) width = *b - *std::prev(b);
        out[{t.gamma0_initial, t.theta}] = SeedValue{*t.phi_th, uniformSigma(width)};
    }
    return out;
}

}  // namespace

Estimate estimate(const std::vector<double>& values) {
    Estimate e;
    e.count = static_cast<int>(values.size());
    if (values.empty()) return e;
    double sum = 0;
    for (double v : values) sum += v;
    e.mean = sum / e.count;
    if (e.count >= 2) {
        double ss = 0;
        for (double v : values) ss += (v - e.mean) * (v - e.mean);
        e.standard_error = std::sqrt(ss / (e.count - 1) / e.count);
    }
    return e;
}

std::vector<EnsemblePoint> aggregate(const std::vector<SeedResult>& results) {
    // Every seed's measured value enters the mean, below-noise ones included: the measured number
    // is the unbiased estimate and its noise shows in the standard error; the flag counts say how
    // many seeds were at noise level (MODEL.md §10). tau/P enters only where it is set.
    struct Acc {
        std::vector<uint64_t> seeds;
        std::vector<double> g1, g2, eta, tau, r, z, p;
        EnsemblePoint out;
    };
    std::map<std::tuple<double, double, double>, Acc> groups;
    for (const auto& s : results) {
        Acc& a = groups[{s.point.phi, s.point.gamma0_initial, s.point.theta}];
        a.seeds.push_back(s.seed);
        a.g1.push_back(s.point.storage_modulus);
        a.g2.push_back(s.loss_modulus);
        a.eta.push_back(s.point.viscosity);
        if (s.stress_anisotropy) a.tau.push_back(*s.stress_anisotropy);
        a.r.push_back(s.fabric_anisotropy);
        a.z.push_back(s.z);
        a.p.push_back(s.pressure);
        EnsemblePoint& o = a.out;
        o.storage_below_noise += s.point.storage_below_noise;
        o.loss_below_noise += s.point.loss_below_noise;
        o.pressure_below_noise += s.pressure_below_noise;
        o.unconverged += s.point.unconverged;
        o.noise_floor = std::max(o.noise_floor, s.noise_floor);
    }
    std::vector<EnsemblePoint> out;
    out.reserve(groups.size());
    for (auto& [key, a] : groups) {
        EnsemblePoint o = a.out;
        std::tie(o.phi, o.gamma0_initial, o.theta) = key;
        o.seeds = a.seeds;
        std::sort(o.seeds.begin(), o.seeds.end());
        o.storage_modulus = estimate(a.g1);
        o.loss_modulus = estimate(a.g2);
        o.viscosity = estimate(a.eta);
        o.stress_anisotropy = estimate(a.tau);
        o.fabric_anisotropy = estimate(a.r);
        o.z = estimate(a.z);
        o.pressure = estimate(a.p);
        out.push_back(std::move(o));
    }
    return out;
}

EnsemblePhaseDiagram ensemblePhaseDiagram(const std::map<uint64_t, std::vector<ModulusPoint>>& by_seed,
                                          const Thresholds& th, double sj_gamma0_initial, double sj_theta) {
    EnsemblePhaseDiagram d;
    d.sj_gamma0_initial = sj_gamma0_initial;
    d.sj_theta = sj_theta;
    const int seeds = static_cast<int>(by_seed.size());
    std::set<double> thetas;
    std::map<std::pair<double, double>, PhaseCell> cells;
    std::map<std::pair<double, double>, std::vector<double>> zero;  // G'0 per seed, per cell
    std::map<std::pair<double, double>, std::vector<SeedValue>> phi_th, gamma_dst;
    std::vector<SeedValue> iso, sj;

    for (const auto& [seed, points] : by_seed) {
        d.seeds.push_back(seed);
        for (const auto& p : points) thetas.insert(p.theta);
        // Each seed is classified on its own (MODEL.md §9): phases are counted, never averaged.
        for (const auto& l : classify(points, th)) {
            PhaseCell& c = cells[{l.phi, l.gamma0_initial}];
            c.phi = l.phi;
            c.gamma0_initial = l.gamma0_initial;
            ++c.counts[static_cast<int>(l.phase)];
            ++c.seeds;
            c.unconverged = c.unconverged || l.unconverged;
            zero[{l.phi, l.gamma0_initial}].push_back(l.storage_modulus_zero);
        }

        const auto crossings = seedThresholds(points, th);
        for (const auto& [key, v] : crossings) phi_th[key].push_back(v);
        // phi_iso of this seed: its smallest gamma0_I, the thetas crossing there averaged (MODEL.md §9).
        if (!points.empty()) {
            double g_min = points.front().gamma0_initial;
            for (const auto& p : points) g_min = std::min(g_min, p.gamma0_initial);
            SeedValue sum;
            int n = 0;
            for (const auto& [key, v] : crossings)
                if (key.first == g_min) {
                    sum.value += v.value;
                    sum.grid += v.grid;
                    ++n;
                }
            if (n > 0) iso.push_back(SeedValue{sum.value / n, sum.grid / n});
        }
        for (const auto& [key, v] : crossings)
            if (near(key.first, sj_gamma0_initial) && near(key.second, sj_theta)) {
                sj.push_back(v);
                break;
            }

        // gamma_DST lies in (previous grid amplitude, gamma_DST]; 0 below the smallest.
        std::map<std::pair<double, double>, std::vector<double>> amplitudes;  // (phi, theta) -> grid
        for (const auto& p : points) amplitudes[{p.phi, p.theta}].push_back(p.gamma0_initial);
        for (const auto& g : dstStrain(points, th)) {
            if (!g.gamma_dst) continue;
            double below = 0;
            for (double a : amplitudes.at({g.phi, g.theta}))
                if (a < *g.gamma_dst) below = std::max(below, a);
            gamma_dst[{g.phi, g.theta}].push_back(SeedValue{*g.gamma_dst, uniformSigma(*g.gamma_dst - below)});
        }
    }

    d.thetas.assign(thetas.begin(), thetas.end());
    for (auto& [key, c] : cells) {
        int best = 0;
        for (int k = 1; k < 4; ++k)
            if (c.counts[k] > c.counts[best]) best = k;
        c.most = static_cast<Phase>(best);
        c.storage_modulus_zero = estimate(zero.at(key));
        d.cells.push_back(c);
    }
    // Curves no seed crossed are listed too (value unset), as thresholdDensity lists them.
    std::set<std::pair<double, double>> curves, dst_keys;
    for (const auto& [seed, points] : by_seed)
        for (const auto& p : points) {
            curves.insert({p.gamma0_initial, p.theta});
            dst_keys.insert({p.phi, p.theta});
        }
    for (const auto& key : curves) {
        auto it = phi_th.find(key);
        d.thresholds.push_back({key.first, key.second, combine(it == phi_th.end() ? std::vector<SeedValue>{} : it->second, seeds)});
    }
    for (const auto& key : dst_keys) {
        auto it = gamma_dst.find(key);
        d.dst.push_back({key.first, key.second, combine(it == gamma_dst.end() ? std::vector<SeedValue>{} : it->second, seeds)});
    }
    d.phi_iso = combine(iso, seeds);
    d.phi_sj = combine(sj, seeds);
    return d;
}

}  // namespace dem
