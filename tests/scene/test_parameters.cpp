#define BOOST_TEST_MODULE scene
#include <boost/test/unit_test.hpp>

#include "base/error.h"
#include "scene/parameters.h"
#include "scene/scene.h"

using namespace banyan;
using scene::Parameters;
using scene::Scene;

namespace {
const char* kMinimal = R"(
Scene:
  hydro: true
TimeIntegration:
  time_end: 1.0
InitialConditions:
  generator: sedov
)";

std::string error_of(const std::string& yaml, const std::vector<std::string>& overrides = {}) {
  try {
    scene::Scene::from(Parameters::from_string(yaml, "scene.yml", overrides));
  } catch (const InputError& e) {
    return e.what();
  }
  return "";
}
}  // namespace

BOOST_AUTO_TEST_CASE(defaults_fill_every_key) {
  auto p = Parameters::from_string(kMinimal, "scene.yml");
  BOOST_TEST(p.get_real("SPH", "resolution_eta") == 1.2348);
  BOOST_TEST(!p.given("Scheduler", "cell_split_size"));  // the scene chooses it (below)
  BOOST_TEST(p.given("TimeIntegration", "time_end"));
  BOOST_TEST(!p.given("TimeIntegration", "dt_max"));
  // used_parameters.yml round-trips: every key, parsed again, gives the same values.
  auto again = Parameters::from_string(p.to_yaml(), "used_parameters.yml");
  BOOST_TEST(again.all() == p.all());
}

BOOST_AUTO_TEST_CASE(unknown_key_names_file_line_and_suggests) {
  const std::string yaml = std::string(kMinimal) + "SPH:\n  resolution_eat: 1.2\n";
  auto msg = error_of(yaml);
  BOOST_TEST(msg.find("scene.yml:9") != std::string::npos, msg);
  BOOST_TEST(msg.find("SPH:resolution_eat") != std::string::npos, msg);
  BOOST_TEST(msg.find("did you mean 'resolution_eta'") != std::string::npos, msg);
}

BOOST_AUTO_TEST_CASE(unknown_section_suggests) {
  auto msg = error_of(std::string(kMinimal) + "Gravty:\n  theta: 0.5\n");
  BOOST_TEST(msg.find("unknown section 'Gravty'") != std::string::npos, msg);
  BOOST_TEST(msg.find("did you mean 'Gravity'") != std::string::npos, msg);
}

BOOST_AUTO_TEST_CASE(wrong_type_and_range_name_allowed_values) {
  auto msg = error_of(std::string(kMinimal) + "Gravity:\n  theta: big\n");
  BOOST_TEST(msg.find("Gravity:theta") != std::string::npos, msg);
  BOOST_TEST(msg.find("real number in [0, 2]") != std::string::npos, msg);
  msg = error_of(std::string(kMinimal) + "Gravity:\n  theta: 3\n");
  BOOST_TEST(msg.find("out of range") != std::string::npos, msg);
  msg = error_of(std::string(kMinimal) + "Gravity:\n  multipole_order: 1.5\n");
  BOOST_TEST(msg.find("not an integer") != std::string::npos, msg);
  msg = error_of(std::string(kMinimal) + "SPH:\n  kernel: wendland_c3\n");
  BOOST_TEST(msg.find("allowed: cubic_spline") != std::string::npos, msg);
  BOOST_TEST(msg.find("did you mean 'wendland_c2'") != std::string::npos, msg);
  msg = error_of(std::string(kMinimal) + "Scene:\n  hydro: maybe\n");
  BOOST_TEST(!msg.empty());
}

BOOST_AUTO_TEST_CASE(missing_required_key) {
  auto msg = error_of("Scene:\n  hydro: true\nInitialConditions:\n  generator: sod\n");
  BOOST_TEST(msg.find("TimeIntegration:time_end: missing required key") != std::string::npos, msg);
}

BOOST_AUTO_TEST_CASE(cross_key_rules) {
  auto msg = error_of("Scene:\n  hydro: true\nTimeIntegration:\n  time_end: 1\n");
  BOOST_TEST(msg.find("give file_name or a generator") != std::string::npos, msg);
  msg = error_of(std::string(kMinimal), {"TimeIntegration:time_begin:2"});
  BOOST_TEST(msg.find("time_end must be greater") != std::string::npos, msg);
  msg = error_of("TimeIntegration:\n  time_end: 1\nInitialConditions:\n  generator: sod\n");
  BOOST_TEST(msg.find("no physics is on") != std::string::npos, msg);
}

BOOST_AUTO_TEST_CASE(overrides_replace_and_validate) {
  auto p = Parameters::from_string(kMinimal, "scene.yml", {"Gravity:theta:0.7", "PhysicalConstants:G:1"});
  BOOST_TEST(p.get_real("Gravity", "theta") == 0.7);
  BOOST_TEST(p.get_real("PhysicalConstants", "G") == 1.0);
  auto msg = error_of(kMinimal, {"Gravity:thet:0.7"});
  BOOST_TEST(msg.find("did you mean 'Gravity:theta'") != std::string::npos, msg);
  msg = error_of(kMinimal, {"Gravity-theta"});
  BOOST_TEST(msg.find("expected Section:key:value") != std::string::npos, msg);
}

BOOST_AUTO_TEST_CASE(yaml_syntax_error_names_line) {
  auto msg = error_of("Scene:\n  hydro: [true\n");
  BOOST_TEST(msg.find("scene.yml:") != std::string::npos, msg);
  BOOST_TEST(msg.find("YAML syntax error") != std::string::npos, msg);
}

BOOST_AUTO_TEST_CASE(newton_constant_derived_from_units) {
  // cgs units: G is CODATA 2018's value.
  auto s = scene::Scene::from(Parameters::from_string(
      kMinimal, "scene.yml",
      {"InternalUnitSystem:UnitMass_in_cgs:1", "InternalUnitSystem:UnitLength_in_cgs:1",
       "InternalUnitSystem:UnitVelocity_in_cgs:1"}));
  BOOST_TEST(s.constants.G == 6.67430e-8, boost::test_tools::tolerance(1e-12));
  // The default units are GADGET's (1e10 Msun, kpc, km/s), where G = 43007.1 (Springel 2005,
  // GADGET-2 user guide; 4.3009e-6 kpc (km/s)^2 / Msun times 1e10).
  auto gadget = scene::Scene::from(Parameters::from_string(kMinimal, "scene.yml"));
  BOOST_TEST(gadget.constants.G == 43007.1, boost::test_tools::tolerance(1e-4));
  // Solar mass, parsec, km/s: G = 4.3009e-3 pc (km/s)^2 / Msun (standard astrophysical value,
  // e.g. Binney & Tremaine 2008, table 1.1 derived constant).
  auto astro = scene::Scene::from(Parameters::from_string(
      kMinimal, "scene.yml",
      {"InternalUnitSystem:UnitMass_in_cgs:1.98840987e33", "InternalUnitSystem:UnitLength_in_cgs:3.0856775814913673e18",
       "InternalUnitSystem:UnitVelocity_in_cgs:1e5"}));
  BOOST_TEST(astro.constants.G == 4.3009e-3, boost::test_tools::tolerance(1e-4));
}

BOOST_AUTO_TEST_CASE(leaf_size_default_follows_the_modules) {
  // Scheduler:cell_split_size: 32 with SPH, 256 for gravity alone, a given value as given; the
  // value used is written back (used_parameters.yml, checkpoints).
  auto with = [](const std::string& yaml) { return Scene::from(Parameters::from_string(yaml, "scene.yml")); };
  const auto sph = with(kMinimal);
  BOOST_TEST(sph.cell_split_size == 32);
  BOOST_TEST(sph.params.get_int("Scheduler", "cell_split_size") == 32);
  const std::string gravity = "Scene:\n  self_gravity: true\n  boundary: open\nTimeIntegration:\n  time_end: 1.0\n"
                              "InitialConditions:\n  generator: plummer\n";
  const auto grav = with(gravity);
  BOOST_TEST(grav.cell_split_size == 256);
  BOOST_TEST(grav.params.get_int("Scheduler", "cell_split_size") == 256);
  const auto given = with(gravity + "Scheduler:\n  cell_split_size: 40\n");
  BOOST_TEST(given.cell_split_size == 40);
}
