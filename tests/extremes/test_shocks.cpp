// Strong shocks: the Sedov-Taylor blast into a background a million times colder than the
// shipped scene's (Mach > 10^6) and the Noh implosion into gas at P ~ 0. Both run with the NaN
// detector on (Scheduler:check_finite) and end with every value finite, the internal energy never
// negative (every statistics row and every snapshot) and the total energy within a stated bound.
#include <boost/test/unit_test.hpp>

#include "extremes.h"
#include "support/sedov.h"

using namespace banyan;

BOOST_AUTO_TEST_CASE(sedov_blast_into_a_cold_background) {
  // 16^3 particles to t = 0.03: the shock reaches R = 0.28, 4.5 particle spacings (the kernel
  // support is 3.6 spacings, so the blast has left the deposit region). u_background = 1e-12:
  // c0 = sqrt(gamma (gamma - 1) u) = 1.05e-6 against a shock speed dR/dt = 0.4 R / t = 3.7.
  const double t = 0.03, u0 = 1e-12, gamma = 5.0 / 3.0;
  const std::vector<std::string> o = {"InitialConditions:n:16", "InitialConditions:background_u:1e-12",
                                      "TimeIntegration:time_end:0.03", "Snapshots:delta_time:0.01",
                                      "Statistics:delta_time:1e-3"};
  auto [scene, particles] = testing::shipped_scene("inputs/sedov_3d.yml", o);
  const double e0 = engine::compute_statistics(particles).e_tot();
  auto e = testing::run_engine(std::move(scene), std::move(particles), "sedov_cold", 2);
  const auto dir = testing::run_dir("sedov_cold");

  const double R = testing::SedovSolution(gamma).shock_radius(1.0, 1.0, t);
  const double mach = 0.4 * R / t / std::sqrt(gamma * (gamma - 1) * u0);
  BOOST_TEST_MESSAGE("Sedov cold: Mach " << mach << " at t = " << t << ", " << e->step() << " steps");
  BOOST_TEST(mach > 1e6);

  BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
  BOOST_TEST(testing::min_internal_energy(e->particles()) >= 0.0);
  int snapshots = 0;
  BOOST_TEST(testing::min_snapshot_internal_energy(dir, snapshots) >= 0.0);
  BOOST_TEST(snapshots == 4);  // t = 0, 0.01, 0.02, 0.03
  const auto s = testing::summarize_statistics(dir, e0);
  const double drift = std::fabs(engine::compute_statistics(e->particles()).e_tot() - e0) / e0;
  BOOST_TEST_MESSAGE("Sedov cold: energy drift at the end " << drift << ", largest over " << s.rows
                                                            << " rows " << s.max_energy_drift);
  // Rows are taken only where every particle ends its step: the cold background's long steps
  // (a quarter of the run, 0.0075) make those t = 0, 0.0075, 0.015, 0.0225 and 0.03.
  BOOST_TEST(s.rows == 5u);
  BOOST_TEST(s.all_finite);
  BOOST_TEST(s.min_e_int >= 0.0);
  // The shipped Sedov test (24^3, u = 1e-6, Mach 2600) drifts by 1.7e-3 with the time-step
  // limiter and is held to 5e-3; a colder background must not make it worse (the hot/cold
  // time-bin contrast is larger, but the limiter wakes the cold particles before the shock
  // arrives). Measured here: 7.2e-4 at most over the synchronised rows, the same at the end
  // (rows inside steps, before they were left out, read up to 1.7e-3).
  BOOST_TEST(s.max_energy_drift < 5e-3);
  BOOST_TEST(drift < 5e-3);
}

BOOST_AUTO_TEST_CASE(noh_implosion_into_cold_gas) {
  // 16^3 particles in the box of side 2, v = -r_hat, u = 1e-12 (the shipped scene's 1e-6 times
  // 1e-6): the accretion shock is infinitely strong; wall heating at the centre. To t = 0.3 (the
  // shock at r = 0.1, the whole inflow converging).
  const std::vector<std::string> o = {"InitialConditions:n:16", "InitialConditions:background_u:1e-12",
                                      "TimeIntegration:time_end:0.3", "Snapshots:delta_time:0.1",
                                      "Statistics:delta_time:1e-2"};
  auto [scene, particles] = testing::shipped_scene("inputs/noh_3d.yml", o);
  const double e0 = engine::compute_statistics(particles).e_tot();
  auto e = testing::run_engine(std::move(scene), std::move(particles), "noh_cold", 2);
  const auto dir = testing::run_dir("noh_cold");

  BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
  BOOST_TEST(testing::min_internal_energy(e->particles()) >= 0.0);
  int snapshots = 0;
  BOOST_TEST(testing::min_snapshot_internal_energy(dir, snapshots) >= 0.0);
  BOOST_TEST(snapshots == 4);
  const auto s = testing::summarize_statistics(dir, e0);
  const auto s1 = engine::compute_statistics(e->particles());
  BOOST_TEST_MESSAGE("Noh cold: " << e->step() << " steps, e_kin " << s1.e_kin << " e_int " << s1.e_int
                                  << ", energy drift largest over " << s.rows << " rows "
                                  << s.max_energy_drift);
  BOOST_TEST(s.all_finite);
  BOOST_TEST(s.min_e_int >= 0.0);
  // Kinetic energy turned into heat: a real shock happened (u went from 1e-12 to O(0.5)).
  BOOST_TEST(s1.e_int > 0.05 * e0);
  // Energy drift: measured 1.9e-4 at most over the run; bound 5e-3 as for Sedov (same scheme,
  // same limiter; the shipped Noh test does not check energy).
  BOOST_TEST(s.max_energy_drift < 5e-3);
}
