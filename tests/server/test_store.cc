// The SQLite layer: migrations, the RAII transaction, group commit through the writer thread,
// per-operation savepoints, and the single-daemon lock.
#include <gtest/gtest.h>

#include <thread>

#include "store.h"
#include "temp_dir.h"

using namespace shearjam;

namespace {

// The text of the first column of the one row `sql` selects ("" and a failure if no row).
std::string selectText(Connection& c, const std::string& sql) {
    auto q = c.prepare(sql);
    if (!q->step()) {
        ADD_FAILURE() << sql << ": no row";
        return "";
    }
    return q->getText(0);
}

}  // namespace

TEST(Store, CreatesSchemaAtCurrentVersionAndReopens) {
    test::TempDir dir;
    const auto path = dir.file("a.db");
    {
        Store s(path);
        auto r = s.read();
        auto q = r->prepare("SELECT version FROM schema_version");
        ASSERT_TRUE(q->step());
        EXPECT_EQ(q->getInt(0), Store::kSchemaVersion);
        auto wal = r->prepare("PRAGMA journal_mode");
        ASSERT_TRUE(wal->step());
        EXPECT_EQ(wal->getText(0), "wal");
    }
    Store again(path);  // migrations are not re-applied to an up-to-date database
    auto r = again.read();
    auto q = r->prepare("SELECT count(*) FROM schema_version");
    ASSERT_TRUE(q->step());
    EXPECT_EQ(q->getInt(0), 1);
}

TEST(Store, RefusesADatabaseFromANewerDaemon) {
    test::TempDir dir;
    const auto path = dir.file("b.db");
    { Store s(path); }
    {
        Connection c(path, false);
        c.exec("UPDATE schema_version SET version = 999");
    }
    try {
        Store s(path);
        FAIL() << "opened a database with a newer schema";
    } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("schema version 999"), std::string::npos) << e.what();
    }
}

TEST(Store, SecondDaemonOnTheSameDatabaseIsRefused) {
    test::TempDir dir;
    const auto path = dir.file("c.db");
    Store first(path);
    EXPECT_THROW({ Store second(path); }, std::runtime_error);
}

TEST(Store, TransactionRollsBackInItsDestructor) {
    test::TempDir dir;
    Connection c(dir.file("d.db"), true);
    c.exec("CREATE TABLE t(x INTEGER)");
    {
        Transaction tx(c);
        c.prepare("INSERT INTO t VALUES (1)")->exec();
        // no commit
    }
    {
        Transaction tx(c);
        c.prepare("INSERT INTO t VALUES (2)")->exec();
        tx.commit();
    }
    EXPECT_EQ(selectText(c, "SELECT group_concat(x) FROM t"), "2");
}

TEST(Store, AFailingOperationDoesNotUndoItsBatchNeighbours) {
    test::TempDir dir;
    Store s(dir.file("e.db"));
    s.write([](Connection& c) { c.exec("CREATE TABLE t(x INTEGER PRIMARY KEY)"); }).get();
    auto a = s.write([](Connection& c) { c.prepare("INSERT INTO t VALUES (1)")->exec(); });
    auto b = s.write([](Connection& c) {
        c.prepare("INSERT INTO t VALUES (2)")->exec();
        c.prepare("INSERT INTO t VALUES (1)")->exec();  // constraint violation: this op rolls back alone
    });
    auto d = s.write([](Connection& c) {
        c.prepare("INSERT INTO t VALUES (3)")->exec();
        return 42;
    });
    EXPECT_NO_THROW(a.get());
    EXPECT_THROW(b.get(), SqliteError);
    EXPECT_EQ(d.get(), 42);
    EXPECT_EQ(selectText(*s.read(), "SELECT group_concat(x) FROM (SELECT x FROM t ORDER BY x)"), "1,3");
}

TEST(Store, ConcurrentPostsAreAllCommittedAndVisibleToReaders) {
    test::TempDir dir;
    Store s(dir.file("f.db"));
    s.write([](Connection& c) { c.exec("CREATE TABLE t(x INTEGER)"); }).get();
    std::vector<std::thread> threads;
    for (int t = 0; t < 4; ++t)
        threads.emplace_back([&s, t] {
            for (int k = 0; k < 250; ++k)
                s.post([v = t * 1000 + k](Connection& c) { c.prepare("INSERT INTO t VALUES (?)")->bind(1, v).exec(); });
        });
    for (auto& th : threads) th.join();
    s.flush();
    auto r = s.read();
    auto q = r->prepare("SELECT count(*), count(DISTINCT x) FROM t");
    ASSERT_TRUE(q->step());
    EXPECT_EQ(q->getInt(0), 1000);
    EXPECT_EQ(q->getInt(1), 1000);
}

TEST(Store, DoublesRoundTripBitForBit) {
    test::TempDir dir;
    Store s(dir.file("g.db"));
    const double values[] = {0.1, 1.0 / 3.0, 5e-324, -2.2250738585072014e-308, 1.7976931348623157e308};
    s.write([&](Connection& c) {
         c.exec("CREATE TABLE t(k INTEGER, x REAL)");
         for (int k = 0; k < 5; ++k) c.prepare("INSERT INTO t VALUES (?, ?)")->bind(1, k).bind(2, values[k]).exec();
     }).get();
    auto r = s.read();
    auto q = r->prepare("SELECT x FROM t ORDER BY k");
    for (double v : values) {
        ASSERT_TRUE(q->step());
        EXPECT_EQ(q->getDouble(0), v);
    }
}
