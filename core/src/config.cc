#include "dem/config.h"

#include <cmath>

#include "dem/num.h"

namespace dem {
namespace {

// Appends an error unless lo <= v <= hi (and v is finite). Inclusive/exclusive bounds are
// spelled out in `allowed` so the message says exactly what is accepted.
void requireRange(std::vector<FieldError>& out, const char* field, double v, double lo, double hi, bool lo_open,
                  bool hi_open) {
    bool ok = std::isfinite(v) && (lo_open ? v > lo : v >= lo) && (hi_open ? v < hi : v <= hi);
    if (ok) return;
    std::string allowed = std::string(lo_open ? "(" : "[") + num(lo) + ", " + num(hi) + (hi_open ? ")" : "]");
    out.push_back({field, num(v), allowed});
}

}  // namespace

std::vector<FieldError> validate(const ContactParams& p) {
    std::vector<FieldError> e;
    requireRange(e, "contact.kn", p.kn, 0.0, 1e6, true, false);
    requireRange(e, "contact.kt", p.kt, 0.0, 1e6, false, false);
    requireRange(e, "contact.zeta_n", p.zeta_n, 0.0, 1e6, false, false);
    requireRange(e, "contact.zeta_t", p.zeta_t, 0.0, 1e6, false, false);
    requireRange(e, "contact.mu", p.mu, 0.0, 100.0, false, false);
    return e;
}

std::vector<FieldError> validate(const EngineParams& p) {
    std::vector<FieldError> e;
    requireRange(e, "engine.dt", p.dt, 0.0, 1.0, true, false);
    requireRange(e, "engine.skin", p.skin, 0.0, 1.0, true, false);
    requireRange(e, "engine.max_overlap_fraction", p.max_overlap_fraction, 0.0, 1.0, true, false);
    if (p.threads < 1 || p.threads > 256) e.push_back({"engine.threads", std::to_string(p.threads), "[1, 256]"});
    return e;
}

std::string describe(const std::vector<FieldError>& errors) {
    std::string s;
    for (const auto& e : errors) {
        if (!s.empty()) s += "; ";
        s += e.message();
    }
    return s;
}

}  // namespace dem
