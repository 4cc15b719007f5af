// The banyan program under mpirun: every rank ends with the same exit code, the message is
// printed once (naming the rank that found it), and nothing hangs (each command runs under
// `timeout`, so a hang fails the test instead of blocking the suite).
#define BOOST_TEST_MODULE mpi
#include <boost/test/unit_test.hpp>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <iterator>
#include <regex>
#include <sstream>

#include "io/hdf5_file.h"
#include "io/snapshot.h"
#include "particles/particle_store.h"
#include "scene/scene.h"

#include "support/test_support.h"

using namespace banyan::testing;
namespace fs = std::filesystem;

namespace {

// mpirun as root needs Open MPI's two variables; --oversubscribe for more ranks than cores.
std::string mpirun(int ranks, const std::string& args, int& status) {
  std::string out;
  const std::string cmd = "OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 timeout 120 " +
                          std::string(BANYAN_MPIEXEC) + " --oversubscribe -np " + std::to_string(ranks) + " " +
                          banyan_exe() + " " + args;
  status = run_command(cmd, &out);
  return out;
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (auto at = text.find(what); at != std::string::npos; at = text.find(what, at + what.size())) ++n;
  return n;
}

}  // namespace

BOOST_AUTO_TEST_CASE(one_rank_under_mpirun_runs_as_without_it) {
  auto dir = scratch_dir("mpi_one_rank");
  int st;
  auto out = mpirun(1, "run " + source_path("inputs/sedov_3d.yml").string() +
                           " -P InitialConditions:n:8 -P TimeIntegration:time_end:0.001 --quiet --output " +
                           (dir / "out").string(),
                    st);
  BOOST_TEST(st == 0, out);
  BOOST_TEST(fs::exists(dir / "out" / "snapshot_0000.hdf5"));
  out = mpirun(2, "--version", st);
  BOOST_TEST(st == 0, out);
  BOOST_TEST(count(out, "MPI: 2 rank(s)") == 1, out);
}

namespace {

/// `banyan run SCENE ARGS` on one process (no mpirun) into dir/name.
int run_one(const std::string& scene, const std::string& args, const fs::path& out, std::string& log) {
  return run_command("timeout 300 " + banyan_exe() + " run " + scene + " " + args + " --quiet --threads 1 --output " +
                         out.string(),
                     &log);
}

/// The snapshots of two output folders compared by h5diff (exit 0: every dataset and attribute
/// equal); returns how many there were, 0 when the folders' snapshot lists differ.
int same_snapshots(const fs::path& a, const fs::path& b, std::string& why, bool except_parameters = false) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(a))
    if (e.path().extension() == ".hdf5") names.push_back(e.path().filename().string());
  std::sort(names.begin(), names.end());
  for (const auto& n : names) {
    if (!fs::exists(b / n)) {
      why = (b / n).string() + " is missing";
      return 0;
    }
    std::string out;
    // (A restarted run's /Parameters differ in Restarts:* only.)
    const std::string exclude = except_parameters ? "--exclude-path /Parameters " : "";
    if (run_command("h5diff " + exclude + (a / n).string() + " " + (b / n).string(), &out) != 0) {
      why = n + " differs: " + out.substr(0, 2000);
      return 0;
    }
  }
  return int(names.size());
}

/// IDs of PartType0 in a snapshot, sorted.
std::vector<std::uint64_t> gas_ids(const fs::path& snapshot) {
  const auto file = banyan::io::H5File::open(snapshot);
  const auto set = file.open_dataset("PartType0/ParticleIDs");
  std::vector<std::uint64_t> ids(set.shape().at(0));
  set.read_rows(0, ids.size(), ids.data());
  std::sort(ids.begin(), ids.end());
  return ids;
}

/// `banyan run SCENE ARGS` on `ranks` ranks, one thread each, into `out`: requires exit 0 and
/// returns its run.log.
std::string run_on_ranks(int ranks, const std::string& scene, const std::string& args, const fs::path& out) {
  int st;
  const auto output = mpirun(ranks, "run " + scene + " " + args + " --quiet --threads 1 --output " + out.string(), st);
  BOOST_TEST_REQUIRE(st == 0, output);
  std::ifstream in(out / "run.log");
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

/// Sorted `ids` are 1 .. n, each once (`what`: the snapshot, for the message).
void check_each_id_once(const std::vector<std::uint64_t>& ids, std::size_t n, const std::string& what) {
  BOOST_TEST_REQUIRE(ids.size() == n, what);
  for (std::size_t k = 0; k < ids.size(); ++k)
    if (ids[k] != k + 1) {
      BOOST_TEST(ids[k] == k + 1, what << ": ID " << k + 1 << " missing or duplicated");
      break;
    }
}

}  // namespace

BOOST_AUTO_TEST_CASE(hydrodynamics_on_2_and_3_ranks_writes_the_one_rank_snapshots_bit_for_bit) {
  // Scheduler:deterministic orders each cell's writers by insertion; with the particles of a
  // top cell in ID order, pairs oriented by top cell, and proxies kept equal to their owners'
  // particles (engine_domain.cpp), every sum is added in the same order on any number of
  // ranks: the snapshots are the same bits, which h5diff checks dataset by dataset.
  // Sedov: a blast (a time-step hierarchy several bins deep, the limiter waking neighbours across rank
  // boundaries, a rebuild nearly every step); Gresho: a vortex with velocities from the start
  // (the first step's predicted velocities of proxies); Sod in 1D (a slab decomposition).
  struct Case {
    std::string scene, args;
  };
  const std::vector<Case> cases = {
      {"inputs/sedov_3d.yml", "-P InitialConditions:n:16 -P TimeIntegration:time_end:0.01 -P Snapshots:delta_time:0.005"},
      // The conduction switch: each owner advances its particles' alpha_D (the closing kick), the
      // proxies take it with the force loop's fields; the snapshots hold it (DiffusionParameters).
      {"inputs/sedov_3d.yml", "-P InitialConditions:n:16 -P TimeIntegration:time_end:0.01 -P Snapshots:delta_time:0.005 "
                              "-P SPH:conduction:true -P SPH:time_dependent_conduction:true"},
      {"inputs/gresho_2d.yml", "-P InitialConditions:n:32 -P TimeIntegration:time_end:0.05 -P Snapshots:delta_time:0.025"},
      {"inputs/sod_1d.yml", "-P TimeIntegration:time_end:0.05 -P Snapshots:delta_time:0.025"},
      // Global time-steps: the ranks agree on the smallest bin.
      {"inputs/sod_1d.yml",
       "-P TimeIntegration:time_end:0.05 -P Snapshots:delta_time:0.025 -P TimeIntegration:global_timestep:true"},
      // Self-gravity: each rank builds the tree of its top cells; the others arrive as
      // top-level multipoles and, where a local walk may open them, whole (domain/top_exchange.h);
      // Evrard with SPH (geometric and adaptive opening), Plummer collisionless (tree and the
      // direct sum, which holds a copy of every particle on every rank).
      {"inputs/evrard.yml", "-P InitialConditions:n:2000 -P TimeIntegration:time_end:0.2 -P Snapshots:delta_time:0.1"},
      {"inputs/evrard.yml", "-P InitialConditions:n:2000 -P TimeIntegration:time_end:0.1 -P Snapshots:delta_time:0.05 "
                            "-P Gravity:opening:adaptive"},
      // Adaptive softening: the gas supports in the foreign cells' particles and summaries, the
      // correction term in the proxies' force-loop fields.
      {"inputs/evrard.yml", "-P InitialConditions:n:2000 -P TimeIntegration:time_end:0.1 -P Snapshots:delta_time:0.05 "
                            "-P Gravity:adaptive_softening:true"},
      {"inputs/plummer.yml", "-P InitialConditions:n:1000 -P TimeIntegration:time_end:0.5 -P Snapshots:delta_time:0.25"},
      {"inputs/plummer.yml", "-P InitialConditions:n:1000 -P TimeIntegration:time_end:0.25 -P Snapshots:delta_time:0.125 "
                             "-P Gravity:solver:direct"},
      // Periodic self-gravity (TreePM): the ranks' meshes summed in fixed point (the same bits
      // as one rank's), the short-range tree across ranks at the nearest images.
      {"inputs/jeans.yml", "-P InitialConditions:n:12 -P InitialConditions:amplitude:0.05 -P TimeIntegration:time_end:0.1 "
                           "-P Snapshots:delta_time:0.05"},
  };
  auto dir = scratch_dir("mpi_bitwise");
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const auto& c = cases[k];
    const std::string args = c.args + " -P Scheduler:deterministic:true -P Restarts:enable:false";
    std::string log;
    const auto one = dir / ("one_" + std::to_string(k));
    BOOST_TEST_REQUIRE(run_one(source_path(c.scene).string(), args, one, log) == 0, log);
    for (int ranks : {2, 3}) {
      const auto many = dir / ("ranks" + std::to_string(ranks) + "_" + std::to_string(k));
      const std::string text = run_on_ranks(ranks, source_path(c.scene).string(), args, many);
      std::string why;
      const int n = same_snapshots(one, many, why);
      BOOST_TEST(n >= 3, c.scene << " on " << ranks << " ranks: " << why);
      // The partition is in run.log: every rank got particles.
      BOOST_TEST(count(text, "partition: ") >= 1, text);
      if (c.scene == "inputs/plummer.yml" && c.args.find("direct") == std::string::npos) {
        // The tree solver did not copy every foreign top cell: some were accepted at the top
        // level from their multipole alone (and the snapshots above are still the same bits).
        const std::regex line(R"(received whole (\d+) of (\d+) summarised)");
        long long received = 0, summarised = 0;
        for (std::sregex_iterator it(text.begin(), text.end(), line), end; it != end; ++it)
          received += std::stoll((*it)[1]), summarised += std::stoll((*it)[2]);
        BOOST_TEST(summarised > 0, text);
        BOOST_TEST(received < summarised, text);
      }
    }
  }
}

BOOST_AUTO_TEST_CASE(particles_crossing_rank_boundaries_every_step_are_kept_once_each) {
  // A periodic box of uniform gas in bulk motion: every particle crosses top cells, and so
  // rank boundaries, in a few steps; each rebuild migrates them. Uniform, the gas stays
  // uniform (Galilean invariance: the SPH forces see only velocity differences), so the final
  // state is also checked against the analytic one: every particle moved by v t.
  const std::string yaml = R"(Scene:
  dimension: 3
  boundary: periodic
  hydro: true
TimeIntegration:
  time_end: 0.5
  dt_max: 0.02
Snapshots:
  delta_time: 0.25
Statistics:
  delta_time: 0.1
SPH:
  gamma: 1.6666666666666667
Restarts:
  enable: false
)";
  auto dir = scratch_dir("mpi_migration");
  std::ofstream(dir / "bulk.yml") << yaml;
  const int n = 12;
  const double v[3] = {1.0, 0.5, 0.25};
  {
    banyan::particles::Particles p = banyan::particles::Particles::for_modules(
        banyan::scene::Scene::load((dir / "bulk.yml").string(), {"InitialConditions:generator:uniform"}).modules);
    auto& g = p.gas();
    g.resize(std::size_t(n) * n * n);
    using banyan::particles::Field;
    std::size_t i = 0;
    for (int a = 0; a < n; ++a)
      for (int b = 0; b < n; ++b)
        for (int c = 0; c < n; ++c, ++i) {
          const int ijk[3] = {a, b, c};
          for (int d = 0; d < 3; ++d) {
            g.data<double>(Field::coordinates, d)[i] = (ijk[d] + 0.5) / n;
            g.data<double>(Field::velocities, d)[i] = v[d];
          }
          g.data<double>(Field::masses)[i] = 1.0 / (n * n * n);
          g.data<double>(Field::smoothing_length)[i] = 1.2348 / n;
          g.data<double>(Field::internal_energy)[i] = 1.0;
          g.data<std::uint64_t>(Field::particle_ids)[i] = i + 1;
        }
    banyan::io::write_initial_conditions(dir / "bulk.hdf5", p, {1, 1, 1}, 3);
  }
  // (The SPH loops in double: the lattice's forces cancel to double's rounding, see the end.)
  const std::string args = "-P InitialConditions:file_name:" + (dir / "bulk.hdf5").string() +
                           " -P Scheduler:deterministic:true -P Scheduler:sph_precision:double";
  std::string log;
  BOOST_TEST_REQUIRE(run_one((dir / "bulk.yml").string(), args, dir / "one", log) == 0, log);
  for (int ranks : {2, 3}) {
    const auto out_dir = dir / ("ranks" + std::to_string(ranks));
    const std::string text = run_on_ranks(ranks, (dir / "bulk.yml").string(), args, out_dir);
    // Migration happened, more than once.
    BOOST_TEST(count(text, " particles migrated") >= 2, text);
    BOOST_TEST(text.find("rebuild at step 1: 0 particles migrated") == std::string::npos, text);
    for (const char* snap : {"snapshot_0001.hdf5", "snapshot_0002.hdf5"})
      check_each_id_once(gas_ids(out_dir / snap), std::size_t(n) * n * n, snap);
    std::string why;
    BOOST_TEST(same_snapshots(dir / "one", out_dir, why) == 3, why);
  }
  // The analytic state at t = 0.5: each particle at its lattice site moved by v t (wrapped).
  // A perfect lattice's SPH forces cancel to rounding (~1e-16 of one neighbour's term), so the
  // positions stay on it to far better than the 1e-9 allowed (a t^2 / 2 with a ~ 1e-13).
  const auto file = banyan::io::H5File::open(dir / "ranks3" / "snapshot_0002.hdf5");
  const auto id_set = file.open_dataset("PartType0/ParticleIDs");
  const std::size_t count_ids = id_set.shape().at(0);
  std::vector<std::uint64_t> ids(count_ids);
  std::vector<double> x(3 * count_ids);
  id_set.read_rows(0, count_ids, ids.data());
  file.open_dataset("PartType0/Coordinates").read_rows(0, count_ids, x.data());
  double worst = 0;
  for (std::size_t k = 0; k < count_ids; ++k) {
    const std::size_t i = ids[k] - 1;
    const std::size_t ijk[3] = {i / (n * n), (i / n) % n, i % n};
    for (int d = 0; d < 3; ++d) {
      double expected = (double(ijk[d]) + 0.5) / n + v[d] * 0.5;
      expected -= std::floor(expected);
      double diff = std::fabs(x[3 * k + d] - expected);
      worst = std::max(worst, std::min(diff, 1 - diff));
    }
  }
  BOOST_TEST(worst < 1e-9);
}

BOOST_AUTO_TEST_CASE(a_collapsing_sphere_empties_whole_top_cells_and_keeps_every_particle_once) {
  // A cold uniform sphere of collisionless particles (radius R = 1.5, mass 1, G = 1, centre
  // (2, 2, 2)) in an open box held at about [0, 4]^3 by 8 light particles at its corners (an
  // open box's grid follows the particles' bounds; each corner falls by 0.07 per coordinate by
  // the end, at |a| = G M / 12). It falls in, so the 6 x 6 x 6 top grid's outer layer of cells,
  // which holds the sphere's edge at t = 0 (x < 2/3 or x >= 10/3 in some coordinate), is empty
  // of it at t = 1.75. Free fall (Binney & Tremaine 2008, sec. 9.1): r / R = cos^2(b), t / t_ff
  // = (b + sin b cos b) / (pi / 2), t_ff = pi sqrt(R^3 / (8 G M)) = 2.04; at t = 1.75 (0.86 t_ff)
  // r / R = 0.45, so the sphere lies within [1.32, 2.68] (softening 0.02 changes it little),
  // while the outer layer of the end's grid (from ~0.07 to ~3.93) lies outside [0.9, 3.1]. The
  // particles cross rank boundaries on the way, ranks' cells empty, repartitions move cells:
  // the snapshots of 2 and 3 ranks are the one-rank run's bits (deterministic mode), each
  // holding every ID once.
  const std::string yaml = R"(Scene:
  dimension: 3
  boundary: open
  self_gravity: true
PhysicalConstants:
  G: 1.0
TimeIntegration:
  time_end: 1.75
  dt_max: 0.05
Snapshots:
  delta_time: 0.875
Statistics:
  delta_time: 0.25
Scheduler:
  cell_split_size: 32
  deterministic: true
Gravity:
  softening_length: 0.02
Restarts:
  enable: false
)";
  auto dir = scratch_dir("mpi_collapse");
  std::ofstream(dir / "collapse.yml") << yaml;
  const std::size_t n_sphere = 4000, n = n_sphere + 8;
  const double R = 1.5, centre = 2.0;
  {
    banyan::particles::Particles p = banyan::particles::Particles::for_modules(
        banyan::scene::Scene::load((dir / "collapse.yml").string(), {"InitialConditions:generator:plummer"}).modules);
    auto& c = p.collisionless();
    c.resize(n);
    using banyan::particles::Field;
    std::uint64_t state = 12345;  // splitmix64: the same points on every platform
    auto uniform = [&] {
      std::uint64_t z = (state += 0x9E3779B97F4A7C15ull);
      z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
      z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
      return double((z ^ (z >> 31)) >> 11) * 0x1.0p-53;
    };
    for (std::size_t i = 0; i < n;) {
      double x[3];
      if (i < n_sphere) {
        for (double& v : x) v = (2 * uniform() - 1) * R;
        if (x[0] * x[0] + x[1] * x[1] + x[2] * x[2] >= R * R) continue;
      } else {
        for (int d = 0; d < 3; ++d) x[d] = (((i - n_sphere) >> d) & 1 ? 1 : -1) * centre;
      }
      for (int d = 0; d < 3; ++d) {
        c.data<double>(Field::coordinates, d)[i] = centre + x[d];
        c.data<double>(Field::velocities, d)[i] = 0;
      }
      c.data<double>(Field::masses)[i] = i < n_sphere ? 1.0 / double(n_sphere) : 1e-9;
      c.data<std::uint64_t>(Field::particle_ids)[i] = i + 1;
      ++i;
    }
    banyan::io::write_initial_conditions(dir / "collapse.hdf5", p, {4, 4, 4}, 3);
  }
  const std::string args = "-P InitialConditions:file_name:" + (dir / "collapse.hdf5").string();
  // The sphere's particles outside [lo, hi]^3, and all the IDs, sorted.
  auto outer_and_ids = [&](const fs::path& snapshot, std::vector<std::uint64_t>& ids, double lo = 0.66,
                           double hi = 3.34) {
    const auto file = banyan::io::H5File::open(snapshot);
    const auto id_set = file.open_dataset("PartType1/ParticleIDs");
    ids.resize(id_set.shape().at(0));
    id_set.read_rows(0, ids.size(), ids.data());
    std::sort(ids.begin(), ids.end());
    std::vector<double> x(3 * ids.size());
    file.open_dataset("PartType1/Coordinates").read_rows(0, ids.size(), x.data());
    std::vector<std::uint64_t> unsorted(ids.size());
    id_set.read_rows(0, ids.size(), unsorted.data());
    std::size_t outer = 0;
    for (std::size_t k = 0; k < ids.size(); ++k) {
      if (unsorted[k] > n_sphere) continue;
      bool out = false;
      for (int d = 0; d < 3; ++d) out = out || x[3 * k + d] < lo || x[3 * k + d] >= hi;
      outer += out ? 1 : 0;
    }
    return outer;
  };
  std::string log;
  BOOST_TEST_REQUIRE(run_one((dir / "collapse.yml").string(), args, dir / "one", log) == 0, log);
  std::vector<std::uint64_t> ids;
  BOOST_TEST(outer_and_ids(dir / "one" / "snapshot_0000.hdf5", ids) > 100u);
  BOOST_TEST(outer_and_ids(dir / "one" / "snapshot_0002.hdf5", ids, 0.9, 3.1) == 0u);
  for (int ranks : {2, 3}) {
    const auto out_dir = dir / ("ranks" + std::to_string(ranks));
    const std::string text = run_on_ranks(ranks, (dir / "collapse.yml").string(), args, out_dir);
    BOOST_TEST(text.find("partition: 6x6x6 top cells") != std::string::npos, text);
    BOOST_TEST(count(text, " particles migrated") >= 1, text);
    for (const char* snap : {"snapshot_0000.hdf5", "snapshot_0001.hdf5", "snapshot_0002.hdf5"}) {
      outer_and_ids(out_dir / snap, ids);
      check_each_id_once(ids, n, snap);
    }
    std::string why;
    BOOST_TEST(same_snapshots(dir / "one", out_dir, why) == 3, why);
  }
}

BOOST_AUTO_TEST_CASE(without_deterministic_mode_ranks_change_only_rounding) {
  // Without Scheduler:deterministic the sums are added in another order on 3 ranks than on
  // one (and than on another run): results differ in the last bits, and a collapse (Evrard,
  // 2000 particles, to t = 0.8: 145 steps, most of the way to maximum compression) amplifies
  // the differences. The bounds lie between rounding and a real error. Rounding can also move
  // a particle into another time bin for part of the run (measured: repeated one-rank runs
  // alone, on a loaded machine, end with energies 2.5e-9 apart, their steps' active counts
  // differing; most runs agree to 1e-16): a particle's share of the integrator's energy error,
  // 8e-5 / 2000 = 4e-8, bounds what such a flip changes. So the total energy of the two runs
  // agrees to 1e-7 relative, far below a lost, duplicated or stale particle (~1/2000 of the
  // energy, 5e-4) and the integrator's own error by t = 0.8 (8e-5); momenta to 1e-9 of the mass
  // times the typical speed, and every snapshot holds every ID once.
  auto dir = scratch_dir("mpi_nondeterministic");
  const std::string scene = source_path("inputs/evrard.yml").string();
  const std::string args =
      "-P InitialConditions:n:2000 -P TimeIntegration:time_end:0.8 -P Snapshots:delta_time:0.4 -P Restarts:enable:false";
  std::string log;
  BOOST_TEST_REQUIRE(run_one(scene, args, dir / "one", log) == 0, log);
  run_on_ranks(3, scene, args, dir / "ranks3");
  for (const char* snap : {"snapshot_0000.hdf5", "snapshot_0001.hdf5", "snapshot_0002.hdf5"})
    check_each_id_once(gas_ids(dir / "ranks3" / snap), 2000, snap);
  // The last row of statistics.csv: e_tot (column 6), mom_x..z (7..9).
  auto last_row = [](const fs::path& csv) {
    std::ifstream in(csv);
    std::string line, last;
    while (std::getline(in, line))
      if (!line.empty()) last = line;
    std::vector<double> v;
    std::stringstream ss(last);
    for (std::string cell; std::getline(ss, cell, ',');) v.push_back(std::stod(cell));
    return v;
  };
  const auto a = last_row(dir / "one" / "statistics.csv"), b = last_row(dir / "ranks3" / "statistics.csv");
  BOOST_TEST_REQUIRE(a.size() >= 10u);
  BOOST_TEST_REQUIRE(b.size() == a.size());
  BOOST_TEST(a[1] == b[1]);  // the same time
  BOOST_TEST_MESSAGE("1 rank against 3: total energy " << std::setprecision(17) << a[6] << " against " << b[6]
                                                      << ", relative difference " << std::fabs(a[6] - b[6]) / std::fabs(a[6]));
  BOOST_TEST(std::fabs(a[6] - b[6]) < 1e-7 * std::fabs(a[6]), std::setprecision(17) << a[6] << " against " << b[6]);
  // Speeds reach ~1 (G M / R = 1): momenta equal to 1e-9 of M v.
  for (int k = 7; k <= 9; ++k) BOOST_TEST(std::fabs(a[k] - b[k]) < 1e-9, k << ": " << a[k] << " against " << b[k]);
}

BOOST_AUTO_TEST_CASE(repartitions_by_measured_task_time_change_who_computes_not_what) {
  // A threshold of 1e-6 repartitions after every step that updated nearly every particle (the
  // ranks' task times are never that equal). The new owners take over at the next rebuild the
  // cells need anyway, so the snapshots stay the one-rank ones bit for bit.
  auto dir = scratch_dir("mpi_repartition");
  const std::string scene = source_path("inputs/sedov_3d.yml").string();
  // (To t = 0.1: the top cells' headroom leaves four rebuilds in the run, the second and later
  // ones carrying the repartitions.)
  const std::string args = "-P InitialConditions:n:16 -P TimeIntegration:time_end:0.1 -P Snapshots:delta_time:0.05"
                           " -P Scheduler:deterministic:true -P Restarts:enable:false"
                           " -P Scheduler:repartition_threshold:1e-6";
  std::string log;
  BOOST_TEST_REQUIRE(run_one(scene, args, dir / "one", log) == 0, log);
  const std::string text = run_on_ranks(3, scene, args, dir / "three");
  BOOST_TEST(count(text, "repartition: ") >= 1, text);
  BOOST_TEST(count(text, "measured task time") >= 1, text);
  std::string why;
  BOOST_TEST(same_snapshots(dir / "one", dir / "three", why) == 3, why);
}

BOOST_AUTO_TEST_CASE(partitions_weigh_each_particle_once_by_its_owner_and_by_its_time_bin) {
  // Sedov 16^3 (4096 particles) on 2 ranks to t = 0.1 changes its top grid twice (5^3 -> 4^3 ->
  // 3^3 as the smoothing lengths grow): each partition's particles
  // per rank are the owners' own particles, summing to 4096 (the proxies a rank holds at a
  // rebuild are its neighbours' particles: counted too, they made the sums 6656 and the
  // boundary cells weigh twice), and from the second partition on the weights also count
  // each particle by how often its time bin is active.
  auto dir = scratch_dir("mpi_partition_weights");
  const std::string scene = source_path("inputs/sedov_3d.yml").string();
  const std::string text = run_on_ranks(2, scene,
                                        "-P InitialConditions:n:16 -P TimeIntegration:time_end:0.1 "
                                        "-P Snapshots:delta_time:0.05 -P Restarts:enable:false",
                                        dir / "two");
  const std::regex line(R"((re)?partition: .*particles per rank ([0-9.e+]+) ([0-9.e+]+);)");
  int partitions = 0, grids = 0;
  for (auto it = std::sregex_iterator(text.begin(), text.end(), line); it != std::sregex_iterator(); ++it) {
    ++partitions;
    const double sum = std::stod((*it)[2].str()) + std::stod((*it)[3].str());
    BOOST_TEST(sum == 4096.0, it->str());
    grids += it->str().find("particles by time bin") != std::string::npos;
  }
  BOOST_TEST(partitions >= 3, text);  // the first grid and two grid changes
  BOOST_TEST(grids >= 2, text);       // the first grid and the grid changes
}

BOOST_AUTO_TEST_CASE(a_checkpoint_resumes_on_any_number_of_ranks_as_if_the_run_had_not_stopped) {
  // Restarts:max_run_hours 1e-9 stops the run after its first step with a checkpoint (one part
  // per rank: each rank's particles and the tree of each of its top cells); the restart gives
  // every top cell, with its tree, to its owner under the new rank count and to the ranks that
  // hold it as a proxy. The cells, and so every sum, are those of the uninterrupted run: its
  // snapshots are the same bits (deterministic mode), whatever the rank counts before and after.
  auto dir = scratch_dir("mpi_restart");
  struct Case {
    std::string scene, args;
    int before, after;
  };
  const std::string sedov = "-P InitialConditions:n:16 -P TimeIntegration:time_end:0.02 -P Snapshots:delta_time:0.01";
  const std::vector<Case> cases = {
      {"inputs/sedov_3d.yml", sedov, 2, 3},
      {"inputs/sedov_3d.yml", sedov, 3, 1},
      {"inputs/sedov_3d.yml", sedov, 1, 2},  // a one-rank checkpoint (checkpoint.bin) on two ranks
      {"inputs/evrard.yml",
       "-P InitialConditions:n:2000 -P TimeIntegration:time_end:0.2 -P Snapshots:delta_time:0.1", 2, 3},
      // Periodic self-gravity: the mesh's mass unit is set again from the restored particles.
      {"inputs/jeans.yml",
       "-P InitialConditions:n:12 -P InitialConditions:amplitude:0.05 -P TimeIntegration:time_end:0.1 "
       "-P Snapshots:delta_time:0.05", 2, 3},
  };
  auto launch = [&](int ranks, const std::string& args, int& st) {
    if (ranks == 1) {
      std::string out;
      st = run_command("timeout 300 " + banyan_exe() + " " + args, &out);
      return out;
    }
    return mpirun(ranks, args, st);
  };
  for (std::size_t k = 0; k < cases.size(); ++k) {
    const auto& c = cases[k];
    const std::string scene = source_path(c.scene).string();
    const std::string args = c.args + " -P Scheduler:deterministic:true --quiet --threads 1";
    const auto ref = dir / ("ref_" + std::to_string(k)), run = dir / ("run_" + std::to_string(k));
    std::string log;
    BOOST_TEST_REQUIRE(run_one(scene, c.args + " -P Scheduler:deterministic:true -P Restarts:enable:false", ref, log) == 0,
                       log);
    int st;
    auto out = launch(c.before, "run " + scene + " " + args + " -P Restarts:max_run_hours:1e-9 --output " + run.string(), st);
    BOOST_TEST_REQUIRE(st == 0, out);
    BOOST_TEST_REQUIRE(!fs::exists(run / "snapshot_0001.hdf5"), "the first part should stop after one step");
    out = launch(c.after, "run " + scene + " " + args + " -P Restarts:max_run_hours:0 --restart " + run.string(), st);
    BOOST_TEST_REQUIRE(st == 0, out);
    std::string why;
    BOOST_TEST(same_snapshots(ref, run, why, true) == 3,
               c.scene << " " << c.before << " -> " << c.after << " ranks: " << why);
  }
}

BOOST_AUTO_TEST_CASE(a_non_finite_value_on_one_of_two_ranks_ends_the_job_with_exit_3) {
  // Two neighbours approach at 1e154 with u = 1e300 (as in tests/extremes/test_failures.cpp):
  // the viscous acceleration overflows in the force loop of step 0. With check_finite the rank
  // that computes it stops, and MPI_Abort ends the other rank, which would wait for it in the
  // next exchange, with the one-rank exit code (3) and the one-rank message; no hang (timeout
  // 120). (A NaN in the file itself is refused by the reader, exit 2.)
  auto dir = scratch_dir("mpi_nan");
  std::ofstream(dir / "nan.yml") << "Scene:\n  dimension: 3\n  boundary: periodic\n  hydro: true\n"
                                    "TimeIntegration:\n  time_end: 0.1\nScheduler:\n  check_finite: true\n"
                                    "Restarts:\n  enable: false\n";
  const int n = 8;
  {
    auto p = banyan::particles::Particles::for_modules(
        banyan::scene::Scene::load((dir / "nan.yml").string(), {"InitialConditions:generator:uniform"}).modules);
    auto& g = p.gas();
    g.resize(std::size_t(n) * n * n);
    using banyan::particles::Field;
    for (std::size_t i = 0; i < g.size(); ++i) {
      const std::size_t ijk[3] = {i / (n * n), (i / n) % n, i % n};
      for (int d = 0; d < 3; ++d) g.data<double>(Field::coordinates, d)[i] = (double(ijk[d]) + 0.5) / n;
      g.data<double>(Field::masses)[i] = 1.0 / (n * n * n);
      g.data<double>(Field::smoothing_length)[i] = 1.2348 / n;
      g.data<double>(Field::internal_energy)[i] = i == 300 || i == 301 ? 1e300 : 1.0;
      if (i == 300 || i == 301) g.data<double>(Field::velocities, 2)[i] = i == 300 ? 1e154 : -1e154;
      g.data<std::uint64_t>(Field::particle_ids)[i] = i + 1;
    }
    banyan::io::write_initial_conditions(dir / "nan.hdf5", p, {1, 1, 1}, 3);
  }
  const std::string args = "run " + (dir / "nan.yml").string() + " -P InitialConditions:file_name:" +
                           (dir / "nan.hdf5").string() + " --quiet --threads 1 --output " + (dir / "out").string();
  std::string one;
  BOOST_TEST(run_command("timeout 120 " + banyan_exe() + " " + args, &one) == 3, one);
  int st;
  auto out = mpirun(2, args, st);
  BOOST_TEST(st == 3, out);
  // The rank that stopped names the value, the particle and the task, as one rank does: the
  // overflow is in particle 301 or 302 or in a neighbour within the kernel support of them
  // (its force loop reads their pressures), written by a force task.
  const std::regex named(
      "non-finite [A-Za-z]+\\[[0-2]\\]=-?(inf|nan) of particle ID ([0-9]+) \\(PartType0\\) at step 0, t=0, "
      "written by task sph_force");
  auto near_the_pair = [&](const std::string& text) {
    std::smatch m;
    if (!std::regex_search(text, m, named)) return false;
    const std::size_t i = std::stoul(m[2]) - 1;  // IDs are index + 1
    const double support = 1.8257418583505538 * 1.2348 / n;  // cubic spline gamma_K h
    for (const std::size_t j : {std::size_t(300), std::size_t(301)}) {
      double r2 = 0;
      const std::size_t a[3] = {i / (n * n), (i / n) % n, i % n}, b[3] = {j / (n * n), (j / n) % n, j % n};
      for (int d = 0; d < 3; ++d) {
        double dx = std::fabs(double(a[d]) - double(b[d])) / n;
        dx = std::min(dx, 1 - dx);  // periodic unit box
        r2 += dx * dx;
      }
      if (r2 < support * support) return true;
    }
    return false;
  };
  BOOST_TEST(near_the_pair(one), one);
  BOOST_TEST(near_the_pair(out), out);
  BOOST_TEST(count(out, "of 2): ") >= 1, out);
}

BOOST_AUTO_TEST_CASE(commands_other_than_run_refuse_several_ranks_once_with_exit_2) {
  auto dir = scratch_dir("mpi_refused");
  int st;
  auto out = mpirun(2, "ic sedov -o " + (dir / "ics.hdf5").string(), st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(count(out, "runs on one process") == 1, out);
  BOOST_TEST(!fs::exists(dir / "ics.hdf5"));
}

BOOST_AUTO_TEST_CASE(bad_input_on_two_ranks_exits_2_with_one_message) {
  auto dir = scratch_dir("mpi_bad_input");
  int st;
  // A missing scene file.
  auto out = mpirun(2, "run " + (dir / "missing.yml").string(), st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(count(out, "missing.yml") == 1, out);
  BOOST_TEST(count(out, "(rank 0 of 2)") == 1, out);
  // A malformed scene: the key and the line named once.
  std::ofstream(dir / "bad.yml") << "Scene:\n  hydro: true\nTimeIntegration:\n  time_end: 1\n"
                                    "InitialConditions:\n  generator: uniform\nSPH:\n  CFL_conditon: 0.1\n";
  out = mpirun(2, "run " + (dir / "bad.yml").string(), st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(count(out, "SPH:CFL_conditon") == 1, out);
  // A missing initial-conditions file.
  out = mpirun(2, "run " + source_path("inputs/sedov_3d.yml").string() + " -P InitialConditions:file_name:" +
                      (dir / "no_ics.hdf5").string() + " --output " + (dir / "out").string(),
               st);
  BOOST_TEST(st == 2, out);
  BOOST_TEST(count(out, "no_ics.hdf5") == 1, out);
}
