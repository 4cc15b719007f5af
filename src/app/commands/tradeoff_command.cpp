// banyan tradeoff: a scene over a grid of settings against a reference run; cost and errors of
// each setting in tradeoff.csv, error against cost with the Pareto front in tradeoff.png.
//
// Each setting runs as a child process of this binary (`banyan run` into DIR/<index>/), not in
// this process: a setting that fails (exit 3, a time-step under dt_min) becomes a row that says
// so instead of ending the sweep; the peak memory of a fresh process is that setting's alone
// (VmHWM, which banyan run writes to run.log); and process-wide state (the SIMD target that
// Scheduler:simd selects, OpenMP's thread count) cannot carry over from one setting to the next.
// The errors come from what the runs wrote: snapshot_0000 (the first force computation, taken
// before the first kick), the last snapshot (time_end) and statistics.csv.
#include "app/commands/tradeoff.h"
#include "app/commands/tradeoff_outputs.h"

#include <fcntl.h>
#include <spawn.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <optional>
#include <sstream>
#include <thread>

#include "app/analytic/kelvin_helmholtz.h"
#include "app/analytic/profile_errors.h"
#include "app/commands/commands.h"
#include "app/commands/options.h"
#include "base/error.h"
#include "scene/parameters.h"
#include "scene/scene.h"

extern char** environ;

namespace banyan::app {
namespace tradeoff {

namespace fs = std::filesystem;

namespace {

// ---------------------------------------------------------------------------------------
// Running a setting
// ---------------------------------------------------------------------------------------

struct RunOutcome {
  int exit_code = -1;  ///< banyan run's exit code; -1 when it could not start or died by a signal
  double wall_s = kNaN;
  double cpu_s = kNaN;       ///< user + system CPU seconds of the run (all its threads)
  double rusage_mib = kNaN;  ///< wait4's ru_maxrss: a fallback for the peak memory
};

/// Runs `banyan run` (this binary) with `args`, stdout and stderr into `log`. It executes
/// /proc/self/exe, the very binary of this process: a rebuild that replaces the file during a
/// sweep changes no setting's program.
RunOutcome spawn_run(const std::vector<std::string>& args, const fs::path& log) {
  const std::string exe = "/proc/self/exe";
  std::error_code ec;
  const std::string name = fs::read_symlink(exe, ec).filename().string();
  std::vector<std::string> argv_s{ec ? std::string("banyan") : name.substr(0, name.find(' ')), "run"};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);

  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  RunOutcome out;
  const auto t0 = std::chrono::steady_clock::now();
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, exe.c_str(), &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) throw std::runtime_error("cannot start " + exe + " run: " + std::strerror(rc));
  int status = 0;
  rusage usage{};
  while (wait4(pid, &status, 0, &usage) < 0) {
    if (errno != EINTR) throw std::runtime_error(std::string("wait4: ") + std::strerror(errno));
  }
  out.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  out.rusage_mib = double(usage.ru_maxrss) / 1024.0;
  out.cpu_s = double(usage.ru_utime.tv_sec + usage.ru_stime.tv_sec) +
              1e-6 * double(usage.ru_utime.tv_usec + usage.ru_stime.tv_usec);
  out.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return out;
}

/// One row of tradeoff.csv.
struct Row {
  std::string index;  ///< grid index, or "reference"
  Setting setting;    ///< the varied keys' values of this run
  std::string overrides_text;
  std::string status = "ok";
  RunOutcome run;
  LogFacts log;
  Spread acc{kNaN, kNaN, kNaN};
  Drift drift;
  double l1_rho = kNaN, l1_v = kNaN;
  double kh_mode = kNaN, kh_mode_err = kNaN;
  FinalDifference ref_diff;
  bool pareto = false;
  double us_per_update() const { return log.updates > 0 ? run.wall_s / log.updates * 1e6 : kNaN; }
  double peak_mib() const { return std::isfinite(log.peak_mib) ? log.peak_mib : run.rusage_mib; }
};

/// The columns of tradeoff.csv after the knobs, with their meaning (--help prints them).
struct Column {
  const char* name;
  const char* meaning;
};
constexpr Column kColumns[] = {
    {"status", "ok, or why the run gave no results (its exit code; its output is DIR/<index>/banyan.out)"},
    {"wall_s", "wall-clock seconds of the whole run (start-up, ICs, every step, outputs)"},
    {"cpu_s", "user + system CPU seconds of the run, all threads (steadier than wall_s on a shared machine)"},
    {"steps", "number of steps to time_end"},
    {"updates",
     "particle-updates: every particle at the first force computation plus each step's active ones"},
    {"us_per_update", "wall_s / updates in microseconds"},
    {"peak_rss_mib", "peak resident memory of the run's process (VmHWM), MiB"},
    {"particle_mib", "memory of the particle stores' fields (the scene summary), MiB"},
    {"acc_err_median", "median over particles of |a - a_ref| / |a_ref| at the first force computation"},
    {"acc_err_p99", "99th percentile of the same"},
    {"acc_err_max", "largest of the same"},
    {"energy_drift", "max over statistics.csv rows of |e_tot(t) - e_tot(0)| / |e_tot(0)|"},
    {"energy_drift_end", "the same at time_end"},
    {"l1_rho",
     "mean |rho - rho_exact| at time_end where the problem has a solution (sod, sedov, noh, gresho)"},
    {"l1_v", "mean |v - v_exact| (vector) at time_end, same particles"},
    {"kh_mode", "Kelvin-Helmholtz mode amplitude M at time_end (McNally et al. 2012, eqs. 6-9; kelvin_helmholtz)"},
    {"kh_mode_err", "|M - M_ref| / M_ref against their 4096^2 reference at time_end (t <= 1.5)"},
    {"ref_l1_rho", "sum |rho - rho_ref| / sum rho_ref at time_end over matched ParticleIDs"},
    {"ref_l1_pos", "mean |x - x_ref| at time_end over matched IDs, in units of the reference's rms radius"},
    {"pareto", "1 for the settings on the Pareto front of (the --cost column, the --error column)"},
};

std::string number(double x) {
  if (!std::isfinite(x)) return "nan";
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.6g", x);
  return buf;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

double error_of(const Row& r, const std::string& column) {
  if (column == "acc_err_median") return r.acc.median;
  if (column == "acc_err_p99") return r.acc.p99;
  if (column == "acc_err_max") return r.acc.max;
  if (column == "energy_drift") return r.drift.max;
  if (column == "energy_drift_end") return r.drift.end;
  if (column == "l1_rho") return r.l1_rho;
  if (column == "l1_v") return r.l1_v;
  if (column == "kh_mode_err") return r.kh_mode_err;
  if (column == "ref_l1_rho") return r.ref_diff.rho;
  return r.ref_diff.pos;
}

constexpr const char* kErrorColumns[] = {"acc_err_median", "acc_err_p99",      "acc_err_max",
                                         "energy_drift",   "energy_drift_end", "l1_rho",
                                         "l1_v",           "kh_mode_err",      "ref_l1_rho",
                                         "ref_l1_pos"};

void write_csv(const fs::path& file, const std::vector<Knob>& knobs, const std::vector<Row>& rows) {
  std::ostringstream os;
  os << "index";
  for (const auto& k : knobs) os << "," << k.name();
  for (const auto& c : kColumns) os << "," << c.name;
  os << ",overrides\n";
  for (const auto& r : rows) {
    os << r.index;
    for (const auto& [key, value] : r.setting) os << "," << csv_field(value);
    os << "," << csv_field(r.status) << "," << number(r.run.wall_s) << "," << number(r.run.cpu_s) << ","
       << r.log.steps << "," << number(r.log.updates) << "," << number(r.us_per_update()) << ","
       << number(r.peak_mib()) << "," << number(r.log.particle_mib) << "," << number(r.acc.median) << ","
       << number(r.acc.p99) << "," << number(r.acc.max) << "," << number(r.drift.max) << ","
       << number(r.drift.end) << "," << number(r.l1_rho) << "," << number(r.l1_v) << ","
       << number(r.kh_mode) << "," << number(r.kh_mode_err) << ","
       << number(r.ref_diff.rho) << "," << number(r.ref_diff.pos) << "," << (r.pareto ? 1 : 0) << ","
       << csv_field(r.overrides_text) << "\n";
  }
  const auto tmp = fs::path(file.string() + ".tmp");
  std::ofstream(tmp) << os.str();
  fs::rename(tmp, file);
}

/// jobscripts/plot_tradeoff.py: from the source tree this binary was built from, or next to it.
std::optional<fs::path> plot_script() {
  std::vector<fs::path> candidates;
#ifdef BANYAN_JOBSCRIPTS_DIR
  candidates.emplace_back(fs::path(BANYAN_JOBSCRIPTS_DIR) / "plot_tradeoff.py");
#endif
  std::error_code ec;
  const auto exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec)
    candidates.push_back(exe.parent_path().parent_path().parent_path() / "jobscripts" / "plot_tradeoff.py");
  for (const auto& c : candidates)
    if (fs::exists(c)) return c;
  return std::nullopt;
}

/// Quotes `s` for /bin/sh.
std::string shell_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("'\\''") : std::string(1, c);
  return out + "'";
}

const char* kHelp =
    "usage: banyan tradeoff SCENE.yml --vary Section:key=v1,v2,... [--vary ...]\n"
    "                       [--reference Section:key=value ...] [-P Section:key:value ...]\n"
    "                       --output DIR [--threads N] [--error COLUMN] [--cost wall_s|cpu_s]\n"
    "  Runs SCENE over the grid of settings (the cartesian product of the --vary values) and once\n"
    "  with the --reference settings, each as 'banyan run' into DIR/<index>/ (DIR/reference/), one\n"
    "  after the other, and writes DIR/tradeoff.csv (one row per run: the settings, cost and errors)\n"
    "  and DIR/tradeoff.png (every error against the --cost column, the Pareto front marked; drawn by\n"
    "  jobscripts/plot_tradeoff.py when /usr/bin/python3 has matplotlib).\n"
    "  --vary S:k=v1,v2    a knob and its values (repeatable; any scene key: Gravity:theta,\n"
    "                      Gravity:multipole_order, Gravity:opening, Gravity:max_relative_error,\n"
    "                      Gravity:mesh_side_length, Gravity:a_smooth, Gravity:r_cut_max,\n"
    "                      SPH:kernel, SPH:resolution_eta, SPH:CFL_condition,\n"
    "                      TimeIntegration:global_timestep, Scheduler:precision, Scheduler:simd, ...)\n"
    "  --reference S:k=v   a setting of the reference run (repeatable). Without any: Gravity:solver=direct\n"
    "                      and Scheduler:precision=double with self-gravity (periodic boxes, TreePM:\n"
    "                      Gravity:theta=0.2, multipole_order=4, a_smooth=3, mesh_side_length twice the\n"
    "                      finest run's, 48 to 256); with hydro, when\n"
    "                      SPH:CFL_condition or TimeIntegration:global_timestep is varied,\n"
    "                      SPH:CFL_condition a quarter of the smallest one. Keys the reference does not\n"
    "                      set keep the scene's values (and -P's).\n"
    "  -P S:k:v            override a scene key in every run (repeatable)\n"
    "  --threads N         worker threads of each run (default: all cores)\n"
    "  --error COLUMN      the error of the Pareto column (default: acc_err_p99 with self-gravity, else\n"
    "                      l1_rho where the problem has a solution, kh_mode_err for Kelvin-Helmholtz,\n"
    "                      else ref_l1_rho, else ref_l1_pos)\n"
    "  --cost COLUMN       the cost of the Pareto front: wall_s (default) or cpu_s\n"
    "  Every run also gets -P Snapshots:units:internal -P Restarts:enable:false.\n"
    "  Columns of tradeoff.csv after index and the knobs:\n";

}  // namespace
}  // namespace tradeoff

int command_tradeoff(const std::vector<std::string>& args) {
  using namespace tradeoff;
  OptionReader opt(args, "tradeoff");
  std::string scene_file, output, error_column, cost_column = "wall_s";
  std::vector<std::string> overrides, vary_text, reference_text;
  int threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  while (!opt.done()) {
    auto a = opt.next();
    if (a == "--help" || a == "-h") {
      std::cout << kHelp;
      for (const auto& c : kColumns) std::printf("    %-15s %s\n", c.name, c.meaning);
      std::cout << "    overrides       the -P settings that make this row's run, beyond the scene and the "
                   "common -P\n";
      return 0;
    } else if (a == "--vary") {
      vary_text.push_back(opt.value(a));
    } else if (a == "--reference") {
      reference_text.push_back(opt.value(a));
    } else if (a == "-P") {
      overrides.push_back(opt.value(a));
    } else if (a == "--output" || a == "-o") {
      output = opt.value(a);
    } else if (a == "--threads") {
      threads = opt.int_value(a);
      if (threads < 1) throw InputError("--threads must be >= 1");
    } else if (a == "--error") {
      error_column = opt.value(a);
      if (std::find_if(std::begin(kErrorColumns), std::end(kErrorColumns),
                       [&](const char* c) { return error_column == c; }) == std::end(kErrorColumns)) {
        std::string list;
        for (const char* c : kErrorColumns) list += std::string(list.empty() ? "" : ", ") + c;
        throw InputError("--error " + error_column + ": not an error column; one of " + list);
      }
    } else if (a == "--cost") {
      cost_column = opt.value(a);
      if (cost_column != "wall_s" && cost_column != "cpu_s")
        throw InputError("--cost " + cost_column + ": one of wall_s, cpu_s");
    } else if (!a.empty() && a[0] == '-') {
      opt.unknown(a);
    } else if (scene_file.empty()) {
      scene_file = a;
    } else {
      throw InputError("more than one scene file given ('" + scene_file + "', '" + a + "')");
    }
  }
  if (scene_file.empty()) throw InputError(std::string("no scene file given\n") + kHelp);
  if (vary_text.empty()) throw InputError("nothing to vary: give at least one --vary Section:key=v1,v2");
  if (output.empty()) throw InputError("--output DIR is required");

  // Validate everything before the first run: the scene with the common -P, every knob and
  // every value, the reference.
  const auto base = scene::Scene::load(scene_file, overrides);
  std::vector<Knob> knobs;
  for (const auto& t : vary_text) {
    auto k = parse_knob(t, "--vary");
    for (const auto& other : knobs)
      if (other.name() == k.name())
        throw InputError("--vary " + k.name() + " given twice; list its values once, separated by commas");
    validate_knob(k, "--vary", scene_file, overrides);
    knobs.push_back(std::move(k));
  }
  std::vector<std::string> reference;
  for (const auto& t : reference_text) {
    auto k = parse_knob(t, "--reference");
    validate_knob(k, "--reference", scene_file, overrides);
    reference.push_back(k.name() + ":" + k.values[0]);
  }
  if (reference_text.empty()) {
    // The converged end of each varied knob: exact forces with self-gravity; with hydro and a
    // varied time-step knob, a quarter of the smallest Courant factor. Kernel and neighbour
    // number have no converged end: the scene's stay (the analytic L1 columns judge them).
    if (base.modules.self_gravity && base.boundary == scene::Boundary::periodic) {
      // Periodic (TreePM): no direct sum; the converged end of every TreePM knob instead: a
      // tight geometric tree at order 4, the split 3 mesh cells from the mesh scale (its error
      // ~1e-5, tests/gravity/test_periodic.cpp) on twice the finest mesh of the runs.
      long long mesh = base.params.get_int("Gravity", "mesh_side_length");
      for (const auto& k : knobs)
        if (k.name() == "Gravity:mesh_side_length")
          for (const auto& v : k.values) mesh = std::max(mesh, std::stoll(v));
      reference.push_back("Gravity:opening:geometric");
      reference.push_back("Gravity:theta:0.2");
      reference.push_back("Gravity:multipole_order:4");
      reference.push_back("Gravity:a_smooth:3");
      // (At most 256^3: a mesh takes 88 N^3 bytes, 1.5 GB there.)
      reference.push_back("Gravity:mesh_side_length:" + std::to_string(std::max(48LL, std::min(2 * mesh, 256LL))));
      reference.push_back("Scheduler:precision:double");
    } else if (base.modules.self_gravity) {
      reference.push_back("Gravity:solver:direct");
      reference.push_back("Scheduler:precision:double");
    }
    double cfl = base.params.get_real("SPH", "CFL_condition");
    bool steps_varied = false;
    for (const auto& k : knobs) {
      if (k.name() == "TimeIntegration:global_timestep") steps_varied = true;
      if (k.name() != "SPH:CFL_condition") continue;
      steps_varied = true;
      for (const auto& v : k.values) cfl = std::min(cfl, std::stod(v));
    }
    if (base.modules.hydro && steps_varied) {
      std::ostringstream text;
      text.precision(6);
      text << cfl / 4;
      reference.push_back("SPH:CFL_condition:" + text.str());
    }
  }
  // The outputs the comparisons read, and no checkpoints (they cost time and disk here).
  const std::vector<std::string> forced{"Snapshots:units:internal", "Restarts:enable:false"};
  const auto settings = grid(knobs);
  {
    // The reference together with the common -P and the forced keys must make a valid scene.
    auto with = overrides;
    with.insert(with.end(), reference.begin(), reference.end());
    with.insert(with.end(), forced.begin(), forced.end());
    try {
      scene::Scene::load(scene_file, with);
    } catch (const InputError& e) {
      throw InputError(std::string("the reference run: ") + e.what());
    }
  }
  if (error_column.empty()) {
    const auto gen = base.params.get_string("InitialConditions", "generator");
    const bool from_file = base.params.get_string_opt("InitialConditions", "file_name").has_value();
    if (base.modules.self_gravity)
      error_column = "acc_err_p99";
    else if (base.modules.hydro && !from_file && analytic::has_analytic_solution(gen, base.dimension))
      error_column = "l1_rho";
    else if (base.modules.hydro && !from_file && gen == "kelvin_helmholtz" && base.dimension == 2)
      error_column = "kh_mode_err";
    else
      error_column = base.modules.hydro ? "ref_l1_rho" : "ref_l1_pos";
  }

  const fs::path dir = output;
  fs::create_directories(dir);
  const std::string basename = base.params.get_string("Snapshots", "basename");
  const bool periodic = base.boundary == scene::Boundary::periodic;
  analytic::ProblemSettings problem;
  problem.generator = base.params.get_string_opt("InitialConditions", "file_name")
                          ? std::string()
                          : base.params.get_string("InitialConditions", "generator");
  if (base.modules.hydro) problem.gamma = base.params.get_real("SPH", "gamma");
  problem.energy = base.params.get_real("InitialConditions", "energy");

  auto run_one = [&](Row& row, const std::vector<std::string>& row_overrides, const fs::path& run_dir,
                     const std::string& label) {
    fs::remove_all(run_dir);
    fs::create_directories(run_dir);
    std::vector<std::string> a{scene_file, "--output", run_dir.string(), "--threads", std::to_string(threads),
                               "--quiet"};
    for (const auto& lists : {overrides, row_overrides, forced})
      for (const auto& o : lists) {
        a.push_back("-P");
        a.push_back(o);
      }
    for (const auto& o : row_overrides) {
      const auto c2 = o.find(':', o.find(':') + 1);
      row.overrides_text +=
          (row.overrides_text.empty() ? "" : " ") + o.substr(0, c2) + "=" + o.substr(c2 + 1);
    }
    std::cout << "banyan tradeoff: " << label << (row.overrides_text.empty() ? "" : ": " + row.overrides_text)
              << " ..." << std::flush;
    row.run = spawn_run(a, run_dir / "banyan.out");
    row.log = read_log(run_dir / "run.log");
    if (row.run.exit_code != 0) row.status = "exit " + std::to_string(row.run.exit_code);
    std::cout << " " << (row.status == "ok" ? "" : row.status + ", ") << number(row.run.wall_s) << " s"
              << std::endl;
  };

  // The varied keys' values each row ran with (the reference's included: its own or the scene's).
  auto setting_of = [&](const std::vector<std::string>& row_overrides) {
    auto with = overrides;
    with.insert(with.end(), row_overrides.begin(), row_overrides.end());
    // Through the scene, which resolves the defaults that depend on it (Scheduler:cell_split_size).
    const auto resolved = scene::Scene::from(scene::Parameters::from_file(scene_file, with));
    Setting s;
    for (const auto& k : knobs) {
      const auto v = resolved.params.get_string_opt(k.section, k.key);
      s.emplace_back(k.name(), v ? *v : std::string("default"));
    }
    return s;
  };

  std::cout << "banyan tradeoff: " << scene_file << ": " << settings.size() << " settings and a reference -> "
            << dir.string() << "\n";
  std::vector<Row> rows(settings.size() + 1);  // the reference first, then the grid
  Row& ref = rows.front();
  ref.index = "reference";
  ref.setting = setting_of(reference);
  run_one(ref, reference, dir / "reference", "reference");
  if (ref.status != "ok")
    throw NumericalError("the reference run failed (" + ref.status + "); see " +
                         (dir / "reference" / "banyan.out").string());
  const auto ref_snaps = snapshots_in(dir / "reference", basename);
  if (ref_snaps.empty()) throw std::runtime_error("the reference run wrote no snapshot");
  const Snapshot ref_first = read_snapshot(ref_snaps.front());
  const Snapshot ref_last = read_snapshot(ref_snaps.back());

  auto measure = [&](Row& row, const fs::path& run_dir) {
    row.drift = energy_drift(read_statistics(run_dir / "statistics.csv"));
    if (row.status != "ok") return;
    const auto snaps = snapshots_in(run_dir, basename);
    if (snaps.empty()) return;
    const Snapshot first = read_snapshot(snaps.front());
    const Snapshot last = snaps.size() > 1 ? read_snapshot(snaps.back()) : first;
    if (same_initial_conditions(first, ref_first)) {
      row.acc = acceleration_errors(first, ref_first);
      row.ref_diff = final_difference(last, ref_last, periodic);
    } else {
      std::cout << "banyan tradeoff: " << row.index
                << ": other initial conditions than the reference's: no particle-by-particle errors (nan)\n";
    }
    if (!problem.generator.empty() && last.n_gas > 0 && last.rho.size() == last.n_gas) {
      analytic::GasState gas;
      gas.time = last.time;
      gas.dimension = last.dimension;
      gas.box = last.box;
      gas.x.assign(last.x.begin(), last.x.begin() + static_cast<std::ptrdiff_t>(last.n_gas));
      gas.v.assign(last.v.begin(), last.v.begin() + static_cast<std::ptrdiff_t>(last.n_gas));
      gas.rho = last.rho;
      if (auto e = analytic::profile_errors(problem, gas)) {
        row.l1_rho = e->rho;
        row.l1_v = e->v;
      }
    }
    if (problem.generator == "kelvin_helmholtz" && last.dimension == 2 && last.n_gas > 0 &&
        last.h.size() == last.n_gas) {
      std::vector<double> x(last.n_gas), y(last.n_gas), vy(last.n_gas);
      for (std::size_t i = 0; i < last.n_gas; ++i) x[i] = last.x[i][0], y[i] = last.x[i][1], vy[i] = last.v[i][1];
      row.kh_mode = analytic::kh_mode_amplitude(x, y, vy, last.h);
      if (auto ref_mode = analytic::kh_reference_mode(last.time))
        row.kh_mode_err = std::fabs(row.kh_mode - *ref_mode) / *ref_mode;
    }
  };
  measure(ref, dir / "reference");

  for (std::size_t i = 0; i < settings.size(); ++i) {
    Row& row = rows[i + 1];
    row.index = std::to_string(i);
    std::vector<std::string> row_overrides;
    for (const auto& [key, value] : settings[i]) row_overrides.push_back(key + ":" + value);
    row.setting = settings[i];
    run_one(row, row_overrides, dir / row.index,
            "[" + std::to_string(i + 1) + "/" + std::to_string(settings.size()) + "]");
    measure(row, dir / row.index);
    // Partial results survive an interrupted sweep: the rows run so far.
    write_csv(dir / "tradeoff.csv", knobs,
              std::vector<Row>(rows.begin(), rows.begin() + std::ptrdiff_t(i) + 2));
  }

  std::vector<double> cost, err;
  for (std::size_t i = 1; i < rows.size(); ++i) {
    const bool ok = rows[i].status == "ok";
    cost.push_back(ok ? (cost_column == "cpu_s" ? rows[i].run.cpu_s : rows[i].run.wall_s) : kNaN);
    err.push_back(ok ? error_of(rows[i], error_column) : kNaN);
  }
  for (auto i : pareto_front(cost, err)) rows[i + 1].pareto = true;
  write_csv(dir / "tradeoff.csv", knobs, rows);

  std::size_t failed = 0;
  for (const auto& r : rows) failed += r.status != "ok";
  std::cout << "banyan tradeoff: wrote " << (dir / "tradeoff.csv").string() << " (" << rows.size() << " rows"
            << (failed ? ", " + std::to_string(failed) + " failed" : std::string()) << "; Pareto front in "
            << error_column << " against " << cost_column << ")" << std::endl;

  const std::string draw_args = " " + shell_quote((dir / "tradeoff.csv").string()) + " --error " +
                                error_column + " --cost " + cost_column + " -o " +
                                shell_quote((dir / "tradeoff.png").string());
  const auto script = plot_script();
  const bool python = fs::exists("/usr/bin/python3") &&
                      std::system("/usr/bin/python3 -c 'import matplotlib' >/dev/null 2>&1") == 0;
  if (script && python) {
    const int rc = std::system(("/usr/bin/python3 " + shell_quote(script->string()) + draw_args).c_str());
    if (rc != 0)
      std::cerr << "banyan tradeoff: warning: " << script->string() << " failed; the CSV is complete\n";
  } else {
    std::cout << "banyan tradeoff: to draw " << (dir / "tradeoff.png").string()
              << ", install python3-matplotlib and run: jobscripts/plot_tradeoff.py" << draw_args << "\n";
  }
  return 0;
}

}  // namespace banyan::app
