// The banyan program as a user runs it: exit codes, error messages, the files a run writes,
// stop and resume through the command line.
#define BOOST_TEST_MODULE app
#include <boost/test/unit_test.hpp>

#include <fstream>

#include "support/test_support.h"

using namespace banyan::testing;
namespace fs = std::filesystem;

namespace {

std::string run_banyan(const std::string& args, int& status) {
  std::string out;
  status = run_command(banyan_exe() + " " + args, &out);
  return out;
}

fs::path write_scene(const fs::path& dir, const std::string& name, const std::string& text) {
  auto f = dir / name;
  std::ofstream(f) << text;
  return f;
}

// A small self-gravity-free scene that runs in well under a second: test particles in an NFW halo.
const char* kHaloScene = R"(Scene:
  boundary: open
  box_size: 100
PhysicalConstants:
  G: 1
TimeIntegration:
  time_end: 2.0
  dt_max: 0.05
Snapshots:
  delta_time: 0.5
Statistics:
  delta_time: 0.1
InitialConditions:
  generator: plummer
  n: 300
ExternalPotential:
  nfw: true
  nfw_mass: 3
  nfw_scale_radius: 1
  centre_x: 50
  centre_y: 50
  centre_z: 50
Scheduler:
  deterministic: true
)";

}  // namespace

BOOST_AUTO_TEST_CASE(version_and_help) {
  int st;
  auto out = run_banyan("--version", st);
  BOOST_TEST(st == 0);
  BOOST_TEST(out.find("SIMD targets") != std::string::npos, out);
  for (const char* cmd : {"run --help", "ic --help", "check --help", "params --help"}) {
    out = run_banyan(cmd, st);
    BOOST_TEST(st == 0, cmd);
    BOOST_TEST(out.find("usage") != std::string::npos, out);
  }
  run_banyan("frobnicate", st);
  BOOST_TEST(st == 2);
}

BOOST_AUTO_TEST_CASE(bad_scene_exits_2_naming_file_line_and_key) {
  auto dir = scratch_dir("cli_bad_scene");
  auto f = write_scene(dir, "bad.yml", std::string(kHaloScene) + "Gravity:\n  thetaa: 0.5\n");
  int st;
  auto out = run_banyan("check " + f.string(), st);
  BOOST_TEST(st == 2);
  BOOST_TEST(out.find(f.string() + ":") != std::string::npos, out);
  BOOST_TEST(out.find("Gravity:thetaa") != std::string::npos, out);
  BOOST_TEST(out.find("did you mean 'theta'") != std::string::npos, out);
  out = run_banyan("run " + f.string() + " --output " + (dir / "out").string(), st);
  BOOST_TEST(st == 2);
  out = run_banyan("run", st);
  BOOST_TEST(st == 2);
  out = run_banyan("run " + (dir / "missing.yml").string(), st);
  BOOST_TEST(st == 2);
  BOOST_TEST(out.find("missing.yml") != std::string::npos, out);
}

BOOST_AUTO_TEST_CASE(periodic_self_gravity_outside_a_cube_is_refused) {
  // TreePM's mesh is a cube in 3D: a periodic square (2D) with self-gravity is refused, exit 2.
  auto dir = scratch_dir("cli_periodic_2d");
  const auto f = write_scene(dir, "square.yml",
                             "Scene:\n  dimension: 2\n  hydro: true\n  self_gravity: true\nTimeIntegration:\n"
                             "  time_end: 0.1\nInitialConditions:\n  generator: uniform\n  n: 8\n");
  int st;
  const auto out = run_banyan("run " + f.string() + " --output " + (dir / "out").string(), st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(out.find("needs a cube in 3 dimensions") != std::string::npos, out);
}

BOOST_AUTO_TEST_CASE(options_without_their_feature_are_refused_naming_the_key) {
  // Each of these would be accepted and change nothing: exit 2, the key named, what is missing said.
  auto dir = scratch_dir("cli_refused");
  const std::string sphere = "Scene:\n  hydro: true\n  self_gravity: true\nTimeIntegration:\n  time_end: 0.1\n"
                             "InitialConditions:\n  generator: evrard\n  n: 200\n";
  const struct {
    const char* extra;
    const char* key;
    const char* missing;
  } cases[] = {
      // Adaptive softening where it cannot act: without SPH, with a non-compact kernel, in a
      // periodic box (TreePM).
      {"-P Scene:boundary:open -P Scene:hydro:false -P Gravity:adaptive_softening:true", "Gravity:adaptive_softening",
       "needs Scene:hydro and Scene:self_gravity"},
      {"-P Scene:boundary:open -P Gravity:softening:plummer -P Gravity:adaptive_softening:true",
       "Gravity:adaptive_softening", "needs a compact softening kernel"},
      {"-P Scene:boundary:periodic -P Gravity:adaptive_softening:true", "Gravity:adaptive_softening",
       "not available in a periodic box"},
      // TreePM's keys in an open box (no mesh there).
      {"-P Scene:boundary:open -P Gravity:mesh_side_length:32", "Gravity:mesh_side_length", "periodic self-gravity (TreePM)"},
      // Offload keys the chosen mode never reads.
      {"-P Scene:boundary:open -P Offload:mode:off -P Offload:device:1", "Offload:device: 1", "runs on the CPU"},
      {"-P Scene:boundary:open -P Offload:mode:host -P Offload:device:2", "Offload:device: 2", "runs on the CPU"},
      {"-P Scene:boundary:open -P Offload:mode:off -P Offload:min_batch:8", "Offload:min_batch", "runs none"},
      // Conduction's coefficients without conduction, and the switch's without the switch.
      {"-P Scene:boundary:open -P SPH:conduction_alpha:0.5", "SPH:conduction_alpha", "SPH:conduction is false"},
      {"-P Scene:boundary:open -P SPH:time_dependent_conduction:true", "SPH:time_dependent_conduction",
       "SPH:conduction is false"},
      {"-P Scene:boundary:open -P SPH:conduction:true -P SPH:conduction_beta:0.5", "SPH:conduction_beta",
       "SPH:time_dependent_conduction is false"},
      {"-P Scene:boundary:open -P SPH:conduction:true -P SPH:conduction_alpha_min:0.1", "SPH:conduction_alpha_min",
       "SPH:time_dependent_conduction is false"},
      // How the time-dependent viscosity rises, without one.
      {"-P Scene:boundary:open -P SPH:time_dependent_viscosity:false -P SPH:viscosity_switch:shock_rate",
       "SPH:viscosity_switch", "SPH:time_dependent_viscosity is false"},
  };
  const auto f = write_scene(dir, "sphere.yml", sphere);
  for (const auto& c : cases) {
    for (const char* cmd : {"check", "run"}) {
      int st;
      const std::string output = std::string(cmd) == "run" ? " --output " + (dir / "out").string() : "";
      auto out = run_banyan(std::string(cmd) + " " + f.string() + " " + c.extra + output, st);
      BOOST_TEST(st == 2, cmd << " " << c.extra << ": " << out);
      BOOST_TEST(out.find(c.key) != std::string::npos, out);
      BOOST_TEST(out.find(c.missing) != std::string::npos, out);
    }
  }
  int st;
  auto out = run_banyan("check " + f.string() + " -P Scene:boundary:open", st);
  BOOST_TEST(st == 0, out);
}

BOOST_AUTO_TEST_CASE(offload_on_without_a_device_exits_2) {
  // Offload:mode: on asks for a GPU: where the OpenMP runtime sees none (this build without
  // offload targets, or a node without a GPU) the run stops before step 0, exit 2, saying so;
  // `check` (a login node) accepts the scene. auto runs on the CPU and says so in run.log.
  auto dir = scratch_dir("cli_offload");
  const std::string sphere = "Scene:\n  hydro: true\n  self_gravity: true\n  boundary: open\nTimeIntegration:\n"
                             "  time_end: 0.01\nInitialConditions:\n  generator: evrard\n  n: 200\n";
  const auto f = write_scene(dir, "sphere.yml", sphere);
  int st;
  auto version = run_banyan("--version", st);
  BOOST_TEST(version.find("offload: build targets") != std::string::npos, version);
  if (version.find(", 0 device(s) seen") == std::string::npos) return;  // a GPU is there: nothing to refuse
  auto out = run_banyan("run " + f.string() + " -P Offload:mode:on --output " + (dir / "on").string(), st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(out.find("Offload:mode: on") != std::string::npos, out);
  BOOST_TEST(out.find("has no GPU") != std::string::npos, out);
  BOOST_TEST(!std::filesystem::exists(dir / "on" / "snapshot_0000.hdf5"));
  out = run_banyan("check " + f.string() + " -P Offload:mode:on", st);
  BOOST_TEST(st == 0, out);
  out = run_banyan("run " + f.string() + " -P Offload:mode:auto --output " + (dir / "auto").string(), st);
  BOOST_TEST(st == 0, out);
  std::ifstream log(dir / "auto" / "run.log");
  const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  BOOST_TEST(text.find("offload: off (Offload:mode: auto, 0 device(s) seen)") != std::string::npos, text);
}

BOOST_AUTO_TEST_CASE(check_prints_the_scene_summary) {
  auto dir = scratch_dir("cli_check");
  auto f = write_scene(dir, "halo.yml", kHaloScene);
  int st;
  auto out = run_banyan("check " + f.string(), st);
  BOOST_TEST(st == 0, out);
  BOOST_TEST(out.find("external potential: nfw") != std::string::npos, out);
  BOOST_TEST(out.find("PartType1 (collisionless): 300 particles") != std::string::npos, out);
  BOOST_TEST(out.find("bytes/particle") != std::string::npos, out);
  // A gravity-only scene allocates no SPH fields.
  BOOST_TEST(out.find("SmoothingLength") == std::string::npos, out);
}

BOOST_AUTO_TEST_CASE(every_shipped_scene_is_valid) {
  for (auto& entry : fs::directory_iterator(source_path("inputs"))) {
    if (entry.path().extension() != ".yml") continue;
    int st;
    auto out = run_banyan("check " + entry.path().string() + " -P InitialConditions:n:" +
                          (entry.path().stem() == "sod_1d" ? "56" : "8"),
                      st);
    BOOST_TEST(st == 0, entry.path().string() << ": " << out);
  }
}

BOOST_AUTO_TEST_CASE(ic_then_run_on_the_file) {
  auto dir = scratch_dir("cli_ic");
  int st;
  auto out = run_banyan("ic plummer --n 300 --seed 3 -o " + (dir / "plummer.hdf5").string(), st);
  BOOST_TEST(st == 0, out);
  BOOST_TEST(fs::exists(dir / "plummer.hdf5"));
  auto f = write_scene(dir, "halo.yml", kHaloScene);
  out = run_banyan("run " + f.string() + " --quiet --threads 1 --output " + (dir / "run").string() +
                   " -P InitialConditions:file_name:" + (dir / "plummer.hdf5").string(),
               st);
  BOOST_TEST(st == 0, out);
  for (const char* file : {"snapshot_0000.hdf5", "snapshot_0000.xmf", "snapshot_0004.hdf5", "statistics.csv",
                           "used_parameters.yml", "run.log", "checkpoint/checkpoint.bin"})
    BOOST_TEST(fs::exists(dir / "run" / file), file);
  BOOST_TEST(!fs::exists(dir / "run" / "snapshot_0005.hdf5"));
  std::ifstream stats(dir / "run" / "statistics.csv");
  std::string header;
  std::getline(stats, header);
  BOOST_TEST(header == "step,time,dt,e_kin,e_int,e_pot,e_tot,mom_x,mom_y,mom_z,ang_x,ang_y,ang_z,mass,n_updated,wall_s");
  int rows = 0;
  for (std::string line; std::getline(stats, line);) ++rows;
  BOOST_TEST(rows == 21);  // t = 0, 0.1, ..., 2.0
  // used_parameters.yml is itself a valid scene.
  out = run_banyan("check " + (dir / "run" / "used_parameters.yml").string(), st);
  BOOST_TEST(st == 0, out);
}

BOOST_AUTO_TEST_CASE(stop_and_restart_give_the_same_snapshots) {
  auto dir = scratch_dir("cli_restart");
  auto f = write_scene(dir, "halo.yml", kHaloScene);
  int st;
  auto out = run_banyan("run " + f.string() + " --quiet --threads 2 --output " + (dir / "full").string(), st);
  BOOST_TEST(st == 0, out);
  // The same run, stopped by Restarts:max_run_hours after its first step, then resumed with 1 thread.
  out = run_banyan("run " + f.string() + " --quiet --threads 2 --output " + (dir / "parts").string() +
                   " -P Restarts:max_run_hours:1e-12",
               st);
  BOOST_TEST(st == 0, out);
  BOOST_TEST(!fs::exists(dir / "parts" / "snapshot_0004.hdf5"));
  std::ifstream log(dir / "parts" / "run.log");
  std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  BOOST_TEST(text.find("resume with: banyan run") != std::string::npos, text);
  // Without lifting max_run_hours the resumed run stops after one more step: resume until done.
  out = run_banyan("run " + f.string() + " --quiet --threads 1 --restart " + (dir / "parts").string(), st);
  BOOST_TEST(st == 0, out);
  out = run_banyan("run " + f.string() + " --quiet --threads 1 --restart " + (dir / "parts").string() +
                   " -P Restarts:max_run_hours:0",
               st);
  BOOST_TEST(st == 0, out);
  BOOST_TEST(fs::exists(dir / "parts" / "snapshot_0004.hdf5"));
  for (int k = 0; k <= 4; ++k) {
    char name[32];
    std::snprintf(name, sizeof name, "snapshot_%04d.hdf5", k);
    // h5diff exits 0 when every dataset and attribute is equal.
    // /Parameters differs in Restarts:max_run_hours only.
    const int diff = run_command("h5diff --exclude-path /Parameters " + (dir / "full" / name).string() + " " +
                                 (dir / "parts" / name).string());
    BOOST_TEST(diff == 0, name);
  }
}

BOOST_AUTO_TEST_CASE(a_stop_without_checkpoints_says_it_cannot_be_resumed) {
  // Restarts:enable false: max_run_hours still stops the run after its first step, but no
  // checkpoint is written, so run.log must not offer a resume (jobscripts/slurm_run.sh resubmits
  // only on "max_run_hours reached: checkpoint written").
  auto dir = scratch_dir("cli_stop_no_restarts");
  auto f = write_scene(dir, "halo.yml", kHaloScene);
  int st;
  auto out = run_banyan("run " + f.string() + " --quiet --output " + (dir / "run").string() +
                            " -P Restarts:enable:false -P Restarts:max_run_hours:1e-12",
                        st);
  BOOST_TEST(st == 0, out);
  BOOST_TEST(!fs::exists(dir / "run" / "snapshot_0004.hdf5"));
  BOOST_TEST(!fs::exists(dir / "run" / "checkpoint"));
  std::ifstream log(dir / "run" / "run.log");
  std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  BOOST_TEST(text.find("Restarts:max_run_hours reached: stopped at step 1") != std::string::npos, text);
  BOOST_TEST(text.find("without a checkpoint (Restarts:enable: false)") != std::string::npos, text);
  BOOST_TEST(text.find("resume with") == std::string::npos, text);
}

BOOST_AUTO_TEST_CASE(corrupt_checkpoint_is_refused_with_exit_2) {
  auto dir = scratch_dir("cli_corrupt");
  auto f = write_scene(dir, "halo.yml", kHaloScene);
  int st;
  run_banyan("run " + f.string() + " --quiet --output " + (dir / "run").string() + " -P Restarts:max_run_hours:1e-12", st);
  BOOST_TEST(st == 0);
  const auto ck = dir / "run" / "checkpoint" / "checkpoint.bin";
  fs::resize_file(ck, fs::file_size(ck) / 2);
  auto out = run_banyan("run " + f.string() + " --quiet --restart " + (dir / "run").string(), st);
  BOOST_TEST(st == 2);
  BOOST_TEST(out.find("checkpoint") != std::string::npos, out);
}
