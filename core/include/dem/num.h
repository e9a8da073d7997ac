// Numbers as text for messages: the one formatting that every error message in core and server
// uses, so that a value reads the same wherever it is reported.
#pragma once

#include <charconv>
#include <concepts>
#include <string>

namespace dem {

// Shortest decimal text that reads back to the same double ("0.1", not "0.10000000000000001"):
// std::to_chars's round-trip guarantee, so a value quoted in a message can be pasted back exactly.
inline std::string num(double v) {
    char buf[32];
    const auto r = std::to_chars(buf, buf + sizeof buf, v);
    return std::string(buf, r.ptr);
}

template <std::integral T>
std::string num(T v) {
    return std::to_string(v);
}

}  // namespace dem
