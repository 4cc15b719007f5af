// Periodic self-gravity (TreePM) accuracy against cost on a clustered periodic box, next to the
// isolated tree on the same particles.
//
//   bench_periodic [--n=N] [--targets=T] [--csv=FILE] [--reference=FILE]
//
// The box: unit cube, N particles (default 10^6) of equal mass, half uniform and half in 64
// Plummer clumps of scale 0.01 (seed 1), as a cosmological box at late times. Every particle
// active; one force computation per setting, serially (one thread: GravityTree::build of every
// top cell (which assigns the mesh too), solve_mesh (timed at their second call: a run keeps
// its mesh's memory), compute_leaf of every leaf, each timed). Errors |a - a_ref| / |a_ref| at
// T (default 1000) random particles:
//  - periodic: against an Ewald sum of the softened pairs (alpha = 8 / L: the nearest image in real space, where the
//    next image's erfc(4) = 1.5e-8; |k| <= 13 (2 pi / L) in Fourier space, structure factors
//    built by recurrence), computed once with OpenMP and kept in the reference file (default
//    periodic_reference_N_T.bin);
//  - isolated (Scene:boundary open, the same particles as an isolated system): against direct
//    summation (the formulas' p2p, double).
// Settings: mesh 32..256 x a_smooth 1.25/2/3 (where r_cut < L/2) at theta 0.5, theta 0.3/0.7 at
// mesh 128, and the isolated tree at theta 0.3/0.5/0.7. Orders 2, TSC, r_cut_max 6, Wendland C2
// softening 1e-4 (below every separation that matters). Plot: plot_periodic_accuracy.py.
#include <omp.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <complex>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>
#include <string>
#include <vector>

#include "gravity/gravity_tree.h"
#include "gravity/p2p.h"
#include "space/space.h"

namespace {

using namespace banyan;
using namespace banyan::gravity;
using particles::Field;
constexpr double kPi = std::numbers::pi;

struct Box {
  std::vector<double> x, y, z, m;
};

Box clustered(std::size_t n) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  Box b;
  auto put = [&](double x, double y, double z) {
    b.x.push_back(x - std::floor(x)), b.y.push_back(y - std::floor(y)), b.z.push_back(z - std::floor(z));
  };
  for (std::size_t i = 0; i < n / 2; ++i) put(u(rng), u(rng), u(rng));
  const int clumps = 64;
  std::vector<std::array<double, 3>> centre(clumps);
  for (auto& c : centre) c = {u(rng), u(rng), u(rng)};
  for (std::size_t i = n / 2; i < n; ++i) {
    const auto& c = centre[i % clumps];
    // Plummer radius of mass fraction X <= 0.99, isotropic.
    const double X = 0.99 * (1 - u(rng));
    const double r = 0.01 / std::sqrt(std::pow(X, -2.0 / 3.0) - 1);
    const double cz = 2 * u(rng) - 1, ph = 2 * kPi * u(rng), sz = std::sqrt(1 - cz * cz);
    put(c[0] + r * sz * std::cos(ph), c[1] + r * sz * std::sin(ph), c[2] + r * cz);
  }
  b.m.assign(n, 1.0 / double(n));
  return b;
}

/// Ewald accelerations at the targets (see the file comment).
std::vector<std::array<double, 3>> ewald(const Box& b, const std::vector<std::size_t>& targets) {
  const std::size_t n = b.m.size(), nt = targets.size();
  const double alpha = 8.0;
  const SofteningLength len = softening_length(SofteningKind::wendland_c2, 1e-4);
  std::vector<std::array<double, 3>> a(nt, {0, 0, 0});
#pragma omp parallel for schedule(dynamic, 8)
  for (std::size_t t = 0; t < nt; ++t) {
    const std::size_t i = targets[t];
    double s[3] = {0, 0, 0};
    for (std::size_t j = 0; j < n; ++j) {
      if (j == i) continue;
      double d[3] = {b.x[i] - b.x[j], b.y[i] - b.y[j], b.z[i] - b.z[j]};
      for (double& c : d) c -= std::nearbyint(c);
      const double r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2], r = std::sqrt(r2), ar = alpha * r;
      double g = b.m[j] * (std::erfc(ar) + 2 * ar / std::sqrt(kPi) * std::exp(-ar * ar)) / (r2 * r);
      // The runs' softening (Wendland C2, support 3e-4 << L): the softened pair minus the
      // Newtonian one, at the nearest image only.
      if (r2 < 9e-8) {
        double phi = 0, f = 0;
        softened_kernel<ScalarOps<double>>(WendlandC2{}, r2, len.h, len.h_inv, phi, f);
        g += b.m[j] * (f - 1 / (r2 * r));
      }
      s[0] -= g * d[0], s[1] -= g * d[1], s[2] -= g * d[2];
    }
    a[t] = {s[0], s[1], s[2]};
  }
  // Fourier part: for each k (half space), S(k) = sum_j m_j e^{i k.x_j}; a_i -= w k Im(e^{i k x_i} S*).
  const int h = 13;
  std::vector<std::vector<std::array<double, 3>>> part(omp_get_max_threads(), std::vector<std::array<double, 3>>(nt));
#pragma omp parallel
  {
    auto& acc = part[omp_get_thread_num()];
    for (auto& v : acc) v = {0, 0, 0};
    std::vector<std::complex<double>> ex(n), ey(n), ez(n), exy(n);
#pragma omp for schedule(dynamic, 1)
    for (int hx = 0; hx <= h; ++hx) {
      for (std::size_t j = 0; j < n; ++j) ex[j] = std::polar(1.0, 2 * kPi * hx * b.x[j]);
      for (int hy = -h; hy <= h; ++hy) {
        if (hx == 0 && hy < 0) continue;
        for (std::size_t j = 0; j < n; ++j) {
          exy[j] = ex[j] * std::polar(1.0, 2 * kPi * hy * b.y[j]);
          ez[j] = std::polar(1.0, -2 * kPi * h * b.z[j]);  // hz = -h, then multiplied up
          ey[j] = std::polar(1.0, 2 * kPi * b.z[j]);       // the step in hz
        }
        for (int hz = -h; hz <= h; ++hz) {
          const bool skip = hx == 0 && (hy == 0 ? hz <= 0 : false);
          const double kx = 2 * kPi * hx, ky = 2 * kPi * hy, kz = 2 * kPi * hz, k2 = kx * kx + ky * ky + kz * kz;
          if (!skip && k2 > 0) {
            const double w = 2 * 4 * kPi * std::exp(-k2 / (4 * alpha * alpha)) / k2;
            if (w > 1e-16) {
              std::complex<double> S = 0;
              for (std::size_t j = 0; j < n; ++j) S += b.m[j] * exy[j] * ez[j];
              for (std::size_t t = 0; t < nt; ++t) {
                const std::size_t i = targets[t];
                const double im = (exy[i] * ez[i] * std::conj(S)).imag();
                acc[t][0] -= w * kx * im, acc[t][1] -= w * ky * im, acc[t][2] -= w * kz * im;
              }
            }
          }
          for (std::size_t j = 0; j < n; ++j) ez[j] *= ey[j];
        }
      }
    }
  }
  for (const auto& p : part)
    for (std::size_t t = 0; t < nt; ++t)
      for (int d = 0; d < 3; ++d) a[t][d] += p[t][d];
  return a;
}

std::vector<std::array<double, 3>> direct(const Box& b, const std::vector<std::size_t>& targets) {
  std::vector<std::array<double, 3>> a(targets.size());
  const std::size_t n = b.m.size();
#pragma omp parallel for schedule(dynamic, 8)
  for (std::size_t t = 0; t < targets.size(); ++t) {
    const PointField f = direct_field_at<WendlandC2>({b.x.data(), n}, {b.y.data(), n}, {b.z.data(), n},
                                                     {b.m.data(), n}, 1e-4, b.x[targets[t]], b.y[targets[t]],
                                                     b.z[targets[t]], std::ptrdiff_t(targets[t]));
    a[t] = {f.ax, f.ay, f.az};
  }
  return a;
}

struct Result {
  double median, p99, max, t_build, t_mesh, t_walk;
};

Result run(const Box& b, const std::vector<std::size_t>& targets, const std::vector<std::array<double, 3>>& ref,
           const GravitySettings& set) {
  scene::ModuleSet modules;
  modules.self_gravity = true;
  auto p = particles::Particles::for_modules(modules);
  auto& s = p.collisionless();
  const std::size_t n = b.m.size();
  s.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    s.data<double>(Field::coordinates, 0)[i] = b.x[i];
    s.data<double>(Field::coordinates, 1)[i] = b.y[i];
    s.data<double>(Field::coordinates, 2)[i] = b.z[i];
    s.data<double>(Field::masses)[i] = b.m[i];
    s.data<std::uint64_t>(Field::particle_ids)[i] = i;
  }
  space::SpaceSettings ss;
  ss.periodic = set.periodic;
  ss.box = {1, 1, 1};
  space::Space space(ss);
  space.rebuild(p, 0);
  GravityTree tree(set);
  tree.on_rebuild(space);
  using clock = std::chrono::steady_clock;
  tree.prepare_mesh(1.0 / double(n), std::int64_t(n));
  // Once untimed: the mesh's pages are touched (a run keeps its mesh).
  tree.clear_mesh();
  for (auto top : space.top_cells()) tree.build(space, p, top, 0);
  tree.solve_mesh();
  tree.clear_mesh();
  auto t0 = clock::now();
  for (auto top : space.top_cells()) tree.build(space, p, top, 0);  // with the mesh assignment
  const auto t_built = clock::now();
  auto t1 = clock::now();
  tree.solve_mesh();
  auto t2 = clock::now();
  for (std::size_t i = 0; i < s.size(); ++i) {
    for (int d = 0; d < 3; ++d) s.data<double>(Field::acceleration, d)[i] = 0;
    s.data<double>(Field::potential)[i] = 0;
  }
  for (auto leaf : space.leaves()) tree.compute_leaf(space, p, leaf);
  auto t3 = clock::now();
  std::vector<std::size_t> where(n);
  for (std::size_t i = 0; i < n; ++i) where[s.data<std::uint64_t>(Field::particle_ids)[i]] = i;
  std::vector<double> e;
  for (std::size_t t = 0; t < targets.size(); ++t) {
    const std::size_t i = where[targets[t]];
    const double a[3] = {s.data<double>(Field::acceleration, 0)[i], s.data<double>(Field::acceleration, 1)[i],
                         s.data<double>(Field::acceleration, 2)[i]};
    e.push_back(std::hypot(a[0] - ref[t][0], a[1] - ref[t][1], a[2] - ref[t][2]) /
                std::hypot(ref[t][0], ref[t][1], ref[t][2]));
  }
  std::sort(e.begin(), e.end());
  auto sec = [](auto a, auto b) { return std::chrono::duration<double>(b - a).count(); };
  return {e[e.size() / 2], e[std::size_t(0.99 * double(e.size() - 1))], e.back(), sec(t0, t_built), sec(t1, t2),
          sec(t2, t3)};
}

}  // namespace

int main(int argc, char** argv) {
  std::size_t n = 1000000, nt = 1000;
  std::string csv = "periodic_accuracy.csv", reference;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a.rfind("--n=", 0) == 0) n = std::stoull(a.substr(4));
    else if (a.rfind("--targets=", 0) == 0) nt = std::stoull(a.substr(10));
    else if (a.rfind("--csv=", 0) == 0) csv = a.substr(6);
    else if (a.rfind("--reference=", 0) == 0) reference = a.substr(12);
    else {
      std::fprintf(stderr, "usage: bench_periodic [--n=N] [--targets=T] [--csv=FILE] [--reference=FILE]\n");
      return 2;
    }
  }
  if (reference.empty()) reference = "periodic_reference_" + std::to_string(n) + "_" + std::to_string(nt) + ".bin";
  const Box b = clustered(n);
  std::vector<std::size_t> targets;
  {
    std::mt19937_64 rng(2);
    std::uniform_int_distribution<std::size_t> pick(0, n - 1);
    for (std::size_t t = 0; t < nt; ++t) targets.push_back(pick(rng));
  }
  std::vector<std::array<double, 3>> ref_periodic(nt), ref_open(nt);
  if (std::ifstream in(reference, std::ios::binary); in) {
    in.read(reinterpret_cast<char*>(ref_periodic.data()), std::streamsize(nt * sizeof(ref_periodic[0])));
    in.read(reinterpret_cast<char*>(ref_open.data()), std::streamsize(nt * sizeof(ref_open[0])));
    std::fprintf(stderr, "reference from %s\n", reference.c_str());
  } else {
    auto t0 = std::chrono::steady_clock::now();
    ref_periodic = ewald(b, targets);
    ref_open = direct(b, targets);
    std::fprintf(stderr, "references: %.1f s\n",
                 std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    std::ofstream out(reference, std::ios::binary);
    out.write(reinterpret_cast<const char*>(ref_periodic.data()), std::streamsize(nt * sizeof(ref_periodic[0])));
    out.write(reinterpret_cast<const char*>(ref_open.data()), std::streamsize(nt * sizeof(ref_open[0])));
  }
  std::ofstream out(csv);
  out << "kind,mesh,a_smooth,theta,median,p99,max,t_build_s,t_mesh_s,t_walk_s,t_total_s\n";
  auto report = [&](const char* kind, const GravitySettings& set) {
    const Result r = run(b, targets, set.periodic ? ref_periodic : ref_open, set);
    char line[256];
    std::snprintf(line, sizeof line, "%s,%d,%g,%g,%.4g,%.4g,%.4g,%.3f,%.3f,%.3f,%.3f\n", kind,
                  set.periodic ? set.mesh_side : 0, set.periodic ? set.a_smooth : 0.0, set.theta, r.median, r.p99,
                  r.max, r.t_build, r.t_mesh, r.t_walk, r.t_build + r.t_mesh + r.t_walk);
    out << line << std::flush;
    std::fputs(line, stdout);
    std::fflush(stdout);
  };
  GravitySettings base;
  base.epsilon = 1e-4;
  base.mixed_precision = true;
  for (double theta : {0.3, 0.5, 0.7}) {
    GravitySettings s = base;
    s.theta = theta;
    report("isolated", s);
  }
  for (int mesh : {32, 64, 128, 256})
    for (double a_smooth : {1.25, 2.0, 3.0}) {
      GravitySettings s = base;
      s.periodic = true, s.box = 1, s.mesh_side = mesh, s.a_smooth = a_smooth;
      if (!(2 * s.r_cut() < s.box)) continue;
      report("periodic", s);
    }
  for (double theta : {0.3, 0.7}) {
    GravitySettings s = base;
    s.periodic = true, s.box = 1, s.mesh_side = 128, s.theta = theta;
    report("periodic", s);
  }
  return 0;
}
