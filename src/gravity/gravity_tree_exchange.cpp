// The gravity tree across ranks (domain/top_exchange.h drives it): the summaries of this rank's
// top cells, the foreign top cells received as summaries or whole, and the foreign sub-trees
// built again as their owners built them. Design in gravity/gravity_tree.h; needs() (what a
// walk may open) stays with the walk in gravity_tree.cpp.
#include <algorithm>
#include <stdexcept>
#include <string>

#include "base/byte_io.h"
#include "gravity/gravity_tree.h"

namespace banyan::gravity {

using space::Cell;
using space::CellIndex;
using space::kNoCell;

void GravityTree::begin_foreign() {
  cell_nodes_.resize(cell_count_);
  multipole_slot_.resize(cell_count_);
  multipoles_.resize(local_multipoles_);
  sub_.resize(cell_count_);
  for (auto* b : buffers()) b->resize(local_buffer_);
  origin_.resize(local_buffer_);
  foreign_.clear();
  foreign_children_.clear();
  fetched_.clear();
  for (std::size_t t = 0; t < top_root_.size(); ++t)
    if (!top_local_[t]) top_root_[t] = top_summary_[t] = -1, top_target_[t] = TopTarget{};
}

std::int32_t GravityTree::add_foreign_node(const TreeNode& node, const Multipole& mp, ForeignCell f) {
  const auto index = std::int32_t(cell_nodes_.size());
  cell_nodes_.push_back(node);
  multipole_slot_.push_back(std::int32_t(multipoles_.size()));
  multipoles_.push_back(mp);
  sub_.emplace_back();
  foreign_.push_back(f);
  return index;
}

bool GravityTree::pack_summary(CellIndex top, std::vector<std::byte>& out) const {
  const std::int32_t root = top_root_[std::size_t(top)];
  if (root < 0) return false;
  put_bytes(out, cell_nodes_[std::size_t(root)]);
  // Of the multipole what a walk reads of a cell it accepts (M2P: mass, centre, the traceless
  // moments to order p + 1; the node holds the rest): a fifth of the whole at order 2.
  const Multipole mp = multipole(root);
  put_bytes(out, std::int32_t(mp.order));
  put_bytes(out, mp.mass);
  put_bytes(out, mp.com);
  put_bytes(out, mp.r_max);
  for (int k = 0; k < moment_count(mp.order + 1); ++k) put_bytes(out, mp.traceless[std::size_t(k)]);
  // Periodic runs: the short-range M2P reads the trace-full moments and their traces.
  if (mesh_) {
    for (int k = 0; k < moment_count(mp.order); ++k) put_bytes(out, mp.moments[std::size_t(k)]);
    put_bytes(out, mp.traces);
  }
  put_bytes(out, top_target_[std::size_t(top)]);
  return true;
}

void GravityTree::unpack_summary(CellIndex top, std::span<const std::byte> in) {
  const char* what = "a gravity summary";
  const auto node = take_bytes<TreeNode>(in, what);
  Multipole mp;
  mp.order = take_bytes<std::int32_t>(in, what);
  if (mp.order != settings_.order) throw std::runtime_error("a gravity summary of multipole order " +
                                                            std::to_string(mp.order) + " where this rank's is " +
                                                            std::to_string(settings_.order));
  mp.mass = take_bytes<double>(in, what);
  mp.com = take_bytes<std::array<double, 3>>(in, what);
  mp.r_max = take_bytes<double>(in, what);
  for (int k = 0; k < moment_count(mp.order + 1); ++k) mp.traceless[std::size_t(k)] = take_bytes<double>(in, what);
  if (mesh_) {
    for (int k = 0; k < moment_count(mp.order); ++k) mp.moments[std::size_t(k)] = take_bytes<double>(in, what);
    mp.traces = take_bytes<decltype(mp.traces)>(in, what);
  }
  top_target_[std::size_t(top)] = take_bytes<TopTarget>(in, what);
  if (!in.empty()) throw std::runtime_error("a gravity summary is longer than expected");
  top_root_[std::size_t(top)] = top_summary_[std::size_t(top)] = add_foreign_node(node, mp, ForeignCell{});
}

void GravityTree::pack_whole(const space::Space& space, CellIndex top, std::vector<std::byte>& out) const {
  // The cells' shapes and the particles in tree order: the receiver builds the sub-trees and
  // multipoles again (build_foreign), the same bits as this rank's for the same particles in
  // the same order (the sub-trees' counting sorts are stable, so sorting a sorted range again
  // moves nothing), at 32 bytes a particle (40 with adaptive softening) instead of a multipole per node.
  const auto& cells = space.cells();
  // Depth-first, children in index order, the empty ones left out (as walk_leaf descends).
  auto cell = [&](auto&& self, CellIndex c) -> void {
    const Cell& sc = cells[c];
    put_bytes(out, std::uint8_t(sc.is_leaf()));
    put_bytes(out, std::uint32_t(sc.size()));
    if (sc.is_leaf()) {
      put_bytes(out, std::uint8_t(dimensions(sc)));
      return;
    }
    put_bytes(out, std::max({sc.width[0], sc.width[1], sc.width[2]}));
    std::uint32_t n = 0;
    for (CellIndex k : sc.children) n += k != kNoCell && cells[k].size() ? 1 : 0;
    put_bytes(out, n);
    for (CellIndex k : sc.children)
      if (k != kNoCell && cells[k].size()) self(self, k);
  };
  cell(cell, top);
  const std::uint32_t base = cell_nodes_[top].first, count = cell_nodes_[top].count;
  for (const auto* array : buffers()) {
    const auto* b = reinterpret_cast<const std::byte*>(array->data() + base);
    out.insert(out.end(), b, b + sizeof(double) * count);
  }
}

void GravityTree::unpack_whole(CellIndex top, std::span<const std::byte> in) {
  const char* what = "a gravity top cell";
  std::uint32_t next = std::uint32_t(x_.size());  // the buffer offset of the next leaf
  const std::uint32_t base = next;
  auto cell = [&](auto&& self) -> std::int32_t {
    const bool leaf = take_bytes<std::uint8_t>(in, what) != 0;
    TreeNode node;
    node.first = next;
    node.count = take_bytes<std::uint32_t>(in, what);
    ForeignCell f;
    f.leaf = std::uint8_t(leaf), f.whole = 1;
    if (leaf) {
      f.dim = take_bytes<std::uint8_t>(in, what);
      next += node.count;
      return add_foreign_node(node, Multipole{}, f);
    }
    f.width = take_bytes<double>(in, what);
    const auto n = take_bytes<std::uint32_t>(in, what);
    if (n > space::kMaxChildren) throw std::runtime_error(std::string(what) + " names a cell of " + std::to_string(n) + " children");
    f.child_first = std::int32_t(foreign_children_.size());
    f.child_count = std::int32_t(n);
    const std::int32_t index = add_foreign_node(node, Multipole{}, f);
    foreign_children_.resize(foreign_children_.size() + n);
    for (std::uint32_t j = 0; j < n; ++j) {
      const std::int32_t child = self(self);
      foreign_children_[std::size_t(f.child_first) + j] = child;
    }
    if (next - node.first != node.count)
      throw std::runtime_error(std::string(what) + "'s cells do not add up to their parent's count");
    return index;
  };
  const std::int32_t root = cell(cell);
  const std::uint32_t count = next - base;
  if (count != top_target_count(top) || in.size() != buffers().size() * sizeof(double) * count)
    throw std::runtime_error(std::string(what) + " holds a particle count unlike its summary's");
  for (auto* array : buffers()) {
    array->resize(base + count);
    std::memcpy(array->data() + base, in.data(), sizeof(double) * count);
    in = in.subspan(sizeof(double) * count);
  }
  origin_.resize(base + count, Origin{0, 0, 0, 0.0});  // never targets
  top_root_[std::size_t(top)] = root;
  fetched_.push_back(top);
}

void GravityTree::build_foreign(CellIndex top) {
  const std::int32_t root = top_root_[std::size_t(top)];
  auto cell = [&](auto&& self, std::int32_t i) -> void {
    const ForeignCell f = foreign_[std::size_t(i) - cell_count_];
    if (f.leaf) {
      build_leaf(std::size_t(i), f.dim);
      return;
    }
    const std::span<const std::int32_t> kids(foreign_children_.data() + f.child_first, std::size_t(f.child_count));
    for (std::int32_t k : kids) self(self, k);
    combine_children(std::size_t(i), kids, f.width);
  };
  cell(cell, root);
  // The owner built the same cell from the same particles: its summary must be these bits.
  const TreeNode& a = cell_nodes_[std::size_t(root)];
  const TreeNode& b = cell_nodes_[std::size_t(top_summary_[std::size_t(top)])];
  const Multipole ma = multipole(root);
  const Multipole mb = multipole(top_summary_[std::size_t(top)]);
  if (a.lo != b.lo || a.hi != b.hi || a.r_max != b.r_max || ma.com != mb.com || ma.mass != mb.mass ||
      ma.traceless != mb.traceless)
    throw std::logic_error("gravity tree: foreign top cell " + std::to_string(top) +
                           " built from its owner's particles differs from its owner's multipole");
}

}  // namespace banyan::gravity
