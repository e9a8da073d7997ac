// The CLI's terminal output: the phase grid and the live loop view.
#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <sstream>

#include "output.h"
#include "../sweep_spec.h"

using namespace shearjam::cli;

TEST(PhaseGrid, RowsAreAmplitudesColumnsAreDensities) {
    pb::GetPhaseDiagramResponse d;
    auto add = [&](double phi, double g0, const char* name) {
        auto* l = d.add_labels();
        l->set_phi(phi);
        l->set_gamma0_initial(g0);
        l->set_name(name);
    };
    add(0.80, 0.01, "UJ");
    add(0.80, 1.0, "SJ");
    add(0.84, 0.01, "J");
    d.set_points_finished(3);
    d.set_points_total(4);
    std::ostringstream os;
    printPhaseGrid(d, os);
    const std::string s = os.str();
    EXPECT_NE(s.find("partial: 3/4"), std::string::npos) << s;
    // Largest amplitude first; the missing (0.84, 1) cell shows as '.'.
    const auto row1 = s.find("\n         1  SJ   .");
    const auto row001 = s.find("\n      0.01  UJ   J");
    EXPECT_NE(row1, std::string::npos) << s;
    EXPECT_NE(row001, std::string::npos) << s;
    EXPECT_LT(row1, row001);
}

TEST(LoopView, DrawsTheCurrentCycleAndItsRange) {
    LoopView v(40, 10);
    for (int c = 0; c < 2; ++c)
        for (int k = 0; k < 64; ++k) {
            pb::LoopSample s;
            s.set_cycle(c);
            const double ph = 2 * std::numbers::pi * k / 64;
            s.set_gamma(0.1 * (1 - std::cos(ph)));
            s.set_shear_stress(0.01 * std::sin(ph));
            v.add(s);
        }
    std::ostringstream os;
    v.render(os, "job 1");
    const std::string s = os.str();
    EXPECT_EQ(v.samples(), 128u);
    EXPECT_NE(s.find("cycle 1"), std::string::npos) << s;
    EXPECT_NE(s.find("0.2"), std::string::npos) << s;  // gamma spans [0, 2 gamma0]
    EXPECT_NE(s.find('*'), std::string::npos);
    EXPECT_NE(s.find('.'), std::string::npos);  // the previous cycle
}

TEST(Format, DurationsAndSummaries) {
    EXPECT_EQ(fmtDuration(45), "45s");
    EXPECT_EQ(fmtDuration(185), "3m05s");
    EXPECT_EQ(fmtDuration(7620), "2h07m");
    const pb::JobSpec spec = shearjam::test::sweepSpec(128, {0.8, 0.82}, {0.1}, {0, std::numbers::pi / 2});
    EXPECT_EQ(summarize(spec), "N=128 phi=[0.8,0.82] g0=0.1 th=[0,pi/2]");
}
