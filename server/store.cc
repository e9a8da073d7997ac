#include "store.h"

#include <fcntl.h>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <sys/statvfs.h>
#include <unistd.h>

#include <chrono>
#include <cstring>
#include <filesystem>

namespace shearjam {

namespace {

[[noreturn]] void fail(sqlite3* db, int code, const std::string& where) {
    throw SqliteError(code, where + ": " + (db ? sqlite3_errmsg(db) : sqlite3_errstr(code)) + " (" +
                                sqlite3_errstr(code) + ")");
}

// Schema migrations: entry k brings version k to k+1. Never edit a released entry; append.
// REAL columns keep doubles bit for bit (8-byte IEEE), which the resume tests rely on.
const std::vector<const char*> kMigrations = {
    // 0 -> 1
    R"sql(
CREATE TABLE jobs(
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  kind INTEGER NOT NULL,
  state INTEGER NOT NULL,
  spec BLOB NOT NULL,              -- canonical shearjam.v1.JobSpec (defaults filled in)
  spec_hash TEXT NOT NULL,
  engine_version TEXT NOT NULL,
  priority INTEGER NOT NULL DEFAULT 0,
  parent_id INTEGER NOT NULL DEFAULT 0,
  attempts INTEGER NOT NULL DEFAULT 0,
  error TEXT NOT NULL DEFAULT '',
  created_ms INTEGER NOT NULL,
  started_ms INTEGER NOT NULL DEFAULT 0,
  finished_ms INTEGER NOT NULL DEFAULT 0,
  progress BLOB,                   -- last shearjam.v1.Progress written (throttled)
  lease_owner TEXT NOT NULL DEFAULT '',
  lease_heartbeat_ms INTEGER NOT NULL DEFAULT 0,
  lease_expires_ms INTEGER NOT NULL DEFAULT 0,
  cancel_requested INTEGER NOT NULL DEFAULT 0
);
CREATE INDEX jobs_dedup ON jobs(spec_hash, engine_version);
CREATE INDEX jobs_runnable ON jobs(state, priority DESC, id);
CREATE INDEX jobs_parent ON jobs(parent_id);
CREATE TABLE job_deps(
  job_id INTEGER NOT NULL,
  depends_on INTEGER NOT NULL,
  PRIMARY KEY(job_id, depends_on)
) WITHOUT ROWID;
CREATE INDEX job_deps_reverse ON job_deps(depends_on, job_id);
CREATE TABLE states(
  id INTEGER PRIMARY KEY AUTOINCREMENT,
  origin INTEGER NOT NULL,         -- shearjam.v1.StateOrigin
  job_id INTEGER NOT NULL DEFAULT 0,
  phi REAL NOT NULL,                -- the requested phi (preparation target) or the measured one
  phi_actual REAL NOT NULL,         -- N pi d^2/4 / L^2 of the stored state
  n INTEGER NOT NULL,
  name TEXT NOT NULL DEFAULT '',
  pressure REAL NOT NULL DEFAULT 0,
  z REAL NOT NULL DEFAULT 0,
  data BLOB NOT NULL,              -- dem::encodeState (docs/STATE_FORMAT.md)
  created_ms INTEGER NOT NULL
);
CREATE UNIQUE INDEX states_by_job ON states(job_id, origin, phi) WHERE job_id != 0;
CREATE TABLE checkpoints(
  job_id INTEGER PRIMARY KEY,
  data BLOB NOT NULL,              -- dem::encodeCheckpoint
  next_seq INTEGER NOT NULL DEFAULT 0,
  updated_ms INTEGER NOT NULL
);
-- Which jobs make up a sweep. A deduplicated point belongs to every sweep that asked for it
-- (its jobs.parent_id names the sweep that created it).
CREATE TABLE sweep_members(
  sweep_id INTEGER NOT NULL,
  job_id INTEGER NOT NULL,
  PRIMARY KEY(sweep_id, job_id)
) WITHOUT ROWID;
CREATE INDEX sweep_members_reverse ON sweep_members(job_id, sweep_id);
CREATE TABLE results(
  job_id INTEGER PRIMARY KEY,
  n INTEGER NOT NULL, seed INTEGER NOT NULL, mu REAL NOT NULL, phi REAL NOT NULL,
  gamma0_initial REAL NOT NULL, gamma0_probe REAL NOT NULL, theta REAL NOT NULL, omega REAL NOT NULL,
  storage_modulus REAL NOT NULL, loss_modulus REAL NOT NULL, viscosity REAL NOT NULL,
  stress_anisotropy REAL NOT NULL, fabric_anisotropy REAL NOT NULL,
  z REAL NOT NULL, z_nonrattler REAL NOT NULL, pressure REAL NOT NULL, shear_stress REAL NOT NULL,
  steps INTEGER NOT NULL, dt REAL NOT NULL
);
CREATE INDEX results_point ON results(phi, gamma0_initial, theta);
CREATE TABLE cycle_moduli(
  job_id INTEGER NOT NULL,
  cycle INTEGER NOT NULL,
  probe INTEGER NOT NULL,
  gamma0 REAL NOT NULL,
  storage_modulus REAL NOT NULL,
  loss_modulus REAL NOT NULL,
  viscosity REAL NOT NULL,
  PRIMARY KEY(job_id, cycle)
) WITHOUT ROWID;
CREATE TABLE loop_samples(
  job_id INTEGER NOT NULL,
  seq INTEGER NOT NULL,
  cycle INTEGER NOT NULL,
  t REAL NOT NULL,
  gamma REAL NOT NULL,
  shear_stress REAL NOT NULL,
  pressure REAL NOT NULL,
  PRIMARY KEY(job_id, seq)
) WITHOUT ROWID;
)sql",
    // 1 -> 2: the quality of a modulus (docs/MODEL.md §8). NULL: stored before it was measured.
    R"sql(
ALTER TABLE results ADD COLUMN noise_floor REAL;
ALTER TABLE results ADD COLUMN pressure_noise_floor REAL;
ALTER TABLE results ADD COLUMN drift_storage REAL;
ALTER TABLE results ADD COLUMN drift_loss REAL;
-- bit 0: G' below noise, 1: G'' below noise, 2: P below noise, 3: unconverged
ALTER TABLE results ADD COLUMN quality_flags INTEGER;
ALTER TABLE cycle_moduli ADD COLUMN noise REAL;
ALTER TABLE cycle_moduli ADD COLUMN pressure_mean REAL;
ALTER TABLE cycle_moduli ADD COLUMN pressure_spread REAL;
)sql",
    // 2 -> 3: how a prepared state was relaxed (docs/MODEL.md §7); zero for imported and final states.
    R"sql(
ALTER TABLE states ADD COLUMN relax_steps INTEGER NOT NULL DEFAULT 0;
ALTER TABLE states ADD COLUMN relax_steps_total INTEGER NOT NULL DEFAULT 0;
ALTER TABLE states ADD COLUMN relax_steps_max INTEGER NOT NULL DEFAULT 0;
ALTER TABLE states ADD COLUMN relax_temperature REAL NOT NULL DEFAULT 0;
ALTER TABLE states ADD COLUMN relax_force_residual REAL NOT NULL DEFAULT 0;
)sql",
    // 3 -> 4: provenance (docs/CLIENTS.md, "Provenance"): written when a job succeeds, by the
    // binary that ran it. A job without a row here finished before it was recorded (or runs).
    R"sql(
CREATE TABLE provenance(
  job_id INTEGER PRIMARY KEY,
  spec_hash TEXT NOT NULL,
  engine_version TEXT NOT NULL,     -- of the engine that ran the job
  git_revision TEXT NOT NULL,       -- of the binary that ran it, or 'unknown'
  seed INTEGER NOT NULL,            -- the placement seed behind it
  canonical_spec TEXT NOT NULL,     -- the canonical spec as JSON (convert.h canonicalJson)
  recorded_ms INTEGER NOT NULL
);
)sql",
};

}  // namespace

bool isDiskFullError(std::exception_ptr e) {
    if (!e) return false;
    try {
        std::rethrow_exception(e);
    } catch (const SqliteError& x) {
        return (x.code & 0xff) == SQLITE_FULL || x.code == SQLITE_IOERR_SHMSIZE;
    } catch (...) {
        return false;
    }
}

int64_t nowUnixMs() {
    using namespace std::chrono;
    return duration_cast<milliseconds>(system_clock::now().time_since_epoch()).count();
}

// ---------------------------------------------------------------- Statement

Statement::Statement(sqlite3* db, const std::string& sql) : m_db(db), m_sql(sql) {
    int rc = sqlite3_prepare_v3(db, sql.c_str(), static_cast<int>(sql.size()), SQLITE_PREPARE_PERSISTENT,
                                &m_stmt, nullptr);
    if (rc != SQLITE_OK) fail(db, rc, "prepare '" + sql + "'");
}

Statement::~Statement() { sqlite3_finalize(m_stmt); }

Statement& Statement::bind(int i, int64_t v) {
    int rc = sqlite3_bind_int64(m_stmt, i, v);
    if (rc != SQLITE_OK) fail(m_db, rc, "bind");
    return *this;
}
Statement& Statement::bind(int i, double v) {
    int rc = sqlite3_bind_double(m_stmt, i, v);
    if (rc != SQLITE_OK) fail(m_db, rc, "bind");
    return *this;
}
Statement& Statement::bind(int i, std::string_view t) {
    int rc = sqlite3_bind_text(m_stmt, i, t.data(), static_cast<int>(t.size()), SQLITE_TRANSIENT);
    if (rc != SQLITE_OK) fail(m_db, rc, "bind");
    return *this;
}
Statement& Statement::bindBlob(int i, std::string_view b) {
    int rc = sqlite3_bind_blob64(m_stmt, i, b.data(), b.size(), SQLITE_TRANSIENT);
    if (rc != SQLITE_OK) fail(m_db, rc, "bind");
    return *this;
}
Statement& Statement::bindNull(int i) {
    int rc = sqlite3_bind_null(m_stmt, i);
    if (rc != SQLITE_OK) fail(m_db, rc, "bind");
    return *this;
}

bool Statement::step() {
    int rc = sqlite3_step(m_stmt);
    if (rc == SQLITE_ROW) return true;
    if (rc == SQLITE_DONE) return false;
    fail(m_db, rc, "step '" + m_sql + "'");
}

void Statement::exec() {
    while (step()) {
    }
}

void Statement::reset() {
    sqlite3_reset(m_stmt);
    sqlite3_clear_bindings(m_stmt);
}

int64_t Statement::getInt(int c) const { return sqlite3_column_int64(m_stmt, c); }
double Statement::getDouble(int c) const { return sqlite3_column_double(m_stmt, c); }
std::string Statement::getText(int c) const {
    auto* p = reinterpret_cast<const char*>(sqlite3_column_text(m_stmt, c));
    return p ? std::string(p, sqlite3_column_bytes(m_stmt, c)) : std::string();
}
std::string Statement::getBlob(int c) const {
    auto* p = static_cast<const char*>(sqlite3_column_blob(m_stmt, c));
    return p ? std::string(p, sqlite3_column_bytes(m_stmt, c)) : std::string();
}
bool Statement::isNull(int c) const { return sqlite3_column_type(m_stmt, c) == SQLITE_NULL; }

// ---------------------------------------------------------------- Connection

Connection::Connection(const std::string& path, bool create) {
    int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX | (create ? SQLITE_OPEN_CREATE : 0);
    int rc = sqlite3_open_v2(path.c_str(), &m_db, flags, nullptr);
    if (rc != SQLITE_OK) {
        std::string msg = m_db ? sqlite3_errmsg(m_db) : sqlite3_errstr(rc);
        sqlite3_close(m_db);
        m_db = nullptr;
        throw SqliteError(rc, "cannot open database " + path + ": " + msg);
    }
    sqlite3_extended_result_codes(m_db, 1);
    // Waiting beats failing: readers and the writer may briefly contend for the WAL index.
    sqlite3_busy_timeout(m_db, 5000);
    exec("PRAGMA journal_mode=WAL");
    // FULL: a commit (an acknowledged submission) survives a power loss too, not only kill -9 (which
    // NORMAL would already survive in WAL mode). The cost is one fsync per group commit, paid by the
    // writer thread, never by a run.
    exec("PRAGMA synchronous=FULL");
    exec("PRAGMA foreign_keys=OFF");
}

Connection::~Connection() {
    m_cache.clear();
    sqlite3_close(m_db);
}

Query Connection::prepare(const std::string& sql) {
    auto it = m_cache.find(sql);
    if (it == m_cache.end()) it = m_cache.emplace(sql, std::make_unique<Statement>(m_db, sql)).first;
    it->second->reset();
    return Query(*it->second);
}

void Connection::exec(const std::string& sql) {
    char* err = nullptr;
    int rc = sqlite3_exec(m_db, sql.c_str(), nullptr, nullptr, &err);
    if (rc != SQLITE_OK) {
        std::string msg = err ? err : sqlite3_errstr(rc);
        sqlite3_free(err);
        throw SqliteError(rc, "exec '" + sql.substr(0, 80) + "': " + msg);
    }
}

int64_t Connection::lastInsertRowid() const { return sqlite3_last_insert_rowid(m_db); }
int Connection::changes() const { return sqlite3_changes(m_db); }

// ---------------------------------------------------------------- Transaction / Savepoint

WriteScope::WriteScope(Connection& c, const char* begin, const char* end_sql, const char* rollback,
                       const char* after_rollback)
    : m_c(c), m_end_sql(end_sql), m_rollback(rollback), m_after_rollback(after_rollback) {
    m_c.exec(begin);
}
WriteScope::~WriteScope() {
    if (m_done) return;
    sqlite3_exec(m_c.handle(), m_rollback, nullptr, nullptr, nullptr);  // never throws
    if (m_after_rollback) sqlite3_exec(m_c.handle(), m_after_rollback, nullptr, nullptr, nullptr);
}
void WriteScope::end() {
    m_c.exec(m_end_sql);
    m_done = true;
}

Transaction::Transaction(Connection& c) : WriteScope(c, "BEGIN IMMEDIATE", "COMMIT", "ROLLBACK") {}
Savepoint::Savepoint(Connection& c) : WriteScope(c, "SAVEPOINT op", "RELEASE op", "ROLLBACK TO op", "RELEASE op") {}

// ---------------------------------------------------------------- Store

Store::Store(const std::string& path, uint64_t reserve_bytes) : m_reserve_bytes(reserve_bytes), m_path(path) {
    // One daemon per database: the queue, the leases and the sample logs assume a single owner.
    std::string lock_path = path + ".lock";
    m_lock_fd = ::open(lock_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
    if (m_lock_fd < 0) throw std::runtime_error("cannot open lock file " + lock_path + ": " + std::strerror(errno));
    if (::flock(m_lock_fd, LOCK_EX | LOCK_NB) != 0) {
        ::close(m_lock_fd);
        m_lock_fd = -1;
        throw std::runtime_error("database " + path + " is in use by another shearjamd (lock " + lock_path + ")");
    }
    try {
        m_writer = std::make_unique<Connection>(path, true);
        migrate(*m_writer);
    } catch (...) {
        m_writer.reset();
        ::close(m_lock_fd);
        m_lock_fd = -1;
        throw;
    }
    if (m_reserve_bytes > 0) {
        std::string reserve_path = path + ".reserve";
        m_reserve_fd = ::open(reserve_path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
        if (m_reserve_fd < 0) {
            spdlog::warn("cannot open the disk reserve {}: {}; a full disk may then lose a job's end", reserve_path,
                         std::strerror(errno));
        } else if (!allocateReserve()) {
            // Already full: start in the condition; the writer leaves it once space appears.
            m_full = true;
            m_full_why = "no space for the " + std::to_string(m_reserve_bytes) + "-byte reserve " + reserve_path;
            spdlog::error("the disk holding {} is full at start-up ({}); only essential writes run", path, m_full_why);
        }
    }
    m_thread = std::thread([this] { writerLoop(); });
}

bool Store::allocateReserve() {
    // posix_fallocate charges the blocks to the file system (tmpfs included) without writing them.
    int rc = ::posix_fallocate(m_reserve_fd, 0, static_cast<off_t>(m_reserve_bytes));
    if (rc == EOPNOTSUPP || rc == EINVAL) {
        // A file system without fallocate: write the zeros.
        std::vector<char> zeros(64 * 1024, 0);
        rc = 0;
        for (uint64_t at = 0; at < m_reserve_bytes && rc == 0; at += zeros.size()) {
            std::size_t n = static_cast<std::size_t>(std::min<uint64_t>(zeros.size(), m_reserve_bytes - at));
            if (::pwrite(m_reserve_fd, zeros.data(), n, static_cast<off_t>(at)) != static_cast<ssize_t>(n)) rc = errno ? errno : ENOSPC;
        }
        if (rc == 0) rc = ::fsync(m_reserve_fd) == 0 ? 0 : errno;
    }
    if (rc != 0) {
        if (::ftruncate(m_reserve_fd, 0) != 0) {
        }
        return false;
    }
    return true;
}

void Store::enterDiskFull(const std::string& why) {
    {
        std::lock_guard lock(m_mutex);
        if (m_full) return;
        m_full_why = why;
        m_full = true;
    }
    // The reserve's blocks go back to the file system: the essential writes run on them.
    if (m_reserve_fd >= 0 && ::ftruncate(m_reserve_fd, 0) != 0)
        spdlog::error("cannot free the disk reserve of {}: {}", m_path, std::strerror(errno));
    spdlog::error("the disk holding {} is full ({}): the {}-byte reserve was freed; only essential writes run "
                  "(a job's end, cancel, requeue) until space returns",
                  m_path, why, m_reserve_bytes);
    if (m_full_listener) m_full_listener(true);
}

void Store::tryLeaveDiskFull() {
    std::string dir = std::filesystem::path(m_path).parent_path().string();
    if (dir.empty()) dir = ".";
    struct statvfs fs {};
    if (::statvfs(dir.c_str(), &fs) != 0) return;
    uint64_t free_bytes = static_cast<uint64_t>(fs.f_bavail) * fs.f_frsize;
    // Room for the reserve and as much again for the writes waiting: otherwise the next write
    // would be full at once.
    uint64_t want = 2 * std::max<uint64_t>(m_reserve_bytes, 64 * 1024);
    if (free_bytes < want) return;
    if (m_reserve_fd >= 0 && !allocateReserve()) return;
    {
        std::lock_guard lock(m_mutex);
        m_full = false;
        m_full_why.clear();
    }
    spdlog::info("the disk holding {} has space again ({} bytes free): writes resume", m_path, free_bytes);
    if (m_full_listener) m_full_listener(false);
}

bool Store::diskFull() const { return m_full.load(); }

std::string Store::diskFullMessage() const {
    std::lock_guard lock(m_mutex);
    std::string dir = std::filesystem::path(m_path).parent_path().string();
    return "the disk holding the database " + m_path + " (file system of " + (dir.empty() ? "." : dir) +
           ") is full (" + m_full_why + "); shearjamd refuses new work until space is freed there";
}

void Store::setDiskFullListener(std::function<void(bool)> listener) { m_full_listener = std::move(listener); }

Store::~Store() {
    {
        std::lock_guard lock(m_mutex);
        m_stop = true;
    }
    m_cv.notify_all();
    if (m_thread.joinable()) m_thread.join();
    m_pool.clear();
    m_writer.reset();
    if (m_reserve_fd >= 0) ::close(m_reserve_fd);
    if (m_lock_fd >= 0) ::close(m_lock_fd);  // releases the flock
}

void Store::migrate(Connection& c) {
    c.exec("CREATE TABLE IF NOT EXISTS schema_version(version INTEGER NOT NULL)");
    int version = 0;
    {
        auto q = c.prepare("SELECT version FROM schema_version");
        if (q->step()) version = static_cast<int>(q->getInt(0));
    }
    if (version > kSchemaVersion)
        throw std::runtime_error("database " + m_path + " has schema version " + std::to_string(version) +
                                 ", newer than this shearjamd understands (" + std::to_string(kSchemaVersion) + ")");
    for (int v = version; v < kSchemaVersion; ++v) {
        Transaction tx(c);
        c.exec(kMigrations[static_cast<std::size_t>(v)]);
        c.exec("DELETE FROM schema_version");
        c.prepare("INSERT INTO schema_version(version) VALUES (?)")->bind(1, v + 1).exec();
        tx.commit();
    }
}

void Store::enqueue(Op op) {
    bool closed = false;
    {
        std::lock_guard lock(m_mutex);
        closed = m_stop;
        if (!closed) m_ops.push_back(std::move(op));
    }
    if (closed) {
        op.done(std::make_exception_ptr(std::runtime_error("store is closed")));
        return;
    }
    m_cv.notify_all();
}

void Store::post(std::function<void(Connection&)> run, std::function<void(std::exception_ptr)> done, WriteClass cls) {
    if (!done) done = [](std::exception_ptr) {};
    enqueue(Op{std::move(run), std::move(done), cls == WriteClass::Essential});
}

void Store::flush() { write([](Connection&) {}).get(); }

std::size_t Store::pendingWrites() const {
    std::lock_guard lock(m_mutex);
    return m_ops.size() + (m_busy ? 1 : 0);
}

bool Store::runBatch(std::deque<Op>& batch, std::vector<std::exception_ptr>& errors) {
    errors.assign(batch.size(), nullptr);
    try {
        Transaction tx(*m_writer);
        for (std::size_t k = 0; k < batch.size(); ++k) {
            try {
                Savepoint sp(*m_writer);
                batch[k].run(*m_writer);
                sp.release();
            } catch (...) {
                errors[k] = std::current_exception();
                // SQLITE_FULL may have rolled the whole transaction back already: nothing after
                // it may run outside the transaction, and nothing before it was kept.
                if (isDiskFullError(errors[k])) {
                    for (auto& e : errors) e = errors[k];
                    return true;
                }
            }
        }
        tx.commit();
    } catch (...) {
        auto e = std::current_exception();
        for (auto& x : errors) x = e;
        return isDiskFullError(e);
    }
    return false;
}

void Store::writerLoop() {
    for (;;) {
        std::deque<Op> batch;
        {
            std::unique_lock lock(m_mutex);
            if (m_full) {
                // Once a second while full: has space come back?
                if (!m_cv.wait_for(lock, std::chrono::seconds(1), [&] { return m_stop || !m_ops.empty(); })) {
                    lock.unlock();
                    tryLeaveDiskFull();
                    continue;
                }
            } else {
                m_cv.wait(lock, [&] { return m_stop || !m_ops.empty(); });
            }
            if (m_ops.empty() && m_stop) return;
            batch.swap(m_ops);
            m_busy = true;
        }
        if (m_full) {
            tryLeaveDiskFull();
        }
        // While the disk is full, only the essential ops run; the others are refused at once.
        std::deque<Op> refused;
        if (m_full) {
            std::deque<Op> keep;
            for (auto& op : batch) (op.essential ? keep : refused).push_back(std::move(op));
            batch.swap(keep);
        }
        // Group commit: everything queued meanwhile goes into one short transaction. Each op in
        // its own savepoint, so a failing one (e.g. a constraint) does not undo the others.
        std::vector<std::exception_ptr> errors;
        if (!batch.empty() && runBatch(batch, errors)) {
            // The first SQLITE_FULL: free the reserve, refuse the ordinary ops of this batch and
            // run its essential ones again, on the reserve's space.
            std::string why;
            try {
                std::rethrow_exception(errors[0]);
            } catch (const std::exception& x) {
                why = x.what();
            }
            bool was_full = m_full;
            enterDiskFull(why);
            std::deque<Op> essential;
            std::vector<std::exception_ptr> refused_errors;
            for (std::size_t k = 0; k < batch.size(); ++k) {
                if (batch[k].essential && !was_full)
                    essential.push_back(std::move(batch[k]));
                else {
                    refused.push_back(std::move(batch[k]));
                }
            }
            batch.swap(essential);
            if (!batch.empty()) runBatch(batch, errors);
        }
        if (!refused.empty()) {
            auto e = std::make_exception_ptr(DiskFull(diskFullMessage()));
            for (auto& op : refused) {
                try {
                    op.done(e);
                } catch (...) {
                }
            }
        }
        for (std::size_t k = 0; k < batch.size(); ++k) {
            try {
                batch[k].done(errors[k]);
            } catch (...) {
                // A completion handler must not take the writer down.
            }
        }
        std::lock_guard lock(m_mutex);
        m_busy = false;
    }
}

Store::Reader::~Reader() {
    if (m_c && m_store) {
        std::lock_guard lock(m_store->m_pool_mutex);
        m_store->m_pool.push_back(std::move(m_c));
    }
}

Store::Reader Store::read() {
    {
        std::lock_guard lock(m_pool_mutex);
        if (!m_pool.empty()) {
            auto c = std::move(m_pool.back());
            m_pool.pop_back();
            return Reader(*this, std::move(c));
        }
    }
    return Reader(*this, std::make_unique<Connection>(m_path, false));
}

}  // namespace shearjam
