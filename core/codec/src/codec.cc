// Encodings of simulation states: the native binary blob (layout in docs/STATE_FORMAT.md) and the
// LAMMPS data/dump text. Every decoder treats its input as hostile: it checks each length before
// reading, each count against the bytes that hold it, and each value against what the engine can
// run, and throws CodecError naming the field. It never reads outside the input.
#include "dem/codec.h"

#include <algorithm>
#include <array>
#include <bit>
#include <charconv>
#include <cmath>
#include <cstring>
#include <limits>
#include <numbers>
#include <numeric>
#include <optional>
#include <cstddef>
#include <tuple>
#include <utility>
#include <vector>

namespace dem {
namespace {

// ======================================================================================
// Native binary format
// ======================================================================================

// Layout version 1 (docs/STATE_FORMAT.md):
//   header  : magic[8] "SJAMSTAT", u32 format version, u32 kind, u64 payload length
//   payload : sections, each u8[4] tag, u64 body length, body
//   trailer : u64 FNV-1a 64 of header + payload
// All integers little-endian; doubles as the little-endian bytes of their IEEE-754 bit pattern.
constexpr char kMagic[8] = {'S', 'J', 'A', 'M', 'S', 'T', 'A', 'T'};
constexpr uint32_t kFormatVersion = 1;
constexpr std::size_t kHeaderBytes = 24;
constexpr std::size_t kTrailerBytes = 8;
constexpr std::size_t kSectionHeadBytes = 12;

enum class BlobKind : uint32_t { State = 1, PreparationCheckpoint = 2, OscillationCheckpoint = 3 };

const char* kindName(uint32_t kind) {
    switch (kind) {
        case 1: return "world state";
        case 2: return "preparation checkpoint";
        case 3: return "oscillation checkpoint";
        default: return nullptr;
    }
}

// The codec writes every field of these structs by hand; a field added to one of them without a
// matching change here (and a format version bump) would be silently dropped from checkpoints.
static_assert(sizeof(ContactParams) == 5 * 8, "ContactParams changed: update codec.cc and STATE_FORMAT.md");
static_assert(sizeof(EngineParams) == 4 * 8 && offsetof(EngineParams, implicit_spin_damping) == 3 * 8 + 4,
              "EngineParams changed: update codec.cc and STATE_FORMAT.md");
static_assert(sizeof(Oscillation) == 5 * 8, "Oscillation changed: update codec.cc and STATE_FORMAT.md");
static_assert(sizeof(NeighborPair) == 24, "NeighborPair changed: update codec.cc and STATE_FORMAT.md");
static_assert(sizeof(Measurements) == 21 * 8, "Measurements changed: update codec.cc and STATE_FORMAT.md");
static_assert(sizeof(CycleModuli) == 8 * 8, "CycleModuli changed: update codec.cc and STATE_FORMAT.md");
static_assert(sizeof(Particles) == 8 * sizeof(std::vector<double>), "Particles changed: update codec.cc");
static_assert(sizeof(WorldState) == sizeof(ContactParams) + sizeof(EngineParams) + 3 * 8 + sizeof(Oscillation) +
                                        sizeof(Particles) + 3 * sizeof(std::vector<double>) + 8,
              "WorldState changed: update codec.cc and STATE_FORMAT.md");
static_assert(sizeof(PreparationCheckpoint) == sizeof(WorldState) + 6 * 8,
              "PreparationCheckpoint changed: update codec.cc and STATE_FORMAT.md");
// OscillationResult::quality is not stored: it follows from the cycles (assessQuality), with the
// drift tolerance of the job's spec.
static_assert(sizeof(OscillationResult) ==
                  3 * 8 + sizeof(Measurements) + sizeof(std::vector<double>) + 2 * 8 + sizeof(ModulusQuality),
              "OscillationResult changed: update codec.cc and STATE_FORMAT.md");
static_assert(sizeof(OscillationCheckpoint) ==
                  sizeof(WorldState) + (5 + OscillationCheckpoint::kNoiseSums) * 8 + sizeof(OscillationResult),
              "OscillationCheckpoint changed: update codec.cc and STATE_FORMAT.md");

uint64_t fnv1a64(std::string_view bytes) {
    uint64_t h = 0xcbf29ce484222325ull;
    for (unsigned char c : bytes) {
        h ^= c;
        h *= 0x100000001b3ull;
    }
    return h;
}

std::string hex64(uint64_t v) {
    char buf[19] = "0x";
    for (int k = 0; k < 16; ++k) buf[2 + k] = "0123456789abcdef"[(v >> (60 - 4 * k)) & 0xf];
    buf[18] = '\0';
    return buf;
}

std::string num(double v) {
    char buf[64];
    auto res = std::to_chars(buf, buf + sizeof buf, v);
    return std::string(buf, res.ptr);
}

std::string printableTag(std::string_view tag) {
    std::string out;
    for (unsigned char c : tag) {
        if (c >= 0x20 && c < 0x7f) {
            out += static_cast<char>(c);
        } else {
            char buf[5];
            std::snprintf(buf, sizeof buf, "\\x%02x", c);
            out += buf;
        }
    }
    return out;
}

class Writer {
public:
    void u8(uint8_t v) { m_out.push_back(static_cast<char>(v)); }
    void u32(uint32_t v) {
        for (int b = 0; b < 4; ++b) m_out.push_back(static_cast<char>((v >> (8 * b)) & 0xffu));
    }
    void u64(uint64_t v) {
        for (int b = 0; b < 8; ++b) m_out.push_back(static_cast<char>((v >> (8 * b)) & 0xffu));
    }
    void i32(int32_t v) { u32(static_cast<uint32_t>(v)); }
    void f64(double v) { u64(std::bit_cast<uint64_t>(v)); }
    void raw(const char* p, std::size_t n) { m_out.append(p, n); }
    void reserve(std::size_t n) { m_out.reserve(n); }

    // Opens a section; returns where its length field sits, for endSection.
    std::size_t beginSection(const char (&tag)[5]) {
        raw(tag, 4);
        const std::size_t at = m_out.size();
        u64(0);
        return at;
    }
    void endSection(std::size_t at) { patch64(at, m_out.size() - at - 8); }
    void patch64(std::size_t at, uint64_t v) {
        for (int b = 0; b < 8; ++b) m_out[at + b] = static_cast<char>((v >> (8 * b)) & 0xffu);
    }
    std::size_t size() const { return m_out.size(); }
    std::string& bytes() { return m_out; }

private:
    std::string m_out;
};

// Bounds-checked little-endian reader over a slice of the input. `base` is the slice's offset in
// the whole blob so that messages give absolute byte positions.
class Reader {
public:
    Reader(std::string_view in, std::size_t base, std::string where)
        : m_in(in), m_base(base), m_where(std::move(where)) {}

    std::size_t remaining() const { return m_in.size() - m_pos; }
    std::size_t offset() const { return m_base + m_pos; }
    const std::string& where() const { return m_where; }

    [[noreturn]] void fail(const std::string& what) const { throw CodecError(m_where + ": " + what); }

    void need(std::size_t n, const char* field) const {
        if (remaining() < n)
            fail("truncated: " + std::string(field) + " needs " + std::to_string(n) + " bytes at byte " +
                 std::to_string(offset()) + ", only " + std::to_string(remaining()) + " left");
    }
    uint8_t u8(const char* field) {
        need(1, field);
        return static_cast<uint8_t>(m_in[m_pos++]);
    }
    uint32_t u32(const char* field) {
        need(4, field);
        return u32At();
    }
    uint64_t u64(const char* field) {
        need(8, field);
        return u64At();
    }
    int32_t i32(const char* field) { return static_cast<int32_t>(u32(field)); }
    double f64(const char* field) { return std::bit_cast<double>(u64(field)); }
    std::string_view raw(std::size_t n, const char* field) {
        need(n, field);
        std::string_view v = m_in.substr(m_pos, n);
        m_pos += n;
        return v;
    }
    // Unchecked variants for arrays whose total size was checked with need().
    uint32_t u32At() {
        uint32_t v = 0;
        for (int b = 0; b < 4; ++b) v |= static_cast<uint32_t>(static_cast<unsigned char>(m_in[m_pos + b])) << (8 * b);
        m_pos += 4;
        return v;
    }
    uint64_t u64At() {
        uint64_t v = 0;
        for (int b = 0; b < 8; ++b) v |= static_cast<uint64_t>(static_cast<unsigned char>(m_in[m_pos + b])) << (8 * b);
        m_pos += 8;
        return v;
    }
    double f64At() { return std::bit_cast<double>(u64At()); }

    // Opens the next section, which must carry `tag`; the returned reader covers its body only.
    Reader section(const char (&tag)[5]) {
        if (remaining() < kSectionHeadBytes)
            fail(std::string("truncated: expected section ") + tag + " at byte " + std::to_string(offset()) + ", only " +
                 std::to_string(remaining()) + " bytes left");
        const std::string_view found = raw(4, "section tag");
        if (found != std::string_view(tag, 4))
            fail(std::string("expected section ") + tag + " at byte " + std::to_string(offset() - 4) + ", found '" +
                 printableTag(found) + "'");
        const uint64_t len = u64At();
        if (len > remaining())
            fail(std::string("section ") + tag + " declares " + std::to_string(len) + " bytes but only " +
                 std::to_string(remaining()) + " remain");
        Reader body(m_in.substr(m_pos, len), offset(), m_where + ": section " + tag);
        m_pos += len;
        return body;
    }
    void expectLength(std::size_t n) const {
        if (m_in.size() != n)
            fail("length " + std::to_string(m_in.size()) + " bytes, this version's layout has " + std::to_string(n));
    }
    void expectEnd() const {
        if (remaining() != 0) fail(std::to_string(remaining()) + " unexpected bytes at byte " + std::to_string(offset()));
    }

private:
    std::string_view m_in;
    std::size_t m_pos = 0;
    std::size_t m_base = 0;
    std::string m_where;
};

// ---------- Validation, shared by encoder and decoder ----------

void requireFinite(const std::string& who, const char* field, double v) {
    if (!std::isfinite(v)) throw CodecError(who + ": " + field + " = " + num(v) + " is not finite");
}

// What a state may hold is the engine's rule, dem::validate(WorldState) (core/src/world.cc): the
// codec adds only the format's own checks (framing, section lengths, counts, in openBlob and
// readWorld). So every state the codec writes or reads back is one a World accepts, and a World
// refusing a decoded state is a bug (tests/fuzz/fuzz_state.cc checks it).
void validateState(const WorldState& s, const std::string& who) {
    if (const std::vector<FieldError> errors = validate(s); !errors.empty())
        throw CodecError(who + ": invalid simulation state: " + describe(errors));
}

void validateMeasurements(const Measurements& m, const std::string& who) {
    const std::pair<const char*, double> fields[] = {
        {"sigma.xx", m.sigma.xx}, {"sigma.xy", m.sigma.xy}, {"sigma.yx", m.sigma.yx}, {"sigma.yy", m.sigma.yy},
        {"shear_stress", m.shear_stress}, {"pressure", m.pressure}, {"sigma1", m.sigma1}, {"sigma2", m.sigma2},
        {"tau", m.tau}, {"stress_anisotropy", m.stress_anisotropy}, {"fabric_xx", m.fabric_xx},
        {"fabric_xy", m.fabric_xy}, {"fabric_yy", m.fabric_yy}, {"fabric_anisotropy", m.fabric_anisotropy},
        {"kinetic_temperature", m.kinetic_temperature}, {"z", m.z}, {"z_nonrattler", m.z_nonrattler},
        {"elastic_energy", m.elastic_energy}, {"max_overlap_fraction", m.max_overlap_fraction}};
    for (const auto& [name, v] : fields) requireFinite(who, (std::string("after_switch.") + name).c_str(), v);
}

void validateOscillation(const OscillationCheckpoint& c, const std::string& who) {
    requireFinite(who, "acc_cos", c.acc_cos);
    requireFinite(who, "acc_sin", c.acc_sin);
    requireFinite(who, "sigma_prev", c.sigma_prev);
    for (double v : c.noise_sums) requireFinite(who, "noise_sums", v);
    const OscillationResult& r = c.partial;
    requireFinite(who, "partial.storage_modulus", r.storage_modulus);
    requireFinite(who, "partial.loss_modulus", r.loss_modulus);
    requireFinite(who, "partial.viscosity", r.viscosity);
    requireFinite(who, "partial.dt", r.dt);
    validateMeasurements(r.after_switch, who + ": partial");
    for (std::size_t k = 0; k < r.cycles.size(); ++k) {
        const CycleModuli& m = r.cycles[k];
        const std::string at = who + ": partial.cycles[" + std::to_string(k) + "]";
        requireFinite(at, "gamma0", m.gamma0);
        requireFinite(at, "storage_modulus", m.storage_modulus);
        requireFinite(at, "loss_modulus", m.loss_modulus);
        requireFinite(at, "viscosity", m.viscosity);
        requireFinite(at, "noise", m.noise);
        requireFinite(at, "pressure_mean", m.pressure_mean);
        requireFinite(at, "pressure_spread", m.pressure_spread);
    }
}

// ---------- Sections ----------

void writeWorld(Writer& w, const WorldState& s) {
    std::size_t at = w.beginSection("CNTC");
    w.f64(s.contact.kn);
    w.f64(s.contact.kt);
    w.f64(s.contact.zeta_n);
    w.f64(s.contact.zeta_t);
    w.f64(s.contact.mu);
    w.endSection(at);

    at = w.beginSection("ENGN");
    w.f64(s.engine.dt);
    w.f64(s.engine.skin);
    w.f64(s.engine.max_overlap_fraction);
    w.i32(s.engine.threads);
    w.u8(s.engine.implicit_spin_damping ? 1 : 0);  // appended to the section; absent: 0 (older blobs)
    w.endSection(at);

    at = w.beginSection("CLCK");
    w.f64(s.L);
    w.f64(s.time);
    w.u64(s.step);
    w.f64(s.shear.gamma0);
    w.f64(s.shear.omega);
    w.f64(s.shear.theta);
    w.f64(s.shear.t_origin);
    w.f64(s.shear.base);
    w.endSection(at);

    const Particles& p = s.particles;
    const std::size_t n = p.id.size();
    at = w.beginSection("PART");
    w.u64(n);
    for (uint32_t id : p.id) w.u32(id);
    for (const auto* v : {&p.x, &p.y, &p.cx, &p.cy, &p.w, &p.d, &p.m})
        for (double x : *v) w.f64(x);
    w.endSection(at);

    at = w.beginSection("REFP");
    w.f64(s.strain_ref);
    w.u64(s.x_ref.size());
    for (double x : s.x_ref) w.f64(x);
    for (double y : s.y_ref) w.f64(y);
    w.endSection(at);

    at = w.beginSection("PAIR");
    w.u64(s.pairs.size());
    for (const NeighborPair& q : s.pairs) {
        w.u32(q.i);
        w.u32(q.j);
        w.i32(q.kx);
        w.i32(q.ky);
        w.f64(q.ut);
    }
    w.endSection(at);
}

// Reads `count` from the front of a section whose remaining body is exactly count * stride bytes.
uint64_t readCount(Reader& r, std::size_t stride, const char* what) {
    const uint64_t count = r.u64(what);
    if (r.remaining() % stride != 0 || r.remaining() / stride != count)
        r.fail(std::string(what) + " = " + std::to_string(count) + " needs " +
               (count > std::numeric_limits<uint64_t>::max() / stride ? std::string("more than 2^64")
                                                                      : std::to_string(count * stride)) +
               " bytes after it, the section holds " + std::to_string(r.remaining()));
    return count;
}

WorldState readWorld(Reader& payload) {
    WorldState s;
    {
        Reader r = payload.section("CNTC");
        r.expectLength(5 * 8);
        s.contact.kn = r.f64At();
        s.contact.kt = r.f64At();
        s.contact.zeta_n = r.f64At();
        s.contact.zeta_t = r.f64At();
        s.contact.mu = r.f64At();
    }
    {
        Reader r = payload.section("ENGN");
        // 28 bytes: blobs written before the spin-damping flag existed, which all used the
        // explicit spin kick; 29 bytes: the flag follows.
        const bool has_flag = r.remaining() == 3 * 8 + 4 + 1;
        r.expectLength(has_flag ? 3 * 8 + 4 + 1 : 3 * 8 + 4);
        s.engine.dt = r.f64At();
        s.engine.skin = r.f64At();
        s.engine.max_overlap_fraction = r.f64At();
        s.engine.threads = static_cast<int32_t>(r.u32At());
        s.engine.implicit_spin_damping = false;
        if (has_flag) {
            const uint8_t flag = r.u8("engine.implicit_spin_damping");
            if (flag > 1) throw CodecError("engine.implicit_spin_damping = " + std::to_string(flag) + ", allowed 0 or 1");
            s.engine.implicit_spin_damping = flag == 1;
        }
    }
    {
        Reader r = payload.section("CLCK");
        r.expectLength(8 * 8);
        s.L = r.f64At();
        s.time = r.f64At();
        s.step = r.u64At();
        s.shear.gamma0 = r.f64At();
        s.shear.omega = r.f64At();
        s.shear.theta = r.f64At();
        s.shear.t_origin = r.f64At();
        s.shear.base = r.f64At();
    }
    {
        Reader r = payload.section("PART");
        const uint64_t n = readCount(r, 4 + 7 * 8, "particle count");
        if (n > std::numeric_limits<uint32_t>::max())
            r.fail("particle count " + std::to_string(n) + " exceeds 2^32 - 1");
        Particles& p = s.particles;
        p.resize(n);
        for (uint64_t k = 0; k < n; ++k) p.id[k] = r.u32At();
        for (auto* v : {&p.x, &p.y, &p.cx, &p.cy, &p.w, &p.d, &p.m})
            for (uint64_t k = 0; k < n; ++k) (*v)[k] = r.f64At();
        r.expectEnd();
    }
    {
        Reader r = payload.section("REFP");
        s.strain_ref = r.f64("strain_ref");
        const uint64_t n = readCount(r, 2 * 8, "reference position count");
        s.x_ref.resize(n);
        s.y_ref.resize(n);
        for (uint64_t k = 0; k < n; ++k) s.x_ref[k] = r.f64At();
        for (uint64_t k = 0; k < n; ++k) s.y_ref[k] = r.f64At();
        r.expectEnd();
    }
    {
        Reader r = payload.section("PAIR");
        const uint64_t n = readCount(r, 24, "pair count");
        s.pairs.resize(n);
        for (NeighborPair& q : s.pairs) {
            q.i = r.u32At();
            q.j = r.u32At();
            q.kx = static_cast<int32_t>(r.u32At());
            q.ky = static_cast<int32_t>(r.u32At());
            q.ut = r.f64At();
        }
        r.expectEnd();
    }
    return s;
}

void writeMeasurements(Writer& w, const Measurements& m) {
    for (double v : {m.sigma.xx, m.sigma.xy, m.sigma.yx, m.sigma.yy, m.shear_stress, m.pressure, m.sigma1, m.sigma2,
                     m.tau, m.stress_anisotropy, m.fabric_xx, m.fabric_xy, m.fabric_yy, m.fabric_anisotropy,
                     m.kinetic_temperature})
        w.f64(v);
    w.u64(m.contacts);
    w.f64(m.z);
    w.u64(m.rattlers);
    w.f64(m.z_nonrattler);
    w.f64(m.elastic_energy);
    w.f64(m.max_overlap_fraction);
}
constexpr std::size_t kMeasurementBytes = 21 * 8;

Measurements readMeasurements(Reader& r) {
    Measurements m;
    for (double* v : {&m.sigma.xx, &m.sigma.xy, &m.sigma.yx, &m.sigma.yy, &m.shear_stress, &m.pressure, &m.sigma1,
                      &m.sigma2, &m.tau, &m.stress_anisotropy, &m.fabric_xx, &m.fabric_xy, &m.fabric_yy,
                      &m.fabric_anisotropy, &m.kinetic_temperature})
        *v = r.f64At();
    m.contacts = static_cast<std::size_t>(r.u64At());
    m.z = r.f64At();
    m.rattlers = static_cast<std::size_t>(r.u64At());
    m.z_nonrattler = r.f64At();
    m.elastic_energy = r.f64At();
    m.max_overlap_fraction = r.f64At();
    return m;
}

// ---------- Blob framing ----------

class BlobWriter {
public:
    BlobWriter(BlobKind kind, std::size_t size_hint) {
        m_w.reserve(size_hint);
        m_w.raw(kMagic, 8);
        m_w.u32(kFormatVersion);
        m_w.u32(static_cast<uint32_t>(kind));
        m_w.u64(0);  // payload length, patched by finish()
    }
    Writer& payload() { return m_w; }
    std::string finish() {
        m_w.patch64(16, m_w.size() - kHeaderBytes);
        const uint64_t sum = fnv1a64(m_w.bytes());
        m_w.u64(sum);
        return std::move(m_w.bytes());
    }

private:
    Writer m_w;
};

std::size_t worldSizeHint(const WorldState& s) {
    return 512 + s.particles.id.size() * 60 + s.x_ref.size() * 16 + s.pairs.size() * 24;
}

// Checks the frame (magic, version, kind, lengths, checksum) and returns a reader over the payload.
Reader openBlob(std::string_view bytes, BlobKind expected, const std::string& who) {
    const auto fail = [&](const std::string& what) -> void { throw CodecError(who + ": " + what); };
    if (bytes.size() < kHeaderBytes + kTrailerBytes)
        fail("truncated: " + std::to_string(bytes.size()) + " bytes, a state blob has at least " +
             std::to_string(kHeaderBytes + kTrailerBytes) + " (24-byte header and 8-byte checksum)");
    if (std::memcmp(bytes.data(), kMagic, 8) != 0)
        fail("bad magic '" + printableTag(bytes.substr(0, 8)) + "': not a shearjam state (expected 'SJAMSTAT')");
    Reader head(bytes.substr(0, kHeaderBytes), 0, who);
    head.raw(8, "magic");
    const uint32_t version = head.u32At();
    if (version != kFormatVersion)
        fail("unsupported format version " + std::to_string(version) + " (this build reads version " +
             std::to_string(kFormatVersion) + ")");
    const uint32_t kind = head.u32At();
    const char* name = kindName(kind);
    if (name == nullptr) fail("unknown blob kind " + std::to_string(kind) + " (known: 1, 2, 3)");
    if (kind != static_cast<uint32_t>(expected))
        fail(std::string("the blob holds a ") + name + ", expected a " + kindName(static_cast<uint32_t>(expected)));
    const uint64_t payload_len = head.u64At();
    const std::size_t present = bytes.size() - kHeaderBytes - kTrailerBytes;
    if (payload_len > present)
        fail("truncated: the header declares " + std::to_string(payload_len) + " payload bytes, only " +
             std::to_string(present) + " are present before the checksum");
    if (payload_len < present)
        fail(std::to_string(present - payload_len) + " unexpected bytes after the declared " +
             std::to_string(payload_len) + "-byte payload");
    Reader trailer(bytes.substr(kHeaderBytes + payload_len), kHeaderBytes + payload_len, who);
    const uint64_t stored = trailer.u64("checksum");
    const uint64_t computed = fnv1a64(bytes.substr(0, kHeaderBytes + payload_len));
    if (stored != computed)
        fail("checksum mismatch (stored " + hex64(stored) + ", computed " + hex64(computed) +
             "): the blob is corrupted or truncated");
    return Reader(bytes.substr(kHeaderBytes, payload_len), kHeaderBytes, who);
}

// ======================================================================================
// LAMMPS text
// ======================================================================================

void appendNumber(std::string& out, double v) {
    char buf[64];
    // Shortest representation that parses back to the same double (std::to_chars guarantee).
    auto res = std::to_chars(buf, buf + sizeof buf, v);
    out.append(buf, res.ptr);
}
void appendNumber(std::string& out, uint64_t v) {
    char buf[32];
    auto res = std::to_chars(buf, buf + sizeof buf, v);
    out.append(buf, res.ptr);
}

double massFromDensity(double density, double d, LammpsDensity convention) {
    return convention == LammpsDensity::Disc ? density * (std::numbers::pi * d * d / 4.0)
                                             : density * (std::numbers::pi * d * d * d / 6.0);
}
double densityFromMass(double m, double d, LammpsDensity convention) {
    return convention == LammpsDensity::Disc ? m / (std::numbers::pi * d * d / 4.0)
                                             : m / (std::numbers::pi * d * d * d / 6.0);
}

// The LAMMPS view of our Lees–Edwards box at strain gamma: a triclinic cell with tilt
// xy = gamma L reduced into [-L/2, L/2) (the same lattice of images, docs/MODEL.md §5).
struct LammpsFrame {
    std::vector<std::size_t> order;  // storage indices sorted by id
    std::vector<double> x, y;        // positions inside the triclinic cell, by storage index
    std::vector<double> vx, vy;      // laboratory velocities, by storage index
    std::vector<int> type;           // 1 large, 2 small
    double L = 0, xy = 0, gamma = 0, rate = 0;
};

LammpsFrame lammpsFrame(const WorldState& s, const std::string& who) {
    validateState(s, who);
    LammpsFrame f;
    const Particles& p = s.particles;
    const std::size_t n = p.size();
    f.L = s.L;
    f.gamma = s.shear.strain(s.time);
    // Stored velocities are the half-step c^{n-1/2} (docs/MODEL.md §4), so their streaming part
    // uses the rate at the same time level.
    f.rate = s.shear.rate(s.time - 0.5 * s.engine.dt);
    const double L = s.L;
    const double gw = f.gamma - std::floor(f.gamma + 0.5);
    f.xy = gw * L;
    if (f.xy >= 0.5 * L) f.xy -= L;  // guards the rounding of gw * L
    f.order.resize(n);
    std::iota(f.order.begin(), f.order.end(), std::size_t{0});
    std::sort(f.order.begin(), f.order.end(), [&](std::size_t a, std::size_t b) { return p.id[a] < p.id[b]; });
    f.x.resize(n);
    f.y.resize(n);
    f.vx.resize(n);
    f.vy.resize(n);
    f.type.resize(n);
    double dmin = std::numeric_limits<double>::infinity(), dmax = 0;
    for (double d : p.d) {
        dmin = std::min(dmin, d);
        dmax = std::max(dmax, d);
    }
    const double dsplit = 0.5 * (dmin + dmax);
    for (std::size_t k = 0; k < n; ++k) {
        // Lees–Edwards wrap in y: the image at y + L is shifted by gamma L in x (MODEL.md §5).
        double kimg = std::floor(p.y[k] / L);
        double y = p.y[k] - kimg * L;
        if (y >= L) {
            y -= L;
            kimg += 1;
        } else if (y < 0) {
            y += L;
            kimg -= 1;
        }
        double x = p.x[k] - kimg * f.gamma * L;
        // Into the triclinic cell: xy y / L <= x < L + xy y / L.
        const double left = f.xy * y / L;
        x -= std::floor((x - left) / L) * L;
        if (x >= left + L) x -= L;
        if (x < left) x += L;
        f.x[k] = x;
        f.y[k] = y;
        f.vx[k] = p.cx[k] + f.rate * y;  // laboratory velocity (MODEL.md §3)
        f.vy[k] = p.cy[k];
        f.type[k] = (dmin == dmax || p.d[k] > dsplit) ? 1 : 2;
    }
    return f;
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

double parseReal(const DataLine& l, std::size_t k, const char* field) {
    std::string_view t = l.tok[k];
    if (!t.empty() && t[0] == '+') t.remove_prefix(1);
    double v = 0;
    const auto res = std::from_chars(t.data(), t.data() + t.size(), v);
    if (res.ec != std::errc() || res.ptr != t.data() + t.size())
        dataFail(l.number, std::string(field) + " = '" + clip(l.tok[k]) + "' is not a number");
    if (!std::isfinite(v)) dataFail(l.number, std::string(field) + " = '" + clip(l.tok[k]) + "' is not finite");
    return v;
}

int64_t parseInt(const DataLine& l, std::size_t k, const char* field) {
    std::string_view t = l.tok[k];
    if (!t.empty() && t[0] == '+') t.remove_prefix(1);
    int64_t v = 0;
    const auto res = std::from_chars(t.data(), t.data() + t.size(), v);
    if (res.ec != std::errc() || res.ptr != t.data() + t.size())
        dataFail(l.number, std::string(field) + " = '" + clip(l.tok[k]) + "' is not an integer");
    return v;
}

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

// ======================================================================================
// Public API
// ======================================================================================

std::string encodeState(const WorldState& state) {
    validateState(state, "encodeState");
    BlobWriter b(BlobKind::State, worldSizeHint(state));
    writeWorld(b.payload(), state);
    return b.finish();
}

WorldState decodeState(std::string_view bytes) {
    const std::string who = "decodeState";
    Reader payload = openBlob(bytes, BlobKind::State, who);
    WorldState s = readWorld(payload);
    payload.expectEnd();
    validateState(s, who);
    return s;
}

std::string encodeCheckpoint(const PreparationCheckpoint& c) {
    validateState(c.world, "encodeCheckpoint(preparation)");
    BlobWriter b(BlobKind::PreparationCheckpoint, worldSizeHint(c.world));
    Writer& w = b.payload();
    writeWorld(w, c.world);
    const std::size_t at = w.beginSection("PREP");
    w.u64(c.increments_done);
    w.u64(c.targets_emitted);
    w.u64(c.relax_steps_done);
    w.u8(c.relaxed ? 1 : 0);
    w.endSection(at);
    const std::size_t rl = w.beginSection("RLAX");  // since engine 0.2.0; absent before
    w.u64(c.relax_steps_total);
    w.u64(c.relax_steps_max);
    w.endSection(rl);
    return b.finish();
}

PreparationCheckpoint decodePreparationCheckpoint(std::string_view bytes) {
    const std::string who = "decodePreparationCheckpoint";
    Reader payload = openBlob(bytes, BlobKind::PreparationCheckpoint, who);
    PreparationCheckpoint c;
    c.world = readWorld(payload);
    {
        Reader r = payload.section("PREP");
        r.expectLength(3 * 8 + 1);
        c.increments_done = static_cast<std::size_t>(r.u64At());
        c.targets_emitted = static_cast<std::size_t>(r.u64At());
        c.relax_steps_done = r.u64At();
        const uint8_t relaxed = r.u8("relaxed");
        if (relaxed > 1) r.fail("relaxed = " + std::to_string(relaxed) + ", allowed 0 or 1");
        c.relaxed = relaxed == 1;
    }
    if (payload.remaining() > 0) {  // checkpoints written before engine 0.2.0 end after PREP
        Reader r = payload.section("RLAX");
        r.expectLength(2 * 8);
        c.relax_steps_total = r.u64At();
        c.relax_steps_max = r.u64At();
    }
    payload.expectEnd();
    validateState(c.world, who);
    return c;
}

std::string encodeCheckpoint(const OscillationCheckpoint& c) {
    const std::string who = "encodeCheckpoint(oscillation)";
    validateState(c.world, who);
    validateOscillation(c, who);
    BlobWriter b(BlobKind::OscillationCheckpoint, worldSizeHint(c.world) + c.partial.cycles.size() * 61);
    Writer& w = b.payload();
    writeWorld(w, c.world);
    std::size_t at = w.beginSection("OSCL");
    w.u64(c.step_in_run);
    w.f64(c.acc_cos);
    w.f64(c.acc_sin);
    w.f64(c.sigma_prev);
    w.u64(c.next_seq);
    for (double v : c.noise_sums) w.f64(v);
    w.endSection(at);

    const OscillationResult& r = c.partial;
    at = w.beginSection("ORES");
    w.f64(r.storage_modulus);
    w.f64(r.loss_modulus);
    w.f64(r.viscosity);
    w.u64(r.steps);
    w.f64(r.dt);
    writeMeasurements(w, r.after_switch);
    w.endSection(at);

    at = w.beginSection("CYCL");
    w.u64(r.cycles.size());
    for (const CycleModuli& m : r.cycles) {
        w.i32(m.cycle);
        w.u8(m.probe ? 1 : 0);
        w.f64(m.gamma0);
        w.f64(m.storage_modulus);
        w.f64(m.loss_modulus);
        w.f64(m.viscosity);
        w.f64(m.noise);
        w.f64(m.pressure_mean);
        w.f64(m.pressure_spread);
    }
    w.endSection(at);
    return b.finish();
}

OscillationCheckpoint decodeOscillationCheckpoint(std::string_view bytes) {
    const std::string who = "decodeOscillationCheckpoint";
    Reader payload = openBlob(bytes, BlobKind::OscillationCheckpoint, who);
    OscillationCheckpoint c;
    c.world = readWorld(payload);
    {
        Reader r = payload.section("OSCL");
        // 40 bytes: written before the noise sums existed (they then start from zero, so the
        // cycle in progress reports the noise of its remaining part only); 152 bytes: they follow.
        constexpr std::size_t kWithNoise = (5 + OscillationCheckpoint::kNoiseSums) * 8;
        const bool has_noise = r.remaining() == kWithNoise;
        r.expectLength(has_noise ? kWithNoise : 5 * 8);
        c.step_in_run = r.u64At();
        c.acc_cos = r.f64At();
        c.acc_sin = r.f64At();
        c.sigma_prev = r.f64At();
        c.next_seq = r.u64At();
        if (has_noise)
            for (double& v : c.noise_sums) v = r.f64At();
    }
    {
        Reader r = payload.section("ORES");
        r.expectLength(5 * 8 + kMeasurementBytes);
        OscillationResult& res = c.partial;
        res.storage_modulus = r.f64At();
        res.loss_modulus = r.f64At();
        res.viscosity = r.f64At();
        res.steps = r.u64At();
        res.dt = r.f64At();
        res.after_switch = readMeasurements(r);
    }
    {
        Reader r = payload.section("CYCL");
        // 37 bytes a cycle: written before the per-cycle noise existed (it reads as 0); 61: it follows.
        // The count decides: the body after it is either 61 or 37 bytes per cycle.
        Reader peek = r;
        const uint64_t count = peek.u64("cycle count");
        const bool has_noise = count <= peek.remaining() / 61 && peek.remaining() == 61 * count;
        const uint64_t n = readCount(r, has_noise ? 61 : 37, "cycle count");
        c.partial.cycles.resize(n);
        for (uint64_t k = 0; k < n; ++k) {
            CycleModuli& m = c.partial.cycles[k];
            m.cycle = static_cast<int32_t>(r.u32At());
            const uint8_t probe = r.u8("probe");
            if (probe > 1) r.fail("cycles[" + std::to_string(k) + "].probe = " + std::to_string(probe) + ", allowed 0 or 1");
            m.probe = probe == 1;
            m.gamma0 = r.f64At();
            m.storage_modulus = r.f64At();
            m.loss_modulus = r.f64At();
            m.viscosity = r.f64At();
            if (has_noise) {
                m.noise = r.f64At();
                m.pressure_mean = r.f64At();
                m.pressure_spread = r.f64At();
            }
        }
        r.expectEnd();
    }
    payload.expectEnd();
    validateState(c.world, who);
    validateOscillation(c, who);
    return c;
}

std::string toLammpsData(const WorldState& state, LammpsDensity density) {
    const LammpsFrame f = lammpsFrame(state, "toLammpsData");
    const Particles& p = state.particles;
    const std::size_t n = p.size();
    std::string out;
    out.reserve(256 + n * 160);
    out += "LAMMPS data file from shearjam: N = ";
    appendNumber(out, uint64_t{n});
    out += ", gamma = ";
    appendNumber(out, f.gamma);
    out += ", time = ";
    appendNumber(out, state.time);
    out += ", step = ";
    appendNumber(out, state.step);
    out += density == LammpsDensity::Disc ? ", density = mass/(pi d^2/4) (set density/disc)"
                                          : ", density = mass/(pi d^3/6) (read_data sphere volume)";
    out += ", lab velocities\n\n";
    appendNumber(out, uint64_t{n});
    out += " atoms\n2 atom types\n\n0 ";
    appendNumber(out, f.L);
    out += " xlo xhi\n0 ";
    appendNumber(out, f.L);
    out += " ylo yhi\n-0.5 0.5 zlo zhi\n";
    appendNumber(out, f.xy);
    out += " 0 0 xy xz yz\n\nAtoms # sphere\n\n";
    for (std::size_t k : f.order) {
        appendNumber(out, uint64_t{p.id[k]} + 1);  // LAMMPS ids start at 1
        out += ' ';
        appendNumber(out, uint64_t(f.type[k]));
        out += ' ';
        appendNumber(out, p.d[k]);
        out += ' ';
        appendNumber(out, densityFromMass(p.m[k], p.d[k], density));
        out += ' ';
        appendNumber(out, f.x[k]);
        out += ' ';
        appendNumber(out, f.y[k]);
        out += " 0\n";
    }
    out += "\nVelocities\n\n";
    for (std::size_t k : f.order) {
        appendNumber(out, uint64_t{p.id[k]} + 1);
        out += ' ';
        appendNumber(out, f.vx[k]);
        out += ' ';
        appendNumber(out, f.vy[k]);
        out += " 0 0 0 ";
        appendNumber(out, p.w[k]);
        out += '\n';
    }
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
    std::size_t line_start = lines.position();
    std::size_t line_number = lines.lineNumber();
    while (lines.next(l)) {
        if (l.count == 0) {
            line_start = lines.position();
            line_number = lines.lineNumber();
            continue;
        }
        if (isSectionHeader(l)) {
            lines.unread(line_start, line_number);
            break;
        }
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
        line_start = lines.position();
        line_number = lines.lineNumber();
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
        std::size_t start = lines.position(), start_no = lines.lineNumber();
        while (lines.next(l)) {
            if (l.count == 0) {
                start = lines.position();
                start_no = lines.lineNumber();
                continue;
            }
            if (isSectionHeader(l)) {
                lines.unread(start, start_no);
                break;
            }
            if (sec == Sec::Atoms) {
                if (l.count != 7 && l.count != 10)
                    dataFail(l.number, "Atoms (sphere) line has " + std::to_string(l.count) +
                                           " columns, expected 7 (id type diameter density x y z) or 10 (+ image flags)");
                if (atoms.size() >= n_expected)
                    dataFail(l.number, "more Atoms lines than the " + std::to_string(n_expected) + " atoms declared");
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
                if (l.count != 7)
                    dataFail(l.number, "Velocities (sphere) line has " + std::to_string(l.count) +
                                           " columns, expected 7 (id vx vy vz wx wy wz)");
                if (vels.size() >= n_expected)
                    dataFail(l.number, "more Velocities lines than the " + std::to_string(n_expected) + " atoms declared");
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
            start = lines.position();
            start_no = lines.lineNumber();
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

std::string lammpsDumpFrame(const WorldState& state, uint64_t timestep) {
    const LammpsFrame f = lammpsFrame(state, "lammpsDumpFrame");
    const Particles& p = state.particles;
    const std::size_t n = p.size();
    std::string out;
    out.reserve(256 + n * 160);
    out += "ITEM: TIMESTEP\n";
    appendNumber(out, timestep);
    out += "\nITEM: NUMBER OF ATOMS\n";
    appendNumber(out, uint64_t{n});
    // Triclinic bounds as LAMMPS writes them: the bounding box of the tilted cell, then the tilt.
    out += "\nITEM: BOX BOUNDS xy xz yz pp pp pp\n";
    appendNumber(out, std::min(0.0, f.xy));
    out += ' ';
    appendNumber(out, f.L + std::max(0.0, f.xy));
    out += ' ';
    appendNumber(out, f.xy);
    out += "\n0 ";
    appendNumber(out, f.L);
    out += " 0\n-0.5 0.5 0\nITEM: ATOMS id type x y z vx vy vz radius omegaz\n";
    for (std::size_t k : f.order) {
        appendNumber(out, uint64_t{p.id[k]} + 1);
        out += ' ';
        appendNumber(out, uint64_t(f.type[k]));
        out += ' ';
        appendNumber(out, f.x[k]);
        out += ' ';
        appendNumber(out, f.y[k]);
        out += " 0 ";
        appendNumber(out, f.vx[k]);
        out += ' ';
        appendNumber(out, f.vy[k]);
        out += " 0 ";
        appendNumber(out, 0.5 * p.d[k]);
        out += ' ';
        appendNumber(out, p.w[k]);
        out += '\n';
    }
    return out;
}

}  // namespace dem
