// Runs an SPH scene in-process for the problem tests.
#pragma once

#include <string>
#include <vector>

#include "engine/engine.h"
#include "ics/initial_conditions.h"
#include "support/test_support.h"

namespace banyan::testing {

/// A quiet engine on a shipped scene with overrides (no restarts, no snapshots after the first),
/// output in the scratch folder `name`, not yet run (for tests that step it themselves).
inline std::unique_ptr<engine::Engine> scene_engine(const std::string& scene_file, std::vector<std::string> overrides,
                                                    const std::string& name, int threads = 1) {
  overrides.push_back("Restarts:enable:false");
  overrides.push_back("Snapshots:delta_time:1e300");
  auto scene = scene::Scene::load(source_path(scene_file).string(), overrides);
  auto particles = ics::load_initial_conditions(scene);
  engine::RunOptions opt;
  opt.output_dir = scratch_dir(name);
  opt.quiet = true;
  opt.threads = threads;
  return std::make_unique<engine::Engine>(std::move(scene), std::move(particles), opt);
}

/// Loads a shipped scene with overrides, runs it quietly, returns the engine (for its particles).
inline std::unique_ptr<engine::Engine> run_scene(const std::string& scene_file, std::vector<std::string> overrides,
                                                 const std::string& name, int threads = 1) {
  auto e = scene_engine(scene_file, std::move(overrides), name, threads);
  e->run();
  return e;
}

}  // namespace banyan::testing
