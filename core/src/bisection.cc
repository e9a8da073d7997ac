// Locating a transition by bisection (docs/MODEL.md §11).
#include "dem/bisection.h"

#include "dem/num.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>

namespace dem {

namespace {

// 12 significant digits, so that a probe written back as text (a spec, a filter) is the same
// number: 0.75 + 57 * 1e-3 is 0.807, not 0.80700000000000005.
double clean(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.12g", v);
    return std::strtod(buf, nullptr);
}

// The bracket's size in the bisection's own variable.
double width(const BisectPlan& p, double lo, double hi) {
    return p.kind == BisectKind::PhiThreshold ? hi - lo : std::log10(hi / lo);
}

}  // namespace

double snapProbe(const BisectPlan& plan, double x) {
    if (plan.kind == BisectKind::GammaDst || plan.dphi <= 0) return clean(x);
    // A prepared state exists only where the compression stops: phi_initial + k dphi (MODEL.md §7).
    const double k = std::round((x - plan.phi_initial) / plan.dphi);
    return clean(plan.phi_initial + k * plan.dphi);
}

BisectOutcome bisect(const BisectPlan& plan, const std::function<std::optional<BisectProbeResult>(double x)>& lookup) {
    BisectOutcome out;
    double lo = snapProbe(plan, plan.lo), hi = snapProbe(plan, plan.hi);
    out.lo = lo;
    out.hi = hi;
    // A grid over the same bracket at the same resolution: its points, both ends included.
    out.grid_points = static_cast<int>(std::floor(width(plan, lo, hi) / plan.resolution + 1e-9)) + 1;

    const auto r_lo = lookup(lo), r_hi = lookup(hi);
    if (!r_lo) out.wanted.push_back(lo);
    if (!r_hi) out.wanted.push_back(hi);
    if (!r_lo || !r_hi) return out;
    out.used.push_back({lo, *r_lo});
    out.used.push_back({hi, *r_hi});
    const char* what = plan.kind == BisectKind::PhiThreshold ? "solid (G' > G_th)" : "thickened (eta > eta_th)";
    if (r_lo->above || !r_hi->above) {
        out.not_straddled = std::string("the transition must lie inside: lo = ") + num(lo) + " must not be " + what +
                            " and hi = " + num(hi) + " must be; lo is" + (r_lo->above ? "" : " not") + ", hi is" +
                            (r_hi->above ? "" : " not") + " (values " + num(r_lo->value) + ", " + num(r_hi->value) + ")";
        return out;
    }
    BisectProbeResult below = *r_lo, above = *r_hi;
    while (width(plan, lo, hi) > plan.resolution * (1 + 1e-9)) {
        const double mid = snapProbe(plan, plan.kind == BisectKind::PhiThreshold ? 0.5 * (lo + hi) : std::sqrt(lo * hi));
        if (!(mid > lo && mid < hi)) break;  // the compression grid has no state in between
        const auto r = lookup(mid);
        if (!r) {
            out.wanted.push_back(mid);
            out.lo = lo;
            out.hi = hi;
            return out;
        }
        out.used.push_back({mid, *r});
        if (r->above) {
            hi = mid;
            above = *r;
        } else {
            lo = mid;
            below = *r;
        }
    }
    out.lo = lo;
    out.hi = hi;
    out.done = true;
    out.error = (hi - lo) / std::sqrt(12.0);  // uniform within the bracket, as MODEL.md §10
    if (plan.kind == BisectKind::PhiThreshold) {
        // Linear interpolation of G' to G_th between the bracket's ends (MODEL.md §9); a
        // below-noise G' enters as 0.
        const double g_lo = below.below_noise ? 0.0 : below.value;
        const double f = (plan.threshold - g_lo) / (above.value - g_lo);
        out.value = lo + std::clamp(f, 0.0, 1.0) * (hi - lo);
    } else {
        out.value = hi;  // the smallest amplitude seen thickened, as gamma_DST on a grid (MODEL.md §9)
    }
    return out;
}

}  // namespace dem
