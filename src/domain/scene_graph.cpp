#include "domain/scene_graph.h"

#include <algorithm>

#include "hydro/sph.h"
#include "timestep/timeline.h"

namespace banyan::domain {

SceneGraph scene_graph(const scene::Scene& scene, particles::Particles& particles,
                       std::optional<EdgeWeighting> edges, int max_top_cells) {
  // Engine's constructor and Engine::start(): the same settings and interaction radius.
  space::SpaceSettings settings;
  settings.dimension = scene.dimension;
  settings.periodic = scene.boundary == scene::Boundary::periodic;
  settings.box = scene.box_size;
  settings.cell_split_size = scene.cell_split_size;
  if (max_top_cells > 0) settings.max_top_cells = max_top_cells;
  SceneGraph out;
  if (scene.modules.hydro) {
    timestep::TimeLine timeline;
    timeline.time_begin = scene.time.time_begin;
    timeline.time_end = scene.time.time_end;
    const hydro::Sph sph(scene, particles, timeline);  // clamps h to [h_min, h_max] as a run does
    settings.kernel_support_factor = sph.kernel_support_factor();
    out.search_factor = sph.neighbour_search_factor();
    const auto& gas = particles.gas();
    const double* h = gas.data<double>(particles::Field::smoothing_length);
    double h_max = 0;
    for (std::size_t i = 0; i < gas.size(); ++i) h_max = std::max(h_max, h[i]);
    out.interaction_radius = settings.kernel_support_factor * h_max;
  }
  out.edges = edges.value_or(scene.modules.hydro ? EdgeWeighting::pair_tasks : EdgeWeighting::count_sum);
  out.space = space::Space(settings);
  out.space.rebuild(particles, out.interaction_radius);
  out.graph = graph_of(out.space, out.edges, out.search_factor);
  return out;
}

ExchangeModel exchange_model(const scene::Scene& scene) {
  ExchangeModel model;
  if (!scene.modules.hydro)
    model.gas_bytes = 0;
  else if (!scene.params.get_bool("SPH", "timestep_limiter"))
    model.gas_bytes -= 9;
  model.gravity_bytes = scene.modules.self_gravity ? model.gravity_bytes : 0;
  model.multipole_bytes =
      scene.modules.self_gravity
          ? multipole_bytes(static_cast<int>(scene.params.get_int("Gravity", "multipole_order")))
          : 0;
  return model;
}

}  // namespace banyan::domain
