// The long-range part of TreePM gravity in a periodic cube (the short-range part is the tree's,
// gravity/short_range.h): a particle mesh (Hockney & Eastwood 1988, "Computer Simulation Using
// Particles", ch. 5-8; Springel 2005, MNRAS 364, 1105, sec. 2.2).
//  1. Mass assignment to an N^3 mesh, points at (i, j, k) * L/N: cloud-in-cell (CIC, 2^3 points)
//     or triangular-shaped cloud (TSC, 3^3), Gravity:mesh_assignment.
//  2. Real-to-complex FFT (FFTW3), then in Fourier space
//         phi(k) = -4 pi rho(k) exp(-k^2 r_s^2) / (k^2 W(k)^2),   phi(0) = 0,
//     W(k) = prod_d sinc(k_d L / 2N)^p (p = 2 CIC, 3 TSC): the assignment window, divided out
//     twice (once for the assignment, once for the interpolation that uses the same weights).
//  3. The acceleration a = -grad phi in Fourier space (-i k phi(k); the Nyquist plane of each
//     axis has no derivative and gets 0), and phi, by four complex-to-real FFTs.
//  4. Interpolation at the particles with the assignment's weights.
// G is not applied (as every gravity formula here). The zero mode is dropped: the mean density
// is neutralised by a uniform background, as in Ewald summation (Hernquist et al. 1991).
//
// The masses are summed on the mesh in fixed point (int64 multiples of a mass unit, a power of
// two from the largest particle mass and the particle count, with 64x headroom, so 2^-56 of the
// total mass: ~1e-11 of a particle's mass at 10^6 particles): integer sums do not depend on
// their order, so one rank's mesh and the sum of several ranks' are the same bits
// (Scheduler:deterministic) and threads may assign in any order.
//
// Engine-free: the SelfGravity module runs transform() and field() as tasks once the tree has
// gathered the particles, and the walks add interpolate() for their targets.
#pragma once

#include <complex>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace banyan::gravity {

/// Gravity:mesh_assignment.
enum class MeshAssignment { cic, tsc };
MeshAssignment mesh_assignment_from_name(const std::string& name);
const char* mesh_assignment_name(MeshAssignment a);

struct MeshSettings {
  int side = 64;     ///< N: mesh points per side
  double box = 1;    ///< L: the cube's side
  double r_s = 0;    ///< split scale (Gravity:a_smooth * L / N)
  MeshAssignment assignment = MeshAssignment::tsc;
};

/// Long-range potential and acceleration at one point (G = 1).
struct MeshField {
  double ax = 0, ay = 0, az = 0, pot = 0;
};

class PeriodicMesh {
 public:
  explicit PeriodicMesh(const MeshSettings& settings);
  ~PeriodicMesh();
  PeriodicMesh(const PeriodicMesh&) = delete;
  PeriodicMesh& operator=(const PeriodicMesh&) = delete;

  const MeshSettings& settings() const { return settings_; }

  /// The fixed-point mass unit for particles of mass at most m_max, n of them in all.
  void set_mass_unit(double m_max, std::int64_t n);
  /// Begins a solve: the mass mesh set to zero.
  void clear();
  /// Assigns masses at positions inside the box (periodic images for the others). Calls may run
  /// concurrently (atomic integer sums).
  void assign(std::span<const double> x, std::span<const double> y, std::span<const double> z,
              std::span<const double> m);
  /// The mass mesh in fixed point (N^3, row-major: x slowest), to sum over ranks before solve().
  std::span<std::int64_t> mass_sums() { return {mass_.data(), mass_.size()}; }
  /// The potential and acceleration meshes from the mass mesh: transform(), then field(f) for
  /// f = 0..3.
  void solve();
  /// The mass mesh's transform times the Green's function (phi(k)).
  void transform();
  /// After transform(): one of the four output meshes, f = 0 phi, 1..3 a_x..a_z (its own
  /// buffer: the four may run at once).
  void field(int f);
  /// Long-range field at a point, interpolated with the assignment's weights (after solve()).
  MeshField interpolate(double x, double y, double z) const;
  /// Total mass on the mesh (assigned since clear(), summed over ranks where that was done).
  double total_mass() const;

 private:
  MeshSettings settings_;
  int n_ = 0;
  long long n3_ = 0, nk_ = 0;
  double cell_ = 0, cell_inv_ = 0;
  double unit_ = 0;                   ///< fixed-point mass unit
  std::vector<std::int64_t> mass_;    ///< assigned mass / unit_ per mesh point
  double* density_ = nullptr;
  double* fields_[4] = {nullptr, nullptr, nullptr, nullptr};  ///< phi, ax, ay, az
  std::complex<double>* density_k_ = nullptr;
  std::complex<double>* work_k_[4] = {nullptr, nullptr, nullptr, nullptr};
  void* forward_ = nullptr;   ///< fftw_plan (r2c)
  void* backward_ = nullptr;  ///< fftw_plan (c2r)
  std::vector<double> window_inv2_;  ///< 1 / sinc^(2p) per wavenumber index of one axis

  long long index(int i, int j, int k) const { return (static_cast<long long>(i) * n_ + j) * n_ + k; }
};

}  // namespace banyan::gravity
