// Runs that leave the comfortable range: particles flying out of an open box (the domain is
// refitted at rebuilds), a particle so fast that its time-step falls below dt_min (a
// NumericalError naming the particle; exit 3 from the command line), and the NaN detector
// (Scheduler:check_finite) stopping a run at the first non-finite value with the particle ID,
// the field, the step and the task that wrote it (exit 3), leaving dump_nonfinite.hdf5.
#include <algorithm>
#include <boost/test/unit_test.hpp>
#include <fstream>
#include <regex>

#include "base/error.h"
#include "extremes.h"
#include "io/snapshot.h"

using namespace banyan;
using particles::Field;

namespace {

std::string run_banyan(const std::string& args, int& status) {
  std::string out;
  status = testing::run_command(testing::banyan_exe() + " " + args, &out);
  return out;
}

/// Writes `yaml` to DIR/scene.yml and returns the path.
std::filesystem::path write_scene(const std::filesystem::path& dir, const std::string& yaml) {
  const auto f = dir / "scene.yml";
  std::ofstream(f) << yaml;
  return f;
}

/// Largest distance of a particle from the centre of mass.
double outer_radius(const particles::ParticleStore& s) {
  std::array<double, 3> com{0, 0, 0};
  double m = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    m += s.data<double>(Field::masses)[i];
    for (int d = 0; d < 3; ++d)
      com[d] += s.data<double>(Field::masses)[i] * s.data<double>(Field::coordinates, d)[i];
  }
  double r = 0;
  for (std::size_t i = 0; i < s.size(); ++i)
    r = std::max(r, std::hypot(s.data<double>(Field::coordinates, 0)[i] - com[0] / m,
                               s.data<double>(Field::coordinates, 1)[i] - com[1] / m,
                               s.data<double>(Field::coordinates, 2)[i] - com[2] / m));
  return r;
}

/// Two gas particles in an open box (hydro only), for the NaN detector.
const char* kTwoGas = R"(Scene:
  boundary: open
  hydro: true
  box_size: 4
TimeIntegration:
  time_end: 0.1
  dt_max: 0.01
  dt_min: 1e-300
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 1e300
InitialConditions:
  generator: uniform
SPH:
  h_max: 1
)";

/// 512 gas particles on a lattice in a periodic box, leaves of 8.
const char* kLattice = R"(Scene:
  boundary: periodic
  hydro: true
TimeIntegration:
  time_end: 0.01
  dt_max: 0.01
  dt_min: 1e-300
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 1e300
InitialConditions:
  generator: uniform
  n: 8
  background_u: 1
Scheduler:
  cell_split_size: 8
)";

/// The NaN detector's message names `dir`/dump_nonfinite.hdf5, which opens as a snapshot whose
/// PartType`species` holds particle `id`, with a non-finite value in its dataset `field`.
void check_dump(const std::string& message, const std::filesystem::path& dir, int species, std::uint64_t id,
                const std::string& field) {
  const auto dump = dir / "dump_nonfinite.hdf5";
  BOOST_TEST(message.find("; state dumped to " + dump.string()) != std::string::npos, message);
  BOOST_TEST_REQUIRE(std::filesystem::exists(dump), dump.string());
  const auto f = io::H5File::open(dump);
  const auto group = f.open_group("PartType" + std::to_string(species));
  const auto ids = group.open_dataset("ParticleIDs").read_all<std::uint64_t>();
  const auto at = std::find(ids.begin(), ids.end(), id);
  BOOST_TEST_REQUIRE((at != ids.end()), "particle ID " << id << " not in " << dump.string());
  BOOST_TEST_REQUIRE(group.has(field), field << " not in " << dump.string());
  const auto values = group.open_dataset(field).read_all<double>();
  BOOST_TEST_REQUIRE(values.size() % ids.size() == 0);
  const std::size_t components = values.size() / ids.size(), i = std::size_t(at - ids.begin());
  bool finite = true;
  for (std::size_t c = 0; c < components; ++c) finite = finite && std::isfinite(values[i * components + c]);
  BOOST_TEST(!finite, field << " of particle ID " << id << " is finite in " << dump.string());
}

}  // namespace

BOOST_AUTO_TEST_CASE(particles_leaving_an_open_box) {
  // A Hubble flow v = 5 x of 2000 collisionless particles (a Plummer sphere) with G = 1e-12:
  // forces negligible (displacements ~G M t^2 / r^2 ~ 1e-12), so every particle must end at
  // x0 (1 + 5 t): 11 times the initial domain at t = 2. The space follows them by rebuilding
  // over the particles' bounding box; nothing may be lost or left behind.
  const std::string yaml = R"(Scene:
  boundary: open
  self_gravity: true
PhysicalConstants:
  G: 1e-12
TimeIntegration:
  time_end: 2
  dt_max: 0.05
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 0.1
InitialConditions:
  generator: plummer
  n: 2000
)";
  auto scene = testing::scene_of(yaml);
  auto p = ics::load_initial_conditions(scene);
  auto& c = p.collisionless();
  std::vector<std::array<double, 3>> x0(c.size());
  for (std::size_t i = 0; i < c.size(); ++i)
    for (int d = 0; d < 3; ++d) {
      x0[i][d] = c.data<double>(Field::coordinates, d)[i];
      c.data<double>(Field::velocities, d)[i] = 5 * x0[i][d];
    }
  std::vector<std::uint64_t> ids(c.data<std::uint64_t>(Field::particle_ids),
                                 c.data<std::uint64_t>(Field::particle_ids) + c.size());
  auto e = testing::run_engine(scene, std::move(p), "open_box_hubble_flow");
  const auto& s = e->particles().collisionless();
  BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
  BOOST_TEST(s.size() == ids.size());
  double worst = 0;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const std::uint64_t id = s.data<std::uint64_t>(Field::particle_ids)[i];
    const std::size_t k = static_cast<std::size_t>(std::find(ids.begin(), ids.end(), id) - ids.begin());
    BOOST_TEST_REQUIRE(k < ids.size());
    for (int d = 0; d < 3; ++d)
      worst = std::max(worst, std::fabs(s.data<double>(Field::coordinates, d)[i] - 11 * x0[k][d]) /
                                  (11 * std::hypot(x0[k][0], x0[k][1], x0[k][2])));
  }
  std::size_t covered = 0;
  for (auto leaf : e->space().leaves()) covered += e->space().cells()[leaf].size();
  BOOST_TEST_MESSAGE("open box: " << e->space().rebuild_count()
                                  << " rebuilds, largest relative position error " << worst);
  BOOST_TEST(covered == s.size());             // every particle in a leaf of the refitted domain
  BOOST_TEST(e->space().rebuild_count() > 2);  // the domain was refitted as it grew
  BOOST_TEST(worst < 1e-9);                    // drift x += v dt is exact up to round-off
}

BOOST_AUTO_TEST_CASE(a_gas_ball_expanding_into_vacuum) {
  // An open box of hot gas (Evrard's sphere, hydro only, u raised to 2): it blows apart into
  // the vacuum, its outer particles reaching several times the initial radius; the smoothing
  // lengths of the outermost grow to SPH:h_max. Energy is conserved to the integrator's error.
  const std::string yaml = R"(Scene:
  boundary: open
  hydro: true
TimeIntegration:
  time_end: 1
  dt_max: 0.01
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 0.05
InitialConditions:
  generator: evrard
  n: 1000
)";
  auto scene = testing::scene_of(yaml);
  auto p = ics::load_initial_conditions(scene);
  auto& g = p.gas();
  for (std::size_t i = 0; i < g.size(); ++i) g.data<double>(Field::internal_energy)[i] = 2;
  const double r0 = outer_radius(g);
  const auto s0 = engine::compute_statistics(p);
  auto e = testing::run_engine(scene, std::move(p), "open_box_gas");
  const auto& s = e->particles().gas();
  BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
  const double r1 = outer_radius(s);
  const auto st = testing::summarize_statistics(testing::run_dir("open_box_gas"), s0.e_tot());
  BOOST_TEST_MESSAGE("gas into vacuum: radius " << r0 << " -> " << r1 << ", " << e->step() << " steps, "
                                                << e->space().rebuild_count() << " rebuilds, energy drift "
                                                << st.max_energy_drift);
  BOOST_TEST(r1 > 2 * r0);
  BOOST_TEST(st.all_finite);
  BOOST_TEST(st.min_e_int >= 0.0);
  // Measured ~1e-4 (free surface, particles at h_max); 1e-3 as for the empty-cells test.
  BOOST_TEST(st.max_energy_drift < 1e-3);
}

BOOST_AUTO_TEST_CASE(a_very_fast_particle_stops_the_run_below_dt_min) {
  // One particle of a 10^3 lattice of gas moving at 1e7 (sound speed 1): its signal velocity
  // makes the CFL step ~1e-9 h, below TimeIntegration:dt_min = 1e-6. The run stops at once
  // with a NumericalError that names a particle (the fast one, or a neighbour it approaches:
  // their signal velocities are the same) and dt_min; from the command line: exit 3.
  const std::string yaml = R"(Scene:
  boundary: periodic
  hydro: true
TimeIntegration:
  time_end: 0.05
  dt_max: 0.01
  dt_min: 1e-6
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 1e300
InitialConditions:
  generator: uniform
  n: 10
  background_u: 1
)";
  auto scene = testing::scene_of(yaml);
  auto p = ics::load_initial_conditions(scene);
  const std::uint64_t fast_id = 555;
  auto& g = p.gas();
  std::size_t fast = 0;
  for (std::size_t i = 0; i < g.size(); ++i)
    if (g.data<std::uint64_t>(Field::particle_ids)[i] == fast_id) fast = i;
  g.data<double>(Field::velocities, 0)[fast] = 1e7;
  const auto dir = testing::scratch_dir("dt_min_fast");
  io::write_initial_conditions(dir / "fast.hdf5", p, scene.box_size, 3);
  const std::array<double, 3> xf{g.data<double>(Field::coordinates, 0)[fast],
                                 g.data<double>(Field::coordinates, 1)[fast],
                                 g.data<double>(Field::coordinates, 2)[fast]};
  const double h = g.data<double>(Field::smoothing_length)[fast];
  std::map<std::uint64_t, std::array<double, 3>> position;
  for (std::size_t i = 0; i < g.size(); ++i)
    position[g.data<std::uint64_t>(Field::particle_ids)[i]] = {g.data<double>(Field::coordinates, 0)[i],
                                                               g.data<double>(Field::coordinates, 1)[i],
                                                               g.data<double>(Field::coordinates, 2)[i]};

  const std::regex named(
      "particle ID ([0-9]+) \\(PartType0\\) needs a time-step of ([-+.e0-9]+) < TimeIntegration:dt_min");
  auto check_message = [&](const std::string& msg) {
    std::smatch m;
    BOOST_TEST_REQUIRE(std::regex_search(msg, m, named), msg);
    const std::uint64_t id = std::stoull(m[1]);
    BOOST_TEST(std::stod(m[2]) < 1e-6, msg);
    // The named particle is the fast one or within two kernel supports of it (periodic).
    double r2 = 0;
    for (int d = 0; d < 3; ++d) {
      double dx = std::fabs(position.at(id)[d] - xf[d]);
      dx = std::min(dx, 1 - dx);
      r2 += dx * dx;
    }
    BOOST_TEST(std::sqrt(r2) < 2 * 1.9 * h, msg);
  };
  try {
    testing::run_engine(scene, std::move(p), "dt_min_fast_run");
    BOOST_FAIL("expected a NumericalError");
  } catch (const NumericalError& e) {
    BOOST_TEST(int(exit_code_of(e)) == int(ExitCode::numerical));
    check_message(e.what());
  }
  int status = 0;
  const auto out = run_banyan("run " + write_scene(dir, yaml).string() + " --quiet --threads 1 --output " +
                                  (dir / "run").string() +
                                  " -P InitialConditions:file_name:" + (dir / "fast.hdf5").string(),
                              status);
  BOOST_TEST(status == 3, out);
  check_message(out);
}

BOOST_AUTO_TEST_CASE(nan_detector_names_particle_field_and_step) {
  // 1. A NaN velocity in the initial conditions (built in code: IC files with NaN are refused
  //    when read, exit 2): the detector stops the run before the first tasks, at step 0.
  {
    const std::string yaml = R"(Scene:
  boundary: open
  self_gravity: true
PhysicalConstants:
  G: 1
TimeIntegration:
  time_end: 0.1
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 1e300
InitialConditions:
  generator: plummer
  n: 200
)";
    auto scene = testing::scene_of(yaml);
    auto p = ics::load_initial_conditions(scene);
    auto& c = p.collisionless();
    for (std::size_t i = 0; i < c.size(); ++i)
      if (c.data<std::uint64_t>(Field::particle_ids)[i] == 77) c.data<double>(Field::velocities, 1)[i] = NAN;
    try {
      testing::run_engine(scene, std::move(p), "nan_velocity");
      BOOST_FAIL("expected a NumericalError");
    } catch (const NumericalError& e) {
      const std::string msg = e.what();
      BOOST_TEST(int(exit_code_of(e)) == int(ExitCode::numerical));
      BOOST_TEST(msg.find("non-finite Velocities[1]=nan of particle ID 77 (PartType1) at step 0, t=0, found "
                          "before the pre-force tasks") != std::string::npos,
                 msg);
      check_dump(msg, testing::run_dir("nan_velocity"), 1, 77, "Velocities");
    }
  }
  // 2. A value that turns non-finite during the run, from the command line: a test particle
  //    falls along the z-axis through a point mass without softening. Its mass, 1e-300, leaves
  //    v = 1 exact; dt_max = 0.25 and time_end = 2 put every step end on a binary fraction, so
  //    the drifts are exact and the particle lands on the centre at t = 1, step 4, where the
  //    potential is -inf. Exit 3, naming the particle, the field, the step and the task that
  //    wrote it (the external potential's), with the dump snapshot in the output folder.
  {
    const std::string yaml = R"(Scene:
  boundary: open
  box_size: 10
PhysicalConstants:
  G: 1
TimeIntegration:
  time_end: 2
  dt_max: 0.25
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 0.25
InitialConditions:
  generator: uniform
ExternalPotential:
  point_mass: true
  point_mass_mass: 1e-300
Scheduler:
  check_finite: true
Restarts:
  enable: false
)";
    auto scene = testing::scene_of(yaml);
    auto p = particles::Particles::for_modules(scene.modules);
    auto& c = p.collisionless();
    c.resize(1);
    c.data<double>(Field::coordinates, 2)[0] = -1;
    c.data<double>(Field::velocities, 2)[0] = 1;
    c.data<double>(Field::masses)[0] = 1;
    c.data<std::uint64_t>(Field::particle_ids)[0] = 42;
    const auto dir = testing::scratch_dir("nan_cli");
    io::write_initial_conditions(dir / "fall.hdf5", p, {10, 10, 10}, 3);
    int status = 0;
    const auto out =
        run_banyan("run " + write_scene(dir, yaml).string() + " --quiet --output " + (dir / "run").string() +
                       " -P InitialConditions:file_name:" + (dir / "fall.hdf5").string(),
                   status);
    BOOST_TEST(status == 3, out);
    BOOST_TEST(
        out.find("non-finite Potential[0]=-inf of particle ID 42 (PartType1) at step 4, t=1, written by "
                 "task external_gravity (cell ") != std::string::npos,
        out);
    check_dump(out, dir / "run", 1, 42, "Potential");
  }
}

BOOST_AUTO_TEST_CASE(nan_detector_names_the_task_that_wrote_the_value) {
  // The detector checks the cells of each task right after it ran, so the first non-finite
  // value is blamed on the task that wrote it; a value already non-finite before a graph runs
  // (here: in the initial conditions) is reported as found before it, not as written by the
  // first task that touches its cell. Each failure writes dump_nonfinite.hdf5 (every field,
  // the state as the engine holds it) and names it. With 4 threads, as a production run.
  //
  // 1. Gas particles approaching at 1e154 with u = 1e300: the pressure and the sound speed
  //    (1e150) stay finite, the viscous acceleration (~ v_sig mu / rho grad W ~ 1e309) overflows
  //    in the SPH force loop, at step 0. The task named holds the particle in its cells.
  const std::regex named(
      "non-finite ([A-Za-z]+)\\[[0-2]\\]=-?(inf|nan) of particle ID ([0-9]+) \\(PartType0\\) at step 0, t=0, "
      "written by task (sph_force) \\(cells? ([0-9]+)( and ([0-9]+))?\\)");
  auto expect_force_task = [&](scene::Scene scene, particles::Particles p, const std::string& name) {
    auto e = testing::make_engine(std::move(scene), std::move(p), name, 4);
    try {
      e->run();
      BOOST_FAIL("expected a NumericalError");
    } catch (const NumericalError& err) {
      const std::string msg = err.what();
      BOOST_TEST_MESSAGE(msg);
      std::smatch m;
      BOOST_TEST_REQUIRE(std::regex_search(msg, m, named), msg);
      const std::uint64_t id = std::stoull(m[3]);
      const auto& gas = e->particles().gas();
      std::size_t i = 0;
      while (i < gas.size() && gas.data<std::uint64_t>(Field::particle_ids)[i] != id) ++i;
      BOOST_TEST_REQUIRE(i < gas.size());
      bool in_cells = false;
      for (const auto& c : {m[5].str(), m[7].str()}) {
        if (c.empty()) continue;
        const auto& cell = e->space().cells().at(std::stoul(c));
        in_cells = in_cells || (i >= cell.first[0] && i < cell.first[0] + cell.count[0]);
      }
      BOOST_TEST(in_cells, msg);
      BOOST_TEST(m[7].str().empty(), msg);  // a force task writes its own leaf only: one cell named
      check_dump(msg, testing::run_dir(name), 0, id, m[1]);
      return m[4].str();
    }
    return std::string();
  };
  {
    // Two particles, one leaf: the force task of that leaf.
    auto scene = testing::scene_of(kTwoGas);
    testing::GasParticle a, b;
    a.x = {2 - 0.025, 2, 2};
    b.x = {2 + 0.025, 2, 2};
    a.v = {1e154, 0, 0};
    b.v = {-1e154, 0, 0};
    a.u = b.u = 1e300;
    BOOST_TEST(expect_force_task(scene, testing::gas_particles(scene, {a, b}), "nan_sph_force_self") ==
               "sph_force");
  }
  {
    // A lattice of 512 with leaves of 8: particle 100 and its neighbours in other leaves, so
    // its own leaf's force task or a neighbour leaf's may see a non-finite value first.
    auto scene = testing::scene_of(kLattice);
    auto p = ics::load_initial_conditions(scene);
    auto& g = p.gas();
    for (std::size_t i = 0; i < g.size(); ++i)
      if (g.data<std::uint64_t>(Field::particle_ids)[i] == 100) {
        g.data<double>(Field::velocities, 0)[i] = 1e155;
        g.data<double>(Field::internal_energy)[i] = 1e300;
      }
    expect_force_task(scene, std::move(p), "nan_sph_force_lattice");
  }
  // 2. A NaN velocity of a gas particle in the initial conditions: found before the first graph.
  {
    auto scene = testing::scene_of(kTwoGas);
    testing::GasParticle a, b;
    a.x = {2 - 0.025, 2, 2};
    b.x = {2 + 0.025, 2, 2};
    b.v = {0, 0, NAN};
    try {
      testing::run_engine(scene, testing::gas_particles(scene, {a, b}), "nan_gas_ics", 4);
      BOOST_FAIL("expected a NumericalError");
    } catch (const NumericalError& e) {
      const std::string msg = e.what();
      BOOST_TEST(
          msg.find("non-finite Velocities[2]=nan of particle ID 2 (PartType0) at step 0, t=0, found before "
                   "the pre-force tasks; state dumped to ") == 0,
          msg);
      check_dump(msg, testing::run_dir("nan_gas_ics"), 0, 2, "Velocities");
    }
  }
}
