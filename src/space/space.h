// The space: cells over the box, particles sorted by cell, and the neighbouring cell pairs
// that the interaction tasks run over.
#pragma once

#include <array>
#include <cstddef>
#include <functional>
#include <span>
#include <vector>

#include "particles/particle_store.h"
#include "scene/scene.h"
#include "space/cell.h"

namespace banyan::space {

/// A pair of cells that may hold interacting particles; `shift` is added to cj's positions
/// to bring them to the nearest periodic image of ci.
struct CellPair {
  CellIndex ci, cj;
  std::array<double, 3> shift;
};

struct SpaceSettings {
  int dimension = 3;
  bool periodic = true;
  std::array<double, 3> box{1, 1, 1};
  int cell_split_size = 400;
  /// Search radius of a gas particle = kernel_support_factor * SmoothingLength (0: no SPH).
  /// A cell is not split below twice the largest search radius of its particles.
  double kernel_support_factor = 0;
  /// Largest number of top-level cells per dimension.
  int max_top_cells = 32;
};

class Space {
 public:
  explicit Space(SpaceSettings settings) : settings_(settings) {}

  /// Sorts the particles by cell (permuting every field) and builds the tree. In a periodic
  /// box positions are wrapped into [0, L) first; with open boundaries the grid covers the
  /// particles' bounding box. `interaction_radius` is the largest search radius now; every
  /// particle must be at tick `ti`.
  void rebuild(particles::Particles& particles, double interaction_radius, std::int64_t ti = 0);

  /// Measures every leaf (all particles drifted to one tick) and sets every cell's bounds.
  void update_bounds(const particles::Particles& particles);
  /// Measures one leaf after its particles moved or were kicked: its box, h_max, speed and
  /// earliest step end. Leaves are independent: drift tasks measure theirs concurrently.
  void measure_leaf(const particles::Particles& particles, CellIndex leaf);
  /// Measures only what a drift or the density loop changes: the box and h_max.
  void measure_positions(const particles::Particles& particles, CellIndex leaf);
  /// Every cell's bounds at tick `ti` (bottom-up): measured for leaves drifted to ti; for the
  /// others the measured box grown by v_max (ti - ti_drift) time_base and h_max by
  /// `h_growth` (the most one drift can grow a smoothing length).
  void bounds_at(std::int64_t ti, double time_base, double h_growth);
  /// Marks every leaf as drifted to `ti` (after a rebuild or a drift of everything).
  void set_drifted(std::int64_t ti);
  /// True when particles moved far enough that a rebuild pays (SWIFT's criterion: a particle
  /// left its cell by more than a fraction of the cell width) or the interaction radius no
  /// longer fits the top-level cells.
  bool needs_rebuild(double interaction_radius) const;

  /// Leaf cell pairs (ci < cj or periodic images) whose particles can be within `radius_of`
  /// each other: bounding boxes closer than max(radius_of(ci), radius_of(cj)). With
  /// `symmetric`, each unordered pair appears once; otherwise both (ci,cj) and (cj,ci).
  /// Self interactions are the leaves themselves (see leaves()). With `active` (per cell
  /// index, 1 where the cell holds active particles), only pairs with an active side: the
  /// recursion skips the rest, so a step with few active cells pays for those only.
  std::vector<CellPair> leaf_pairs(const std::function<double(const Cell&)>& radius_of, bool symmetric = true,
                                   std::span<const std::uint8_t> active = {}) const;

  const std::vector<Cell>& cells() const { return cells_; }
  std::vector<Cell>& cells() { return cells_; }
  const std::vector<CellIndex>& top_cells() const { return top_; }
  const std::vector<CellIndex>& leaves() const { return leaves_; }
  const SpaceSettings& settings() const { return settings_; }
  std::array<int, 3> top_dims() const { return cdim_; }
  long long rebuild_count() const { return rebuilds_; }
  /// The tree as bytes (for checkpoints): a restarted run continues on the same cells, so its
  /// results are bitwise those of an uninterrupted run.
  std::vector<std::byte> serialize() const;
  /// Restores a tree written by serialize(); throws std::runtime_error when it does not fit.
  void deserialize(std::span<const std::byte> bytes);
  /// Minimal distance between the bounding boxes of two cells, cj shifted by `shift`.
  double box_distance(const Cell& a, const Cell& b, const std::array<double, 3>& shift) const;

 private:
  void split_cell(CellIndex c, const particles::Particles& particles,
                  std::array<std::vector<std::size_t>, particles::kSpeciesCount>& order);
  void pair_recurse(CellIndex ci, CellIndex cj, const std::array<double, 3>& shift,
                    const std::function<double(const Cell&)>& radius_of, std::span<const std::uint8_t> active,
                    std::vector<CellPair>& out) const;
  void combine_bounds(std::int64_t ti, double time_base, double h_growth, bool all_drifted);

  SpaceSettings settings_;
  std::array<int, 3> cdim_{1, 1, 1};
  std::array<double, 3> origin_{0, 0, 0};
  std::array<double, 3> top_width_{1, 1, 1};
  std::vector<Cell> cells_;
  std::vector<CellIndex> top_;
  std::vector<CellIndex> leaves_;
  long long rebuilds_ = 0;
  double rebuild_radius_ = 0;
};

}  // namespace banyan::space
