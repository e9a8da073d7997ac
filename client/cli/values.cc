#include "values.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <numbers>
#include <sstream>

#include "exit_codes.h"

namespace shearjam::cli {
namespace {

std::string trim(const std::string& s) {
    const auto b = s.find_first_not_of(" \t");
    if (b == std::string::npos) return "";
    const auto e = s.find_last_not_of(" \t");
    return s.substr(b, e - b + 1);
}

CliError bad(const std::string& flag, const std::string& text, const std::string& expected) {
    return CliError(kUsage, flag + " = '" + text + "' is not " + expected);
}

bool plainNumber(const std::string& s, double* out) {
    if (s.empty()) return false;
    char* end = nullptr;
    *out = std::strtod(s.c_str(), &end);
    return end == s.c_str() + s.size() && std::isfinite(*out);
}

// Range items are rounded to 12 significant digits, so that 0.80:0.84:0.01 yields 0.84 and not
// 0.8400000000000001: a later exact filter (`results --phi 0.84`) must find the point.
double clean(double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%.12g", v);
    return std::strtod(buf, nullptr);
}

}  // namespace

std::vector<uint64_t> parseSeeds(const std::string& raw, const std::string& flag) {
    auto whole = [&](const std::string& item) -> uint64_t {
        const std::string t = trim(item);
        uint64_t v = 0;
        const auto r = std::from_chars(t.data(), t.data() + t.size(), v);
        if (t.empty() || r.ec != std::errc() || r.ptr != t.data() + t.size())
            throw bad(flag, raw, "a list of whole seeds (e.g. 1,2,3 or 1:5)");
        return v;
    };
    std::vector<uint64_t> out;
    std::size_t start = 0;
    while (start <= raw.size()) {
        const std::size_t comma = std::min(raw.find(',', start), raw.size());
        const std::string item = raw.substr(start, comma - start);
        const auto colon = item.find(':');
        if (colon == std::string::npos) {
            out.push_back(whole(item));
        } else {
            const uint64_t a = whole(item.substr(0, colon)), b = whole(item.substr(colon + 1));
            // The daemon refuses more than 1000 seeds; a longer range is refused here before it is built.
            if (b < a || b - a >= 100000) throw bad(flag, raw, "a seed range a:b with a <= b (and fewer than 1e5 seeds)");
            for (uint64_t v = a; v <= b; ++v) out.push_back(v);
        }
        start = comma + 1;
    }
    return out;
}

double parseNumber(const std::string& raw, const std::string& flag) {
    const std::string text = trim(raw);
    double v = 0;
    if (plainNumber(text, &v)) return v;
    // [coef][*]pi[/den]
    const auto p = text.find("pi");
    if (p != std::string::npos) {
        std::string coef = trim(text.substr(0, p));
        std::string rest = trim(text.substr(p + 2));
        if (!coef.empty() && coef.back() == '*') coef = trim(coef.substr(0, coef.size() - 1));
        double c = 1, d = 1;
        bool ok = true;
        if (coef == "-") c = -1;
        else if (!coef.empty()) ok = plainNumber(coef, &c);
        if (ok && !rest.empty()) ok = rest[0] == '/' && plainNumber(trim(rest.substr(1)), &d) && d != 0;
        if (ok) return c * std::numbers::pi / d;
    }
    throw bad(flag, raw, "a number (e.g. 0.82, 1e-3, pi/2)");
}

std::vector<double> parseList(const std::string& text, const std::string& flag) {
    std::vector<double> out;
    std::size_t start = 0;
    while (start <= text.size()) {
        const auto comma = text.find(',', start);
        const std::string item = trim(text.substr(start, comma == std::string::npos ? std::string::npos : comma - start));
        if (item.empty()) throw bad(flag, text, "a list like 0.8,0.82 or 0.80:0.84:0.01 (an item is empty)");
        const auto c1 = item.find(':');
        if (c1 == std::string::npos) {
            out.push_back(parseNumber(item, flag));
        } else {
            const auto c2 = item.find(':', c1 + 1);
            if (c2 == std::string::npos) throw bad(flag, item, "a range A:B:STEP or A:B:xFACTOR");
            const double a = parseNumber(item.substr(0, c1), flag);
            const double b = parseNumber(item.substr(c1 + 1, c2 - c1 - 1), flag);
            std::string step = trim(item.substr(c2 + 1));
            const bool geometric = !step.empty() && (step[0] == 'x' || step[0] == '*');
            const double s = parseNumber(geometric ? step.substr(1) : step, flag);
            // A tolerance of 1e-9 of the span keeps b itself when the steps do not add up exactly.
            const double tol = 1e-9 * std::max(std::abs(a), std::abs(b));
            if (geometric) {
                if (!(a > 0 && b >= a && s > 1)) throw bad(flag, item, "a geometric range A:B:xF with 0 < A <= B and F > 1");
                for (int k = 0;; ++k) {
                    const double v = a * std::pow(s, k);
                    if (v > b * (1 + 1e-9)) break;
                    out.push_back(clean(v));
                    if (out.size() > 100000) throw bad(flag, item, "a range of at most 100000 values");
                }
            } else {
                if (!(s > 0 && b >= a)) throw bad(flag, item, "a range A:B:STEP with A <= B and STEP > 0");
                for (long k = 0;; ++k) {
                    const double v = a + static_cast<double>(k) * s;  // no accumulated rounding
                    if (v > b + tol) break;
                    out.push_back(clean(v));
                    if (out.size() > 100000) throw bad(flag, item, "a range of at most 100000 values");
                }
            }
        }
        if (comma == std::string::npos) break;
        start = comma + 1;
    }
    return out;
}

std::pair<std::optional<double>, std::optional<double>> parseRange(const std::string& raw, const std::string& flag) {
    const std::string text = trim(raw);
    const auto c = text.find(':');
    if (c == std::string::npos) {
        const double v = parseNumber(text, flag);
        return {v, v};
    }
    const std::string a = trim(text.substr(0, c)), b = trim(text.substr(c + 1));
    if (a.empty() && b.empty()) throw bad(flag, raw, "a range V, A:B, A: or :B");
    std::optional<double> lo, hi;
    if (!a.empty()) lo = parseNumber(a, flag);
    if (!b.empty()) hi = parseNumber(b, flag);
    if (lo && hi && *lo > *hi) throw bad(flag, raw, "a range with MIN <= MAX");
    return {lo, hi};
}

std::string checkInteger(const std::string& text, bool is_signed) {
    const char* first = text.data();
    const char* last = text.data() + text.size();
    const std::string range = is_signed ? "a whole number in -2147483648..2147483647"
                                        : "a whole number in 0..18446744073709551615";
    bool ok = !text.empty();
    if (is_signed) {
        int32_t v = 0;
        auto r = std::from_chars(first, last, v);
        ok = ok && r.ec == std::errc() && r.ptr == last;
    } else {
        uint64_t v = 0;
        auto r = std::from_chars(first, last, v);  // no sign accepted: "-3" is refused
        ok = ok && r.ec == std::errc() && r.ptr == last;
    }
    return ok ? std::string() : "'" + text + "' is not " + range;
}

void strictIntegers(CLI::App* app) {
    for (CLI::Option* opt : app->get_options()) {
        const std::string type = opt->get_type_name();
        if (type != "INT" && type != "UINT") continue;
        const bool is_signed = type == "INT";
        opt->check(CLI::Validator([is_signed](std::string& v) { return checkInteger(v, is_signed); }, ""));
    }
    for (CLI::App* sub : app->get_subcommands([](CLI::App*) { return true; })) strictIntegers(sub);
}

std::string readFileNamed(const std::string& path, const std::string& subject, const std::string& hint) {
    std::ifstream in(path, std::ios::binary);
    if (!in) throw CliError(kUsage, subject + ": cannot read the file", hint);
    std::ostringstream ss;
    ss << in.rdbuf();
    return ss.str();
}

}  // namespace shearjam::cli
