// statistics.csv rows are taken where every particle is synchronised: kinetic, internal and
// potential energy of one time, from the forces just computed.
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "engine/engine.h"
#include "ics/initial_conditions.h"
#include "support/test_support.h"

using namespace banyan;

namespace {

/// One progress line of run.log: the step's end time and whether every particle was updated.
struct StepEnd {
  double time = 0;
  bool all_updated = false;
};

std::map<long long, StepEnd> step_ends(const std::filesystem::path& log) {
  std::map<long long, StepEnd> out{{0, {0.0, true}}};  // the initial forces: every particle
  std::ifstream in(log);
  for (std::string line; std::getline(in, line);) {
    long long step = 0, updated = 0, total = 0;
    double t = 0, dt = 0;
    if (std::sscanf(line.c_str(), "step %lld t=%lf dt=%lf updated %lld/%lld", &step, &t, &dt, &updated,
                    &total) == 5)
      out[step] = {t, updated == total};
  }
  return out;
}

struct Row {
  long long step = 0;
  double time = 0, e_tot = 0;
};

std::vector<Row> statistics_rows(const std::filesystem::path& file) {
  std::ifstream in(file);
  std::string line;
  std::getline(in, line);  // header: step,time,dt,e_kin,e_int,e_pot,e_tot,...
  std::vector<Row> rows;
  while (std::getline(in, line)) {
    std::stringstream ss(line);
    std::vector<std::string> f;
    for (std::string c; std::getline(ss, c, ',');) f.push_back(c);
    if (f.size() < 7) continue;
    rows.push_back({std::stoll(f[0]), std::stod(f[1]), std::stod(f[6])});
  }
  return rows;
}

}  // namespace

BOOST_AUTO_TEST_CASE(statistics_rows_are_synchronised) {
  // The Evrard collapse (hydro and self-gravity), 2000 particles to t = 0.8 with individual
  // time-steps: past t ~ 0.65 the centre steps on smaller bins than the rest (17 of 145
  // steps update part of the particles), and rows are asked for every 0.002, five times per
  // dt_max (0.01). Rows that fell inside a step (positions drifted, potentials of each
  // particle's last force computation) read an energy error up to 1.64e-2 (t = 0.756) against
  // 7.8e-5 at the end and 8.2e-5 at most at the 14 rows that fell on a synchronised step end
  // (the code before rows waited for one). Taken at synchronised step ends only: 129 rows,
  // the largest error 9.1e-5 (t = 0.769). Asserted: every row is at the end of a step that
  // updated every particle, consecutive rows are at most dt_max apart, and no row's energy
  // error exceeds the end's (synchronised) by more than a factor 3. ~3 s on one core.
  auto scene =
      scene::Scene::load(testing::source_path("inputs/evrard.yml").string(),
                         {"InitialConditions:n:2000", "TimeIntegration:time_end:0.8",
                          "Statistics:delta_time:0.002", "Snapshots:delta_time:10", "Restarts:enable:false"});
  auto particles = ics::load_initial_conditions(scene);
  engine::RunOptions opt;
  opt.output_dir = testing::scratch_dir("statistics_synchronised");
  opt.quiet = true;
  opt.threads = 1;
  const double dt_max = scene.time.dt_max;
  {
    engine::Engine e(std::move(scene), std::move(particles), opt);
    BOOST_REQUIRE((e.run() == engine::StopReason::finished));
  }
  const auto ends = step_ends(opt.output_dir / "run.log");
  const auto rows = statistics_rows(opt.output_dir / "statistics.csv");
  int partial_steps = 0;
  for (const auto& [step, end] : ends) partial_steps += !end.all_updated;
  BOOST_TEST_MESSAGE(ends.size() - 1 << " steps, " << partial_steps << " update part of the particles; "
                                     << rows.size() << " rows");
  BOOST_TEST(partial_steps > 5);  // individual time-steps at work
  BOOST_REQUIRE(rows.size() > 80);
  BOOST_TEST(rows.back().time == 0.8, boost::test_tools::tolerance(1e-12));
  const double e0 = rows.front().e_tot;
  const double err_end = std::fabs(rows.back().e_tot - e0) / std::fabs(e0);
  double err_max = 0, t_max = 0;
  for (std::size_t k = 0; k < rows.size(); ++k) {
    const auto& r = rows[k];
    const auto it = ends.find(r.step);
    BOOST_REQUIRE(it != ends.end());
    // run.log prints the time with 7 digits.
    BOOST_TEST((it->second.all_updated && std::fabs(r.time - it->second.time) <= 1e-6 * r.time),
               "row at t=" << r.time << " (step " << r.step << ") is not at a synchronised step end");
    if (k > 0) BOOST_TEST(r.time - rows[k - 1].time <= dt_max * (1 + 1e-12));
    const double err = std::fabs(r.e_tot - e0) / std::fabs(e0);
    if (err > err_max) err_max = err, t_max = r.time;
  }
  BOOST_TEST_MESSAGE("energy error: largest " << err_max << " at t=" << t_max << ", at the end " << err_end);
  BOOST_TEST(err_max <= 3 * err_end);
}
