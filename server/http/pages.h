// The dashboard's pages: HTML shells whose script (appScript) fetches /api/* and /events/* and
// draws with plain SVG. No framework, nothing fetched from elsewhere: the pages work offline.
#pragma once

#include <cstdint>
#include <string>

namespace shearjam {

std::string queuePage();
std::string jobPage(uint64_t id);
std::string sweepPage(uint64_t id);
std::string statePage(uint64_t id);
std::string loginPage(const std::string& message, const std::string& next);
std::string errorPage(int status, const std::string& title, const std::string& message);
const std::string& appScript();

}  // namespace shearjam
