// The SPH density loop and the ghost (the smoothing-length iteration, adaptive softening's
// zeta), on the scalar reference or the SIMD back end.
#include "hydro/sph.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "base/error.h"
#include "hydro/sph_loops.h"

namespace banyan::hydro {

using namespace detail;

namespace {

/// Packs a leaf's own cell whole and each of its neighbour cells (at their periodic shifts) cut
/// to the candidates `reach` can touch, one at a time into the thread's PackedCell, and calls
/// use(packed, cell, own) on each (own: the leaf itself, whose targets skip their own entry).
template <class Cells, class Neighbours, class F>
void scan_packed(const Gas& g, const Cells& cells, space::CellIndex leaf, const Neighbours& neighbours,
                 const TargetReach& reach, F&& use) {
  PackedCell& pc = t_packed;
  auto scan = [&](space::CellIndex cell, const std::array<double, 3>& shift) {
    const space::Cell& c = cells[cell];
    const bool own = cell == leaf && shift[0] == 0 && shift[1] == 0 && shift[2] == 0;
    if (own)
      pc.pack(g, c, shift, false, 0);
    else
      pc.pack(g, c, shift, false, 0, 0, &reach);
    use(pc.view(), c, own);
  };
  scan(leaf, {0, 0, 0});
  for (const auto& n : neighbours) scan(n.cell, n.shift);
}

/// Density loop on the SIMD back end in double, gather form: the active particles of `a` over
/// the neighbours in `b` (shift applied to b), i side only.
void density_gather_simd(Gas& g, const space::Cell& a, const space::Cell& b,
                         const std::array<double, 3>& shift, timestep::IntegerTime ti, bool self,
                         Kernel kernel, int dim) {
  if (!any_active(g, a, ti)) return;
  const PackedCell& pc =
      pack_candidates(g, a, b, shift, ti, self, false, 0, kernel_info(kernel, dim).support_factor);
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

/// The float density loop's candidates of leaf a over its own cell and its neighbour cells
/// (gather_candidates), packed into t_packed_float on the scales k of `targets` within `reach`
/// (values made dimensionless as add_float_density says). False when the scales are not
/// representable (nothing packed).
template <class Cells, class Neighbours>
bool pack_float_density(const Gas& g, const Cells& cells, const space::Cell& a, const Neighbours& neighbours,
                        const TargetReach& reach, const std::vector<std::size_t>& targets, int dim, ForceScales& k) {
  PackedCellF& pf = t_packed_float;
  gather_candidates(g, cells, a, neighbours, 0, reach, pf);
  k.origin = reach.lo;
  k.L = reach.reach;
  finish_scales(g, targets, pf, false, dim, k);
  if (!k.valid()) return false;
  pf.pack_density(g, k);
  return true;
}

/// Density loop (SIMD, float: Scheduler:sph_precision mixed) of leaf a's active particles over
/// its own cell and its neighbour cells at once: one pass of the float loop per target. False
/// when the scales are not representable (nothing done).
template <class Cells, class Neighbours>
bool density_gather_float(Gas& g, const Cells& cells, const space::Cell& a, const Neighbours& neighbours,
                          timestep::IntegerTime ti, Kernel kernel, int dim) {
  const TargetReach reach = active_reach(g, a, ti, kernel_info(kernel, dim).support_factor, false);
  const auto& targets = active_targets(g, a, ti);
  ForceScales k;
  if (!pack_float_density(g, cells, a, neighbours, reach, targets, dim, k)) return false;
  const PackedCellF& pf = t_packed_float;
  for (std::size_t i : targets) {
    double out[6] = {g.rho[i], g.rho_dh[i], g.div_v[i], g.curl[0][i], g.curl[1][i], g.curl[2][i]};
    add_float_density(g, i, g.h[i], static_cast<std::ptrdiff_t>(i - a.first[0]), k, pf, kernel, dim, out);
    g.rho[i] = out[0], g.rho_dh[i] = out[1], g.div_v[i] = out[2];
    for (int d = 0; d < 3; ++d) g.curl[d][i] = out[3 + d];
  }
  return true;
}

}  // namespace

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

void Sph::density_cell(space::CellIndex leaf) {
  // The leaf's active particles over its own cell and its neighbour cells, i side only: the
  // task writes nothing but its own targets' sums.
  Gas g(particles_.gas());
  const auto& cells = space_->cells();
  const space::Cell& a = cells[leaf];
  if (!any_active(g, a, ti_)) return;
  const auto neighbours = shifted(neighbours_[leaf]);
  const Kernel kernel = settings_.kernel;
  const int dim = settings_.dimension;
  auto cpu_side = [&](const space::Cell& b, const std::array<double, 3>& shift, bool self) {
    if (simd::enabled()) return density_gather_simd(g, a, b, shift, ti_, self, kernel, dim);
    dispatch_kernel(kernel, dim, [&](auto k) { density_cells<decltype(k)>(g, a, b, shift, ti_, self, true, self); });
  };
  if (settings_.offload && density_gather_offload(g, a, a, {0, 0, 0}, ti_, true, kernel, dim)) {
    // Each side a launch (the same targets: each takes the offload loops as the first did).
    for (const auto& n : neighbours)
      if (!density_gather_offload(g, a, cells[n.cell], n.shift, ti_, false, kernel, dim))
        cpu_side(cells[n.cell], n.shift, false);
    return;
  }
  if (simd::enabled() && settings_.mixed_precision && density_gather_float(g, cells, a, neighbours, ti_, kernel, dim))
    return;
  cpu_side(a, {0, 0, 0}, true);
  for (const auto& n : neighbours) cpu_side(cells[n.cell], n.shift, false);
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
    for (const auto& n : shifted(neighbours_[leaf])) scan(cells[n.cell], n.shift);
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
  scan_packed(g, cells, leaf, shifted(neighbours_[leaf]), reach,
              [&](const simd::SphNeighbours& nb, const space::Cell& c, bool own) {
                for (std::size_t q = 0; q < targets.size(); ++q) {
                  const std::size_t i = targets[q];
                  sums[q] += simd::softening_dh_sum(
                      settings_.softening,
                      {g.x[0][i], g.x[1][i], g.x[2][i], info_.support_factor * g.h[i],
                       own ? static_cast<std::ptrdiff_t>(i - c.first[0]) : -1},
                      nb);
                }
              });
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
      for (const auto& n : shifted(neighbours_[leaf])) scan(cells[n.cell], n.shift);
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
  TargetReach reach;
  for (const auto& p : pending) reach.add(g.x, p.i, info_.support_factor * p.h);
  if (settings_.mixed_precision) {
    // One float pass per iterate over the leaf's own cell and its neighbour cells at once, as
    // the density task makes it (density_gather_float).
    std::vector<std::size_t>& targets = t_targets;
    targets.clear();
    for (const auto& p : pending) targets.push_back(p.i);
    const space::Cell& a = cells[leaf];
    ForceScales k;
    if (pack_float_density(g, cells, a, shifted(neighbours_[leaf]), reach, targets, settings_.dimension, k)) {
      const PackedCellF& pf = t_packed_float;
      for (auto& p : pending)
        add_float_density(g, p.i, p.h, static_cast<std::ptrdiff_t>(p.i - a.first[0]), k, pf, settings_.kernel,
                          settings_.dimension, p.sums);
      return;
    }
    // Scales not representable: the double loops below (the sums are still zero).
  }
  scan_packed(g, cells, leaf, shifted(neighbours_[leaf]), reach,
              [&](const simd::SphNeighbours& nb, const space::Cell& c, bool own) {
                for (auto& p : pending) {
                  const std::size_t i = p.i;
                  const std::ptrdiff_t me = own ? static_cast<std::ptrdiff_t>(i - c.first[0]) : -1;
                  simd::sph_density(settings_.kernel, settings_.dimension,
                                    {g.x[0][i], g.x[1][i], g.x[2][i], g.v[0][i], g.v[1][i], g.v[2][i], 1.0 / p.h, me},
                                    nb, p.sums);
                }
              });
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

}  // namespace banyan::hydro
