// The interaction loops of one target group (gravity/interactions.h): the scalar reference and
// the SIMD back end's batches.
#include "gravity/interactions.h"

#include <algorithm>
#include <cmath>
#include <type_traits>
#include <utility>

#include "gravity/p2p.h"
#include "offload/kernels.h"
#include "simd/kernels.h"

namespace banyan::gravity {

using O = ScalarOps<double>;

namespace {

/// 1/|h| (0 for 0): the kernel formulas' h_inv of a signed adaptive length.
inline double length_inv(double h) { return h == 0 ? 0.0 : 1 / std::fabs(h); }

/// f(k, x, y, z, m, h) for the sources k = first .. last - 1 of `src` in order (h 0 without
/// adaptive softening): entries of its arrays, or of its ranges, each at its image (position +
/// shift, added only where the shift is not zero: the same bits as a copy); whole runs before
/// `first` are skipped.
template <class F>
void each_source(const Sources& src, std::size_t first, std::size_t last, F&& f) {
  if (src.ranges.empty()) {
    for (std::size_t k = first; k < last; ++k) f(k, src.x[k], src.y[k], src.z[k], src.m[k], src.h ? src.h[k] : 0.0);
    return;
  }
  std::size_t k = 0;
  for (const SourceRange& r : src.ranges) {
    if (k >= last) return;
    if (k + r.count <= first) {
      k += r.count;
      continue;
    }
    const bool shifted = r.shift[0] != 0 || r.shift[1] != 0 || r.shift[2] != 0;
    const std::uint32_t q0 = k < first ? std::uint32_t(first - k) : 0;
    const std::uint32_t q1 = std::uint32_t(std::min<std::size_t>(r.count, last - k));
    for (std::uint32_t q = q0; q < q1; ++q) {
      const std::size_t i = std::size_t(r.first) + q;
      const double h = src.h ? src.h[i] : 0.0;
      if (shifted)
        f(k + q, src.x[i] + r.shift[0], src.y[i] + r.shift[1], src.z[i] + r.shift[2], src.m[i], h);
      else
        f(k + q, src.x[i], src.y[i], src.z[i], src.m[i], h);
    }
    k += r.count;
  }
}

/// Every source of `src`, in order.
template <class F>
void each_source(const Sources& src, F&& f) {
  each_source(src, 0, src.n, std::forward<F>(f));
}

/// The sources as the first n entries of arrays: `src` itself, or its ranges gathered into
/// b's source arrays (the scalar loops index them so).
Sources contiguous(Interactions& b, const Sources& src) {
  if (src.ranges.empty()) return src;
  b.sx.resize(src.n), b.sy.resize(src.n), b.sz.resize(src.n), b.sm.resize(src.n);
  if (src.h) b.sh.resize(src.n);
  each_source(src, [&](std::size_t k, double x, double y, double z, double m, double h) {
    b.sx[k] = x, b.sy[k] = y, b.sz[k] = z, b.sm[k] = m;
    if (src.h) b.sh[k] = h;
  });
  return Sources{b.sx.data(), b.sy.data(), b.sz.data(), b.sm.data(), src.n, src.h ? b.sh.data() : nullptr};
}

/// Potential of a unit mass at its own position with kernel length h (the P2P self term).
template <class Kernel>
double self_potential(double h) {
  double phi = 0, f = 0;
  softened_kernel<O>(Kernel{}, 0.0, h, length_inv(h), phi, f);
  return phi;
}

/// The interaction loops of one group: P2P with every source (softened, Kernel) then M2P of order
/// P with every accepted multipole, then the self term m_i phi(0) (the target is one of the P2P
/// sources: p2p gives it zero force and m_i phi(0) potential) is taken out. Accumulators are
/// overwritten. These are the loops the SIMD back end vectorises: P2P over sources, M2P over targets.
/// Periodic runs (inv_2rs > 0): the short-range forms p2p_short and m2p_short, each multipole at
/// its image shift.
template <class Kernel, int P>
void apply(Interactions& b, const Sources& src, SofteningLength len, double phi_self, double inv_2rs) {
  const std::size_t nt = b.tx.size();
  b.ax.assign(nt, 0.0), b.ay.assign(nt, 0.0), b.az.assign(nt, 0.0), b.pot.assign(nt, 0.0);
  for (std::size_t t = 0; t < nt; ++t) {
    const double xi = b.tx[t], yi = b.ty[t], zi = b.tz[t];
    double ax = 0, ay = 0, az = 0, pot = 0;
    if (src.h) {
      // Adaptive softening: a gas target (h > 0) takes the mean of both kernels, a collisionless
      // one the fixed length (|h|) with every source (gravity/p2p.h); the self term at |h|.
      const double hi = b.th[t], hi_inv = length_inv(hi);
      if (hi > 0)
        for (std::size_t j = 0; j < src.n; ++j)
          p2p_adaptive<O, Kernel>(xi - src.x[j], yi - src.y[j], zi - src.z[j], src.m[j], hi, hi_inv, src.h[j],
                                  length_inv(src.h[j]), ax, ay, az, pot);
      else
        for (std::size_t j = 0; j < src.n; ++j)
          p2p<O, Kernel>(xi - src.x[j], yi - src.y[j], zi - src.z[j], src.m[j], -hi, hi_inv, ax, ay, az, pot);
      b.ax[t] = ax, b.ay[t] = ay, b.az[t] = az;
      b.pot[t] = pot - b.tm[t] * self_potential<Kernel>(std::fabs(hi));
      continue;
    }
    if (inv_2rs > 0)
      for (std::size_t j = 0; j < src.n; ++j)
        p2p_short<O, Kernel>(xi - src.x[j], yi - src.y[j], zi - src.z[j], src.m[j], len.h, len.h_inv, inv_2rs,
                             ax, ay, az, pot);
    else
      for (std::size_t j = 0; j < src.n; ++j)
        p2p<O, Kernel>(xi - src.x[j], yi - src.y[j], zi - src.z[j], src.m[j], len.h, len.h_inv, ax, ay, az,
                       pot);
    b.ax[t] = ax, b.ay[t] = ay, b.az[t] = az;
    b.pot[t] = pot - b.tm[t] * phi_self;
  }
  for (int l = 0; l < 2; ++l) {
    const auto& list = l == 0 ? b.shared : b.own;
    const auto& shifts = l == 0 ? b.shared_shift : b.own_shift;
    for (std::size_t k = 0; k < list.size(); ++k) {
      const double* packed = list[k];
      const PackedView mp = packed_view(packed, P);
      double cx = packed[PackedMultipole::com], cy = packed[PackedMultipole::com + 1],
             cz = packed[PackedMultipole::com + 2];
      if (!shifts.empty()) cx += shifts[k][0], cy += shifts[k][1], cz += shifts[k][2];
      for (std::size_t t = 0; t < nt; ++t) {
        if (inv_2rs > 0)
          m2p_short<O, P>(mp, b.tx[t] - cx, b.ty[t] - cy, b.tz[t] - cz, inv_2rs, b.ax[t], b.ay[t], b.az[t],
                          b.pot[t]);
        else
          m2p<O, P>(mp, b.tx[t] - cx, b.ty[t] - cy, b.tz[t] - cz, b.ax[t], b.ay[t], b.az[t], b.pot[t]);
      }
    }
  }
}

using ApplyFn = void (*)(Interactions&, const Sources&, SofteningLength, double, double);
ApplyFn apply_for(SofteningKind kind, int order);

using simd::padded;

/// Mixed precision's M2P of b.all on the float targets p.tx .. (relative to (ox, oy, oz), in
/// units of L; `extent` the group's own, 0 for a lone target), added to b.ax .. (see apply_simd).
void m2p_float(Interactions& b, const Interactions::Packed<float>& p, int order, std::size_t nt, std::size_t nt_pad,
               double ox, double oy, double oz, double L, double extent) {
  const std::size_t nm = b.all.size();
  // L_m: the larger of the group's extent and the largest multipole, and at least 1e-4 of the
  // farthest centre (a lone target beside point-like multipoles has neither: without the last,
  // the centres would be ~1e20 units away in cgs and r^2 overflow float). Centres are then
  // within 1e4 L_m, moments of order (size / L_m)^k <= 1, and r^-(p+2) >= 1e-24.
  double M = 0, size = 0, far = 0;
  for (std::size_t k = 0; k < b.all.size(); ++k) {
    const double* mp = b.all[k];
    const double* com = mp + PackedMultipole::com;
    M = std::max(M, std::fabs(mp[PackedMultipole::mass])), size = std::max(size, mp[PackedMultipole::r_max]);
    const std::array<double, 3> shift = b.all_shift.empty() ? std::array<double, 3>{0, 0, 0} : b.all_shift[k];
    far = std::max({far, std::fabs(com[0] + shift[0] - ox), std::fabs(com[1] + shift[1] - oy),
                    std::fabs(com[2] + shift[2] - oz)});
  }
  if (!(M > 0)) M = 1;
  double Lm = std::max({extent, size, 1e-4 * far});
  if (!(Lm > 0)) Lm = 1;
  const double Lm_inv = 1 / Lm, M_inv = 1 / M, ratio = L * Lm_inv;
  const std::size_t n_moments = std::size_t(moment_count(order)), stride = 4 + n_moments;
  // The targets in units of L_m: the P2P's (units of L) times L / L_m.
  thread_local AlignedVector<float> qx, qy, qz;
  qx.resize(nt_pad), qy.resize(nt_pad), qz.resize(nt_pad);
  for (std::size_t t = 0; t < nt_pad; ++t)
    qx[t] = float(double(p.tx[t]) * ratio), qy[t] = float(double(p.ty[t]) * ratio), qz[t] = float(double(p.tz[t]) * ratio);
  for (auto* v : {&b.m2p_ax, &b.m2p_ay, &b.m2p_az, &b.m2p_pot}) v->assign(nt_pad, 0.0f);
  // The multipoles copied and applied a block at a time: the kernel takes each target's sums
  // from the accumulators and puts them back, multipole after multipole, so the blocks give
  // the same bits as one pass, and the copy stays a block's size (a group in a dense centre
  // accepts thousands: a whole copy was one of the largest buffers a worker kept).
  constexpr std::size_t kBlock = 512;
  b.compact_moments.resize(std::min(nm, kBlock) * stride);
  for (std::size_t first = 0; first < nm; first += kBlock) {
    const std::size_t count = std::min(kBlock, nm - first);
    for (std::size_t j = 0; j < count; ++j) {
      const std::size_t k = first + j;
      const double* from = b.all[k];
      const double *com = from + PackedMultipole::com, *traceless = from + PackedMultipole::traceless;
      float* to = b.compact_moments.data() + j * stride;
      to[0] = float(from[PackedMultipole::mass] * M_inv);
      const std::array<double, 3> shift = b.all_shift.empty() ? std::array<double, 3>{0, 0, 0} : b.all_shift[k];
      to[1] = float((com[0] + shift[0] - ox) * Lm_inv);
      to[2] = float((com[1] + shift[1] - oy) * Lm_inv);
      to[3] = float((com[2] + shift[2] - oz) * Lm_inv);
      double f = M_inv;  // 1 / (M_m L_m^rank)
      for (int rank = 0; rank <= order; ++rank, f *= Lm_inv)
        for (int c = moment_count(rank - 1); c < moment_count(rank); ++c) to[4 + c] = float(traceless[c] * f);
    }
    simd::gravity_m2p(simd::M2PCompactBatch{qx.data(), qy.data(), qz.data(), nt, b.compact_moments.data(), count,
                                            stride, order, b.m2p_ax.data(), b.m2p_ay.data(), b.m2p_az.data(),
                                            b.m2p_pot.data()});
  }
  const double a_scale = M * Lm_inv * Lm_inv, p_scale = M * Lm_inv;
  for (std::size_t t = 0; t < nt; ++t) {
    b.ax[t] += a_scale * double(b.m2p_ax[t]), b.ay[t] += a_scale * double(b.m2p_ay[t]);
    b.az[t] += a_scale * double(b.m2p_az[t]), b.pot[t] += p_scale * double(b.m2p_pot[t]);
  }
}

/// apply() on the SIMD back end: the same formulas on Highway vectors (simd/kernels.h).
/// P2P in T: T = float (mixed precision) works on coordinates relative to the first target and
/// scaled by the group's extent L, masses scaled by the largest source mass M, so that any unit
/// system stays inside float's range (cgs: 1/r^3 ~ 1e-51 would underflow); the P2P sources of a
/// group lie within a few cell sizes of it, so float keeps ~1e-7 of the separations. The result
/// is scaled back (a = a' M / L^2, phi = phi' M / L) and summed in double. M2P in float too
/// (Newtonian; TreePM's short-range M2P, which also reads the moments' traces, stays double):
/// the moments M s^k reach 1e100 in cgs, so each accepted multipole is copied for the group as
/// floats in units of M_m (the largest multipole mass) and L_m (the group's extent, the largest
/// multipole size or 1e-4 of the farthest centre, whichever is largest: m2p_float), its rank-k
/// moments divided by M_m L_m^k, and only what M2P reads (CompactMoments: 14 floats at order 2).
template <class T>
void apply_simd(Interactions& b, Interactions::Packed<T>& p, const Sources& src, SofteningKind kind,
                int order, SofteningLength len, double phi_self, double inv_2rs) {
  const std::size_t nt = b.tx.size(), nt_pad = padded(nt);
  constexpr bool scaled = std::is_same_v<T, float>;
  const double ox = scaled ? b.tx[0] : 0.0, oy = scaled ? b.ty[0] : 0.0, oz = scaled ? b.tz[0] : 0.0;
  double L = 1, M = 1, group_extent = 0;
  if constexpr (scaled) {
    double extent = 0, m_max = 0;
    each_source(src, [&](std::size_t, double x, double y, double z, double m, double) {
      extent = std::max({extent, std::fabs(x - ox), std::fabs(y - oy), std::fabs(z - oz)});
      m_max = std::max(m_max, std::fabs(m));
    });
    for (std::size_t k = 0; k < nt; ++k)
      extent = std::max({extent, std::fabs(b.tx[k] - ox), std::fabs(b.ty[k] - oy), std::fabs(b.tz[k] - oz)});
    if (extent > 0) L = extent;
    group_extent = extent;
    if (m_max > 0) M = m_max;
  }
  const double L_inv = 1 / L;
  auto fill = [](AlignedVector<T>& v, std::size_t n_pad, const double* from, std::size_t n, double origin,
                 double scale) {
    v.resize(n_pad);
    for (std::size_t k = 0; k < n; ++k) v[k] = static_cast<T>((from[k] - origin) * scale);
    std::fill(v.begin() + n, v.end(), T(0));
  };
  fill(p.tx, nt_pad, b.tx.data(), nt, ox, L_inv), fill(p.ty, nt_pad, b.ty.data(), nt, oy, L_inv);
  fill(p.tz, nt_pad, b.tz.data(), nt, oz, L_inv);
  // The sources straight from where they are (SourceRange runs of the tree's buffer) into the
  // packed copy, the values fill() would give a gathered copy of them, a block of them at a
  // time: the kernel carries each target's vector sums from block to block (P2PBatch::carry),
  // so the blocks give the bits of one pass, and the copy a worker keeps is a block's size (a
  // group in a dense centre has many thousands of sources).
  constexpr std::size_t kSourceBlock = 4096;
  static_assert(kSourceBlock % simd::padding() == 0);
  const std::size_t blocks = std::max<std::size_t>(1, (src.n + kSourceBlock - 1) / kSourceBlock);
  const std::size_t block_pad = padded(std::min(src.n, kSourceBlock));
  const double M_inv = 1 / M;
  for (auto* v : {&p.sx, &p.sy, &p.sz, &p.sm}) v->resize(block_pad);
  if (src.h) p.sh.resize(block_pad), p.sh_inv.resize(block_pad);
  for (auto* v : {&p.ax, &p.ay, &p.az, &p.pot}) v->assign(nt_pad, T(0));
  if (blocks > 1) p.carry.resize(nt * 4 * simd::padding());
  simd::P2PBatch<T> batch{p.tx.data(), p.ty.data(), p.tz.data(), nt, p.sx.data(), p.sy.data(),
                          p.sz.data(), p.sm.data(), 0, kind, len.h * L_inv, len.h_inv * L,
                          inv_2rs * L, p.ax.data(), p.ay.data(), p.az.data(), p.pot.data()};
  if (src.h) {  // adaptive softening: the signed lengths in the same scale (padding: length 0)
    fill(p.th, nt_pad, b.th.data(), nt, 0.0, L_inv);
    batch.th = p.th.data(), batch.sh = p.sh.data(), batch.sh_inv = p.sh_inv.data();
  }
  for (std::size_t block = 0; block < blocks; ++block) {
    const std::size_t first = block * kSourceBlock, count = std::min(kSourceBlock, src.n - first);
    each_source(src, first, first + count, [&](std::size_t k, double x, double y, double z, double m, double h) {
      const std::size_t j = k - first;
      p.sx[j] = static_cast<T>((x - ox) * L_inv), p.sy[j] = static_cast<T>((y - oy) * L_inv);
      p.sz[j] = static_cast<T>((z - oz) * L_inv), p.sm[j] = static_cast<T>((m - 0.0) * M_inv);
      if (src.h) p.sh[j] = static_cast<T>((h - 0.0) * L_inv), p.sh_inv[j] = static_cast<T>(length_inv(h) * L);
    });
    const std::size_t count_pad = padded(count);
    for (auto* v : {&p.sx, &p.sy, &p.sz, &p.sm})
      std::fill(v->begin() + std::ptrdiff_t(count), v->begin() + std::ptrdiff_t(count_pad), T(0));
    if (src.h)
      for (auto* v : {&p.sh, &p.sh_inv})
        std::fill(v->begin() + std::ptrdiff_t(count), v->begin() + std::ptrdiff_t(count_pad), T(0));
    batch.n_sources = count_pad;
    batch.carry = blocks > 1 ? p.carry.data() : nullptr;
    batch.first_block = block == 0, batch.last_block = block + 1 == blocks;
    simd::gravity_p2p(batch);
  }
  const double a_scale = M * L_inv * L_inv, p_scale = M * L_inv;
  b.ax.resize(nt), b.ay.resize(nt), b.az.resize(nt), b.pot.resize(nt);
  for (std::size_t t = 0; t < nt; ++t) {
    b.ax[t] = a_scale * double(p.ax[t]), b.ay[t] = a_scale * double(p.ay[t]),
    b.az[t] = a_scale * double(p.az[t]);
    const double self =
        src.h ? with_softening(kind, [&](auto k) { return self_potential<decltype(k)>(std::fabs(b.th[t])); })
              : phi_self;
    b.pot[t] = p_scale * double(p.pot[t]) - b.tm[t] * self;
  }
  b.all.assign(b.shared.begin(), b.shared.end());
  b.all.insert(b.all.end(), b.own.begin(), b.own.end());
  b.all_shift.assign(b.shared_shift.begin(), b.shared_shift.end());
  b.all_shift.insert(b.all_shift.end(), b.own_shift.begin(), b.own_shift.end());
  if (b.all.empty()) return;
  if constexpr (scaled) {
    if (inv_2rs == 0) return m2p_float(b, p, order, nt, nt_pad, ox, oy, oz, L, group_extent);
  }
  auto& q = b.packed_double;
  auto copy = [nt_pad](AlignedVector<double>& v, const AlignedVector<double>& from) {
    v.assign(nt_pad, 0.0);
    std::copy(from.begin(), from.end(), v.begin());
  };
  copy(q.tx, b.tx), copy(q.ty, b.ty), copy(q.tz, b.tz), copy(q.ax, b.ax), copy(q.ay, b.ay), copy(q.az, b.az);
  copy(q.pot, b.pot);
  // nt, not nt_pad: the kernel works in whole vectors (reading into the padding), so one target
  // costs one vector, not padding() / lanes of them.
  simd::gravity_m2p(simd::M2PBatch<double>{q.tx.data(),
                                           q.ty.data(),
                                           q.tz.data(),
                                           nt,
                                           b.all.data(),
                                           b.all.size(),
                                           order,
                                           {0, 0, 0},
                                           b.all_shift.empty() ? nullptr : b.all_shift.data(),
                                           inv_2rs,
                                           q.ax.data(),
                                           q.ay.data(),
                                           q.az.data(),
                                           q.pot.data()});
  std::copy_n(q.ax.begin(), nt, b.ax.begin()), std::copy_n(q.ay.begin(), nt, b.ay.begin());
  std::copy_n(q.az.begin(), nt, b.az.begin()), std::copy_n(q.pot.begin(), nt, b.pot.begin());
}

}  // namespace

void run_interactions(Interactions& b, const Sources& src, const GravitySettings& set, int order,
                      SofteningLength len, double phi_self, double inv_2rs) {
  if (!simd::enabled()) return apply_for(set.softening, order)(b, contiguous(b, src), len, phi_self, inv_2rs);
  if (set.mixed_precision)
    apply_simd<float>(b, b.packed_float, src, set.softening, order, len, phi_self, inv_2rs);
  else
    apply_simd<double>(b, b.packed_double, src, set.softening, order, len, phi_self, inv_2rs);
}

namespace {

template <class Kernel>
ApplyFn apply_for_order(int order) {
  switch (order) {
    case 1:
      return &apply<Kernel, 1>;
    case 2:
      return &apply<Kernel, 2>;
    case 3:
      return &apply<Kernel, 3>;
    default:
      return &apply<Kernel, 4>;
  }
}

ApplyFn apply_for(SofteningKind kind, int order) {
  return with_softening(kind, [&](auto k) { return apply_for_order<decltype(k)>(order); });
}

}  // namespace

void OffloadBatch::clear() {
  for (auto* v : {&slot, &target_group, &source_first, &source_count, &multipole_first, &multipole_count}) v->clear();
  for (auto* v : {&tx, &ty, &tz, &tm, &sx, &sy, &sz, &sm}) v->clear();
  multipoles.clear();
}

void OffloadBatch::add_group(const Interactions& b, const Sources& src, int order) {
  const auto g = static_cast<std::uint32_t>(groups());
  slot.insert(slot.end(), b.slot.begin(), b.slot.end());
  target_group.insert(target_group.end(), b.slot.size(), g);
  tx.insert(tx.end(), b.tx.begin(), b.tx.end()), ty.insert(ty.end(), b.ty.begin(), b.ty.end());
  tz.insert(tz.end(), b.tz.begin(), b.tz.end()), tm.insert(tm.end(), b.tm.begin(), b.tm.end());
  source_first.push_back(static_cast<std::uint32_t>(sx.size()));
  source_count.push_back(static_cast<std::uint32_t>(src.n));
  each_source(src, [&](std::size_t, double x, double y, double z, double m, double) {
    sx.push_back(x), sy.push_back(y), sz.push_back(z), sm.push_back(m);
  });
  const auto record = std::size_t(offload::m2p_record_size(order));
  multipole_first.push_back(static_cast<std::uint32_t>(multipoles.size() / record));
  multipole_count.push_back(static_cast<std::uint32_t>(b.shared.size() + b.own.size()));
  for (const auto* list : {&b.shared, &b.own})
    for (const double* mp : *list) {
      multipoles.push_back(mp[PackedMultipole::mass]);
      multipoles.insert(multipoles.end(), mp + PackedMultipole::com, mp + PackedMultipole::com + 3);
      multipoles.insert(multipoles.end(), mp + PackedMultipole::traceless,
                        mp + PackedMultipole::traceless + moment_count(order));
    }
}

void OffloadBatch::run(Interactions& b, const GravitySettings& set, int order, SofteningLength len,
                       double phi_self) {
  const std::size_t nt = slot.size();
  for (auto* v : {&ax, &ay, &az, &pot}) v->assign(nt, 0.0);
  offload::gravity_p2p(offload::P2PBatch<double>{tx.data(), ty.data(), tz.data(), nt, target_group.data(),
                                                 sx.data(), sy.data(), sz.data(), sm.data(), sx.size(),
                                                 source_first.data(), source_count.data(), groups(),
                                                 set.softening, len.h, len.h_inv, ax.data(), ay.data(), az.data(),
                                                 pot.data()});
  if (!multipoles.empty())
    offload::gravity_m2p(offload::M2PBatch{tx.data(), ty.data(), tz.data(), nt, target_group.data(),
                                           multipoles.data(), multipoles.size() / std::size_t(offload::m2p_record_size(order)),
                                           multipole_first.data(),
                                           multipole_count.data(), groups(), order, ax.data(), ay.data(), az.data(),
                                           pot.data()});
  b.clear_targets();
  b.slot = slot;
  b.tm.assign(tm.begin(), tm.end());
  b.ax.assign(ax.begin(), ax.end()), b.ay.assign(ay.begin(), ay.end()), b.az.assign(az.begin(), az.end());
  b.pot.resize(nt);
  for (std::size_t t = 0; t < nt; ++t) b.pot[t] = pot[t] - tm[t] * phi_self;
}

}  // namespace banyan::gravity
