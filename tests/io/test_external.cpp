// Files from and for other tools: SWIFT-style ICs written by h5py load with the right values;
// yt 4.1 loads a snapshot with its GADGET-HDF5 frontend, units and values intact, and projects
// a uniform lattice uniformly; the XDMF files of 1D, 2D and 3D runs have the structure
// ParaView's readers need; a snapshot read back as initial conditions gives the same run.
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <limits>
#include <map>

#include "io/hdf5_file.h"
#include "io/snapshot.h"
#include "support/test_support.h"

using namespace banyan;
using particles::Field;
using particles::Particles;

namespace {

/// Runs a script of tests/io with /usr/bin/python3, HOME and caches in `dir`, no network.
int run_python(const std::string& script, const std::string& args, const std::filesystem::path& dir,
               std::string* out) {
  const std::string env =
      "env HOME=" + dir.string() + " XDG_CONFIG_HOME=" + dir.string() + " MPLCONFIGDIR=" + dir.string() +
      " XDG_CACHE_HOME=" + dir.string() +
      " PYTHONDONTWRITEBYTECODE=1 no_proxy='*' http_proxy=http://127.0.0.1:9 https_proxy=http://127.0.0.1:9 ";
  return testing::run_command(
      env + "/usr/bin/python3 " + testing::source_path("tests/io/" + script).string() + " " + args, out);
}

}  // namespace

BOOST_AUTO_TEST_CASE(swift_style_ics_from_h5py_load) {
  const auto dir = testing::scratch_dir("io_swift_ics");
  const auto file = dir / "swift_ics.hdf5";
  std::string out;
  BOOST_REQUIRE_MESSAGE(run_python("make_swift_ics.py", file.string(), dir, &out) == 0, out);

  scene::ModuleSet modules;
  modules.hydro = modules.self_gravity = true;
  Particles p = Particles::for_modules(modules);
  const auto header = io::read_initial_conditions(file, p);
  BOOST_TEST(header.has_box);
  BOOST_TEST((header.box_size == std::array<double, 3>{1, 1, 1}));
  BOOST_TEST(header.dimension == 3);

  const auto& gas = p.gas();
  BOOST_REQUIRE(gas.size() == 64u);
  for (std::size_t i = 0; i < 64; ++i) {
    const double ix = double(i % 4), iy = double((i / 4) % 4), iz = double(i / 16);
    BOOST_TEST_CONTEXT("gas particle " << i) {
      BOOST_TEST(gas.data<double>(Field::coordinates, 0)[i] == (ix + 0.5) / 4);
      BOOST_TEST(gas.data<double>(Field::coordinates, 1)[i] == (iy + 0.5) / 4);
      BOOST_TEST(gas.data<double>(Field::coordinates, 2)[i] == (iz + 0.5) / 4);
      BOOST_TEST(gas.data<double>(Field::velocities, 0)[i] == (ix - 1.5) * 0.5);
      BOOST_TEST(gas.data<double>(Field::velocities, 2)[i] == -0.25 * iz);
      BOOST_TEST(gas.data<double>(Field::masses)[i] == 1.0 / 64);
      BOOST_TEST(gas.data<double>(Field::smoothing_length)[i] == double(float(0.3)));
      BOOST_TEST(gas.data<double>(Field::internal_energy)[i] == 1.5 + 0.25 * double(i % 4));
      BOOST_TEST(gas.data<std::uint64_t>(Field::particle_ids)[i] == i + 1);
      BOOST_TEST(gas.data<double>(Field::density)[i] == 0.0);  // absent: left zero
    }
  }
  const auto& dm = p.collisionless();
  BOOST_REQUIRE(dm.size() == 8u);
  for (std::size_t k = 0; k < 8; ++k) {
    BOOST_TEST_CONTEXT("collisionless particle " << k) {
      BOOST_TEST(dm.data<double>(Field::coordinates, 0)[k] == 0.1 * double(k));
      BOOST_TEST(dm.data<double>(Field::coordinates, 2)[k] == 0.3);
      BOOST_TEST(dm.data<double>(Field::velocities, 0)[k] == 0.25 * double(k));
      BOOST_TEST(dm.data<double>(Field::velocities, 2)[k] == -1.0);
      BOOST_TEST(dm.data<double>(Field::masses)[k] == 0.5);  // from MassTable[1]
      BOOST_TEST(dm.data<std::uint64_t>(Field::particle_ids)[k] == 1001 + k);
    }
  }
}

BOOST_AUTO_TEST_CASE(yt_loads_snapshot_as_gadget_hdf5) {
  const auto dir = testing::scratch_dir("io_yt");
  const auto file = dir / "snapshot_0001.hdf5";
  const char* yaml = R"(
Scene:
  hydro: true
  self_gravity: true
  boundary: open
TimeIntegration:
  time_end: 1.0
InitialConditions:
  generator: uniform
InternalUnitSystem:
  UnitLength_in_cgs: 3.0856775814913673e18
  UnitMass_in_cgs: 1.98840987e33
  UnitVelocity_in_cgs: 1e5
)";
  auto scene = scene::Scene::from(scene::Parameters::from_string(yaml, "yt_test.yml"));
  scene.set_box({1.0, 1.0, 1.0});
  Particles p = Particles::for_modules(scene.modules);
  p.gas().resize(64);
  p.collisionless().resize(32);
  for (int s = 0; s < 2; ++s) {
    auto& store = p.species[s];
    for (std::size_t i = 0; i < store.size(); ++i) {
      const std::uint64_t id = (s == 0 ? 1 : 1001) + i;
      store.data<std::uint64_t>(Field::particle_ids)[i] = id;
      for (int c = 0; c < 3; ++c)
        store.data<double>(Field::coordinates, c)[i] = double((i * 7 + c * 3) % 16) / 16 + 1.0 / 32;
      store.data<double>(Field::masses)[i] = 1.0;
      store.data<double>(Field::velocities, 0)[i] = 0.5;
      if (s == 0) {
        store.data<double>(Field::density)[i] = 1.0 + 0.01 * double(id);
        store.data<double>(Field::smoothing_length)[i] = 0.2;
      }
    }
  }
  io::write_snapshot(file, scene, p, {}, false);

  std::string out;
  // Internal units Msun, pc, km/s: the snapshot is converted to GADGET's for yt.
  const std::string args = file.string() + " 3.0856775814913673e18 1.98840987e33 1e5 64 32";
  const int rc = run_python("yt_load.py", args, dir, &out);
  BOOST_TEST(rc == 0, out);
  BOOST_TEST(out.find("yt_load: OK") != std::string::npos, out);
}

namespace {

/// Output folder of `banyan run SCENE ARGS`, run once per test program.
const std::filesystem::path& run_once(const std::string& name, const std::string& scene,
                                      const std::string& args) {
  static std::map<std::string, std::filesystem::path> runs;
  if (auto it = runs.find(name); it != runs.end()) return it->second;
  const auto dir = testing::scratch_dir("io_run_" + name);
  std::string out;
  const int rc = testing::run_command(testing::banyan_exe() + " run " +
                                          testing::source_path("inputs/" + scene).string() + " " + args +
                                          " --quiet --threads 1 --output " + (dir / "run").string(),
                                      &out);
  BOOST_REQUIRE_MESSAGE(rc == 0, out);
  return runs[name] = dir / "run";
}

/// Sedov 16^3 (the ambient medium is a uniform lattice at t = 0), snapshots at t = 0, 1e-4, 2e-4.
const std::filesystem::path& sedov_run() {
  return run_once("sedov", "sedov_3d.yml",
                  "-P InitialConditions:n:16 -P TimeIntegration:time_end:2e-4 -P Snapshots:delta_time:1e-4");
}

/// Evrard's sphere (open boundary), 1000 particles, one snapshot at t = 0.
const std::filesystem::path& evrard_run() {
  return run_once(
      "evrard", "evrard.yml",
      "-P InitialConditions:n:1000 -P TimeIntegration:time_end:1e-3 -P Snapshots:delta_time:1e-3");
}

std::vector<double> dataset(const std::filesystem::path& file, const std::string& name) {
  return io::H5File::open(file).open_group("PartType0").open_dataset(name).read_all<double>();
}

}  // namespace

BOOST_AUTO_TEST_CASE(yt_projects_a_uniform_lattice_uniformly) {
  // yt's GADGET-HDF5 frontend takes SmoothingLength for the kernel support radius: with
  // SWIFT's h its projections show the particle lattice (0.72..1.28 of the mean at 32^3).
  const auto lattice = sedov_run() / "snapshot_0000.hdf5", open = evrard_run() / "snapshot_0000.hdf5";
  std::string out;
  const int rc = run_python("yt_projection.py", lattice.string() + " " + open.string() + " 0.01",
                            lattice.parent_path(), &out);
  BOOST_TEST_MESSAGE(out);
  BOOST_TEST(rc == 0, out);
  BOOST_TEST(out.find("yt_projection: OK") != std::string::npos, out);
}

BOOST_AUTO_TEST_CASE(xdmf_of_1d_2d_3d_runs_has_the_structure_paraview_reads) {
  const std::filesystem::path runs[] = {
      run_once("sod", "sod_1d.yml",
               "-P InitialConditions:n:56 -P TimeIntegration:time_end:2e-3 -P Snapshots:delta_time:1e-3"),
      run_once("gresho", "gresho_2d.yml",
               "-P InitialConditions:n:16 -P TimeIntegration:time_end:2e-3 -P Snapshots:delta_time:1e-3"),
      sedov_run()};
  for (const auto& run : runs) {
    std::string out;
    const std::string args = (run / "snapshots.xmf").string() + " " + (run / "snapshot_0000.xmf").string() +
                             " " + (run / "snapshot_0002.xmf").string() + " --series 3";
    const int rc = testing::run_command(
        "/usr/bin/python3 " + testing::source_path("tests/io/check_xdmf.py").string() + " " + args, &out);
    BOOST_TEST_MESSAGE(out);
    BOOST_TEST(rc == 0, out);
  }
}

BOOST_AUTO_TEST_CASE(snapshot_read_as_initial_conditions_gives_the_same_first_density) {
  const auto first = sedov_run() / "snapshot_0000.hdf5";
  // The smoothing lengths read back: the snapshot's support radius over its gamma_K, to rounding.
  Particles p = Particles::for_modules(scene::ModuleSet{.hydro = true});
  const auto header = io::read_initial_conditions(first, p);
  BOOST_TEST((header.smoothing_length_convention == io::SmoothingLengthConvention::support_radius));
  const auto H = dataset(first, "SmoothingLength");
  const double gamma =
      io::H5File::open(first).open_group("Code").read_attribute<double>("Kernel support over h")[0];
  BOOST_TEST(gamma == 1.8257418583505538, boost::test_tools::tolerance(1e-12));  // cubic spline, 3D
  const double* h = p.gas().data<double>(Field::smoothing_length);
  double worst_h = 0;
  for (std::size_t i = 0; i < H.size(); ++i) worst_h = std::max(worst_h, std::fabs(h[i] * gamma / H[i] - 1));
  BOOST_TEST(worst_h <= 2 * std::numeric_limits<double>::epsilon());

  // A run from that snapshot computes the same densities and keeps the smoothing lengths.
  const auto again = run_once("sedov_again", "sedov_3d.yml",
                              "-P InitialConditions:file_name:" + first.string() +
                                  " -P TimeIntegration:time_end:1e-4 -P Snapshots:delta_time:1e-4") /
                     "snapshot_0000.hdf5";
  double worst_rho = 0, worst_H = 0;
  const auto rho = dataset(first, "Density"), rho_again = dataset(again, "Density");
  const auto H_again = dataset(again, "SmoothingLength");
  BOOST_REQUIRE(rho_again.size() == rho.size());
  for (std::size_t i = 0; i < rho.size(); ++i) {
    worst_rho = std::max(worst_rho, std::fabs(rho_again[i] / rho[i] - 1));
    worst_H = std::max(worst_H, std::fabs(H_again[i] / H[i] - 1));
  }
  BOOST_TEST_MESSAGE("snapshot as ICs: h back to "
                     << worst_h << "; first density computation: smoothing lengths to " << worst_H
                     << ", densities to " << worst_rho);
  BOOST_TEST(worst_H < 1e-12);
  BOOST_TEST(worst_rho < 1e-12);
}
