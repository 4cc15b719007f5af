// Unit extremes: the Evrard collapse (self-gravity and SPH) run once in code units (G = M = R = 1)
// and once in cgs as internal units at astrophysical scales: M = 2e33 g, R = 1e17 cm, Newton's
// G derived from CODATA (6.6743e-8), so the time unit sqrt(R^3 / (G M)) = 2.7e12 s; masses are
// 4e30 g, energies ~1e42 erg, accelerations ~1e-8 cm s^-2, densities ~1e-18 g cm^-3 and kernel
// normalisations h^-3 ~ 1e-48 cm^-3 (all particle fields are double). The two runs must give the same
// dimensionless answer: nothing in the scheme may depend on the unit system (no absolute epsilon, no overflow
// or underflow).
#include <boost/test/unit_test.hpp>
#include <sstream>

#include "extremes.h"
#include "scene/units.h"

using namespace banyan;
using particles::Field;

namespace {

/// The Evrard scene for length and time scales R, T in the internal units `units_yaml`.
std::string evrard_yaml(double R, double T, const std::string& units_yaml) {
  std::ostringstream os;
  os.precision(17);
  os << units_yaml << "Scene:\n  boundary: open\n  hydro: true\n  self_gravity: true\n"
     << "TimeIntegration:\n  time_end: " << 0.2 * T << "\n  dt_max: " << 0.01 * T
     << "\n  dt_min: " << 1e-8 * T << "\nSnapshots:\n  delta_time: " << 1e300
     << "\nStatistics:\n  delta_time: " << 0.02 * T << "\nInitialConditions:\n  generator: evrard\n  n: 500\n"
     << "Gravity:\n  softening_length: " << 0.01 * R << "\n";
  return os.str();
}

struct Dimensionless {
  std::vector<std::array<double, 3>> x, v;  ///< by particle ID - 1, in units of R and R/T
  double e_kin = 0, e_int = 0, e_pot = 0;   ///< in units of G M^2 / R
  long long steps = 0;
};

/// The comparison of the two unit systems with the SPH loops in `sph_precision`; positions,
/// velocities and energies must agree to `bound` (relative).
void compare_unit_systems(const std::string& sph_precision, double bound) {
  const double M = 2e33, R = 1e17, G = scene::cgs::newton_G;
  const double T = std::sqrt(R * R * R / (G * M)), V = R / T;
  const std::string scheduler = "Scheduler:\n  sph_precision: " + sph_precision + "\n";
  const std::string tag = "_" + sph_precision;

  auto code = testing::scene_of(evrard_yaml(1, 1, scheduler + "PhysicalConstants:\n  G: 1\n"));
  auto cgs = testing::scene_of(
      evrard_yaml(R, T,
                  scheduler + "InternalUnitSystem:\n  UnitMass_in_cgs: 1\n  UnitLength_in_cgs: 1\n"
                              "  UnitVelocity_in_cgs: 1\n"));
  BOOST_TEST(cgs.constants.G == G, boost::test_tools::tolerance(1e-15));  // derived, not given
  auto p_code = ics::load_initial_conditions(code);
  // The same particles in cgs: x R, v V, m M, h R, u V^2.
  auto p_cgs = p_code;
  auto& g = p_cgs.gas();
  for (std::size_t i = 0; i < g.size(); ++i) {
    for (int d = 0; d < 3; ++d) {
      g.data<double>(Field::coordinates, d)[i] *= R;
      g.data<double>(Field::velocities, d)[i] *= V;
    }
    g.data<double>(Field::masses)[i] *= M;
    g.data<double>(Field::smoothing_length)[i] *= R;
    g.data<double>(Field::internal_energy)[i] *= V * V;
  }
  cgs.set_box({code.box_size[0] * R, code.box_size[1] * R, code.box_size[2] * R});

  auto dimensionless = [](const engine::Engine& e, const std::string& run, double M, double R, double T,
                          double G) {
    Dimensionless out;
    const auto& s = e.particles().gas();
    out.x.resize(s.size());
    out.v.resize(s.size());
    for (std::size_t i = 0; i < s.size(); ++i) {
      const auto k = s.data<std::uint64_t>(Field::particle_ids)[i] - 1;
      for (int d = 0; d < 3; ++d) {
        out.x[k][d] = s.data<double>(Field::coordinates, d)[i] / R;
        out.v[k][d] = s.data<double>(Field::velocities, d)[i] / (R / T);
      }
    }
    const double unit = G * M * M / R;
    const auto st = testing::read_statistics(testing::run_dir(run));
    out.e_kin = st.at("e_kin").back() / unit;
    out.e_int = st.at("e_int").back() / unit;
    out.e_pot = st.at("e_pot").back() / unit;
    out.steps = e.step();
    return out;
  };
  auto e_code = testing::run_engine(code, std::move(p_code), "units_code" + tag);
  auto e_cgs = testing::run_engine(cgs, std::move(p_cgs), "units_cgs" + tag);
  const auto a = dimensionless(*e_code, "units_code" + tag, 1, 1, 1, 1),
             b = dimensionless(*e_cgs, "units_cgs" + tag, M, R, T, G);

  BOOST_TEST(testing::first_non_finite(e_cgs->particles()).empty(),
             testing::first_non_finite(e_cgs->particles()));
  double dx = 0, dv = 0, vmax = 0;
  for (std::size_t k = 0; k < a.x.size(); ++k)
    for (int d = 0; d < 3; ++d) {
      dx = std::max(dx, std::fabs(a.x[k][d] - b.x[k][d]));
      dv = std::max(dv, std::fabs(a.v[k][d] - b.v[k][d]));
      vmax = std::max(vmax, std::fabs(a.v[k][d]));
    }
  BOOST_TEST_MESSAGE("Evrard code units vs cgs, SPH force loop in "
                     << sph_precision << ": steps " << a.steps << " / " << b.steps << "; e_kin " << a.e_kin
                     << " / " << b.e_kin << ", e_int " << a.e_int << " / " << b.e_int << ", e_pot " << a.e_pot
                     << " / " << b.e_pot << "; largest |dx|/R " << dx << ", |dv|/(R/T) " << dv
                     << " (|v| up to " << vmax << ")");
  // The time-line is dimensionless (ticks of time_end / 2^56) and every time-step is a ratio
  // h / v_sig or sqrt(eps / a) that scales with T: the same bins, so the same steps.
  BOOST_TEST(a.steps == b.steps);
  BOOST_TEST(dx < bound);
  BOOST_TEST(dv < bound * vmax);
  BOOST_TEST(b.e_kin == a.e_kin, boost::test_tools::tolerance(bound));
  BOOST_TEST(b.e_int == a.e_int, boost::test_tools::tolerance(bound));
  BOOST_TEST(b.e_pot == a.e_pot, boost::test_tools::tolerance(bound));

  // The snapshot of the cgs run (in GADGET's units: 1e10 Msun, kpc, km/s) holds finite values.
  const auto f =
      io::H5File::open(testing::run_dir("units_cgs" + tag) / "snapshot_0001.hdf5").open_group("PartType0");
  for (const char* name : {"Coordinates", "Velocities", "Masses", "Density", "InternalEnergy",
                           "SmoothingLength", "Acceleration", "Potential", "Pressure"}) {
    bool finite = true;
    for (double x : f.open_dataset(name).read_all<double>()) finite = finite && std::isfinite(x);
    BOOST_TEST(finite, name);
  }
}

}  // namespace

BOOST_AUTO_TEST_CASE(evrard_collapse_in_code_units_and_in_cgs) {
  // Every operation is the code-unit one times a power of the scale factors, which rounding
  // perturbs by ~1e-16 relative; 32 steps of the collapse (sums over ~60 neighbours and the
  // tree's nodes) leave ~1e-14 (measured: positions 6e-15 of R, velocities 2e-15 of R/T). A
  // branch flipped by rounding (an opening criterion, a time bin, the stop of the
  // smoothing-length iteration at h_tolerance = 1e-4) would show as 1e-8 .. 1e-3, a unit
  // dependence or an underflow as O(1): the bound 1e-11 catches both with three decades of room.
  compare_unit_systems("double", 1e-11);
}

BOOST_AUTO_TEST_CASE(evrard_in_cgs_with_the_float_sph_loops) {
  // The float density and force loops work on values divided by scales taken from the
  // particles (lengths by the support, velocities by the signal speed, masses, densities,
  // pressures by theirs):
  // in cgs the pressure terms P / rho^2 reach 1e51 and h^-4 1e-68, out of float's range, yet
  // the dimensionless values are the code-unit ones up to the rounding of the scales (1e-16),
  // so the float inputs are the same floats but where that rounding crosses a float's half-ulp:
  // ~1e-7 relative on a value, grown over 32 steps (measured: none crossed, positions agree to
  // 7e-15 of R). A unit dependence or an overflow would be O(1) (or NaN); 1e-6 allows a few
  // crossings.
  compare_unit_systems("mixed", 1e-6);
}
