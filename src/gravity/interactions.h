// The interaction loops of one target group of the gravity walk (gravity_tree.cpp): P2P with the
// sources (runs of the tree's buffer), then M2P with the accepted multipoles, on the scalar
// reference or the SIMD back end (simd/kernels.h). The formulas are gravity/p2p.h's and multipole.h's.
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include "base/aligned.h"
#include "gravity/gravity_tree.h"
#include "gravity/multipole.h"
#include "gravity/softening.h"

namespace banyan::gravity {

/// What the interaction loops read and write: the targets (gathered), the P2P sources and the
/// multipoles of the accepted cells. Small structure-of-arrays buffers, one per thread.
struct Interactions {
  // Targets: the active particles of one group.
  std::vector<std::uint32_t> slot;  ///< buffer index of each target
  AlignedVector<double> tx, ty, tz, tm, ax, ay, az, pot;
  AlignedVector<double> th;  ///< adaptive softening: the targets' signed kernel lengths
  // P2P sources gathered contiguously, where the scalar loops need them so (Sources::ranges).
  AlignedVector<double> sx, sy, sz, sm, sh;
  // M2P: multipoles accepted for the whole leaf, and for this group (packed for the run's
  // order, gravity::PackedMultipole).
  std::vector<const double*> shared, own, all;
  // Periodic runs: the image shift of each (parallel to shared, own, all; empty otherwise).
  std::vector<std::array<double, 3>> shared_shift, own_shift, all_shift;
  // The SIMD loops' padded copies (simd/kernels.h), in double or float (mixed precision).
  template <class T>
  struct Packed {
    AlignedVector<T> tx, ty, tz, ax, ay, az, pot, sx, sy, sz, sm, th, sh, sh_inv;
    AlignedVector<T> carry;  ///< the P2P kernel's sums between blocks of sources (simd::P2PBatch)
  };
  Packed<double> packed_double;
  Packed<float> packed_float;
  /// Mixed precision's M2P: the accepted multipoles as floats made dimensionless for the group
  /// (simd::M2PCompactBatch), and its accumulators.
  AlignedVector<float> compact_moments, m2p_ax, m2p_ay, m2p_az, m2p_pot;

  void clear_targets() {
    slot.clear();
    tx.clear(), ty.clear(), tz.clear(), tm.clear(), th.clear();
  }
  void add_target(std::uint32_t k, double x, double y, double z, double m) {
    slot.push_back(k);
    tx.push_back(x), ty.push_back(y), tz.push_back(z), tm.push_back(m);
  }
};

/// A run of P2P sources in the arrays of Sources: entries first .. first + count - 1, each at
/// its position plus `shift` (a periodic image; zero otherwise).
struct SourceRange {
  std::uint32_t first, count;
  std::array<double, 3> shift;
};

/// Sources of the P2P loop: particles at (x, y, z) with masses m; adaptive softening: their
/// signed kernel lengths h (null: every pair softened by the fixed length). Without `ranges`,
/// the first n entries of the arrays; with them, those runs of the arrays (n entries in all),
/// in order: the tree's walk hands its accepted sub-tree leaves so, and the SIMD back end
/// reads them in place into its packed copies (a gathered double copy of every source was a
/// thread's largest buffer); the scalar loops and the offload batches gather them first.
struct Sources {
  const double *x, *y, *z, *m;
  std::size_t n;
  const double* h = nullptr;
  std::span<const SourceRange> ranges = {};
};

/// The interaction loops of one group on the back end the run chose (Scheduler:simd, precision):
/// P2P with every source (softened by `len`, or the sources' own lengths with adaptive
/// softening) then M2P of order `order` with b.shared and b.own, then the self term m_i phi(0)
/// taken out. Accumulators are overwritten. inv_2rs: 1/(2 r_s) of a periodic run's short-range
/// forms, 0 for the Newtonian ones.
void run_interactions(Interactions& b, const Sources& src, const GravitySettings& set, int order,
                      SofteningLength len, double phi_self, double inv_2rs);

/// The target groups of one leaf's walk gathered into one launch of the offload loops
/// (offload/kernels.h, Offload:mode): every group's targets, its P2P sources and its accepted
/// multipoles appended (each group's sources and multipoles one contiguous range). Double
/// arithmetic, fixed softening, open boxes (GravitySettings::offload_gap()).
struct OffloadBatch {
  std::vector<std::uint32_t> slot, target_group;
  std::vector<double> tx, ty, tz, tm, ax, ay, az, pot;
  std::vector<double> sx, sy, sz, sm;
  std::vector<std::uint32_t> source_first, source_count, multipole_first, multipole_count;
  /// What M2P reads of each multipole, offload::M2PBatch's records (mass, com, the traceless
  /// moments to the order).
  std::vector<double> multipoles;

  void clear();
  std::size_t groups() const { return source_first.size(); }
  /// Appends the group of b (its targets, b.shared and b.own, of order `order`) with P2P sources src.
  void add_group(const Interactions& b, const Sources& src, int order);
  /// P2P then M2P of every group in one launch each, then the self term m_i phi(0) taken out;
  /// the results into b's targets (b.slot, b.ax, ... replaced by the whole batch's).
  void run(Interactions& b, const GravitySettings& set, int order, SofteningLength len, double phi_self);
};

}  // namespace banyan::gravity
