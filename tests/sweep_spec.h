// A sweep's JobSpec for test data (the CLI's output, the convert and fuzz tests): n disks over
// phis x gamma0_initials x thetas, everything else left to the defaults.
#pragma once

#include <cstdint>
#include <initializer_list>

#include "shearjam/v1/shearjam.pb.h"

namespace shearjam::test {

inline v1::JobSpec sweepSpec(uint64_t n, std::initializer_list<double> phis, std::initializer_list<double> gamma0_initials,
                             std::initializer_list<double> thetas) {
    v1::JobSpec spec;
    auto* w = spec.mutable_sweep();
    w->mutable_preparation()->set_n(n);
    for (double phi : phis) w->add_phis(phi);
    for (double g : gamma0_initials) w->add_gamma0_initials(g);
    for (double theta : thetas) w->add_thetas(theta);
    return spec;
}

}  // namespace shearjam::test
