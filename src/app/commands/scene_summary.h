// The scene summary printed by `banyan check` and at the top of run.log.
#pragma once

#include <string>
#include <vector>

#include "particles/particle_store.h"
#include "scene/scene.h"

namespace banyan::app {

/// Modules on, particle counts, fields allocated per species with bytes per particle, memory,
/// and the task types a run creates (`task_types`: engine::task_type_names).
/// `counts`: the particles per species over all ranks when `particles` holds one rank's share
/// (nullptr: the stores' sizes).
std::string scene_summary(const std::string& scene_file, const scene::Scene& scene,
                          const particles::Particles& particles, const std::vector<std::string>& task_types,
                          const std::array<std::uint64_t, particles::kSpeciesCount>* counts = nullptr);

}  // namespace banyan::app
