// Sedov-Taylor blast wave (3D, E = 1, rho = 1, gamma = 5/3) against the similarity solution.
#include <algorithm>
#include <boost/test/unit_test.hpp>

#include "engine/statistics.h"
#include "sph_run.h"
#include "support/sedov.h"

using namespace banyan;
using particles::Field;

namespace {

/// What a Sedov run's density profile says, against the solution for the nominal E = 1 at t.
struct SedovProfile {
  double R = 0;             // analytic shock radius xi0 (E t^2 / rho)^(1/5) for E = 1
  double r_peak = 0;        // centre of the bin (width R/20) of highest mean density
  double rho_peak = 0;      // mean density of the peak bin at width R/10 (as SWIFT's figure)
  double r_half = 0;        // outer radius where the mean density falls to (1 + peak) / 2
  double l1_post = 0;       // volume-weighted L1 of the binned profile over 0.5 R <= r < R
  double l1_post_flat = 0;  // the same for a flat rho = 1 (no blast at all)
};

/// Per-bin mean of the particles' densities in shells of width R / per_R about the centre.
std::vector<double> binned_density(const particles::ParticleStore& gas, double R, int per_R, int nbins) {
  std::vector<double> sum(nbins, 0), count(nbins, 0);
  for (std::size_t i = 0; i < gas.size(); ++i) {
    double r2 = 0;
    for (int d = 0; d < 3; ++d) r2 += std::pow(gas.data<double>(Field::coordinates, d)[i] - 0.5, 2);
    const int b = int(std::sqrt(r2) / (R / per_R));
    if (b < nbins) sum[b] += gas.data<double>(Field::density)[i], count[b] += 1;
  }
  for (int b = 0; b < nbins; ++b) sum[b] = count[b] ? sum[b] / count[b] : 0;
  return sum;
}

SedovProfile sedov_profile(const particles::ParticleStore& gas, double t) {
  const testing::SedovSolution sol(5.0 / 3.0);
  SedovProfile p;
  const double R = p.R = sol.shock_radius(1.0, 1.0, t);
  // Peak position (bins of R/20) and half-maximum radius (linear between bin centres).
  const int fine = 20;
  const auto rho = binned_density(gas, R, fine, 2 * fine);
  int peak = 0;
  for (int b = 0; b < 2 * fine; ++b)
    if (rho[b] > rho[peak]) peak = b;
  p.r_peak = (peak + 0.5) * R / fine;
  const auto coarse = binned_density(gas, R, 10, 20);
  p.rho_peak = *std::max_element(coarse.begin(), coarse.end());
  const double half = 0.5 * (1 + rho[peak]);
  for (int b = peak; b + 1 < 2 * fine; ++b)
    if (rho[b] >= half && rho[b + 1] < half) {
      p.r_half = (b + 0.5 + (rho[b] - half) / (rho[b] - rho[b + 1])) * R / fine;
      break;
    }
  // Post-shock window: each bin against the volume average of the exact profile over the bin.
  double vol = 0;
  for (int b = fine / 2; b < fine; ++b) {
    double exact = 0, w = 0;
    for (int k = 0; k < 64; ++k) {
      const double r = (b + (k + 0.5) / 64) * R / fine;
      exact += sol.density(r, R) * r * r, w += r * r;
    }
    exact /= w;
    p.l1_post += std::fabs(rho[b] - exact) * w;
    p.l1_post_flat += std::fabs(1 - exact) * w;
    vol += w;
  }
  p.l1_post /= vol, p.l1_post_flat /= vol;
  return p;
}

}  // namespace

BOOST_AUTO_TEST_CASE(sedov_similarity_solution_has_the_known_constant) {
  // xi0 = 1.1517 for gamma = 5/3 (Kamm & Timmes 2007, table 2; ../shared/REFERENCES.md).
  testing::SedovSolution s(5.0 / 3.0);
  BOOST_TEST(s.xi0() == 1.1517, boost::test_tools::tolerance(2e-4));
  // Post-shock density 4 rho0 (strong-shock jump (gamma+1)/(gamma-1)); the profile falls with a
  // slope of ~50 behind the shock, so sample within 1e-7 of it.
  BOOST_TEST(s.density(1 - 1e-7, 1.0) == 4.0, boost::test_tools::tolerance(1e-4));
  BOOST_TEST(s.density(0.5, 1.0) < 0.2);  // the evacuated interior
}

BOOST_AUTO_TEST_CASE(sedov_blast_matches_the_similarity_solution) {
  const double t = 0.05;
  auto scene =
      scene::Scene::load(testing::source_path("inputs/sedov_3d.yml").string(), {"InitialConditions:n:24"});
  const auto e0 = engine::compute_statistics(ics::load_initial_conditions(scene)).e_tot();
  auto e = testing::run_scene("inputs/sedov_3d.yml", {"InitialConditions:n:24"}, "sedov_24", 2);
  const auto p = sedov_profile(e->particles().gas(), t);
  const auto s1 = engine::compute_statistics(e->particles());
  const double drift = (s1.e_tot() - e0) / e0;
  BOOST_TEST_MESSAGE("Sedov 24^3: R_exact "
                     << p.R << ", half-maximum radius " << p.r_half / p.R << " R, density peak at "
                     << p.r_peak / p.R << " R (" << p.rho_peak << "), L1 over [0.5, 1) R " << p.l1_post
                     << " (flat rho = 1: " << p.l1_post_flat << "), energy drift " << drift);
  // The bounds come from a resolution study of this scene (n^3 particles, the figures below at
  // n = 24 / 32 / 48 / 64) and from runs with the input broken (at n = 24: blast energy x2, whose
  // shock is 2^(1/5) = 1.149x further out; x1/2, 0.871x; no blast, E = 0).
  //
  // Shock radius: where the mean density falls, outside the peak, to half way between the peak
  // and the background. The kernel (support 2 x 1.83 h, h = 1.2348 / n = 0.15 R at n = 24)
  // spreads the front outwards by a fraction of h: 1.052 / 1.044 / 1.037 / 1.034 R. So 1.05 R
  // within +-0.05 (a third of the shift a factor 2 in energy gives): E x2 measures 1.196,
  // E / 2 0.926, no blast has no front.
  BOOST_TEST(std::fabs(p.r_half / p.R - 1.05) < 0.05);
  // The density peak sits just behind the shock (bins of R/20): 0.925 / 0.925 / 0.975 / 0.975 R;
  // E x2 1.075, E / 2 0.775. Within 1.5 bins of 0.95 R.
  BOOST_TEST(std::fabs(p.r_peak / p.R - 0.95) <= 0.075);
  // Peak density (bins of R/10): the kernel smears the thin shell, so it reaches only part of the
  // strong-shock jump (gamma + 1) / (gamma - 1) = 4: 1.86 / 2.16 / 2.28 / 2.34 (SWIFT 2.47 at
  // 64^3, PERF.md). Above 1.7 at 24^3 (0.43 of the jump; no blast 1.004, E / 2 1.68); a kernel
  // average never exceeds the jump.
  BOOST_TEST(p.rho_peak > 1.7);
  BOOST_TEST(p.rho_peak < 4.0);
  // The post-shock profile: L1 of the binned density (R/20) against the exact shell over
  // 0.5 R <= r < R, volume-weighted, where a flat rho = 1 scores 0.82 (so do no blast and E / 2,
  // whose shell lies further in): 0.359 / 0.317 / 0.134 / 0.093 with resolution, E x2 0.614.
  // Bound 0.45: the 24^3 figure plus 25 %.
  BOOST_TEST(p.l1_post < 0.45);
  // Individual time-steps with the Saitoh & Makino limiter: energy drift measured 1.7e-3
  // (SWIFT 9e-4 at 64^3); without the limiter it is 7e-2, so 5e-3 tells the two apart.
  BOOST_TEST(std::fabs(drift) < 5e-3);
}
