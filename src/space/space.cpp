#include "space/space.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <stdexcept>
#include <type_traits>

#include "base/byte_io.h"
#include "base/error.h"

namespace banyan::space {

using particles::Field;

namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
constexpr int kMaxDepth = 52;
/// Top cells at least this many interaction radii wide (SWIFT's space_stretch is 1.1). A
/// rebuild comes when the largest radius plus twice the particles' drift no longer fits a top
/// cell (needs_rebuild): at exactly one radius a Sedov blast rebuilt every 6 steps, 39 % of
/// its run on two threads at 128³; at 1.3 the rebuilds are a fifth as many and the runs
/// faster at every size measured (tests/bench/README.md, "Top cells' headroom").
constexpr double kTopCellHeadroom = 1.3;

/// The median support radius (factor * h) of the gas particles order[first, first + count):
/// what decides whether a cell splits (split_cell). The median, not the largest: one particle
/// with a smoothing length of the order of the system (the sparse halo of a Plummer sphere or
/// a cold collapse) would otherwise keep every cell whole, the whole gas one leaf and a dozen
/// tasks a step. The pairs are found by the cells' bounding boxes and largest smoothing lengths
/// at any depth (leaf_pairs), so particles larger than their leaf only lengthen its neighbour
/// list. Measured in tests/bench/README.md ("Leaf size").
double median_radius(const particles::ParticleStore& gas, std::span<const std::size_t> order,
                     std::size_t first, std::size_t count, double factor, std::vector<double>& scratch) {
  if (factor == 0 || count == 0 || !gas.has(Field::smoothing_length)) return 0;
  const double* h = gas.data<double>(Field::smoothing_length);
  scratch.resize(count);
  for (std::size_t k = 0; k < count; ++k) scratch[k] = h[order[first + k]];
  const auto middle = scratch.begin() + std::ptrdiff_t((count - 1) / 2);
  std::nth_element(scratch.begin(), middle, scratch.end());
  return *middle * factor;
}

}  // namespace

GridInputs Space::grid_inputs(const particles::Particles& particles, double interaction_radius,
                              const particles::RowRanges* rows) const {
  GridInputs in;
  in.interaction_radius = interaction_radius;
  particles::RowRanges all;
  if (!rows) {
    for (int s = 0; s < particles::kSpeciesCount; ++s) all[s] = {{0, particles.species[s].size()}};
    rows = &all;
  }
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    for (const auto& [first, last] : (*rows)[s]) in.particles += last - first;
  if (settings_.periodic) return in;
  using Range = std::pair<double, double>;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = particles.species[s];
    const auto work = particles::row_pieces((*rows)[s], 16384);
    for (int d = 0; d < settings_.dimension; ++d) {
      const double* x = store.empty() ? nullptr : store.data<double>(Field::coordinates, d);
      const Range r = parallel_.reduce(
          work.pieces.size(), work.grain, Range{in.lo[d], in.hi[d]},
          [&](std::size_t first, std::size_t last) {
            Range p{kInf, -kInf};
            for (std::size_t k = first; k < last; ++k)
              for (std::size_t i = work.pieces[k].first; i < work.pieces[k].second; ++i)
                p = {std::min(p.first, x[i]), std::max(p.second, x[i])};
            return p;
          },
          [](Range a, Range b) { return Range{std::min(a.first, b.first), std::max(a.second, b.second)}; });
      in.lo[d] = r.first;
      in.hi[d] = r.second;
    }
  }
  return in;
}

TopGeometry Space::top_grid(const SpaceSettings& settings, const GridInputs& in) {
  const int dim = settings.dimension;
  const double interaction_radius = in.interaction_radius;
  TopGeometry g;
  // The domain: the periodic box, or the particles' bounding box.
  std::array<double, 3> extent{1, 1, 1};
  if (settings.periodic) {
    for (int d = 0; d < dim; ++d) extent[d] = settings.box[d];
  } else {
    for (int d = 0; d < dim; ++d) {
      // Pad so that no particle sits on the upper face, and keep a non-zero extent for
      // degenerate sets (one particle, all particles on a plane).
      double w = in.hi[d] - in.lo[d];
      const double pad = std::max({w * 1e-6, std::fabs(in.hi[d]) * 1e-12, 1e-300});
      if (!(w > 0)) w = std::max({interaction_radius, std::fabs(in.lo[d]) * 1e-9, 1e-300});
      g.origin[d] = in.lo[d] - pad;
      extent[d] = w + 2 * pad;
    }
    // A cubic domain keeps cells cubic.
    double w = 0;
    for (int d = 0; d < dim; ++d) w = std::max(w, extent[d]);
    for (int d = 0; d < dim; ++d) extent[d] = w;
  }

  // The grid: cells at least kTopCellHeadroom interaction radii wide, about as many as the
  // particle count needs.
  const double target = std::pow(double(in.particles) / std::max(1, settings.cell_split_size), 1.0 / dim);
  for (int d = 0; d < dim; ++d) {
    int n = std::clamp(static_cast<int>(std::ceil(target)), 1, settings.max_top_cells);
    if (interaction_radius > 0)
      n = std::min(n, std::max(1, static_cast<int>(std::floor(extent[d] / (kTopCellHeadroom * interaction_radius)))));
    if (settings.periodic) {
      if (interaction_radius > extent[d] / 3)
        throw NumericalError("interaction radius " + std::to_string(interaction_radius) +
                             " exceeds a third of the periodic box side " + std::to_string(extent[d]) +
                             " (smoothing lengths too large for the box: lower SPH:h_max or add particles)");
      n = std::max(n, 3);
    }
    g.dims[d] = n;
    g.width[d] = extent[d] / n;
  }
  return g;
}

void Space::rebuild(particles::Particles& particles, double interaction_radius, std::int64_t ti) {
  rebuild(particles, grid_inputs(particles, interaction_radius), Ownership{}, ti);
}

void Space::rebuild(particles::Particles& particles, const GridInputs& global, const Ownership& ownership,
                    std::int64_t ti, particles::PendingRows* pending) {
  const int dim = settings_.dimension;
  ++rebuilds_;
  rebuild_radius_ = global.interaction_radius;

  // 1. In a periodic box, positions wrapped into [0, L).
  // Blocks of rows for the passes over particles (large enough that a piece's start-up is noise).
  constexpr std::size_t kRows = 8192;
  std::vector<particles::ParticleStore*> stores;
  for (auto& store : particles.species) stores.push_back(&store);
  if (pending)
    for (auto& store : pending->arrivals.species) stores.push_back(&store);
  if (settings_.periodic)
    for (auto* store_ptr : stores)
      for (int d = 0; d < dim; ++d) {
        auto& store = *store_ptr;
        const double L = settings_.box[d];
        double* x = store.data<double>(Field::coordinates, d);
        parallel_.blocks(store.size(), kRows, [&](std::size_t first, std::size_t last, int) {
          for (std::size_t i = first; i < last; ++i) {
            if (x[i] >= 0 && x[i] < L) continue;
            double y = x[i] - L * std::floor(x[i] / L);
            x[i] = y >= L ? 0 : y;
          }
        });
      }

  // 2. The top-level grid and its owners.
  const TopGeometry grid = top_grid(settings_, global);
  const std::size_t ntop = grid.cells();
  if (!ownership.owner.empty() && ownership.owner.size() != ntop)
    throw std::invalid_argument("Space::rebuild: " + std::to_string(ownership.owner.size()) + " owners for " +
                                std::to_string(ntop) + " top cells");
  std::vector<std::int32_t> owner = ownership.owner;
  if (owner.empty()) owner.assign(ntop, ownership.rank);

  // Foreign top cells that may hold proxies: those in the pair stencil of a local one (or all).
  std::vector<std::uint8_t> proxy_cell;
  if (ownership.proxies) {
    cdim_ = grid.dims;
    proxy_cell.assign(ntop, ownership.every_cell ? 1 : 0);
    for (int k = 0; k < cdim_[2]; ++k)
      for (int j = 0; j < cdim_[1]; ++j)
        for (int i = 0; i < cdim_[0]; ++i) {
          if (owner[i + std::size_t(cdim_[0]) * (j + std::size_t(cdim_[1]) * k)] != ownership.rank) continue;
          // top_ is not built yet: the stencil's indices are the top cells' own numbers.
          for_each_stencil_index(i, j, k, [&](std::size_t c) {
            if (owner[c] != ownership.rank) proxy_cell[c] = 1;
          });
        }
  }

  // With rows left apart, what the sort reads of them, joined (the other fields move once, at 5).
  particles::Particles joined;
  if (pending)
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      constexpr Field sorted_by[] = {Field::coordinates, Field::particle_ids, Field::smoothing_length};
      joined.species[s] =
          particles.species[s].joined(sorted_by, pending->kept[std::size_t(s)], pending->arrivals.species[s]);
    }
  const particles::Particles& layout = pending ? joined : particles;

  // 3. Counting sort of each species by top-level cell.
  std::size_t misplaced = 0, first_misplaced = ntop;
  RowOrder order;
  std::array<std::vector<std::size_t>, particles::kSpeciesCount> starts;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = layout.species[s];
    const std::size_t n = store.size();
    UninitialisedVector<std::uint32_t> key(n);  // every entry written below, on the workers
    parallel_.blocks(n, kRows, [&](std::size_t first, std::size_t last, int) {
      for (std::size_t i = first; i < last; ++i) {
        std::size_t k = 0, stride = 1;
        for (int d = 0; d < 3; ++d) {
          int c = 0;
          if (d < dim) {
            const double x = store.data<double>(Field::coordinates, d)[i];
            c = std::clamp(static_cast<int>(std::floor((x - grid.origin[d]) / grid.width[d])), 0,
                           grid.dims[d] - 1);
          }
          k += stride * c;
          stride *= grid.dims[d];
        }
        key[i] = static_cast<std::uint32_t>(k);
      }
    });
    // Counting sort in blocks of particles: each block counts its keys, the counts give each
    // block's place in each top cell (blocks in particle order: stable, as one pass is), then
    // each block scatters its own. Few blocks (a couple per worker): a block's counts are ntop.
    const std::size_t most = std::size_t(std::max(parallel_.workers, 1)) * 2;
    const std::size_t rows = std::max<std::size_t>(65536, (n + most - 1) / most);
    const std::size_t nblocks = n ? (n + rows - 1) / rows : 0;
    std::vector<std::vector<std::uint32_t>> count(nblocks);
    std::vector<std::size_t> block_misplaced(nblocks, 0), block_first(nblocks, ntop);
    parallel_(nblocks, [&](std::size_t b, int) {
      auto& cnt = count[b];
      cnt.assign(ntop, 0);
      for (std::size_t i = b * rows; i < std::min(n, (b + 1) * rows); ++i) {
        const std::size_t k = key[i];
        ++cnt[k];
        if (owner[k] != ownership.rank && !(ownership.proxies && proxy_cell[k])) {
          ++block_misplaced[b];
          block_first[b] = std::min(block_first[b], k);
        }
      }
    });
    for (std::size_t b = 0; b < nblocks; ++b) {
      misplaced += block_misplaced[b];
      first_misplaced = std::min(first_misplaced, block_first[b]);
    }
    // count[b][c] becomes where block b's particles of cell c start.
    starts[s].assign(ntop + 1, 0);
    for (std::size_t c = 0; c < ntop; ++c) {
      std::size_t at = starts[s][c];
      for (std::size_t b = 0; b < nblocks; ++b) {
        const std::size_t m = count[b][c];
        count[b][c] = std::uint32_t(at - starts[s][c]);
        at += m;
      }
      starts[s][c + 1] = at;
    }
    order[s].resize(n);
    parallel_(nblocks, [&](std::size_t b, int) {
      auto& at = count[b];
      for (std::size_t i = b * rows; i < std::min(n, (b + 1) * rows); ++i) {
        const std::size_t k = key[i];
        order[s][starts[s][k] + at[k]++] = i;
      }
    });
    // ParticleIDs order inside each top cell (see rebuild's comment in space.h).
    if (n && store.has(Field::particle_ids)) {
      const auto* id = store.data<std::uint64_t>(Field::particle_ids);
      auto& ord = order[s];
      const auto& start = starts[s];
      parallel_.blocks(ntop, 16, [&](std::size_t first, std::size_t last, int) {
        for (std::size_t c = first; c < last; ++c)
          std::sort(ord.begin() + std::ptrdiff_t(start[c]), ord.begin() + std::ptrdiff_t(start[c + 1]),
                    [id](std::size_t a, std::size_t b) { return id[a] < id[b]; });
      });
    }
  }
  if (misplaced)
    throw std::logic_error(
        "Space::rebuild on rank " + std::to_string(ownership.rank) + ": " + std::to_string(misplaced) +
        " particles lie in top cells of other ranks (first: top cell " + std::to_string(first_misplaced) +
        " of rank " + std::to_string(owner[first_misplaced]) + "); exchange them first");
  cdim_ = grid.dims;
  origin_ = grid.origin;
  top_width_ = grid.width;
  rank_ = ownership.rank;
  owner_ = std::move(owner);

  // 4. Top-level cells, then the tree.
  cells_.clear();
  top_.clear();
  leaves_.clear();
  cells_.reserve(ntop * 2);
  for (int k = 0; k < cdim_[2]; ++k)
    for (int j = 0; j < cdim_[1]; ++j)
      for (int i = 0; i < cdim_[0]; ++i) {
        Cell c;
        const int ijk[3] = {i, j, k};
        for (int d = 0; d < 3; ++d) {
          c.loc[d] = d < dim ? origin_[d] + ijk[d] * top_width_[d] : 0;
          c.width[d] = d < dim ? top_width_[d] : 0;
        }
        const std::size_t lin = std::size_t(i) + cdim_[0] * (std::size_t(j) + cdim_[1] * std::size_t(k));
        for (int s = 0; s < particles::kSpeciesCount; ++s) {
          c.first[s] = starts[s][lin];
          c.count[s] = starts[s][lin + 1] - starts[s][lin];
        }
        c.foreign = owner_[lin] != rank_;
        top_.push_back(static_cast<CellIndex>(cells_.size()));
        cells_.push_back(c);
      }
  // Local top cells are split, and foreign ones holding proxies; the others stay empty leaves.
  // Each top cell's tree is built on its own (its particles' ranges of `order` are its own),
  // then the trees are appended in top cell order: the cells numbered as one depth-first
  // split after another would number them.
  std::vector<std::vector<Cell>> trees(ntop);
  parallel_.blocks(ntop, 4, [&](std::size_t first, std::size_t last, int) {
    for (std::size_t t = first; t < last; ++t) {
      if (cells_[t].foreign && !cells_[t].size()) continue;
      // (A top cell that split_cell leaves whole needs no tree of its own.)
      if (cells_[t].size() <= std::size_t(settings_.cell_split_size)) continue;
      trees[t].push_back(cells_[t]);
      split_cell(trees[t], 0, layout, order);
    }
  });
  adopt_trees(trees);

  // 5. Particles sorted by cell: every cell's particles are contiguous.
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    if (pending)
      particles.species[s].gather_from(pending->kept[std::size_t(s)], pending->arrivals.species[s], order[s], parallel_);
    else
      particles.species[s].permute(order[s], parallel_);
  if (pending) *pending = {};
  for (std::size_t c = 0; c < cells_.size(); ++c)
    if (cells_[c].is_leaf()) leaves_.push_back(static_cast<CellIndex>(c));
  apply_ownership();
  set_drifted(ti);
  update_bounds(particles);
}

void Space::split_cell(std::vector<Cell>& cells, CellIndex ci, const particles::Particles& particles,
                       RowOrder& order) const {
  const int dim = settings_.dimension;
  const Cell c = cells[ci];
  if (c.size() <= std::size_t(settings_.cell_split_size)) return;
  // Children at least twice as wide as the typical particle's reach (median_radius).
  thread_local std::vector<double> scratch;
  const double radius =
      median_radius(particles.gas(), order[0], c.first[0], c.count[0], settings_.kernel_support_factor, scratch);
  double half = kInf;
  for (int d = 0; d < dim; ++d) half = std::min(half, c.width[d] / 2);
  if (half < 2 * radius || c.depth >= kMaxDepth || half <= 0) return;

  const int nchild = 1 << dim;
  std::array<CellIndex, kMaxChildren> kids{};
  kids.fill(kNoCell);
  std::array<std::array<std::size_t, kMaxChildren + 1>, particles::kSpeciesCount> bounds{};
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = particles.species[s];
    auto& ord = order[s];
    const std::size_t first = c.first[s], count = c.count[s];
    std::vector<std::uint8_t> octant(count);
    std::array<std::size_t, kMaxChildren + 1> start{};
    for (std::size_t k = 0; k < count; ++k) {
      int o = 0;
      for (int d = 0; d < dim; ++d)
        if (store.data<double>(Field::coordinates, d)[ord[first + k]] >= c.loc[d] + c.width[d] / 2)
          o |= 1 << d;
      octant[k] = static_cast<std::uint8_t>(o);
      ++start[o + 1];
    }
    for (int o = 0; o < nchild; ++o) start[o + 1] += start[o];
    bounds[s] = start;
    std::vector<std::size_t> sorted(count);
    auto pos = start;
    for (std::size_t k = 0; k < count; ++k) sorted[pos[octant[k]]++] = ord[first + k];
    std::copy(sorted.begin(), sorted.end(), ord.begin() + static_cast<std::ptrdiff_t>(first));
  }
  cells[ci].split = true;
  for (int o = 0; o < nchild; ++o) {
    Cell child;
    for (int d = 0; d < 3; ++d) {
      child.width[d] = d < dim ? c.width[d] / 2 : 0;
      child.loc[d] = d < dim ? c.loc[d] + ((o >> d) & 1) * child.width[d] : 0;
    }
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      child.first[s] = c.first[s] + bounds[s][o];
      child.count[s] = bounds[s][o + 1] - bounds[s][o];
    }
    child.parent = ci;
    child.depth = static_cast<std::int16_t>(c.depth + 1);
    kids[o] = static_cast<CellIndex>(cells.size());
    cells.push_back(child);
  }
  cells[ci].children = kids;
  for (int o = 0; o < nchild; ++o) split_cell(cells, kids[o], particles, order);
}

void Space::measure_leaf(const particles::Particles& particles, CellIndex leaf) {
  measure_positions(particles, leaf);
  Cell& c = cells_[leaf];
  c.ti_end_min = std::numeric_limits<std::int64_t>::max();
  double v2_max = 0;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = particles.species[s];
    if (c.count[s] == 0) continue;
    const std::size_t first = c.first[s], last = first + c.count[s];
    if (store.has(Field::velocities)) {
      const double* vx = store.data<double>(Field::velocities, 0);
      const double* vy = store.data<double>(Field::velocities, 1);
      const double* vz = store.data<double>(Field::velocities, 2);
      for (std::size_t i = first; i < last; ++i)
        v2_max = std::max(v2_max, vx[i] * vx[i] + vy[i] * vy[i] + vz[i] * vz[i]);
    }
    if (store.has(Field::ti_end)) {
      const auto* end = store.data<std::int64_t>(Field::ti_end);
      for (std::size_t i = first; i < last; ++i) c.ti_end_min = std::min(c.ti_end_min, end[i]);
    }
  }
  // sqrt rounds to nearest: a hair more keeps the bound a bound.
  c.v_max = std::sqrt(v2_max) * (1 + 4 * std::numeric_limits<double>::epsilon());
}

void Space::measure_positions(const particles::Particles& particles, CellIndex leaf) {
  const int dim = settings_.dimension;
  Cell& c = cells_[leaf];
  c.drifted_lo = {kInf, kInf, kInf};
  c.drifted_hi = {-kInf, -kInf, -kInf};
  c.drifted_h_max = 0;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = particles.species[s];
    if (c.count[s] == 0) continue;
    const std::size_t first = c.first[s], last = first + c.count[s];
    for (int d = 0; d < dim; ++d) {
      const double* x = store.data<double>(Field::coordinates, d);
      double lo = kInf, hi = -kInf;
      for (std::size_t i = first; i < last; ++i) {
        lo = std::min(lo, x[i]);
        hi = std::max(hi, x[i]);
      }
      c.drifted_lo[d] = std::min(c.drifted_lo[d], lo);
      c.drifted_hi[d] = std::max(c.drifted_hi[d], hi);
    }
    if (s == 0 && store.has(Field::smoothing_length)) {
      const double* h = store.data<double>(Field::smoothing_length);
      for (std::size_t i = first; i < last; ++i) c.drifted_h_max = std::max(c.drifted_h_max, h[i]);
    }
  }
}

void Space::measure_positions(const particles::Particles& particles, std::span<const CellIndex> leaves) {
  parallel_.blocks(leaves.size(), 64, [&](std::size_t first, std::size_t last, int) {
    for (std::size_t k = first; k < last; ++k) measure_positions(particles, leaves[k]);
  });
}

void Space::update_bounds(const particles::Particles& particles) {
  parallel_.blocks(leaves_.size(), 64, [&](std::size_t first, std::size_t last, int) {
    for (std::size_t k = first; k < last; ++k) measure_leaf(particles, leaves_[k]);
  });
  combine_bounds(0, 0, 1, true);
}

void Space::bounds_at(std::int64_t ti, double time_base, double h_growth) {
  combine_bounds(ti, time_base, h_growth, false);
}

void Space::set_drifted(std::int64_t ti) {
  for (CellIndex l : leaves_) cells_[l].ti_drift = ti;
}

void Space::adopt_trees(std::vector<std::vector<Cell>>& trees) {
  const std::size_t ntop = trees.size();
  std::vector<std::size_t> base(ntop + 1, ntop);  // where the descendants of top cell t start
  for (std::size_t t = 0; t < ntop; ++t) base[t + 1] = base[t] + (trees[t].empty() ? 0 : trees[t].size() - 1);
  cells_.resize(base[ntop]);
  descendants_.assign(base.begin(), base.end());
  parallel_.blocks(ntop, 4, [&](std::size_t first, std::size_t last, int) {
    for (std::size_t t = first; t < last; ++t) {
      auto& tree = trees[t];
      // Index k of the tree is cell t for k = 0, else cell base[t] + k - 1.
      auto global = [&](CellIndex k) { return k == 0 ? CellIndex(t) : CellIndex(base[t] + std::size_t(k) - 1); };
      for (std::size_t k = 0; k < tree.size(); ++k) {
        Cell& c = tree[k];
        if (k > 0) c.parent = global(c.parent);
        for (auto& child : c.children)
          if (child != kNoCell) child = global(child);
        cells_[std::size_t(global(CellIndex(k)))] = c;
      }
      std::vector<Cell>().swap(tree);
    }
  });
}

void Space::index_descendants() {
  // Every layout this class builds puts the top cells first, then each top cell's descendants
  // as one run of cells in top cell order; a cell's top cell follows its parent's.
  const std::size_t ntop = top_.size();
  descendants_.assign(ntop + 1, CellIndex(ntop));
  std::vector<CellIndex> top_of(cells_.size());
  std::size_t t_last = 0;
  for (std::size_t c = 0; c < cells_.size(); ++c) {
    const CellIndex p = cells_[c].parent;
    top_of[c] = p == kNoCell ? CellIndex(c) : top_of[std::size_t(p)];
    if (c < ntop) continue;
    const std::size_t t = std::size_t(top_of[c]);
    if (t < t_last || p == kNoCell) throw std::logic_error("Space: the cells of a top cell are not one run");
    for (; t_last < t; ++t_last) descendants_[t_last + 1] = CellIndex(c);
  }
  for (; t_last < ntop; ++t_last) descendants_[t_last + 1] = CellIndex(cells_.size());
}

void Space::combine_bounds(std::int64_t ti, double time_base, double h_growth, bool all_drifted) {
  const int dim = settings_.dimension;
  auto combine = [&](Cell& c) {
    c.bbox_lo = {kInf, kInf, kInf};
    c.bbox_hi = {-kInf, -kInf, -kInf};
    c.h_max = 0;
    if (c.is_leaf()) {
      const bool drifted = all_drifted || c.ti_drift == ti;
      // Positions move at v_half between kicks: |x(ti) - x(ti_drift)| <= v_max (ti - ti_drift).
      const double margin = drifted ? 0 : c.v_max * double(ti - c.ti_drift) * time_base * (1 + 1e-12);
      for (int d = 0; d < dim; ++d) {
        c.bbox_lo[d] = c.drifted_lo[d] - margin;
        c.bbox_hi[d] = c.drifted_hi[d] + margin;
      }
      c.h_max = drifted ? c.drifted_h_max : c.drifted_h_max * h_growth;
    } else {
      for (CellIndex k : c.children) {
        if (k == kNoCell) continue;
        const Cell& child = cells_[k];
        for (int d = 0; d < dim; ++d) {
          c.bbox_lo[d] = std::min(c.bbox_lo[d], child.bbox_lo[d]);
          c.bbox_hi[d] = std::max(c.bbox_hi[d], child.bbox_hi[d]);
        }
        c.h_max = std::max(c.h_max, child.h_max);
      }
    }
    for (int d = dim; d < 3; ++d) c.bbox_lo[d] = c.bbox_hi[d] = 0;
    c.dx_max = 0;
    if (c.size() > 0)
      for (int d = 0; d < dim; ++d)
        c.dx_max = std::max({c.dx_max, c.loc[d] - c.bbox_lo[d], c.bbox_hi[d] - (c.loc[d] + c.width[d])});
  };
  // Each top cell's tree on its own: children are created after their parents, so a reverse
  // sweep of its descendants is bottom-up, and the top cell comes last.
  parallel_.blocks(top_.size(), 16, [&](std::size_t first, std::size_t last, int) {
    for (std::size_t t = first; t < last; ++t) {
      for (std::size_t c = std::size_t(descendants_[t + 1]); c-- > std::size_t(descendants_[t]);) combine(cells_[c]);
      combine(cells_[t]);
    }
  });
}

bool Space::needs_rebuild(double interaction_radius) const {
  if (cells_.empty()) return true;
  DriftMeasure m = drift_measure();
  m.h_max = interaction_radius;
  return needs_rebuild(m, 1.0);
}

Space::DriftMeasure Space::drift_measure() const {
  DriftMeasure m;
  for (CellIndex t : top_)
    if (!cells_[t].foreign) m.top_drift = std::max(m.top_drift, cells_[t].dx_max);
  const DriftMeasure leaves = parallel_.reduce(
      leaves_.size(), 256, DriftMeasure{},
      [&](std::size_t first, std::size_t last) {
        DriftMeasure p;
        for (std::size_t k = first; k < last; ++k) {
          const Cell& c = cells_[leaves_[k]];
          if (c.foreign) continue;
          p.h_max = std::max(p.h_max, c.h_max);
          // Efficiency: a leaf whose particles strayed by more than half its width.
          if (c.size() && c.dx_max > 0.5 * c.width[0]) p.leaf_strayed = true;
        }
        return p;
      },
      [](DriftMeasure a, const DriftMeasure& b) {
        a.h_max = std::max(a.h_max, b.h_max);
        a.leaf_strayed = a.leaf_strayed || b.leaf_strayed;
        return a;
      });
  m.h_max = leaves.h_max;
  m.leaf_strayed = leaves.leaf_strayed;
  return m;
}

bool Space::needs_rebuild(const DriftMeasure& m, double support_factor) const {
  if (cells_.empty()) return true;
  double top_min = kInf;
  for (int d = 0; d < settings_.dimension; ++d) top_min = std::min(top_min, top_width_[d]);
  // Neighbour search goes over adjacent top-level cells only: they must still cover the
  // largest search radius plus how far particles strayed from their cells.
  return m.h_max * support_factor + 2 * m.top_drift > top_min || m.leaf_strayed;
}

void Space::apply_ownership() {
  // Children come after their parents: a forward sweep gives every cell its top cell's flag.
  for (std::size_t c = 0; c < cells_.size(); ++c) {
    Cell& cell = cells_[c];
    cell.foreign = cell.parent == kNoCell ? owner_[c] != rank_ : cells_[cell.parent].foreign;
  }
  foreign_neighbours_.clear();
  if (std::all_of(owner_.begin(), owner_.end(), [&](std::int32_t o) { return o == rank_; })) return;
  std::vector<std::uint8_t> needed(top_.size(), 0);
  for (int k = 0; k < cdim_[2]; ++k)
    for (int j = 0; j < cdim_[1]; ++j)
      for (int i = 0; i < cdim_[0]; ++i) {
        if (cells_[top_[i + cdim_[0] * (j + cdim_[1] * k)]].foreign) continue;
        for_each_stencil_cell(i, j, k, [&](CellIndex cj, const std::array<double, 3>&) {
          if (cells_[cj].foreign) needed[cj] = 1;
        });
      }
  for (std::size_t t = 0; t < needed.size(); ++t)
    if (needed[t]) foreign_neighbours_.push_back(top_[t]);
}

std::vector<CellIndex> Space::subtree(CellIndex top) const {
  std::vector<CellIndex> out{top};
  for (std::size_t k = 0; k < out.size(); ++k)
    for (CellIndex c : cells_[out[k]].children)
      if (c != kNoCell) out.push_back(c);
  return out;
}

template <class F>
void Space::for_each_stencil_index(int i, int j, int k, F&& f) const {
  for_each_stencil(i, j, k, [&](std::size_t index, const std::array<double, 3>&) { f(index); });
}

template <class F>
void Space::for_each_stencil_cell(int i, int j, int k, F&& f) const {
  for_each_stencil(i, j, k, [&](std::size_t index, const std::array<double, 3>& shift) { f(top_[index], shift); });
}

template <class F>
void Space::for_each_stencil(int i, int j, int k, F&& f) const {
  const int dim = settings_.dimension;
  const int rx = dim > 0 ? 1 : 0, ry = dim > 1 ? 1 : 0, rz = dim > 2 ? 1 : 0;
  for (int dk = -rz; dk <= rz; ++dk)
    for (int dj = -ry; dj <= ry; ++dj)
      for (int di = -rx; di <= rx; ++di) {
        int n[3] = {i + di, j + dj, k + dk};
        std::array<double, 3> shift{0, 0, 0};
        bool outside = false;
        for (int d = 0; d < 3; ++d) {
          if (n[d] >= 0 && n[d] < cdim_[d]) continue;
          if (!settings_.periodic) {
            outside = true;
            break;
          }
          const int wrap = n[d] < 0 ? 1 : -1;
          n[d] += wrap * cdim_[d];
          shift[d] = -wrap * settings_.box[d];
        }
        if (outside) continue;
        f(std::size_t(n[0]) + std::size_t(cdim_[0]) * (std::size_t(n[1]) + std::size_t(cdim_[1]) * std::size_t(n[2])),
          shift);
      }
}

double Space::box_distance(const Cell& a, const Cell& b, const std::array<double, 3>& shift) const {
  double r2 = 0;
  for (int d = 0; d < settings_.dimension; ++d) {
    const double gap =
        std::max({0.0, b.bbox_lo[d] + shift[d] - a.bbox_hi[d], a.bbox_lo[d] - (b.bbox_hi[d] + shift[d])});
    r2 += gap * gap;
  }
  return std::sqrt(r2);
}

void Space::pair_recurse(CellIndex ci, CellIndex cj, const std::array<double, 3>& shift,
                         const std::function<double(const Cell&)>& radius_of,
                         std::span<const std::uint8_t> active, std::vector<CellPair>& out) const {
  const Cell& a = cells_[ci];
  const Cell& b = cells_[cj];
  if (a.size() == 0 || b.size() == 0) return;
  if (!active.empty() && !active[ci] && !active[cj]) return;
  if (box_distance(a, b, shift) > std::max(radius_of(a), radius_of(b))) return;
  if (a.is_leaf() && b.is_leaf()) {
    out.push_back({ci, cj, shift});
    return;
  }
  const bool split_a = !a.is_leaf() && (b.is_leaf() || a.width[0] >= b.width[0]);
  const Cell& s = split_a ? a : b;
  for (CellIndex k : s.children) {
    if (k == kNoCell) continue;
    if (split_a)
      pair_recurse(k, cj, shift, radius_of, active, out);
    else
      pair_recurse(ci, k, shift, radius_of, active, out);
  }
}

std::vector<CellPair> Space::leaf_pairs(const std::function<double(const Cell&)>& radius_of, bool symmetric,
                                        std::span<const std::uint8_t> active) const {
  // Pairs inside one top-level cell: children of every split cell against each other.
  std::function<void(CellIndex, std::vector<CellPair>&)> self_recurse = [&](CellIndex c, std::vector<CellPair>& out) {
    const Cell& cell = cells_[c];
    if (cell.is_leaf() || (!active.empty() && !active[c])) return;
    for (int i = 0; i < kMaxChildren; ++i) {
      if (cell.children[i] == kNoCell) continue;
      self_recurse(cell.children[i], out);
      for (int j = i + 1; j < kMaxChildren; ++j)
        if (cell.children[j] != kNoCell)
          pair_recurse(cell.children[i], cell.children[j], {0, 0, 0}, radius_of, active, out);
    }
  };
  // Pairs of adjacent top-level cells, each unordered pair once (with its periodic shift),
  // but none between two foreign cells.
  auto stencil_pairs = [&](std::size_t t, std::vector<CellPair>& out) {
    const int i = int(t % std::size_t(cdim_[0])), j = int(t / std::size_t(cdim_[0]) % std::size_t(cdim_[1])),
              k = int(t / (std::size_t(cdim_[0]) * std::size_t(cdim_[1])));
    const CellIndex ci = top_[t];
    if (!active.empty() && !active[ci]) return;  // its pairs with active cells: theirs
    const bool ci_foreign = cells_[ci].foreign;
    for_each_stencil_cell(i, j, k, [&](CellIndex cj, const std::array<double, 3>& shift) {
      if (ci_foreign && cells_[cj].foreign) return;
      // Each unordered pair once, as (lower, higher) with the shift of the higher;
      // cj == ci is the self case. From an active ci, a lower cj that is not active
      // (it skips its own loop) is emitted here, with the shift it would have given.
      if (cj > ci) {
        pair_recurse(ci, cj, shift, radius_of, active, out);
      } else if (cj < ci && !active.empty() && !active[cj]) {
        pair_recurse(cj, ci, {-shift[0], -shift[1], -shift[2]}, radius_of, active, out);
      }
    });
  };
  // Blocks of top cells on the workers, each its own list; joined in order (every self pair
  // of the top cells in order, then their stencil pairs), as one serial sweep lists them.
  // Foreign top cells: their own pairs are their owner's.
  const std::size_t ntop = top_.size();
  const auto split = parallel_.split(ntop, 8);
  std::vector<std::vector<CellPair>> self(split.count), across(split.count);
  parallel_(split.count, [&](std::size_t b, int) {
    for (std::size_t t = split.first(b); t < split.last(b, ntop); ++t) {
      if (!cells_[top_[t]].foreign) self_recurse(top_[t], self[b]);
      stencil_pairs(t, across[b]);
    }
  });
  std::size_t total = 0;
  for (std::size_t b = 0; b < split.count; ++b) total += self[b].size() + across[b].size();
  std::vector<CellPair> out;
  out.reserve(symmetric ? total : 2 * total);
  for (const auto& list : self) out.insert(out.end(), list.begin(), list.end());
  for (const auto& list : across) out.insert(out.end(), list.begin(), list.end());
  if (!symmetric) {
    const std::size_t n = out.size();
    for (std::size_t p = 0; p < n; ++p)
      out.push_back({out[p].cj, out[p].ci, {-out[p].shift[0], -out[p].shift[1], -out[p].shift[2]}});
  }
  return out;
}

std::vector<CellPair> Space::pairs_among(std::span<const CellPair> candidates,
                                         const std::function<double(const Cell&)>& radius_of) const {
  // Blocks of candidates on the workers, each its own list; joined in order.
  const auto split = parallel_.split(candidates.size(), 1024);
  std::vector<std::vector<CellPair>> kept(split.count);
  parallel_(split.count, [&](std::size_t b, int) {
    for (std::size_t k = split.first(b); k < split.last(b, candidates.size()); ++k) {
      const CellPair& p = candidates[k];
      const Cell& a = cells_[p.ci];
      const Cell& c = cells_[p.cj];
      if (a.size() == 0 || c.size() == 0) continue;
      if (box_distance(a, c, p.shift) > std::max(radius_of(a), radius_of(c))) continue;
      kept[b].push_back(p);
    }
  });
  std::vector<CellPair> out;
  std::size_t total = 0;
  for (const auto& list : kept) total += list.size();
  out.reserve(total);
  for (const auto& list : kept) out.insert(out.end(), list.begin(), list.end());
  return out;
}

}  // namespace banyan::space
