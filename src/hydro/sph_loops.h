// What the SPH loops of sph_density.cpp and sph_force.cpp share: raw pointers to the gas
// fields, the separation of a pair, the neighbour-candidate filter, and the packing of a
// cell's candidates for the SIMD loops (double, or float on dimensionless values). Internal to
// src/hydro.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <vector>

#include "base/aligned.h"
#include "hydro/sph.h"
#include "hydro/sph_interactions.h"
#include "simd/kernels.h"

namespace banyan::hydro::detail {

using particles::Field;
using Ops = ScalarOps<double>;

/// Raw pointers to the gas fields the loops use (fetched once per task).
struct Gas {
  double *x[3], *v[3], *a[3], *m, *h, *u, *u_pred, *u_dt, *rho, *rho_dh, *p, *c, *f, *div_v, *curl[3],
      *balsara, *v_sig, *alpha, *zeta /* SofteningCorrection */;
  /// Conduction::switched (null otherwise): alpha_D, the laplace u sum, the neighbours' largest
  /// viscosity.
  double *alpha_d, *laplace_u, *viscosity_max;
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
    const bool switched = s.has(Field::conduction_alpha);
    alpha_d = switched ? s.data<double>(Field::conduction_alpha) : nullptr;
    laplace_u = switched ? s.data<double>(Field::internal_energy_laplacian) : nullptr;
    viscosity_max = switched ? s.data<double>(Field::neighbour_viscosity_max) : nullptr;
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
inline void select_candidates(const Gas& g, const space::Cell& cell, const std::array<double, 3>& shift,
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
  AlignedVector<T> gravity_term;      ///< adaptive softening only (empty otherwise)
  AlignedVector<T> conduction_alpha;  ///< Conduction::switched only (empty otherwise)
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
            gravity_term.empty() ? nullptr : gravity_term.data(),
            conduction_alpha.empty() ? nullptr : conduction_alpha.data()};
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
    conduction_alpha.clear();
    if (g.alpha_d) {
      conduction_alpha.assign(n_pad, 0.0);
      for (std::size_t k = 0; k < n; ++k) conduction_alpha[k] = g.alpha_d[index[k]];
    }
    gravity_term.clear();
    if (!g.zeta) return;
    gravity_term.assign(n_pad, 0.0);
    for (std::size_t k = 0; k < n; ++k) gravity_term[k] = g.gravity_term(index[k]);
  }
};

/// TargetReach of the active particles of cell c (support radius H = support_factor h).
inline TargetReach active_reach(const Gas& g, const space::Cell& c, timestep::IntegerTime ti, double support_factor,
                         bool neighbour_support) {
  TargetReach r;
  r.neighbour_support = neighbour_support;
  for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i)
    if (g.ti_end[i] == ti) r.add(g.x, i, support_factor * g.h[i]);
  return r;
}

inline thread_local PackedCell t_packed;

/// Whether cell c has a particle whose step ends at ti.
inline bool any_active(const Gas& g, const space::Cell& c, timestep::IntegerTime ti) {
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
  /// A run of `index` (up to entry `end`) whose cell sits at periodic shift `shift`.
  struct Segment {
    std::size_t end;
    std::array<double, 3> shift;
  };
  /// The candidates of several cells gathered for one target cell (gather_candidates): `index`
  /// in order, each cell's run ending at its Segment.
  std::vector<Segment> segments;

  /// The density loop's values only (positions, velocities, masses), each run of `index` at its
  /// segment's shift.
  void pack_density(const Gas& g, const ForceScales& k) {
    const std::size_t n = index.size(), n_pad = simd::padded(n);
    for (auto* v : {&x, &y, &z, &vx, &vy, &vz, &m}) v->resize(n_pad);
    const double L_inv = 1 / k.L, V_inv = 1 / k.V, M_inv = 1 / k.M;
    std::size_t q = 0;
    for (const Segment& s : segments) {
      const double o[3] = {k.origin[0] - s.shift[0], k.origin[1] - s.shift[1], k.origin[2] - s.shift[2]};
      for (; q < s.end; ++q) {
        const std::size_t j = index[q];
        x[q] = float((g.x[0][j] - o[0]) * L_inv);
        y[q] = float((g.x[1][j] - o[1]) * L_inv);
        z[q] = float((g.x[2][j] - o[2]) * L_inv);
        vx[q] = float((g.v[0][j] - k.v_ref[0]) * V_inv);
        vy[q] = float((g.v[1][j] - k.v_ref[1]) * V_inv);
        vz[q] = float((g.v[2][j] - k.v_ref[2]) * V_inv);
        m[q] = float(g.m[j] * M_inv);
      }
    }
    // Padding lanes: zero mass (and, in pack(), 1/h), far outside every support (1e15: r^2
    // stays finite in float).
    for (auto* v : {&vx, &vy, &vz, &m}) std::fill(v->begin() + n, v->end(), 0.0f);
    for (auto* v : {&x, &y, &z}) std::fill(v->begin() + n, v->end(), 1e15f);
    size = n;
  }
  /// The force loop's values: those of the density loop, then the rest.
  void pack(const Gas& g, double alpha, const ForceScales& k) {
    pack_density(g, k);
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
    conduction_alpha.clear();
    if (g.alpha_d) {
      conduction_alpha.assign(n_pad, 0.0f);
      for (std::size_t q = 0; q < n; ++q) conduction_alpha[q] = float(g.alpha_d[index[q]]);
    }
    gravity_term.clear();
    if (!g.zeta) return;
    gravity_term.assign(n_pad, 0.0f);
    for (std::size_t q = 0; q < n; ++q) gravity_term[q] = float(g.gravity_term(index[q]) * pt_inv);
  }
};

inline thread_local PackedCellF t_packed_float;

/// The candidates of leaf a's active particles (reach) over a's own cell, whole and first (a
/// target i's own entry is then i - a.first[0]), and each neighbour cell {cell, shift} cut to
/// what reach can touch (support_factor > 0 with reach.neighbour_support: the force loop's
/// neighbour supports), into pf.index and pf.segments: one list for the whole leaf, so each
/// target is one pass of the loop instead of one per neighbour cell.
template <class Cells, class Neighbours>
inline void gather_candidates(const Gas& g, const Cells& cells, const space::Cell& a, const Neighbours& neighbours,
                              double support_factor, const TargetReach& reach, PackedCellF& pf) {
  thread_local std::vector<std::size_t> part;
  pf.index.clear();
  pf.segments.clear();
  for (std::size_t i = a.first[0]; i < a.first[0] + a.count[0]; ++i) pf.index.push_back(i);
  pf.segments.push_back({pf.index.size(), {0, 0, 0}});
  for (const auto& n : neighbours) {
    select_candidates(g, cells[n.cell], n.shift, support_factor, &reach, part);
    if (part.empty()) continue;
    pf.index.insert(pf.index.end(), part.begin(), part.end());
    pf.segments.push_back({pf.index.size(), n.shift});
  }
}

/// Completes the scales of a float task whose origin and L are set: v_ref the first target's
/// velocity; V the largest speed relative to it (and, with `sound_speed`, the largest sound
/// speed) and M the largest mass among the targets and the packed candidates; the rest derived.
inline void finish_scales(const Gas& g, const std::vector<std::size_t>& targets, const PackedCellF& candidates,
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

/// The candidates in cell b of the active particles of cell a (shift applied to b), packed in
/// double into the thread's PackedCell: b whole when self (a == b), else cut to the targets'
/// reach (support_factor H; the force loop's fields and its neighbour-support reach when force).
inline PackedCell& pack_candidates(const Gas& g, const space::Cell& a, const space::Cell& b,
                                   const std::array<double, 3>& shift, timestep::IntegerTime ti, bool self,
                                   bool force, double alpha, double support_factor) {
  PackedCell& pc = t_packed;
  if (self) {
    pc.pack(g, b, shift, force, alpha);
  } else {
    const TargetReach reach = active_reach(g, a, ti, support_factor, force);
    pc.pack(g, b, shift, force, alpha, force ? support_factor : 0, &reach);
  }
  return pc;
}

inline thread_local std::vector<std::size_t> t_targets;

/// The active particles of cell c, into t_targets.
inline const std::vector<std::size_t>& active_targets(const Gas& g, const space::Cell& c, timestep::IntegerTime ti) {
  t_targets.clear();
  for (std::size_t i = c.first[0]; i < c.first[0] + c.count[0]; ++i)
    if (g.ti_end[i] == ti) t_targets.push_back(i);
  return t_targets;
}

/// Density sums of target i over the float-packed candidates, scaled back and added to out
/// (rho, drho/dh, the div v and curl v sums: M/L^dim, M/L^(dim+1), M V/L^(dim+1)).
inline void add_float_density(const Gas& g, std::size_t i, double h, std::ptrdiff_t self, const ForceScales& k,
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

/// The density / force loop of the active particles of a over the candidates of b (shift
/// applied; self: a == b) on the offload back end (sph_offload.cpp), when offload::takes() their
/// number; false (nothing done) otherwise.
bool density_gather_offload(Gas& g, const space::Cell& a, const space::Cell& b, const std::array<double, 3>& shift,
                            timestep::IntegerTime ti, bool self, Kernel kernel, int dim);
bool force_gather_offload(Gas& g, const space::Cell& a, const space::Cell& b, const std::array<double, 3>& shift,
                          timestep::IntegerTime ti, bool self, const SphSettings& set);

}  // namespace banyan::hydro::detail
