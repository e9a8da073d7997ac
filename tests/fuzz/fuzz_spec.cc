// Fuzz target: spec validation. The bytes are a serialized shearjam.v1.JobSpec, as a
// SubmitJob request carries it; the daemon validates and canonicalises it (server/convert.cc).
#include "spec_check.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
    shearjam::v1::JobSpec spec;
    if (!spec.ParseFromArray(data, static_cast<int>(size))) return 0;
    fuzz::checkSpec(spec);
    return 0;
}
