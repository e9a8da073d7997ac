// Implicit against explicit spin damping (issue 14 item 9; docs/MODEL.md §4, docs/VALIDATION.md
// "Spin damping"): prepares each seed's states with the default criterion (MODEL.md §7), then
// measures G', G'' from the same prepared state with both spin kicks, so that the difference is
// paired seed by seed. With --prep both, each seed is also prepared with the explicit kick and
// measured with it (the fully explicit scheme against the fully implicit one). One CSV row per
// (seed, phi, gamma0, prep damping, oscillation damping) on stdout; a tool, not a test.
//
//   spin_damping_pair --n 256 --seeds 1,2,3,4,5 --phis 0.82,0.83,0.84,0.85 --gamma0s 1e-3,1e-1
//                     [--omega 0.01] [--ci 10] [--cp 2] [--dt 0.05] [--prep implicit|both]
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <string>
#include <vector>

#include "dem/protocols.h"
#include "dem/world.h"
#include "tool_args.h"

namespace {

using tool_args::parseList;

const char* name(bool implicit) { return implicit ? "implicit" : "explicit"; }

}  // namespace

int main(int argc, char** argv) {
    std::map<std::string, std::string> a = {{"n", "256"},      {"seeds", "1"},          {"phis", "0.82,0.83,0.84,0.85"},
                                            {"gamma0s", "1e-3,1e-1"}, {"omega", "0.01"}, {"ci", "10"},
                                            {"cp", "2"},        {"dt", "0.05"},         {"prep", "implicit"}};
    if (!tool_args::parseOptions(argc, argv, a)) return 2;
    if (a["prep"] != "implicit" && a["prep"] != "both") {
        std::fprintf(stderr, "--prep = %s: allowed implicit or both\n", a["prep"].c_str());
        return 2;
    }
    const double dt = std::stod(a["dt"]);
    std::printf("n,seed,phi,gamma0_initial,omega,cycles_initial,cycles_probe,dt,prep_damping,osc_damping,pressure,z,"
                "storage_modulus,loss_modulus,noise_floor,unconverged,status\n");
    std::vector<bool> preps = {true};
    if (a["prep"] == "both") preps.push_back(false);
    for (double seed : parseList(a["seeds"])) {
        for (bool prep_implicit : preps) {
            dem::PreparationSpec spec;  // the default criterion (MODEL.md §7)
            spec.n = std::stoul(a["n"]);
            spec.seed = static_cast<uint64_t>(seed);
            spec.phi_targets = parseList(a["phis"]);
            spec.engine.dt = dt;
            spec.engine.implicit_spin_damping = prep_implicit;
            std::map<double, dem::WorldState> states;
            dem::PreparationCallbacks cb;
            cb.on_prepared = [&](double phi, const dem::WorldState& s) { states[phi] = s; };
            try {
                dem::prepare(spec, cb, nullptr);
            } catch (const std::exception& e) {
                std::fprintf(stderr, "seed %g, preparation with the %s kick failed: %s\n", seed, name(prep_implicit), e.what());
                continue;
            }
            for (auto& [phi, state] : states) {
                const dem::Measurements m = dem::World(state).measure();
                for (double g0 : parseList(a["gamma0s"])) {
                    // Measured from the same state with both kicks: paired. A fully explicit
                    // preparation is measured with the explicit kick only.
                    std::vector<bool> oscs = prep_implicit ? std::vector<bool>{true, false} : std::vector<bool>{false};
                    for (bool osc_implicit : oscs) {
                        dem::OscillationSpec o;
                        o.gamma0_initial = g0;
                        o.gamma0_probe = 1e-4;
                        o.omega = std::stod(a["omega"]);
                        o.cycles_initial = std::stoi(a["ci"]);
                        o.cycles_probe = std::stoi(a["cp"]);
                        o.samples_per_cycle = 0;
                        dem::WorldState s = state;
                        s.engine.implicit_spin_damping = osc_implicit;
                        double gp = NAN, gpp = NAN, floor = NAN;
                        int unconverged = 0;
                        std::string status = "ok";
                        try {
                            dem::OscillationRun run(o, s);
                            run.run({});
                            gp = run.result().storage_modulus;
                            gpp = run.result().loss_modulus;
                            floor = run.result().quality.noise_floor;
                            unconverged = run.result().quality.unconverged ? 1 : 0;
                        } catch (const dem::SimulationError& e) {
                            status = "failed";  // the explicit kick's instability, if it shows
                            std::fprintf(stderr, "seed %g phi %g gamma0 %g %s: %s\n", seed, phi, g0, name(osc_implicit), e.what());
                        }
                        std::printf("%zu,%llu,%.4f,%g,%g,%d,%d,%g,%s,%s,%.6e,%.5f,%.6e,%.6e,%.3e,%d,%s\n", spec.n,
                                    static_cast<unsigned long long>(spec.seed), phi, g0, o.omega, o.cycles_initial,
                                    o.cycles_probe, dt, name(prep_implicit), name(osc_implicit), m.pressure, m.z, gp, gpp,
                                    floor, unconverged, status.c_str());
                        std::fflush(stdout);
                    }
                }
            }
        }
    }
    return 0;
}
