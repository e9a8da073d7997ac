#include "output.h"

#include <google/protobuf/util/json_util.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <ctime>
#include <iomanip>
#include <iostream>
#include <numbers>
#include <set>
#include <sstream>

namespace shearjam::cli {

bool isTerminal(std::FILE* f) { return ::isatty(::fileno(f)) == 1; }

std::string fmt(double v, int precision) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.*g", precision, v);
    return buf;
}

std::string fmtExact(double v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.17g", v);
    return buf;
}

std::string fmtDuration(double s) {
    if (!std::isfinite(s) || s < 0) return "?";
    const long t = std::lround(s);
    char buf[32];
    if (t < 60) std::snprintf(buf, sizeof buf, "%lds", t);
    else if (t < 3600) std::snprintf(buf, sizeof buf, "%ldm%02lds", t / 60, t % 60);
    else if (t < 86400) std::snprintf(buf, sizeof buf, "%ldh%02ldm", t / 3600, (t % 3600) / 60);
    else std::snprintf(buf, sizeof buf, "%ldd%02ldh", t / 86400, (t % 86400) / 3600);
    return buf;
}

std::string fmtTime(int64_t unix_ms) {
    if (unix_ms <= 0) return "-";
    const std::time_t t = static_cast<std::time_t>(unix_ms / 1000);
    std::tm tm{};
    localtime_r(&t, &tm);
    char buf[32];
    std::strftime(buf, sizeof buf, "%Y-%m-%d %H:%M:%S", &tm);
    return buf;
}

std::string jobStateName(pb::JobState s) {
    switch (s) {
    case pb::JOB_STATE_QUEUED: return "QUEUED";
    case pb::JOB_STATE_RUNNING: return "RUNNING";
    case pb::JOB_STATE_SUCCEEDED: return "SUCCEEDED";
    case pb::JOB_STATE_FAILED: return "FAILED";
    case pb::JOB_STATE_CANCELLED: return "CANCELLED";
    default: return "?";
    }
}

std::string jobKindName(pb::JobKind k) {
    switch (k) {
    case pb::JOB_KIND_PREPARATION: return "prep";
    case pb::JOB_KIND_OSCILLATION: return "osc";
    case pb::JOB_KIND_SWEEP: return "sweep";
    default: return "?";
    }
}

std::string fmtAngle(double theta) {
    // Multiples of pi/4 read better as such; anything else as a number.
    const double q = theta / (std::numbers::pi / 4);
    const long k = std::lround(q);
    if (std::abs(q - static_cast<double>(k)) < 1e-9) {
        static const char* names[] = {"0", "pi/4", "pi/2", "3pi/4", "pi", "5pi/4", "3pi/2", "7pi/4"};
        if (k >= 0 && k < 8) return names[k];
    }
    return fmt(theta);
}

namespace {

template <class R>
std::string listText(const R& values, bool theta = false) {
    std::string out;
    const int n = values.size();
    for (int i = 0; i < n; ++i) {
        if (n > 6 && i == 3) {
            out += ",…";
            i = n - 2;
            continue;
        }
        if (i) out += ',';
        out += theta ? fmtAngle(values[i]) : fmt(values[i]);
    }
    return n == 1 ? out : "[" + out + "]";
}

}  // namespace

std::string summarize(const pb::JobSpec& spec) {
    std::ostringstream os;
    switch (spec.kind_case()) {
    case pb::JobSpec::kPreparation: {
        const auto& p = spec.preparation();
        os << "N=" << p.n() << " mu=" << fmt(p.contact().has_mu() ? p.contact().mu() : 1.0)
           << " phi->" << listText(p.phi_targets());
        break;
    }
    case pb::JobSpec::kOscillation: {
        const auto& o = spec.oscillation();
        if (o.has_preparation()) os << "phi=" << fmt(o.preparation().phi()) << " (job " << o.preparation().job_id() << ")";
        else os << "state " << o.state_id();
        os << " g0=" << fmt(o.has_gamma0_initial() ? o.gamma0_initial() : 0.1)
           << " th=" << fmtAngle(o.has_theta() ? o.theta() : 0.0)
           << " w=" << fmt(o.has_omega() ? o.omega() : 1e-4);
        break;
    }
    case pb::JobSpec::kSweep: {
        const auto& s = spec.sweep();
        os << "N=" << s.preparation().n() << " phi=" << listText(s.phis()) << " g0=" << listText(s.gamma0_initials())
           << " th=" << listText(s.thetas(), true);
        break;
    }
    default: os << "(empty spec)";
    }
    return os.str();
}

std::string toJson(const google::protobuf::Message& m, bool pretty) {
    google::protobuf::util::JsonPrintOptions opts;
    opts.add_whitespace = pretty;
    opts.always_print_primitive_fields = true;
    opts.preserve_proto_field_names = true;
    std::string out;
    (void)google::protobuf::util::MessageToJsonString(m, &out, opts);
    if (!pretty) return out;
    while (!out.empty() && out.back() == '\n') out.pop_back();
    return out;
}

// ---------------------------------------------------------------- Table

namespace {
bool looksNumeric(const std::string& s) {
    if (s.empty() || s == "-") return !s.empty();
    char* end = nullptr;
    std::strtod(s.c_str(), &end);
    return end == s.c_str() + s.size();
}
std::size_t displayWidth(const std::string& s) {
    // UTF-8: count code points, not bytes (phi, gamma, the ellipsis).
    std::size_t n = 0;
    for (unsigned char c : s) n += (c & 0xC0) != 0x80;
    return n;
}
}  // namespace

void Table::print(std::ostream& os) const {
    std::vector<std::size_t> w(m_header.size(), 0);
    for (std::size_t c = 0; c < m_header.size(); ++c) w[c] = displayWidth(m_header[c]);
    for (const auto& r : m_rows)
        for (std::size_t c = 0; c < r.size() && c < w.size(); ++c) w[c] = std::max(w[c], displayWidth(r[c]));
    auto line = [&](const std::vector<std::string>& r, bool header) {
        std::string out;
        for (std::size_t c = 0; c < w.size(); ++c) {
            const std::string cell = c < r.size() ? r[c] : "";
            const std::string pad(w[c] - displayWidth(cell), ' ');
            const bool right = !header && looksNumeric(cell);
            out += (c ? "  " : "") + (right ? pad + cell : (c + 1 == w.size() ? cell : cell + pad));
        }
        while (!out.empty() && out.back() == ' ') out.pop_back();
        os << out << '\n';
    };
    line(m_header, true);
    std::vector<std::string> rule;
    for (auto x : w) rule.push_back(std::string(x, '-'));
    line(rule, true);
    for (const auto& r : m_rows) line(r, false);
}

// ---------------------------------------------------------------- ProgressBar

ProgressBar::ProgressBar(bool enabled) : m_enabled(enabled), m_tty(isTerminal(stderr)) {}

ProgressBar::~ProgressBar() { finish(); }

void ProgressBar::draw(const std::string& line, bool final) {
    if (m_tty) {
        std::fprintf(stderr, "\r\033[K%s", line.c_str());
        m_open = !final;
        if (final) std::fputc('\n', stderr);
    } else {
        std::fprintf(stderr, "%s\n", line.c_str());
    }
    std::fflush(stderr);
}

void ProgressBar::update(const pb::Job& job, const std::string& extra) {
    if (!m_enabled) return;
    const auto& p = job.progress();
    const double f = std::clamp(job.state() == pb::JOB_STATE_SUCCEEDED ? 1.0 : p.fraction(), 0.0, 1.0);
    const bool terminal = job.state() == pb::JOB_STATE_SUCCEEDED || job.state() == pb::JOB_STATE_FAILED ||
                          job.state() == pb::JOB_STATE_CANCELLED;
    const int decile = static_cast<int>(f * 10);
    const auto now = std::chrono::steady_clock::now();
    const bool changed = job.state() != m_last_state;
    if (!terminal && !changed) {
        if (m_tty && now - m_last_draw < std::chrono::milliseconds(100)) return;
        if (!m_tty && decile == m_last_decile) return;
    }
    m_last_draw = now;
    m_last_decile = decile;
    m_last_state = job.state();

    constexpr int kWidth = 28;
    const int filled = static_cast<int>(std::lround(f * kWidth));
    std::string bar(1, '[');  // appended, not concatenated: GCC 12 warns falsely (-Wrestrict) on operator+
    bar.append(filled, '#').append(kWidth - filled, '.').push_back(']');
    char pct[16];
    std::snprintf(pct, sizeof pct, "%5.1f%%", 100 * f);
    std::ostringstream os;
    os << "job " << job.id() << " " << jobKindName(job.kind()) << " " << bar << " " << pct << " "
       << jobStateName(job.state());
    if (p.cycles_total() > 0)
        os << (job.kind() == pb::JOB_KIND_PREPARATION ? "  step " : "  cycle ") << p.cycle() << "/" << p.cycles_total();
    if (p.steps_per_second() > 0) os << "  " << fmt(p.steps_per_second(), 3) << " steps/s";
    if (job.state() == pb::JOB_STATE_RUNNING && p.eta_seconds() > 0) os << "  ETA " << fmtDuration(p.eta_seconds());
    if (!extra.empty()) os << "  " << extra;
    draw(os.str(), terminal);
}

void ProgressBar::note(const std::string& line) {
    if (m_tty && m_open) std::fprintf(stderr, "\r\033[K");
    std::fprintf(stderr, "%s\n", line.c_str());
    m_open = false;
    m_last_draw = {};
    std::fflush(stderr);
}

void ProgressBar::finish() {
    if (m_tty && m_open) {
        std::fputc('\n', stderr);
        std::fflush(stderr);
    }
    m_open = false;
}

// ---------------------------------------------------------------- phase grid

namespace {

std::string thetaList(const pb::GetPhaseDiagramResponse& d) {
    std::string out;
    for (double t : d.thetas()) out += (out.empty() ? "" : ", ") + fmtAngle(t);
    return out;
}

// "0.8312 ± 0.0021 (5/5 seeds)", or "- (0/5 seeds)" when no seed showed it.
std::string fmtUncertain(const pb::Uncertain& u, int precision = 4) {
    const std::string share = " (" + std::to_string(u.count()) + "/" + std::to_string(u.seeds()) + " seeds)";
    if (!u.has_value()) return "-" + share;
    return fmt(u.value(), precision) + " ± " + fmt(u.error(), 2) + share;
}


// A phase diagram's cells by (phi, gamma0_I), exact values grouping as the classification does.
using PhaseCells = std::map<std::pair<double, double>, std::string>;

// The grid both phase views print: phi across, gamma0_I down (largest first), "." where no cell.
void printPhaseTable(const PhaseCells& cell, std::ostream& os) {
    std::set<double> phis;
    std::set<double, std::greater<>> gammas;
    for (const auto& [key, text] : cell) {
        phis.insert(key.first);
        gammas.insert(key.second);
    }
    std::vector<std::string> header = {"g0_I \\ phi"};
    for (double p : phis) header.push_back(fmt(p));
    Table t(header);
    for (double g : gammas) {
        std::vector<std::string> row = {fmt(g)};
        for (double p : phis) {
            auto it = cell.find({p, g});
            row.push_back(it == cell.end() ? "." : it->second);
        }
        t.add(row);
    }
    t.print(os);
}

}  // namespace

void printEnsemblePhase(const pb::GetPhaseDiagramResponse& d, std::ostream& os) {
    std::string seeds;
    for (uint64_t s : d.seeds()) seeds += (seeds.empty() ? "" : " ") + std::to_string(s);
    os << "phase diagram over " << d.seeds_size() << " seed" << (d.seeds_size() == 1 ? "" : "s") << " (" << seeds
       << ") for theta = " << thetaList(d)
       << ": each cell the most frequent phase and the share of seeds in it (J jammed, SJ shear jammed, F fragile, "
          "UJ unjammed; . not computed; * some seed unconverged)";
    if (d.points_finished() < d.points_total())
        os << " — partial: " << d.points_finished() << "/" << d.points_total() << " points finished";
    os << "\n";
    if (d.cells_size() == 0) {
        os << "(no finished points yet)\n";
        return;
    }
    PhaseCells cell;
    for (const auto& c : d.cells()) cell[{c.phi(), c.gamma0_initial()}] = c.text() + (c.unconverged() ? "*" : "");
    printPhaseTable(cell, os);
    // Where seeds disagree, every phase present.
    for (const auto& c : d.cells()) {
        if (static_cast<uint32_t>(std::max({c.jammed(), c.shear_jammed(), c.fragile(), c.unjammed()})) == c.seeds()) continue;
        const std::string n = "/" + std::to_string(c.seeds());
        os << "  phi " << fmt(c.phi()) << ", g0_I " << fmt(c.gamma0_initial()) << ":";
        if (c.jammed()) os << " J " << c.jammed() << n;
        if (c.shear_jammed()) os << " SJ " << c.shear_jammed() << n;
        if (c.fragile()) os << " F " << c.fragile() << n;
        if (c.unjammed()) os << " UJ " << c.unjammed() << n;
        os << "\n";
    }
    std::map<double, const pb::Estimate*> g0;
    for (const auto& c : d.cells()) g0[c.phi()] = &c.storage_modulus_zero();
    os << "G'0(phi), mean ± SE (below-noise G' as 0):";
    for (const auto& [p, e] : g0)
        os << "  " << fmt(p) << ": " << fmt(e->mean(), 3) << (e->has_standard_error() ? " ± " + fmt(e->standard_error(), 2) : "");
    os << "\n";
    os << "phi_iso = " << fmtUncertain(d.phi_iso()) << "\n";
    os << "phi_SJ = phi_th(g0_I=" << fmt(d.sj_gamma0_initial()) << ", theta=" << fmtAngle(d.sj_theta())
       << ") = " << fmtUncertain(d.phi_sj()) << "\n";
    for (const auto& x : d.threshold_estimates())
        os << "phi_th(g0_I=" << fmt(x.gamma0_initial()) << ", theta=" << fmtAngle(x.theta()) << ") = " << fmtUncertain(x.phi_th())
           << "\n";
    std::map<double, std::vector<const pb::DstEstimate*>> by_theta;
    for (const auto& x : d.dst_estimates()) by_theta[x.theta()].push_back(&x);
    for (const auto& [theta, pts] : by_theta) {
        os << "gamma_DST(theta=" << fmtAngle(theta) << "):";
        for (const auto* x : pts) os << "  " << fmt(x->phi()) << ": " << fmtUncertain(x->gamma_dst(), 3);
        os << "\n";
    }
    os << "(± combines the standard error over the seeds and the grid's resolution, bracket / sqrt(12), in "
          "quadrature: docs/MODEL.md §10)\n";
}

void printPhaseGrid(const pb::GetPhaseDiagramResponse& d, std::ostream& os) {
    // Exact values group (as the classification does); print with 4 significant digits.
    PhaseCells cell;
    for (const auto& l : d.labels()) cell[{l.phi(), l.gamma0_initial()}] = l.name() + (l.unconverged() ? "*" : "");
    os << "phase diagram (J jammed, SJ shear jammed, F fragile, UJ unjammed; . not computed; "
          "* rests on an unconverged point; G' below its noise floor counts as below G_th)";
    if (d.points_finished() < d.points_total())
        os << " — partial: " << d.points_finished() << "/" << d.points_total() << " points finished";
    os << "\n";
    if (d.thetas_size() > 0) os << "each cell combines theta = " << thetaList(d) << "\n";
    if (cell.empty()) {
        os << "(no finished points yet)\n";
        return;
    }
    printPhaseTable(cell, os);
    // G'0 per phi, then gamma_DST per theta.
    std::map<double, std::string> g0;
    for (const auto& l : d.labels())
        g0[l.phi()] = l.storage_modulus_zero_below_noise() ? "noise" : fmt(l.storage_modulus_zero(), 3);
    os << "G'0(phi):";
    for (const auto& [p, g] : g0) os << "  " << fmt(p) << ": " << g;
    os << "\n";
    if (d.dst_size() > 0) {
        std::map<double, std::vector<const pb::DstPoint*>> by_theta;
        for (const auto& x : d.dst()) by_theta[x.theta()].push_back(&x);
        for (const auto& [theta, pts] : by_theta) {
            os << "gamma_DST(theta=" << fmtAngle(theta) << "):";
            for (const auto* x : pts) os << "  " << fmt(x->phi()) << ": " << (x->has_gamma_dst() ? fmt(x->gamma_dst(), 3) : "-");
            os << "\n";
        }
    }
}

// ---------------------------------------------------------------- LoopView

LoopView::LoopView(int width, int height) : m_width(width), m_height(height) {}

void LoopView::add(const pb::LoopSample& s) {
    if (s.cycle() != m_cycle) {
        m_previous = std::move(m_current);
        m_current.clear();
        m_cycle = s.cycle();
    }
    m_current.emplace_back(s.gamma(), s.shear_stress());
    m_last_gamma = s.gamma();
    m_last_stress = s.shear_stress();
    ++m_count;
}

void LoopView::render(std::ostream& os, const std::string& title) const {
    double gmin = 1e300, gmax = -1e300, smin = 1e300, smax = -1e300;
    for (const auto* v : {&m_previous, &m_current})
        for (auto [g, s] : *v) {
            gmin = std::min(gmin, g), gmax = std::max(gmax, g);
            smin = std::min(smin, s), smax = std::max(smax, s);
        }
    os << title << "  cycle " << m_cycle << "  samples " << m_count << "  gamma=" << fmt(m_last_gamma)
       << "  sigma=" << fmt(m_last_stress) << "\n";
    if (m_count == 0) return;
    if (gmax <= gmin) gmax = gmin + 1e-12;
    if (smax <= smin) smax = smin + 1e-12;
    std::vector<std::string> grid(m_height, std::string(m_width, ' '));
    auto put = [&](double g, double s, char c) {
        const int x = std::clamp(static_cast<int>((g - gmin) / (gmax - gmin) * (m_width - 1) + 0.5), 0, m_width - 1);
        const int y = std::clamp(static_cast<int>((smax - s) / (smax - smin) * (m_height - 1) + 0.5), 0, m_height - 1);
        grid[y][x] = c;
    };
    if (smin < 0 && smax > 0)
        for (int x = 0; x < m_width; ++x) put(gmin + (gmax - gmin) * x / (m_width - 1), 0.0, '-');
    for (auto [g, s] : m_previous) put(g, s, '.');
    for (auto [g, s] : m_current) put(g, s, '*');
    put(m_last_gamma, m_last_stress, '@');
    const std::string top = fmt(smax, 3), bottom = fmt(smin, 3);
    const std::size_t lw = std::max(top.size(), bottom.size());
    for (int y = 0; y < m_height; ++y) {
        std::string label = y == 0 ? top : (y == m_height - 1 ? bottom : "");
        os << std::string(lw - label.size(), ' ') << label << " |" << grid[y] << "\n";
    }
    os << std::string(lw, ' ') << " +" << std::string(m_width, '-') << "\n";
    const std::string l = fmt(gmin, 3), r = fmt(gmax, 3);
    os << std::string(lw + 2, ' ') << l << std::string(std::max<int>(1, m_width - l.size() - r.size()), ' ') << r
       << "   (sigma vs gamma; * this cycle, . previous)\n";
}

}  // namespace shearjam::cli
