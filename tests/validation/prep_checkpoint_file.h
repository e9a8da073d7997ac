// The file behind relaxation_scan --checkpoint (docs/BENCHMARKS.md, "The N = 4000 preparation,
// resumable"), shared with relaxation_trace, which continues from it. Tools, not tests: file I/O
// stays out of core/.
#pragma once

#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>
#include <string>

#include "dem/codec.h"
#include "dem/protocols.h"

namespace prep_checkpoint_file {

// FILE: one text line "relaxation_scan-checkpoint n seed cpu_seconds wall_seconds", then the
// encoded PreparationCheckpoint (docs/STATE_FORMAT.md).
struct SavedRun {
    std::size_t n = 0;
    unsigned long long seed = 0;
    double cpu = 0, wall = 0;
    dem::PreparationCheckpoint checkpoint;
};

inline bool loadRun(const std::string& path, SavedRun& out) {
    std::ifstream in(path, std::ios::binary);
    if (!in) return false;
    std::string head;
    std::getline(in, head);
    std::istringstream h(head);
    std::string tag;
    h >> tag >> out.n >> out.seed >> out.cpu >> out.wall;
    if (tag != "relaxation_scan-checkpoint" || !h) throw std::runtime_error(path + ": not a relaxation_scan checkpoint");
    std::ostringstream rest;
    rest << in.rdbuf();
    out.checkpoint = dem::decodePreparationCheckpoint(rest.str());
    return true;
}

inline void saveRun(const std::string& path, const SavedRun& r) {
    const std::string tmp = path + ".tmp";
    {
        std::ofstream o(tmp, std::ios::binary | std::ios::trunc);
        char head[200];
        std::snprintf(head, sizeof head, "relaxation_scan-checkpoint %zu %llu %.3f %.3f\n", r.n, r.seed, r.cpu, r.wall);
        o << head << dem::encodeCheckpoint(r.checkpoint);
        if (!o.flush()) throw std::runtime_error("cannot write " + tmp);
    }
    if (std::rename(tmp.c_str(), path.c_str()) != 0) throw std::runtime_error("cannot rename " + tmp + " to " + path);
}

}  // namespace prep_checkpoint_file
