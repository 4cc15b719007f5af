// Noh (1987) implosion (3D) and the Gresho & Chan (1990) vortex (2D).
#include <boost/test/unit_test.hpp>

#include "sph_run.h"

using namespace banyan;
using particles::Field;

namespace {

struct NohProfile {
  double shock_radius = 0, post_density = 0, pre_error = 0;
};

/// Radial profile about the box centre (1, 1, 1) at t, in shells of 0.025: the shock radius
/// (where the mean radial velocity, -1 ahead of the shock and 0 behind it, crosses -1/2; linear
/// between shell centres), the mean density inside 0.6 of that radius (past the wall-heated core
/// r < 0.05), and the largest relative error of the pre-shock profile (1 + t/r)^2 for r in
/// [0.4, 0.5] (inside r < 1 - t where the periodic box does not matter).
NohProfile noh_profile(const engine::Engine& e, double t) {
  const auto& gas = e.particles().gas();
  const double dr = 0.025;
  const int nb = 24;
  std::vector<double> rho(nb, 0), vr(nb, 0), cnt(nb, 0);
  for (std::size_t i = 0; i < gas.size(); ++i) {
    double x[3], r = 0, v = 0;
    for (int d = 0; d < 3; ++d)
      x[d] = gas.data<double>(Field::coordinates, d)[i] - 1.0, r = std::hypot(r, x[d]);
    const int b = int(r / dr);
    if (b >= nb || r == 0) continue;
    for (int d = 0; d < 3; ++d) v += x[d] / r * gas.data<double>(Field::velocities, d)[i];
    rho[b] += gas.data<double>(Field::density)[i], vr[b] += v, cnt[b] += 1;
  }
  for (int b = 0; b < nb; ++b)
    if (cnt[b]) rho[b] /= cnt[b], vr[b] /= cnt[b];
  NohProfile p;
  for (int b = 0; b + 1 < nb; ++b)
    if (vr[b] > -0.5 && vr[b + 1] <= -0.5) {
      p.shock_radius = (b + 0.5 + (vr[b] + 0.5) / (vr[b] - vr[b + 1])) * dr;
      break;
    }
  double s = 0, c = 0;
  for (int b = 0; b < nb; ++b) {
    const double r = (b + 0.5) * dr;
    if (cnt[b] && r > 0.05 && r < 0.6 * p.shock_radius) s += rho[b] * cnt[b], c += cnt[b];
    if (cnt[b] && r >= 0.4 && r <= 0.5)
      p.pre_error = std::max(p.pre_error, std::fabs(rho[b] / std::pow(1 + t / r, 2) - 1));
  }
  p.post_density = c ? s / c : 0;
  return p;
}

}  // namespace

BOOST_AUTO_TEST_CASE(noh_implosion_approaches_the_analytic_solution) {
  // Noh (1987), gamma = 5/3: the shock at r = t/3, post-shock density 64, pre-shock (1 + t/r)^2.
  auto coarse = testing::run_scene("inputs/noh_3d.yml", {"InitialConditions:n:20"}, "noh_20", 2);
  auto half = testing::run_scene(
      "inputs/noh_3d.yml", {"InitialConditions:n:32", "TimeIntegration:time_end:0.3"}, "noh_32_half", 2);
  auto fine = testing::run_scene("inputs/noh_3d.yml", {"InitialConditions:n:32"}, "noh_32", 2);
  const auto a = noh_profile(*coarse, 0.6), h = noh_profile(*half, 0.3), b = noh_profile(*fine, 0.6);
  const double speed = (b.shock_radius - h.shock_radius) / 0.3;
  for (const auto& [name, p] : {std::pair{"n=20, t=0.6", a}, {"n=32, t=0.3", h}, {"n=32, t=0.6", b}})
    BOOST_TEST_MESSAGE("Noh " << name << ": shock at " << p.shock_radius << ", post-shock rho "
                              << p.post_density << ", pre-shock error " << p.pre_error);
  BOOST_TEST_MESSAGE("Noh n=32: shock speed over t in [0.3, 0.6] " << speed);
  // The bounds come from a resolution study of this scene (n^3 particles in the box of side 2;
  // figures at t = 0.6 for n = 20 / 32 / 48) and from runs with the input broken, at n = 32:
  // gamma = 1.4 (analytic: shock speed 0.2, compression 216) and no viscosity (constant
  // alpha = 0).
  //
  // The pre-shock flow is smooth and resolved: (1 + t/r)^2 within 6 % at n = 32 (measured 3.7 %,
  // 3.6 % at n = 48; the kernel smooths the r^-2 profile by O((h/r)^2) ~ 2 %). At n = 20 the
  // smeared shock reaches into the window, so it is not checked there.
  BOOST_TEST(b.pre_error < 0.06);
  // Post-shock density. The shock (radius 0.2 = 3 particle spacings at n = 32) is under-resolved
  // at what CI affords: SPH smears it, and the wall-heated core stays underdense. The density
  // inside 0.6 of the shock radius converges slowly towards 64: 13.2 / 20.0 / 28.4, ~n^0.9. At
  // n = 32 it must be 20 within 15 % (gamma = 1.4: 50.5; no viscosity: the particles stream into
  // a central clump, 271), must rise from n = 20 by more than 1.3
  // (measured 1.52, n^0.9 gives 1.53), and a kernel average never exceeds the analytic 64.
  BOOST_TEST(std::fabs(b.post_density / 20.0 - 1) < 0.15);
  BOOST_TEST(b.post_density > a.post_density * 1.3);
  BOOST_TEST(b.post_density < 64.0);
  // Shock position. With less compression the shock runs ahead of t/3 = 0.2, by what mass
  // conservation asks of the lower density; the lead falls as 1/n: 0.200 / 0.120 / 0.074 at
  // t = 0.6 (1.6 pre-shock smoothing lengths, h = 1.2348 x 2 / n). At n = 32: 0.12 within 25 %
  // (gamma = 1.4: 0.008; no viscosity, no shock: the v_r = -1/2 point at -0.07), and falling
  // from n = 20 by more than 1.3 (1/n gives 1.6, measured 1.67).
  BOOST_TEST(std::fabs((b.shock_radius - 0.2) / 0.12 - 1) < 0.25);
  BOOST_TEST((a.shock_radius - 0.2) > 1.3 * (b.shock_radius - 0.2));
  // Shock speed 1/3, from the shock radius at t = 0.3 and 0.6 (the lead, set while the shock
  // forms, cancels): 0.415 / 0.330 / 0.311 for n = 20 / 32 / 48. Within 0.05 of 1/3 at n = 32
  // (gamma = 1.4: 0.161; no viscosity: 0.190).
  BOOST_TEST(std::fabs(speed - 1.0 / 3.0) < 0.05);
}

BOOST_AUTO_TEST_CASE(gresho_vortex_stays_steady) {
  // One turn of the vortex peak (r = 0.2, v = 1): t = 2 pi 0.2 = 1.2566. The L1 error of v_phi
  // against the initial (steady) profile over r < 0.5.
  auto l1_of = [](const engine::Engine& e) {
    const auto& gas = e.particles().gas();
    double l1 = 0;
    std::size_t n = 0;
    for (std::size_t i = 0; i < gas.size(); ++i) {
      const double x = gas.data<double>(Field::coordinates, 0)[i] - 0.5,
                   y = gas.data<double>(Field::coordinates, 1)[i] - 0.5;
      const double r = std::hypot(x, y);
      if (r >= 0.5 || r == 0) continue;
      const double vphi =
          (-y * gas.data<double>(Field::velocities, 0)[i] + x * gas.data<double>(Field::velocities, 1)[i]) /
          r;
      const double exact = r < 0.2 ? 5 * r : (r < 0.4 ? 2 - 5 * r : 0.0);
      l1 += std::fabs(vphi - exact);
      ++n;
    }
    return l1 / double(n);
  };
  auto coarse = testing::run_scene("inputs/gresho_2d.yml", {"InitialConditions:n:32"}, "gresho_32", 2);
  auto fine = testing::run_scene("inputs/gresho_2d.yml", {"InitialConditions:n:64"}, "gresho_64", 2);
  const double a = l1_of(*coarse), b = l1_of(*fine);
  BOOST_TEST_MESSAGE("Gresho L1(v_phi) after one turn: n=32 " << a << ", n=64 " << b);
  // The vortex is a steady solution, so any error is the scheme's (E0 errors and viscosity in
  // the shear): it must fall with resolution, by at least 1.3 from 32^2 to 64^2 (measured 1.52,
  // L1 0.146 -> 0.096). The absolute bound 0.12 at 64^2 is the measured value plus 25 %, a
  // regression guard: the vortex smeared out by a broken viscosity switch errs by ~0.3-0.5.
  BOOST_TEST(b < 0.12);
  BOOST_TEST(b < a / 1.3);
}
