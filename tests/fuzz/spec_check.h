// The checks both spec harnesses run on a parsed JobSpec: the daemon's validation and
// canonicalisation (server/convert.cc), and the promises made about its result.
#pragma once

#include <algorithm>
#include <cmath>
#include <exception>
#include <string>
#include <vector>

#include "convert.h"
#include "dem/particles.h"
#include "dem/world.h"
#include "fuzz_common.h"

namespace fuzz {

inline std::string describeErrors(const std::vector<dem::FieldError>& errors) { return dem::describe(errors); }

// The first thing dem::prepare() does with an accepted preparation (core/src/protocols.cc):
// N disks placed at phi_initial in a box of side L(N, phi_initial), a World, its first step
// (the first Verlet build). The harness places at most 64 disks but keeps the box of the real N,
// which is what sizes the engine's cell grid. The box at the top target must be one World accepts
// too (a resumed run builds a World on that state): an accepted spec is a runnable one.
// Past that, the harness does what the daemon does: its job runner (server/executor.cc) catches
// every std::exception and fails the job with the message, so those are clean outcomes.
inline void startPreparation(const shearjam::v1::PreparationSpec& proto) {
    const dem::PreparationSpec spec = shearjam::toCore(proto, 1);
    const std::size_t n = std::min<std::size_t>(spec.n, 64);
    dem::Particles p = dem::makeBidisperse(n);
    const double scale = std::sqrt(static_cast<double>(spec.n) / static_cast<double>(n));
    const double L = dem::boxSideForPhi(p, spec.phi_initial) * scale;
    const double phi_top = *std::max_element(spec.phi_targets.begin(), spec.phi_targets.end());
    dem::placeUniformly(p, L, spec.seed);
    dem::EngineParams first = spec.engine;
    first.max_overlap_fraction = std::max(first.max_overlap_fraction, 1.0);  // as prepare() does
    for (const double side : {L, dem::boxSideForPhi(p, phi_top) * scale}) {
        dem::WorldState check;  // the compression scales the box and the positions (World::scaleBox)
        check.contact = spec.contact;
        check.engine = first;
        check.L = side;
        check.particles = p;
        for (std::size_t k = 0; k < n; ++k) {
            check.particles.x[k] *= side / L;
            check.particles.y[k] *= side / L;
        }
        if (const auto errors = dem::validate(check); !errors.empty())
            violated("an accepted preparation cannot run: World refuses its box", dem::describe(errors));
    }
    try {
        dem::World w(spec.contact, first, std::move(p), L);
        w.step(1);
    } catch (const std::exception&) {
    }
}

// Any message: canonicalize() returns errors or a canonical spec, never throws or crashes.
// Every error names a field, its value and the allowed range (the project's bad-input rule).
// A spec it accepts is a fixed point (the deduplication key must not depend on how many times
// the daemon canonicalises), passes the core's own validation, and, for a sweep, expands into
// points each of which is itself a valid oscillation spec.
inline void checkSpec(shearjam::v1::JobSpec& spec) {
    const shearjam::Limits limits;
    const std::vector<dem::FieldError> errors = shearjam::canonicalize(spec, limits);
    for (const dem::FieldError& e : errors)
        if (e.field.empty() || e.value.empty() || e.allowed.empty())
            violated("a field error without field, value or allowed range", e.message());
    if (!errors.empty()) return;

    const std::string bytes = shearjam::canonicalBytes(spec);
    const std::string hash = shearjam::specHash(bytes);
    if (hash.size() != 16) violated("specHash is not 16 hex digits", hash);
    {
        shearjam::v1::JobSpec again = spec;
        const auto errors2 = shearjam::canonicalize(again, limits);
        if (!errors2.empty()) violated("a canonical spec is refused when canonicalised again", describeErrors(errors2));
        if (shearjam::canonicalBytes(again) != bytes) violated("canonicalize is not idempotent");
        shearjam::v1::JobSpec parsed;
        if (!parsed.ParseFromString(bytes) || shearjam::canonicalBytes(parsed) != bytes)
            violated("the canonical bytes do not parse back to the same spec");
    }

    switch (spec.kind_case()) {
        case shearjam::v1::JobSpec::kPreparation: {
            const auto core = dem::validate(shearjam::toCore(spec.preparation(), 1));
            if (!core.empty()) violated("an accepted preparation fails the core's validation", describeErrors(core));
            startPreparation(spec.preparation());
            break;
        }
        case shearjam::v1::JobSpec::kOscillation: {
            const auto core = dem::validate(shearjam::toCore(spec.oscillation()));
            if (!core.empty()) violated("an accepted oscillation fails the core's validation", describeErrors(core));
            break;
        }
        case shearjam::v1::JobSpec::kSweep: {
            const auto& sweep = spec.sweep();
            const auto prep = dem::validate(shearjam::toCore(shearjam::sweepPreparation(sweep), 1));
            if (!prep.empty()) violated("an accepted sweep's preparation fails the core's validation", describeErrors(prep));
            startPreparation(shearjam::sweepPreparation(sweep));
            const std::vector<shearjam::v1::OscillationSpec> points = shearjam::sweepPoints(sweep, 1);
            const std::size_t expected =
                static_cast<std::size_t>(sweep.phis_size()) * sweep.gamma0_initials_size() * sweep.thetas_size();
            if (points.size() != expected) violated("sweepPoints does not give one point per (phi, gamma0_I, theta)");
            // The daemon submits each point as its own job: each must pass the same validation.
            // A sample keeps the harness fast on sweeps of thousands of points.
            const std::size_t step = std::max<std::size_t>(1, points.size() / 64);
            for (std::size_t k = 0; k < points.size(); k += step) {
                shearjam::v1::JobSpec child;
                *child.mutable_oscillation() = points[k];
                const auto ce = shearjam::canonicalize(child, limits);
                if (!ce.empty()) violated("a point of an accepted sweep is refused", describeErrors(ce));
            }
            break;
        }
        default:
            violated("canonicalize accepted a spec without a kind");
    }
}

}  // namespace fuzz
