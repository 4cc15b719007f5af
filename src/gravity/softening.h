// Gravitational softening: potential and force of one softened point mass, as select-based pair
// formulas over an Ops policy (base/scalar_ops.h), shared by P2P (gravity/p2p.h), simd/ and offload/.
//
// Conventions of every gravity formula:
//  - G is not applied: the engine multiplies accelerations and potentials by G once per particle.
//  - dx = x_i - x_j points from the source j to the target i, and r2 = |dx|^2.
//  - A kernel gives, per unit source mass, the potential phi(r) <= 0 and the force factor
//    f(r) = phi'(r) / r >= 0:   Phi_i += m_j phi(r),   a_i += -m_j f(r) dx.
//  - Beyond a compact kernel's support the very same Newtonian expressions are used
//    (phi = -1/r, f = 1/r^3), so the result is Newtonian to the last bit there.
//  - No NaN or infinity from coincident points: 1/r comes from a masked safe r2, so at r = 0
//    phi = phi(0) is finite and f is finite, giving a force of exactly 0 (f * 0). With zero
//    softening and r = 0 both are 0 (the pair is ignored).
//
// Plummer-equivalent softening. Gravity:softening_length is the Plummer epsilon for all three
// kernels; each kernel's length h is set so that its central potential equals that of a Plummer
// sphere, phi(0) = -1/epsilon:
//  - plummer:     h = epsilon, phi = -1/sqrt(r^2 + epsilon^2) everywhere (never exactly Newtonian;
//                 1 - |phi| r = epsilon^2 / (2 r^2) + O(r^-4) far away);
//  - spline:      support h = 2.8 epsilon, phi(0) = -2.8 / h (Springel 2005, MNRAS 364, 1105, eq. 4);
//  - wendland_c2: support H = 3 epsilon, phi(0) = -3 / H (Schaller et al. 2024, MNRAS 530, 2378,
//                 section on gravitational softening).
#pragma once

#include <cmath>
#include <concepts>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>
#include <utility>

#include "base/scalar_ops.h"

namespace banyan::gravity {

/// The softening kernels of Gravity:softening.
enum class SofteningKind { plummer, spline, wendland_c2 };

/// Plummer softening: the potential of a Plummer (1911) sphere of scale length epsilon.
struct Plummer {
  static constexpr SofteningKind kind = SofteningKind::plummer;
  static constexpr bool kCompact = false;
  static constexpr double kLengthPerEpsilon = 1.0;  ///< h = epsilon (scale length, no support)
};
/// Cubic-spline softening of GADGET-2 (Springel 2005, eq. 4; Monaghan & Lattanzio 1985 kernel).
struct CubicSpline {
  static constexpr SofteningKind kind = SofteningKind::spline;
  static constexpr bool kCompact = true;
  static constexpr double kLengthPerEpsilon = 2.8;  ///< support h = 2.8 epsilon
};
/// Wendland (1995) C2 softening of SWIFT (Schaller et al. 2024).
struct WendlandC2 {
  static constexpr SofteningKind kind = SofteningKind::wendland_c2;
  static constexpr bool kCompact = true;
  static constexpr double kLengthPerEpsilon = 3.0;  ///< support H = 3 epsilon
};

/// Name of a kernel as Gravity:softening spells it.
inline const char* softening_name(SofteningKind k) {
  switch (k) {
    case SofteningKind::plummer:
      return "plummer";
    case SofteningKind::spline:
      return "spline";
    case SofteningKind::wendland_c2:
      return "wendland_c2";
  }
  return "?";
}

/// Kernel named by Gravity:softening (plummer|spline|wendland_c2); throws std::invalid_argument.
inline SofteningKind softening_from_name(std::string_view name) {
  for (auto k : {SofteningKind::plummer, SofteningKind::spline, SofteningKind::wendland_c2})
    if (name == softening_name(k)) return k;
  throw std::invalid_argument("unknown softening kernel '" + std::string(name) + "'");
}

/// Calls f(Plummer{}), f(CubicSpline{}) or f(WendlandC2{}): one runtime choice outside the loops.
template <class F>
decltype(auto) with_softening(SofteningKind k, F&& f) {
  switch (k) {
    case SofteningKind::spline:
      return std::forward<F>(f)(CubicSpline{});
    case SofteningKind::wendland_c2:
      return std::forward<F>(f)(WendlandC2{});
    case SofteningKind::plummer:
      break;
  }
  return std::forward<F>(f)(Plummer{});
}

/// A kernel's length h (Plummer: epsilon; compact kernels: support) and 1/h, from the Plummer epsilon.
/// epsilon = 0 gives h = h_inv = 0: every formula is then Newtonian.
struct SofteningLength {
  double h = 0;
  double h_inv = 0;
};

/// Kernel length of `kind` for the Plummer-equivalent softening `epsilon` (see the file comment).
inline SofteningLength softening_length(SofteningKind kind, double epsilon) {
  const double ratio = with_softening(kind, [](auto k) { return decltype(k)::kLengthPerEpsilon; });
  const double h = ratio * epsilon;
  return {h, h > 0 ? 1.0 / h : 0.0};
}

/// Radius beyond which `kind` is exactly Newtonian (infinity for Plummer).
inline double softening_support(SofteningKind kind, double epsilon) {
  if (kind == SofteningKind::plummer) return epsilon > 0 ? std::numeric_limits<double>::infinity() : 0.0;
  return softening_length(kind, epsilon).h;
}

/// What the gravity formulas use of an Ops policy: PairOps plus the members below (all in
/// ScalarOps; HwyOps in simd/ must provide them too).
template <class Ops>
concept GravityOps = PairOps<Ops> && requires(typename Ops::V a, typename Ops::M m) {
  { Ops::zero() } -> std::same_as<typename Ops::V>;
  { Ops::mul(a, a) } -> std::same_as<typename Ops::V>;
  { Ops::neg(a) } -> std::same_as<typename Ops::V>;
  { Ops::gt(a, a) } -> std::same_as<typename Ops::M>;
  { Ops::if_then_else_zero(m, a) } -> std::same_as<typename Ops::V>;
  { Ops::any(m) } -> std::same_as<bool>;
};
static_assert(GravityOps<ScalarOps<float>> && GravityOps<ScalarOps<double>>);

namespace detail {
/// 1/sqrt(r2) where r2 > 0 and 0 where r2 == 0, never evaluating 1/sqrt(0).
template <class Ops>
inline typename Ops::V safe_rsqrt(typename Ops::V r2) {
  const auto positive = Ops::gt(r2, Ops::zero());
  return Ops::if_then_else_zero(positive, Ops::rsqrt(Ops::select(positive, r2, Ops::set(1.0))));
}

/// What both compact kernels start from: 1/r, 1/r^3, u = r/h, u^2 and 1/h^3.
template <class Ops>
struct CompactScales {
  typename Ops::V r_inv, r_inv3, u, u2, h_inv3;
};
template <class Ops>
inline CompactScales<Ops> compact_scales(typename Ops::V r2, typename Ops::V h_inv) {
  using O = Ops;
  const auto r_inv = safe_rsqrt<O>(r2);
  const auto u = O::mul(O::mul(r2, r_inv), h_inv);
  return {r_inv, O::mul(O::mul(r_inv, r_inv), r_inv), u, O::mul(u, u), O::mul(O::mul(h_inv, h_inv), h_inv)};
}
}  // namespace detail

/// Plummer kernel: phi = -(r^2 + h^2)^(-1/2), f = (r^2 + h^2)^(-3/2), h = epsilon (h_inv unused).
template <class Ops>
inline void softened_kernel(Plummer, typename Ops::V r2, typename Ops::V h, typename Ops::V /*h_inv*/,
                            typename Ops::V& phi, typename Ops::V& f) {
  const auto s_inv = detail::safe_rsqrt<Ops>(Ops::mul_add(h, h, r2));
  phi = Ops::neg(s_inv);
  f = Ops::mul(Ops::mul(s_inv, s_inv), s_inv);
}

/// GADGET-2 cubic-spline kernel, support h = 2.8 epsilon, u = r/h (Springel 2005, eq. 4). From the
/// density rho/m = 8/(pi h^3) {1 - 6u^2 + 6u^3 (u < 1/2); 2(1-u)^3 (1/2 <= u < 1)} by Poisson's
/// equation (as in Springel, Yoshida & White 2001, New Astron. 6, 79):
///   u < 1/2:      phi = (1/h) (-14/5 + 16/3 u^2 - 48/5 u^4 + 32/5 u^5),
///                 f   = (1/h^3) (32/3 - 192/5 u^2 + 32 u^3);
///   1/2 <= u < 1: phi = (1/h) (-16/5 + 32/3 u^2 - 16 u^3 + 48/5 u^4 - 32/15 u^5) + 1/(15 r),
///                 f   = (1/h^3) (64/3 - 48 u + 192/5 u^2 - 32/3 u^3) - 1/(15 r^3);
///   u >= 1:       Newtonian. The 1/(15u) terms use 1/r, so no division by u.
template <class Ops>
inline void softened_kernel(CubicSpline, typename Ops::V r2, typename Ops::V h, typename Ops::V h_inv,
                            typename Ops::V& phi, typename Ops::V& f) {
  using O = Ops;
  const auto [r_inv, r_inv3, u, u2, h_inv3] = detail::compact_scales<O>(r2, h_inv);
  phi = O::neg(r_inv);
  f = r_inv3;
  // Most P2P pairs of a tree walk lie beyond the support: the polynomials only where a lane needs them.
  const auto inside = O::lt(r2, O::mul(h, h));
  if (!O::any(inside)) return;
  // Inner segment, u < 1/2 (Horner in u^2 and u).
  const auto phi_in = O::mul(
      h_inv,
      O::mul_add(u2,
                 O::mul_add(u2, O::mul_add(O::set(32.0 / 5.0), u, O::set(-48.0 / 5.0)), O::set(16.0 / 3.0)),
                 O::set(-14.0 / 5.0)));
  const auto f_in =
      O::mul(h_inv3, O::mul_add(u2, O::mul_add(O::set(32.0), u, O::set(-192.0 / 5.0)), O::set(32.0 / 3.0)));
  // Outer segment, 1/2 <= u < 1.
  const auto poly_out = O::mul_add(
      u2,
      O::mul_add(u, O::mul_add(u, O::mul_add(O::set(-32.0 / 15.0), u, O::set(48.0 / 5.0)), O::set(-16.0)),
                 O::set(32.0 / 3.0)),
      O::set(-16.0 / 5.0));
  const auto phi_out = O::mul_add(h_inv, poly_out, O::mul(O::set(1.0 / 15.0), r_inv));
  const auto f_poly_out =
      O::mul_add(u, O::mul_add(u, O::mul_add(O::set(-32.0 / 3.0), u, O::set(192.0 / 5.0)), O::set(-48.0)),
                 O::set(64.0 / 3.0));
  const auto f_out = O::neg_mul_add(O::set(1.0 / 15.0), r_inv3, O::mul(h_inv3, f_poly_out));
  const auto inner = O::lt(u, O::set(0.5));
  phi = O::select(inside, O::select(inner, phi_in, phi_out), phi);
  f = O::select(inside, O::select(inner, f_in, f_out), f);
}

/// Wendland C2 kernel of SWIFT, support H = 3 epsilon, u = r/H (Schaller et al. 2024): from the
/// density rho/m = 21/(2 pi H^3) (1-u)^4 (1+4u),
///   u < 1: phi = (1/H) (3u^7 - 15u^6 + 28u^5 - 21u^4 + 7u^2 - 3),
///          f   = (1/H^3) (21u^5 - 90u^4 + 140u^3 - 84u^2 + 14);
///   u >= 1: Newtonian. Polynomials in u only (no 1/u) and one select.
template <class Ops>
inline void softened_kernel(WendlandC2, typename Ops::V r2, typename Ops::V h, typename Ops::V h_inv,
                            typename Ops::V& phi, typename Ops::V& f) {
  using O = Ops;
  const auto [r_inv, r_inv3, u, u2, h_inv3] = detail::compact_scales<O>(r2, h_inv);
  phi = O::neg(r_inv);
  f = r_inv3;
  // Most P2P pairs of a tree walk lie beyond the support: the polynomials only where a lane needs them.
  const auto inside = O::lt(r2, O::mul(h, h));
  if (!O::any(inside)) return;
  const auto phi_k = O::mul(
      h_inv,
      O::mul_add(
          u2,
          O::mul_add(u2,
                     O::mul_add(u, O::mul_add(u, O::mul_add(O::set(3.0), u, O::set(-15.0)), O::set(28.0)),
                                O::set(-21.0)),
                     O::set(7.0)),
          O::set(-3.0)));
  const auto f_k = O::mul(
      h_inv3,
      O::mul_add(u2,
                 O::mul_add(u, O::mul_add(u, O::mul_add(O::set(21.0), u, O::set(-90.0)), O::set(140.0)),
                            O::set(-84.0)),
                 O::set(14.0)));
  phi = O::select(inside, phi_k, phi);
  f = O::select(inside, f_k, f);
}

/// -h dphi/dh of a compact kernel of length (support) h at r2 = r^2: as phi(r, h) = (1/h) g(r/h),
/// -h dphi/dh = phi + r^2 f, zero beyond the support (exactly: the Newtonian phi + r^2 f cancels
/// only to rounding, so the lanes outside are masked). Adaptive softening's correction term sums
/// m_j times it over the gas neighbours (Price & Monaghan 2007, eq. 27):
///   zeta_i = (dh_i/drho_i) sum_j m_j dphi(r_ij, h_i)/dh_i = 1/(d rho_i) sum_j m_j (phi + r^2 f),
/// with h_i proportional to rho_i^(-1/d) (the SPH smoothing-length relation).
template <class Ops, class Kernel>
inline typename Ops::V softening_dh_term(Kernel, typename Ops::V r2, typename Ops::V h, typename Ops::V h_inv) {
  static_assert(Kernel::kCompact, "adaptive softening needs a compact kernel");
  auto phi = Ops::zero(), f = Ops::zero();
  softened_kernel<Ops>(Kernel{}, r2, h, h_inv, phi, f);
  return Ops::if_then_else_zero(Ops::lt(r2, Ops::mul(h, h)), Ops::mul_add(r2, f, phi));
}

/// Mass density of a softened unit point mass at radius r (scalar; documentation and tests):
/// the density each kernel's phi solves Poisson's equation for, laplacian(phi) = 4 pi rho.
inline double softened_density(SofteningKind kind, double r, double epsilon) {
  constexpr double pi = 3.14159265358979323846;
  const double h = softening_length(kind, epsilon).h;
  if (kind == SofteningKind::plummer) return 3.0 / (4.0 * pi) * h * h / std::pow(r * r + h * h, 2.5);
  const double u = r / h;
  if (u >= 1) return 0.0;
  if (kind == SofteningKind::spline)
    return 8.0 / (pi * h * h * h) * (u < 0.5 ? 1 - 6 * u * u + 6 * u * u * u : 2 * std::pow(1 - u, 3));
  return 21.0 / (2.0 * pi * h * h * h) * std::pow(1 - u, 4) * (1 + 4 * u);
}

}  // namespace banyan::gravity
