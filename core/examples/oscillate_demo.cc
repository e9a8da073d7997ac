// shearjam-demo: a small preparation and one oscillatory-shear run, printed per cycle.
//
// Compresses N disks from the random placement at phi_I to --phi (docs/MODEL.md §7), then runs
// Nc_I cycles at --gamma0 and Nc_F probe cycles at --probe (MODEL.md §8), printing G', G'' and
// eta of every cycle and the state right after the amplitude switch (tau/P, R1 - R2, Z).
// An example on top of the core library: it prints to stdout, the library does not.
#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <exception>
#include <string>
#include <type_traits>

#include "dem/protocols.h"

namespace {

struct Options {
    std::size_t n = 256;
    double phi = 0.84;
    double gamma0 = 0.1;   // gamma0_I
    double probe = 1e-4;   // gamma0_F
    double omega = 1e-2;
    double theta = 0.0;
    double mu = 1.0;
    double dphi = 1e-3;
    int cycles_initial = 10;
    int cycles_probe = 10;
    uint64_t seed = 1;
    int threads = 1;
};

void usage(const char* argv0) {
    std::printf(
        "usage: %s [--n N] [--phi PHI] [--gamma0 G0_I] [--probe G0_F] [--omega W] [--theta TH]\n"
        "          [--mu MU] [--dphi DPHI] [--cycles-initial NC_I] [--cycles-probe NC_F]\n"
        "          [--seed S] [--threads T]\n"
        "defaults: N = 256, phi = 0.84, gamma0_I = 0.1, gamma0_F = 1e-4, omega = 0.01, theta = 0,\n"
        "          mu = 1, dphi = 1e-3, Nc_I = Nc_F = 10, seed = 1, threads = 1\n",
        argv0);
}

bool parse(int argc, char** argv, Options& o) {
    for (int i = 1; i < argc; ++i) {
        const std::string a = argv[i];
        if (a == "-h" || a == "--help") return false;
        if (i + 1 >= argc) {
            std::fprintf(stderr, "%s needs a value\n", a.c_str());
            return false;
        }
        const char* v = argv[++i];
        char* end = nullptr;
        errno = 0;
        auto real = [&](double& x) { x = std::strtod(v, &end); };
        auto integer = [&](auto& x) { x = static_cast<std::remove_reference_t<decltype(x)>>(std::strtoll(v, &end, 10)); };
        if (a == "--n") integer(o.n);
        else if (a == "--phi") real(o.phi);
        else if (a == "--gamma0") real(o.gamma0);
        else if (a == "--probe") real(o.probe);
        else if (a == "--omega") real(o.omega);
        else if (a == "--theta") real(o.theta);
        else if (a == "--mu") real(o.mu);
        else if (a == "--dphi") real(o.dphi);
        else if (a == "--cycles-initial") integer(o.cycles_initial);
        else if (a == "--cycles-probe") integer(o.cycles_probe);
        else if (a == "--seed") integer(o.seed);
        else if (a == "--threads") integer(o.threads);
        else {
            std::fprintf(stderr, "unknown option %s\n", a.c_str());
            return false;
        }
        if (end == v || *end != '\0' || errno != 0) {
            std::fprintf(stderr, "%s: cannot read '%s' as a number\n", a.c_str(), v);
            return false;
        }
    }
    return true;
}

double since(std::chrono::steady_clock::time_point t0) {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

}  // namespace

int main(int argc, char** argv) {
    Options o;
    if (!parse(argc, argv, o)) {
        usage(argv[0]);
        return 2;
    }
    try {
        dem::PreparationSpec prep;
        prep.n = o.n;
        prep.seed = o.seed;
        prep.dphi = o.dphi;
        prep.phi_initial = std::min(prep.phi_initial, o.phi);
        prep.phi_targets = {o.phi};
        prep.contact.mu = o.mu;
        prep.engine.threads = o.threads;

        const dem::OscillationSpec osc{.gamma0_initial = o.gamma0, .gamma0_probe = o.probe, .omega = o.omega,
                                       .theta = o.theta, .cycles_initial = o.cycles_initial,
                                       .cycles_probe = o.cycles_probe,
                                       .samples_per_cycle = 0};  // no loop output here: nothing to store it in

        auto errors = dem::validate(prep);
        for (auto& e : dem::validate(osc)) errors.push_back(e);
        if (!errors.empty()) {
            std::fprintf(stderr, "invalid input: %s\n", dem::describe(errors).c_str());
            return 2;
        }

        std::printf("# preparation: N = %zu, mu = %g, seed = %llu, phi %g -> %g in steps of %g\n", o.n, o.mu,
                    static_cast<unsigned long long>(o.seed), prep.phi_initial, o.phi, o.dphi);
        const auto t0 = std::chrono::steady_clock::now();
        dem::WorldState state;
        uint64_t relax_steps = 0;
        dem::PreparationCallbacks pcb;
        pcb.on_increment = [&](const dem::CompressionIncrement& c) { relax_steps += c.relax_steps; };
        pcb.on_prepared = [&](double, const dem::WorldState& s) { state = s; };
        dem::prepare(prep, pcb, nullptr);
        {
            const dem::Measurements m = dem::World(state).measure();
            std::printf("# prepared phi = %.6f: P = %.4e, Z = %.3f (non-rattler %.3f), %llu relaxation steps, %.1f s\n",
                        o.phi, m.pressure, m.z, m.z_nonrattler, static_cast<unsigned long long>(relax_steps), since(t0));
        }

        const auto t1 = std::chrono::steady_clock::now();
        dem::OscillationRun run(osc, state, o.threads);
        std::printf("# oscillation: gamma0_I = %g x %d cycles, gamma0_F = %g x %d cycles, omega = %g, theta = %g\n",
                    o.gamma0, o.cycles_initial, o.probe, o.cycles_probe, o.omega, o.theta);
        std::printf("# %-5s %-6s %-10s %-13s %-13s %-13s\n", "cycle", "phase", "gamma0", "G'", "G''", "eta");
        dem::OscillationCallbacks cb;
        cb.on_cycle = [](const dem::CycleModuli& c) {
            std::printf("  %-5d %-6s %-10g % .6e % .6e % .6e\n", c.cycle, c.probe ? "probe" : "init", c.gamma0,
                        c.storage_modulus, c.loss_modulus, c.viscosity);
            std::fflush(stdout);
        };
        run.run(cb);
        const dem::OscillationResult& r = run.result();
        const dem::Measurements& a = r.after_switch;
        std::printf("# after the switch: tau/P = %.4f, R1-R2 = %.4f, Z = %.3f (non-rattler %.3f), P = %.4e\n",
                    a.stress_anisotropy, a.fabric_anisotropy, a.z, a.z_nonrattler, a.pressure);
        std::printf("# result (last probe cycle): G' = %.6e, G'' = %.6e, eta = %.6e -> %s (G_th = %g)\n",
                    r.storage_modulus, r.loss_modulus, r.viscosity,
                    r.storage_modulus > dem::Thresholds{}.storage_modulus ? "solid" : "liquid",
                    dem::Thresholds{}.storage_modulus);
        const double secs = since(t1);
        std::printf("# %llu steps of dt = %.6g in %.1f s (%.3g particle-steps/s)\n",
                    static_cast<unsigned long long>(r.steps), r.dt, secs,
                    static_cast<double>(r.steps) * static_cast<double>(o.n) / secs);
    } catch (const std::exception& e) {
        std::fprintf(stderr, "error: %s\n", e.what());
        return 1;
    }
    return 0;
}
