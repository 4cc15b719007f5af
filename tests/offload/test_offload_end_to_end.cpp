// Runs through the offload path (Offload:mode: host: the OpenMP target loops of offload/ on the
// CPU threads, the path a device takes but for where the loops execute) against the CPU back
// ends (Offload:mode: off), both in double (Scheduler:precision and sph_precision double, as the
// offload loops are). The two evaluate the same formulas (one source, gravity/p2p.h,
// multipole.h, hydro/sph_interactions.h) over the same neighbours and the same interaction
// lists; only the order of each sum differs (SIMD lanes against one target at a time). So the
// runs agree to rounding grown through the steps, and each test also checks that the offload
// loops did run (their launch counters), so that it fails if the engine stops using them.
#define BOOST_TEST_MODULE offload_end_to_end
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <map>

#include "engine/statistics.h"
#include "offload/kernels.h"
#include "sph/sph_run.h"

using namespace banyan;
using particles::Field;

namespace {

std::map<std::uint64_t, std::size_t> index_of(const particles::ParticleStore& s) {
  std::map<std::uint64_t, std::size_t> out;
  for (std::size_t i = 0; i < s.size(); ++i) out[s.data<std::uint64_t>(Field::particle_ids)[i]] = i;
  return out;
}

/// Largest |a - b| of a field over the particles (matched by ID), and the largest |a|.
std::pair<double, double> largest_difference(const particles::ParticleStore& a, const particles::ParticleStore& b,
                                             Field f, int components) {
  BOOST_REQUIRE(a.size() == b.size());
  const auto ib = index_of(b);
  double d = 0, scale = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    const auto it = ib.find(a.data<std::uint64_t>(Field::particle_ids)[i]);
    BOOST_REQUIRE(it != ib.end());
    for (int c = 0; c < components; ++c) {
      const double va = a.data<double>(f, c)[i], vb = b.data<double>(f, c)[it->second];
      d = std::max(d, std::fabs(va - vb));
      scale = std::max(scale, std::fabs(va));
    }
  }
  return {d, scale};
}

std::unique_ptr<engine::Engine> run(const std::string& scene, std::vector<std::string> o, const std::string& mode,
                                    offload::Counters& counted) {
  o.push_back("Offload:mode:" + mode);
  o.push_back("Scheduler:precision:double");
  o.push_back("Scheduler:sph_precision:double");
  auto e = testing::run_scene(scene, o, "offload_" + mode + "_" + std::to_string(o.size()), 2);
  counted = offload::counters();
  return e;
}

}  // namespace

BOOST_AUTO_TEST_CASE(sedov_is_the_same_through_the_offload_loops) {
  // Sedov 3D, 16^3 to t = 0.01 (~60 steps, hydro only). Bounds: the two runs sum the same terms
  // in another order, 1e-16 relative per sum; the differences grow with the steps but stay
  // below 1e-9 of each field's scale (measured <= 4e-15), a million times below the scheme's
  // own energy error at this resolution (~1e-3); the energies agree to 1e-9 of the total.
  const std::vector<std::string> o = {"InitialConditions:n:16", "TimeIntegration:time_end:0.01"};
  offload::Counters cpu_count, host_count;
  auto cpu = run("inputs/sedov_3d.yml", o, "off", cpu_count);
  auto host = run("inputs/sedov_3d.yml", o, "host", host_count);
  BOOST_TEST(cpu_count.launches[offload::kDensity] == 0u);
  BOOST_TEST(host_count.launches[offload::kDensity] > 0u);
  BOOST_TEST(host_count.launches[offload::kForce] > 0u);
  BOOST_TEST(cpu->step() == host->step());
  const auto& gc = cpu->particles().gas();
  const auto& gh = host->particles().gas();
  for (auto [f, n] : {std::pair{Field::coordinates, 3}, std::pair{Field::velocities, 3}, std::pair{Field::density, 1},
                      std::pair{Field::internal_energy, 1}}) {
    const auto [d, scale] = largest_difference(gc, gh, f, n);
    BOOST_TEST_MESSAGE("Sedov field " << int(f) << ": max |offload - cpu| " << d << " of " << scale);
    BOOST_TEST(d <= 1e-9 * scale);
  }
  const auto sc = engine::compute_statistics(cpu->particles()), sh = engine::compute_statistics(host->particles());
  const double e = sc.e_kin + sc.e_int;
  BOOST_TEST(std::fabs(sh.e_kin + sh.e_int - e) <= 1e-9 * e);
}

BOOST_AUTO_TEST_CASE(evrard_is_the_same_through_the_offload_loops) {
  // Evrard collapse, 2000 particles to t = 0.4 (SPH and the gravity tree, individual steps):
  // the offload loops take the walk's P2P and M2P of whole leaves in one batch. Bounds as for
  // Sedov: the same interaction lists summed in another order; positions, velocities and the
  // last accelerations and potentials (the self term taken out on both paths) agree to 1e-9 of
  // their scales, the energies to 1e-9 of |E|.
  const std::vector<std::string> o = {"InitialConditions:n:2000", "TimeIntegration:time_end:0.4",
                                      "Statistics:delta_time:0.4"};
  offload::Counters cpu_count, host_count;
  auto cpu = run("inputs/evrard.yml", o, "off", cpu_count);
  auto host = run("inputs/evrard.yml", o, "host", host_count);
  BOOST_TEST(cpu_count.launches[offload::kP2P] == 0u);
  BOOST_TEST(host_count.launches[offload::kP2P] > 0u);
  BOOST_TEST(host_count.launches[offload::kM2P] > 0u);
  BOOST_TEST(host_count.launches[offload::kForce] > 0u);
  BOOST_TEST(cpu->step() == host->step());
  const auto& gc = cpu->particles().gas();
  const auto& gh = host->particles().gas();
  for (auto [f, n] : {std::pair{Field::coordinates, 3}, std::pair{Field::velocities, 3},
                      std::pair{Field::acceleration, 3}, std::pair{Field::potential, 1},
                      std::pair{Field::internal_energy, 1}}) {
    const auto [d, scale] = largest_difference(gc, gh, f, n);
    BOOST_TEST_MESSAGE("Evrard field " << int(f) << ": max |offload - cpu| " << d << " of " << scale);
    BOOST_TEST(d <= 1e-9 * scale);
  }
  const auto sc = engine::compute_statistics(cpu->particles()), sh = engine::compute_statistics(host->particles());
  const double e_scale = std::fabs(sc.e_kin) + std::fabs(sc.e_int);
  BOOST_TEST_MESSAGE("Evrard: E_kin " << sc.e_kin << " / " << sh.e_kin << ", E_int " << sc.e_int << " / " << sh.e_int);
  BOOST_TEST(std::fabs(sh.e_kin - sc.e_kin) <= 1e-9 * e_scale);
  BOOST_TEST(std::fabs(sh.e_int - sc.e_int) <= 1e-9 * e_scale);
}
