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

/// Largest search radius of the gas particles in `order[first, first+count)`.
double max_radius(const particles::ParticleStore& gas, const std::vector<std::size_t>& order,
                  std::size_t first, std::size_t count, double factor) {
  if (factor == 0 || !gas.has(Field::smoothing_length)) return 0;
  const double* h = gas.data<double>(Field::smoothing_length);
  double r = 0;
  for (std::size_t k = first; k < first + count; ++k) r = std::max(r, h[order[k]]);
  return r * factor;
}

}  // namespace

GridInputs Space::grid_inputs(const particles::Particles& particles, double interaction_radius) const {
  GridInputs in;
  in.particles = particles.total();
  in.interaction_radius = interaction_radius;
  if (!settings_.periodic)
    for (const auto& store : particles.species)
      for (int d = 0; d < settings_.dimension; ++d) {
        const double* x = store.data<double>(Field::coordinates, d);
        for (std::size_t i = 0; i < store.size(); ++i) {
          in.lo[d] = std::min(in.lo[d], x[i]);
          in.hi[d] = std::max(in.hi[d], x[i]);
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

  // The grid: cells at least one interaction radius wide, about as many as the
  // particle count needs.
  const double target = std::pow(double(in.particles) / std::max(1, settings.cell_split_size), 1.0 / dim);
  for (int d = 0; d < dim; ++d) {
    int n = std::clamp(static_cast<int>(std::ceil(target)), 1, settings.max_top_cells);
    if (interaction_radius > 0)
      n = std::min(n, std::max(1, static_cast<int>(std::floor(extent[d] / interaction_radius))));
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
                    std::int64_t ti) {
  const int dim = settings_.dimension;
  ++rebuilds_;
  rebuild_radius_ = global.interaction_radius;

  // 1. In a periodic box, positions wrapped into [0, L).
  if (settings_.periodic)
    for (auto& store : particles.species)
      for (int d = 0; d < dim; ++d) {
        const double L = settings_.box[d];
        double* x = store.data<double>(Field::coordinates, d);
        for (std::size_t i = 0; i < store.size(); ++i) {
          if (x[i] >= 0 && x[i] < L) continue;
          double y = x[i] - L * std::floor(x[i] / L);
          x[i] = y >= L ? 0 : y;
        }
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

  // 3. Counting sort of each species by top-level cell.
  std::size_t misplaced = 0, first_misplaced = ntop;
  std::array<std::vector<std::size_t>, particles::kSpeciesCount> order;
  std::array<std::vector<std::size_t>, particles::kSpeciesCount> starts;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const auto& store = particles.species[s];
    const std::size_t n = store.size();
    std::vector<std::uint32_t> key(n);
    for (std::size_t i = 0; i < n; ++i) {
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
      if (owner[k] != ownership.rank && !(ownership.proxies && proxy_cell[k])) {
        ++misplaced;
        first_misplaced = std::min(first_misplaced, k);
      }
    }
    starts[s].assign(ntop + 1, 0);
    for (std::size_t i = 0; i < n; ++i) ++starts[s][key[i] + 1];
    for (std::size_t c = 0; c < ntop; ++c) starts[s][c + 1] += starts[s][c];
    order[s].resize(n);
    auto pos = starts[s];
    for (std::size_t i = 0; i < n; ++i) order[s][pos[key[i]]++] = i;
    // ParticleIDs order inside each top cell (see rebuild's comment in space.h).
    if (n && store.has(Field::particle_ids)) {
      const auto* id = store.data<std::uint64_t>(Field::particle_ids);
      for (std::size_t c = 0; c < ntop; ++c)
        std::sort(order[s].begin() + std::ptrdiff_t(starts[s][c]), order[s].begin() + std::ptrdiff_t(starts[s][c + 1]),
                  [id](std::size_t a, std::size_t b) { return id[a] < id[b]; });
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
  for (CellIndex t : top_)
    if (!cells_[t].foreign || cells_[t].size()) split_cell(t, particles, order);

  // 5. Particles sorted by cell: every cell's particles are contiguous.
  for (int s = 0; s < particles::kSpeciesCount; ++s) particles.species[s].permute(order[s]);
  for (std::size_t c = 0; c < cells_.size(); ++c)
    if (cells_[c].is_leaf()) leaves_.push_back(static_cast<CellIndex>(c));
  apply_ownership();
  set_drifted(ti);
  update_bounds(particles);
}

void Space::split_cell(CellIndex ci, const particles::Particles& particles,
                       std::array<std::vector<std::size_t>, particles::kSpeciesCount>& order) {
  const int dim = settings_.dimension;
  const Cell c = cells_[ci];
  const double radius =
      max_radius(particles.gas(), order[0], c.first[0], c.count[0], settings_.kernel_support_factor);
  double half = kInf;
  for (int d = 0; d < dim; ++d) half = std::min(half, c.width[d] / 2);
  const bool too_small = half < 2 * radius || c.depth >= kMaxDepth || half <= 0;
  if (c.size() <= std::size_t(settings_.cell_split_size) || too_small) return;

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
  cells_[ci].split = true;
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
    kids[o] = static_cast<CellIndex>(cells_.size());
    cells_.push_back(child);
  }
  cells_[ci].children = kids;
  for (int o = 0; o < nchild; ++o) split_cell(kids[o], particles, order);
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

void Space::update_bounds(const particles::Particles& particles) {
  for (CellIndex l : leaves_) measure_leaf(particles, l);
  combine_bounds(0, 0, 1, true);
}

void Space::bounds_at(std::int64_t ti, double time_base, double h_growth) {
  combine_bounds(ti, time_base, h_growth, false);
}

void Space::set_drifted(std::int64_t ti) {
  for (CellIndex l : leaves_) cells_[l].ti_drift = ti;
}

void Space::combine_bounds(std::int64_t ti, double time_base, double h_growth, bool all_drifted) {
  const int dim = settings_.dimension;
  // Children are created after their parents, so a reverse sweep is bottom-up.
  for (std::size_t ci = cells_.size(); ci-- > 0;) {
    Cell& c = cells_[ci];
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
  }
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
  for (CellIndex l : leaves_) {
    const Cell& c = cells_[l];
    if (c.foreign) continue;
    m.h_max = std::max(m.h_max, c.h_max);
    // Efficiency: a leaf whose particles strayed by more than half its width.
    if (c.size() && c.dx_max > 0.5 * c.width[0]) m.leaf_strayed = true;
  }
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

namespace {
template <class T>
void put(std::vector<std::byte>& out, const T& v) {
  put_bytes(out, v);
}
template <class T>
void put_vector(std::vector<std::byte>& out, const std::vector<T>& v) {
  put<std::uint64_t>(out, v.size());
  const auto* b = reinterpret_cast<const std::byte*>(v.data());
  out.insert(out.end(), b, b + v.size() * sizeof(T));
}
template <class T>
void get(std::span<const std::byte>& in, T& v) {
  v = take_bytes<T>(in, "space state");
}
template <class T>
void get_vector(std::span<const std::byte>& in, std::vector<T>& v) {
  std::uint64_t n = 0;
  get(in, n);
  if (in.size() < n * sizeof(T)) throw std::runtime_error("space state truncated");
  v.resize(n);
  std::memcpy(v.data(), in.data(), n * sizeof(T));
  in = in.subspan(n * sizeof(T));
}
}  // namespace

std::vector<std::byte> Space::serialize() const {
  std::vector<std::byte> out;
  put(out, cdim_);
  put(out, origin_);
  put(out, top_width_);
  put(out, rebuilds_);
  put(out, rebuild_radius_);
  put_vector(out, cells_);
  put_vector(out, top_);
  put_vector(out, leaves_);
  return out;
}

void Space::deserialize(std::span<const std::byte> in) {
  get(in, cdim_);
  get(in, origin_);
  get(in, top_width_);
  get(in, rebuilds_);
  get(in, rebuild_radius_);
  get_vector(in, cells_);
  get_vector(in, top_);
  get_vector(in, leaves_);
  if (!in.empty()) throw std::runtime_error("space state has trailing bytes");
  // Checkpoints are of one rank: every top cell is its (the flags are set again from that,
  // whatever the bytes held where older versions had padding).
  std::size_t ntop = std::size_t(cdim_[0]) * cdim_[1] * cdim_[2];
  if (top_.size() != ntop || cells_.size() < ntop)
    throw std::runtime_error("space state does not fit its grid");
  for (std::size_t t = 0; t < ntop; ++t)
    if (top_[t] != static_cast<CellIndex>(t)) throw std::runtime_error("space state does not fit its grid");
  for (std::size_t c = 0; c < cells_.size(); ++c) {
    const CellIndex p = cells_[c].parent;
    if ((c < ntop) != (p == kNoCell) || (p != kNoCell && (p < 0 || std::size_t(p) >= c)))
      throw std::runtime_error("space state does not fit its grid");
  }
  rank_ = 0;
  owner_.assign(ntop, 0);
  apply_ownership();
}

std::vector<std::byte> Space::tree_of(CellIndex top) const {
  const auto list = subtree(top);
  std::vector<CellIndex> position(cells_.size(), kNoCell);
  for (std::size_t k = 0; k < list.size(); ++k) position[std::size_t(list[k])] = CellIndex(k);
  std::vector<Cell> out;
  out.reserve(list.size());
  const Cell& t = cells_[top];
  for (CellIndex c : list) {
    Cell cell = cells_[c];
    for (int s = 0; s < particles::kSpeciesCount; ++s) cell.first[s] -= t.first[s];
    cell.parent = cell.parent == kNoCell || c == top ? kNoCell : position[std::size_t(cell.parent)];
    for (auto& k : cell.children) k = k == kNoCell ? kNoCell : position[std::size_t(k)];
    out.push_back(cell);
  }
  std::vector<std::byte> bytes;
  put_vector(bytes, out);
  return bytes;
}

void Space::restore(const particles::Particles& particles, const TopGeometry& geometry, const Ownership& ownership,
                    const std::vector<std::vector<std::byte>>& trees, long long rebuilds, double rebuild_radius) {
  const std::size_t ntop = geometry.cells();
  if (trees.size() != ntop || (!ownership.owner.empty() && ownership.owner.size() != ntop))
    throw std::runtime_error("space trees do not fit the grid of " + std::to_string(ntop) + " top cells");
  cdim_ = geometry.dims;
  origin_ = geometry.origin;
  top_width_ = geometry.width;
  rank_ = ownership.rank;
  owner_ = ownership.owner.empty() ? std::vector<std::int32_t>(ntop, ownership.rank) : ownership.owner;
  rebuilds_ = rebuilds;
  rebuild_radius_ = rebuild_radius;
  std::vector<std::vector<Cell>> tree(ntop);
  for (std::size_t t = 0; t < ntop; ++t) {
    if (trees[t].empty()) continue;
    std::span<const std::byte> in(trees[t]);
    get_vector(in, tree[t]);
    if (tree[t].empty() || !in.empty()) throw std::runtime_error("space tree of top cell " + std::to_string(t) + " is malformed");
  }
  // Top cells first (as rebuild numbers them), then each one's tree in top-cell order.
  cells_.assign(ntop, Cell{});
  top_.resize(ntop);
  std::array<std::size_t, particles::kSpeciesCount> next{};
  for (std::size_t t = 0; t < ntop; ++t) {
    top_[t] = CellIndex(t);
    if (tree[t].empty()) {
      // A top cell this rank holds nothing of: an empty leaf, as rebuild leaves it.
      Cell& c = cells_[t];
      const std::size_t ijk[3] = {t % std::size_t(cdim_[0]), (t / std::size_t(cdim_[0])) % std::size_t(cdim_[1]),
                                  t / (std::size_t(cdim_[0]) * std::size_t(cdim_[1]))};
      for (int d = 0; d < 3; ++d) {
        c.loc[d] = d < settings_.dimension ? origin_[d] + double(ijk[d]) * top_width_[d] : 0;
        c.width[d] = d < settings_.dimension ? top_width_[d] : 0;
      }
      for (int s = 0; s < particles::kSpeciesCount; ++s) c.first[s] = next[s];
      continue;
    }
    const auto& list = tree[t];
    std::vector<CellIndex> index(list.size());
    index[0] = CellIndex(t);
    for (std::size_t k = 1; k < list.size(); ++k) index[k] = CellIndex(cells_.size() + k - 1);
    cells_.resize(cells_.size() + list.size() - 1);
    for (std::size_t k = 0; k < list.size(); ++k) {
      Cell c = list[k];
      if ((k == 0) != (c.parent == kNoCell) || (k > 0 && (c.parent < 0 || std::size_t(c.parent) >= k)))
        throw std::runtime_error("space tree of top cell " + std::to_string(t) + " is malformed");
      for (int s = 0; s < particles::kSpeciesCount; ++s) c.first[s] += next[s];
      c.parent = k == 0 ? kNoCell : index[std::size_t(c.parent)];
      for (auto& ch : c.children) {
        if (ch == kNoCell) continue;
        if (ch <= 0 || std::size_t(ch) >= list.size())
          throw std::runtime_error("space tree of top cell " + std::to_string(t) + " is malformed");
        ch = index[std::size_t(ch)];
      }
      cells_[std::size_t(index[k])] = c;
    }
    for (int s = 0; s < particles::kSpeciesCount; ++s) next[s] += list[0].count[s];
  }
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    if (next[s] != particles.species[s].size())
      throw std::runtime_error("space trees hold " + std::to_string(next[s]) + " PartType" + std::to_string(s) +
                               " particles, the stores " + std::to_string(particles.species[s].size()));
  leaves_.clear();
  for (std::size_t c = 0; c < cells_.size(); ++c)
    if (cells_[c].is_leaf()) leaves_.push_back(CellIndex(c));
  apply_ownership();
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
  std::vector<CellPair> out;
  // Pairs inside one top-level cell: children of every split cell against each other.
  std::function<void(CellIndex)> self_recurse = [&](CellIndex c) {
    const Cell& cell = cells_[c];
    if (cell.is_leaf() || (!active.empty() && !active[c])) return;
    for (int i = 0; i < kMaxChildren; ++i) {
      if (cell.children[i] == kNoCell) continue;
      self_recurse(cell.children[i]);
      for (int j = i + 1; j < kMaxChildren; ++j)
        if (cell.children[j] != kNoCell)
          pair_recurse(cell.children[i], cell.children[j], {0, 0, 0}, radius_of, active, out);
    }
  };
  // Foreign top cells: their own pairs are their owner's.
  for (CellIndex t : top_)
    if (!cells_[t].foreign) self_recurse(t);
  // Pairs of adjacent top-level cells, each unordered pair once (with its periodic shift),
  // but none between two foreign cells.
  for (int k = 0; k < cdim_[2]; ++k)
    for (int j = 0; j < cdim_[1]; ++j)
      for (int i = 0; i < cdim_[0]; ++i) {
        const CellIndex ci = top_[i + cdim_[0] * (j + cdim_[1] * k)];
        if (!active.empty() && !active[ci]) continue;  // its pairs with active cells: theirs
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
      }
  if (!symmetric) {
    const std::size_t n = out.size();
    for (std::size_t p = 0; p < n; ++p)
      out.push_back({out[p].cj, out[p].ci, {-out[p].shift[0], -out[p].shift[1], -out[p].shift[2]}});
  }
  return out;
}

}  // namespace banyan::space
