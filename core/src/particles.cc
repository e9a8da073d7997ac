#include "dem/particles.h"

#include <cmath>

namespace dem {

void Particles::resize(std::size_t n) {
    id.resize(n);
    for (auto* v : {&x, &y, &cx, &cy, &w, &d, &m}) v->resize(n);
}

void Particles::copyTo(std::size_t from, Particles& out, std::size_t to) const {
    out.id[to] = id[from];
    out.x[to] = x[from];
    out.y[to] = y[from];
    out.cx[to] = cx[from];
    out.cy[to] = cy[from];
    out.w[to] = w[from];
    out.d[to] = d[from];
    out.m[to] = m[from];
}

Particles makeBidisperse(std::size_t n) {
    Particles p;
    p.resize(n);
    const std::size_t n_large = n - n / 2;
    for (std::size_t k = 0; k < n; ++k) {
        const double d = k < n_large ? 1.0 : 1.0 / 1.4;  // docs/MODEL.md §1: d0 and d0/1.4
        p.id[k] = static_cast<uint32_t>(k);
        p.d[k] = d;
        p.m[k] = d * d;  // m = m0 (d/d0)^2, equal areal density
        p.x[k] = p.y[k] = p.cx[k] = p.cy[k] = p.w[k] = 0.0;
    }
    return p;
}

double totalDiskArea(const Particles& p) {
    double a = 0.0;
    for (double d : p.d) a += M_PI * d * d / 4.0;
    return a;
}

double bidisperseArea(std::size_t n) {
    const double large = static_cast<double>(n - n / 2), small = static_cast<double>(n / 2);
    return M_PI / 4.0 * (large + small / (1.4 * 1.4));  // docs/MODEL.md §1: d0 and d0/1.4
}

double boxSideForPhi(const Particles& p, double phi) { return std::sqrt(totalDiskArea(p) / phi); }

namespace {
// splitmix64 (Steele, Lea & Flood 2014): tiny, fully specified, identical everywhere.
uint64_t splitmix64(uint64_t& s) {
    uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}
double unitInterval(uint64_t& s) { return static_cast<double>(splitmix64(s) >> 11) * 0x1.0p-53; }
}  // namespace

void placeUniformly(Particles& p, double L, uint64_t seed) {
    uint64_t s = seed;
    for (std::size_t k = 0; k < p.size(); ++k) {
        p.x[k] = L * unitInterval(s);
        p.y[k] = L * unitInterval(s);
        p.cx[k] = p.cy[k] = p.w[k] = 0.0;
    }
}

}  // namespace dem
