// Terminal output of the CLI: tables, progress bars, the phase grid, a live loop view.
// Data goes to stdout; progress and messages go to stderr so that pipes stay clean.
#pragma once

#include <chrono>
#include <cstdio>
#include <map>
#include <ostream>
#include <string>
#include <vector>

#include "shearjam/v1/shearjam.grpc.pb.h"

namespace shearjam::cli {

namespace pb = ::shearjam::v1;

bool isTerminal(std::FILE* f);
std::string fmt(double v, int precision = 4);       // %.{p}g
std::string fmtExact(double v);                     // %.17g: round-trips
std::string fmtAngle(double theta);                // 0, pi/4, pi/2, ... else a number
std::string fmtDuration(double seconds);            // 45s, 3m05s, 2h07m, 3d04h
std::string fmtTime(int64_t unix_ms);               // local ISO time, "-" for 0
std::string jobStateName(pb::JobState s);           // QUEUED, RUNNING, ...
std::string jobKindName(pb::JobKind k);             // prep, osc, sweep
std::string summarize(const pb::JobSpec& spec);     // one line: N, phi, gamma0, theta ...
std::string toJson(const google::protobuf::Message& m, bool pretty = true);

// Fixed-width columns; numbers right-aligned, text left-aligned.
class Table {
public:
    explicit Table(std::vector<std::string> header) : m_header(std::move(header)) {}
    void add(std::vector<std::string> row) { m_rows.push_back(std::move(row)); }
    void print(std::ostream& os) const;
    std::size_t size() const { return m_rows.size(); }

private:
    std::vector<std::string> m_header;
    std::vector<std::vector<std::string>> m_rows;
};

// A one-line progress bar on stderr, redrawn in place on a terminal; on a pipe a line is written
// at every 10 % and every state change, so logs stay short.
class ProgressBar {
public:
    explicit ProgressBar(bool enabled = true);
    ~ProgressBar();
    // `extra`: e.g. "points 3/8" for a sweep.
    void update(const pb::Job& job, const std::string& extra = "");
    void note(const std::string& line);  // a message between redraws
    void finish();

private:
    void draw(const std::string& line, bool final);
    bool m_enabled, m_tty, m_open = false;
    int m_last_decile = -1;
    pb::JobState m_last_state = pb::JOB_STATE_UNSPECIFIED;
    std::chrono::steady_clock::time_point m_last_draw{};
};

// The phase grid of a sweep: rows gamma0_I (largest first), columns phi, cells J/SJ/F/UJ.
void printPhaseGrid(const pb::GetPhaseDiagramResponse& d, std::ostream& os);
// The phase diagram of an ensemble of seeds: each cell "J 5/5", G'0 mean ± SE, phi_iso, phi_SJ,
// phi_th and gamma_DST with uncertainties (docs/MODEL.md §10).
void printEnsemblePhase(const pb::GetPhaseDiagramResponse& d, std::ostream& os);

// A compact live sigma(gamma) plot in characters: the current cycle drawn over the previous one.
class LoopView {
public:
    LoopView(int width = 64, int height = 18);
    void add(const pb::LoopSample& s);
    void render(std::ostream& os, const std::string& title) const;
    std::size_t samples() const { return m_count; }

private:
    int m_width, m_height;
    int m_cycle = -1;
    std::vector<std::pair<double, double>> m_current, m_previous;
    std::size_t m_count = 0;
    double m_last_stress = 0, m_last_gamma = 0;
};

}  // namespace shearjam::cli
