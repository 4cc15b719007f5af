// The end-to-end problems give the same answers with Scheduler:simd scalar (the reference loops,
// double) and auto (Highway kernels; gravity P2P in mixed precision by default). "The same"
// means: the two runs differ by far less than the scheme's own error, so no result of the
// validation suite depends on the back end. The per-kernel rounding bound is in
// test_simd_gravity.cpp and test_simd_sph.cpp; here the differences also grow through a few hundred steps.
#define BOOST_TEST_MODULE simd_end_to_end
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <map>

#include "engine/statistics.h"
#include "sph/sph_run.h"
#include "support/riemann.h"

using namespace banyan;
using particles::Field;

namespace {

/// Values of a field by particle ID (the two runs sort particles alike, but IDs make sure).
std::map<std::uint64_t, double> by_id(const particles::ParticleStore& s, Field f, int component = 0) {
  std::map<std::uint64_t, double> out;
  for (std::size_t i = 0; i < s.size(); ++i)
    out[s.data<std::uint64_t>(Field::particle_ids)[i]] = s.data<double>(f, component)[i];
  return out;
}

/// Mean |a - b| over the particles both hold.
double mean_difference(const std::map<std::uint64_t, double>& a, const std::map<std::uint64_t, double>& b) {
  double sum = 0;
  std::size_t n = 0;
  for (const auto& [id, v] : a) {
    const auto it = b.find(id);
    BOOST_REQUIRE(it != b.end());
    sum += std::fabs(v - it->second);
    ++n;
  }
  return sum / double(n);
}

/// L1 error of Sod's density at t = 0.2 against the exact solution, over the shock, contact
/// and rarefaction (0.6 < x < 1.45).
double sod_l1(const engine::Engine& e) {
  static const testing::ExactRiemann exact({1.0, 0, 1.0}, {0.125, 0, 0.1}, 1.4);
  const auto& g = e.particles().gas();
  double sum = 0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < g.size(); ++i) {
    const double x = g.data<double>(Field::coordinates, 0)[i];
    if (x < 0.6 || x > 1.45) continue;
    sum += std::fabs(g.data<double>(Field::density)[i] - exact.sample((x - 1.0) / 0.2).rho);
    ++n;
  }
  return sum / double(n);
}

}  // namespace

BOOST_AUTO_TEST_CASE(sod_is_the_same_with_scalar_and_simd) {
  // Sod 1D, n = 400 to t = 0.2 (~300 steps): the density fields of the two back ends differ by
  // less than 1e-3 of the scheme's own L1 error against the exact solution (0.0064 at this
  // resolution, test_sod.cpp), and the L1 errors agree to 1e-3.
  const std::vector<std::string> base = {"InitialConditions:n:400"};
  auto with = [&](const char* simd) {
    auto o = base;
    o.push_back(std::string("Scheduler:simd:") + simd);
    return testing::run_scene("inputs/sod_1d.yml", o, std::string("sod_simd_") + simd);
  };
  auto scalar = with("scalar");
  auto simd = with("auto");
  const double e_scalar = sod_l1(*scalar), e_simd = sod_l1(*simd);
  const double diff = mean_difference(by_id(scalar->particles().gas(), Field::density),
                                      by_id(simd->particles().gas(), Field::density));
  BOOST_TEST_MESSAGE("Sod: L1 scalar " << e_scalar << ", simd " << e_simd << "; mean |rho_simd - rho_scalar| "
                                       << diff << "; steps " << scalar->step() << " / " << simd->step());
  BOOST_TEST(scalar->step() == simd->step());
  BOOST_TEST(diff < 1e-3 * e_scalar);
  BOOST_TEST(std::fabs(e_simd - e_scalar) < 1e-3 * e_scalar);
}

BOOST_AUTO_TEST_CASE(evrard_is_the_same_with_scalar_and_simd) {
  // Evrard collapse, 2000 particles to t = 0.4 (gravity and hydro, individual steps): positions
  // differ between the back ends by less than 1e-4 of the sphere's radius on average, while the
  // tree's own force error (theta 0.5, quadrupoles: p99 ~ 1e-3) moves them by ~1e-3 x (a t^2)
  // ~ 1e-4; energies agree to 1e-4 of |E|.
  const std::vector<std::string> base = {"InitialConditions:n:2000", "TimeIntegration:time_end:0.4",
                                         "Statistics:delta_time:0.4"};
  auto with = [&](const char* simd) {
    auto o = base;
    o.push_back(std::string("Scheduler:simd:") + simd);
    return testing::run_scene("inputs/evrard.yml", o, std::string("evrard_simd_") + simd, 2);
  };
  auto scalar = with("scalar");
  auto simd = with("auto");
  double dx = 0;
  for (int d = 0; d < 3; ++d)
    dx += mean_difference(by_id(scalar->particles().gas(), Field::coordinates, d),
                          by_id(simd->particles().gas(), Field::coordinates, d));
  const auto es = engine::compute_statistics(scalar->particles()),
             ev = engine::compute_statistics(simd->particles());
  const double e_scale = std::fabs(es.e_kin) + std::fabs(es.e_int);
  BOOST_TEST_MESSAGE("Evrard: mean |x_simd - x_scalar| " << dx << "; e_kin " << es.e_kin << " / " << ev.e_kin
                                                         << ", e_int " << es.e_int << " / " << ev.e_int);
  BOOST_TEST(dx < 1e-4);
  BOOST_TEST(std::fabs(es.e_kin - ev.e_kin) < 1e-4 * e_scale);
  BOOST_TEST(std::fabs(es.e_int - ev.e_int) < 1e-4 * e_scale);
}

BOOST_AUTO_TEST_CASE(sod_is_the_same_with_the_float_sph_loops) {
  // Scheduler:sph_precision mixed: the density and force loops in float on dimensionless
  // values. Sod 1D, n = 400 to t = 0.2, against the double loops: the density fields differ by
  // less than 1e-3 of the scheme's L1 error (0.0064; measured 3e-6 = 5e-4 of it), the L1 errors
  // agree to 1e-3 of themselves, the step counts to 1 % (a time-step is a power of two below
  // CFL h / v_signal: a signal speed moved by 1e-7 puts a particle sitting at a bin's edge into
  // the next one; measured 548 / 549). Momentum: the gather form conserves it only to the
  // rounding of each particle's sum, which float raises from 1e-16 to ~1e-7 per force; over
  // ~550 steps of random-signed errors the total stays below 1e-5 of sum m |v| (measured 2e-7).
  auto with = [&](const char* precision) {
    return testing::run_scene(
        "inputs/sod_1d.yml", {"InitialConditions:n:400", std::string("Scheduler:sph_precision:") + precision},
        std::string("sod_sph_precision_") + precision);
  };
  auto dbl = with("double");
  auto mixed = with("mixed");
  const double e_double = sod_l1(*dbl), e_mixed = sod_l1(*mixed);
  const double diff = mean_difference(by_id(dbl->particles().gas(), Field::density),
                                      by_id(mixed->particles().gas(), Field::density));
  const auto s = engine::compute_statistics(mixed->particles());
  double m_v = 0;
  const auto& g = mixed->particles().gas();
  for (std::size_t i = 0; i < g.size(); ++i)
    m_v += g.data<double>(Field::masses)[i] * std::fabs(g.data<double>(Field::velocities, 0)[i]);
  BOOST_TEST_MESSAGE("Sod, float SPH loops: L1 double "
                     << e_double << ", mixed " << e_mixed << "; mean |rho_mixed - rho_double| " << diff
                     << "; steps " << dbl->step() << " / " << mixed->step() << "; |P| / sum m|v| "
                     << std::fabs(s.momentum[0]) / m_v);
  BOOST_TEST(std::abs(dbl->step() - mixed->step()) <= 0.01 * double(dbl->step()));
  BOOST_TEST(diff < 1e-3 * e_double);
  BOOST_TEST(std::fabs(e_mixed - e_double) < 1e-3 * e_double);
  BOOST_TEST(std::fabs(s.momentum[0]) < 1e-5 * m_v);
}
