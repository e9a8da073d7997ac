// Locating a transition by bisection (docs/MODEL.md §11): phi_th(gamma0_I, theta) in phi on the
// preparation's compression grid, gamma_DST(phi, theta) in log gamma0_I. Pure: the probes are
// looked up through a callback, which says whether each one has a result yet.
#pragma once

#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace dem {

enum class BisectKind { PhiThreshold, GammaDst };

struct BisectProbeResult {
    double value = 0;          // G' (phi_th) or eta (gamma_DST)
    bool above = false;        // solid (G' > G_th above its noise floor) or thickened (eta > eta_th)
    bool below_noise = false;
};

struct BisectPlan {
    BisectKind kind = BisectKind::PhiThreshold;
    double lo = 0, hi = 0;
    double resolution = 1e-3;            // in phi, or in log10 gamma0_I
    double phi_initial = 0, dphi = 0;    // phi_th: probes lie on phi_initial + k dphi (MODEL.md §7)
    double threshold = 1e-4;             // G_th (phi_th), for the interpolation of the estimate
};

struct BisectProbe {
    double x = 0;
    BisectProbeResult result;
};

struct BisectOutcome {
    bool done = false;
    std::vector<double> wanted;      // probes without a result yet: run them, then step again
    std::vector<BisectProbe> used;   // probes with results, in the order the bisection used them
    double lo = 0, hi = 0;           // the bracket now (snapped to the grid)
    std::string not_straddled;       // non-empty: the bracket does not straddle the transition (why)
    std::optional<double> value;     // done: the estimate
    double error = 0;                // done: bracket width / sqrt(12)
    int grid_points = 0;             // a grid over the first bracket at the same resolution
};

// The probe x a bisection would use: phi snapped to the compression grid, gamma0_I as given.
double snapProbe(const BisectPlan& plan, double x);

// Replays the bisection from the plan's bracket. `lookup(x)` returns the probe's result, or
// nullopt when it has none yet (the caller then has it computed).
BisectOutcome bisect(const BisectPlan& plan, const std::function<std::optional<BisectProbeResult>(double x)>& lookup);

}  // namespace dem
