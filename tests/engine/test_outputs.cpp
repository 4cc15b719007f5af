// Writing outputs changes nothing: a snapshot is written from the particles predicted to its
// time in place (the fields prediction changes are kept aside and given back), so a run that
// writes a snapshot every few steps ends where a run that writes none does, to the roundings of
// the drifts a snapshot splits (a snapshot that left its predicted values behind: 4e-2).
#include <boost/test/unit_test.hpp>

#include <cmath>
#include <string>

#include "engine/engine.h"
#include "ics/initial_conditions.h"
#include "support/test_support.h"

using namespace banyan;
using particles::Field;

namespace {

std::unique_ptr<engine::Engine> run_sedov(const std::string& snapshot_delta, const std::string& name) {
  auto scene = scene::Scene::load(testing::source_path("inputs/sedov_3d.yml").string(),
                                  {"InitialConditions:n:16", "TimeIntegration:time_end:0.01",
                                   "Scheduler:deterministic:true", "Restarts:enable:false",
                                   "Snapshots:delta_time:" + snapshot_delta});
  auto particles = ics::load_initial_conditions(scene);
  engine::RunOptions opt;
  opt.output_dir = testing::scratch_dir(name);
  opt.quiet = true;
  opt.threads = 2;
  auto e = std::make_unique<engine::Engine>(std::move(scene), std::move(particles), opt);
  e->run();
  return e;
}

}  // namespace

BOOST_AUTO_TEST_CASE(snapshots_inside_steps_leave_the_run_unchanged_to_roundings) {
  const auto quiet = run_sedov("1e300", "outputs_none");    // snapshots at t = 0 and the end only
  const auto busy = run_sedov("0.0007", "outputs_many");   // 14 more, nearly all inside steps
  BOOST_TEST(busy->step() == quiet->step());
  int snapshots = 0;
  for (const auto& f : std::filesystem::directory_iterator(std::filesystem::path(BANYAN_BINARY_DIR) / "test_scratch" / "outputs_many"))
    snapshots += f.path().extension() == ".hdf5";
  BOOST_TEST(snapshots >= 15);
  const auto& a = quiet->particles().gas();
  const auto& b = busy->particles().gas();
  BOOST_REQUIRE(a.size() == b.size());
  // A snapshot drifts every leaf to its time first, which splits some drifts in two: positions
  // and what follows from them differ by roundings (the drift-on-demand test's bound, 1e-12 of
  // the box for positions; the fields computed from them follow to the same order). A snapshot
  // that left predicted values behind would differ by the prediction itself, a (t - t_mid):
  // ~1e-3 of the velocities here.
  double worst = 0;
  std::string worst_field;
  for (Field f : {Field::coordinates, Field::velocities, Field::internal_energy, Field::density}) {
    for (int c = 0; c < particles::info(f).components; ++c) {
      const double* x = a.data<double>(f, c);
      const double* y = b.data<double>(f, c);
      double scale = 0, diff = 0;
      for (std::size_t i = 0; i < a.size(); ++i) {
        scale = std::max(scale, std::fabs(x[i]));
        diff = std::max(diff, std::fabs(x[i] - y[i]));
      }
      if (diff / scale > worst) worst = diff / scale, worst_field = particles::info(f).name;
    }
  }
  BOOST_TEST_MESSAGE("largest difference " << worst << " of the field's scale, in " << worst_field);
  BOOST_TEST(worst < 1e-12);
}
