// The particle mesh of TreePM: assignment, Fourier-space solve, interpolation (gravity/mesh.h).
#include "gravity/mesh.h"

#include <fftw3.h>

#include <atomic>
#include <cmath>
#include <cstring>
#include <mutex>
#include <numbers>
#include <stdexcept>

#include "base/error.h"

namespace banyan::gravity {

namespace {

/// FFTW's planner is not thread-safe (execution is): plans are made under one lock.
std::mutex& planner_lock() {
  static std::mutex m;
  return m;
}

/// Assignment weights along one axis: the first mesh index and up to 3 weights.
struct Weights {
  int first;
  double w[3];
};

inline Weights weights(MeshAssignment a, double s) {
  Weights out{};
  if (a == MeshAssignment::cic) {
    const double f = std::floor(s);
    const double d = s - f;
    out.first = static_cast<int>(f);
    out.w[0] = 1 - d, out.w[1] = d, out.w[2] = 0;
  } else {
    const double c = std::floor(s + 0.5);
    const double d = s - c;  // in [-1/2, 1/2)
    out.first = static_cast<int>(c) - 1;
    out.w[0] = 0.5 * (0.5 - d) * (0.5 - d), out.w[1] = 0.75 - d * d, out.w[2] = 0.5 * (0.5 + d) * (0.5 + d);
  }
  return out;
}

inline int wrap(int i, int n) {
  i %= n;
  return i < 0 ? i + n : i;
}

}  // namespace

MeshAssignment mesh_assignment_from_name(const std::string& name) {
  if (name == "cic") return MeshAssignment::cic;
  if (name == "tsc") return MeshAssignment::tsc;
  throw std::invalid_argument("unknown mesh assignment '" + name + "' (cic or tsc)");
}

const char* mesh_assignment_name(MeshAssignment a) { return a == MeshAssignment::cic ? "cic" : "tsc"; }

PeriodicMesh::PeriodicMesh(const MeshSettings& s) : settings_(s) {
  if (s.side < 4 || s.side > 4096) throw InputError("Gravity:mesh_side_length " + std::to_string(s.side) + " is not in 4..4096");
  if (!(s.box > 0) || !(s.r_s > 0)) throw std::invalid_argument("PeriodicMesh: box and r_s must be positive");
  n_ = s.side;
  n3_ = static_cast<long long>(n_) * n_ * n_;
  nk_ = static_cast<long long>(n_) * n_ * (n_ / 2 + 1);
  cell_ = s.box / n_;
  cell_inv_ = n_ / s.box;
  density_ = fftw_alloc_real(std::size_t(n3_));
  for (auto*& f : fields_) f = fftw_alloc_real(std::size_t(n3_));
  density_k_ = reinterpret_cast<std::complex<double>*>(fftw_alloc_complex(std::size_t(nk_)));
  for (auto*& w : work_k_) w = reinterpret_cast<std::complex<double>*>(fftw_alloc_complex(std::size_t(nk_)));
  if (!density_ || !density_k_ || !work_k_[0] || !work_k_[1] || !work_k_[2] || !work_k_[3] || !fields_[0] ||
      !fields_[1] || !fields_[2] || !fields_[3])
    throw std::bad_alloc();
  {
    std::lock_guard<std::mutex> lock(planner_lock());
    forward_ = fftw_plan_dft_r2c_3d(n_, n_, n_, density_, reinterpret_cast<fftw_complex*>(density_k_),
                                    FFTW_ESTIMATE);
    backward_ = fftw_plan_dft_c2r_3d(n_, n_, n_, reinterpret_cast<fftw_complex*>(work_k_[0]), fields_[0],
                                     FFTW_ESTIMATE);
  }
  if (!forward_ || !backward_) throw std::runtime_error("FFTW could not plan the gravity mesh");
  const int p = s.assignment == MeshAssignment::cic ? 2 : 3;
  window_inv2_.resize(std::size_t(n_));
  for (int i = 0; i < n_; ++i) {
    const int ki = i <= n_ / 2 ? i : i - n_;
    const double x = std::numbers::pi * ki / n_;  // k h / 2
    const double sinc = ki == 0 ? 1.0 : std::sin(x) / x;
    window_inv2_[std::size_t(i)] = 1.0 / std::pow(sinc, 2 * p);
  }
  clear();
}

PeriodicMesh::~PeriodicMesh() {
  {
    std::lock_guard<std::mutex> lock(planner_lock());
    if (forward_) fftw_destroy_plan(static_cast<fftw_plan>(forward_));
    if (backward_) fftw_destroy_plan(static_cast<fftw_plan>(backward_));
  }
  fftw_free(density_);
  for (auto* f : fields_) fftw_free(f);
  fftw_free(density_k_);
  for (auto* w : work_k_) fftw_free(w);
}

void PeriodicMesh::set_mass_unit(double m_max, std::int64_t n) {
  if (!(m_max > 0) || n < 1) {
    unit_ = 1;  // nothing to assign
    return;
  }
  // 2^e >= 64 m_max n: every sum of n masses fits in 2^56 units, 2^63 holds 128 times that.
  const int e = static_cast<int>(std::ceil(std::log2(m_max * static_cast<double>(n)))) + 6;
  unit_ = std::ldexp(1.0, e - 62);
}

void PeriodicMesh::clear() { mass_.assign(std::size_t(n3_), 0); }

void PeriodicMesh::assign(std::span<const double> x, std::span<const double> y, std::span<const double> z,
                          std::span<const double> m) {
  if (!(unit_ > 0)) throw std::logic_error("PeriodicMesh::assign before set_mass_unit");
  const double per_unit = 1 / unit_;  // a power of two: exact
  const int w = settings_.assignment == MeshAssignment::cic ? 2 : 3;
  for (std::size_t a = 0; a < m.size(); ++a) {
    const Weights wx = weights(settings_.assignment, x[a] * cell_inv_);
    const Weights wy = weights(settings_.assignment, y[a] * cell_inv_);
    const Weights wz = weights(settings_.assignment, z[a] * cell_inv_);
    const double units = m[a] * per_unit;
    for (int i = 0; i < w; ++i) {
      const int ii = wrap(wx.first + i, n_);
      for (int j = 0; j < w; ++j) {
        const int jj = wrap(wy.first + j, n_);
        const double wij = units * wx.w[i] * wy.w[j];
        // Tasks of several top cells assign at once: integer sums, in any order the same.
        for (int k = 0; k < w; ++k)
          std::atomic_ref<std::int64_t>(mass_[std::size_t(index(ii, jj, wrap(wz.first + k, n_)))])
              .fetch_add(std::llround(wij * wz.w[k]), std::memory_order_relaxed);
      }
    }
  }
}

double PeriodicMesh::total_mass() const {
  std::int64_t s = 0;
  for (const std::int64_t v : mass_) s += v;
  return static_cast<double>(s) * unit_;
}

void PeriodicMesh::solve() {
  transform();
  for (int f = 0; f < 4; ++f) field(f);
}

void PeriodicMesh::transform() {
  const double rho_per_unit = unit_ * cell_inv_ * cell_inv_ * cell_inv_;
  for (long long i = 0; i < n3_; ++i) density_[i] = static_cast<double>(mass_[std::size_t(i)]) * rho_per_unit;
  fftw_execute_dft_r2c(static_cast<fftw_plan>(forward_), density_, reinterpret_cast<fftw_complex*>(density_k_));
  const int nz = n_ / 2 + 1;
  const double k_unit = 2 * std::numbers::pi / settings_.box;
  const double rs2 = settings_.r_s * settings_.r_s;
  // 1/N^3: FFTW's transforms are unnormalised.
  const double norm = 1.0 / static_cast<double>(n3_);
  // phi(k) into density_k_ (the density is not needed again).
  for (int i = 0; i < n_; ++i) {
    const double kx = k_unit * (i <= n_ / 2 ? i : i - n_);
    for (int j = 0; j < n_; ++j) {
      const double ky = k_unit * (j <= n_ / 2 ? j : j - n_);
      const double wxy = window_inv2_[std::size_t(i)] * window_inv2_[std::size_t(j)];
      for (int k = 0; k < nz; ++k) {
        const double kz = k_unit * k;
        const double k2 = kx * kx + ky * ky + kz * kz;
        const long long at = (static_cast<long long>(i) * n_ + j) * nz + k;
        if (k2 == 0) {
          density_k_[at] = 0;
          continue;
        }
        const double green = -4 * std::numbers::pi * std::exp(-k2 * rs2) / k2 * wxy *
                             window_inv2_[std::size_t(k)] * norm;
        density_k_[at] *= green;
      }
    }
  }
}

void PeriodicMesh::field(int f) {
  const int nz = n_ / 2 + 1;
  const double k_unit = 2 * std::numbers::pi / settings_.box;
  std::complex<double>* work = work_k_[f];
  // phi, or a_d = -d phi / dx_d = -i k_d phi(k) (zero on the Nyquist plane of axis d).
  if (f == 0) {
    std::memcpy(work, density_k_, sizeof(std::complex<double>) * std::size_t(nk_));
  } else {
    for (int i = 0; i < n_; ++i)
      for (int j = 0; j < n_; ++j)
        for (int k = 0; k < nz; ++k) {
          const int idx = f == 1 ? i : f == 2 ? j : k;
          const bool nyquist = 2 * idx == n_;
          const double kd = nyquist ? 0.0 : k_unit * (f == 3 ? idx : (idx <= n_ / 2 ? idx : idx - n_));
          const long long at = (static_cast<long long>(i) * n_ + j) * nz + k;
          work[at] = std::complex<double>(0, -kd) * density_k_[at];
        }
  }
  // c2r overwrites its input: each field has its own buffer, so the four run concurrently.
  fftw_execute_dft_c2r(static_cast<fftw_plan>(backward_), reinterpret_cast<fftw_complex*>(work), fields_[f]);
}

MeshField PeriodicMesh::interpolate(double x, double y, double z) const {
  const Weights wx = weights(settings_.assignment, x * cell_inv_);
  const Weights wy = weights(settings_.assignment, y * cell_inv_);
  const Weights wz = weights(settings_.assignment, z * cell_inv_);
  const int w = settings_.assignment == MeshAssignment::cic ? 2 : 3;
  double v[4] = {0, 0, 0, 0};
  for (int i = 0; i < w; ++i) {
    const int ii = wrap(wx.first + i, n_);
    for (int j = 0; j < w; ++j) {
      const int jj = wrap(wy.first + j, n_);
      const double wij = wx.w[i] * wy.w[j];
      for (int k = 0; k < w; ++k) {
        const long long at = index(ii, jj, wrap(wz.first + k, n_));
        const double wk = wij * wz.w[k];
        for (int f = 0; f < 4; ++f) v[f] += wk * fields_[f][at];
      }
    }
  }
  return {v[1], v[2], v[3], v[0]};
}

}  // namespace banyan::gravity
