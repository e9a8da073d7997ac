// Records of what runs produce: checkpoints, states, loop samples, cycles, results (records.h).
#include "records.h"

namespace shearjam::records {

namespace {

int code(StateOrigin o) { return static_cast<int>(o); }

// Quality flags of a results row (schema 2): one bit per ModulusQuality flag.
constexpr int64_t kStorageBelowNoise = 1, kLossBelowNoise = 2, kPressureBelowNoise = 4, kUnconverged = 8;

int64_t qualityFlags(const dem::ModulusQuality& q) {
    return (q.storage_below_noise ? kStorageBelowNoise : 0) | (q.loss_below_noise ? kLossBelowNoise : 0) |
           (q.pressure_below_noise ? kPressureBelowNoise : 0) | (q.unconverged ? kUnconverged : 0);
}

const char* const kStateColumns =
    "id, origin, job_id, n, phi, name, pressure, z, relax_steps, relax_steps_total, relax_steps_max, "
    "relax_temperature, relax_force_residual";

std::string stateSelect(bool with_data) {
    return std::string("SELECT ") + kStateColumns + (with_data ? ", data" : "") + " FROM states WHERE ";
}

StateRecord readState(Statement& q, bool with_data) {
    StateRecord s;
    dem::RelaxationRecord& x = s.relaxation;
    q.getColumns(0, s.id, s.origin, s.job_id, s.n, s.phi, s.name, s.pressure, s.z, x.steps, x.steps_total, x.steps_max,
                 x.temperature, x.force_residual);
    if (with_data) s.data = q.getBlob(13);
    return s;
}

std::optional<StateRecord> oneState(Query& q, bool with_data) {
    if (!q->step()) return std::nullopt;
    return readState(*q, with_data);
}

}  // namespace

// ---------------------------------------------------------------- checkpoints

std::optional<std::string> checkpoint(Connection& c, uint64_t job_id) {
    auto q = c.prepare("SELECT data FROM checkpoints WHERE job_id = ?");
    q->bind(1, job_id);
    if (!q->step()) return std::nullopt;
    return q->getBlob(0);
}

void saveCheckpoint(Connection& c, uint64_t job_id, const std::string& data, uint64_t next_seq) {
    auto q = c.prepare(
        "INSERT INTO checkpoints(job_id, data, next_seq, updated_ms) VALUES (?, ?, ?, ?) "
        "ON CONFLICT(job_id) DO UPDATE SET data = excluded.data, next_seq = excluded.next_seq, updated_ms = excluded.updated_ms");
    q->bind(1, job_id).bindBlob(2, data).bind(3, next_seq).bind(4, nowUnixMs()).exec();
}

void dropCheckpoint(Connection& c, uint64_t job_id) {
    c.prepare("DELETE FROM checkpoints WHERE job_id = ?")->bind(1, job_id).exec();
}

// ---------------------------------------------------------------- states

uint64_t saveState(Connection& c, const StateRecord& s) {
    // ON CONFLICT keeps the id: a resumed preparation re-emits the same state (same bytes). The
    // unique index covers job_id != 0 only, so an imported state is always a new row.
    auto q = c.prepare(
        "INSERT INTO states(origin, job_id, phi, phi_actual, n, name, pressure, z, data, created_ms, relax_steps, "
        "relax_steps_total, relax_steps_max, relax_temperature, relax_force_residual) "
        "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?) "
        "ON CONFLICT(job_id, origin, phi) WHERE job_id != 0 DO UPDATE SET data = excluded.data, "
        "phi_actual = excluded.phi_actual, pressure = excluded.pressure, z = excluded.z, "
        "relax_steps = excluded.relax_steps, relax_steps_total = excluded.relax_steps_total, "
        "relax_steps_max = excluded.relax_steps_max, relax_temperature = excluded.relax_temperature, "
        "relax_force_residual = excluded.relax_force_residual");
    q->bind(1, code(s.origin)).bind(2, s.job_id).bind(3, s.phi).bind(4, s.phi_actual).bind(5, s.n).bind(6, s.name);
    q->bind(7, s.pressure).bind(8, s.z).bindBlob(9, s.data).bind(10, nowUnixMs());
    const dem::RelaxationRecord& r = s.relaxation;
    q->bind(11, r.steps).bind(12, r.steps_total).bind(13, r.steps_max).bind(14, r.temperature).bind(15, r.force_residual);
    q->exec();
    return static_cast<uint64_t>(c.lastInsertRowid());
}

std::optional<StateRecord> stateById(Connection& c, uint64_t id, bool with_data) {
    auto q = c.prepare(stateSelect(with_data) + "id = ?");
    q->bind(1, id);
    return oneState(q, with_data);
}

std::optional<StateRecord> preparedState(Connection& c, uint64_t job_id, double phi, bool with_data) {
    auto q = c.prepare(stateSelect(with_data) + "job_id = ? AND origin = ? AND abs(phi - ?) <= 1e-12");
    q->bind(1, job_id).bind(2, code(StateOrigin::Prepared)).bind(3, phi);
    return oneState(q, with_data);
}

std::optional<StateRecord> finalState(Connection& c, uint64_t job_id, bool with_data) {
    auto q = c.prepare(stateSelect(with_data) + "job_id = ? AND origin = ?");
    q->bind(1, job_id).bind(2, code(StateOrigin::Final));
    return oneState(q, with_data);
}

std::vector<StateRecord> preparedStates(Connection& c, uint64_t job_id) {
    auto q = c.prepare(stateSelect(false) + "job_id = ? AND origin = ? ORDER BY phi");
    q->bind(1, job_id).bind(2, code(StateOrigin::Prepared));
    std::vector<StateRecord> out;
    while (q->step()) out.push_back(readState(*q, false));
    return out;
}

std::vector<StateRecord> listStates(Connection& c, uint64_t after_id, uint64_t job_id, int limit, bool with_data) {
    auto q = c.prepare(stateSelect(with_data) + "id > ?" + (job_id ? " AND job_id = ?" : "") + " ORDER BY id LIMIT ?");
    int k = 1;
    q->bind(k++, after_id);
    if (job_id) q->bind(k++, job_id);
    q->bind(k++, limit);
    std::vector<StateRecord> out;
    while (q->step()) out.push_back(readState(*q, with_data));
    return out;
}

// ---------------------------------------------------------------- loop samples, cycles

void saveSamples(Connection& c, uint64_t job_id, const std::vector<dem::LoopSample>& samples) {
    auto q = c.prepare(
        "INSERT OR REPLACE INTO loop_samples(job_id, seq, cycle, t, gamma, shear_stress, pressure) VALUES (?, ?, ?, ?, ?, ?, ?)");
    for (const auto& s : samples) {
        q->bind(1, job_id).bind(2, s.seq).bind(3, s.cycle).bind(4, s.t).bind(5, s.gamma);
        q->bind(6, s.shear_stress).bind(7, s.pressure).exec();
        q->reset();
    }
}

void dropSamplesFrom(Connection& c, uint64_t job_id, uint64_t first_seq) {
    c.prepare("DELETE FROM loop_samples WHERE job_id = ? AND seq >= ?")->bind(1, job_id).bind(2, first_seq).exec();
}

std::vector<dem::LoopSample> samples(Connection& c, uint64_t job_id, uint64_t from_seq, int limit) {
    auto q = c.prepare(
        "SELECT seq, cycle, t, gamma, shear_stress, pressure FROM loop_samples "
        "WHERE job_id = ? AND seq >= ? ORDER BY seq LIMIT ?");
    q->bind(1, job_id).bind(2, from_seq).bind(3, limit);
    std::vector<dem::LoopSample> out;
    while (q->step()) {
        dem::LoopSample s;
        q->getColumns(0, s.seq, s.cycle, s.t, s.gamma, s.shear_stress, s.pressure);
        out.push_back(s);
    }
    return out;
}

std::optional<uint64_t> samplesStored(Connection& c, uint64_t job_id) {
    auto q = c.prepare("SELECT max(seq) FROM loop_samples WHERE job_id = ?");
    q->bind(1, job_id);
    if (!q->step() || q->isNull(0)) return std::nullopt;
    return static_cast<uint64_t>(q->getInt(0)) + 1;
}

void saveCycle(Connection& c, uint64_t job_id, const dem::CycleModuli& m) {
    auto q = c.prepare(
        "INSERT OR REPLACE INTO cycle_moduli(job_id, cycle, probe, gamma0, storage_modulus, loss_modulus, viscosity, "
        "noise, pressure_mean, pressure_spread) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
    q->bind(1, job_id).bind(2, m.cycle).bind(3, m.probe ? 1 : 0).bind(4, m.gamma0).bind(5, m.storage_modulus);
    q->bind(6, m.loss_modulus).bind(7, m.viscosity).bind(8, m.noise).bind(9, m.pressure_mean);
    q->bind(10, m.pressure_spread).exec();
}

void dropCycles(Connection& c, uint64_t job_id) {
    c.prepare("DELETE FROM cycle_moduli WHERE job_id = ?")->bind(1, job_id).exec();
}

std::vector<CycleRecord> cycles(Connection& c, uint64_t job_id) {
    auto q = c.prepare(
        "SELECT cycle, probe, gamma0, storage_modulus, loss_modulus, viscosity, noise, pressure_mean, "
        "pressure_spread FROM cycle_moduli WHERE job_id = ? ORDER BY cycle");
    q->bind(1, job_id);
    std::vector<CycleRecord> out;
    while (q->step()) {
        CycleRecord r;
        dem::CycleModuli& m = r.moduli;
        q->getColumns(0, m.cycle, m.probe, m.gamma0, m.storage_modulus, m.loss_modulus, m.viscosity);
        if ((r.has_noise = !q->isNull(6))) m.noise = q->getDouble(6);
        if ((r.has_pressure_mean = !q->isNull(7))) m.pressure_mean = q->getDouble(7);
        if ((r.has_pressure_spread = !q->isNull(8))) m.pressure_spread = q->getDouble(8);
        out.push_back(r);
    }
    return out;
}

// ---------------------------------------------------------------- results

void saveResult(Connection& c, const ResultRecord& r) {
    auto q = c.prepare(
        "INSERT OR REPLACE INTO results(job_id, n, seed, mu, phi, gamma0_initial, gamma0_probe, theta, omega, "
        "storage_modulus, loss_modulus, viscosity, stress_anisotropy, fabric_anisotropy, z, z_nonrattler, "
        "pressure, shear_stress, steps, dt, noise_floor, pressure_noise_floor, drift_storage, drift_loss, quality_flags) "
        "VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)");
    q->bind(1, r.job_id).bind(2, r.n).bind(3, r.seed).bind(4, r.mu).bind(5, r.phi);
    q->bind(6, r.gamma0_initial).bind(7, r.gamma0_probe).bind(8, r.theta).bind(9, r.omega);
    q->bind(10, r.storage_modulus).bind(11, r.loss_modulus).bind(12, r.viscosity);
    q->bind(13, r.stress_anisotropy).bind(14, r.fabric_anisotropy).bind(15, r.z).bind(16, r.z_nonrattler);
    q->bind(17, r.pressure).bind(18, r.shear_stress).bind(19, r.steps).bind(20, r.dt);
    if (r.quality) {
        const dem::ModulusQuality& qual = *r.quality;
        q->bind(21, qual.noise_floor).bind(22, qual.pressure_noise_floor);
        if (qual.drift_storage) q->bind(23, *qual.drift_storage);
        else q->bindNull(23);
        if (qual.drift_loss) q->bind(24, *qual.drift_loss);
        else q->bindNull(24);
        q->bind(25, qualityFlags(qual));
    } else {
        for (int k = 21; k <= 25; ++k) q->bindNull(k);
    }
    q->exec();
}

std::vector<ResultRecord> results(Connection& c, const ResultFilter& f) {
    std::string sql =
        "SELECT r.job_id, j.parent_id, r.n, r.seed, r.mu, r.phi, r.gamma0_initial, r.gamma0_probe, r.theta, r.omega, "
        "r.storage_modulus, r.loss_modulus, r.viscosity, r.stress_anisotropy, r.fabric_anisotropy, r.z, r.z_nonrattler, "
        "r.pressure, r.shear_stress, r.steps, r.dt, r.noise_floor, r.pressure_noise_floor, r.drift_storage, "
        "r.drift_loss, r.quality_flags FROM results r JOIN jobs j ON j.id = r.job_id WHERE r.job_id > ?";
    struct Col {
        const char* name;
        const ValueRange& range;
    };
    const Col cols[] = {{"phi", f.phi}, {"gamma0_initial", f.gamma0_initial}, {"theta", f.theta},
                        {"mu", f.mu},   {"n", f.n},                           {"omega", f.omega}};
    std::vector<double> binds;
    for (const auto& col : cols) {
        if (col.range.min) {
            sql += std::string(" AND r.") + col.name + " >= ?";
            binds.push_back(*col.range.min);
        }
        if (col.range.max) {
            sql += std::string(" AND r.") + col.name + " <= ?";
            binds.push_back(*col.range.max);
        }
    }
    if (f.sweep_id) sql += " AND r.job_id IN (SELECT job_id FROM sweep_members WHERE sweep_id = ?)";
    sql += " ORDER BY r.job_id LIMIT ?";
    auto q = c.prepare(sql);
    int k = 1;
    q->bind(k++, f.after_job_id);
    for (double b : binds) q->bind(k++, b);
    if (f.sweep_id) q->bind(k++, f.sweep_id);
    q->bind(k++, f.limit);
    std::vector<ResultRecord> out;
    while (q->step()) {
        ResultRecord r;
        q->getColumns(0, r.job_id, r.sweep_id, r.n, r.seed, r.mu, r.phi, r.gamma0_initial, r.gamma0_probe, r.theta,
                      r.omega, r.storage_modulus, r.loss_modulus, r.viscosity, r.stress_anisotropy, r.fabric_anisotropy,
                      r.z, r.z_nonrattler, r.pressure, r.shear_stress, r.steps, r.dt);
        if (!q->isNull(21)) {  // NULL: a result stored before quality was measured
            dem::ModulusQuality qual;
            q->getColumns(21, qual.noise_floor, qual.pressure_noise_floor);
            if (!q->isNull(23)) qual.drift_storage = q->getDouble(23);
            if (!q->isNull(24)) qual.drift_loss = q->getDouble(24);
            const int64_t flags = q->getInt(25);
            qual.storage_below_noise = flags & kStorageBelowNoise;
            qual.loss_below_noise = flags & kLossBelowNoise;
            qual.pressure_below_noise = flags & kPressureBelowNoise;
            qual.unconverged = flags & kUnconverged;
            r.quality = qual;
        }
        out.push_back(std::move(r));
    }
    return out;
}

std::vector<dem::ModulusPoint> sweepModuli(Connection& c, uint64_t sweep_id) {
    auto q = c.prepare(
        "SELECT r.phi, r.gamma0_initial, r.theta, r.storage_modulus, r.viscosity, r.quality_flags FROM results r "
        "JOIN sweep_members m ON m.job_id = r.job_id WHERE m.sweep_id = ? ORDER BY r.phi, r.gamma0_initial, r.theta");
    q->bind(1, sweep_id);
    std::vector<dem::ModulusPoint> points;
    while (q->step()) {
        dem::ModulusPoint p;
        q->getColumns(0, p.phi, p.gamma0_initial, p.theta, p.storage_modulus, p.viscosity);
        // Quality flags (MODEL.md §8): a below-noise G' counts as below G_th. NULL: unknown.
        const int64_t flags = q->isNull(5) ? 0 : q->getInt(5);
        p.storage_below_noise = flags & kStorageBelowNoise;
        p.loss_below_noise = flags & kLossBelowNoise;
        p.unconverged = flags & kUnconverged;
        points.push_back(p);
    }
    return points;
}

}  // namespace shearjam::records
