// Periodic self-gravity (TreePM: gravity/mesh.h, gravity/short_range.h, the periodic walk of
// gravity/gravity_tree.h) against an Ewald summation written here (Hernquist, Bouchet & Suto
// 1991, ApJS 75, 231), G = 1, unit box.
//
// The reference: for a source of unit mass, all its images and the neutralising background,
//     a(r) = -sum_n r_n / |r_n|^3 [erfc(alpha r_n) + 2 alpha r_n / sqrt(pi) exp(-alpha^2 r_n^2)]
//            - 4 pi / L^3 sum_{k != 0} k / k^2 exp(-k^2 / 4 alpha^2) sin(k.r),
//     phi(r) = -sum_n erfc(alpha r_n) / r_n - 4 pi / L^3 sum_k exp(-k^2 / 4 alpha^2) / k^2 cos(k.r)
//              + pi / (alpha^2 L^3),
// the softened pair instead of the Newtonian one within the softening support (nearest image;
// the runs' Wendland C2 of epsilon = 1e-4), with alpha = 10 / L: the real-space sum is the
// nearest image alone (the next images lie beyond L/2, where erfc(5) = 1.5e-12) and the Fourier sum runs to |k_d| <= 18 (2 pi / L) (the first
// term left out is exp(-pi^2 18^2 / 100) = 1e-14). The Fourier part is computed through the
// structure factors S(k) = sum_j m_j exp(i k.x_j) (O(N N_k)), so the reference is exact to ~1e-10
// for the sizes here. It is checked against the Madelung constant of the simple cubic lattice.
#define BOOST_TEST_MODULE gravity_periodic
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <complex>
#include <numbers>
#include <random>
#include <vector>

#include "base/error.h"
#include "gravity/gravity_tree.h"
#include "gravity/spheres.h"
#include "space/space.h"
#include "support/test_support.h"

using namespace banyan;
using namespace banyan::gravity;
using particles::Field;

namespace {

constexpr double kPi = std::numbers::pi;
/// The softening of every run here (Wendland C2, Plummer-equivalent length).
constexpr double kEpsilon = 1e-4;

struct Points {
  std::vector<double> x, y, z, m;
  std::size_t size() const { return m.size(); }
};

struct Field3 {
  std::vector<double> ax, ay, az, pot;
};

/// The Ewald reference of the file comment at every point of p (the others and every image).
Field3 ewald(const Points& p, double L) {
  const std::size_t n = p.size();
  const double alpha = 10 / L, V = L * L * L;
  Field3 f{std::vector<double>(n), std::vector<double>(n), std::vector<double>(n), std::vector<double>(n)};
  // Real space: the nearest image of every other particle.
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t j = 0; j < n; ++j) {
      if (i == j) continue;
      double d[3] = {p.x[i] - p.x[j], p.y[i] - p.y[j], p.z[i] - p.z[j]};
      for (double& c : d) c -= L * std::nearbyint(c / L);
      const double r = std::sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
      const double ar = alpha * r;
      double g = (std::erfc(ar) + 2 * ar / std::sqrt(kPi) * std::exp(-ar * ar)) / (r * r * r);
      double phi = -std::erfc(ar) / r;
      // The runs' softening (Wendland C2 of support 3 epsilon << L): the softened pair minus the
      // Newtonian one, at the nearest image.
      const SofteningLength len = softening_length(SofteningKind::wendland_c2, kEpsilon);
      if (r < len.h) {
        double phi_soft = 0, f_soft = 0;
        softened_kernel<ScalarOps<double>>(WendlandC2{}, r * r, len.h, len.h_inv, phi_soft, f_soft);
        g += f_soft - 1 / (r * r * r), phi += phi_soft + 1 / r;
      }
      f.ax[i] -= p.m[j] * g * d[0], f.ay[i] -= p.m[j] * g * d[1], f.az[i] -= p.m[j] * g * d[2];
      f.pot[i] += p.m[j] * phi;
    }
  // Fourier space, half of the k vectors (k and -k give the same term).
  const int h_max = 18;
  std::vector<std::complex<double>> ex(n), ey(n), ez(n);
  for (int hx = 0; hx <= h_max; ++hx)
    for (int hy = -h_max; hy <= h_max; ++hy)
      for (int hz = -h_max; hz <= h_max; ++hz) {
        if (hx == 0 && (hy < 0 || (hy == 0 && hz <= 0))) continue;
        const double kx = 2 * kPi * hx / L, ky = 2 * kPi * hy / L, kz = 2 * kPi * hz / L;
        const double k2 = kx * kx + ky * ky + kz * kz;
        const double w = 2 * 4 * kPi / V * std::exp(-k2 / (4 * alpha * alpha)) / k2;  // 2: both k and -k
        if (w < 1e-18) continue;
        std::complex<double> S = 0;
        std::vector<std::complex<double>> e(n);
        for (std::size_t j = 0; j < n; ++j) {
          e[j] = std::polar(1.0, kx * p.x[j] + ky * p.y[j] + kz * p.z[j]);
          S += p.m[j] * e[j];
        }
        for (std::size_t i = 0; i < n; ++i) {
          // sum_j m_j exp(i k.(x_i - x_j)) = e_i conj(S), including j = i (the self term below).
          const std::complex<double> c = e[i] * std::conj(S);
          f.ax[i] -= w * kx * c.imag(), f.ay[i] -= w * ky * c.imag(), f.az[i] -= w * kz * c.imag();
          f.pot[i] -= w * c.real();
        }
      }
  double M = 0;
  for (double m : p.m) M += m;
  for (std::size_t i = 0; i < n; ++i) {
    f.pot[i] += M * kPi / (alpha * alpha * V);
    // The Fourier sum held i's own images and i itself: of i itself take out the Gaussian's
    // potential at its centre, 2 alpha / sqrt(pi) (its force is zero).
    f.pot[i] += p.m[i] * 2 * alpha / std::sqrt(kPi);
  }
  return f;
}

particles::Particles particles_of(const Points& p) {
  scene::ModuleSet modules;
  modules.self_gravity = true;
  auto out = particles::Particles::for_modules(modules);
  auto& s = out.collisionless();
  s.resize(p.size());
  for (std::size_t i = 0; i < p.size(); ++i) {
    s.data<double>(Field::coordinates, 0)[i] = p.x[i];
    s.data<double>(Field::coordinates, 1)[i] = p.y[i];
    s.data<double>(Field::coordinates, 2)[i] = p.z[i];
    for (int d = 0; d < 3; ++d) s.data<double>(Field::velocities, d)[i] = 0;
    s.data<double>(Field::masses)[i] = p.m[i];
    s.data<std::uint64_t>(Field::particle_ids)[i] = i + 1;
  }
  return out;
}

GravitySettings periodic_settings(int mesh, double theta = 0.5, double eps = kEpsilon) {
  GravitySettings s;
  s.periodic = true;
  s.box = 1;
  s.mesh_side = mesh;
  s.theta = theta;
  s.epsilon = eps;
  s.mixed_precision = false;
  return s;
}

/// TreePM field at every particle (all active), particles in the store's order.
Field3 treepm(const Points& p, const GravitySettings& set, int cell_split_size = 400) {
  auto parts = particles_of(p);
  space::SpaceSettings ss;
  ss.periodic = true;
  ss.box = {1, 1, 1};
  ss.cell_split_size = cell_split_size;
  space::Space space(ss);
  space.rebuild(parts, 0);
  GravityTree tree(set);
  tree.compute_all(space, parts, 0);
  const auto& s = parts.collisionless();
  Field3 f;
  // The store was reordered by the space: map back by ID.
  f.ax.resize(p.size()), f.ay.resize(p.size()), f.az.resize(p.size()), f.pot.resize(p.size());
  for (std::size_t i = 0; i < s.size(); ++i) {
    const std::size_t k = s.data<std::uint64_t>(Field::particle_ids)[i] - 1;
    f.ax[k] = s.data<double>(Field::acceleration, 0)[i];
    f.ay[k] = s.data<double>(Field::acceleration, 1)[i];
    f.az[k] = s.data<double>(Field::acceleration, 2)[i];
    f.pot[k] = s.data<double>(Field::potential)[i];
  }
  return f;
}

using Vec3 = std::array<double, 3>;

struct ErrorStats {
  double median = 0, p99 = 0, max = 0;
};

ErrorStats relative_errors(const Field3& a, const Field3& ref) {
  std::vector<double> e;
  for (std::size_t i = 0; i < a.ax.size(); ++i)
    e.push_back(std::hypot(a.ax[i] - ref.ax[i], a.ay[i] - ref.ay[i], a.az[i] - ref.az[i]) /
                std::hypot(ref.ax[i], ref.ay[i], ref.az[i]));
  std::sort(e.begin(), e.end());
  return {e[e.size() / 2], e[std::size_t(0.99 * double(e.size() - 1))], e.back()};
}

Points random_box(std::size_t n, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Points p;
  for (std::size_t i = 0; i < n; ++i) p.x.push_back(u(rng)), p.y.push_back(u(rng)), p.z.push_back(u(rng));
  p.m.assign(n, 1.0 / double(n));
  return p;
}

/// Half the mass uniform, half in 8 Plummer clumps of scale 0.02 (clustered, as a cosmological
/// box at late times), wrapped into the box.
Points clustered_box(std::size_t n, std::uint64_t seed) {
  Points p = random_box(n / 2, seed);
  std::mt19937_64 rng(seed + 1);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  const std::size_t per = (n - n / 2) / 8;
  for (int c = 0; c < 8; ++c) {
    const double cx = u(rng), cy = u(rng), cz = u(rng);
    for (const auto& q : testing::sample_sphere(testing::SphereKind::plummer, per, seed + 10 + c)) {
      auto wrap = [](double v) { return v - std::floor(v); };
      p.x.push_back(wrap(cx + 0.02 * q[0])), p.y.push_back(wrap(cy + 0.02 * q[1])),
          p.z.push_back(wrap(cz + 0.02 * q[2]));
    }
  }
  p.m.assign(p.x.size(), 1.0 / double(p.x.size()));
  return p;
}

Vec3 total_momentum_rate(const Field3& f, const Points& p) {
  Vec3 sum{0, 0, 0};
  for (std::size_t i = 0; i < p.size(); ++i) sum[0] += p.m[i] * f.ax[i], sum[1] += p.m[i] * f.ay[i], sum[2] += p.m[i] * f.az[i];
  return sum;
}

}  // namespace

BOOST_AUTO_TEST_CASE(ewald_reference_gives_the_madelung_constant) {
  // One particle in the unit box: no force; its potential is that of a simple cubic lattice
  // with background, phi = -zeta m / L, zeta = -2.8372975 (Nijboer & De Wette 1957, Physica 23,
  // 309; the constant of Hernquist et al. 1991). The reference must give it to its 7 digits.
  Points p;
  p.x = {0.3}, p.y = {0.6}, p.z = {0.1}, p.m = {1};
  const Field3 f = ewald(p, 1);
  BOOST_TEST(std::fabs(f.ax[0]) < 1e-12);
  BOOST_TEST(std::fabs(f.pot[0] - 2.8372975) < 1e-6, "phi = " << f.pot[0]);
}

BOOST_AUTO_TEST_CASE(one_particle_has_the_lattice_potential) {
  // TreePM's potential of one particle is the mesh's long-range potential at its own position
  // plus the self and background terms: it carries the mesh's aliasing error at r = 0, relative
  // to 1/(sqrt(pi) r_s) = 29 at N = 64 (TSC, a_smooth 1.25: measured 3e-4 to 1.4e-3 of it over
  // positions between and on mesh points; bound 2.5e-3 of it, 0.072). A missing or doubled self
  // term would be off by 29 (the background term, 4 pi r_s^2 M / L^3 = 0.0048 here, is checked
  // by the boxes' potentials). No force: the assignment and interpolation are symmetric.
  for (double x0 : {0.3, 0.5, 0.0078125}) {
    Points p;
    p.x = {x0}, p.y = {0.6}, p.z = {0.1}, p.m = {1};
    const GravitySettings set = periodic_settings(64);
    const Field3 f = treepm(p, set);
    BOOST_TEST_MESSAGE("one particle at x = " << x0 << ": TreePM phi = " << f.pot[0] << " (Ewald 2.8372975), |a| = "
                                               << std::hypot(f.ax[0], f.ay[0], f.az[0]));
    BOOST_TEST(std::fabs(f.pot[0] - 2.8372975) < 2.5e-3 / (std::sqrt(kPi) * set.r_s()));
    BOOST_TEST(std::hypot(f.ax[0], f.ay[0], f.az[0]) < 1e-10);
  }
}

BOOST_AUTO_TEST_CASE(pair_force_has_the_ewald_shape) {
  // Two equal masses at 60 separations from 0.0083 L to L/2 along a direction off the mesh
  // axes, mesh 32 (r_s = 0.039 L, r_cut = 0.23 L): the relative error against Ewald at every
  // separation, through r_s (where the force passes from tree to mesh) and r_cut (where the
  // tree stops). Each pair sits in one leaf or in two, so both the P2P and the cut-off are seen.
  // Bound 5e-3: the mesh's TSC aliasing error at a_smooth 1.25 is ~1e-3 (measured max 2e-3) and
  // the short-range force left out beyond r_cut = 6 r_s is chi_1(3) = 4.4e-4 of Newtonian (at
  // r_cut_max 4.5 it was 1.8 %, and the pair's error jumped to 1.2 % there). A wrong split, a
  // missing deconvolution or a missing image is off by 5 % to 100 %.
  const GravitySettings set = periodic_settings(32);
  const double r_s = set.r_s();
  double worst = 0, worst_r = 0;
  for (int k = 1; k <= 60; ++k) {
    const double r = 0.5 * k / 60.0;
    const double dir[3] = {0.8, 0.48, 0.36};  // unit vector
    Points p;
    p.x = {0.31, 0.31 + r * dir[0]}, p.y = {0.42, 0.42 + r * dir[1]}, p.z = {0.53, 0.53 + r * dir[2]};
    for (auto* v : {&p.x, &p.y, &p.z})
      for (double& c : *v) c -= std::floor(c);
    p.m = {0.5, 0.5};
    const Field3 ref = ewald(p, 1), got = treepm(p, set);
    const double e = std::hypot(got.ax[0] - ref.ax[0], got.ay[0] - ref.ay[0], got.az[0] - ref.az[0]) /
                     std::hypot(ref.ax[0], ref.ay[0], ref.az[0]);
    if (e > worst) worst = e, worst_r = r;
    BOOST_TEST_MESSAGE("r = " << r << " (" << r / r_s << " r_s): |a| = " << std::hypot(ref.ax[0], ref.ay[0], ref.az[0])
                              << ", relative error " << e);
  }
  BOOST_TEST_MESSAGE("largest relative error " << worst << " at r = " << worst_r / r_s << " r_s");
  BOOST_TEST(worst < 5e-3);
}

BOOST_AUTO_TEST_CASE(random_and_clustered_boxes_against_ewald) {
  // 2000 particles, uniform and clustered (half in 8 Plummer clumps of scale 0.02 L), every
  // particle's acceleration against Ewald. Bounds:
  //  - defaults (mesh 64 here, theta 0.5, TSC, a_smooth 1.25): 99th percentile below 1 % (the
  //    issue's goal; SWIFT's and GADGET's TreePM aim at the same 1 % level, Springel 2005 sec. 2.2);
  //  - the mesh's error is a function of r / (L/N) only, so at fixed a_smooth it does not fall
  //    with N; it falls with a_smooth (the split further from the mesh scale): at mesh 32 the
  //    99th percentile at a_smooth 2.5 must be below that at 1.25;
  //  - where the tree's error dominates (mesh 64 at a_smooth 2.5: the mesh's error is ~1e-4 and
  //    r_cut = 0.23 L) the error falls with theta: theta 0.3 below theta 0.7.
  for (int kind = 0; kind < 2; ++kind) {
    const Points p = kind == 0 ? random_box(2000, 7) : clustered_box(2000, 7);
    const char* name = kind == 0 ? "uniform" : "clustered";
    const Field3 ref = ewald(p, 1);
    auto p99 = [&](GravitySettings set) {
      const Field3 f = treepm(p, set);
      const ErrorStats e = relative_errors(f, ref);
      const Vec3 P = total_momentum_rate(f, p);
      double scale = 0;
      for (std::size_t i = 0; i < p.size(); ++i) scale += p.m[i] * std::hypot(f.ax[i], f.ay[i], f.az[i]);
      // Potentials: against the rms of the reference's (they have zero mean).
      double rms = 0;
      std::vector<double> dphi;
      for (std::size_t i = 0; i < p.size(); ++i) rms += ref.pot[i] * ref.pot[i], dphi.push_back(std::fabs(f.pot[i] - ref.pot[i]));
      rms = std::sqrt(rms / double(p.size()));
      std::sort(dphi.begin(), dphi.end());
      const double phi99 = dphi[std::size_t(0.99 * double(dphi.size() - 1))] / rms;
      BOOST_TEST_MESSAGE(name << " potential p99 error / rms " << phi99 << " (rms " << rms << ", background term "
                              << 4 * kPi * set.r_s() * set.r_s() << ")");
      // Bound 1e-2 (measured <= 1.2e-3): the background term alone is 0.14 of the uniform box's rms.
      BOOST_TEST(phi99 < 1e-2);
      BOOST_TEST_MESSAGE(name << " mesh " << set.mesh_side << " a_smooth " << set.a_smooth << " theta "
                              << set.theta << ": median " << e.median << " p99 " << e.p99 << " max " << e.max
                              << "; |sum m a| / sum m |a| = " << std::hypot(P[0], P[1], P[2]) / scale);
      // The mesh conserves momentum exactly (the same weights assign and interpolate and the
      // ik kernel is odd: Hockney & Eastwood 1988, sec. 5-6); the tree's P2P too; what is left
      // is the asymmetry of M2P acceptance, as in the isolated tree (measured <= 1.7e-5).
      BOOST_TEST(std::hypot(P[0], P[1], P[2]) / scale < 1e-4);
      return e.p99;
    };
    BOOST_TEST(p99(periodic_settings(64)) < 0.01);
    auto smooth = periodic_settings(32);
    const double at_125 = p99(smooth);
    smooth.a_smooth = 2.5;
    BOOST_TEST(p99(smooth) < at_125);
    auto coarse = periodic_settings(64, 0.7), fine = periodic_settings(64, 0.3);
    coarse.a_smooth = fine.a_smooth = 2.5;
    BOOST_TEST(p99(fine) < p99(coarse));
  }
}

BOOST_AUTO_TEST_CASE(uniform_lattice_feels_no_force) {
  // A 16^3 lattice at the centres of a 64^3 mesh's cells of 4: every particle's Ewald force is
  // zero by symmetry. TreePM's is its error on a force-free state, relative to the force scale
  // of one neighbour, G m / d^2 (d = L/16): bound 1e-3, the relative accuracy of the forces.
  Points p;
  const int n = 16;
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j)
      for (int k = 0; k < n; ++k)
        p.x.push_back((i + 0.5) / n), p.y.push_back((j + 0.5) / n), p.z.push_back((k + 0.5) / n);
  p.m.assign(p.x.size(), 1.0 / double(p.x.size()));
  const Field3 f = treepm(p, periodic_settings(64));
  double worst = 0;
  for (std::size_t i = 0; i < p.size(); ++i) worst = std::max(worst, std::hypot(f.ax[i], f.ay[i], f.az[i]));
  const double scale = p.m[0] * n * n;
  BOOST_TEST_MESSAGE("lattice: largest |a| = " << worst << " = " << worst / scale << " G m / d^2");
  BOOST_TEST(worst / scale < 1e-3);
}

BOOST_AUTO_TEST_CASE(settings_outside_treepm_s_range_are_refused) {
  // r_cut must stay below L/2 (one image of a node within r_cut), and the softening inside r_s
  // (P2P's split of the softened pair is exact only beyond the softening): InputError, naming
  // the keys to change.
  auto coarse = periodic_settings(8);  // r_cut = 6 * 1.25 / 8 = 0.94 L
  BOOST_CHECK_EXCEPTION(GravityTree{coarse}, InputError, [](const InputError& e) {
    return std::string(e.what()).find("Gravity:mesh_side_length") != std::string::npos;
  });
  auto soft = periodic_settings(64, 0.5, 0.01);  // Wendland support 0.03 > r_s = 0.0195
  BOOST_CHECK_EXCEPTION(GravityTree{soft}, InputError, [](const InputError& e) {
    return std::string(e.what()).find("split scale") != std::string::npos;
  });
  BOOST_CHECK_NO_THROW(GravityTree{periodic_settings(64, 0.5, 0.005)});
}
