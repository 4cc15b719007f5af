// The Boss-Bodenheimer test as published, isothermal (Boss & Bodenheimer 1979; Burkert &
// Bodenheimer 1993, MNRAS 264, 798; Bate & Burkert 1997, MNRAS 288, 1060), with adaptive and
// with fixed gravitational softening at the same particle number: inputs/boss_bodenheimer.yml
// with 40 000 particles and its barotropic EOS stiffening only above 1e-12 g/cm^3 (the scene's
// 1e-14 stiffens the bar before it fragments; 1e-12 keeps the gas isothermal through the
// fragmentation and stops the fragments' runaway). Bate & Burkert found that a softening longer
// than the kernel suppresses the fragmentation that a softening equal to it lets happen; here:
//  - with Gravity:adaptive_softening the ends of the bar collapse on their own: the run goes step
//    by step until the densest gas passes 1e-11 g/cm^3 (a thousand times past where the bar's
//    middle stands; measured at 1.38 time units = 1.28 t_ff, before 1.45, the bound of the
//    loop), and then the densest 1 % lies in two condensations on opposite sides of the centre
//    of mass, away from it, each at least ten times denser than any gas near the centre (a decade
//    of density between them: measured 68-81; the bar's ends before they collapse are 2-5 times
//    denser than its middle);
//  - with the scene's fixed 5e14 cm softening the same cloud at that same time has not
//    fragmented: its bar collapses along its length instead (measured contrast 1.7, then below 1
//    as a central maximum held up by the softening forms; the same at 80 000 particles).
// ~2.5 min on two cores.
#define BOOST_TEST_MODULE gravity_fragmentation
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <iomanip>
#include <numeric>
#include <sstream>
#include <string>
#include <vector>

#include "extremes/extremes.h"
#include "sph/sph_run.h"

using namespace banyan;
using particles::Field;

namespace {

// Internal units of the scene: Msun and 1e16 cm.
constexpr double kRhoUnit = 1.98840987e33 / 1e48;  // g/cm^3
constexpr double kSoftening = 0.05;               // the scene's Gravity:softening_length, 5e14 cm

const std::vector<std::string> kIsothermal = {"InitialConditions:n:40000",
                                              "SPH:barotropic_critical_density:502.91"};  // 1e-12 g/cm^3

struct Condensations {
  double rho_max = 0;  // g/cm^3
  std::size_t n_pos = 0, n_neg = 0, k = 0;
  double r_pos = 0, r_neg = 0, cosine = 1, r_min = 0;
  double contrast = 0;  // the lower group peak over the densest gas within 2 softening lengths of the centre
  bool two() const {
    return double(n_pos) >= 0.3 * double(k) && double(n_neg) >= 0.3 * double(k) && r_pos > 4 * kSoftening &&
           r_neg > 4 * kSoftening && cosine < -0.8 && r_min > kSoftening && contrast >= 10;
  }
};

/// The densest 1 % of the gas split by the sign of their projection on their principal axis in
/// the x-y plane (the rotation axis is z), as tests/gravity/test_collapse.cpp splits them.
Condensations condensations(const particles::ParticleStore& g) {
  const std::size_t n = g.size();
  const double* rho = g.data<double>(Field::density);
  const double* x[3] = {g.data<double>(Field::coordinates, 0), g.data<double>(Field::coordinates, 1),
                        g.data<double>(Field::coordinates, 2)};
  const double* m = g.data<double>(Field::masses);
  double com[3] = {0, 0, 0}, mass = 0;
  for (std::size_t i = 0; i < n; ++i) {
    for (int d = 0; d < 3; ++d) com[d] += m[i] * x[d][i];
    mass += m[i];
  }
  for (double& c : com) c /= mass;
  Condensations out;
  out.k = n / 100;
  std::vector<std::size_t> order(n);
  std::iota(order.begin(), order.end(), 0);
  std::partial_sort(order.begin(), order.begin() + out.k, order.end(), [&](auto a, auto b) { return rho[a] > rho[b]; });
  out.rho_max = rho[order[0]] * kRhoUnit;
  double sxx = 0, sxy = 0, syy = 0;
  for (std::size_t q = 0; q < out.k; ++q) {
    const double dx = x[0][order[q]] - com[0], dy = x[1][order[q]] - com[1];
    sxx += dx * dx, sxy += dx * dy, syy += dy * dy;
  }
  const double angle = 0.5 * std::atan2(2 * sxy, sxx - syy);
  const double ax = std::cos(angle), ay = std::sin(angle);
  double c_pos[2] = {0, 0}, c_neg[2] = {0, 0}, peak_pos = 0, peak_neg = 0;
  out.r_min = 1e300;
  for (std::size_t q = 0; q < out.k; ++q) {
    const std::size_t i = order[q];
    const double dx = x[0][i] - com[0], dy = x[1][i] - com[1];
    out.r_min = std::min(out.r_min, std::hypot(dx, dy));
    if (dx * ax + dy * ay > 0)
      c_pos[0] += dx, c_pos[1] += dy, ++out.n_pos, peak_pos = std::max(peak_pos, rho[i]);
    else
      c_neg[0] += dx, c_neg[1] += dy, ++out.n_neg, peak_neg = std::max(peak_neg, rho[i]);
  }
  if (out.n_pos == 0 || out.n_neg == 0) return out;
  for (int d = 0; d < 2; ++d) c_pos[d] /= double(out.n_pos), c_neg[d] /= double(out.n_neg);
  out.r_pos = std::hypot(c_pos[0], c_pos[1]), out.r_neg = std::hypot(c_neg[0], c_neg[1]);
  out.cosine = (c_pos[0] * c_neg[0] + c_pos[1] * c_neg[1]) / (out.r_pos * out.r_neg);
  double centre = 0;
  for (std::size_t i = 0; i < n; ++i)
    if (std::hypot(x[0][i] - com[0], x[1][i] - com[1], x[2][i] - com[2]) < 2 * kSoftening) centre = std::max(centre, rho[i]);
  out.contrast = centre > 0 ? std::min(peak_pos, peak_neg) / centre : 1e300;
  return out;
}

std::string describe(const Condensations& c) {
  std::ostringstream os;
  os << std::setprecision(3) << "rho_max " << c.rho_max << " g/cm^3, groups of " << c.n_pos << " and " << c.n_neg
     << " of " << c.k << " at r = " << c.r_pos << ", " << c.r_neg << " (1e16 cm), cosine " << c.cosine
     << ", nearest to the centre " << c.r_min << ", contrast " << c.contrast;
  return os.str();
}

}  // namespace

BOOST_AUTO_TEST_CASE(isothermal_cloud_fragments_with_adaptive_softening_before_it_does_with_fixed) {
  // Adaptive softening, step by step until the densest gas passes 1e-11 g/cm^3.
  auto overrides = kIsothermal;
  overrides.push_back("Gravity:adaptive_softening:true");
  overrides.push_back("TimeIntegration:time_end:1.45");
  auto owned = testing::scene_engine("inputs/boss_bodenheimer.yml", overrides, "fragmentation_adaptive", 2);
  engine::Engine& adaptive = *owned;
  adaptive.begin();
  const auto& gas = adaptive.particles().gas();
  auto rho_max = [&] {
    const double* rho = gas.data<double>(Field::density);
    return *std::max_element(rho, rho + gas.size()) * kRhoUnit;
  };
  while (rho_max() < 1e-11 && adaptive.advance()) {
  }
  const double t_star = adaptive.time();
  const Condensations a = condensations(gas);
  BOOST_TEST_MESSAGE("adaptive softening at t = " << t_star << ": " << describe(a));
  BOOST_TEST(testing::first_non_finite(adaptive.particles()).empty(), testing::first_non_finite(adaptive.particles()));
  BOOST_REQUIRE_MESSAGE(a.rho_max >= 1e-11, "the densest gas never passed 1e-11 g/cm^3 by t = 1.45");
  BOOST_TEST(a.two(), describe(a));

  // Fixed softening, the same cloud to the same time.
  overrides = kIsothermal;
  overrides.push_back("TimeIntegration:time_end:" + std::to_string(t_star));
  auto fixed = testing::run_scene("inputs/boss_bodenheimer.yml", overrides, "fragmentation_fixed", 2);
  const Condensations f = condensations(fixed->particles().gas());
  BOOST_TEST_MESSAGE("fixed softening at t = " << fixed->time() << ": " << describe(f));
  BOOST_TEST(!f.two(), describe(f));
  BOOST_TEST(f.contrast < 10, describe(f));
}
