// banyan tradeoff as a user runs it: the CSV's columns and rows, errors that are finite and
// ranked as the physics says (a smaller opening angle errs less against direct summation; a
// larger Courant factor drifts further from a small-step reference), the reference's own errors
// zero, and bad --vary input refused with exit 2 naming the key. Plus the pure pieces (grid,
// percentiles, Pareto front).
#define BOOST_TEST_MODULE tradeoff
#include <boost/test/unit_test.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include "app/analytic/kelvin_helmholtz.h"
#include "app/commands/tradeoff.h"
#include "support/test_support.h"

using namespace banyan::testing;
namespace tradeoff = banyan::app::tradeoff;
namespace fs = std::filesystem;

namespace {

std::string banyan_cli(const std::string& args, int& status) {
  std::string out;
  status = run_command(banyan_exe() + " " + args, &out);
  return out;
}

std::vector<std::string> split(const std::string& s, char sep) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string f; std::getline(ss, f, sep);) out.push_back(f);
  if (!s.empty() && s.back() == sep) out.emplace_back();
  return out;
}

/// tradeoff.csv as its header and one column-name -> text map per row (no quoted fields here:
/// the settings of these tests have no commas).
struct Table {
  std::vector<std::string> header;
  std::vector<std::map<std::string, std::string>> rows;
  double num(std::size_t row, const std::string& col) const { return std::stod(rows.at(row).at(col)); }
};

Table read_csv(const fs::path& file) {
  Table t;
  std::ifstream in(file);
  std::string line;
  std::getline(in, line);
  t.header = split(line, ',');
  while (std::getline(in, line)) {
    const auto f = split(line, ',');
    std::map<std::string, std::string> row;
    for (std::size_t i = 0; i < t.header.size() && i < f.size(); ++i) row[t.header[i]] = f[i];
    t.rows.push_back(row);
  }
  return t;
}

const std::vector<std::string> kCostAndErrors = {
    "status",           "wall_s",       "cpu_s",          "steps",       "updates",     "us_per_update",
    "peak_rss_mib",     "particle_mib", "acc_err_median", "acc_err_p99", "acc_err_max", "energy_drift",
    "energy_drift_end", "l1_rho",       "l1_v",           "kh_mode",     "kh_mode_err", "ref_l1_rho",
    "ref_l1_pos",       "pareto",       "overrides"};

bool matplotlib_available() {
  return fs::exists("/usr/bin/python3") && run_command("/usr/bin/python3 -c 'import matplotlib'") == 0;
}

}  // namespace

BOOST_AUTO_TEST_CASE(grid_is_the_cartesian_product_last_knob_fastest) {
  const auto a = tradeoff::parse_knob("Gravity:theta=0.3,0.7", "--vary");
  const auto b = tradeoff::parse_knob("Gravity:multipole_order=1,2,3", "--vary");
  const auto g = tradeoff::grid({a, b});
  BOOST_TEST(g.size() == 6u);
  BOOST_TEST(g[0][0].second == "0.3");
  BOOST_TEST(g[0][1].second == "1");
  BOOST_TEST(g[1][1].second == "2");
  BOOST_TEST(g[3][0].second == "0.7");
  BOOST_TEST(g[3][1].second == "1");
  BOOST_TEST(g[5][0].first == "Gravity:theta");
}

BOOST_AUTO_TEST_CASE(spread_and_pareto_front) {
  std::vector<double> v;
  for (int i = 100; i >= 1; --i) v.push_back(i);
  const auto s = tradeoff::spread(v);
  // Nearest rank on 1..100: the median is the 50th value, the 99th percentile the 99th.
  BOOST_TEST(s.median == 50.0);
  BOOST_TEST(s.p99 == 99.0);
  BOOST_TEST(s.max == 100.0);
  BOOST_TEST(std::isnan(tradeoff::spread({}).median));
  // (cost, error): 1 is dominated by 0 (dearer and worse), 3 ties 2 in cost and errs more, 4 is
  // not finite; 0, 2 and 5 trade cost for error.
  const std::vector<double> cost{1, 2, 3, 3, NAN, 5}, err{0.5, 0.6, 0.1, 0.2, 0.01, 0.05};
  const auto front = tradeoff::pareto_front(cost, err);
  BOOST_TEST(front == (std::vector<std::size_t>{0, 2, 5}), boost::test_tools::per_element());
}

BOOST_AUTO_TEST_CASE(opening_angle_sweep_against_direct_summation) {
  const auto dir = scratch_dir("tradeoff_plummer");
  int st;
  // 1000 Plummer particles to t = 0.5 (a twelfth of a crossing time): three runs under a second
  // each. The default reference of a self-gravity scene is direct summation in double.
  const auto out =
      banyan_cli("tradeoff " + source_path("inputs/plummer.yml").string() +
                     " -P InitialConditions:n:1000 -P TimeIntegration:time_end:0.5"
                     " -P Snapshots:delta_time:0.25 --vary Gravity:theta=0.3,0.9 --threads 2 --output " +
                     (dir / "sweep").string(),
                 st);
  BOOST_TEST_REQUIRE(st == 0, out);
  const auto t = read_csv(dir / "sweep" / "tradeoff.csv");
  // Columns: the index, the varied key, then cost and errors in their documented order.
  std::vector<std::string> expected{"index", "Gravity:theta"};
  expected.insert(expected.end(), kCostAndErrors.begin(), kCostAndErrors.end());
  BOOST_TEST(t.header == expected, boost::test_tools::per_element());
  BOOST_TEST_REQUIRE(t.rows.size() == 3u);
  BOOST_TEST(t.rows[0].at("index") == "reference");
  BOOST_TEST(t.rows[0].at("overrides") == "Gravity:solver=direct Scheduler:precision=double");
  BOOST_TEST(t.rows[1].at("Gravity:theta") == "0.3");
  BOOST_TEST(t.rows[2].at("Gravity:theta") == "0.9");
  for (const char* run : {"reference", "0", "1"})
    BOOST_TEST(fs::exists(dir / "sweep" / run / "run.log"), run);
  for (std::size_t r = 0; r < 3; ++r) {
    BOOST_TEST(t.rows[r].at("status") == "ok");
    for (const char* col : {"wall_s", "cpu_s", "us_per_update", "peak_rss_mib", "particle_mib",
                            "acc_err_median", "acc_err_p99", "acc_err_max", "energy_drift", "ref_l1_pos"})
      BOOST_TEST(std::isfinite(t.num(r, col)), "row " << r << " " << col);
    // Every particle at the first force computation, then the active ones of each step.
    BOOST_TEST(t.num(r, "updates") > 1000, "row " << r);
    BOOST_TEST(t.num(r, "steps") > 0, "row " << r);
    // No density without hydro, and no analytic solution for the Plummer sphere's evolution.
    BOOST_TEST(t.rows[r].at("ref_l1_rho") == "nan");
    BOOST_TEST(t.rows[r].at("l1_rho") == "nan");
  }
  // The reference against itself: exactly zero.
  for (const char* col : {"acc_err_median", "acc_err_p99", "acc_err_max", "ref_l1_pos"})
    BOOST_TEST(t.num(0, col) == 0.0, col);
  // Barnes-Hut with quadrupoles: the force error grows steeply with the opening angle (measured
  // p99 8e-5 at 0.3, 6e-3 at 0.9 for this sphere). Asserted: the order, both above zero (a tree
  // that fell back to direct summation would give 0), and 0.9 within 5 % at the 99th percentile
  // (a broken expansion errs by order unity).
  for (const char* col : {"acc_err_median", "acc_err_p99", "acc_err_max"}) {
    BOOST_TEST(t.num(1, col) > 0.0, col);
    BOOST_TEST(t.num(1, col) < t.num(2, col), col);
  }
  BOOST_TEST(t.num(2, "acc_err_p99") < 0.05);
  BOOST_TEST(t.num(1, "ref_l1_pos") < t.num(2, "ref_l1_pos"));
  // Energy over 1/12 of a crossing time with dt_max 0.1 (measured drift 9e-4 whatever theta): the
  // bound is loose, for a drift of order one to fail.
  for (std::size_t r = 0; r < 3; ++r) BOOST_TEST(t.num(r, "energy_drift") < 1e-2);
  // The Pareto front: at least one setting, only among the grid.
  BOOST_TEST(t.rows[0].at("pareto") == "0");
  BOOST_TEST(t.rows[1].at("pareto") == "1");  // the more accurate one is always on the front
  if (matplotlib_available()) BOOST_TEST(fs::exists(dir / "sweep" / "tradeoff.png"), out);
}

BOOST_AUTO_TEST_CASE(periodic_self_gravity_sweeps_against_a_converged_treepm_reference) {
  // A Plummer sphere (1000 particles) in a periodic box of side 80 (TreePM, mesh 64): no direct
  // sum there, so the default reference is TreePM at its converged end (theta 0.2, order 4,
  // a_smooth 3, twice the mesh). The split further from the mesh scale is more accurate
  // (measured p99 1.4e-3 at a_smooth 1.25, 6.1e-4 at 2.5): asserted the order, and 1 % at the
  // default (TreePM's goal, tests/gravity/test_periodic.cpp).
  const auto dir = scratch_dir("tradeoff_periodic");
  int st;
  const auto out = banyan_cli("tradeoff " + source_path("inputs/plummer.yml").string() +
                                  " -P Scene:boundary:periodic -P Scene:box_size:80 -P InitialConditions:n:1000"
                                  " -P TimeIntegration:time_end:0.25 -P Snapshots:delta_time:0.125"
                                  " --vary Gravity:a_smooth=1.25,2.5 --threads 2 --output " +
                                  (dir / "sweep").string(),
                              st);
  BOOST_TEST_REQUIRE(st == 0, out);
  const auto t = read_csv(dir / "sweep" / "tradeoff.csv");
  BOOST_TEST_REQUIRE(t.rows.size() == 3u);
  BOOST_TEST(t.rows[0].at("overrides") ==
             "Gravity:opening=geometric Gravity:theta=0.2 Gravity:multipole_order=4 Gravity:a_smooth=3 "
             "Gravity:mesh_side_length=128 Scheduler:precision=double");
  for (std::size_t r = 0; r < 3; ++r) BOOST_TEST(t.rows[r].at("status") == "ok");
  BOOST_TEST(t.num(1, "acc_err_p99") > 0.0);
  BOOST_TEST(t.num(2, "acc_err_p99") < t.num(1, "acc_err_p99"));
  BOOST_TEST(t.num(1, "acc_err_p99") < 0.01);
}

BOOST_AUTO_TEST_CASE(adaptive_tolerance_sweep_is_measured_at_the_first_force_computation) {
  // The adaptive criterion's first step is seeded by a geometric walk (gravity/gravity_tree.h),
  // so the first-step acceleration error is the tolerance's own: it falls with the tolerance
  // (measured p99 on these 1000 particles: 1e-2 -> 3.2e-3, 1e-4 -> 9.7e-5). Asserted: the order
  // (unseeded, both rows would be the same geometric theta = 0.5 walk, equal errors), and the
  // tight tolerance's p99 within 10x of the tolerance.
  const auto dir = scratch_dir("tradeoff_adaptive");
  int st;
  const auto out = banyan_cli(
      "tradeoff " + source_path("inputs/plummer.yml").string() +
          " -P InitialConditions:n:1000 -P TimeIntegration:time_end:0.1 -P Snapshots:delta_time:0.1"
          " -P Gravity:opening:adaptive --vary Gravity:max_relative_error=1e-2,1e-4 --threads 2 --output " +
          (dir / "sweep").string(),
      st);
  BOOST_TEST_REQUIRE(st == 0, out);
  const auto t = read_csv(dir / "sweep" / "tradeoff.csv");
  BOOST_TEST_REQUIRE(t.rows.size() == 3u);
  BOOST_TEST_MESSAGE("adaptive sweep: p99 " << t.num(1, "acc_err_p99") << " (1e-2), "
                                            << t.num(2, "acc_err_p99") << " (1e-4)");
  for (const char* col : {"acc_err_median", "acc_err_p99", "acc_err_max"}) {
    BOOST_TEST(t.num(2, col) > 0.0, col);
    BOOST_TEST(t.num(2, col) < t.num(1, col), col);
  }
  BOOST_TEST(t.num(2, "acc_err_p99") < 1e-3);
}

BOOST_AUTO_TEST_CASE(leaf_size_sweep_reports_the_scene_resolved_default) {
  // Scheduler:cell_split_size has no fixed default (32 with SPH, 256 without: scene.cpp): the
  // reference row, which does not set it, reports the value the scene resolved, and both sizes
  // run. A gravity-only Plummer sphere of 1000 particles.
  const auto dir = scratch_dir("tradeoff_leaf_size");
  int st;
  const auto out = banyan_cli("tradeoff " + source_path("inputs/plummer.yml").string() +
                                  " -P InitialConditions:n:1000 -P TimeIntegration:time_end:0.05"
                                  " -P Snapshots:delta_time:0.05 --vary Scheduler:cell_split_size=32,256"
                                  " --threads 2 --output " +
                                  (dir / "sweep").string(),
                              st);
  BOOST_TEST_REQUIRE(st == 0, out);
  const auto t = read_csv(dir / "sweep" / "tradeoff.csv");
  BOOST_TEST_REQUIRE(t.rows.size() == 3u);
  BOOST_TEST(t.rows[0].at("Scheduler:cell_split_size") == "256");
  BOOST_TEST(t.rows[1].at("Scheduler:cell_split_size") == "32");
  BOOST_TEST(t.rows[2].at("Scheduler:cell_split_size") == "256");
  for (std::size_t r = 0; r < 3; ++r) BOOST_TEST(t.rows[r].at("status") == "ok");
  BOOST_TEST(t.num(1, "acc_err_p99") > 0.0);
}

BOOST_AUTO_TEST_CASE(courant_factor_sweep_against_the_exact_riemann_solution) {
  const auto dir = scratch_dir("tradeoff_sod");
  int st;
  // Sod 1D, 200 particles in the dense half (as tests/sph/test_sod.cpp): runs of 0.2 s. The
  // default reference of a hydro scene is a quarter of the scene's Courant factor (0.025).
  const auto out = banyan_cli("tradeoff " + source_path("inputs/sod_1d.yml").string() +
                                  " -P InitialConditions:n:200 -P Scheduler:deterministic:true"
                                  " --vary SPH:CFL_condition=0.1,0.4 --threads 2 --output " +
                                  (dir / "sweep").string(),
                              st);
  BOOST_TEST_REQUIRE(st == 0, out);
  const auto t = read_csv(dir / "sweep" / "tradeoff.csv");
  BOOST_TEST_REQUIRE(t.rows.size() == 3u);
  BOOST_TEST(t.header.at(1) == "SPH:CFL_condition");
  BOOST_TEST(t.rows[0].at("SPH:CFL_condition") == "0.025");
  for (std::size_t r = 0; r < 3; ++r) {
    BOOST_TEST(t.rows[r].at("status") == "ok");
    // The first force computation does not depend on the Courant factor, and deterministic
    // scheduling makes it bitwise the same: zero acceleration error on every row.
    BOOST_TEST(t.num(r, "acc_err_max") == 0.0, "row " << r);
    // L1 against Toro's exact solution in the window only x = 1's waves reach: the reference
    // and CFL 0.1 are the scheme's n = 200 error (measured 0.0117 and 0.0119, the value of
    // README's table); 0.05 bounds it for a Courant factor of 0.4 too (measured 0.015), while a
    // shock in the wrong place errs by the jump itself (~0.1-1).
    BOOST_TEST(t.num(r, "l1_rho") > 0.0, "row " << r);
    BOOST_TEST(t.num(r, "l1_rho") < 0.05, "row " << r);
    BOOST_TEST(std::isfinite(t.num(r, "l1_v")), "row " << r);
    BOOST_TEST(std::isfinite(t.num(r, "energy_drift")), "row " << r);
  }
  BOOST_TEST(t.num(0, "ref_l1_rho") == 0.0);
  // Larger steps: fewer updates, and further from the small-step reference (measured ref_l1_rho
  // 3e-4 at 0.1, 6e-3 at 0.4) and from energy conservation (1e-4 against 1.3e-3).
  BOOST_TEST(t.num(2, "updates") < t.num(1, "updates"));
  BOOST_TEST(t.num(1, "updates") < t.num(0, "updates"));
  BOOST_TEST(t.num(1, "ref_l1_rho") > 0.0);
  BOOST_TEST(t.num(1, "ref_l1_rho") < t.num(2, "ref_l1_rho"));
  BOOST_TEST(t.num(1, "energy_drift") < t.num(2, "energy_drift"));
  // The errors the scene does not allow are said to be absent: here only the shear flow's.
  BOOST_TEST(t.rows[1].at("l1_rho") != "nan");
  BOOST_TEST(t.rows[1].at("kh_mode") == "nan");
  BOOST_TEST(t.rows[1].at("kh_mode_err") == "nan");
}

BOOST_AUTO_TEST_CASE(kelvin_helmholtz_mode_of_a_seeded_lattice_is_its_amplitude) {
  namespace analytic = banyan::app::analytic;
  // A 64 x 64 lattice with v_y = A sin(4 pi x + phi): over equally spaced x the sums of
  // sin(kx + phi) sin(kx) and sin(kx + phi) cos(kx) are N/2 cos(phi) and N/2 sin(phi) exactly,
  // so M = A for every phase, up to rounding; a mode of another wavenumber is orthogonal (M = 0).
  const int n = 64;
  const double amplitude = 0.01;
  for (double phase : {0.0, 0.7, 2.0}) {
    std::vector<double> x, y, vy, vy_other, h;
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        x.push_back((i + 0.5) / n);
        y.push_back((j + 0.5) / n);
        vy.push_back(amplitude * std::sin(4 * M_PI * x.back() + phase));
        vy_other.push_back(amplitude * std::sin(2 * M_PI * x.back() + phase));
        h.push_back(1.5 / n);
      }
    BOOST_TEST(std::fabs(analytic::kh_mode_amplitude(x, y, vy, h) - amplitude) < 1e-14, "phase " << phase);
    BOOST_TEST(analytic::kh_mode_amplitude(x, y, vy_other, h) < 1e-15, "phase " << phase);
    BOOST_CHECK_THROW(analytic::kh_mode_amplitude(x, y, vy, std::span<const double>(h).first(10)),
                      std::invalid_argument);
  }
  // The reference: its tabulated values, and between them the geometric mean at the midpoint
  // (linear in ln M); none outside [0, 1.5].
  BOOST_TEST(*analytic::kh_reference_mode(0.0) == 1.0e-2, boost::test_tools::tolerance(1e-14));
  BOOST_TEST(*analytic::kh_reference_mode(1.0) == 4.7485e-2, boost::test_tools::tolerance(1e-14));
  BOOST_TEST(*analytic::kh_reference_mode(1.5) == 1.4795e-1, boost::test_tools::tolerance(1e-14));
  BOOST_TEST(*analytic::kh_reference_mode(0.05) == std::sqrt(1.0e-2 * 8.9940e-3), boost::test_tools::tolerance(1e-12));
  BOOST_TEST(!analytic::kh_reference_mode(1.6).has_value());
  BOOST_TEST(!analytic::kh_reference_mode(-0.1).has_value());
}

BOOST_AUTO_TEST_CASE(kelvin_helmholtz_sweep_is_judged_by_its_mode_against_the_reference) {
  const auto dir = scratch_dir("tradeoff_kh");
  int st;
  // The scene at n = 16 (384 particles) to t = 0.02: the mode as seeded has barely evolved.
  const auto out = banyan_cli("tradeoff " + source_path("inputs/kelvin_helmholtz_2d.yml").string() +
                                  " -P InitialConditions:n:16 -P TimeIntegration:time_end:0.02"
                                  " -P Snapshots:delta_time:0.02 --vary SPH:balsara_switch=true,false"
                                  " --threads 2 --output " +
                                  (dir / "sweep").string(),
                              st);
  BOOST_TEST_REQUIRE(st == 0, out);
  // The Pareto front is drawn in the shear flow's own error without --error.
  BOOST_TEST(out.find("Pareto front in kh_mode_err") != std::string::npos, out);
  const auto t = read_csv(dir / "sweep" / "tradeoff.csv");
  BOOST_TEST_REQUIRE(t.rows.size() == 3u);
  for (std::size_t r = 0; r < 3; ++r) {
    BOOST_TEST(t.rows[r].at("status") == "ok");
    // The reference falls from 0.01 to 8.99e-3 over t = 0.1 (the initial transient), 2 % by
    // t = 0.02; the seeded mode is 0.01 to the lattice's rounding, so any run that keeps the
    // seed's shape is within a few percent of it at t = 0.02 (5 % here), while a mode lost or
    // doubled by the noise of a 16-particle row errs by its own size.
    BOOST_TEST(std::fabs(t.num(r, "kh_mode") - 0.01) < 0.05 * 0.01, "row " << r << ": " << t.num(r, "kh_mode"));
    BOOST_TEST(t.num(r, "kh_mode_err") < 0.05, "row " << r);
    BOOST_TEST(t.rows[r].at("l1_rho") == "nan");  // no closed-form solution
  }
  // Of two settings at least one is on the front: the cheaper, or the better.
  BOOST_TEST((t.rows[1].at("pareto") == "1" || t.rows[2].at("pareto") == "1"));
}

BOOST_AUTO_TEST_CASE(resolution_sweep_converges_and_compares_no_particles) {
  const auto dir = scratch_dir("tradeoff_sod_resolution");
  int st;
  const auto out =
      banyan_cli("tradeoff " + source_path("inputs/sod_1d.yml").string() +
                     " --vary InitialConditions:n=200,400 --threads 2 --output " + (dir / "sweep").string(),
                 st);
  BOOST_TEST_REQUIRE(st == 0, out);
  const auto t = read_csv(dir / "sweep" / "tradeoff.csv");
  BOOST_TEST_REQUIRE(t.rows.size() == 3u);
  // No time-step knob varied: the reference is the scene itself (n = 400).
  BOOST_TEST(t.rows[0].at("overrides") == "");
  BOOST_TEST(t.rows[0].at("InitialConditions:n") == "400");
  // n = 200 starts from other particles: nothing to match by ID, said as nan, not as garbage.
  for (const char* col : {"acc_err_p99", "ref_l1_rho", "ref_l1_pos"})
    BOOST_TEST(t.rows[1].at(col) == "nan", col);
  BOOST_TEST(t.num(2, "acc_err_max") == 0.0);  // n = 400 is the reference's setting
  // First-order convergence at the shock (tests/sph/test_sod.cpp: a factor 1.84 measured, 1.5
  // asserted there for the same reason).
  BOOST_TEST(t.num(2, "l1_rho") < t.num(1, "l1_rho") / 1.5);
  BOOST_TEST(t.num(2, "l1_v") < t.num(1, "l1_v") / 1.5);
}

BOOST_AUTO_TEST_CASE(bad_vary_input_exits_2_naming_the_key) {
  const auto dir = scratch_dir("tradeoff_bad");
  const std::string scene = source_path("inputs/sod_1d.yml").string();
  struct Case {
    std::string args, expect;
  };
  const std::vector<Case> cases{
      {"--vary Gravity:thetaa=0.3", "Gravity:thetaa"},
      {"--vary Gravity:thetaa=0.3", "did you mean 'Gravity:theta'"},
      {"--vary Gravity:theta=abc", "Gravity:theta=abc"},
      {"--vary Gravity:theta=0.3,5", "Gravity:theta=5"},
      {"--vary Gravity:theta=5", "out of range"},
      {"--vary SPH:kernel=cubic", "allowed: cubic_spline"},
      {"--vary Scheduler:simd=NOSUCHTARGET", "Scheduler:simd=NOSUCHTARGET"},
      {"--vary SPH:CFL_condition", "expected Section:key=value1,value2"},
      {"--vary SPH:CFL_condition=0.1, --vary SPH:kernel=wendland_c2", "an empty value for SPH:CFL_condition"},
      {"--vary SPH:CFL_condition=0.1 --vary SPH:CFL_condition=0.2", "SPH:CFL_condition given twice"},
      {"--vary SPH:CFL_condition=0.1 --reference SPH:CFL_condition=0.01,0.02",
       "one value for SPH:CFL_condition"},
      {"--vary SPH:CFL_condition=0.1 --reference SPH:CFL_conditon=0.01", "SPH:CFL_conditon"},
      {"--vary SPH:CFL_condition=0.1 --error l2_rho", "l2_rho"},
      {"", "nothing to vary"},
  };
  for (const auto& c : cases) {
    int st;
    const auto out =
        banyan_cli("tradeoff " + scene + " " + c.args + " --output " + (dir / "out").string(), st);
    BOOST_TEST(st == 2, c.args << ": " << out);
    BOOST_TEST(out.find(c.expect) != std::string::npos, c.args << ": " << out);
  }
  // Everything is checked before the first run starts.
  BOOST_TEST(!fs::exists(dir / "out" / "reference"));
}
