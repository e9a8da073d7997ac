// The imposed strain history. gamma(t) is evaluated analytically each step, never summed,
// so that it carries no accumulated rounding however long the run.
#pragma once

#include <cmath>

namespace dem {

// gamma(t) = base + gamma0 (cos theta - cos(omega (t - t_origin) + theta))   (paper Eq. 9; docs/MODEL.md §3)
// gdot(t)  = gamma0 omega sin(omega (t - t_origin) + theta)
// At every cycle boundary, omega (t - t_origin) = 2 pi k, gamma returns to base: an amplitude
// switch there (initial cycles → probe cycles) keeps gamma continuous.
struct Oscillation {
    double gamma0 = 0.0;
    double omega = 0.0;
    double theta = 0.0;
    double t_origin = 0.0;
    double base = 0.0;

    double phase(double t) const { return omega * (t - t_origin) + theta; }
    double strain(double t) const { return base + gamma0 * (std::cos(theta) - std::cos(phase(t))); }
    double rate(double t) const { return gamma0 * omega * std::sin(phase(t)); }
    double period() const { return 2.0 * M_PI / omega; }
};

}  // namespace dem
