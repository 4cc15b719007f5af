// The SPH module's tasks in the step's graphs (sph.h): which neighbour cells each leaf's loops
// gather from, on several ranks which leaves this rank computes, and their dependencies. The
// loops themselves are sph_density.cpp's and sph_force.cpp's.
#include <algorithm>
#include <functional>
#include <stdexcept>
#include <string>

#include "hydro/sph.h"

namespace banyan::hydro {

using particles::Field;

// ---------------------------------------------------------------------------------------
// Graph building
// ---------------------------------------------------------------------------------------

namespace {

/// Adds before -> t for each distinct cell of `neighbours` whose `before` task exists (the
/// leaf's own is added by the caller).
template <class Neighbours>
void depend_on_neighbours(engine::TaskGraph& g, space::CellIndex leaf, const Neighbours& neighbours,
                          std::span<const engine::TaskId> before, engine::TaskId t, bool after = false) {
  thread_local std::vector<space::CellIndex> seen;
  seen.clear();
  for (const auto& n : neighbours) {
    if (n.cell == leaf || before[n.cell] < 0) continue;
    if (std::find(seen.begin(), seen.end(), n.cell) != seen.end()) continue;  // several images
    seen.push_back(n.cell);
    if (after)
      g.add_dependency(t, before[n.cell]);
    else
      g.add_dependency(before[n.cell], t);
  }
}

/// Fills lists[c] with the neighbour cells {s, shift} (s's positions plus shift in c's frame)
/// of each pair of cells with gas, in both directions, where wanted(c, s); `filled` becomes the
/// cells whose list is not empty, after the lists filled last time were cleared (a step with few
/// active leaves pays for those only).
template <class Lists, class Wanted>
void fill_neighbours(Lists& lists, std::vector<space::CellIndex>& filled, const std::vector<space::Cell>& cells,
                     const std::array<double, 3>& box, const std::vector<space::CellPair>& pairs, Wanted&& wanted) {
  if (lists.size() != cells.size()) {
    lists.assign(cells.size(), {});
  } else {
    for (auto c : filled) lists[c].clear();
  }
  filled.clear();
  auto add = [&](space::CellIndex c, space::CellIndex s, const std::array<std::int8_t, 3>& image) {
    if (lists[c].empty()) filled.push_back(c);
    lists[c].push_back({s, image});
  };
  for (const auto& p : pairs) {
    if (!cells[p.ci].count[0] || !cells[p.cj].count[0]) continue;
    // The pair's shift as an image of the box (Space::leaf_pairs gives 0 or -+ box per dimension).
    std::array<std::int8_t, 3> image{};
    for (int d = 0; d < 3; ++d) {
      image[d] = std::int8_t(p.shift[d] > 0 ? 1 : p.shift[d] < 0 ? -1 : 0);
      if (p.shift[d] != (image[d] == 0 ? 0.0 : image[d] * box[d]))
        throw std::logic_error("SPH neighbour lists: a pair shift of " + std::to_string(p.shift[d]) +
                               " is not an image of the box side " + std::to_string(box[d]));
    }
    if (wanted(p.ci, p.cj)) add(p.ci, p.cj, image);
    if (wanted(p.cj, p.ci)) add(p.cj, p.ci, {std::int8_t(-image[0]), std::int8_t(-image[1]), std::int8_t(-image[2])});
  }
}

/// The leaf pairs of active cells within radius_of of each other: of the step's candidate
/// pairs where the engine made them (the same list, without walking the tree again).
std::vector<space::CellPair> leaf_pairs(const engine::StepTasks& step,
                                        const std::function<double(const space::Cell&)>& radius_of) {
  if (step.candidate_pairs.empty()) return step.space.leaf_pairs(radius_of, true, step.cell_active);
  return step.space.pairs_among(step.candidate_pairs, radius_of);
}

/// A leaf's loop cost before it was measured: its gas particles times those it gathers from.
template <class Neighbours>
double gather_weight(const std::vector<space::Cell>& cells, space::CellIndex leaf, const Neighbours& neighbours) {
  double sources = double(cells[leaf].count[0]);
  for (const auto& n : neighbours) sources += double(cells[n.cell].count[0]);
  return double(cells[leaf].count[0]) * sources;
}

}  // namespace

void Sph::add_pre_force_tasks(engine::StepTasks& step) {
  space_ = &step.space;
  ti_ = step.ti;
  rerun_ = false;
  const auto& cells = step.space.cells();
  const double factor = neighbour_search_factor();
  // Read by the ghosts, of their own (active) leaves only.
  if (search_radius_.size() < cells.size()) search_radius_.resize(cells.size());
  for (auto leaf : step.active_leaves) search_radius_[leaf] = factor * cells[leaf].h_max;
  // Densities of this rank's active particles only (a proxy's are its owner's), each leaf
  // gathering from its neighbour cells: one task per leaf, writing that leaf only.
  auto local_active = [&](space::CellIndex c, space::CellIndex) {
    return step.cell_active[c] && step.space.is_local(c);
  };
  fill_neighbours(neighbours_, neighbour_lists_, cells, step.space.settings().box,
                  leaf_pairs(step, [&](const space::Cell& c) { return factor * c.h_max; }), local_active);
  auto& g = step.graph;
  std::vector<engine::TaskId> init(cells.size(), -1);
  for (auto leaf : step.active_leaves)
    if (cells[leaf].count[0]) init[leaf] = g.add_task(t_init_, leaf, -1, 0, double(cells[leaf].count[0]));
  // An active proxy's predicted velocities are set as its owner sets them (density_init, at a
  // particle's first step) before the density tasks of its local neighbours read them.
  for (auto leaf : step.active_proxies)
    if (cells[leaf].count[0]) init[leaf] = g.add_task(t_init_, leaf, -1, 0, double(cells[leaf].count[0]));
  for (auto leaf : step.active_leaves) {
    if (cells[leaf].count[0] == 0) continue;
    const auto density = g.add_task(t_density_, leaf, -1, 0, gather_weight(cells, leaf, neighbours_[leaf]));
    const auto ghost = g.add_task(t_ghost_, leaf, -1, 0, double(cells[leaf].count[0]));
    // A neighbour's init sets the predicted velocities this task reads (its first step).
    g.add_dependency(init[leaf], density);
    depend_on_neighbours(g, leaf, neighbours_[leaf], init, density);
    g.add_dependency(density, ghost);
    g.add_write(density, leaf);
    if (!step.leaf_settled.empty()) step.leaf_settled[leaf] = ghost;
  }
}

bool Sph::pre_force_needs_rerun() { return rerun_.exchange(false); }

void Sph::add_tasks(engine::StepTasks& step) {
  space_ = &step.space;
  ti_ = step.ti;
  particles_changed_ = step.particles_changed;
  const auto& cells = step.space.cells();
  const double factor = info_.support_factor;
  auto all = leaf_pairs(step, [&](const space::Cell& c) { return factor * c.h_max; });
  // Forces on this rank's active particles, each leaf gathering from its neighbour cells; the
  // limiter (add_post_timestep_tasks) also wakes this rank's inactive particles beside an
  // active proxy.
  fill_neighbours(force_neighbours_, force_lists_, cells, step.space.settings().box, all, [&](space::CellIndex c, space::CellIndex) {
    return step.cell_active[c] && step.space.is_local(c);
  });
  // The limiter's: each local leaf with gas beside an active cell lists the active neighbour
  // cells that may wake its particles; an active leaf takes a task for its own actives too.
  if (settings_.limiter) {
    fill_neighbours(limiter_neighbours_, limiter_leaves_, cells, step.space.settings().box, all, [&](space::CellIndex c, space::CellIndex s) {
      return step.space.is_local(c) && step.cell_active[s];
    });
    limiter_tasks_ = limiter_leaves_;
    for (auto leaf : step.active_leaves)
      if (cells[leaf].count[0] && limiter_neighbours_[leaf].empty()) limiter_tasks_.push_back(leaf);
  }
  auto& g = step.graph;
  for (auto leaf : step.active_leaves) {
    if (cells[leaf].count[0] == 0) continue;
    const auto& neighbours = force_neighbours_[leaf];
    const auto t = g.add_task(t_force_, leaf, -1, 0, gather_weight(cells, leaf, neighbours));
    g.add_write(t, leaf);
    // The neighbours' fields are read after their proxies arrive and their init_particle (the
    // viscosity switch's step) ran, and before their closing kick changes them.
    if (!step.proxy_ready.empty()) {
      if (step.proxy_ready[leaf] >= 0) g.add_dependency(step.proxy_ready[leaf], t);
      depend_on_neighbours(g, leaf, neighbours, step.proxy_ready, t);
    }
    g.add_dependency(step.forces_begin[leaf], t);
    depend_on_neighbours(g, leaf, neighbours, step.forces_begin, t);
    g.add_dependency(t, step.forces_end[leaf]);
    depend_on_neighbours(g, leaf, neighbours, step.forces_end, t, true);
  }
}

std::vector<particles::Field> Sph::fields_read_across_cells(engine::CrossRead phase) const {
  using F = Field;
  if (phase == engine::CrossRead::wake_up)  // limiter_cells: positions, supports, bins, step ends
    return {F::coordinates, F::smoothing_length, F::time_bin, F::ti_end};
  // The force loop's neighbour (force_cells, PackedCell::pack), and what an active proxy's
  // init_particle reads to advance its viscosity switch as its owner does.
  std::vector<Field> fields = {F::coordinates, F::predicted_velocity, F::masses,          F::smoothing_length,
          F::density,     F::pressure,           F::grad_h_term,     F::sound_speed,
          F::viscosity_alpha, F::balsara_switch, F::predicted_internal_energy, F::time_bin,
          F::ti_begin,    F::ti_end,             F::velocity_divergence};
  if (settings_.adaptive_softening) fields.push_back(F::softening_correction);
  // The conduction switch's alpha_D, advanced by the owner's closing kick.
  if (settings_.conduction == Conduction::switched) fields.push_back(F::conduction_alpha);
  // The shock_rate viscosity switch: an active proxy's last div v (its d(div v)/dt).
  if (settings_.time_dependent_viscosity && settings_.viscosity_switch == ViscositySwitch::shock_rate)
    fields.push_back(F::previous_velocity_divergence);
  return fields;
}

void Sph::add_post_timestep_tasks(engine::StepTasks& step) {
  if (!settings_.limiter) return;
  space_ = &step.space;
  ti_ = step.ti;
  particles_changed_ = step.particles_changed;
  const auto& cells = step.space.cells();
  // A new pass of the limiter's packed actives (limiter_actives): every earlier stamp is stale.
  ++limiter_pass_;
  // Cells renumbered: the buffers go, so that what they hold stays bounded by the actives
  // since the last rebuild rather than by every cell that ever had an index.
  if (step.space.rebuild_count() != limiter_rebuild_) limiter_actives_.clear(), limiter_rebuild_ = step.space.rebuild_count();
  if (limiter_actives_.size() < cells.size()) limiter_actives_.resize(cells.size());
  if (limiter_packed_size_ < cells.size()) {
    limiter_packed_ = std::make_unique<std::atomic<std::int64_t>[]>(cells.size());
    limiter_packed_size_ = cells.size();
  }
  auto& g = step.graph;
  for (auto leaf : limiter_tasks_) {
    const auto& neighbours = limiter_neighbours_[leaf];
    const auto l = g.add_task(t_limiter_, leaf, -1, 0, gather_weight(cells, leaf, neighbours) * 0.1);
    g.add_write(l, leaf);
    // The active neighbours' new bins are read after their proxies arrive and before their
    // opening kick moves their step on; this leaf's kick follows its wake-ups.
    if (!step.proxy_ready.empty()) depend_on_neighbours(g, leaf, neighbours, step.proxy_ready, l);
    if (step.kick1_begin[leaf] >= 0) g.add_dependency(l, step.kick1_begin[leaf]);
    depend_on_neighbours(g, leaf, neighbours, step.kick1_begin, l, true);
  }
}

}  // namespace banyan::hydro
