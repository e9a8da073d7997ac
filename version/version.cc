#include "shearjam_version.h"

const char* shearjam::projectVersion() { return SHEARJAM_VERSION; }
const char* shearjam::engineVersion() { return SHEARJAM_ENGINE_VERSION; }

std::string shearjam::versionLine(const std::string& program) {
    return program + " " + projectVersion() + " (engine " + engineVersion() + ", git " + gitRevision() + ")";
}
