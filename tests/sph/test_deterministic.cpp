// Deterministic mode (Scheduler:deterministic): bitwise identical results whatever the number
// of threads, on a problem whose pair tasks write shared cells and whose particles span many
// time bins (Sedov with the limiter); a restart continues bitwise; drift on demand gives the
// state of drifting every leaf to rounding.
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <cstring>
#include <map>

#include "io/checkpoint.h"
#include "sph_run.h"

using namespace banyan;

namespace {
bool bitwise_equal(const particles::Particles& a, const particles::Particles& b) {
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    if (a.species[s].size() != b.species[s].size()) return false;
    for (auto f : a.species[s].fields()) {
      auto x = a.species[s].bytes(f), y = b.species[s].bytes(f);
      if (x.size() != y.size() || std::memcmp(x.data(), y.data(), x.size()) != 0) return false;
    }
  }
  return true;
}
}  // namespace

BOOST_AUTO_TEST_CASE(deterministic_mode_is_bitwise_reproducible_across_thread_counts) {
  const std::vector<std::string> o = {"InitialConditions:n:14", "Scheduler:deterministic:true",
                                      "Scheduler:cell_split_size:40", "TimeIntegration:time_end:0.02"};
  auto one = testing::run_scene("inputs/sedov_3d.yml", o, "det_1", 1);
  auto two = testing::run_scene("inputs/sedov_3d.yml", o, "det_2", 2);
  auto again = testing::run_scene("inputs/sedov_3d.yml", o, "det_2b", 2);
  BOOST_TEST(one->step() == two->step());
  BOOST_TEST(bitwise_equal(one->particles(), two->particles()));
  BOOST_TEST(bitwise_equal(two->particles(), again->particles()));
  // The final snapshots too (h5diff exits 0 when every dataset and attribute is equal).
  const auto dir = std::filesystem::path(BANYAN_BINARY_DIR) / "test_scratch";
  const auto a = dir / "det_1" / "snapshot_0001.hdf5", b = dir / "det_2" / "snapshot_0001.hdf5";
  BOOST_TEST(std::filesystem::exists(a));
  BOOST_TEST(testing::run_command("h5diff " + a.string() + " " + b.string()) == 0);
}

BOOST_AUTO_TEST_CASE(sph_restart_is_bitwise_the_uninterrupted_run) {
  // Sedov (pair tasks on shared cells, many time bins, the limiter's wake-ups): stopped after
  // its first step by Restarts:max_run_hours, resumed from the checkpoint to the end.
  std::vector<std::string> o = {"InitialConditions:n:12", "Scheduler:deterministic:true",
                                "TimeIntegration:time_end:0.02", "Snapshots:delta_time:1e300"};
  auto full = testing::run_scene("inputs/sedov_3d.yml", o, "sph_restart_full", 2);
  auto scene = scene::Scene::load(testing::source_path("inputs/sedov_3d.yml").string(), [&] {
    auto p = o;
    p.push_back("Restarts:max_run_hours:1e-12");
    return p;
  }());
  engine::RunOptions opt;
  opt.output_dir = testing::scratch_dir("sph_restart_parts");
  opt.quiet = true;
  opt.threads = 2;
  {
    engine::Engine first(scene, ics::load_initial_conditions(scene), opt);
    BOOST_TEST((first.run() == engine::StopReason::max_run_hours));
    BOOST_TEST(first.step() == 1);
  }
  opt.threads = 1;
  auto resumed =
      engine::Engine::from_checkpoint(io::read_checkpoint(opt.output_dir), opt, {"Restarts:max_run_hours:0"});
  BOOST_TEST((resumed.run() == engine::StopReason::finished));
  BOOST_TEST(resumed.step() == full->step());
  BOOST_TEST(bitwise_equal(resumed.particles(), full->particles()));
}

BOOST_AUTO_TEST_CASE(drift_on_demand_matches_drifting_every_leaf) {
  // A step drifts only its active leaves and their neighbours (Scheduler:drift_all: false, the
  // default); the others catch up when a step first reads them, in one drift instead of several.
  // Sedov 16^3 (many time bins, the limiter's wake-ups) against the same run drifting every
  // leaf each step: the same steps, and states that differ only by the rounding of the split
  // drifts (and a smoothing length predicted over one long interval instead of several),
  // while a fraction of the drifts is done.
  const std::vector<std::string> o = {"InitialConditions:n:24", "Scheduler:deterministic:true",
                                      "TimeIntegration:time_end:0.01"};
  auto demand = testing::run_scene("inputs/sedov_3d.yml", o, "drift_demand", 2);
  auto with_all = o;
  with_all.push_back("Scheduler:drift_all:true");
  auto all = testing::run_scene("inputs/sedov_3d.yml", with_all, "drift_all", 2);
  BOOST_TEST(demand->step() == all->step());
  const auto& a = demand->particles().gas();
  const auto& b = all->particles().gas();
  std::map<std::uint64_t, std::size_t> index;
  for (std::size_t i = 0; i < b.size(); ++i)
    index[b.data<std::uint64_t>(particles::Field::particle_ids)[i]] = i;
  double dx = 0, drho = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const std::size_t j = index.at(a.data<std::uint64_t>(particles::Field::particle_ids)[i]);
    for (int d = 0; d < 3; ++d)
      dx = std::max(dx, std::fabs(a.data<double>(particles::Field::coordinates, d)[i] -
                                  b.data<double>(particles::Field::coordinates, d)[j]));
    drho = std::max(drho, std::fabs(a.data<double>(particles::Field::density)[i] -
                                    b.data<double>(particles::Field::density)[j]) /
                              b.data<double>(particles::Field::density)[j]);
  }
  const double e_a = engine::compute_statistics(demand->particles()).e_tot(),
               e_b = engine::compute_statistics(all->particles()).e_tot();
  const double fraction = double(demand->particles_drifted()) / double(all->particles_drifted());
  BOOST_TEST_MESSAGE("drift on demand: " << demand->step() << " steps, largest |dx| " << dx
                                         << ", largest relative density difference " << drho << ", energy "
                                         << e_a << " / " << e_b << "; drifts " << fraction
                                         << " of drifting every leaf");
  // Bounds: a position drifted in k pieces instead of one differs by at most k roundings of
  // x ~ 1 (46 steps: 1e-14), allowed a factor 100 for their growth through the forces in the
  // steps that follow; densities and the energy by the same relative amount. Measured: 6.7e-16,
  // 1.1e-14, and 0.44 of the drifts (the blast's neighbourhood is still a small part of the box).
  BOOST_TEST(dx < 1e-12);
  BOOST_TEST(drho < 1e-12);
  BOOST_TEST(std::fabs(e_a - e_b) < 1e-12 * std::fabs(e_b));
  BOOST_TEST(fraction < 0.6);
}
