// P2M, M2M, detracing and the M2P error bound/estimate (non-hot: once per cell per tree build).
// Formulas and references in gravity/multipole.h.
#include "gravity/multipole.h"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

namespace banyan::gravity {
namespace {

using detail::Exponents;
using detail::exponents_of;
using detail::factorial;
using detail::odd_factorial;

constexpr std::array<Exponents, kMomentCount> make_exponents() {
  std::array<Exponents, kMomentCount> e{};
  for (int i = 0; i < kMomentCount; ++i) e[i] = exponents_of(i);
  return e;
}
constexpr std::array<Exponents, kMomentCount> kExponents = make_exponents();

void check_order(int order) {
  if (order < 1 || order > kMaxMultipoleOrder)
    throw std::invalid_argument("multipole order " + std::to_string(order) + " is not in 1.." +
                                std::to_string(kMaxMultipoleOrder));
}

/// s^k for every compact component up to `count`: each from the one with one power less.
void monomials(double sx, double sy, double sz, int count, std::array<double, kMomentCount>& out) {
  out[0] = 1.0;
  for (int i = 1; i < count; ++i) {
    const Exponents k = kExponents[i];
    if (k.a > 0)
      out[i] = out[moment_index(k.a - 1, k.b, k.c)] * sx;
    else if (k.b > 0)
      out[i] = out[moment_index(k.a, k.b - 1, k.c)] * sy;
    else
      out[i] = out[moment_index(k.a, k.b, k.c - 1)] * sz;
  }
}

double binomial(int n, int k) { return factorial(n) / (factorial(k) * factorial(n - k)); }

/// One term of a linear map between compact arrays: out[target] += coef * in[source].
struct Term {
  int target, source;
  double coef;
};

/// M2M shift table: (k, j <= k) with C(k, j); `source` is j, and k - j is looked up separately.
struct ShiftTerm {
  int k, j, k_minus_j;
  double coef;
};

/// All (k, j) pairs with j <= k componentwise, sorted by k, so ranks <= R are a prefix.
const std::vector<ShiftTerm>& shift_table() {
  static const std::vector<ShiftTerm> table = [] {
    std::vector<ShiftTerm> t;
    for (int k = 0; k < kMomentCount; ++k)
      for (int j = 0; j <= k; ++j) {
        const Exponents a = kExponents[k], b = kExponents[j];
        if (b.a > a.a || b.b > a.b || b.c > a.c) continue;
        t.push_back({k, j, moment_index(a.a - b.a, a.b - b.b, a.c - b.c),
                     binomial(a.a, b.a) * binomial(a.b, b.b) * binomial(a.c, b.c)});
      }
    return t;
  }();
  return table;
}

/// Number of ways to choose i disjoint pairs among a indices: a! / (2^i i! (a-2i)!).
double pairings(int a, int i) {
  return factorial(a) / (std::pow(2.0, i) * factorial(i) * factorial(a - 2 * i));
}

/// Detracer as a table of terms (Applequist 1989): for |k| = n,
///   T_k = sum_q (-1)^q (2n-2q-1)!!/(2n-1)!! sum_{i+j+l=q} pairings(kx,i) pairings(ky,j) pairings(kz,l)
///         [Tr^q M]_{k - 2(i,j,l)},    [Tr^q M]_k' = sum_{|t|=q} q!/t! M_{k'+2t},
/// which is the traceless part of sum m s^k read off D_k(s) = (-1)^n (2n-1)!! T(s^n)_k / |s|^(2n+1)
/// (the product rule for derivatives of a function of |s|^2/2).
const std::vector<Term>& detrace_table() {
  static const std::vector<Term> table = [] {
    std::vector<Term> t;
    for (int k = 0; k < kMomentCount; ++k) {
      const Exponents e = kExponents[k];
      const int n = e.a + e.b + e.c;
      for (int q = 0; 2 * q <= n; ++q) {
        const double cq = (q % 2 ? -1.0 : 1.0) * odd_factorial(n - q) / odd_factorial(n);
        for (int i = 0; 2 * i <= e.a; ++i)
          for (int j = 0; 2 * j <= e.b; ++j) {
            const int l = q - i - j;
            if (l < 0 || 2 * l > e.c) continue;
            const double cp = cq * pairings(e.a, i) * pairings(e.b, j) * pairings(e.c, l);
            // [Tr^q M] at k' = k - 2(i,j,l): multinomial sum over t with |t| = q.
            for (int tx = 0; tx <= q; ++tx)
              for (int ty = 0; tx + ty <= q; ++ty) {
                const int tz = q - tx - ty;
                const double ct = factorial(q) / (factorial(tx) * factorial(ty) * factorial(tz));
                t.push_back({k,
                             moment_index(e.a - 2 * i + 2 * tx, e.b - 2 * j + 2 * ty, e.c - 2 * l + 2 * tz),
                             cp * ct});
              }
          }
      }
    }
    return t;
  }();
  return table;
}

/// Traceless moments and their norms from the trace-full ones, ranks 0..order+1.
void finish(Multipole& mp) {
  const int count = moment_count(mp.order + 1);
  mp.traceless.fill(0.0);
  for (const Term& t : detrace_table())
    if (t.target < count) mp.traceless[t.target] += t.coef * mp.moments[t.source];
  mp.power.fill(0.0);
  for (int i = 0; i < count; ++i) {
    const Exponents e = kExponents[i];
    const int n = e.a + e.b + e.c;
    mp.power[n] +=
        factorial(n) / (factorial(e.a) * factorial(e.b) * factorial(e.c)) * mp.traceless[i] * mp.traceless[i];
  }
  for (double& p : mp.power) p = std::sqrt(p);
  // Traces (the short-range M2P): (Tr M)_k = sum_i M_{k + 2 e_i}, ranks 2..min(order, 4).
  mp.traces.fill(0.0);
  auto trace = [&](int a, int b, int c) {
    return mp.moments[moment_index(a + 2, b, c)] + mp.moments[moment_index(a, b + 2, c)] +
           mp.moments[moment_index(a, b, c + 2)];
  };
  if (mp.order >= 2) mp.traces[0] = trace(0, 0, 0);
  if (mp.order >= 3) mp.traces[1] = trace(1, 0, 0), mp.traces[2] = trace(0, 1, 0), mp.traces[3] = trace(0, 0, 1);
  if (mp.order >= 4) {
    for (int i = 0; i < 6; ++i) {
      const Exponents e = kExponents[moment_count(1) + i];
      mp.traces[std::size_t(4 + i)] = trace(e.a, e.b, e.c);
    }
    mp.traces[10] = mp.traces[4] + mp.traces[7] + mp.traces[9];  // Tr of the rank-2 trace: xx + yy + zz
  }
}

}  // namespace

Multipole p2m(std::span<const double> x, std::span<const double> y, std::span<const double> z,
              std::span<const double> m, int order) {
  check_order(order);
  assert(x.size() == m.size() && y.size() == m.size() && z.size() == m.size());
  Multipole mp;
  mp.order = order;
  const std::size_t n = m.size();
  if (n == 0) return mp;
  double mass = 0, cx = 0, cy = 0, cz = 0;
  for (std::size_t i = 0; i < n; ++i) {
    mass += m[i];
    cx += m[i] * x[i];
    cy += m[i] * y[i];
    cz += m[i] * z[i];
  }
  if (mass != 0) {
    mp.com = {cx / mass, cy / mass, cz / mass};
  } else {
    cx = cy = cz = 0;
    for (std::size_t i = 0; i < n; ++i) cx += x[i], cy += y[i], cz += z[i];
    mp.com = {cx / double(n), cy / double(n), cz / double(n)};
  }
  mp.mass = mass;
  const int count = moment_count(order + 1);
  const int abs_count = order + 3;
  std::array<double, kMomentCount> mono{};
  for (std::size_t i = 0; i < n; ++i) {
    const double sx = x[i] - mp.com[0], sy = y[i] - mp.com[1], sz = z[i] - mp.com[2];
    const double b = std::sqrt(sx * sx + sy * sy + sz * sz);
    mp.r_max = std::max(mp.r_max, b);
    monomials(sx, sy, sz, count, mono);
    for (int k = 0; k < count; ++k) mp.moments[k] += m[i] * mono[k];
    double bn = m[i];
    for (int k = 0; k < abs_count; ++k, bn *= b) mp.abs_moments[k] += bn;
  }
  mp.moments[0] = mass;
  finish(mp);
  return mp;
}

namespace {

/// M2M over children reached by index (pointers or a contiguous array alike, no allocation).
template <class Child>
Multipole m2m_of(std::size_t count_children, Child child) {
  Multipole mp;
  if (count_children == 0) return mp;
  mp.order = child(0).order;
  check_order(mp.order);
  double mass = 0, cx = 0, cy = 0, cz = 0;
  for (std::size_t ic = 0; ic < count_children; ++ic) {
    const Multipole* c = &child(ic);
    if (c->order != mp.order) throw std::invalid_argument("M2M of multipoles of different orders");
    mass += c->mass;
    cx += c->mass * c->com[0];
    cy += c->mass * c->com[1];
    cz += c->mass * c->com[2];
  }
  if (mass != 0) {
    mp.com = {cx / mass, cy / mass, cz / mass};
  } else {
    cx = cy = cz = 0;
    for (std::size_t ic = 0; ic < count_children; ++ic)
      cx += child(ic).com[0], cy += child(ic).com[1], cz += child(ic).com[2];
    const double nc = double(count_children);
    mp.com = {cx / nc, cy / nc, cz / nc};
  }
  mp.mass = mass;
  const int count = moment_count(mp.order + 1);
  const int abs_count = mp.order + 3;
  std::array<double, kMomentCount> mono{};
  for (std::size_t ic = 0; ic < count_children; ++ic) {
    const Multipole* c = &child(ic);
    const double dx = c->com[0] - mp.com[0], dy = c->com[1] - mp.com[1], dz = c->com[2] - mp.com[2];
    const double d = std::sqrt(dx * dx + dy * dy + dz * dz);
    mp.r_max = std::max(mp.r_max, d + c->r_max);
    monomials(dx, dy, dz, count, mono);
    for (const ShiftTerm& t : shift_table()) {
      if (t.k >= count) break;
      mp.moments[t.k] += t.coef * c->moments[t.j] * mono[t.k_minus_j];
    }
    // |s + d|^n <= (|s| + |d|)^n = sum_i C(n, i) |s|^i |d|^(n-i).
    for (int n = 0; n < abs_count; ++n)
      for (int i = 0; i <= n; ++i)
        mp.abs_moments[n] += binomial(n, i) * c->abs_moments[i] * std::pow(d, n - i);
  }
  mp.moments[0] = mass;
  finish(mp);
  return mp;
}

}  // namespace

Multipole m2m(std::span<const Multipole* const> children) {
  return m2m_of(children.size(), [&](std::size_t i) -> const Multipole& { return *children[i]; });
}

Multipole m2m(std::span<const Multipole> children) {
  return m2m_of(children.size(), [&](std::size_t i) -> const Multipole& { return children[i]; });
}

void pack(const Multipole& mp, int order, double* out) {
  assert(order >= 1 && order <= kMaxMultipoleOrder && mp.order == order);
  using L = PackedMultipole;
  out[L::mass] = mp.mass;
  for (int d = 0; d < 3; ++d) out[L::com + d] = mp.com[std::size_t(d)];
  out[L::r_max] = mp.r_max;
  const auto nm = std::size_t(moment_count(order + 1));
  std::copy_n(mp.traceless.begin(), nm, out + L::traceless);
  std::copy_n(mp.moments.begin(), nm, out + L::moments(order));
  std::copy_n(mp.abs_moments.begin(), order + 3, out + L::abs_moments(order));
  std::copy_n(mp.power.begin(), order + 2, out + L::power(order));
  std::copy_n(mp.traces.begin(), mp.traces.size(), out + L::traces(order));
}

Multipole unpack(const double* in, int order) {
  assert(order >= 1 && order <= kMaxMultipoleOrder);
  using L = PackedMultipole;
  Multipole mp;
  mp.order = order;
  mp.mass = in[L::mass];
  for (int d = 0; d < 3; ++d) mp.com[std::size_t(d)] = in[L::com + d];
  mp.r_max = in[L::r_max];
  const auto nm = std::size_t(moment_count(order + 1));
  std::copy_n(in + L::traceless, nm, mp.traceless.begin());
  std::copy_n(in + L::moments(order), nm, mp.moments.begin());
  std::copy_n(in + L::abs_moments(order), order + 3, mp.abs_moments.begin());
  std::copy_n(in + L::power(order), order + 2, mp.power.begin());
  std::copy_n(in + L::traces(order), mp.traces.size(), mp.traces.begin());
  return mp;
}

double m2p_force_error_bound(const Multipole& mp, int order, double d) {
  assert(order >= 1 && order <= mp.order);
  if (mp.abs_moments[order + 1] == 0) return 0.0;
  if (d <= mp.r_max) return std::numeric_limits<double>::infinity();
  const double gap = d - mp.r_max;
  return (order + 2) * mp.abs_moments[order + 1] / (std::pow(d, order + 1) * gap * gap);
}

double m2p_force_error_estimate(const Multipole& mp, int order, double d) {
  assert(order >= 1 && order <= mp.order);
  const int n = order + 1;
  return odd_factorial(n) / factorial(n) * (n + 1) * mp.power[n] / std::pow(d, n + 2);
}

}  // namespace banyan::gravity
