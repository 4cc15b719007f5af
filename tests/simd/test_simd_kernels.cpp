// The SIMD back end against the scalar reference: for every compiled target this CPU supports,
// each kernel of simd/kernels.h gives the scalar formula's answer within a rounding bound, on
// random, clustered and edge cases (r = 0, r at the support radius, one particle, counts that are
// not a multiple of the vector width, a target among its own neighbours).
//
// The bound. Both paths evaluate the same formula; per term they differ by a few roundings
// (fused against separate multiply-adds, 1/sqrt from a Newton step in float), and the sums are
// taken in another order (lanes, then a lane reduction). With u the unit roundoff of the type,
// n the number of terms and S = sum_k |term_k| (the condition of the sum),
//     |simd - scalar| <= C (n + kappa) u S,   C = 8
// (Higham 2002, Accuracy and Stability of Numerical Algorithms, eq. 4.4: a recursive sum of n
// terms has |error| <= (n-1) u S), plus the per-term error of the formula, kappa u |term|, where
// kappa is the formula's condition number: the sum of the absolute values of the parts that
// cancel. It matters where a kernel polynomial cancels: the Wendland C2 softening force
// 14 - 84u^2 + 140u^3 - 90u^4 + 21u^5 is 1 at u = 1 from parts summing to 349 (kappa = 400 for
// P2P); SPH kernels are evaluated in factored form, but dW/dh = -(d f + q f') cancels between
// its two parts (kappa = 32). The tests use S from the scalar terms.
#define BOOST_TEST_MODULE simd_kernels
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "base/aligned.h"
#include "gravity/gravity_tree.h"
#include "gravity/interactions.h"
#include "gravity/multipole_pool.h"
#include "gravity/multipole.h"
#include "gravity/p2p.h"
#include "hydro/kernels.h"
#include "hydro/sph_interactions.h"
#include "simd/kernels.h"

using namespace banyan;

namespace {

constexpr double kUlpsPerTerm = 8;
constexpr double kKappaP2P = 400, kKappaSph = 32;

template <class T>
double unit_roundoff() {
  return std::numeric_limits<T>::epsilon() / 2;
}

using simd::padded;

/// Runs `body(target_name)` once per compiled target that this CPU supports, then restores auto.
template <class F>
void for_each_target(F&& body) {
  simd::select_target("auto");
  const auto targets = simd::compiled_targets();
  BOOST_REQUIRE(!targets.empty());
  for (const auto& t : targets) {
    BOOST_TEST_CONTEXT("target " << t) {
      simd::select_target(t);
      BOOST_TEST(simd::dispatched_target() == t);
      body(t);
    }
  }
  simd::select_target("auto");
}

/// Points: a clustered cloud (Gaussian core inside a uniform halo) of n points in a box of side L.
struct Cloud {
  std::vector<double> x, y, z, m;
};
Cloud make_cloud(std::size_t n, double L, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(-0.5 * L, 0.5 * L), mass(0.5, 1.5);
  std::normal_distribution<double> g(0, 0.05 * L);
  Cloud c;
  for (std::size_t k = 0; k < n; ++k) {
    const bool core = k % 2 == 0;
    c.x.push_back(core ? g(rng) : u(rng));
    c.y.push_back(core ? g(rng) : u(rng));
    c.z.push_back(core ? g(rng) : u(rng));
    c.m.push_back(mass(rng) / double(n));
  }
  return c;
}

// ---------------------------------------------------------------------------------------
// Gravity P2P
// ---------------------------------------------------------------------------------------

/// Compares simd::gravity_p2p<T> with the scalar p2p<ScalarOps<T>> sum for targets = sources.
/// inv_2rs > 0: the short-range form of periodic TreePM, gravity::p2p_short.
template <class T>
void check_p2p(const Cloud& c, gravity::SofteningKind kind, double epsilon, std::size_t n_targets,
               double inv_2rs = 0) {
  const std::size_t ns = c.m.size(), ns_pad = padded(ns);
  AlignedVector<T> sx(ns_pad, 0), sy(ns_pad, 0), sz(ns_pad, 0), sm(ns_pad, 0);
  for (std::size_t k = 0; k < ns; ++k)
    sx[k] = T(c.x[k]), sy[k] = T(c.y[k]), sz[k] = T(c.z[k]), sm[k] = T(c.m[k]);
  AlignedVector<T> ax(n_targets, 0), ay(n_targets, 0), az(n_targets, 0), pot(n_targets, 0);
  const auto len = gravity::softening_length(kind, epsilon);
  simd::gravity_p2p(simd::P2PBatch<T>{sx.data(), sy.data(), sz.data(), n_targets, sx.data(), sy.data(),
                                      sz.data(), sm.data(), ns_pad, kind, len.h, len.h_inv, inv_2rs, ax.data(),
                                      ay.data(), az.data(), pot.data()});
  const double u = unit_roundoff<T>();
  gravity::with_softening(kind, [&](auto k) {
    using K = decltype(k);
    using O = ScalarOps<T>;
    for (std::size_t t = 0; t < n_targets; ++t) {
      T rx = 0, ry = 0, rz = 0, rp = 0;
      double sum_ax = 0, sum_ay = 0, sum_az = 0, sum_p = 0;  // S of each component
      for (std::size_t j = 0; j < ns; ++j) {
        T tx = 0, ty = 0, tz = 0, tp = 0;
        if (inv_2rs > 0)
          gravity::p2p_short<O, K>(sx[t] - sx[j], sy[t] - sy[j], sz[t] - sz[j], sm[j], T(len.h), T(len.h_inv),
                                   T(inv_2rs), tx, ty, tz, tp);
        else
          gravity::p2p<O, K>(sx[t] - sx[j], sy[t] - sy[j], sz[t] - sz[j], sm[j], T(len.h), T(len.h_inv), tx, ty,
                             tz, tp);
        rx += tx, ry += ty, rz += tz, rp += tp;
        sum_ax += std::fabs(tx), sum_ay += std::fabs(ty), sum_az += std::fabs(tz), sum_p += std::fabs(tp);
      }
      const double bound = kUlpsPerTerm * (double(ns) + kKappaP2P) * u;
      BOOST_TEST_CONTEXT("target " << t << " kernel " << gravity::softening_name(kind)) {
        BOOST_TEST(std::isfinite(double(ax[t])));
        BOOST_TEST(std::fabs(double(ax[t]) - double(rx)) <= bound * sum_ax + 1e-300);
        BOOST_TEST(std::fabs(double(ay[t]) - double(ry)) <= bound * sum_ay + 1e-300);
        BOOST_TEST(std::fabs(double(az[t]) - double(rz)) <= bound * sum_az + 1e-300);
        BOOST_TEST(std::fabs(double(pot[t]) - double(rp)) <= bound * sum_p + 1e-300);
      }
    }
  });
}

/// simd::gravity_p2p<T> with adaptive softening (th, sh, sh_inv) against gravity::p2p_adaptive /
/// p2p in ScalarOps<T>: lengths of 0.5..2 times `h`, every third particle collisionless (signed
/// length -h), targets the first n_targets of them.
template <class T>
void check_p2p_adaptive(const Cloud& c, gravity::SofteningKind kind, double h, std::size_t n_targets) {
  const std::size_t ns = c.m.size(), ns_pad = padded(ns);
  AlignedVector<T> sx(ns_pad, 0), sy(ns_pad, 0), sz(ns_pad, 0), sm(ns_pad, 0), sh(ns_pad, 0), sh_inv(ns_pad, 0);
  for (std::size_t k = 0; k < ns; ++k) {
    sx[k] = T(c.x[k]), sy[k] = T(c.y[k]), sz[k] = T(c.z[k]), sm[k] = T(c.m[k]);
    sh[k] = k % 3 == 2 ? T(-h) : T(h * (0.5 + 1.5 * double(k % 7) / 6.0));
    sh_inv[k] = T(1) / (sh[k] > 0 ? sh[k] : -sh[k]);
  }
  AlignedVector<T> ax(n_targets, 0), ay(n_targets, 0), az(n_targets, 0), pot(n_targets, 0);
  simd::P2PBatch<T> batch{sx.data(), sy.data(), sz.data(), n_targets, sx.data(), sy.data(), sz.data(),
                          sm.data(), ns_pad,    kind,      0.0,       0.0,       0.0,       ax.data(),
                          ay.data(), az.data(), pot.data()};
  batch.th = sh.data(), batch.sh = sh.data(), batch.sh_inv = sh_inv.data();
  simd::gravity_p2p(batch);
  const double u = unit_roundoff<T>();
  gravity::with_softening(kind, [&](auto k) {
    using K = decltype(k);
    using O = ScalarOps<T>;
    for (std::size_t t = 0; t < n_targets; ++t) {
      T rx = 0, ry = 0, rz = 0, rp = 0;
      double sum_ax = 0, sum_ay = 0, sum_az = 0, sum_p = 0;
      const T hi = sh[t] > 0 ? sh[t] : -sh[t];
      for (std::size_t j = 0; j < ns; ++j) {
        T tx = 0, ty = 0, tz = 0, tp = 0;
        if (sh[t] > 0)
          gravity::p2p_adaptive<O, K>(sx[t] - sx[j], sy[t] - sy[j], sz[t] - sz[j], sm[j], hi, T(1) / hi, sh[j],
                                      sh_inv[j], tx, ty, tz, tp);
        else
          gravity::p2p<O, K>(sx[t] - sx[j], sy[t] - sy[j], sz[t] - sz[j], sm[j], hi, T(1) / hi, tx, ty, tz, tp);
        rx += tx, ry += ty, rz += tz, rp += tp;
        sum_ax += std::fabs(tx), sum_ay += std::fabs(ty), sum_az += std::fabs(tz), sum_p += std::fabs(tp);
      }
      const double bound = kUlpsPerTerm * (double(ns) + kKappaP2P) * u;
      BOOST_TEST_CONTEXT("adaptive, target " << t << " kernel " << gravity::softening_name(kind)) {
        BOOST_TEST(std::fabs(double(ax[t]) - double(rx)) <= bound * sum_ax + 1e-300);
        BOOST_TEST(std::fabs(double(ay[t]) - double(ry)) <= bound * sum_ay + 1e-300);
        BOOST_TEST(std::fabs(double(az[t]) - double(rz)) <= bound * sum_az + 1e-300);
        BOOST_TEST(std::fabs(double(pot[t]) - double(rp)) <= bound * sum_p + 1e-300);
      }
    }
  });
}

}  // namespace

BOOST_AUTO_TEST_CASE(p2p_adaptive_matches_scalar_on_every_target) {
  for_each_target([](const std::string&) {
    for (auto kind : {gravity::SofteningKind::spline, gravity::SofteningKind::wendland_c2}) {
      const Cloud c = make_cloud(203, 1.0, 7);
      check_p2p_adaptive<double>(c, kind, 0.05, 37);
      check_p2p_adaptive<float>(c, kind, 0.05, 37);
    }
  });
}

BOOST_AUTO_TEST_CASE(p2p_matches_scalar_on_every_target) {
  for_each_target([](const std::string&) {
    for (auto kind : {gravity::SofteningKind::plummer, gravity::SofteningKind::spline,
                      gravity::SofteningKind::wendland_c2}) {
      // Clustered cloud, a count not a multiple of any vector width; softening such that the
      // core's pairs straddle the support radius.
      const Cloud c = make_cloud(203, 1.0, 7);
      check_p2p<double>(c, kind, 0.02, 37);
      check_p2p<float>(c, kind, 0.02, 37);
      // One particle (only its own, r = 0, term) and zero softening.
      const Cloud one = make_cloud(1, 1.0, 3);
      check_p2p<double>(one, kind, 0.01, 1);
      check_p2p<double>(c, kind, 0.0, 5);
      // The short-range form (r_s = 0.3 of the cloud's extent: pairs on both sides of r_s).
      check_p2p<double>(c, kind, 0.02, 37, 0.5 / 0.3);
      check_p2p<float>(c, kind, 0.02, 37, 0.5 / 0.3);
    }
  });
}

/// simd::gravity_p2p<T> over every source in one call, and over blocks of `block` sources
/// with the sums carried (P2PBatch::carry): the same bits on every target.
template <class T>
void check_p2p_blocks(const Cloud& c, gravity::SofteningKind kind, std::size_t n_targets, std::size_t block,
                      bool adaptive) {
  const std::size_t ns = c.m.size(), ns_pad = padded(ns);
  AlignedVector<T> sx(ns_pad, 0), sy(ns_pad, 0), sz(ns_pad, 0), sm(ns_pad, 0), sh(ns_pad, 0), sh_inv(ns_pad, 0);
  for (std::size_t k = 0; k < ns; ++k) {
    sx[k] = T(c.x[k]), sy[k] = T(c.y[k]), sz[k] = T(c.z[k]), sm[k] = T(c.m[k]);
    sh[k] = T(k % 3 == 0 ? -0.02 : 0.01 + 0.02 * double(k % 7) / 7), sh_inv[k] = T(1) / std::fabs(sh[k]);
  }
  const auto len = gravity::softening_length(kind, 0.02);
  auto batch = [&](const T* x, const T* y, const T* z, const T* m, const T* h, const T* h_inv, std::size_t n,
                   T* out) {
    simd::P2PBatch<T> b{sx.data(), sy.data(), sz.data(), n_targets, x, y, z, m, n, kind, len.h, len.h_inv, 0.0,
                        out, out + n_targets, out + 2 * n_targets, out + 3 * n_targets};
    if (adaptive) b.th = sh.data(), b.sh = h, b.sh_inv = h_inv;
    return b;
  };
  AlignedVector<T> whole(4 * n_targets, 0), blocked(4 * n_targets, 0), carry(4 * simd::padding() * n_targets, 0);
  simd::gravity_p2p(batch(sx.data(), sy.data(), sz.data(), sm.data(), sh.data(), sh_inv.data(), ns_pad, whole.data()));
  for (std::size_t first = 0; first < ns_pad; first += block) {
    const std::size_t n = std::min(block, ns_pad - first);
    auto b = batch(sx.data() + first, sy.data() + first, sz.data() + first, sm.data() + first, sh.data() + first,
                   sh_inv.data() + first, n, blocked.data());
    b.carry = carry.data(), b.first_block = first == 0, b.last_block = first + n == ns_pad;
    simd::gravity_p2p(b);
  }
  for (std::size_t k = 0; k < whole.size(); ++k) BOOST_TEST(blocked[k] == whole[k], "entry " << k);
}

BOOST_AUTO_TEST_CASE(p2p_in_blocks_of_sources_gives_the_bits_of_one_call_on_every_target) {
  // The walk packs a group's sources a block at a time; the kernel carries each target's vector
  // sums between the blocks, so the lanes see the same sources in the same order as one call.
  for_each_target([](const std::string&) {
    const Cloud c = make_cloud(1000, 1.0, 11);
    for (auto kind : {gravity::SofteningKind::plummer, gravity::SofteningKind::wendland_c2})
      for (bool adaptive : {false, true}) {
        if (adaptive && kind == gravity::SofteningKind::plummer) continue;  // compact kernels only
        check_p2p_blocks<float>(c, kind, 37, 256, adaptive);
        check_p2p_blocks<double>(c, kind, 37, 64, adaptive);
        check_p2p_blocks<float>(c, kind, 5, simd::padding(), adaptive);  // many blocks of one width
      }
  });
}

BOOST_AUTO_TEST_CASE(p2p_coincident_and_support_edge_are_finite) {
  // Two sources on top of the target and one exactly at the support radius H = 3 epsilon.
  for_each_target([](const std::string&) {
    const double eps = 0.1;
    Cloud c;
    c.x = {0, 0, 0, 3 * eps, 1e-12};
    c.y = {0, 0, 0, 0, 0};
    c.z = {0, 0, 0, 0, 0};
    c.m = {1, 1, 1, 1, 1};
    check_p2p<double>(c, gravity::SofteningKind::wendland_c2, eps, 5);
    check_p2p<float>(c, gravity::SofteningKind::wendland_c2, eps, 5);
    check_p2p<double>(c, gravity::SofteningKind::spline, eps, 5);
  });
}

// ---------------------------------------------------------------------------------------
// Gravity M2P
// ---------------------------------------------------------------------------------------

BOOST_AUTO_TEST_CASE(m2p_matches_scalar_on_every_target) {
  const Cloud src = make_cloud(150, 0.2, 11);
  const Cloud tgt = make_cloud(45, 0.3, 12);  // 45: not a multiple of the width
  // Newtonian, then the short-range form of periodic TreePM (r_s = 1: the targets at ~2 r_s)
  // with the two multipoles at image shifts.
  for (const double inv_2rs : {0.0, 0.5})
  for (int order = 1; order <= 4; ++order) {
    const gravity::Multipole mp = gravity::p2m(src.x, src.y, src.z, src.m, order);
    // Targets about 2 units away from the multipole.
    const double origin[3] = {2.0, 0.5, -0.3};
    for_each_target([&](const std::string&) {
      auto run = [&]<class T>(T) {
        const std::size_t n = tgt.m.size(), n_pad = padded(n);
        AlignedVector<T> tx(n_pad, 0), ty(n_pad, 0), tz(n_pad, 0), ax(n_pad, 0), ay(n_pad, 0), az(n_pad, 0),
            pot(n_pad, 0);
        for (std::size_t k = 0; k < n; ++k) tx[k] = T(tgt.x[k]), ty[k] = T(tgt.y[k]), tz[k] = T(tgt.z[k]);
        std::vector<double> packed(std::size_t(gravity::PackedMultipole::size(order)));
        gravity::pack(mp, order, packed.data());
        const double* list[2] = {packed.data(), packed.data()};
        const std::array<double, 3> shifts[2] = {{0.25, 0, 0}, {0, -0.25, 0.125}};
        simd::gravity_m2p(simd::M2PBatch<T>{tx.data(),
                                            ty.data(),
                                            tz.data(),
                                            n_pad,
                                            list,
                                            2,
                                            order,
                                            {origin[0], origin[1], origin[2]},
                                            inv_2rs > 0 ? shifts : nullptr,
                                            inv_2rs,
                                            ax.data(),
                                            ay.data(),
                                            az.data(),
                                            pot.data()});
        for (std::size_t k = 0; k < n; ++k) {
          double rx = 0, ry = 0, rz = 0, rp = 0;
          const double dx = origin[0] + tgt.x[k] - mp.com[0], dy = origin[1] + tgt.y[k] - mp.com[1],
                       dz = origin[2] + tgt.z[k] - mp.com[2];
          if (inv_2rs > 0) {
            for (const auto& sh : shifts)
              gravity::m2p_short<ScalarOps<double>>(order, mp, dx - sh[0], dy - sh[1], dz - sh[2], inv_2rs, rx, ry,
                                                     rz, rp);
            rx *= 0.5, ry *= 0.5, rz *= 0.5, rp *= 0.5;  // compared with 2 r below
          } else {
            gravity::m2p<ScalarOps<double>>(order, mp, dx, dy, dz, rx, ry, rz, rp);
          }
          // Two identical multipoles: twice the field. The terms of an order-p expansion are each
          // below the monopole's size; mixed precision also rounds the separations once (1 ulp
          // of T relative to |dx|), so the bound is C (number of terms) u |a_monopole|.
          const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
          const double a0 = 2 * mp.mass / (r * r), p0 = 2 * mp.mass / r;
          const double terms = gravity::moment_count(order);
          const double bound = kUlpsPerTerm * terms * unit_roundoff<T>();
          BOOST_TEST(std::fabs(double(ax[k]) - 2 * rx) <= bound * a0);
          BOOST_TEST(std::fabs(double(ay[k]) - 2 * ry) <= bound * a0);
          BOOST_TEST(std::fabs(double(az[k]) - 2 * rz) <= bound * a0);
          BOOST_TEST(std::fabs(double(pot[k]) - 2 * rp) <= bound * p0);
        }
      };
      BOOST_TEST_CONTEXT("order " << order << " inv_2rs " << inv_2rs) {
        run(double{});
        run(float{});
      }
    });
  }
}

// ---------------------------------------------------------------------------------------
// SPH density and force
// ---------------------------------------------------------------------------------------

namespace {

/// A gas cloud with the per-particle quantities of the force loop.
struct Gas {
  std::vector<double> x, y, z, vx, vy, vz, m, h, rho, p, c, f, visc, u, bin;
  std::vector<double> alpha_d;  ///< the conduction switch's coefficients
};

Gas make_gas(std::size_t n, int dim, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> pos(0, 1), vel(-1, 1), one(0.5, 1.5);
  Gas g;
  for (std::size_t k = 0; k < n; ++k) {
    g.x.push_back(pos(rng));
    g.y.push_back(dim >= 2 ? pos(rng) : 0);
    g.z.push_back(dim >= 3 ? pos(rng) : 0);
    g.vx.push_back(vel(rng)), g.vy.push_back(dim >= 2 ? vel(rng) : 0),
        g.vz.push_back(dim >= 3 ? vel(rng) : 0);
    g.m.push_back(one(rng));
    g.h.push_back(0.15 * one(rng));
    g.rho.push_back(one(rng)), g.p.push_back(one(rng)), g.c.push_back(one(rng)), g.f.push_back(one(rng));
    g.visc.push_back(one(rng)), g.u.push_back(one(rng));
    g.bin.push_back(double(k % 7));
    g.alpha_d.push_back(0.1 * double(k % 9));  // 0 .. 0.8, no draw (the other values stay as they were)
  }
  // Edge cases: a particle on top of particle 0, one exactly at particle 0's support radius
  // (H = gamma_K h, set by the caller through h), one at 1e-12 h.
  g.x[1] = g.x[0], g.y[1] = g.y[0], g.z[1] = g.z[0];
  g.x[2] = g.x[0] + 1e-12 * g.h[0], g.y[2] = g.y[0], g.z[2] = g.z[0];
  // A particle at a tiny smoothing length (as at SPH:h_min): its support holds no neighbour,
  // while its own j-side support still reaches none either; and one with zero mass.
  g.h[4] = 1e-9;
  g.m[5] = 0;
  return g;
}

struct Packed {
  AlignedVector<double> x, y, z, vx, vy, vz, m, h_inv, pt, rho, p, c, visc, u, bin;
  AlignedVector<double> gravity;  ///< adaptive softening's gravity term, of the pressure term's size
  AlignedVector<double> alpha_d;  ///< the conduction switch's coefficients
  /// `gravity`: with the adaptive-softening term (else none).
  simd::SphNeighbours view(std::size_t n, bool with_gravity = false) const {
    return {x.data(),  y.data(),   z.data(), vx.data(), vy.data(),   vz.data(), m.data(),   h_inv.data(),
            pt.data(), rho.data(), p.data(), c.data(),  visc.data(), u.data(),  bin.data(), n,
            with_gravity ? gravity.data() : nullptr, alpha_d.data()};
  }
};

/// The three conduction forms, and force_pair for a form chosen at run time.
constexpr hydro::Conduction kConductionForms[] = {hydro::Conduction::off, hydro::Conduction::constant,
                                                  hydro::Conduction::switched};
template <class K, class O>
hydro::ForceTerms<O> force_terms(hydro::Conduction c, double dx, double dy, double dz, double dvx, double dvy,
                                 double dvz, double r2, const hydro::ForceParticle<O>& pi,
                                 const hydro::ForceParticle<O>& pj) {
  using hydro::Conduction;
  switch (c) {
    case Conduction::constant:
      return hydro::force_pair<K, Conduction::constant, O>(dx, dy, dz, dvx, dvy, dvz, r2, pi, pj, 3.0, 1.0, true);
    case Conduction::switched:
      return hydro::force_pair<K, Conduction::switched, O>(dx, dy, dz, dvx, dvy, dvz, r2, pi, pj, 3.0, 1.0, true);
    default:
      return hydro::force_pair<K, Conduction::off, O>(dx, dy, dz, dvx, dvy, dvz, r2, pi, pj, 3.0, 1.0, true);
  }
}

Packed pack(const Gas& g) {
  const std::size_t n = g.m.size(), n_pad = padded(n);
  Packed p;
  for (auto* v : {&p.x, &p.y, &p.z, &p.vx, &p.vy, &p.vz, &p.m, &p.h_inv, &p.pt, &p.rho, &p.p, &p.c, &p.visc,
                  &p.u, &p.bin, &p.gravity, &p.alpha_d})
    v->assign(n_pad, 0.0);
  for (std::size_t k = 0; k < n; ++k) {
    p.x[k] = g.x[k], p.y[k] = g.y[k], p.z[k] = g.z[k], p.vx[k] = g.vx[k], p.vy[k] = g.vy[k],
    p.vz[k] = g.vz[k];
    p.m[k] = g.m[k], p.h_inv[k] = 1 / g.h[k], p.pt[k] = g.f[k] * g.p[k] / (g.rho[k] * g.rho[k]);
    p.rho[k] = g.rho[k], p.p[k] = g.p[k], p.c[k] = g.c[k], p.visc[k] = g.visc[k], p.u[k] = g.u[k];
    p.bin[k] = g.bin[k];
    p.alpha_d[k] = g.alpha_d[k];
    p.gravity[k] = -0.3 * p.pt[k] * double(k % 5);  // zeta <= 0: the term opposes the pressure's
  }
  return p;
}

/// The scalar reference of the density loop: for every neighbour j != i of target i with
/// r^2 < H2, calls term(j, dx, dy, dz, r2, t) with the pair's terms t (hydro::density_pair).
template <class K, class F>
void for_each_density_term(const Gas& g, std::size_t i, double h_inv, double H2, F&& term) {
  using O = ScalarOps<double>;
  for (std::size_t j = 0; j < g.m.size(); ++j) {
    const double dx = g.x[i] - g.x[j], dy = g.y[i] - g.y[j], dz = g.z[i] - g.z[j];
    const double r2 = dx * dx + dy * dy + dz * dz;
    if (j == i || !(r2 < H2)) continue;
    auto t = hydro::DensitySums<O>::zero();
    hydro::density_pair<K, O>(dx, dy, dz, g.vx[i] - g.vx[j], g.vy[i] - g.vy[j], g.vz[i] - g.vz[j], r2, g.m[j],
                              h_inv, true, t);
    term(j, dx, dy, dz, r2, t);
  }
}

/// Runs body(kernel_functions, gas, dim, kernel, name) for every SPH kernel in 1, 2 and 3
/// dimensions on make_gas(61, dim, seed + dim), with particle 3 exactly at particle 0's support
/// radius along x.
template <class F>
void for_each_kernel_and_dimension(unsigned seed, F&& body) {
  for (int dim = 1; dim <= 3; ++dim) {
    for (const auto& [kernel, name] : hydro::kKernelNames) {
      Gas g = make_gas(61, dim, seed + dim);
      hydro::dispatch_kernel(kernel, dim, [&](auto kf) {
        using K = decltype(kf);
        g.x[3] = g.x[0] + K::support_factor * g.h[0], g.y[3] = g.y[0], g.z[3] = g.z[0];
        body(kf, g, dim, kernel, std::string(name));
      });
    }
  }
}

}  // namespace

BOOST_AUTO_TEST_CASE(sph_density_and_force_match_scalar_on_every_target) {
  using O = ScalarOps<double>;
  const double u = unit_roundoff<double>();
  double lap_seen = 0;
  for_each_kernel_and_dimension(5, [&](auto kf, Gas& g, int dim, hydro::Kernel kernel,
                                       const std::string& name) {
    using K = decltype(kf);
    const Packed p = pack(g);
    const std::size_t n = g.m.size();
    for_each_target([&](const std::string&) {
      for (std::size_t i = 0; i < 8; ++i) {
        BOOST_TEST_CONTEXT("dim " << dim << " kernel " << name << " target " << i) {
          // Density.
          double out[6] = {0, 0, 0, 0, 0, 0};
          simd::sph_density(
              kernel, dim,
              {g.x[i], g.y[i], g.z[i], g.vx[i], g.vy[i], g.vz[i], 1 / g.h[i], static_cast<std::ptrdiff_t>(i)},
              p.view(n), out);
          auto s = hydro::DensitySums<O>::zero();
          double abs_rho = 0, abs_drho = 0, abs_div = 0;
          const double H2 = K::support_factor * K::support_factor * g.h[i] * g.h[i];
          std::size_t terms = 0;
          for_each_density_term<K>(
              g, i, 1 / g.h[i], H2, [&](std::size_t, double, double, double, double, auto t) {
                s.rho += t.rho, s.rho_dh += t.rho_dh, s.div_v += t.div_v;
                abs_rho += std::fabs(t.rho), abs_drho += std::fabs(t.rho_dh), abs_div += std::fabs(t.div_v);
                ++terms;
              });
          const double bound = kUlpsPerTerm * (double(terms) + kKappaSph) * u;
          BOOST_TEST(std::fabs(out[0] - s.rho) <= bound * abs_rho + 1e-300);
          BOOST_TEST(std::fabs(out[1] - s.rho_dh) <= bound * abs_drho + 1e-300);
          BOOST_TEST(std::fabs(out[2] - s.div_v) <= bound * abs_div + 1e-300);
          // Force, with each conduction form, with and without adaptive softening's term.
          for (int variant = 0; variant < 6; ++variant) {
            const hydro::Conduction cond = kConductionForms[variant % 3];
            const bool grav = variant >= 3;
            const double gi = grav ? p.gravity[i] : 0.0;
            const simd::SphForceTarget t{g.x[i],  g.y[i],   g.z[i], g.vx[i], g.vy[i],   g.vz[i],
                                         1 / g.h[i], p.pt[i], g.rho[i], g.p[i], g.c[i],  g.visc[i],
                                         g.u[i],  static_cast<std::ptrdiff_t>(i), gi, g.alpha_d[i]};
            simd::SphForceResult r{0, 0, 0, 0, g.c[i], 99};
            simd::sph_force(kernel, dim, cond, 3.0, 1.0, t, p.view(n, grav), r);
            hydro::ForceParticle<O> pi{1 / g.h[i], p.pt[i], g.rho[i], g.p[i], g.c[i], g.visc[i], g.u[i], g.alpha_d[i], gi};
            double ax = 0, du = 0, vsig = g.c[i], min_bin = 99, abs_ax = 0, abs_du = 0;
            double lap = 0, abs_lap = 0, visc_max = 0, lap_conditioning = 0;
            // The Laplacian's terms divide dW/dr by r: dW/dr's own rounding (absolute, up to
            // kKappaSph u of the kernel's largest slope D_i: the polynomial forms cancel near 0)
            // is magnified by H/r for close pairs (particles 0, 1, 2 here sit 1e-12 h apart).
            double slope_i = 0;
            for (int q = 1; q <= 64; ++q)
              slope_i = std::max(slope_i, std::fabs(K::template dw_dr<O>(K::support_factor * g.h[i] * q / 64.0,
                                                                         1 / g.h[i])));
            std::size_t nf = 0;
            for (std::size_t j = 0; j < n; ++j) {
              const double dx = g.x[i] - g.x[j], dy = g.y[i] - g.y[j], dz = g.z[i] - g.z[j];
              const double r2 = dx * dx + dy * dy + dz * dz;
              const double Hmax = K::support_factor * std::max(g.h[i], g.h[j]);
              if (j == i || !(r2 < Hmax * Hmax)) continue;
              hydro::ForceParticle<O> pj{1 / g.h[j], p.pt[j],  g.rho[j],     g.p[j],
                                         g.c[j],     g.visc[j], g.u[j],       g.alpha_d[j],
                                         grav ? p.gravity[j] : 0.0};
              const auto f = force_terms<K, O>(cond, dx, dy, dz, g.vx[i] - g.vx[j], g.vy[i] - g.vy[j],
                                               g.vz[i] - g.vz[j], r2, pi, pj);
              ax -= g.m[j] * f.acc * dx, abs_ax += std::fabs(g.m[j] * f.acc * dx);
              du += g.m[j] * f.du_i_unit, abs_du += std::fabs(g.m[j] * f.du_i_unit);
              vsig = std::max(vsig, f.v_signal);
              min_bin = std::min(min_bin, g.bin[j]);
              if (cond == hydro::Conduction::switched) {
                lap += g.m[j] * f.laplace_u_i_unit, abs_lap += std::fabs(g.m[j] * f.laplace_u_i_unit);
                visc_max = std::max(visc_max, g.visc[j]);
                if (r2 > 0 && r2 < std::pow(K::support_factor * g.h[i], 2))
                  lap_conditioning += g.m[j] * std::fabs(g.u[i] - g.u[j]) / g.rho[j] * slope_i / std::sqrt(r2);
              }
              ++nf;
            }
            const double fb = kUlpsPerTerm * (double(nf) + kKappaSph) * u;
            BOOST_TEST_CONTEXT("conduction " << int(cond) << " gravity term " << grav) {
              BOOST_TEST(std::isfinite(r.ax));
              BOOST_TEST(std::fabs(r.ax - ax) <= fb * abs_ax + 1e-300);
              BOOST_TEST(std::fabs(r.du_dt - du) <= fb * abs_du + 1e-300);
              BOOST_TEST(std::fabs(r.v_signal - vsig) <= 4 * u * vsig);
              BOOST_TEST(r.min_bin == min_bin);
              // The switch's sums: the same bound as du (a sum of as many terms) plus the close
              // pairs' conditioning; the largest neighbour viscosity exactly (a max of the same
              // values). Zero without the switch.
              BOOST_TEST(std::fabs(r.laplace_u - lap) <= fb * abs_lap + kKappaSph * u * lap_conditioning + 1e-300);
              BOOST_TEST(r.viscosity_max == visc_max);
              if (cond == hydro::Conduction::switched) lap_seen += abs_lap;
            }
          }
        }
      }
    });
  });
  // Most targets have neighbours within their own support (the Laplacian's range).
  BOOST_TEST(lap_seen > 0);
}

BOOST_AUTO_TEST_CASE(sph_force_in_float_matches_scalar_on_every_target) {
  // Scheduler:sph_precision mixed: the force loop in float lanes on values of order one (the
  // engine makes them dimensionless; the cloud here already is). The reference is the scalar
  // formula in double on the same inputs rounded to float, so what is compared is the float
  // arithmetic alone, within C (n + kappa) u_float S as above (the rounding of the inputs is
  // the engine's, measured end to end in tests/simd/test_simd_end_to_end.cpp), plus, for pairs
  // within 16 u_float of the support radius H (r^2 / H^2 within 32 u_float of 1; particle 3
  // sits there), the size of their terms at the inner edge of that zone: in float, 1 - r/H is
  // there only known to a few u_float, so the loop may count the pair or not and evaluate its
  // term anywhere in the zone (the kernels' derivatives vanish at H and rise inwards: small, not
  // zero).
  using O = ScalarOps<double>;
  const double u = unit_roundoff<float>();
  auto to_float = [](std::vector<double>& v) {
    for (double& x : v) x = double(float(x));
  };
  for_each_kernel_and_dimension(17, [&](auto kf, Gas& g, int dim, hydro::Kernel kernel,
                                        const std::string& name) {
    using K = decltype(kf);
    for (auto* v :
         {&g.x, &g.y, &g.z, &g.vx, &g.vy, &g.vz, &g.m, &g.h, &g.rho, &g.p, &g.c, &g.f, &g.visc, &g.u, &g.alpha_d})
      to_float(*v);
    const Packed p = pack(g);
    const std::size_t n = g.m.size(), n_pad = padded(n);
    // The float copy: every entry of the double pack rounded (h_inv and the pressure term
    // too, and the reference takes those rounded values).
    std::vector<AlignedVector<float>> f(16, AlignedVector<float>(n_pad, 0.0f));
    const AlignedVector<double>* from[16] = {&p.x,  &p.y,   &p.z, &p.vx, &p.vy,   &p.vz, &p.m,  &p.h_inv,
                                             &p.pt, &p.rho, &p.p, &p.c,  &p.visc, &p.u,  &p.bin, &p.alpha_d};
    for (int a = 0; a < 16; ++a)
      for (std::size_t k = 0; k < n_pad; ++k) f[a][k] = float((*from[a])[k]);
    const simd::SphNeighboursT<float> view{f[0].data(),  f[1].data(),  f[2].data(),  f[3].data(),
                                           f[4].data(),  f[5].data(),  f[6].data(),  f[7].data(),
                                           f[8].data(),  f[9].data(),  f[10].data(), f[11].data(),
                                           f[12].data(), f[13].data(), f[14].data(), n,
                                           nullptr,      f[15].data()};
    auto rounded = [&](int a, std::size_t k) { return double(f[a][k]); };
    for_each_target([&](const std::string&) {
      for (std::size_t i = 0; i < 8; ++i) {
        for (hydro::Conduction cond : kConductionForms) {
          BOOST_TEST_CONTEXT("dim " << dim << " kernel " << name << " target " << i << " conduction "
                                    << int(cond)) {
            const simd::SphForceTarget t{
                g.x[i],        g.y[i],   g.z[i], g.vx[i], g.vy[i],   g.vz[i], rounded(7, i),
                rounded(8, i), g.rho[i], g.p[i], g.c[i],  g.visc[i], g.u[i],  static_cast<std::ptrdiff_t>(i),
                0.0,           g.alpha_d[i]};
            simd::SphForceResult r{0, 0, 0, 0, g.c[i], 99};
            simd::sph_force(kernel, dim, cond, 3.0, 1.0, t, view, r);
            hydro::ForceParticle<O> pi{rounded(7, i), rounded(8, i), g.rho[i], g.p[i],
                                       g.c[i],        g.visc[i],     g.u[i],   g.alpha_d[i], 0.0};
            double ax = 0, du = 0, vsig = g.c[i], min_bin = 99, abs_ax = 0, abs_du = 0;
            double edge_ax = 0, edge_du = 0, lap = 0, abs_lap = 0, edge_lap = 0;
            // The largest neighbour viscosity over the pairs surely inside the support and over
            // those that may be counted (within 32 u_float of r^2 = H^2 on either side).
            double visc_inner = 0, visc_outer = 0;
            std::size_t nf = 0;
            for (std::size_t j = 0; j < n; ++j) {
              const double dx = g.x[i] - g.x[j], dy = g.y[i] - g.y[j], dz = g.z[i] - g.z[j];
              const double r2 = dx * dx + dy * dy + dz * dz;
              const double Hmax = K::support_factor / std::min(rounded(7, i), rounded(7, j));
              if (j != i && cond == hydro::Conduction::switched) {
                if (r2 < (1 - 32 * u) * Hmax * Hmax) visc_inner = std::max(visc_inner, g.visc[j]);
                if (r2 < (1 + 32 * u) * Hmax * Hmax) visc_outer = std::max(visc_outer, g.visc[j]);
              }
              if (j == i || !(r2 < Hmax * Hmax)) continue;
              const bool at_edge = r2 > (1 - 32 * u) * Hmax * Hmax;
              hydro::ForceParticle<O> pj{rounded(7, j), rounded(8, j), g.rho[j],     g.p[j],
                                         g.c[j],        g.visc[j],     g.u[j],       g.alpha_d[j],
                                         0.0};
              const auto fp = force_terms<K, O>(cond, dx, dy, dz, g.vx[i] - g.vx[j], g.vy[i] - g.vy[j],
                                                g.vz[i] - g.vz[j], r2, pi, pj);
              ax -= g.m[j] * fp.acc * dx, abs_ax += std::fabs(g.m[j] * fp.acc * dx);
              du += g.m[j] * fp.du_i_unit, abs_du += std::fabs(g.m[j] * fp.du_i_unit);
              const bool switched = cond == hydro::Conduction::switched;
              if (switched)
                lap += g.m[j] * fp.laplace_u_i_unit, abs_lap += std::fabs(g.m[j] * fp.laplace_u_i_unit);
              if (at_edge) {
                const double shrink = (1 - 16 * u) * Hmax / std::sqrt(r2);
                const double ex = dx * shrink, ey = dy * shrink, ez = dz * shrink;
                const double er2 = ex * ex + ey * ey + ez * ez;
                const auto fe = force_terms<K, O>(cond, ex, ey, ez, g.vx[i] - g.vx[j], g.vy[i] - g.vy[j],
                                                  g.vz[i] - g.vz[j], er2, pi, pj);
                edge_ax += std::fabs(g.m[j] * fe.acc * ex), edge_du += std::fabs(g.m[j] * fe.du_i_unit);
                if (switched) edge_lap += std::fabs(g.m[j] * fe.laplace_u_i_unit);
              }
              vsig = std::max(vsig, fp.v_signal);
              min_bin = std::min(min_bin, g.bin[j]);
              ++nf;
            }
            const double fb = kUlpsPerTerm * (double(nf) + kKappaSph) * u;
            BOOST_TEST(std::isfinite(r.ax));
            BOOST_TEST(std::fabs(r.ax - ax) <= fb * abs_ax + edge_ax + 1e-300);
            BOOST_TEST(std::fabs(r.du_dt - du) <= fb * abs_du + edge_du + 1e-300);
            BOOST_TEST(std::fabs(r.v_signal - vsig) <= 4 * u * vsig);
            BOOST_TEST(r.min_bin == min_bin);
            // The switch's Laplacian sum as du (with its edge zone); the largest neighbour
            // viscosity is one of the (float-exact) values of the pairs the loop may count.
            BOOST_TEST(std::fabs(r.laplace_u - lap) <= fb * abs_lap + edge_lap + 1e-300);
            BOOST_TEST(r.viscosity_max >= visc_inner);
            BOOST_TEST(r.viscosity_max <= visc_outer);
          }
        }
      }
    });
  });
}

BOOST_AUTO_TEST_CASE(sph_density_in_float_matches_scalar_on_every_target) {
  // The density loop in float lanes (Scheduler:sph_precision mixed), against the scalar formula
  // in double on the same float-rounded inputs, with the bound of the float force test above
  // (pairs within 16 u_float of the support counted at the inner edge of that zone).
  using O = ScalarOps<double>;
  const double u = unit_roundoff<float>();
  for_each_kernel_and_dimension(29, [&](auto kf, Gas& g, int dim, hydro::Kernel kernel,
                                        const std::string& name) {
    using K = decltype(kf);
    for (auto* v : {&g.x, &g.y, &g.z, &g.vx, &g.vy, &g.vz, &g.m, &g.h})
      for (double& x : *v) x = double(float(x));
    const std::size_t n = g.m.size(), n_pad = padded(n);
    std::vector<AlignedVector<float>> f(7, AlignedVector<float>(n_pad, 0.0f));
    const std::vector<double>* from[7] = {&g.x, &g.y, &g.z, &g.vx, &g.vy, &g.vz, &g.m};
    for (int a = 0; a < 7; ++a)
      for (std::size_t k = 0; k < n; ++k) f[a][k] = float((*from[a])[k]);
    const simd::SphNeighboursT<float> view{
        f[0].data(), f[1].data(), f[2].data(), f[3].data(), f[4].data(), f[5].data(), f[6].data(), nullptr,
        nullptr,     nullptr,     nullptr,     nullptr,     nullptr,     nullptr,     nullptr,     n};
    for_each_target([&](const std::string&) {
      for (std::size_t i = 0; i < 8; ++i) {
        BOOST_TEST_CONTEXT("dim " << dim << " kernel " << name << " target " << i) {
          const double h_inv = double(float(1 / g.h[i]));
          double out[6] = {0, 0, 0, 0, 0, 0};
          simd::sph_density(
              kernel, dim,
              {g.x[i], g.y[i], g.z[i], g.vx[i], g.vy[i], g.vz[i], h_inv, static_cast<std::ptrdiff_t>(i)},
              view, out);
          auto s = hydro::DensitySums<O>::zero();
          double abs_s[3] = {0, 0, 0}, edge[3] = {0, 0, 0};
          const double H2 = K::support_factor * K::support_factor / (h_inv * h_inv);
          std::size_t terms = 0;
          for_each_density_term<K>(
              g, i, h_inv, H2, [&](std::size_t j, double dx, double dy, double dz, double r2, auto t) {
                s.rho += t.rho, s.rho_dh += t.rho_dh, s.div_v += t.div_v;
                // The div v term's own condition: dv.dx cancels between its three products, so
                // its size is taken as |g| sum_k |dv_k dx_k| (the same term with every product
                // made positive: dv_k given the sign of dx_k).
                auto t_abs = hydro::DensitySums<O>::zero();
                auto aligned = [](double dv, double dx) { return std::copysign(std::fabs(dv), dx); };
                hydro::density_pair<K, O>(dx, dy, dz, aligned(g.vx[i] - g.vx[j], dx),
                                          aligned(g.vy[i] - g.vy[j], dy), aligned(g.vz[i] - g.vz[j], dz), r2,
                                          g.m[j], h_inv, true, t_abs);
                abs_s[0] += std::fabs(t.rho), abs_s[1] += std::fabs(t.rho_dh),
                    abs_s[2] += std::fabs(t_abs.div_v);
                if (r2 > (1 - 32 * u) * H2) {
                  const double shrink = (1 - 16 * u) * std::sqrt(H2 / r2);
                  const double ex = dx * shrink, ey = dy * shrink, ez = dz * shrink;
                  auto e = hydro::DensitySums<O>::zero();
                  hydro::density_pair<K, O>(ex, ey, ez, g.vx[i] - g.vx[j], g.vy[i] - g.vy[j],
                                            g.vz[i] - g.vz[j], ex * ex + ey * ey + ez * ez, g.m[j], h_inv,
                                            true, e);
                  edge[0] += std::fabs(e.rho), edge[1] += std::fabs(e.rho_dh), edge[2] += std::fabs(e.div_v);
                }
                ++terms;
              });
          const double bound = kUlpsPerTerm * (double(terms) + kKappaSph) * u;
          BOOST_TEST(std::fabs(out[0] - s.rho) <= bound * abs_s[0] + edge[0] + 1e-300);
          BOOST_TEST(std::fabs(out[1] - s.rho_dh) <= bound * abs_s[1] + edge[1] + 1e-300);
          BOOST_TEST(std::fabs(out[2] - s.div_v) <= bound * abs_s[2] + edge[2] + 1e-300);
        }
      }
    });
  });
}

// ---------------------------------------------------------------------------------------
// Time-step limiter search
// ---------------------------------------------------------------------------------------

BOOST_AUTO_TEST_CASE(limiter_search_matches_scalar_on_every_target) {
  // A comparison of r^2 with a squared radius and a minimum: the vector result is the scalar
  // formula's exactly, as long as no pair lies within rounding of the support radius (where a
  // fused multiply-add may decide the other way): such random pairs are moved away; the exact
  // edge is tested on an axis, where every evaluation gives the same r^2.
  for_each_target([](const std::string&) {
    std::mt19937_64 rng(11);
    std::uniform_real_distribution<double> pos(-1, 1), sup(0.05, 0.6);
    std::uniform_int_distribution<int> bin(0, 24);
    for (std::size_t n : {std::size_t(1), std::size_t(3), std::size_t(8), std::size_t(17), std::size_t(64)}) {
      const std::size_t np = padded(n);
      AlignedVector<double> x(np, 0), y(np, 0), z(np, 0), support(np, 0),
          b(np, std::numeric_limits<double>::infinity());
      for (std::size_t k = 0; k < n; ++k) {
        x[k] = pos(rng), y[k] = pos(rng), z[k] = pos(rng), support[k] = sup(rng), b[k] = bin(rng);
      }
      if (n > 2) {
        x[1] = x[0], y[1] = y[0], z[1] = z[0];  // coincident actives
      }
      const simd::LimiterActives a{x.data(), y.data(), z.data(), support.data(), b.data(), n};
      for (int trial = 0; trial < 200; ++trial) {
        double xj = pos(rng), yj = pos(rng), zj = pos(rng);
        const double sj = sup(rng), below = double(bin(rng));
        bool near_edge = false;
        for (std::size_t k = 0; k < n; ++k) {
          const double dx = x[k] - xj, dy = y[k] - yj, dz = z[k] - zj, r = std::max(support[k], sj);
          near_edge = near_edge || std::fabs(dx * dx + dy * dy + dz * dz - r * r) < 1e-12 * r * r;
        }
        if (near_edge) continue;
        double expect = below;
        for (std::size_t k = 0; k < n; ++k)
          expect = hydro::limiter_min_bin<ScalarOps<double>>(x[k] - xj, y[k] - yj, z[k] - zj, support[k], sj,
                                                             b[k], expect);
        BOOST_TEST(simd::sph_limiter_min_bin(a, xj, yj, zj, sj, below) == expect);
      }
      // On top of an active, and exactly at the larger support along an axis (outside: r < R
      // is strict), with every bin below the limit.
      BOOST_TEST(simd::sph_limiter_min_bin(a, x[0], y[0], z[0], 0.0, 100.0) <= b[0]);
      const double r0 = 0.5;  // 0.25 + r0 and its difference from 0.25 are exact
      AlignedVector<double> ex(padded(1), 0), ey(padded(1), 0), ez(padded(1), 0), es(padded(1), 0),
          eb(padded(1), std::numeric_limits<double>::infinity());
      ex[0] = 0.25, es[0] = r0, eb[0] = 3;
      const simd::LimiterActives edge{ex.data(), ey.data(), ez.data(), es.data(), eb.data(), 1};
      BOOST_TEST(simd::sph_limiter_min_bin(edge, 0.25 + r0, 0, 0, 0.0, 10.0) == 10.0);
      BOOST_TEST(simd::sph_limiter_min_bin(edge, 0.25 + 0.5 * r0, 0, 0, 0.0, 10.0) == 3.0);
      BOOST_TEST(simd::sph_limiter_min_bin(edge, 0.25 + 0.5 * r0, 0, 0, 0.0, 3.0) == 3.0);  // not below
    }
  });
}

BOOST_AUTO_TEST_CASE(unknown_target_is_refused_with_the_choices) {
  try {
    simd::select_target("AVX9000");
    BOOST_FAIL("accepted an unknown target");
  } catch (const std::invalid_argument& e) {
    BOOST_TEST(std::string(e.what()).find("scalar") != std::string::npos);
  }
  simd::select_target("scalar");
  BOOST_TEST(!simd::enabled());
  BOOST_TEST(simd::dispatched_target() == "scalar");
  simd::select_target("auto");
  BOOST_TEST(simd::enabled());
}

BOOST_AUTO_TEST_CASE(mixed_precision_m2p_matches_double_in_any_units) {
  // Scheduler:precision mixed runs M2P in float on multipoles made dimensionless for the group
  // (gravity/interactions.cpp): the same accelerations and potentials as the double loop in any
  // unit system (internal, cgs, tiny), up to float rounding. The group: 40 targets within 0.01 L;
  // the multipoles: 24 clouds at 0.1 L .. 10 L, of sizes up to half their distance (as the walk
  // accepts them), masses ~M; and a lone target among point masses (single-particle multipoles:
  // no extent and no size to scale by, the case of a few-body run). Bound per
  // target: float's unit roundoff 6e-8 times 64 (the ~50 operations of one M2P term and the sum
  // over 24 multipoles), relative to the sum of the multipoles' magnitudes (no cancellation
  // assumed), i.e. 4e-6 of it.
  using O = ScalarOps<double>;
  for (const auto& [L, M] : {std::pair{1.0, 1.0}, std::pair{3.1e18, 2e33}, std::pair{1e-10, 1e-20}})
  for (const bool lone : {false, true}) {
    for (int order : {1, 2, 4}) {
      std::mt19937_64 rng(11 + order);
      std::uniform_real_distribution<double> u(-1, 1), um(0.5, 1.5), ud(0.1, 10), us(0.05, 0.5);
      std::vector<gravity::Multipole> mps;
      for (int k = 0; k < 24; ++k) {
        const double dist = ud(rng) * L, size = us(rng) * dist;
        double dir[3] = {u(rng), u(rng), u(rng)};
        const double n = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
        std::vector<double> x, y, z, m;
        for (int j = 0; j < (lone ? 1 : 20); ++j) {
          x.push_back(dist * dir[0] / n + size * u(rng)), y.push_back(dist * dir[1] / n + size * u(rng));
          z.push_back(dist * dir[2] / n + size * u(rng)), m.push_back(M * um(rng));
        }
        mps.push_back(gravity::p2m(x, y, z, m, order));
      }
      gravity::Interactions b;
      const std::size_t n_targets = lone ? 1 : 40;
      for (std::uint32_t t = 0; t < n_targets; ++t)
        b.add_target(t, 0.01 * L * u(rng), 0.01 * L * u(rng), 0.01 * L * u(rng), M);
      gravity::MultipolePool pool;  // what the tree stores
      pool.reset(order, mps.size());
      for (std::size_t k = 0; k < mps.size(); ++k) pool.store(k, mps[k]), b.shared.push_back(pool.at(k));
      const gravity::Sources none{nullptr, nullptr, nullptr, nullptr, 0};
      gravity::GravitySettings set;
      set.order = order;
      auto run = [&](bool mixed) {
        set.mixed_precision = mixed;
        gravity::run_interactions(b, none, set, order, gravity::SofteningLength{1e-3 * L, 1 / (1e-3 * L)}, 0.0, 0.0);
        return std::array<std::vector<double>, 4>{std::vector<double>(b.ax.begin(), b.ax.end()),
                                                  std::vector<double>(b.ay.begin(), b.ay.end()),
                                                  std::vector<double>(b.az.begin(), b.az.end()),
                                                  std::vector<double>(b.pot.begin(), b.pot.end())};
      };
      for_each_target([&](const std::string&) {
        const auto d = run(false), f = run(true);
        for (std::size_t t = 0; t < n_targets; ++t) {
          double scale[4] = {0, 0, 0, 0};
          for (const auto& mp : mps) {
            double ax = 0, ay = 0, az = 0, pot = 0;
            gravity::m2p<O>(order, mp, b.tx[t] - mp.com[0], b.ty[t] - mp.com[1], b.tz[t] - mp.com[2], ax, ay, az, pot);
            scale[0] += std::fabs(ax), scale[1] += std::fabs(ay), scale[2] += std::fabs(az), scale[3] += std::fabs(pot);
          }
          for (int c = 0; c < 4; ++c)
            BOOST_TEST(std::fabs(f[c][t] - d[c][t]) <= 64 * unit_roundoff<float>() * scale[c],
                       "L " << L << " lone " << lone << " order " << order << " target " << t << " component " << c
                            << ": " << f[c][t]
                            << " against " << d[c][t]);
        }
      });
    }
  }
}
