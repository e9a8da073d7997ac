// The measurements of OscillationRun on a given record, for the tests and benchmarks (the
// dem_internals target) and not part of the public API: what they compute is reached through
// OscillationRun's cycles.
#pragma once

#include <vector>

namespace dem {

// G', G'' of one cycle from a stress record sampled at every step (trapezoid rule):
// sigma[k] at t_k = k T/steps, k = 0..steps (MODEL.md §8).
struct FourierModuli { double storage = 0, loss = 0; };
FourierModuli fourierModuli(const std::vector<double>& sigma, double omega, double theta, double gamma0);

// The noise of one cycle as OscillationRun measures it (CycleModuli::noise, pressure_mean,
// pressure_spread): sigma[k], pressure[k] at the S steps k = 0..S-1 of a cycle.
struct CycleNoise { double noise = 0, pressure_mean = 0, pressure_spread = 0; };
CycleNoise cycleNoise(const std::vector<double>& sigma, const std::vector<double>& pressure, double theta,
                      double gamma0);

}  // namespace dem
