// The OpenMP target loops of offload/kernels.h. The formulas are included inside `declare
// target` (GCC 12 refuses `declare target(f<float>)` on a template instance, but compiles the
// templates of a `declare target` ... `end declare target` region for the device).
#include "offload/kernels.h"

#include <omp.h>

#include <atomic>
#include <vector>

#pragma omp declare target
#include "base/scalar_ops.h"
#include "gravity/multipole.h"
#include "gravity/p2p.h"
#include "hydro/sph_interactions.h"
#pragma omp end declare target

namespace banyan::offload {

std::string build_targets() {
#ifdef BANYAN_OFFLOAD_TARGET
  return BANYAN_OFFLOAD_TARGET;
#else
  return "none";
#endif
}

int device_count() {
  // A build without offload targets has no device code: its target regions run on the host
  // whatever devices libgomp's plugins find, so it counts none (Offload:mode auto keeps the
  // CPU back ends, on refuses).
#ifdef BANYAN_OFFLOAD_TARGET
  return omp_get_num_devices();
#else
  return 0;
#endif
}

namespace {

Runtime g_runtime;
std::atomic<std::uint64_t> g_launches[4], g_targets[4], g_kept;

bool on_device() { return g_runtime.placement == Placement::device; }

/// What every loop's clauses read: on the device (the run's device number) or, for the host
/// placement, on the calling thread alone (the scheduler's worker: no nested OpenMP team).
/// Making one counts the launch and its targets.
struct Launch {
  bool dev;
  int dn;
};
Launch launch(Loop k, std::size_t n_targets) {
  g_launches[k].fetch_add(1, std::memory_order_relaxed);
  g_targets[k].fetch_add(n_targets, std::memory_order_relaxed);
  return {on_device(), g_runtime.device};
}

}  // namespace

void configure(const Runtime& r) {
  g_runtime = r;
  for (int k = 0; k < 4; ++k) g_launches[k] = 0, g_targets[k] = 0;
  g_kept = 0;
}

const Runtime& runtime() { return g_runtime; }

bool takes(std::size_t n_targets) {
  if (g_runtime.placement == Placement::cpu || n_targets == 0) return false;
  if (n_targets >= g_runtime.min_batch) return true;
  g_kept.fetch_add(1, std::memory_order_relaxed);
  return false;
}

std::string placement_name() {
  switch (g_runtime.placement) {
    case Placement::cpu:
      return "cpu";
    case Placement::host:
      return "host";
    default:
      return "device " + std::to_string(g_runtime.device);
  }
}

Counters counters() {
  Counters c;
  for (int k = 0; k < 4; ++k) c.launches[k] = g_launches[k].load(), c.targets[k] = g_targets[k].load();
  c.kept = g_kept.load();
  return c;
}

std::string summary(const Counters& c) {
  if (g_runtime.placement == Placement::cpu) return "offload: off (every interaction on the CPU back ends)";
  static const char* names[4] = {"SPH density", "SPH force", "gravity P2P", "gravity M2P"};
  std::string s = "offload: the OpenMP target loops ran on " +
                  (on_device() ? "device " + std::to_string(g_runtime.device) + " (" + build_targets() + ")"
                               : std::string("the host (Offload:mode: host)")) +
                  ":";
  for (int k = 0; k < 4; ++k)
    s += std::string(k ? "," : "") + " " + names[k] + " " + std::to_string(c.launches[k]) + " launches / " +
         std::to_string(c.targets[k]) + " targets";
  s += "; " + std::to_string(c.kept) + " batches below Offload:min_batch " + std::to_string(g_runtime.min_batch) +
       " stayed on the CPU";
  return s;
}

namespace {

template <class T, class Kernel>
void p2p_loop(const P2PBatch<T>& b) {
  using O = ScalarOps<T>;
  const T *tx = b.tx, *ty = b.ty, *tz = b.tz, *sx = b.sx, *sy = b.sy, *sz = b.sz, *sm = b.sm;
  const std::uint32_t *group = b.target_group, *first = b.source_first, *count = b.source_count;
  T *ax = b.ax, *ay = b.ay, *az = b.az, *pot = b.pot;
  const std::size_t nt = b.n_targets, ns = b.n_sources, ng = b.n_groups;
  const T h = T(b.h), h_inv = T(b.h_inv);
  const Launch l = launch(kP2P, nt);
#pragma omp target teams distribute parallel for if(target : l.dev) device(l.dn) if(parallel : l.dev) map(to : tx[0:nt], ty[0:nt], tz[0:nt], group[0:nt], \
                                                          sx[0:ns], sy[0:ns], sz[0:ns], sm[0:ns],      \
                                                          first[0:ng], count[0:ng])                     \
    map(tofrom : ax[0:nt], ay[0:nt], az[0:nt], pot[0:nt])
  for (std::size_t t = 0; t < nt; ++t) {
    T x = 0, y = 0, z = 0, p = 0;
    const std::uint32_t g = group[t];
    for (std::uint32_t j = first[g]; j < first[g] + count[g]; ++j)
      gravity::p2p<O, Kernel>(tx[t] - sx[j], ty[t] - sy[j], tz[t] - sz[j], sm[j], h, h_inv, x, y, z, p);
    ax[t] += x, ay[t] += y, az[t] += z, pot[t] += p;
  }
}

template <class T>
void p2p_any(const P2PBatch<T>& b) {
  if (b.n_targets == 0) return;
  gravity::with_softening(b.softening, [&](auto k) { p2p_loop<T, decltype(k)>(b); });
}

template <class K>
void density_loop(const DensityBatch& b) {
  using O = ScalarOps<double>;
  const double *tx = b.tx, *ty = b.ty, *tz = b.tz, *tvx = b.tvx, *tvy = b.tvy, *tvz = b.tvz, *h_inv = b.h_inv;
  const double *x = b.x, *y = b.y, *z = b.z, *vx = b.vx, *vy = b.vy, *vz = b.vz, *m = b.m;
  const std::int64_t* self = b.self;
  const std::uint32_t *first = b.first, *count = b.count;
  double* out = b.out;
  const std::size_t nt = b.n_targets, nn = b.n_neighbours;
  const Launch l = launch(kDensity, nt);
#pragma omp target teams distribute parallel for if(target : l.dev) device(l.dn) if(parallel : l.dev) map(to : tx[0:nt], ty[0:nt], tz[0:nt], tvx[0:nt], tvy[0:nt], \
                                                          tvz[0:nt], h_inv[0:nt], self[0:nt], first[0:nt],   \
                                                          count[0:nt], x[0:nn], y[0:nn], z[0:nn], vx[0:nn],  \
                                                          vy[0:nn], vz[0:nn], m[0:nn])                       \
    map(tofrom : out[0:6 * nt])
  for (std::size_t t = 0; t < nt; ++t) {
    auto s = hydro::DensitySums<O>::zero();
    const double H = K::support_factor / h_inv[t], H2 = H * H;
    for (std::uint32_t j = first[t]; j < first[t] + count[t]; ++j) {
      if (std::int64_t(j) == self[t]) continue;
      const double dx = tx[t] - x[j], dy = ty[t] - y[j], dz = tz[t] - z[j];
      const double r2 = dx * dx + dy * dy + dz * dz;
      if (!(r2 < H2)) continue;
      hydro::density_pair<K, O>(dx, dy, dz, tvx[t] - vx[j], tvy[t] - vy[j], tvz[t] - vz[j], r2, m[j], h_inv[t],
                                true, s);
    }
    out[6 * t + 0] += s.rho, out[6 * t + 1] += s.rho_dh, out[6 * t + 2] += s.div_v;
    out[6 * t + 3] += s.curl_x, out[6 * t + 4] += s.curl_y, out[6 * t + 5] += s.curl_z;
  }
}

template <int P>
void m2p_loop(const M2PBatch& b) {
  using O = ScalarOps<double>;
  const double *tx = b.tx, *ty = b.ty, *tz = b.tz;
  constexpr std::size_t S = std::size_t(m2p_record_size(P));
  const double* mp = b.multipoles;
  const std::uint32_t *group = b.target_group, *first = b.multipole_first, *count = b.multipole_count;
  double *ax = b.ax, *ay = b.ay, *az = b.az, *pot = b.pot;
  const std::size_t nt = b.n_targets, nm = b.n_multipoles, ng = b.n_groups;
  const Launch l = launch(kM2P, nt);
#pragma omp target teams distribute parallel for if(target : l.dev) device(l.dn) if(parallel : l.dev) map(to : tx[0:nt], ty[0:nt], tz[0:nt], group[0:nt], mp[0:nm * S], \
                                                          first[0:ng], count[0:ng])                            \
    map(tofrom : ax[0:nt], ay[0:nt], az[0:nt], pot[0:nt])
  for (std::size_t t = 0; t < nt; ++t) {
    double x = 0, y = 0, z = 0, p = 0;
    const std::uint32_t g = group[t];
    for (std::uint32_t k = first[g]; k < first[g] + count[g]; ++k) {
      const double* r = mp + k * S;
      gravity::m2p<O, P>(gravity::PackedView{r[0], r + 4, nullptr, nullptr}, tx[t] - r[1], ty[t] - r[2], tz[t] - r[3], x,
                         y, z, p);
    }
    ax[t] += x, ay[t] += y, az[t] += z, pot[t] += p;
  }
}

template <class K, hydro::Conduction C>
void force_loop(const ForceBatch& b) {
  using O = ScalarOps<double>;
  constexpr bool kSwitched = C == hydro::Conduction::switched;
  constexpr std::size_t S = kForceOutputs;
  const ForceArrays i = b.targets, j = b.neighbours;
  const std::int64_t* self = b.self;
  const std::uint32_t *first = b.first, *count = b.count;
  double* out = b.out;
  const std::size_t nt = b.n_targets, nn = b.n_neighbours;
  const double beta = b.beta, alpha_u = b.conduction_alpha;
  const Launch l = launch(kForce, nt);
  const bool gravity = i.gravity_term && j.gravity_term;
  // Without adaptive softening the gravity terms (and without the conduction switch its
  // coefficients) are zeros on the host side of the map.
  std::vector<double> zeros_t(nt, 0.0), zeros_n(nn, 0.0);
  const double *gi = gravity ? i.gravity_term : zeros_t.data(), *gj = gravity ? j.gravity_term : zeros_n.data();
  const double *iad = kSwitched && i.conduction_alpha ? i.conduction_alpha : zeros_t.data(),
               *jad = kSwitched && j.conduction_alpha ? j.conduction_alpha : zeros_n.data();
  const double *ix = i.x, *iy = i.y, *iz = i.z, *ivx = i.vx, *ivy = i.vy, *ivz = i.vz, *ih = i.h_inv,
               *ipt = i.pressure_term, *irho = i.rho, *ip = i.pressure, *ic = i.sound_speed, *ivisc = i.viscosity,
               *iu = i.u;
  const double *jx = j.x, *jy = j.y, *jz = j.z, *jvx = j.vx, *jvy = j.vy, *jvz = j.vz, *jm = j.m, *jh = j.h_inv,
               *jpt = j.pressure_term, *jrho = j.rho, *jp = j.pressure, *jc = j.sound_speed, *jvisc = j.viscosity,
               *ju = j.u, *jbin = j.bin;
#pragma omp target teams distribute parallel for if(target : l.dev) device(l.dn) if(parallel : l.dev) map(to : self[0:nt], first[0:nt], count[0:nt], ix[0:nt],          \
                                                          iy[0:nt], iz[0:nt], ivx[0:nt], ivy[0:nt], ivz[0:nt],      \
                                                          ih[0:nt], ipt[0:nt], irho[0:nt], ip[0:nt], ic[0:nt],      \
                                                          ivisc[0:nt], iu[0:nt], gi[0:nt], iad[0:nt], jx[0:nn],     \
                                                          jy[0:nn], jz[0:nn], jvx[0:nn], jvy[0:nn], jvz[0:nn],      \
                                                          jm[0:nn], jh[0:nn], jpt[0:nn], jrho[0:nn], jp[0:nn],      \
                                                          jc[0:nn], jvisc[0:nn], ju[0:nn], jbin[0:nn], gj[0:nn],    \
                                                          jad[0:nn])                                                \
    map(tofrom : out[0:S * nt])
  for (std::size_t t = 0; t < nt; ++t) {
    hydro::ForceParticle<O> pi{ih[t], ipt[t], irho[t], ip[t], ic[t], ivisc[t], iu[t], iad[t], gi[t]};
    const double Hi = K::support_factor / ih[t];
    double a[4] = {0, 0, 0, 0}, v_sig = out[S * t + 4], min_bin = out[S * t + 5];
    double laplace_u = 0, viscosity_max = out[S * t + 7];
    for (std::uint32_t k = first[t]; k < first[t] + count[t]; ++k) {
      if (std::int64_t(k) == self[t]) continue;
      const double dx = ix[t] - jx[k], dy = iy[t] - jy[k], dz = iz[t] - jz[k];
      const double r2 = dx * dx + dy * dy + dz * dz;
      const double Hj = K::support_factor / jh[k], H = Hi > Hj ? Hi : Hj;
      if (!(r2 < H * H)) continue;
      hydro::ForceParticle<O> pj{jh[k], jpt[k], jrho[k], jp[k], jc[k], jvisc[k], ju[k], jad[k], gj[k]};
      const auto f = hydro::force_pair<K, C, O>(dx, dy, dz, ivx[t] - jvx[k], ivy[t] - jvy[k], ivz[t] - jvz[k], r2,
                                                pi, pj, beta, alpha_u, true);
      a[0] -= jm[k] * f.acc * dx, a[1] -= jm[k] * f.acc * dy, a[2] -= jm[k] * f.acc * dz;
      a[3] += jm[k] * f.du_i_unit;
      v_sig = v_sig > f.v_signal ? v_sig : f.v_signal;
      min_bin = min_bin < jbin[k] ? min_bin : jbin[k];
      if constexpr (kSwitched) {
        laplace_u += jm[k] * f.laplace_u_i_unit;
        viscosity_max = viscosity_max > jvisc[k] ? viscosity_max : jvisc[k];
      }
    }
    for (int q = 0; q < 4; ++q) out[S * t + q] += a[q];
    out[S * t + 4] = v_sig, out[S * t + 5] = min_bin;
    out[S * t + 6] += laplace_u, out[S * t + 7] = viscosity_max;
  }
}

}  // namespace

void gravity_m2p(const M2PBatch& b) {
  if (b.n_targets == 0) return;
  gravity::dispatch_order(b.order, [&](auto p) { m2p_loop<decltype(p)::value>(b); });
}

void sph_force(const ForceBatch& b) {
  if (b.n_targets == 0) return;
  hydro::dispatch_kernel(b.kernel, b.dim, [&](auto k) {
    hydro::dispatch_conduction(b.conduction, [&](auto c) { force_loop<decltype(k), decltype(c)::value>(b); });
  });
}

void gravity_p2p(const P2PBatch<double>& b) { p2p_any(b); }
void gravity_p2p(const P2PBatch<float>& b) { p2p_any(b); }

void sph_density(const DensityBatch& b) {
  if (b.n_targets == 0) return;
  hydro::dispatch_kernel(b.kernel, b.dim, [&](auto k) { density_loop<decltype(k)>(b); });
}

}  // namespace banyan::offload
