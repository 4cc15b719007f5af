// Checks of the space's ownership of top cells shared by tests/space (one process playing each
// rank) and tests/mpi (the ranks themselves).
#pragma once

#include <algorithm>
#include <array>
#include <bit>
#include <cstdint>
#include <utility>
#include <cstring>
#include <vector>

#include "space/space.h"

namespace banyan::testing::ownership {

using space::Cell;
using space::CellIndex;

template <class T>
inline bool same_bits(const T& a, const T& b) {
  return std::memcmp(&a, &b, sizeof(T)) == 0;
}

/// Every member of two cells (but first, parent, children: positions in their own arrays).
inline bool same_cell(const Cell& a, const Cell& b) {
  return same_bits(a.loc, b.loc) && same_bits(a.width, b.width) && same_bits(a.bbox_lo, b.bbox_lo) &&
         same_bits(a.bbox_hi, b.bbox_hi) && a.count == b.count && a.depth == b.depth && a.split == b.split &&
         same_bits(a.h_max, b.h_max) && same_bits(a.dx_max, b.dx_max) && a.ti_drift == b.ti_drift &&
         a.ti_end_min == b.ti_end_min && same_bits(a.v_max, b.v_max) &&
         same_bits(a.drifted_lo, b.drifted_lo) && same_bits(a.drifted_hi, b.drifted_hi) &&
         same_bits(a.drifted_h_max, b.drifted_h_max);
}

/// Top cell of every cell.
inline std::vector<CellIndex> top_of(const space::Space& sp) {
  std::vector<CellIndex> top(sp.cells().size());
  for (std::size_t c = 0; c < top.size(); ++c) {
    const CellIndex p = sp.cells()[c].parent;
    top[c] = p == space::kNoCell ? CellIndex(c) : top[p];
  }
  return top;
}

/// Foreign top cells whose region touches that of a local top cell (minimum-image gap 0 in
/// every dimension, from the coordinates, not the indices).
inline std::vector<CellIndex> touching_foreign(const space::Space& sp) {
  const auto& set = sp.settings();
  std::vector<CellIndex> out;
  for (CellIndex f : sp.top_cells()) {
    if (sp.is_local(f)) continue;
    bool touches = false;
    for (CellIndex l : sp.top_cells()) {
      if (!sp.is_local(l) || touches) continue;
      bool all = true;
      for (int d = 0; d < set.dimension && all; ++d) {
        const Cell& a = sp.cells()[f];
        const Cell& b = sp.cells()[l];
        double gap = std::max({0.0, a.loc[d] - (b.loc[d] + b.width[d]), b.loc[d] - (a.loc[d] + a.width[d])});
        if (set.periodic) {
          // The image of b shifted by a box length, whichever is nearer.
          for (double s : {-set.box[d], set.box[d]})
            gap = std::min(gap, std::max({0.0, a.loc[d] - (b.loc[d] + s + b.width[d]),
                                          b.loc[d] + s - (a.loc[d] + a.width[d])}));
        }
        all = gap <= 1e-9 * a.width[d];
      }
      touches = all;
    }
    if (touches) out.push_back(f);
  }
  return out;
}

/// A cell named by its corner and depth (their bits): the same in a rank's space and in the
/// one-rank space of the same particles.
using CellKey = std::array<std::uint64_t, 4>;
using PairKeys = std::vector<std::pair<CellKey, CellKey>>;

/// This rank's leaf pairs (`sp`) and the one-rank space's (`ref`) between two top cells that
/// `rank` owns, by cell keys, at a search radius of 2 h_max: equal (in order too) when the
/// local trees pair as one rank's.
template <class Owners>
std::pair<PairKeys, PairKeys> local_and_reference_pairs(const space::Space& sp, const space::Space& ref,
                                                        const Owners& owner, int rank) {
  auto rad = [](const Cell& c) { return 2 * c.h_max; };
  auto key = [](const Cell& c) {
    return CellKey{std::bit_cast<std::uint64_t>(c.loc[0]), std::bit_cast<std::uint64_t>(c.loc[1]),
                   std::bit_cast<std::uint64_t>(c.loc[2]), std::uint64_t(c.depth)};
  };
  std::pair<PairKeys, PairKeys> out;
  for (const auto& q : sp.leaf_pairs(rad)) out.first.push_back({key(sp.cells()[q.ci]), key(sp.cells()[q.cj])});
  const auto ref_top = top_of(ref);
  for (const auto& q : ref.leaf_pairs(rad))
    if (owner[ref_top[q.ci]] == rank && owner[ref_top[q.cj]] == rank)
      out.second.push_back({key(ref.cells()[q.ci]), key(ref.cells()[q.cj])});
  return out;
}

}  // namespace banyan::testing::ownership
