// Cartesian multipoles of a cell about its centre of mass, orders 1 (monopole) to 4 (hexadecapole):
// P2M (from particles), M2M (children to parent), M2P (field at a point; an Ops template, see
// base/scalar_ops.h) and the truncation-error bound and estimate of M2P for opening criteria.
//
// Expansion (Dehnen 2002, J. Comput. Phys. 179, 27; Dehnen 2014, Comput. Astrophys. Cosmol. 1:1;
// Schaller et al. 2024, MNRAS 530, 2378, the section on multipoles). With s_a the
// offset of particle a from the centre of mass z and r = x - z, in multi-index notation
// (k = (kx,ky,kz), |k| = kx+ky+kz, k! = kx! ky! kz!, s^k = sx^kx sy^ky sz^kz):
//     1/|r - s| = sum_k (-1)^|k| / k! s^k D_k(r),   D_k = d^k (1/r) / dr^k,
//     phi(x) = -sum_{|k| <= p} (-1)^|k| / k! M_k D_k(r),   M_k = sum_a m_a s_a^k (trace-full moments).
// Order p keeps the moments of ranks 0..p in the potential and in the force (a = -grad phi); the
// dipole vanishes about the centre of mass, so order 1 is the monopole and the relative error of an
// order-p expansion falls like (r_max/|r|)^(p+1).
//
// M2P uses the traceless (detraced) moments T^(n) of M^(n) (Applequist 1989, J. Phys. A 22, 4303;
// Dehnen 2014): since D^(n) is traceless for r != 0, M^(n).D^(n) = T^(n).D^(n), and
// T^(n).D^(n) = (-1)^n (2n-1)!! T^(n).r^n / r^(2n+1) (every Kronecker-delta term of D^(n) meets a
// trace of T). With r^ = r/|r|, S_n = T^(n).r^^n and G_n = T^(n).r^^(n-1) (a vector):
//     phi = -sum_n c_n S_n / r^(n+1),
//     a   =  sum_n c_n (n G_n - (2n+1) S_n r^) / r^(n+2),     c_n = (2n-1)!! / n!,
// n = 0 (S_0 = M) and 2..p. Working with r^ keeps every power of 1/r at the order of the physical
// terms (single precision safe).
//
// Softening: M2P is Newtonian. Use it only where every particle of the cell lies beyond the
// softening support of the target, |r| - r_max >= support (gravity/softening.h); the opening
// criterion must open the cell otherwise. (Plummer softening is never exactly Newtonian: there the
// Newtonian M2P differs from the softened sum by a relative 3/2 (epsilon / (|r| - r_max))^2 at most.)
//
// Storage: symmetric tensors compactly, one value per multi-index (1, 3, 6, 10, 15, 21 components
// for ranks 0..5), ranks consecutive in one array; within a rank kx descending, then ky descending
// (xx, xy, xz, yy, yz, zz). A multipole built for order p holds ranks 0..p+1: rank p+1 only feeds
// the error estimate.
#pragma once

#include <array>
#include <type_traits>
#include <cstddef>
#include <span>
#include <utility>

#include "base/scalar_ops.h"
#include "gravity/short_range.h"
#include "gravity/softening.h"

namespace banyan::gravity {

/// Highest multipole order (Gravity:multipole_order).
inline constexpr int kMaxMultipoleOrder = 4;
/// Highest moment rank kept: order + 1, for the truncation-error estimate.
inline constexpr int kMaxMomentRank = kMaxMultipoleOrder + 1;

/// Number of compact components of the symmetric tensors of ranks 0..n: (n+1)(n+2)(n+3)/6.
constexpr int moment_count(int n) { return (n + 1) * (n + 2) * (n + 3) / 6; }
inline constexpr int kMomentCount = moment_count(kMaxMomentRank);

/// Index of the component x^a y^b z^c in the compact array (see the file comment).
constexpr int moment_index(int a, int b, int c) {
  const int yz = b + c;
  return moment_count(a + b + c - 1) + yz * (yz + 1) / 2 + c;
}

/// A cell's multipole about its centre of mass (double precision; M2P broadcasts its values).
struct Multipole {
  int order = 1;                ///< M2P order p it was built for (moments to rank p+1)
  double mass = 0;              ///< total mass, = moments[0]
  std::array<double, 3> com{};  ///< centre of mass (mean position if the mass is zero)
  double r_max = 0;             ///< largest distance of a particle from com (M2M: an upper bound)
  /// Trace-full moments M_k = sum_a m_a s_a^k, ranks 0..order+1 (rank 1 is 0 to round-off).
  std::array<double, kMomentCount> moments{};
  /// Traceless moments T_k (what M2P reads), same layout.
  std::array<double, kMomentCount> traceless{};
  /// B_n = sum_a m_a |s_a|^n, n = 0..order+2 (M2M: upper bounds), for the error bound.
  std::array<double, kMaxMomentRank + 2> abs_moments{};
  /// |T^(n)| (Frobenius norm of the full tensor), n = 0..order+1, for the error estimate.
  std::array<double, kMaxMomentRank + 1> power{};
  /// Traces of the trace-full moments, what the short-range M2P of TreePM reads (its kernel is
  /// not harmonic, so the traceless moments do not suffice): Tr M^(2) [0], Tr M^(3) [1..3],
  /// Tr M^(4) [4..9] (compact rank 2), Tr Tr M^(4) [10]; ranks above the order are zero.
  std::array<double, 11> traces{};
};

/// What M2P reads of a multipole, stored elsewhere (mixed precision's float copy made for a
/// group, gravity/interactions.cpp): the mass and the traceless moments in Multipole::traceless's
/// layout, up to the rank of the order.
struct CompactMoments {
  float mass;
  const float* traceless;
};

/// A multipole packed for the order p it was built for: what the tree stores (Multipole, with
/// room for order 4 whatever the run's order, is the form P2M and M2M compute in). One run of
/// doubles holding Multipole's fields up to what order p fills, at these offsets: mass, com,
/// r_max, traceless and trace-full moments (ranks 0..p+1), abs_moments (0..p+2), power
/// (0..p+1), traces (all 11). At order 2 (the default) 65 doubles, 0.46 of a Multipole.
struct PackedMultipole {
  static constexpr int mass = 0, com = 1, r_max = 4, traceless = 5;
  static constexpr int moments(int p) { return traceless + moment_count(p + 1); }
  static constexpr int abs_moments(int p) { return moments(p) + moment_count(p + 1); }
  static constexpr int power(int p) { return abs_moments(p) + p + 3; }
  static constexpr int traces(int p) { return power(p) + p + 2; }
  static constexpr int size(int p) { return traces(p) + 11; }
};
/// Writes mp (built for order p) at out[0 .. PackedMultipole::size(p)).
void pack(const Multipole& mp, int order, double* out);
/// The Multipole packed at in for order p (the entries above the order zero).
Multipole unpack(const double* in, int order);

/// What M2P reads of a packed multipole (m2p: mass and traceless; m2p_short: moments and traces).
struct PackedView {
  double mass;
  const double *traceless, *moments, *traces;
};
inline PackedView packed_view(const double* p, int order) {
  return {p[PackedMultipole::mass], p + PackedMultipole::traceless, p + PackedMultipole::moments(order),
          p + PackedMultipole::traces(order)};
}

/// Calls f(std::integral_constant<int, P>{}) for the multipole order 1..4 (above 4: 4): the back
/// ends' loops are compiled per order.
template <class F>
inline decltype(auto) dispatch_order(int order, F&& f) {
  switch (order) {
    case 1: return f(std::integral_constant<int, 1>{});
    case 2: return f(std::integral_constant<int, 2>{});
    case 3: return f(std::integral_constant<int, 3>{});
    default: return f(std::integral_constant<int, 4>{});
  }
}

/// Offset in Multipole::traces of the j-fold trace of the rank-n moments (j >= 1, n <= 4).
constexpr int trace_offset(int n, int j) { return n == 2 ? 0 : n == 3 ? 1 : j == 1 ? 4 : 10; }

/// P2M: multipole of order 1..4 of particles (positions, masses) about their centre of mass.
/// Throws std::invalid_argument for an order out of range. (Dehnen 2002.)
Multipole p2m(std::span<const double> x, std::span<const double> y, std::span<const double> z,
              std::span<const double> m, int order);

/// M2M: the parent's multipole from its children's (same order), shifted exactly to the parent's
/// centre of mass by the binomial theorem, M'_k = sum_{j <= k} C(k, j) M_j d^(k-j), d = com_child -
/// com_parent (Dehnen 2002; Schaller et al. 2024). r_max and B_n become upper bounds
/// (triangle inequality). Throws std::invalid_argument on mixed orders.
Multipole m2m(std::span<const Multipole* const> children);
/// M2M of children stored contiguously.
Multipole m2m(std::span<const Multipole> children);

/// Rigorous bound on |a_M2P - a_exact| for order p at distance d > r_max from com: summing the
/// Legendre series 1/|r-s| = sum_n |s|^n P_n(cos g) / r^(n+1) with |grad(r^-(n+1) P_n)| <=
/// (n+1) r^-(n+2) (Salmon & Warren 1994, J. Comput. Phys. 111, 136):
///     |da| <= (p+2) B_{p+1} / (d^(p+1) (d - r_max)^2).
/// Their second, negative term -(p+1) B_{p+2} / d^(p+2) is dropped, so the bound survives the
/// upper-bound B_n of M2M. Infinity for d <= r_max.
double m2p_force_error_bound(const Multipole& mp, int order, double d);

/// Estimate of |a_M2P - a_exact| for order p at distance d: the size of the first omitted term,
///     c_{p+1} (p+2) |T^(p+1)| / d^(p+3),   c_n = (2n-1)!!/n!,
/// a bound on that term alone (|n G_n - (2n+1) S_n r^| <= (n+1) |T^(n)|). After the idea of the
/// multipole power of Dehnen (2014) used in SWIFT's adaptive criterion (Schaller et al.
/// 2024), with the traceless moments so that the cancellations within a cell count. Not a bound:
/// later terms are ignored (a cell whose T^(p+1) vanishes by symmetry gets 0).
double m2p_force_error_estimate(const Multipole& mp, int order, double d);

namespace detail {

struct Exponents {
  int a, b, c;
};

/// Exponents (a, b, c) of the compact component `flat`.
constexpr Exponents exponents_of(int flat) {
  int n = 0;
  while (moment_count(n) <= flat) ++n;
  int rest = flat - moment_count(n - 1);
  int yz = 0;
  while ((yz + 1) * (yz + 2) / 2 <= rest) ++yz;
  const int c = rest - yz * (yz + 1) / 2;
  return {n - yz, yz - c, c};
}

constexpr double factorial(int n) { return n <= 1 ? 1.0 : n * factorial(n - 1); }
/// (2n-1)!! = 1 * 3 * ... * (2n-1), 1 for n = 0.
constexpr double odd_factorial(int n) { return n <= 0 ? 1.0 : (2 * n - 1) * odd_factorial(n - 1); }

/// x^a y^b z^c, a + b + c >= 1, by a chain of multiplications (shared across terms by the compiler).
template <class Ops, int a, int b, int c>
inline typename Ops::V monomial(typename Ops::V x, typename Ops::V y, typename Ops::V z) {
  static_assert(a + b + c >= 1);
  if constexpr (a + b + c == 1) {
    if constexpr (a == 1)
      return x;
    else if constexpr (b == 1)
      return y;
    else
      return z;
  } else if constexpr (a > 0) {
    return Ops::mul(x, monomial<Ops, a - 1, b, c>(x, y, z));
  } else if constexpr (b > 0) {
    return Ops::mul(y, monomial<Ops, a, b - 1, c>(x, y, z));
  } else {
    return Ops::mul(z, monomial<Ops, a, b, c - 1>(x, y, z));
  }
}

/// One term of c_n n G_n: (2n-1)!!/k! T_{k+e_i} r^^k for the rank-(n-1) multi-index `flat`.
template <class Ops, int n, int flat, class MP>
inline void contract_term(const MP& mp, typename Ops::V x, typename Ops::V y, typename Ops::V z,
                          typename Ops::V& gx, typename Ops::V& gy, typename Ops::V& gz) {
  constexpr Exponents k = exponents_of(flat);
  constexpr double w = odd_factorial(n) / (factorial(k.a) * factorial(k.b) * factorial(k.c));
  const auto mono = monomial<Ops, k.a, k.b, k.c>(x, y, z);
  gx = Ops::mul_add(Ops::set(w * mp.traceless[moment_index(k.a + 1, k.b, k.c)]), mono, gx);
  gy = Ops::mul_add(Ops::set(w * mp.traceless[moment_index(k.a, k.b + 1, k.c)]), mono, gy);
  gz = Ops::mul_add(Ops::set(w * mp.traceless[moment_index(k.a, k.b, k.c + 1)]), mono, gz);
}

/// c_n n G_n = (2n-1)!!/(n-1)! T^(n).r^^(n-1), summed over the compact rank-(n-1) components
/// (a fold, not a lambda: sizeless SVE/RVV vectors cannot be captured).
template <class Ops, int n, class MP, std::size_t... J>
inline void contract_rank(const MP& mp, typename Ops::V x, typename Ops::V y, typename Ops::V z,
                          typename Ops::V& gx, typename Ops::V& gy, typename Ops::V& gz,
                          std::index_sequence<J...>) {
  constexpr int first = moment_count(n - 2);
  (contract_term<Ops, n, first + static_cast<int>(J)>(mp, x, y, z, gx, gy, gz), ...);
}

/// Horner sums over ranks n..P: w = sum_k r_inv^(k-n) c_k (k G_k - (2k+1) S_k r^),
/// q = sum_k r_inv^(k-n) c_k S_k.
template <class Ops, int P, int n, class MP>
inline void m2p_terms(const MP& mp, typename Ops::V x, typename Ops::V y, typename Ops::V z,
                      typename Ops::V r_inv, typename Ops::V& wx, typename Ops::V& wy, typename Ops::V& wz,
                      typename Ops::V& q) {
  auto gx = Ops::zero(), gy = Ops::zero(), gz = Ops::zero();
  contract_rank<Ops, n>(mp, x, y, z, gx, gy, gz, std::make_index_sequence<n*(n + 1) / 2>{});  // c_n n G_n
  const auto s = Ops::mul_add(x, gx, Ops::mul_add(y, gy, Ops::mul(z, gz)));                   // c_n n S_n
  const auto t = Ops::mul(Ops::set((2.0 * n + 1.0) / n), s);
  const auto term_x = Ops::neg_mul_add(t, x, gx);
  const auto term_y = Ops::neg_mul_add(t, y, gy);
  const auto term_z = Ops::neg_mul_add(t, z, gz);
  const auto term_q = Ops::mul(Ops::set(1.0 / n), s);
  if constexpr (n < P) {
    auto hx = Ops::zero(), hy = Ops::zero(), hz = Ops::zero(), hq = Ops::zero();
    m2p_terms<Ops, P, n + 1>(mp, x, y, z, r_inv, hx, hy, hz, hq);
    wx = Ops::mul_add(r_inv, hx, term_x);
    wy = Ops::mul_add(r_inv, hy, term_y);
    wz = Ops::mul_add(r_inv, hz, term_z);
    q = Ops::mul_add(r_inv, hq, term_q);
  } else {
    wx = term_x;
    wy = term_y;
    wz = term_z;
    q = term_q;
  }
}

}  // namespace detail

/// M2P: adds the order-P multipole's Newtonian acceleration and potential at the targets
/// dx = x_target - com (P <= mp.order; formulas in the file comment; Dehnen 2014).
/// The multipole's values are broadcast scalars; vectorises over targets. A target at com adds 0.
/// MP: a Multipole, or any type with its `mass` and `traceless[]` (PackedView, CompactMoments).
template <class Ops, int P, class MP>
inline void m2p(const MP& mp, typename Ops::V dx, typename Ops::V dy, typename Ops::V dz,
                typename Ops::V& ax, typename Ops::V& ay, typename Ops::V& az, typename Ops::V& pot) {
  static_assert(GravityOps<Ops>);
  static_assert(P >= 1 && P <= kMaxMultipoleOrder, "multipole order 1..4");
  const auto r2 = Ops::mul_add(dx, dx, Ops::mul_add(dy, dy, Ops::mul(dz, dz)));
  const auto r_inv = detail::safe_rsqrt<Ops>(r2);
  const auto r_inv2 = Ops::mul(r_inv, r_inv);
  const auto x = Ops::mul(dx, r_inv), y = Ops::mul(dy, r_inv), z = Ops::mul(dz, r_inv);
  const auto mass = Ops::set(mp.mass);
  auto vx = Ops::neg(Ops::mul(mass, x));
  auto vy = Ops::neg(Ops::mul(mass, y));
  auto vz = Ops::neg(Ops::mul(mass, z));
  auto q = mass;
  if constexpr (P >= 2) {
    auto wx = Ops::zero(), wy = Ops::zero(), wz = Ops::zero(), wq = Ops::zero();
    detail::m2p_terms<Ops, P, 2>(mp, x, y, z, r_inv, wx, wy, wz, wq);
    vx = Ops::mul_add(r_inv2, wx, vx);
    vy = Ops::mul_add(r_inv2, wy, vy);
    vz = Ops::mul_add(r_inv2, wz, vz);
    q = Ops::mul_add(r_inv2, wq, q);
  }
  ax = Ops::mul_add(r_inv2, vx, ax);
  ay = Ops::mul_add(r_inv2, vy, ay);
  az = Ops::mul_add(r_inv2, vz, az);
  pot = Ops::neg_mul_add(r_inv, q, pot);
}

namespace detail {

/// One term of the vector G_i = sum_{|k|=m-1} (m-1)!/k! A_{k+e_i} r^^k of a rank-m tensor A
/// (compact, within its rank), for the rank-(m-1) component `flat` (in the compact array).
template <class Ops, int m, int flat>
inline void contract_any_term(const double* A, typename Ops::V x, typename Ops::V y, typename Ops::V z,
                              typename Ops::V& gx, typename Ops::V& gy, typename Ops::V& gz) {
  constexpr Exponents k = exponents_of(flat);
  constexpr double w = factorial(m - 1) / (factorial(k.a) * factorial(k.b) * factorial(k.c));
  constexpr int base = moment_count(m - 1);
  constexpr int ix = moment_index(k.a + 1, k.b, k.c) - base, iy = moment_index(k.a, k.b + 1, k.c) - base,
                iz = moment_index(k.a, k.b, k.c + 1) - base;
  if constexpr (m == 1) {
    gx = Ops::add(gx, Ops::set(A[ix])), gy = Ops::add(gy, Ops::set(A[iy])), gz = Ops::add(gz, Ops::set(A[iz]));
  } else {
    const auto mono = monomial<Ops, k.a, k.b, k.c>(x, y, z);
    gx = Ops::mul_add(Ops::set(w * A[ix]), mono, gx);
    gy = Ops::mul_add(Ops::set(w * A[iy]), mono, gy);
    gz = Ops::mul_add(Ops::set(w * A[iz]), mono, gz);
  }
}

template <class Ops, int m, std::size_t... J>
inline void contract_any(const double* A, typename Ops::V x, typename Ops::V y, typename Ops::V z,
                         typename Ops::V& gx, typename Ops::V& gy, typename Ops::V& gz, std::index_sequence<J...>) {
  constexpr int first = moment_count(m - 2);
  (contract_any_term<Ops, m, first + static_cast<int>(J)>(A, x, y, z, gx, gy, gz), ...);
}

/// (-1)^(l+1) (2l-1)!!: the g_l of gravity/short_range.h without chi_l and the power of r.
constexpr double radial_coefficient(int l) { return (l % 2 ? 1.0 : -1.0) * odd_factorial(l); }

/// The (n, j) term of the short-range M2P: the j-fold trace A (rank m = n - 2j) of M^(n) with
/// N(n, j) = n! / (2^j j! m!) pairings of the derivative D^(n) of a radial function:
///   phi += (-1)^n/n! N g_{n-j} A.r^m,    a -= (-1)^n/n! N (g_{n-j+1} A.r^m r + m g_{n-j} A.r^(m-1)).
template <class Ops, int n, int j>
inline void m2p_short_term(const double* A, typename Ops::V x, typename Ops::V y, typename Ops::V z,
                           typename Ops::V r_inv, const ErfcGauss<Ops>& e, typename Ops::V u,
                           typename Ops::V& ax, typename Ops::V& ay, typename Ops::V& az, typename Ops::V& pot) {
  constexpr int m = n - 2 * j, l = n - j;
  constexpr double K = (n % 2 ? -1.0 : 1.0) / factorial(n) * factorial(n) /
                       (factorial(j) * factorial(m) * (j == 0 ? 1.0 : j == 1 ? 2.0 : 4.0));
  auto s = Ops::zero(), gx = Ops::zero(), gy = Ops::zero(), gz = Ops::zero();
  if constexpr (m == 0) {
    s = Ops::set(A[0]);
  } else {
    contract_any<Ops, m>(A, x, y, z, gx, gy, gz, std::make_index_sequence<m*(m + 1) / 2>{});
    s = Ops::mul_add(x, gx, Ops::mul_add(y, gy, Ops::mul(z, gz)));
  }
  // r_inv^(n+1), r_inv^(n+2)
  auto rp = r_inv;
  for (int k = 0; k < n; ++k) rp = Ops::mul(rp, r_inv);
  const auto rp2 = Ops::mul(rp, r_inv);
  const auto chi_l = short_range_chi<Ops, l>(e, u), chi_next = short_range_chi<Ops, l + 1>(e, u);
  pot = Ops::mul_add(Ops::mul(Ops::set(K * radial_coefficient(l)), Ops::mul(chi_l, rp)), s, pot);
  const auto radial = Ops::mul(Ops::set(-K * radial_coefficient(l + 1)), Ops::mul(Ops::mul(chi_next, s), rp2));
  ax = Ops::mul_add(radial, x, ax), ay = Ops::mul_add(radial, y, ay), az = Ops::mul_add(radial, z, az);
  if constexpr (m > 0) {
    const auto tangent = Ops::mul(Ops::set(-K * radial_coefficient(l) * m), Ops::mul(chi_l, rp2));
    ax = Ops::mul_add(tangent, gx, ax), ay = Ops::mul_add(tangent, gy, ay), az = Ops::mul_add(tangent, gz, az);
  }
}

inline const double* data_of(const double* p) { return p; }
template <std::size_t N>
inline const double* data_of(const std::array<double, N>& a) { return a.data(); }

template <class Ops, int n, class MP>
inline void m2p_short_rank(const MP& mp, typename Ops::V x, typename Ops::V y, typename Ops::V z,
                           typename Ops::V r_inv, const ErfcGauss<Ops>& e, typename Ops::V u,
                           typename Ops::V& ax, typename Ops::V& ay, typename Ops::V& az, typename Ops::V& pot) {
  m2p_short_term<Ops, n, 0>(data_of(mp.moments) + moment_count(n - 1), x, y, z, r_inv, e, u, ax, ay, az, pot);
  if constexpr (n >= 2)
    m2p_short_term<Ops, n, 1>(data_of(mp.traces) + trace_offset(n, 1), x, y, z, r_inv, e, u, ax, ay, az, pot);
  if constexpr (n >= 4)
    m2p_short_term<Ops, n, 2>(data_of(mp.traces) + trace_offset(n, 2), x, y, z, r_inv, e, u, ax, ay, az, pot);
}

}  // namespace detail

/// M2P of the short-range part of TreePM (gravity/short_range.h), order P, at the targets
/// dx = x_target - com: the Taylor series of phi_short(|x - s|) about the centre of mass with the
/// trace-full moments, D^(n) = sum_j N(n, j) g_{n-j} Sym(delta^j r^(n-2j)) (the derivatives of a
/// radial function; for the Newtonian kernel the trace terms vanish and this is m2p()).
/// As m2p(), a target at com adds 0. MP: a Multipole or a PackedView.
template <class Ops, int P, class MP>
inline void m2p_short(const MP& mp, typename Ops::V dx, typename Ops::V dy, typename Ops::V dz,
                      typename Ops::V inv_2rs, typename Ops::V& ax, typename Ops::V& ay, typename Ops::V& az,
                      typename Ops::V& pot) {
  static_assert(GravityOps<Ops>);
  static_assert(P >= 1 && P <= kMaxMultipoleOrder, "multipole order 1..4");
  const auto r2 = Ops::mul_add(dx, dx, Ops::mul_add(dy, dy, Ops::mul(dz, dz)));
  const auto r_inv = detail::safe_rsqrt<Ops>(r2);
  const auto x = Ops::mul(dx, r_inv), y = Ops::mul(dy, r_inv), z = Ops::mul(dz, r_inv);
  const auto u = Ops::mul(Ops::mul(r2, r_inv), inv_2rs);
  const ErfcGauss<Ops> e = erfc_gauss<Ops>(u);
  detail::m2p_short_term<Ops, 0, 0>(detail::data_of(mp.moments), x, y, z, r_inv, e, u, ax, ay, az, pot);
  if constexpr (P >= 2) detail::m2p_short_rank<Ops, 2>(mp, x, y, z, r_inv, e, u, ax, ay, az, pot);
  if constexpr (P >= 3) detail::m2p_short_rank<Ops, 3>(mp, x, y, z, r_inv, e, u, ax, ay, az, pot);
  if constexpr (P >= 4) detail::m2p_short_rank<Ops, 4>(mp, x, y, z, r_inv, e, u, ax, ay, az, pot);
}

/// m2p_short() with the order chosen at run time.
template <class Ops, class MP>
inline void m2p_short(int order, const MP& mp, typename Ops::V dx, typename Ops::V dy, typename Ops::V dz,
                      typename Ops::V inv_2rs, typename Ops::V& ax, typename Ops::V& ay, typename Ops::V& az,
                      typename Ops::V& pot) {
  switch (order) {
    case 1:
      return m2p_short<Ops, 1>(mp, dx, dy, dz, inv_2rs, ax, ay, az, pot);
    case 2:
      return m2p_short<Ops, 2>(mp, dx, dy, dz, inv_2rs, ax, ay, az, pot);
    case 3:
      return m2p_short<Ops, 3>(mp, dx, dy, dz, inv_2rs, ax, ay, az, pot);
    default:
      return m2p_short<Ops, 4>(mp, dx, dy, dz, inv_2rs, ax, ay, az, pot);
  }
}

/// m2p() with the order chosen at run time (scalar reference path and tests).
template <class Ops, class MP>
inline void m2p(int order, const MP& mp, typename Ops::V dx, typename Ops::V dy, typename Ops::V dz,
                typename Ops::V& ax, typename Ops::V& ay, typename Ops::V& az, typename Ops::V& pot) {
  switch (order) {
    case 1:
      return m2p<Ops, 1>(mp, dx, dy, dz, ax, ay, az, pot);
    case 2:
      return m2p<Ops, 2>(mp, dx, dy, dz, ax, ay, az, pot);
    case 3:
      return m2p<Ops, 3>(mp, dx, dy, dz, ax, ay, az, pot);
    default:
      return m2p<Ops, 4>(mp, dx, dy, dz, ax, ay, az, pot);
  }
}

}  // namespace banyan::gravity
