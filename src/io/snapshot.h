// Snapshots and initial conditions in the GADGET/SWIFT HDF5 layout: /Header, /Units, /Code,
// /Parameters, /PartType0 (gas), /PartType1 (collisionless). yt loads them as GADGET-HDF5.
//
// SmoothingLength conventions. Banyan's h is SWIFT's (kernel support radius H = gamma_K h,
// hydro/kernels.h). Snapshots hold GADGET's convention, SmoothingLength = H, which yt's
// GADGET-HDF5 frontend (the one yt.load picks for them) takes for the support radius; /Code
// says so ("SmoothingLength convention" = "support radius", "Kernel support over h" = gamma_K).
// IC files that Banyan writes hold h ("SmoothingLength convention" = "h"), as SWIFT's do.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <string>

#include "io/parallel_layout.h"
#include "particles/particle_store.h"
#include "scene/scene.h"

namespace banyan::io {

class BackgroundCommit;  // io/atomic_file.h

/// What a snapshot records beside the particles.
struct SnapshotInfo {
  double time = 0;
  long long step = 0;
  int output_index = 0;
  std::string simd_target;  ///< SIMD target that ran (provenance)
  std::string offload;      ///< where the offload loops ran (Offload:mode): "cpu", "host", "device N (target)"
  std::string kernel;       ///< SPH kernel name, empty without hydro
  /// gamma_K = H / h of the kernel: the snapshot's SmoothingLength is gamma_K h (0: no kernel
  /// known, SmoothingLength is then h).
  double kernel_support_factor = 0;
  /// Every field the particles carry, not only the snapshot's (a dump for debugging).
  bool all_fields = false;
};

/// Values of a double field written instead of the store's, block by block (the engine's
/// particles predicted to the output time, computed a block at a time rather than for a copy of
/// the particles): fills `out` with rows [first, first + rows) of the field of `species`,
/// component-major (component c at out + c rows), and returns true; false: the store's values
/// are written.
using FieldSource =
    std::function<bool(int species, particles::Field field, std::size_t first, std::size_t rows, double* out)>;

/// Writes a snapshot atomically; with `xdmf`, also its vertex lists (/XdmfTopology), its .xmf
/// sidecar and, for a file named BASE_NNNN.hdf5, the run's time series BASEs.xmf. `source`, if
/// set, gives the values of the double fields it accepts. With `commit`, the flush to disk and
/// the rename into place run there (BackgroundCommit): the file is complete, closed and
/// described by its sidecar and the series when this returns, and in place once `commit` has
/// finished; without, in place when this returns.
void write_snapshot(const std::filesystem::path& file, const scene::Scene& scene,
                    const particles::Particles& particles, const SnapshotInfo& info, bool xdmf,
                    const FieldSource& source = {}, BackgroundCommit* commit = nullptr);

/// The same file written by the ranks of `layout.comm` together, each passing its own particles
/// and where they go (layout_by_top_cell): the datasets are created with the layout's totals
/// and each rank writes its segments, collectively with the MPI-IO driver; the attributes are
/// rank 0's `info` and the scene (which every rank must hold the same); rank 0 renames the file
/// into place and writes the XDMF sidecar and series once it is closed. Collective over
/// layout.comm. The file is the one write_snapshot() writes from all the particles in file
/// order (h5diff finds no difference); with MPI_COMM_NULL or one rank it is that very file,
/// byte for byte. A layout that does not write every row once (or that some rank's particles
/// do not match) throws std::invalid_argument on every rank before the file is created.
void write_snapshot(const std::filesystem::path& file, const scene::Scene& scene,
                    const particles::Particles& particles, const SnapshotInfo& info, bool xdmf,
                    const SnapshotLayout& layout, const FieldSource& source = {},
                    BackgroundCommit* commit = nullptr);

/// What an IC file's SmoothingLength holds, and how the reader told.
enum class SmoothingLengthConvention {
  h,               ///< SWIFT's h (SWIFT files, Banyan's IC files)
  support_radius,  ///< the kernel's support radius H (GADGET files, Banyan's snapshots)
};

/// What an IC file says beside its particles.
struct IcFileHeader {
  std::array<double, 3> box_size{0, 0, 0};
  bool has_box = false;
  int dimension = 0;  ///< 0 when the file does not say
  bool entropy_flag = false;
  double time = 0;
  SmoothingLengthConvention smoothing_length_convention = SmoothingLengthConvention::h;
  /// H / h the file's SmoothingLength was divided by (1 for the h convention).
  double smoothing_length_divisor = 1;
  /// How the convention was decided, e.g. "/Code SmoothingLength convention" or "GADGET file".
  std::string smoothing_length_origin;
};

/// Reads initial conditions (SWIFT/GADGET layout, singular or plural dataset names) into
/// `particles`, whose stores already hold the fields the scene needs. Checks shapes, NaN/Inf,
/// masses and smoothing lengths > 0, unique IDs. Throws InputError naming dataset and particle.
/// SmoothingLength becomes Banyan's h: files with /Code "SmoothingLength convention" (Banyan's)
/// are converted with their own "Kernel support over h"; SWIFT files (a /Header Code or /Code
/// Code "SWIFT", a /Header Dimension, SWIFT's /Units names, or a SWIFT scheme group) hold h;
/// other files are GADGET's and hold the support radius, divided by `kernel_support_over_h`
/// (the running kernel's gamma_K; 0 refuses such a file when the gas needs smoothing lengths).
IcFileHeader read_initial_conditions(const std::filesystem::path& file, particles::Particles& particles,
                                     double kernel_support_over_h = 0);

/// What one rank read of an IC file: the header (as read_initial_conditions returns it), and per
/// species the particles in the file and this rank's first row.
struct IcSlab {
  IcFileHeader header;
  std::array<std::uint64_t, particles::kSpeciesCount> first{}, total{};
};

/// This rank's slab of each species of an IC file, rows [N r / P, N (r + 1) / P) of the P ranks
/// of `comm` (domain::slab_range), read independently by each rank, then checked and converted
/// as read_initial_conditions does (the same code): the slabs of all ranks together are its
/// result, bit for bit (IDs a species lacks are numbered by file index). Collective over `comm`:
/// a fault any rank finds throws on every rank, the InputError of the lowest such rank (naming
/// the file, dataset and file index of the particle); duplicate IDs are found across ranks
/// (domain::check_ids). The slabs then go to their owners (domain::distribute_initial_conditions).
IcSlab read_initial_conditions_slab(const std::filesystem::path& file, particles::Particles& particles,
                                    double kernel_support_over_h, MPI_Comm comm);

/// Writes an initial-conditions file in the SWIFT layout (what `banyan ic` produces).
void write_initial_conditions(const std::filesystem::path& file, const particles::Particles& particles,
                              const std::array<double, 3>& box_size, int dimension);

}  // namespace banyan::io
