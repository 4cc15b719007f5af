// A cold collapse to a million times the mean density: the Evrard (1988) sphere (rho ~ 1/r,
// M = R = G = 1, 4000 particles) with its gas made isothermal and cold, c0 = 0.05 (thermal energy
// 0.6 % of |E_pot| against Evrard's 7.5 %), and stiffening only at rho_c = 1e6 = 4.2e6 rho_mean
// (barotropic EOS, gamma = 7/5: a first hydrostatic core as in protostellar collapse).
// Softening 1e-3 R, so gravity is Newtonian down to ~3e-3 R. The centre runs away: measured,
// rho_max / rho_mean 2e3 at t = 0.36, 4e7 at 0.38, 1.4e9 at 0.42 (1716 steps, 5 s on 2 cores),
// h from 1.1e-4 to 0.17, 9 time bins. 2000 particles collapse later (1.4e3 at 0.42): the centre is less
// resolved.
//
// What an isothermal collapse conserves: mass, momentum and angular momentum (up to the tree's
// force errors) and, for a barotropic gas, E = E_kin + E_pot + sum m w(rho) with
// w(rho) = int P / rho^2 drho the compression energy (the SPH equations from the Lagrangian
// sum m (v^2/2 - w(rho)); Price 2012, J. Comput. Phys. 231, 759, section 3). The artificial
// viscosity only dissipates (the isothermal gas radiates what it heats), so E may fall but must
// not rise: a rise would be energy made by the integrator.
#include <boost/test/unit_test.hpp>

#include "extremes.h"

using namespace banyan;
using particles::Field;

namespace {

constexpr double kC0 = 0.05, kRhoCrit = 1e6, kGamma = 1.4;

/// Compression energy per unit mass of the additive barotropic EOS (hydro/eos.h),
/// P = c0^2 rho [1 + (rho/rho_c)^(gamma-1)]: w = c0^2 [ln rho + (rho/rho_c)^(gamma-1) / (gamma-1)].
double compression_energy(double rho) {
  return kC0 * kC0 * (std::log(rho) + std::pow(rho / kRhoCrit, kGamma - 1) / (kGamma - 1));
}

struct CollapseState {
  double e_kin = 0, e_pot = 0, e_comp = 0, rho_max = 0, h_min = INFINITY, h_max = 0;
  std::array<double, 3> momentum{0, 0, 0}, angular_momentum{0, 0, 0};
  double momentum_scale = 0, angular_momentum_scale = 0;  ///< sum m |v|, sum m |x - c| |v|
  double e_total() const { return e_kin + e_pot + e_comp; }
};

/// The state a snapshot holds (its densities and potentials are those of the snapshot's time).
CollapseState state_of(const std::filesystem::path& snapshot) {
  const auto file = io::H5File::open(snapshot);
  const auto gas = file.open_group("PartType0");
  // Snapshots hold the kernel's support radius (GADGET's convention); h is that over gamma_K.
  const double support_over_h = file.open_group("Code").read_attribute<double>("Kernel support over h").at(0);
  const auto m = gas.open_dataset("Masses").read_all<double>();
  const auto x = gas.open_dataset("Coordinates").read_all<double>();
  const auto v = gas.open_dataset("Velocities").read_all<double>();
  const auto phi = gas.open_dataset("Potential").read_all<double>();
  const auto rho = gas.open_dataset("Density").read_all<double>();
  const auto h = gas.open_dataset("SmoothingLength").read_all<double>();
  CollapseState s;
  const double c = 5.0;  // the sphere's centre: the middle of the scene's box of side 10
  for (std::size_t i = 0; i < m.size(); ++i) {
    const double r[3] = {x[3 * i] - c, x[3 * i + 1] - c, x[3 * i + 2] - c};
    const double* vi = &v[3 * i];
    const double v2 = vi[0] * vi[0] + vi[1] * vi[1] + vi[2] * vi[2];
    s.e_kin += 0.5 * m[i] * v2;
    s.e_pot += 0.5 * m[i] * phi[i];
    s.e_comp += m[i] * compression_energy(rho[i]);
    s.rho_max = std::max(s.rho_max, rho[i]);
    s.h_min = std::min(s.h_min, h[i] / support_over_h);
    s.h_max = std::max(s.h_max, h[i] / support_over_h);
    for (int d = 0; d < 3; ++d) s.momentum[d] += m[i] * vi[d];
    s.angular_momentum[0] += m[i] * (r[1] * vi[2] - r[2] * vi[1]);
    s.angular_momentum[1] += m[i] * (r[2] * vi[0] - r[0] * vi[2]);
    s.angular_momentum[2] += m[i] * (r[0] * vi[1] - r[1] * vi[0]);
    s.momentum_scale += m[i] * std::sqrt(v2);
    s.angular_momentum_scale += m[i] * std::sqrt(v2 * (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]));
  }
  return s;
}

double norm(const std::array<double, 3>& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

}  // namespace

BOOST_AUTO_TEST_CASE(cold_collapse_to_a_million_times_the_mean_density) {
  const double t_end = 0.42;
  const std::vector<std::string> o = {"InitialConditions:n:4000",
                                      "SPH:eos:barotropic",
                                      "SPH:isothermal_sound_speed:0.05",
                                      "SPH:barotropic_critical_density:1e6",
                                      "SPH:gamma:1.4",
                                      "Gravity:softening_length:1e-3",
                                      "TimeIntegration:time_end:0.42",
                                      "TimeIntegration:dt_min:1e-12",
                                      "Snapshots:time_first:0",
                                      "Snapshots:delta_time:0.42",
                                      "Statistics:delta_time:0.01"};
  auto [scene, particles] = testing::shipped_scene("inputs/evrard.yml", o);
  auto e = testing::run_engine(std::move(scene), std::move(particles), "cold_collapse", 2);
  const auto dir = testing::run_dir("cold_collapse");
  BOOST_TEST_REQUIRE(e->time() == t_end);
  BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
  const auto s = testing::summarize_statistics(dir, 1.0);
  BOOST_TEST(s.all_finite);

  const CollapseState start = state_of(dir / "snapshot_0000.hdf5");
  const CollapseState end = state_of(dir / "snapshot_0001.hdf5");
  const double rho_mean = 1.0 / (4.0 / 3.0 * M_PI);
  const double dissipated = (start.e_total() - end.e_total()) / std::fabs(start.e_pot);
  BOOST_TEST_MESSAGE("cold collapse: " << e->step() << " steps to t = " << t_end << ", rho_max / rho_mean "
                                       << start.rho_max / rho_mean << " -> " << end.rho_max / rho_mean
                                       << ", h " << end.h_min << " .. " << end.h_max << "; E_kin "
                                       << end.e_kin << ", E_pot " << start.e_pot << " -> " << end.e_pot
                                       << ", dissipated " << dissipated << " of |E_pot|; |P| / sum m|v| "
                                       << norm(end.momentum) / end.momentum_scale << ", |L| / sum m|r||v| "
                                       << norm(end.angular_momentum) / end.angular_momentum_scale);
  // The run is the collapse the test is about: a million times the mean density (measured 1.4e9:
  // the threshold holds from t = 0.38 on), and smoothing lengths spanning more than 3 decades
  // (measured 1530x).
  BOOST_TEST(end.rho_max / rho_mean > 1e6);
  BOOST_TEST(end.h_max / end.h_min > 1e3);
  // It did collapse: a sixth of the potential energy has turned into motion (measured
  // E_kin = 0.105, E_pot -0.663 -> -0.807).
  BOOST_TEST(end.e_kin > 0.08);
  // Energy: never made, only dissipated. What the viscosity dissipated, 5.505 % of |E_pot|
  // (measured), is the same to 1.2e-5 with half the CFL number (0.05) or a quarter of the
  // gravity eta (0.00625): the integrator's own error is below that, so a rise of 1e-4 would be
  // energy it made. The dissipation is the shock onto the core: less than the kinetic energy
  // gained.
  BOOST_TEST(dissipated > -1e-4);
  BOOST_TEST(dissipated < end.e_kin / std::fabs(start.e_pot));
  // Momentum and angular momentum: exactly zero at the start; the tree's force errors are not
  // antisymmetric (theta = 0.5, order 2: median relative error ~1e-4, tests/gravity), so each
  // particle's momentum error is ~1e-4 of its own and their sum over 4000 random-signed terms
  // ~1e-4 / sqrt(4000) = 2e-6 of sum m|v| (measured 8.8e-7 and 2.7e-7).
  BOOST_TEST(norm(end.momentum) / end.momentum_scale < 2e-5);
  BOOST_TEST(norm(end.angular_momentum) / end.angular_momentum_scale < 1e-4);
}
