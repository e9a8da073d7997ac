// The paper's protocols on top of World (docs/MODEL.md §7, §8): preparation by slow affine
// compression with relaxation, and oscillatory shear with an initial and a probe amplitude,
// measuring G', G'' of every cycle by trapezoid Fourier integrals evaluated at every step.
//
// Determinism: both protocols are restartable bit for bit. Everything that decides what the
// engine does (which step, which strain schedule, when the relaxation stops) is a function of
// integer counters kept in the checkpoints, never of wall time or of how a run was split.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <sstream>
#include <stdexcept>
#include <string>
#include <utility>

#include "dem/protocols.h"
#include "dem/num.h"
#include "protocols_testing.h"

namespace dem {
namespace {

constexpr double kTwoPi = 2.0 * M_PI;
// A target phi counts as reached when the increment's nominal phi passes it within this margin,
// so that a target written as 0.8 is hit by 0.75 + 500 * 1e-4 = 0.80000000000000004.
constexpr double kTargetTolerance = 1e-12;
// The stop token is polled every this many steps: well under a second at any size we run.
constexpr uint64_t kStopCheckSteps = 1000;
// Progress is reported at most this often (wall clock), plus once at the end.
constexpr double kProgressInterval = 1.0;  // seconds
constexpr uint64_t kNoStep = std::numeric_limits<uint64_t>::max();

// Adds an error for `field` unless `ok`. NaN fails every comparison, so `ok` written as a
// range test (lo <= v && v <= hi) rejects it as well.
void require(std::vector<FieldError>& errors, bool ok, std::string field, std::string value, std::string allowed) {
    if (!ok) errors.push_back(FieldError{std::move(field), std::move(value), std::move(allowed)});
}

void append(std::vector<FieldError>& errors, std::vector<FieldError> more) {
    for (auto& e : more) errors.push_back(std::move(e));
}

using Clock = std::chrono::steady_clock;
double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// Throttled progress reporting; rates are measured over the interval since the last report.
class ProgressMeter {
public:
    explicit ProgressMeter(uint64_t step0) : m_last_time(Clock::now()), m_last_step(step0) {}
    bool due() const { return secondsSince(m_last_time) >= kProgressInterval; }
    // Fills the rate fields from the steps done since the last report and restarts the interval.
    void stamp(Progress& p, uint64_t steps_now) {
        const double dt = secondsSince(m_last_time);
        if (dt > 0 && steps_now > m_last_step) m_rate = static_cast<double>(steps_now - m_last_step) / dt;
        p.steps_per_second = m_rate;
        m_last_time = Clock::now();
        m_last_step = steps_now;
    }

private:
    Clock::time_point m_last_time;
    uint64_t m_last_step;
    double m_rate = 0;
};

// Defined with prepare() below; validate() needs the densest phi the compression reaches.
double phiAfter(const PreparationSpec& s, std::size_t k);
std::size_t incrementsToReach(const PreparationSpec& s, double phi);

}  // namespace

// ======================================================================================
// Preparation (MODEL.md §7)
// ======================================================================================

std::vector<FieldError> validate(const PreparationSpec& s) {
    std::vector<FieldError> e;
    require(e, s.n >= 2 && s.n <= 10'000'000, "n", num(s.n), "[2, 10000000]");
    require(e, s.phi_initial > 0.0 && s.phi_initial <= 0.95, "phi_initial", num(s.phi_initial), "(0, 0.95]");
    require(e, s.dphi > 0.0 && s.dphi <= 0.1, "dphi", num(s.dphi), "(0, 0.1]");
    require(e, s.temperature_threshold > 0.0 && std::isfinite(s.temperature_threshold), "temperature_threshold",
            num(s.temperature_threshold), "a finite number > 0");
    require(e, s.force_balance_tolerance > 0.0 && s.force_balance_tolerance <= 1.0, "force_balance_tolerance",
            num(s.force_balance_tolerance), "(0, 1]");
    require(e, !s.phi_targets.empty(), "phi_targets", "[] (empty)", "at least one target");
    for (std::size_t i = 0; i < s.phi_targets.size(); ++i) {
        const double t = s.phi_targets[i];
        require(e, t >= s.phi_initial - kTargetTolerance && t <= 0.95, "phi_targets[" + num(i) + "]", num(t),
                "[phi_initial = " + num(s.phi_initial) + ", 0.95]");
    }
    // Bound the number of increments so that phi_k = phi_initial + k dphi stays exact enough and a
    // typo (dphi = 1e-9) is caught here rather than after days of compression.
    if (!s.phi_targets.empty() && s.dphi > 0.0 && std::isfinite(s.phi_initial)) {
        const double top = *std::max_element(s.phi_targets.begin(), s.phi_targets.end());
        const double increments = (top - s.phi_initial) / s.dphi;
        require(e, !(increments > 1e7), "dphi", num(s.dphi),
                "at least (max phi_target - phi_initial) / 1e7 = " + num((top - s.phi_initial) / 1e7));
    }
    require(e, s.max_relax_steps >= 1, "max_relax_steps", num(s.max_relax_steps), ">= 1");
    require(e, s.check_interval >= 1 && s.check_interval <= 1'000'000, "check_interval", num(s.check_interval),
            "[1, 1000000]");
    append(e, validate(s.contact));  // fields come named "contact.*", "engine.*"
    append(e, validate(s.engine));
    // The box at the densest phi the compression reaches must hold a pair cutoff twice over, or the
    // minimum image is not unique and World refuses the state: d_max + skin < L/2 (MODEL.md §5).
    if (e.empty()) {
        const double top = *std::max_element(s.phi_targets.begin(), s.phi_targets.end());
        const double phi_max = std::max(s.phi_initial, phiAfter(s, incrementsToReach(s, top)));
        const double need = 2.0 * (1.0 + s.engine.skin);  // d_max = d0 = 1 (MODEL.md §1)
        // The relative margin covers the rounding between this closed form and the per-disk sum.
        auto side = [&](std::size_t n) { return std::sqrt(bidisperseArea(n) / phi_max); };
        if (!(side(s.n) > need * (1.0 + 1e-9))) {
            std::size_t n_min = s.n;
            while (!(side(n_min) > need * (1.0 + 1e-9))) ++n_min;  // a few dozen at most: skin <= 1, phi < 1
            require(e, false, "n", num(s.n),
                    ">= " + num(n_min) + " at phi up to " + num(phi_max) + " with engine.skin = " + num(s.engine.skin) +
                        " (the box side sqrt(disk area / phi) = " + num(side(s.n)) + " must exceed 2 (d_max + skin) = " +
                        num(need) + ")");
        }
    }
    return e;
}

namespace {

// Nominal area fraction after k increments, computed from the integer k (not summed) so that the
// sequence of compressions is the same whatever targets were requested (MODEL.md §7).
double phiAfter(const PreparationSpec& s, std::size_t k) { return s.phi_initial + static_cast<double>(k) * s.dphi; }

// Number of increments needed to reach phi (the first k with phi_k >= phi - tolerance).
std::size_t incrementsToReach(const PreparationSpec& s, double phi) {
    double k = std::ceil((phi - s.phi_initial - kTargetTolerance) / s.dphi);
    std::size_t n = k > 0 ? static_cast<std::size_t>(k) : 0;
    // Guard the division's rounding both ways; the reached-test below is the definition.
    while (n > 0 && phiAfter(s, n - 1) >= phi - kTargetTolerance) --n;
    while (phiAfter(s, n) < phi - kTargetTolerance) ++n;
    return n;
}

}  // namespace

PreparationCheckpoint checkpointAfterTarget(const PreparationSpec& spec, double phi, const WorldState& state,
                                            const RelaxationRecord& relaxation) {
    if (auto errors = validate(spec); !errors.empty())
        throw std::invalid_argument("invalid preparation spec: " + describe(errors));
    const double first = *std::min_element(spec.phi_targets.begin(), spec.phi_targets.end());
    const std::size_t k = incrementsToReach(spec, phi);
    // A target on phi's own increment would be emitted at once, without its increment's record:
    // the state itself is the answer there, no compression is needed.
    if (k >= incrementsToReach(spec, first))
        throw std::invalid_argument("checkpointAfterTarget: phi = " + num(phi) + " is not reached before the spec's first target " +
                                    num(first) + " (an earlier increment of dphi)");
    if (state.particles.size() != spec.n)
        throw std::invalid_argument("checkpointAfterTarget: the state has " + num(state.particles.size()) +
                                    " disks, the spec n = " + num(spec.n));
    if (relaxation.steps == 0 || relaxation.steps_total < relaxation.steps)
        throw std::invalid_argument("checkpointAfterTarget: the state has no relaxation record");
    // What prepare()'s emission saves (on_checkpoint): the relaxed increment k, its relaxation's
    // steps, the totals through it; the new spec's targets all lie at or after it.
    PreparationCheckpoint c;
    c.world = state;
    c.increments_done = k;
    c.targets_emitted = 0;
    c.relaxed = true;
    c.relax_steps_done = relaxation.steps;
    c.relax_steps_total = relaxation.steps_total;
    c.relax_steps_max = relaxation.steps_max;
    return c;
}

RunStatus prepare(const PreparationSpec& spec, const PreparationCallbacks& cb, PreparationCheckpoint* checkpoint) {
    if (auto errors = validate(spec); !errors.empty())
        throw std::invalid_argument("invalid preparation spec: " + describe(errors));

    std::vector<double> targets = spec.phi_targets;
    std::sort(targets.begin(), targets.end());
    const std::size_t k_final = incrementsToReach(spec, targets.back());

    PreparationCheckpoint pos;
    std::unique_ptr<World> world;
    const bool resume = checkpoint != nullptr && checkpoint->world.particles.size() > 0;
    if (resume) {
        const PreparationCheckpoint& c = *checkpoint;
        if (c.world.particles.size() != spec.n || c.targets_emitted > targets.size() || c.increments_done > k_final)
            throw std::invalid_argument(
                "preparation checkpoint does not belong to this spec: it has n = " + num(c.world.particles.size()) +
                ", increments_done = " + num(c.increments_done) + ", targets_emitted = " + num(c.targets_emitted) +
                "; the spec has n = " + num(spec.n) + ", " + num(targets.size()) + " targets, " + num(k_final) +
                " increments");
        pos.increments_done = c.increments_done;
        pos.targets_emitted = c.targets_emitted;
        pos.relaxed = c.relaxed;
        pos.relax_steps_done = c.relax_steps_done;
        world = std::make_unique<World>(c.world, spec.engine.threads);
    } else {
        // MODEL.md §7 step 1: uniform random placement at phi_initial, overlaps allowed, from the seed,
        // then (by default) the overlaps removed by energy minimisation.
        Particles p = makeBidisperse(spec.n);
        const double L = boxSideForPhi(p, spec.phi_initial);
        placeUniformly(p, L, spec.seed);
        // A placement above jamming has no overlap-free configuration; FIRE then stops at this
        // budget (seconds at N = 4000) and the relaxation below finishes the job.
        constexpr std::size_t kPlacementIterations = 100'000;
        if (spec.minimize_placement) removeOverlaps(p, L, kPlacementIterations);
        EngineParams first = spec.engine;
        first.max_overlap_fraction = std::max(first.max_overlap_fraction, 1.0);  // see the first relaxation
        world = std::make_unique<World>(spec.contact, first, std::move(p), L);
    }
    if (resume) {
        pos.relax_steps_total = checkpoint->relax_steps_total;
        pos.relax_steps_max = checkpoint->relax_steps_max;
    }

    auto save = [&]() {
        pos.world = world->state();
        if (checkpoint) *checkpoint = pos;
        if (cb.on_checkpoint) cb.on_checkpoint(pos);
    };

    const auto t_start = Clock::now();
    const std::size_t k_start = pos.increments_done;
    ProgressMeter meter(world->stepCount());
    auto report = [&](bool force) {
        if (!cb.on_progress || (!force && !meter.due())) return;
        Progress p;
        const std::size_t k = pos.increments_done;
        p.fraction = k_final > 0 ? static_cast<double>(k) / static_cast<double>(k_final) : 1.0;
        if (pos.targets_emitted == targets.size()) p.fraction = 1.0;
        p.cycle = static_cast<int>(k);
        p.cycles_total = static_cast<int>(k_final);
        p.step = world->stepCount();
        meter.stamp(p, p.step);
        // Relaxation gets longer near jamming, so the estimate extrapolates increments, not steps.
        const double done = static_cast<double>(k - k_start);
        if (done > 0) p.eta_seconds = secondsSince(t_start) / done * static_cast<double>(k_final - k);
        cb.on_progress(p);
    };

    uint64_t steps_since_stop_check = 0;
    while (true) {
        const std::size_t k = pos.increments_done;
        const double phi = phiAfter(spec, k);

        if (!pos.relaxed) {
            // MODEL.md §7 step 2: relax to mechanical equilibrium, tested every check_interval steps:
            // T < T_th and the largest net force and torque on a non-rattler below
            // force_balance_tolerance times the mean contact force. The force test is what makes it
            // an equilibrium: right after an affine compression the velocities are still those of
            // the previous relaxed state (T < T_th at once, and at dphi = 1e-4 T may never exceed
            // T_th at all), while the new overlaps are unbalanced. No choice of check_interval
            // can pass an unbalanced packing.
            while (true) {
                world->step(static_cast<uint64_t>(spec.check_interval));
                pos.relax_steps_done += static_cast<uint64_t>(spec.check_interval);
                steps_since_stop_check += static_cast<uint64_t>(spec.check_interval);
                const double T = world->kineticTemperature();
                double residual = std::numeric_limits<double>::infinity();
                if (T < spec.temperature_threshold) {
                    residual = world->forceBalance().residual();
                    if (residual < spec.force_balance_tolerance) break;
                }
                if (pos.relax_steps_done >= spec.max_relax_steps) {
                    std::ostringstream os;
                    os << "preparation: relaxation at phi = " << num(phi) << " (increment " << k
                       << ") did not reach mechanical equilibrium (T < " << num(spec.temperature_threshold)
                       << " and force residual < " << num(spec.force_balance_tolerance)
                       << ") within max_relax_steps = " << spec.max_relax_steps << " steps (T = " << num(T);
                    if (T < spec.temperature_threshold) os << ", force residual = " << num(residual);
                    os << " at step " << world->stepCount() << ", t = " << num(world->time()) << ")";
                    throw std::runtime_error(os.str());
                }
                // Stops only ever land after a step: right after scaleBox the World has no Verlet
                // list, and its state() would then lack the tangential histories.
                if (steps_since_stop_check >= kStopCheckSteps) {
                    steps_since_stop_check = 0;
                    if (cb.stop && cb.stop()) {
                        save();
                        return RunStatus::Stopped;
                    }
                    report(false);
                }
            }
            pos.relax_steps_total += pos.relax_steps_done;
            pos.relax_steps_max = std::max(pos.relax_steps_max, pos.relax_steps_done);
            pos.relaxed = true;
            if (k == 0 && world->engineParams().max_overlap_fraction != spec.engine.max_overlap_fraction) {
                // The random placement overlaps by up to a whole diameter, which the runaway check
                // (engine.max_overlap_fraction) is meant to catch during a run. The first relaxation
                // therefore runs with the check open; from here on the user's engine applies.
                WorldState st = world->state();
                st.engine = spec.engine;
                world = std::make_unique<World>(st, spec.engine.threads);
            }
            if (cb.on_increment) {
                const Measurements m = world->measure();
                CompressionIncrement inc{phi, m.pressure, m.z, pos.relax_steps_done, {}};
                inc.relaxation = RelaxationRecord{pos.relax_steps_done, pos.relax_steps_total, pos.relax_steps_max,
                                                  m.kinetic_temperature, world->forceBalance().residual()};
                cb.on_increment(inc);
            }
        }

        while (pos.targets_emitted < targets.size() && targets[pos.targets_emitted] <= phi + kTargetTolerance) {
            const double target = targets[pos.targets_emitted];
            WorldState state = world->state();
            ++pos.targets_emitted;
            if (cb.on_prepared) cb.on_prepared(target, state);
            if (cb.on_checkpoint) {
                pos.world = std::move(state);
                cb.on_checkpoint(pos);
            }
        }
        if (pos.targets_emitted == targets.size()) break;

        if (cb.stop && cb.stop()) {  // cheap enough to poll at every increment boundary too
            save();
            return RunStatus::Stopped;
        }
        report(false);

        // Affine compression to the next nominal phi: phi ∝ 1/L^2, so L scales by sqrt(phi_k / phi_{k+1}).
        world->scaleBox(std::sqrt(phi / phiAfter(spec, k + 1)));
        pos.increments_done = k + 1;
        pos.relaxed = false;
        pos.relax_steps_done = 0;
    }

    if (checkpoint) {
        pos.world = world->state();
        *checkpoint = std::move(pos);
    }
    report(true);
    return RunStatus::Finished;
}

// ======================================================================================
// Oscillation (MODEL.md §8)
// ======================================================================================

std::vector<FieldError> validate(const OscillationSpec& s) {
    std::vector<FieldError> e;
    require(e, s.gamma0_initial >= 0.0 && s.gamma0_initial <= 100.0, "gamma0_initial", num(s.gamma0_initial),
            "[0, 100]");
    require(e, s.gamma0_probe > 0.0 && s.gamma0_probe <= 100.0, "gamma0_probe", num(s.gamma0_probe), "(0, 100]");
    // With dt = 0.05 the bounds give 126 to 1.3e10 steps per cycle.
    require(e, s.omega >= 1e-8 && s.omega <= 1.0, "omega", num(s.omega), "[1e-8, 1]");
    require(e, std::isfinite(s.theta) && std::abs(s.theta) <= 1e3, "theta", num(s.theta), "[-1000, 1000]");
    require(e, s.cycles_initial >= 0 && s.cycles_initial <= 100'000, "cycles_initial", num(s.cycles_initial),
            "[0, 100000]");
    require(e, s.cycles_probe >= 1 && s.cycles_probe <= 100'000, "cycles_probe", num(s.cycles_probe), "[1, 100000]");
    require(e, s.samples_per_cycle >= 0 && s.samples_per_cycle <= 1'000'000, "samples_per_cycle",
            num(s.samples_per_cycle), "[0, 1000000]");
    require(e, s.drift_tolerance > 0.0 && s.drift_tolerance <= 10.0, "drift_tolerance", num(s.drift_tolerance),
            "(0, 10]");
    require(e, s.max_cycles_probe >= 0 && s.max_cycles_probe <= 100'000, "max_cycles_probe", num(s.max_cycles_probe),
            "[0, 100000]");
    return e;
}

FourierModuli fourierModuli(const std::vector<double>& sigma, double omega, double theta, double gamma0) {
    // MODEL.md §8: G' = -(omega/pi) ∫_0^T sigma cos(omega t + theta) dt / gamma0,
    //              G'' = (omega/pi) ∫_0^T sigma sin(omega t + theta) dt / gamma0, T = 2 pi / omega,
    // by the trapezoid rule on t_k = k T / S. (omega/pi) * (T/S) = 2/S: omega cancels, and the
    // phase of sample k is 2 pi k / S + theta exactly, whatever rounding the clock has.
    if (sigma.size() < 2) throw std::invalid_argument("fourierModuli: need at least 2 samples (one interval)");
    (void)omega;
    const std::size_t S = sigma.size() - 1;
    double acc_cos = 0, acc_sin = 0;
    double prev_c = sigma[0] * std::cos(theta), prev_s = sigma[0] * std::sin(theta);
    for (std::size_t k = 1; k <= S; ++k) {
        const double ph = kTwoPi * static_cast<double>(k) / static_cast<double>(S) + theta;
        const double c = sigma[k] * std::cos(ph), s = sigma[k] * std::sin(ph);
        acc_cos += 0.5 * (prev_c + c);
        acc_sin += 0.5 * (prev_s + s);
        prev_c = c;
        prev_s = s;
    }
    const double w = 2.0 / static_cast<double>(S);
    return FourierModuli{-w * acc_cos / gamma0, w * acc_sin / gamma0};
}

ModulusQuality assessQuality(const OscillationResult& r, double drift_tolerance) {
    // MODEL.md §8, "Quality of a modulus".
    ModulusQuality q;
    const CycleModuli *last = nullptr, *previous = nullptr;
    for (const auto& c : r.cycles) {
        if (!c.probe) continue;
        previous = last;
        last = &c;
    }
    if (!last) return q;
    // The noise of the cycle whose moduli are reported (earlier probe cycles may still carry the
    // transient of the switch, which is drift, not noise). 3 x RMS: what noise alone stays below
    // (for Gaussian noise and an RMS estimated from 6 coefficients, all but ~2 % of the time).
    q.noise_floor = 3.0 * last->noise;
    q.pressure_noise_floor = 3.0 * last->pressure_spread;
    // Strictly above the floor to count: a record with no stress at all (floor 0, G' = 0) is noise.
    q.storage_below_noise = !(last->storage_modulus > q.noise_floor);
    q.loss_below_noise = !(last->loss_modulus > q.noise_floor);
    q.pressure_below_noise = !(r.after_switch.pressure > q.pressure_noise_floor);
    if (previous) {
        auto drift = [](double now, double before) {
            const double d = std::fabs(now - before);
            return d == 0.0 ? 0.0 : d / std::fabs(now);  // now = 0 != before: infinite drift
        };
        q.drift_storage = drift(last->storage_modulus, previous->storage_modulus);
        q.drift_loss = drift(last->loss_modulus, previous->loss_modulus);
        q.unconverged = (!q.storage_below_noise && *q.drift_storage > drift_tolerance) ||
                        (!q.loss_below_noise && *q.drift_loss > drift_tolerance);
    }
    return q;
}

namespace {

// The noise of one cycle (MODEL.md §8, "Quality of a modulus") from per-step sums kept in
// OscillationCheckpoint::noise_sums, so that a restored run continues them bit for bit.
class NoiseMeter {
public:
    using Sums = double[OscillationCheckpoint::kNoiseSums];

    NoiseMeter(uint64_t steps_per_cycle, double theta) : m_S(steps_per_cycle), m_theta(theta) {}

    // Harmonics 2..4 of a phase from its cos and sin (angle addition: cheap, and the same bits
    // wherever it is evaluated).
    static void harmonics(double c, double s, double hc[3], double hs[3]) {
        hc[0] = c * c - s * s;
        hs[0] = 2.0 * s * c;
        hc[1] = hc[0] * c - hs[0] * s;
        hs[1] = hs[0] * c + hc[0] * s;
        hc[2] = hc[0] * hc[0] - hs[0] * hs[0];
        hs[2] = 2.0 * hs[0] * hc[0];
    }
    double trend(uint64_t k) const { return static_cast<double>(k) / static_cast<double>(m_S) - 0.5; }

    // In-cycle step k with the cos and sin of its phase (the same ones the moduli use).
    void add(Sums& a, uint64_t k, double sigma, double pressure, double c, double s) const {
        double hc[3], hs[3];
        harmonics(c, s, hc, hs);
        const double u = trend(k);
        a[0] += sigma;
        a[1] += u * sigma;
        a[2] += sigma * c;
        a[3] += sigma * s;
        for (int h = 0; h < 3; ++h) {
            a[4 + h] += sigma * hc[h];
            a[7 + h] += sigma * hs[h];
        }
        if (k == 0) a[10] = pressure;
        const double dp = pressure - a[10];
        a[11] += dp;
        a[12] += dp * dp;
        a[13] += u * dp;
    }

    // Fills noise, pressure_mean and pressure_spread of a cycle of amplitude m.gamma0.
    void finish(const Sums& a, CycleModuli& m) {
        // Fit sigma_k = a + b u_k + c cos p_k + d sin p_k by least squares (4x4 normal equations,
        // Gaussian elimination with partial pivoting). Of the fit only the trend b u_k reaches the
        // harmonics 2..4 (1, cos p, sin p are orthogonal to them over whole periods), so the
        // trend-free harmonic sums are sum sigma cos(m p) - b sum u cos(m p).
        prepareBasis();
        const double S = static_cast<double>(m_S);
        double g[4][5];
        for (int i = 0; i < 4; ++i) {
            for (int j = 0; j < 4; ++j) g[i][j] = m_gram[i][j];
            g[i][4] = a[i];
        }
        for (int col = 0; col < 4; ++col) {
            int piv = col;
            for (int r = col + 1; r < 4; ++r)
                if (std::fabs(g[r][col]) > std::fabs(g[piv][col])) piv = r;
            if (piv != col)
                for (int j = 0; j < 5; ++j) std::swap(g[col][j], g[piv][j]);
            for (int r = col + 1; r < 4; ++r) {
                const double f = g[r][col] / g[col][col];
                for (int j = col; j < 5; ++j) g[r][j] -= f * g[col][j];
            }
        }
        double beta[4];
        for (int i = 3; i >= 0; --i) {
            double v = g[i][4];
            for (int j = i + 1; j < 4; ++j) v -= g[i][j] * beta[j];
            beta[i] = v / g[i][i];
        }
        m.noise = 0;
        // Below 16 steps a cycle cannot resolve its 4th harmonic (nor fit a trend): no noise then.
        if (m.gamma0 > 0 && m_S >= 16 && std::isfinite(beta[1])) {
            // Normalised like G' and G'' ((omega/pi) dt = 2/S, MODEL.md §8).
            double sq = 0;
            for (int h = 0; h < 3; ++h) {
                const double x = (2.0 / S) * (a[4 + h] - beta[1] * m_u_cos[h]) / m.gamma0;
                const double y = (2.0 / S) * (a[7 + h] - beta[1] * m_u_sin[h]) / m.gamma0;
                sq += x * x + y * y;
            }
            m.noise = std::sqrt(sq / 6.0);
        }
        // Pressure: mean, and spread about its linear trend in u.
        const double mean_u = m_gram[0][1] / S, var_u = m_gram[1][1] / S - mean_u * mean_u;
        const double mean_dp = a[11] / S;
        const double var_p = a[12] / S - mean_dp * mean_dp;
        const double cov = a[13] / S - mean_u * mean_dp;
        m.pressure_mean = a[10] + mean_dp;
        m.pressure_spread = std::sqrt(std::max(0.0, var_p - (var_u > 0 ? cov * cov / var_u : 0.0)));
    }

private:
    double phase(uint64_t k) const {
        return kTwoPi * static_cast<double>(k) / static_cast<double>(m_S) + m_theta;
    }
    // Sums over one cycle of the fit basis (1, u, cos p, sin p) against itself and of u against
    // cos/sin(m p), m = 2..4: functions of S and theta only, computed once.
    void prepareBasis() {
        if (m_basis_ready) return;
        for (uint64_t k = 0; k < m_S; ++k) {
            const double ph = phase(k);
            const double b[4] = {1.0, trend(k), std::cos(ph), std::sin(ph)};
            for (int i = 0; i < 4; ++i)
                for (int j = 0; j < 4; ++j) m_gram[i][j] += b[i] * b[j];
            double hc[3], hs[3];
            harmonics(b[2], b[3], hc, hs);
            for (int h = 0; h < 3; ++h) {
                m_u_cos[h] += b[1] * hc[h];
                m_u_sin[h] += b[1] * hs[h];
            }
        }
        m_basis_ready = true;
    }

    uint64_t m_S;
    double m_theta;
    bool m_basis_ready = false;
    double m_gram[4][4] = {}, m_u_cos[3] = {}, m_u_sin[3] = {};
};

}  // namespace

CycleNoise cycleNoise(const std::vector<double>& sigma, const std::vector<double>& pressure, double theta,
                      double gamma0) {
    if (sigma.size() < 2 || pressure.size() != sigma.size())
        throw std::invalid_argument("cycleNoise: need sigma and pressure of one length >= 2 (one per step)");
    NoiseMeter meter(sigma.size(), theta);
    double sums[OscillationCheckpoint::kNoiseSums] = {};
    for (std::size_t k = 0; k < sigma.size(); ++k) {
        const double ph = kTwoPi * static_cast<double>(k) / static_cast<double>(sigma.size()) + theta;
        meter.add(sums, k, sigma[k], pressure[k], std::cos(ph), std::sin(ph));
    }
    CycleModuli m;
    m.gamma0 = gamma0;
    meter.finish(sums, m);
    return CycleNoise{m.noise, m.pressure_mean, m.pressure_spread};
}

struct OscillationRun::Impl {
    OscillationSpec spec;
    std::unique_ptr<World> world;
    uint64_t steps_per_cycle = 0;
    uint64_t samples_per_cycle = 0;  // min(spec.samples_per_cycle, steps_per_cycle)
    uint64_t total_steps = 0;
    uint64_t step_in_run = 0;
    double acc_cos = 0, acc_sin = 0, sigma_prev = 0;
    double noise_sums[OscillationCheckpoint::kNoiseSums] = {};  // see OscillationCheckpoint
    std::unique_ptr<NoiseMeter> noise;  // created in init(), once steps_per_cycle is known
    uint64_t next_seq = 0;
    OscillationResult result;
    // cos/sin of the phase of in-cycle step trig_of (a cache, not part of the checkpoint).
    double cos_prev = 0, sin_prev = 0;
    uint64_t trig_of = kNoStep;

    int probe_cycles = 0;  // planned probe cycles: cycles_probe, or more while unconverged (max_cycles_probe)

    int cyclesTotal() const { return spec.cycles_initial + probe_cycles; }
    // The probe cycles this run will have, as known from the cycles closed so far: a pure function
    // of the result, so that a run restored from a checkpoint plans exactly as the original.
    int plannedProbeCycles() const {
        int done = 0;
        for (const auto& c : result.cycles) done += c.probe ? 1 : 0;
        if (done < spec.cycles_probe) return spec.cycles_probe;
        if (done < spec.max_cycles_probe && assessQuality(result, spec.drift_tolerance).unconverged) return done + 1;
        return done;
    }
    bool done() const { return step_in_run >= total_steps; }
    double phaseAt(uint64_t k) const {
        return kTwoPi * static_cast<double>(k) / static_cast<double>(steps_per_cycle) + spec.theta;
    }
    // Whether in-cycle step k carries a loop sample: samples sit at k_j = floor(j S / n), j < n.
    bool sampled(uint64_t k) const {
        if (samples_per_cycle == 0) return false;
        const uint64_t S = steps_per_cycle, n = samples_per_cycle;
        const uint64_t j = (k * n + S - 1) / S;  // the first j with k_j >= k
        return j < n && (j * S) / n == k;
    }
    void setAmplitude(double gamma0) {
        Oscillation o = world->shear();  // keeps omega, theta, t_origin, base: one phase clock
        o.gamma0 = gamma0;
        world->setShear(o);
    }
    void init() {
        samples_per_cycle = std::min<uint64_t>(static_cast<uint64_t>(spec.samples_per_cycle), steps_per_cycle);
        probe_cycles = plannedProbeCycles();
        total_steps = steps_per_cycle * static_cast<uint64_t>(cyclesTotal());
        noise = std::make_unique<NoiseMeter>(steps_per_cycle, spec.theta);
    }
    void closeCycle(const OscillationCallbacks& cb, uint64_t cycle);
};

namespace {

void requireValid(const OscillationSpec& spec) {
    if (auto errors = validate(spec); !errors.empty())
        throw std::invalid_argument("invalid oscillation spec: " + describe(errors));
}

}  // namespace

OscillationRun::OscillationRun(const OscillationSpec& spec, const WorldState& prepared, int threads)
    : m_impl(std::make_unique<Impl>()) {
    requireValid(spec);
    if (prepared.particles.size() == 0) throw std::invalid_argument("oscillation: the prepared state has no particles");
    Impl& s = *m_impl;
    s.spec = spec;
    s.world = std::make_unique<World>(prepared, threads);

    // MODEL.md §8: a whole number of steps per cycle, so that every cycle boundary (gamma back at
    // its base, the amplitude switch, the Fourier windows) falls exactly on a step; the step is
    // shortened, never lengthened, from the engine's dt.
    const double period = kTwoPi / spec.omega;
    const double dt0 = s.world->engineParams().dt;
    s.steps_per_cycle = static_cast<uint64_t>(std::ceil(period / dt0));
    if (s.steps_per_cycle < 2) s.steps_per_cycle = 2;
    const double dt = period / static_cast<double>(s.steps_per_cycle);
    s.world->setTimeStep(dt);
    s.result.dt = dt;
    s.init();

    // One phase clock for the whole run: t_origin = now, and gamma starts from the prepared
    // state's strain (0 for a fresh preparation), MODEL.md §8.
    const double gamma0_first = spec.cycles_initial > 0 ? spec.gamma0_initial : spec.gamma0_probe;
    s.world->setShear(Oscillation{gamma0_first, spec.omega, spec.theta, s.world->time(), s.world->strain()});
    if (spec.cycles_initial == 0) s.result.after_switch = s.world->measure();
}

namespace {

// Where a run stands inside its current cycle: the one list of what checkpoint() saves and the
// resuming constructor restores (OscillationRun::Impl <-> OscillationCheckpoint).
template <class From, class To>
void copyCyclePosition(const From& from, To& to) {
    to.step_in_run = from.step_in_run;
    to.acc_cos = from.acc_cos;
    to.acc_sin = from.acc_sin;
    to.sigma_prev = from.sigma_prev;
    std::copy(std::begin(from.noise_sums), std::end(from.noise_sums), to.noise_sums);
    to.next_seq = from.next_seq;
}

}  // namespace

OscillationRun::OscillationRun(const OscillationSpec& spec, const OscillationCheckpoint& c, int threads)
    : m_impl(std::make_unique<Impl>()) {
    requireValid(spec);
    Impl& s = *m_impl;
    s.spec = spec;
    const Oscillation& sh = c.world.shear;
    if (c.world.particles.size() == 0 || !(c.partial.dt > 0) || sh.omega != spec.omega || sh.theta != spec.theta)
        throw std::invalid_argument("oscillation checkpoint does not belong to this spec (omega = " + num(sh.omega) +
                                    ", theta = " + num(sh.theta) + ", dt = " + num(c.partial.dt) +
                                    "; the spec has omega = " + num(spec.omega) + ", theta = " + num(spec.theta) + ")");
    s.world = std::make_unique<World>(c.world, threads);
    s.steps_per_cycle = static_cast<uint64_t>(std::llround(kTwoPi / spec.omega / c.partial.dt));
    s.result = c.partial;  // before init(): the planned probe cycles follow from the cycles done
    s.init();
    if (c.step_in_run > s.total_steps)
        throw std::invalid_argument("oscillation checkpoint is at step " + num(c.step_in_run) + " of a run of " +
                                    num(s.total_steps) + " steps");
    copyCyclePosition(c, s);
}

OscillationRun::~OscillationRun() = default;

void OscillationRun::Impl::closeCycle(const OscillationCallbacks& cb, uint64_t cycle) {
    // The last trapezoid interval needs sigma at t = T, i.e. at the first step of the next cycle.
    // measure() evaluates the contact law on the same r^n, c^{n-1/2} that step's force evaluation
    // will use, under the schedule of the cycle that is ending.
    const double sigma_end = world->measure().sigma.shear();
    const uint64_t S = steps_per_cycle;
    acc_cos += 0.5 * (sigma_prev * std::cos(phaseAt(S - 1)) + sigma_end * std::cos(phaseAt(S)));
    acc_sin += 0.5 * (sigma_prev * std::sin(phaseAt(S - 1)) + sigma_end * std::sin(phaseAt(S)));
    trig_of = kNoStep;  // the next cycle starts again at k = 0

    const int c = static_cast<int>(cycle);
    const bool probe = c >= spec.cycles_initial;
    const double gamma0 = probe ? spec.gamma0_probe : spec.gamma0_initial;
    CycleModuli m;
    m.cycle = c;
    m.probe = probe;
    m.gamma0 = gamma0;
    // (omega/pi) * dt = 2/S (see fourierModuli). A cycle at gamma0_I = 0 has no defined modulus.
    const double w = 2.0 / static_cast<double>(S);
    m.storage_modulus = gamma0 > 0 ? -w * acc_cos / gamma0 : 0.0;
    m.loss_modulus = gamma0 > 0 ? w * acc_sin / gamma0 : 0.0;
    m.viscosity = m.loss_modulus / spec.omega;  // eta = G''/omega (MODEL.md §8)
    noise->finish(noise_sums, m);
    result.cycles.push_back(m);
    acc_cos = acc_sin = 0;
    std::fill(std::begin(noise_sums), std::end(noise_sums), 0.0);
    if (cb.on_cycle) cb.on_cycle(m);

    if (c == spec.cycles_initial - 1) {
        // The switch: gamma is back at its base here, so lowering the amplitude keeps it continuous.
        setAmplitude(spec.gamma0_probe);
        result.after_switch = world->measure();
    }
    if (probe) {
        // After the planned probe cycles, one more while unconverged (up to max_cycles_probe).
        probe_cycles = plannedProbeCycles();
        total_steps = steps_per_cycle * static_cast<uint64_t>(cyclesTotal());
    }
    if (c == cyclesTotal() - 1) {
        result.storage_modulus = m.storage_modulus;
        result.loss_modulus = m.loss_modulus;
        result.viscosity = m.viscosity;
        result.quality = assessQuality(result, spec.drift_tolerance);
    }
}

RunStatus OscillationRun::run(const OscillationCallbacks& cb) {
    Impl& s = *m_impl;
    if (s.done()) return RunStatus::Finished;

    const uint64_t S = s.steps_per_cycle;
    ProgressMeter meter(s.step_in_run);
    auto report = [&]() {
        Progress p;
        p.fraction = static_cast<double>(s.step_in_run) / static_cast<double>(s.total_steps);
        p.cycle = static_cast<int>(std::min<uint64_t>(s.step_in_run / S, static_cast<uint64_t>(s.cyclesTotal() - 1)));
        p.cycles_total = s.cyclesTotal();
        p.step = s.step_in_run;
        meter.stamp(p, s.step_in_run);
        if (p.steps_per_second > 0)
            p.eta_seconds = static_cast<double>(s.total_steps - s.step_in_run) / p.steps_per_second;
        cb.on_progress(p);
    };
    auto stopHere = [&]() {
        s.result.steps = s.step_in_run;
        if (cb.on_checkpoint) cb.on_checkpoint(checkpoint());
        return RunStatus::Stopped;
    };

    const uint64_t first = s.step_in_run;
    while (!s.done()) {
        // Poll the stop token every kStopCheckSteps steps of the run, but not before this call has
        // made progress: run() after a stop always moves on.
        if (s.step_in_run % kStopCheckSteps == 0 && s.step_in_run != first) {
            if (cb.stop && cb.stop()) return stopHere();
            if (cb.on_progress && meter.due()) report();
        }
        const uint64_t cycle = s.step_in_run / S, k = s.step_in_run % S;
        const double t = s.world->time(), gamma = s.world->strain();
        // The stress of this step's force evaluation, at t^n = the start of the step (MODEL.md §4).
        const StressTensor st = s.world->stepMeasuringStress();
        const double sigma = st.shear();
        // Trapezoid over [t_{k-1}, t_k] with the phase of each end taken from the in-cycle index.
        // The previous end's cos/sin are kept from the last step (recomputed after a restore:
        // the same function of the same k, so the same bits).
        const double ph = s.phaseAt(k);
        const double cos_k = std::cos(ph), sin_k = std::sin(ph);
        if (k > 0) {
            if (s.trig_of != k - 1) {
                s.cos_prev = std::cos(s.phaseAt(k - 1));
                s.sin_prev = std::sin(s.phaseAt(k - 1));
            }
            s.acc_cos += 0.5 * (s.sigma_prev * s.cos_prev + sigma * cos_k);
            s.acc_sin += 0.5 * (s.sigma_prev * s.sin_prev + sigma * sin_k);
        }
        s.sigma_prev = sigma;
        s.cos_prev = cos_k;
        s.sin_prev = sin_k;
        s.noise->add(s.noise_sums, k, sigma, st.pressure(), cos_k, sin_k);
        if (cb.on_sample && s.sampled(k)) {
            cb.on_sample(LoopSample{s.next_seq, static_cast<int>(cycle), t, gamma, sigma, st.pressure()});
        }
        if (s.sampled(k)) ++s.next_seq;  // numbered whether or not anyone listens: gap-free either way
        ++s.step_in_run;
        s.result.steps = s.step_in_run;

        if (k == S - 1) {
            s.closeCycle(cb, cycle);
            if (!s.done()) {
                if (cb.stop && cb.stop()) return stopHere();  // a stop lands on the boundary (with its checkpoint)
                const int every = cb.checkpoint_every_cycles;
                if (every > 0 && (cycle + 1) % static_cast<uint64_t>(every) == 0 && cb.on_checkpoint)
                    cb.on_checkpoint(checkpoint());
            }
        }
    }
    if (cb.on_progress) report();
    return RunStatus::Finished;
}

OscillationCheckpoint OscillationRun::checkpoint() const {
    const Impl& s = *m_impl;
    OscillationCheckpoint c;
    c.world = s.world->state();
    copyCyclePosition(s, c);
    c.partial = s.result;
    return c;
}

bool OscillationRun::done() const { return m_impl->done(); }
const OscillationResult& OscillationRun::result() const { return m_impl->result; }
const World& OscillationRun::world() const { return *m_impl->world; }

}  // namespace dem
