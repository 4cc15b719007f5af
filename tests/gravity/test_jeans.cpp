// Jeans instability of a periodic, isothermal, self-gravitating gas: SPH and TreePM together
// against linear theory (Jeans 1902; Binney & Tremaine 2008, sec. 5.1). The generator `jeans`
// puts one density mode rho = 1 + A cos(k x), k = 2 pi / L, at rest, into a unit cube (G = 1,
// rho0 = 1, 4 pi G rho0 = 12.566, k^2 = 39.478); its amplitude then follows
//     A cos(omega t),  omega^2 = c_s^2 k^2 - 4 pi G rho0 > 0   (stable),
//     A cosh(gamma t), gamma^2 = 4 pi G rho0 - c_s^2 k^2 > 0   (unstable).
// Here c_s^2 k^2 = 2 and 1/2 times 4 pi G rho0: omega = 3.5449 and gamma = 2.5066. The amplitude
// is measured at every step as 2 sum m cos(k x) / M and fitted (least squares over the rate).
//
// Resolution: 24^3 particles (24 per wavelength) on a cubic lattice, mesh 48 (a multiple of the
// lattice's 24: no aliasing beat, README), to t = 1 (128 steps, ~10 s each run on 2 threads). Quintic-spline SPH kernel: on a cubic lattice the SPH
// pressure gradient carries a lattice error that does not fall with resolution (the discrete
// kernel-gradient sum is not -I there): measured at t = 0 the cubic spline's acceleration is
// 0.88 of -grad(P)/rho at 16, 24, 32 and 48 particles per wavelength (so its sound speed is 6 %
// low and the stable omega 13 % low), the quintic spline's 1.036 (the Wendland C2's 0.96). With
// the quintic spline measured omega = 3.636 (+2.6 %) and gamma = 2.432 (-3.0 %) at 24^3 (with a
// 32^3 mesh 3.640 and 2.429: the SPH lattice error dominates); at 16^3 +4.0 % and -4.5 %. Bound: 5 % (the issue's), which a missing mesh (no long-range force: the
// mode is L long) or a wrong G in either part exceeds many times over.
#define BOOST_TEST_MODULE gravity_jeans
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <numbers>
#include <string>
#include <vector>

#include "engine/engine.h"
#include "ics/initial_conditions.h"
#include "support/test_support.h"

using namespace banyan;
using particles::Field;

namespace {

struct Series {
  std::vector<double> t, amplitude;
};

Series run_jeans(double sound_speed, const std::string& name) {
  const std::string yaml =
      "Scene:\n  hydro: true\n  self_gravity: true\n  boundary: periodic\nPhysicalConstants:\n  G: 1\n"
      "SPH:\n  eos: isothermal\n  isothermal_sound_speed: " + std::to_string(sound_speed) +
      "\n  kernel: quintic_spline\nGravity:\n  mesh_side_length: 48\n  softening_length: 0.005\n"
      "TimeIntegration:\n  time_end: 1.0\nInitialConditions:\n  generator: jeans\n  n: 24\n  amplitude: 0.005\n"
      "Snapshots:\n  delta_time: 1e300\nRestarts:\n  enable: false\n";
  scene::Scene scene = scene::Scene::from(scene::Parameters::from_string(yaml, "jeans test scene"));
  auto particles = ics::load_initial_conditions(scene);
  engine::RunOptions opt;
  opt.output_dir = testing::scratch_dir(name);
  opt.quiet = true;
  opt.threads = 2;
  engine::Engine e(std::move(scene), std::move(particles), opt);
  const double k = 2 * std::numbers::pi;
  Series s;
  auto sample = [&] {
    const std::vector<double> x = e.values_at_time(0, Field::coordinates);
    const auto& gas = e.particles().gas();
    const double* m = gas.data<double>(Field::masses);
    double sum = 0, total = 0;
    for (std::size_t i = 0; i < gas.size(); ++i) sum += m[i] * std::cos(k * x[i]), total += m[i];
    s.t.push_back(e.time());
    s.amplitude.push_back(2 * sum / total);
  };
  e.begin();
  sample();
  while (e.advance()) sample();
  e.finish();
  return s;
}

/// The rate r of the least-squares fit A0 f(r t), f = cos or cosh, over r in [0.5, 6] (steps
/// 1e-4, then the same about the best).
double fit_rate(const Series& s, bool oscillating) {
  auto residual = [&](double r) {
    double ff = 0, af = 0, aa = 0;
    for (std::size_t i = 0; i < s.t.size(); ++i) {
      const double f = oscillating ? std::cos(r * s.t[i]) : std::cosh(r * s.t[i]);
      ff += f * f, af += s.amplitude[i] * f, aa += s.amplitude[i] * s.amplitude[i];
    }
    return aa - af * af / ff;
  };
  double best = 0.5, best_res = residual(0.5);
  for (double r = 0.5; r <= 6; r += 1e-3)
    if (const double q = residual(r); q < best_res) best = r, best_res = q;
  for (double r = best - 1e-3; r <= best + 1e-3; r += 1e-5)
    if (const double q = residual(r); q < best_res) best = r, best_res = q;
  return best;
}

constexpr double kFourPiGRho = 4 * std::numbers::pi;
constexpr double kK2 = 4 * std::numbers::pi * std::numbers::pi;

}  // namespace

BOOST_AUTO_TEST_CASE(stable_mode_oscillates_at_the_jeans_frequency) {
  const double cs = std::sqrt(2 * kFourPiGRho / kK2);
  const Series s = run_jeans(cs, "jeans_stable");
  const double omega = fit_rate(s, true), theory = std::sqrt(cs * cs * kK2 - kFourPiGRho);
  BOOST_TEST_MESSAGE("stable: omega " << omega << ", theory " << theory << " (" << s.t.size() << " samples)");
  BOOST_TEST(std::fabs(omega / theory - 1) < 0.05);
}

BOOST_AUTO_TEST_CASE(unstable_mode_grows_at_the_jeans_rate) {
  const double cs = std::sqrt(0.5 * kFourPiGRho / kK2);
  const Series s = run_jeans(cs, "jeans_unstable");
  const double gamma = fit_rate(s, false), theory = std::sqrt(kFourPiGRho - cs * cs * kK2);
  BOOST_TEST_MESSAGE("unstable: gamma " << gamma << ", theory " << theory << "; amplitude " << s.amplitude.front()
                                        << " -> " << s.amplitude.back());
  BOOST_TEST(std::fabs(gamma / theory - 1) < 0.05);
}
