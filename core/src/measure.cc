// Measurements of the current configuration (docs/MODEL.md §6). They evaluate the contact law
// on the stored positions and half-step velocities without touching the history.
#include <algorithm>
#include <cmath>

#include "world_impl.h"

namespace dem {

double World::kineticTemperature() const {
    const Particles& p = m_impl->p;
    double sum = 0.0;  // T = (1/2N) sum m |c|^2, translational, peculiar (MODEL.md §6)
    for (std::size_t k = 0; k < p.size(); ++k) sum += p.m[k] * (p.cx[k] * p.cx[k] + p.cy[k] * p.cy[k]);
    return p.size() ? sum / (2.0 * static_cast<double>(p.size())) : 0.0;
}

namespace {

// Visits every overlapping Verlet pair with its geometry and contact evaluation.
template <class F>
void forEachContact(const World::Impl& m, F&& visit) {
    const Particles& p = m.p;
    const double off = m.offset();
    const double gdot_half = m.shear.rate(m.time - 0.5 * m.ep.dt);
    for (const auto& q : m.pairs) {
        const PairGeometry g = m.geometry(q, off);
        if (g.r2 >= g.dij * g.dij) continue;
        const double dvx = p.cx[q.i] - p.cx[q.j] + gdot_half * g.dy;
        const double dvy = p.cy[q.i] - p.cy[q.j];
        const double spin = p.d[q.i] * p.w[q.i] + p.d[q.j] * p.w[q.j];
        visit(q, g, evalContact(m.cp, g, dvx, dvy, spin, q.ut, m.ep.dt));
    }
}

// Rattlers (MODEL.md §6): a disk with fewer than d+1 = 3 contacts (frictionless) or 2
// (frictional) cannot be mechanically stable; removing it can destabilize its partners, so
// removal repeats until nothing changes. What is left is the graph's k-core (k = min_contacts),
// which is unique, so the order of removal does not matter: peeling one disk at a time from a
// queue gives the same set in O(n + links), where removing whole rounds costs a pass over all
// links per round (and a chain of rattlers peels one disk per round). The preparation asks for
// it every check_interval steps (MODEL.md §7), so its cost is part of the relaxation's.
std::vector<char> markRattlers(std::size_t n, const std::vector<std::pair<uint32_t, uint32_t>>& links,
                               int min_contacts) {
    std::vector<uint32_t> first(n + 1, 0);  // the links of disk k: partner[first[k] .. first[k+1])
    for (auto [i, j] : links) ++first[i + 1], ++first[j + 1];
    for (std::size_t k = 0; k < n; ++k) first[k + 1] += first[k];
    std::vector<uint32_t> partner(2 * links.size());
    std::vector<uint32_t> fill(first.begin(), first.end() - 1);
    for (auto [i, j] : links) partner[fill[i]++] = j, partner[fill[j]++] = i;

    std::vector<int> contacts_left(n);
    std::vector<char> rattler(n, 0);
    std::vector<uint32_t> peel;  // removed disks whose partners have not yet lost them
    peel.reserve(n);
    for (std::size_t k = 0; k < n; ++k) {
        contacts_left[k] = static_cast<int>(first[k + 1] - first[k]);
        if (contacts_left[k] < min_contacts) rattler[k] = 1, peel.push_back(static_cast<uint32_t>(k));
    }
    while (!peel.empty()) {
        const uint32_t k = peel.back();
        peel.pop_back();
        for (uint32_t e = first[k]; e < first[k + 1]; ++e) {
            const uint32_t j = partner[e];
            if (!rattler[j] && --contacts_left[j] < min_contacts) rattler[j] = 1, peel.push_back(j);
        }
    }
    return rattler;
}

}  // namespace

std::unique_ptr<World> World::listedCopy() const {
    if (!m_impl->rebuild_pending) return nullptr;
    auto copy = std::make_unique<World>(state());
    copy->m_impl->rebuild();
    return copy;
}

Measurements World::measure() const {
    if (const auto copy = listedCopy()) return copy->measure();
    const Impl& m = *m_impl;
    const Particles& p = m.p;
    const std::size_t n = p.size();
    Measurements out;
    std::vector<std::pair<uint32_t, uint32_t>> links;
    double sxx = 0, sxy = 0, syx = 0, syy = 0, rxx = 0, rxy = 0, ryy = 0, energy = 0, max_ov = 0;
    forEachContact(m, [&](const NeighborPair& q, const PairGeometry& g, const ContactEval& c) {
        const double fx = c.fn * c.nx - c.ft * c.ny;
        const double fy = c.fn * c.ny + c.ft * c.nx;
        sxx += g.dx * fx;
        sxy += g.dx * fy;
        syx += g.dy * fx;
        syy += g.dy * fy;
        rxx += c.nx * c.nx;
        rxy += c.nx * c.ny;
        ryy += c.ny * c.ny;
        energy += 0.5 * m.cp.kn * c.un * c.un + 0.5 * m.cp.kt * c.ut * c.ut;
        max_ov = std::max(max_ov, -c.un / g.dij);
        links.emplace_back(q.i, q.j);
    });
    const double a = -1.0 / (m.L * m.L);
    out.sigma = {a * sxx, a * sxy, a * syx, a * syy};
    out.shear_stress = out.sigma.shear();
    out.pressure = out.sigma.pressure();
    // Principal values of the symmetrized tensor.
    const double mean = 0.5 * (out.sigma.xx + out.sigma.yy);
    const double rad = std::hypot(0.5 * (out.sigma.xx - out.sigma.yy), out.shear_stress);
    out.sigma1 = mean + rad;
    out.sigma2 = mean - rad;
    out.tau = rad;
    out.stress_anisotropy = out.pressure != 0.0 ? out.tau / out.pressure : 0.0;
    const double inv_n = n ? 1.0 / static_cast<double>(n) : 0.0;
    out.fabric_xx = rxx * inv_n;
    out.fabric_xy = rxy * inv_n;
    out.fabric_yy = ryy * inv_n;
    // R1 - R2 = 2 sqrt(((Rxx - Ryy)/2)^2 + Rxy^2)
    out.fabric_anisotropy = 2.0 * std::hypot(0.5 * (out.fabric_xx - out.fabric_yy), out.fabric_xy);
    out.kinetic_temperature = kineticTemperature();
    out.contacts = links.size();
    out.z = n ? 2.0 * static_cast<double>(links.size()) * inv_n : 0.0;
    out.elastic_energy = energy;
    out.max_overlap_fraction = max_ov;

    const std::vector<char> rattler = markRattlers(n, links, m.cp.mu > 0.0 ? 2 : 3);
    std::size_t nr = 0, backbone_contacts = 0;
    for (std::size_t k = 0; k < n; ++k) nr += rattler[k];
    for (auto [i, j] : links) backbone_contacts += !rattler[i] && !rattler[j];
    out.rattlers = nr;
    out.z_nonrattler = n > nr ? 2.0 * static_cast<double>(backbone_contacts) / static_cast<double>(n - nr) : 0.0;
    return out;
}

ForceBalance World::forceBalance() const {
    if (const auto copy = listedCopy()) return copy->forceBalance();
    const Impl& m = *m_impl;
    const std::size_t n = m.p.size();
    // Net force and torque on every disk from the contact law at r^n, c^{n-1/2} (MODEL.md §2,
    // §7): the forces the next kick would apply, dashpots included.
    std::vector<double> net(3 * n, 0.0);  // per disk: F_x, F_y, sum F_t (torque -(d/2) sum F_t)
    std::vector<std::pair<uint32_t, uint32_t>> links;
    links.reserve(m.pairs.size());
    double sum_fn = 0.0;
    forEachContact(m, [&](const NeighborPair& q, const PairGeometry&, const ContactEval& c) {
        const double x = c.fn * c.nx - c.ft * c.ny;
        const double y = c.fn * c.ny + c.ft * c.nx;
        net[3 * q.i] += x, net[3 * q.i + 1] += y;
        net[3 * q.j] -= x, net[3 * q.j + 1] -= y;
        net[3 * q.i + 2] += c.ft, net[3 * q.j + 2] += c.ft;  // -(d/2) F_t on both disks (MODEL.md §2)
        sum_fn += std::fabs(c.fn_el);
        links.emplace_back(q.i, q.j);
    });
    ForceBalance out;
    out.contacts = links.size();
    if (links.empty()) return out;
    out.mean_contact_force = sum_fn / static_cast<double>(links.size());
    const std::vector<char> rattler = markRattlers(n, links, m.cp.mu > 0.0 ? 2 : 3);
    double worst_f = 0.0, worst_t = 0.0;
    for (std::size_t k = 0; k < n; ++k) {
        if (rattler[k]) continue;
        ++out.non_rattlers;
        // hypot only where the squared norm could beat the running maximum: a square below
        // worst_f^2 (1 - 1e-14) has a hypot below worst_f whatever the two roundings, so skipping
        // it leaves the maximum, and the residual, the same to the bit (NaN and inf still reach
        // hypot, as before).
        const double fx = net[3 * k], fy = net[3 * k + 1];
        if (!(fx * fx + fy * fy < worst_f * worst_f * (1.0 - 1e-14)))
            worst_f = std::max(worst_f, std::hypot(fx, fy));
        worst_t = std::max(worst_t, std::fabs(net[3 * k + 2]));  // |torque| / (d/2): a force
    }
    if (out.non_rattlers == 0 || !(out.mean_contact_force > 0.0)) return out;
    out.max_force = worst_f / out.mean_contact_force;
    out.max_torque = worst_t / out.mean_contact_force;
    return out;
}

std::vector<ContactForce> World::contactForces() const {
    if (const auto copy = listedCopy()) return copy->contactForces();
    std::vector<ContactForce> out;
    const Particles& p = m_impl->p;
    forEachContact(*m_impl, [&](const NeighborPair& q, const PairGeometry& g, const ContactEval& c) {
        out.push_back({p.id[q.i], p.id[q.j], c.nx, c.ny, std::sqrt(g.r2), c.fn, c.ft});
    });
    return out;
}

}  // namespace dem
