// A space as bytes and back: the whole tree for a one-rank checkpoint (serialize), one top
// cell's tree for a checkpoint over several ranks (tree_of), and the space rebuilt from them
// (deserialize, restore) with the same cells, so that a restarted run sums as the first did.
#include <cstring>
#include <stdexcept>
#include <string>

#include "base/byte_io.h"
#include "space/space.h"

namespace banyan::space {

using particles::Field;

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
  index_descendants();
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
    // Checked (each cell's parent before it, children after the root and inside the tree) and
    // its particle ranges placed after the previous top cells'; adopt_trees renumbers it.
    auto& list = tree[t];
    for (std::size_t k = 0; k < list.size(); ++k) {
      Cell& c = list[k];
      if ((k == 0) != (c.parent == kNoCell) || (k > 0 && (c.parent < 0 || std::size_t(c.parent) >= k)))
        throw std::runtime_error("space tree of top cell " + std::to_string(t) + " is malformed");
      for (auto ch : c.children)
        if (ch != kNoCell && (ch <= 0 || std::size_t(ch) >= list.size()))
          throw std::runtime_error("space tree of top cell " + std::to_string(t) + " is malformed");
      for (int s = 0; s < particles::kSpeciesCount; ++s) c.first[s] += next[s];
    }
    for (int s = 0; s < particles::kSpeciesCount; ++s) next[s] += list[0].count[s];
  }
  adopt_trees(tree);
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    if (next[s] != particles.species[s].size())
      throw std::runtime_error("space trees hold " + std::to_string(next[s]) + " PartType" + std::to_string(s) +
                               " particles, the stores " + std::to_string(particles.species[s].size()));
  leaves_.clear();
  for (std::size_t c = 0; c < cells_.size(); ++c)
    if (cells_[c].is_leaf()) leaves_.push_back(CellIndex(c));
  apply_ownership();
}

}  // namespace banyan::space
