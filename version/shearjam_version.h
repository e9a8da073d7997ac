#pragma once
// What a binary is: the project release, the engine version (part of every job's dedup key, so it
// says which results a binary reproduces) and the git revision it was built from. For --version,
// like every Debian daemon, and for provenance.
#include <string>

namespace shearjam {

const char* projectVersion();  // the release, PROJECT_VERSION of the top-level CMakeLists.txt
const char* engineVersion();   // SHEARJAM_ENGINE_VERSION
const char* gitRevision();     // 12 hex digits (+ "-dirty"), or "unknown" outside a git checkout

// "shearjamd 0.1.0 (engine 0.2.0, git 0123456789ab)"
std::string versionLine(const std::string& program);

}  // namespace shearjam
