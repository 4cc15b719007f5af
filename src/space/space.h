// The space: cells over the box, particles sorted by cell, and the neighbouring cell pairs
// that the interaction tasks run over.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <limits>
#include <span>
#include <vector>

#include "base/aligned.h"
#include "base/parallel.h"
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

/// What the top-level grid is a function of (Space::top_grid): quantities of all particles.
/// On one rank they are the local particles' (Space::grid_inputs); on many, the caller reduces
/// each rank's over the ranks (exact: MPI_MIN / MPI_MAX of the bounds, as
/// domain::global_bounds, MPI_SUM of the counts, MPI_MAX of the radius), so that every rank
/// computes the identical grid.
struct GridInputs {
  /// Smallest and largest coordinate of any particle per dimension (open box only; a periodic
  /// grid covers the box). +inf / -inf where there are none.
  std::array<double, 3> lo{std::numeric_limits<double>::infinity(), std::numeric_limits<double>::infinity(),
                           std::numeric_limits<double>::infinity()};
  std::array<double, 3> hi{-std::numeric_limits<double>::infinity(), -std::numeric_limits<double>::infinity(),
                           -std::numeric_limits<double>::infinity()};
  /// Particles of every species.
  std::uint64_t particles = 0;
  /// The largest search radius of any particle now (top cells are at least this wide).
  double interaction_radius = 0;
};

/// The top-level grid: cell (i, j, k) is [origin + (i, j, k) width, + width), numbered
/// i + nx (j + ny k); dims are 1 and origin 0 beyond the dimension (width 1 there).
struct TopGeometry {
  std::array<int, 3> dims{1, 1, 1};
  std::array<double, 3> origin{0, 0, 0};
  std::array<double, 3> width{1, 1, 1};
  std::size_t cells() const { return std::size_t(dims[0]) * dims[1] * dims[2]; }
};

/// Which rank owns each top cell (SWIFT's cell nodeID), as a rebuild is given it.
struct Ownership {
  int rank = 0;  ///< this rank
  /// Owner of each top cell (TopGeometry numbering); empty: every top cell is this rank's.
  std::vector<std::int32_t> owner;
  /// The particles may include copies of other ranks' particles (proxies) in the foreign top
  /// cells of this rank's pair stencil (foreign_neighbours()): those cells are then split as
  /// their owner splits them. Without it every particle must lie in a top cell of this rank.
  bool proxies = false;
  /// With proxies: every foreign top cell may hold them (a module reads every cell: the
  /// gravity tree), not only the stencil's.
  bool every_cell = false;
};

class Space {
 public:
  explicit Space(SpaceSettings settings) : settings_(settings) {}

  /// Sorts the particles by cell (permuting every field) and builds the tree. In a periodic
  /// box positions are wrapped into [0, L) first; with open boundaries the grid covers the
  /// particles' bounding box. `interaction_radius` is the largest search radius now; every
  /// particle must be at tick `ti`. One rank: rebuild(particles, grid_inputs(particles,
  /// interaction_radius), {}, ti).
  void rebuild(particles::Particles& particles, double interaction_radius, std::int64_t ti = 0);
  /// The same on a grid fixed from outside: top_grid(settings(), global), each top cell owned
  /// as `ownership` says. Only this rank's top cells are split (and, with ownership.proxies,
  /// the foreign neighbours holding proxies); the others are empty leaves flagged
  /// Cell::foreign. Every particle must lie in a top cell of this rank, or with proxies in a
  /// foreign neighbour (after the periodic wrap; domain::exchange_particles puts them there),
  /// else std::logic_error.
  ///
  /// Within a top cell the particles are put in ParticleIDs order before the cell is split
  /// (each child keeps its parent's order): the order, and with it the tree and every sum
  /// over a cell's particles, is a function of the top cell's particles alone, not of where
  /// they were stored before. That makes a proxy's tree its owner's, and a run's results the
  /// same bits on any number of ranks.
  ///
  /// With `pending` (an exchange's rows left apart: domain::ExchangeOptions::pending) the
  /// particles are the rows it lists (each store's kept rows, then its arrivals): they are
  /// sorted by the fields the sort reads alone, then every field is gathered once into its
  /// cells' order; the same layout and bits as joining them first and rebuilding.
  void rebuild(particles::Particles& particles, const GridInputs& global, const Ownership& ownership,
               std::int64_t ti = 0, particles::PendingRows* pending = nullptr);

  /// The top-level grid of a set of particles: a pure function of the settings and `in`, so
  /// that ranks given the same inputs compute the same bits. Cells at least 1.3 interaction
  /// radii wide where the box allows (space.cpp's kTopCellHeadroom: room to drift before the
  /// next rebuild; at least 3 per dimension when periodic: throws NumericalError when the
  /// radius exceeds a third of the box), about particles / cell_split_size of them, at most
  /// max_top_cells per dimension; an open box's grid is a cube over [lo, hi], slightly padded.
  static TopGeometry top_grid(const SpaceSettings& settings, const GridInputs& in);
  /// This rank's own inputs: its particles' bounds (open box) and count, and `interaction_radius`;
  /// of the `rows` of the stores only when given (a rank's own particles among its proxies).
  GridInputs grid_inputs(const particles::Particles& particles, double interaction_radius,
                         const particles::RowRanges* rows = nullptr) const;

  /// How the rebuild and the measures of many leaves run their independent pieces (the
  /// engine's threads; serial by default). The results do not depend on it.
  void set_parallel(ParallelFor parallel) { parallel_ = std::move(parallel); }

  /// Measures every leaf (all particles drifted to one tick) and sets every cell's bounds.
  void update_bounds(const particles::Particles& particles);
  /// Measures one leaf after its particles moved or were kicked: its box, h_max, speed and
  /// earliest step end. Leaves are independent: drift tasks measure theirs concurrently.
  void measure_leaf(const particles::Particles& particles, CellIndex leaf);
  /// Measures only what a drift or the density loop changes: the box and h_max.
  void measure_positions(const particles::Particles& particles, CellIndex leaf);
  /// measure_positions of each of `leaves` (distinct), on the workers of set_parallel.
  void measure_positions(const particles::Particles& particles, std::span<const CellIndex> leaves);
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
  /// What needs_rebuild decides from: the largest h_max of the leaves, the largest distance
  /// particles strayed from their top cells, whether a leaf's particles strayed by more than
  /// half its width. Over the local cells only: a proxy's bounds may be a bound (its owner
  /// drifted it, this rank did not), its owner measures it.
  struct DriftMeasure {
    double h_max = 0;
    double top_drift = 0;
    bool leaf_strayed = false;
  };
  DriftMeasure drift_measure() const;
  /// needs_rebuild from measures combined over the ranks (max, max, or): the same answer on
  /// every rank, the one-rank answer. `support_factor`: search radius per h.
  bool needs_rebuild(const DriftMeasure& m, double support_factor) const;

  /// Leaf cell pairs (ci < cj or periodic images) whose particles can be within `radius_of`
  /// each other: bounding boxes closer than max(radius_of(ci), radius_of(cj)). With
  /// `symmetric`, each unordered pair appears once; otherwise both (ci,cj) and (cj,ci).
  /// Self interactions are the leaves themselves (see leaves()). With `active` (per cell
  /// index, 1 where the cell holds active particles), only pairs with an active side: the
  /// recursion skips the rest, so a step with few active cells pays for those only.
  std::vector<CellPair> leaf_pairs(const std::function<double(const Cell&)>& radius_of, bool symmetric = true,
                                   std::span<const std::uint8_t> active = {}) const;
  /// The pairs of `candidates` whose bounding boxes are within radius_of of each other, in
  /// their order. For candidates = leaf_pairs(r, true, active) made when every box and radius
  /// was at least as large as now, with r >= radius_of: leaf_pairs(radius_of, true, active)'s
  /// list (the recursion tests each leaf pair as it tests their parents, whose boxes and radii
  /// bound their children's, and its order depends on `active`, not on the radius), without
  /// walking the tree again.
  std::vector<CellPair> pairs_among(std::span<const CellPair> candidates,
                                    const std::function<double(const Cell&)>& radius_of) const;

  /// The grid of the last rebuild.
  TopGeometry top_geometry() const { return {cdim_, origin_, top_width_}; }
  /// The owner of top cell `top` (top cells are cells 0 .. top_cells().size() - 1, so a top
  /// cell's index is its cell index) and this rank; one rank: 0 and 0.
  std::int32_t owner(std::size_t top) const { return owner_[top]; }
  const std::vector<std::int32_t>& owners() const { return owner_; }
  int rank() const { return rank_; }
  /// A cell is local when its top-level cell is owned by this rank.
  bool is_local(CellIndex c) const { return !cells_[c].foreign; }
  /// The foreign top cells in the pair stencil of a local top cell (the 3^d - 1 neighbours
  /// leaf_pairs pairs, wrapped when periodic), in cell index order: the proxies this rank
  /// needs. Top cells are at least the interaction radius wide (and a rebuild comes before
  /// particles stray so far that they are not), so every foreign particle within the search
  /// radius of a local one is in one of them; gravity's near field reads the same stencil.
  /// Counts play no part: the owner of a cell derives from the owners alone the same list of
  /// cells to send, with no message. Empty on one rank.
  const std::vector<CellIndex>& foreign_neighbours() const { return foreign_neighbours_; }

  /// Cell `top` and its descendants, parents before children and children in octant order:
  /// the same list, cell for cell, on every rank that holds the top cell's particles.
  std::vector<CellIndex> subtree(CellIndex top) const;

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
  /// The tree of top cell `top` (subtree() order) as bytes: every cell whole, its particle
  /// ranges relative to the top cell's, its parent and children as positions in that order.
  /// With the top cell's particles (in store order) it is all a checkpoint over several ranks
  /// needs of the cell: restore() rebuilds the same cells on any rank.
  std::vector<std::byte> tree_of(CellIndex top) const;
  /// The space of the last rebuild restored from its top cells' trees: the grid `geometry`,
  /// owned as `ownership` says, `trees[t]` for each top cell this rank holds (its own and its
  /// proxies; empty for the others). The particles must be sorted by top cell, each top cell's
  /// in its tree's order. `rebuilds`, `rebuild_radius`: as rebuild_count() and
  /// rebuild_radius() of the space written. Throws std::runtime_error when a tree does not fit.
  void restore(const particles::Particles& particles, const TopGeometry& geometry, const Ownership& ownership,
               const std::vector<std::vector<std::byte>>& trees, long long rebuilds, double rebuild_radius);
  /// The interaction radius of the last rebuild.
  double rebuild_radius() const { return rebuild_radius_; }
  /// Minimal distance between the bounding boxes of two cells, cj shifted by `shift`.
  double box_distance(const Cell& a, const Cell& b, const std::array<double, 3>& shift) const;

 private:
  /// Per species, the rows of the particles in their cells' order (uninitialised when made:
  /// every entry is written by a pass on the workers, which also take its first-touch page
  /// faults, a serial memset's before).
  using RowOrder = std::array<UninitialisedVector<std::size_t>, particles::kSpeciesCount>;
  /// Splits cells[c] recursively, appending its descendants to `cells` (indices into it).
  void split_cell(std::vector<Cell>& cells, CellIndex c, const particles::Particles& particles, RowOrder& order) const;
  void pair_recurse(CellIndex ci, CellIndex cj, const std::array<double, 3>& shift,
                    const std::function<double(const Cell&)>& radius_of, std::span<const std::uint8_t> active,
                    std::vector<CellPair>& out) const;
  void combine_bounds(std::int64_t ti, double time_base, double h_growth, bool all_drifted);
  /// Calls f(cj, shift) for each top cell of the pair stencil of top cell (i, j, k) (itself
  /// included), as leaf_pairs iterates it.
  template <class F>
  void for_each_stencil_cell(int i, int j, int k, F&& f) const;
  /// The same top cells as linear indices i + nx (j + ny k) of the grid in cdim_ (usable
  /// before top_ is built).
  template <class F>
  void for_each_stencil_index(int i, int j, int k, F&& f) const;
  /// Both: f(linear index, shift) for each top cell of the stencil.
  template <class F>
  void for_each_stencil(int i, int j, int k, F&& f) const;
  /// Cell::foreign of every cell and foreign_neighbours() from owner_ and rank_.
  void apply_ownership();
  /// descendants_ from the cells as deserialize() reads them (throws std::logic_error if a top
  /// cell's are not one run; rebuild() and restore() set it in adopt_trees).
  void index_descendants();
  /// With the top cells in cells_[0, trees.size()): each non-empty trees[t] (top cell t at its
  /// index 0, its descendants after it, parents and children as indices into it) replaces top
  /// cell t and appends its descendants, in top cell order, renumbered: the cells one depth-
  /// first split after another numbers, and descendants_. Empties the trees.
  void adopt_trees(std::vector<std::vector<Cell>>& trees);

  SpaceSettings settings_;
  std::array<int, 3> cdim_{1, 1, 1};
  std::array<double, 3> origin_{0, 0, 0};
  std::array<double, 3> top_width_{1, 1, 1};
  std::vector<Cell> cells_;
  std::vector<CellIndex> top_;
  std::vector<CellIndex> leaves_;
  long long rebuilds_ = 0;
  double rebuild_radius_ = 0;
  int rank_ = 0;
  std::vector<std::int32_t> owner_;
  std::vector<CellIndex> foreign_neighbours_;
  ParallelFor parallel_;
  /// The descendants of top cell t are cells descendants_[t] .. descendants_[t + 1] - 1.
  std::vector<CellIndex> descendants_;
};

}  // namespace banyan::space
