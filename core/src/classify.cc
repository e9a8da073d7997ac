// Phase classification of oscillatory-shear results (paper Sec. IV; docs/MODEL.md §9).
// Pure functions over a table of (phi, gamma0_I, theta) -> (G', eta) points: no state, no I/O.
#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>
#include <utility>
#include <vector>

#include "dem/protocols.h"

namespace dem {

const char* phaseName(Phase p) {
    switch (p) {
        case Phase::Jammed: return "J";
        case Phase::ShearJammed: return "SJ";
        case Phase::Fragile: return "F";
        case Phase::Unjammed: return "UJ";
    }
    return "?";
}

namespace {

// A state is solid when its storage modulus exceeds G_th strictly (MODEL.md §9); a point exactly
// at the threshold counts as liquid, so that G' = 0 with G_th = 0 is never "solid".
bool solid(double storage_modulus, const Thresholds& th) { return storage_modulus > th.storage_modulus; }

// A point's G' as classification sees it: one below its probe noise floor counts as below G_th
// whatever its value (MODEL.md §8, "Quality of a modulus"), and as 0 where phi_th interpolates.
double effectiveStorage(const ModulusPoint& p) { return p.storage_below_noise ? 0.0 : p.storage_modulus; }
bool solid(const ModulusPoint& p, const Thresholds& th) { return !p.storage_below_noise && solid(p.storage_modulus, th); }

}  // namespace

std::vector<PhaseLabel> classify(const std::vector<ModulusPoint>& points, const Thresholds& th) {
    // G'0(phi) = lim_{gamma0_I -> 0} G' (MODEL.md §9): the table's smallest gamma0_I at this phi.
    // The limit does not depend on theta (no shear history), so the thetas measured there are
    // averaged, which also averages out their statistical scatter.
    // Below-noise values enter the average as 0 (they count as below G_th); if all of them are
    // below noise, so is G'0, which then counts as below G_th too.
    struct ZeroAcc { double gamma0 = 0, sum = 0; int n = 0, below_noise = 0; bool unconverged = false; };
    std::map<double, ZeroAcc> zero;
    for (const auto& p : points) {
        auto [it, inserted] = zero.try_emplace(p.phi, ZeroAcc{p.gamma0_initial});
        ZeroAcc& z = it->second;
        if (p.gamma0_initial < z.gamma0) z = ZeroAcc{p.gamma0_initial};
        if (p.gamma0_initial == z.gamma0) {
            z.sum += effectiveStorage(p);
            ++z.n;
            z.below_noise += p.storage_below_noise ? 1 : 0;
            z.unconverged = z.unconverged || p.unconverged;
        }
    }

    struct GroupAcc { int solid = 0, liquid = 0; bool unconverged = false; };
    std::map<std::pair<double, double>, GroupAcc> groups;  // (phi, gamma0_I), sorted
    for (const auto& p : points) {
        GroupAcc& g = groups[{p.phi, p.gamma0_initial}];
        (solid(p, th) ? g.solid : g.liquid)++;
        g.unconverged = g.unconverged || p.unconverged;
    }

    std::vector<PhaseLabel> labels;
    labels.reserve(groups.size());
    for (const auto& [key, g] : groups) {
        const ZeroAcc& z = zero.at(key.first);
        PhaseLabel label;
        label.phi = key.first;
        label.gamma0_initial = key.second;
        label.storage_modulus_zero = z.sum / z.n;
        label.storage_modulus_zero_below_noise = z.below_noise == z.n;
        label.unconverged = g.unconverged || z.unconverged;
        if (g.solid > 0 && g.liquid > 0) {
            label.phase = Phase::Fragile;  // solid for some theta, liquid for others
        } else if (g.solid > 0) {
            const bool zero_solid = !label.storage_modulus_zero_below_noise && solid(label.storage_modulus_zero, th);
            label.phase = zero_solid ? Phase::Jammed : Phase::ShearJammed;
        } else {
            label.phase = Phase::Unjammed;
        }
        labels.push_back(label);
    }
    return labels;
}

std::vector<DstPoint> dstStrain(const std::vector<ModulusPoint>& points, const Thresholds& th) {
    // gamma_DST(theta) = the smallest gamma0_I at which eta exceeds eta_th (MODEL.md §9).
    std::map<std::pair<double, double>, std::optional<double>> best;  // (phi, theta) -> gamma_DST
    for (const auto& p : points) {
        auto& g = best[{p.phi, p.theta}];
        // A G'' below its noise floor gives an eta below eta_th (MODEL.md §8, "Quality of a modulus").
        const bool thick = !p.loss_below_noise && p.viscosity > th.viscosity;
        if (thick && (!g || p.gamma0_initial < *g)) g = p.gamma0_initial;
    }
    std::vector<DstPoint> out;
    out.reserve(best.size());
    for (const auto& [key, g] : best) out.push_back(DstPoint{key.first, key.second, g});
    return out;
}

std::vector<ThresholdPoint> thresholdDensity(const std::vector<ModulusPoint>& points, const Thresholds& th) {
    // phi_th(gamma0_I, theta): where G'(phi) first crosses G_th upwards, by linear interpolation
    // between the two bracketing densities of the table (MODEL.md §9).
    std::map<std::pair<double, double>, std::vector<std::pair<double, double>>> curves;  // -> (phi, G')
    for (const auto& p : points) curves[{p.gamma0_initial, p.theta}].emplace_back(p.phi, effectiveStorage(p));

    std::vector<ThresholdPoint> out;
    out.reserve(curves.size());
    for (auto& [key, curve] : curves) {
        std::stable_sort(curve.begin(), curve.end(),
                         [](const auto& a, const auto& b) { return a.first < b.first; });
        ThresholdPoint tp{key.first, key.second, std::nullopt};
        for (std::size_t i = 1; i < curve.size(); ++i) {
            const auto [phi_a, g_a] = curve[i - 1];
            const auto [phi_b, g_b] = curve[i];
            if (!solid(g_a, th) && solid(g_b, th)) {
                // g_b > G_th >= g_a, so g_b - g_a > 0 and the fraction lies in (0, 1].
                const double f = (th.storage_modulus - g_a) / (g_b - g_a);
                tp.phi_th = phi_a + f * (phi_b - phi_a);
                break;
            }
        }
        out.push_back(tp);
    }
    return out;
}

CharacteristicDensities characteristicDensities(const std::vector<ModulusPoint>& points, const Thresholds& th,
                                                double gamma0_sj, double theta_sj) {
    CharacteristicDensities out;
    const std::vector<ThresholdPoint> curves = thresholdDensity(points, th);
    if (curves.empty()) return out;

    // phi_iso = lim_{gamma0_I -> 0} phi_th: the smallest gamma0_I of the table, averaged over the
    // thetas that show a crossing there (the limit is theta independent, MODEL.md §9).
    double g_min = curves.front().gamma0_initial;
    for (const auto& c : curves) g_min = std::min(g_min, c.gamma0_initial);
    double sum = 0;
    int n = 0;
    for (const auto& c : curves) {
        if (c.gamma0_initial == g_min && c.phi_th) {
            sum += *c.phi_th;
            ++n;
        }
    }
    if (n > 0) out.phi_iso = sum / n;

    // phi_SJ = phi_th(gamma0_I = 4, theta = 0) in the paper; here the amplitude and phase are
    // arguments, matched to the table within a relative 1e-9 (values come back through decimal text).
    for (const auto& c : curves) {
        const bool g_match = std::abs(c.gamma0_initial - gamma0_sj) <= 1e-9 * std::max(1.0, std::abs(gamma0_sj));
        const bool t_match = std::abs(c.theta - theta_sj) <= 1e-9 * std::max(1.0, std::abs(theta_sj));
        if (g_match && t_match) {
            out.phi_sj = c.phi_th;
            break;
        }
    }
    return out;
}

}  // namespace dem
