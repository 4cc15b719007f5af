// Degenerate particle sets: coincident (r = 0) and nearly coincident (r = 1e-12 h) particles for
// SPH and for softened gravity, a single particle, two particles, all particles in one cell,
// mostly empty cells, and a 3D scene whose particles all lie on one plane. Each run has the NaN
// detector on and ends with every value finite and the conserved quantities within stated bounds.
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <cmath>

#include "extremes.h"
#include "gravity/p2p.h"
#include "hydro/kernels.h"

using namespace banyan;
using particles::Field;

namespace {

/// Gas in a periodic unit box (uniform generator: a cubic lattice of n^3 particles, rho = 1).
/// The SPH loops in double: the momentum checks below are at double's rounding (the float
/// loops conserve momentum to float's, tests/sph/test_conservation.cpp).
const char* kPeriodicGas = R"(Scene:
  boundary: periodic
  hydro: true
  box_size: 1
Scheduler:
  sph_precision: double
TimeIntegration:
  time_end: 0.05
  dt_max: 0.01
  dt_min: 1e-10
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 0.005
InitialConditions:
  generator: uniform
  n: 10
  background_u: 1
)";

/// Gas in an open box, no gravity.
const char* kOpenGas = R"(Scene:
  boundary: open
  hydro: true
  box_size: 4
TimeIntegration:
  time_end: 0.1
  dt_max: 0.01
  dt_min: 1e-10
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 0.01
InitialConditions:
  generator: uniform
SPH:
  h_max: 1
)";

/// Collisionless particles under self-gravity (G = 1) in an open box.
const char* kGravity = R"(Scene:
  boundary: open
  self_gravity: true
PhysicalConstants:
  G: 1
TimeIntegration:
  time_end: 0.1
  dt_max: 0.01
  dt_min: 1e-10
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 0.01
InitialConditions:
  generator: plummer
  n: 1000
)";

double total_momentum(const particles::Particles& p) {
  const auto s = engine::compute_statistics(p);
  return std::hypot(s.momentum[0], s.momentum[1], s.momentum[2]);
}

/// Sum of m |v|: the scale against which momentum round-off is judged.
double momentum_scale(const particles::Particles& p) {
  double s = 0;
  for (const auto& store : p.species)
    for (std::size_t i = 0; i < store.size(); ++i)
      s += store.data<double>(Field::masses)[i] * std::hypot(store.data<double>(Field::velocities, 0)[i],
                                                             store.data<double>(Field::velocities, 1)[i],
                                                             store.data<double>(Field::velocities, 2)[i]);
  return s;
}

/// Index of the particle with ID `id` in `store` (the engine re-sorts particles by cell).
std::size_t index_of(const particles::ParticleStore& store, std::uint64_t id) {
  const auto* ids = store.data<std::uint64_t>(Field::particle_ids);
  return static_cast<std::size_t>(std::find(ids, ids + store.size(), id) - ids);
}

double distance(const particles::ParticleStore& s, std::size_t i, std::size_t j) {
  double r2 = 0;
  for (int d = 0; d < 3; ++d)
    r2 += std::pow(s.data<double>(Field::coordinates, d)[i] - s.data<double>(Field::coordinates, d)[j], 2);
  return std::sqrt(r2);
}

double distance_between(const particles::ParticleStore& a, std::size_t i, const particles::ParticleStore& b,
                        std::size_t j) {
  double r2 = 0;
  for (int d = 0; d < 3; ++d)
    r2 += std::pow(a.data<double>(Field::coordinates, d)[i] - b.data<double>(Field::coordinates, d)[j], 2);
  return std::sqrt(r2);
}

}  // namespace

BOOST_AUTO_TEST_CASE(coincident_and_nearly_coincident_gas_particles) {
  // A 10^3 lattice with two extra particles: one on top of particle 1 (r = 0), one at 1e-12 h
  // from particle 500. The pair formulas mask r = 0 (no direction: no force, no heating); at
  // 1e-12 h the kernel gradient is linear in r, so dW/dr / r stays finite. The extra mass makes
  // the two spots overdense: they push their neighbours out, so the run has dynamics.
  auto scene = testing::scene_of(kPeriodicGas);
  auto generated = ics::load_initial_conditions(scene);
  auto gas = testing::gas_of(generated.gas());
  auto twin = gas[0];
  auto near = gas[499];
  near.x[0] += 1e-12 * near.h;
  gas.push_back(twin);  // ID 1001, on ID 1
  gas.push_back(near);  // ID 1002, 1e-12 h from ID 500
  auto p = testing::gas_particles(scene, gas);
  const auto s0 = engine::compute_statistics(p);
  auto e = testing::run_engine(scene, std::move(p), "coincident_gas", 2);
  const auto& g = e->particles().gas();
  BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
  BOOST_TEST(testing::min_internal_energy(e->particles()) >= 0.0);
  const double r_twin = distance(g, index_of(g, 1), index_of(g, 1001));
  const double r_near = distance(g, index_of(g, 500), index_of(g, 1002));
  const auto s1 = engine::compute_statistics(e->particles());
  const double drift = std::fabs(s1.e_tot() - s0.e_tot()) / s0.e_tot();
  BOOST_TEST_MESSAGE("coincident gas: " << e->step() << " steps, pair separations " << r_twin << " and "
                                        << r_near << ", momentum " << total_momentum(e->particles()) << " of "
                                        << momentum_scale(e->particles()) << ", energy drift " << drift);
  // The coincident pair sees the same neighbours in the same order: it stays together up to
  // round-off (no force acts along a direction it does not have).
  BOOST_TEST(r_twin < 1e-12);
  BOOST_TEST(std::isfinite(r_near));
  // Pairwise antisymmetric forces: momentum is conserved to round-off (~1e-16 per pair term,
  // ~1e5 pair updates of O(1e-3) momentum).
  BOOST_TEST(total_momentum(e->particles()) < 1e-12);
  // Energy: individual time-steps with the limiter, 0.05 time units; measured ~1e-6. The bound
  // 1e-4 is the Sod conservation test's for individual steps (tests/sph/test_conservation.cpp).
  BOOST_TEST(drift < 1e-4);
}

BOOST_AUTO_TEST_CASE(softened_p2p_at_zero_and_tiny_separations) {
  // r = 0: zero force, potential -m/epsilon (the Plummer-equivalent depth). r = 1e-12 h: the
  // softened force is harmonic in the core, a = -m f(0) dx: it must be finite and scale linearly
  // with r, so a(1e-12 h) / a(1e-6 h) = 1e-6 (to 1e-6 relative: the cores' f(r) - f(0) is
  // O((r/h)^2) for Plummer and the spline, O(r/h) for Wendland C2 whose f has a kink at 0,
  // 1e-6 at r = 1e-6 h), and the potential equals phi(0) to 1e-12.
  using D = ScalarOps<double>;
  const double eps = 0.01, m = 2.0;
  auto check = [&](auto kernel, const char* name) {
    using K = decltype(kernel);
    const auto len = gravity::softening_length(K::kind, eps);
    auto field = [&](double r) {
      double ax = 0, ay = 0, az = 0, pot = 0;
      gravity::p2p<D, K>(r, 0.0, 0.0, m, len.h, len.h_inv, ax, ay, az, pot);
      return std::array<double, 4>{ax, ay, az, pot};
    };
    const auto at0 = field(0), tiny = field(1e-12 * len.h), small = field(1e-6 * len.h);
    for (double v : {at0[0], at0[3], tiny[0], tiny[1], tiny[2], tiny[3]}) BOOST_TEST(std::isfinite(v), name);
    BOOST_TEST(at0[0] == 0.0, name);
    BOOST_TEST(at0[3] == -m / eps, boost::test_tools::tolerance(1e-12));
    BOOST_TEST(tiny[0] < 0.0, name);  // towards the source at -dx
    BOOST_TEST(tiny[0] / small[0] == 1e-6, boost::test_tools::tolerance(2e-6));
    BOOST_TEST(tiny[3] == at0[3], boost::test_tools::tolerance(1e-12));
  };
  check(gravity::Plummer{}, "plummer");
  check(gravity::CubicSpline{}, "spline");
  check(gravity::WendlandC2{}, "wendland_c2");
}

BOOST_AUTO_TEST_CASE(coincident_and_nearly_coincident_particles_under_gravity) {
  // A Plummer sphere of 1000 with a particle on top of ID 1 and one at 1e-12 epsilon from ID 2,
  // for both solvers and the compact and Plummer softenings, to t = 0.1.
  for (std::string solver : {"tree", "direct"})
    for (std::string softening : {"wendland_c2", "plummer"}) {
      auto scene =
          testing::scene_of(kGravity, {"Gravity:solver:" + solver, "Gravity:softening:" + softening});
      auto p = ics::load_initial_conditions(scene);
      auto& c = p.collisionless();
      const auto copy = c;
      c.append_from(copy, 0);
      c.append_from(copy, 1);
      const std::size_t n = c.size();
      c.data<std::uint64_t>(Field::particle_ids)[n - 2] = 1001;
      c.data<std::uint64_t>(Field::particle_ids)[n - 1] = 1002;
      c.data<double>(Field::coordinates, 0)[n - 1] += 1e-12 * 0.01;
      const auto momentum0 = engine::compute_statistics(p).momentum;
      auto e = testing::run_engine(scene, std::move(p), "coincident_gravity_" + solver + "_" + softening);
      const std::string what = solver + "/" + softening;
      BOOST_TEST(testing::first_non_finite(e->particles()).empty(),
                 what << ": " << testing::first_non_finite(e->particles()));
      const auto s = testing::summarize_statistics(
          testing::run_dir("coincident_gravity_" + solver + "_" + softening), 1.0);
      const auto& g = e->particles().collisionless();
      BOOST_TEST_MESSAGE(what << ": " << e->step() << " steps, energy drift (of |E0|) " << s.max_energy_drift
                              << ", separations " << distance(g, index_of(g, 1), index_of(g, 1001)) << " "
                              << distance(g, index_of(g, 2), index_of(g, 1002)));
      BOOST_TEST(s.all_finite, what);
      // |E0| = 3 pi / 64 = 0.147 for the Plummer sphere: the drift is given relative to 1 here;
      // leapfrog with dt = min(dt_max, sqrt(2 eta eps / |a|)) over 0.1 time units, measured
      // < 1e-5; the coincident pairs add a bound pair of depth m/epsilon = 0.1 whose energy is
      // integrated by the same steps. 1e-4 leaves a decade.
      BOOST_TEST(s.max_energy_drift < 1e-4, what);
      // The direct sum is pairwise antisymmetric: momentum is kept to round-off (the tree's is
      // not exact: multipoles act on leaves without the reaction).
      const auto momentum1 = engine::compute_statistics(e->particles()).momentum;
      const double dp =
          std::hypot(momentum1[0] - momentum0[0], momentum1[1] - momentum0[1], momentum1[2] - momentum0[2]);
      BOOST_TEST_MESSAGE(what << ": momentum change " << dp);
      if (solver == "direct") BOOST_TEST(dp < 1e-12, what);
    }
}

namespace {

/// One gas particle alone in an open box, from h0 (SPH:h_max = 1), run to t = 0.1.
void single_gas_particle(double h0, const std::vector<std::string>& overrides, const std::string& name) {
  // No neighbour: its smoothing length grows to SPH:h_max and its density is its own kernel's;
  // no force acts, so it drifts at its velocity and u does not change.
  auto scene = testing::scene_of(kOpenGas, overrides);
  testing::GasParticle g;
  g.x = {1, 2, 3};
  g.v = {0.5, -1, 2};
  g.h = h0;
  g.u = 0.7;
  auto e = testing::run_engine(scene, testing::gas_particles(scene, {g}), name);
  const auto& s = e->particles().gas();
  BOOST_TEST(testing::first_non_finite(e->particles()).empty(),
             name << ": " << testing::first_non_finite(e->particles()));
  for (int d = 0; d < 3; ++d)
    BOOST_TEST(s.data<double>(Field::coordinates, d)[0] == g.x[d] + g.v[d] * 0.1,
               boost::test_tools::tolerance(1e-12));
  BOOST_TEST(s.data<double>(Field::internal_energy)[0] == 0.7);
  BOOST_TEST(s.data<double>(Field::smoothing_length)[0] == 1.0);  // SPH:h_max
  // The density is the self-contribution m W(0, h) at the final h = 1 (the scenes' cubic
  // spline): what the ghost derived it from was the complete sum at that h, not the partial
  // one of a pass whose h outgrew its pairs (0 here).
  using Cubic3 = hydro::KernelFunctions<hydro::Kernel::cubic_spline, 3>;
  BOOST_TEST(s.data<double>(Field::density)[0] == Cubic3::self_factor * g.m,
             boost::test_tools::tolerance(1e-12));
  BOOST_TEST(s.data<double>(Field::velocity_divergence)[0] == 0.0);
  if (s.has(Field::viscosity_alpha)) {
    // Morris & Monaghan with no compression (div v = 0): alpha only decays from its initial
    // SPH:viscosity_alpha = 0.8 towards viscosity_alpha_min = 0.1, on tau = h / (0.1 c) >= 1.1
    // (c = 0.88), so by under 10 % in 0.1 time units.
    const double alpha = s.data<double>(Field::viscosity_alpha)[0];
    BOOST_TEST(alpha <= 0.8, name << ": alpha " << alpha);
    BOOST_TEST(alpha > 0.72, name << ": alpha " << alpha);
  }
}

}  // namespace

BOOST_AUTO_TEST_CASE(a_single_particle) {
  // Gas: starting at h_max; and starting 10 times smaller with constant viscosity.
  single_gas_particle(1.0, {}, "single_gas_at_h_max");
  single_gas_particle(0.1, {"SPH:time_dependent_viscosity:false"}, "single_gas_constant_viscosity");
  // A collisionless particle under self-gravity: its own field is left out, so it moves freely.
  auto scene = testing::scene_of(kGravity);
  auto p = particles::Particles::for_modules(scene.modules);
  auto& c = p.collisionless();
  c.resize(1);
  c.data<double>(Field::masses)[0] = 1;
  c.data<double>(Field::velocities, 0)[0] = 3;
  c.data<std::uint64_t>(Field::particle_ids)[0] = 1;
  auto e = testing::run_engine(scene, std::move(p), "single_gravity");
  const auto& s = e->particles().collisionless();
  BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
  BOOST_TEST(s.data<double>(Field::coordinates, 0)[0] == 0.3, boost::test_tools::tolerance(1e-12));
  BOOST_TEST(s.data<double>(Field::acceleration, 0)[0] == 0.0);
}

BOOST_AUTO_TEST_CASE(a_single_gas_particle_growing_its_smoothing_length) {
  // With time-dependent viscosity on (the default), a lone particle starting at h = 0.1 must
  // grow its h tenfold to h_max, past the search radius its density pairs were built for: the
  // ghost hands the leaf back for a rerun with new pairs (Sph::pre_force_needs_rerun) and derives
  // nothing from the incomplete density of that pass. Until 7fc59fc it finished that density
  // (EOS, div v = -0 / 0 = NaN, alpha updated from it), which made ViscosityParameters NaN for
  // good (and, with neighbours, updated alpha twice a step until 1eb9a38 moved that update to
  // the force phase, once a step); with the NaN detector on (testing::scene_of) such a value
  // now stops the run at the ghost task. single_gas_particle checks every field finite, the density the
  // particle's own kernel at h_max, div v = 0 and alpha only decaying, as no compression drives it.
  single_gas_particle(0.1, {}, "single_gas_growing_h");
}

BOOST_AUTO_TEST_CASE(two_particles) {
  // Two gas particles half a smoothing length apart, hot: they repel. Momentum and the centre of
  // mass stay at zero to round-off; the energy is conserved by the leapfrog to O(dt^2).
  {
    auto scene = testing::scene_of(kOpenGas);
    testing::GasParticle a, b;
    a.x = {2 - 0.025, 2, 2};
    b.x = {2 + 0.025, 2, 2};
    a.h = b.h = 0.1;
    a.u = b.u = 1;
    auto p = testing::gas_particles(scene, {a, b});
    const double e0 = engine::compute_statistics(p).e_tot();
    auto e = testing::run_engine(scene, std::move(p), "two_gas");
    const auto& s = e->particles().gas();
    BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
    const double x0 = s.data<double>(Field::coordinates, 0)[0], x1 = s.data<double>(Field::coordinates, 0)[1];
    const auto s1 = engine::compute_statistics(e->particles());
    BOOST_TEST_MESSAGE("two gas particles: " << e->step() << " steps, separation " << std::fabs(x1 - x0)
                                             << ", e_kin " << s1.e_kin << ", energy drift "
                                             << (s1.e_tot() - e0) / e0);
    BOOST_TEST(std::fabs(x1 - x0) > 0.05);       // they did repel
    BOOST_TEST(std::fabs(x0 + x1 - 4) < 1e-13);  // the centre of mass stays at x = 2
    BOOST_TEST(total_momentum(e->particles()) < 1e-14);
    BOOST_TEST(s1.e_kin > 0.0);
    // Energy: each particle's only neighbour is the other, at the edge of the kernel as they
    // separate; measured ~1e-4 (CFL 0.1). 1e-3 bounds it.
    BOOST_TEST(std::fabs(s1.e_tot() - e0) / e0 < 1e-3);
  }
  // Two collisionless particles released from rest 1 apart fall through each other with a miss
  // distance of 2e-4, 1/500 of the softening length 0.1 (Wendland C2): the force stays finite
  // through the core. Statistics rows every 0.125 fall on step ends (time_end 2, steps of
  // binary fractions), so their e_tot is exact in time.
  //
  // The acceleration criterion dt = sqrt(2 eta eps / |a|) does not resolve the passage on its
  // own: |a| -> 0 at the centre of the core, so the step grows to dt_max just where the pair
  // oscillates fastest (omega ~ sqrt(G m / h^3)). Measured: dt_max 0.05 loses 78 % of |E0| in
  // the passage, 0.002 keeps it to 2.8e-3, 0.0002 to 1.1e-5 (second order). The test uses
  // 0.002 with the bound 1e-2.
  {
    auto scene = testing::scene_of(
        kGravity, {"Gravity:solver:direct", "TimeIntegration:time_end:2", "Gravity:softening_length:0.1",
                   "TimeIntegration:dt_max:0.002", "Statistics:delta_time:0.125"});
    auto p = particles::Particles::for_modules(scene.modules);
    auto& c = p.collisionless();
    c.resize(2);
    for (std::size_t i = 0; i < 2; ++i) {
      c.data<double>(Field::masses)[i] = 0.5;
      c.data<double>(Field::coordinates, 0)[i] = i ? 0.5 : -0.5;
      c.data<double>(Field::coordinates, 1)[i] = i ? 1e-4 : -1e-4;
      c.data<std::uint64_t>(Field::particle_ids)[i] = i + 1;
    }
    auto e = testing::run_engine(scene, std::move(p), "two_gravity");
    BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
    // E0 = -G m m / r = -0.25 (Newtonian at r = 1, beyond the kernel's support).
    const auto st = testing::summarize_statistics(testing::run_dir("two_gravity"), 0.25);
    const auto cols = testing::read_statistics(testing::run_dir("two_gravity"));
    const double ke_max = *std::max_element(cols.at("e_kin").begin(), cols.at("e_kin").end());
    BOOST_TEST_MESSAGE("two collisionless particles: " << e->step() << " steps, largest e_kin " << ke_max
                                                       << ", largest energy drift " << st.max_energy_drift
                                                       << " of |E0|");
    BOOST_TEST(st.all_finite);
    BOOST_TEST(st.rows == 17u);
    BOOST_TEST(ke_max > 1.0);  // the pair went deep into the core (e_kin 2.2 at t = 1.125)
    BOOST_TEST(st.max_energy_drift < 1e-2);
    BOOST_TEST(total_momentum(e->particles()) < 1e-14);
  }
}

BOOST_AUTO_TEST_CASE(all_particles_in_one_cell) {
  // A gas sphere with self-gravity (Evrard's, 500 particles) with Scheduler:cell_split_size
  // above the particle count: one top-level cell, never split, so every SPH loop is one self
  // task and the gravity tree is one leaf (all P2P). It must give what the default cells give
  // with the direct solver: the same pairs summed in another order. Positions after 0.05 time
  // units agree to 1e-6 relative: the smoothing-length iteration stops within h_tolerance = 1e-4
  // and the order of the sums can move that stop by one Newton step (quadratically convergent:
  // the change is ~1e-8 in h, amplified over ~30 steps).
  const std::string yaml = R"(Scene:
  boundary: open
  hydro: true
  self_gravity: true
PhysicalConstants:
  G: 1
TimeIntegration:
  time_end: 0.05
  dt_max: 0.01
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 0.01
InitialConditions:
  generator: evrard
  n: 500
)";
  auto one = testing::scene_of(yaml, {"Scheduler:cell_split_size:100000"});
  auto many = testing::scene_of(yaml, {"Gravity:solver:direct"});
  auto e1 = testing::run_engine(one, ics::load_initial_conditions(one), "one_cell");
  auto e2 = testing::run_engine(many, ics::load_initial_conditions(many), "many_cells_direct");
  BOOST_TEST(e1->space().leaves().size() == 1u);
  BOOST_TEST(e2->space().leaves().size() >= 8u);
  BOOST_TEST(testing::first_non_finite(e1->particles()).empty(), testing::first_non_finite(e1->particles()));
  const auto& g1 = e1->particles().gas();
  const auto& g2 = e2->particles().gas();
  double worst = 0;
  for (std::size_t i = 0; i < g1.size(); ++i) {
    const std::size_t j = index_of(g2, g1.data<std::uint64_t>(Field::particle_ids)[i]);
    double r = 0;
    for (int d = 0; d < 3; ++d) r = std::hypot(r, g1.data<double>(Field::coordinates, d)[i]);
    worst = std::max(worst, distance_between(g1, i, g2, j) / r);
  }
  BOOST_TEST_MESSAGE("one cell vs many cells (direct gravity): largest relative position difference "
                     << worst);
  BOOST_TEST(worst < 1e-6);
}

BOOST_AUTO_TEST_CASE(mostly_empty_cells) {
  // 6^3 gas particles in the corner [0.1, 0.34)^3 of a periodic unit box: most top-level cells
  // and most leaves hold nothing; the gas expands into the vacuum. Mass, momentum (zero) and
  // energy are conserved.
  auto scene = testing::scene_of(kPeriodicGas, {"TimeIntegration:time_end:0.1"});
  std::vector<testing::GasParticle> gas;
  for (int i = 0; i < 6; ++i)
    for (int j = 0; j < 6; ++j)
      for (int k = 0; k < 6; ++k) {
        testing::GasParticle g;
        g.x = {0.12 + 0.04 * i, 0.12 + 0.04 * j, 0.12 + 0.04 * k};
        g.m = 0.04 * 0.04 * 0.04;  // rho = 1
        g.h = 0.05;
        g.u = 1;
        gas.push_back(g);
      }
  auto p = testing::gas_particles(scene, gas);
  const auto s0 = engine::compute_statistics(p);
  auto e = testing::run_engine(scene, std::move(p), "empty_cells");
  std::size_t empty = 0;
  for (auto top : e->space().top_cells()) empty += e->space().cells()[top].size() == 0;
  BOOST_TEST_MESSAGE("empty cells: " << empty << " of " << e->space().top_cells().size()
                                     << " top-level cells empty, " << e->step() << " steps");
  BOOST_TEST(empty > 0u);
  BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
  const auto s1 = engine::compute_statistics(e->particles());
  BOOST_TEST(s1.mass == s0.mass, boost::test_tools::tolerance(1e-14));
  BOOST_TEST(total_momentum(e->particles()) < 1e-14);
  BOOST_TEST(s1.e_kin > 1e-3 * s0.e_tot());  // it did expand
  // Energy: the free surface is where SPH is least accurate (few neighbours, h at h_max);
  // measured 1.6e-3; bound 5e-3 (the Sedov test's).
  BOOST_TEST(std::fabs(s1.e_tot() - s0.e_tot()) / s0.e_tot() < 5e-3);
}

BOOST_AUTO_TEST_CASE(all_particles_on_one_plane) {
  // A 3D scene whose particles all lie on z = 0.5: the separations have dz = 0 exactly, so every
  // force has a zero z-component and the particles must stay on the plane exactly, with finite
  // densities and smoothing lengths (the kernel sums see a 2D neighbourhood in 3D).
  //  - gas in a periodic box, 16 x 16 on the plane, with a pressure wave along x;
  //  - collisionless particles in an open box under self-gravity, a uniform disc of 1000: the
  //    domain has zero thickness in z, which the space pads; the multipoles' centres of mass
  //    lie on the plane, so the tree's z-forces vanish too.
  {
    auto scene = testing::scene_of(kPeriodicGas, {"TimeIntegration:time_end:0.1"});
    std::vector<testing::GasParticle> gas;
    for (int i = 0; i < 16; ++i)
      for (int j = 0; j < 16; ++j) {
        testing::GasParticle g;
        g.x = {(i + 0.5) / 16, (j + 0.5) / 16, 0.5};
        g.m = 1.0 / 256;
        g.h = 0.1;
        g.u = 1 + 0.5 * std::sin(2 * M_PI * g.x[0]);
        gas.push_back(g);
      }
    auto p = testing::gas_particles(scene, gas);
    const auto s0 = engine::compute_statistics(p);
    auto e = testing::run_engine(scene, std::move(p), "plane_gas");
    const auto& s = e->particles().gas();
    BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
    double vx = 0;
    for (std::size_t i = 0; i < s.size(); ++i) {
      BOOST_TEST_REQUIRE(s.data<double>(Field::coordinates, 2)[i] == 0.5);
      BOOST_TEST_REQUIRE(s.data<double>(Field::velocities, 2)[i] == 0.0);
      vx = std::max(vx, std::fabs(s.data<double>(Field::velocities, 0)[i]));
    }
    const auto s1 = engine::compute_statistics(e->particles());
    BOOST_TEST_MESSAGE("plane of gas: " << e->step() << " steps, largest |v_x| " << vx << ", energy drift "
                                        << (s1.e_tot() - s0.e_tot()) / s0.e_tot());
    BOOST_TEST(vx > 1e-3);                                               // the pressure wave moved the gas
    BOOST_TEST(std::fabs(s1.e_tot() - s0.e_tot()) / s0.e_tot() < 1e-4);  // as the 3D lattice above
  }
  {
    auto scene = testing::scene_of(kGravity);
    auto p = particles::Particles::for_modules(scene.modules);
    auto& c = p.collisionless();
    c.resize(1000);
    for (std::size_t i = 0; i < 1000; ++i) {
      // a sunflower (Vogel) spiral: uniform density on the unit disc, deterministic
      const double r = std::sqrt((i + 0.5) / 1000.0), phi = 2.399963229728653 * double(i);
      c.data<double>(Field::coordinates, 0)[i] = r * std::cos(phi);
      c.data<double>(Field::coordinates, 1)[i] = r * std::sin(phi);
      c.data<double>(Field::masses)[i] = 1e-3;
      c.data<std::uint64_t>(Field::particle_ids)[i] = i + 1;
    }
    auto e = testing::run_engine(scene, std::move(p), "plane_gravity");
    const auto& s = e->particles().collisionless();
    BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
    double vr = 0;
    for (std::size_t i = 0; i < s.size(); ++i) {
      BOOST_TEST_REQUIRE(s.data<double>(Field::coordinates, 2)[i] == 0.0);
      vr = std::max(
          vr, std::hypot(s.data<double>(Field::velocities, 0)[i], s.data<double>(Field::velocities, 1)[i]));
    }
    BOOST_TEST(vr > 1e-2);  // the disc contracts
  }
}
