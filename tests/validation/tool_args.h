// Command lines of the validation tools (tools, not tests): `--name value` options over a map of
// defaults, and number lists written "a,b,c" or "lo:hi:step" (hi included).
#pragma once

#include <cmath>
#include <cstdio>
#include <cstring>
#include <map>
#include <string>
#include <vector>

namespace tool_args {

inline std::vector<double> parseList(const std::string& s) {
    std::vector<double> out;
    if (auto c1 = s.find(':'); c1 != std::string::npos) {  // lo:hi:step
        const auto c2 = s.find(':', c1 + 1);
        const double lo = std::stod(s.substr(0, c1)), hi = std::stod(s.substr(c1 + 1, c2 - c1 - 1)),
                     st = std::stod(s.substr(c2 + 1));
        for (int k = 0; lo + k * st <= hi + 1e-9; ++k) out.push_back(std::round((lo + k * st) * 1e6) / 1e6);
        return out;
    }
    std::size_t a = 0;
    while (a < s.size()) {
        auto b = s.find(',', a);
        if (b == std::string::npos) b = s.size();
        out.push_back(std::stod(s.substr(a, b - a)));
        a = b + 1;
    }
    return out;
}

// Overwrites the defaults in `a` with argv's `--name value` pairs; false, after a message on
// stderr, for a name `a` does not have.
inline bool parseOptions(int argc, char** argv, std::map<std::string, std::string>& a) {
    for (int i = 1; i + 1 < argc; i += 2) {
        if (std::strncmp(argv[i], "--", 2) != 0 || !a.count(argv[i] + 2)) {
            std::fprintf(stderr, "unknown option %s\n", argv[i]);
            return false;
        }
        a[argv[i] + 2] = argv[i + 1];
    }
    return true;
}

}  // namespace tool_args
