// The state codec: native blobs round-trip bit for bit and reject every damaged input with a
// message; LAMMPS data/dump text keeps what OVITO and LAMMPS users need and reads their files.
#include <gtest/gtest.h>

#include <bit>
#include <charconv>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <numbers>
#include <random>
#include <sstream>
#include <string>

#include <unistd.h>

#include "dem/codec.h"
#include "dem/fnv1a.h"
#include "fixtures.h"

namespace dem {
namespace {

using fixtures::bits;
using fixtures::expectSameState;
using fixtures::minImage;

// A state with every field set to a distinct, awkward value: the round trip must keep all of
// them bit for bit, including -0.0, subnormals and extreme magnitudes. It stays a state World
// accepts (the codec refuses the others): positions within [-L, 2L], distinct pair indices.
WorldState awkwardState() {
    WorldState s;
    s.contact = {1.5, 0.3, 0.7, 0.9, 0.25};
    s.engine.dt = 0.05;
    s.engine.skin = 0.125;
    s.engine.max_overlap_fraction = 0.2;
    s.engine.threads = 2;
    s.L = 7.25;
    s.time = 123456.789;
    s.step = (uint64_t{1} << 40) + 7;
    s.shear = {0.01, 0.01, std::numbers::pi / 2, -3.5, 0.125};
    const std::size_t n = 5;
    s.particles.resize(n);
    const double odd[] = {-0.0, 4.9406564584124654e-324, 1.7976931348623157e308, -2.5, 0.1};
    const double at[] = {-0.0, 4.9406564584124654e-324, 2 * 7.25, -7.25, 0.1};  // the extremes [-L, 2L]
    for (std::size_t k = 0; k < n; ++k) {
        s.particles.id[k] = static_cast<uint32_t>(k == 4 ? 4000000000u : 10 * k);
        s.particles.x[k] = at[k];
        s.particles.y[k] = at[(k + 1) % n];
        s.particles.cx[k] = odd[(k + 2) % n];
        s.particles.cy[k] = -odd[(k + 3) % n];
        s.particles.w[k] = odd[(k + 4) % n];
        s.particles.d[k] = k % 2 ? 1.0 / 1.4 : 1.0;
        s.particles.m[k] = s.particles.d[k] * s.particles.d[k];
    }
    s.x_ref = {0.1, 0.2, 0.3, -0.0, 5e-324};
    s.y_ref = {1.1, 1.2, 1.3, 1.4, 1.5};
    s.strain_ref = 0.0123;
    s.pairs = {{0, 1, 0, 0, 1e-3}, {1, 4, -1, 1, -0.0}, {3, 2, 1, 0, 2.5e-310}, {2, 0, 0, -1, -7.5}};
    return s;
}

// A frictional, sheared little system that has contacts with tangential history, particles that
// crossed the Lees–Edwards boundary and a Verlet list in use: disks on a loose square lattice
// (no initial overlap) with random velocities, sheared at a large rate.
World shearedWorld(std::size_t side, uint64_t seed) {
    const std::size_t n = side * side;
    Particles p = makeBidisperse(n);
    const double L = boxSideForPhi(p, 0.55);
    std::mt19937_64 rng(seed);
    std::normal_distribution<double> v(0.0, 0.05);
    std::vector<std::size_t> slot(n);
    for (std::size_t k = 0; k < n; ++k) slot[k] = k;
    std::shuffle(slot.begin(), slot.end(), rng);  // mix sizes on the lattice
    const double a = L / static_cast<double>(side);
    for (std::size_t k = 0; k < n; ++k) {
        p.x[k] = (static_cast<double>(slot[k] % side) + 0.5) * a;
        p.y[k] = (static_cast<double>(slot[k] / side) + 0.5) * a;
        p.cx[k] = v(rng);
        p.cy[k] = v(rng);
    }
    World w(ContactParams{}, EngineParams{}, std::move(p), L);
    w.setShear(Oscillation{0.5, 0.02, 0.0, 0.0, 0.0});
    return w;
}

std::size_t countHistory(const WorldState& s) {
    std::size_t c = 0;
    for (const NeighborPair& q : s.pairs) c += q.ut != 0.0;
    return c;
}

// Re-seals a deliberately edited blob, so that the decoder gets past the checksum to the check under test.
void reseal(std::string& blob) {
    const uint64_t h = fnv1a64(std::string_view(blob).substr(0, blob.size() - 8));
    for (int b = 0; b < 8; ++b) blob[blob.size() - 8 + b] = static_cast<char>((h >> (8 * b)) & 0xff);
}
void put64(std::string& blob, std::size_t at, uint64_t v) {
    for (int b = 0; b < 8; ++b) blob[at + b] = static_cast<char>((v >> (8 * b)) & 0xff);
}
void put32(std::string& blob, std::size_t at, uint32_t v) {
    for (int b = 0; b < 4; ++b) blob[at + b] = static_cast<char>((v >> (8 * b)) & 0xff);
}
// Byte offset of a section's body (after tag and length) in a blob.
std::size_t sectionBody(const std::string& blob, const char* tag) {
    const std::size_t at = blob.find(tag, 24);
    EXPECT_NE(at, std::string::npos) << tag;
    return at + 12;
}

std::string decodeError(const std::string& blob) {
    try {
        decodeState(blob);
    } catch (const CodecError& e) {
        return e.what();
    }
    return "";
}

// ---------------------------------------------------------------------------------------
// Native blobs
// ---------------------------------------------------------------------------------------

TEST(StateCodec, AwkwardStateRoundTripsBitForBit) {
    const WorldState s = awkwardState();
    const std::string blob = encodeState(s);
    const WorldState back = decodeState(blob);
    expectSameState(s, back);
    EXPECT_EQ(encodeState(back), blob);  // the encoding is canonical
}

TEST(StateCodec, LayoutMatchesStateFormatDoc) {
    // docs/STATE_FORMAT.md: magic, version 1, kind 1, payload length, six sections, checksum.
    const WorldState s = awkwardState();
    const std::string blob = encodeState(s);
    EXPECT_EQ(blob.substr(0, 8), "SJAMSTAT");
    EXPECT_EQ(static_cast<unsigned char>(blob[8]), 1);
    EXPECT_EQ(static_cast<unsigned char>(blob[12]), 1);
    const std::size_t n = s.particles.size(), np = s.pairs.size();
    const std::size_t payload = (12 + 40) + (12 + 29) + (12 + 64) + (12 + 8 + 60 * n) + (12 + 16 + 16 * n) + (12 + 8 + 24 * np);
    EXPECT_EQ(blob.size(), 24 + payload + 8);
    uint64_t declared = 0;
    std::memcpy(&declared, blob.data() + 16, 8);  // little-endian host (x86-64, aarch64)
    EXPECT_EQ(declared, payload);
    // Doubles are stored as their bit patterns: L sits first in CLCK.
    uint64_t l_bits = 0;
    std::memcpy(&l_bits, blob.data() + sectionBody(blob, "CLCK"), 8);
    EXPECT_EQ(l_bits, bits(s.L));
}

TEST(StateCodec, ChecksumIsStandardFnv1a64) {
    // STATE_FORMAT.md promises FNV-1a 64, so other tools can verify a blob: the published test
    // vectors (Fowler/Noll/Vo), then the trailer of a real blob over its header and payload.
    EXPECT_EQ(fnv1a64(""), 0xcbf29ce484222325ull);
    EXPECT_EQ(fnv1a64("a"), 0xaf63dc4c8601ec8cull);
    EXPECT_EQ(fnv1a64("foobar"), 0x85944171f73967e8ull);
    EXPECT_EQ(fnv1a64("bar", fnv1a64("foo")), fnv1a64("foobar"));  // a running hash continues
    const std::string blob = encodeState(awkwardState());
    uint64_t stored = 0;
    std::memcpy(&stored, blob.data() + blob.size() - 8, 8);  // little-endian host
    EXPECT_EQ(stored, fnv1a64(std::string_view(blob).substr(0, blob.size() - 8)));
}

TEST(StateCodec, RestoredRunContinuesBitForBit) {
    // Checkpoint -> bytes -> restore -> continue must equal the uninterrupted run, which only
    // holds if the contact history, Verlet list and reference positions all survive.
    World a = shearedWorld(12, 7);
    a.step(1500);
    const WorldState mid = a.state();
    ASSERT_GT(countHistory(mid), 10u) << "the scenario must exercise the tangential history";
    ASSERT_FALSE(mid.x_ref.empty());
    World b(decodeState(encodeState(mid)));
    a.step(700);
    b.step(700);
    const WorldState sa = a.state(), sb = b.state();
    ASSERT_GT(countHistory(sa), 10u);
    expectSameState(sa, sb);
}

TEST(StateCodec, PreparationCheckpointRoundTrips) {
    PreparationCheckpoint c;
    c.world = awkwardState();
    c.increments_done = 901;
    c.targets_emitted = 3;
    c.relaxed = true;
    c.relax_steps_done = 123456789012ull;
    const std::string blob = encodeCheckpoint(c);
    const PreparationCheckpoint back = decodePreparationCheckpoint(blob);
    expectSameState(c.world, back.world);
    EXPECT_EQ(back.increments_done, 901u);
    EXPECT_EQ(back.targets_emitted, 3u);
    EXPECT_TRUE(back.relaxed);
    EXPECT_EQ(back.relax_steps_done, 123456789012ull);
    EXPECT_EQ(encodeCheckpoint(back), blob);
    // A preparation checkpoint is not a world state, nor an oscillation checkpoint.
    EXPECT_THROW(decodeState(blob), CodecError);
    EXPECT_THROW(decodeOscillationCheckpoint(blob), CodecError);
}

TEST(StateCodec, OscillationCheckpointRoundTrips) {
    OscillationCheckpoint c;
    c.world = awkwardState();
    c.step_in_run = 251327;
    c.acc_cos = -1.25e-3;
    c.acc_sin = 3.5e-7;
    c.sigma_prev = -0.0;
    c.next_seq = 5120;
    c.partial.storage_modulus = 0.0123;
    c.partial.loss_modulus = 4.5e-5;
    c.partial.viscosity = 4.5e-3;
    c.partial.steps = 251327;
    c.partial.dt = 0.04999;
    c.partial.after_switch.sigma = {1.1, 2.2, 3.3, 4.4};
    c.partial.after_switch.fabric_anisotropy = 0.0625;
    c.partial.after_switch.contacts = 7777;
    c.partial.after_switch.rattlers = 99;
    c.partial.after_switch.max_overlap_fraction = 0.01;
    for (int k = 0; k < 3; ++k)
        c.partial.cycles.push_back({k, k == 2, k == 2 ? 1e-4 : 0.1, 0.01 * k, 0.02 * k, 2.0 * k});
    const std::string blob = encodeCheckpoint(c);
    const OscillationCheckpoint back = decodeOscillationCheckpoint(blob);
    expectSameState(c.world, back.world);
    EXPECT_EQ(back.step_in_run, c.step_in_run);
    EXPECT_EQ(bits(back.acc_cos), bits(c.acc_cos));
    EXPECT_EQ(bits(back.acc_sin), bits(c.acc_sin));
    EXPECT_EQ(bits(back.sigma_prev), bits(c.sigma_prev));
    EXPECT_EQ(back.next_seq, c.next_seq);
    EXPECT_EQ(bits(back.partial.dt), bits(c.partial.dt));
    EXPECT_EQ(back.partial.after_switch.contacts, 7777u);
    EXPECT_EQ(back.partial.after_switch.rattlers, 99u);
    EXPECT_EQ(bits(back.partial.after_switch.sigma.yx), bits(3.3));
    ASSERT_EQ(back.partial.cycles.size(), 3u);
    EXPECT_TRUE(back.partial.cycles[2].probe);
    EXPECT_EQ(bits(back.partial.cycles[2].viscosity), bits(4.0));
    EXPECT_EQ(encodeCheckpoint(back), blob);
}

TEST(StateCodec, EveryTruncationIsRejected) {
    const std::string blob = encodeState(awkwardState());
    for (std::size_t len = 0; len < blob.size(); ++len) {
        try {
            decodeState(std::string_view(blob).substr(0, len));
            ADD_FAILURE() << "a blob cut to " << len << " of " << blob.size() << " bytes was accepted";
        } catch (const CodecError& e) {
            EXPECT_NE(std::string(e.what()).find("truncated"), std::string::npos) << len << ": " << e.what();
        }
    }
    EXPECT_NE(decodeError(blob + "x").find("unexpected bytes"), std::string::npos);
}

TEST(StateCodec, EverySingleBitFlipIsRejected) {
    const std::string blob = encodeState(awkwardState());
    for (std::size_t k = 0; k < blob.size(); ++k)
        for (int b = 0; b < 8; ++b) {
            std::string bad = blob;
            bad[k] = static_cast<char>(bad[k] ^ (1 << b));
            EXPECT_THROW(decodeState(bad), CodecError) << "byte " << k << " bit " << b;
        }
    std::string bad = blob;
    bad[100] = static_cast<char>(bad[100] ^ 0x10);
    EXPECT_NE(decodeError(bad).find("checksum mismatch"), std::string::npos) << decodeError(bad);
}

TEST(StateCodec, FramingErrorsAreNamed) {
    const std::string good = encodeState(awkwardState());
    std::string b = good;
    b[0] = 'X';
    EXPECT_NE(decodeError(b).find("bad magic"), std::string::npos);
    b = good;
    put32(b, 8, 2);
    reseal(b);
    EXPECT_NE(decodeError(b).find("unsupported format version 2"), std::string::npos) << decodeError(b);
    b = good;
    put32(b, 12, 9);
    reseal(b);
    EXPECT_NE(decodeError(b).find("unknown blob kind 9"), std::string::npos) << decodeError(b);
    b = good;
    put64(b, 16, good.size());  // payload longer than the blob
    reseal(b);
    EXPECT_NE(decodeError(b).find("truncated"), std::string::npos) << decodeError(b);
    EXPECT_NE(decodeError("").find("truncated"), std::string::npos);
}

TEST(StateCodec, ContentErrorsAreNamedEvenWithAValidChecksum) {
    // Someone who edits a blob and fixes the checksum still meets the content checks.
    const WorldState s = awkwardState();
    const std::string good = encodeState(s);
    const std::size_t n = s.particles.size();
    const std::size_t part = sectionBody(good, "PART");
    const std::size_t pair = sectionBody(good, "PAIR");

    std::string b = good;
    put64(b, part, n + 1);  // count no longer matches the section length
    reseal(b);
    EXPECT_NE(decodeError(b).find("particle count = 6 needs"), std::string::npos) << decodeError(b);

    b = good;
    put64(b, part, ~uint64_t{0});  // absurd count: must not allocate, must not overflow
    reseal(b);
    EXPECT_NE(decodeError(b).find("particle count"), std::string::npos) << decodeError(b);

    b = good;
    put32(b, pair + 8, 5);  // pairs[0].i = 5 with only 5 particles
    reseal(b);
    EXPECT_NE(decodeError(b).find("pairs[0] = (5, 1) image (0, 0) ut 0.001 is out of range: allowed distinct indices below N = 5"), std::string::npos) << decodeError(b);

    b = good;
    put64(b, part + 8 + 4 * n + 8 * 2, bits(std::numeric_limits<double>::quiet_NaN()));  // x[2]
    reseal(b);
    EXPECT_NE(decodeError(b).find("particles.x[2] = nan is out of range: allowed [-L, 2L]"), std::string::npos) << decodeError(b);

    b = good;
    put64(b, part + 8 + 4 * n + 8 * 5 * n + 8, bits(-1.0));  // d[1]
    reseal(b);
    EXPECT_NE(decodeError(b).find("particles.d[1] = -1 is out of range: allowed (0, L/2 - skin)"), std::string::npos) << decodeError(b);

    b = good;
    put32(b, part + 8 + 4, 0);  // id[1] = id[0] = 0
    reseal(b);
    EXPECT_NE(decodeError(b).find("particles.id = id 0 more than once is out of range: allowed unique ids"), std::string::npos) << decodeError(b);

    b = good;
    b[good.find("PAIR", 24)] = 'Q';
    reseal(b);
    EXPECT_NE(decodeError(b).find("expected section PAIR"), std::string::npos) << decodeError(b);

    WorldState dup = s;
    dup.pairs.push_back({1, 0, 0, 0, 0.0});  // the mirror of pairs[0]
    EXPECT_THROW(encodeState(dup), CodecError);
    WorldState uneven = s;
    uneven.particles.w.pop_back();
    EXPECT_THROW(encodeState(uneven), CodecError);
}

TEST(StateCodec, RandomCorruptionNeverEscapesAsAnythingButCodecError) {
    // A miniature fuzzer: random edits, checksum re-sealed so that the parser is reached.
    const std::string good = encodeState(awkwardState());
    std::mt19937_64 rng(2024);
    int accepted = 0;
    for (int trial = 0; trial < 4000; ++trial) {
        std::string b = good;
        const int edits = 1 + static_cast<int>(rng() % 4);
        for (int e = 0; e < edits; ++e) {
            const std::size_t at = 24 + rng() % (b.size() - 32);
            switch (rng() % 3) {
                case 0: b[at] = static_cast<char>(rng()); break;
                case 1: b[at] = static_cast<char>(0xff); break;
                default: b.erase(at, 1 + rng() % 16); b.resize(std::max<std::size_t>(b.size(), 32)); break;
            }
        }
        if (rng() % 2) put64(b, 16, b.size() - 32);
        reseal(b);
        try {
            decodeState(b);
            ++accepted;  // an edit of an unchecked value (e.g. a position) can stay valid
        } catch (const CodecError&) {
        } catch (const std::exception& e) {
            FAIL() << "trial " << trial << " escaped as " << typeid(e).name() << ": " << e.what();
        }
    }
    EXPECT_LT(accepted, 4000);
}

// ---------------------------------------------------------------------------------------
// LAMMPS data and dump text
// ---------------------------------------------------------------------------------------

TEST(LammpsData, RoundTripKeepsPositionsDiametersMassesAndVelocities) {
    World w = shearedWorld(12, 11);
    w.step(1200);  // strain ~ 0.38: positions cross the tilted images
    const WorldState s = w.state();
    const double gamma = s.shear.strain(s.time);
    const double rate = s.shear.rate(s.time - 0.5 * s.engine.dt);
    ASSERT_GT(std::fabs(gamma), 0.1);
    const std::string text = toLammpsData(s);
    const WorldState back = fromLammpsData(text, s.contact, s.engine, rate);
    ASSERT_EQ(back.particles.size(), s.particles.size());
    EXPECT_DOUBLE_EQ(back.L, s.L);
    // Only gamma modulo 1 is in a LAMMPS box (tilt reduced into [-L/2, L/2)).
    const double g_back = back.shear.strain(back.time);
    EXPECT_NEAR(g_back - std::nearbyint(g_back), gamma - std::nearbyint(gamma), 1e-15);
    std::vector<std::size_t> at(s.particles.size());
    for (std::size_t k = 0; k < s.particles.size(); ++k) at[s.particles.id[k]] = k;
    for (std::size_t k = 0; k < back.particles.size(); ++k) {
        const uint32_t id = back.particles.id[k];
        ASSERT_LT(id, at.size());
        const std::size_t o = at[id];
        EXPECT_EQ(bits(back.particles.d[k]), bits(s.particles.d[o])) << "id " << id;
        EXPECT_NEAR(back.particles.m[k], s.particles.m[o], 4e-16 * s.particles.m[o]) << "id " << id;
        const auto [dx, dy] = minImage(back.particles.x[k] - s.particles.x[o], back.particles.y[k] - s.particles.y[o],
                                           s.L, gamma);
        EXPECT_LT(std::hypot(dx, dy), 1e-13) << "id " << id;
        EXPECT_GE(back.particles.x[k], 0.0);
        EXPECT_LT(back.particles.x[k], s.L);
        EXPECT_GE(back.particles.y[k], 0.0);
        EXPECT_LT(back.particles.y[k], s.L);
        EXPECT_NEAR(back.particles.cx[k], s.particles.cx[o], 1e-14) << "id " << id;
        EXPECT_EQ(bits(back.particles.cy[k]), bits(s.particles.cy[o])) << "id " << id;
        EXPECT_EQ(bits(back.particles.w[k]), bits(s.particles.w[o])) << "id " << id;
    }
    EXPECT_TRUE(back.pairs.empty());  // LAMMPS data carries no tangential history
}

TEST(LammpsData, UnshearedWrappedStateRoundTripsExactly) {
    // At gamma = 0 with positions already in the box, every value survives the text exactly:
    // numbers are written in their shortest round-trip form.
    World w = shearedWorld(8, 3);
    w.setShear(Oscillation{});
    w.step(50);
    WorldState s = w.state();
    for (std::size_t k = 0; k < s.particles.size(); ++k) {
        s.particles.x[k] -= std::floor(s.particles.x[k] / s.L) * s.L;
        s.particles.y[k] -= std::floor(s.particles.y[k] / s.L) * s.L;
    }
    const WorldState back = fromLammpsData(toLammpsData(s, LammpsDensity::Sphere), s.contact, s.engine, 0.0,
                                           LammpsDensity::Sphere);
    for (std::size_t k = 0; k < s.particles.size(); ++k) {
        const std::size_t o = std::find(s.particles.id.begin(), s.particles.id.end(), back.particles.id[k]) -
                              s.particles.id.begin();
        EXPECT_EQ(bits(back.particles.x[k]), bits(s.particles.x[o]));
        EXPECT_EQ(bits(back.particles.y[k]), bits(s.particles.y[o]));
        EXPECT_EQ(bits(back.particles.cx[k]), bits(s.particles.cx[o]));
        EXPECT_NEAR(back.particles.m[k], s.particles.m[o], 4e-16 * s.particles.m[o]);
    }
}

TEST(LammpsData, ExportedFileHasTheLammpsLayout) {
    World w = shearedWorld(4, 5);
    w.step(400);
    const WorldState s = w.state();
    const std::string text = toLammpsData(s);
    std::istringstream in(text);
    std::string line;
    std::getline(in, line);
    EXPECT_EQ(line.rfind("LAMMPS data file", 0), 0u);
    EXPECT_NE(text.find("\n16 atoms\n2 atom types\n"), std::string::npos);
    EXPECT_NE(text.find("-0.5 0.5 zlo zhi\n"), std::string::npos);
    EXPECT_NE(text.find(" 0 0 xy xz yz\n"), std::string::npos);
    EXPECT_NE(text.find("\nAtoms # sphere\n\n"), std::string::npos);
    EXPECT_NE(text.find("\nVelocities\n\n"), std::string::npos);
    // Tilt = gamma L reduced into [-L/2, L/2); large disks are type 1 with areal density 4/pi.
    const std::size_t t = text.find(" 0 0 xy xz yz");
    const std::size_t t0 = text.rfind('\n', t) + 1;
    const double xy = std::stod(text.substr(t0, t - t0));
    const double gamma = s.shear.strain(s.time);
    EXPECT_GE(xy, -0.5 * s.L);
    EXPECT_LT(xy, 0.5 * s.L);
    EXPECT_NEAR(xy / s.L - std::nearbyint(xy / s.L), gamma - std::nearbyint(gamma), 1e-15);
    std::istringstream atoms(text.substr(text.find("Atoms # sphere") + 16));
    int id = 0, type = 0;
    double d = 0, rho = 0, x = 0, y = 0, z = 1;
    atoms >> id >> type >> d >> rho >> x >> y >> z;
    EXPECT_EQ(id, 1);
    EXPECT_EQ(type, 1);
    EXPECT_EQ(d, 1.0);
    EXPECT_NEAR(rho, 4.0 / std::numbers::pi, 1e-15);
    EXPECT_EQ(z, 0.0);
    EXPECT_GE(y, 0.0);
    EXPECT_LT(y, s.L);
    EXPECT_GE(x, xy * y / s.L);  // inside the tilted cell
    EXPECT_LT(x, s.L + xy * y / s.L);
}

// A file as a LAMMPS user might write it by hand: comments, blank lines, an image-flag column,
// ids out of order, an origin away from 0, a tilted box and an atom outside it.
constexpr const char* kHandWritten = R"(LAMMPS data file written by hand # title line, ignored
# a comment line
3 atoms
2 atom types
0 bonds
-1.0 4.0 xlo xhi
-1.0 4.0 ylo yhi
-0.5 0.5 zlo zhi
0.5 0.0 0.0 xy xz yz

Atoms # sphere

3 2 0.7142857142857143 1.2732395447351628 1.0 2.0 0.0
1 1 1.0 1.2732395447351628 0.0 0.0 0.0    # big disk at (1, 1) from the origin
2 1 1.0 2.0 3.5 4.5 0.0 0 1 0

Velocities

2 0.5 -0.25 0.0 0.0 0.0 0.125
1 0.1 0.2 0.0 0.0 0.0 -0.3
3 0.0 0.0 0.0 0.0 0.0 0.0
)";

TEST(LammpsData, HandWrittenFileImports) {
    const double rate = 0.01;
    const WorldState s = fromLammpsData(kHandWritten, ContactParams{}, EngineParams{}, rate);
    ASSERT_EQ(s.particles.size(), 3u);
    EXPECT_DOUBLE_EQ(s.L, 5.0);
    EXPECT_DOUBLE_EQ(s.shear.strain(s.time), 0.1);  // xy / L
    const Particles& p = s.particles;
    // Storage follows the file's ids; ours are id - 1.
    EXPECT_EQ(p.id, (std::vector<uint32_t>{0, 1, 2}));
    EXPECT_DOUBLE_EQ(p.d[0], 1.0);
    EXPECT_NEAR(p.m[0], 1.0, 1e-15);  // 4/pi * pi 1^2 / 4 (density/disc convention)
    EXPECT_NEAR(p.m[1], 2.0 * std::numbers::pi / 4.0, 1e-15);
    EXPECT_NEAR(p.m[2], 1.0 / (1.4 * 1.4), 1e-15);
    EXPECT_DOUBLE_EQ(p.x[0], 1.0);
    EXPECT_DOUBLE_EQ(p.y[0], 1.0);
    EXPECT_DOUBLE_EQ(p.x[2], 2.0);
    EXPECT_DOUBLE_EQ(p.y[2], 3.0);
    // Atom 2 sits at (4.5, 5.5) from the origin, above the box: its image below is shifted by
    // -xy, giving (4.0, 0.5). Its peculiar velocity subtracts the streaming rate * 5.5.
    EXPECT_NEAR(p.x[1], 4.0, 1e-14);
    EXPECT_NEAR(p.y[1], 0.5, 1e-14);
    EXPECT_NEAR(p.cx[1], 0.5 - rate * 5.5, 1e-15);
    EXPECT_DOUBLE_EQ(p.cy[1], -0.25);
    EXPECT_DOUBLE_EQ(p.w[1], 0.125);
    EXPECT_NEAR(p.cx[0], 0.1 - rate * 1.0, 1e-15);
    EXPECT_DOUBLE_EQ(p.w[0], -0.3);
    // The imported state runs.
    World w(s);
    w.step(10);
    EXPECT_EQ(w.stepCount(), 10u);
}

std::string importError(const std::string& text) {
    try {
        fromLammpsData(text, ContactParams{}, EngineParams{});
    } catch (const CodecError& e) {
        return e.what();
    }
    return "";
}

std::string edited(std::string_view from, std::string_view to) {
    std::string t = kHandWritten;
    const std::size_t at = t.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    t.replace(at, from.size(), to);
    return t;
}

TEST(LammpsData, MalformedFilesAreRejectedWithTheLineAndField) {
    EXPECT_NE(importError(edited("3 atoms", "4 atoms")).find("the Atoms section has 3 lines, the header declares 4"),
              std::string::npos);
    EXPECT_NE(importError(edited("3 atoms", "2 atoms")).find("more Atoms lines than the 2 atoms declared"),
              std::string::npos);
    EXPECT_NE(importError(edited("3 atoms\n", "")).find("lacks the 'N atoms' line"), std::string::npos);
    EXPECT_NE(importError(edited("-1.0 4.0 ylo yhi", "-1.0 4.5 ylo yhi")).find("square box"), std::string::npos);
    EXPECT_NE(importError(edited("3 2 0.714", "1 2 0.714")).find("atom id 1 also appears on line"), std::string::npos);
    EXPECT_NE(importError(edited("1.0 2.0 3.5 4.5", "1.0 2.0 3.5x 4.5")).find("line 15: x = '3.5x' is not a number"),
              std::string::npos)
        << importError(edited("1.0 2.0 3.5 4.5", "1.0 2.0 3.5x 4.5"));
    EXPECT_NE(importError(edited("1 1 1.0 1.27", "1 1 -1.0 1.27")).find("diameter = -1"), std::string::npos);
    EXPECT_NE(importError(edited("1 1 1.0 1.27", "1 1 nan 1.27")).find("diameter = 'nan' is not finite"),
              std::string::npos);
    EXPECT_NE(importError(edited("3 2 0.714", "3 5 0.714")).find("atom type = 5, allowed 1 to 2"), std::string::npos);
    EXPECT_NE(importError(edited("Atoms # sphere", "Atoms # atomic")).find("only atom_style sphere"), std::string::npos);
    EXPECT_NE(importError(edited("Velocities", "Bonds")).find("unsupported section 'Bonds'"), std::string::npos);
    EXPECT_NE(importError(edited("0 bonds", "2 bonds")).find("atom_style sphere has no bonds"), std::string::npos);
    EXPECT_NE(importError(edited("2 0.5 -0.25", "7 0.5 -0.25")).find("atom id 7, which is not in the Atoms"),
              std::string::npos);
    EXPECT_NE(importError(edited("0.5 0.0 0.0 xy", "0.5 0.1 0.0 xy")).find("only the xy tilt"), std::string::npos);
    EXPECT_NE(importError(edited("3 2 0.7142857142857143 1.2732395447351628 1.0 2.0 0.0",
                                 "3 2 0.7142857142857143 1.2732395447351628 1.0 2.0"))
                  .find("has 6 columns"),
              std::string::npos);
    EXPECT_NE(importError("").find("empty"), std::string::npos);
    EXPECT_NE(importError("title only\n").find("lacks"), std::string::npos);
}

TEST(LammpsData, RandomCorruptionNeverEscapesAsAnythingButCodecError) {
    std::mt19937_64 rng(99);
    const std::string good = kHandWritten;
    const char alphabet[] = "0123456789 .-+eE#\nxyzAtomsVelocities\t";
    for (int trial = 0; trial < 3000; ++trial) {
        std::string t = good;
        for (int e = 0; e < 1 + static_cast<int>(rng() % 3); ++e) {
            const std::size_t at = rng() % t.size();
            if (rng() % 2) t[at] = alphabet[rng() % (sizeof alphabet - 1)];
            else t.erase(at, 1 + rng() % 8);
        }
        try {
            fromLammpsData(t, ContactParams{}, EngineParams{});
        } catch (const CodecError&) {
        } catch (const std::exception& e) {
            FAIL() << "trial " << trial << " escaped as " << typeid(e).name() << ": " << e.what() << "\n" << t;
        }
    }
}

TEST(LammpsDump, FrameHasTheLammpsLayout) {
    World w = shearedWorld(4, 9);
    w.step(300);
    const WorldState s = w.state();
    const std::string text = lammpsDumpFrame(s, 300);
    std::istringstream in(text);
    std::vector<std::string> lines;
    for (std::string l; std::getline(in, l);) lines.push_back(l);
    ASSERT_EQ(lines.size(), 9u + 16u);
    EXPECT_EQ(lines[0], "ITEM: TIMESTEP");
    EXPECT_EQ(lines[1], "300");
    EXPECT_EQ(lines[2], "ITEM: NUMBER OF ATOMS");
    EXPECT_EQ(lines[3], "16");
    EXPECT_EQ(lines[4], "ITEM: BOX BOUNDS xy xz yz pp pp pp");
    EXPECT_EQ(lines[8], "ITEM: ATOMS id type x y z vx vy vz radius omegaz");
    // Bounds of a tilted box: [min(0, xy), L + max(0, xy)] then the tilt itself.
    std::istringstream b(lines[5]);
    double lo = 0, hi = 0, xy = 0;
    b >> lo >> hi >> xy;
    EXPECT_DOUBLE_EQ(lo, std::min(0.0, xy));
    EXPECT_DOUBLE_EQ(hi, s.L + std::max(0.0, xy));
    // Every particle once, with its radius and its laboratory velocity.
    std::vector<int> seen(16, 0);
    const double rate = s.shear.rate(s.time - 0.5 * s.engine.dt);
    for (std::size_t k = 9; k < lines.size(); ++k) {
        std::istringstream a(lines[k]);
        int id = 0, type = 0;
        double x, y, z, vx, vy, vz, r, om;
        a >> id >> type >> x >> y >> z >> vx >> vy >> vz >> r >> om;
        ASSERT_TRUE(a) << lines[k];
        ASSERT_GE(id, 1);
        ASSERT_LE(id, 16);
        ++seen[id - 1];
        const std::size_t o = std::find(s.particles.id.begin(), s.particles.id.end(), uint32_t(id - 1)) -
                              s.particles.id.begin();
        EXPECT_EQ(r, 0.5 * s.particles.d[o]);
        EXPECT_EQ(type, s.particles.d[o] == 1.0 ? 1 : 2);
        EXPECT_NEAR(vx, s.particles.cx[o] + rate * y, 1e-15);
        EXPECT_EQ(om, s.particles.w[o]);
    }
    EXPECT_EQ(seen, std::vector<int>(16, 1));
}

// A comment for the exports' provenance: a short line, then one far longer than a LAMMPS header
// line (the canonical spec is), with the characters JSON has.
std::string longComment() {
    std::string spec = "spec {";
    for (int k = 0; spec.size() < 700; ++k) spec += "\"field_" + std::to_string(k) + "\":" + std::to_string(0.125 * k) + ",";
    spec += "\"end\":true}";
    return "shearjam job 12: spec_hash 0123456789abcdef, engine 0.2.0, git 0123456789ab, seed 7\n" + spec;
}

TEST(LammpsData, CommentLinesAreCutForLammpsAndSkippedOnImport) {
    World w = shearedWorld(4, 5);
    w.step(400);
    const WorldState s = w.state();
    const std::string plain = toLammpsData(s), text = toLammpsData(s, LammpsDensity::Disc, longComment());
    std::istringstream in(text);
    std::vector<std::string> lines;
    for (std::string l; std::getline(in, l);) lines.push_back(l);
    ASSERT_GT(lines.size(), 6u);
    EXPECT_EQ(lines[1], "# shearjam job 12: spec_hash 0123456789abcdef, engine 0.2.0, git 0123456789ab, seed 7");
    ASSERT_EQ(lines[2].rfind("# spec {", 0), 0u) << lines[2];
    // The long line comes back whole from its "#+ " continuations, each within LAMMPS's buffer.
    std::string joined = lines[2].substr(2);
    std::size_t k = 3;
    for (; lines[k].rfind("#+ ", 0) == 0; ++k) joined += lines[k].substr(3);
    EXPECT_EQ("shearjam job 12: spec_hash 0123456789abcdef, engine 0.2.0, git 0123456789ab, seed 7\n" + joined, longComment());
    EXPECT_GE(k, 6u);  // 700 characters in pieces of kLammpsCommentWidth
    for (std::size_t j = 1; j < k; ++j) EXPECT_LE(lines[j].size(), kLammpsCommentWidth + 3) << lines[j];
    EXPECT_EQ(lines[k], "");
    // Without its comment lines the file is the uncommented one, and both import alike.
    std::string stripped = lines[0] + "\n";
    for (std::size_t j = k; j < lines.size(); ++j) stripped += lines[j] + "\n";
    EXPECT_EQ(stripped, plain);
    const WorldState a = fromLammpsData(plain, s.contact, s.engine), b = fromLammpsData(text, s.contact, s.engine);
    ASSERT_EQ(a.particles.size(), b.particles.size());
    for (std::size_t j = 0; j < a.particles.size(); ++j) {
        EXPECT_EQ(bits(a.particles.x[j]), bits(b.particles.x[j]));
        EXPECT_EQ(bits(a.particles.cx[j]), bits(b.particles.cx[j]));
    }
}

TEST(LammpsDump, CommentGoesOnTheNumberOfAtomsLineAndMustBeOneShortLine) {
    World w = shearedWorld(4, 9);
    w.step(300);
    const WorldState s = w.state();
    const std::string plain = lammpsDumpFrame(s, 300), text = lammpsDumpFrame(s, 300, "shearjam job 3: seed 7");
    std::istringstream in(text);
    std::vector<std::string> lines;
    for (std::string l; std::getline(in, l);) lines.push_back(l);
    ASSERT_EQ(lines.size(), 9u + 16u);
    EXPECT_EQ(lines[0], "ITEM: TIMESTEP");  // LAMMPS wants this line bare
    EXPECT_EQ(lines[2], "ITEM: NUMBER OF ATOMS # shearjam job 3: seed 7");
    std::string back = text;
    back.erase(back.find(" # shearjam job 3: seed 7"), std::string(" # shearjam job 3: seed 7").size());
    EXPECT_EQ(back, plain);
    EXPECT_THROW(lammpsDumpFrame(s, 300, "two\nlines"), std::invalid_argument);
    EXPECT_THROW(lammpsDumpFrame(s, 300, std::string(kLammpsDumpCommentMax + 1, 'x')), std::invalid_argument);
    EXPECT_NO_THROW(lammpsDumpFrame(s, 300, std::string(kLammpsDumpCommentMax, 'x')));
}

}  // namespace
}  // namespace dem

#ifdef SHEARJAM_LMP
// ---------------------------------------------------------------------------------------
// Against the real LAMMPS (found at configure time): it must read our data file into the same
// masses and positions, and we must read the file its write_data produces.
// ---------------------------------------------------------------------------------------
namespace dem {
namespace {

std::string slurp(const std::filesystem::path& p) {
    std::ifstream f(p, std::ios::binary);
    std::ostringstream s;
    s << f.rdbuf();
    return s.str();
}

struct LammpsRun {
    int status = -1;
    std::string screen;  // what LAMMPS printed (-screen)
    std::string errors;  // its stdout and stderr (MPI's complaints land there)
    std::string result;  // the file the script wrote, if one was asked for
};

// LAMMPS (one rank) on the script `in_lmp`, in a fresh temporary directory holding `files`, which is
// removed afterwards.
LammpsRun runLammps(const std::string& tag, const std::map<std::string, std::string>& files, const std::string& in_lmp,
                    const std::string& result = "") {
    const auto dir = std::filesystem::temp_directory_path() /
                     ("shearjam_" + tag + "_" + std::to_string(std::random_device{}()) + std::to_string(::getpid()));
    std::filesystem::create_directories(dir);
    for (const auto& [name, text] : files) std::ofstream(dir / name) << text;
    std::ofstream(dir / "in.lmp") << in_lmp;
    const std::string cmd = "cd '" + dir.string() +
                            "' && OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMP_NUM_THREADS=1 '" +
                            SHEARJAM_LMP + "' -in in.lmp -log none -screen lmp.out > lmp.err 2>&1";
    LammpsRun r;
    r.status = std::system(cmd.c_str());
    r.screen = slurp(dir / "lmp.out");
    r.errors = slurp(dir / "lmp.err");
    if (!result.empty()) r.result = slurp(dir / result);
    std::filesystem::remove_all(dir);
    return r;
}

TEST(LammpsInterop, LammpsReadsOurDataFileAndWeReadItsWriteData) {
    World w = shearedWorld(6, 21);
    w.step(900);  // gamma ~ 0.19: a tilted cell
    const WorldState s = w.state();
    const double gamma = s.shear.strain(s.time);
    const double rate = s.shear.rate(s.time - 0.5 * s.engine.dt);
    // read_data converts the density column with a sphere's volume; density/disc restores the
    // areal convention of our file (docs/STATE_FORMAT.md §2).
    const LammpsRun run = runLammps("lmp", {{"ours.data", toLammpsData(s)}},
                                    "units lj\ndimension 2\natom_style sphere\nboundary p p p\n"
                                    "read_data ours.data\nvariable rho equal 4.0/PI\n"
                                    "set type * density/disc ${rho}\nwrite_data theirs.data\n",
                                    "theirs.data");
    const std::string& theirs = run.result;
    ASSERT_EQ(run.status, 0) << run.screen << run.errors;
    ASSERT_FALSE(theirs.empty());
    // LAMMPS's write_data uses the sphere-volume density.
    const WorldState back = fromLammpsData(theirs, s.contact, s.engine, rate, LammpsDensity::Sphere);
    ASSERT_EQ(back.particles.size(), s.particles.size());
    EXPECT_NEAR(back.L, s.L, 1e-12 * s.L);
    const double gb = back.shear.strain(back.time);
    EXPECT_NEAR(gb - std::nearbyint(gb), gamma - std::nearbyint(gamma), 1e-12);
    for (std::size_t k = 0; k < back.particles.size(); ++k) {
        const uint32_t id = back.particles.id[k];
        const std::size_t o = std::find(s.particles.id.begin(), s.particles.id.end(), id) - s.particles.id.begin();
        ASSERT_LT(o, s.particles.size());
        EXPECT_NEAR(back.particles.d[k], s.particles.d[o], 1e-15) << "id " << id;
        EXPECT_NEAR(back.particles.m[k], s.particles.m[o], 1e-12 * s.particles.m[o]) << "id " << id;
        const auto [dx, dy] = minImage(back.particles.x[k] - s.particles.x[o], back.particles.y[k] - s.particles.y[o],
                                           s.L, gamma);
        EXPECT_LT(std::hypot(dx, dy), 1e-12) << "id " << id;
        EXPECT_NEAR(back.particles.cx[k], s.particles.cx[o], 1e-12) << "id " << id;
        EXPECT_NEAR(back.particles.cy[k], s.particles.cy[o], 1e-15) << "id " << id;
        EXPECT_NEAR(back.particles.w[k], s.particles.w[o], 1e-15) << "id " << id;
    }
}

TEST(LammpsInterop, LammpsReadsOurCommentedDataFileAndDump) {
    World w = shearedWorld(4, 9);
    w.step(300);
    const WorldState s = w.state();
    const LammpsRun run = runLammps("lmpc",
                                    {{"ours.data", toLammpsData(s, LammpsDensity::Disc, longComment())},
                                     {"ours.dump", lammpsDumpFrame(s, 300, std::string(kLammpsDumpCommentMax, 'x'))}},
                                    "units lj\ndimension 2\natom_style sphere\nboundary p p p\n"
                                    "read_data ours.data\nread_dump ours.dump 300 x y vx vy box yes\n");
    const std::string& out = run.screen;
    ASSERT_EQ(run.status, 0) << out << run.errors;
    EXPECT_NE(out.find("16 atoms"), std::string::npos) << out;
    EXPECT_EQ(out.find("ERROR"), std::string::npos) << out;
}

}  // namespace
}  // namespace dem
#endif
