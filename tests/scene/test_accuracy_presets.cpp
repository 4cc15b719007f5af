// Scene:accuracy presets: a preset sets the defaults of the accuracy knobs, keys the scene or
// -P gives win, "fast" is at least as cheap as "default" and "default" as "accurate" on every
// knob, and the reference (banyan params --markdown) lists them.
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <set>

#include "base/error.h"
#include "scene/parameters.h"
#include "scene/scene.h"

using namespace banyan;
using scene::Parameters;

namespace {
const char* kScene = R"(
Scene:
  boundary: open
  hydro: true
  self_gravity: true
TimeIntegration:
  time_end: 1.0
InitialConditions:
  generator: evrard
)";

Parameters with_preset(const std::string& preset, const std::string& extra = "",
                       const std::vector<std::string>& overrides = {}) {
  std::vector<std::string> o = overrides;
  if (!preset.empty()) o.insert(o.begin(), "Scene:accuracy:" + preset);
  return Parameters::from_string(std::string(kScene) + extra, "scene.yml", o);
}
}  // namespace

BOOST_AUTO_TEST_CASE(default_preset_is_the_table_defaults) {
  const auto none = with_preset(""), def = with_preset("default");
  const auto d = def.all();
  for (const auto& [key, value] : none.all()) {
    const auto it = std::find_if(d.begin(), d.end(), [&](const auto& kv) { return kv.first == key; });
    BOOST_TEST((it != d.end() && it->second == value), key);
  }
  BOOST_TEST(none.get_string("Scene", "accuracy") == "default");
}

BOOST_AUTO_TEST_CASE(fast_opens_wider_than_accurate) {
  const auto fast = with_preset("fast"), def = with_preset("default"), acc = with_preset("accurate");
  // fast opens cells wider than accurate; accurate buys its accuracy with a higher multipole
  // order at the default opening angle (cheaper than a smaller angle for the same error: the
  // presets' comment in src/scene/parameter_table.cpp).
  BOOST_TEST(fast.get_real("Gravity", "theta") > acc.get_real("Gravity", "theta"));
  BOOST_TEST(fast.get_real("Gravity", "theta") > def.get_real("Gravity", "theta"));
  BOOST_TEST(def.get_real("Gravity", "theta") >= acc.get_real("Gravity", "theta"));
  BOOST_TEST(def.get_int("Gravity", "multipole_order") < acc.get_int("Gravity", "multipole_order"));
  BOOST_TEST(fast.get_int("Gravity", "multipole_order") <= def.get_int("Gravity", "multipole_order"));
  BOOST_TEST(def.get_int("Gravity", "multipole_order") <= acc.get_int("Gravity", "multipole_order"));
  BOOST_TEST(fast.get_real("SPH", "CFL_condition") >= def.get_real("SPH", "CFL_condition"));
  BOOST_TEST(def.get_real("SPH", "CFL_condition") >= acc.get_real("SPH", "CFL_condition"));
  BOOST_TEST(fast.get_real("Gravity", "max_relative_error") >= acc.get_real("Gravity", "max_relative_error"));
  // A preset value is a default, not a given key: used_parameters.yml round-trips it.
  BOOST_TEST(!fast.given("Gravity", "theta"));
  BOOST_TEST(Parameters::from_string(fast.to_yaml(), "used_parameters.yml").all() == fast.all());
}

BOOST_AUTO_TEST_CASE(explicit_key_wins_over_the_preset) {
  // In the scene file...
  const auto file = with_preset("fast", "Gravity:\n  theta: 0.4\n");
  BOOST_TEST(file.get_real("Gravity", "theta") == 0.4);
  BOOST_TEST(file.get_real("SPH", "CFL_condition") == with_preset("fast").get_real("SPH", "CFL_condition"));
  // ... and with -P, whichever of the two names the preset.
  const auto cli = with_preset("accurate", "", {"Gravity:multipole_order:1", "SPH:kernel:cubic_spline"});
  BOOST_TEST(cli.get_int("Gravity", "multipole_order") == 1);
  BOOST_TEST(cli.get_string("SPH", "kernel") == "cubic_spline");
  BOOST_TEST(cli.get_real("SPH", "resolution_eta") == 1.5);  // the keys not given keep the preset's
  std::string yaml = kScene;
  yaml.replace(yaml.find("Scene:\n"), 7, "Scene:\n  accuracy: fast\n");
  BOOST_TEST(Parameters::from_string(yaml, "scene.yml").get_real("Gravity", "theta") ==
             with_preset("fast").get_real("Gravity", "theta"));
  const auto yaml_preset = Parameters::from_string(yaml, "scene.yml", {"Scene:accuracy:accurate"});
  BOOST_TEST(yaml_preset.get_real("Gravity", "theta") ==
             with_preset("accurate").get_real("Gravity", "theta"));
}

BOOST_AUTO_TEST_CASE(preset_values_are_valid_keys_and_values) {
  std::set<std::string> names;
  for (const auto& v : scene::accuracy_presets()) {
    names.insert(std::string(v.preset));
    const std::string o = std::string(v.section) + ":" + std::string(v.key) + ":" + std::string(v.value);
    // Validated like an override: known key, right type, in range; and the scene builds.
    BOOST_CHECK_NO_THROW(scene::Scene::from(Parameters::from_string(kScene, "scene.yml", {o})));
  }
  BOOST_TEST((names == std::set<std::string>{"fast", "accurate"}));
  BOOST_CHECK_THROW(with_preset("fastest"), InputError);
  const auto md = scene::parameter_reference_markdown();
  BOOST_TEST(md.find("### Scene:accuracy presets") != std::string::npos);
  BOOST_TEST(md.find("| `Gravity:theta` |") != std::string::npos);
}
