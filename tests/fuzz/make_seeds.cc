// Writes the seed corpus of the fuzz targets: small, valid inputs made by the project's own
// encoders (a real encoded state of a tiny World, real checkpoints, a LAMMPS data file from
// dem::toLammpsData, JobSpecs in binary and JSON). Usage: fuzz_make_seeds OUT_DIR
// -> OUT_DIR/{state,lammps,spec,json_spec}/seed_*. Deterministic: same bytes on every run.
#include <google/protobuf/util/json_util.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>

#include "dem/codec.h"
#include "dem/particles.h"
#include "dem/protocols.h"
#include "dem/world.h"
#include "shearjam/v1/shearjam.pb.h"
#include "../sweep_spec.h"

namespace {

namespace fs = std::filesystem;
namespace v1 = shearjam::v1;

void write(const fs::path& dir, const std::string& name, const std::string& bytes) {
    fs::create_directories(dir);
    std::ofstream out(dir / name, std::ios::binary | std::ios::trunc);
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    if (!out) throw std::runtime_error("cannot write " + (dir / name).string());
}

// Nine disks on a 3 x 3 lattice of spacing 0.92 (the large ones overlap by 8%), with small
// velocities and sheared for a few steps: contacts, a Verlet list with tangential histories,
// a strain and reference positions.
dem::WorldState tinyState() {
    dem::Particles p = dem::makeBidisperse(9);
    const double a = 0.92, L = 3 * a;
    for (std::size_t k = 0; k < p.size(); ++k) {
        p.x[k] = a * (0.5 + static_cast<double>(k % 3));
        p.y[k] = a * (0.5 + static_cast<double>(k / 3));
        p.cx[k] = 1e-3 * (static_cast<double>(k % 4) - 1.5);
        p.cy[k] = 1e-3 * (static_cast<double>(k % 3) - 1.0);
    }
    dem::World w(dem::ContactParams{}, dem::EngineParams{}, std::move(p), L);
    dem::Oscillation shear;
    shear.gamma0 = 0.05;
    shear.omega = 0.01;
    shear.theta = 0.5;
    w.setShear(shear);
    w.step(40);
    return w.state();
}

std::string json(const v1::JobSpec& spec) {
    std::string out;
    google::protobuf::util::JsonPrintOptions options;
    options.add_whitespace = true;
    if (!google::protobuf::util::MessageToJsonString(spec, &out, options).ok()) throw std::runtime_error("json");
    return out;
}

}  // namespace

int main(int argc, char** argv) {
    if (argc != 2) {
        std::fprintf(stderr, "usage: %s OUT_DIR\n", argv[0]);
        return 2;
    }
    const fs::path out(argv[1]);
    try {
        const dem::WorldState s = tinyState();
        write(out / "state", "seed_state", dem::encodeState(s));
        dem::PreparationCheckpoint prep;
        prep.world = s;
        prep.increments_done = 12;
        prep.targets_emitted = 1;
        prep.relaxed = true;
        prep.relax_steps_done = 345;
        write(out / "state", "seed_preparation_checkpoint", dem::encodeCheckpoint(prep));
        dem::OscillationCheckpoint osc;
        osc.world = s;
        osc.step_in_run = 40;
        osc.acc_cos = 0.25;
        osc.acc_sin = -0.125;
        osc.sigma_prev = 1e-3;
        osc.next_seq = 17;
        osc.partial.dt = 0.05;
        osc.partial.steps = 40;
        osc.partial.cycles = {dem::CycleModuli{0, false, 0.1, 0.5, 0.25, 25.0},
                              dem::CycleModuli{1, true, 1e-4, 0.75, 0.5, 50.0}};
        write(out / "state", "seed_oscillation_checkpoint", dem::encodeCheckpoint(osc));

        // fuzz_lammps: first byte = options (bit 0: sphere density, bit 1: shear rate 1e-3).
        write(out / "lammps", "seed_disc", std::string(1, '\0') + dem::toLammpsData(s));
        write(out / "lammps", "seed_sphere_rate", std::string(1, '\3') + dem::toLammpsData(s, dem::LammpsDensity::Sphere));

        v1::JobSpec prepare;
        {
            auto* p = prepare.mutable_preparation();
            p->set_n(64);
            p->set_seed(3);
            p->set_phi_initial(0.8);
            p->set_dphi(1e-3);
            p->add_phi_targets(0.84);
            p->add_phi_targets(0.82);
            p->mutable_contact()->set_mu(0.1);
            p->mutable_engine()->set_dt(0.02);
        }
        v1::JobSpec oscillate;
        {
            auto* o = oscillate.mutable_oscillation();
            o->mutable_preparation()->set_job_id(4);
            o->mutable_preparation()->set_phi(0.84);
            o->set_gamma0_initial(0.1);
            o->set_theta(1.5);
            o->set_cycles_initial(2);
            o->set_samples_per_cycle(64);
        }
        v1::JobSpec from_state;
        from_state.mutable_oscillation()->set_state_id(9);
        v1::JobSpec sweep = shearjam::test::sweepSpec(128, {0.82, 0.8}, {0.01, 0.1}, {0, 3.14});
        sweep.mutable_sweep()->mutable_oscillation()->set_cycles_probe(3);
        const std::pair<const char*, const v1::JobSpec*> specs[] = {
            {"preparation", &prepare}, {"oscillation", &oscillate}, {"oscillation_state", &from_state}, {"sweep", &sweep}};
        for (const auto& [name, spec] : specs) {
            write(out / "spec", std::string("seed_") + name, spec->SerializeAsString());
            write(out / "json_spec", std::string("seed_") + name + ".json", json(*spec));
        }
        // The example of the CLI's own help text (client/cli/commands.cc).
        write(out / "json_spec", "seed_cli_example.json",
              R"({"sweep": {"preparation": {"n": 128}, "phis": [0.82], "gamma0_initials": [0.1], "thetas": [0]}})");
    } catch (const std::exception& e) {
        std::fprintf(stderr, "fuzz_make_seeds: %s\n", e.what());
        return 1;
    }
    return 0;
}
