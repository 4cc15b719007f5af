// Gravity P2P and M2P loops on Highway vectors: this file is compiled once per SIMD target
// (foreach_target.h) and the best one is picked at run time (HWY_DYNAMIC_DISPATCH).
//  - P2P: targets one at a time (broadcast), sources in the lanes, lane sums at the end;
//  - M2P: targets in the lanes, one multipole broadcast at a time (no reduction).
// The pair formulas are gravity::p2p and gravity::m2p, the scalar reference's own.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "simd/gravity_kernels.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include "gravity/multipole.h"
#include "gravity/p2p.h"
#include "simd/hwy_ops-inl.h"
#include "simd/kernels.h"

HWY_BEFORE_NAMESPACE();
namespace banyan::simd {
namespace HWY_NAMESPACE {

/// P2P of every target over every source. Adaptive softening (b.sh; compact kernels, open
/// boxes): a gas target (th > 0) takes p2p_adaptive with the sources' lengths, a collisionless
/// one p2p at its fixed length -th.
template <class T, class Kernel, bool Short>
HWY_FLATTEN void p2p_loop(const P2PBatch<T>& b) {
  const hn::ScalableTag<T> d;
  using O = HwyOps<hn::ScalableTag<T>>;
  static_assert(gravity::GravityOps<O>);
  const std::size_t N = hn::Lanes(d);
  const auto h = hn::Set(d, static_cast<T>(b.h)), h_inv = hn::Set(d, static_cast<T>(b.h_inv));
  const auto inv_2rs = hn::Set(d, static_cast<T>(b.inv_2rs));
  for (std::size_t t = 0; t < b.n_targets; ++t) {
    const auto xi = hn::Set(d, b.tx[t]), yi = hn::Set(d, b.ty[t]), zi = hn::Set(d, b.tz[t]);
    T* carry = b.carry ? b.carry + t * 4 * padding() : nullptr;
    const bool resume = carry && !b.first_block;
    auto ax = resume ? hn::LoadU(d, carry) : hn::Zero(d), ay = resume ? hn::LoadU(d, carry + padding()) : hn::Zero(d),
         az = resume ? hn::LoadU(d, carry + 2 * padding()) : hn::Zero(d),
         pot = resume ? hn::LoadU(d, carry + 3 * padding()) : hn::Zero(d);
    // pair(dx, dy, dz, m_j, j) for every source vector j.
    auto sources = [&](auto&& pair) {
      for (std::size_t j = 0; j < b.n_sources; j += N) {
        const auto dx = hn::Sub(xi, hn::Load(d, b.sx + j));
        const auto dy = hn::Sub(yi, hn::Load(d, b.sy + j));
        const auto dz = hn::Sub(zi, hn::Load(d, b.sz + j));
        pair(dx, dy, dz, hn::Load(d, b.sm + j), j);
      }
    };
    if constexpr (Short) {
      sources([&](auto dx, auto dy, auto dz, auto m, std::size_t) {
        gravity::p2p_short<O, Kernel>(dx, dy, dz, m, h, h_inv, inv_2rs, ax, ay, az, pot);
      });
    } else if (!b.sh) {
      sources([&](auto dx, auto dy, auto dz, auto m, std::size_t) {
        gravity::p2p<O, Kernel>(dx, dy, dz, m, h, h_inv, ax, ay, az, pot);
      });
    } else if constexpr (Kernel::kCompact) {
      const T hi = b.th[t], len = hi > 0 ? hi : -hi;
      const auto h_t = hn::Set(d, len), h_t_inv = hn::Set(d, len == 0 ? T(0) : T(1) / len);
      if (hi > 0)
        sources([&](auto dx, auto dy, auto dz, auto m, std::size_t j) {
          gravity::p2p_adaptive<O, Kernel>(dx, dy, dz, m, h_t, h_t_inv, hn::Load(d, b.sh + j),
                                           hn::Load(d, b.sh_inv + j), ax, ay, az, pot);
        });
      else
        sources([&](auto dx, auto dy, auto dz, auto m, std::size_t) {
          gravity::p2p<O, Kernel>(dx, dy, dz, m, h_t, h_t_inv, ax, ay, az, pot);
        });
    }
    if (carry && !b.last_block) {
      hn::StoreU(ax, d, carry), hn::StoreU(ay, d, carry + padding()), hn::StoreU(az, d, carry + 2 * padding());
      hn::StoreU(pot, d, carry + 3 * padding());
      continue;
    }
    b.ax[t] += hn::GetLane(hn::SumOfLanes(d, ax));
    b.ay[t] += hn::GetLane(hn::SumOfLanes(d, ay));
    b.az[t] += hn::GetLane(hn::SumOfLanes(d, az));
    b.pot[t] += hn::GetLane(hn::SumOfLanes(d, pot));
  }
}

template <class T, bool Short>
void p2p_kernel(const P2PBatch<T>& b) {
  switch (b.softening) {
    case gravity::SofteningKind::spline:
      return p2p_loop<T, gravity::CubicSpline, Short>(b);
    case gravity::SofteningKind::wendland_c2:
      return p2p_loop<T, gravity::WendlandC2, Short>(b);
    case gravity::SofteningKind::plummer:
      return p2p_loop<T, gravity::Plummer, Short>(b);
  }
}

template <class T>
void p2p_any(const P2PBatch<T>& b) {
  if (b.inv_2rs > 0)
    p2p_kernel<T, true>(b);
  else
    p2p_kernel<T, false>(b);
}

void p2p_double(const P2PBatch<double>& b) { p2p_any(b); }
void p2p_float(const P2PBatch<float>& b) { p2p_any(b); }

template <class T, int P, bool Short>
HWY_FLATTEN void m2p_loop(const M2PBatch<T>& b) {
  const hn::ScalableTag<T> d;
  using O = HwyOps<hn::ScalableTag<T>>;
  const std::size_t N = hn::Lanes(d);
  const auto inv_2rs = hn::Set(d, static_cast<T>(b.inv_2rs));
  for (std::size_t k = 0; k < b.n_multipoles; ++k) {
    const double* packed = b.multipoles[k];
    const gravity::PackedView mp = gravity::packed_view(packed, P);
    const double* com = packed + gravity::PackedMultipole::com;
    // The expansion centre (at its image) relative to the targets' origin, rounded once to T.
    const std::array<double, 3> shift = b.shifts ? b.shifts[k] : std::array<double, 3>{0, 0, 0};
    const auto cx = hn::Set(d, static_cast<T>(com[0] + shift[0] - b.origin[0]));
    const auto cy = hn::Set(d, static_cast<T>(com[1] + shift[1] - b.origin[1]));
    const auto cz = hn::Set(d, static_cast<T>(com[2] + shift[2] - b.origin[2]));
    for (std::size_t t = 0; t < b.n_targets; t += N) {
      auto ax = hn::Load(d, b.ax + t), ay = hn::Load(d, b.ay + t), az = hn::Load(d, b.az + t),
           pot = hn::Load(d, b.pot + t);
      if constexpr (Short)
        gravity::m2p_short<O, P>(mp, hn::Sub(hn::Load(d, b.tx + t), cx), hn::Sub(hn::Load(d, b.ty + t), cy),
                                 hn::Sub(hn::Load(d, b.tz + t), cz), inv_2rs, ax, ay, az, pot);
      else
        gravity::m2p<O, P>(mp, hn::Sub(hn::Load(d, b.tx + t), cx), hn::Sub(hn::Load(d, b.ty + t), cy),
                           hn::Sub(hn::Load(d, b.tz + t), cz), ax, ay, az, pot);
      hn::Store(ax, d, b.ax + t), hn::Store(ay, d, b.ay + t), hn::Store(az, d, b.az + t);
      hn::Store(pot, d, b.pot + t);
    }
  }
}

template <int P>
HWY_FLATTEN void m2p_compact_loop(const M2PCompactBatch& b) {
  const hn::ScalableTag<float> d;
  using O = HwyOps<hn::ScalableTag<float>>;
  const std::size_t N = hn::Lanes(d);
  // Targets outside, multipoles inside: the accumulators stay in registers (a group's targets
  // are a few vectors; its multipoles hundreds).
  for (std::size_t t = 0; t < b.n_targets; t += N) {
    const auto tx = hn::Load(d, b.tx + t), ty = hn::Load(d, b.ty + t), tz = hn::Load(d, b.tz + t);
    auto ax = hn::Load(d, b.ax + t), ay = hn::Load(d, b.ay + t), az = hn::Load(d, b.az + t),
         pot = hn::Load(d, b.pot + t);
    for (std::size_t k = 0; k < b.n_multipoles; ++k) {
      const float* m = b.moments + k * b.stride;
      const gravity::CompactMoments mp{m[0], m + 4};
      gravity::m2p<O, P>(mp, hn::Sub(tx, hn::Set(d, m[1])), hn::Sub(ty, hn::Set(d, m[2])),
                         hn::Sub(tz, hn::Set(d, m[3])), ax, ay, az, pot);
    }
    hn::Store(ax, d, b.ax + t), hn::Store(ay, d, b.ay + t), hn::Store(az, d, b.az + t);
    hn::Store(pot, d, b.pot + t);
  }
}

void m2p_compact(const M2PCompactBatch& b) {
  gravity::dispatch_order(b.order, [&](auto p) { m2p_compact_loop<decltype(p)::value>(b); });
}

template <class T, bool Short>
void m2p_kernel(const M2PBatch<T>& b) {
  gravity::dispatch_order(b.order, [&](auto p) { m2p_loop<T, decltype(p)::value, Short>(b); });
}

template <class T>
void m2p_any(const M2PBatch<T>& b) {
  if (b.inv_2rs > 0)
    m2p_kernel<T, true>(b);
  else
    m2p_kernel<T, false>(b);
}

void m2p_double(const M2PBatch<double>& b) { m2p_any(b); }
void m2p_float(const M2PBatch<float>& b) { m2p_any(b); }

}  // namespace HWY_NAMESPACE
}  // namespace banyan::simd
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace banyan::simd {

HWY_EXPORT(p2p_double);
HWY_EXPORT(p2p_float);
HWY_EXPORT(m2p_double);
HWY_EXPORT(m2p_float);
HWY_EXPORT(m2p_compact);

void gravity_p2p(const P2PBatch<double>& b) { HWY_DYNAMIC_DISPATCH(p2p_double)(b); }
void gravity_p2p(const P2PBatch<float>& b) { HWY_DYNAMIC_DISPATCH(p2p_float)(b); }
void gravity_m2p(const M2PBatch<double>& b) { HWY_DYNAMIC_DISPATCH(m2p_double)(b); }
void gravity_m2p(const M2PBatch<float>& b) { HWY_DYNAMIC_DISPATCH(m2p_float)(b); }
void gravity_m2p(const M2PCompactBatch& b) { HWY_DYNAMIC_DISPATCH(m2p_compact)(b); }

}  // namespace banyan::simd
#endif  // HWY_ONCE
