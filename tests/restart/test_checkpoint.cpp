#define BOOST_TEST_MODULE restart
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/test/unit_test.hpp>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>

#include "base/error.h"
#include "engine/engine.h"
#include "ics/initial_conditions.h"
#include "io/checkpoint.h"
#include "support/orbits.h"
#include "support/test_support.h"

using namespace banyan;
using particles::Field;

namespace {

// Particles on eccentric orbits in an NFW halo: many different time bins.
std::vector<std::array<double, 6>> halo_orbits() {
  std::vector<std::array<double, 6>> xv;
  for (int i = 0; i < 24; ++i) {
    const double r = 0.2 + 0.3 * i, phi = 0.7 * i;
    xv.push_back({r * std::cos(phi), r * std::sin(phi), 0.05 * i, -0.3 * std::sin(phi), 0.3 * std::cos(phi),
                  0.01 * i});
  }
  return xv;
}
const std::string kHalo = "  nfw: true\n  nfw_mass: 5\n  nfw_scale_radius: 1\n";

engine::RunOptions options(const std::filesystem::path& dir) {
  engine::RunOptions o;
  o.output_dir = dir;
  o.quiet = true;
  o.scene_file = "test";
  return o;
}

bool same_particles(const particles::Particles& a, const particles::Particles& b) {
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    if (a.species[s].size() != b.species[s].size() || a.species[s].fields() != b.species[s].fields())
      return false;
    for (auto f : a.species[s].fields()) {
      auto x = a.species[s].bytes(f), y = b.species[s].bytes(f);
      if (x.size() != y.size() || std::memcmp(x.data(), y.data(), x.size()) != 0) return false;
    }
  }
  return true;
}

}  // namespace

BOOST_AUTO_TEST_CASE(restart_gives_bitwise_the_same_run) {
  const double t_end = 3.0;
  // Uninterrupted reference.
  auto scene = testing::external_potential_scene(kHalo, t_end);
  auto ref_dir = testing::scratch_dir("restart_reference");
  engine::Engine reference(scene, testing::test_particles(scene, halo_orbits()), options(ref_dir));
  BOOST_TEST((reference.run() == engine::StopReason::finished));

  // The same run stopped after every few steps (Restarts:max_run_hours ~ 0) and resumed.
  auto stop_scene = testing::external_potential_scene(kHalo, t_end, {"Restarts:max_run_hours:1e-12"});
  auto dir = testing::scratch_dir("restart_resumed");
  engine::StopReason reason;
  {
    engine::Engine first(stop_scene, testing::test_particles(stop_scene, halo_orbits()), options(dir));
    reason = first.run();
  }
  BOOST_TEST((reason == engine::StopReason::max_run_hours));
  int sessions = 1;
  long long last_step = 0;
  while (reason != engine::StopReason::finished && sessions < 10000) {
    auto resumed = engine::Engine::from_checkpoint(io::read_checkpoint(dir), options(dir));
    reason = resumed.run();
    BOOST_TEST(resumed.step() > last_step);  // every session makes progress
    last_step = resumed.step();
    ++sessions;
  }
  BOOST_TEST(sessions > 5);
  BOOST_TEST_MESSAGE("resumed " << sessions << " times over " << reference.step() << " steps");
  BOOST_TEST(last_step == reference.step());
  auto final_ref = io::read_checkpoint(ref_dir);
  auto final_res = io::read_checkpoint(dir);
  BOOST_TEST(final_ref.state.ti_current == final_res.state.ti_current);
  BOOST_TEST(same_particles(final_ref.particles, final_res.particles));
  BOOST_TEST(same_particles(final_ref.particles, reference.particles()));
  // statistics.csv: the resumed run has exactly the reference's rows (wall_s column aside).
  auto rows = [](const std::filesystem::path& f) {
    std::ifstream in(f);
    std::vector<std::string> out;
    for (std::string line; std::getline(in, line);) out.push_back(line.substr(0, line.rfind(',')));
    return out;
  };
  BOOST_TEST(rows(ref_dir / "statistics.csv") == rows(dir / "statistics.csv"));
}

BOOST_AUTO_TEST_CASE(stop_file_stops_cleanly) {
  auto scene = testing::external_potential_scene(kHalo, 3.0);
  auto dir = testing::scratch_dir("stop_file");
  std::ofstream(dir / "stop") << "";
  engine::Engine e(scene, testing::test_particles(scene, halo_orbits()), options(dir));
  BOOST_TEST((e.run() == engine::StopReason::stop_file));
  BOOST_TEST(!std::filesystem::exists(dir / "stop"));
  BOOST_TEST(std::filesystem::exists(io::checkpoint_file(dir / "checkpoint")));
  std::ifstream log(dir / "run.log");
  std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
  BOOST_TEST(text.find("resume with: banyan run test --restart") != std::string::npos);
}

BOOST_AUTO_TEST_CASE(corrupt_or_truncated_checkpoint_is_refused) {
  auto scene = testing::external_potential_scene(kHalo, 0.5);
  auto dir = testing::scratch_dir("corrupt");
  engine::Engine e(scene, testing::test_particles(scene, halo_orbits()), options(dir));
  e.run();
  const auto file = io::checkpoint_file(dir / "checkpoint");
  BOOST_REQUIRE_NO_THROW(io::read_checkpoint(dir));
  std::vector<char> bytes;
  {
    std::ifstream in(file, std::ios::binary);
    bytes.assign(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  auto expect_refused = [&](const std::vector<char>& content, const char* what) {
    std::ofstream(file, std::ios::binary | std::ios::trunc)
        .write(content.data(), std::streamsize(content.size()));
    try {
      io::read_checkpoint(dir);
      BOOST_FAIL("accepted a " << what << " checkpoint");
    } catch (const InputError& err) {
      const std::string msg = err.what();
      BOOST_TEST(msg.find(file.string()) != std::string::npos, msg);
    }
  };
  auto flipped = bytes;
  flipped[flipped.size() / 2] ^= 0x10;
  expect_refused(flipped, "bit-flipped");
  expect_refused(std::vector<char>(bytes.begin(), bytes.begin() + bytes.size() / 3), "truncated");
  expect_refused({}, "empty");
}

BOOST_AUTO_TEST_CASE(kill_during_checkpoint_leaves_the_previous_one) {
  auto scene = testing::external_potential_scene(kHalo, 0.5);
  auto dir = testing::scratch_dir("kill_checkpoint");
  auto small = testing::test_particles(scene, halo_orbits());
  io::RunState state;
  state.step = 7;
  io::write_checkpoint(dir, "old", state, small);
  // A child writes a large checkpoint (~200 MB) over it and is killed while writing.
  auto big = small;
  big.collisionless().resize(4'000'000);
  pid_t child = fork();
  if (child == 0) {
    io::RunState s2;
    s2.step = 8;
    io::write_checkpoint(dir, "new", s2, big);
    _exit(0);
  }
  std::this_thread::sleep_for(std::chrono::milliseconds(150));
  kill(child, SIGKILL);
  int status = 0;
  waitpid(child, &status, 0);
  BOOST_TEST_MESSAGE("child " << (WIFSIGNALED(status) ? "killed" : "finished before the kill"));
  auto c = io::read_checkpoint(dir);  // must still be a complete checkpoint
  if (WIFSIGNALED(status)) {
    BOOST_TEST(c.state.step == 7);
    BOOST_TEST(c.parameters_yaml == "old");
  } else {
    BOOST_TEST(c.state.step == 8);
  }
}

// ---------------------------------------------------------------------------------------
// What a restart may change: a later time_end (the run is extended), the output cadence;
// every other key that differs from the checkpoint's is refused with exit 2.
// ---------------------------------------------------------------------------------------

namespace {

/// The Evrard collapse (hydro and self-gravity), 1000 particles; dt_max 0.05 above the
/// Courant steps, so that particles take many bins (to 0.75: 82 steps, 50 of them update part
/// of the particles). Deterministic, so that a run and its restarts agree bitwise.
std::string evrard_yaml(double time_end, const std::string& dt_max = "0.05") {
  std::ostringstream os;
  os << "Scene:\n  dimension: 3\n  boundary: open\n  hydro: true\n  self_gravity: true\n"
     << "PhysicalConstants:\n  G: 1.0\n"
     << "TimeIntegration:\n  time_end: " << time_end << "\n  dt_min: 1e-8\n  dt_max: " << dt_max << "\n"
     << "Snapshots:\n  delta_time: 0.1\nStatistics:\n  delta_time: 0.01\n"
     << "InitialConditions:\n  generator: evrard\n  n: 1000\n  seed: 1\n"
     << "Gravity:\n  softening_length: 0.01\nScheduler:\n  deterministic: true\n";
  return os.str();
}

std::filesystem::path write_file(const std::filesystem::path& file, const std::string& text) {
  std::ofstream(file) << text;
  return file;
}

/// `banyan ARGS` (stdout and stderr in `out`), its exit status.
int banyan_cli(const std::string& args, std::string& out) {
  return testing::run_command(testing::banyan_exe() + " " + args + " --quiet --threads 1", &out);
}

/// The snapshots run.log records, in order: name and time.
std::vector<std::pair<std::string, double>> snapshots_logged(const std::filesystem::path& dir) {
  std::vector<std::pair<std::string, double>> out;
  std::ifstream in(dir / "run.log");
  for (std::string line; std::getline(in, line);) {
    char name[128];
    double t = 0;
    if (std::sscanf(line.c_str(), "snapshot %127s at t=%lf", name, &t) == 2) out.emplace_back(name, t);
  }
  return out;
}

struct StatisticsRow {
  long long step = 0;
  double time = 0, e_tot = 0;
};

std::vector<StatisticsRow> statistics_rows(const std::filesystem::path& dir) {
  std::ifstream in(dir / "statistics.csv");
  std::string line;
  std::getline(in, line);
  std::vector<StatisticsRow> rows;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::vector<std::string> f;
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    if (f.size() >= 7) rows.push_back({std::stoll(f[0]), std::stod(f[1]), std::stod(f[6])});
  }
  return rows;
}

/// Largest |e_tot - e_tot(0)| / |e_tot(0)| over the rows.
double max_energy_error(const std::vector<StatisticsRow>& rows) {
  double e = 0;
  for (const auto& r : rows)
    e = std::max(e, std::fabs(r.e_tot - rows.front().e_tot) / std::fabs(rows.front().e_tot));
  return e;
}

/// statistics.csv without the wall_s column.
std::vector<std::string> rows_without_wall(const std::filesystem::path& dir) {
  std::ifstream in(dir / "statistics.csv");
  std::vector<std::string> out;
  for (std::string line; std::getline(in, line);) out.push_back(line.substr(0, line.rfind(',')));
  return out;
}

/// A fresh in-process run of evrard_yaml(time_end) with `overrides` into `dir`.
engine::StopReason run_evrard(double time_end, const std::filesystem::path& dir,
                              const std::vector<std::string>& overrides = {}) {
  auto scene = scene::Scene::from(scene::Parameters::from_string(evrard_yaml(time_end), "evrard", overrides));
  auto particles = ics::load_initial_conditions(scene);
  engine::Engine e(std::move(scene), std::move(particles), options(dir));
  return e.run();
}

}  // namespace

BOOST_AUTO_TEST_CASE(a_finished_run_is_extended_by_a_later_time_end) {
  // Evrard to T1 = 0.4, then resumed with time_end 0.75: by -P, and by a scene file that says
  // 0.75. The extension is a new segment of the time-line, [0.4, 0.75] (its own ticks, time
  // bins from the criteria there); it writes into the same folder: snapshots 0005..0008 at
  // 0.5, 0.6, 0.7, 0.75 after 0000..0004, statistics rows on past 0.4. Its energy error is
  // that of a run straight to 0.75 on one time-line (measured: largest over the rows 2.36e-4,
  // straight run 2.07e-4); asserted within 1.5 times.
  const auto root = testing::scratch_dir("extend");
  const auto t1 = write_file(root / "evrard_t1.yml", evrard_yaml(0.4));
  const auto t2 = write_file(root / "evrard_t2.yml", evrard_yaml(0.75));
  std::string out;
  BOOST_REQUIRE(banyan_cli("run " + t2.string() + " --output " + (root / "straight").string(), out) == 0);
  BOOST_REQUIRE(banyan_cli("run " + t1.string() + " --output " + (root / "by_p").string(), out) == 0);
  BOOST_TEST(snapshots_logged(root / "by_p").size() == 5u);
  const auto rows_t1 = statistics_rows(root / "by_p");
  BOOST_TEST(banyan_cli("run " + t1.string() + " --restart " + (root / "by_p").string() +
                            " -P TimeIntegration:time_end:0.75",
                        out) == 0,
             out);
  // The same by the scene file.
  BOOST_REQUIRE(banyan_cli("run " + t1.string() + " --output " + (root / "by_scene").string(), out) == 0);
  BOOST_TEST(banyan_cli("run " + t2.string() + " --restart " + (root / "by_scene").string(), out) == 0, out);

  for (const char* name : {"by_p", "by_scene"}) {
    const auto dir = root / name;
    BOOST_TEST_CONTEXT(name) {
      const auto snaps = snapshots_logged(dir);
      BOOST_REQUIRE(snaps.size() == 9u);
      for (int k = 0; k <= 8; ++k) {
        char file[32];
        std::snprintf(file, sizeof file, "snapshot_%04d.hdf5", k);
        BOOST_TEST(snaps[k].first == file);
        BOOST_TEST(snaps[k].second == (k < 8 ? 0.1 * k : 0.75), boost::test_tools::tolerance(1e-6));
        BOOST_TEST(std::filesystem::exists(dir / file), file);
      }
      BOOST_TEST(!std::filesystem::exists(dir / "snapshot_0009.hdf5"));
      const auto rows = statistics_rows(dir);
      // The first session's rows stay as they were; the extension's follow on.
      BOOST_REQUIRE(rows.size() > rows_t1.size() + 10);
      for (std::size_t k = 0; k < rows_t1.size(); ++k) BOOST_TEST(rows[k].e_tot == rows_t1[k].e_tot);
      for (std::size_t k = 1; k < rows.size(); ++k) {
        BOOST_TEST(rows[k].time > rows[k - 1].time);
        BOOST_TEST(rows[k].step > rows[k - 1].step);
        // A row is due every 0.01 and taken at the next synchronised step end (at most dt_max on).
        BOOST_TEST(rows[k].time - rows[k - 1].time <= 0.01 + 0.05);
      }
      BOOST_TEST(rows.back().time == 0.75, boost::test_tools::tolerance(1e-12));
      // Energy conserved as in the run straight to 0.75: within 1.5 times its largest error.
      const double err = max_energy_error(rows),
                   err_straight = max_energy_error(statistics_rows(root / "straight"));
      BOOST_TEST_MESSAGE(name << ": largest energy error " << err << ", straight run " << err_straight);
      BOOST_TEST(err <= 1.5 * err_straight);
      std::ifstream log(dir / "run.log");
      const std::string text((std::istreambuf_iterator<char>(log)), std::istreambuf_iterator<char>());
      BOOST_TEST(text.find("the time-line goes on from t=0.4") != std::string::npos);
      BOOST_TEST(text.find("changed on restart: TimeIntegration:time_end: 0.4 -> 0.75") != std::string::npos);
      BOOST_TEST(text.find("done: ") != std::string::npos);
    }
  }
  // -P and the scene file extend the same way, bitwise.
  BOOST_TEST(same_particles(io::read_checkpoint(root / "by_p").particles,
                            io::read_checkpoint(root / "by_scene").particles));
}

BOOST_AUTO_TEST_CASE(an_interrupted_extension_resumes_bitwise) {
  // Evrard to 0.4, extended to 0.75 in one session (the reference), against: the same
  // extension stopped after every step (Restarts:max_run_hours ~ 0) and resumed until done;
  // and a run stopped at its first step, then resumed with time_end 0.75 (so that it goes
  // through the end of the first segment without stopping there). All three: bitwise the same
  // particles and statistics rows.
  const auto ref = testing::scratch_dir("extend_reference");
  BOOST_REQUIRE((run_evrard(0.4, ref) == engine::StopReason::finished));
  {
    auto e = engine::Engine::from_checkpoint(io::read_checkpoint(ref), options(ref),
                                             {"TimeIntegration:time_end:0.75"});
    BOOST_REQUIRE((e.run() == engine::StopReason::finished));
    BOOST_TEST(e.time() == 0.75);
  }
  const auto parts = testing::scratch_dir("extend_interrupted");
  BOOST_REQUIRE((run_evrard(0.4, parts) == engine::StopReason::finished));
  int sessions = 0;
  engine::StopReason reason;
  {
    auto e =
        engine::Engine::from_checkpoint(io::read_checkpoint(parts), options(parts),
                                        {"TimeIntegration:time_end:0.75", "Restarts:max_run_hours:1e-12"});
    reason = e.run();
    ++sessions;
  }
  while (reason != engine::StopReason::finished && sessions < 1000) {
    auto e = engine::Engine::from_checkpoint(io::read_checkpoint(parts), options(parts));
    reason = e.run();
    ++sessions;
  }
  BOOST_TEST_MESSAGE("extension resumed " << sessions << " times");
  BOOST_TEST(sessions > 20);
  const auto mid = testing::scratch_dir("extend_mid_segment");
  BOOST_REQUIRE(
      (run_evrard(0.4, mid, {"Restarts:max_run_hours:1e-12"}) == engine::StopReason::max_run_hours));
  {
    auto e = engine::Engine::from_checkpoint(io::read_checkpoint(mid), options(mid),
                                             {"TimeIntegration:time_end:0.75", "Restarts:max_run_hours:0"});
    BOOST_REQUIRE((e.run() == engine::StopReason::finished));
  }
  const auto final_ref = io::read_checkpoint(ref);
  for (const auto& dir : {parts, mid}) {
    BOOST_TEST_CONTEXT(dir.filename().string()) {
      const auto c = io::read_checkpoint(dir);
      BOOST_TEST(c.state.step == final_ref.state.step);
      BOOST_TEST(c.state.ti_current == final_ref.state.ti_current);
      BOOST_TEST(c.state.segment_begin == 0.4);
      BOOST_TEST(c.state.segment_end == 0.75);
      BOOST_TEST(same_particles(c.particles, final_ref.particles));
      BOOST_TEST(rows_without_wall(dir) == rows_without_wall(ref));
      BOOST_TEST(snapshots_logged(dir) == snapshots_logged(ref));
    }
  }
}

/// Runs `scene` on the command line into `dir` until its first step's checkpoint (a wall-time
/// limit that any step exceeds).
static void checkpoint_after_the_first_step(const std::filesystem::path& scene, const std::filesystem::path& dir) {
  std::string out;
  BOOST_REQUIRE(
      banyan_cli("run " + scene.string() + " --output " + dir.string() + " -P Restarts:max_run_hours:1e-12",
                 out) == 0);
}

BOOST_AUTO_TEST_CASE(a_restart_refuses_a_changed_physics_key) {
  // A checkpoint after the first step of a run to 0.4. Each refusal: exit 2, the key and both
  // values named, the run folder untouched. Then the resume the message asks for runs.
  const auto root = testing::scratch_dir("restart_refused");
  const auto scene = write_file(root / "evrard.yml", evrard_yaml(0.4));
  const auto dir = root / "run";
  std::string out;
  checkpoint_after_the_first_step(scene, dir);
  const auto stats_size = std::filesystem::file_size(dir / "statistics.csv");
  const std::string restart = " --restart " + dir.string();
  auto refused = [&](const std::string& args, const std::vector<std::string>& words) {
    BOOST_TEST_CONTEXT(args) {
      BOOST_TEST(banyan_cli(args, out) == 2, out);
      for (const auto& w : words)
        BOOST_TEST(out.find(w) != std::string::npos, "'" << w << "' not in: " << out);
      BOOST_TEST(std::filesystem::file_size(dir / "statistics.csv") == stats_size);
    }
  };
  refused("run " + scene.string() + restart + " -P SPH:CFL_condition:0.2",
          {"SPH:CFL_condition is 0.1 in the checkpoint and 0.2 in"});
  const auto other = write_file(root / "evrard_dt.yml", evrard_yaml(0.4, "0.1"));
  refused("run " + other.string() + restart,
          {"TimeIntegration:dt_max is 0.05 in the checkpoint and 0.1 in " + other.string()});
  refused("run " + scene.string() + restart + " -P TimeIntegration:time_end:0.2",
          {"TimeIntegration:time_end is 0.2", "before the end of the checkpoint's time-line, 0.4",
           "ending earlier would change them"});
  refused("run " + scene.string() + restart + " -P TimeIntegration:time_end:0.001",
          {"TimeIntegration:time_end is 0.001", "cannot end before the time it has reached"});
  BOOST_TEST(banyan_cli("run " + scene.string() + restart + " -P Restarts:max_run_hours:0", out) == 0, out);
  BOOST_TEST(snapshots_logged(dir).size() == 5u);
}

BOOST_AUTO_TEST_CASE(a_restart_changes_the_output_cadence) {
  // Stopped after its first step (snapshots every 0.1, rows every 0.01), resumed with
  // snapshots every 0.05 and rows every 0.05: the snapshots after the restart are on the new
  // grid, so are the rows (each at the first synchronised step end at or after its time).
  const auto root = testing::scratch_dir("restart_cadence");
  const auto scene = write_file(root / "evrard.yml", evrard_yaml(0.4));
  const auto dir = root / "run";
  std::string out;
  checkpoint_after_the_first_step(scene, dir);
  const auto rows_before = statistics_rows(dir);
  BOOST_REQUIRE(
      banyan_cli(
          "run " + scene.string() + " --restart " + dir.string() +
              " -P Restarts:max_run_hours:0 -P Snapshots:delta_time:0.05 -P Statistics:delta_time:0.05",
          out) == 0);
  const auto snaps = snapshots_logged(dir);
  BOOST_REQUIRE(snaps.size() == 9u);  // 0, 0.05, ..., 0.4
  for (int k = 0; k <= 8; ++k) BOOST_TEST(snaps[k].second == 0.05 * k, boost::test_tools::tolerance(1e-6));
  const auto rows = statistics_rows(dir);
  BOOST_REQUIRE(rows.size() == rows_before.size() + 8);  // 0.05, 0.1, ..., 0.4
  for (std::size_t k = rows_before.size(); k < rows.size(); ++k) {
    const double t = 0.05 * double(k - rows_before.size() + 1);
    BOOST_TEST((rows[k].time >= t - 1e-12 && rows[k].time <= t + 0.05),
               "row " << k << " at t=" << rows[k].time);
  }
}
