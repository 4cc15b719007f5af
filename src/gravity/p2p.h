// P2P: the softened particle-particle interaction, written once over an Ops policy (gather form:
// accumulates on the target i only, so no write conflicts; the form simd/ vectorises and offload/
// runs), and the O(N^2) direct-summation reference built on it.
//
// Conventions as in gravity/softening.h: dx = x_i - x_j, G not applied, phi and f per unit mass.
// Adaptive softening (Gravity:adaptive_softening): p2p_adaptive, the mean of the kernel at both
// particles' lengths (Price & Monaghan 2007, MNRAS 374, 1347, eq. 19).
#pragma once

#include <cstddef>
#include <span>

#include "base/scalar_ops.h"
#include "gravity/short_range.h"
#include "gravity/softening.h"

namespace banyan::gravity {

namespace detail {
/// a_i -= m_j f dx, pot_i += m_j phi: what every P2P form adds of one pair.
template <class Ops>
inline void add_pair(typename Ops::V dx, typename Ops::V dy, typename Ops::V dz, typename Ops::V mass_j,
                     typename Ops::V phi, typename Ops::V f, typename Ops::V& ax, typename Ops::V& ay,
                     typename Ops::V& az, typename Ops::V& pot) {
  const auto mf = Ops::mul(mass_j, f);
  ax = Ops::neg_mul_add(mf, dx, ax);
  ay = Ops::neg_mul_add(mf, dy, ay);
  az = Ops::neg_mul_add(mf, dz, az);
  pot = Ops::mul_add(mass_j, phi, pot);
}
}  // namespace detail

/// Adds source j's softened acceleration and potential to target i: a_i -= m_j f(r) dx,
/// pot_i += m_j phi(r), with Kernel in {Plummer, CubicSpline, WendlandC2} and its length h, 1/h
/// (softening_length()). Coincident points give zero force and potential m_j phi(0) = -m_j/epsilon;
/// skip i == j or subtract it. Zero-mass (padding) lanes add exactly zero.
template <class Ops, class Kernel>
inline void p2p(typename Ops::V dx, typename Ops::V dy, typename Ops::V dz, typename Ops::V mass_j,
                typename Ops::V h, typename Ops::V h_inv, typename Ops::V& ax, typename Ops::V& ay,
                typename Ops::V& az, typename Ops::V& pot) {
  static_assert(GravityOps<Ops>);
  const auto r2 = Ops::mul_add(dx, dx, Ops::mul_add(dy, dy, Ops::mul(dz, dz)));
  auto phi = Ops::zero();
  auto f = Ops::zero();
  softened_kernel<Ops>(Kernel{}, r2, h, h_inv, phi, f);
  detail::add_pair<Ops>(dx, dy, dz, mass_j, phi, f, ax, ay, az, pot);
}

/// p2p() of the short-range (tree) part of a periodic TreePM run (gravity/short_range.h): the
/// softened potential times chi_0(u) and the softened force times chi_1(u), u = r / (2 r_s), as
/// GADGET-2 does (Springel 2005, eq. 8): exact beyond the softening support and, inside it,
/// different from the split of the softened pair by (1 - chi) ~ (r / r_s)^3, far below 1e-3 for
/// softening lengths below r_s / 10. At r = 0 it is p2p() (chi(0) = 1).
template <class Ops, class Kernel>
inline void p2p_short(typename Ops::V dx, typename Ops::V dy, typename Ops::V dz, typename Ops::V mass_j,
                      typename Ops::V h, typename Ops::V h_inv, typename Ops::V inv_2rs, typename Ops::V& ax,
                      typename Ops::V& ay, typename Ops::V& az, typename Ops::V& pot) {
  static_assert(GravityOps<Ops>);
  const auto r2 = Ops::mul_add(dx, dx, Ops::mul_add(dy, dy, Ops::mul(dz, dz)));
  auto phi = Ops::zero();
  auto f = Ops::zero();
  softened_kernel<Ops>(Kernel{}, r2, h, h_inv, phi, f);
  const auto u = Ops::mul(Ops::mul(r2, detail::safe_rsqrt<Ops>(r2)), inv_2rs);
  const ErfcGauss<Ops> e = erfc_gauss<Ops>(u);
  phi = Ops::mul(phi, short_range_chi<Ops, 0>(e, u));
  f = Ops::mul(f, short_range_chi<Ops, 1>(e, u));
  detail::add_pair<Ops>(dx, dy, dz, mass_j, phi, f, ax, ay, az, pot);
}

/// p2p() for a gas target i with adaptive softening (Price & Monaghan 2007, eq. 19): the pair's
/// potential and force are the means of the kernel at both lengths,
///   phi_ij = (phi(r, h_i) + phi(r, h_j)) / 2,   f_ij = (f(r, h_i) + f(r, h_j)) / 2,
/// symmetric in i and j, so momentum is conserved pair by pair. h_j_signed > 0: a gas source of
/// kernel length h_j (its SPH kernel support); <= 0: a collisionless source of fixed length
/// -h_j_signed, and then both halves take that fixed length: a gas-collisionless pair does not
/// depend on the gas support, so the correction terms of the SPH force loop (zeta, gravity/
/// softening.h) sum over gas neighbours only. A collisionless target calls p2p() with the fixed
/// length. h_j_inv is 1/|h_j_signed| (0 for 0). Zero-mass lanes add exactly zero.
template <class Ops, class Kernel>
inline void p2p_adaptive(typename Ops::V dx, typename Ops::V dy, typename Ops::V dz, typename Ops::V mass_j,
                         typename Ops::V h_i, typename Ops::V h_i_inv, typename Ops::V h_j_signed,
                         typename Ops::V h_j_inv, typename Ops::V& ax, typename Ops::V& ay, typename Ops::V& az,
                         typename Ops::V& pot) {
  static_assert(GravityOps<Ops>);
  const auto r2 = Ops::mul_add(dx, dx, Ops::mul_add(dy, dy, Ops::mul(dz, dz)));
  const auto gas_j = Ops::gt(h_j_signed, Ops::zero());
  const auto h_b = Ops::abs(h_j_signed);
  const auto h_a = Ops::select(gas_j, h_i, h_b), h_a_inv = Ops::select(gas_j, h_i_inv, h_j_inv);
  auto phi_a = Ops::zero(), f_a = Ops::zero(), phi_b = Ops::zero(), f_b = Ops::zero();
  softened_kernel<Ops>(Kernel{}, r2, h_a, h_a_inv, phi_a, f_a);
  softened_kernel<Ops>(Kernel{}, r2, h_b, h_j_inv, phi_b, f_b);
  const auto half = Ops::set(0.5);
  const auto phi = Ops::mul(half, Ops::add(phi_a, phi_b)), f = Ops::mul(half, Ops::add(f_a, f_b));
  detail::add_pair<Ops>(dx, dy, dz, mass_j, phi, f, ax, ay, az, pot);
}

/// Acceleration and potential at one point (G = 1).
struct PointField {
  double ax = 0, ay = 0, az = 0, pot = 0;
};

/// Direct sum, in double, of all sources' softened field at point p; source `skip` (the target
/// itself, or -1 for none) is left out. Reference for tests and Gravity:solver direct.
template <class Kernel>
PointField direct_field_at(std::span<const double> x, std::span<const double> y, std::span<const double> z,
                           std::span<const double> m, double epsilon, double px, double py, double pz,
                           std::ptrdiff_t skip = -1) {
  using O = ScalarOps<double>;
  const SofteningLength len = softening_length(Kernel::kind, epsilon);
  PointField out;
  for (std::size_t j = 0; j < m.size(); ++j) {
    if (static_cast<std::ptrdiff_t>(j) == skip) continue;
    p2p<O, Kernel>(px - x[j], py - y[j], pz - z[j], m[j], len.h, len.h_inv, out.ax, out.ay, out.az, out.pot);
  }
  return out;
}

/// O(N^2) direct summation, in double, of every particle's acceleration and potential from all
/// others (self-interaction excluded); outputs are overwritten. G = 1.
template <class Kernel>
void direct_sum(std::span<const double> x, std::span<const double> y, std::span<const double> z,
                std::span<const double> m, double epsilon, std::span<double> ax, std::span<double> ay,
                std::span<double> az, std::span<double> pot) {
  for (std::size_t i = 0; i < m.size(); ++i) {
    const PointField p =
        direct_field_at<Kernel>(x, y, z, m, epsilon, x[i], y[i], z[i], static_cast<std::ptrdiff_t>(i));
    ax[i] = p.ax;
    ay[i] = p.ay;
    az[i] = p.az;
    pot[i] = p.pot;
  }
}

/// direct_sum() with the kernel chosen at run time.
inline void direct_sum(SofteningKind kind, std::span<const double> x, std::span<const double> y,
                       std::span<const double> z, std::span<const double> m, double epsilon,
                       std::span<double> ax, std::span<double> ay, std::span<double> az,
                       std::span<double> pot) {
  with_softening(kind, [&](auto k) { direct_sum<decltype(k)>(x, y, z, m, epsilon, ax, ay, az, pot); });
}

}  // namespace banyan::gravity
