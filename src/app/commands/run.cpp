#include <omp.h>

#include <cmath>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>

#include "app/commands/commands.h"
#include "app/commands/options.h"
#include "base/error.h"
#include "base/mpi.h"
#include "app/commands/scene_summary.h"
#include "engine/engine.h"
#include "ics/initial_conditions.h"
#include "io/checkpoint.h"

namespace banyan::app {

namespace {
const char* kRunHelp =
    "usage: banyan run SCENE.yml [--threads N] [--output DIR] [-P Section:key:value ...]\n"
    "                            [--restart DIR] [--quiet] [--dump-graph]\n"
    "  Runs a scene. Writes into DIR (default runs/SCENE_NAME): snapshot_NNNN.hdf5 (+ .xmf),\n"
    "  statistics.csv, run.log, used_parameters.yml, checkpoint/.\n"
    "  --threads N         worker threads (default: all cores)\n"
    "  --output DIR        output folder\n"
    "  -P S:k:v            override scene key k of section S (repeatable)\n"
    "  --restart DIR       resume from the checkpoint in DIR (the output folder or its checkpoint/);\n"
    "                      the scene file and -P may change TimeIntegration:time_end (later: the run\n"
    "                      is extended), Snapshots:*, Statistics:*, Restarts:*, Scheduler:check_finite,\n"
    "                      Scheduler:dump_tasks and Scheduler:repartition_threshold; any other key that\n"
    "                      differs from the checkpoint's\n"
    "                      stops with exit 2 naming it\n"
    "  --quiet             progress only in run.log\n"
    "  --dump-graph        write the task graphs of the first step as Graphviz dot (graph_1_*.dot)\n"
    "  A file named 'stop' in the output folder, or Restarts:max_run_hours, makes the run write a\n"
    "  checkpoint and stop cleanly (exit 0).\n"
    "  Under mpirun or srun the run spans the ranks (--threads is per rank): each owns the top cells\n"
    "  METIS gives it; snapshots are written together; a checkpoint resumes on any number of ranks.\n";
/// Peak resident memory of this process in MiB (VmHWM of /proc/self/status); NaN without /proc.
double peak_resident_mib() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0;  // "VmHWM:  1234 kB"
  return NAN;
}

/// Appends the run's peak memory to run.log (after the engine has closed it) and stdout.
void report_peak_memory(const engine::RunOptions& options) {
  double mib = peak_resident_mib();
  if (mpi::size() > 1) {  // the largest rank's, written by rank 0
    MPI_Allreduce(MPI_IN_PLACE, &mib, 1, MPI_DOUBLE, MPI_MAX, MPI_COMM_WORLD);
    if (mpi::rank() != 0) return;
  }
  if (!(mib > 0)) return;
  char line[128];
  std::snprintf(line, sizeof line, "peak resident memory: %.1f MiB (VmHWM%s)", mib,
                mpi::size() > 1 ? ", the largest of the ranks" : "");
  std::ofstream(options.output_dir / "run.log", std::ios::app) << line << "\n";
  if (!options.quiet) std::cout << line << "\n";
}

}  // namespace

namespace {
/// Particles per species over the ranks (`shares`: each rank holds its own; else each holds all).
std::array<std::uint64_t, particles::kSpeciesCount> particle_counts(const particles::Particles& p, bool shares) {
  std::array<std::uint64_t, particles::kSpeciesCount> n{};
  for (int s = 0; s < particles::kSpeciesCount; ++s) n[s] = p.species[s].size();
  if (shares && mpi::size() > 1)
    MPI_Allreduce(MPI_IN_PLACE, n.data(), particles::kSpeciesCount, MPI_UINT64_T, MPI_SUM, MPI_COMM_WORLD);
  return n;
}

/// Runs the engine. On several ranks a failure inside the run (a NaN, a time-step below dt_min)
/// may be found by one rank while the others wait for it in an exchange: it ends every rank
/// (MPI_Abort) with the exit code of its kind, after the failing rank printed the message.
void run_engine(engine::Engine& engine) {
  if (mpi::size() <= 1) {
    engine.run();
    return;
  }
  try {
    engine.run();
  } catch (const std::exception& e) {
    mpi::abort_all(static_cast<int>(exit_code_of(e)), std::string("banyan run: error (rank ") +
                                                          std::to_string(mpi::rank()) + " of " +
                                                          std::to_string(mpi::size()) + "): " + e.what());
  }
}
}  // namespace

int command_run(const std::vector<std::string>& args) {
  OptionReader opt(args, "run");
  std::string scene_file, output, restart;
  std::vector<std::string> overrides;
  engine::RunOptions options;
  options.threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  while (!opt.done()) {
    auto a = opt.next();
    if (a == "--help" || a == "-h") {
      std::cout << kRunHelp;
      return 0;
    } else if (a == "--threads") {
      options.threads = opt.int_value(a);
      if (options.threads < 1) throw InputError("banyan run: --threads must be >= 1");
    } else if (a == "--output" || a == "-o") {
      output = opt.value(a);
    } else if (a == "-P") {
      overrides.push_back(opt.value(a));
    } else if (a == "--restart") {
      restart = opt.value(a);
    } else if (a == "--quiet") {
      options.quiet = true;
    } else if (a == "--dump-graph") {
      options.dump_graph = true;
    } else if (!a.empty() && a[0] == '-') {
      opt.unknown(a);
    } else if (scene_file.empty()) {
      scene_file = a;
    } else {
      throw InputError("banyan run: more than one scene file given ('" + scene_file + "', '" + a + "')");
    }
  }
  if (scene_file.empty()) throw InputError(std::string("banyan run: no scene file given\n") + kRunHelp);
  options.scene_file = scene_file;
  options.overrides = overrides;
  options.output_dir = output.empty()
                           ? std::filesystem::path("runs") / std::filesystem::path(scene_file).stem()
                           : std::filesystem::path(output);
  omp_set_num_threads(options.threads);

  if (!restart.empty()) {
    // Each key the scene file or -P gives is compared with the checkpoint's: one a restart may
    // change takes effect (a later time_end extends the run), any other that differs is
    // refused (Engine::from_checkpoint); keys they leave out keep the checkpoint's values.
    const auto requested = scene::Scene::load(scene_file, overrides);
    // This rank's share: a one-rank checkpoint whole, or its parts of one of several ranks (any
    // number of ranks resumes any checkpoint).
    auto checkpoint = io::read_checkpoint_share(restart, mpi::rank(), mpi::size());
    const bool checkpoint_whole = checkpoint.space_state.size() < sizeof io::kCellTreesMagic ||
                                  std::memcmp(checkpoint.space_state.data(), io::kCellTreesMagic,
                                              sizeof io::kCellTreesMagic) != 0;
    if (output.empty()) {
      std::filesystem::path dir = restart;
      const bool in_checkpoint_folder = std::filesystem::exists(io::checkpoint_file(dir)) ||
                                        std::filesystem::exists(dir / io::checkpoint_part_name(0, 1)) ||
                                        [&] {
                                          for (const auto& e : std::filesystem::directory_iterator(dir))
                                            if (e.path().filename().string().rfind("checkpoint_0_of_", 0) == 0) return true;
                                          return false;
                                        }();
      options.output_dir = in_checkpoint_folder ? dir.parent_path() : dir;
    }
    {
      auto engine = engine::Engine::from_checkpoint(std::move(checkpoint), options, requested.params);
      // (Parts of a checkpoint of several ranks: their sum; a one-rank one is whole on each rank.)
      const auto counts = particle_counts(engine.particles(), !checkpoint_whole);
      engine.set_log_preamble(
          scene_summary(scene_file, engine.scene(), engine.particles(), engine.task_type_names(), &counts));
      run_engine(engine);
    }
    report_peak_memory(options);
    return 0;
  }

  {
    auto scene = scene::Scene::load(scene_file, overrides);
    std::vector<std::string> warnings;
    // Several ranks: each its slab (read in parallel from a file), then to the owners.
    auto particles = ics::load_initial_conditions(scene, &warnings, mpi::size() > 1 ? MPI_COMM_WORLD : MPI_COMM_NULL);
    if (mpi::rank() == 0)
      for (const auto& w : warnings) std::cerr << "banyan run: warning: " << w << "\n";
    engine::Engine engine(std::move(scene), std::move(particles), options);
    const auto counts = particle_counts(engine.particles(), true);
    engine.set_log_preamble(
        scene_summary(scene_file, engine.scene(), engine.particles(), engine.task_type_names(), &counts));
    run_engine(engine);
  }
  report_peak_memory(options);
  return 0;
}

}  // namespace banyan::app
