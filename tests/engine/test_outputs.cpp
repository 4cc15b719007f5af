// Writing outputs changes nothing: a snapshot is written from the particles predicted to its
// time block by block as the writer asks for its rows (the particles themselves are not
// touched), so a run that writes a snapshot every few steps ends where a run that writes none
// does, to the roundings of the drifts a snapshot splits (a snapshot that left its predicted
// values behind: 4e-2). And what a snapshot holds inside a step is the particles predicted to its
// time: the same bits as Engine::values_at_time, which predicts a whole copy.
#include <boost/test/unit_test.hpp>

#include <cmath>
#include <string>

#include "engine/engine.h"
#include "ics/initial_conditions.h"
#include "io/hdf5_file.h"
#include "io/snapshot_format.h"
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

BOOST_AUTO_TEST_CASE(a_snapshot_inside_a_step_holds_the_predicted_particles_bit_for_bit) {
  // 42^3 = 74 088 particles: more than the writer's io::detail::kBlockRows rows a write, so the
  // prediction runs over several blocks, the later ones starting inside the store.
  auto scene = scene::Scene::load(testing::source_path("inputs/sedov_3d.yml").string(),
                                  {"InitialConditions:n:42", "TimeIntegration:time_end:0.01",
                                   "Scheduler:deterministic:true", "Restarts:enable:false",
                                   "Snapshots:delta_time:1e300", "Snapshots:units:internal"});
  auto particles = ics::load_initial_conditions(scene);
  engine::RunOptions opt;
  opt.output_dir = testing::scratch_dir("outputs_predicted");
  opt.quiet = true;
  opt.threads = 2;
  engine::Engine e(std::move(scene), std::move(particles), opt);
  e.begin();
  // Step until some particles are inside their steps (the blast's centre takes shorter ones).
  for (int k = 0; k < 40 && (e.synchronised() || e.step() == 0); ++k) e.advance();
  BOOST_REQUIRE(!e.synchronised());
  const auto file = opt.output_dir / "inside_a_step.hdf5";
  e.write_snapshot_file(file);
  const auto h5 = io::H5File::open(file);
  const std::size_t n = e.particles().gas().size();
  BOOST_REQUIRE(n > io::detail::kBlockRows);
  for (Field f : {Field::coordinates, Field::velocities, Field::internal_energy}) {
    const int comps = particles::info(f).components;
    std::vector<double> rows(n * std::size_t(comps));
    h5.open_dataset("PartType0/" + std::string(particles::info(f).name)).read_rows(0, n, rows.data());
    const std::vector<double> expected = e.values_at_time(0, f);  // component-major
    const double* stored = e.particles().gas().data<double>(f);   // mid-step values, not predicted
    std::size_t differ = 0, moved = 0;
    for (std::size_t i = 0; i < n; ++i)
      for (int c = 0; c < comps; ++c) {
        const double x = rows[i * std::size_t(comps) + std::size_t(c)];
        differ += x != expected[std::size_t(c) * n + i];
        moved += x != stored[std::size_t(c) * n + i];
      }
    BOOST_TEST_MESSAGE(particles::info(f).name << ": " << moved << " of " << n * comps << " values predicted");
    BOOST_TEST(differ == 0u, particles::info(f).name << ": " << differ << " values differ from the prediction");
    // The positions were drifted to this time before the write (nothing left to predict); the
    // velocities and energies of particles inside their steps move from their mid-step values.
    if (f != Field::coordinates) BOOST_TEST(moved > 0u);
  }
}
