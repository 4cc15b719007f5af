// Kelvin-Helmholtz growth against McNally, Lyra & Passy (2012, ApJS 201, 18), the viscosity
// and conduction switches on it, and artificial conduction at a contact discontinuity (Price
// 2008, J. Comput. Phys. 227, 10040).
#define BOOST_TEST_MODULE sph_instabilities
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <map>

#include "app/analytic/kelvin_helmholtz.h"
#include "engine/statistics.h"
#include "io/snapshot.h"
#include "sph_run.h"

using namespace banyan;
using particles::Field;

namespace {

/// McNally et al. (2012) reference mode amplitude M(t) (their fig. 4: Pencil Code, 4096^2),
/// every 0.1 in t (src/app/analytic/kelvin_helmholtz.h).
const std::map<double, double> kReference = [] {
  const auto& curve = app::analytic::kh_reference_curve();
  return std::map<double, double>(curve.begin(), curve.end());
}();

/// The mode amplitude of McNally et al. (2012, eqs. 6-9) of the gas (the estimator of
/// src/app/analytic/kelvin_helmholtz.h; the seed v_y = 0.01 sin(4 pi x) gives M = 0.01).
double mode_amplitude(const particles::ParticleStore& gas) {
  const std::size_t n = gas.size();
  return app::analytic::kh_mode_amplitude({gas.data<double>(Field::coordinates, 0), n},
                                          {gas.data<double>(Field::coordinates, 1), n},
                                          {gas.data<double>(Field::velocities, 1), n},
                                          {gas.data<double>(Field::smoothing_length), n});
}

/// Width of the density transition, integral of 1 - (2 (rho - 3/2))^2 dy over one interface
/// (0.0775 for the initial SPH density at n = 64; 3 L = 0.075 for McNally's profile).
double density_width(const particles::ParticleStore& gas) {
  const double* y = gas.data<double>(Field::coordinates, 1);
  const double* m = gas.data<double>(Field::masses);
  const double* rho = gas.data<double>(Field::density);
  double w = 0;
  for (std::size_t i = 0; i < gas.size(); ++i) {
    const double yy = y[i] < 0.5 ? y[i] : 1 - y[i];
    if (yy > 0.1 && yy < 0.4) w += (1 - std::pow(2 * (rho[i] - 1.5), 2)) * m[i] / rho[i];
  }
  return w / 2;  // two interfaces
}

struct KhRun {
  std::map<double, double> amplitude;  ///< M at every snapshot time
  double final_density_width = 0;
};

/// Runs inputs/kelvin_helmholtz_2d.yml to t = 1 with a snapshot every 0.05 and reads M(t) back.
KhRun run_kh(std::vector<std::string> overrides, const std::string& name) {
  overrides.insert(overrides.end(), {"TimeIntegration:time_end:1.0", "Snapshots:delta_time:0.05",
                                     "Restarts:enable:false", "Snapshots:xdmf:false"});
  auto scene = scene::Scene::load(testing::source_path("inputs/kelvin_helmholtz_2d.yml").string(), overrides);
  auto particles = ics::load_initial_conditions(scene);
  engine::RunOptions opt;
  opt.output_dir = testing::scratch_dir(name);
  opt.quiet = true;
  opt.threads = 2;
  const auto modules = scene.modules;
  {
    engine::Engine e(std::move(scene), std::move(particles), opt);
    e.run();
  }
  KhRun out;
  for (const auto& entry : std::filesystem::directory_iterator(opt.output_dir)) {
    const auto file = entry.path();
    if (file.extension() != ".hdf5" || file.filename().string().rfind("snapshot_", 0) != 0) continue;
    auto p = particles::Particles::for_modules(modules);
    const double t = io::read_initial_conditions(file, p).time;
    out.amplitude[std::round(t * 100) / 100] = mode_amplitude(p.gas());
    if (std::fabs(t - 1.0) < 1e-9) out.final_density_width = density_width(p.gas());
  }
  return out;
}

/// The scene as shipped at n = 64, run once for both KH tests.
const KhRun& scene_run() {
  static const KhRun run = run_kh({"InitialConditions:n:64"}, "kh_64");
  return run;
}

/// Least-squares slope of ln M over t0 <= t <= t1: the e-folding rate of the mode.
double growth_rate(const std::map<double, double>& m, double t0, double t1) {
  double n = 0, st = 0, sl = 0, stt = 0, stl = 0;
  for (const auto& [t, a] : m) {
    if (t < t0 - 1e-9 || t > t1 + 1e-9) continue;
    const double l = std::log(a);
    n += 1, st += t, sl += l, stt += t * t, stl += t * l;
  }
  return (n * stl - st * sl) / (n * stt - st * st);
}

}  // namespace

// The linear phase: McNally's reference grows at 2.95 over 0.6 <= t <= 1 (fit below; linear
// theory's fastest eigenmode: 2.84). Before t ~ 0.45 the seed, which is not an eigenmode, sheds
// the parts that do not grow and M dips.
//
// Resolution study, as this test runs (to t = 1, snapshots every 0.05, 2 threads; n particles
// across the light stripes, 1.5 n^2 in all; reference M(0.4) = 0.0083, M(1) = 0.0475):
//   n     kernel, eta      rate(0.6..1)   M(0.4)   M(1)     M(1)/M_ref
//   32    C4, 1.5 (scene)  1.92           0.0052   0.0174   0.37
//   64    C4, 1.5 (scene)  2.83           0.0059   0.0319   0.67
//   128   C4, 1.5 (scene)  3.01           0.0062   0.0313   0.66
//   64    C6, 1.8          2.79           0.0071   0.0344   0.72
//   128   C6, 1.8          2.91           0.0078   0.0427   0.90   (M(1.5) 0.120, reference 0.148)
// (wall time on 2 shared cores: 1 s, 11 s and 2 min for n = 32, 64, 128.) Particle noise in
// the shear layer makes the runs chaotic: at n = 64, five time-step sequences (time_end 1, 1.5
// and 2; CFL 0.1, 0.05, 0.025) give rates 2.72-3.05 (-8 % to +4 %), M(1)/M_ref 0.62-0.72 and
// M(1)/M(0.5) 4.0-4.6; M(1.5) spreads by +-11 % (0.062-0.077), so the test stops at t = 1.
// The growth rate converges on the reference (-35 %, -4 %, +2 %). The amplitude falls short by
// a third in the initial transient (M(0.4) 0.006 against 0.0083) and, at the scene's neighbour
// number, does not recover with n: the zeroth-order (E0) interpolation error of SPH that McNally
// et al. point at, which only more neighbours reduce (Wendland C6 at eta = 1.8: 0.72 of the
// reference at n = 64, 0.90 at n = 128). Neither viscosity (alpha = 0: M(1) 0.0337) nor
// conduction (off: 0.0339) is the cause. The figure: tests/bench/kh_mode_growth.png (README).
BOOST_AUTO_TEST_CASE(kelvin_helmholtz_mode_grows_at_the_reference_rate) {
  const auto& m = scene_run().amplitude;
  BOOST_REQUIRE(m.count(0.0) && m.count(0.5) && m.count(1.0));
  const double rate = growth_rate(m, 0.6, 1.0), ref_rate = growth_rate(kReference, 0.6, 1.0);
  BOOST_TEST_MESSAGE("KH n=64: M(0) " << m.at(0.0) << ", M(0.4) " << m.at(0.4) << ", M(0.5) " << m.at(0.5)
                                      << ", M(1) " << m.at(1.0) << " (reference " << kReference.at(1.0)
                                      << "); rate over [0.6, 1] " << rate << " (reference " << ref_rate
                                      << ")");
  // The estimator: on the lattice the seed gives 0.01 to round-off.
  BOOST_TEST(m.at(0.0) == 0.01, boost::test_tools::tolerance(1e-9));
  BOOST_TEST(ref_rate == 2.945, boost::test_tools::tolerance(0.001));
  // The e-folding rate within 10 % of the reference (measured -4 % at n = 64, +2 % at n = 128;
  // -8 % to +4 % over the time-step sequences above, at n = 64). What the bound
  // rejects: too much shear viscosity (constant alpha = 1 without the Balsara switch: 1.5-1.8,
  // -40 to -50 %), a noisy start (a glass instead of the lattice: no clean growth, 0.0-1.3), a
  // coarser resolution (n = 32: 1.92).
  BOOST_TEST(rate == ref_rate, boost::test_tools::tolerance(0.10));
  // The amplitude at t = 1: half the reference at least (measured 0.67 at n = 64, 0.62-0.72
  // over the time-step sequences, 0.66 at n = 128; n = 32 gives 0.37), and not above it by more
  // than the linear solution's 3 % plus what reading the reference off a figure costs (an
  // overshoot would be spurious growth).
  BOOST_TEST(m.at(1.0) > 0.5 * kReference.at(1.0));
  BOOST_TEST(m.at(1.0) < 1.1 * kReference.at(1.0));
  // Growth over the linear phase (reference: x4.52 from t = 0.5 to 1; measured x4.3 at n = 64
  // (4.0-4.6), x4.3 at n = 128, x2.9 at n = 32).
  BOOST_TEST(m.at(1.0) / m.at(0.5) > 3.5);
}

// Where the switches matter (n = 64, to t = 1, as this test runs):
//   run                                            rate(0.6..1)  M(1)     density width at t = 1
//   scene (time-dependent alpha, Balsara, cond.)    2.83          0.0319   0.123
//   conduction off                                  2.77          0.0339   0.085
//   constant alpha = 1, no Balsara switch           1.78          0.0069
//   alpha = 0 (no viscosity)                        2.84          0.0337
// A constant alpha = 1 acts on the shear itself (the Balsara switch removes it where
// |curl v| >> |div v|): the velocity transition widens from 0.075 to 0.125 by t = 0.4 and the
// mode is strangled. Conduction diffuses u across the interface and, with the pressure uniform,
// the density transition follows (0.0775 -> 0.123, against 0.085 without: the initial SPH
// pressure differs from 2.5 by up to 2 % at the interfaces, and v_sig^u feeds on that); the
// mode, which grows on the velocity shear, barely notices (M(1) 6 % lower).
BOOST_AUTO_TEST_CASE(kelvin_helmholtz_viscosity_and_conduction_switches) {
  const auto& scene = scene_run();
  const auto viscous = run_kh({"InitialConditions:n:64", "SPH:time_dependent_viscosity:false",
                               "SPH:balsara_switch:false", "SPH:viscosity_alpha:1"},
                              "kh_64_alpha1");
  const auto no_cond = run_kh({"InitialConditions:n:64", "SPH:conduction:false"}, "kh_64_nocond");
  const double m_scene = scene.amplitude.at(1.0), m_viscous = viscous.amplitude.at(1.0),
               m_nocond = no_cond.amplitude.at(1.0);
  BOOST_TEST_MESSAGE("KH n=64 M(1): scene "
                     << m_scene << ", constant alpha=1 " << m_viscous << ", no conduction " << m_nocond
                     << "; rates " << growth_rate(scene.amplitude, 0.6, 1.0) << ", "
                     << growth_rate(viscous.amplitude, 0.6, 1.0) << ", "
                     << growth_rate(no_cond.amplitude, 0.6, 1.0) << "; density width "
                     << scene.final_density_width << " vs " << no_cond.final_density_width
                     << " without conduction");
  // Constant high viscosity: measured M(1) 0.22 of the switched scheme's (0.21 in the run to
  // t = 1.5). Its fitted rate (1.5-1.8) is not asserted: the mode hardly grows, and the fit of a
  // flat, noisy M moves with the time-step sequence.
  BOOST_TEST(m_viscous < 0.5 * m_scene);
  // Conduction: the density transition is wider with it (measured 0.123 vs 0.085, a 45 %
  // margin; bound 15 %), the mode within 15 % either way (measured 6 %; 5 % to t = 1.5).
  BOOST_TEST(scene.final_density_width > 1.15 * no_cond.final_density_width);
  BOOST_TEST(m_scene == m_nocond, boost::test_tools::tolerance(0.15));
}

namespace {

struct ContactResult {
  double blip = 0;          ///< max |P - p*| across the contact
  double energy_drift = 0;  ///< relative change of the total energy over the run
  engine::GlobalStatistics end;
};

/// Sod (n = 400, the scene's tube) with conduction on or off: the largest |P - p*| within 0.08
/// of the contact at x = 1 + u* t = 1.1855 (t = 0.2; u* = 0.92745, p* = 0.30313, Toro 2009
/// table 4.3). The window ends 0.04 short of the rarefaction's tail (x = 0.986) and of the shock
/// (x = 1.350), each smeared over ~3 h, so the exact pressure in it is p* throughout.
ContactResult sod_contact(bool conduction) {
  // (The SPH loops in double: the momentum check is at double's rounding, test_conservation.)
  std::vector<std::string> o = {"InitialConditions:n:400", "Scheduler:sph_precision:double",
                                std::string("SPH:conduction:") + (conduction ? "true" : "false")};
  auto scene = scene::Scene::load(testing::source_path("inputs/sod_1d.yml").string(), o);
  const auto s0 = engine::compute_statistics(ics::load_initial_conditions(scene));
  auto e = testing::run_scene("inputs/sod_1d.yml", o, conduction ? "sod_conduction" : "sod_no_conduction");
  ContactResult r;
  const auto& gas = e->particles().gas();
  for (std::size_t i = 0; i < gas.size(); ++i) {
    const double x = gas.data<double>(Field::coordinates, 0)[i];
    if (std::fabs(x - 1.1855) < 0.08)
      r.blip = std::max(r.blip, std::fabs(gas.data<double>(Field::pressure)[i] - 0.30313));
  }
  r.end = engine::compute_statistics(e->particles());
  r.energy_drift = (r.end.e_tot() - s0.e_tot()) / s0.e_tot();
  return r;
}

}  // namespace

// Price (2008): without a diffusion term for u, SPH's contact discontinuity carries a pressure
// blip (u jumps, the density is smoothed, so P = (gamma - 1) rho u overshoots) that does not
// converge away; conduction with v_sig^u = sqrt(|P_i - P_j| / rho_ij) smooths u there.
// Measured max |P - p*| (n = 200 / 400 / 800): off 0.0287 / 0.0305 / 0.0307, on 0.0140 /
// 0.0085 / 0.0069; energy drift 7.7e-5 at n = 400 both ways.
BOOST_AUTO_TEST_CASE(conduction_removes_the_pressure_blip_at_the_contact) {
  const auto off = sod_contact(false), on = sod_contact(true);
  BOOST_TEST_MESSAGE("Sod contact max|P - p*|: conduction off "
                     << off.blip << ", on " << on.blip << "; energy drift off " << off.energy_drift << ", on "
                     << on.energy_drift);
  // The blip is there without conduction (0.03, 10 % of p*, at every resolution) ...
  BOOST_TEST(off.blip > 0.02);
  // ... and conduction cuts it by more than half (measured 0.28 of it at n = 400), to below
  // 4 % of p* (measured 2.8 %; 4.6 % at n = 200).
  BOOST_TEST(on.blip < 0.5 * off.blip);
  BOOST_TEST(on.blip < 0.012);
  // Energy: the conduction term is antisymmetric pair by pair (du_i = -du_j m_j/m_i), so it
  // moves energy without making any: the drift is the integrator's, as without conduction
  // (measured 7.7e-5 both, differing by 1e-8). Conduction moves 3.2e-3 of the total energy
  // between particles (sum m |u_on - u_off| at t = 0.2): a term that created or lost even 1 %
  // of that would show above the bound 3e-5 on the difference.
  BOOST_TEST(std::fabs(on.energy_drift) < 3e-4);
  BOOST_TEST(std::fabs(on.energy_drift - off.energy_drift) < 3e-5);
  // Momentum: conduction does not touch it (round-off, as in test_conservation).
  BOOST_TEST(std::fabs(on.end.momentum[0]) < 1e-12);
}
