// The top-level cell graph of a scene as a run would build it: its initial conditions sorted
// into the engine's space (same settings, same interaction radius), the graph weighted for
// METIS, and the bytes-per-particle model of the scene's modules. banyan partition and the
// tests use it; the MPI engine will build the graph from its own space.
#pragma once

#include <optional>

#include "domain/partition.h"
#include "particles/particle_store.h"
#include "scene/scene.h"
#include "space/space.h"

namespace banyan::domain {

struct SceneGraph {
  space::Space space{space::SpaceSettings{}};
  CellGraph graph;
  EdgeWeighting edges = EdgeWeighting::count_product;
  double interaction_radius = 0;  ///< what Space::rebuild sized the top grid with
  double search_factor = 0;       ///< Sph::neighbour_search_factor() (0 without hydro)
};

/// Builds the space of `particles` as Engine does before its first step (SpaceSettings from the
/// scene, h clamped to the SPH bounds, interaction radius = support factor x largest h), then
/// its graph. `edges`: default pair_tasks with hydro, count_sum without. `max_top_cells`: 0
/// keeps the engine's limit (SpaceSettings::max_top_cells).
SceneGraph scene_graph(const scene::Scene& scene, particles::Particles& particles,
                       std::optional<EdgeWeighting> edges = std::nullopt, int max_top_cells = 0);

/// The bytes-per-particle model for the scene's modules: gas bytes with hydro (less the
/// limiter's 9 without SPH:timestep_limiter), gravity bytes and Gravity:multipole_order's
/// multipoles with self-gravity.
ExchangeModel exchange_model(const scene::Scene& scene);

}  // namespace banyan::domain
