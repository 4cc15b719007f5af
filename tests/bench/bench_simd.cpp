// Interactions per second per core of the SIMD kernels (simd/kernels.h) on every compiled
// target this CPU supports, against the scalar reference loop of the same formula.
//   build/bin/bench_simd --benchmark_counters_tabular=true
// Counter "interactions" is per second (one thread). Peak: see tests/bench/README.md.
#include <benchmark/benchmark.h>

#include <limits>
#include <random>
#include <string>
#include <vector>

#include "base/aligned.h"
#include "gravity/multipole.h"
#include "gravity/p2p.h"
#include "hydro/kernels.h"
#include "hydro/sph_interactions.h"
#include "simd/kernels.h"

using namespace banyan;

namespace {

constexpr std::size_t kSources = 1024, kTargets = 64;

template <class T>
struct Cloud {
  AlignedVector<T> x, y, z, m;
  explicit Cloud(std::size_t n, unsigned seed, double half_width = 1) : x(n), y(n), z(n), m(n) {
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-half_width, half_width);
    for (std::size_t k = 0; k < n; ++k)
      x[k] = T(u(rng)), y[k] = T(u(rng)), z[k] = T(u(rng)), m[k] = T(1.0 / n);
  }
};

/// Gravity P2P, 64 targets x 1024 sources, Wendland C2 softening of support 0.03: the points
/// spread over [-1, 1]^3 (pairs beyond the support, as most of a tree walk's P2P pairs; the
/// kernel skips the softening polynomials) or over [-0.01, 0.01]^3 (`inside`: every pair within
/// the support, the polynomials everywhere).
template <class T>
void p2p(benchmark::State& state, const std::string& target, bool inside = false) {
  simd::select_target(target);
  const double half = inside ? 0.01 : 1.0;
  const Cloud<T> s(kSources, 1, half), t(kTargets, 2, half);
  AlignedVector<T> ax(kTargets), ay(kTargets), az(kTargets), pot(kTargets);
  const auto len = gravity::softening_length(gravity::SofteningKind::wendland_c2, 0.01);
  for (auto _ : state) {
    if (target == "scalar") {
      using O = ScalarOps<T>;
      for (std::size_t i = 0; i < kTargets; ++i) {
        T a0 = 0, a1 = 0, a2 = 0, p = 0;
        for (std::size_t j = 0; j < kSources; ++j)
          gravity::p2p<O, gravity::WendlandC2>(t.x[i] - s.x[j], t.y[i] - s.y[j], t.z[i] - s.z[j], s.m[j],
                                               T(len.h), T(len.h_inv), a0, a1, a2, p);
        ax[i] = a0, ay[i] = a1, az[i] = a2, pot[i] = p;
      }
    } else {
      simd::gravity_p2p(simd::P2PBatch<T>{t.x.data(), t.y.data(), t.z.data(), kTargets, s.x.data(),
                                          s.y.data(), s.z.data(), s.m.data(), kSources,
                                          gravity::SofteningKind::wendland_c2, len.h, len.h_inv, 0.0, ax.data(),
                                          ay.data(), az.data(), pot.data()});
    }
    benchmark::DoNotOptimize(ax.data());
    benchmark::ClobberMemory();
  }
  state.counters["interactions"] =
      benchmark::Counter(double(kSources * kTargets) * state.iterations(), benchmark::Counter::kIsRate);
  simd::select_target("auto");
}

/// Gravity M2P of order 2 (quadrupole) and 4, 1024 targets x 64 multipoles.
template <class T, int P>
void m2p(benchmark::State& state, const std::string& target) {
  simd::select_target(target);
  const Cloud<T> t(kSources, 3);
  const Cloud<double> src(200, 4);
  std::vector<double> x(src.x.begin(), src.x.end()), y(src.y.begin(), src.y.end()),
      z(src.z.begin(), src.z.end()), m(src.m.begin(), src.m.end());
  for (auto& v : x) v = 0.1 * v + 5;
  const gravity::Multipole mp = gravity::p2m(x, y, z, m, P);
  std::vector<double> packed(std::size_t(gravity::PackedMultipole::size(P)));
  gravity::pack(mp, P, packed.data());
  std::vector<const double*> list(kTargets, packed.data());
  AlignedVector<T> ax(kSources), ay(kSources), az(kSources), pot(kSources);
  for (auto _ : state) {
    if (target == "scalar") {
      for (const double* q : list)
        for (std::size_t i = 0; i < kSources; ++i) {
          double a0 = ax[i], a1 = ay[i], a2 = az[i], p = pot[i];
          const double* c = q + gravity::PackedMultipole::com;
          gravity::m2p<ScalarOps<double>, P>(gravity::packed_view(q, P), t.x[i] - c[0], t.y[i] - c[1],
                                             t.z[i] - c[2], a0, a1, a2, p);
          ax[i] = T(a0), ay[i] = T(a1), az[i] = T(a2), pot[i] = T(p);
        }
    } else {
      simd::gravity_m2p(simd::M2PBatch<T>{t.x.data(),
                                          t.y.data(),
                                          t.z.data(),
                                          kSources,
                                          list.data(),
                                          list.size(),
                                          P,
                                          {0, 0, 0},
                                          nullptr,
                                          0.0,
                                          ax.data(),
                                          ay.data(),
                                          az.data(),
                                          pot.data()});
    }
    benchmark::DoNotOptimize(ax.data());
    benchmark::ClobberMemory();
  }
  state.counters["interactions"] =
      benchmark::Counter(double(kSources * kTargets) * state.iterations(), benchmark::Counter::kIsRate);
  simd::select_target("auto");
}

/// SPH density and force (Wendland C2, 3D), 64 targets over 256 candidates of which ~60 % lie
/// within the support (a leaf and its neighbours); "interactions" counts candidates.
struct SphData {
  static constexpr std::size_t n = 256;
  AlignedVector<double> x, y, z, vx, vy, vz, m, h_inv, pt, rho, p, c, visc, u, bin;
  SphData() {
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> pos(0, 1), one(0.5, 1.5);
    for (auto* v : {&x, &y, &z, &vx, &vy, &vz, &m, &h_inv, &pt, &rho, &p, &c, &visc, &u, &bin}) v->resize(n);
    for (std::size_t k = 0; k < n; ++k) {
      x[k] = pos(rng), y[k] = pos(rng), z[k] = pos(rng), vx[k] = one(rng), vy[k] = one(rng), vz[k] = one(rng);
      m[k] = 1.0 / n, h_inv[k] = 1 / (0.45 * one(rng)), pt[k] = one(rng), rho[k] = one(rng), p[k] = one(rng);
      c[k] = one(rng), visc[k] = 1, u[k] = one(rng), bin[k] = 3;
    }
  }
  simd::SphNeighbours view() const {
    return {x.data(),  y.data(),   z.data(), vx.data(), vy.data(),   vz.data(), m.data(),   h_inv.data(),
            pt.data(), rho.data(), p.data(), c.data(),  visc.data(), u.data(),  bin.data(), n};
  }
};

/// The same values in float (Scheduler:sph_precision mixed: already of order one here).
struct SphDataF {
  AlignedVector<float> x, y, z, vx, vy, vz, m, h_inv, pt, rho, p, c, visc, u, bin;
  explicit SphDataF(const SphData& g) {
    auto cp = [](AlignedVector<float>& to, const AlignedVector<double>& from) {
      to.resize(from.size());
      for (std::size_t k = 0; k < from.size(); ++k) to[k] = float(from[k]);
    };
    cp(x, g.x), cp(y, g.y), cp(z, g.z), cp(vx, g.vx), cp(vy, g.vy), cp(vz, g.vz), cp(m, g.m);
    cp(h_inv, g.h_inv), cp(pt, g.pt), cp(rho, g.rho), cp(p, g.p), cp(c, g.c), cp(visc, g.visc), cp(u, g.u);
    cp(bin, g.bin);
  }
  simd::SphNeighboursT<float> view() const {
    return {x.data(),  y.data(),   z.data(), vx.data(), vy.data(),   vz.data(), m.data(),   h_inv.data(),
            pt.data(), rho.data(), p.data(), c.data(),  visc.data(), u.data(),  bin.data(), SphData::n};
  }
};

using K = hydro::KernelFunctions<hydro::Kernel::wendland_c2, 3>;

void sph_density(benchmark::State& state, const std::string& target, bool in_float = false) {
  simd::select_target(target);
  const SphData g;
  const SphDataF gf(g);
  using O = ScalarOps<double>;
  double sink = 0;
  for (auto _ : state) {
    for (std::size_t i = 0; i < 64; ++i) {
      if (target == "scalar") {
        auto s = hydro::DensitySums<O>::zero();
        const double H2 = K::support_factor * K::support_factor / (g.h_inv[i] * g.h_inv[i]);
        for (std::size_t j = 0; j < g.n; ++j) {
          const double dx = g.x[i] - g.x[j], dy = g.y[i] - g.y[j], dz = g.z[i] - g.z[j];
          const double r2 = dx * dx + dy * dy + dz * dz;
          if (j == i || r2 >= H2) continue;
          hydro::density_pair<K, O>(dx, dy, dz, g.vx[i] - g.vx[j], g.vy[i] - g.vy[j], g.vz[i] - g.vz[j], r2,
                                    g.m[j], g.h_inv[i], true, s);
        }
        sink += s.rho;
      } else {
        double out[6] = {0, 0, 0, 0, 0, 0};
        const simd::SphDensityTarget t{g.x[i],  g.y[i],  g.z[i],     g.vx[i],
                                       g.vy[i], g.vz[i], g.h_inv[i], std::ptrdiff_t(i)};
        if (in_float)
          simd::sph_density(hydro::Kernel::wendland_c2, 3, t, gf.view(), out);
        else
          simd::sph_density(hydro::Kernel::wendland_c2, 3, t, g.view(), out);
        sink += out[0];
      }
    }
    benchmark::DoNotOptimize(sink);
  }
  state.counters["interactions"] =
      benchmark::Counter(double(64 * g.n) * state.iterations(), benchmark::Counter::kIsRate);
  simd::select_target("auto");
}

void sph_force(benchmark::State& state, const std::string& target, bool in_float = false) {
  simd::select_target(target);
  const SphData g;
  const SphDataF gf(g);
  using O = ScalarOps<double>;
  double sink = 0;
  for (auto _ : state) {
    for (std::size_t i = 0; i < 64; ++i) {
      if (target == "scalar") {
        hydro::ForceParticle<O> pi{g.h_inv[i], g.pt[i], g.rho[i], g.p[i], g.c[i], g.visc[i], g.u[i], 0.0, 0.0};
        double ax = 0, du = 0, vs = 0;
        for (std::size_t j = 0; j < g.n; ++j) {
          const double dx = g.x[i] - g.x[j], dy = g.y[i] - g.y[j], dz = g.z[i] - g.z[j];
          const double r2 = dx * dx + dy * dy + dz * dz;
          const double Hm = K::support_factor / std::min(g.h_inv[i], g.h_inv[j]);
          if (j == i || r2 >= Hm * Hm) continue;
          hydro::ForceParticle<O> pj{g.h_inv[j], g.pt[j], g.rho[j], g.p[j], g.c[j], g.visc[j], g.u[j], 0.0, 0.0};
          const auto f = hydro::force_pair<K, hydro::Conduction::off, O>(dx, dy, dz, g.vx[i] - g.vx[j], g.vy[i] - g.vy[j],
                                                        g.vz[i] - g.vz[j], r2, pi, pj, 3.0, 1.0, true);
          ax -= g.m[j] * f.acc * dx, du += g.m[j] * f.du_i_unit, vs = std::max(vs, f.v_signal);
        }
        sink += ax + du + vs;
      } else {
        const simd::SphForceTarget t{g.x[i],  g.y[i],     g.z[i],  g.vx[i],          g.vy[i],
                                     g.vz[i], g.h_inv[i], g.pt[i], g.rho[i],         g.p[i],
                                     g.c[i],  g.visc[i],  g.u[i],  std::ptrdiff_t(i)};
        simd::SphForceResult r{0, 0, 0, 0, 0, 99};
        if (in_float)
          simd::sph_force(hydro::Kernel::wendland_c2, 3, hydro::Conduction::off, 3.0, 1.0, t, gf.view(), r);
        else
          simd::sph_force(hydro::Kernel::wendland_c2, 3, hydro::Conduction::off, 3.0, 1.0, t, g.view(), r);
        sink += r.ax + r.du_dt + r.v_signal;
      }
    }
    benchmark::DoNotOptimize(sink);
  }
  state.counters["interactions"] =
      benchmark::Counter(double(64 * g.n) * state.iterations(), benchmark::Counter::kIsRate);
  simd::select_target("auto");
}

/// The time-step limiter's search: 64 inactive neighbours against 64 active particles of
/// another cell (supports ~0.45 over the unit cube, bins 0..20); "interactions" counts pairs.
void sph_limiter(benchmark::State& state, const std::string& target) {
  simd::select_target(target);
  const SphData g;
  constexpr std::size_t n = 64;
  AlignedVector<double> support(simd::padded(n), 0),
      bin(simd::padded(n), std::numeric_limits<double>::infinity());
  for (std::size_t k = 0; k < n; ++k) support[k] = K::support_factor / g.h_inv[k], bin[k] = double(k % 21);
  const simd::LimiterActives a{g.x.data(), g.y.data(), g.z.data(), support.data(), bin.data(), n};
  double sink = 0;
  for (auto _ : state) {
    for (std::size_t j = n; j < 2 * n; ++j) {
      const double sj = K::support_factor / g.h_inv[j];
      if (target == "scalar") {
        double best = 30;
        for (std::size_t k = 0; k < n; ++k)
          best = hydro::limiter_min_bin<ScalarOps<double>>(g.x[k] - g.x[j], g.y[k] - g.y[j], g.z[k] - g.z[j],
                                                           support[k], sj, bin[k], best);
        sink += best;
      } else {
        sink += simd::sph_limiter_min_bin(a, g.x[j], g.y[j], g.z[j], sj, 30);
      }
    }
    benchmark::DoNotOptimize(sink);
  }
  state.counters["interactions"] =
      benchmark::Counter(double(n * n) * state.iterations(), benchmark::Counter::kIsRate);
  simd::select_target("auto");
}

/// Registers every benchmark for "scalar" and each target.
int register_all() {
  std::vector<std::string> targets = {"scalar"};
  for (const auto& t : simd::compiled_targets()) targets.push_back(t);
  for (const auto& t : targets) {
    benchmark::RegisterBenchmark(("p2p_float/" + t).c_str(), [t](benchmark::State& s) { p2p<float>(s, t); });
    benchmark::RegisterBenchmark(("p2p_float_inside/" + t).c_str(),
                                 [t](benchmark::State& s) { p2p<float>(s, t, true); });
    benchmark::RegisterBenchmark(("p2p_double/" + t).c_str(),
                                 [t](benchmark::State& s) { p2p<double>(s, t); });
    benchmark::RegisterBenchmark(("m2p2_float/" + t).c_str(),
                                 [t](benchmark::State& s) { m2p<float, 2>(s, t); });
    benchmark::RegisterBenchmark(("m2p4_float/" + t).c_str(),
                                 [t](benchmark::State& s) { m2p<float, 4>(s, t); });
    benchmark::RegisterBenchmark(("m2p2_double/" + t).c_str(),
                                 [t](benchmark::State& s) { m2p<double, 2>(s, t); });
    benchmark::RegisterBenchmark(("sph_density/" + t).c_str(),
                                 [t](benchmark::State& s) { sph_density(s, t); });
    if (t != "scalar")
      benchmark::RegisterBenchmark(("sph_density_float/" + t).c_str(),
                                   [t](benchmark::State& s) { sph_density(s, t, true); });
    benchmark::RegisterBenchmark(("sph_force/" + t).c_str(), [t](benchmark::State& s) { sph_force(s, t); });
    benchmark::RegisterBenchmark(("sph_limiter/" + t).c_str(),
                                 [t](benchmark::State& s) { sph_limiter(s, t); });
    if (t != "scalar")
      benchmark::RegisterBenchmark(("sph_force_float/" + t).c_str(),
                                   [t](benchmark::State& s) { sph_force(s, t, true); });
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  register_all();
  benchmark::Initialize(&argc, argv);
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}
