// The OpenMP target back end of the interaction loops: the pair formulas of the scalar reference
// (gravity/p2p.h, hydro/sph_interactions.h, instantiated on ScalarOps<T> inside `declare target`)
// as `target teams distribute parallel for` loops over batches. A batch holds many target
// groups, each with its own range of sources (the interaction lists of many leaves gathered into
// one launch, as ChaNGa and Bonsai batch theirs): the teams take the targets, each target loops
// over its group's sources. Without a device (or in a build without -DBANYAN_OFFLOAD) the same
// loops run on the host.
//
// Where the loops run is the run's choice (Offload:mode, configure()): on the CPU back ends
// (simd/, scalar: these loops unused), on the device, or these loops on the host (host: the
// offload path checked without a device). The SPH density and force tasks and the gravity walk
// of a leaf hand their batch here when takes() says so (at least Offload:min_batch targets).
// Launches are synchronous and map the batch's arrays at each launch; device-resident particle
// data, nowait launches completed by the scheduler and the split of work by measured cost are
// still to come (README, Limitations).
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include "gravity/multipole.h"
#include "gravity/softening.h"
#include "hydro/kernels.h"
#include "hydro/sph_interactions.h"

namespace banyan::offload {

/// Devices OpenMP target offload sees (omp_get_num_devices(); 0 in a build without offload
/// targets, and where none is seen: the loops run on the host).
int device_count();
/// The offload targets this build was compiled for ("none" or e.g. "nvptx-none").
std::string build_targets();

/// Where the interaction loops of a run go: the CPU back ends (these loops unused), these loops
/// on the host (no device: the offload path itself checked), or these loops on a device.
enum class Placement { cpu, host, device };
struct Runtime {
  Placement placement = Placement::cpu;
  int device = 0;                ///< OpenMP device number (Placement::device)
  std::size_t min_batch = 32;    ///< batches of fewer targets stay on the CPU back ends
};
/// Sets the run's placement (the engine, from Offload:mode / device / min_batch) and zeroes the
/// counters.
void configure(const Runtime& r);
const Runtime& runtime();
/// Whether a batch of n_targets goes to these loops (else it stays on the CPU back end; counted).
bool takes(std::size_t n_targets);
/// "cpu", "host" or "device N".
std::string placement_name();

/// What the loops ran since configure(): per kernel, launches and targets; and the batches that
/// stayed on the CPU for being below min_batch.
struct Counters {
  std::uint64_t launches[4] = {0, 0, 0, 0}, targets[4] = {0, 0, 0, 0}, kept = 0;
};
enum Loop { kDensity = 0, kForce = 1, kP2P = 2, kM2P = 3 };
Counters counters();
/// One line for run.log: where the loops ran and how much (c: these counters, or summed over
/// ranks).
std::string summary(const Counters& c);

/// Gravity P2P of a batch: target t belongs to group target_group[t], whose sources are
/// source_first[g] .. source_first[g] + source_count[g] - 1 of the source arrays (their
/// positions in the targets' frame: periodic images applied by the caller). Softening as
/// gravity::p2p (kernel `softening`, length h, 1/h). Accumulates (+=) into ax, ay, az, pot.
template <class T>
struct P2PBatch {
  const T *tx, *ty, *tz;
  std::size_t n_targets;
  const std::uint32_t* target_group;
  const T *sx, *sy, *sz, *sm;
  std::size_t n_sources;
  const std::uint32_t *source_first, *source_count;
  std::size_t n_groups;
  gravity::SofteningKind softening;
  double h, h_inv;
  T *ax, *ay, *az, *pot;
};
void gravity_p2p(const P2PBatch<double>& b);
void gravity_p2p(const P2PBatch<float>& b);

/// Doubles of one multipole's record in M2PBatch::multipoles for order p: mass, centre, the
/// traceless moments of ranks 0..p (gravity::Multipole::traceless's layout).
constexpr int m2p_record_size(int order) { return 4 + gravity::moment_count(order); }

/// Gravity M2P of a batch (open boxes, double): target t of group target_group[t] takes the
/// multipoles multipole_first[g] .. + multipole_count[g] - 1 of `multipoles` (records of
/// m2p_record_size(order) doubles, order `order`, gravity::m2p). Accumulates (+=).
struct M2PBatch {
  const double *tx, *ty, *tz;
  std::size_t n_targets;
  const std::uint32_t* target_group;
  const double* multipoles;
  std::size_t n_multipoles;
  const std::uint32_t *multipole_first, *multipole_count;
  std::size_t n_groups;
  int order;
  double *ax, *ay, *az, *pot;
};
void gravity_m2p(const M2PBatch& b);

/// SPH density sums of a batch (hydro::density_pair, i side): target t at (x, v) with 1/h over
/// the neighbours first[t] .. first[t] + count[t] - 1 of the neighbour arrays, entry self[t]
/// (or -1) skipped, pairs within the support; out[6 t + k] += {rho, drho/dh, div v sum, curl
/// x, y, z sums}[k].
struct DensityBatch {
  const double *tx, *ty, *tz, *tvx, *tvy, *tvz, *h_inv;
  const std::int64_t* self;
  const std::uint32_t *first, *count;
  std::size_t n_targets;
  const double *x, *y, *z, *vx, *vy, *vz, *m;
  std::size_t n_neighbours;
  hydro::Kernel kernel;
  int dim;
  double* out;
};
void sph_density(const DensityBatch& b);

/// One particle's values in the SPH force loop (hydro::ForceParticle plus position, velocity,
/// mass and time bin), as arrays.
struct ForceArrays {
  const double *x, *y, *z, *vx, *vy, *vz, *m, *h_inv, *pressure_term, *rho, *pressure, *sound_speed, *viscosity,
      *u, *gravity_term, *bin;
  const double* conduction_alpha = nullptr;  ///< Conduction::switched: alpha_D
};
/// Entries per target in ForceBatch::out.
inline constexpr std::size_t kForceOutputs = 8;
/// SPH force loop of a batch (hydro::force_pair, i side; viscosity, the artificial conduction
/// `conduction`, the signal velocity and the smallest neighbour bin): target t (of `targets`)
/// over the neighbours first[t] .. + count[t] - 1 (of `neighbours`), entry self[t] skipped,
/// pairs within max(H_i, H_j). out[kForceOutputs t + k] += {a_x, a_y, a_z, du/dt} (k < 4), max /
/// min into {v_signal, min_bin} at k = 4, 5 (out holds their incoming values); with
/// Conduction::switched += the laplace u sum at k = 6 and max with the largest neighbour
/// viscosity at k = 7.
struct ForceBatch {
  ForceArrays targets;
  const std::int64_t* self;
  const std::uint32_t *first, *count;
  std::size_t n_targets;
  ForceArrays neighbours;
  std::size_t n_neighbours;
  hydro::Kernel kernel;
  int dim;
  hydro::Conduction conduction;
  double beta, conduction_alpha;
  double* out;
};
void sph_force(const ForceBatch& b);

}  // namespace banyan::offload
