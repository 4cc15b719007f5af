// Every key a scene can set is read by some code path: a key that no code reads is accepted and
// ignored, the worst kind of option. The test walks the parameter table itself, so a key added
// to the table is covered without touching this file: it runs every shipped scene, then a small
// scene with hydro and self-gravity once per value of every boolean and choice key (and once on
// initial conditions read from a file), and asks scene::keys_read() which keys the scene, the
// initial conditions, the engine, the modules and the outputs looked at. A refused value counts:
// the refusal is the code path that reads it.
#include <boost/test/unit_test.hpp>

#include <algorithm>
#include <cmath>
#include <set>

#include "base/error.h"
#include "engine/engine.h"
#include "ics/initial_conditions.h"
#include "scene/parameters.h"
#include "scene/scene.h"
#include "support/test_support.h"

using namespace banyan;

namespace {

// A few steps of a scene, tiny and short: reads what a real run reads (set-up, first forces,
// steps, snapshots, statistics, checkpoint). Errors of the scene or of the run end the run
// early; the keys read until then count.
// Returns the error's message, empty when the run finished.
std::string run_briefly(const std::string& scene_file, std::vector<std::string> overrides, const std::string& name) {
  try {
    auto scene = scene::Scene::load(scene_file, overrides);
    // A hundredth of a per-mille of the run: one to a few steps whatever the scene's units.
    const double t0 = scene.time.time_begin, t1 = scene.time.time_end;
    overrides.push_back("TimeIntegration:time_end:" + std::to_string(t0 + 1e-5 * (t1 - t0)));
    scene = scene::Scene::load(scene_file, overrides);
    auto particles = ics::load_initial_conditions(scene);
    engine::RunOptions opt;
    opt.output_dir = testing::scratch_dir("keys_read_" + name);
    opt.quiet = true;
    engine::Engine e(std::move(scene), std::move(particles), opt);
    e.run();
  } catch (const InputError& e) {
    return e.what();
  } catch (const NumericalError& e) {
    return e.what();
  }
  return {};
}

// The shipped scenes at a resolution of seconds: totals for the sphere generators, per
// dimension for the lattices.
std::vector<std::string> small(const std::string& scene_file) {
  const auto p = scene::Parameters::from_file(scene_file);
  const std::string g = p.get_string("InitialConditions", "generator");
  const bool total = g == "evrard" || g == "plummer" || g == "boss_bodenheimer" || g == "kepler";
  return {"InitialConditions:n:" + std::string(total ? "400" : p.get_int("Scene", "dimension") == 1 ? "64" : "8")};
}

std::vector<std::string> choices_of(const scene::ParamSpec& spec) {
  std::vector<std::string> out;
  std::string_view c = spec.choices;
  while (!c.empty()) {
    const auto bar = c.find('|');
    out.emplace_back(c.substr(0, bar));
    if (bar == std::string_view::npos) break;
    c.remove_prefix(bar + 1);
  }
  return out;
}

}  // namespace

BOOST_AUTO_TEST_CASE(every_key_of_the_table_is_read_by_some_code_path) {
  scene::reset_keys_read();
  std::vector<std::string> inputs;
  for (const auto& f : std::filesystem::directory_iterator(testing::source_path("inputs")))
    if (f.path().extension() == ".yml") inputs.push_back(f.path().string());
  std::sort(inputs.begin(), inputs.end());
  BOOST_REQUIRE(!inputs.empty());
  // Every shipped scene runs (none sets an option that is refused).
  for (const auto& f : inputs) {
    const std::string error = run_briefly(f, small(f), std::filesystem::path(f).stem().string());
    BOOST_TEST(error.empty(), f << ": " << error);
  }

  // Hydro and self-gravity together in an open box: the base for every variation.
  const std::string base = testing::source_path("inputs/evrard.yml").string();
  const std::vector<std::string> base_overrides = small(base);
  int variant = 0;
  for (const auto& spec : scene::parameter_table()) {
    std::vector<std::string> values;
    if (spec.type == scene::ParamType::boolean) values = {spec.default_value == "true" ? "false" : "true"};
    // Every generator has its shipped scene (run above) at a resolution that suits it.
    if (spec.type == scene::ParamType::choice && spec.key != "generator") values = choices_of(spec);
    for (const auto& v : values) {
      auto o = base_overrides;
      o.push_back(std::string(spec.section) + ":" + std::string(spec.key) + ":" + v);
      run_briefly(base, o, "variant_" + std::to_string(variant++));
    }
  }
  // Initial conditions read from a file: the snapshot the base scene's run wrote.
  const auto snapshot = testing::scratch_dir("keys_read_snapshot") / "ics.hdf5";
  std::filesystem::copy_file(std::filesystem::path(BANYAN_BINARY_DIR) / "test_scratch" / "keys_read_evrard" /
                                 "snapshot_0000.hdf5",
                             snapshot);
  auto o = base_overrides;
  o.push_back("InitialConditions:file_name:" + snapshot.string());
  o.push_back("InitialConditions:generator:none");
  run_briefly(base, o, "from_file");

  // Keys still unread may be read only when a scene gives them (a refusal of a key that does
  // nothing yet): each once more, given at its default value.
  auto unread_keys = [] {
    const auto read = scene::keys_read();
    const std::set<std::string> seen(read.begin(), read.end());
    std::vector<std::string> out;
    for (const auto& spec : scene::parameter_table()) {
      const std::string k = std::string(spec.section) + ":" + std::string(spec.key);
      if (!seen.count(k)) out.push_back(k);
    }
    return out;
  };
  for (const auto& spec : scene::parameter_table()) {
    const std::string k = std::string(spec.section) + ":" + std::string(spec.key);
    const auto unread = unread_keys();
    if (spec.default_value.empty() || std::find(unread.begin(), unread.end(), k) == unread.end()) continue;
    auto o = base_overrides;
    o.push_back(k + ":" + std::string(spec.default_value));
    run_briefly(base, o, "given_" + std::to_string(variant++));
  }
  const auto seen = scene::keys_read();
  const auto unread = unread_keys();
  std::string list;
  for (const auto& k : unread) list += " " + k;
  BOOST_TEST_MESSAGE(variant << " variants; " << seen.size() << " of " << scene::parameter_table().size()
                             << " keys read");
  BOOST_TEST(unread.empty(), "keys of the parameter table that no code path reads (accepted and ignored):" << list);
}

BOOST_AUTO_TEST_CASE(keys_read_sees_a_getter_and_not_a_listing) {
  // The instrument itself: a getter counts, listing the keys (used_parameters.yml, /Parameters)
  // does not, or every key would look read.
  scene::reset_keys_read();
  const auto p = scene::Parameters::from_string("Scene: {hydro: true}\nTimeIntegration: {time_end: 1}\n"
                                                "InitialConditions: {generator: uniform}\n",
                                                "test");
  (void)p.all();
  (void)p.to_yaml();
  (void)p.given("SPH", "kernel");
  auto read = scene::keys_read();
  BOOST_TEST(std::count(read.begin(), read.end(), "SPH:kernel") == 0);
  (void)p.get_string("SPH", "kernel");
  read = scene::keys_read();
  BOOST_TEST(std::count(read.begin(), read.end(), "SPH:kernel") == 1);
}
