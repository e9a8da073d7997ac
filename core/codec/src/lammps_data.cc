// LAMMPS data files (atom_style sphere, 2D): the writer and a strict importer. The importer treats
// its input as hostile: every token is checked before use, every count against the lines that
// hold it, and the result against what the engine can run; it throws CodecError naming the line
// and the field.
#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstddef>
#include <initializer_list>
#include <limits>
#include <numbers>
#include <optional>
#include <string_view>
#include <utility>
#include <vector>

#include "codec_common.h"
#include "dem/num.h"

namespace dem {
namespace {

using codec_detail::LammpsFrame;
using codec_detail::lammpsFrame;
using codec_detail::appendText;
using codec_detail::textBuffer;

double massFromDensity(double density, double d, LammpsDensity convention) {
    return convention == LammpsDensity::Disc ? density * (std::numbers::pi * d * d / 4.0)
                                             : density * (std::numbers::pi * d * d * d / 6.0);
}
double densityFromMass(double m, double d, LammpsDensity convention) {
    return convention == LammpsDensity::Disc ? m / (std::numbers::pi * d * d / 4.0)
                                             : m / (std::numbers::pi * d * d * d / 6.0);
}

// ---------- A small, strict tokenizer for LAMMPS data text ----------

struct DataLine {
    std::size_t number = 0;  // 1-based line number, for messages
    std::array<std::string_view, 12> tok{};
    std::size_t count = 0;  // number of tokens; > tok.size() means "too many"
    std::string_view comment;
};

class DataLines {
public:
    explicit DataLines(std::string_view text) : m_text(text) {}
    // Next line (comments split off, tokens split on blanks); false at the end of the text.
    bool next(DataLine& line) {
        if (m_pos >= m_text.size()) return false;
        std::size_t end = m_text.find('\n', m_pos);
        if (end == std::string_view::npos) end = m_text.size();
        std::string_view s = m_text.substr(m_pos, end - m_pos);
        m_pos = end + 1;
        line = DataLine{};
        line.number = ++m_line;
        if (const std::size_t hash = s.find('#'); hash != std::string_view::npos) {
            line.comment = s.substr(hash + 1);
            s = s.substr(0, hash);
        }
        std::size_t k = 0;
        while (k < s.size()) {
            while (k < s.size() && isBlank(s[k])) ++k;
            if (k >= s.size()) break;
            std::size_t e = k;
            while (e < s.size() && !isBlank(s[e])) ++e;
            if (line.count < line.tok.size()) line.tok[line.count] = s.substr(k, e - k);
            ++line.count;
            k = e;
        }
        return true;
    }
    // Pushes back one line (used to hand a section header to the outer loop).
    void unread(std::size_t line_start_pos, std::size_t line_number) {
        m_pos = line_start_pos;
        m_line = line_number;
    }
    std::size_t position() const { return m_pos; }
    std::size_t lineNumber() const { return m_line; }

private:
    static bool isBlank(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\f' || c == '\v'; }
    std::string_view m_text;
    std::size_t m_pos = 0;
    std::size_t m_line = 0;
};

[[noreturn]] void dataFail(std::size_t line, const std::string& what) {
    throw CodecError("LAMMPS data line " + std::to_string(line) + ": " + what);
}

std::string clip(std::string_view s) {
    std::string out(s.substr(0, 40));
    for (char& c : out)
        if (static_cast<unsigned char>(c) < 0x20 || static_cast<unsigned char>(c) >= 0x7f) c = '?';
    if (s.size() > 40) out += "...";
    return out;
}

// Token k, whole, as a T (a leading '+' allowed); else the line fails: "<field> = '<tok>' is not <kind>".
template <class T>
T parseToken(const DataLine& l, std::size_t k, const char* field, const char* kind) {
    std::string_view t = l.tok[k];
    if (!t.empty() && t[0] == '+') t.remove_prefix(1);
    T v = 0;
    const auto res = std::from_chars(t.data(), t.data() + t.size(), v);
    if (res.ec != std::errc() || res.ptr != t.data() + t.size())
        dataFail(l.number, std::string(field) + " = '" + clip(l.tok[k]) + "' is not " + kind);
    return v;
}

double parseReal(const DataLine& l, std::size_t k, const char* field) {
    const double v = parseToken<double>(l, k, field, "a number");
    if (!std::isfinite(v)) dataFail(l.number, std::string(field) + " = '" + clip(l.tok[k]) + "' is not finite");
    return v;
}

int64_t parseInt(const DataLine& l, std::size_t k, const char* field) { return parseToken<int64_t>(l, k, field, "an integer"); }

bool tokensAre(const DataLine& l, std::size_t from, std::initializer_list<std::string_view> words) {
    if (l.count != from + words.size()) return false;
    std::size_t k = from;
    for (std::string_view w : words)
        if (l.tok[k++] != w) return false;
    return true;
}

bool isSectionHeader(const DataLine& l) {
    if (l.count == 0) return false;
    const char c = l.tok[0][0];
    return (c >= 'A' && c <= 'Z') || (c >= 'a' && c <= 'z');
}

// The next non-blank line of the block being read (the header, or a section's body); false at
// the end of the text or at the next section's name, which is pushed back for the outer loop.
bool nextInBlock(DataLines& lines, DataLine& l) {
    while (true) {
        const std::size_t start = lines.position(), start_number = lines.lineNumber();
        if (!lines.next(l)) return false;
        if (l.count == 0) continue;
        if (!isSectionHeader(l)) return true;
        lines.unread(start, start_number);
        return false;
    }
}

// A line of an Atoms or Velocities section: its column count is one the style has (`expected`
// says which), and it is not beyond the `declared` atoms (`read` lines came before it).
void checkBodyLine(const DataLine& l, const char* section, bool columns_ok, const char* expected, std::size_t read,
                   std::size_t declared) {
    if (!columns_ok)
        dataFail(l.number, std::string(section) + " (sphere) line has " + std::to_string(l.count) + " columns, expected " +
                               expected);
    if (read >= declared)
        dataFail(l.number, "more " + std::string(section) + " lines than the " + std::to_string(declared) + " atoms declared");
}

std::string sectionName(const DataLine& l) {
    std::string name;
    for (std::size_t k = 0; k < std::min(l.count, l.tok.size()); ++k) {
        if (k) name += ' ';
        name += l.tok[k];
    }
    return name;
}

// v reduced into [0, L) (for finite v); a no-op for v already there.
double wrapInto(double v, double L) {
    if (v >= 0 && v < L) return v;
    v = std::fmod(v, L);  // exact, in (-L, L)
    if (v < 0) v += L;    // may round up to L
    if (v >= L) v -= L;
    return v;
}

// Smallest area fraction fromLammpsData accepts (see there).
constexpr double kMinImportAreaFraction = 0.01;

struct AtomRecord {
    int64_t id;
    double d, density, x, y;
    std::size_t line;
};
struct VelocityRecord {
    int64_t id;
    double vx, vy, w;
    std::size_t line;
};

}  // namespace

std::string toLammpsData(const WorldState& state, LammpsDensity density, std::string_view comment) {
    const LammpsFrame f = lammpsFrame(state, "toLammpsData");
    const Particles& p = state.particles;
    const uint64_t n = p.size();
    std::string out = textBuffer(n);
    appendText(out, "LAMMPS data file from shearjam: N = ", n, ", gamma = ", f.gamma, ", time = ", state.time,
               ", step = ", state.step,
               density == LammpsDensity::Disc ? ", density = mass/(pi d^2/4) (set density/disc)"
                                              : ", density = mass/(pi d^3/6) (read_data sphere volume)",
               ", lab velocities\n");
    // Comment lines, cut to LAMMPS's header line buffer (codec.h).
    for (std::size_t at = 0; at < comment.size();) {
        std::size_t end = comment.find('\n', at);
        if (end == std::string_view::npos) end = comment.size();
        std::string_view line = comment.substr(at, end - at);
        bool first = true;
        do {
            const std::string_view piece = line.substr(0, kLammpsCommentWidth);
            out += first ? "# " : "#+ ";
            out.append(piece.data(), piece.size());
            out += '\n';
            line.remove_prefix(piece.size());
            first = false;
        } while (!line.empty());
        at = end + 1;
    }
    out += '\n';
    appendText(out, n, " atoms\n2 atom types\n\n0 ", f.L, " xlo xhi\n0 ", f.L, " ylo yhi\n-0.5 0.5 zlo zhi\n", f.xy,
               " 0 0 xy xz yz\n\nAtoms # sphere\n\n");
    // LAMMPS ids start at 1.
    for (std::size_t k : f.order)
        appendText(out, uint64_t{p.id[k]} + 1, ' ', uint64_t(f.type[k]), ' ', p.d[k], ' ',
                   densityFromMass(p.m[k], p.d[k], density), ' ', f.x[k], ' ', f.y[k], " 0\n");
    out += "\nVelocities\n\n";
    for (std::size_t k : f.order)
        appendText(out, uint64_t{p.id[k]} + 1, ' ', f.vx[k], ' ', f.vy[k], " 0 0 0 ", p.w[k], '\n');
    return out;
}

WorldState fromLammpsData(std::string_view text, const ContactParams& contact, const EngineParams& engine,
                          double shear_rate, LammpsDensity density) {
    if (!std::isfinite(shear_rate)) throw CodecError("fromLammpsData: shear_rate = " + num(shear_rate) + " is not finite");
    if (const std::string bad = describe(validate(contact)) + describe(validate(engine)); !bad.empty())
        throw CodecError("fromLammpsData: " + bad);
    DataLines lines(text);
    DataLine l;
    if (!lines.next(l)) throw CodecError("LAMMPS data: the text is empty");  // line 1: title, always skipped

    int64_t n_atoms = -1, n_types = -1;
    bool have_x = false, have_y = false;
    double xlo = 0, xhi = 0, ylo = 0, yhi = 0, xy = 0;
    std::vector<AtomRecord> atoms;
    std::vector<VelocityRecord> vels;
    bool have_atoms = false, have_vels = false;

    // Header: keyword lines up to the first section name.
    while (nextInBlock(lines, l)) {
        if (tokensAre(l, 1, {"atoms"})) {
            n_atoms = parseInt(l, 0, "atoms");
            if (n_atoms < 1 || n_atoms > int64_t{std::numeric_limits<uint32_t>::max()})
                dataFail(l.number, "atoms = " + std::to_string(n_atoms) + ", allowed 1 to 4294967295");
        } else if (tokensAre(l, 1, {"atom", "types"})) {
            n_types = parseInt(l, 0, "atom types");
            if (n_types < 1) dataFail(l.number, "atom types = " + std::to_string(n_types) + ", allowed >= 1");
        } else if (tokensAre(l, 2, {"xlo", "xhi"})) {
            xlo = parseReal(l, 0, "xlo");
            xhi = parseReal(l, 1, "xhi");
            have_x = true;
        } else if (tokensAre(l, 2, {"ylo", "yhi"})) {
            ylo = parseReal(l, 0, "ylo");
            yhi = parseReal(l, 1, "yhi");
            have_y = true;
        } else if (tokensAre(l, 2, {"zlo", "zhi"})) {
            const double zlo = parseReal(l, 0, "zlo"), zhi = parseReal(l, 1, "zhi");
            if (!(zhi > zlo)) dataFail(l.number, "zlo zhi = " + num(zlo) + " " + num(zhi) + ": zhi must exceed zlo");
        } else if (tokensAre(l, 3, {"xy", "xz", "yz"})) {
            xy = parseReal(l, 0, "xy");
            const double xz = parseReal(l, 1, "xz"), yz = parseReal(l, 2, "yz");
            if (xz != 0 || yz != 0)
                dataFail(l.number, "xz = " + num(xz) + ", yz = " + num(yz) + ": a 2D box allows only the xy tilt (0 0)");
        } else if (l.count == 2 && (l.tok[1] == "bonds" || l.tok[1] == "angles" || l.tok[1] == "dihedrals" ||
                                    l.tok[1] == "impropers" || l.tok[1] == "ellipsoids" || l.tok[1] == "lines" ||
                                    l.tok[1] == "triangles" || l.tok[1] == "bodies")) {
            if (parseInt(l, 0, "count") != 0)
                dataFail(l.number, "'" + sectionName(l) + "': atom_style sphere has no " + std::string(l.tok[1]));
        } else if (l.count == 3 && l.tok[2] == "types") {
            parseInt(l, 0, "types");  // bond/angle/... type counts: irrelevant without bonds
        } else if (l.count >= 2 && l.tok[1] == "extra") {
            parseInt(l, 0, "extra");  // "N extra bond per atom" and kin: irrelevant without bonds
        } else {
            dataFail(l.number, "unsupported header line '" + clip(sectionName(l)) + "'");
        }
    }
    if (n_atoms < 0) throw CodecError("LAMMPS data: the header lacks the 'N atoms' line");
    if (!have_x || !have_y) throw CodecError("LAMMPS data: the header lacks 'xlo xhi' or 'ylo yhi'");
    const double L = xhi - xlo;
    if (!(L > 0) || !std::isfinite(L)) throw CodecError("LAMMPS data: xlo xhi = " + num(xlo) + " " + num(xhi) + " gives no box");
    const double Ly = yhi - ylo;
    if (!(std::fabs(Ly - L) <= 1e-9 * L))
        throw CodecError("LAMMPS data: the box is " + num(L) + " x " + num(Ly) +
                         ", shearjam needs a square box (equal within 1e-9 relative)");
    if (!(std::fabs(xy) <= L))
        throw CodecError("LAMMPS data: xy = " + num(xy) + " exceeds the box side " + num(L));

    // Sections. Atoms are bounded by the text, so nothing is reserved from the header's count.
    const std::size_t n_expected = static_cast<std::size_t>(n_atoms);
    while (lines.next(l)) {
        if (l.count == 0) continue;
        if (!isSectionHeader(l)) dataFail(l.number, "data line '" + clip(sectionName(l)) + "' outside any section");
        const std::string name = sectionName(l);
        const std::size_t header_line = l.number;
        enum class Sec { Atoms, Velocities, Skip } sec;
        if (name == "Atoms") {
            if (have_atoms) dataFail(l.number, "a second Atoms section");
            std::string_view style = l.comment;
            while (!style.empty() && (style.front() == ' ' || style.front() == '\t')) style.remove_prefix(1);
            while (!style.empty() && (style.back() == ' ' || style.back() == '\t' || style.back() == '\r'))
                style.remove_suffix(1);
            if (!style.empty() && style != "sphere")
                dataFail(l.number, "Atoms section of style '" + clip(style) + "', only atom_style sphere is read");
            sec = Sec::Atoms;
            have_atoms = true;
        } else if (name == "Velocities") {
            if (have_vels) dataFail(l.number, "a second Velocities section");
            sec = Sec::Velocities;
            have_vels = true;
        } else if (name == "Masses" || name == "Pair Coeffs" || name == "PairIJ Coeffs") {
            sec = Sec::Skip;  // sphere atoms carry their own mass; coefficients are ours to choose
        } else {
            dataFail(l.number, "unsupported section '" + clip(name) + "'");
        }
        while (nextInBlock(lines, l)) {
            if (sec == Sec::Atoms) {
                checkBodyLine(l, "Atoms", l.count == 7 || l.count == 10,
                              "7 (id type diameter density x y z) or 10 (+ image flags)", atoms.size(), n_expected);
                AtomRecord a;
                a.line = l.number;
                a.id = parseInt(l, 0, "atom id");
                if (a.id < 1 || a.id > int64_t{std::numeric_limits<uint32_t>::max()})
                    dataFail(l.number, "atom id = " + std::to_string(a.id) + ", allowed 1 to 4294967295");
                const int64_t type = parseInt(l, 1, "atom type");
                if (type < 1 || (n_types > 0 && type > n_types))
                    dataFail(l.number, "atom type = " + std::to_string(type) + ", allowed 1 to " +
                                           (n_types > 0 ? std::to_string(n_types) : std::string("atom types")));
                a.d = parseReal(l, 2, "diameter");
                if (!(a.d > 0)) dataFail(l.number, "diameter = " + num(a.d) + ", must be > 0 (point particles are not disks)");
                a.density = parseReal(l, 3, "density");
                if (!(a.density > 0)) dataFail(l.number, "density = " + num(a.density) + ", must be > 0");
                a.x = parseReal(l, 4, "x");
                a.y = parseReal(l, 5, "y");
                parseReal(l, 6, "z");  // 2D: z is ignored
                if (l.count == 10)
                    for (std::size_t k = 7; k < 10; ++k) parseInt(l, k, "image flag");
                atoms.push_back(a);
            } else if (sec == Sec::Velocities) {
                checkBodyLine(l, "Velocities", l.count == 7, "7 (id vx vy vz wx wy wz)", vels.size(), n_expected);
                VelocityRecord v;
                v.line = l.number;
                v.id = parseInt(l, 0, "atom id");
                v.vx = parseReal(l, 1, "vx");
                v.vy = parseReal(l, 2, "vy");
                parseReal(l, 3, "vz");
                parseReal(l, 4, "wx");
                parseReal(l, 5, "wy");
                v.w = parseReal(l, 6, "wz");
                vels.push_back(v);
            }
        }
        if (sec == Sec::Atoms && atoms.size() != n_expected)
            dataFail(header_line, "the Atoms section has " + std::to_string(atoms.size()) + " lines, the header declares " +
                                      std::to_string(n_expected) + " atoms");
        if (sec == Sec::Velocities && vels.size() != n_expected)
            dataFail(header_line, "the Velocities section has " + std::to_string(vels.size()) +
                                      " lines, the header declares " + std::to_string(n_expected) + " atoms");
    }
    if (!have_atoms) throw CodecError("LAMMPS data: no Atoms section");

    // Our ids are 0..N-1 in the order of the file's ids (for a file with ids 1..N: id - 1).
    std::sort(atoms.begin(), atoms.end(), [](const AtomRecord& a, const AtomRecord& b) { return a.id < b.id; });
    for (std::size_t k = 1; k < atoms.size(); ++k)
        if (atoms[k].id == atoms[k - 1].id)
            dataFail(atoms[k].line, "atom id " + std::to_string(atoms[k].id) + " also appears on line " +
                                        std::to_string(atoms[k - 1].line));
    std::vector<const VelocityRecord*> vel_of(atoms.size(), nullptr);
    for (const VelocityRecord& v : vels) {
        const auto it = std::lower_bound(atoms.begin(), atoms.end(), v.id,
                                         [](const AtomRecord& a, int64_t id) { return a.id < id; });
        if (it == atoms.end() || it->id != v.id)
            dataFail(v.line, "Velocities name atom id " + std::to_string(v.id) + ", which is not in the Atoms section");
        const std::size_t k = static_cast<std::size_t>(it - atoms.begin());
        if (vel_of[k] != nullptr)
            dataFail(v.line, "atom id " + std::to_string(v.id) + " has velocities on line " +
                                 std::to_string(vel_of[k]->line) + " too");
        vel_of[k] = &v;
    }

    // The engine's cell grid has (L / (d_max + skin))^2 cells (core/src/world.cc): a huge box
    // around a few disks overflows its int cell count or exhausts memory at the first step
    // (tests/fuzz/regressions/lammps/huge_box). shearjam runs dense packings: a gas is refused.
    {
        double area = 0;
        for (const AtomRecord& a : atoms) area += std::numbers::pi * a.d * a.d / 4.0;
        const double phi = area / (L * L);
        if (!(phi >= kMinImportAreaFraction))
            throw CodecError("LAMMPS data: area fraction sum(pi d^2/4) / L^2 = " + num(phi) + " for the box side " +
                             num(L) + ", allowed >= " + num(kMinImportAreaFraction) +
                             " (a dense packing; is the file in units of the disk diameter?)");
    }

    const double gamma = xy / L;  // triclinic tilt = Lees–Edwards shift (MODEL.md §5)
    Particles p;
    p.resize(atoms.size());
    for (std::size_t k = 0; k < atoms.size(); ++k) {
        const AtomRecord& a = atoms[k];
        p.id[k] = static_cast<uint32_t>(k);
        p.d[k] = a.d;
        p.m[k] = massFromDensity(a.density, a.d, density);
        if (!(std::isfinite(p.m[k]) && p.m[k] > 0))
            dataFail(a.line, "mass = density x area = " + num(p.m[k]) + " is not a positive finite number");
        double x = a.x - xlo, y = a.y - ylo;
        double vx = 0, vy = 0, w = 0;
        if (vel_of[k] != nullptr) {
            vx = vel_of[k]->vx;
            vy = vel_of[k]->vy;
            w = vel_of[k]->w;
        }
        // Peculiar velocity: laboratory velocity less the streaming term at this y (MODEL.md §3).
        p.cx[k] = vx - shear_rate * y;
        p.cy[k] = vy;
        p.w[k] = w;
        // Into the square primary cell [0, L)^2 through the Lees–Edwards images.
        const double kimg = std::floor(y / L);
        y -= kimg * L;
        x -= kimg * gamma * L;
        x -= std::floor(x / L) * L;
        if (y >= L) y -= L;
        if (x >= L) x -= L;
        // Far outside the box (LAMMPS allows any coordinate in a periodic dimension) the
        // subtractions above round to a value outside [0, L) (tests/fuzz/regressions/lammps/
        // far_outside_box); fmod is exact.
        y = wrapInto(y, L);
        x = wrapInto(x, L);
        p.x[k] = x;
        p.y[k] = y;
        if (!std::isfinite(p.cx[k]) || !std::isfinite(x) || !std::isfinite(y))
            dataFail(a.line, "position or velocity is not finite after the conversion");
    }

    // The engine's own checks (box larger than two cutoffs, positions near the box, ...) speak
    // for the file here: the caller asked to import it, so its problems are the file's.
    std::optional<World> built;
    try {
        built.emplace(contact, engine, std::move(p), L);
    } catch (const std::invalid_argument& e) {
        throw CodecError(std::string("LAMMPS data: ") + e.what());
    }
    World& world = *built;
    Oscillation shear;
    shear.base = gamma;  // a static strain: the file says where the images are, not how they move
    world.setShear(shear);
    return world.state();
}

}  // namespace dem
