// Cells of the space: a top-level grid over the box, each top-level cell split recursively
// (an octree in 3D, quadtree in 2D, binary tree in 1D) until it holds at most
// Scheduler:cell_split_size particles. The particles of a cell are contiguous in the stores.
#pragma once

#include <array>
#include <cstdint>

#include "particles/fields.h"

namespace banyan::space {

using CellIndex = std::int32_t;
inline constexpr CellIndex kNoCell = -1;
inline constexpr int kMaxChildren = 8;

struct Cell {
  /// Lower corner and side lengths of the cell's nominal region.
  std::array<double, 3> loc{0, 0, 0};
  std::array<double, 3> width{0, 0, 0};
  /// Bounding box of the cell's particles now: measured where the particles were drifted to
  /// this tick, a bound (the measured box grown by how far they can have moved) where not.
  std::array<double, 3> bbox_lo{0, 0, 0};
  std::array<double, 3> bbox_hi{0, 0, 0};
  /// Particle ranges per species: [first, first + count) of each store.
  std::array<std::size_t, particles::kSpeciesCount> first{0, 0};
  std::array<std::size_t, particles::kSpeciesCount> count{0, 0};
  CellIndex parent = kNoCell;
  std::array<CellIndex, kMaxChildren> children{kNoCell, kNoCell, kNoCell, kNoCell,
                                               kNoCell, kNoCell, kNoCell, kNoCell};
  std::int16_t depth = 0;
  bool split = false;
  /// Whether the cell's top-level cell is owned by another MPI rank (Space::owner). Such a cell
  /// holds no particles of this rank and is not split; later a proxy fills it with the owner's
  /// particles and tree. The physics reads it exactly as it reads a local cell: this flag is
  /// the only difference (SWIFT's nodeID). Always false on one rank. (It sits in what was the
  /// padding after `split`: sizeof(Cell) is unchanged.)
  bool foreign = false;
  /// Largest smoothing length of the cell's gas particles (SPH) now (a bound where not drifted).
  double h_max = 0;
  /// Largest distance a particle has drifted since the last rebuild.
  double dx_max = 0;

  /// Leaves: what was measured when the particles were last drifted (drift on demand, as in
  /// SWIFT: a step drifts only the leaves its tasks touch). `ti_drift` is the tick their
  /// positions are at; the rest is kept up to date by every task that moves or kicks them.
  std::int64_t ti_drift = 0;
  /// Earliest step end of the leaf's particles: the leaf is active at that tick.
  std::int64_t ti_end_min = 0;
  /// Largest speed of the leaf's particles: they move at constant velocity until their next
  /// kick, which drifts the leaf first, so it bounds how far they have moved since ti_drift.
  double v_max = 0;
  std::array<double, 3> drifted_lo{0, 0, 0};
  std::array<double, 3> drifted_hi{0, 0, 0};
  double drifted_h_max = 0;

  std::size_t size() const { return count[0] + count[1]; }
  bool is_leaf() const { return !split; }
};

}  // namespace banyan::space
