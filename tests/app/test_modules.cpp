// A scene pays only for the modules it switches on: `banyan check` and run.log list the task
// types a run creates, a hydro-only run creates no gravity task (so computes no multipoles), a
// gravity-only run no SPH task and no SPH field, and the bytes per particle of every module
// combination are those the stores allocate (the table of README.md, "Memory per particle").
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <filesystem>
#include <fstream>
#include <map>
#include <regex>
#include <set>
#include <sstream>

#include "particles/particle_store.h"
#include "scene/scene.h"
#include "support/test_support.h"

using namespace banyan::testing;
namespace fs = std::filesystem;

namespace {

std::string banyan_cli(const std::string& args, int& status) {
  std::string out;
  status = run_command(banyan_exe() + " " + args, &out);
  return out;
}

/// The words after "task types:" in a scene summary.
std::set<std::string> task_types_in(const std::string& summary) {
  std::set<std::string> out;
  const auto at = summary.find("task types:");
  if (at == std::string::npos) return out;
  std::istringstream line(summary.substr(at + 11, summary.find('\n', at) - at - 11));
  for (std::string w; line >> w;) out.insert(w);
  return out;
}

bool any_starts_with(const std::set<std::string>& names, const std::string& prefix) {
  for (const auto& n : names)
    if (n.rfind(prefix, 0) == 0) return true;
  return false;
}

/// Task types that ran, from the tasks_STEP_PHASE.csv files of a run (Scheduler:dump_tasks).
std::set<std::string> task_types_run(const fs::path& dir) {
  std::set<std::string> out;
  for (const auto& entry : fs::directory_iterator(dir)) {
    if (entry.path().filename().string().rfind("tasks_", 0) != 0) continue;
    std::ifstream in(entry.path());
    std::string line;
    std::getline(in, line);  // header
    while (std::getline(in, line)) out.insert(line.substr(0, line.find(',')));
  }
  return out;
}

std::string read_text(const fs::path& f) {
  std::ifstream in(f);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

std::string scene(const std::string& name) { return source_path("inputs/" + name).string(); }

}  // namespace

BOOST_AUTO_TEST_CASE(check_lists_the_task_types_of_the_modules_on) {
  int st;
  // Hydro only: SPH tasks (the limiter's with individual steps), no gravity task.
  auto out = banyan_cli("check " + scene("sedov_3d.yml") + " -P InitialConditions:n:8", st);
  BOOST_TEST(st == 0, out);
  auto types = task_types_in(out);
  for (const char* t :
       {"drift", "init_forces", "kick2", "timestep", "kick1", "sph_density", "sph_ghost", "sph_force",
        "sph_limiter"})
    BOOST_TEST(types.count(t) == 1u, t << " in " << out);
  BOOST_TEST(!any_starts_with(types, "grav"), out);
  BOOST_TEST(!types.count("external_gravity"), out);
  // Gravity only: the tree's two task types, no SPH task.
  out = banyan_cli("check " + scene("plummer.yml") + " -P InitialConditions:n:100", st);
  BOOST_TEST(st == 0, out);
  types = task_types_in(out);
  BOOST_TEST(types.count("grav_multipoles") == 1u, out);
  BOOST_TEST(types.count("grav_walk") == 1u, out);
  BOOST_TEST(!any_starts_with(types, "sph"), out);
  // The direct solver's, global steps (no limiter, a global time-step task), an external potential.
  out = banyan_cli(
      "check " + scene("evrard.yml") +
          " -P InitialConditions:n:100 -P Gravity:solver:direct -P TimeIntegration:global_timestep:true"
          " -P ExternalPotential:point_mass:true",
      st);
  BOOST_TEST(st == 0, out);
  types = task_types_in(out);
  for (const char* t :
       {"grav_gather", "grav_direct", "sph_density", "global_timestep", "external_gravity"})
    BOOST_TEST(types.count(t) == 1u, t << " in " << out);
  BOOST_TEST(!types.count("sph_limiter"), out);
  BOOST_TEST(!types.count("grav_multipoles"), out);
}

BOOST_AUTO_TEST_CASE(a_run_creates_only_the_tasks_of_its_modules) {
  // The task types that actually ran (Scheduler:dump_tasks writes every task of every step)
  // are among those the summary at the top of run.log lists, and only the modules' own.
  int st;
  const auto hydro = scratch_dir("modules_hydro_only");
  auto out =
      banyan_cli("run " + scene("sedov_3d.yml") + " --quiet --threads 1 --output " + hydro.string() +
                     " -P InitialConditions:n:8 -P TimeIntegration:time_end:0.002 -P Scheduler:dump_tasks:1"
                     " -P Snapshots:delta_time:1",
                 st);
  BOOST_TEST(st == 0, out);
  const auto log = read_text(hydro / "run.log");
  BOOST_TEST(log.find("bytes/particle") != std::string::npos, log);  // the scene summary heads run.log
  const auto listed = task_types_in(log);
  auto ran = task_types_run(hydro);
  BOOST_TEST(ran.count("sph_density") == 1u);
  BOOST_TEST(ran.count("sph_force") == 1u);
  for (const auto& t : ran) BOOST_TEST(listed.count(t) == 1u, t << " ran but is not in run.log's summary");
  // Hydro only: no multipoles built, no tree walked, no gravity field allocated.
  BOOST_TEST(!any_starts_with(ran, "grav"));
  BOOST_TEST(log.find("Potential") == std::string::npos, log);

  const auto gravity = scratch_dir("modules_gravity_only");
  out = banyan_cli("run " + scene("plummer.yml") + " --quiet --threads 1 --output " + gravity.string() +
                       " -P InitialConditions:n:200 -P TimeIntegration:time_end:0.3 -P Scheduler:dump_tasks:1"
                       " -P Snapshots:delta_time:1",
                   st);
  BOOST_TEST(st == 0, out);
  ran = task_types_run(gravity);
  BOOST_TEST(ran.count("grav_multipoles") == 1u);
  BOOST_TEST(ran.count("grav_walk") == 1u);
  BOOST_TEST(!any_starts_with(ran, "sph"));
  const auto glog = read_text(gravity / "run.log");
  BOOST_TEST(glog.find("SmoothingLength") == std::string::npos, glog);  // no SPH field
  BOOST_TEST(glog.find("PartType0 (gas): 0 particles") != std::string::npos, glog);
}

BOOST_AUTO_TEST_CASE(memory_per_particle_of_each_module_combination) {
  // Each combination's bytes per particle as `banyan check` prints them, against what the
  // stores actually allocate (the allocated blocks of 1000 particles, divided by 1000), and
  // against the fields each module owns. Writes the table README.md shows to
  // test_scratch/memory_per_particle/memory_per_particle.md.
  using banyan::particles::Field;
  struct Combination {
    std::string name, scene, overrides;
    banyan::scene::ModuleSet modules;
    int species;
  };
  auto set = [](bool hydro, bool gravity, bool tdv, bool conduction, bool external, bool tdc = false) {
    banyan::scene::ModuleSet m;
    m.hydro = hydro, m.self_gravity = gravity, m.time_dependent_viscosity = tdv, m.conduction = conduction,
    m.external_potential = external, m.time_dependent_conduction = tdc;
    return m;
  };
  const std::string no_tdv = " -P SPH:time_dependent_viscosity:false";
  const std::vector<Combination> combos = {
      {"gravity only (collisionless)", "plummer.yml", "", set(false, true, false, false, false), 1},
      {"hydro only", "evrard.yml", " -P Scene:self_gravity:false" + no_tdv,
       set(true, false, false, false, false), 0},
      {"hydro + gravity", "evrard.yml", no_tdv, set(true, true, false, false, false), 0},
      {"hydro + gravity + time-dependent viscosity (default)", "evrard.yml", "",
       set(true, true, true, false, false), 0},
      {"hydro + gravity + time-dependent viscosity + conduction", "evrard.yml", " -P SPH:conduction:true",
       set(true, true, true, true, false), 0},
      {"hydro + gravity + time-dependent viscosity + time-dependent conduction", "evrard.yml",
       " -P SPH:conduction:true -P SPH:time_dependent_conduction:true", set(true, true, true, true, false, true), 0},
      {"hydro + external potential (no self-gravity)", "evrard.yml",
       " -P Scene:self_gravity:false -P ExternalPotential:point_mass:true" + no_tdv,
       set(true, false, false, false, true), 0},
  };
  std::ostringstream table;
  table << "| modules | bytes/particle | fields beyond the 105 bytes every particle has |\n|---|---|---|\n";
  std::map<std::string, std::size_t> bytes;
  for (const auto& c : combos) {
    int st;
    const auto out = banyan_cli("check " + scene(c.scene) + " -P InitialConditions:n:100" + c.overrides, st);
    BOOST_TEST_REQUIRE(st == 0, out);
    std::smatch m;
    const std::regex re("PartType" + std::to_string(c.species) +
                        " \\([a-z]+\\): 100 particles, ([0-9]+) bytes/particle:([^\\n]*)");
    BOOST_TEST_REQUIRE(std::regex_search(out, m, re), c.name << ": " << out);
    const std::size_t printed = std::stoul(m[1]);
    // What the store allocates for 1000 particles of these modules.
    auto p = banyan::particles::Particles::for_modules(c.modules);
    auto& store = p.species[c.species];
    store.resize(1000);
    std::size_t allocated = 0;
    int sph_fields = 0;
    std::string extra;
    for (Field f : store.fields()) {
      allocated += store.bytes(f).size();
      const auto owner = banyan::particles::info(f).owner;
      if (owner == banyan::particles::Owner::hydro)
        ++sph_fields;
      else if (owner != banyan::particles::Owner::always)
        extra += ", " + std::string(banyan::particles::info(f).name);
    }
    extra = (sph_fields ? std::to_string(sph_fields) + " SPH fields" : std::string("-")) + extra;
    BOOST_TEST(printed * 1000 == allocated, c.name);
    bytes[c.name] = printed;
    table << "| " << c.name << " | " << printed << " | " << extra << " |\n";
  }
  const auto& b = bytes;
  // Every particle: coordinates, velocities, accelerations (3 x 24), mass, ID, two ticks (4 x 8),
  // a time bin (1): 105 bytes. Gravity adds the potential (8); SPH its 15 fields (145);
  // time-dependent viscosity alpha (8); conduction no field, its switch three (alpha_D, the
  // Laplacian sum, the neighbours' largest viscosity: 24); an external potential the
  // potential (8), which self-gravity shares.
  BOOST_TEST(b.at("gravity only (collisionless)") == 113u);
  BOOST_TEST(b.at("hydro only") == 250u);
  BOOST_TEST(b.at("hydro + gravity") == b.at("hydro only") + 8);
  BOOST_TEST(b.at("hydro + gravity + time-dependent viscosity (default)") == b.at("hydro + gravity") + 8);
  BOOST_TEST(b.at("hydro + gravity + time-dependent viscosity + conduction") ==
             b.at("hydro + gravity + time-dependent viscosity (default)"));
  BOOST_TEST(b.at("hydro + gravity + time-dependent viscosity + time-dependent conduction") ==
             b.at("hydro + gravity + time-dependent viscosity (default)") + 24);
  BOOST_TEST(b.at("hydro + external potential (no self-gravity)") == b.at("hydro + gravity"));
  const auto dir = scratch_dir("memory_per_particle");
  std::ofstream(dir / "memory_per_particle.md") << table.str();
  BOOST_TEST_MESSAGE("memory per particle:\n" << table.str());
}

namespace {
/// Rows of a CSV file after its header, split at commas.
std::vector<std::vector<std::string>> csv_rows(const fs::path& f) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream in(f);
  std::string line;
  std::getline(in, line);
  while (std::getline(in, line)) {
    std::vector<std::string> row;
    std::stringstream ss(line);
    for (std::string cell; std::getline(ss, cell, ',');) row.push_back(cell);
    rows.push_back(row);
  }
  return rows;
}
}  // namespace

BOOST_AUTO_TEST_CASE(a_task_dump_holds_each_graphs_edges_and_the_passes_between_graphs) {
  // What tests/bench/task_profile.py predicts speed-ups from: with the records of every graph
  // (drift graphs too), its edges, against which the records must agree (every dependency's
  // first task ended before the second started; writers of one resource never overlap), and
  // the passes outside the graphs (Scheduler::for_each) of each dumped step.
  int st;
  const auto dir = scratch_dir("task_dump_edges");
  auto out = banyan_cli("run " + scene("sedov_3d.yml") + " --quiet --threads 2 --output " + dir.string() +
                            " -P InitialConditions:n:12 -P TimeIntegration:time_end:0.004 -P Scheduler:dump_tasks:1"
                            " -P Snapshots:delta_time:1",
                        st);
  BOOST_TEST(st == 0, out);
  int graphs = 0, dependencies = 0, drifts = 0, passes = 0;
  std::set<long long> dumped_steps;
  for (const auto& entry : fs::directory_iterator(dir)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind("edges_", 0) != 0) continue;
    const auto tasks = dir / ("tasks_" + name.substr(6));
    BOOST_REQUIRE_MESSAGE(fs::exists(tasks), name << " without its records");
    const auto records = csv_rows(tasks);
    ++graphs;
    drifts += name.find("_drift") != std::string::npos;
    dumped_steps.insert(std::stoll(name.substr(6)));
    std::map<long long, std::vector<std::size_t>> writers;
    for (const auto& e : csv_rows(entry.path())) {
      BOOST_REQUIRE(e.size() == 3u);
      const std::size_t a = std::stoull(e[1]);
      BOOST_REQUIRE_MESSAGE(a < records.size(), name << ": task " << a << " of " << records.size());
      if (e[0] == "dependency") {
        const std::size_t b = std::stoull(e[2]);
        BOOST_REQUIRE(b < records.size());
        BOOST_TEST(std::stoll(records[a][5]) <= std::stoll(records[b][4]), name << ": " << a << " -> " << b);
        ++dependencies;
      } else {
        BOOST_TEST(e[0] == "write");
        writers[std::stoll(e[2])].push_back(a);
      }
    }
    for (auto& [resource, ts] : writers) {
      std::sort(ts.begin(), ts.end(), [&](std::size_t x, std::size_t y) { return std::stoll(records[x][4]) < std::stoll(records[y][4]); });
      for (std::size_t k = 1; k < ts.size(); ++k)
        BOOST_TEST(std::stoll(records[ts[k - 1]][5]) <= std::stoll(records[ts[k]][4]), name << ": resource " << resource);
    }
  }
  BOOST_TEST(graphs > 0);
  BOOST_TEST(dependencies > 0);
  BOOST_TEST(drifts > 0);
  for (long long step : dumped_steps) {
    if (step == 0) continue;  // the initial forces, before the first step
    const auto f = dir / ("passes_" + std::to_string(step) + ".csv");
    BOOST_REQUIRE_MESSAGE(fs::exists(f), f);
    for (const auto& p : csv_rows(f)) {
      BOOST_REQUIRE(p.size() == 5u);
      BOOST_TEST(std::stoll(p[0]) <= std::stoll(p[1]));
      BOOST_TEST(std::stoll(p[2]) >= std::stoll(p[3]));  // the work holds its longest piece
      BOOST_TEST(std::stoull(p[4]) >= 1u);
      ++passes;
    }
  }
  BOOST_TEST(passes > 0);
}
