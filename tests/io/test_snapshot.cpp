// Snapshots: every dataset round-trips bitwise (SmoothingLength as gamma_K h, back to h to
// rounding), the metadata groups say what the run was, the XDMF sidecar and the run's time
// series describe the files, and a write killed half-way leaves the previous file intact.
#define BOOST_TEST_MODULE io
#include <signal.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <boost/test/unit_test.hpp>
#include <chrono>
#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <numeric>
#include <random>
#include <regex>
#include <sstream>
#include <thread>

#include "io/atomic_file.h"
#include "io/hdf5_file.h"
#include "io/snapshot.h"
#include "io/xdmf.h"
#include "support/test_support.h"

using namespace banyan;
using particles::Field;
using particles::Particles;
using particles::ParticleStore;

namespace {

const char* kScene = R"(
Scene:
  hydro: true
  self_gravity: true
  boundary: open
TimeIntegration:
  time_end: 1.0
InitialConditions:
  generator: uniform
Snapshots:
  units: internal
InternalUnitSystem:
  UnitLength_in_cgs: 3.0857e21
  UnitMass_in_cgs: 1.989e43
  UnitVelocity_in_cgs: 1e5
)";

scene::Scene make_scene() {
  auto s = scene::Scene::from(scene::Parameters::from_string(kScene, "io_test.yml"));
  s.set_box({2.0, 2.0, 2.0});
  return s;
}

/// Fills every field of `store` with random values valid as initial conditions.
void fill_random(ParticleStore& store, std::size_t n, std::uint64_t first_id, std::mt19937_64& rng) {
  store.resize(n);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  for (Field f : store.fields()) {
    const auto& fi = particles::info(f);
    for (int c = 0; c < fi.components; ++c) {
      for (std::size_t i = 0; i < n; ++i) {
        switch (fi.type) {
          case particles::DataType::f64:
            store.data<double>(f, c)[i] = 2.0 * unit(rng) + (f == Field::velocities ? -1 : 0.01);
            break;
          case particles::DataType::f32:
            store.data<float>(f, c)[i] = float(unit(rng));
            break;
          case particles::DataType::i64:
            store.data<std::int64_t>(f, c)[i] = std::int64_t(rng() >> 1);
            break;
          case particles::DataType::u64:
            store.data<std::uint64_t>(f, c)[i] = rng();
            break;
          case particles::DataType::i8:
            store.data<std::int8_t>(f, c)[i] = std::int8_t(rng() % 56);
            break;
        }
      }
    }
  }
  std::vector<std::uint64_t> ids(n);
  std::iota(ids.begin(), ids.end(), first_id);
  std::shuffle(ids.begin(), ids.end(), rng);
  std::copy(ids.begin(), ids.end(), store.data<std::uint64_t>(Field::particle_ids));
}

Particles random_particles(std::size_t n_gas, std::size_t n_dm, unsigned seed = 7) {
  scene::ModuleSet modules;
  modules.hydro = modules.self_gravity = true;
  Particles p = Particles::for_modules(modules);
  std::mt19937_64 rng(seed);
  fill_random(p.gas(), n_gas, 1, rng);
  fill_random(p.collisionless(), n_dm, 1'000'000, rng);
  return p;
}

/// Component-major store data as the row-major bytes a dataset should hold.
std::vector<std::byte> row_major_bytes(const ParticleStore& store, Field f) {
  const auto& fi = particles::info(f);
  const std::size_t elem = particles::size_of(fi.type), n = store.size();
  const auto src = store.bytes(f);
  std::vector<std::byte> out(src.size());
  for (int c = 0; c < fi.components; ++c)
    for (std::size_t i = 0; i < n; ++i)
      std::memcpy(&out[(i * fi.components + c) * elem], &src[(c * n + i) * elem], elem);
  return out;
}

/// Raw bytes of a dataset read back in the store's element type.
std::vector<std::byte> dataset_bytes(const io::H5Dataset& ds, particles::DataType t) {
  auto as_bytes = [](const auto& v) {
    std::vector<std::byte> out(v.size() * sizeof(v[0]));
    std::memcpy(out.data(), v.data(), out.size());
    return out;
  };
  switch (t) {
    case particles::DataType::f64:
      return as_bytes(ds.read_all<double>());
    case particles::DataType::f32:
      return as_bytes(ds.read_all<float>());
    case particles::DataType::i64:
      return as_bytes(ds.read_all<std::int64_t>());
    case particles::DataType::u64:
      return as_bytes(ds.read_all<std::uint64_t>());
    case particles::DataType::i8:
      return as_bytes(ds.read_all<std::int8_t>());
  }
  return {};
}

bool same_bytes(const ParticleStore& a, const ParticleStore& b, Field f) {
  const auto x = a.bytes(f), y = b.bytes(f);
  return x.size() == y.size() && std::memcmp(x.data(), y.data(), x.size()) == 0;
}

std::string read_text(const std::filesystem::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// gamma_K of sample_info(): the snapshots' SmoothingLength is kSupport * h.
constexpr double kSupport = 1.936492;

io::SnapshotInfo sample_info() {
  io::SnapshotInfo info;
  info.time = 0.375;
  info.step = 42;
  info.output_index = 3;
  info.simd_target = "AVX2";
  info.kernel = "wendland_c2";
  info.kernel_support_factor = kSupport;
  return info;
}

}  // namespace

BOOST_AUTO_TEST_CASE(snapshot_datasets_round_trip_bitwise) {
  const auto dir = testing::scratch_dir("io_round_trip");
  const auto file = dir / "snapshot_0003.hdf5";
  const auto scene = make_scene();
  const Particles p = random_particles(300, 200);
  io::write_snapshot(file, scene, p, sample_info(), false);

  const auto f = io::H5File::open(file);
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    const ParticleStore& store = p.species[s];
    const auto group = f.open_group("PartType" + std::to_string(s));
    for (Field field : store.fields()) {
      const auto& fi = particles::info(field);
      if (!fi.in_snapshot) continue;
      BOOST_TEST_CONTEXT("PartType" << s << "/" << fi.name) {
        BOOST_REQUIRE(group.has(fi.name));
        const auto ds = group.open_dataset(fi.name);
        const auto dims = ds.shape();
        BOOST_TEST(dims[0] == store.size());
        BOOST_TEST(dims.size() == (fi.components == 1 ? 1u : 2u));
        if (field == Field::smoothing_length) {
          // GADGET's convention: the kernel support radius gamma_K h.
          const auto H = ds.read_all<double>();
          const double* h = store.data<double>(field);
          for (std::size_t i = 0; i < store.size(); ++i) BOOST_TEST(H[i] == h[i] * kSupport);
        } else {
          BOOST_TEST((dataset_bytes(ds, fi.type) == row_major_bytes(store, field)));
        }
      }
    }
  }

  // A snapshot is valid initial conditions: the IC fields read back bitwise.
  scene::ModuleSet modules;
  modules.hydro = modules.self_gravity = true;
  Particles back = Particles::for_modules(modules);
  const auto header = io::read_initial_conditions(file, back);
  BOOST_TEST(header.has_box);
  BOOST_TEST(header.box_size[0] == 2.0);
  BOOST_TEST(header.dimension == 3);
  BOOST_TEST(header.time == 0.375);
  BOOST_TEST(header.smoothing_length_divisor == kSupport);
  for (int s = 0; s < particles::kSpeciesCount; ++s) {
    BOOST_TEST(back.species[s].size() == p.species[s].size());
    for (Field field : p.species[s].fields())
      if (particles::info(field).in_ics && field != Field::smoothing_length)
        BOOST_TEST(same_bytes(back.species[s], p.species[s], field), particles::info(field).name);
  }
  // h back to rounding: (h gamma_K) / gamma_K is h within one rounding of each operation.
  const double* h = p.gas().data<double>(Field::smoothing_length);
  const double* h_back = back.gas().data<double>(Field::smoothing_length);
  double worst = 0;
  for (std::size_t i = 0; i < p.gas().size(); ++i) worst = std::max(worst, std::fabs(h_back[i] / h[i] - 1));
  BOOST_TEST_MESSAGE("SmoothingLength read back: largest relative difference " << worst);
  BOOST_TEST(worst <= 2 * std::numeric_limits<double>::epsilon());
}

BOOST_AUTO_TEST_CASE(snapshot_metadata_groups) {
  const auto dir = testing::scratch_dir("io_metadata");
  const auto file = dir / "snapshot_0003.hdf5";
  const auto scene = make_scene();
  io::write_snapshot(file, scene, random_particles(10, 5), sample_info(), false);

  const auto f = io::H5File::open(file);
  const auto h = f.open_group("Header");
  BOOST_TEST(h.read_attribute<double>("BoxSize") == std::vector<double>{2.0});
  BOOST_TEST(
      (h.read_attribute<std::int64_t>("NumPart_ThisFile") == std::vector<std::int64_t>{10, 5, 0, 0, 0, 0}));
  BOOST_TEST(
      (h.read_attribute<std::int64_t>("NumPart_Total") == std::vector<std::int64_t>{10, 5, 0, 0, 0, 0}));
  BOOST_TEST((h.read_attribute<std::int64_t>("NumPart_Total_HighWord") == std::vector<std::int64_t>(6, 0)));
  BOOST_TEST((h.read_attribute<double>("MassTable") == std::vector<double>(6, 0.0)));
  BOOST_TEST(h.read_attribute<double>("Time")[0] == 0.375);
  BOOST_TEST(h.read_attribute<double>("Redshift")[0] == 0.0);
  BOOST_TEST(h.read_attribute<std::int32_t>("Flag_Entropy_ICs")[0] == 0);
  BOOST_TEST(h.read_attribute<std::int32_t>("NumFilesPerSnapshot")[0] == 1);
  BOOST_TEST(h.read_attribute<std::int32_t>("Dimension")[0] == 3);
  BOOST_TEST(h.read_string_attribute("Code") == "Banyan");
  BOOST_TEST(h.read_attribute<double>("HubbleParam")[0] == 1.0);
  BOOST_TEST(h.read_attribute<double>("OmegaLambda")[0] == 0.0);

  const auto u = f.open_group("Units");
  BOOST_TEST(u.read_attribute<double>("UnitLength_in_cm")[0] == 3.0857e21);
  BOOST_TEST(u.read_attribute<double>("UnitMass_in_g")[0] == 1.989e43);
  BOOST_TEST(u.read_attribute<double>("UnitVelocity_in_cm_per_s")[0] == 1e5);
  BOOST_TEST(u.read_attribute<double>("UnitTime_in_s")[0] == scene.units.time_in_cgs());
  BOOST_TEST(u.read_attribute<double>("UnitEnergy_in_cgs")[0] == scene.units.energy_in_cgs());
  BOOST_TEST(u.read_attribute<double>("Unit length in cgs (U_L)")[0] == 3.0857e21);
  BOOST_TEST(u.read_attribute<double>("Unit mass in cgs (U_M)")[0] == 1.989e43);
  BOOST_TEST(u.read_attribute<double>("Unit time in cgs (U_t)")[0] == scene.units.time_in_cgs());
  BOOST_TEST(u.has_attribute("Unit current in cgs (U_I)"));
  BOOST_TEST(u.has_attribute("Unit temperature in cgs (U_T)"));

  const auto params = f.open_group("Parameters");
  for (const auto& [key, value] : scene.params.all())
    BOOST_TEST(params.read_string_attribute(key) == value, key);
  BOOST_TEST(params.read_string_attribute("Scene:hydro") == "true");

  const auto code = f.open_group("Code");
  BOOST_TEST(code.read_string_attribute("Code") == "Banyan");
  BOOST_TEST(code.read_string_attribute("SimdTarget") == "AVX2");
  BOOST_TEST(code.read_string_attribute("Kernel") == "wendland_c2");
  BOOST_TEST(code.read_attribute<double>("Kernel support over h")[0] == kSupport);
  BOOST_TEST(code.read_string_attribute("SmoothingLength convention") == "support radius");
  BOOST_TEST(code.read_string_attribute("SmoothingLength description").find("GADGET") != std::string::npos);
  for (const char* key : {"Version", "GitHash", "Compiler", "Flags"})
    BOOST_TEST(!code.read_string_attribute(key).empty(), key);

  const auto rho = f.open_group("PartType0").open_dataset("Density");
  BOOST_TEST(rho.read_attribute<float>("U_M exponent")[0] == 1.0f);
  BOOST_TEST(rho.read_attribute<float>("U_L exponent")[0] == -3.0f);
  BOOST_TEST(rho.read_attribute<float>("U_t exponent")[0] == 0.0f);
  BOOST_TEST(rho.read_attribute<float>("h-scale exponent")[0] == 0.0f);
  BOOST_TEST(rho.read_attribute<float>("a-scale exponent")[0] == 0.0f);
  BOOST_TEST(rho.read_attribute<double>("Conversion factor to CGS (not including cosmology)")[0] ==
             scene.units.conversion_to_cgs({1, -3, 0, 0}));
  const auto vel = f.open_group("PartType1").open_dataset("Velocities");
  BOOST_TEST(vel.read_attribute<float>("U_t exponent")[0] == -1.0f);
  BOOST_TEST(vel.read_attribute<double>("Conversion factor to CGS (not including cosmology)")[0] ==
                 scene.units.conversion_to_cgs({0, 1, -1, 0}),
             boost::test_tools::tolerance(1e-14));
}

BOOST_AUTO_TEST_CASE(empty_species_are_not_written) {
  const auto dir = testing::scratch_dir("io_empty_species");
  const auto file = dir / "snapshot_0000.hdf5";
  io::write_snapshot(file, make_scene(), random_particles(0, 20), sample_info(), false);
  const auto f = io::H5File::open(file);
  BOOST_TEST(!f.has("PartType0"));
  BOOST_TEST(f.has("PartType1"));
  BOOST_TEST(f.open_group("Header").read_attribute<std::int64_t>("NumPart_ThisFile")[0] == 0);
}

BOOST_AUTO_TEST_CASE(initial_conditions_round_trip) {
  const auto dir = testing::scratch_dir("io_ic_round_trip");
  for (int dimension : {1, 2, 3}) {
    BOOST_TEST_CONTEXT("dimension " << dimension) {
      const auto file = dir / ("ics_" + std::to_string(dimension) + "d.hdf5");
      const Particles p = random_particles(50, 30, 11 + dimension);
      const std::array<double, 3> box{4.0, dimension > 1 ? 4.0 : 1.0, dimension > 2 ? 4.0 : 1.0};
      io::write_initial_conditions(file, p, box, dimension);

      scene::ModuleSet modules;
      modules.hydro = modules.self_gravity = true;
      Particles back = Particles::for_modules(modules);
      const auto header = io::read_initial_conditions(file, back);
      BOOST_TEST(header.dimension == dimension);
      BOOST_TEST(header.has_box);
      BOOST_TEST(header.box_size[0] == 4.0);
      BOOST_TEST(!header.entropy_flag);
      for (int s = 0; s < particles::kSpeciesCount; ++s) {
        BOOST_TEST(back.species[s].size() == p.species[s].size());
        for (Field field : {Field::coordinates, Field::velocities, Field::masses, Field::particle_ids,
                            Field::smoothing_length, Field::internal_energy})
          if (p.species[s].has(field))
            BOOST_TEST(same_bytes(back.species[s], p.species[s], field), particles::info(field).name);
      }
      // Only the IC fields are written.
      const auto gas = io::H5File::open(file).open_group("PartType0");
      BOOST_TEST(!gas.has("Density"));
      BOOST_TEST(!gas.has("Acceleration"));
    }
  }
}

BOOST_AUTO_TEST_CASE(non_cubic_box_is_written_as_three_sides) {
  const auto dir = testing::scratch_dir("io_box");
  const auto file = dir / "ics.hdf5";
  io::write_initial_conditions(file, random_particles(8, 0), {2.0, 0.5, 0.25}, 3);
  BOOST_TEST((io::H5File::open(file).open_group("Header").read_attribute<double>("BoxSize") ==
              std::vector<double>{2.0, 0.5, 0.25}));
  scene::ModuleSet modules;
  modules.hydro = true;
  Particles back = Particles::for_modules(modules);
  const auto header = io::read_initial_conditions(file, back);
  BOOST_TEST((header.box_size == std::array<double, 3>{2.0, 0.5, 0.25}));
}

BOOST_AUTO_TEST_CASE(xdmf_sidecar_names_the_datasets) {
  const auto dir = testing::scratch_dir("io_xdmf");
  const auto file = dir / "snapshot_0007.hdf5";
  Particles p = random_particles(12, 7);
  // IDs past 2^33 (read as 32-bit if declared UInt Precision="8").
  std::uint64_t* ids = p.gas().data<std::uint64_t>(Field::particle_ids);
  for (std::size_t i = 0; i < p.gas().size(); ++i) ids[i] += (std::uint64_t(1) << 33) + 5;
  io::write_snapshot(file, make_scene(), p, sample_info(), true);
  const auto xmf = dir / "snapshot_0007.xmf";
  BOOST_REQUIRE(std::filesystem::exists(xmf));
  const std::string text = read_text(xmf);
  for (const char* needle :
       {"<Xdmf Version=\"2.0\">", "TopologyType=\"Polyvertex\" NumberOfElements=\"12\" NodesPerElement=\"1\"",
        "TopologyType=\"Polyvertex\" NumberOfElements=\"7\" NodesPerElement=\"1\"",
        "<DataItem Dimensions=\"12\" NumberType=\"Int\" Precision=\"4\" Format=\"HDF\">"
        "snapshot_0007.hdf5:/XdmfTopology/PartType0</DataItem>",
        "GeometryType=\"XYZ\"", "snapshot_0007.hdf5:/PartType0/Coordinates",
        "snapshot_0007.hdf5:/PartType0/Density", "snapshot_0007.hdf5:/PartType0/SmoothingLength",
        "snapshot_0007.hdf5:/PartType1/Velocities",
        "<DataItem Dimensions=\"7\" NumberType=\"Int\" Precision=\"8\" Format=\"HDF\">"
        "snapshot_0007.hdf5:/PartType1/ParticleIDs</DataItem>",
        "Dimensions=\"12 3\"", "Name=\"Velocities\" AttributeType=\"Vector\"",
        "Name=\"Density\" AttributeType=\"Scalar\"", "<Time Value=\"0.375\"/>"})
    BOOST_TEST(text.find(needle) != std::string::npos, needle);
  BOOST_TEST(text.find("PartType1/Density") == std::string::npos);
  BOOST_TEST(text.find("UInt") == std::string::npos);
  // The vertex lists: 0..N-1 per species.
  const auto topology = io::H5File::open(file).open_group("XdmfTopology");
  for (const auto& [group, n] : {std::pair{"PartType0", 12}, std::pair{"PartType1", 7}}) {
    std::vector<std::int64_t> expected(n);
    std::iota(expected.begin(), expected.end(), 0);
    BOOST_TEST((topology.open_dataset(group).read_all<std::int64_t>() == expected), group);
  }
  // The structure ParaView's readers need (tests/io/check_xdmf.py: XML, shapes, types, times).
  std::string out;
  const int rc = testing::run_command(
      "/usr/bin/python3 " + testing::source_path("tests/io/check_xdmf.py").string() + " " + xmf.string(),
      &out);
  BOOST_TEST(rc == 0, out);
  // No temporary files are left behind.
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    BOOST_TEST(entry.path().filename().string().find(".tmp") == std::string::npos, entry.path());
}

BOOST_AUTO_TEST_CASE(xdmf_time_series_holds_the_runs_snapshots) {
  const auto dir = testing::scratch_dir("io_xdmf_series");
  auto scene = make_scene();
  const Particles p = random_particles(20, 6);
  const auto write = [&](int index, double time) {
    io::SnapshotInfo info = sample_info();
    info.time = time;
    info.output_index = index;
    char name[32];
    std::snprintf(name, sizeof name, "snapshot_%04d.hdf5", index);
    io::write_snapshot(dir / name, scene, p, info, true);
  };
  const auto series = dir / "snapshots.xmf";
  const auto check_series = [&](int count, const std::string& times) {
    std::string out;
    const int rc =
        testing::run_command("/usr/bin/python3 " + testing::source_path("tests/io/check_xdmf.py").string() +
                                 " " + series.string() + " --series " + std::to_string(count),
                             &out);
    BOOST_TEST(rc == 0, out);
    BOOST_TEST(out.find("times " + times) != std::string::npos, out);
  };
  BOOST_TEST((io::xdmf_series_path(dir / "snapshot_0003.hdf5") == series));
  BOOST_TEST((io::xdmf_series_path(dir / "run_12.hdf5") == dir / "runs.xmf"));
  BOOST_TEST(!io::xdmf_series_path(dir / "dump_nonfinite.hdf5"));
  write(0, 0.0);
  write(1, 0.25);
  write(2, 0.5);
  check_series(3, "[0.0, 0.25, 0.5]");
  BOOST_TEST(read_text(series).find("CollectionType=\"Temporal\"") != std::string::npos);
  // A restart from before snapshot 1 writes it again: the series drops the old snapshot 2 until
  // it is written again, then holds the new one.
  write(1, 0.3);
  check_series(2, "[0.0, 0.3]");
  write(2, 0.6);
  check_series(3, "[0.0, 0.3, 0.6]");
  // Other files of the folder are not part of it.
  io::write_snapshot(dir / "dump_nonfinite.hdf5", scene, p, sample_info(), true);
  std::ofstream(dir / "snapshot_0001.hdf5.tmp.1") << "partial";
  std::ofstream(dir / "other_0001.hdf5") << "not HDF5";
  write(3, 0.75);
  check_series(4, "[0.0, 0.3, 0.6, 0.75]");
  // Snapshots in GADGET's units: the times are the files' /Header Time (check_xdmf compares).
  scene = scene::Scene::from(scene::Parameters::from_string(
      std::string(kScene).replace(std::string(kScene).find("units: internal"), 15, "units: gadget"),
      "io_test.yml"));
  scene.set_box({2.0, 2.0, 2.0});
  write(4, 1.0);
  check_series(5, "[0.0, 0.3, 0.6, 0.75, ");
  const double t4 =
      io::H5File::open(dir / "snapshot_0004.hdf5").open_group("Header").read_attribute<double>("Time")[0];
  BOOST_TEST(t4 == scene.units.time_in_cgs() / (3.0856775814913673e21 / 1e5),
             boost::test_tools::tolerance(1e-6));
}

BOOST_AUTO_TEST_CASE(snapshot_committed_in_background_is_the_same_file) {
  // The run's snapshots go into place on io::BackgroundCommit's thread: when write_snapshot
  // returns, the file is complete under its temporary name and the sidecar and series already
  // name it; after wait() it is in place, byte for byte the file written without it.
  const auto dir = testing::scratch_dir("io_background_commit");
  const auto scene = make_scene();
  const Particles p = random_particles(40, 10);
  io::write_snapshot(dir / "direct_0000.hdf5", scene, p, sample_info(), true);
  io::BackgroundCommit commit;
  const auto file = dir / "snapshot_0000.hdf5";
  io::write_snapshot(file, scene, p, sample_info(), true, {}, &commit);
  BOOST_TEST(commit.pending());
  BOOST_TEST(read_text(dir / "snapshots.xmf").find("snapshot_0000.hdf5:") != std::string::npos);
  commit.wait();
  BOOST_TEST(!commit.pending());
  BOOST_TEST(read_text(file) == read_text(dir / "direct_0000.hdf5"));
  BOOST_TEST(read_text(io::xdmf_path(file)) ==
             std::regex_replace(read_text(dir / "direct_0000.xmf"), std::regex("direct_0000"), "snapshot_0000"));
  for (const auto& entry : std::filesystem::directory_iterator(dir))
    BOOST_TEST(entry.path().filename().string().find(".tmp") == std::string::npos, entry.path());

  // A commit that fails (its folder removed under it) throws from wait(), naming the file,
  // and the next submit starts nothing until it was reported.
  const auto gone = testing::scratch_dir("io_background_commit_gone");
  const auto tmp = gone / "snapshot_0001.hdf5.tmp.1";
  io::write_text(tmp, "bytes");
  std::filesystem::remove_all(gone);
  commit.submit({{tmp, gone / "snapshot_0001.hdf5"}});
  BOOST_CHECK_EXCEPTION(commit.wait(), std::filesystem::filesystem_error, [&](const auto& e) {
    return std::string(e.what()).find("snapshot_0001.hdf5") != std::string::npos;
  });
  BOOST_TEST(!commit.pending());
  // Reported by the next snapshot instead, which is complete and stays in place.
  io::write_text(tmp.parent_path().parent_path() / "orphan.tmp", "bytes");
  commit.submit({{tmp.parent_path().parent_path() / "orphan.tmp", gone / "snapshot_0001.hdf5"}});
  const auto next = dir / "snapshot_0002.hdf5";
  BOOST_CHECK_EXCEPTION(io::write_snapshot(next, scene, p, sample_info(), true, {}, &commit),
                        std::filesystem::filesystem_error, [&](const auto& e) {
                          return std::string(e.what()).find("snapshot_0001.hdf5") != std::string::npos;
                        });
  BOOST_TEST(read_text(next) == read_text(dir / "direct_0000.hdf5"));
  BOOST_TEST(!commit.pending());
  std::filesystem::remove(tmp.parent_path().parent_path() / "orphan.tmp");

  // A rename that fails (a folder of that name is in the way): the file stays complete under
  // its temporary name; its sidecar, which describes it, is not left behind.
  std::filesystem::create_directories(dir / "blocked_0003.hdf5" / "in_the_way");
  const io::PendingFile data{dir / "blocked_0003.hdf5.tmp.1", dir / "blocked_0003.hdf5"},
      sidecar{dir / "blocked_0003.xmf.tmp.1", dir / "blocked_0003.xmf"};
  io::write_text(data.tmp, "bytes");
  io::write_text(sidecar.tmp, "xml");
  commit.submit({data, sidecar});
  BOOST_CHECK_THROW(commit.wait(), std::filesystem::filesystem_error);
  BOOST_TEST(read_text(data.tmp) == "bytes");
  BOOST_TEST(!std::filesystem::exists(sidecar.tmp));
  BOOST_TEST(!std::filesystem::exists(sidecar.final_path));
}

BOOST_AUTO_TEST_CASE(kill_during_write_leaves_old_file_intact) {
  const auto dir = testing::scratch_dir("io_kill");
  const auto file = dir / "snapshot_0000.hdf5";
  const auto scene = make_scene();
  const Particles old = random_particles(100, 50);
  io::write_snapshot(file, scene, old, sample_info(), false);

  // The child writes a bigger snapshot but may not grow a file past 4 MiB: at that point the
  // kernel sends it SIGXFSZ, whose handler parks it mid-write until the parent kills it. So the
  // kill lands half-way through the write however the machine schedules the two processes.
  constexpr rlim_t kLimit = rlim_t(4) << 20;
  const pid_t child = fork();
  BOOST_REQUIRE(child >= 0);
  if (child == 0) {
    const rlimit limit{kLimit, kLimit};
    setrlimit(RLIMIT_FSIZE, &limit);
    signal(SIGXFSZ, [](int) {
      for (;;) pause();
    });
    Particles big = Particles::for_modules(scene.modules);
    big.gas().resize(200'000);  // tens of MiB
    try {
      io::write_snapshot(file, scene, big, sample_info(), false);
    } catch (...) {
      _exit(2);
    }
    _exit(0);
  }
  // Kill the child once its temporary file holds over a MiB.
  const std::string tmp_prefix = file.filename().string() + ".tmp";
  std::filesystem::path tmp;
  bool finished = false;
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(60);
  while (tmp.empty() && !finished && std::chrono::steady_clock::now() < deadline) {
    for (const auto& entry : std::filesystem::directory_iterator(dir)) {
      std::error_code ec;
      const auto size = entry.file_size(ec);
      if (!ec && size > (1u << 20) && entry.path().filename().string().rfind(tmp_prefix, 0) == 0)
        tmp = entry.path();
    }
    if (tmp.empty()) {
      finished = waitpid(child, nullptr, WNOHANG) != 0;
      std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
  }
  kill(child, SIGKILL);
  int status = 0;
  if (!finished) waitpid(child, &status, 0);
  BOOST_REQUIRE_MESSAGE(!finished, "the child ended before it could be killed");
  BOOST_REQUIRE_MESSAGE(!tmp.empty(), "the child's temporary file never grew past 1 MiB");
  BOOST_TEST((WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL));

  // The final name still holds the old, complete snapshot.
  scene::ModuleSet modules;
  modules.hydro = modules.self_gravity = true;
  Particles back = Particles::for_modules(modules);
  io::read_initial_conditions(file, back);
  BOOST_TEST(back.gas().size() == 100u);
  BOOST_TEST(back.collisionless().size() == 50u);
  BOOST_TEST(same_bytes(back.gas(), old.gas(), Field::coordinates));
  BOOST_TEST(same_bytes(back.collisionless(), old.collisionless(), Field::particle_ids));
  // The partial data lives only under the temporary name.
  BOOST_TEST(std::filesystem::exists(tmp));
  std::filesystem::remove(tmp);
}
