// A deep time-bin hierarchy from a huge density contrast: 3000 gas particles with self-gravity,
// density rho ~ r^-3 from r = 1e-4 to 1 (equal numbers per decade of radius: 12 decades of
// density, smoothing lengths spanning 4 decades) and u ~ r^-1.5 (hot core, cold envelope), so the
// CFL steps dt ~ h / c ~ r^1.75 span 7 decades: 23 time bins between the core and the envelope.
// G = 1e-4 with a softening of 0.1 keeps gravity from setting the envelope's step (its
// acceleration criterion uses the total acceleration, the free surface's pressure included).
// The core is far from equilibrium (P ~ r^-4.5) and blows out, so the innermost bins keep
// changing. The run stops at t = 2e-4, long before the envelope's first step ends (~1e7 core
// steps): what is tested is that a few hundred steps run on the hierarchy without NaN, with
// individual steps updating a fraction of the particles, conserving energy and momentum to what
// the integrator's error at this CFL allows (bounds from a study over the CFL number).
#include <boost/test/unit_test.hpp>
#include <fstream>
#include <random>
#include <regex>

#include "extremes.h"

using namespace banyan;
using particles::Field;

namespace {

const char* kScene = R"(Scene:
  boundary: open
  hydro: true
  self_gravity: true
  box_size: 4
PhysicalConstants:
  G: 1e-4
TimeIntegration:
  time_end: 2
  dt_max: 2
  dt_min: 1e-14
Snapshots:
  delta_time: 1e300
Statistics:
  delta_time: 1e300
InitialConditions:
  generator: uniform
SPH:
  h_max: 2
Gravity:
  softening_length: 0.1
)";

/// The cloud: n particles at r_i = 1e-4 (1e4)^((i + 1/2) / n) in random directions about
/// (2, 2, 2), mass 1/n, u = 1e-3 r^-1.5, h guessed as 0.9 r (~58 neighbours for the number
/// density n / (4 pi ln(1e4) r^3)).
std::vector<testing::GasParticle> cloud(int n) {
  const double r_min = 1e-4, r_max = 1, u0 = 1e-3;
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> uni(0, 1);
  std::vector<testing::GasParticle> gas(n);
  for (int i = 0; i < n; ++i) {
    const double r = r_min * std::pow(r_max / r_min, (i + 0.5) / n);
    const double cz = 2 * uni(rng) - 1, phi = 2 * M_PI * uni(rng), sz = std::sqrt(1 - cz * cz);
    gas[i].x = {2 + r * sz * std::cos(phi), 2 + r * sz * std::sin(phi), 2 + r * cz};
    gas[i].m = 1.0 / n;
    gas[i].h = 0.9 * r;
    gas[i].u = u0 * std::pow(r, -1.5);
  }
  return gas;
}

struct Spread {
  int bin_lo = 127, bin_hi = -1;
  double h_lo = INFINITY, h_hi = 0;
};

Spread spread_of(const particles::ParticleStore& s) {
  Spread out;
  for (std::size_t i = 0; i < s.size(); ++i) {
    out.bin_lo = std::min<int>(out.bin_lo, s.data<std::int8_t>(Field::time_bin)[i]);
    out.bin_hi = std::max<int>(out.bin_hi, s.data<std::int8_t>(Field::time_bin)[i]);
    out.h_lo = std::min(out.h_lo, s.data<double>(Field::smoothing_length)[i]);
    out.h_hi = std::max(out.h_hi, s.data<double>(Field::smoothing_length)[i]);
  }
  return out;
}

}  // namespace

BOOST_AUTO_TEST_CASE(time_bins_spanning_more_than_20_levels) {
  const int n = 3000;
  // 1. The hierarchy as the first force computation sets it: stopped after step 1
  //    (Restarts:max_run_hours tiny), when only the core has moved on.
  {
    auto scene = testing::scene_of(kScene, {"Restarts:max_run_hours:1e-12"});
    auto e = testing::make_engine(scene, testing::gas_particles(scene, cloud(n)), "deep_hierarchy_start", 2);
    BOOST_TEST((e->run() == engine::StopReason::max_run_hours));
    const auto s = spread_of(e->particles().gas());
    BOOST_TEST_MESSAGE("deep hierarchy at the start: time bins " << s.bin_lo << " .. " << s.bin_hi << ", h "
                                                                 << s.h_lo << " .. " << s.h_hi);
    BOOST_TEST(e->step() == 1);
    BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
    BOOST_TEST(s.bin_hi - s.bin_lo > 20);
    BOOST_TEST(s.h_hi / s.h_lo > 1e3);
  }
  // 2. Running on it to t = 2e-4 (a fixed amount of work, whatever the machine's speed; a few
  //    hundred steps): the core blows out (its smallest h grows ~6x in 3e-5 time units) and
  //    nothing turns non-finite.
  auto scene = testing::scene_of(kScene, {"TimeIntegration:time_end:2e-4"});
  auto e = testing::make_engine(scene, testing::gas_particles(scene, cloud(n)), "deep_hierarchy", 2);
  BOOST_TEST((e->run() == engine::StopReason::finished));
  // Conservation, from statistics.csv (rows at t = 0 and at time_end, where every particle's
  // step ends): the total energy (thermal ~72, the core's, turning into kinetic energy as it
  // blows out; gravity's part is ~1e-4 of it) against its initial value, the momentum against
  // the momentum scale sum m |v| at the end.
  const auto st = testing::read_statistics(testing::run_dir("deep_hierarchy"));
  BOOST_TEST_REQUIRE(st.at("e_tot").size() == 2u);
  const double e0 = st.at("e_tot").front(), e1 = st.at("e_tot").back();
  const double energy_drift = (e1 - e0) / e0;
  double p_scale = 0;
  const auto& g = e->particles().gas();
  for (std::size_t i = 0; i < g.size(); ++i)
    p_scale += g.data<double>(Field::masses)[i] * std::hypot(g.data<double>(Field::velocities, 0)[i],
                                                             g.data<double>(Field::velocities, 1)[i],
                                                             g.data<double>(Field::velocities, 2)[i]);
  const double momentum = std::hypot(st.at("mom_x").back() - st.at("mom_x").front(),
                                     st.at("mom_y").back() - st.at("mom_y").front(),
                                     st.at("mom_z").back() - st.at("mom_z").front()) /
                          p_scale;
  BOOST_TEST_MESSAGE("deep hierarchy: E0 " << e0 << " (e_int " << st.at("e_int").front() << ", e_pot "
                                           << st.at("e_pot").front() << "), e_kin at the end "
                                           << st.at("e_kin").back() << ", energy drift " << energy_drift
                                           << ", momentum change " << momentum << " of sum m|v| " << p_scale);
  const auto s = spread_of(e->particles().gas());
  BOOST_TEST(testing::first_non_finite(e->particles()).empty(), testing::first_non_finite(e->particles()));
  BOOST_TEST(testing::min_internal_energy(e->particles()) >= 0.0);
  // Particle-updates per step, from run.log's progress lines ("updated N/3000").
  std::ifstream log(testing::run_dir("deep_hierarchy") / "run.log");
  const std::regex updated("updated +([0-9]+)/3000");
  std::vector<double> per_step;
  for (std::string line; std::getline(log, line);) {
    std::smatch m;
    if (std::regex_search(line, m, updated)) per_step.push_back(std::stod(m[1]));
  }
  BOOST_TEST_REQUIRE(per_step.size() == std::size_t(e->step()));
  double total = 0;
  for (double u : per_step) total += u;
  std::nth_element(per_step.begin(), per_step.begin() + per_step.size() / 2, per_step.end());
  const double median = per_step[per_step.size() / 2];
  BOOST_TEST_MESSAGE("deep hierarchy: " << e->step() << " steps to t = " << e->time() << ", time bins "
                                        << s.bin_lo << " .. " << s.bin_hi << ", h " << s.h_lo << " .. "
                                        << s.h_hi << "; particle-updates per step: median " << median
                                        << ", mean " << total / double(e->step()));
  BOOST_TEST(e->step() > 50);
  // Individual time-steps: a step updates the core and what the limiter woke, not the whole
  // cloud as a global step would (measured: median ~9 %, mean ~13 % of the particles).
  BOOST_TEST(total / double(e->step()) < 0.3 * n);
  // Still a huge contrast after the blow-out (h spans 655x measured). The bins are not tested at
  // the end: the last steps are cut to land on time_end, which compresses the hierarchy.
  BOOST_TEST(s.h_hi / s.h_lo > 1e2);
  // Conservation across the hierarchy, measured at CFL 0.2 / 0.1 (the scene's) / 0.05 / 0.025:
  //  - energy drift +8.0e-4 / -9.8e-4 / -4.4e-4 / -1.7e-4: the integrator's error, of order the
  //    step and shrinking with it below CFL 0.1 (global steps at CFL 0.1: -5.9e-4, so the
  //    hierarchy adds ~60 %).
  //    Bound 2e-3, twice the measured value; without the time-step limiter the envelope next to
  //    the blown-out core keeps its long steps and the drift is 7.9e-2.
  //  - momentum change 1.5e-4 / 3.3e-5 / 1.6e-5 / 7.0e-6 of sum m |v|: the SPH pair forces are
  //    antisymmetric, but with individual steps an active particle is kicked by an inactive
  //    neighbour that returns the momentum only at its own kick, from forces at another time,
  //    so the error is O(dt) (global steps: 1.3e-13, round-off; direct instead of tree gravity
  //    changes nothing, G = 1e-4). Bound 1e-4, three times the measured value: without the
  //    limiter 3.9e-3; a closing kick over the particle's time bin instead of the step it took
  //    (wrong for a particle the limiter woke and cut short) 3.4e-4.
  BOOST_TEST(std::fabs(energy_drift) < 2e-3);
  BOOST_TEST(momentum < 1e-4);
}
