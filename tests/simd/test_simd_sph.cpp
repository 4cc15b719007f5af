// The SIMD back end's SPH kernels (density, force in double and float, the time-step limiter's
// search) against the scalar reference on every compiled target this CPU supports; the bound is
// that of simd_test_support.h.
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <limits>
#include <random>
#include <vector>

#include "base/aligned.h"
#include "hydro/kernels.h"
#include "hydro/sph_interactions.h"
#include "simd/kernels.h"
#include "simd_test_support.h"

using namespace banyan;
using namespace banyan::simd_test;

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
