// The CLI's value syntax: numbers with pi, lists with linear and geometric ranges, filter ranges.
#include <gtest/gtest.h>

#include <numbers>

#include "exit_codes.h"
#include "values.h"

using namespace shearjam::cli;

TEST(ParseNumber, PlainAndMultiplesOfPi) {
    EXPECT_DOUBLE_EQ(parseNumber("0.82", "--phi"), 0.82);
    EXPECT_DOUBLE_EQ(parseNumber(" 1e-3 ", "--dphi"), 1e-3);
    EXPECT_DOUBLE_EQ(parseNumber("pi", "--theta"), std::numbers::pi);
    EXPECT_DOUBLE_EQ(parseNumber("pi/2", "--theta"), std::numbers::pi / 2);
    EXPECT_DOUBLE_EQ(parseNumber("3pi/4", "--theta"), 3 * std::numbers::pi / 4);
    EXPECT_DOUBLE_EQ(parseNumber("0.5*pi", "--theta"), std::numbers::pi / 2);
}

TEST(ParseNumber, GarbageIsAUsageErrorNamingTheFlag) {
    for (const char* bad : {"", "abc", "0.8x", "pi/0", "pi/", "nan", "inf", "1e999"}) {
        try {
            parseNumber(bad, "--omega");
            ADD_FAILURE() << "accepted '" << bad << "'";
        } catch (const CliError& e) {
            EXPECT_EQ(e.code(), kUsage);
            EXPECT_NE(std::string(e.what()).find("--omega"), std::string::npos) << e.what();
        }
    }
}

TEST(ParseList, LinearRangeIncludesItsEndAndHasCleanValues) {
    const auto v = parseList("0.80:0.84:0.01", "--phi");
    ASSERT_EQ(v.size(), 5u);
    // Exact decimals, so that an exact filter on 0.84 later finds the point.
    EXPECT_EQ(v.back(), 0.84);
    EXPECT_EQ(v[3], 0.83);
}

TEST(ParseList, GeometricRangeAndMixedItems) {
    const auto g = parseList("0.01:1:x10", "--gamma0");
    ASSERT_EQ(g.size(), 3u);
    EXPECT_EQ(g[0], 0.01);
    EXPECT_EQ(g[1], 0.1);
    EXPECT_EQ(g[2], 1.0);
    const auto m = parseList("0,pi/4, pi/2", "--theta");
    ASSERT_EQ(m.size(), 3u);
    EXPECT_DOUBLE_EQ(m[2], std::numbers::pi / 2);
}

TEST(ParseList, BadListsAreRefused) {
    for (const char* bad : {"0.8,,0.9", "0.8:", "0.9:0.8:0.01", "0.8:0.9:0", "1:0.1:x10", "0.1:1:x1", "0:1:1e-9"}) {
        EXPECT_THROW(parseList(bad, "--phi"), CliError) << bad;
    }
}

TEST(ParseRange, OpenAndClosedSides) {
    auto [a, b] = parseRange("0.8:0.9", "--phi");
    EXPECT_EQ(*a, 0.8);
    EXPECT_EQ(*b, 0.9);
    auto [c, d] = parseRange("0.8:", "--phi");
    EXPECT_EQ(*c, 0.8);
    EXPECT_FALSE(d.has_value());
    auto [e, f] = parseRange(":pi/2", "--theta");
    EXPECT_FALSE(e.has_value());
    EXPECT_DOUBLE_EQ(*f, std::numbers::pi / 2);
    auto [g, h] = parseRange("0.82", "--phi");
    EXPECT_EQ(*g, 0.82);
    EXPECT_EQ(*h, 0.82);
    EXPECT_THROW(parseRange(":", "--phi"), CliError);
    EXPECT_THROW(parseRange("0.9:0.8", "--phi"), CliError);
}

TEST(FromStatus, ExitCodesFollowTheStatus) {
    EXPECT_EQ(fromStatus(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "x"), "submit", "h:1").code(), kUsage);
    EXPECT_EQ(fromStatus(grpc::Status(grpc::StatusCode::NOT_FOUND, "x"), "job 3", "h:1").code(), kNotFound);
    EXPECT_EQ(fromStatus(grpc::Status(grpc::StatusCode::UNAVAILABLE, "x"), "list", "h:1").code(), kUnreachable);
    EXPECT_EQ(fromStatus(grpc::Status(grpc::StatusCode::UNAUTHENTICATED, "x"), "list", "h:1").code(), kUnauthenticated);
    EXPECT_EQ(fromStatus(grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED, "x"), "list", "h:1").code(), kDeadline);
    EXPECT_EQ(fromStatus(grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED, "x"), "submit", "h:1").code(), kLimit);
    const auto e = fromStatus(grpc::Status(grpc::StatusCode::UNAVAILABLE, "refused"), "list", "h:1");
    EXPECT_NE(e.hint().find("shearjamd --listen h:1"), std::string::npos) << e.hint();
}
