// Conservation laws of the SPH scheme: with global time-steps, momentum to round-off and
// energy to the integrator's order; with individual steps (and the limiter) the drift is
// measured and bounded.
#include <boost/test/unit_test.hpp>

#include "engine/statistics.h"
#include "sph_run.h"

using namespace banyan;

namespace {
engine::GlobalStatistics stats_of(const engine::Engine& e) { return engine::compute_statistics(e.particles()); }
}  // namespace

BOOST_AUTO_TEST_CASE(sod_conserves_momentum_and_energy) {
  for (const char* precision : {"double", "mixed"})
  for (bool global : {true, false}) {
    std::vector<std::string> o = {"InitialConditions:n:200", std::string("TimeIntegration:global_timestep:") + (global ? "true" : "false"),
                                  std::string("Scheduler:sph_precision:") + precision};
    auto scene = scene::Scene::load(testing::source_path("inputs/sod_1d.yml").string(), o);
    auto p0 = ics::load_initial_conditions(scene);
    const auto s0 = engine::compute_statistics(p0);
    const std::string tag = std::string(global ? "sod_cons_global_" : "sod_cons_individual_") + precision;
    auto e = testing::run_scene("inputs/sod_1d.yml", o, tag);
    const auto s1 = stats_of(*e);
    const double e_drift = std::fabs(s1.e_tot() - s0.e_tot()) / std::fabs(s0.e_tot());
    BOOST_TEST_MESSAGE(precision << ", " << (global ? "global" : "individual") << " steps: energy drift " << e_drift
                                 << ", momentum " << s1.momentum[0] << ", steps " << e->step());
    // Momentum: pairwise antisymmetric forces; round-off only. Double loops: a sum of ~1e4
    // updates of O(1) terms with 1e-16 relative error each, times the total mass 1.1: 1e-12.
    // Float loops (mixed, the default): each pair's terms carry float's 6e-8 relative error on
    // each side, independently, so the antisymmetry holds to that; ~1e4 such updates add as a
    // random walk, sqrt(1e4) 6e-8 x 1.1 = 7e-6: bound 1e-5 (measured 1.5e-9 global, 2.7e-8
    // individual; a pair missed once would leave ~1e-3).
    BOOST_TEST(std::fabs(s1.momentum[0]) < (std::string(precision) == "double" ? 1e-12 : 1e-5));
    // Energy: exact in the semi-discrete scheme, leapfrog error O(dt^2) ~ (CFL h / c)^2 per unit
    // time; measured 1e-4 .. 1e-3 here; bound 3e-3.
    BOOST_TEST(e_drift < 3e-3);
  }
}
