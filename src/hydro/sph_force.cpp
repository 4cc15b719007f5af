// The SPH force loop and the time-step limiter's wake-up, on the scalar reference or the SIMD
// back end.
#include "hydro/sph.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <sstream>
#include <type_traits>

#include "base/error.h"
#include "hydro/sph_loops.h"

namespace banyan::hydro {

using namespace detail;

namespace {

/// The float force loop (Scheduler:sph_precision mixed) of leaf a's active particles over the
/// candidates gather_candidates() selected in pf (a's own particles first, in order). False when
/// the task's scales are not representable (nothing done).
bool force_float_targets(Gas& g, const space::Cell& a, timestep::IntegerTime ti, const TargetReach& reach,
                         const SphSettings& set, PackedCellF& pf) {
  ForceScales k;
  k.origin = reach.lo;
  k.L = reach.reach;
  finish_scales(g, active_targets(g, a, ti), pf, true, set.dimension, k);
  if (!k.valid()) return false;
  pf.pack(g, set.alpha, k);
  const simd::SphNeighboursT<float> nb = pf.view();
  const double L_inv = 1 / k.L, V_inv = 1 / k.V;
  const double acc_scale = k.V * k.V / k.L, du_scale = acc_scale * k.V, laplace_scale = k.u / (k.L * k.L);
  for (std::size_t i = a.first[0]; i < a.first[0] + a.count[0]; ++i) {
    if (g.ti_end[i] != ti) continue;
    simd::SphForceTarget t{(g.x[0][i] - k.origin[0]) * L_inv,
                           (g.x[1][i] - k.origin[1]) * L_inv,
                           (g.x[2][i] - k.origin[2]) * L_inv,
                           (g.v[0][i] - k.v_ref[0]) * V_inv,
                           (g.v[1][i] - k.v_ref[1]) * V_inv,
                           (g.v[2][i] - k.v_ref[2]) * V_inv,
                           k.L / g.h[i],
                           g.f[i] * g.p[i] / (g.rho[i] * g.rho[i]) / k.pressure_term,
                           g.rho[i] / k.R,
                           g.p[i] / k.pressure,
                           g.c[i] * V_inv,
                           (g.alpha ? g.alpha[i] : set.alpha) * g.balsara[i],
                           g.u_pred[i] / k.u,
                           static_cast<std::ptrdiff_t>(i - a.first[0]),
                           g.zeta ? g.gravity_term(i) / k.pressure_term : 0.0,
                           g.alpha_d ? g.alpha_d[i] : 0.0};
    simd::SphForceResult r{0, 0, 0, 0, g.v_sig[i] * V_inv, double(g.min_bin[i])};
    simd::sph_force(set.kernel, set.dimension, set.conduction, set.beta, set.conduction_alpha, t, nb, r);
    g.a[0][i] += r.ax * acc_scale, g.a[1][i] += r.ay * acc_scale, g.a[2][i] += r.az * acc_scale;
    g.u_dt[i] += r.du_dt * du_scale;
    g.v_sig[i] = std::max(g.v_sig[i], r.v_signal * k.V);
    g.min_bin[i] = static_cast<std::int8_t>(r.min_bin);
    if (g.alpha_d) {
      g.laplace_u[i] += r.laplace_u * laplace_scale;
      g.viscosity_max[i] = std::max(g.viscosity_max[i], r.viscosity_max);
    }
  }
  return true;
}

/// Force loop on the SIMD back end in double, gather form (i side only, pairs within
/// max(H_i, H_j)), of a's active particles over the candidates of b (shift applied; self: a == b).
void force_gather_simd(Gas& g, const space::Cell& a, const space::Cell& b, const std::array<double, 3>& shift,
                       timestep::IntegerTime ti, bool self, const SphSettings& set) {
  if (!any_active(g, a, ti)) return;

  const PackedCell& pc = pack_candidates(g, a, b, shift, ti, self, true, set.alpha,
                                         kernel_info(set.kernel, set.dimension).support_factor);
  const simd::SphNeighbours nb = pc.view();
  for (std::size_t i = a.first[0]; i < a.first[0] + a.count[0]; ++i) {
    if (g.ti_end[i] != ti) continue;
    simd::SphForceTarget t{g.x[0][i],    g.x[1][i],
                           g.x[2][i],    g.v[0][i],
                           g.v[1][i],    g.v[2][i],
                           1.0 / g.h[i], g.f[i] * g.p[i] / (g.rho[i] * g.rho[i]),
                           g.rho[i],     g.p[i],
                           g.c[i],       (g.alpha ? g.alpha[i] : set.alpha) * g.balsara[i],
                           g.u_pred[i],  self ? static_cast<std::ptrdiff_t>(i - b.first[0]) : -1,
                           g.zeta ? g.gravity_term(i) : 0.0, g.alpha_d ? g.alpha_d[i] : 0.0};
    simd::SphForceResult r{0, 0, 0, 0, g.v_sig[i], double(g.min_bin[i])};
    simd::sph_force(set.kernel, set.dimension, set.conduction, set.beta, set.conduction_alpha, t, nb, r);
    g.a[0][i] += r.ax, g.a[1][i] += r.ay, g.a[2][i] += r.az;
    g.u_dt[i] += r.du_dt;
    g.v_sig[i] = r.v_signal;
    g.min_bin[i] = static_cast<std::int8_t>(r.min_bin);
    if (g.alpha_d) {
      g.laplace_u[i] += r.laplace_u;
      g.viscosity_max[i] = std::max(g.viscosity_max[i], r.viscosity_max);
    }
  }
}

}  // namespace

// ---------------------------------------------------------------------------------------
// Force loop
// ---------------------------------------------------------------------------------------

void Sph::init_particle(particles::ParticleStore& store, std::size_t i) const {
  if (store.species() != particles::Species::gas) return;
  if (store.has(Field::viscosity_alpha) && settings_.time_dependent_viscosity) {
    // Once per step, here rather than in the ghost (which a density rerun repeats).
    double* alpha = store.data<double>(Field::viscosity_alpha);
    const double *h = store.data<double>(Field::smoothing_length),
                 *c = store.data<double>(Field::sound_speed),
                 *div_v = store.data<double>(Field::velocity_divergence);
    const std::int64_t *ti_begin = store.data<std::int64_t>(Field::ti_begin),
                       *ti_end = store.data<std::int64_t>(Field::ti_end);
    // Either switch decays over tau = h / (l c), integrated implicitly over the step that ends.
    const double dt = double(ti_end[i] - ti_begin[i]) * timeline_.time_base();
    const double tau = h[i] / (settings_.viscosity_length * std::max(c[i], 1e-300));
    double a_new;
    if (settings_.viscosity_switch == ViscositySwitch::shock_rate) {
      // Cullen & Dehnen (2010) as SPHENIX writes it (Borrow et al. 2022, eqs. 25-27): a flow
      // converging faster and faster (d(div v)/dt < 0 where div v < 0, the gas ahead of a shock)
      // sets the target alpha_loc = alpha_max S / (c^2 + S), S = H^2 max(-d(div v)/dt, 0), with
      // d(div v)/dt from this step's div v against the last step's. alpha jumps up to the
      // target at once (the shock is met at full viscosity, not a rise time behind it) and
      // decays to it. The first forces (dt = 0) leave alpha as the scene sets it.
      double* previous = store.data<double>(Field::previous_velocity_divergence);
      const double H = info_.support_factor * h[i];
      const double rate = dt > 0 ? (div_v[i] - previous[i]) / dt : 0.0;
      const double S = div_v[i] < 0 ? H * H * std::max(-rate, 0.0) : 0.0;
      const double target = S > 0 ? settings_.alpha_max * S / (c[i] * c[i] + S) : 0.0;
      a_new = target > alpha[i] ? target : (alpha[i] + dt / tau * target) / (1 + dt / tau);
      previous[i] = div_v[i];
    } else {
      // Morris & Monaghan (1997): d alpha/dt = -(alpha - alpha_min)/tau + S,
      // S = max(-div v, 0) (alpha_max - alpha).
      const double source = std::max(-div_v[i], 0.0) * settings_.alpha_max;
      const double src_rate = std::max(-div_v[i], 0.0);
      a_new = (alpha[i] + dt * (settings_.alpha_min / tau + source)) / (1 + dt * (1 / tau + src_rate));
    }
    alpha[i] = std::clamp(a_new, settings_.alpha_min, settings_.alpha_max);
  }

  store.data<double>(Field::internal_energy_rate)[i] = 0;
  if (store.has(Field::internal_energy_laplacian)) {
    store.data<double>(Field::internal_energy_laplacian)[i] = 0;
    store.data<double>(Field::neighbour_viscosity_max)[i] = 0;
  }
  store.data<double>(Field::signal_velocity)[i] = store.data<double>(Field::sound_speed)[i];
  store.data<std::int8_t>(Field::min_neighbour_bin)[i] = timestep::kMaxTimeBins;
}

namespace {

/// `a_targets`, `b_targets`: as density_cells'.
template <class K, Conduction C>
void force_cells(Gas& g, const space::Cell& a, const space::Cell& b, const std::array<double, 3>& shift,
                 timestep::IntegerTime ti, bool self, const SphSettings& set, bool a_targets = true,
                 bool b_targets = true) {
  const double H = K::support_factor;
  auto particle = [&](std::size_t i) {
    ForceParticle<Ops> p;
    p.h_inv = 1.0 / g.h[i];
    p.rho = g.rho[i];
    p.pressure = g.p[i];
    p.pressure_term = g.f[i] * g.p[i] / (g.rho[i] * g.rho[i]);
    p.sound_speed = g.c[i];
    p.viscosity = (g.alpha ? g.alpha[i] : set.alpha) * g.balsara[i];
    p.u = g.u_pred[i];
    p.gravity_term = g.zeta ? g.gravity_term(i) : 0.0;
    p.conduction_alpha = g.alpha_d ? g.alpha_d[i] : 0.0;
    return p;
  };
  for (std::size_t i = a.first[0]; i < a.first[0] + a.count[0]; ++i) {
    const bool ai = a_targets && g.ti_end[i] == ti;
    const auto pi = particle(i);
    const double Hi = H * g.h[i];
    for (std::size_t j = self ? i + 1 : b.first[0]; j < b.first[0] + b.count[0]; ++j) {
      const bool aj = b_targets && g.ti_end[j] == ti;
      if (!ai && !aj) continue;
      const auto [dx, dy, dz, r2] = separation(g, i, j, shift);
      const double Hmax = std::max(Hi, H * g.h[j]);
      if (r2 >= Hmax * Hmax) continue;
      const auto pj = particle(j);
      const auto t = force_pair<K, C, Ops>(dx, dy, dz, g.v[0][i] - g.v[0][j], g.v[1][i] - g.v[1][j],
                                           g.v[2][i] - g.v[2][j], r2, pi, pj, set.beta, set.conduction_alpha, true);
      if (ai) {
        const double mj = g.m[j];
        g.a[0][i] -= mj * t.acc * dx;
        g.a[1][i] -= mj * t.acc * dy;
        g.a[2][i] -= mj * t.acc * dz;
        g.u_dt[i] += mj * t.du_i_unit;
        g.v_sig[i] = std::max(g.v_sig[i], t.v_signal);
        g.min_bin[i] = std::min(g.min_bin[i], g.bin[j]);
        if constexpr (C == Conduction::switched) {
          g.laplace_u[i] += mj * t.laplace_u_i_unit;
          g.viscosity_max[i] = std::max(g.viscosity_max[i], pj.viscosity);
        }
      }
      if (aj) {
        const double mi = g.m[i];
        g.a[0][j] += mi * t.acc * dx;
        g.a[1][j] += mi * t.acc * dy;
        g.a[2][j] += mi * t.acc * dz;
        g.u_dt[j] += mi * t.du_j_unit;
        g.v_sig[j] = std::max(g.v_sig[j], t.v_signal);
        g.min_bin[j] = std::min(g.min_bin[j], g.bin[i]);
        if constexpr (C == Conduction::switched) {
          g.laplace_u[j] += mi * t.laplace_u_j_unit;
          g.viscosity_max[j] = std::max(g.viscosity_max[j], pi.viscosity);
        }
      }
    }
  }
}

/// Calls f(kernel, std::integral_constant<Conduction, form>) for the settings' kernel and
/// conduction form.
template <class F>
void with_conduction(const SphSettings& set, F&& f) {
  dispatch_kernel(set.kernel, set.dimension,
                  [&](auto k) { dispatch_conduction(set.conduction, [&](auto c) { f(k, c); }); });
}

}  // namespace

void Sph::force_cell(space::CellIndex leaf) {
  // The leaf's active particles over its own cell and every neighbour cell of the force
  // pairs, i side only: the task writes nothing but its own targets.
  Gas g(particles_.gas());
  const auto& cells = space_->cells();
  const space::Cell& a = cells[leaf];
  if (!any_active(g, a, ti_)) return;
  const auto neighbours = shifted(force_neighbours_[leaf]);
  auto cpu_side = [&](const space::Cell& b, const std::array<double, 3>& shift, bool self) {
    if (simd::enabled()) return force_gather_simd(g, a, b, shift, ti_, self, settings_);
    with_conduction(settings_, [&](auto k, auto c_form) {
      force_cells<decltype(k), decltype(c_form)::value>(g, a, b, shift, ti_, self, settings_, true, self);
    });
  };
  if (settings_.offload && force_gather_offload(g, a, a, {0, 0, 0}, ti_, true, settings_)) {
    // Each side a launch (the same targets: each takes the offload loops as the first did).
    for (const auto& n : neighbours)
      if (!force_gather_offload(g, a, cells[n.cell], n.shift, ti_, false, settings_))
        cpu_side(cells[n.cell], n.shift, false);
    return;
  }
  if (simd::enabled() && settings_.mixed_precision) {
    const double H = info_.support_factor;
    const TargetReach reach = active_reach(g, a, ti_, H, true);
    PackedCellF& pf = t_packed_float;
    gather_candidates(g, cells, a, neighbours, H, reach, pf);
    if (force_float_targets(g, a, ti_, reach, settings_, pf)) return;
    // Scales not representable (a zero or non-finite value): the double loops, side by side.
  }
  cpu_side(a, {0, 0, 0}, true);
  for (const auto& n : neighbours) cpu_side(cells[n.cell], n.shift, false);
}

double Sph::max_timestep(const particles::ParticleStore& store, std::size_t i) const {
  if (store.species() != particles::Species::gas) return std::numeric_limits<double>::infinity();
  const double h = store.data<double>(Field::smoothing_length)[i];
  const double v_sig = store.data<double>(Field::signal_velocity)[i];
  // CFL condition in SWIFT's form: dt = 2 gamma_K C h / v_sig (gamma_K = H/h).
  // (v_sig = 0: no limit; a NaN v_sig gives a NaN step, which stops the run naming the particle.)
  double dt = v_sig == 0 ? std::numeric_limits<double>::infinity()
                         : 2 * info_.support_factor * settings_.cfl * h / v_sig;
  if (settings_.limiter) {
    // Saitoh & Makino (2009): no neighbour's step more than 4 times shorter.
    const int b = store.data<std::int8_t>(Field::min_neighbour_bin)[i];
    if (b < timestep::kMaxTimeBins - 2) dt = std::min(dt, timeline_.dt_of_bin(b + 2) * (1 + 1e-12));
  }
  return dt;
}

// ---------------------------------------------------------------------------------------
// Time-step limiter: wake-up of inactive neighbours
// ---------------------------------------------------------------------------------------

bool Sph::wake_up(std::size_t j, int bin_i) {
  // Particle j's step may be at most 4 times longer than its active neighbour's: its step is
  // cut to end at the next multiple of 2^(bin_i + 2) ticks. The part of the opening kick
  // beyond that end is taken back from v and u, and the drift since the step began is
  // corrected for the smaller mid-step velocity (Saitoh & Makino 2009, section 3.2).
  Gas g(particles_.gas());
  const int b = std::min(bin_i + 2, timestep::kMaxTimeBins);
  const timestep::IntegerTime step = timestep::ticks_of_bin(b);
  const timestep::IntegerTime t_wake = (ti_ / step + 1) * step;
  if (t_wake >= g.ti_end[j]) return false;
  const double removed_half = 0.5 * double(g.ti_end[j] - t_wake) * timeline_.time_base();
  const double drifted = double(ti_ - g.ti_begin[j]) * timeline_.time_base();
  auto& gas = particles_.gas();
  for (int d = 0; d < 3; ++d) {
    const double dv = gas.data<double>(Field::acceleration, d)[j] * removed_half;
    gas.data<double>(Field::velocities, d)[j] -= dv;
    g.x[d][j] -= dv * drifted;
  }
  g.u[j] = std::max(g.u[j] - g.u_dt[j] * removed_half, settings_.u_min);
  // Relaxed atomic: the limiter tasks of neighbour leaves read step ends of this leaf's
  // particles to find its active ones (a woken particle stays inactive: t_wake > ti).
  std::atomic_ref<timestep::IntegerTime>(g.ti_end[j]).store(t_wake, std::memory_order_relaxed);
  return true;
}

namespace {
/// Whether particle i's step ends at ti, read as the limiter tasks of other leaves may be
/// waking it (wake_up's relaxed store).
inline bool ends_at(const Gas& g, std::size_t i, timestep::IntegerTime ti) {
  return std::atomic_ref<timestep::IntegerTime>(g.ti_end[i]).load(std::memory_order_relaxed) == ti;
}

/// The earliest end wake_up() would give a neighbour of an active particle of bin `bin`
/// (the next multiple of 2^(bin+2) ticks; later for larger bins), or no limit.
inline timestep::IntegerTime wake_end(int bin, timestep::IntegerTime ti) {
  if (bin >= timestep::kMaxTimeBins) return std::numeric_limits<timestep::IntegerTime>::max();
  const timestep::IntegerTime step = timestep::ticks_of_bin(std::min(bin + 2, timestep::kMaxTimeBins));
  return (ti / step + 1) * step;
}

/// Packs the active particles of cell a (their step ends now: the limiter runs after the new
/// time bins are set and before the opening kick moves ti_end on) into `out`.
void pack_limiter_actives(const Gas& g, const space::Cell& a, timestep::IntegerTime ti, double H,
                          PackedActives& out) {
  thread_local std::vector<std::size_t> active;
  active.clear();
  for (std::size_t i = a.first[0]; i < a.first[0] + a.count[0]; ++i)
    if (ends_at(g, i, ti)) active.push_back(i);
  const std::size_t n = active.size(), np = simd::padded(n);
  out.data.assign(5 * np, 0.0);
  double *x = out.data.data(), *y = x + np, *z = y + np, *support = z + np, *bin = support + np;
  std::fill(bin, bin + np, std::numeric_limits<double>::infinity());
  TargetReach reach;
  int min_bin = 127;
  for (std::size_t k = 0; k < n; ++k) {
    const std::size_t i = active[k];
    min_bin = std::min<int>(min_bin, g.bin[i]);
    x[k] = g.x[0][i], y[k] = g.x[1][i], z[k] = g.x[2][i];
    support[k] = H * g.h[i];
    bin[k] = g.bin[i];
    reach.add(g.x, i, H * g.h[i]);
  }
  out.n = n, out.stride = np;
  out.lo = reach.lo, out.hi = reach.hi, out.reach = reach.reach;
  out.min_bin = min_bin;
}

/// The inactive particles of a limiter task's leaf b: each one's position, support, and the
/// smallest bin of the actives within reach found so far (starting at its own bin - 2: only an
/// active particle more than two bins below it wakes it).
struct Wakeable {
  std::size_t j;
  double x, y, z, support, below, best;
  timestep::IntegerTime end;
};

/// ScalarOps with max as a compare, which compiles to one instruction where std::fmax is a
/// library call: for the limiter's box test, made per inactive particle and source cell.
struct CompareMaxOps : ScalarOps<double> {
  static double max(double a, double b) { return a < b ? b : a; }
};

/// Lowers `best` of each of b's inactive particles to the smallest bin of the actives `a` of a
/// cell whose positions plus `shift` are in b's frame (b's own with a zero shift).
void limiter_from(const PackedActives& a, const std::array<double, 3>& shift, timestep::IntegerTime ti,
                  timestep::IntegerTime b_latest_end, std::vector<Wakeable>& inactive) {
  // Nothing to do unless some inactive particle of b ends after the earliest end a's actives
  // would give it (wake_up's own test, over the cells: O(n) before the O(n^2) loop).
  const timestep::IntegerTime limit = wake_end(a.min_bin, ti);
  if (a.n == 0 || b_latest_end <= limit) return;
  const simd::LimiterActives packed{a.x(), a.y(), a.z(), a.support(), a.bin(), a.n};
  const bool vector = simd::enabled();
  for (auto& w : inactive) {
    // No active of a lowers a best already at or below a's smallest bin.
    if (w.end <= limit || w.best <= a.min_bin) continue;
    // Within reach of a's actives: their box and largest support, or the particle's own
    // support; b's particles in a's frame: x - shift.
    const double xj = w.x - shift[0], yj = w.y - shift[1], zj = w.z - shift[2];
    const double d2 = box_distance2<CompareMaxOps>(xj, yj, zj, a.lo.data(), a.hi.data());
    const double r = std::max(a.reach, w.support);
    if (d2 >= r * r) continue;
    if (vector) {
      w.best = simd::sph_limiter_min_bin(packed, xj, yj, zj, w.support, w.best);
    } else {
      for (std::size_t k = 0; k < a.n; ++k)
        w.best = limiter_min_bin<Ops>(a.x()[k] - xj, a.y()[k] - yj, a.z()[k] - zj, a.support()[k], w.support, a.bin()[k], w.best);
    }
  }
}
}  // namespace

const PackedActives& Sph::limiter_actives(space::CellIndex leaf) {
  // The first task to read the leaf this pass packs it into its slot; one that finds the slot
  // being packed packs a copy of its own rather than wait for it.
  std::atomic<std::int64_t>& stamp = limiter_packed_[std::size_t(leaf)];
  const std::int64_t packing = 2 * limiter_pass_ + 1, packed = packing + 1;
  std::int64_t seen = stamp.load(std::memory_order_acquire);
  if (seen == packed) return limiter_actives_[std::size_t(leaf)];
  Gas g(particles_.gas());
  const double H = info_.support_factor;
  if (seen < packing && stamp.compare_exchange_strong(seen, packing, std::memory_order_acq_rel)) {
    pack_limiter_actives(g, space_->cells()[leaf], ti_, H, limiter_actives_[std::size_t(leaf)]);
    stamp.store(packed, std::memory_order_release);
    return limiter_actives_[std::size_t(leaf)];
  }
  if (seen == packed) return limiter_actives_[std::size_t(leaf)];
  thread_local PackedActives own;
  pack_limiter_actives(g, space_->cells()[leaf], ti_, H, own);
  return own;
}

void Sph::limiter_leaf(space::CellIndex leaf) {
  // The leaf's inactive particles woken by the active ones of its own cell and its neighbour
  // cells: the task writes this leaf's particles only.
  Gas g(particles_.gas());
  const auto& cells = space_->cells();
  const space::Cell& b = cells[leaf];
  const double H = info_.support_factor;
  thread_local std::vector<Wakeable> inactive;
  inactive.clear();
  timestep::IntegerTime latest = 0;  // b's latest inactive step end (it only falls here)
  for (std::size_t j = b.first[0]; j < b.first[0] + b.count[0]; ++j) {
    if (g.ti_end[j] == ti_) continue;  // b's own actives: this task writes the others
    latest = std::max(latest, g.ti_end[j]);
    const double below = double(g.bin[j]) - 2;
    inactive.push_back({j, g.x[0][j], g.x[1][j], g.x[2][j], H * g.h[j], below, below, g.ti_end[j]});
  }
  if (inactive.empty()) return;
  // Each inactive particle is woken once, by the smallest bin among the actives within reach
  // of every source cell (hydro::limiter_min_bin; Saitoh & Makino 2009).
  limiter_from(limiter_actives(leaf), {0, 0, 0}, ti_, latest, inactive);
  for (const auto& n : shifted(limiter_neighbours_[leaf]))
    limiter_from(limiter_actives(n.cell), n.shift, ti_, latest, inactive);
  for (const auto& w : inactive)
    if (w.best < w.below && wake_up(w.j, int(w.best)) && !particles_changed_.empty()) particles_changed_[leaf] = 1;
}

}  // namespace banyan::hydro
