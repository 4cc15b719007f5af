// Initial conditions (and snapshots read back as initial conditions) in the GADGET/SWIFT
// HDF5 layout: the reading choices are listed in snapshot.cpp's file comment.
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

// ---------------------------------------------------------------------------------------------
// Reading

/// Header attribute as a list of T, or empty when absent.
template <class T>
std::vector<T> optional_attribute(const H5Group& header, std::string_view name) {
  if (!header.has_attribute(name)) return {};
  return header.read_attribute<T>(name);
}

/// Particle counts per GADGET type: NumPart_ThisFile, else NumPart_Total + HighWord << 32.
Counts read_counts(const H5Group& header) {
  std::vector<std::int64_t> n = optional_attribute<std::int64_t>(header, "NumPart_ThisFile");
  std::string name = "NumPart_ThisFile";
  if (n.empty()) {
    name = "NumPart_Total";
    n = optional_attribute<std::int64_t>(header, name);
    const auto high = optional_attribute<std::int64_t>(header, "NumPart_Total_HighWord");
    for (std::size_t t = 0; t < std::min(n.size(), high.size()); ++t) n[t] += high[t] << 32;
  }
  if (n.empty()) header.fail("missing attribute NumPart_ThisFile (and NumPart_Total)");
  if (n.size() > kGadgetTypes)
    header.fail(name + " has " + std::to_string(n.size()) + " entries, expected " +
                std::to_string(kGadgetTypes));
  Counts out{};
  for (std::size_t t = 0; t < n.size(); ++t) {
    if (n[t] < 0)
      header.fail(name + "[" + std::to_string(t) + "] = " + std::to_string(n[t]) + " is negative");
    out[t] = static_cast<std::uint64_t>(n[t]);
  }
  for (int t = particles::kSpeciesCount; t < kGadgetTypes; ++t)
    if (out[t] > 0)
      header.fail(name + "[" + std::to_string(t) + "] = " + std::to_string(out[t]) +
                  ": Banyan reads PartType0 (gas) and PartType1 (collisionless) only");
  return out;
}

/// BoxSize (scalar or three sides), Dimension, Time and Flag_Entropy_ICs of /Header.
IcFileHeader read_header_values(const H5Group& header) {
  IcFileHeader out;
  if (auto dim = optional_attribute<std::int32_t>(header, "Dimension"); !dim.empty()) {
    out.dimension = dim[0];
    if (out.dimension < 1 || out.dimension > 3)
      header.fail("Dimension = " + std::to_string(out.dimension) + ", expected 1, 2 or 3");
  }
  if (auto box = optional_attribute<double>(header, "BoxSize"); !box.empty()) {
    if (box.size() == 1) box.assign(3, box[0]);
    if (box.size() != 3)
      header.fail("BoxSize has " + std::to_string(box.size()) + " entries, expected 1 or 3");
    const int used = out.dimension > 0 ? out.dimension : 3;
    const bool unset = std::all_of(box.begin(), box.begin() + used, [](double b) { return b == 0; });
    for (int d = 0; d < used && !unset; ++d)
      if (!std::isfinite(box[d]) || box[d] <= 0)
        header.fail("BoxSize[" + std::to_string(d) + "] = " + number_text(box[d]) +
                    ", must be finite and > 0");
    std::copy_n(box.begin(), 3, out.box_size.begin());
    out.has_box = !unset;  // GADGET writes BoxSize = 0 for runs without a periodic box
  }
  if (auto t = optional_attribute<double>(header, "Time"); !t.empty()) out.time = t[0];
  if (auto flag = optional_attribute<std::int32_t>(header, "Flag_Entropy_ICs"); !flag.empty())
    out.entropy_flag = flag[0] != 0;
  if (auto files = optional_attribute<std::int32_t>(header, "NumFilesPerSnapshot");
      !files.empty() && files[0] > 1)
    header.fail("NumFilesPerSnapshot = " + std::to_string(files[0]) +
                ": multi-file initial conditions are not supported");
  return out;
}

/// A string attribute, or "" when absent.
std::string optional_string(const H5Object& object, std::string_view name) {
  return object.has_attribute(name) ? object.read_string_attribute(name) : std::string();
}

/// How a file's SmoothingLength is to be read (see the notes at the top of this file).
struct ConventionFound {
  SmoothingLengthConvention convention = SmoothingLengthConvention::h;
  double divisor = 1;  ///< from the file; 0: the running kernel's gamma_K
  std::string origin;
};

ConventionFound find_convention(const H5File& f, const H5Group& header) {
  if (f.has("Code")) {
    const H5Group code = f.open_group("Code");
    if (code.has_attribute("SmoothingLength convention")) {
      const std::string value = code.read_string_attribute("SmoothingLength convention");
      const std::string origin = "/Code SmoothingLength convention = \"" + value + "\"";
      if (value == kSmoothingLengthH) return {SmoothingLengthConvention::h, 1, origin};
      if (value != kSupportRadius)
        code.fail("SmoothingLength convention = '" + value + "', expected '" + kSupportRadius + "' or '" +
                  kSmoothingLengthH + "'");
      const auto factor = optional_attribute<double>(code, "Kernel support over h");
      if (factor.empty() || !std::isfinite(factor[0]) || !(factor[0] > 0))
        code.fail("SmoothingLength convention = '" + value +
                  "' needs an attribute 'Kernel support over h' that is finite and > 0");
      return {SmoothingLengthConvention::support_radius, factor[0], origin};
    }
    if (optional_string(code, "Code") == "SWIFT")
      return {SmoothingLengthConvention::h, 1, "/Code Code = SWIFT"};
  }
  if (optional_string(header, "Code") == "SWIFT")
    return {SmoothingLengthConvention::h, 1, "/Header Code = SWIFT"};
  if (header.has_attribute("Dimension"))
    return {SmoothingLengthConvention::h, 1, "SWIFT file (/Header Dimension)"};
  if (f.has("Units") && f.open_group("Units").has_attribute("Unit length in cgs (U_L)"))
    return {SmoothingLengthConvention::h, 1, "SWIFT file (SWIFT's /Units names)"};
  for (const char* group : {"HydroScheme", "GravityScheme", "Policy", "SubgridScheme"})
    if (f.has(group)) return {SmoothingLengthConvention::h, 1, std::string("SWIFT file (/") + group + ")"};
  return {SmoothingLengthConvention::support_radius, 0, "GADGET file (no SWIFT or Banyan marks)"};
}

/// Divides every gas SmoothingLength by `divisor` (support radius to h).
void to_smoothing_length(ParticleStore& gas, double divisor) {
  if (divisor == 1 || !gas.has(Field::smoothing_length)) return;
  double* h = gas.data<double>(Field::smoothing_length);
  for (std::size_t i = 0; i < gas.size(); ++i) h[i] /= divisor;
}

/// Splits the '|'-separated alias list of a field.
std::vector<std::string> alias_list(std::string_view aliases) {
  std::vector<std::string> out;
  while (!aliases.empty()) {
    const auto bar = aliases.find('|');
    out.emplace_back(aliases.substr(0, bar));
    aliases = bar == std::string_view::npos ? std::string_view{} : aliases.substr(bar + 1);
  }
  return out;
}

/// Name of the dataset holding `fi` in `group` (its name or an alias), if any.
std::optional<std::string> find_dataset(const H5Group& group, const FieldInfo& fi) {
  if (group.has(fi.name)) return std::string(fi.name);
  for (const auto& alias : alias_list(fi.aliases))
    if (group.has(alias)) return alias;
  return std::nullopt;
}

/// "'Masses' (or 'Mass')": the names a field is looked up under, for messages.
std::string names_text(const FieldInfo& fi) {
  std::string out = "'" + std::string(fi.name) + "'";
  std::string others;
  for (const auto& a : alias_list(fi.aliases))
    if (a != fi.name) others += (others.empty() ? "'" : ", '") + a + "'";
  return others.empty() ? out : out + " (or " + others + ")";
}

/// Checks that `ds` has n rows of the field's components (N or N x 1 for scalars) and numbers.
void check_dataset(const H5Dataset& ds, const FieldInfo& fi, std::uint64_t n, int species) {
  const auto dims = ds.shape();
  const bool rows_ok = !dims.empty() && dims[0] == n;
  const bool cols_ok = fi.components == 1 ? dims.size() == 1 || (dims.size() == 2 && dims[1] == 1)
                                          : dims.size() == 2 && dims[1] == hsize_t(fi.components);
  if (!rows_ok || !cols_ok) {
    const std::string expected =
        fi.components == 1 ? std::to_string(n) : std::to_string(n) + " x " + std::to_string(fi.components);
    ds.fail("shape " + shape_text(dims) + ", expected " + expected + " (NumPart_ThisFile[" +
            std::to_string(species) + "] = " + std::to_string(n) + ")");
  }
  const H5Class cls = ds.element_class();
  if (cls != H5Class::integer && cls != H5Class::floating) ds.fail("elements are not numbers");
  if (fi.id == Field::particle_ids && cls != H5Class::integer) ds.fail("ParticleIDs must be integers");
}

/// Reads rows [file_first, file_first + size()) of an N x components dataset into the store's
/// component-major arrays, block by block.
template <class T>
void read_field(const H5Dataset& ds, ParticleStore& store, Field f, std::uint64_t file_first) {
  const std::size_t n = store.size(), comps = particles::info(f).components;
  std::vector<T> block(std::min(n, kBlockRows) * comps);
  for (std::size_t first = 0; first < n; first += kBlockRows) {
    const std::size_t rows = std::min(kBlockRows, n - first);
    ds.read_rows(file_first + first, rows, block.data());
    for (std::size_t c = 0; c < comps; ++c) {
      T* dst = store.data<T>(f, int(c)) + first;
      for (std::size_t r = 0; r < rows; ++r) dst[r] = block[r * comps + c];
    }
  }
}

/// Reads ParticleIDs of any integer type (rows from file_first on); signed IDs must not be
/// negative.
void read_ids(const H5Dataset& ds, ParticleStore& store, std::uint64_t file_first) {
  if (!ds.is_signed()) return read_field<std::uint64_t>(ds, store, Field::particle_ids, file_first);
  std::vector<std::int64_t> ids(store.size());
  ds.read_rows(file_first, ids.size(), ids.data());
  std::uint64_t* dst = store.data<std::uint64_t>(Field::particle_ids);
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (ids[i] < 0)
      ds.fail("particle " + std::to_string(file_first + i) + " has negative ID " + std::to_string(ids[i]));
    dst[i] = static_cast<std::uint64_t>(ids[i]);
  }
}

/// Fields without which a species cannot run.
bool required(Field f) {
  return f == Field::coordinates || f == Field::velocities || f == Field::smoothing_length ||
         f == Field::internal_energy;
}

/// Dataset names a species' fields were read from ("" when not read from the file).
using Sources = std::array<std::string, particles::kFieldCount>;

/// What one species' group gave: dataset names per field, and whether it had ParticleIDs.
struct SpeciesRead {
  Sources sources;
  bool has_ids = false;
};

/// Handles a field the file lacks: MassTable masses, generated IDs later, or an error.
void handle_missing(const H5Group& group, const FieldInfo& fi, ParticleStore& store, int species,
                    const std::vector<double>& mass_table) {
  if (fi.id == Field::masses) {
    const double m = std::size_t(species) < mass_table.size() ? mass_table[species] : 0.0;
    if (!(m > 0))
      group.fail("missing dataset " + names_text(fi) + ", and MassTable[" + std::to_string(species) +
                 "] is " + number_text(m));
    visit_type(fi.type, [&](auto tag) {
      using T = decltype(tag);
      std::fill_n(store.data<T>(fi.id), store.size(), static_cast<T>(m));
    });
  } else if (required(fi.id)) {
    group.fail("missing required dataset " + names_text(fi));
  }
}

/// Reads every in_ics field the store has from /PartTypeN (n particles): the rows of `slab`
/// (all n for a whole read). The checks of the datasets are made whatever the slab, so that every
/// reader of a file finds the same faults.
SpeciesRead read_species(const H5File& f, int species, std::uint64_t n, domain::SlabRange slab,
                         ParticleStore& store, const std::vector<double>& mass_table) {
  SpeciesRead out;
  store.resize(0);
  store.resize(slab.count);
  const std::string name = group_name(species);
  if (!f.has(name)) {
    if (n > 0)
      f.fail("missing group /" + name + " (NumPart_ThisFile[" + std::to_string(species) +
             "] = " + std::to_string(n) + ")");
    return out;
  }
  const H5Group g = f.open_group(name);
  if (n == 0) {  // a group with particles that the header does not count is an inconsistency
    if (auto coords = find_dataset(g, particles::info(Field::coordinates)))
      check_dataset(g.open_dataset(*coords), particles::info(Field::coordinates), 0, species);
    return out;
  }
  for (Field field : store.fields()) {
    const FieldInfo& fi = particles::info(field);
    if (!fi.in_ics) continue;
    const auto dataset = find_dataset(g, fi);
    if (!dataset) {
      handle_missing(g, fi, store, species, mass_table);
      continue;
    }
    const H5Dataset ds = g.open_dataset(*dataset);
    check_dataset(ds, fi, n, species);
    if (field == Field::particle_ids) {
      read_ids(ds, store, slab.first);
      out.has_ids = true;
    } else {
      visit_type(fi.type, [&](auto tag) { read_field<decltype(tag)>(ds, store, field, slab.first); });
    }
    out.sources[index_of(field)] = *dataset;
  }
  return out;
}

/// The largest ParticleID this process read (0 when none).
std::uint64_t largest_id(const Particles& p, const std::array<SpeciesRead, particles::kSpeciesCount>& read) {
  std::uint64_t largest = 0;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const ParticleStore& store = p.species[s];
    if (!read[s].has_ids || store.empty()) continue;
    const std::uint64_t* ids = store.data<std::uint64_t>(Field::particle_ids);
    largest = std::max(largest, *std::max_element(ids, ids + store.size()));
  }
  return largest;
}

/// Numbers species that had no ParticleIDs from one past `largest`, the largest ID in the file:
/// species after species (`total` particles each), by file index (this process holds rows
/// from `first` on).
void assign_missing_ids(Particles& p, const std::array<SpeciesRead, particles::kSpeciesCount>& read,
                        std::uint64_t largest,
                        const std::array<std::uint64_t, particles::kSpeciesCount>& first,
                        const Counts& total) {
  std::uint64_t next = largest + 1;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    ParticleStore& store = p.species[s];
    if (read[s].has_ids || total[s] == 0) continue;
    std::uint64_t* ids = store.data<std::uint64_t>(Field::particle_ids);
    for (std::size_t i = 0; i < store.size(); ++i) ids[i] = next + first[s] + i;
    next += total[s];
  }
}

/// "particle 12 (ID 13)": a particle named by its index in the file (this process's store
/// holds the rows from `first` on) and ID, for messages.
std::string particle_text(const ParticleStore& store, std::size_t i, std::uint64_t first) {
  return "particle " + std::to_string(first + i) + " (ID " +
         std::to_string(store.data<std::uint64_t>(Field::particle_ids)[i]) + ")";
}

/// Checks one value: finite, and positive (masses, smoothing lengths) or non-negative (energies).
template <class T>
void check_value(const H5Group& g, const std::string& dataset, const ParticleStore& store,
                 std::uint64_t first, Field f, std::size_t i, int c, T v) {
  const auto fail = [&](const std::string& what) {
    g.fail_child(dataset, particle_text(store, i, first) + ": " + what);
  };
  if (!std::isfinite(v)) {
    const int comps = particles::info(f).components;
    fail((comps > 1 ? "component " + std::to_string(c) + " is " : "value is ") + number_text(double(v)) +
         ", must be finite");
  }
  if ((f == Field::masses || f == Field::smoothing_length) && !(v > 0))
    fail("value " + number_text(double(v)) + " must be > 0");
  if (f == Field::internal_energy && v < 0) fail("value " + number_text(double(v)) + " must be >= 0");
}

/// Checks every floating-point value a species read from the file (rows from `first` on).
void validate_species(const H5File& f, int species, const ParticleStore& store, const Sources& sources,
                      std::uint64_t first) {
  if (store.empty()) return;
  const H5Group g = f.open_group(group_name(species));
  for (Field field : store.fields()) {
    const std::string& dataset = sources[index_of(field)];
    if (dataset.empty()) continue;
    visit_type(particles::info(field).type, [&](auto tag) {
      using T = decltype(tag);
      if constexpr (std::is_floating_point_v<T>) {
        for (int c = 0; c < particles::info(field).components; ++c) {
          const T* v = store.data<T>(field, c);
          for (std::size_t i = 0; i < store.size(); ++i)
            check_value(g, dataset, store, first, field, i, c, v[i]);
        }
      }
    });
  }
}

/// Fails on the first ParticleID used twice in the file, naming both particles.
void check_unique_ids(const H5File& f, const Particles& p) {
  std::vector<std::uint64_t> ids;
  ids.reserve(p.total());
  for (const auto& store : p.species)
    if (!store.empty())
      ids.insert(ids.end(), store.data<std::uint64_t>(Field::particle_ids),
                 store.data<std::uint64_t>(Field::particle_ids) + store.size());
  std::sort(ids.begin(), ids.end());
  const auto dup = std::adjacent_find(ids.begin(), ids.end());
  if (dup == ids.end()) return;
  std::vector<std::pair<int, std::size_t>> users;  // (species, index) of the particles with that ID
  for (int s = 0; s < particles::kSpeciesCount && users.size() < 2; ++s) {
    const ParticleStore& store = p.species[s];
    for (std::size_t i = 0; i < store.size() && users.size() < 2; ++i)
      if (store.data<std::uint64_t>(Field::particle_ids)[i] == *dup) users.emplace_back(s, i);
  }
  f.fail_child(group_name(users[1].first) + "/ParticleIDs",
               "duplicate ParticleID " + std::to_string(*dup) + ": particle " +
                   std::to_string(users[1].second) + " has the ID of " + group_name(users[0].first) +
                   " particle " + std::to_string(users[0].second));
}


/// The reader behind read_initial_conditions (comm = MPI_COMM_NULL: every row, errors thrown
/// where found) and read_initial_conditions_slab (this rank's slab of each species; each phase's
/// errors agreed over the ranks before the next collective).
IcSlab read_ics(const std::filesystem::path& file, Particles& particles, double kernel_support_over_h,
                MPI_Comm comm) {
  constexpr int S = particles::kSpeciesCount;
  const int rank = rank_in(comm), size = ranks_in(comm);
  IcSlab slab;
  IcFileHeader& out = slab.header;
  std::optional<H5File> f;
  std::array<SpeciesRead, S> read;
  Counts n{};
  agreed(comm, [&] {
    f.emplace(H5File::open(file));
    if (!f->has("Header")) f->fail("missing group /Header (not a GADGET/SWIFT initial-conditions file)");
    const H5Group header = f->open_group("Header");
    out = read_header_values(header);
    n = read_counts(header);
    if (n[0] + n[1] == 0) header.fail("no particles: NumPart_ThisFile is all zeros");
    if (out.entropy_flag && n[0] > 0 && particles.gas().has(Field::internal_energy))
      header.fail(
          "Flag_Entropy_ICs = 1: entropic-function ICs are not supported; store the specific internal "
          "energy u = A rho^(gamma-1) / (gamma-1) in InternalEnergy and set Flag_Entropy_ICs = 0");
    const std::vector<double> mass_table = optional_attribute<double>(header, "MassTable");
    for (int s = 0; s < S; ++s) {
      const domain::SlabRange rows = domain::slab_range(n[s], rank, size);
      slab.first[s] = rows.first;
      slab.total[s] = n[s];
      read[s] = read_species(*f, s, n[s], rows, particles.species[s], mass_table);
    }
  });

  std::uint64_t largest = largest_id(particles, read);
  if (comm != MPI_COMM_NULL) {
    const std::uint64_t mine = largest;
    MPI_Allreduce(&mine, &largest, 1, MPI_UINT64_T, MPI_MAX, comm);
  }
  assign_missing_ids(particles, read, largest, slab.first, n);
  agreed(comm, [&] {
    for (int s = 0; s < S; ++s) validate_species(*f, s, particles.species[s], read[s].sources, slab.first[s]);
  });
  if (comm == MPI_COMM_NULL) {
    check_unique_ids(*f, particles);
  } else {
    const domain::IdCheck ids = domain::check_ids(particles, comm);  // the same outcome on every rank
    if (!ids.ok())
      f->fail(ids.message +
              (size > 1 ? " (particle indices count from the first row of each rank's slab)" : ""));
  }

  agreed(comm, [&] {
    const ConventionFound convention = find_convention(*f, f->open_group("Header"));
    out.smoothing_length_convention = convention.convention;
    out.smoothing_length_origin = convention.origin;
    out.smoothing_length_divisor = convention.divisor > 0 ? convention.divisor : kernel_support_over_h;
    const bool needs_h = !read[0].sources[index_of(Field::smoothing_length)].empty();
    if (needs_h && !(out.smoothing_length_divisor > 0))
      f->fail_child("PartType0/" + read[0].sources[index_of(Field::smoothing_length)],
                    convention.origin +
                        ": read as the kernel support radius, whose conversion to h needs the "
                        "kernel's support over h, which the caller did not give");
  });
  to_smoothing_length(particles.gas(), out.smoothing_length_divisor);
  return slab;
}

}  // namespace


IcFileHeader read_initial_conditions(const std::filesystem::path& file, Particles& particles,
                                     double kernel_support_over_h) {
  return read_ics(file, particles, kernel_support_over_h, MPI_COMM_NULL).header;
}

IcSlab read_initial_conditions_slab(const std::filesystem::path& file, Particles& particles,
                                    double kernel_support_over_h, MPI_Comm comm) {
  if (comm == MPI_COMM_NULL) throw std::invalid_argument("read_initial_conditions_slab: no communicator");
  return read_ics(file, particles, kernel_support_over_h, comm);
}

}  // namespace banyan::io
