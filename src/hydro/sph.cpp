#include "hydro/sph.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "base/error.h"
#include "hydro/sph_interactions.h"
#include "simd/kernels.h"

namespace banyan::hydro {

using particles::Field;
using Ops = ScalarOps<double>;

namespace {

/// Raw pointers to the gas fields the loops use (fetched once per task).
struct Gas {
  double *x[3], *v[3], *a[3], *m, *h, *u, *u_pred, *u_dt, *rho, *rho_dh, *p, *c, *f, *div_v, *curl[3],
      *balsara, *v_sig, *alpha, *zeta /* SofteningCorrection */;
  std::int8_t *bin, *min_bin;
  std::int64_t *ti_begin, *ti_end;
  std::uint64_t* id;
  explicit Gas(particles::ParticleStore& s) {
    for (int d = 0; d < 3; ++d) {
      x[d] = s.data<double>(Field::coordinates, d);
      v[d] = s.data<double>(Field::predicted_velocity, d);
      a[d] = s.data<double>(Field::acceleration, d);
      curl[d] = s.data<double>(Field::velocity_curl, d);
    }
    m = s.data<double>(Field::masses);
    h = s.data<double>(Field::smoothing_length);
    u = s.data<double>(Field::internal_energy);
    u_pred = s.data<double>(Field::predicted_internal_energy);
    u_dt = s.data<double>(Field::internal_energy_rate);
    rho = s.data<double>(Field::density);
    rho_dh = s.data<double>(Field::density_dh);
    p = s.data<double>(Field::pressure);
    c = s.data<double>(Field::sound_speed);
    f = s.data<double>(Field::grad_h_term);
    div_v = s.data<double>(Field::velocity_divergence);
    balsara = s.data<double>(Field::balsara_switch);
    v_sig = s.data<double>(Field::signal_velocity);
    alpha = s.has(Field::viscosity_alpha) ? s.data<double>(Field::viscosity_alpha) : nullptr;
    zeta = s.has(Field::softening_correction) ? s.data<double>(Field::softening_correction) : nullptr;
    bin = s.data<std::int8_t>(Field::time_bin);
    min_bin = s.data<std::int8_t>(Field::min_neighbour_bin);
    ti_begin = s.data<std::int64_t>(Field::ti_begin);
    ti_end = s.data<std::int64_t>(Field::ti_end);
    id = s.data<std::uint64_t>(Field::particle_ids);
  }
  /// Adaptive softening: what the force loop adds to P f / rho^2 in the acceleration.
  double gravity_term(std::size_t i) const { return zeta[i]; }
};

/// Separation x_i - (x_j + shift) of two gas particles and its square.
struct Separation {
  double dx, dy, dz, r2;
};
inline Separation separation(const Gas& g, std::size_t i, std::size_t j, const std::array<double, 3>& shift) {
  const double dx = g.x[0][i] - (g.x[0][j] + shift[0]), dy = g.x[1][i] - (g.x[1][j] + shift[1]),
               dz = g.x[2][i] - (g.x[2][j] + shift[2]);
  return {dx, dy, dz, dx * dx + dy * dy + dz * dz};
}

/// Where the targets of a gather loop are: the bounding box of their positions and the largest
/// support radius among them. Neighbour candidates farther from the box than `reach` (and, for
/// the force loop, than their own support) cannot interact with any target and are not packed.
struct TargetReach {
  std::array<double, 3> lo{INFINITY, INFINITY, INFINITY}, hi{-INFINITY, -INFINITY, -INFINITY};
  double reach = 0;
  bool neighbour_support = false;  ///< also keep j within its own support H_j of the box

  /// Takes in a target at x with support radius H.
  void add(const double* const x[3], std::size_t i, double H) {
    for (int d = 0; d < 3; ++d) lo[d] = std::min(lo[d], x[d][i]), hi[d] = std::max(hi[d], x[d][i]);
    reach = std::max(reach, H);
  }

  /// Squared distance of point x from the box.
  double distance2(double x, double y, double z) const {
    return box_distance2<ScalarOps<double>>(x, y, z, lo.data(), hi.data());
  }
};

/// The particles of `cell` (shift applied) that a TargetReach can touch, or all of them.
void select_candidates(const Gas& g, const space::Cell& cell, const std::array<double, 3>& shift,
                       double support_factor, const TargetReach* reach, std::vector<std::size_t>& index) {
  const std::size_t first = cell.first[0], n_cell = cell.count[0];
  index.clear();
  if (reach && n_cell) {
    // The farthest point of the cell's bounding box within reach of the targets: every particle
    // is (neighbour_support only adds candidates), no test per particle.
    double far2 = 0;
    for (int d = 0; d < 3; ++d) {
      const double e = std::max(
          std::max(reach->lo[d] - (cell.bbox_lo[d] + shift[d]), cell.bbox_hi[d] + shift[d] - reach->hi[d]),
          0.0);
      far2 += e * e;
    }
    if (far2 < reach->reach * reach->reach) reach = nullptr;
  }
  if (reach && simd::enabled()) {
    thread_local std::vector<std::uint64_t> passed;
    passed.resize(n_cell + simd::padding());
    const simd::SphCandidateQuery q{g.x[0],
                                    g.x[1],
                                    g.x[2],
                                    g.h,
                                    first,
                                    n_cell,
                                    {shift[0], shift[1], shift[2]},
                                    {reach->lo[0], reach->lo[1], reach->lo[2]},
                                    {reach->hi[0], reach->hi[1], reach->hi[2]},
                                    reach->reach,
                                    reach->neighbour_support ? support_factor : 0.0};
    const std::size_t n = simd::sph_candidates(q, passed.data());
    index.assign(passed.begin(), passed.begin() + n);
    return;
  }
  for (std::size_t j = first; j < first + n_cell; ++j) {
    if (reach &&
        !within_reach<ScalarOps<double>>(g.x[0][j] + shift[0], g.x[1][j] + shift[1], g.x[2][j] + shift[2],
                                         g.h[j], reach->lo.data(), reach->hi.data(), reach->reach,
                                         reach->neighbour_support ? support_factor : 0.0))
      continue;
    index.push_back(j);
  }
}

/// The packed arrays of the SIMD loops in T (double, or float for Scheduler:sph_precision
/// mixed) and their views (simd/kernels.h).
template <class T>
struct PackedArrays {
  AlignedVector<T> x, y, z, vx, vy, vz, m, h_inv, pressure_term, rho, p, c, viscosity, u, bin;
  AlignedVector<T> gravity_term;  ///< adaptive softening only (empty otherwise)
  std::vector<std::size_t> index;  ///< particle index of each packed entry
  std::size_t size = 0;

  simd::SphNeighboursT<T> view() const {
    return {x.data(),
            y.data(),
            z.data(),
            vx.data(),
            vy.data(),
            vz.data(),
            m.data(),
            h_inv.data(),
            pressure_term.data(),
            rho.data(),
            p.data(),
            c.data(),
            viscosity.data(),
            u.data(),
            bin.data(),
            size,
            gravity_term.empty() ? nullptr : gravity_term.data()};
  }
  /// The density loop reads positions, velocities and masses only.
  simd::SphNeighboursT<T> density_view() const {
    return {x.data(), y.data(), z.data(), vx.data(), vy.data(), vz.data(), m.data(), nullptr,
            nullptr,  nullptr,  nullptr,  nullptr,   nullptr,   nullptr,   nullptr,  size};
  }
};

/// One cell's particles packed for the SIMD loops (simd/kernels.h): contiguous, padded with
/// zeros to simd::padding(), the periodic shift applied; optionally only those a TargetReach
/// can touch (the pair loops are not sorted: this cuts the candidates of corner and edge
/// neighbours to the strip that matters). One per thread.
struct PackedCell : PackedArrays<double> {
  void pack(const Gas& g, const space::Cell& cell, const std::array<double, 3>& shift, bool force,
            double alpha, double support_factor = 0, const TargetReach* reach = nullptr) {
    select_candidates(g, cell, shift, support_factor, reach, index);
    const std::size_t n = index.size();
    const std::size_t n_pad = simd::padded(n);
    auto copy = [&](AlignedVector<double>& v, const double* from, double add) {
      v.resize(n_pad);
      for (std::size_t k = 0; k < n; ++k) v[k] = from[index[k]] + add;
      std::fill(v.begin() + n, v.end(), 0.0);
    };
    copy(x, g.x[0], shift[0]), copy(y, g.x[1], shift[1]), copy(z, g.x[2], shift[2]);
    copy(vx, g.v[0], 0), copy(vy, g.v[1], 0), copy(vz, g.v[2], 0), copy(m, g.m, 0);
    size = n;
    if (!force) return;
    for (auto* v : {&h_inv, &pressure_term, &rho, &p, &c, &viscosity, &u, &bin}) v->assign(n_pad, 0.0);
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t j = index[k];
      h_inv[k] = 1.0 / g.h[j];
      pressure_term[k] = g.f[j] * g.p[j] / (g.rho[j] * g.rho[j]);
      rho[k] = g.rho[j];
      p[k] = g.p[j];
      c[k] = g.c[j];
      viscosity[k] = (g.alpha ? g.alpha[j] : alpha) * g.balsara[j];
      u[k] = g.u_pred[j];
      bin[k] = g.bin[j];
    }
    gravity_term.clear();
    if (!g.zeta) return;
    gravity_term.assign(n_pad, 0.0);
    for (std::size_t k = 0; k < n; ++k) gravity_term[k] = g.gravity_term(index[k]);
  }
};

/// TargetReach of the active particles of cell c (support radius H = support_factor h).
TargetReach active_reach(const Gas& g, const space::Cell& c, timestep::IntegerTime ti, double support_factor,
                         bool neighbour_support) {
  TargetReach r;
  r.neighbour_support = neighbour_support;
  for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i)
    if (g.ti_end[i] == ti) r.add(g.x, i, support_factor * g.h[i]);
  return r;
}

thread_local PackedCell t_packed;

/// Whether cell c has a particle whose step ends at ti.
bool any_active(const Gas& g, const space::Cell& c, timestep::IntegerTime ti) {
  for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i)
    if (g.ti_end[i] == ti) return true;
  return false;
}

/// The scales that make one force task's values dimensionless for the float loop
/// (Scheduler:sph_precision mixed): length L (the targets' largest support), velocity V (the
/// largest sound speed or speed relative to the first target), mass M (the largest mass) and
/// density M / L^dim. The force formula is homogeneous in them, so the float loop returns
/// acceleration / (V^2 / L), du/dt / (V^3 / L) and v_signal / V: with every input of order one,
/// nothing over- or underflows in float whatever the units (cgs densities of 1e-24 g/cm^3 give
/// pressure terms of 1e36).
struct ForceScales {
  std::array<double, 3> origin{}, v_ref{};
  double L = 1, V = 1, M = 1, R = 1;
  double pressure_term = 1, pressure = 1, u = 1;  ///< V^2 / R, R V^2, V^2

  bool valid() const {
    for (double x : {L, V, M, R, pressure_term, pressure, u})
      if (!(x > 0 && std::isfinite(x))) return false;
    return true;
  }
};

/// One cell's force-loop candidates in float, made dimensionless by a ForceScales, packed
/// straight from the particles (no double copy first). One per thread.
struct PackedCellF : PackedArrays<float> {
  /// Raises v_max and m_max to the candidates' largest speed relative to k.v_ref, sound speed
  /// and mass.
  void extremes(const Gas& g, const ForceScales& k, double& v_max, double& m_max) const {
    for (std::size_t j : index) {
      const double dv[3] = {g.v[0][j] - k.v_ref[0], g.v[1][j] - k.v_ref[1], g.v[2][j] - k.v_ref[2]};
      v_max = std::max(v_max, std::max(g.c[j], std::sqrt(dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2])));
      m_max = std::max(m_max, g.m[j]);
    }
  }
  /// The density loop's values only (positions, velocities, masses).
  void pack_density(const Gas& g, const std::array<double, 3>& shift, const ForceScales& k) {
    const std::size_t n = index.size(), n_pad = simd::padded(n);
    for (auto* v : {&x, &y, &z, &vx, &vy, &vz, &m}) v->resize(n_pad);
    const double L_inv = 1 / k.L, V_inv = 1 / k.V, M_inv = 1 / k.M;
    const double o[3] = {k.origin[0] - shift[0], k.origin[1] - shift[1], k.origin[2] - shift[2]};
    for (std::size_t q = 0; q < n; ++q) {
      const std::size_t j = index[q];
      x[q] = float((g.x[0][j] - o[0]) * L_inv);
      y[q] = float((g.x[1][j] - o[1]) * L_inv);
      z[q] = float((g.x[2][j] - o[2]) * L_inv);
      vx[q] = float((g.v[0][j] - k.v_ref[0]) * V_inv);
      vy[q] = float((g.v[1][j] - k.v_ref[1]) * V_inv);
      vz[q] = float((g.v[2][j] - k.v_ref[2]) * V_inv);
      m[q] = float(g.m[j] * M_inv);
    }
    // Padding lanes: zero mass (and, in pack(), 1/h), far outside every support (1e15: r^2
    // stays finite in float).
    for (auto* v : {&vx, &vy, &vz, &m}) std::fill(v->begin() + n, v->end(), 0.0f);
    for (auto* v : {&x, &y, &z}) std::fill(v->begin() + n, v->end(), 1e15f);
    size = n;
  }
  /// The force loop's values: those of the density loop, then the rest.
  void pack(const Gas& g, const std::array<double, 3>& shift, double alpha, const ForceScales& k) {
    pack_density(g, shift, k);
    const std::size_t n = index.size(), n_pad = simd::padded(n);
    const double R_inv = 1 / k.R, V_inv = 1 / k.V;
    const double pt_inv = 1 / k.pressure_term, p_inv = 1 / k.pressure, u_inv = 1 / k.u;
    for (auto* v : {&h_inv, &pressure_term, &rho, &p, &c, &viscosity, &u, &bin}) v->assign(n_pad, 0.0f);
    for (std::size_t q = 0; q < n; ++q) {
      const std::size_t j = index[q];
      h_inv[q] = float(k.L / g.h[j]);
      pressure_term[q] = float(g.f[j] * g.p[j] / (g.rho[j] * g.rho[j]) * pt_inv);
      rho[q] = float(g.rho[j] * R_inv);
      p[q] = float(g.p[j] * p_inv);
      c[q] = float(g.c[j] * V_inv);
      viscosity[q] = float((g.alpha ? g.alpha[j] : alpha) * g.balsara[j]);
      u[q] = float(g.u_pred[j] * u_inv);
      bin[q] = float(g.bin[j]);
    }
    gravity_term.clear();
    if (!g.zeta) return;
    gravity_term.assign(n_pad, 0.0f);
    for (std::size_t q = 0; q < n; ++q) gravity_term[q] = float(g.gravity_term(index[q]) * pt_inv);
  }
};

thread_local PackedCellF t_packed_float;

/// Completes the scales of a float task whose origin and L are set: v_ref the first target's
/// velocity; V the largest speed relative to it (and, with `sound_speed`, the largest sound
/// speed) and M the largest mass among the targets and the packed candidates; the rest derived.
void finish_scales(const Gas& g, const std::vector<std::size_t>& targets, const PackedCellF& candidates,
                   bool sound_speed, int dim, ForceScales& k) {
  if (!targets.empty()) k.v_ref = {g.v[0][targets[0]], g.v[1][targets[0]], g.v[2][targets[0]]};
  double v2_max = 0, m_max = 0;  // squares: no square root per particle
  auto take = [&](std::size_t j) {
    const double dv[3] = {g.v[0][j] - k.v_ref[0], g.v[1][j] - k.v_ref[1], g.v[2][j] - k.v_ref[2]};
    v2_max = std::max(v2_max, dv[0] * dv[0] + dv[1] * dv[1] + dv[2] * dv[2]);
    if (sound_speed) v2_max = std::max(v2_max, g.c[j] * g.c[j]);
    m_max = std::max(m_max, g.m[j]);
  };
  for (std::size_t i : targets) take(i);
  for (std::size_t j : candidates.index) take(j);
  const double v_max = std::sqrt(v2_max);
  k.V = v_max > 0 ? v_max : 1;
  k.M = m_max > 0 ? m_max : 1;
  k.R = k.M / std::pow(k.L, dim);
  k.pressure_term = k.V * k.V / k.R, k.pressure = k.R * k.V * k.V, k.u = k.V * k.V;
}

thread_local std::vector<std::size_t> t_targets;

/// The active particles of cell c, into t_targets.
const std::vector<std::size_t>& active_targets(const Gas& g, const space::Cell& c, timestep::IntegerTime ti) {
  t_targets.clear();
  for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i)
    if (g.ti_end[i] == ti) t_targets.push_back(i);
  return t_targets;
}

/// Density sums of target i over the float-packed candidates, scaled back and added to out
/// (rho, drho/dh, the div v and curl v sums: M/L^dim, M/L^(dim+1), M V/L^(dim+1)).
void add_float_density(const Gas& g, std::size_t i, double h, std::ptrdiff_t self, const ForceScales& k,
                       const PackedCellF& pf, Kernel kernel, int dim, double out[6]) {
  const double L_inv = 1 / k.L, V_inv = 1 / k.V;
  double sums[6] = {0, 0, 0, 0, 0, 0};
  simd::sph_density(kernel, dim,
                    {(g.x[0][i] - k.origin[0]) * L_inv, (g.x[1][i] - k.origin[1]) * L_inv,
                     (g.x[2][i] - k.origin[2]) * L_inv, (g.v[0][i] - k.v_ref[0]) * V_inv,
                     (g.v[1][i] - k.v_ref[1]) * V_inv, (g.v[2][i] - k.v_ref[2]) * V_inv, k.L / h, self},
                    pf.density_view(), sums);
  const double rho_scale = k.R, dh_scale = k.R * L_inv, v_scale = k.R * k.V * L_inv;
  out[0] += sums[0] * rho_scale;
  out[1] += sums[1] * dh_scale;
  for (int q = 2; q < 6; ++q) out[q] += sums[q] * v_scale;
}

/// Density loop on the SIMD back end, gather form: the active particles of `a` over the
/// neighbours in `b` (shift applied to b), i side only.
void density_gather_simd(Gas& g, const space::Cell& a, const space::Cell& b,
                         const std::array<double, 3>& shift, timestep::IntegerTime ti, bool self,
                         Kernel kernel, int dim, bool mixed) {
  if (!any_active(g, a, ti)) return;
  if (mixed) {
    const TargetReach reach = active_reach(g, a, ti, kernel_info(kernel, dim).support_factor, false);
    PackedCellF& pf = t_packed_float;
    select_candidates(g, b, shift, 0, self ? nullptr : &reach, pf.index);
    ForceScales k;
    k.origin = reach.lo;
    k.L = reach.reach;
    const auto& targets = active_targets(g, a, ti);
    finish_scales(g, targets, pf, false, dim, k);
    if (k.valid()) {
      pf.pack_density(g, shift, k);
      for (std::size_t i : targets) {
        double out[6] = {g.rho[i], g.rho_dh[i], g.div_v[i], g.curl[0][i], g.curl[1][i], g.curl[2][i]};
        add_float_density(g, i, g.h[i], self ? static_cast<std::ptrdiff_t>(i - b.first[0]) : -1, k, pf,
                          kernel, dim, out);
        g.rho[i] = out[0], g.rho_dh[i] = out[1], g.div_v[i] = out[2];
        for (int d = 0; d < 3; ++d) g.curl[d][i] = out[3 + d];
      }
      return;
    }
  }
  PackedCell& pc = t_packed;
  if (self) {
    pc.pack(g, b, shift, false, 0);
  } else {
    const TargetReach reach = active_reach(g, a, ti, kernel_info(kernel, dim).support_factor, false);
    pc.pack(g, b, shift, false, 0, 0, &reach);
  }
  const simd::SphNeighbours nb = pc.view();
  for (std::size_t i = a.first[0]; i < a.first[0] + a.count[0]; ++i) {
    if (g.ti_end[i] != ti) continue;
    const std::ptrdiff_t me = self ? static_cast<std::ptrdiff_t>(i - b.first[0]) : -1;
    double out[6] = {g.rho[i], g.rho_dh[i], g.div_v[i], g.curl[0][i], g.curl[1][i], g.curl[2][i]};
    simd::sph_density(kernel, dim,
                      {g.x[0][i], g.x[1][i], g.x[2][i], g.v[0][i], g.v[1][i], g.v[2][i], 1.0 / g.h[i], me},
                      nb, out);
    g.rho[i] = out[0], g.rho_dh[i] = out[1], g.div_v[i] = out[2];
    for (int d = 0; d < 3; ++d) g.curl[d][i] = out[3 + d];
  }
}

/// Force loop on the SIMD back end, gather form (i side only, pairs within max(H_i, H_j)).
void force_gather_simd(Gas& g, const space::Cell& a, const space::Cell& b, const std::array<double, 3>& shift,
                       timestep::IntegerTime ti, bool self, const SphSettings& set) {
  if (!any_active(g, a, ti)) return;
  if (set.mixed_precision) {
    const double H = kernel_info(set.kernel, set.dimension).support_factor;
    const TargetReach reach = active_reach(g, a, ti, H, true);
    PackedCellF& pf = t_packed_float;
    select_candidates(g, b, shift, H, self ? nullptr : &reach, pf.index);
    ForceScales k;
    k.origin = reach.lo;
    k.L = reach.reach;
    finish_scales(g, active_targets(g, a, ti), pf, true, set.dimension, k);
    if (k.valid()) {
      pf.pack(g, shift, set.alpha, k);
      const simd::SphNeighboursT<float> nb = pf.view();
      const double L_inv = 1 / k.L, V_inv = 1 / k.V;
      const double acc_scale = k.V * k.V / k.L, du_scale = acc_scale * k.V;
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
                               self ? static_cast<std::ptrdiff_t>(i - b.first[0]) : -1,
                               g.zeta ? g.gravity_term(i) / k.pressure_term : 0.0};
        simd::SphForceResult r{0, 0, 0, 0, g.v_sig[i] * V_inv, double(g.min_bin[i])};
        simd::sph_force(set.kernel, set.dimension, set.conduction, set.beta, set.conduction_alpha, t, nb, r);
        g.a[0][i] += r.ax * acc_scale, g.a[1][i] += r.ay * acc_scale, g.a[2][i] += r.az * acc_scale;
        g.u_dt[i] += r.du_dt * du_scale;
        g.v_sig[i] = std::max(g.v_sig[i], r.v_signal * k.V);
        g.min_bin[i] = static_cast<std::int8_t>(r.min_bin);
      }
      return;
    }
    // Scales not representable (a zero or non-finite value): the double loop below.
  }

  PackedCell& pc = t_packed;
  const double H = kernel_info(set.kernel, set.dimension).support_factor;
  if (self) {
    pc.pack(g, b, shift, true, set.alpha);
  } else {
    const TargetReach reach = active_reach(g, a, ti, H, true);
    pc.pack(g, b, shift, true, set.alpha, H, &reach);
  }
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
                           g.zeta ? g.gravity_term(i) : 0.0};
    simd::SphForceResult r{0, 0, 0, 0, g.v_sig[i], double(g.min_bin[i])};
    simd::sph_force(set.kernel, set.dimension, set.conduction, set.beta, set.conduction_alpha, t, nb, r);
    g.a[0][i] += r.ax, g.a[1][i] += r.ay, g.a[2][i] += r.az;
    g.u_dt[i] += r.du_dt;
    g.v_sig[i] = r.v_signal;
    g.min_bin[i] = static_cast<std::int8_t>(r.min_bin);
  }
}

}  // namespace

SphSettings SphSettings::from(const scene::Scene& s) {
  const auto& p = s.params;
  SphSettings o;
  o.kernel = kernel_from_name(p.get_string("SPH", "kernel"));
  o.dimension = s.dimension;
  o.eta = p.get_real("SPH", "resolution_eta");
  o.h_tolerance = p.get_real("SPH", "h_tolerance");
  o.h_newton_accept = p.get_real("SPH", "h_newton_accept");
  double box_min = 1e300;
  for (int d = 0; d < s.dimension; ++d) box_min = std::min(box_min, s.box_size[d]);
  // Default h_max: the support stays below a third of the smallest periodic box side (the
  // neighbour search covers adjacent top-level cells only; 0.3 leaves a margin for drifts);
  // for open boxes the same fraction of the initial domain.
  const auto info = kernel_info(o.kernel, s.dimension);
  o.h_max = p.get_real_opt("SPH", "h_max").value_or(0.3 * box_min / info.support_factor);
  o.h_min = p.get_real("SPH", "h_min_ratio") * p.get_real("Gravity", "softening_length");
  o.max_iterations = static_cast<int>(p.get_int("SPH", "max_ghost_iterations"));
  o.cfl = p.get_real("SPH", "CFL_condition");
  o.alpha = p.get_real("SPH", "viscosity_alpha");
  o.alpha_min = p.get_real("SPH", "viscosity_alpha_min");
  o.alpha_max = p.get_real("SPH", "viscosity_alpha_max");
  o.beta = p.get_real("SPH", "viscosity_beta");
  o.viscosity_length = p.get_real("SPH", "viscosity_length");
  o.time_dependent_viscosity = s.modules.time_dependent_viscosity;
  o.balsara = p.get_bool("SPH", "balsara_switch");
  o.conduction = s.modules.conduction;
  o.conduction_alpha = p.get_real("SPH", "conduction_alpha");
  o.u_min = p.get_real("SPH", "minimal_internal_energy");
  o.limiter = p.get_bool("SPH", "timestep_limiter") && !s.time.global_timestep;
  o.eos = EquationOfState::from_parameters(p);
  o.mixed_precision = p.get_string("Scheduler", "sph_precision") == "mixed";
  o.adaptive_softening = s.modules.adaptive_softening;
  if (o.adaptive_softening) o.softening = gravity::softening_from_name(p.get_string("Gravity", "softening"));
  o.G = s.constants.G;
  return o;
}

Sph::Sph(const scene::Scene& scene, particles::Particles& particles, const timestep::TimeLine& timeline)
    : settings_(SphSettings::from(scene)),
      info_(kernel_info(settings_.kernel, scene.dimension)),
      particles_(particles),
      timeline_(timeline) {
  auto& gas = particles_.gas();
  double* h = gas.data<double>(Field::smoothing_length);
  for (std::size_t i = 0; i < gas.size(); ++i) h[i] = std::clamp(h[i], settings_.h_min, settings_.h_max);
  if (gas.has(Field::viscosity_alpha)) {
    double* a = gas.data<double>(Field::viscosity_alpha);
    for (std::size_t i = 0; i < gas.size(); ++i)
      if (a[i] == 0) a[i] = settings_.alpha;
  }
}

std::vector<std::string> Sph::task_type_names() const {
  std::vector<std::string> n = {"sph_density_init", "sph_density_self", "sph_density_pair",
                                "sph_ghost",        "sph_force_self",   "sph_force_pair"};
  if (settings_.limiter) {
    n.push_back("sph_limiter_self");
    n.push_back("sph_limiter_pair");
  }
  return n;
}

void Sph::register_task_types(engine::TaskRegistry& r) {
  auto cell = [this](const engine::Task& t) -> const space::Cell& { return space_->cells()[t.ci]; };
  t_init_ = r.register_type("sph_density_init",
                            [this, cell](const engine::Task& t, int) { density_init(cell(t)); });
  t_dself_ = r.register_type("sph_density_self",
                             [this, cell](const engine::Task& t, int) { density_self(cell(t)); });
  t_dpair_ = r.register_type("sph_density_pair",
                             [this](const engine::Task& t, int) { density_pair(density_pairs_[t.payload]); });
  t_ghost_ = r.register_type("sph_ghost", [this](const engine::Task& t, int) { ghost(t.ci); });
  t_fself_ =
      r.register_type("sph_force_self", [this, cell](const engine::Task& t, int) { force_self(cell(t)); });
  t_fpair_ = r.register_type("sph_force_pair",
                             [this](const engine::Task& t, int) { force_pair(force_pairs_[t.payload]); });
  if (settings_.limiter) {
    t_lself_ = r.register_type("sph_limiter_self",
                               [this, cell](const engine::Task& t, int) { limiter_self(cell(t)); });
    t_lpair_ = r.register_type("sph_limiter_pair",
                               [this](const engine::Task& t, int) { limiter_pair(limiter_pairs_[t.payload]); });
  }
}

// ---------------------------------------------------------------------------------------
// Density loop and ghost
// ---------------------------------------------------------------------------------------

void Sph::density_init(const space::Cell& c) {
  Gas g(particles_.gas());
  auto& gas = particles_.gas();
  for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i) {
    if (g.ti_end[i] != ti_) continue;
    if (g.ti_begin[i] == g.ti_end[i])  // never kicked (the first step): v is v(t)
      for (int d = 0; d < 3; ++d) g.v[d][i] = gas.data<double>(Field::velocities, d)[i];
    g.rho[i] = g.rho_dh[i] = g.div_v[i] = 0;
    for (int d = 0; d < 3; ++d) g.curl[d][i] = 0;
  }
}

namespace {

/// Adds the density sums of neighbour j to particle i (i-side gather).
template <class K>
inline void add_density(Gas& g, std::size_t i, std::size_t j, const std::array<double, 3>& shift,
                        double h_inv) {
  DensitySums<Ops> s{g.rho[i], g.rho_dh[i], g.div_v[i], g.curl[0][i], g.curl[1][i], g.curl[2][i]};
  const auto [dx, dy, dz, r2] = separation(g, i, j, shift);
  density_pair<K, Ops>(dx, dy, dz, g.v[0][i] - g.v[0][j], g.v[1][i] - g.v[1][j], g.v[2][i] - g.v[2][j], r2,
                       g.m[j], h_inv, true, s);
  g.rho[i] = s.rho;
  g.rho_dh[i] = s.rho_dh;
  g.div_v[i] = s.div_v;
  g.curl[0][i] = s.curl_x;
  g.curl[1][i] = s.curl_y;
  g.curl[2][i] = s.curl_z;
}

/// `a_targets`, `b_targets`: whether the cell's active particles get their sums here (not for
/// a proxy's, which its owner computes).
template <class K>
void density_cells(Gas& g, const space::Cell& a, const space::Cell& b, const std::array<double, 3>& shift,
                   timestep::IntegerTime ti, bool self, bool a_targets = true, bool b_targets = true) {
  const double H = K::support_factor;
  for (std::size_t i = a.first[0]; i < a.first[0] + a.count[0]; ++i) {
    const bool ai = a_targets && g.ti_end[i] == ti;
    const double hi_inv = 1.0 / g.h[i], Hi2 = H * H * g.h[i] * g.h[i];
    for (std::size_t j = self ? i + 1 : b.first[0]; j < b.first[0] + b.count[0]; ++j) {
      const bool aj = b_targets && g.ti_end[j] == ti;
      if (!ai && !aj) continue;
      const auto [dx, dy, dz, r2] = separation(g, i, j, shift);
      if (ai && r2 < Hi2) add_density<K>(g, i, j, shift, hi_inv);
      if (aj && r2 < H * H * g.h[j] * g.h[j])
        add_density<K>(g, j, i, {-shift[0], -shift[1], -shift[2]}, 1.0 / g.h[j]);
    }
  }
}

}  // namespace

void Sph::density_self(const space::Cell& c) {
  Gas g(particles_.gas());
  if (simd::enabled())
    return density_gather_simd(g, c, c, {0, 0, 0}, ti_, true, settings_.kernel, settings_.dimension,
                               settings_.mixed_precision);
  dispatch_kernel(settings_.kernel, settings_.dimension, [&](auto k) {
    density_cells<decltype(k)>(g, c, c, {0, 0, 0}, ti_, true);
  });
}

void Sph::density_pair(const space::CellPair& p) {
  Gas g(particles_.gas());
  const auto& cells = space_->cells();
  const bool i_local = space_->is_local(p.ci), j_local = space_->is_local(p.cj);
  if (simd::enabled()) {
    const std::array<double, 3> back = {-p.shift[0], -p.shift[1], -p.shift[2]};
    if (i_local)
      density_gather_simd(g, cells[p.ci], cells[p.cj], p.shift, ti_, false, settings_.kernel,
                          settings_.dimension, settings_.mixed_precision);
    if (j_local)
      density_gather_simd(g, cells[p.cj], cells[p.ci], back, ti_, false, settings_.kernel, settings_.dimension,
                          settings_.mixed_precision);
    return;
  }
  dispatch_kernel(settings_.kernel, settings_.dimension, [&](auto k) {
    density_cells<decltype(k)>(g, cells[p.ci], cells[p.cj], p.shift, ti_, false, i_local, j_local);
  });
}

void Sph::density_of(std::size_t i, double h, space::CellIndex leaf, double* out) const {
  // out: rho, rho_dh, div_v, curl x/y/z, all without the self-contribution.
  Gas g(particles_.gas());
  const auto& cells = space_->cells();
  dispatch_kernel(settings_.kernel, settings_.dimension, [&](auto k) {
    using K = decltype(k);
    DensitySums<Ops> s = DensitySums<Ops>::zero();
    const double h_inv = 1.0 / h, H2 = K::support_factor * K::support_factor * h * h;
    auto scan = [&](const space::Cell& c, const std::array<double, 3>& shift) {
      for (std::size_t j = c.first[0]; j < c.first[0] + c.count[0]; ++j) {
        if (j == i && shift[0] == 0 && shift[1] == 0 && shift[2] == 0) continue;
        const auto [dx, dy, dz, r2] = separation(g, i, j, shift);
        if (r2 >= H2) continue;
        hydro::density_pair<K, Ops>(dx, dy, dz, g.v[0][i] - g.v[0][j], g.v[1][i] - g.v[1][j],
                                    g.v[2][i] - g.v[2][j], r2, g.m[j], h_inv, true, s);
      }
    };
    scan(cells[leaf], {0, 0, 0});
    for (const auto& n : neighbours_[leaf]) scan(cells[n.cell], n.shift);
    out[0] = s.rho;
    out[1] = s.rho_dh;
    out[2] = s.div_v;
    out[3] = s.curl_x;
    out[4] = s.curl_y;
    out[5] = s.curl_z;
  });
}

void Sph::softening_corrections(std::span<const std::size_t> targets, space::CellIndex leaf) {
  // What the force loop adds to P f / rho^2: (G/2) zeta f (Price & Monaghan 2007, eq. 27).
  Gas g(particles_.gas());
  if (!simd::enabled()) {
    for (std::size_t i : targets) g.zeta[i] = 0.5 * settings_.G * softening_correction(i, leaf) * g.f[i];
    return;
  }
  // SIMD: each neighbour cell packed once for all targets, the candidates within their supports.
  const auto& cells = space_->cells();
  thread_local std::vector<double> sums;
  sums.assign(targets.size(), 0.0);
  TargetReach reach;
  for (std::size_t i : targets) reach.add(g.x, i, info_.support_factor * g.h[i]);
  PackedCell& pc = t_packed;
  auto scan = [&](space::CellIndex cell, const std::array<double, 3>& shift) {
    const space::Cell& c = cells[cell];
    const bool own = cell == leaf && shift[0] == 0 && shift[1] == 0 && shift[2] == 0;
    if (own)
      pc.pack(g, c, shift, false, 0);
    else
      pc.pack(g, c, shift, false, 0, 0, &reach);
    const simd::SphNeighbours nb = pc.view();
    for (std::size_t q = 0; q < targets.size(); ++q) {
      const std::size_t i = targets[q];
      sums[q] += simd::softening_dh_sum(
          settings_.softening,
          {g.x[0][i], g.x[1][i], g.x[2][i], info_.support_factor * g.h[i],
           own ? static_cast<std::ptrdiff_t>(i - c.first[0]) : -1},
          nb);
    }
  };
  scan(leaf, {0, 0, 0});
  for (const auto& n : neighbours_[leaf]) scan(n.cell, n.shift);
  for (std::size_t q = 0; q < targets.size(); ++q) {
    const std::size_t i = targets[q];
    g.zeta[i] = 0.5 * settings_.G * sums[q] / (settings_.dimension * g.rho[i]) * g.f[i];
  }
}

double Sph::softening_correction(std::size_t i, space::CellIndex leaf) const {
  // zeta_i = (dH_i/drho_i) sum_j m_j dphi(r_ij, H_i)/dH_i over the gas neighbours j != i within
  // the support H_i (the softening length of a gas particle): with H proportional to
  // rho^(-1/d), 1/(d rho_i) sum_j m_j (phi + r^2 f)(r_ij, H_i) (gravity::softening_dh_term).
  // The self pair is not summed: the potential energy leaves it out (gravity/p2p.h).
  Gas g(particles_.gas());
  const auto& cells = space_->cells();
  const double H = info_.support_factor * g.h[i], H_inv = 1 / H, H2 = H * H;
  double sum = 0;
  gravity::with_softening(settings_.softening, [&](auto k) {
    using K = decltype(k);
    if constexpr (K::kCompact) {
      auto scan = [&](const space::Cell& c, const std::array<double, 3>& shift) {
        const bool own = shift[0] == 0 && shift[1] == 0 && shift[2] == 0;
        for (std::size_t j = c.first[0]; j < c.first[0] + c.count[0]; ++j) {
          if (j == i && own) continue;
          const auto [dx, dy, dz, r2] = separation(g, i, j, shift);
          if (r2 < H2) sum += g.m[j] * gravity::softening_dh_term<Ops>(k, r2, H, H_inv);
        }
      };
      scan(cells[leaf], {0, 0, 0});
      for (const auto& n : neighbours_[leaf]) scan(cells[n.cell], n.shift);
    }
  });
  return sum / (settings_.dimension * g.rho[i]);
}

double Sph::predicted_u(std::size_t i, timestep::IntegerTime ti) const {
  const auto& gas = particles_.gas();
  const auto b = gas.data<std::int64_t>(Field::ti_begin)[i], e = gas.data<std::int64_t>(Field::ti_end)[i];
  const double since_mid = (double(ti - b) - 0.5 * double(e - b)) * timeline_.time_base();
  const double u = gas.data<double>(Field::internal_energy)[i] +
                   gas.data<double>(Field::internal_energy_rate)[i] * since_mid;
  return std::max(u, settings_.u_min);
}

void Sph::ghost(space::CellIndex leaf) {
  // Smoothing length from rho(h) = m (eta / h)^d by safeguarded Newton-Raphson (Price 2012,
  // section 4.2): F(h) = rho(h) - m (eta/h)^d, F'(h) = drho/dh + d m eta^d / h^(d+1). F < 0 for
  // h too small (too few neighbours), > 0 for h too large; a bracket [lo, hi] keeps the
  // iteration safe where Newton would leave it.
  Gas g(particles_.gas());
  const auto& c = space_->cells()[leaf];
  const int dim = settings_.dimension;
  const double eta_d = std::pow(settings_.eta, dim);
  const double self_w = info_.self_factor;  // W(0,h) h^d
  // All active particles of the leaf iterate together: each round, the ones not yet converged
  // get their sums at the new h in one pass over the neighbour cells (SIMD: each cell packed once).
  struct Iterate {
    std::size_t i;
    double h, lo, hi;
    double sums[6];
  };
  thread_local std::vector<Iterate> pending, next;
  thread_local std::vector<std::size_t> settled;  // adaptive softening: zeta once h is final
  pending.clear();
  settled.clear();
  for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i)
    if (g.ti_end[i] == ti_)
      pending.push_back({i,
                         g.h[i],
                         0,
                         std::numeric_limits<double>::infinity(),
                         {g.rho[i], g.rho_dh[i], g.div_v[i], g.curl[0][i], g.curl[1][i], g.curl[2][i]}});
  for (int it = 0; it <= settings_.max_iterations && !pending.empty(); ++it) {
    next.clear();
    for (Iterate& p : pending) {
      const std::size_t i = p.i;
      const double h = p.h;
      const double hd = std::pow(h, dim);
      const double rho = p.sums[0] + g.m[i] * self_w / hd;
      const double rho_dh = p.sums[1] - dim * g.m[i] * self_w / (hd * h);  // dW/dh(0) = -d W(0,h)/h
      const double target = g.m[i] * eta_d / hd;
      const double F = rho - target;
      const double dF = rho_dh + dim * target / h;
      if (F < 0) p.lo = std::max(p.lo, h);
      if (F > 0) p.hi = std::min(p.hi, h);
      double h_new = dF > 0 ? h - F / dF : h * (F < 0 ? 1.26 : 0.79);
      if (!(h_new > p.lo && h_new < p.hi))
        h_new = std::isfinite(p.hi) ? (p.lo > 0 ? std::sqrt(p.lo * p.hi) : 0.5 * p.hi) : 2 * h;
      h_new = std::clamp(h_new, 0.5 * h, 2.0 * h);
      // The particle's h is final: its density and derivatives, div v and curl from p.sums.
      auto accept = [&](double h_final, double rho_final, double rho_dh_final) {
        g.h[i] = h_final;
        g.rho[i] = rho_final;
        g.rho_dh[i] = rho_dh_final;
        g.div_v[i] = p.sums[2];
        for (int d = 0; d < 3; ++d) g.curl[d][i] = p.sums[3 + d];
        finish_density(i);
        if (g.zeta) settled.push_back(i);
      };
      const bool at_max = h >= settings_.h_max && F < 0, at_min = h <= settings_.h_min && F > 0;
      if (std::fabs(h_new - h) <= settings_.h_tolerance * h || at_max || at_min) {
        accept(h, rho, rho_dh);
        continue;
      }
      const double dh = h_new - h;
      if (settings_.h_newton_accept > 0 && dF > 0 && std::fabs(dh) <= settings_.h_newton_accept * h &&
          h_new >= settings_.h_min && h_new <= settings_.h_max) {
        // A Newton step this small is taken without another pass over the neighbours: the
        // neighbour sum of rho moved to h_new to first order (its error, (1/2) rho'' dh^2 ~
        // d (d + 1) / 2 (dh/h)^2 rho, is below the residual d (dh/h) rho a pass at h would have
        // left at h_tolerance), the self terms exact; rho_dh, div v and curl stay at h.
        const double hd_new = std::pow(h_new, dim);
        accept(h_new, p.sums[0] + p.sums[1] * dh + g.m[i] * self_w / hd_new,
               p.sums[1] - dim * g.m[i] * self_w / (hd_new * h_new));
        continue;
      }
      p.h = std::clamp(h_new, settings_.h_min, settings_.h_max);
      if (info_.support_factor * p.h > search_radius_[leaf]) {
        // The neighbour cells of this leaf no longer cover the support: the whole density loop
        // runs again with pairs built for the larger smoothing lengths (pre_force_needs_rerun);
        // nothing is derived from this incomplete density.
        g.h[i] = p.h;
        rerun_ = true;
        continue;
      }
      next.push_back(p);
    }
    std::swap(pending, next);
    if (!pending.empty() && it < settings_.max_iterations) densities_at(pending, leaf);
  }
  if (!pending.empty()) {
    const Iterate& p = pending.front();
    std::ostringstream os;
    os << "smoothing length of gas particle ID " << g.id[p.i] << " did not converge in "
       << settings_.max_iterations << " iterations (h=" << p.h << ", bracket [" << p.lo << ", " << p.hi
       << "]); raise SPH:max_ghost_iterations or SPH:h_tolerance";
    throw NumericalError(os.str());
  }
  if (!settled.empty()) softening_corrections(settled, leaf);
}

template <class Iterates>
void Sph::densities_at(Iterates& pending, space::CellIndex leaf) const {
  if (!simd::enabled()) {
    for (auto& p : pending) density_of(p.i, p.h, leaf, p.sums);
    return;
  }
  Gas g(particles_.gas());
  const auto& cells = space_->cells();
  for (auto& p : pending)
    for (double& v : p.sums) v = 0;
  PackedCell& pc = t_packed;
  TargetReach reach;
  for (const auto& p : pending) reach.add(g.x, p.i, info_.support_factor * p.h);
  if (settings_.mixed_precision) {
    // Float loops on values made dimensionless per scanned cell (see add_float_density).
    std::vector<std::size_t>& targets = t_targets;
    targets.clear();
    for (const auto& p : pending) targets.push_back(p.i);
    PackedCellF& pf = t_packed_float;
    bool all_valid = true;
    auto scan_float = [&](space::CellIndex cell, const std::array<double, 3>& shift) {
      const space::Cell& c = cells[cell];
      const bool own = cell == leaf && shift[0] == 0 && shift[1] == 0 && shift[2] == 0;
      select_candidates(g, c, shift, 0, own ? nullptr : &reach, pf.index);
      ForceScales k;
      k.origin = reach.lo;
      k.L = reach.reach;
      finish_scales(g, targets, pf, false, settings_.dimension, k);
      if (!k.valid()) return all_valid = false;
      pf.pack_density(g, shift, k);
      for (auto& p : pending)
        add_float_density(g, p.i, p.h, own ? static_cast<std::ptrdiff_t>(p.i - c.first[0]) : -1, k, pf,
                          settings_.kernel, settings_.dimension, p.sums);
      return true;
    };
    if (scan_float(leaf, {0, 0, 0}))
      for (const auto& n : neighbours_[leaf])
        if (!scan_float(n.cell, n.shift)) break;
    if (all_valid) return;
    for (auto& p : pending)  // scales not representable: the double loops below, from zero
      for (double& v : p.sums) v = 0;
  }
  auto scan = [&](space::CellIndex cell, const std::array<double, 3>& shift) {
    const space::Cell& c = cells[cell];
    const bool own = cell == leaf && shift[0] == 0 && shift[1] == 0 && shift[2] == 0;
    if (own)
      pc.pack(g, c, shift, false, 0);
    else
      pc.pack(g, c, shift, false, 0, 0, &reach);
    const simd::SphNeighbours nb = pc.view();
    for (auto& p : pending) {
      const std::size_t i = p.i;
      const std::ptrdiff_t me = own ? static_cast<std::ptrdiff_t>(i - c.first[0]) : -1;
      simd::sph_density(settings_.kernel, settings_.dimension,
                        {g.x[0][i], g.x[1][i], g.x[2][i], g.v[0][i], g.v[1][i], g.v[2][i], 1.0 / p.h, me}, nb,
                        p.sums);
    }
  };
  scan(leaf, {0, 0, 0});
  for (const auto& n : neighbours_[leaf]) scan(n.cell, n.shift);
}

void Sph::finish_density(std::size_t i) {
  Gas g(particles_.gas());
  const int dim = settings_.dimension;
  const double rho = g.rho[i];
  // Omega = 1 + h/(d rho) drho/dh (Springel & Hernquist 2002, eq. 8); f = 1/Omega. Omega is
  // kept away from zero for particles at h_min/h_max, where the iteration was cut.
  const double omega = 1 + g.h[i] / (dim * rho) * g.rho_dh[i];
  g.f[i] = 1.0 / std::max(omega, 0.2);
  const double rho_inv = 1.0 / rho;
  g.div_v[i] = -g.div_v[i] * rho_inv;
  for (int d = 0; d < 3; ++d) g.curl[d][i] = -g.curl[d][i] * rho_inv;
  g.u_pred[i] = predicted_u(i, ti_);
  g.p[i] = settings_.eos.pressure(rho, g.u_pred[i]);
  g.c[i] = settings_.eos.sound_speed(rho, g.u_pred[i]);
  const double curl =
      std::sqrt(g.curl[0][i] * g.curl[0][i] + g.curl[1][i] * g.curl[1][i] + g.curl[2][i] * g.curl[2][i]);
  const double div = std::fabs(g.div_v[i]);
  // Balsara (1995) switch against viscosity in shear flows.
  g.balsara[i] = settings_.balsara ? div / (div + curl + 1e-4 * g.c[i] / g.h[i] + 1e-300) : 1.0;
}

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
    // Morris & Monaghan (1997): d alpha/dt = -(alpha - alpha_min)/tau + S, tau = h / (l c),
    // S = max(-div v, 0) (alpha_max - alpha); integrated implicitly over the step that ends.
    const double dt = double(ti_end[i] - ti_begin[i]) * timeline_.time_base();
    const double tau = h[i] / (settings_.viscosity_length * std::max(c[i], 1e-300));
    const double source = std::max(-div_v[i], 0.0) * settings_.alpha_max;
    const double src_rate = std::max(-div_v[i], 0.0);
    // alpha' = -(alpha - amin)/tau + source - src_rate alpha
    const double a_new =
        (alpha[i] + dt * (settings_.alpha_min / tau + source)) / (1 + dt * (1 / tau + src_rate));
    alpha[i] = std::clamp(a_new, settings_.alpha_min, settings_.alpha_max);
  }

  store.data<double>(Field::internal_energy_rate)[i] = 0;
  store.data<double>(Field::signal_velocity)[i] = store.data<double>(Field::sound_speed)[i];
  store.data<std::int8_t>(Field::min_neighbour_bin)[i] = timestep::kMaxTimeBins;
}

namespace {

/// `a_targets`, `b_targets`: as density_cells'.
template <class K, bool Conduction>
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
      const auto t = force_pair<K, Conduction, Ops>(dx, dy, dz, g.v[0][i] - g.v[0][j], g.v[1][i] - g.v[1][j],
                                                    g.v[2][i] - g.v[2][j], r2, pi, particle(j), set.beta,
                                                    set.conduction_alpha, true);
      if (ai) {
        const double mj = g.m[j];
        g.a[0][i] -= mj * t.acc * dx;
        g.a[1][i] -= mj * t.acc * dy;
        g.a[2][i] -= mj * t.acc * dz;
        g.u_dt[i] += mj * t.du_i_unit;
        g.v_sig[i] = std::max(g.v_sig[i], t.v_signal);
        g.min_bin[i] = std::min(g.min_bin[i], g.bin[j]);
      }
      if (aj) {
        const double mi = g.m[i];
        g.a[0][j] += mi * t.acc * dx;
        g.a[1][j] += mi * t.acc * dy;
        g.a[2][j] += mi * t.acc * dz;
        g.u_dt[j] += mi * t.du_j_unit;
        g.v_sig[j] = std::max(g.v_sig[j], t.v_signal);
        g.min_bin[j] = std::min(g.min_bin[j], g.bin[i]);
      }
    }
  }
}

}  // namespace

void Sph::force_self(const space::Cell& c) {
  Gas g(particles_.gas());
  if (simd::enabled()) return force_gather_simd(g, c, c, {0, 0, 0}, ti_, true, settings_);
  dispatch_kernel(settings_.kernel, settings_.dimension, [&](auto k) {
    if (settings_.conduction)
      force_cells<decltype(k), true>(g, c, c, {0, 0, 0}, ti_, true, settings_);
    else
      force_cells<decltype(k), false>(g, c, c, {0, 0, 0}, ti_, true, settings_);
  });
}

void Sph::force_pair(const space::CellPair& p) {
  Gas g(particles_.gas());
  const auto& a = space_->cells()[p.ci];
  const auto& b = space_->cells()[p.cj];
  const bool i_local = space_->is_local(p.ci), j_local = space_->is_local(p.cj);
  if (simd::enabled()) {
    if (i_local) force_gather_simd(g, a, b, p.shift, ti_, false, settings_);
    if (j_local) force_gather_simd(g, b, a, {-p.shift[0], -p.shift[1], -p.shift[2]}, ti_, false, settings_);
    return;
  }
  dispatch_kernel(settings_.kernel, settings_.dimension, [&](auto k) {
    if (settings_.conduction)
      force_cells<decltype(k), true>(g, a, b, p.shift, ti_, false, settings_, i_local, j_local);
    else
      force_cells<decltype(k), false>(g, a, b, p.shift, ti_, false, settings_, i_local, j_local);
  });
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
  g.ti_end[j] = t_wake;
  return true;
}

namespace {
/// What decides whether a cell's particles can wake another cell's: the smallest time bin of its
/// active particles and the latest step end of its inactive ones.
struct WakeRange {
  int active_min_bin = 127;
  timestep::IntegerTime inactive_max_end = 0;
};
inline WakeRange wake_range(const Gas& g, const space::Cell& c, timestep::IntegerTime ti) {
  WakeRange r;
  for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i) {
    if (g.ti_end[i] == ti)
      r.active_min_bin = std::min<int>(r.active_min_bin, g.bin[i]);
    else
      r.inactive_max_end = std::max(r.inactive_max_end, g.ti_end[i]);
  }
  return r;
}
/// The earliest end wake_up() would give a neighbour of an active particle of bin `bin`
/// (the next multiple of 2^(bin+2) ticks; later for larger bins), or no limit.
inline timestep::IntegerTime wake_end(int bin, timestep::IntegerTime ti) {
  if (bin >= timestep::kMaxTimeBins) return std::numeric_limits<timestep::IntegerTime>::max();
  const timestep::IntegerTime step = timestep::ticks_of_bin(std::min(bin + 2, timestep::kMaxTimeBins));
  return (ti / step + 1) * step;
}

template <class F>
void limiter_cells(Gas& g, const space::Cell& a, const space::Cell& b, const std::array<double, 3>& shift,
                   timestep::IntegerTime ti, bool self, double H, F&& wake) {
  // Nothing to do unless some inactive particle's step ends after the earliest end an active
  // particle of the other cell would give it (wake_up's own test, over the cells: O(n) before
  // the O(n^2) pair loop; a particle woken earlier keeps its bin but no longer qualifies).
  const WakeRange ra = wake_range(g, a, ti), rb = self ? ra : wake_range(g, b, ti);
  if (rb.inactive_max_end <= wake_end(ra.active_min_bin, ti) &&
      ra.inactive_max_end <= wake_end(rb.active_min_bin, ti))
    return;
  // Active: its step ends now (the limiter runs after the new time bins are set and before
  // the opening kick moves ti_end on). Only the pairs of an active particle and an inactive one
  // that could still be woken are visited.
  thread_local std::vector<std::size_t> active_a, active_b, wakeable_a, wakeable_b;
  // Wakeable: inactive, ending after the earliest wake-up end, and within reach of the other
  // cell's active particles (their box and largest support, or the particle's own support).
  const TargetReach reach_a = active_reach(g, a, ti, H, true);
  const TargetReach reach_b = self ? reach_a : active_reach(g, b, ti, H, true);
  auto split = [&](const space::Cell& c, timestep::IntegerTime limit, const TargetReach& other,
                   const std::array<double, 3>& to_other, std::vector<std::size_t>& act,
                   std::vector<std::size_t>& wak) {
    act.clear(), wak.clear();
    for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i) {
      if (g.ti_end[i] == ti) {
        act.push_back(i);
      } else if (g.ti_end[i] > limit) {
        const double d2 =
            other.distance2(g.x[0][i] + to_other[0], g.x[1][i] + to_other[1], g.x[2][i] + to_other[2]);
        const double r = std::max(other.reach, H * g.h[i]);
        if (d2 < r * r) wak.push_back(i);
      }
    }
  };
  split(a, wake_end(rb.active_min_bin, ti), reach_b, {-shift[0], -shift[1], -shift[2]}, active_a, wakeable_a);
  if (!self) split(b, wake_end(ra.active_min_bin, ti), reach_a, shift, active_b, wakeable_b);
  // Each wakeable j is woken once, by the smallest bin among the actives within reach
  // (hydro::limiter_min_bin; waking by each of them in turn ends at the same step end).
  thread_local AlignedVector<double> px, py, pz, psupport, pbin;
  auto visit = [&](const std::vector<std::size_t>& act, const std::vector<std::size_t>& wak,
                   const std::array<double, 3>& s) {
    if (act.empty() || wak.empty()) return;
    const std::size_t n = act.size(), np = simd::padded(n);
    for (auto* v : {&px, &py, &pz, &psupport}) v->assign(np, 0.0);
    pbin.assign(np, std::numeric_limits<double>::infinity());
    for (std::size_t k = 0; k < n; ++k) {
      const std::size_t i = act[k];
      px[k] = g.x[0][i], py[k] = g.x[1][i], pz[k] = g.x[2][i];
      psupport[k] = H * g.h[i];
      pbin[k] = g.bin[i];
    }
    const simd::LimiterActives packed{px.data(), py.data(), pz.data(), psupport.data(), pbin.data(), n};
    const bool vector = simd::enabled();
    for (std::size_t j : wak) {
      // Only an active particle more than two bins below j wakes it.
      const double below = double(g.bin[j]) - 2;
      const double xj = g.x[0][j] + s[0], yj = g.x[1][j] + s[1], zj = g.x[2][j] + s[2], sj = H * g.h[j];
      double best = below;
      if (vector) {
        best = simd::sph_limiter_min_bin(packed, xj, yj, zj, sj, below);
      } else {
        for (std::size_t k = 0; k < n; ++k)
          best = limiter_min_bin<Ops>(px[k] - xj, py[k] - yj, pz[k] - zj, psupport[k], sj, pbin[k], best);
      }
      if (best < below) wake(j, int(best));
    }
  };
  if (self) {
    // In a self task the two lists are the same cell's (the limits: ra = rb).
    visit(active_a, wakeable_a, shift);
    return;
  }
  visit(active_a, wakeable_b, shift);
  visit(active_b, wakeable_a, {-shift[0], -shift[1], -shift[2]});
}
}  // namespace

void Sph::limiter_self(const space::Cell& c) {
  Gas g(particles_.gas());
  limiter_cells(g, c, c, {0, 0, 0}, ti_, true, info_.support_factor,
                [&](std::size_t j, int b) { wake_up(j, b); });
}

void Sph::limiter_pair(const space::CellPair& p) {
  Gas g(particles_.gas());
  const auto& a = space_->cells()[p.ci];
  limiter_cells(g, a, space_->cells()[p.cj], p.shift, ti_, false, info_.support_factor,
                [&](std::size_t j, int b) {
                  const auto c = j >= a.first[0] && j < a.first[0] + a.count[0] ? p.ci : p.cj;
                  // A proxy's particles are woken by their owner, which has this pair too.
                  if (!space_->is_local(c) || !wake_up(j, b) || particles_changed_.empty()) return;
                  // This task locks both local cells: a plain store is race-free.
                  particles_changed_[c] = 1;
                });
}

// ---------------------------------------------------------------------------------------
// Drift and kick of the SPH variables
// ---------------------------------------------------------------------------------------

void Sph::drift_cell(const space::Cell& c, double dt, timestep::IntegerTime ti) {
  // Predicted quantities of every gas particle at tick ti (SWIFT's drift of h and rho):
  // dh/dt = h div v / d, drho/dt = -rho div v; v and u predicted from their mid-step values.
  Gas g(particles_.gas());
  auto& gas = particles_.gas();
  const int dim = settings_.dimension;
  const double tb = timeline_.time_base();
  for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i) {
    const double w = std::clamp(g.div_v[i] * dt / dim, -kMaxDriftLogH, kMaxDriftLogH);
    g.h[i] = std::clamp(g.h[i] * std::exp(w), settings_.h_min, settings_.h_max);
    if (g.rho[i] > 0) g.rho[i] *= std::exp(-dim * w);
    const double since_mid = (double(ti - g.ti_begin[i]) - 0.5 * double(g.ti_end[i] - g.ti_begin[i])) * tb;
    for (int d = 0; d < 3; ++d) g.v[d][i] = gas.data<double>(Field::velocities, d)[i] + g.a[d][i] * since_mid;
    g.u_pred[i] = std::max(g.u[i] + g.u_dt[i] * since_mid, settings_.u_min);
    if (g.rho[i] > 0) {
      g.p[i] = settings_.eos.pressure(g.rho[i], g.u_pred[i]);
      g.c[i] = settings_.eos.sound_speed(g.rho[i], g.u_pred[i]);
    }
  }
}

double Sph::smoothing_length_growth_bound() const { return std::exp(kMaxDriftLogH) * (1 + 1e-12); }

void Sph::kick_particle(particles::ParticleStore& store, std::size_t i, double half_dt) const {
  if (store.species() != particles::Species::gas) return;
  double& u = store.data<double>(Field::internal_energy)[i];
  u = std::max(u + store.data<double>(Field::internal_energy_rate)[i] * half_dt, settings_.u_min);
}

}  // namespace banyan::hydro
