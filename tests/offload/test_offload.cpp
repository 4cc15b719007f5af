// offload/ against the scalar reference: the OpenMP target loops call the same formulas
// (gravity::p2p, hydro::density_pair on ScalarOps), so on the host (no device, or a build without
// -DBANYAN_OFFLOAD) they give the reference's sums; on a device the compiler may contract or
// reorder differently, so each sum is compared within 8 (n + 4) u S, S the sum of the terms'
// magnitudes (the bound of tests/simd for a reordered sum of n terms, u the unit roundoff).
#define BOOST_TEST_MODULE offload
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <cstdint>
#include <limits>
#include <random>
#include <vector>

#include "base/scalar_ops.h"
#include "gravity/multipole.h"
#include "gravity/p2p.h"
#include "hydro/sph_interactions.h"
#include "offload/kernels.h"

using namespace banyan;

namespace {

template <class T>
double bound(std::size_t n) {
  return 8.0 * (double(n) + 4) * double(std::numeric_limits<T>::epsilon()) / 2;
}

struct Cloud {
  std::vector<double> x, y, z, m;
};

Cloud cloud(std::size_t n, unsigned seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0, 0.3);
  std::uniform_real_distribution<double> mass(0.5, 1.5);
  Cloud c;
  for (std::size_t k = 0; k < n; ++k) c.x.push_back(g(rng)), c.y.push_back(g(rng)), c.z.push_back(g(rng)), c.m.push_back(mass(rng));
  return c;
}

template <class T>
void check_p2p(gravity::SofteningKind kind) {
  const Cloud c = cloud(300, 3);
  std::vector<T> x(c.x.begin(), c.x.end()), y(c.y.begin(), c.y.end()), z(c.z.begin(), c.z.end()),
      m(c.m.begin(), c.m.end());
  // Three groups: targets 0-49 over every source, 50-99 over 100-199, 100-119 over 250-299.
  const std::vector<std::uint32_t> first = {0, 100, 250}, count = {300, 100, 50};
  std::vector<std::uint32_t> group;
  for (std::uint32_t t = 0; t < 120; ++t) group.push_back(t < 50 ? 0 : t < 100 ? 1 : 2);
  const std::size_t nt = group.size();
  std::vector<T> ax(nt, 0), ay(nt, 0), az(nt, 0), pot(nt, 0);
  const auto len = gravity::softening_length(kind, 0.05);
  offload::gravity_p2p(offload::P2PBatch<T>{x.data(), y.data(), z.data(), nt, group.data(), x.data(), y.data(),
                                            z.data(), m.data(), x.size(), first.data(), count.data(), first.size(),
                                            kind, len.h, len.h_inv, ax.data(), ay.data(), az.data(), pot.data()});
  gravity::with_softening(kind, [&](auto k) {
    using K = decltype(k);
    using O = ScalarOps<T>;
    for (std::size_t t = 0; t < nt; ++t) {
      T r[4] = {0, 0, 0, 0};
      double s[4] = {0, 0, 0, 0};
      const std::uint32_t g = group[t];
      for (std::uint32_t j = first[g]; j < first[g] + count[g]; ++j) {
        T p[4] = {0, 0, 0, 0};
        gravity::p2p<O, K>(x[t] - x[j], y[t] - y[j], z[t] - z[j], m[j], T(len.h), T(len.h_inv), p[0], p[1], p[2],
                           p[3]);
        for (int q = 0; q < 4; ++q) r[q] += p[q], s[q] += std::fabs(double(p[q]));
      }
      const T got[4] = {ax[t], ay[t], az[t], pot[t]};
      for (int q = 0; q < 4; ++q)
        BOOST_TEST(std::fabs(double(got[q]) - double(r[q])) <= bound<T>(count[g]) * s[q] + 1e-300,
                   gravity::softening_name(kind) << " target " << t << " component " << q);
    }
  });
}

}  // namespace

BOOST_AUTO_TEST_CASE(devices_are_counted) {
  const int n = offload::device_count();
  BOOST_TEST_MESSAGE("offload: " << n << " device(s), build targets " << offload::build_targets());
  BOOST_TEST(n >= 0);
  // A build without device code runs its target regions on the host whatever GPUs the node has:
  // it must count none, so that Offload:mode auto keeps the CPU back ends and on refuses.
  if (offload::build_targets() == "none") BOOST_TEST(n == 0);
}

BOOST_AUTO_TEST_CASE(gravity_p2p_batch_matches_the_scalar_reference) {
  for (auto kind : {gravity::SofteningKind::plummer, gravity::SofteningKind::spline, gravity::SofteningKind::wendland_c2}) {
    check_p2p<double>(kind);
    check_p2p<float>(kind);
  }
}

BOOST_AUTO_TEST_CASE(sph_density_batch_matches_the_scalar_reference) {
  using O = ScalarOps<double>;
  const Cloud c = cloud(200, 11);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> v(-1, 1), h(0.15, 0.3);
  std::vector<double> vx, vy, vz;
  for (std::size_t k = 0; k < c.m.size(); ++k) vx.push_back(v(rng)), vy.push_back(v(rng)), vz.push_back(v(rng));
  // Targets 0-29: each over the neighbours 0-199 (itself skipped), or 100-199 for the odd ones.
  const std::size_t nt = 30;
  std::vector<double> h_inv;
  std::vector<std::int64_t> self;
  std::vector<std::uint32_t> first, count;
  for (std::size_t t = 0; t < nt; ++t) {
    h_inv.push_back(1 / h(rng));
    first.push_back(t % 2 ? 100 : 0), count.push_back(t % 2 ? 100 : 200);
    self.push_back(t % 2 ? -1 : std::int64_t(t));
  }
  for (const auto& [kernel, name] : hydro::kKernelNames)
    for (int dim = 1; dim <= 3; ++dim) {
      std::vector<double> out(6 * nt, 0.0);
      offload::sph_density({c.x.data(), c.y.data(), c.z.data(), vx.data(), vy.data(), vz.data(), h_inv.data(),
                            self.data(), first.data(), count.data(), nt, c.x.data(), c.y.data(), c.z.data(),
                            vx.data(), vy.data(), vz.data(), c.m.data(), c.m.size(), kernel, dim, out.data()});
      hydro::dispatch_kernel(kernel, dim, [&](auto kf) {
        using K = decltype(kf);
        for (std::size_t t = 0; t < nt; ++t) {
          auto s = hydro::DensitySums<O>::zero();
          double a[6] = {0, 0, 0, 0, 0, 0};
          const double H = K::support_factor / h_inv[t];
          for (std::uint32_t j = first[t]; j < first[t] + count[t]; ++j) {
            if (std::int64_t(j) == self[t]) continue;
            const double dx = c.x[t] - c.x[j], dy = c.y[t] - c.y[j], dz = c.z[t] - c.z[j];
            const double r2 = dx * dx + dy * dy + dz * dz;
            if (!(r2 < H * H)) continue;
            auto p = hydro::DensitySums<O>::zero();
            hydro::density_pair<K, O>(dx, dy, dz, vx[t] - vx[j], vy[t] - vy[j], vz[t] - vz[j], r2, c.m[j], h_inv[t],
                                      true, p);
            hydro::density_pair<K, O>(dx, dy, dz, vx[t] - vx[j], vy[t] - vy[j], vz[t] - vz[j], r2, c.m[j], h_inv[t],
                                      true, s);
            const double terms[6] = {p.rho, p.rho_dh, p.div_v, p.curl_x, p.curl_y, p.curl_z};
            for (int q = 0; q < 6; ++q) a[q] += std::fabs(terms[q]);
          }
          const double ref[6] = {s.rho, s.rho_dh, s.div_v, s.curl_x, s.curl_y, s.curl_z};
          for (int q = 0; q < 6; ++q)
            BOOST_TEST(std::fabs(out[6 * t + q] - ref[q]) <= bound<double>(count[t]) * a[q] + 1e-300,
                       name << " dim " << dim << " target " << t << " sum " << q);
        }
      });
    }
}

BOOST_AUTO_TEST_CASE(gravity_m2p_batch_matches_the_scalar_reference) {
  using O = ScalarOps<double>;
  // Eight clusters of 40 particles around the corners of a cube of side 4, their multipoles;
  // 60 targets near the origin in three groups taking 8, 5 and 3 of them.
  std::vector<gravity::Multipole> mps;
  for (int c = 0; c < 8; ++c) {
    Cloud cl = cloud(40, 20 + c);
    for (std::size_t k = 0; k < cl.m.size(); ++k)
      cl.x[k] += (c & 1 ? 2 : -2), cl.y[k] += (c & 2 ? 2 : -2), cl.z[k] += (c & 4 ? 2 : -2);
    mps.push_back(gravity::p2m(cl.x, cl.y, cl.z, cl.m, 4));
  }
  const Cloud t = cloud(60, 9);
  const std::vector<std::uint32_t> first = {0, 3, 5}, count = {8, 5, 3};
  std::vector<std::uint32_t> group;
  for (std::uint32_t k = 0; k < 60; ++k) group.push_back(k % 3);
  for (int order = 1; order <= 4; ++order) {
    std::vector<double> ax(60, 0), ay(60, 0), az(60, 0), pot(60, 0);
    // The batch's records: mass, centre, traceless moments to the order.
    std::vector<double> records;
    for (const auto& mp : mps) {
      records.push_back(mp.mass);
      records.insert(records.end(), mp.com.begin(), mp.com.end());
      records.insert(records.end(), mp.traceless.begin(), mp.traceless.begin() + gravity::moment_count(order));
    }
    BOOST_TEST(records.size() == mps.size() * std::size_t(offload::m2p_record_size(order)));
    offload::gravity_m2p({t.x.data(), t.y.data(), t.z.data(), 60, group.data(), records.data(), mps.size(), first.data(),
                          count.data(), first.size(), order, ax.data(), ay.data(), az.data(), pot.data()});
    for (std::size_t k = 0; k < 60; ++k) {
      double r[4] = {0, 0, 0, 0}, s[4] = {0, 0, 0, 0};
      const std::uint32_t g = group[k];
      for (std::uint32_t q = first[g]; q < first[g] + count[g]; ++q) {
        double p[4] = {0, 0, 0, 0};
        gravity::m2p<O>(order, mps[q], t.x[k] - mps[q].com[0], t.y[k] - mps[q].com[1], t.z[k] - mps[q].com[2], p[0],
                        p[1], p[2], p[3]);
        for (int c = 0; c < 4; ++c) r[c] += p[c], s[c] += std::fabs(p[c]);
      }
      const double got[4] = {ax[k], ay[k], az[k], pot[k]};
      // An M2P term is itself a sum of ~10^2 products: 8 (n + 4) u per term is generous.
      for (int c = 0; c < 4; ++c)
        BOOST_TEST(std::fabs(got[c] - r[c]) <= bound<double>(100) * s[c] + 1e-300,
                   "order " << order << " target " << k << " component " << c);
    }
  }
}

BOOST_AUTO_TEST_CASE(sph_force_batch_matches_the_scalar_reference) {
  using O = ScalarOps<double>;
  const std::size_t n = 150, nt = 25;
  const Cloud c = cloud(n, 13);
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> v(-1, 1), one(0.5, 1.5), h(0.15, 0.3);
  std::vector<double> vx, vy, vz, h_inv, pt, rho, p, cs, visc, u, grav, bin, alpha_d;
  for (std::size_t k = 0; k < n; ++k) {
    vx.push_back(v(rng)), vy.push_back(v(rng)), vz.push_back(v(rng)), h_inv.push_back(1 / h(rng));
    rho.push_back(one(rng)), p.push_back(one(rng)), cs.push_back(one(rng)), visc.push_back(one(rng));
    u.push_back(one(rng)), pt.push_back(p[k] / (rho[k] * rho[k])), grav.push_back(-0.2 * pt[k] * double(k % 3));
    bin.push_back(double(k % 7));
    alpha_d.push_back(0.1 * double(k % 9));  // no draw: the other values stay as they were
  }
  const offload::ForceArrays all{c.x.data(), c.y.data(), c.z.data(), vx.data(),  vy.data(), vz.data(),
                                 c.m.data(), h_inv.data(), pt.data(), rho.data(), p.data(),  cs.data(),
                                 visc.data(), u.data(),  grav.data(), bin.data(), alpha_d.data()};
  std::vector<std::int64_t> self;
  std::vector<std::uint32_t> first, count;
  for (std::size_t t = 0; t < nt; ++t) self.push_back(std::int64_t(t)), first.push_back(0), count.push_back(n);
  for (const auto& [kernel, name] : hydro::kKernelNames)
    for (int variant = 0; variant < 6; ++variant) {
      using hydro::Conduction;
      const Conduction cond = variant % 3 == 0 ? Conduction::off : variant % 3 == 1 ? Conduction::constant
                                                                                    : Conduction::switched;
      const bool with_gravity = variant >= 3;
      offload::ForceArrays arrays = all;
      if (!with_gravity) arrays.gravity_term = nullptr;
      constexpr std::size_t S = offload::kForceOutputs;
      std::vector<double> out(S * nt, 0.0);
      for (std::size_t t = 0; t < nt; ++t) out[S * t + 4] = cs[t], out[S * t + 5] = 99;
      offload::sph_force({arrays, self.data(), first.data(), count.data(), nt, arrays, n, kernel, 3, cond, 3.0, 1.0,
                          out.data()});
      hydro::dispatch_kernel(kernel, 3, [&](auto kf) {
        using K = decltype(kf);
        double lap_total = 0;
        for (std::size_t t = 0; t < nt; ++t) {
          const double gt = with_gravity ? grav[t] : 0.0;
          hydro::ForceParticle<O> pi{h_inv[t], pt[t], rho[t], p[t], cs[t], visc[t], u[t], alpha_d[t], gt};
          double a[4] = {0, 0, 0, 0}, s[4] = {0, 0, 0, 0}, v_sig = cs[t], min_bin = 99;
          double lap = 0, abs_lap = 0, visc_max = 0;
          for (std::size_t j = 0; j < n; ++j) {
            const double dx = c.x[t] - c.x[j], dy = c.y[t] - c.y[j], dz = c.z[t] - c.z[j];
            const double r2 = dx * dx + dy * dy + dz * dz;
            const double H = K::support_factor / std::min(h_inv[t], h_inv[j]);
            if (j == t || !(r2 < H * H)) continue;
            hydro::ForceParticle<O> pj{h_inv[j], pt[j], rho[j], p[j], cs[j], visc[j], u[j], alpha_d[j],
                                       with_gravity ? grav[j] : 0.0};
            const double ddx = vx[t] - vx[j], ddy = vy[t] - vy[j], ddz = vz[t] - vz[j];
            const auto f =
                cond == Conduction::off
                    ? hydro::force_pair<K, Conduction::off, O>(dx, dy, dz, ddx, ddy, ddz, r2, pi, pj, 3.0, 1.0, true)
                : cond == Conduction::constant
                    ? hydro::force_pair<K, Conduction::constant, O>(dx, dy, dz, ddx, ddy, ddz, r2, pi, pj, 3.0, 1.0, true)
                    : hydro::force_pair<K, Conduction::switched, O>(dx, dy, dz, ddx, ddy, ddz, r2, pi, pj, 3.0, 1.0, true);
            if (cond == Conduction::switched) {
              lap += c.m[j] * f.laplace_u_i_unit, abs_lap += std::fabs(c.m[j] * f.laplace_u_i_unit);
              visc_max = std::max(visc_max, visc[j]);
            }
            const double terms[4] = {-c.m[j] * f.acc * dx, -c.m[j] * f.acc * dy, -c.m[j] * f.acc * dz,
                                     c.m[j] * f.du_i_unit};
            for (int q = 0; q < 4; ++q) a[q] += terms[q], s[q] += std::fabs(terms[q]);
            v_sig = std::max(v_sig, f.v_signal), min_bin = std::min(min_bin, bin[j]);
          }
          for (int q = 0; q < 4; ++q)
            BOOST_TEST(std::fabs(out[S * t + q] - a[q]) <= bound<double>(n) * s[q] + 1e-300,
                       name << " conduction " << int(cond) << " gravity " << with_gravity << " target " << t << " "
                            << q);
          BOOST_TEST(std::fabs(out[S * t + 4] - v_sig) <= 4 * bound<double>(1) * v_sig);
          BOOST_TEST(out[S * t + 5] == min_bin);
          // The conduction switch's Laplacian sum (as the other sums) and neighbour viscosity
          // (a max of the same values: exact); zero for the other forms.
          BOOST_TEST(std::fabs(out[S * t + 6] - lap) <= bound<double>(n) * abs_lap + 1e-300);
          BOOST_TEST(out[S * t + 7] == visc_max);
          lap_total += abs_lap;
        }
        // Some targets have no neighbour within their own support (the Laplacian's range), not all.
        if (cond == Conduction::switched) BOOST_TEST(lap_total > 0);
      });
    }
}
