// Adaptive gravitational softening (Gravity:adaptive_softening; Price & Monaghan 2007, MNRAS 374,
// 1347): a gas particle is softened by its SPH kernel support H_i = gamma_K h_i, a pair by the
// mean of both kernels, phi_ij = (phi(r, H_i) + phi(r, H_j)) / 2, and the SPH force loop adds the
// correction -(G/2) sum_j m_j (zeta_i f_i grad W(h_i) + zeta_j f_j grad W(h_j)) that the
// dependence of H on the density brings into the gradient of the potential energy (their eq. 27).
//
// Tested:
//  - the force is the gradient of the potential energy: with P = 0 and v = 0 (the Evrard sphere
//    cold and at rest, 400 particles, direct summation, h converged to 1e-10) the engine's
//    acceleration of a particle equals -(1/m) dE/dx of the potential energy E = (1/2) sum m phi
//    differentiated by central differences over the whole computation (h re-converged at each
//    displaced position), to 1e-4 of |a| (measured 0.4-2.4e-5, the noise of the h iteration, see
//    below); without the correction the pair sum alone (written here) misses it by more than
//    3e-3 of |a| (measured 1.1e-2 .. 1.1e-1), so the bound tests the correction, not only the
//    pairs; and the engine's potential equals the pair sum's;
//  - the tree with adaptive softening against that pair sum: theta 0.5, order 2, the 99th
//    percentile below 1 % as the fixed-softening tree's own test asks;
//  - energy: Evrard (2 000 particles to t = 0.8, 145 steps) conserves energy as well as with
//    fixed softening (measured max |dE/E| 9.3e-5 with, 8.9e-5 without adaptive softening; without
//    the correction terms the adaptive run's error was 7.5e-3): bound 2x the fixed run's; momentum
//    within 3x the fixed run's (the pair terms are antisymmetric; the tree's multipoles are not).
#define BOOST_TEST_MODULE gravity_adaptive_softening
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <string>
#include <vector>

#include "engine/engine.h"
#include "engine/statistics.h"
#include "gravity/gravity_tree.h"
#include "gravity/p2p.h"
#include "hydro/kernels.h"
#include "ics/initial_conditions.h"
#include "space/space.h"
#include "support/test_support.h"

using namespace banyan;
using particles::Field;

namespace {

const std::vector<std::string> kCold = {
    "InitialConditions:n:400",     "Gravity:adaptive_softening:true", "Gravity:solver:direct",
    "SPH:h_tolerance:1e-9",        "SPH:h_newton_accept:0",           "Restarts:enable:false",
    "Snapshots:delta_time:1e300",  "Statistics:delta_time:1e300",     "TimeIntegration:time_end:0.01"};

/// The cold Evrard sphere (u = 0: no pressure; at rest: no viscosity), the particle of ID `id`
/// moved by delta along axis d, after the engine's first force computation (the engine orders
/// the particles by cell: they are found by ID).
std::unique_ptr<engine::Engine> cold_sphere(std::uint64_t id, int d, double delta, const std::string& name) {
  auto scene = scene::Scene::load(testing::source_path("inputs/evrard.yml").string(), kCold);
  auto particles = ics::load_initial_conditions(scene);
  auto& gas = particles.gas();
  for (std::size_t i = 0; i < gas.size(); ++i) gas.data<double>(Field::internal_energy)[i] = 0;
  for (std::size_t i = 0; i < gas.size(); ++i)
    if (gas.data<std::uint64_t>(Field::particle_ids)[i] == id) gas.data<double>(Field::coordinates, d)[i] += delta;
  engine::RunOptions opt;
  opt.output_dir = testing::scratch_dir(name);
  opt.quiet = true;
  opt.threads = 2;
  auto e = std::make_unique<engine::Engine>(std::move(scene), std::move(particles), opt);
  e->begin();
  return e;
}

/// The pair sum with the mean kernel of the gas supports (gravity::p2p_adaptive), without the
/// correction terms: acceleration and potential of gas particle k, G = 1.
gravity::PointField pair_sum(const particles::ParticleStore& g, std::size_t k, double gamma) {
  using O = ScalarOps<double>;
  const double* x[3] = {g.data<double>(Field::coordinates, 0), g.data<double>(Field::coordinates, 1),
                        g.data<double>(Field::coordinates, 2)};
  const double* m = g.data<double>(Field::masses);
  const double* h = g.data<double>(Field::smoothing_length);
  gravity::PointField f;
  const double Hk = gamma * h[k];
  for (std::size_t j = 0; j < g.size(); ++j) {
    if (j == k) continue;
    const double Hj = gamma * h[j];
    gravity::p2p_adaptive<O, gravity::WendlandC2>(x[0][k] - x[0][j], x[1][k] - x[1][j], x[2][k] - x[2][j], m[j],
                                                  Hk, 1 / Hk, Hj, 1 / Hj, f.ax, f.ay, f.az, f.pot);
  }
  return f;
}

double potential_energy(const engine::Engine& e) { return e.statistics_now().e_pot; }

struct Conservation {
  double energy = 0, momentum = 0;  ///< largest |E - E0| / |E0| and |p| over the rows
};

Conservation run_evrard(bool adaptive, const std::string& name) {
  auto scene = scene::Scene::load(testing::source_path("inputs/evrard.yml").string(),
                                  {"InitialConditions:n:2000", "TimeIntegration:time_end:0.8",
                                   std::string("Gravity:adaptive_softening:") + (adaptive ? "true" : "false"),
                                   "Restarts:enable:false", "Snapshots:delta_time:1e300"});
  auto particles = ics::load_initial_conditions(scene);
  engine::RunOptions opt;
  opt.output_dir = testing::scratch_dir(name);
  opt.quiet = true;
  opt.threads = 2;
  engine::Engine e(std::move(scene), std::move(particles), opt);
  e.begin();
  const double e0 = e.statistics_now().e_tot();
  Conservation c;
  while (e.advance()) {
    if (!e.synchronised()) continue;
    const auto s = e.statistics_now();
    c.energy = std::max(c.energy, std::fabs(s.e_tot() - e0) / std::fabs(e0));
    c.momentum = std::max(c.momentum, std::hypot(s.momentum[0], s.momentum[1], s.momentum[2]));
  }
  e.finish();
  return c;
}

}  // namespace

BOOST_AUTO_TEST_CASE(force_is_the_gradient_of_the_potential_energy) {
  const double gamma = hydro::kernel_info(hydro::Kernel::cubic_spline, 3).support_factor;
  auto base = cold_sphere(0, 0, 0.0, "adaptive_base");
  const auto& g0 = base->particles().gas();
  const std::size_t n = g0.size();
  // Particles at the centre, half-way out and near the edge (by radius).
  std::vector<std::size_t> order(n);
  for (std::size_t i = 0; i < n; ++i) order[i] = i;
  double centre[3] = {0, 0, 0};
  for (int d = 0; d < 3; ++d) {
    for (std::size_t i = 0; i < n; ++i) centre[d] += g0.data<double>(Field::coordinates, d)[i];
    centre[d] /= double(n);
  }
  auto radius = [&](std::size_t i) {
    return std::hypot(g0.data<double>(Field::coordinates, 0)[i] - centre[0],
                      g0.data<double>(Field::coordinates, 1)[i] - centre[1],
                      g0.data<double>(Field::coordinates, 2)[i] - centre[2]);
  };
  std::sort(order.begin(), order.end(), [&](auto a, auto b) { return radius(a) < radius(b); });
  // The engine's potential is the pair sum's (the self pair left out).
  for (std::size_t i = 0; i < n; i += 37) {
    const double phi = g0.data<double>(Field::potential)[i];
    BOOST_TEST(std::fabs(phi - pair_sum(g0, i, gamma).pot) <= 1e-12 * std::fabs(phi));
  }
  for (std::size_t k : {order[0], order[n / 2], order[n - 20]}) {
    const double mk = g0.data<double>(Field::masses)[k];
    const double a[3] = {g0.data<double>(Field::acceleration, 0)[k], g0.data<double>(Field::acceleration, 1)[k],
                         g0.data<double>(Field::acceleration, 2)[k]};
    const auto pairs = pair_sum(g0, k, gamma);
    const double p[3] = {pairs.ax, pairs.ay, pairs.az};
    // Central differences at delta = 1e-2 h. The smoothing lengths converge to h_tolerance
    // (1e-9; tighter stalls in rounding) and E is not stationary in h, so each run's E carries
    // ~1e-10 of noise: ~1e-5 of the difference at this delta (measured 0.4-2.4e-5; at 1e-3 h
    // 2e-4: it falls as 1/delta, noise rather than truncation, which is ~(delta/h)^2 smaller).
    const double delta = 1e-2 * g0.data<double>(Field::smoothing_length)[k];
    double grad[3], error = 0, missing = 0;
    for (int d = 0; d < 3; ++d) {
      const std::uint64_t id = g0.data<std::uint64_t>(Field::particle_ids)[k];
      const double ep = potential_energy(*cold_sphere(id, d, delta, "adaptive_plus"));
      const double em = potential_energy(*cold_sphere(id, d, -delta, "adaptive_minus"));
      grad[d] = -(ep - em) / (2 * delta) / mk;
    }
    const double a_norm = std::hypot(a[0], a[1], a[2]);
    error = std::hypot(a[0] - grad[0], a[1] - grad[1], a[2] - grad[2]) / a_norm;
    missing = std::hypot(p[0] - grad[0], p[1] - grad[1], p[2] - grad[2]) / a_norm;
    BOOST_TEST_MESSAGE("particle " << k << " at r = " << radius(k) << ": |a + grad E/m| / |a| = " << error
                                   << ", pairs alone " << missing);
    BOOST_TEST(error < 1e-4);
    BOOST_TEST(missing > 3e-3);
  }
}

BOOST_AUTO_TEST_CASE(tree_with_adaptive_softening_against_the_pair_sum) {
  const double gamma = hydro::kernel_info(hydro::Kernel::cubic_spline, 3).support_factor;
  auto e = cold_sphere(0, 0, 0.0, "adaptive_tree");
  // The engine's smoothing lengths; the tree on the same particles, every one active at tick 0.
  particles::Particles p = e->particles();
  auto& g = p.gas();
  for (std::size_t i = 0; i < g.size(); ++i) g.data<std::int64_t>(Field::ti_end)[i] = 0;
  space::SpaceSettings ss;
  ss.periodic = false;
  ss.cell_split_size = 64;
  space::Space space(ss);
  space.rebuild(p, 0);
  gravity::GravitySettings s;
  s.theta = 0.5;
  s.order = 2;
  s.epsilon = 0.01;
  s.adaptive = true;
  s.gas_support_factor = gamma;
  s.mixed_precision = false;
  gravity::GravityTree tree(s);
  tree.compute_all(space, p, 0);
  std::vector<double> err;
  for (std::size_t i = 0; i < g.size(); ++i) {
    const auto r = pair_sum(g, i, gamma);
    const double* a[3] = {g.data<double>(Field::acceleration, 0), g.data<double>(Field::acceleration, 1),
                          g.data<double>(Field::acceleration, 2)};
    err.push_back(std::hypot(a[0][i] - r.ax, a[1][i] - r.ay, a[2][i] - r.az) / std::hypot(r.ax, r.ay, r.az));
  }
  std::sort(err.begin(), err.end());
  const double p99 = err[std::size_t(0.99 * double(err.size() - 1))];
  BOOST_TEST_MESSAGE("tree, adaptive softening: median " << err[err.size() / 2] << ", 99th percentile " << p99);
  BOOST_TEST(p99 < 1e-2);
}

BOOST_AUTO_TEST_CASE(evrard_conserves_energy_as_with_fixed_softening) {
  const Conservation fixed = run_evrard(false, "adaptive_evrard_fixed");
  const Conservation adaptive = run_evrard(true, "adaptive_evrard_adaptive");
  BOOST_TEST_MESSAGE("Evrard 2000 to t = 0.8: max |dE/E| fixed " << fixed.energy << ", adaptive " << adaptive.energy
                                                                 << "; max |p| " << fixed.momentum << ", "
                                                                 << adaptive.momentum);
  BOOST_TEST(adaptive.energy < 2 * fixed.energy);
  BOOST_TEST(adaptive.momentum < 3 * fixed.momentum);
}
