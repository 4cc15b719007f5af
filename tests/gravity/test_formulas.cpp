// Gravity formulas: softening kernels, P2P, multipoles (P2M, M2M, M2P) and the M2P error bound,
// checked against analytic results and O(N^2) direct summation.
#define BOOST_TEST_MODULE gravity
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <cfloat>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "gravity/multipole.h"
#include "gravity/p2p.h"
#include "gravity/softening.h"

using namespace banyan;
using namespace banyan::gravity;
using D = ScalarOps<double>;
using F = ScalarOps<float>;

namespace {

constexpr double kPi = 3.14159265358979323846;

struct KernelValue {
  double phi, f;
};

template <class Kernel>
KernelValue kernel_at(double r, double eps) {
  const SofteningLength len = softening_length(Kernel::kind, eps);
  double phi = 0, f = 0;
  softened_kernel<D>(Kernel{}, r * r, len.h, len.h_inv, phi, f);
  return {phi, f};
}

template <class Fn>
void for_each_kernel(Fn&& fn) {
  fn(Plummer{});
  fn(CubicSpline{});
  fn(WendlandC2{});
}

/// Largest radius worth scanning: 1.5 supports (Plummer: 5 epsilon).
template <class Kernel>
double scan_radius(double eps) {
  return Kernel::kCompact ? 1.5 * softening_length(Kernel::kind, eps).h : 5 * eps;
}

struct Cloud {
  std::vector<double> x, y, z, m;
  void add(double px, double py, double pz, double pm) {
    x.push_back(px), y.push_back(py), z.push_back(pz), m.push_back(pm);
  }
  std::size_t size() const { return m.size(); }
};

/// n particles uniform in an ellipsoid of semi-axes (ax, ay, az) about c, masses in [0.5, 1.5).
Cloud ellipsoid(std::mt19937_64& rng, int n, double ax, double ay, double az, std::array<double, 3> c = {}) {
  std::uniform_real_distribution<double> u(-1, 1), um(0.5, 1.5);
  Cloud cl;
  while (int(cl.size()) < n) {
    const double px = u(rng), py = u(rng), pz = u(rng);
    if (px * px + py * py + pz * pz > 1) continue;
    cl.add(c[0] + ax * px, c[1] + ay * py, c[2] + az * pz, um(rng));
  }
  return cl;
}

Cloud merge(const Cloud& a, const Cloud& b) {
  Cloud c = a;
  for (std::size_t i = 0; i < b.size(); ++i) c.add(b.x[i], b.y[i], b.z[i], b.m[i]);
  return c;
}

Multipole p2m_of(const Cloud& c, int order) { return p2m(c.x, c.y, c.z, c.m, order); }

/// Newtonian field of the cloud at p by direct summation (Plummer with epsilon = 0).
PointField exact_at(const Cloud& c, double px, double py, double pz) {
  return direct_field_at<Plummer>(c.x, c.y, c.z, c.m, 0.0, px, py, pz);
}

PointField m2p_at(const Multipole& mp, int order, double px, double py, double pz) {
  PointField out;
  m2p<D>(order, mp, px - mp.com[0], py - mp.com[1], pz - mp.com[2], out.ax, out.ay, out.az, out.pot);
  return out;
}

double norm(const PointField& p) { return std::sqrt(p.ax * p.ax + p.ay * p.ay + p.az * p.az); }
double force_difference(const PointField& a, const PointField& b) {
  return std::hypot(a.ax - b.ax, a.ay - b.ay, a.az - b.az);
}

/// n nearly uniform directions on the unit sphere (Fibonacci lattice).
std::vector<std::array<double, 3>> fibonacci_directions(int n) {
  std::vector<std::array<double, 3>> d;
  const double golden = kPi * (3.0 - std::sqrt(5.0));
  for (int i = 0; i < n; ++i) {
    const double z = 1.0 - (2.0 * i + 1.0) / n, s = std::sqrt(1.0 - z * z);
    d.push_back({s * std::cos(golden * i), s * std::sin(golden * i), z});
  }
  return d;
}

/// RMS over directions of the relative M2P force error at distance d from the centre of mass.
double rms_relative_error(const Cloud& c, const Multipole& mp, int order, double d,
                          const std::vector<std::array<double, 3>>& dirs) {
  double sum = 0;
  for (const auto& n : dirs) {
    const double px = mp.com[0] + d * n[0], py = mp.com[1] + d * n[1], pz = mp.com[2] + d * n[2];
    const PointField exact = exact_at(c, px, py, pz);
    const double e = force_difference(m2p_at(mp, order, px, py, pz), exact) / norm(exact);
    sum += e * e;
  }
  return std::sqrt(sum / dirs.size());
}

}  // namespace

// ---------------------------------------------------------------------------------------------
// Softening kernels

BOOST_AUTO_TEST_CASE(force_is_minus_derivative_of_potential) {
  // f = phi'(r)/r: compare f r with a central difference of phi. Step 1e-5 eps: truncation
  // ~ 1e-10 phi''', round-off ~ 1e-16 / 1e-5 = 1e-11 relative, so 1e-7 of 1/eps^2 is ample.
  const double eps = 0.7;
  for_each_kernel([&](auto k) {
    using K = decltype(k);
    const double rmax = scan_radius<K>(eps), step = 1e-5 * eps;
    for (int i = 1; i <= 400; ++i) {
      const double r = rmax * i / 400.0;
      const double dphi = (kernel_at<K>(r + step, eps).phi - kernel_at<K>(r - step, eps).phi) / (2 * step);
      const double fr = kernel_at<K>(r, eps).f * r;
      BOOST_TEST(std::fabs(fr - dphi) <= 1e-7 / (eps * eps), softening_name(K::kind) << " r=" << r);
    }
  });
}

BOOST_AUTO_TEST_CASE(newtonian_beyond_the_support) {
  const double eps = 0.3;
  for_each_kernel([&](auto k) {
    using K = decltype(k);
    if constexpr (K::kCompact) {
      const double h = softening_length(K::kind, eps).h;
      for (int i = 0; i <= 200; ++i) {
        const double r = h * (1.0 + 9.0 * i / 200.0);
        const KernelValue v = kernel_at<K>(r, eps);
        BOOST_TEST(v.phi == -1.0 / r, boost::test_tools::tolerance(4 * DBL_EPSILON));
        BOOST_TEST(v.f == 1.0 / (r * r * r), boost::test_tools::tolerance(8 * DBL_EPSILON));
      }
    } else {
      // Plummer tends to Newton: 1 - |phi| r = eps^2/(2 r^2) - 3/8 (eps/r)^4 + ...
      for (double r : {30 * eps, 100 * eps, 300 * eps}) {
        const double dev = 1.0 - (-kernel_at<K>(r, eps).phi) * r, lead = eps * eps / (2 * r * r);
        BOOST_TEST(std::fabs(dev / lead - 1.0) < 1e-3, "r=" << r);
      }
    }
  });
}

BOOST_AUTO_TEST_CASE(coincident_particles_finite_with_zero_force) {
  for_each_kernel([&](auto k) {
    using K = decltype(k);
    for (double eps : {0.25, 0.0}) {
      const SofteningLength len = softening_length(K::kind, eps);
      double ax = 0, ay = 0, az = 0, pot = 0;
      p2p<D, K>(0.0, 0.0, 0.0, 2.0, len.h, len.h_inv, ax, ay, az, pot);
      BOOST_TEST((ax == 0 && ay == 0 && az == 0), softening_name(K::kind));
      BOOST_TEST(std::isfinite(pot));
      // softened: the Plummer-equivalent depth -m/eps; unsoftened: the pair is ignored.
      BOOST_TEST(pot == (eps > 0 ? -2.0 / eps : 0.0), boost::test_tools::tolerance(1e-14));
      float fx = 0, fy = 0, fz = 0, fp = 0;
      p2p<F, K>(0.f, 0.f, 0.f, 2.f, float(len.h), float(len.h_inv), fx, fy, fz, fp);
      BOOST_TEST((fx == 0 && fy == 0 && fz == 0 && std::isfinite(fp)));
    }
  });
  // M2P at its own centre of mass adds nothing (and no NaN).
  std::mt19937_64 rng(7);
  const Multipole mp = p2m_of(ellipsoid(rng, 20, 1, 1, 1), 4);
  const PointField at_com = m2p_at(mp, 4, mp.com[0], mp.com[1], mp.com[2]);
  BOOST_TEST((at_com.ax == 0 && at_com.ay == 0 && at_com.az == 0 && at_com.pot == 0));
}

BOOST_AUTO_TEST_CASE(continuity_at_the_support_and_between_segments) {
  const double eps = 0.4, jump = 1e-9;
  for_each_kernel([&](auto k) {
    using K = decltype(k);
    if constexpr (K::kCompact) {
      const double h = softening_length(K::kind, eps).h;
      std::vector<double> joins{h};
      if (K::kind == SofteningKind::spline) joins.push_back(0.5 * h);
      for (double r : joins) {
        const KernelValue in = kernel_at<K>(r * (1 - jump), eps), out = kernel_at<K>(r * (1 + jump), eps);
        // The values' slopes are O(1/h^2) and O(1/h^4): a 2e-9 relative step moves them ~1e-8.
        BOOST_TEST(std::fabs(in.phi - out.phi) <= 1e-7 * std::fabs(in.phi), softening_name(K::kind) << r);
        BOOST_TEST(std::fabs(in.f - out.f) <= 1e-7 * std::fabs(in.f), softening_name(K::kind) << r);
      }
    }
  });
}

BOOST_AUTO_TEST_CASE(plummer_equivalent_softening) {
  // Every kernel's central potential is the Plummer sphere's, -1/eps, with its documented length.
  const double eps = 0.37;
  BOOST_TEST(softening_length(SofteningKind::plummer, eps).h == eps);
  BOOST_TEST(softening_length(SofteningKind::spline, eps).h == 2.8 * eps);
  BOOST_TEST(softening_length(SofteningKind::wendland_c2, eps).h == 3.0 * eps);
  BOOST_TEST(softening_support(SofteningKind::wendland_c2, eps) == 3.0 * eps);
  BOOST_TEST(std::isinf(softening_support(SofteningKind::plummer, eps)));
  for_each_kernel([&](auto k) {
    using K = decltype(k);
    BOOST_TEST(kernel_at<K>(0.0, eps).phi == -1.0 / eps, boost::test_tools::tolerance(1e-14));
    BOOST_TEST(std::isfinite(kernel_at<K>(0.0, eps).f));
  });
  BOOST_TEST(int(softening_from_name("wendland_c2")) == int(SofteningKind::wendland_c2));
  BOOST_TEST(int(softening_from_name("spline")) == int(SofteningKind::spline));
  BOOST_CHECK_THROW(softening_from_name("gaussian"), std::invalid_argument);
}

BOOST_AUTO_TEST_CASE(potential_solves_poisson_for_the_documented_density) {
  // Gauss: the enclosed mass is M(<r) = r^2 |g| = f r^3, so d(f r^3)/dr = 4 pi r^2 rho.
  const double eps = 0.5, step = 1e-5;
  for_each_kernel([&](auto k) {
    using K = decltype(k);
    const double rmax = scan_radius<K>(eps);
    auto enclosed = [&](double r) { return kernel_at<K>(r, eps).f * r * r * r; };
    for (int i = 1; i <= 300; ++i) {
      const double r = rmax * i / 300.0;
      const double dm = (enclosed(r + step) - enclosed(r - step)) / (2 * step);
      const double shell = 4 * kPi * r * r * softened_density(K::kind, r, eps);
      BOOST_TEST(std::fabs(dm - shell) <= 1e-7, softening_name(K::kind) << " r=" << r);
    }
    BOOST_TEST(enclosed(rmax) <= 1.0 + 1e-12);  // all the mass is inside the support
  });
}

// ---------------------------------------------------------------------------------------------
// P2P

BOOST_AUTO_TEST_CASE(p2p_acceleration_is_minus_gradient_of_potential) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  const double eps = 0.2, step = 1e-6;
  for_each_kernel([&](auto k) {
    using K = decltype(k);
    const SofteningLength len = softening_length(K::kind, eps);
    auto pot_at = [&](double dx, double dy, double dz) {
      double ax = 0, ay = 0, az = 0, pot = 0;
      p2p<D, K>(dx, dy, dz, 1.5, len.h, len.h_inv, ax, ay, az, pot);
      return pot;
    };
    for (int i = 0; i < 200; ++i) {
      const double dx = u(rng), dy = u(rng), dz = u(rng);
      double ax = 0, ay = 0, az = 0, pot = 0;
      p2p<D, K>(dx, dy, dz, 1.5, len.h, len.h_inv, ax, ay, az, pot);
      const double gx = (pot_at(dx + step, dy, dz) - pot_at(dx - step, dy, dz)) / (2 * step);
      const double gy = (pot_at(dx, dy + step, dz) - pot_at(dx, dy - step, dz)) / (2 * step);
      const double gz = (pot_at(dx, dy, dz + step) - pot_at(dx, dy, dz - step)) / (2 * step);
      const double scale = 1.5 / (eps * eps);  // |a| <= m / eps^2 roughly
      BOOST_TEST(std::fabs(ax + gx) <= 1e-6 * scale);
      BOOST_TEST(std::fabs(ay + gy) <= 1e-6 * scale);
      BOOST_TEST(std::fabs(az + gz) <= 1e-6 * scale);
    }
  });
}

BOOST_AUTO_TEST_CASE(p2p_float_matches_double_within_float_rounding) {
  // Same float inputs through ScalarOps<float> and ScalarOps<double>: the difference is float
  // arithmetic. Its size is set by the kernels' polynomial conditioning sum|c_i u^i| / |p(u)|,
  // largest for the Wendland force near u = 1 (349 / 1), and by the 30 sources' accumulated sums:
  // a few hundred float epsilons (6e-8) at worst; bounds of 3e-5 (force) and 2e-6 (potential,
  // whose terms all have one sign) relative to the double sum leave a factor >= 4 above what is
  // measured (logged below).
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> u(-0.5f, 0.5f), um(0.1f, 1.0f);
  for_each_kernel([&](auto k) {
    using K = decltype(k);
    const double eps = 0.1;
    const SofteningLength len = softening_length(K::kind, eps);
    double worst_a = 0, worst_p = 0;
    for (int t = 0; t < 300; ++t) {
      const float tx = u(rng) * 0.3f, ty = u(rng) * 0.3f, tz = u(rng) * 0.3f;
      double ax = 0, ay = 0, az = 0, pot = 0;
      float fx = 0, fy = 0, fz = 0, fp = 0;
      for (int j = 0; j < 30; ++j) {
        const float dx = tx - u(rng), dy = ty - u(rng), dz = tz - u(rng), m = um(rng);
        p2p<D, K>(dx, dy, dz, m, len.h, len.h_inv, ax, ay, az, pot);
        p2p<F, K>(dx, dy, dz, m, float(len.h), float(len.h_inv), fx, fy, fz, fp);
      }
      const double an = std::sqrt(ax * ax + ay * ay + az * az);
      worst_a = std::max(worst_a, std::hypot(fx - ax, fy - ay, fz - az) / an);
      worst_p = std::max(worst_p, std::fabs(fp - pot) / std::fabs(pot));
    }
    BOOST_TEST_MESSAGE(softening_name(K::kind)
                       << ": float vs double, worst relative |da| " << worst_a << ", |dphi| " << worst_p);
    BOOST_TEST(worst_a < 3e-5, softening_name(K::kind));
    BOOST_TEST(worst_p < 2e-6, softening_name(K::kind));
  });
}

BOOST_AUTO_TEST_CASE(direct_sum_obeys_newtons_third_law) {
  std::mt19937_64 rng(3);
  const Cloud c = ellipsoid(rng, 200, 1, 0.7, 0.5);
  const std::size_t n = c.size();
  for (auto kind : {SofteningKind::plummer, SofteningKind::spline, SofteningKind::wendland_c2}) {
    std::vector<double> ax(n), ay(n), az(n), pot(n);
    direct_sum(kind, c.x, c.y, c.z, c.m, 0.05, ax, ay, az, pot);
    double px = 0, py = 0, pz = 0, scale = 0;
    for (std::size_t i = 0; i < n; ++i) {
      px += c.m[i] * ax[i], py += c.m[i] * ay[i], pz += c.m[i] * az[i];
      scale += c.m[i] * std::sqrt(ax[i] * ax[i] + ay[i] * ay[i] + az[i] * az[i]);
    }
    BOOST_TEST(std::sqrt(px * px + py * py + pz * pz) <= 1e-13 * scale, softening_name(kind));
    for (std::size_t i = 0; i < n; ++i) BOOST_TEST_REQUIRE(pot[i] < 0);
  }
}

// ---------------------------------------------------------------------------------------------
// Multipoles

BOOST_AUTO_TEST_CASE(detraced_moments_are_traceless) {
  std::mt19937_64 rng(21);
  const Multipole mp = p2m_of(ellipsoid(rng, 150, 1.0, 0.6, 0.3, {0.3, -0.2, 0.1}), 4);
  BOOST_TEST(mp.traceless[0] == mp.mass);
  for (int i = 1; i <= 3; ++i) BOOST_TEST(std::fabs(mp.moments[i]) <= 1e-13 * mp.mass * mp.r_max);
  for (int n = 2; n <= kMaxMomentRank; ++n) {
    const double scale = mp.mass * std::pow(mp.r_max, n);
    for (int a = 0; a <= n - 2; ++a)
      for (int b = 0; a + b <= n - 2; ++b) {
        const int c = n - 2 - a - b;
        const double trace = mp.traceless[moment_index(a + 2, b, c)] +
                             mp.traceless[moment_index(a, b + 2, c)] +
                             mp.traceless[moment_index(a, b, c + 2)];
        BOOST_TEST(std::fabs(trace) <= 1e-13 * scale, "rank " << n);
      }
  }
}

namespace {
/// Legendre P_n(mu) and P_n'(mu), n = 0..N, by Bonnet's recursion.
void legendre(double mu, int nmax, std::vector<double>& p, std::vector<double>& dp) {
  p.assign(nmax + 1, 0.0);
  dp.assign(nmax + 1, 0.0);
  p[0] = 1;
  if (nmax >= 1) p[1] = mu, dp[1] = 1;
  for (int n = 1; n < nmax; ++n) {
    p[n + 1] = ((2 * n + 1) * mu * p[n] - n * p[n - 1]) / (n + 1);
    dp[n + 1] = dp[n - 1] + (2 * n + 1) * p[n];
  }
}
}  // namespace

BOOST_AUTO_TEST_CASE(m2p_equals_the_legendre_partial_sum) {
  // Independent of the Cartesian tensors: 1/|r - s| = sum_n |s|^n P_n(mu) / r^(n+1), mu = r^.s^,
  // so the order-p M2P is -sum_a m_a sum_{n<=p} b_a^n P_n / r^(n+1) and its gradient, about com.
  std::mt19937_64 rng(8);
  const Cloud c = ellipsoid(rng, 40, 1.0, 0.8, 0.5, {1, 2, 3});
  const Multipole mp = p2m_of(c, 4);
  std::vector<double> p, dp;
  for (const auto& n : fibonacci_directions(20)) {
    const double d = 3.0, rx = d * n[0], ry = d * n[1], rz = d * n[2];
    for (int order = 1; order <= 4; ++order) {
      PointField ref;
      for (std::size_t a = 0; a < c.size(); ++a) {
        const double sx = c.x[a] - mp.com[0], sy = c.y[a] - mp.com[1], sz = c.z[a] - mp.com[2];
        const double b = std::sqrt(sx * sx + sy * sy + sz * sz);
        const double mu = (rx * sx + ry * sy + rz * sz) / (d * b);
        legendre(mu, order, p, dp);
        for (int k = 0; k <= order; ++k) {
          const double w = c.m[a] * std::pow(b, k) / std::pow(d, k + 2);
          ref.pot -= c.m[a] * std::pow(b, k) / std::pow(d, k + 1) * p[k];
          // grad(P_k(mu) / r^(k+1)) = [-(k+1) P_k r^ + P_k'(mu) (s^ - mu r^)] / r^(k+2)
          ref.ax += w * (-(k + 1) * p[k] * n[0] + dp[k] * (sx / b - mu * n[0]));
          ref.ay += w * (-(k + 1) * p[k] * n[1] + dp[k] * (sy / b - mu * n[1]));
          ref.az += w * (-(k + 1) * p[k] * n[2] + dp[k] * (sz / b - mu * n[2]));
        }
      }
      const PointField got = m2p_at(mp, order, mp.com[0] + rx, mp.com[1] + ry, mp.com[2] + rz);
      BOOST_TEST(force_difference(got, ref) <= 1e-13 * norm(ref), "order " << order);
      BOOST_TEST(got.pot == ref.pot, boost::test_tools::tolerance(1e-13));
    }
  }
}

BOOST_AUTO_TEST_CASE(m2m_of_children_equals_p2m_of_the_union) {
  std::mt19937_64 rng(13);
  // Eight children: clumps at the corners of a cube, of different sizes and masses.
  std::vector<Cloud> kids;
  Cloud all;
  for (int i = 0; i < 8; ++i) {
    const double sx = i & 1 ? 1 : -1, sy = i & 2 ? 1 : -1, sz = i & 4 ? 1 : -1;
    kids.push_back(ellipsoid(rng, 10 + 7 * i, 0.2 + 0.05 * i, 0.3, 0.25, {sx * 0.5, sy * 0.4, sz * 0.6}));
    all = merge(all, kids.back());
  }
  for (int order = 1; order <= kMaxMultipoleOrder; ++order) {
    std::vector<Multipole> children;
    for (const Cloud& k : kids) children.push_back(p2m_of(k, order));
    const Multipole up = m2m(children), ref = p2m_of(all, order);
    BOOST_TEST(up.mass == ref.mass, boost::test_tools::tolerance(1e-14));
    for (int i = 0; i < 3; ++i) BOOST_TEST(std::fabs(up.com[i] - ref.com[i]) <= 1e-14);
    for (int i = 0; i < moment_count(order + 1); ++i) {
      const detail::Exponents e = detail::exponents_of(i);
      const double scale = ref.mass * std::pow(ref.r_max, e.a + e.b + e.c);
      BOOST_TEST(std::fabs(up.moments[i] - ref.moments[i]) <= 1e-13 * scale, "order " << order << " k " << i);
      BOOST_TEST(std::fabs(up.traceless[i] - ref.traceless[i]) <= 1e-13 * scale,
                 "order " << order << " k " << i);
    }
    // Bookkeeping that M2M can only bound.
    BOOST_TEST(up.r_max >= ref.r_max);
    for (int n = 0; n <= order + 2; ++n) BOOST_TEST(up.abs_moments[n] >= ref.abs_moments[n] * (1 - 1e-13));
    // Fields agree too.
    const PointField a = m2p_at(up, order, 5, -3, 2), b = m2p_at(ref, order, 5, -3, 2);
    BOOST_TEST(force_difference(a, b) <= 1e-13 * norm(b));
  }
  BOOST_CHECK_THROW(p2m_of(all, 5), std::invalid_argument);
}

BOOST_AUTO_TEST_CASE(a_packed_multipole_holds_every_value_its_order_fills) {
  // The tree stores multipoles packed for the run's order (PackedMultipole): unpacking must give
  // back every field bit for bit (P2M leaves the entries above the order zero), the M2P view
  // must read the same moments, and neighbouring entries of a pool must not overlap.
  std::mt19937_64 rng(17);
  const Cloud c = ellipsoid(rng, 50, 0.3, 0.2, 0.25, {0.1, -0.2, 0.3});
  const Cloud d = ellipsoid(rng, 30, 0.2, 0.3, 0.1, {-0.4, 0.2, 0.1});
  for (int order = 1; order <= kMaxMultipoleOrder; ++order) {
    const Multipole a = p2m_of(c, order), b = p2m_of(d, order);
    std::vector<double> pool(2 * std::size_t(PackedMultipole::size(order)), std::nan(""));
    pack(a, order, pool.data());
    pack(b, order, pool.data() + PackedMultipole::size(order));
    for (const double v : pool) BOOST_TEST(!std::isnan(v));  // every slot written, none twice-claimed
    for (int k = 0; k < 2; ++k) {
      const Multipole& want = k == 0 ? a : b;
      const Multipole got = unpack(pool.data() + k * PackedMultipole::size(order), order);
      BOOST_TEST(got.order == want.order);
      BOOST_TEST(got.mass == want.mass);
      BOOST_TEST(got.r_max == want.r_max);
      BOOST_TEST((got.com == want.com));
      BOOST_TEST((got.moments == want.moments), "order " << order);
      BOOST_TEST((got.traceless == want.traceless), "order " << order);
      BOOST_TEST((got.abs_moments == want.abs_moments), "order " << order);
      BOOST_TEST((got.power == want.power), "order " << order);
      BOOST_TEST((got.traces == want.traces), "order " << order);
    }
    const PackedView v = packed_view(pool.data(), order);
    BOOST_TEST(v.mass == a.mass);
    for (int i = 0; i < moment_count(order); ++i) BOOST_TEST(v.traceless[i] == a.traceless[std::size_t(i)]);
    for (int i = 0; i < moment_count(order); ++i) BOOST_TEST(v.moments[i] == a.moments[std::size_t(i)]);
    for (std::size_t i = 0; i < a.traces.size(); ++i) BOOST_TEST(v.traces[i] == a.traces[i]);
    const PointField full = m2p_at(a, order, 3, -2, 1);
    double ax = 0, ay = 0, az = 0, pot = 0;
    m2p<D>(order, v, 3 - a.com[0], -2 - a.com[1], 1 - a.com[2], ax, ay, az, pot);
    BOOST_TEST(ax == full.ax);
    BOOST_TEST(ay == full.ay);
    BOOST_TEST(az == full.az);
    BOOST_TEST(pot == full.pot);
  }
  // Order 2, the default: the packed form is under half the full one.
  BOOST_TEST(PackedMultipole::size(2) * sizeof(double) < sizeof(Multipole) / 2);
}

BOOST_AUTO_TEST_CASE(m2p_error_falls_with_order_as_a_power_law) {
  // A random cluster (r_max ~ 1); targets on 400 nearly uniform directions at distance d.
  // Mean-square relative error over directions: e_p(d)^2 = sum_{n>p} A_n^2 d^-2n, since the
  // gradients of solid harmonics of different degrees are orthogonal on the sphere (the lattice
  // averages the cross terms away to ~1e-3), so e_p falls like d^-(p+1) up to the factor
  // sqrt(1 + rho/d^2), rho = (A_{p+2}/A_{p+1})^2. For a random cluster A_{n+1}/A_n is of order
  // c_{n+1}/c_n r_max <= 3 r_max, so e_p(8)/e_p(16) = 2^(p+1) sqrt((1 + rho/64)/(1 + rho/256))
  // is within 5% of 2^(p+1) (and e_p(16)/e_p(32) closer still): allow a factor 1.1.
  std::mt19937_64 rng(2024);
  const Cloud c = ellipsoid(rng, 300, 1, 1, 1);
  const Multipole mp = p2m_of(c, 4);
  const auto dirs = fibonacci_directions(400);
  for (double d : {3.0, 6.0}) {
    double previous = std::numeric_limits<double>::infinity();
    for (int order = 1; order <= 4; ++order) {
      const double e = rms_relative_error(c, mp, order, d * mp.r_max, dirs);
      BOOST_TEST_MESSAGE("d/r_max " << d << " order " << order << ": RMS relative force error " << e);
      BOOST_TEST(e < previous, "d/r_max " << d << " order " << order);
      previous = e;
    }
  }
  for (int order = 1; order <= 4; ++order) {
    const double e8 = rms_relative_error(c, mp, order, 8 * mp.r_max, dirs);
    const double e16 = rms_relative_error(c, mp, order, 16 * mp.r_max, dirs);
    const double e32 = rms_relative_error(c, mp, order, 32 * mp.r_max, dirs);
    const double expect = std::pow(2.0, order + 1);
    BOOST_TEST_MESSAGE("order " << order << ": e(8)/e(16) = " << e8 / e16 << ", e(16)/e(32) = " << e16 / e32
                                << ", expected " << expect);
    BOOST_TEST(e8 / e16 > expect / 1.1);
    BOOST_TEST(e8 / e16 < expect * 1.1);
    BOOST_TEST(e16 / e32 > expect / 1.1);
    BOOST_TEST(e16 / e32 < expect * 1.1);
  }
}

BOOST_AUTO_TEST_CASE(m2p_error_bound_holds_and_estimate_tracks) {
  // Random configurations (uniform, flattened, two clumps, a heavy outlier, a few particles, and
  // an M2M-built parent), random directions, d/r_max from 1.2 to 20: the bound must always hold;
  // the estimate (first omitted term only) is checked for d >= 3 r_max.
  std::mt19937_64 rng(99);
  std::vector<Cloud> clouds;
  clouds.push_back(ellipsoid(rng, 200, 1, 1, 1));
  clouds.push_back(ellipsoid(rng, 200, 1, 1, 0.1));
  clouds.push_back(merge(ellipsoid(rng, 60, 0.2, 0.2, 0.2, {-0.7, 0, 0}),
                         ellipsoid(rng, 90, 0.3, 0.2, 0.2, {0.5, 0.1, 0})));
  {
    Cloud c = ellipsoid(rng, 50, 0.3, 0.3, 0.3);
    c.add(1.0, 0.2, -0.1, 20.0);
    clouds.push_back(c);
  }
  clouds.push_back(ellipsoid(rng, 3, 1, 1, 1));
  std::uniform_real_distribution<double> u(-1, 1);
  for (int order = 1; order <= 4; ++order) {
    double worst_bound = 0, worst_estimate = 0, log_sum = 0;
    int samples = 0;
    for (std::size_t ci = 0; ci <= clouds.size(); ++ci) {
      // The last case: an M2M parent of the first two clouds shifted apart (bounded r_max, B_n).
      Cloud c;
      Multipole mp;
      if (ci < clouds.size()) {
        c = clouds[ci];
        mp = p2m_of(c, order);
      } else {
        Cloud a = clouds[0], b = clouds[2];
        for (double& x : b.x) x += 1.5;
        c = merge(a, b);
        const std::vector<Multipole> kids{p2m_of(a, order), p2m_of(b, order)};
        mp = m2m(kids);
      }
      for (double ratio : {1.2, 1.5, 2.0, 3.0, 5.0, 10.0, 20.0})
        for (int t = 0; t < 40; ++t) {
          double nx = u(rng), ny = u(rng), nz = u(rng);
          const double nn = std::sqrt(nx * nx + ny * ny + nz * nz);
          const double d = ratio * mp.r_max;
          const double px = mp.com[0] + d * nx / nn, py = mp.com[1] + d * ny / nn,
                       pz = mp.com[2] + d * nz / nn;
          const double err = force_difference(m2p_at(mp, order, px, py, pz), exact_at(c, px, py, pz));
          const double bound = m2p_force_error_bound(mp, order, d);
          BOOST_TEST_REQUIRE(err <= bound * (1 + 1e-9) + 1e-15 * mp.mass / (d * d));
          worst_bound = std::max(worst_bound, err / bound);
          if (ratio >= 3.0) {
            const double est = m2p_force_error_estimate(mp, order, d);
            worst_estimate = std::max(worst_estimate, err / est);
            log_sum += std::log(err / est);
            ++samples;
          }
        }
    }
    const double typical = std::exp(log_sum / samples);
    BOOST_TEST_MESSAGE("order " << order << ": max error/bound " << worst_bound
                                << "; d >= 3 r_max: max error/estimate " << worst_estimate
                                << ", geometric mean " << typical);
    // The estimate bounds the first omitted term; the later ones add (at d >= 3 r_max) up to
    // ~ (p+3)/(p+2) c_{p+2}/c_{p+1} |T^(p+2)| / (|T^(p+1)| d) of it.
    BOOST_TEST(worst_estimate < 2.0, "order " << order);
    BOOST_TEST(typical > 0.05, "order " << order);
  }
}

BOOST_AUTO_TEST_CASE(m2p_float_matches_double) {
  std::mt19937_64 rng(31);
  const Cloud c = ellipsoid(rng, 100, 1, 0.8, 0.6, {10, 20, 30});
  const Multipole mp = p2m_of(c, 4);
  double worst = 0;
  for (const auto& n : fibonacci_directions(100)) {
    const float dx = float(4 * n[0]), dy = float(4 * n[1]), dz = float(4 * n[2]);
    for (int order = 1; order <= 4; ++order) {
      PointField d;
      float fx = 0, fy = 0, fz = 0, fp = 0;
      m2p<D>(order, mp, dx, dy, dz, d.ax, d.ay, d.az, d.pot);
      m2p<F>(order, mp, dx, dy, dz, fx, fy, fz, fp);
      worst = std::max(worst, std::hypot(fx - d.ax, fy - d.ay, fz - d.az) / norm(d));
      BOOST_TEST(fp == d.pot, boost::test_tools::tolerance(1e-6));
    }
  }
  BOOST_TEST_MESSAGE("M2P float vs double: worst relative |da| " << worst);
  BOOST_TEST(worst < 1e-6);  // ~10 rounding steps of 6e-8 on terms no larger than the monopole
}

// --- The short-range (TreePM) forms: gravity/short_range.h, p2p_short, m2p_short ---

BOOST_AUTO_TEST_CASE(short_range_factors_are_the_split_kernel_derivatives) {
  // chi_0 = erfc(u) to Abramowitz & Stegun 7.1.26's 1.5e-7; chi_1 = erfc(u) + 2u/sqrt(pi) e^-u^2;
  // and every chi_{l+1} = chi_l - u chi_l'(u) / (2l+1) (central differences, step 1e-5: error
  // ~1e-10 of the values, bound 1e-8 on top of the erfc error's derivative, itself ~1e-6).
  for (double u = 0; u <= 4.0; u += 0.125) {
    const auto e = erfc_gauss<D>(u);
    BOOST_TEST(std::fabs(short_range_chi<D, 0>(e, u) - std::erfc(u)) <= 1.5e-7, "u = " << u);
    const double chi1 = std::erfc(u) + 2 * u / std::sqrt(kPi) * std::exp(-u * u);
    BOOST_TEST(std::fabs(short_range_chi<D, 1>(e, u) - chi1) <= 1.5e-7, "u = " << u);
    // The derivatives of the exact functions: chi_l with std::erfc in place of the fit.
    auto exact = [](int l, double v) {
      const auto ev = erfc_gauss<D>(v);
      const double shift = std::erfc(v) - ev.erfc;
      switch (l) {
        case 0: return short_range_chi<D, 0>(ev, v) + shift;
        case 1: return short_range_chi<D, 1>(ev, v) + shift;
        case 2: return short_range_chi<D, 2>(ev, v) + shift;
        case 3: return short_range_chi<D, 3>(ev, v) + shift;
        case 4: return short_range_chi<D, 4>(ev, v) + shift;
        default: return short_range_chi<D, 5>(ev, v) + shift;
      }
    };
    const double h = 1e-5;
    for (int l = 0; l < 5; ++l) {
      const double derivative = (exact(l, u + h) - exact(l, u - h)) / (2 * h);
      const double next = exact(l, u) - u * derivative / (2 * l + 1);
      BOOST_TEST(std::fabs(exact(l + 1, u) - next) <= 1e-8 * std::max(1.0, std::fabs(next)),
                 "l = " << l << ", u = " << u);
    }
  }
}

BOOST_AUTO_TEST_CASE(m2p_short_without_split_is_m2p) {
  // inv_2rs = 0: u = 0 and every chi = 1 (to the fit's 1e-9 at 0), so the trace-full expansion
  // of the radial function must equal the traceless Newtonian M2P (round-off and the fit: 1e-8).
  std::mt19937_64 rng(21);
  const Cloud c = ellipsoid(rng, 40, 1.0, 0.8, 0.5, {1, 2, 3});
  const Multipole mp = p2m_of(c, 4);
  for (const auto& n : fibonacci_directions(12))
    for (int order = 1; order <= 4; ++order) {
      const double dx = 3 * n[0], dy = 3 * n[1], dz = 3 * n[2];
      PointField a, b;
      m2p<D>(order, mp, dx, dy, dz, a.ax, a.ay, a.az, a.pot);
      m2p_short<D>(order, mp, dx, dy, dz, 0.0, b.ax, b.ay, b.az, b.pot);
      BOOST_TEST(force_difference(a, b) <= 1e-8 * norm(a), "order " << order);
      BOOST_TEST(std::fabs(a.pot - b.pot) <= 1e-8 * std::fabs(a.pot), "order " << order);
    }
}

BOOST_AUTO_TEST_CASE(m2p_short_converges_to_the_short_range_sum) {
  // A cloud of extent ~1 seen from d = 3 (as the tree accepts it at theta ~0.7), with r_s from
  // 2 d to d / 4 (where the short-range force is e^-4 of Newtonian): the order-p M2P of the split
  // kernel against the direct sum of p2p_short (no softening). Its error must fall with the even
  // orders (the odd ones add little where the cloud's odd moments are small) and, measured on the
  // scale of the Newtonian force of the cloud (what the target feels in all), be no larger than
  // 1.5 times the Newtonian M2P's own error at that order for r_s >= d/2: the split adds no
  // error of its own beyond the Taylor series'. At r_s = d/4 the kernel varies on a scale below
  // the cloud's size and the series converges more slowly (measured up to 2.1 times; bound 3):
  // the opening criteria, which estimate the Newtonian error, are that much optimistic there.
  std::mt19937_64 rng(22);
  const Cloud c = ellipsoid(rng, 60, 1.0, 0.8, 0.5);
  const Multipole mp = p2m_of(c, 4);
  const SofteningLength len = softening_length(SofteningKind::wendland_c2, 0);
  for (double r_s : {6.0, 3.0, 1.5, 0.75}) {
    for (const auto& n : fibonacci_directions(12)) {
      const double px = mp.com[0] + 3 * n[0], py = mp.com[1] + 3 * n[1], pz = mp.com[2] + 3 * n[2];
      PointField ref, newton;
      for (std::size_t a = 0; a < c.size(); ++a) {
        p2p_short<D, WendlandC2>(px - c.x[a], py - c.y[a], pz - c.z[a], c.m[a], len.h, len.h_inv, 0.5 / r_s,
                                 ref.ax, ref.ay, ref.az, ref.pot);
        p2p<D, WendlandC2>(px - c.x[a], py - c.y[a], pz - c.z[a], c.m[a], len.h, len.h_inv, newton.ax, newton.ay,
                           newton.az, newton.pot);
      }
      double even_before = std::numeric_limits<double>::infinity();
      for (int order = 1; order <= 4; ++order) {
        PointField got;
        m2p_short<D>(order, mp, px - mp.com[0], py - mp.com[1], pz - mp.com[2], 0.5 / r_s, got.ax, got.ay, got.az,
                     got.pot);
        const double e = force_difference(got, ref) / norm(newton);
        const double e_newton = force_difference(m2p_at(mp, order, px, py, pz), newton) / norm(newton);
        if (order % 2 == 0) {
          BOOST_TEST(e < even_before, "r_s " << r_s << " order " << order);
          even_before = e;
        }
        BOOST_TEST(e <= (r_s >= 1.5 ? 1.5 : 3.0) * e_newton, "r_s " << r_s << " order " << order << ": " << e << " against Newtonian "
                                                << e_newton);
      }
    }
  }
}

BOOST_AUTO_TEST_CASE(p2p_short_force_is_minus_gradient_of_its_potential) {
  // The split pair: a = -grad(m phi chi_0) with chi_1 from the same fit; the fit's erfc is not
  // exactly the derivative's (1.5e-7 absolute), so the bound is 1e-6 of the Newtonian force.
  const SofteningLength len = softening_length(SofteningKind::wendland_c2, 0.01);
  const double inv_2rs = 0.5 / 0.1;
  for (double r = 0.05; r < 0.8; r += 0.05) {
    const double h = 1e-6;
    auto pot_at = [&](double x) {
      double ax = 0, ay = 0, az = 0, pot = 0;
      p2p_short<D, WendlandC2>(x, 0.3 * r, 0.0, 1.0, len.h, len.h_inv, inv_2rs, ax, ay, az, pot);
      return pot;
    };
    double ax = 0, ay = 0, az = 0, pot = 0;
    p2p_short<D, WendlandC2>(r, 0.3 * r, 0.0, 1.0, len.h, len.h_inv, inv_2rs, ax, ay, az, pot);
    const double numeric = -(pot_at(r + h) - pot_at(r - h)) / (2 * h);
    BOOST_TEST(std::fabs(ax - numeric) <= 1e-6 / (r * r), "r = " << r);
  }
}

BOOST_AUTO_TEST_CASE(softening_dh_term_is_minus_h_times_the_length_derivative) {
  // Adaptive softening's correction sums phi + r^2 f = -h dphi/dh (gravity/softening.h): compare
  // with a central difference of phi in h (step 1e-5 h: truncation ~1e-10, rounding ~1e-11 of
  // 1/h), over the support and beyond it, where it is exactly 0.
  const double h = 0.8, step = 1e-5 * h;
  auto check = [&](auto k) {
    using K = decltype(k);
    for (int i = 0; i <= 300; ++i) {
      const double r = 1.5 * h * i / 300.0, r2 = r * r;
      double pp = 0, fp = 0, pm = 0, fm = 0;
      softened_kernel<D>(k, r2, h + step, 1 / (h + step), pp, fp);
      softened_kernel<D>(k, r2, h - step, 1 / (h - step), pm, fm);
      const double expected = -h * (pp - pm) / (2 * step);
      const double term = softening_dh_term<D>(k, r2, h, 1 / h);
      BOOST_TEST(std::fabs(term - expected) <= 1e-7 / h, softening_name(K::kind) << " r=" << r);
      if (r >= h) BOOST_TEST(term == 0.0);
    }
  };
  check(CubicSpline{});
  check(WendlandC2{});
}

BOOST_AUTO_TEST_CASE(p2p_adaptive_is_symmetric_and_the_mean_of_both_kernels) {
  // phi_ij = (phi(r, h_i) + phi(r, h_j)) / 2 (Price & Monaghan 2007, eq. 19): the same for i on
  // j as for j on i (Newton's third law to rounding), p2p() itself for equal lengths, and a
  // collisionless source (signed length <= 0) gives p2p() at its fixed length.
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(-1, 1), len(0.1, 1.5);
  auto check = [&](auto k) {
    using K = decltype(k);
    for (int t = 0; t < 200; ++t) {
      const double dx = u(rng), dy = u(rng), dz = u(rng), hi = len(rng), hj = len(rng), mi = 0.7, mj = 1.3;
      double a[4] = {0, 0, 0, 0}, b[4] = {0, 0, 0, 0};
      p2p_adaptive<D, K>(dx, dy, dz, mj, hi, 1 / hi, hj, 1 / hj, a[0], a[1], a[2], a[3]);
      p2p_adaptive<D, K>(-dx, -dy, -dz, mi, hj, 1 / hj, hi, 1 / hi, b[0], b[1], b[2], b[3]);
      for (int d = 0; d < 3; ++d) BOOST_TEST(std::fabs(mi * a[d] + mj * b[d]) <= 1e-14 * std::fabs(mi * a[d]) + 1e-300);
      BOOST_TEST(std::fabs(a[3] / mj - b[3] / mi) <= 1e-14 * std::fabs(a[3] / mj));
      // The mean of the two fixed-length pairs.
      double pi[4] = {0, 0, 0, 0}, pj[4] = {0, 0, 0, 0};
      p2p<D, K>(dx, dy, dz, mj, hi, 1 / hi, pi[0], pi[1], pi[2], pi[3]);
      p2p<D, K>(dx, dy, dz, mj, hj, 1 / hj, pj[0], pj[1], pj[2], pj[3]);
      for (int d = 0; d < 4; ++d)
        BOOST_TEST(std::fabs(a[d] - 0.5 * (pi[d] + pj[d])) <= 1e-14 * (std::fabs(pi[d]) + std::fabs(pj[d])) + 1e-300);
      // A collisionless source: the fixed length for both halves.
      double c[4] = {0, 0, 0, 0};
      p2p_adaptive<D, K>(dx, dy, dz, mj, hi, 1 / hi, -hj, 1 / hj, c[0], c[1], c[2], c[3]);
      for (int d = 0; d < 4; ++d) BOOST_TEST(c[d] == pj[d]);
    }
  };
  check(CubicSpline{});
  check(WendlandC2{});
}
