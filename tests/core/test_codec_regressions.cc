// Regression tests of the inputs the fuzz targets (tests/fuzz) showed to break the codec's
// promise: hostile bytes or text give a CodecError naming the problem, never a crash, and an
// accepted import is a state the engine can run. The inputs themselves live in
// tests/fuzz/regressions/ (the fuzz-smoke ctest replays them through the harnesses too).
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "dem/codec.h"
#include "dem/particles.h"
#include "dem/world.h"
#include "../fuzz/fuzz_common.h"

namespace {

using namespace dem;

std::string readFile(const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::vector<std::filesystem::path> regressionFiles(const char* target) {
    std::vector<std::filesystem::path> out;
    const std::filesystem::path dir = std::filesystem::path(SHEARJAM_FUZZ_REGRESSIONS) / target;
    if (std::filesystem::is_directory(dir))
        for (const auto& e : std::filesystem::directory_iterator(dir))
            if (e.is_regular_file()) out.push_back(e.path());
    return out;
}

// One disk in a box of side 1e12 (area fraction 6e-25). The importer used to accept it, and the
// first step of the World built on it converted L / (d + skin) = 9e11 to int (undefined
// behaviour, core/src/world.cc rebuild) or asked for ~1e23 cells.
constexpr const char* kHugeBox = R"(huge box
1 atoms
1 atom types
0 1e12 xlo xhi
0 1e12 ylo yhi

Atoms # sphere

1 1 1 1.2732395447351628 5 5 0
)";

TEST(CodecRegressions, LammpsImportRefusesAFewDisksInAHugeBox) {
    try {
        fromLammpsData(kHugeBox, ContactParams{}, EngineParams{});
        FAIL() << "a 1e12 box around one disk was accepted";
    } catch (const CodecError& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("area fraction"), std::string::npos) << what;
        EXPECT_NE(what.find("1e+12"), std::string::npos) << "the message names the box side: " << what;
        EXPECT_NE(what.find("allowed >= 0.01"), std::string::npos) << what;
    }
}

// The bound is not in the way of real packings: a box at area fraction 0.02 (twice the bound)
// imports, and the engine builds its Verlet list and steps it.
TEST(CodecRegressions, LammpsImportStillAcceptsADiluteButRunnableBox) {
    Particles p = makeBidisperse(16);
    const double L = boxSideForPhi(p, 0.02);
    placeUniformly(p, L, 5);
    const WorldState s = World(ContactParams{}, EngineParams{}, p, L).state();
    const WorldState back = fromLammpsData(toLammpsData(s), ContactParams{}, EngineParams{});
    ASSERT_EQ(back.particles.size(), 16u);
    EXPECT_NEAR(back.L, L, 1e-12 * L);
    World w(back);
    w.step(10);
    EXPECT_EQ(w.stepCount(), 10u);
}

// A coordinate far outside the box (LAMMPS remaps any coordinate of a periodic dimension): the
// wrap x - floor(x / L) L rounded to -2 for x = 1.4294967295369276e16 in a box of 2.76, and
// 13.24 for 1e17, so the imported state broke its own invariant [0, L)^2 (found by fuzz_lammps).
TEST(CodecRegressions, LammpsImportWrapsFarAwayCoordinatesIntoTheBox) {
    for (const char* x : {"14294967295369276", "1e17", "-3.3e15", "123456.789"}) {
        const std::string text = std::string("far\n2 atoms\n0 2.7600000000000002 xlo xhi\n0 2.7600000000000002 ylo yhi\n"
                                             "\nAtoms # sphere\n\n1 1 1 1 ") +
                                 x + " 0.5 0\n2 1 1 1 1.5 " + x + " 0\n";
        const WorldState s = fromLammpsData(text, ContactParams{}, EngineParams{});
        ASSERT_EQ(s.particles.size(), 2u);
        for (std::size_t k = 0; k < 2; ++k) {
            EXPECT_GE(s.particles.x[k], 0.0) << x;
            EXPECT_LT(s.particles.x[k], s.L) << x;
            EXPECT_GE(s.particles.y[k], 0.0) << x;
            EXPECT_LT(s.particles.y[k], s.L) << x;
        }
    }
}

// Found by fuzz_state (issue 18): a blob whose Verlet pair has the image kx = INT32_MIN, which the
// codec accepted and World then refused with std::invalid_argument, outside any catch of the
// harness. (World's test was std::abs(kx) > 1e6, undefined for INT32_MIN: it refused or not by
// the optimiser's choice.) The decoder now applies World's own rule, dem::validate(WorldState).
// (The harness reached the pair through its repaired frame, see fuzz_common.h.)
TEST(CodecRegressions, DecoderRefusesWhatWorldRefusesNamingThePair) {
    const std::string raw = readFile(std::filesystem::path(SHEARJAM_FUZZ_REGRESSIONS) / "state" / "pair_image_out_of_range");
    ASSERT_FALSE(raw.empty());
    const std::string bytes = fuzz::withValidFraming(raw);  // as the harness repairs it
    try {
        decodeState(bytes);
        FAIL() << "decodeState accepted a state World refuses";
    } catch (const CodecError& e) {
        const std::string what = e.what();
        EXPECT_NE(what.find("pairs[11] = (3, 6) image"), std::string::npos) << what;
        EXPECT_NE(what.find("image (-2147483648, 0)"), std::string::npos) << what;
    }
}

// One validator: every state World refuses, the codec refuses with the same message, whether it
// encodes or decodes; and World refuses a state whose Verlet list holds a pair and its mirror,
// which the codec alone used to check.
TEST(CodecRegressions, CodecAndWorldApplyTheSameStateRule) {
    Particles p = makeBidisperse(16);
    const double L = boxSideForPhi(p, 0.5);
    placeUniformly(p, L, 3);
    EngineParams loose;
    loose.max_overlap_fraction = 1.0;  // a random placement overlaps
    World w(ContactParams{}, loose, std::move(p), L);
    w.step(1);
    const WorldState good = w.state();
    ASSERT_FALSE(good.pairs.empty());
    std::vector<WorldState> bad(4, good);
    bad[0].pairs.push_back({good.pairs[0].j, good.pairs[0].i, -good.pairs[0].kx, -good.pairs[0].ky, 0.0});
    bad[1].pairs[0].kx = std::numeric_limits<int32_t>::min();
    bad[2].particles.x[3] = 3 * L;
    bad[3].shear.t_origin = std::numeric_limits<double>::infinity();
    for (const WorldState& s : bad) {
        const auto errors = validate(s);
        ASSERT_FALSE(errors.empty());
        EXPECT_THROW(World(s, 1), std::invalid_argument);
        try {
            encodeState(s);
            FAIL() << "encodeState accepted: " << describe(errors);
        } catch (const CodecError& e) {
            EXPECT_NE(std::string(e.what()).find(describe(errors)), std::string::npos) << e.what();
        }
    }
    EXPECT_NE(describe(validate(bad[0])).find("listed more than once"), std::string::npos) << describe(validate(bad[0]));
    EXPECT_NO_THROW(World(decodeState(encodeState(good)), 1));
}

// Every input a fuzzer kept as a regression: only CodecError may escape the decoders.
TEST(CodecRegressions, RegressionInputsDecodeOrThrowCodecError) {
    const auto states = regressionFiles("state");
    const auto lammps = regressionFiles("lammps");
    ASSERT_FALSE(states.empty() && lammps.empty()) << "no inputs under " << SHEARJAM_FUZZ_REGRESSIONS;
    for (const auto& f : states) {
        const std::string bytes = readFile(f);
        for (int kind = 0; kind < 3; ++kind) {
            try {
                if (kind == 0) decodeState(bytes);
                if (kind == 1) decodePreparationCheckpoint(bytes);
                if (kind == 2) decodeOscillationCheckpoint(bytes);
            } catch (const CodecError&) {
            }
        }
    }
    for (const auto& f : lammps) {
        const std::string bytes = readFile(f);
        // The harness's first byte selects options (tests/fuzz/fuzz_lammps.cc); the rest is the file.
        const std::string text = bytes.empty() ? bytes : bytes.substr(1);
        try {
            const WorldState s = fromLammpsData(text, ContactParams{}, EngineParams{});
            for (std::size_t k = 0; k < s.particles.size(); ++k) {
                EXPECT_TRUE(s.particles.x[k] >= 0 && s.particles.x[k] < s.L) << f << " particle " << k;
                EXPECT_TRUE(s.particles.y[k] >= 0 && s.particles.y[k] < s.L) << f << " particle " << k;
            }
        } catch (const CodecError&) {
        }
    }
}

}  // namespace
