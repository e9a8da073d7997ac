// stability_scan: where does the leapfrog of docs/MODEL.md §4 fail?
//
// For packings prepared at several phi it reports
//  (1) the linear estimate: the critical dt of the leapfrog applied to the contact network
//      linearized about the packing (springs kn, kt and dashpots zeta_n, zeta_t on every contact,
//      all sticking), from the spectral radius of the one-step map (docs/STABILITY.md §1);
//  (2) the experiment: the same packing stepped at each dt under a small oscillatory shear,
//      reporting the rotational and translational temperatures and whether the engine stopped
//      with a SimulationError.
// Output: one CSV block per part on stdout, so that docs/STABILITY.md can be regenerated.
#include <Eigen/Dense>
#include <Eigen/Eigenvalues>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>
#include <vector>

#include "dem/protocols.h"

namespace {

using namespace dem;

struct Options {
    std::size_t n = 128;
    std::vector<double> phis = {0.80, 0.82, 0.84, 0.86, 0.90};
    std::vector<double> dts = {0.02, 0.03, 0.04, 0.045, 0.05, 0.055, 0.06, 0.07, 0.08, 0.1};
    double mu = 1.0;
    uint64_t seed = 1;
    uint64_t steps = 6000;
    bool linear = true;
    bool crystal = true;
    double gamma0 = 1e-3, omega = 1e-2;  // shear of the experiment
    double dphi = 1e-3;
};

// The densest case for a small disk: a triangular crystal of small disks (Z = 6), compressed
// by 2 % so that every neighbor touches.
World smallDiskCrystal(const ContactParams& cp) {
    const int nx = 7, ny = 8;  // 7 ≈ 8 sqrt(3)/2: the triangular lattice nearly fills a square; ny even
    const double d = 1.0 / 1.4, a = 0.98 * d;
    Particles p;
    p.resize(nx * ny);
    for (int r = 0; r < ny; ++r)
        for (int c = 0; c < nx; ++c) {
            const int k = r * nx + c;
            p.id[k] = k;
            p.d[k] = d;
            p.m[k] = d * d;
            p.x[k] = (c + 0.5 * (r % 2)) * a;
            p.y[k] = r * a * std::sqrt(3.0) / 2.0;
            p.cx[k] = p.cy[k] = p.w[k] = 0;
        }
    // The box is square: stretch y by 1 % to fit; every disk keeps 6 overlapping neighbors.
    const double L = nx * a;
    for (auto& y : p.y) y *= L / (ny * a * std::sqrt(3.0) / 2.0);
    return World(cp, EngineParams{}, std::move(p), L);
}

std::vector<double> parseList(const char* s) {
    std::vector<double> v;
    char* end = nullptr;
    while (*s) {
        v.push_back(std::strtod(s, &end));
        s = *end == ',' ? end + 1 : end;
        if (*end == '\0') break;
    }
    return v;
}

// One-step leapfrog map of M u' = -C u - K x in mass-scaled coordinates:
//   u' = (1 - dt C^) u - dt K^ x,  x' = x + dt u'.
// With `implicit` (MODEL.md §4, implicit spin self-damping) the diagonal of the spin rows of
// C is taken at the new velocity: (1 + dt D) u' = (1 - dt (C - D)) u - dt K x.
double spectralRadius(const Eigen::MatrixXd& Ch, const Eigen::MatrixXd& Kh, double dt, bool implicit = false) {
    const Eigen::Index m = Ch.rows();
    Eigen::MatrixXd A(2 * m, 2 * m);
    const Eigen::MatrixXd I = Eigen::MatrixXd::Identity(m, m);
    Eigen::VectorXd D = Eigen::VectorXd::Zero(m);
    if (implicit)
        for (Eigen::Index k = 2; k < m; k += 3) D(k) = Ch(k, k);
    const Eigen::VectorXd inv = (Eigen::VectorXd::Ones(m) + dt * D).cwiseInverse();
    Eigen::MatrixXd Cx = Ch;
    Cx.diagonal() -= D;
    const Eigen::MatrixXd U = inv.asDiagonal() * (I - dt * Cx);  // u' from u
    const Eigen::MatrixXd X = inv.asDiagonal() * (-dt * Kh);      // u' from x
    A.topLeftCorner(m, m) = I + dt * X;     // x' = x + dt u'
    A.topRightCorner(m, m) = dt * U;
    A.bottomLeftCorner(m, m) = X;
    A.bottomRightCorner(m, m) = U;
    Eigen::EigenSolver<Eigen::MatrixXd> es(A, false);
    return es.eigenvalues().cwiseAbs().maxCoeff();
}

// Linearized damping and stiffness of the contact network (MODEL.md §2): with v_n = a.u and
// v_t = b.u over the degrees of freedom (c_x, c_y, w) of every disk, C = sum zeta_n a a^T +
// zeta_t b b^T and K = sum kn a a^T + kt b b^T (geometric stiffness of the normal force
// omitted: it is O(P) against O(kn)).
struct Linearized {
    Eigen::MatrixXd Ch, Kh;
    double z = 0;
};

Linearized linearize(const World& w) {
    const Particles& p = w.particles();
    const ContactParams& cp = w.contactParams();
    const std::size_t n = p.size();
    std::map<uint32_t, std::size_t> index;
    for (std::size_t k = 0; k < n; ++k) index[p.id[k]] = k;
    Eigen::MatrixXd C = Eigen::MatrixXd::Zero(3 * n, 3 * n), K = C;
    const auto contacts = w.contactForces();
    for (const auto& c : contacts) {
        const std::size_t i = index[c.id_i], j = index[c.id_j];
        Eigen::VectorXd a = Eigen::VectorXd::Zero(3 * n), b = a;
        a(3 * i) = c.nx, a(3 * i + 1) = c.ny, a(3 * j) = -c.nx, a(3 * j + 1) = -c.ny;
        const double tx = -c.ny, ty = c.nx;
        b(3 * i) = tx, b(3 * i + 1) = ty, b(3 * j) = -tx, b(3 * j + 1) = -ty;
        b(3 * i + 2) = -0.5 * p.d[i];
        b(3 * j + 2) = -0.5 * p.d[j];
        C += cp.zeta_n * a * a.transpose() + cp.zeta_t * b * b.transpose();
        K += cp.kn * a * a.transpose() + cp.kt * b * b.transpose();
    }
    Eigen::VectorXd s(3 * n);  // M^{-1/2}
    for (std::size_t k = 0; k < n; ++k) {
        s(3 * k) = s(3 * k + 1) = 1.0 / std::sqrt(p.m[k]);
        s(3 * k + 2) = 1.0 / std::sqrt(diskInertia(p.m[k], p.d[k]));
    }
    Linearized out;
    out.Ch = s.asDiagonal() * C * s.asDiagonal();
    out.Kh = s.asDiagonal() * K * s.asDiagonal();
    out.z = 2.0 * static_cast<double>(contacts.size()) / static_cast<double>(n);
    return out;
}

// Floppy modes and rattlers give defective eigenvalues at 1 whose computed modulus is off by
// ~sqrt(machine epsilon); growth beyond this tolerance is a real instability.
constexpr double kGrowthTolerance = 1e-5;

bool unstable(const Linearized& lin, double dt, bool implicit) {
    return spectralRadius(lin.Ch, lin.Kh, dt, implicit) > 1.0 + kGrowthTolerance;
}

// First unstable dt on a grid of 0.005, then bisection inside that interval.
double criticalDt(const Linearized& lin, bool implicit = false) {
    double lo = 0.0;
    for (double dt = 0.005; dt <= 0.3 + 1e-12; dt += 0.005) {
        if (!unstable(lin, dt, implicit)) {
            lo = dt;
            continue;
        }
        double hi = dt;
        for (int it = 0; it < 12; ++it) {
            const double mid = 0.5 * (lo + hi);
            (unstable(lin, mid, implicit) ? hi : lo) = mid;
        }
        return lo;
    }
    return lo;
}

// Largest damping eigenvalue alone: the leapfrog's damping-only limit is dt < 2 / lambda_max.
double maxDampingRate(const Linearized& lin) {
    Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> es(lin.Ch, Eigen::EigenvaluesOnly);
    return es.eigenvalues().maxCoeff();
}

double rotationalTemperature(const World& w) {
    const Particles& p = w.particles();
    double s = 0;
    for (std::size_t k = 0; k < p.size(); ++k) s += diskInertia(p.m[k], p.d[k]) * p.w[k] * p.w[k];
    return s / (2.0 * static_cast<double>(p.size()));
}

}  // namespace

int main(int argc, char** argv) {
    Options o;
    for (int i = 1; i + 1 < argc; i += 2) {
        const std::string a = argv[i];
        if (a == "--n") o.n = std::strtoul(argv[i + 1], nullptr, 10);
        else if (a == "--phis") o.phis = parseList(argv[i + 1]);
        else if (a == "--dts") o.dts = parseList(argv[i + 1]);
        else if (a == "--mu") o.mu = std::strtod(argv[i + 1], nullptr);
        else if (a == "--seed") o.seed = std::strtoull(argv[i + 1], nullptr, 10);
        else if (a == "--steps") o.steps = std::strtoull(argv[i + 1], nullptr, 10);
        else if (a == "--linear") o.linear = std::string(argv[i + 1]) != "0";
        else if (a == "--crystal") o.crystal = std::string(argv[i + 1]) != "0";
        else if (a == "--gamma0") o.gamma0 = std::strtod(argv[i + 1], nullptr);
        else if (a == "--omega") o.omega = std::strtod(argv[i + 1], nullptr);
        else if (a == "--dphi") o.dphi = std::strtod(argv[i + 1], nullptr);
        else {
            std::fprintf(stderr, "unknown option %s\n", a.c_str());
            return 2;
        }
    }
    PreparationSpec prep;
    prep.n = o.n;
    prep.seed = o.seed;
    prep.dphi = o.dphi;
    prep.contact.mu = o.mu;
    prep.phi_targets = o.phis;
    std::map<double, WorldState> states;
    PreparationCallbacks cb;
    cb.on_prepared = [&](double phi, const WorldState& s) { states[phi] = s; };
    prepare(prep, cb, nullptr);

    std::printf("# stability_scan --n %zu --mu %g --seed %llu --steps %llu --gamma0 %g --omega %g (prepared with dphi = %g, T_th = 1e-8)\n",
                o.n, o.mu, static_cast<unsigned long long>(o.seed), static_cast<unsigned long long>(o.steps), o.gamma0,
                o.omega, o.dphi);
    if (o.linear) {
        std::printf("\n# linear estimate\nphi,Z,lambda_max_damping,dt_damping_only,dt_critical_linear,dt_critical_linear_implicit_spin\n");
        for (const auto& [phi, s] : states) {
            World w(s);
            const Linearized lin = linearize(w);
            const double lam = maxDampingRate(lin);
            // The full one-step map is 6N x 6N and non-symmetric: affordable up to N ~ 200.
            const bool affordable = w.size() <= 200;
            const double full = affordable ? criticalDt(lin) : std::nan("");
            const double full_implicit = affordable ? criticalDt(lin, true) : std::nan("");
            std::printf("%.4f,%.3f,%.4f,%.4f,%.4f,%.4f\n", phi, lin.z, lam, 2.0 / lam, full, full_implicit);
            std::fflush(stdout);
        }
    }
    if (o.crystal) {
        ContactParams cp;
        cp.mu = o.mu;
        const World c = smallDiskCrystal(cp);
        const Linearized lin = linearize(c);
        const double lam = maxDampingRate(lin);
        std::printf("\n# small-disk triangular crystal (56 disks, spacing 0.98 d)\nZ,lambda_max_damping,dt_damping_only,dt_critical_linear,dt_critical_linear_implicit_spin\n");
        std::printf("%.3f,%.4f,%.4f,%.4f,%.4f\n", lin.z, lam, 2.0 / lam, criticalDt(lin), criticalDt(lin, true));
    }
    std::printf("\n# experiment: gamma0 = %g, omega = %g, theta = 0 from the prepared state\n", o.gamma0, o.omega);
    std::printf("phi,spin_damping,dt,steps_done,T_translational,T_rotational,max_overlap,status\n");
    for (const auto& [phi, s] : states) {
      for (bool implicit : {false, true}) {
        for (double dt : o.dts) {
            WorldState st = s;
            st.engine.dt = dt;
            st.engine.implicit_spin_damping = implicit;
            World w(st);
            Oscillation osc;
            osc.gamma0 = o.gamma0;
            osc.omega = o.omega;
            osc.t_origin = w.time();
            w.setShear(osc);
            std::string status = "ok";
            uint64_t done = 0;
            try {
                for (; done < o.steps; done += 100) w.step(100);
            } catch (const SimulationError& e) {
                status = std::string("stopped: ") + e.what();
                for (char& c : status)
                    if (c == ',') c = ';';
            }
            const Measurements m = w.measure();
            std::printf("%.4f,%s,%.4f,%llu,%.3e,%.3e,%.3e,%s\n", phi, implicit ? "implicit" : "explicit", dt,
                        static_cast<unsigned long long>(done), m.kinetic_temperature, rotationalTemperature(w),
                        m.max_overlap_fraction, status.c_str());
            std::fflush(stdout);
        }
      }
    }
    return 0;
}
