// Reading initial conditions: the accepted variants (aliases, MassTable, missing IDs, any
// numeric type) and every error path, each an InputError naming dataset and particle.
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <fstream>
#include <functional>
#include <numeric>

#include "base/error.h"
#include "io/hdf5_file.h"
#include "io/snapshot.h"
#include "support/test_support.h"

using namespace banyan;
using particles::Field;
using particles::Particles;

namespace {

constexpr std::size_t kGas = 8, kDm = 4;

particles::Particles modules_particles(bool hydro) {
  scene::ModuleSet modules;
  modules.hydro = hydro;
  modules.self_gravity = true;
  return Particles::for_modules(modules);
}

/// A valid IC file: 8 gas particles (IDs 1..8) and 4 collisionless ones (IDs 101..104).
std::filesystem::path good_ics(const std::filesystem::path& dir, const std::string& name) {
  Particles p = modules_particles(true);
  for (int s = 0; s < 2; ++s) {
    auto& store = p.species[s];
    const std::size_t n = s == 0 ? kGas : kDm;
    store.resize(n);
    for (std::size_t i = 0; i < n; ++i) {
      for (int c = 0; c < 3; ++c) store.data<double>(Field::coordinates, c)[i] = 0.1 * double(i + c);
      store.data<double>(Field::velocities, 1)[i] = -0.5 * double(i);
      store.data<double>(Field::masses)[i] = 1.0 + double(i);
      store.data<std::uint64_t>(Field::particle_ids)[i] = (s == 0 ? 1 : 101) + i;
      if (s == 0) {
        store.data<double>(Field::smoothing_length)[i] = 0.2;
        store.data<double>(Field::internal_energy)[i] = 1.5;
      }
    }
  }
  const auto file = dir / (name + ".hdf5");
  io::write_initial_conditions(file, p, {1.0, 1.0, 1.0}, 3);
  return file;
}

/// A valid IC file changed by `edit` (run on the file opened for writing).
std::filesystem::path edited_ics(const std::string& name, const std::function<void(io::H5File&)>& edit) {
  const auto file = good_ics(testing::scratch_dir("io_ic_" + name), name);
  auto f = io::H5File::open_rw(file);
  edit(f);
  f.close();
  return file;
}

/// Replaces dataset `name` of `group` with `values` shaped `dims`.
template <class T>
void replace_dataset(io::H5File& f, const std::string& group, const std::string& name,
                     const std::vector<hsize_t>& dims, const std::vector<T>& values) {
  auto g = f.open_group(group);
  if (g.has(name)) g.remove(name);
  g.create_dataset<T>(name, dims).write_rows(0, dims[0], values.data());
}

/// Sets one element of a double dataset.
void poke(io::H5File& f, const std::string& path, std::size_t row, std::size_t column, double value) {
  const auto slash = path.find('/');
  auto g = f.open_group(path.substr(0, slash));
  auto ds = g.open_dataset(path.substr(slash + 1));
  auto dims = ds.shape();
  auto values = ds.read_all<double>();
  const std::size_t width = dims.size() > 1 ? dims[1] : 1;
  values[row * width + column] = value;
  ds.write_rows(0, dims[0], values.data());
}

/// The InputError message of reading `file` ("" when it reads); other exceptions fail the test.
std::string read_error(const std::filesystem::path& file, bool hydro = true) {
  Particles p = modules_particles(hydro);
  try {
    io::read_initial_conditions(file, p);
  } catch (const InputError& e) {
    return e.what();
  } catch (const std::exception& e) {
    BOOST_ERROR("not an InputError: " << e.what());
    return e.what();
  }
  return "";
}

void expect_error(const std::filesystem::path& file, std::initializer_list<const char*> needles,
                  bool hydro = true) {
  const std::string msg = read_error(file, hydro);
  BOOST_TEST_MESSAGE(msg);
  BOOST_TEST(!msg.empty(), "no error reading " << file);
  BOOST_TEST(msg.find(file.string()) != std::string::npos, msg);
  for (const char* needle : needles)
    BOOST_TEST(msg.find(needle) != std::string::npos, "'" << needle << "' not in: " << msg);
}

}  // namespace

BOOST_AUTO_TEST_SUITE(ic_reading)

BOOST_AUTO_TEST_CASE(aliases_mass_table_and_integer_types_are_accepted) {
  const auto file = edited_ics("variants", [](io::H5File& f) {
    auto dm = f.open_group("PartType1");
    const auto coords = dm.open_dataset("Coordinates").read_all<float>();
    dm.remove("Coordinates");
    dm.create_dataset<float>("Position", {kDm, 3}).write_rows(0, kDm, coords.data());
    dm.remove("Masses");
    f.open_group("Header").write_array_attribute(
        "MassTable", std::span<const double>(std::vector<double>{0, 2.5, 0, 0, 0, 0}));
    replace_dataset<std::int32_t>(f, "PartType1", "ParticleIDs", {kDm}, {101, 102, 103, 104});
    auto gas = f.open_group("PartType0");
    const auto h = gas.open_dataset("SmoothingLength").read_all<double>();
    gas.remove("SmoothingLength");
    gas.create_dataset<double>("SmoothingLengths", {kGas, 1}).write_rows(0, kGas, h.data());
  });
  Particles p = modules_particles(true);
  io::read_initial_conditions(file, p);
  const auto& dm = p.collisionless();
  BOOST_TEST(dm.size() == kDm);
  BOOST_TEST(dm.data<double>(Field::coordinates, 1)[2] == double(float(0.1 * 3.0)));  // stored as float
  BOOST_TEST(dm.data<double>(Field::masses)[3] == 2.5);
  BOOST_TEST(dm.data<std::uint64_t>(Field::particle_ids)[0] == 101u);
  BOOST_TEST(p.gas().data<double>(Field::smoothing_length)[7] == 0.2);
}

BOOST_AUTO_TEST_CASE(missing_particle_ids_are_generated_after_the_largest) {
  const auto file = edited_ics("ids", [](io::H5File& f) { f.open_group("PartType0").remove("ParticleIDs"); });
  Particles p = modules_particles(true);
  io::read_initial_conditions(file, p);
  // Collisionless IDs 101..104 stay; gas is numbered 105..112.
  BOOST_TEST(p.gas().data<std::uint64_t>(Field::particle_ids)[0] == 105u);
  BOOST_TEST(p.gas().data<std::uint64_t>(Field::particle_ids)[kGas - 1] == 112u);
  BOOST_TEST(p.collisionless().data<std::uint64_t>(Field::particle_ids)[0] == 101u);
}

BOOST_AUTO_TEST_CASE(gravity_only_scene_reads_gas_base_fields) {
  const auto file =
      edited_ics("no_hydro", [](io::H5File& f) { f.open_group("PartType0").remove("InternalEnergy"); });
  Particles p = modules_particles(false);
  io::read_initial_conditions(file, p);
  BOOST_TEST(p.gas().size() == kGas);
  BOOST_TEST(!p.gas().has(Field::internal_energy));
  BOOST_TEST(p.gas().data<double>(Field::masses)[2] == 3.0);
}

BOOST_AUTO_TEST_CASE(zero_box_size_means_no_box) {
  const auto file =
      edited_ics("zero_box", [](io::H5File& f) { f.open_group("Header").write_attribute("BoxSize", 0.0); });
  Particles p = modules_particles(true);
  BOOST_TEST(!io::read_initial_conditions(file, p).has_box);
}

BOOST_AUTO_TEST_CASE(missing_file) {
  const auto file = testing::scratch_dir("io_ic_missing") / "nothing_here.hdf5";
  expect_error(file, {"no such file"});
}

BOOST_AUTO_TEST_CASE(not_an_hdf5_file) {
  const auto file = testing::scratch_dir("io_ic_text") / "ics.hdf5";
  std::ofstream(file) << "this is not HDF5\n";
  expect_error(file, {"not an HDF5 file"});
}

BOOST_AUTO_TEST_CASE(missing_header) {
  const auto file = edited_ics("no_header", [](io::H5File& f) { f.remove("Header"); });
  expect_error(file, {"missing group /Header"});
}

BOOST_AUTO_TEST_CASE(missing_required_datasets) {
  for (const char* name : {"Coordinates", "Velocities", "SmoothingLength", "InternalEnergy"}) {
    const auto file =
        edited_ics(std::string("no_") + name, [&](io::H5File& f) { f.open_group("PartType0").remove(name); });
    expect_error(file, {"/PartType0", "missing required dataset", name});
  }
  const auto file =
      edited_ics("no_masses", [](io::H5File& f) { f.open_group("PartType1").remove("Masses"); });
  expect_error(file, {"/PartType1: missing dataset 'Masses' (or 'Mass')", "MassTable[1] is 0"});
}

BOOST_AUTO_TEST_CASE(missing_species_group) {
  const auto file = edited_ics("no_group", [](io::H5File& f) { f.remove("PartType1"); });
  expect_error(file, {"missing group /PartType1", "NumPart_ThisFile[1] = 4"});
}

BOOST_AUTO_TEST_CASE(wrong_shapes) {
  auto file = edited_ics("shape", [](io::H5File& f) {
    replace_dataset<double>(f, "PartType0", "Coordinates", {kGas, 2}, std::vector<double>(2 * kGas, 0.5));
  });
  expect_error(file, {"/PartType0/Coordinates: shape 8 x 2, expected 8 x 3"});
  file = edited_ics("shape_scalar", [](io::H5File& f) {
    replace_dataset<double>(f, "PartType1", "Masses", {kDm, 2}, std::vector<double>(2 * kDm, 1.0));
  });
  expect_error(file, {"/PartType1/Masses: shape 4 x 2, expected 4"});
}

BOOST_AUTO_TEST_CASE(count_mismatch_with_header) {
  const auto file = edited_ics("count", [](io::H5File& f) {
    const std::vector<std::int64_t> n{9, 4, 0, 0, 0, 0};
    f.open_group("Header").write_array_attribute("NumPart_ThisFile", std::span<const std::int64_t>(n));
  });
  expect_error(file, {"/PartType0/Coordinates: shape 8 x 3, expected 9 x 3 (NumPart_ThisFile[0] = 9)"});
}

BOOST_AUTO_TEST_CASE(non_finite_values_name_the_particle) {
  auto file = edited_ics("nan", [](io::H5File& f) { poke(f, "PartType0/Velocities", 3, 1, std::nan("")); });
  expect_error(file, {"/PartType0/Velocities: particle 3 (ID 4): component 1 is nan"});
  file = edited_ics("inf", [](io::H5File& f) { poke(f, "PartType0/InternalEnergy", 6, 0, HUGE_VAL); });
  expect_error(file, {"/PartType0/InternalEnergy: particle 6 (ID 7): value is inf"});
  file = edited_ics("nan_coords", [](io::H5File& f) { poke(f, "PartType1/Coordinates", 2, 0, -HUGE_VAL); });
  expect_error(file, {"/PartType1/Coordinates: particle 2 (ID 103): component 0 is -inf"});
}

BOOST_AUTO_TEST_CASE(non_positive_mass_and_smoothing_length) {
  auto file = edited_ics("mass", [](io::H5File& f) { poke(f, "PartType1/Masses", 2, 0, 0.0); });
  expect_error(file, {"/PartType1/Masses: particle 2 (ID 103): value 0 must be > 0"});
  file = edited_ics("h", [](io::H5File& f) { poke(f, "PartType0/SmoothingLength", 5, 0, -0.1); });
  expect_error(file, {"/PartType0/SmoothingLength: particle 5 (ID 6): value -0.1 must be > 0"});
  file = edited_ics("u", [](io::H5File& f) { poke(f, "PartType0/InternalEnergy", 0, 0, -1.0); });
  expect_error(file, {"/PartType0/InternalEnergy: particle 0 (ID 1): value -1 must be >= 0"});
}

BOOST_AUTO_TEST_CASE(duplicate_ids) {
  auto file = edited_ics("dup", [](io::H5File& f) {
    replace_dataset<std::uint64_t>(f, "PartType0", "ParticleIDs", {kGas}, {1, 2, 3, 4, 5, 6, 3, 8});
  });
  expect_error(
      file,
      {"/PartType0/ParticleIDs: duplicate ParticleID 3: particle 6 has the ID of PartType0 particle 2"});
  file = edited_ics("dup_species", [](io::H5File& f) {
    replace_dataset<std::uint64_t>(f, "PartType1", "ParticleIDs", {kDm}, {101, 5, 103, 104});
  });
  expect_error(
      file,
      {"/PartType1/ParticleIDs: duplicate ParticleID 5: particle 1 has the ID of PartType0 particle 4"});
  file = edited_ics("negative_id", [](io::H5File& f) {
    replace_dataset<std::int64_t>(f, "PartType1", "ParticleIDs", {kDm}, {101, 102, -3, 104});
  });
  expect_error(file, {"/PartType1/ParticleIDs: particle 2 has negative ID -3"});
  file = edited_ics("float_id", [](io::H5File& f) {
    replace_dataset<double>(f, "PartType1", "ParticleIDs", {kDm}, {101, 102, 103, 104});
  });
  expect_error(file, {"/PartType1/ParticleIDs: ParticleIDs must be integers"});
}

BOOST_AUTO_TEST_CASE(empty_file) {
  const auto file = edited_ics("empty", [](io::H5File& f) {
    f.remove("PartType0");
    f.remove("PartType1");
    const std::vector<std::int64_t> zero(6, 0);
    f.open_group("Header").write_array_attribute("NumPart_ThisFile", std::span<const std::int64_t>(zero));
  });
  expect_error(file, {"/Header: no particles"});
}

BOOST_AUTO_TEST_CASE(header_values_refused) {
  auto file = edited_ics("entropy", [](io::H5File& f) {
    f.open_group("Header").write_attribute("Flag_Entropy_ICs", std::int32_t{1});
  });
  expect_error(file, {"/Header: Flag_Entropy_ICs = 1", "not supported"});
  // Without hydro the gas has no internal energy, so the flag does not matter.
  BOOST_TEST(read_error(file, false).empty());
  file = edited_ics("types", [](io::H5File& f) {
    const std::vector<std::int64_t> n{8, 4, 0, 0, 2, 0};
    f.open_group("Header").write_array_attribute("NumPart_ThisFile", std::span<const std::int64_t>(n));
  });
  expect_error(file, {"NumPart_ThisFile[4] = 2", "PartType0 (gas) and PartType1 (collisionless) only"});
  file = edited_ics("files", [](io::H5File& f) {
    f.open_group("Header").write_attribute("NumFilesPerSnapshot", std::int32_t{2});
  });
  expect_error(file, {"NumFilesPerSnapshot = 2", "multi-file"});
  file = edited_ics("box", [](io::H5File& f) { f.open_group("Header").write_attribute("BoxSize", -1.0); });
  expect_error(file, {"/Header: BoxSize[0] = -1"});
  file = edited_ics("no_counts", [](io::H5File& f) {
    auto h = f.open_group("Header");
    H5Adelete(h.id(), "NumPart_ThisFile");
    H5Adelete(h.id(), "NumPart_Total");
  });
  expect_error(file, {"missing attribute NumPart_ThisFile"});
}

BOOST_AUTO_TEST_CASE(smoothing_length_conventions_are_told_apart) {
  // good_ics holds h = 0.2 and /Code SmoothingLength convention = "h" (Banyan's IC files).
  const auto h_of = [](const std::filesystem::path& file, double kernel_support_over_h) {
    Particles p = modules_particles(true);
    const auto header = io::read_initial_conditions(file, p, kernel_support_over_h);
    BOOST_TEST_MESSAGE(file.filename() << ": " << header.smoothing_length_origin);
    return std::pair{p.gas().data<double>(Field::smoothing_length)[3], header};
  };
  auto [h, header] = h_of(good_ics(testing::scratch_dir("io_ic_conv_banyan"), "banyan_ics"), 2.0);
  BOOST_TEST(h == 0.2);
  BOOST_TEST((header.smoothing_length_convention == io::SmoothingLengthConvention::h));

  // A Banyan snapshot: the support radius, divided by the file's own gamma_K (not the caller's).
  auto file = edited_ics("conv_snapshot", [](io::H5File& f) {
    auto code = f.open_group("Code");
    code.write_attribute("SmoothingLength convention", "support radius");
    code.write_attribute("Kernel support over h", 1.6);
  });
  std::tie(h, header) = h_of(file, 2.0);
  BOOST_TEST(h == 0.2 / 1.6);
  BOOST_TEST((header.smoothing_length_convention == io::SmoothingLengthConvention::support_radius));
  BOOST_TEST(header.smoothing_length_divisor == 1.6);

  // SWIFT files hold h: told by /Header Dimension, a SWIFT Code, SWIFT's /Units names.
  const auto swift = [](const std::string& name, const std::function<void(io::H5File&)>& mark) {
    return edited_ics(name, [&](io::H5File& f) {
      f.remove("Code");
      H5Adelete(f.open_group("Header").id(), "Dimension");
      mark(f);
    });
  };
  for (const auto& file :
       {swift("conv_dimension",
              [](io::H5File& f) { f.open_group("Header").write_attribute("Dimension", std::int32_t{3}); }),
        swift("conv_header_code",
              [](io::H5File& f) { f.open_group("Header").write_attribute("Code", "SWIFT"); }),
        swift("conv_code_group",
              [](io::H5File& f) { f.create_group("Code").write_attribute("Code", "SWIFT"); }),
        swift("conv_units", [](io::H5File& f) {
          f.create_group("Units").write_attribute("Unit length in cgs (U_L)", 1.0);
        })}) {
    std::tie(h, header) = h_of(file, 2.0);
    BOOST_TEST(h == 0.2, file);
    BOOST_TEST((header.smoothing_length_convention == io::SmoothingLengthConvention::h), file);
  }

  // A GADGET file (no marks): the support radius, divided by the running kernel's gamma_K.
  file = swift("conv_gadget", [](io::H5File&) {});
  std::tie(h, header) = h_of(file, 2.0);
  BOOST_TEST(h == 0.1);
  BOOST_TEST(header.smoothing_length_origin.starts_with("GADGET"));
  // ... which cannot be read without it when the gas needs smoothing lengths.
  expect_error(file, {"/PartType0/SmoothingLength", "GADGET file", "read as the kernel support radius"});
  BOOST_TEST(read_error(file, false).empty());

  // A convention Banyan does not know, or a support radius without its factor, is refused.
  expect_error(edited_ics("conv_unknown",
                          [](io::H5File& f) {
                            f.open_group("Code").write_attribute("SmoothingLength convention", "diameter");
                          }),
               {"/Code: SmoothingLength convention = 'diameter'"});
  expect_error(edited_ics("conv_no_factor",
                          [](io::H5File& f) {
                            f.open_group("Code").write_attribute("SmoothingLength convention",
                                                                 "support radius");
                          }),
               {"/Code: SmoothingLength convention = 'support radius' needs", "Kernel support over h"});
}

BOOST_AUTO_TEST_SUITE_END()
