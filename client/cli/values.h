// Parsing of the CLI's value syntax: lists of numbers with ranges and multiples of pi.
#pragma once

#include <CLI/CLI.hpp>

#include <cstdint>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace shearjam::cli {

// One number; also "pi", "pi/2", "3pi/4", "0.5*pi". Throws CliError(kUsage) naming `flag`.
double parseNumber(const std::string& text, const std::string& flag);

// A list: comma-separated items, each a number, "a:b:step" (linear, b included) or "a:b:xF"
// (geometric with factor F, b included), e.g. "0.80:0.84:0.01" or "0.01:1:x10" or "0,pi/4,pi/2".
std::vector<double> parseList(const std::string& text, const std::string& flag);

// Placement seeds: comma-separated whole numbers or "a:b" (every seed from a to b), e.g. "1,2,7" or "1:5".
std::vector<uint64_t> parseSeeds(const std::string& text, const std::string& flag);

// A closed range for result filters: "V" (exactly V), "A:B", "A:" (>= A), ":B" (<= B).
std::pair<std::optional<double>, std::optional<double>> parseRange(const std::string& text, const std::string& flag);

// The whole content of the file a flag or argument names. Throws CliError(kUsage)
// "<subject>: cannot read the file" with `hint` when it cannot be opened.
std::string readFileNamed(const std::string& path, const std::string& subject, const std::string& hint);

// Whole numbers only, in the type's range, on every integer flag and argument of `app` and its
// subcommands (CLI11 types them INT or UINT): "-3" for an id, "1e3", "99999999999999999999" are
// usage errors naming the flag, instead of wrapping to 18446744073709551613 or saturating.
void strictIntegers(CLI::App* app);
// The check behind strictIntegers: empty if `text` is a whole number in [min, max], else why not.
std::string checkInteger(const std::string& text, bool is_signed);

}  // namespace shearjam::cli
