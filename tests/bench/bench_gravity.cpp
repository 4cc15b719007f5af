// Self-gravity cost and accuracy on the set-up of SWIFT's figures (../shared/PERF.md): a Plummer
// sphere (generator plummer, G = M = a = 1, seed 1), N = 10^5, Wendland C2 softening of
// Plummer-equivalent length 0.01, every particle active. A "step" is what the engine runs for
// self-gravity: the phase-1 tasks (grav_multipoles per top-level cell) and the phase-2 tasks
// (grav_walk per leaf, between an init task that zeroes the leaf's accumulators, as init_forces,
// and an end task), run by the Scheduler on 1 or 2 threads through the SelfGravity module itself.
//
//   bench_gravity [--n=N] [google benchmark flags]
//       BM_gravity_step/<setting>/threads:<T>: wall time per step (real time).
//   bench_gravity --csv=FILE [--n=N] [--reference=FILE]
//       The accuracy table: geometric theta 0.3/0.5/0.7/0.9 x orders 1-4 and adaptive
//       1e-2/1e-3/1e-4 (order 2); per setting the median, 99th percentile and largest relative
//       acceleration error |a - a_direct| / |a_direct| against direct summation (computed once
//       with OpenMP, kept in the reference file, default gravity_reference_N.bin), the time per
//       step on 1 and 2 threads, the time of phase 1 (multipoles), the process CPU time of each
//       step (what a machine shared with other work does not inflate; on 2 threads it includes
//       the idle thread's spinning) and the interactions per particle. Plot:
//       plot_gravity_accuracy.py.
// The adaptive criterion needs the previous step's accelerations: adaptive settings run one
// untimed step first (its geometric seed walk, then the adaptive walk), and the timed steps are
// later steps, as in a run.
#include <benchmark/benchmark.h>
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <string>
#include <unordered_map>
#include <vector>

#include "engine/scheduler.h"
#include "gravity/p2p.h"
#include "gravity/self_gravity.h"
#include "ics/initial_conditions.h"
#include "space/space.h"

namespace {

using namespace banyan;
using particles::Field;

std::size_t g_n = 100000;

scene::Scene plummer_scene(const std::vector<std::string>& overrides) {
  const std::string yaml =
      "Scene:\n  boundary: open\n  self_gravity: true\nPhysicalConstants:\n  G: 1\n"
      "TimeIntegration:\n  time_end: 1\nInitialConditions:\n  generator: plummer\n  n: " +
      std::to_string(g_n) + "\n  seed: 1\nGravity:\n  softening: wendland_c2\n  softening_length: 0.01\n";
  return scene::Scene::from(scene::Parameters::from_string(yaml, "bench_gravity", overrides));
}

/// The particles and the space, shared by every setting (positions never change).
struct Sphere {
  particles::Particles particles;
  space::Space space{space::SpaceSettings{}};
  std::vector<space::CellIndex> leaves;
  std::vector<std::uint8_t> cell_active;

  Sphere() {
    auto scene = plummer_scene({});
    particles = ics::load_initial_conditions(scene);
    space::SpaceSettings ss;
    ss.periodic = false;
    ss.cell_split_size = scene.cell_split_size;  // as the engine
    space = space::Space(ss);
    space.rebuild(particles, 0);
    cell_active.assign(space.cells().size(), 0);
    for (std::size_t c = 0; c < space.cells().size(); ++c) cell_active[c] = space.cells()[c].size() > 0;
    for (auto l : space.leaves())
      if (space.cells()[l].size()) leaves.push_back(l);
  }
  static Sphere& get() {
    static Sphere s;
    return s;
  }
};

/// One setting of the Gravity section, run as the engine runs the module.
class GravityStep {
 public:
  GravityStep(Sphere& sphere, const std::vector<std::string>& overrides, int threads)
      : sphere_(sphere), scene_(plummer_scene(overrides)), graph_(registry_) {
    module_ = std::make_unique<gravity::SelfGravity>(scene_, sphere_.particles, timeline_, nullptr);
    module_->register_task_types(registry_);
    init_ = registry_.register_type("init", [this](const engine::Task& t, int) {
      const auto& c = sphere_.space.cells()[t.ci];
      for (int s = 0; s < particles::kSpeciesCount; ++s) {
        auto& store = sphere_.particles.species[s];
        for (std::size_t i = c.first[s]; i < c.first[s] + c.count[s]; ++i) {
          for (int d = 0; d < 3; ++d) store.data<double>(Field::acceleration, d)[i] = 0;
          store.data<double>(Field::potential)[i] = 0;
        }
      }
    });
    end_ = registry_.register_type("end", [](const engine::Task&, int) {});
    module_->on_rebuild(sphere_.space);
    set_threads(threads);
  }
  void set_threads(int threads) { scheduler_ = std::make_unique<engine::Scheduler>(threads); }

  /// Wall times of one step (phase 1 and in all) and the process's CPU time in all.
  struct Times {
    double build = 0, total = 0, cpu = 0;
  };
  /// One step.
  Times step() {
    const auto& cells = sphere_.space.cells();
    const std::vector<engine::TaskId> none(cells.size(), -1);
    const double c0 = cpu_seconds();
    const auto t0 = std::chrono::steady_clock::now();
    graph_.clear();
    engine::StepTasks pre{graph_, sphere_.space, 0,    sphere_.leaves, sphere_.cell_active, {},
                          none,   none,          none, none,           false};
    module_->add_pre_force_tasks(pre);
    scheduler_->run(graph_);
    const auto t1 = std::chrono::steady_clock::now();
    graph_.clear();
    std::vector<engine::TaskId> begin(cells.size(), -1), end(cells.size(), -1);
    for (auto l : sphere_.leaves) {
      begin[l] = graph_.add_task(init_, l);
      end[l] = graph_.add_task(end_, l);
      graph_.add_dependency(begin[l], end[l]);
    }
    engine::StepTasks step{graph_, sphere_.space, 0,    sphere_.leaves, sphere_.cell_active, {},
                           begin,  end,           none, none,           false};
    module_->add_tasks(step);
    scheduler_->run(graph_);
    const auto t2 = std::chrono::steady_clock::now();
    return {std::chrono::duration<double>(t1 - t0).count(), std::chrono::duration<double>(t2 - t0).count(),
            cpu_seconds() - c0};
  }
  static double cpu_seconds() {
    timespec t{};
    clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &t);
    return double(t.tv_sec) + 1e-9 * double(t.tv_nsec);
  }
  const gravity::GravityTree& tree() const { return module_->tree(); }

 private:
  Sphere& sphere_;
  scene::Scene scene_;
  timestep::TimeLine timeline_;
  engine::TaskRegistry registry_;
  engine::TaskGraph graph_;
  std::unique_ptr<gravity::SelfGravity> module_;
  std::unique_ptr<engine::Scheduler> scheduler_;
  engine::TaskTypeId init_ = 0, end_ = 0;
};

struct Setting {
  std::string name;  ///< e.g. geometric_0.5_order2
  std::string opening;
  double parameter;
  int order;
  std::vector<std::string> overrides() const {
    std::ostringstream p;
    p << parameter;
    return {"Gravity:opening:" + opening, "Gravity:multipole_order:" + std::to_string(order),
            (opening == "adaptive" ? "Gravity:max_relative_error:" : "Gravity:theta:") + p.str()};
  }
};

std::vector<Setting> all_settings() {
  // Cheapest first, theta = 0.3 last (the table is written row by row).
  std::vector<Setting> out;
  for (double tol : {1e-2, 1e-3, 1e-4}) {
    std::ostringstream n;
    n << "adaptive_" << tol << "_order2";
    out.push_back({n.str(), "adaptive", tol, 2});
  }
  for (double theta : {0.9, 0.7, 0.5, 0.3})
    for (int order = 1; order <= 4; ++order) {
      std::ostringstream n;
      n << "geometric_" << theta << "_order" << order;
      out.push_back({n.str(), "geometric", theta, order});
    }
  return out;
}

void bm_gravity_step(benchmark::State& state, Setting setting) {
  GravityStep g(Sphere::get(), setting.overrides(), static_cast<int>(state.range(0)));
  g.step();  // warm-up; for adaptive, the first step (no previous accelerations)
  for (auto _ : state) {
    const auto t = g.step();
    state.SetIterationTime(t.total);
    state.counters["build_s"] = t.build;
  }
  state.counters["particles"] = double(g_n);
}

/// Direct-summation accelerations by particle ID (computed once, kept in `file`).
std::unordered_map<std::uint64_t, std::array<double, 3>> reference(const std::string& file) {
  const auto& s = Sphere::get().particles.collisionless();
  const std::size_t n = s.size();
  std::unordered_map<std::uint64_t, std::array<double, 3>> out;
  if (std::filesystem::exists(file)) {
    std::ifstream in(file, std::ios::binary);
    std::uint64_t id;
    std::array<double, 3> a;
    while (in.read(reinterpret_cast<char*>(&id), 8) && in.read(reinterpret_cast<char*>(a.data()), 24))
      out[id] = a;
    if (out.size() == n) return out;
    out.clear();
  }
  std::fprintf(stderr, "bench_gravity: direct summation of %zu particles (once)...\n", n);
  const std::span<const double> x{s.data<double>(Field::coordinates, 0), n},
      y{s.data<double>(Field::coordinates, 1), n}, z{s.data<double>(Field::coordinates, 2), n},
      m{s.data<double>(Field::masses), n};
  std::vector<std::array<double, 3>> a(n);
#pragma omp parallel for schedule(dynamic, 64)
  for (std::size_t i = 0; i < n; ++i) {
    const auto f =
        gravity::direct_field_at<gravity::WendlandC2>(x, y, z, m, 0.01, x[i], y[i], z[i], std::ptrdiff_t(i));
    a[i] = {f.ax, f.ay, f.az};
  }
  std::ofstream o(file, std::ios::binary);
  for (std::size_t i = 0; i < n; ++i) {
    const std::uint64_t id = s.data<std::uint64_t>(Field::particle_ids)[i];
    o.write(reinterpret_cast<const char*>(&id), 8);
    o.write(reinterpret_cast<const char*>(a[i].data()), 24);
    out[id] = a[i];
  }
  return out;
}

int accuracy_table(const std::string& csv, const std::string& reference_file) {
  const auto ref = reference(reference_file);
  std::ofstream out(csv);
  out << "opening,parameter,order,median,p99,max,seconds_1thread,seconds_2threads,build_seconds_2threads,"
         "cpu_seconds_1thread,cpu_seconds_2threads,p2p_per_particle,m2p_per_particle\n";
  for (const auto& setting : all_settings()) {
    GravityStep g(Sphere::get(), setting.overrides(), 2);
    if (setting.opening == "adaptive") g.step();  // the first step (seed and walk) gives |a_old|
    const auto two = g.step();
    g.set_threads(1);
    const auto before = g.tree().counters();
    const auto one = g.step();
    const auto after = g.tree().counters();
    const auto& s = Sphere::get().particles.collisionless();
    std::vector<double> e;
    for (std::size_t i = 0; i < s.size(); ++i) {
      const auto& r = ref.at(s.data<std::uint64_t>(Field::particle_ids)[i]);
      e.push_back(std::hypot(s.data<double>(Field::acceleration, 0)[i] - r[0],
                             s.data<double>(Field::acceleration, 1)[i] - r[1],
                             s.data<double>(Field::acceleration, 2)[i] - r[2]) /
                  std::hypot(r[0], r[1], r[2]));
    }
    std::sort(e.begin(), e.end());
    const double targets = double(after.targets - before.targets);
    char line[512];
    std::snprintf(line, sizeof line, "%s,%g,%d,%.3e,%.3e,%.3e,%.4f,%.4f,%.4f,%.4f,%.4f,%.1f,%.1f\n",
                  setting.opening.c_str(), setting.parameter, setting.order, e[e.size() / 2],
                  e[std::size_t(0.99 * double(e.size() - 1))], e.back(), one.total, two.total, two.build,
                  one.cpu, two.cpu, double(after.p2p - before.p2p) / targets,
                  double(after.m2p - before.m2p) / targets);
    out << line << std::flush;
    std::fputs(line, stdout);
    std::fflush(stdout);
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  std::string csv, reference_file;
  std::vector<char*> rest = {argv[0]};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--csv=", 0) == 0)
      csv = a.substr(6);
    else if (a.rfind("--n=", 0) == 0)
      g_n = std::stoul(a.substr(4));
    else if (a.rfind("--reference=", 0) == 0)
      reference_file = a.substr(12);
    else
      rest.push_back(argv[i]);
  }
  if (!csv.empty())
    return accuracy_table(
        csv, reference_file.empty() ? "gravity_reference_" + std::to_string(g_n) + ".bin" : reference_file);
  for (const auto& s : all_settings())
    benchmark::RegisterBenchmark(("BM_gravity_step/" + s.name).c_str(), bm_gravity_step, s)
        ->ArgName("threads")
        ->Arg(1)
        ->Arg(2)
        ->Iterations(1)
        ->UseManualTime()
        ->Unit(benchmark::kSecond);
  int n = static_cast<int>(rest.size());
  benchmark::Initialize(&n, rest.data());
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
