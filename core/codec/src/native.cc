// The native binary encoding of states and checkpoints (layout in docs/STATE_FORMAT.md). Every
// decoder treats its input as hostile: it checks each length before reading, each count against
// the bytes that hold it, and each value against what the engine can run, and throws CodecError
// naming the field. It never reads outside the input.
#include <bit>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstring>
#include <limits>
#include <utility>
#include <vector>

#include "codec_common.h"
#include "dem/fnv1a.h"
#include "dem/num.h"

namespace dem {
namespace {

using codec_detail::validateState;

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
static_assert(sizeof(ContactParams) == 5 * 8, "ContactParams changed: update native.cc and STATE_FORMAT.md");
static_assert(sizeof(EngineParams) == 4 * 8 && offsetof(EngineParams, implicit_spin_damping) == 3 * 8 + 4,
              "EngineParams changed: update native.cc and STATE_FORMAT.md");
static_assert(sizeof(Oscillation) == 5 * 8, "Oscillation changed: update native.cc and STATE_FORMAT.md");
static_assert(sizeof(NeighborPair) == 24, "NeighborPair changed: update native.cc and STATE_FORMAT.md");
static_assert(sizeof(Measurements) == 21 * 8, "Measurements changed: update native.cc and STATE_FORMAT.md");
static_assert(sizeof(CycleModuli) == 8 * 8, "CycleModuli changed: update native.cc and STATE_FORMAT.md");
static_assert(sizeof(Particles) == 8 * sizeof(std::vector<double>), "Particles changed: update native.cc");
static_assert(sizeof(WorldState) == sizeof(ContactParams) + sizeof(EngineParams) + 3 * 8 + sizeof(Oscillation) +
                                        sizeof(Particles) + 3 * sizeof(std::vector<double>) + 8,
              "WorldState changed: update native.cc and STATE_FORMAT.md");
static_assert(sizeof(PreparationCheckpoint) == sizeof(WorldState) + 6 * 8,
              "PreparationCheckpoint changed: update native.cc and STATE_FORMAT.md");
// OscillationResult::quality is not stored: it follows from the cycles (assessQuality), with the
// drift tolerance of the job's spec.
static_assert(sizeof(OscillationResult) ==
                  3 * 8 + sizeof(Measurements) + sizeof(std::vector<double>) + 2 * 8 + sizeof(ModulusQuality),
              "OscillationResult changed: update native.cc and STATE_FORMAT.md");
static_assert(sizeof(OscillationCheckpoint) ==
                  sizeof(WorldState) + (5 + OscillationCheckpoint::kNoiseSums) * 8 + sizeof(OscillationResult),
              "OscillationCheckpoint changed: update native.cc and STATE_FORMAT.md");

std::string hex64(uint64_t v) {
    char buf[19] = "0x";
    for (int k = 0; k < 16; ++k) buf[2 + k] = "0123456789abcdef"[(v >> (60 - 4 * k)) & 0xf];
    buf[18] = '\0';
    return buf;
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

// ---------- Validation of the checkpoint fields beyond the state ----------

void requireFinite(const std::string& who, const char* field, double v) {
    if (!std::isfinite(v)) throw CodecError(who + ": " + field + " = " + num(v) + " is not finite");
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

}  // namespace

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

}  // namespace dem
