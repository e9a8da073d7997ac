// SQLite persistence of shearjamd: one file, WAL, one writer thread with short group-commit
// transactions, a pool of read connections (one per thread at a time), schema version + migrations.
//
// Patterns (STYLE.md §6): an RAII transaction whose destructor rolls back and never throws
// (SQLiteCpp Transaction), BEGIN IMMEDIATE for writers, prepared statements reused via reset(),
// one connection per thread, WAL plus busy_timeout.
#pragma once

#include <sqlite3.h>

#include <atomic>
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <future>
#include <map>
#include <memory>
#include <mutex>
#include <optional>
#include <stdexcept>
#include <string>
#include <string_view>
#include <thread>
#include <type_traits>
#include <vector>

namespace shearjam {

class SqliteError : public std::runtime_error {
public:
    SqliteError(int code, const std::string& what) : std::runtime_error(what), code(code) {}
    int code;
};

// The disk holding the database is full: the store refuses every write but the essential ones
// (a job's end, a cancel, a requeue) until space returns. RPCs map it to RESOURCE_EXHAUSTED.
class DiskFull : public SqliteError {
public:
    explicit DiskFull(const std::string& what) : SqliteError(SQLITE_FULL, what) {}
};

// True for SQLite's "database or disk is full" (SQLITE_FULL, and the shared-memory index that
// cannot grow on a full tmpfs).
bool isDiskFullError(std::exception_ptr e);

// How much a write matters while the disk is full. Essential writes are small (a job's terminal
// state, a cancel, a requeue) and run on the space of the reserve file that the store frees when
// SQLITE_FULL first appears; every other write is refused with DiskFull until space returns.
enum class WriteClass { Normal, Essential };

// A prepared statement. Obtained from Connection::prepare(), which caches it; the Query handle
// below resets it when it goes out of scope so that no read snapshot stays open.
class Statement {
public:
    Statement(sqlite3* db, const std::string& sql);
    ~Statement();
    Statement(const Statement&) = delete;
    Statement& operator=(const Statement&) = delete;

    Statement& bind(int index, int64_t value);
    Statement& bind(int index, uint64_t value) { return bind(index, static_cast<int64_t>(value)); }
    Statement& bind(int index, int value) { return bind(index, static_cast<int64_t>(value)); }
    Statement& bind(int index, double value);
    Statement& bind(int index, std::string_view text);
    Statement& bind(int index, const char* text) { return bind(index, std::string_view(text)); }
    Statement& bindBlob(int index, std::string_view bytes);
    Statement& bindNull(int index);

    // One step: true while a row is available.
    bool step();
    // Runs a statement that returns no rows.
    void exec();
    void reset();

    int64_t getInt(int column) const;
    double getDouble(int column) const;
    std::string getText(int column) const;
    std::string getBlob(int column) const;
    bool isNull(int column) const;

    // Reads the row's columns first, first + 1, ... into the fields, each by its C++ type
    // (strings, doubles, bools, enums and other integers), so that a row reader is one list of
    // fields in the order of its SELECT.
    template <class... Fields>
    void getColumns(int first, Fields&... fields) const {
        int column = first;
        (getColumn(column++, fields), ...);
    }

private:
    template <class T>
    void getColumn(int column, T& out) const {
        if constexpr (std::is_same_v<T, std::string>) out = getBlob(column);
        else if constexpr (std::is_same_v<T, bool>) out = getInt(column) != 0;
        else if constexpr (std::is_floating_point_v<T>) out = static_cast<T>(getDouble(column));
        else out = static_cast<T>(getInt(column));  // integers and enums
    }

    sqlite3* m_db;
    sqlite3_stmt* m_stmt = nullptr;
    std::string m_sql;
};

// Resets its statement on destruction.
class Query {
public:
    explicit Query(Statement& s) : m_s(&s) {}
    ~Query() { m_s->reset(); }
    Query(const Query&) = delete;
    Query& operator=(const Query&) = delete;
    Statement* operator->() { return m_s; }
    Statement& operator*() { return *m_s; }

private:
    Statement* m_s;
};

class Connection {
public:
    // Opens (creating if asked) the database with WAL, busy_timeout and foreign keys off
    // (integrity is kept by the writer's logic; dependents reference ids that are never deleted).
    Connection(const std::string& path, bool create);
    ~Connection();
    Connection(const Connection&) = delete;
    Connection& operator=(const Connection&) = delete;

    Query prepare(const std::string& sql);
    void exec(const std::string& sql);
    int64_t lastInsertRowid() const;
    int changes() const;
    sqlite3* handle() const { return m_db; }

private:
    sqlite3* m_db = nullptr;
    std::map<std::string, std::unique_ptr<Statement>> m_cache;
};

// What Transaction and Savepoint share: a scope opened by `begin` and closed by end() with
// `end_sql`; the destructor runs `rollback` (then `after_rollback`, if any) on a scope left open,
// and never throws.
class WriteScope {
protected:
    WriteScope(Connection& c, const char* begin, const char* end_sql, const char* rollback,
               const char* after_rollback = nullptr);
    ~WriteScope();
    void end();

private:
    Connection& m_c;
    const char* m_end_sql;
    const char* m_rollback;
    const char* m_after_rollback;
    bool m_done = false;
};

// BEGIN IMMEDIATE ... COMMIT. The destructor rolls back an uncommitted transaction.
class Transaction : WriteScope {
public:
    explicit Transaction(Connection& c);
    void commit() { end(); }
};

// SAVEPOINT inside the writer's batch transaction: one failing operation rolls back alone.
class Savepoint : WriteScope {
public:
    explicit Savepoint(Connection& c);
    void release() { end(); }
};

int64_t nowUnixMs();

// The database: schema, the writer thread and the read pool.
class Store {
public:
    static constexpr int kSchemaVersion = 4;

    // Space kept in `<path>.reserve` (same file system) for the records a full disk must not lose.
    static constexpr uint64_t kDefaultReserveBytes = 1 << 20;

    // Opens or creates `path`, applies migrations, takes an exclusive lock file `<path>.lock`
    // (a second daemon on the same database is refused with a std::runtime_error) and allocates
    // the reserve file `<path>.reserve` of `reserve_bytes` (0: none).
    explicit Store(const std::string& path, uint64_t reserve_bytes = kDefaultReserveBytes);
    ~Store();  // flushes pending writes, stops the writer

    const std::string& path() const { return m_path; }

    // ----- writes: every write runs on the writer thread -----
    // Operations queued while a batch runs are committed together in the next BEGIN IMMEDIATE
    // transaction (group commit); each runs in its own savepoint. The future is ready after COMMIT.
    template <class F>
    auto write(F op, WriteClass cls = WriteClass::Normal) -> std::future<decltype(op(std::declval<Connection&>()))> {
        using R = decltype(op(std::declval<Connection&>()));
        auto promise = std::make_shared<std::promise<R>>();
        auto future = promise->get_future();
        auto result = std::make_shared<std::optional<std::conditional_t<std::is_void_v<R>, int, R>>>();
        enqueue(Op{
            [op = std::move(op), result](Connection& c) mutable {
                if constexpr (std::is_void_v<R>) {
                    op(c);
                    result->emplace(0);
                } else {
                    result->emplace(op(c));
                }
            },
            [promise, result](std::exception_ptr error) {
                if (error) {
                    promise->set_exception(error);
                } else if constexpr (std::is_void_v<R>) {
                    promise->set_value();
                } else {
                    promise->set_value(std::move(**result));
                }
            },
            cls == WriteClass::Essential});
        return future;
    }
    // Fire and forget (the run threads use this: they never wait for the database). `done` runs on
    // the writer thread after COMMIT (or with the error).
    void post(std::function<void(Connection&)> op, std::function<void(std::exception_ptr)> done = {},
              WriteClass cls = WriteClass::Normal);
    // Waits until everything queued so far is committed.
    void flush();
    // Number of operations waiting for the writer.
    std::size_t pendingWrites() const;

    // ----- the disk-full condition -----
    // True from the first SQLITE_FULL until the writer has seen free space again (it looks once a
    // second: statvfs, then the reserve is allocated again).
    bool diskFull() const;
    // What the clients are told while diskFull(): names the file system and the database.
    std::string diskFullMessage() const;
    // Called on the writer thread when the condition starts (true) and ends (false). Set once, before
    // the first write; it may post() but must not wait for a write.
    void setDiskFullListener(std::function<void(bool full)> listener);

    // ----- reads: a connection from the pool, returned on destruction -----
    class Reader {
    public:
        Reader(Store& s, std::unique_ptr<Connection> c) : m_store(&s), m_c(std::move(c)) {}
        Reader(Reader&&) = default;
        ~Reader();
        Connection& operator*() { return *m_c; }
        Connection* operator->() { return m_c.get(); }

    private:
        Store* m_store;
        std::unique_ptr<Connection> m_c;
    };
    Reader read();

private:
    struct Op {
        std::function<void(Connection&)> run;
        std::function<void(std::exception_ptr)> done;
        bool essential = false;
    };
    void enqueue(Op op);
    void writerLoop();
    void migrate(Connection& c);
    // One transaction of `batch`, each op in its own savepoint; fills errors (per op). Returns true
    // when SQLITE_FULL stopped it (everything rolled back).
    bool runBatch(std::deque<Op>& batch, std::vector<std::exception_ptr>& errors);
    bool allocateReserve();
    void enterDiskFull(const std::string& why);
    void tryLeaveDiskFull();

    uint64_t m_reserve_bytes = 0;
    int m_reserve_fd = -1;
    std::atomic<bool> m_full{false};
    std::string m_full_why;  // guarded by m_mutex
    std::function<void(bool)> m_full_listener;

    std::string m_path;
    int m_lock_fd = -1;
    std::unique_ptr<Connection> m_writer;
    mutable std::mutex m_mutex;
    std::condition_variable m_cv;
    std::deque<Op> m_ops;
    bool m_busy = false;
    bool m_stop = false;
    std::thread m_thread;

    std::mutex m_pool_mutex;
    std::vector<std::unique_ptr<Connection>> m_pool;
};

}  // namespace shearjam
