// The shock_rate viscosity switch (SPH:viscosity_switch: shock_rate; Cullen & Dehnen 2010 as
// SPHENIX writes it, Borrow et al. 2022, MNRAS 511, 2367, eqs. 25-27) against the Morris &
// Monaghan (1997) switch on the flows it is for: a blast, whose shock it must meet at full
// viscosity, and a shock tube, whose exact solution it must still reach.
#include <boost/test/unit_test.hpp>

#include <cmath>

#include "engine/statistics.h"
#include "sph_run.h"
#include "support/riemann.h"
#include "support/sedov.h"

using namespace banyan;
using particles::Field;

namespace {

struct Blast {
  double energy_drift = 0;  ///< (E(t) - E(0)) / E(0)
  double alpha_shock = 0;   ///< mean alpha of the particles within [0.85, 1.05] R
  double alpha_max = 0;     ///< largest alpha anywhere
  double r_alpha_max = 0;   ///< its particle's radius, in units of R
};

Blast sedov_blast(const std::string& viscosity_switch) {
  const double t = 0.05;
  const std::vector<std::string> keys = {"InitialConditions:n:24", "SPH:viscosity_switch:" + viscosity_switch};
  auto scene = scene::Scene::load(testing::source_path("inputs/sedov_3d.yml").string(), keys);
  const double e0 = engine::compute_statistics(ics::load_initial_conditions(scene)).e_tot();
  auto e = testing::run_scene("inputs/sedov_3d.yml", keys, "viscosity_switch_sedov_" + viscosity_switch, 2);
  const double R = testing::SedovSolution(5.0 / 3.0).shock_radius(1.0, 1.0, t);
  const auto& gas = e->particles().gas();
  const double* alpha = gas.data<double>(Field::viscosity_alpha);
  Blast b;
  b.energy_drift = (engine::compute_statistics(e->particles()).e_tot() - e0) / e0;
  double sum = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < gas.size(); ++i) {
    double r2 = 0;
    for (int d = 0; d < 3; ++d) r2 += std::pow(gas.data<double>(Field::coordinates, d)[i] - 0.5, 2);
    const double r = std::sqrt(r2) / R;
    if (r >= 0.85 && r <= 1.05) sum += alpha[i], ++n;
    if (alpha[i] > b.alpha_max) b.alpha_max = alpha[i], b.r_alpha_max = r;
  }
  b.alpha_shock = n ? sum / double(n) : 0;
  BOOST_TEST_MESSAGE("Sedov 24^3, " << viscosity_switch << ": energy drift " << b.energy_drift << ", mean alpha in "
                                    << "[0.85, 1.05] R " << b.alpha_shock << ", largest alpha " << b.alpha_max
                                    << " at " << b.r_alpha_max << " R");
  return b;
}

}  // namespace

BOOST_AUTO_TEST_CASE(shock_rate_viscosity_meets_the_blast_at_full_strength) {
  const Blast mm = sedov_blast("morris_monaghan"), rate = sedov_blast("shock_rate");
  // The switch's point: the gas ahead of the shock converges faster and faster, so alpha is
  // near alpha_max (2) where the shock arrives, not a rise time behind it. The largest alpha is
  // not behind the shell (r > 0.8 R) and no further ahead than the front's particles' kernels
  // reach: the front (1.05 R at 24^3, test_sedov.cpp) plus a support H = 1.8257 h of the
  // background's h = 1.2348 / 24 (cubic spline), with a quarter of H for the front's spread.
  const double R = testing::SedovSolution(5.0 / 3.0).shock_radius(1.0, 1.0, 0.05);
  const double H = 1.8257 * 1.2348 / 24;
  BOOST_TEST(rate.r_alpha_max > 0.8);
  BOOST_TEST(rate.r_alpha_max < 1.05 + 1.25 * H / R);
  BOOST_TEST(rate.alpha_max > 1.0);  // half of alpha_max at least
  // On the shell itself, on average more than half of alpha_max and more than Morris &
  // Monaghan's, whose source max(-div v, 0) raises alpha only while the gas is compressed.
  BOOST_TEST(rate.alpha_shock > 1.0);
  BOOST_TEST(rate.alpha_shock > mm.alpha_shock);
  // What it buys: the blast's energy error (individual time-steps; test_sedov.cpp's bound 5e-3
  // tells a limiter from none). Measured 2.50e-3 -> 1.57e-3 at 32^3 and 2.67e-3 -> 1.61e-3 at
  // 64^3 (tests/bench/README.md): at least a fifth less here.
  BOOST_TEST(std::fabs(rate.energy_drift) < 0.8 * std::fabs(mm.energy_drift));
  BOOST_TEST(std::fabs(rate.energy_drift) < 5e-3);
}

namespace {

struct Tube {
  double l1_rho = 0;       ///< L1 of rho against the exact solution over [0.6, 1.45]
  double alpha_front = 0;  ///< largest alpha within 0.03 of the exact shock
  double alpha_far = 0;    ///< largest alpha in the rarefaction's head, [0.6, 0.75]
};

Tube sod_tube(const std::string& viscosity_switch) {
  auto e = testing::run_scene("inputs/sod_1d.yml", {"InitialConditions:n:400", "SPH:viscosity_switch:" + viscosity_switch},
                              "viscosity_switch_sod_" + viscosity_switch);
  const double t = 0.2;
  testing::ExactRiemann exact({1.0, 0, 1.0}, {0.125, 0, 0.1}, 1.4);
  const auto& gas = e->particles().gas();
  // The shock of this tube moves at 1.7522 (Toro 2009, section 4.3.3, test 1): at t = 0.2 it is
  // at x = 1.3504.
  const double x_shock = 1.0 + 1.7522 * t;
  Tube tube;
  std::size_t n = 0;
  for (std::size_t i = 0; i < gas.size(); ++i) {
    const double x = gas.data<double>(Field::coordinates, 0)[i];
    const double a = gas.data<double>(Field::viscosity_alpha)[i];
    if (std::fabs(x - x_shock) < 0.03) tube.alpha_front = std::max(tube.alpha_front, a);
    if (x > 0.6 && x < 0.75) tube.alpha_far = std::max(tube.alpha_far, a);
    if (x < 0.6 || x > 1.45) continue;
    tube.l1_rho += std::fabs(gas.data<double>(Field::density)[i] - exact.sample((x - 1.0) / t).rho);
    ++n;
  }
  tube.l1_rho /= double(n);
  BOOST_TEST_MESSAGE("Sod 400, " << viscosity_switch << ": L1 rho " << tube.l1_rho << ", largest alpha at the shock "
                                 << tube.alpha_front << ", in the rarefaction " << tube.alpha_far);
  return tube;
}

}  // namespace

BOOST_AUTO_TEST_CASE(shock_rate_viscosity_keeps_the_shock_tube_exact) {
  const Tube mm = sod_tube("morris_monaghan"), rate = sod_tube("shock_rate");
  // The default switch's bound (test_sod.cpp: measured 0.0064, bound 0.01): measured 0.0067.
  BOOST_TEST(rate.l1_rho < 0.01);
  // Viscosity at the shock, little in the expanding gas (div v > 0: no source; alpha decays
  // there from its initial 0.8 towards the floor, 0.1). Measured at the shock 1.035 with either
  // switch (a weak shock of a hot gas: S ~ c^2 there, alpha_loc ~ alpha_max / 2), in the
  // rarefaction 0.10 against Morris & Monaghan's 0.19. Bounds: a quarter of alpha_max at the
  // shock (the floor is 0.1), and the rarefaction at most Morris & Monaghan's.
  BOOST_TEST(rate.alpha_front > 0.5);
  BOOST_TEST(rate.alpha_far <= mm.alpha_far);
  BOOST_TEST(rate.alpha_far < 0.25 * rate.alpha_front);
}
