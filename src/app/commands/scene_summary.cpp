#include "app/commands/scene_summary.h"

#include <sstream>

namespace banyan::app {

std::string scene_summary(const std::string& scene_file, const scene::Scene& scene,
                          const particles::Particles& particles, const std::vector<std::string>& task_types,
                          const std::array<std::uint64_t, particles::kSpeciesCount>* counts) {
  std::ostringstream os;
  os << "scene " << scene_file << "\n";
  os << "  dimension " << scene.dimension << ", boundary "
     << (scene.boundary == scene::Boundary::periodic ? "periodic" : "open") << ", box " << scene.box_size[0];
  for (int d = 1; d < scene.dimension; ++d) os << " x " << scene.box_size[d];
  os << "\n  time " << scene.time.time_begin << " -> " << scene.time.time_end << ", dt in [" << scene.time.dt_min
     << ", " << scene.time.dt_max << "], G = " << scene.constants.G << " (internal units)\n";
  os << "  modules on:";
  for (const auto& m : scene.module_names()) os << " [" << m << "]";
  os << "\n";
  // An accuracy preset other than the defaults: the values it gave (the scene's own keys won).
  const std::string preset = scene.params.get_string("Scene", "accuracy");
  if (preset != "default") {
    os << "  accuracy preset " << preset << ":";
    for (const auto& v : scene::accuracy_presets())
      if (v.preset == preset && !scene.params.given(v.section, v.key))
        os << " " << v.section << ":" << v.key << "=" << scene.params.get_string(v.section, v.key);
    os << "\n";
  }
  double bytes = 0;
  static const char* names[] = {"gas", "collisionless"};
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = particles.species[s];
    const double n = counts ? double((*counts)[s]) : double(store.size());
    os << "  PartType" << s << " (" << names[s] << "): " << (counts ? (*counts)[s] : store.size()) << " particles";
    if (n > 0) {
      os << ", " << store.bytes_per_particle() << " bytes/particle:";
      for (auto f : store.fields()) os << " " << particles::info(f).name;
    }
    os << "\n";
    bytes += double(store.bytes_per_particle()) * n;
  }
  os << "  memory estimate: " << bytes / (1024.0 * 1024.0) << " MiB of particle fields\n";
  os << "  task types:";
  for (const auto& t : task_types) os << " " << t;
  os << "\n";
  return os.str();
}

}  // namespace banyan::app
