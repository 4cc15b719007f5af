// Snapshots and initial conditions in the GADGET/SWIFT HDF5 layout.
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
#include "io/snapshot.h"

#include <algorithm>
#include <array>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <optional>
#include <sstream>
#include <string_view>
#include <type_traits>
#include <vector>

#include "base/error.h"
#include "build_info.h"
#include "io/atomic_file.h"
#include "io/hdf5_file.h"
#include "io/xdmf.h"

namespace banyan::io {
namespace {

using particles::DataType;
using particles::Field;
using particles::FieldInfo;
using particles::Particles;
using particles::ParticleStore;

/// GADGET's particle types PartType0..5; Banyan uses 0 (gas) and 1 (collisionless).
constexpr int kGadgetTypes = 6;
/// Rows converted per block between the store's component-major and the file's row-major layout.
constexpr std::size_t kBlockRows = std::size_t(1) << 16;
/// /Code "SmoothingLength convention" values.
constexpr const char* kSupportRadius = "support radius";
constexpr const char* kSmoothingLengthH = "h";
/// What an initial-conditions file carries (each when the store has it).
constexpr Field kIcFields[] = {Field::coordinates,  Field::velocities,       Field::masses,
                               Field::particle_ids, Field::smoothing_length, Field::internal_energy};

using Counts = std::array<std::uint64_t, kGadgetTypes>;

std::string group_name(int species) { return "PartType" + std::to_string(species); }

std::size_t index_of(Field f) { return static_cast<std::size_t>(f); }

/// Calls f(T{}) with the C++ type of a stored element type.
template <class F>
decltype(auto) visit_type(DataType t, F&& f) {
  switch (t) {
    case DataType::f64:
      return f(double{});
    case DataType::f32:
      return f(float{});
    case DataType::i64:
      return f(std::int64_t{});
    case DataType::u64:
      return f(std::uint64_t{});
    case DataType::i8:
      return f(std::int8_t{});
  }
  throw std::logic_error("visit_type: unknown DataType");
}

/// Dataset shape of a field: N for scalars, N x components otherwise (GADGET layout).
std::vector<hsize_t> field_shape(std::size_t n, int components) {
  if (components == 1) return {hsize_t(n)};
  return {hsize_t(n), hsize_t(components)};
}

std::string shape_text(const std::vector<hsize_t>& dims) {
  if (dims.empty()) return "scalar";
  std::string out;
  for (std::size_t i = 0; i < dims.size(); ++i) out += (i ? " x " : "") + std::to_string(dims[i]);
  return out;
}

/// Shortest text that reads back as the same double.
std::string number_text(double v) {
  std::array<char, 32> buf;
  const auto end = std::to_chars(buf.data(), buf.data() + buf.size(), v).ptr;
  return std::string(buf.data(), end);
}

// ---------------------------------------------------------------------------------------------
// Writing

/// Writes a file under a temporary name and renames it into place once complete; on failure
/// the temporary file is removed and the previous file stays.
template <class Body>
void write_atomically(const std::filesystem::path& file, Body&& body) {
  const auto tmp = temporary_name(file);
  try {
    H5File out = H5File::create(tmp);
    body(out);
    out.close();
  } catch (...) {
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    throw;
  }
  commit_file(tmp, file);
}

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

/// Writes one field as an N x components row-major dataset (the store is component-major).
template <class T>
H5Dataset write_field(H5Group& group, const ParticleStore& store, Field f, double scale = 1) {
  const FieldInfo& fi = particles::info(f);
  const std::size_t n = store.size(), comps = fi.components;
  H5Dataset ds = group.create_dataset<T>(fi.name, field_shape(n, fi.components));
  std::vector<T> block(std::min(n, kBlockRows) * comps);
  for (std::size_t first = 0; first < n; first += kBlockRows) {
    const std::size_t rows = std::min(kBlockRows, n - first);
    for (std::size_t c = 0; c < comps; ++c) {
      const T* src = store.data<T>(f, int(c)) + first;
      if constexpr (std::is_floating_point_v<T>) {
        if (scale != 1) {
          for (std::size_t r = 0; r < rows; ++r) block[r * comps + c] = static_cast<T>(src[r] * scale);
          continue;
        }
      }
      for (std::size_t r = 0; r < rows; ++r) block[r * comps + c] = src[r];
    }
    ds.write_rows(first, rows, block.data());
  }
  return ds;
}

/// Writes /PartTypeN with `fields`; with `units`, converted from `internal` to them and with
/// unit attributes; SmoothingLength times `support_over_h` when > 0. Returns its XDMF grid.
XdmfGrid write_species(H5File& f, int species, const ParticleStore& store, const std::vector<Field>& fields,
                       double support_over_h, const scene::UnitSystem* units,
                       const scene::UnitSystem* internal = nullptr) {
  XdmfGrid grid{group_name(species), store.size(), {}, {}};
  H5Group g = f.create_group(grid.group);
  for (Field field : fields) {
    const FieldInfo& fi = particles::info(field);
    double scale = units && internal ? unit_scale(*internal, *units, fi.units) : 1.0;
    if (field == Field::smoothing_length && support_over_h > 0) scale *= support_over_h;
    H5Dataset ds =
        visit_type(fi.type, [&](auto tag) { return write_field<decltype(tag)>(g, store, field, scale); });
    if (units) write_unit_attributes(ds, fi, *units);
  }
  return grid;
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

/// Reads an N x components dataset into the store's component-major arrays, block by block.
template <class T>
void read_field(const H5Dataset& ds, ParticleStore& store, Field f) {
  const std::size_t n = store.size(), comps = particles::info(f).components;
  std::vector<T> block(std::min(n, kBlockRows) * comps);
  for (std::size_t first = 0; first < n; first += kBlockRows) {
    const std::size_t rows = std::min(kBlockRows, n - first);
    ds.read_rows(first, rows, block.data());
    for (std::size_t c = 0; c < comps; ++c) {
      T* dst = store.data<T>(f, int(c)) + first;
      for (std::size_t r = 0; r < rows; ++r) dst[r] = block[r * comps + c];
    }
  }
}

/// Reads ParticleIDs of any integer type; signed IDs must not be negative.
void read_ids(const H5Dataset& ds, ParticleStore& store) {
  if (!ds.is_signed()) return read_field<std::uint64_t>(ds, store, Field::particle_ids);
  const std::vector<std::int64_t> ids = ds.read_all<std::int64_t>();
  std::uint64_t* dst = store.data<std::uint64_t>(Field::particle_ids);
  for (std::size_t i = 0; i < ids.size(); ++i) {
    if (ids[i] < 0) ds.fail("particle " + std::to_string(i) + " has negative ID " + std::to_string(ids[i]));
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

/// Reads every in_ics field the store has from /PartTypeN (n particles).
SpeciesRead read_species(const H5File& f, int species, std::uint64_t n, ParticleStore& store,
                         const std::vector<double>& mass_table) {
  SpeciesRead out;
  store.resize(0);
  store.resize(n);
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
      read_ids(ds, store);
      out.has_ids = true;
    } else {
      visit_type(fi.type, [&](auto tag) { read_field<decltype(tag)>(ds, store, field); });
    }
    out.sources[index_of(field)] = *dataset;
  }
  return out;
}

/// Numbers species that had no ParticleIDs from one past the largest ID in the file.
void assign_missing_ids(Particles& p, const std::array<SpeciesRead, particles::kSpeciesCount>& read) {
  std::uint64_t largest = 0;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const ParticleStore& store = p.species[s];
    if (!read[s].has_ids || store.empty()) continue;
    const std::uint64_t* ids = store.data<std::uint64_t>(Field::particle_ids);
    largest = std::max(largest, *std::max_element(ids, ids + store.size()));
  }
  std::uint64_t next = largest + 1;
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    ParticleStore& store = p.species[s];
    if (read[s].has_ids || store.empty()) continue;
    std::uint64_t* ids = store.data<std::uint64_t>(Field::particle_ids);
    for (std::size_t i = 0; i < store.size(); ++i) ids[i] = next++;
  }
}

/// "particle 12 (ID 13)": a particle named by index and ID, for messages.
std::string particle_text(const ParticleStore& store, std::size_t i) {
  return "particle " + std::to_string(i) + " (ID " +
         std::to_string(store.data<std::uint64_t>(Field::particle_ids)[i]) + ")";
}

/// Checks one value: finite, and positive (masses, smoothing lengths) or non-negative (energies).
template <class T>
void check_value(const H5Group& g, const std::string& dataset, const ParticleStore& store, Field f,
                 std::size_t i, int c, T v) {
  const auto fail = [&](const std::string& what) {
    g.fail_child(dataset, particle_text(store, i) + ": " + what);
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

/// Checks every floating-point value a species read from the file.
void validate_species(const H5File& f, int species, const ParticleStore& store, const Sources& sources) {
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
          for (std::size_t i = 0; i < store.size(); ++i) check_value(g, dataset, store, field, i, c, v[i]);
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

}  // namespace

void write_snapshot(const std::filesystem::path& file, const scene::Scene& scene, const Particles& particles,
                    const SnapshotInfo& info, bool xdmf) {
  std::vector<XdmfGrid> grids;
  const double support = info.kernel_support_factor;
  const scene::UnitSystem out = output_units(scene);
  const double length = unit_scale(scene.units, out, {0, 1, 0, 0}),
               time = unit_scale(scene.units, out, {0, 0, 1, 0});
  const std::array<double, 3> box{scene.box_size[0] * length, scene.box_size[1] * length,
                                  scene.box_size[2] * length};
  write_atomically(file, [&](H5File& f) {
    H5Group header = write_header(f, box, scene.dimension, info.time * time, counts_of(particles));
    header.write_attribute("Step", std::int64_t(info.step));
    header.write_attribute("OutputIndex", std::int32_t(info.output_index));
    write_units(f, out);
    write_parameters(f, scene.params);
    write_code(f, info);
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      const ParticleStore& store = particles.species[s];
      if (store.empty()) continue;
      grids.push_back(write_species(f, s, store, info.all_fields ? store.fields() : snapshot_fields(store),
                                    support, &out, &scene.units));
    }
    if (xdmf) write_xdmf_topology(f, grids);
  });
  if (!xdmf) return;
  // The sidecar and the series describe the file as written.
  const XdmfSnapshot written = read_xdmf_snapshot(file);
  write_text_atomic(xdmf_path(file), xdmf_text(written));
  update_xdmf_series(file, written);
}

IcFileHeader read_initial_conditions(const std::filesystem::path& file, Particles& particles,
                                     double kernel_support_over_h) {
  const H5File f = H5File::open(file);
  if (!f.has("Header")) f.fail("missing group /Header (not a GADGET/SWIFT initial-conditions file)");
  const H5Group header = f.open_group("Header");
  IcFileHeader out = read_header_values(header);
  const Counts n = read_counts(header);
  if (n[0] + n[1] == 0) header.fail("no particles: NumPart_ThisFile is all zeros");
  if (out.entropy_flag && n[0] > 0 && particles.gas().has(Field::internal_energy))
    header.fail(
        "Flag_Entropy_ICs = 1: entropic-function ICs are not supported; store the specific internal "
        "energy u = A rho^(gamma-1) / (gamma-1) in InternalEnergy and set Flag_Entropy_ICs = 0");
  const std::vector<double> mass_table = optional_attribute<double>(header, "MassTable");

  std::array<SpeciesRead, particles::kSpeciesCount> read;
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    read[s] = read_species(f, s, n[s], particles.species[s], mass_table);
  assign_missing_ids(particles, read);
  for (int s = 0; s < particles::kSpeciesCount; ++s)
    validate_species(f, s, particles.species[s], read[s].sources);
  check_unique_ids(f, particles);

  const ConventionFound convention = find_convention(f, header);
  out.smoothing_length_convention = convention.convention;
  out.smoothing_length_origin = convention.origin;
  out.smoothing_length_divisor = convention.divisor > 0 ? convention.divisor : kernel_support_over_h;
  const bool needs_h = !read[0].sources[index_of(Field::smoothing_length)].empty();
  if (needs_h && !(out.smoothing_length_divisor > 0))
    f.fail_child("PartType0/" + read[0].sources[index_of(Field::smoothing_length)],
                 convention.origin +
                     ": read as the kernel support radius, whose conversion to h needs the "
                     "kernel's support over h, which the caller did not give");
  to_smoothing_length(particles.gas(), out.smoothing_length_divisor);
  return out;
}

void write_initial_conditions(const std::filesystem::path& file, const Particles& particles,
                              const std::array<double, 3>& box_size, int dimension) {
  write_atomically(file, [&](H5File& f) {
    write_header(f, box_size, dimension, 0.0, counts_of(particles));
    H5Group code = f.create_group("Code");
    code.write_attribute("Code", "Banyan");
    code.write_attribute("Version", BANYAN_VERSION);
    write_convention(code, 0);  // h, as SWIFT's ICs
    for (int s = 0; s < particles::kSpeciesCount; ++s) {
      const ParticleStore& store = particles.species[s];
      if (!store.empty()) write_species(f, s, store, ic_fields(store), 0, nullptr);
    }
  });
}

}  // namespace banyan::io
