// The SIMD back end's gravity kernels (P2P, M2P, mixed-precision M2P) against the scalar
// reference on every compiled target this CPU supports; the bound is that of
// simd_test_support.h. The SPH kernels' tests are in test_simd_sph.cpp.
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
#include "simd/kernels.h"
#include "simd_test_support.h"

using namespace banyan;
using namespace banyan::simd_test;

namespace {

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
