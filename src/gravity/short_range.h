// The short-range part of TreePM gravity (gravity/mesh.h holds the long-range part): the
// Gaussian split of 1/r (Hernquist, Bouchet & Suto 1991, ApJS 75, 231; Bagla 2002, J. Astrophys.
// Astron. 23, 185; Springel 2005, MNRAS 364, 1105, sec. 2.2), per unit mass and without G:
//     phi_short(r) = -erfc(u) / r,   u = r / (2 r_s),      phi_long(k) = -4 pi exp(-k^2 r_s^2) / k^2,
// so that phi_short + phi_long is the Newtonian -1/r. The tree sums phi_short over the particles
// within r_cut (beyond it the pair force is at most the value printed by the tests, e.g. 1.8 % of
// Newtonian at r_cut = 4.5 r_s); the mesh gives phi_long.
//
// Radial derivatives, what P2P and M2P need (gravity/p2p.h, gravity/multipole.h): with
// g_l = (1/r d/dr)^l phi_short,
//     g_l = (-1)^(l+1) (2l-1)!! chi_l(u) / r^(2l+1),   chi_0 = erfc(u),
//     chi_{l+1} = chi_l - u chi_l'(u) / (2l+1)                    (from g_{l+1} = g_l' / r),
// and, writing chi_l = erfc(u) + (2/sqrt(pi)) exp(-u^2) P_l(u),
//     P_0 = 0,   P_{l+1} = P_l + u (1 - P_l' + 2 u P_l) / (2l+1),
// so P_1 = u (the familiar force factor erfc(u) + (2u/sqrt(pi)) exp(-u^2)), P_2 = u + 2u^3/3, ...
// Every chi_l -> 1 as r_s -> infinity (Newtonian).
//
// erfc is that of Abramowitz & Stegun (1964) 7.1.26, |error| <= 1.5e-7 absolute: one exp and
// one division, the same formula on every back end (scalar, simd/, offload/), so they agree to
// rounding. The error is relative to the Newtonian term, far below the mesh's (~1e-3).
#pragma once

#include <array>
#include <cstddef>
#include <utility>

#include "base/scalar_ops.h"

namespace banyan::gravity {

/// The split scale of a periodic run: r_s and 1/(2 r_s) (zero: no split, Newtonian).
struct ShortRange {
  double r_s = 0;
  double inv_2rs = 0;
};

namespace detail {

/// Coefficients (of u^0..u^11) of the polynomial P_l of the file comment.
constexpr std::array<double, 12> short_range_poly(int l) {
  std::array<double, 12> p{};
  for (int m = 0; m < l; ++m) {
    std::array<double, 12> next = p;
    // u (1 - P' + 2 u P) / (2m+1)
    std::array<double, 12> term{};
    term[1] += 1.0;
    for (int k = 1; k < 12; ++k)
      if (k < 12 && p[k] != 0) term[k] -= k * p[k];  // -u P'  (u * k p_k u^(k-1))
    for (int k = 0; k + 2 < 12; ++k) term[k + 2] += 2 * p[k];
    for (int k = 0; k < 12; ++k) next[k] += term[k] / (2 * m + 1);
    p = next;
  }
  return p;
}

/// sum_{k' >= k} c_k' u^(k'-k) up to degree K (Horner), the coefficients of P_l: P_l = tail<0>.
template <class Ops, int l, int k, int K>
inline typename Ops::V short_range_horner(typename Ops::V u) {
  constexpr double c = short_range_poly(l)[k];
  if constexpr (k == K)
    return Ops::set(c);
  else
    return Ops::mul_add(short_range_horner<Ops, l, k + 1, K>(u), u, Ops::set(c));
}

}  // namespace detail

/// erfc(u) and (2/sqrt(pi)) exp(-u^2) at u >= 0: what every chi_l is made of.
template <class Ops>
struct ErfcGauss {
  typename Ops::V erfc, gauss;
};

template <class Ops>
inline ErfcGauss<Ops> erfc_gauss(typename Ops::V u) {
  // Abramowitz & Stegun 7.1.26.
  constexpr double p = 0.3275911, a1 = 0.254829592, a2 = -0.284496736, a3 = 1.421413741, a4 = -1.453152027,
                   a5 = 1.061405429;
  const auto e = Ops::exp(Ops::neg(Ops::mul(u, u)));
  const auto t = Ops::div(Ops::set(1.0), Ops::mul_add(Ops::set(p), u, Ops::set(1.0)));
  auto poly = Ops::mul_add(Ops::set(a5), t, Ops::set(a4));
  poly = Ops::mul_add(poly, t, Ops::set(a3));
  poly = Ops::mul_add(poly, t, Ops::set(a2));
  poly = Ops::mul_add(poly, t, Ops::set(a1));
  poly = Ops::mul(poly, t);
  return {Ops::mul(poly, e), Ops::mul(Ops::set(1.1283791670955126), e)};
}

/// chi_l(u) of the file comment, l = 0..5.
template <class Ops, int l>
inline typename Ops::V short_range_chi(const ErfcGauss<Ops>& e, typename Ops::V u) {
  static_assert(l >= 0 && l <= 5);
  if constexpr (l == 0)
    return e.erfc;
  else
    return Ops::mul_add(e.gauss, detail::short_range_horner<Ops, l, 0, 2 * l - 1>(u), e.erfc);
}

}  // namespace banyan::gravity
