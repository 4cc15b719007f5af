// The Boss-Bodenheimer test (Burkert & Bodenheimer 1993, MNRAS 264, 798; Bate & Burkert 1997,
// MNRAS 288, 1060): a rotating isothermal cloud with an m = 2 density perturbation collapses,
// stiffens above the barotropic critical density and forms two density maxima at the ends of a
// bar (1.2-1.5 times denser than the gas at the centre: the stiffening at 1e-14 g/cm^3 and the
// fixed softening hold the bar up; the isothermal test with adaptive softening, where the ends
// collapse into a binary, is test_fragmentation.cpp). inputs/boss_bodenheimer.yml with its 20 000 particles, run through 1.5 free-fall
// times (t_ff = 1.07e12 s = 1.07 time units; ~3 min on two cores). Asserted:
//  - every value stays finite;
//  - the collapse reaches the stiff phase: rho_max > 1e-14 g/cm^3, the critical density
//    (measured 4.5e-14 at 1.45 t_ff, from 3.8e-18);
//  - the densest particles sit in two clumps on opposite sides of the centre of mass, away from
//    it: the 200 densest (1 %) split by the sign of their projection on their principal axis in
//    the x-y plane into two groups of at least 30 % each, whose centroids are at least 4
//    softening lengths (2e15 cm) from the centre of mass and point in opposite directions
//    (cosine < -0.8), and no dense particle sits at the centre, where a single collapse would put
//    it (measured: clumps at 0.21-0.38e16 cm from the centre, 180 degrees apart).
#define BOOST_TEST_MODULE gravity_collapse
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <numeric>

#include "extremes/extremes.h"
#include "sph/sph_run.h"

using namespace banyan;
using particles::Field;

BOOST_AUTO_TEST_CASE(boss_bodenheimer_cloud_forms_two_density_maxima) {
  auto e = testing::run_scene("inputs/boss_bodenheimer.yml", {"TimeIntegration:time_end:1.55"},
                              "boss_bodenheimer", 2);
  const auto& g = e->particles().gas();
  BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
  const std::size_t n = g.size();
  const double* rho = g.data<double>(Field::density);
  const double* x[3] = {g.data<double>(Field::coordinates, 0), g.data<double>(Field::coordinates, 1),
                        g.data<double>(Field::coordinates, 2)};
  const double* m = g.data<double>(Field::masses);
  // Internal units: Msun and 1e16 cm (the scene's).
  const double rho_unit = 1.98840987e33 / 1e48;
  const double rho_max = *std::max_element(rho, rho + n) * rho_unit;
  BOOST_TEST_MESSAGE("Boss-Bodenheimer at t = " << e->time() << ": rho_max " << rho_max << " g/cm^3");
  BOOST_TEST(rho_max > 1e-14);
  double com[3] = {0, 0, 0}, mass = 0;
  for (std::size_t i = 0; i < n; ++i) {
    for (int d = 0; d < 3; ++d) com[d] += m[i] * x[d][i];
    mass += m[i];
  }
  for (double& c : com) c /= mass;
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  const std::size_t k = 200;
  std::partial_sort(order.begin(), order.begin() + k, order.end(),
                    [&](auto a, auto b) { return rho[a] > rho[b]; });
  // Principal axis of the densest particles in the x-y plane (the rotation axis is z).
  double sxx = 0, sxy = 0, syy = 0;
  for (std::size_t q = 0; q < k; ++q) {
    const double dx = x[0][order[q]] - com[0], dy = x[1][order[q]] - com[1];
    sxx += dx * dx, sxy += dx * dy, syy += dy * dy;
  }
  const double angle = 0.5 * std::atan2(2 * sxy, sxx - syy);
  const double ax = std::cos(angle), ay = std::sin(angle);
  double c_pos[2] = {0, 0}, c_neg[2] = {0, 0};
  std::size_t n_pos = 0, n_neg = 0;
  double r_min = 1e300;
  for (std::size_t q = 0; q < k; ++q) {
    const double dx = x[0][order[q]] - com[0], dy = x[1][order[q]] - com[1];
    r_min = std::min(r_min, std::hypot(dx, dy));
    if (dx * ax + dy * ay > 0)
      c_pos[0] += dx, c_pos[1] += dy, ++n_pos;
    else
      c_neg[0] += dx, c_neg[1] += dy, ++n_neg;
  }
  BOOST_REQUIRE(n_pos > 0 && n_neg > 0);
  for (int d = 0; d < 2; ++d) c_pos[d] /= double(n_pos), c_neg[d] /= double(n_neg);
  const double r_pos = std::hypot(c_pos[0], c_pos[1]), r_neg = std::hypot(c_neg[0], c_neg[1]);
  const double cosine = (c_pos[0] * c_neg[0] + c_pos[1] * c_neg[1]) / (r_pos * r_neg);
  BOOST_TEST_MESSAGE("densest " << k << ": groups of " << n_pos << " and " << n_neg << " at r = " << r_pos
                                << ", " << r_neg << " (1e16 cm), cosine " << cosine
                                << ", nearest to the centre " << r_min);
  BOOST_TEST(double(n_pos) >= 0.3 * k);
  BOOST_TEST(double(n_neg) >= 0.3 * k);
  const double softening = 0.05;  // Gravity:softening_length of the scene, 5e14 cm
  BOOST_TEST(r_pos > 4 * softening);
  BOOST_TEST(r_neg > 4 * softening);
  BOOST_TEST(cosine < -0.8);
  BOOST_TEST(r_min > softening);
}
