// Fuzz target: JSON spec files. The CLI reads `--spec FILE` with protobuf's JSON mapping
// (client/cli/commands.cc, default JsonParseOptions) and the daemon validates the result.
#include <google/protobuf/util/json_util.h>

#include <string>

#include "spec_check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    const std::string text(reinterpret_cast<const char*>(data), size);
    shearjam::v1::JobSpec spec;
    google::protobuf::util::JsonParseOptions options;  // as the CLI
    if (!google::protobuf::util::JsonStringToMessage(text, &spec, options).ok()) return 0;
    fuzz::checkSpec(spec);
    return 0;
}
