// SPH density (double lanes) and force (double or float lanes) loops on Highway vectors, compiled once per
// SIMD target (foreach_target.h) and dispatched at run time. Gather form: one target i at a time (broadcast),
// its neighbour candidates j in the lanes, lane sums at the end. The pair formulas are hydro::density_pair
// and hydro::force_pair, the scalar reference's own.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "simd/sph_kernels.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include "gravity/softening.h"
#include "hydro/kernels.h"
#include "hydro/sph_interactions.h"
#include "simd/hwy_ops-inl.h"
#include "simd/kernels.h"

HWY_BEFORE_NAMESPACE();
namespace banyan::simd {
namespace HWY_NAMESPACE {

using DD = hn::ScalableTag<double>;
using OD = HwyOps<DD>;
static_assert(PairOps<OD>);

/// Lanes j0 .. j0+N-1 that are real entries (below n) and not the target itself.
template <class D>
inline hn::Mask<D> valid_lanes(D d, std::size_t j0, std::size_t n, std::ptrdiff_t self) {
  auto m = hn::FirstN(d, n - j0);
  const std::ptrdiff_t k = self - static_cast<std::ptrdiff_t>(j0);
  if (k >= 0 && k < static_cast<std::ptrdiff_t>(hn::Lanes(d)))
    m = hn::AndNot(hn::Eq(hn::Iota(d, 0), hn::Set(d, static_cast<hn::TFromD<D>>(k))), m);
  return m;
}

template <class T, class K>
HWY_FLATTEN void density_loop(const SphDensityTarget& t, const SphNeighboursT<T>& nb, double out[6]) {
  using D = hn::ScalableTag<T>;
  using O = HwyOps<D>;
  const D d;
  const std::size_t N = hn::Lanes(d);
  const auto xi = hn::Set(d, T(t.x)), yi = hn::Set(d, T(t.y)), zi = hn::Set(d, T(t.z));
  const auto vxi = hn::Set(d, T(t.vx)), vyi = hn::Set(d, T(t.vy)), vzi = hn::Set(d, T(t.vz));
  const auto h_inv = hn::Set(d, T(t.h_inv));
  const double H = K::support_factor / t.h_inv;
  const auto H2 = hn::Set(d, T(H * H));
  auto s = hydro::DensitySums<O>::zero();
  for (std::size_t j = 0; j < nb.n; j += N) {
    const auto dx = hn::Sub(xi, hn::Load(d, nb.x + j));
    const auto dy = hn::Sub(yi, hn::Load(d, nb.y + j));
    const auto dz = hn::Sub(zi, hn::Load(d, nb.z + j));
    const auto r2 = hn::MulAdd(dx, dx, hn::MulAdd(dy, dy, hn::Mul(dz, dz)));
    const auto mask = hn::And(valid_lanes(d, j, nb.n, t.self), hn::Lt(r2, H2));
    if (hn::AllFalse(d, mask)) continue;
    hydro::density_pair<K, O>(dx, dy, dz, hn::Sub(vxi, hn::Load(d, nb.vx + j)),
                              hn::Sub(vyi, hn::Load(d, nb.vy + j)), hn::Sub(vzi, hn::Load(d, nb.vz + j)), r2,
                              hn::Load(d, nb.m + j), h_inv, mask, s);
  }
  out[0] += double(hn::GetLane(hn::SumOfLanes(d, s.rho)));
  out[1] += double(hn::GetLane(hn::SumOfLanes(d, s.rho_dh)));
  out[2] += double(hn::GetLane(hn::SumOfLanes(d, s.div_v)));
  out[3] += double(hn::GetLane(hn::SumOfLanes(d, s.curl_x)));
  out[4] += double(hn::GetLane(hn::SumOfLanes(d, s.curl_y)));
  out[5] += double(hn::GetLane(hn::SumOfLanes(d, s.curl_z)));
}

template <class T>
void density_any(hydro::Kernel kernel, int dim, const SphDensityTarget& t, const SphNeighboursT<T>& nb,
                 double out[6]) {
  hydro::dispatch_kernel(kernel, dim, [&](auto k) { density_loop<T, decltype(k)>(t, nb, out); });
}
void density_double(hydro::Kernel kernel, int dim, const SphDensityTarget& t, const SphNeighbours& nb,
                    double out[6]) {
  density_any(kernel, dim, t, nb, out);
}
void density_float(hydro::Kernel kernel, int dim, const SphDensityTarget& t, const SphNeighboursT<float>& nb,
                   double out[6]) {
  density_any(kernel, dim, t, nb, out);
}

template <class T, class K, hydro::Conduction C>
HWY_FLATTEN void force_loop(double beta, double alpha_u, const SphForceTarget& t, const SphNeighboursT<T>& nb,
                            SphForceResult& out) {
  using D = hn::ScalableTag<T>;
  using O = HwyOps<D>;
  const D d;
  const std::size_t N = hn::Lanes(d);
  const auto xi = hn::Set(d, T(t.x)), yi = hn::Set(d, T(t.y)), zi = hn::Set(d, T(t.z));
  const auto vxi = hn::Set(d, T(t.vx)), vyi = hn::Set(d, T(t.vy)), vzi = hn::Set(d, T(t.vz));
  hydro::ForceParticle<O> pi;
  pi.h_inv = hn::Set(d, T(t.h_inv));
  pi.pressure_term = hn::Set(d, T(t.pressure_term));
  pi.rho = hn::Set(d, T(t.rho));
  pi.pressure = hn::Set(d, T(t.pressure));
  pi.sound_speed = hn::Set(d, T(t.sound_speed));
  pi.viscosity = hn::Set(d, T(t.viscosity));
  pi.u = hn::Set(d, T(t.u));
  pi.gravity_term = hn::Set(d, T(t.gravity_term));
  pi.conduction_alpha = hn::Set(d, T(t.conduction_alpha));
  constexpr bool kSwitched = C == hydro::Conduction::switched;
  // Pairs within max(H_i, H_j): (H_i h_inv_j)^2 > (r h_inv_j)^2 or r2 < H_i^2, with no division.
  const double Hi = K::support_factor / t.h_inv;
  const auto Hi2 = hn::Set(d, T(Hi * Hi)), gamma2 = hn::Set(d, T(K::support_factor * K::support_factor));
  auto ax = hn::Zero(d), ay = hn::Zero(d), az = hn::Zero(d), du = hn::Zero(d);
  auto v_sig = hn::Zero(d), min_bin = hn::Set(d, T(out.min_bin));
  auto laplace_u = hn::Zero(d), viscosity_max = hn::Zero(d);
  for (std::size_t j = 0; j < nb.n; j += N) {
    const auto dx = hn::Sub(xi, hn::Load(d, nb.x + j));
    const auto dy = hn::Sub(yi, hn::Load(d, nb.y + j));
    const auto dz = hn::Sub(zi, hn::Load(d, nb.z + j));
    const auto r2 = hn::MulAdd(dx, dx, hn::MulAdd(dy, dy, hn::Mul(dz, dz)));
    hydro::ForceParticle<O> pj;
    pj.h_inv = hn::Load(d, nb.h_inv + j);
    const auto within_j = hn::Lt(hn::Mul(r2, hn::Mul(pj.h_inv, pj.h_inv)), gamma2);
    const auto mask = hn::And(valid_lanes(d, j, nb.n, t.self), hn::Or(hn::Lt(r2, Hi2), within_j));
    if (hn::AllFalse(d, mask)) continue;
    pj.pressure_term = hn::Load(d, nb.pressure_term + j);
    pj.rho = hn::Load(d, nb.rho + j);
    pj.pressure = hn::Load(d, nb.pressure + j);
    pj.sound_speed = hn::Load(d, nb.sound_speed + j);
    pj.viscosity = hn::Load(d, nb.viscosity + j);
    pj.u = hn::Load(d, nb.u + j);
    pj.gravity_term = nb.gravity_term ? hn::Load(d, nb.gravity_term + j) : hn::Zero(d);
    if constexpr (kSwitched) pj.conduction_alpha = hn::Load(d, nb.conduction_alpha + j);
    const auto f = hydro::force_pair<K, C, O>(
        dx, dy, dz, hn::Sub(vxi, hn::Load(d, nb.vx + j)), hn::Sub(vyi, hn::Load(d, nb.vy + j)),
        hn::Sub(vzi, hn::Load(d, nb.vz + j)), r2, pi, pj, beta, alpha_u, mask);
    const auto m = hn::IfThenElseZero(mask, hn::Load(d, nb.m + j));
    const auto m_acc = hn::Mul(m, f.acc);
    ax = hn::NegMulAdd(m_acc, dx, ax);
    ay = hn::NegMulAdd(m_acc, dy, ay);
    az = hn::NegMulAdd(m_acc, dz, az);
    du = hn::MulAdd(m, f.du_i_unit, du);
    v_sig = hn::Max(v_sig, f.v_signal);
    min_bin = hn::IfThenElse(mask, hn::Min(min_bin, hn::Load(d, nb.bin + j)), min_bin);
    if constexpr (kSwitched) {
      laplace_u = hn::MulAdd(m, f.laplace_u_i_unit, laplace_u);
      viscosity_max = hn::Max(viscosity_max, hn::IfThenElseZero(mask, pj.viscosity));
    }
  }
  out.ax += double(hn::GetLane(hn::SumOfLanes(d, ax)));
  out.ay += double(hn::GetLane(hn::SumOfLanes(d, ay)));
  out.az += double(hn::GetLane(hn::SumOfLanes(d, az)));
  out.du_dt += double(hn::GetLane(hn::SumOfLanes(d, du)));
  // The incoming maximum stays as it was unless a pair exceeds it (v_signal >= 0 per lane).
  out.v_signal = std::max(out.v_signal, double(hn::GetLane(hn::MaxOfLanes(d, v_sig))));
  out.min_bin = double(hn::GetLane(hn::MinOfLanes(d, min_bin)));
  if constexpr (kSwitched) {
    out.laplace_u += double(hn::GetLane(hn::SumOfLanes(d, laplace_u)));
    out.viscosity_max = std::max(out.viscosity_max, double(hn::GetLane(hn::MaxOfLanes(d, viscosity_max))));
  }
}

HWY_FLATTEN std::size_t candidates(const SphCandidateQuery& q, std::uint64_t* out) {
  const DD d;
  const std::size_t N = hn::Lanes(d);
  const auto sx = hn::Set(d, q.shift[0]), sy = hn::Set(d, q.shift[1]), sz = hn::Set(d, q.shift[2]);
  std::size_t count = 0, k = 0;
  // The passing lanes' indices from the mask's bits, one per set bit: Highway 1.0's
  // CompressStore of 64-bit lanes on AVX2 copied its permutation table to the stack at every
  // call (a third of this loop's time there).
  std::uint8_t bits[8] = {};
  for (; k + N <= q.n; k += N) {
    const std::size_t j = q.first + k;
    const auto pass = hydro::within_reach<OD>(
        hn::Add(hn::LoadU(d, q.x + j), sx), hn::Add(hn::LoadU(d, q.y + j), sy),
        hn::Add(hn::LoadU(d, q.z + j), sz), hn::LoadU(d, q.h + j), q.lo, q.hi, q.reach, q.support_factor);
    hn::StoreMaskBits(d, pass, bits);
    std::uint64_t set = 0;
    for (std::size_t b = 0; b < (N + 7) / 8; ++b) set |= std::uint64_t(bits[b]) << (8 * b);
    for (; set; set &= set - 1) out[count++] = j + std::size_t(__builtin_ctzll(set));
  }
  for (; k < q.n; ++k) {  // the tail: the same formula on scalars
    const std::size_t j = q.first + k;
    if (hydro::within_reach<ScalarOps<double>>(q.x[j] + q.shift[0], q.y[j] + q.shift[1], q.z[j] + q.shift[2],
                                               q.h[j], q.lo, q.hi, q.reach, q.support_factor))
      out[count++] = j;
  }
  return count;
}

HWY_FLATTEN double limiter_min_bin(const LimiterActives& a, double x, double y, double z, double support_j,
                                   double below) {
  const DD d;
  const std::size_t N = hn::Lanes(d);
  const auto xj = hn::Set(d, x), yj = hn::Set(d, y), zj = hn::Set(d, z), sj = hn::Set(d, support_j);
  auto best = hn::Set(d, below);
  for (std::size_t k = 0; k < a.n; k += N) {  // padding lanes carry bin +inf: never below
    best = hydro::limiter_min_bin<OD>(hn::Sub(hn::Load(d, a.x + k), xj), hn::Sub(hn::Load(d, a.y + k), yj),
                                      hn::Sub(hn::Load(d, a.z + k), zj), hn::Load(d, a.support + k), sj,
                                      hn::Load(d, a.bin + k), best);
  }
  return hn::GetLane(hn::MinOfLanes(d, best));
}

template <class K>
HWY_FLATTEN double softening_loop(const SofteningTarget& t, const SphNeighbours& nb) {
  const DD d;
  const std::size_t N = hn::Lanes(d);
  const auto xi = hn::Set(d, t.x), yi = hn::Set(d, t.y), zi = hn::Set(d, t.z);
  const auto H = hn::Set(d, t.H), H_inv = hn::Set(d, 1 / t.H), H2 = hn::Set(d, t.H * t.H);
  auto sum = hn::Zero(d);
  for (std::size_t j = 0; j < nb.n; j += N) {
    const auto dx = hn::Sub(xi, hn::Load(d, nb.x + j));
    const auto dy = hn::Sub(yi, hn::Load(d, nb.y + j));
    const auto dz = hn::Sub(zi, hn::Load(d, nb.z + j));
    const auto r2 = hn::MulAdd(dx, dx, hn::MulAdd(dy, dy, hn::Mul(dz, dz)));
    const auto mask = hn::And(valid_lanes(d, j, nb.n, t.self), hn::Lt(r2, H2));
    if (hn::AllFalse(d, mask)) continue;
    const auto term = gravity::softening_dh_term<OD>(K{}, r2, H, H_inv);
    sum = hn::MulAdd(hn::IfThenElseZero(mask, hn::Load(d, nb.m + j)), term, sum);
  }
  return hn::GetLane(hn::SumOfLanes(d, sum));
}

double softening_dh(gravity::SofteningKind kernel, const SofteningTarget& t, const SphNeighbours& nb) {
  switch (kernel) {
    case gravity::SofteningKind::spline:
      return softening_loop<gravity::CubicSpline>(t, nb);
    case gravity::SofteningKind::wendland_c2:
      return softening_loop<gravity::WendlandC2>(t, nb);
    case gravity::SofteningKind::plummer:
      break;
  }
  throw std::logic_error("softening_dh_sum: adaptive softening needs a compact kernel");
}

template <class T>
void force_any(hydro::Kernel kernel, int dim, hydro::Conduction conduction, double beta, double alpha_u,
               const SphForceTarget& t, const SphNeighboursT<T>& nb, SphForceResult& out) {
  hydro::dispatch_kernel(kernel, dim, [&](auto k) {
    hydro::dispatch_conduction(conduction, [&](auto c) {
      force_loop<T, decltype(k), decltype(c)::value>(beta, alpha_u, t, nb, out);
    });
  });
}
void force_double(hydro::Kernel kernel, int dim, hydro::Conduction conduction, double beta, double alpha_u,
                  const SphForceTarget& t, const SphNeighbours& nb, SphForceResult& out) {
  force_any(kernel, dim, conduction, beta, alpha_u, t, nb, out);
}
void force_float(hydro::Kernel kernel, int dim, hydro::Conduction conduction, double beta, double alpha_u,
                 const SphForceTarget& t, const SphNeighboursT<float>& nb, SphForceResult& out) {
  force_any(kernel, dim, conduction, beta, alpha_u, t, nb, out);
}

}  // namespace HWY_NAMESPACE
}  // namespace banyan::simd
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace banyan::simd {

HWY_EXPORT(density_double);
HWY_EXPORT(density_float);
HWY_EXPORT(candidates);
HWY_EXPORT(force_double);
HWY_EXPORT(force_float);
HWY_EXPORT(limiter_min_bin);
HWY_EXPORT(softening_dh);

double softening_dh_sum(gravity::SofteningKind kernel, const SofteningTarget& i, const SphNeighbours& j) {
  return HWY_DYNAMIC_DISPATCH(softening_dh)(kernel, i, j);
}

double sph_limiter_min_bin(const LimiterActives& a, double x, double y, double z, double support_j,
                           double below) {
  return HWY_DYNAMIC_DISPATCH(limiter_min_bin)(a, x, y, z, support_j, below);
}

void sph_density(hydro::Kernel kernel, int dim, const SphDensityTarget& i, const SphNeighbours& j,
                 double out[6]) {
  HWY_DYNAMIC_DISPATCH(density_double)(kernel, dim, i, j, out);
}

void sph_density(hydro::Kernel kernel, int dim, const SphDensityTarget& i, const SphNeighboursT<float>& j,
                 double out[6]) {
  HWY_DYNAMIC_DISPATCH(density_float)(kernel, dim, i, j, out);
}

std::size_t sph_candidates(const SphCandidateQuery& q, std::uint64_t* out) {
  return HWY_DYNAMIC_DISPATCH(candidates)(q, out);
}

void sph_force(hydro::Kernel kernel, int dim, hydro::Conduction conduction, double beta, double conduction_alpha,
               const SphForceTarget& i, const SphNeighbours& j, SphForceResult& out) {
  HWY_DYNAMIC_DISPATCH(force_double)(kernel, dim, conduction, beta, conduction_alpha, i, j, out);
}

void sph_force(hydro::Kernel kernel, int dim, hydro::Conduction conduction, double beta, double conduction_alpha,
               const SphForceTarget& i, const SphNeighboursT<float>& j, SphForceResult& out) {
  HWY_DYNAMIC_DISPATCH(force_float)(kernel, dim, conduction, beta, conduction_alpha, i, j, out);
}

}  // namespace banyan::simd
#endif  // HWY_ONCE
