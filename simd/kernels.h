// The SIMD back end's public interface: interaction loops over packed, cell-local,
// structure-of-arrays buffers, vectorised with Google Highway and dispatched at run time to the
// best target of the machine (or the one Scheduler:simd names). No Highway types here.
//
// Every loop calls the same inline pair formula as the scalar reference (hydro/sph_interactions.h,
// gravity/p2p.h, gravity/multipole.h), instantiated on HwyOps<D> (simd/hwy_ops-inl.h).
//
// Buffers: arrays padded to a multiple of padding() elements and 64-byte aligned (AlignedVector).
// Padding lanes must hold zero mass (and, for SPH, a zero inverse smoothing length and a position
// far outside every support), so they add exactly zero.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "gravity/multipole.h"
#include "gravity/softening.h"
#include "hydro/kernels.h"
#include "hydro/sph_interactions.h"

namespace banyan::simd {

/// Names of the Highway targets compiled in (e.g. AVX3, AVX2, SSE4, EMU128), best first.
std::vector<std::string> compiled_targets();
/// Name of the target the kernels dispatch to now (after select_target), or "scalar".
std::string dispatched_target();
/// Lanes-independent padding every buffer length must be a multiple of (the widest vector).
constexpr std::size_t padding() { return 16; }
/// n rounded up to a multiple of padding(): the length of a buffer holding n entries.
constexpr std::size_t padded(std::size_t n) { return (n + padding() - 1) / padding() * padding(); }

/// Scheduler:simd: "auto" (the best target this machine supports), "scalar" (the reference loops
/// in src/, no Highway), or a target name among compiled_targets() that this CPU supports.
/// Throws std::invalid_argument naming the choices. Process-wide (call before a run starts).
void select_target(const std::string& name);
/// False after select_target("scalar"): callers use their scalar reference loops.
bool enabled();

// ---------------------------------------------------------------------------------------
// Gravity
// ---------------------------------------------------------------------------------------

/// A group of P2P targets and its sources, coordinates of type T (double, or float relative to
/// a common origin near the group: Scheduler:precision mixed). Outputs are accumulated (+=),
/// without G. The self term (a target among the sources) gives zero force and m phi(0).
template <class T>
struct P2PBatch {
  const T *tx, *ty, *tz;
  std::size_t n_targets;
  const T *sx, *sy, *sz, *sm;
  std::size_t n_sources;  ///< a multiple of padding(), zero-mass padding
  gravity::SofteningKind softening;
  double h, h_inv;  ///< softening_length()
  double inv_2rs;   ///< periodic TreePM: 1/(2 r_s) in these coordinates (p2p_short); 0: p2p
  T *ax, *ay, *az, *pot;
  /// Adaptive softening (gravity::p2p_adaptive; null: h for every pair): the targets' and the
  /// sources' signed kernel lengths (> 0 gas, <= 0 minus a fixed length) and 1/|h| of the
  /// sources. A target with th <= 0 takes p2p() at -th with every source.
  const T* th = nullptr;
  const T *sh = nullptr, *sh_inv = nullptr;
  /// The sources in blocks, one call each (the caller's packed copy stays a block's size):
  /// `carry` holds each target's vector sums between the calls (4 * padding() values a target,
  /// aligned as the buffers are). The first block starts them at zero, each call leaves them
  /// there, and the last adds their lane sums to ax .. as a single call does: the same
  /// operations in the same order as one call over every source, when each block but the last
  /// holds a multiple of padding() sources. Null: one call, every source.
  T* carry = nullptr;
  bool first_block = true, last_block = true;
};
void gravity_p2p(const P2PBatch<double>& b);
void gravity_p2p(const P2PBatch<float>& b);

/// M2P of `n_multipoles` multipoles of order `order` on targets (relative to `origin`, the same
/// origin the float coordinates use; zero for absolute double coordinates). Accumulates (+=).
template <class T>
struct M2PBatch {
  const T *tx, *ty, *tz;
  std::size_t n_targets;  ///< any count; arrays readable (and writable) up to a multiple of padding():
                          ///< the lanes beyond n_targets in the last vector are computed and ignored
  const double* const* multipoles;  ///< packed for `order` (gravity::PackedMultipole)
  std::size_t n_multipoles;
  int order;
  double origin[3];
  const std::array<double, 3>* shifts;  ///< periodic: each multipole's image shift (null: none)
  double inv_2rs;                       ///< periodic TreePM: 1/(2 r_s) (m2p_short); 0: m2p
  T *ax, *ay, *az, *pot;
};
void gravity_m2p(const M2PBatch<double>& b);
void gravity_m2p(const M2PBatch<float>& b);

/// Mixed precision's M2P (Newtonian): n_multipoles multipoles stored as floats, `stride` floats
/// each: mass, expansion centre (relative to the targets' origin) and the traceless moments in
/// Multipole::traceless's layout up to the rank `order` (gravity::CompactMoments), every value
/// made dimensionless for the targets' group. Accumulates (+=); arrays as M2PBatch's.
struct M2PCompactBatch {
  const float *tx, *ty, *tz;
  std::size_t n_targets;
  const float* moments;
  std::size_t n_multipoles, stride;
  int order;
  float *ax, *ay, *az, *pot;
};
void gravity_m2p(const M2PCompactBatch& b);

// ---------------------------------------------------------------------------------------
// SPH: density and force in double or float (Scheduler:sph_precision)
// ---------------------------------------------------------------------------------------

/// Neighbour candidates j of one cell, packed (shift applied to the positions). T = float: the
/// loops on dimensionless values (positions relative to an origin near the targets and
/// every quantity divided by its scale, so nothing over- or underflows whatever the units; the
/// target's values in the same scales), the sums returned in double.
template <class T>
struct SphNeighboursT {
  const T *x, *y, *z, *vx, *vy, *vz, *m;
  // Force loop only:
  const T *h_inv, *pressure_term, *rho, *pressure, *sound_speed, *viscosity, *u, *bin;
  std::size_t n;  ///< a multiple of padding()
  const T* gravity_term = nullptr;  ///< adaptive softening's (G/2) zeta f; null: none
  const T* conduction_alpha = nullptr;  ///< Conduction::switched: alpha_D of each candidate
};
using SphNeighbours = SphNeighboursT<double>;

/// The candidate filter of the gather loops: particles first .. first + n - 1 of the arrays,
/// shifted, that lie within max(reach, support_factor h_j) of the targets' box [lo, hi]
/// (support_factor 0: within reach).
struct SphCandidateQuery {
  const double *x, *y, *z, *h;
  std::size_t first, n;
  double shift[3], lo[3], hi[3], reach, support_factor;
};
/// Writes the indices of the particles that pass, in order, to out (room for n + padding()
/// entries: whole vectors are stored) and returns their count. Exactly the scalar test
/// d2 < r^2 of the same doubles, so the same particles in the same order.
std::size_t sph_candidates(const SphCandidateQuery& q, std::uint64_t* out);

/// The active particles of a cell for the time-step limiter: positions, supports H h_i and time
/// bins (as doubles), n entries in buffers padded to padded(n) (padding: bin +inf).
struct LimiterActives {
  const double *x, *y, *z, *support, *bin;
  std::size_t n;
};
/// min(below, smallest bin of the actives within max(support_i, support_j) of the neighbour at
/// (x, y, z) (its shift applied)): hydro::limiter_min_bin over the lanes.
double sph_limiter_min_bin(const LimiterActives& a, double x, double y, double z, double support_j,
                           double below);

/// One target i of the density loop: its position, velocity and 1/h; `self` is i's index in the
/// neighbour buffer (skipped) or -1.
struct SphDensityTarget {
  double x, y, z, vx, vy, vz, h_inv;
  std::ptrdiff_t self;
};
/// Density sums of i over the neighbours (hydro::density_pair), without i's own term:
/// out = {rho, drho/dh, sum for div v, curl x, y, z}, accumulated (+=).
void sph_density(hydro::Kernel kernel, int dim, const SphDensityTarget& i, const SphNeighbours& j,
                 double out[6]);
/// The same in float lanes (positions, velocities and masses only are read of j).
void sph_density(hydro::Kernel kernel, int dim, const SphDensityTarget& i, const SphNeighboursT<float>& j,
                 double out[6]);

/// Adaptive softening: sum_j m_j (phi + r^2 f)(r_ij, H) over the neighbours j within the
/// support H of target (x, y, z) (gravity::softening_dh_term of `kernel`, compact), `self` (i's
/// index in the buffer, or -1) skipped: the sum behind zeta_i (hydro::Sph). Double lanes.
struct SofteningTarget {
  double x, y, z, H;
  std::ptrdiff_t self;
};
double softening_dh_sum(gravity::SofteningKind kernel, const SofteningTarget& i, const SphNeighbours& j);

/// One target i of the force loop (hydro::ForceParticle fields plus position and velocity).
struct SphForceTarget {
  double x, y, z, vx, vy, vz, h_inv, pressure_term, rho, pressure, sound_speed, viscosity, u;
  std::ptrdiff_t self;
  double gravity_term = 0;      ///< adaptive softening's (G/2) zeta f
  double conduction_alpha = 0;  ///< Conduction::switched: i's alpha_D
};
/// What the force loop adds to i: acceleration, du/dt (+=), and the largest signal velocity and
/// smallest neighbour time bin (max / min with the values passed in); with Conduction::switched
/// also the sum behind laplace u_i (sum_j m_j laplace_u_i_unit, +=) and the largest neighbour
/// viscosity (max).
struct SphForceResult {
  double ax, ay, az, du_dt, v_signal, min_bin;
  double laplace_u = 0, viscosity_max = 0;
};
/// Force loop of i over the neighbours in gather form (hydro::force_pair, i side), pairs within
/// max(H_i, H_j).
void sph_force(hydro::Kernel kernel, int dim, hydro::Conduction conduction, double beta, double conduction_alpha,
               const SphForceTarget& i, const SphNeighbours& j, SphForceResult& out);
/// The same in float lanes (i's values rounded to float; v_signal and min_bin as above).
void sph_force(hydro::Kernel kernel, int dim, hydro::Conduction conduction, double beta, double conduction_alpha,
               const SphForceTarget& i, const SphNeighboursT<float>& j, SphForceResult& out);

}  // namespace banyan::simd
