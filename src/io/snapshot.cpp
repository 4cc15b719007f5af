// Snapshots and initial conditions in the GADGET/SWIFT HDF5 layout: writing (reading is
// snapshot_read.cpp).
//
// Choices this file makes (see also the doc comments in snapshot.h):
//  - BoxSize is a scalar when the box is cubic over the used dimensions (GADGET's convention,
//    and what yt 4.1's GADGET-HDF5 frontend requires: it compares BoxSize with 0 in an `if`,
//    which a 3-vector makes fail), and 3 doubles otherwise (SWIFT's convention; yt then needs
//    bounding_box=). The reader accepts both.
//  - Empty species are not written (no PartTypeN group), as GADGET does; NumPart_* say 0.
//  - Header counts: NumPart_ThisFile as 64-bit integers, NumPart_Total and
//    NumPart_Total_HighWord as the low and high 32 bits (GADGET's and SWIFT's convention).
//  - Code = "Banyan" in /Header: yt takes files whose Code is "SWIFT" for SWIFT outputs, so
//    this keeps yt on its GADGET-HDF5 frontend. HubbleParam = 1, Omega0 = OmegaLambda = 0 make
//    yt treat the run as non-cosmological (physical cm, g, cm/s).
//  - Reading: NumPart_ThisFile (or NumPart_Total + NumPart_Total_HighWord) gives the counts;
//    single-file ICs only; particles of GADGET types 2-5 are refused rather than dropped.
//  - Missing ParticleIDs are generated (SWIFT refuses such files): a species without them is
//    numbered from one past the largest ID in the file, so IDs stay unique.
//  - Flag_Entropy_ICs = 1 with gas is refused: converting entropy to internal energy needs the
//    density and the equation of state, which the reader does not have.
//  - The /Units group of an IC file is not used: values are taken as the scene's internal units.
//  - Snapshot datasets are in GADGET's units (1e10 Msun, kpc, km/s) unless Snapshots:units is
//    "internal": yt 4.1's GADGET-HDF5 reader ignores /Units and assumes GADGET's units, so
//    yt.load() then gets every quantity right. With the default internal units (GADGET's) the
//    conversion is the identity and the values are written bit for bit.
//  - BoxSize = 0 (GADGET's non-periodic runs) reads as "no box" (has_box = false).
//  - Masses come from MassTable[type] when the dataset is absent and the entry is > 0.
//  - Whatever species are in the file are read; a store reads only the fields it has.
//  - SmoothingLength: snapshots hold the kernel's support radius H = gamma_K h (GADGET's
//    convention, what yt's GADGET-HDF5 frontend assumes: with SWIFT's h its SPH projections show
//    the particle lattice); IC files Banyan writes hold h (SWIFT's convention, what SWIFT reads).
//    /Code records which ("SmoothingLength convention": "support radius" or "h") and gamma_K
//    ("Kernel support over h"). The reader converts back with the file's own gamma_K, so a
//    snapshot read as ICs gives the run's h to rounding, whatever kernel reads it.
//  - Files without that attribute: SWIFT's (h) are told by a "SWIFT" Code in /Header or /Code,
//    a /Header Dimension (GADGET has none), SWIFT's /Units names or a SWIFT scheme group;
//    anything else is taken as GADGET's (support radius, divided by the running kernel's
//    gamma_K). yt's SWIFT frontend does the same for SWIFT snapshots.
//  - Many ranks (io/parallel_layout.h): one writer for both cases, the rows a process writes
//    being the only difference (one process: one segment of everything, written in blocks of
//    kBlockRows rows exactly as before). Attributes and dataset creation are collective in parallel
//    HDF5, so every rank writes rank 0's SnapshotInfo and the ranks' scene and field lists are
//    compared by digest first; the layout is checked (every row written once) before the file
//    exists, and each collective write tells every rank whether some rank failed, so that a
//    failure ends every rank at the same call. Initial conditions are read by each rank
//    independently (HDF5's default driver, its slab's rows); their checks are agreed between
//    ranks phase by phase, so every rank throws the same InputError.
#include "io/snapshot.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <limits>
#include <optional>
#include <sstream>
#include <stdexcept>
#include <string_view>
#include <type_traits>
#include <vector>

#include "base/error.h"
#include "base/mpi.h"
#include "build_info.h"
#include "domain/exchange.h"
#include "io/atomic_file.h"
#include "io/hdf5_file.h"
#include "io/snapshot_format.h"
#include "io/xdmf.h"

namespace banyan::io {
namespace {

using namespace detail;
using mpi::agreed;

/// 64-bit FNV-1a of `text`: a digest to compare what ranks hold without sending it.
std::uint64_t digest(std::string_view text) {
  std::uint64_t h = 0xcbf29ce484222325ULL;
  for (unsigned char c : text) h = (h ^ c) * 0x100000001b3ULL;
  return h;
}

/// Throws std::invalid_argument on every rank when the ranks' `text` differ.
void require_same_on_every_rank(const std::string& text, const std::string& what, MPI_Comm comm) {
  const std::uint64_t mine[2] = {digest(text), ~digest(text)};
  std::uint64_t all[2] = {0, 0};
  MPI_Allreduce(mine, all, 2, MPI_UINT64_T, MPI_MAX, comm);
  if (all[0] != ~all[1]) throw std::invalid_argument("the ranks disagree on " + what);
}

/// Writes a file under a temporary name and renames it into place once complete; on failure
/// the temporary file is removed and the previous file stays. With a communicator the file is
/// created with the MPI-IO driver by every rank (`body` is then collective) under rank 0's
/// temporary name, and rank 0 renames it. `in_place` false: the file stays under its
/// temporary name, which is returned (rank 0's), for the caller to commit.
template <class Body>
std::filesystem::path write_atomically(const std::filesystem::path& file, MPI_Comm comm, Body&& body,
                                       bool in_place = true) {
  const bool lead = rank_in(comm) == 0;
  std::string tmp = lead ? temporary_name(file).string() : std::string();
  if (comm != MPI_COMM_NULL) mpi::broadcast_string(tmp, 0, comm);
  try {
    H5File out = comm == MPI_COMM_NULL ? H5File::create(tmp) : H5File::create_parallel(tmp, comm);
    body(out);
    out.close();
  } catch (...) {
    std::error_code ec;
    if (lead) std::filesystem::remove(tmp, ec);
    throw;
  }
  if (in_place) agreed(comm, [&] {
      if (lead) commit_file(tmp, file);
    });
  return tmp;
}

template <class Body>
void write_atomically(const std::filesystem::path& file, Body&& body) {
  write_atomically(file, MPI_COMM_NULL, std::forward<Body>(body));
}

// ---------------------------------------------------------------------------------------------
// Which rows each rank writes

/// One species of one rank: its segments in file order, and how many writes of at most
/// rows_per_write rows every rank makes per dataset (the most any rank needs).
struct SpeciesPlan {
  std::uint64_t total = 0;  ///< rows of the datasets
  std::vector<FileSegment> segments;
  std::uint64_t local = 0;  ///< rows this rank writes
  std::uint64_t rows_per_write = kBlockRows;
  std::uint64_t writes = 0;
};
using WritePlan = std::array<SpeciesPlan, particles::kSpeciesCount>;

/// What is wrong with this rank's segments of one species (empty when nothing): segments in
/// increasing file order within [0, total), covering each local particle once.
std::string segment_error(const std::vector<FileSegment>& segments, std::uint64_t total, std::uint64_t size,
                          int species) {
  const std::string where = group_name(species) + ": ";
  std::uint64_t end = 0, sum = 0;
  std::vector<std::pair<std::uint64_t, std::uint64_t>> local;  // (local_first, count)
  for (const FileSegment& g : segments) {
    const std::string text = "segment (file " + std::to_string(g.file_first) + ", count " +
                             std::to_string(g.count) + ", local " + std::to_string(g.local_first) + ")";
    if (g.file_first < end) return where + text + " overlaps or precedes the one before";
    if (g.count > total || g.file_first > total - g.count)
      return where + text + " goes past the " + std::to_string(total) + " rows of the file";
    if (g.count > size || g.local_first > size - g.count)
      return where + text + " goes past the " + std::to_string(size) + " particles of the rank";
    end = g.file_first + g.count;
    sum += g.count;
    if (g.count > 0) local.emplace_back(g.local_first, g.count);
  }
  if (sum != size)
    return where + "the segments hold " + std::to_string(sum) + " particles, the rank has " +
           std::to_string(size);
  std::sort(local.begin(), local.end());
  for (std::size_t k = 1; k < local.size(); ++k)
    if (local[k].first < local[k - 1].first + local[k - 1].second)
      return where + "two segments hold local particle " + std::to_string(local[k].first);
  return {};
}

/// The plan of a layout, checked (else std::invalid_argument on every rank): each rank's
/// segments as segment_error() wants, the same totals on every rank, and all ranks' segments
/// tiling every row of the file exactly once (checked on rank 0).
WritePlan plan_of(const SnapshotLayout& layout, const Particles& particles, MPI_Comm comm) {
  constexpr int S = particles::kSpeciesCount;
  WritePlan plan;
  const std::uint64_t per_write = layout.max_rows_per_write > 0 ? layout.max_rows_per_write : kBlockRows;
  std::string error;
  for (int s = 0; s < S && error.empty(); ++s) {
    SpeciesPlan& p = plan[s];
    p.total = layout.total[s];
    p.rows_per_write = per_write;
    for (const FileSegment& g : layout.segments[s])
      if (g.count > 0) p.segments.push_back(g);
    p.local = particles.species[s].size();
    p.writes = (p.local + per_write - 1) / per_write;
    error = segment_error(p.segments, p.total, p.local, s);
  }
  if (comm == MPI_COMM_NULL) {  // one process writes every row
    for (int s = 0; s < S && error.empty(); ++s)
      if (plan[s].local != plan[s].total)
        error = group_name(s) + " has " + std::to_string(plan[s].total) + " rows but the process holds " +
                std::to_string(plan[s].local) + " particles";
    if (!error.empty()) throw std::invalid_argument("snapshot layout: " + error);
    return plan;
  }
  const int rank = rank_in(comm);
  agreed(comm, [&] {
    if (!error.empty())
      throw std::invalid_argument("snapshot layout, rank " + std::to_string(rank) + ": " + error);
  });
  // Totals: the same everywhere (max of t and of ~t), and the sum of the ranks' particles.
  std::array<std::uint64_t, 3 * S> mine{}, most{};
  std::array<std::uint64_t, S> sum{}, local{};
  for (int s = 0; s < S; ++s) {
    mine[s] = plan[s].total, mine[S + s] = ~plan[s].total, mine[2 * S + s] = plan[s].writes;
    local[s] = plan[s].local;
  }
  MPI_Allreduce(mine.data(), most.data(), 3 * S, MPI_UINT64_T, MPI_MAX, comm);
  MPI_Allreduce(local.data(), sum.data(), S, MPI_UINT64_T, MPI_SUM, comm);
  for (int s = 0; s < S; ++s) {
    if (most[s] != ~most[S + s])
      throw std::invalid_argument("snapshot layout: the ranks give different totals for " + group_name(s));
    if (sum[s] != plan[s].total)
      throw std::invalid_argument("snapshot layout: " + group_name(s) + " has " +
                                  std::to_string(plan[s].total) + " rows but the ranks hold " +
                                  std::to_string(sum[s]) + " particles");
    plan[s].writes = most[2 * S + s];
  }
  // Every row written once: the ranks' segments, gathered on rank 0, tile [0, total).
  const int size = ranks_in(comm);
  for (int s = 0; s < S; ++s) {
    std::vector<std::uint64_t> pairs;
    for (const FileSegment& g : plan[s].segments) pairs.insert(pairs.end(), {g.file_first, g.count});
    const int n = int(pairs.size());
    std::vector<int> counts(rank == 0 ? size : 0), starts(rank == 0 ? size : 0);
    MPI_Gather(&n, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, comm);
    std::vector<std::uint64_t> all;
    if (rank == 0) {
      long long at = 0;
      for (int r = 0; r < size; ++r) starts[r] = int(at), at += counts[r];
      all.resize(std::size_t(at));
    }
    MPI_Gatherv(pairs.data(), n, MPI_UINT64_T, all.data(), counts.data(), starts.data(), MPI_UINT64_T, 0,
                comm);
    agreed(comm, [&] {
      if (rank != 0) return;
      std::vector<std::pair<std::uint64_t, std::uint64_t>> segments;
      for (std::size_t k = 0; k < all.size(); k += 2) segments.emplace_back(all[k], all[k + 1]);
      std::sort(segments.begin(), segments.end());
      std::uint64_t end = 0;
      for (const auto& [first, count] : segments) {
        if (first != end)
          throw std::invalid_argument(
              "snapshot layout: " + group_name(s) + " rows " + std::to_string(std::min(first, end)) + ".." +
              std::to_string(std::max(first, end)) +
              (first > end ? " are written by no rank" : " are written by two ranks"));
        end = first + count;
      }
    });
  }
  return plan;
}

/// Writes this rank's rows of `ds` in plan.writes writes (the same number on every rank) of at
/// most rows_per_write rows: fill(local_first, rows, out, file_first) puts the row-major values
/// of local particles [local_first, local_first + rows) in `out`; they go to rows
/// [file_first, file_first + rows). One process writing everything writes blocks of
/// rows_per_write rows in order.
template <class T, class Fill>
void write_planned(H5Dataset& ds, const SpeciesPlan& plan, std::size_t comps, Fill&& fill) {
  const std::uint64_t per_write = plan.rows_per_write;
  std::vector<T> buffer(std::size_t(std::min(plan.local, per_write)) * comps);
  std::vector<RowBlock> blocks;
  std::size_t next = 0;    // segment being written
  std::uint64_t done = 0;  // its rows written so far
  for (std::uint64_t w = 0; w < plan.writes; ++w) {
    blocks.clear();
    std::uint64_t filled = 0;
    while (filled < per_write && next < plan.segments.size()) {
      const FileSegment& g = plan.segments[next];
      const std::uint64_t rows = std::min(per_write - filled, g.count - done);
      fill(std::size_t(g.local_first + done), std::size_t(rows), buffer.data() + filled * comps,
           g.file_first + done);
      if (!blocks.empty() && blocks.back().first + blocks.back().count == g.file_first + done)
        blocks.back().count += rows;
      else
        blocks.push_back({g.file_first + done, rows});
      filled += rows;
      done += rows;
      if (done == g.count) ++next, done = 0;
    }
    ds.write_row_blocks(std::span<const RowBlock>(blocks), buffer.data());
  }
}

// ---------------------------------------------------------------------------------------------
// Writing

/// Particle counts of the file's six types: gas, collisionless, then zeros.
Counts counts_of(const Particles& p) {
  Counts n{};
  for (int s = 0; s < particles::kSpeciesCount; ++s) n[s] = p.species[s].size();
  return n;
}

/// BoxSize: a scalar for a cubic box (over the used dimensions), else the three sides.
void write_box_size(H5Group& header, const std::array<double, 3>& box, int dimension) {
  bool cubic = true;
  for (int d = 1; d < dimension; ++d) cubic = cubic && box[d] == box[0];
  if (cubic)
    header.write_attribute("BoxSize", box[0]);
  else
    header.write_array_attribute("BoxSize", std::span<const double>(box));
}

/// /Header: GADGET's attributes plus the cosmology values yt's GADGET frontend reads.
H5Group write_header(H5File& f, const std::array<double, 3>& box, int dimension, double time,
                     const Counts& n) {
  H5Group h = f.create_group("Header");
  write_box_size(h, box, dimension);
  std::array<std::int64_t, kGadgetTypes> this_file{};
  std::array<std::uint32_t, kGadgetTypes> low{}, high{};
  for (int t = 0; t < kGadgetTypes; ++t) {
    this_file[t] = static_cast<std::int64_t>(n[t]);
    low[t] = static_cast<std::uint32_t>(n[t] & 0xffffffffu);
    high[t] = static_cast<std::uint32_t>(n[t] >> 32);
  }
  h.write_array_attribute("NumPart_ThisFile", std::span<const std::int64_t>(this_file));
  h.write_array_attribute("NumPart_Total", std::span<const std::uint32_t>(low));
  h.write_array_attribute("NumPart_Total_HighWord", std::span<const std::uint32_t>(high));
  const std::array<double, kGadgetTypes> mass_table{};  // per-particle masses
  h.write_array_attribute("MassTable", std::span<const double>(mass_table));
  h.write_attribute("Time", time);
  h.write_attribute("Redshift", 0.0);
  for (const char* flag : {"Flag_Entropy_ICs", "Flag_Cooling", "Flag_Sfr", "Flag_Feedback"})
    h.write_attribute(flag, std::int32_t{0});
  h.write_attribute("NumFilesPerSnapshot", std::int32_t{1});
  h.write_attribute("Dimension", std::int32_t(dimension));
  h.write_attribute("Code", "Banyan");
  h.write_attribute("HubbleParam", 1.0);
  h.write_attribute("Omega0", 0.0);
  h.write_attribute("OmegaLambda", 0.0);
  h.write_attribute("OmegaBaryon", 0.0);
  h.write_attribute("ComovingIntegrationOn", std::int32_t{0});
  return h;
}

/// Factor from internal units to `out` units of a quantity with exponents `e` (exactly 1 when
/// the systems are equal, so such snapshots hold the internal values bit for bit).
double unit_scale(const scene::UnitSystem& internal, const scene::UnitSystem& out,
                  const scene::UnitExponents& e) {
  const double a = internal.conversion_to_cgs(e), b = out.conversion_to_cgs(e);
  return a == b ? 1.0 : a / b;
}

/// The units of the snapshot datasets (Snapshots:units).
scene::UnitSystem output_units(const scene::Scene& scene) {
  if (scene.params.get_string("Snapshots", "units") == "internal") return scene.units;
  scene::UnitSystem u;  // GADGET's: 1e10 Msun, 1 kpc, 1 km/s (Springel 2005)
  u.mass_in_cgs = 1e10 * scene::cgs::solar_mass;
  u.length_in_cgs = 1e3 * scene::cgs::parsec;
  u.velocity_in_cgs = 1e5;
  u.current_in_cgs = scene.units.current_in_cgs;
  u.temperature_in_cgs = scene.units.temperature_in_cgs;
  return u;
}

/// /Units under GADGET's names (yt's unit_base) and SWIFT's names.
void write_units(H5File& f, const scene::UnitSystem& u) {
  H5Group g = f.create_group("Units");
  g.write_attribute("UnitLength_in_cm", u.length_in_cgs);
  g.write_attribute("UnitMass_in_g", u.mass_in_cgs);
  g.write_attribute("UnitTime_in_s", u.time_in_cgs());
  g.write_attribute("UnitVelocity_in_cm_per_s", u.velocity_in_cgs);
  g.write_attribute("UnitEnergy_in_cgs", u.energy_in_cgs());
  g.write_attribute("Unit mass in cgs (U_M)", u.mass_in_cgs);
  g.write_attribute("Unit length in cgs (U_L)", u.length_in_cgs);
  g.write_attribute("Unit time in cgs (U_t)", u.time_in_cgs());
  g.write_attribute("Unit current in cgs (U_I)", u.current_in_cgs);
  g.write_attribute("Unit temperature in cgs (U_T)", u.temperature_in_cgs);
}

/// /Parameters: one string attribute "Section:key" per parameter, defaults included.
void write_parameters(H5File& f, const scene::Parameters& params) {
  H5Group g = f.create_group("Parameters");
  for (const auto& [key, value] : params.all()) g.write_attribute(key, value);
}

/// `text` without leading and trailing spaces.
std::string_view trimmed(std::string_view text) {
  const auto first = text.find_first_not_of(' ');
  if (first == std::string_view::npos) return {};
  return text.substr(first, text.find_last_not_of(' ') - first + 1);
}

/// The SmoothingLength convention of a file: "support radius" with gamma_K > 0, else "h".
void write_convention(H5Group& code, double support_over_h) {
  const bool support = support_over_h > 0;
  code.write_attribute("SmoothingLength convention", support ? kSupportRadius : kSmoothingLengthH);
  code.write_attribute("Kernel support over h", support ? support_over_h : 0.0);
  code.write_attribute("SmoothingLength description",
                       support ? "SmoothingLength = kernel support radius H (GADGET's convention, what yt's "
                                 "GADGET-HDF5 frontend assumes) = (Kernel support over h) * h, with h "
                                 "SWIFT's smoothing length (twice the kernel's standard deviation)"
                               : "SmoothingLength = h, SWIFT's smoothing length (twice the kernel's standard "
                                 "deviation); the kernel support radius is gamma_K * h");
}

/// /Code: provenance of the build and the run, and the smoothing-length convention.
void write_code(H5File& f, const SnapshotInfo& info) {
  H5Group g = f.create_group("Code");
  g.write_attribute("Code", "Banyan");
  g.write_attribute("Version", BANYAN_VERSION);
  g.write_attribute("GitHash", BANYAN_GIT_HASH);
  g.write_attribute("Compiler", BANYAN_COMPILER);
  g.write_attribute("Flags", trimmed(BANYAN_CXX_FLAGS));
  g.write_attribute("BuildType", BANYAN_BUILD_TYPE);
  g.write_attribute("SimdTarget", info.simd_target);
  g.write_attribute("Offload", info.offload);
  g.write_attribute("Kernel", info.kernel);
  write_convention(g, info.kernel_support_factor);
}

/// "[ g cm^-3 ]": the cgs units of a quantity with exponents `e`.
std::string cgs_expression(const scene::UnitExponents& e) {
  std::ostringstream os;
  os << '[';
  bool any = false;
  auto term = [&](const char* unit, double power) {
    if (power == 0) return;
    os << ' ' << unit;
    if (power != 1) os << '^' << power;
    any = true;
  };
  term("g", e.mass);
  term("cm", e.length);
  term("s", e.time);
  term("K", e.temperature);
  os << (any ? " ]" : " - ]");
  return os.str();
}

/// SWIFT's unit metadata on a dataset: base-unit exponents and the factor to cgs.
void write_unit_attributes(H5Dataset& ds, const FieldInfo& fi, const scene::UnitSystem& units) {
  const auto& e = fi.units;
  ds.write_attribute("U_M exponent", float(e.mass));
  ds.write_attribute("U_L exponent", float(e.length));
  ds.write_attribute("U_t exponent", float(e.time));
  ds.write_attribute("U_I exponent", 0.0f);
  ds.write_attribute("U_T exponent", float(e.temperature));
  ds.write_attribute("h-scale exponent", 0.0f);
  ds.write_attribute("a-scale exponent", 0.0f);
  const double factor = units.conversion_to_cgs(e);
  ds.write_attribute("Conversion factor to CGS (not including cosmology)", factor);
  ds.write_attribute("Conversion factor to physical CGS (including cosmology)", factor);
  ds.write_attribute("Expression for physical CGS units", cgs_expression(e));
  ds.write_attribute("Description", fi.description);
}

/// Writes one field as an N x components row-major dataset (the store is component-major):
/// this rank's rows as `plan` says.
template <class T>
H5Dataset write_field(H5Group& group, int species, const ParticleStore& store, Field f, double scale,
                      const SpeciesPlan& plan, const FieldSource& source) {
  const FieldInfo& fi = particles::info(f);
  const std::size_t comps = fi.components;
  H5Dataset ds = group.create_dataset<T>(fi.name, field_shape(plan.total, fi.components));
  std::vector<T> given;
  write_planned<T>(ds, plan, comps, [&](std::size_t first, std::size_t rows, T* block, std::uint64_t) {
    bool from_source = false;
    if constexpr (std::is_same_v<T, double>) {
      if (source) {
        given.resize(rows * comps);
        from_source = source(species, f, first, rows, given.data());
      }
    }
    for (std::size_t c = 0; c < comps; ++c) {
      const T* src = from_source ? given.data() + c * rows : store.data<T>(f, int(c)) + first;
      if constexpr (std::is_floating_point_v<T>) {
        if (scale != 1) {
          for (std::size_t r = 0; r < rows; ++r) block[r * comps + c] = static_cast<T>(src[r] * scale);
          continue;
        }
      }
      for (std::size_t r = 0; r < rows; ++r) block[r * comps + c] = src[r];
    }
  });
  return ds;
}

/// Writes /PartTypeN with `fields`; with `units`, converted from `internal` to them and with
/// unit attributes; SmoothingLength times `support_over_h` when > 0. Returns its XDMF grid.
XdmfGrid write_species(H5File& f, int species, const ParticleStore& store, const std::vector<Field>& fields,
                       const SpeciesPlan& plan, double support_over_h, const scene::UnitSystem* units,
                       const scene::UnitSystem* internal = nullptr, const FieldSource& source = {}) {
  XdmfGrid grid{group_name(species), std::size_t(plan.total), {}, {}};
  H5Group g = f.create_group(grid.group);
  for (Field field : fields) {
    const FieldInfo& fi = particles::info(field);
    double scale = units && internal ? unit_scale(*internal, *units, fi.units) : 1.0;
    if (field == Field::smoothing_length && support_over_h > 0) scale *= support_over_h;
    H5Dataset ds = visit_type(
        fi.type, [&](auto tag) { return write_field<decltype(tag)>(g, species, store, field, scale, plan, source); });
    if (units) write_unit_attributes(ds, fi, *units);
  }
  return grid;
}

/// /XdmfTopology/PartTypeN = 0, 1, ..., count - 1 (int32, or int64 past 2^31 - 1) for every grid
/// with particles, each rank writing its rows (the value of a row is its index); one process
/// writes every row.
void write_topology(H5File& f, const std::vector<XdmfGrid>& grids,
                    const std::vector<const SpeciesPlan*>& plans) {
  H5Group g = f.create_group(kXdmfTopologyGroup);
  for (std::size_t k = 0; k < grids.size(); ++k) {
    const XdmfGrid& grid = grids[k];
    if (grid.count == 0) continue;
    auto write = [&](auto tag) {
      using T = decltype(tag);
      H5Dataset ds = g.create_dataset<T>(grid.group, {hsize_t(grid.count)});
      write_planned<T>(ds, *plans[k], 1, [](std::size_t, std::size_t rows, T* out, std::uint64_t file_first) {
        for (std::size_t r = 0; r < rows; ++r) out[r] = static_cast<T>(file_first + r);
      });
    };
    if (grid.count - 1 <= std::size_t(std::numeric_limits<std::int32_t>::max()))
      write(std::int32_t{});
    else
      write(std::int64_t{});
  }
}

std::vector<Field> snapshot_fields(const ParticleStore& store) {
  std::vector<Field> out;
  for (Field f : store.fields())
    if (particles::info(f).in_snapshot) out.push_back(f);
  return out;
}

std::vector<Field> ic_fields(const ParticleStore& store) {
  std::vector<Field> out;
  for (Field f : kIcFields)
    if (store.has(f)) out.push_back(f);
  return out;
}

}  // namespace

void write_snapshot(const std::filesystem::path& file, const scene::Scene& scene, const Particles& particles,
                    const SnapshotInfo& info, bool xdmf, const FieldSource& source, BackgroundCommit* commit) {
  write_snapshot(file, scene, particles, info, xdmf, whole_layout(particles), source, commit);
}

void write_snapshot(const std::filesystem::path& file, const scene::Scene& scene, const Particles& particles,
                    const SnapshotInfo& info_given, bool xdmf, const SnapshotLayout& layout,
                    const FieldSource& source, BackgroundCommit* commit) {
  // One rank writes as one process does, with HDF5's default driver: the same bytes.
  const MPI_Comm comm = ranks_in(layout.comm) > 1 ? layout.comm : MPI_COMM_NULL;
  const WritePlan plan = plan_of(layout, particles, comm);
  SnapshotInfo info = info_given;
  if (comm != MPI_COMM_NULL) {
    // Attributes are collective: every rank writes rank 0's info, and the rest must agree.
    MPI_Bcast(&info.time, 1, MPI_DOUBLE, 0, comm);
    MPI_Bcast(&info.step, 1, MPI_LONG_LONG, 0, comm);
    MPI_Bcast(&info.output_index, 1, MPI_INT, 0, comm);
    MPI_Bcast(&info.kernel_support_factor, 1, MPI_DOUBLE, 0, comm);
    int all_fields = info.all_fields;
    MPI_Bcast(&all_fields, 1, MPI_INT, 0, comm);
    info.all_fields = all_fields != 0;
    mpi::broadcast_string(info.simd_target, 0, comm);
    mpi::broadcast_string(info.offload, 0, comm);
    mpi::broadcast_string(info.kernel, 0, comm);
    std::ostringstream held;
    held << scene.dimension << ' ' << number_text(scene.box_size[0]) << ' ' << number_text(scene.box_size[1])
         << ' ' << number_text(scene.box_size[2]) << ' ' << number_text(scene.units.length_in_cgs) << ' '
         << number_text(scene.units.mass_in_cgs) << ' ' << number_text(scene.units.velocity_in_cgs) << '\n';
    for (const auto& [key, value] : scene.params.all()) held << key << '=' << value << '\n';
    for (const ParticleStore& store : particles.species) {
      for (Field f : info.all_fields ? store.fields() : snapshot_fields(store))
        held << particles::info(f).name << ' ';
      held << '\n';
    }
    require_same_on_every_rank(
        held.str(), "the scene, its units or the particles' fields of snapshot " + file.string(), comm);
  }
  std::vector<XdmfGrid> grids;
  std::vector<const SpeciesPlan*> grid_plans;
  const double support = info.kernel_support_factor;
  const scene::UnitSystem out = output_units(scene);
  const double length = unit_scale(scene.units, out, {0, 1, 0, 0}),
               time = unit_scale(scene.units, out, {0, 0, 1, 0});
  const std::array<double, 3> box{scene.box_size[0] * length, scene.box_size[1] * length,
                                  scene.box_size[2] * length};
  Counts counts{};
  for (int s = 0; s < particles::kSpeciesCount; ++s) counts[s] = plan[s].total;
  const auto written_to = write_atomically(file, comm, [&](H5File& f) {
    H5Group header = write_header(f, box, scene.dimension, info.time * time, counts);
    header.write_attribute("Step", std::int64_t(info.step));
    header.write_attribute("OutputIndex", std::int32_t(info.output_index));
    write_units(f, out);
    write_parameters(f, scene.params);
    write_code(f, info);
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      const ParticleStore& store = particles.species[s];
      if (plan[s].total == 0) continue;
      grids.push_back(write_species(f, s, store, info.all_fields ? store.fields() : snapshot_fields(store),
                                    plan[s], support, &out, &scene.units, source));
      grid_plans.push_back(&plan[s]);
    }
    if (xdmf) write_topology(f, grids, grid_plans);
  }, commit == nullptr);
  // The sidecar and the series describe the file as written (read back from where it is); rank
  // 0 writes them. With `commit`, the file and then its sidecar go into place there (a sidecar
  // flushed here would wait for the snapshot's own flush, which the device does first).
  agreed(comm, [&] {
    if (rank_in(comm) != 0) return;
    std::vector<PendingFile> pending;
    if (commit) pending.push_back({written_to, file});
    try {
      // The snapshots before this one in place first: the series lists the files it finds.
      if (commit) commit->wait();
      if (xdmf) {
        XdmfSnapshot written = read_xdmf_snapshot(pending.empty() ? file : written_to);
        written.hdf5_name = file.filename().string();
        if (commit) {
          pending.push_back({temporary_name(xdmf_path(file)), xdmf_path(file)});
          write_text(pending.back().tmp, xdmf_text(written));
        } else {
          write_text_atomic(xdmf_path(file), xdmf_text(written));
        }
        update_xdmf_series(file, written, commit ? written_to : std::filesystem::path());
      }
      if (commit) commit->submit(pending);
    } catch (...) {
      // The snapshot is complete: in place, as without `commit` (where it is before its sidecar
      // is written), whatever failed after it (an earlier commit, the sidecar); the sidecar not.
      std::error_code ec;
      if (commit) {
        try {
          commit_file(written_to, file);
        } catch (...) {
          std::filesystem::remove(written_to, ec);
        }
      }
      if (pending.size() > 1) std::filesystem::remove(pending[1].tmp, ec);
      throw;
    }
  });
}

void write_initial_conditions(const std::filesystem::path& file, const Particles& particles,
                              const std::array<double, 3>& box_size, int dimension) {
  const WritePlan plan = plan_of(whole_layout(particles), particles, MPI_COMM_NULL);
  write_atomically(file, [&](H5File& f) {
    write_header(f, box_size, dimension, 0.0, counts_of(particles));
    H5Group code = f.create_group("Code");
    code.write_attribute("Code", "Banyan");
    code.write_attribute("Version", BANYAN_VERSION);
    write_convention(code, 0);  // h, as SWIFT's ICs
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      const ParticleStore& store = particles.species[s];
      if (!store.empty()) write_species(f, s, store, ic_fields(store), plan[s], 0, nullptr);
    }
  });
}

}  // namespace banyan::io
